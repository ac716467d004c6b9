"""Parameter sweeps and Monte Carlo over the closed loop, distributed with dask.distributed.

A spec (TOML; shipped ones in ``cosim/sweeps/``) names a base scenario and the parameters to
vary, as ``plant.NAME``, ``controller.NAME`` or ``uncertainty.D11``::

    name = "r2_K"
    base = "sim3"
    mode = "grid"                 # or "monte-carlo" with samples = N, seed = S
    stop = 60.0                   # s
    runs = ["standard", "adaptive"]
    [grid]
    "plant.r2" = { values = [0.0, 0.0012, 0.02] }     # or { start, stop, num }
    "controller.K" = { values = [2.08e-5, 2.08e-3] }
    # [monte-carlo]  "plant.r2" = { low = 0.0, high = 0.02 }

Every point is a co-simulation through the FMUs (the FMU files are sent to the workers, which
run each point with :mod:`cosim.studies.sweep_points`),
classified ``converged``, ``bounded``, ``diverged`` or ``fallen`` (|q1| > pi/2, which ends the
run early). Results are appended to ``points.jsonl`` as they arrive, so a rerun skips what is
done; a failing point is recorded with its error. The standard law does not use K or
theta_hat(0), so its runs are shared by all points that differ only in those.
"""
import contextlib
import hashlib
import itertools
import json
import logging
import os
import re
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

from cosim import scenarios, systems
from cosim.core.results import _atomic_write, write_json
from cosim.fmus.build import default_dir, default_fmus, ensure_fmus
from cosim.running import parts as run_parts
from cosim.running.runner import Progress, children_ignore_sigint
from cosim.studies import sweep_maps
from cosim.studies.sweep_points import CLASSES, evaluate_batch

SWEEP_DIR = Path(__file__).resolve().parent.parent / "sweeps"


class SweepError(ValueError):
    """A sweep spec that cannot be read; the message names the culprit."""


# -- spec ----------------------------------------------------------------------------------
def load_spec(name_or_path, fmu_dir=None, runtime="python"):
    """A shipped spec by name or a TOML file by path, checked; returns a dict.

    The swept parameters are checked against the FMUs in ``fmu_dir`` (built there when
    missing or stale; default: the default build directory)."""
    path = Path(name_or_path)
    if not path.exists():
        shipped = SWEEP_DIR / f"{name_or_path}.toml"
        if not shipped.exists():
            known = ", ".join(sorted(p.stem for p in SWEEP_DIR.glob("*.toml")))
            raise SweepError(f"unknown sweep spec {name_or_path!r} (shipped: {known})")
        path = shipped
    try:
        spec = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise SweepError(f"malformed sweep spec {path}: {err}") from None
    spec.setdefault("name", path.stem)
    mode = spec.get("mode", "grid")
    if mode not in ("grid", "monte-carlo"):
        raise SweepError(f"{path}: mode must be 'grid' or 'monte-carlo', not {mode!r}")
    axes = spec.get(mode)
    if not axes:
        raise SweepError(f"{path}: a [{mode}] table with at least one parameter is needed")
    try:
        base = scenarios.load(spec.get("base", "sim1"))
    except scenarios.ScenarioError as err:
        raise SweepError(f"{path}: base scenario: {err}") from None
    loop = base.loop
    fmus = (ensure_fmus(fmu_dir, loop=loop, runtime=runtime) if fmu_dir is not None
            else default_fmus(loop))
    for key in axes:
        try:
            loop.check_name(key, fmus)
        except systems.LoopError as err:
            raise SweepError(f"{path}: sweep parameter {key!r}: {err}") from None
    runs = spec.get("runs", list(base.runs))
    if not runs or set(runs) - set(loop.runs):
        raise SweepError(f"{path}: runs must list {' and/or '.join(map(repr, loop.runs))}")
    spec.update(mode=mode, runs=list(runs), base_scenario=base, source=str(path),
                labels={key: axis_label(loop, key, fmus) for key in axes})
    return spec


def axis_label(loop, key, fmus):
    """``r2 [N m s/rad]``: a swept parameter's name and unit (the FMU's declared unit; an
    uncertainty's, that of the estimate it is), the name alone when no unit is known."""
    table, _, name = key.partition(".")
    unit = ""
    if table == "uncertainty":
        codes = {target: code for code, target in (loop.estimate or (None, {}))[1].items()}
        label = run_parts.models(loop).estimate_labels.get(codes.get(key), "")
        found = re.search(r"\[(.+)\]$", label)
        unit = found.group(1) if found else ""
    else:
        var = loop.interface(fmus).get(table, {}).get(name)
        unit = var.unit.replace(".", " ") if var is not None and var.unit else ""
    return f"{name} [{unit}]" if unit else name


def _axis_values(key, axis):
    if "values" in axis:
        return [float(v) for v in axis["values"]]
    if {"start", "stop", "num"} <= set(axis):
        return [float(v) for v in np.linspace(axis["start"], axis["stop"], int(axis["num"]))]
    raise SweepError(f"grid axis {key!r} needs values = [...] or start, stop, num")


def points(spec):
    """The list of ``{parameter: value}`` points of a spec."""
    axes = spec[spec["mode"]]
    if spec["mode"] == "grid":
        keys = list(axes)
        grids = [_axis_values(k, axes[k]) for k in keys]
        return [dict(zip(keys, combo)) for combo in itertools.product(*grids)]
    rng = np.random.default_rng(int(spec.get("seed", 0)))
    n = int(spec.get("samples", 20))
    for key, axis in axes.items():
        if not {"low", "high"} <= set(axis):
            raise SweepError(f"monte-carlo parameter {key!r} needs low and high")
    return [{k: float(rng.uniform(a["low"], a["high"])) for k, a in axes.items()}
            for _ in range(n)]


def task_key(run, point, stop, step, loop=None, settle=None):
    """Identity of one simulation; a run ignores the parameters its closed loop declares
    unused for it (the standard IDA-PBC run does not use K or theta_hat(0)); ``settle``
    (:func:`~cosim.studies.sweep_points.evaluate`'s settling event), when given, is part of it."""
    unused = (loop or systems.get()).unused.get(run, ())
    relevant = {k: v for k, v in sorted(point.items()) if k not in unused}
    text = json.dumps([run, relevant, stop, step] + ([settle] if settle else []),
                      sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


#: Simulations per dask task at most: enough to make the scheduler's per-task cost
#: negligible against 10-ms runs, few enough that a lost worker loses little.
BATCH = 50


def batch_size(tasks, workers):
    """Simulations per dask task: about eight tasks per worker, 1 to :data:`BATCH`."""
    return max(1, min(BATCH, tasks // (8 * max(1, workers))))


# -- driver --------------------------------------------------------------------------------
def _client(scheduler, workers):
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler), None
    n = workers or os.cpu_count() or 1
    # Ctrl-C reaches the driver alone, which closes the cluster; the workers inherit SIGINT
    # ignored and log errors only (not the CancelledError warnings of tasks cut by the close)
    level, os.environ["DASK_LOGGING__DISTRIBUTED"] = \
        os.environ.get("DASK_LOGGING__DISTRIBUTED"), "error"
    try:
        with children_ignore_sigint():
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=":0")  # no clash with any cluster on 8787
    finally:
        if level is None:
            del os.environ["DASK_LOGGING__DISTRIBUTED"]
        else:
            os.environ["DASK_LOGGING__DISTRIBUTED"] = level
    return Client(cluster), cluster


def _close(local):
    """Close a LocalCluster of ours without its nannies' warnings (a worker still busy when
    the cluster closes, after Ctrl-C, is killed after a few seconds, and the nanny in this
    process logs that at WARNING): errors are still shown."""
    log = logging.getLogger("distributed")
    level = log.level
    log.setLevel(max(level, logging.ERROR))
    try:
        local.close()
    finally:
        log.setLevel(level)


@contextlib.contextmanager
def cluster(scheduler=None, workers=None):
    """A ``dask.distributed.Client`` for several sweeps in a row (one cluster start-up):
    ``scheduler``'s, or a LocalCluster of ``workers`` processes closed at the end."""
    client, local = _client(scheduler, workers)
    try:
        yield client
    finally:
        client.close()
        if local is not None:
            _close(local)


def read_done(path):
    """Rows already computed (``points.jsonl``), by key."""
    done = {}
    if Path(path).exists():
        for line in Path(path).read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue                    # a line cut by a crash
            if isinstance(row, dict) and "key" in row:
                done[row["key"]] = row
    return done


def _open_log(path):
    """``points.jsonl`` opened for appending; a last line cut by a crash is ended first, so
    the next row starts on a line of its own (``read_done`` skips the cut one)."""
    path = Path(path)
    f = open(path, "a")
    if path.exists() and path.stat().st_size:
        with open(path, "rb") as r:
            r.seek(-1, os.SEEK_END)
            if r.read(1) != b"\n":
                f.write("\n")
    return f


def _failed_row(task, err):
    """The row of a task whose future raised on the driver instead of returning a row:
    ``KilledWorker`` (its worker died more than ``distributed.scheduler.allowed-failures``
    times while running it), lost scattered FMUs, a cancelled future..."""
    return {"key": task["key"], "run": task["run"], **task["point"], "class": "error",
            "error": f"{type(err).__name__}: {err}", "seconds": None}


def run_sweep(spec_name, out_dir=None, scheduler=None, workers=None, fmu_dir=None,
              show_progress=True, stream=None, client=None, on_row=None, runtime="python",
              settle=None):
    """Run a sweep; returns a summary dict (points, tasks computed, points per second).

    ``runtime``: the FMUs the workers run, python (pythonfmu) or native (C), built into
    ``fmu_dir`` (default: dist/fmu or dist/native) when missing or stale.

    A worker lost in the middle is survived: dask reruns its tasks elsewhere; a task whose
    workers keep dying becomes an ``error`` row; each key is written to ``points.jsonl`` once.
    ``summary["workers"]`` is the number of workers at the end of the sweep, or ``None`` when
    every point was already done and no cluster was contacted.

    Hooks (for embedding and tests): ``client``, an existing ``dask.distributed.Client`` to
    use instead of starting one (``scheduler`` and ``workers`` are then ignored; the client is
    left open); ``on_row(row)``, called in the driver after each row is written to the log;
    ``settle``, the settling event of every adaptive run
    (:func:`~cosim.studies.sweep_points.settle_event`).
    """
    stream = stream or sys.stderr
    fmu_dir = default_dir(2, runtime) if fmu_dir is None else fmu_dir
    spec = load_spec(spec_name, fmu_dir, runtime)
    out = Path(out_dir or Path("results") / "sweeps" / spec["name"])
    out.mkdir(parents=True, exist_ok=True)
    stop = float(spec.get("stop", spec["base_scenario"].stop))
    step = float(spec.get("step", spec["base_scenario"].step))
    pts = points(spec)
    tasks = _tasks(spec, pts, stop, step, settle)
    log = out / "points.jsonl"
    done = read_done(log)
    todo = [t for t in tasks if t["key"] not in done]
    fmus = ensure_fmus(fmu_dir, loop=spec["base_scenario"].loop, runtime=runtime)
    blobs = {name: Path(p).read_bytes() for name, p in fmus.items()}
    t0 = time.perf_counter()
    n_workers = None                        # no cluster needed: nothing left to compute
    if todo:
        # the client given (left open), else a cluster of this sweep's own, closed at the end
        scope = (contextlib.nullcontext(client) if client is not None
                 else cluster(scheduler, workers))
        with scope as client:
            bar = (Progress(f"sweep {spec['name']}", stream, unit="simulations")
                   if show_progress else None)
            _compute(client, todo, blobs, log, done, on_row, bar)
            n_workers = len(client.scheduler_info()["workers"])
    elapsed = time.perf_counter() - t0
    table = _table(spec, pts, done, stop, step, settle)
    _write_table(out / "results.csv", table, spec)
    figures = sweep_maps.maps(spec, table, out, CLASSES)
    summary = {"spec": spec["name"], "points": len(pts), "tasks": len(tasks),
               "computed": len(todo), "skipped": len(tasks) - len(todo), "workers": n_workers,
               "seconds": round(elapsed, 3),
               "tasks_per_second": round(len(todo) / elapsed, 3) if todo else None,
               "classes": {run: {c: sum(1 for r in table if r["run"] == run and r["class"] == c)
                                 for c in CLASSES} for run in spec["runs"]},
               "figures": [str(f) for f in figures], "dir": str(out)}

    write_json(out / "summary.json", summary)
    return summary


def _tasks(spec, pts, stop, step, settle):
    """The simulations of a sweep, one per distinct key (:func:`task_key`): every run of
    every point, the settling event ``settle`` on the adaptive runs."""
    tasks, seen = [], set()
    for p in pts:
        for run in spec["runs"]:
            event = settle if run == "adaptive" else None
            key = task_key(run, p, stop, step, spec["base_scenario"].loop, event)
            if key not in seen:
                seen.add(key)
                tasks.append({"key": key, "run": run, "point": p, "stop": stop, "step": step,
                              "scenario": spec["base_scenario"], "settle": event})
    return tasks


def _compute(client, todo, blobs, log, done, on_row, bar):
    """Run the tasks ``todo`` on ``client`` in batches, appending each row to the file
    ``log`` (once per key) and to ``done`` as it arrives; a batch that fails (its workers
    keep dying) becomes error rows."""
    from dask.distributed import as_completed

    # one future for the dict (a dict would be scattered under its own keys, which the next
    # sweep on the same client would clash with)
    blob_future = client.scatter([blobs], broadcast=True, hash=False)[0]
    size = batch_size(len(todo), len(client.scheduler_info()["workers"]))
    batches = [todo[i:i + size] for i in range(0, len(todo), size)]
    futures = client.map(evaluate_batch, batches, blobs=blob_future, pure=False)
    batch_of = {fut.key: b for fut, b in zip(futures, batches)}
    # as_completed drops each future it yields; with our list gone, a row once read is
    # released on the workers, so a worker lost later has nothing to recompute
    pending = as_completed(futures)
    del futures
    written = set()
    with _open_log(log) as f:
        for fut in pending:
            try:
                rows = fut.result()
            except Exception as err:    # KilledWorker & co.: rows, not a crash
                rows = [_failed_row(t, err) for t in batch_of[fut.key]]
            del fut
            for row in rows:
                if row["key"] in written:   # never twice in points.jsonl
                    continue
                written.add(row["key"])
                f.write(json.dumps(row) + "\n")
                done[row["key"]] = row
                if on_row is not None:
                    on_row(row)
            f.flush()
            if bar is not None:
                bar(len(written), len(todo))


def _table(spec, pts, done, stop, step, settle=None):
    rows = []
    for p in pts:
        for run in spec["runs"]:
            event = settle if run == "adaptive" else None
            r = dict(done[task_key(run, p, stop, step, spec["base_scenario"].loop, event)])
            r.update(p)
            r["run"] = run
            rows.append(r)
    return rows


def _write_table(path, rows, spec):

    params = list(spec[spec["mode"]])
    cols = ["run"] + params + ["class", "settling_time", "overshoot", "peak_u", "iae_q1",
                               "final_theta_hat", "ultimate_bound_q1", "final_q2", "fallen_at",
                               "seconds", "error"]

    def fmt(v):
        if v is None:
            return ""
        if isinstance(v, float):
            return f"{v:.10g}"
        text = str(v)
        return '"' + text.replace('"', "'") + '"' if ("," in text or '"' in text) else text

    def write(f):
        f.write(",".join(cols) + "\n")
        for r in rows:
            f.write(",".join(fmt(r.get(c)) for c in cols) + "\n")

    _atomic_write(path, write)

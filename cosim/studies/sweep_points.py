"""One point of a sweep, as a dask worker runs it: the scenario at the point, the settling
event that may end its run, the run through the FMUs, its metrics and its class.

:mod:`cosim.studies.sweep` sends the tasks (:func:`evaluate_batch`) and the FMU files.
"""
import hashlib
import math
import os
import tempfile
import time
from dataclasses import fields as dataclass_fields
from dataclasses import replace
from pathlib import Path

from cosim.core import metrics
from cosim.running import parts as run_parts
from cosim.running.runner import simulate

#: The classes of a run, in the maps' order.
CLASSES = ("converged", "bounded", "diverged", "fallen", "error")
#: A run whose last-10 % swing exceeds its mid-run swing by this factor is diverging.
GROWTH = 1.2


def at_point(scenario, overrides):
    """A copy of ``scenario`` with ``{"plant.r2": v, "uncertainty.D11": v, ...}`` applied
    (names are checked when the closed loop takes the scenario's parameters)."""
    tables = {comp: dict(values) for comp, values in scenario.parameters.items()}
    uncertainty = dict(scenario.uncertainty)
    for key, value in overrides.items():
        table, _, name = key.partition(".")
        (uncertainty if table == "uncertainty" else tables.setdefault(table, {}))[name] = value
    return replace(scenario, parameters=tables, uncertainty=uncertainty)


_WORKER_FMUS = {}


def _worker_fmus(blobs):
    """Write the FMU bytes once per worker process; returns ``{name: path}``."""
    digest = hashlib.sha1(b"".join(blobs[n] for n in sorted(blobs))).hexdigest()[:12]
    if digest not in _WORKER_FMUS:
        root = Path(tempfile.gettempdir()) / f"idapbc-fmu-{os.getpid()}-{digest}"
        root.mkdir(parents=True, exist_ok=True)
        paths = {}
        for name, data in blobs.items():
            p = root / f"{name}.fmu"
            if not p.exists():
                tmp = p.with_suffix(".tmp")
                tmp.write_bytes(data)
                tmp.replace(p)
            paths[name] = p
        _WORKER_FMUS[digest] = paths
    return _WORKER_FMUS[digest]


def classify(m):
    """converged / bounded / diverged / fallen from the run's metrics.

    fallen: |q1| > pi/2 (the run ended there); converged: the metrics' verdict, or a run
    ended by its settling event (``status = "settled"``, :func:`settle_event`); diverged:
    non-finite or a swing still growing at the end (``tail_growth > GROWTH``); else bounded.
    """
    if m.get("status") == "error":
        return "error"
    if m.get("status") == "settled":
        return "converged"
    if m.get("fallen_at") is not None:
        return "fallen"
    if m["verdict"] == "converged":
        return "converged"
    growth = m.get("tail_growth")
    if not math.isfinite(m["max_abs_q1"]) or (growth is not None and growth > GROWTH):
        return "diverged"               # the swing still grows at the end of the run
    return "bounded"


def settle_event(settle, point, stop, step):
    """The :class:`~cosim.core.master.Settle` of a point of a run of ``stop`` [s] at ``step``
    [s], or None.

    ``settle``: ``{"component", "hd", "theta_hat", "hd_min", "theta", "K", "w_level",
    "theta_low", "theta_high", "q1_key", "q1_eq", "s_ref", "b_ref"}``. The state-part level
    is ``s_ref (b / b_ref)^2``, ``b`` the settling band of the point's start (``metrics.BAND
    |q1(0) - q1*|``, 1e-4 rad at ``q1(0) = q1*``) and ``s_ref`` the lowest ``Hd - Hd_min`` at
    ``|q1 - q1*| = b_ref``:
    for ``b <= b_ref`` and a well whose ``(Hd - Hd_min) / dq1^2`` falls with ``dq1`` (the
    IWIP's ``-a (1 - cos q1)``) it is below the lowest ``Hd - Hd_min`` on the band's edge.
    The event may end the run only before the last ``metrics.TAIL`` of it (the window of its
    ultimate bound, which then lies wholly after the event).
    """
    if not settle:
        return None
    from cosim.core.master import Settle

    q10 = point.get(settle["q1_key"], settle["q1_eq"]) - settle["q1_eq"]
    b = metrics.BAND * abs(q10) if q10 != 0 else 1e-4
    fields = {f.name: settle[f.name] for f in dataclass_fields(Settle)
              if f.name not in ("s_level", "until")}
    n = int(round(stop / step))
    return Settle(**fields, s_level=settle["s_ref"] * (b / settle["b_ref"]) ** 2,
                  until=int((1.0 - metrics.TAIL) * n) * step)


def evaluate(task, blobs):
    """Run one point on a worker; never raises (errors are recorded). ``task["settle"]``
    (optional): the settling event of :func:`settle_event`, which ends a run early."""

    t0 = time.perf_counter()
    row = {"key": task["key"], "run": task["run"], **task["point"]}
    try:
        s = at_point(task["scenario"], task["point"])
        s = replace(s, stop=task["stop"], step=task["step"])
        fmus = _worker_fmus(blobs)
        data, res = simulate(s, task["run"], fmus,
                             settle_when=settle_event(task.get("settle"), task["point"],
                                                      s.stop, s.step))
        m = metrics.compute(data, s.loop.true_theta(s, fmus), res.status,
                            run_parts.models(s.loop).target)
        row.update({k: m[k] for k in ("settling_time", "overshoot", "peak_u", "iae_q1",
                                      "final_theta_hat", "ultimate_bound_q1", "final_q2",
                                      "fallen_at", "tail_growth")})
        row["class"] = classify(m)
        row["error"] = res.message if res.status == "error" else ""
        if res.status == "settled":
            row["settled_at"] = float(data["time"][-1])
    except Exception as err:            # a failing point is data, not the end of the sweep
        row.update({"class": "error", "error": f"{type(err).__name__}: {err}"})
    row["seconds"] = time.perf_counter() - t0
    return row


def evaluate_batch(tasks, blobs):
    """:func:`evaluate` of each task, one after the other in this worker (whose native FMUs
    stay instantiated from run to run); the rows in order."""
    return [evaluate(task, blobs) for task in tasks]

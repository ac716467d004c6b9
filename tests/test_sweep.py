"""Sweeps on a dask LocalCluster: classification on points the scenario tests establish,
rerun skipping, errors recorded, shipped specs valid, a worker killed mid-sweep survived."""
import json
import math
import os
import signal
import time

import dask
import pytest

from cosim.studies import sweep, sweep_points


@pytest.fixture(scope="module")
def small(tmp_path_factory, fmus):
    """sim3 horizon, r2 in {0.0012, 0.02}, thesis K: through a 2-process LocalCluster."""
    spec = tmp_path_factory.mktemp("spec") / "small.toml"
    spec.write_text('name = "small"\nbase = "sim3"\nstop = 60.0\n'
                    '[grid]\n"plant.r2" = { values = [0.0012, 0.02] }\n'
                    '"controller.K" = { values = [2.08e-5] }\n')
    out = tmp_path_factory.mktemp("sweep")
    summary = sweep.run_sweep(spec, out, workers=2, fmu_dir=fmus["IWIPPlant"].parent,
                              show_progress=False)
    return spec, out, summary


def _rows(out):
    return [json.loads(line) for line in (out / "points.jsonl").read_text().splitlines()]


def test_classes_match_scenario_outcomes(small):
    """sim3 (r2 = 0.0012): both converge; sim5 (r2 = 0.02): both fall (test_scenarios)."""
    _, out, summary = small
    assert summary["workers"] == 2 and summary["computed"] == 4
    cls = {(r["run"], r["plant.r2"]): r["class"] for r in _rows(out)}
    assert cls == {("standard", 0.0012): "converged", ("adaptive", 0.0012): "converged",
                   ("standard", 0.02): "fallen", ("adaptive", 0.02): "fallen"}
    fallen = [r for r in _rows(out) if r["class"] == "fallen"]
    assert all(r["fallen_at"] < 1.0 for r in fallen)          # the run ended early
    for name in ("results.csv", "map_standard.png", "map_adaptive.png", "map_difference.png"):
        assert (out / name).stat().st_size > 0


def test_rerun_skips_points_already_computed(small, fmus):
    spec, out, _ = small
    again = sweep.run_sweep(spec, out, workers=1, fmu_dir=fmus["IWIPPlant"].parent,
                            show_progress=False)
    assert again["computed"] == 0 and again["skipped"] == 4
    assert again["workers"] is None             # no cluster was started, not "0 workers"
    assert again["classes"] == small[2]["classes"]


def test_standard_runs_are_shared_across_K():
    p1 = {"plant.r2": 0.001, "controller.K": 1.0}
    p2 = {"plant.r2": 0.001, "controller.K": 2.0}
    assert sweep.task_key("standard", p1, 60, 1e-3) == sweep.task_key("standard", p2, 60, 1e-3)
    assert sweep.task_key("adaptive", p1, 60, 1e-3) != sweep.task_key("adaptive", p2, 60, 1e-3)


def test_a_failing_point_is_recorded_not_fatal(fmus):
    spec = sweep.load_spec("r2_K")
    task = {"key": "x", "run": "adaptive", "point": {"plant.r2": -1.0}, "stop": 1.0,
            "step": 1e-3, "scenario": spec["base_scenario"]}
    blobs = {n: p.read_bytes() for n, p in fmus.items()}
    row = sweep_points.evaluate(task, blobs)
    assert row["class"] == "error" and "r2" in row["error"]


@pytest.mark.parametrize("name", ["r2_K", "D11_K", "A_K", "mc_friction", "fj_A_K", "rw_r2_K"])
def test_shipped_specs_load(name):
    """Each shipped spec gives the points its TOML says: the product of the grid axes'
    lengths (every combination once), or `samples` draws inside each Monte Carlo range."""
    import tomllib

    raw = tomllib.loads((sweep.SWEEP_DIR / f"{name}.toml").read_text())
    spec = sweep.load_spec(name)
    pts = sweep.points(spec)
    if raw.get("mode", "grid") == "grid":
        axes = raw["grid"]
        lengths = [len(a["values"]) if "values" in a else a["num"] for a in axes.values()]
        assert len(pts) == math.prod(lengths)
        assert len({tuple(sorted(p.items())) for p in pts}) == len(pts)
        for key, axis in axes.items():
            if "values" in axis:
                assert sorted({p[key] for p in pts}) == sorted(axis["values"]), key
    else:
        assert len(pts) == raw["samples"]
        for key, axis in raw["monte-carlo"].items():
            assert all(axis["low"] <= p[key] <= axis["high"] for p in pts), key


def test_bad_spec_names_the_culprit(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('base = "sim3"\n[grid]\n"plant.friction" = { values = [1.0] }\n')
    with pytest.raises(sweep.SweepError, match="plant.friction"):
        sweep.load_spec(bad)
    with pytest.raises(sweep.SweepError, match="unknown sweep spec"):
        sweep.load_spec("nope")


def test_classify_separates_steady_and_growing_swings():
    base = {"status": "ok", "fallen_at": None, "verdict": "bounded", "max_abs_q1": 0.3}
    assert sweep_points.classify(dict(base, tail_growth=1.0)) == "bounded"     # sim2 standard
    assert sweep_points.classify(dict(base, tail_growth=1.5)) == "diverged"
    assert sweep_points.classify(dict(base, fallen_at=0.6, verdict="diverged")) == "fallen"
    assert sweep_points.classify(dict(base, verdict="converged", tail_growth=0.1)) == "converged"
    assert sweep_points.classify(dict(base, status="error")) == "error"


def test_a_cut_last_line_does_not_swallow_the_next_row(tmp_path):
    log = tmp_path / "points.jsonl"
    log.write_text('{"key": "a", "class": "converged"}\n{"key": "b", "cla')    # crash mid-write
    with sweep._open_log(log) as f:
        f.write(json.dumps({"key": "c", "class": "fallen"}) + "\n")
    assert set(sweep.read_done(log)) == {"a", "c"}


# -- a worker process killed in the middle of a sweep ------------------------------------------
def _kill_busy_worker(client, after_rows, killed):
    """An ``on_row`` hook: after the n-th row (n in ``after_rows``) SIGKILL the process of a
    worker that has tasks assigned, and wait until the scheduler has removed it."""
    rows = []

    def on_row(row):
        rows.append(row["key"])
        if len(rows) not in after_rows:
            return
        client.wait_for_workers(2, timeout=20)         # a killed one is back by now
        pids = client.run(os.getpid)
        deadline = time.monotonic() + 20
        while not (busy := [w for w, keys in client.processing().items()
                            if keys and w in pids]):
            assert time.monotonic() < deadline, "no worker has a task to lose"
            time.sleep(0.01)
        victim = busy[0]
        before = len(client.scheduler_info()["workers"])
        os.kill(pids[victim], signal.SIGKILL)
        while victim in client.scheduler_info()["workers"]:
            assert time.monotonic() < deadline, "the scheduler did not notice the kill"
            time.sleep(0.01)
        killed.append({"worker": victim, "pid": pids[victim], "after_row": len(rows),
                       "workers_before": before,
                       "workers_after": len(client.scheduler_info()["workers"])})
    return on_row


def _lost_tasks(dask_scheduler):
    """On the scheduler: per removed worker, the tasks it was processing, and how many times
    each of those was sent to a worker (its story); plain data for the client."""
    out = []
    for _, ev in dask_scheduler.get_events("all"):
        if isinstance(ev, dict) and ev.get("action") == "remove-worker":
            keys = sorted(str(k) for k in ev["processing-tasks"])
            runs = {k: sum(1 for t in dask_scheduler.story(k) if t[2] == "processing")
                    for k in keys}
            out.append({"worker": ev["worker"], "expected": ev["expected"], "runs": runs})
    return out


def _killed_sweep(spec, out, fmus, after_rows, allowed_failures=3):
    """``run_sweep`` on a 2-process LocalCluster of its own, killing a worker after the given
    rows; returns the summary, the kills, the scheduler's removals and the final pids."""
    from dask.distributed import Client, LocalCluster

    killed = []
    with dask.config.set({"distributed.scheduler.allowed-failures": allowed_failures}), \
            LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                         dashboard_address=None) as cluster, Client(cluster) as client:
        summary = sweep.run_sweep(spec, out, client=client, fmu_dir=fmus["IWIPPlant"].parent,
                                  show_progress=False,
                                  on_row=_kill_busy_worker(client, after_rows, killed))
        removals = client.run_on_scheduler(_lost_tasks)
        client.wait_for_workers(2, timeout=30)             # the nannies restarted them
        after = set(client.run(os.getpid).values())
    assert len(after) == 2
    for k in killed:                                       # really gone, really replaced
        assert k["pid"] not in after
        with pytest.raises(ProcessLookupError):
            os.kill(k["pid"], 0)
        assert k["workers_before"] == 2 and k["workers_after"] == 1
    assert [r["worker"] for r in removals] == [k["worker"] for k in killed]
    assert all(not r["expected"] and r["runs"] for r in removals)  # lost work in flight
    return summary, killed, removals


def _assert_log_complete(out, summary):
    keys = [r["key"] for r in _rows(out)]
    assert len(keys) == len(set(keys)) == summary["tasks"]         # none twice, none missing


def test_a_killed_worker_loses_no_point(small, fmus, tmp_path):
    """SIGKILL one of two worker processes after the first row: its tasks are rerun on the
    other worker, every key is logged once, the classes are those of the undisturbed run."""
    spec, _, undisturbed = small
    summary, killed, removals = _killed_sweep(spec, tmp_path, fmus, after_rows={1})
    assert len(killed) == 1 and killed[0]["after_row"] < summary["tasks"]
    assert all(n >= 2 for n in removals[0]["runs"].values())    # rerun after the kill
    _assert_log_complete(tmp_path, summary)
    assert summary["computed"] == 4 and summary["classes"] == undisturbed["classes"]
    assert "error" not in {r["class"] for r in _rows(tmp_path)}


def test_a_task_whose_workers_keep_dying_is_an_error_row(small, fmus, tmp_path):
    """allowed-failures = 0: the tasks lost with the killed worker fail with KilledWorker;
    the sweep still completes, with those recorded as error rows and the rest as usual."""
    spec, small_out, _ = small
    summary, _, removals = _killed_sweep(spec, tmp_path, fmus, after_rows={1},
                                         allowed_failures=0)
    _assert_log_complete(tmp_path, summary)
    rows = _rows(tmp_path)
    errors = [r for r in rows if r["class"] == "error"]
    assert len(errors) == len(removals[0]["runs"]) >= 1
    assert all(r["error"].startswith("KilledWorker") and r["seconds"] is None for r in errors)
    reference = {r["key"]: r["class"] for r in _rows(small_out)}
    assert all(r["class"] == reference[r["key"]] for r in rows if r["class"] != "error")
    assert sum(n["error"] for n in summary["classes"].values()) == len(errors)
    again = sweep.run_sweep(spec, tmp_path, fmu_dir=fmus["IWIPPlant"].parent,
                            show_progress=False)
    assert again["computed"] == 0 and again["workers"] is None    # error rows are results


@pytest.mark.slow
def test_two_workers_killed_in_a_larger_sweep(fmus, tmp_path):
    """3 x 2 grid on sim3 (9 simulations), a worker killed after rows 1 and 4: the same
    classes as an undisturbed run of the same spec, each key once in points.jsonl."""
    spec = tmp_path / "grid.toml"
    spec.write_text('name = "grid"\nbase = "sim3"\nstop = 60.0\n'
                    '[grid]\n"plant.r2" = { values = [0.0012, 0.005, 0.02] }\n'
                    '"controller.K" = { values = [2.08e-5, 2.08e-3] }\n')
    undisturbed = sweep.run_sweep(spec, tmp_path / "ref", workers=2,
                                  fmu_dir=fmus["IWIPPlant"].parent, show_progress=False)
    summary, killed, removals = _killed_sweep(spec, tmp_path / "killed", fmus,
                                              after_rows={1, 4})
    assert len(killed) == 2 and summary["tasks"] == 9
    assert all(n >= 2 for r in removals for n in r["runs"].values())   # rerun after a kill
    _assert_log_complete(tmp_path / "killed", summary)
    assert summary["classes"] == undisturbed["classes"]
    ref = {r["key"]: r["class"] for r in _rows(tmp_path / "ref")}
    assert {r["key"]: r["class"] for r in _rows(tmp_path / "killed")} == ref


def test_a_spec_is_checked_against_the_fmus_in_the_given_folder(tmp_path, monkeypatch):
    """The swept names are checked against the FMUs of ``fmu_dir``: nothing is built into
    the default folder (``dist/fmu`` below the working directory) when another is given."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    spec = sweep.load_spec("r2_K", fmu_dir=tmp_path / "fmu")
    assert spec["name"] == "r2_K"
    assert sorted(p.name for p in (tmp_path / "fmu").glob("*.fmu")) == ["AdaptiveIDAPBC.fmu",
                                                                       "IWIPPlant.fmu"]
    assert not (work / "dist").exists()


def test_tasks_are_batched_about_eight_per_worker():
    """Simulations per dask task: one for small sweeps (each kill test's lost work is one
    simulation), about eight tasks per worker for large ones, at most sweep.BATCH."""
    assert [sweep.batch_size(n, 2) for n in (1, 4, 15, 16, 48, 800, 2200, 10 ** 5)] == \
        [1, 1, 1, 1, 3, 50, 50, 50]
    assert sweep.batch_size(400, 0) == 50 and sweep.batch_size(64, 8) == 1


def test_a_batch_gives_each_tasks_own_row(fmus):
    """evaluate_batch: the rows of evaluate, task by task, in order (a failing task is its
    own error row, the others are unaffected)."""
    spec = sweep.load_spec("r2_K", fmus["IWIPPlant"].parent)
    blobs = {name: p.read_bytes() for name, p in fmus.items()}
    base = {"run": "adaptive", "stop": 0.5, "step": 1e-3, "scenario": spec["base_scenario"]}
    tasks = [dict(base, key=str(i), point={"plant.r2": r2, "controller.K": 2.08e-5})
             for i, r2 in enumerate((0.0, 1e5, 0.02))]
    rows = sweep_points.evaluate_batch(tasks, blobs)
    alone = [sweep_points.evaluate(t, blobs) for t in tasks]
    strip = lambda r: {k: v for k, v in r.items() if k != "seconds"}     # noqa: E731
    assert [strip(r) for r in rows] == [strip(r) for r in alone]
    assert [r["class"] for r in rows][1] == "error" and rows[0]["class"] != "error"

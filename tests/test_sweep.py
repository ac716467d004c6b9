"""Sweeps on a dask LocalCluster: classification on points the scenario tests establish,
rerun skipping, errors recorded, shipped specs valid."""
import json

import pytest

from cosim import sweep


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
    row = sweep.evaluate(task, blobs)
    assert row["class"] == "error" and "r2" in row["error"]


@pytest.mark.parametrize("name", ["r2_K", "D11_K", "A_K", "mc_friction"])
def test_shipped_specs_load(name):
    spec = sweep.load_spec(name)
    assert len(sweep.points(spec)) >= 18


def test_bad_spec_names_the_culprit(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('base = "sim3"\n[grid]\n"plant.friction" = { values = [1.0] }\n')
    with pytest.raises(sweep.SweepError, match="plant.friction"):
        sweep.load_spec(bad)
    with pytest.raises(sweep.SweepError, match="unknown sweep spec"):
        sweep.load_spec("nope")


def test_classify_separates_steady_and_growing_swings():
    base = {"status": "ok", "fallen_at": None, "verdict": "bounded", "max_abs_q1": 0.3}
    assert sweep.classify(dict(base, tail_growth=1.0)) == "bounded"     # sim2 standard
    assert sweep.classify(dict(base, tail_growth=1.5)) == "diverged"
    assert sweep.classify(dict(base, fallen_at=0.6, verdict="diverged")) == "fallen"
    assert sweep.classify(dict(base, verdict="converged", tail_growth=0.1)) == "converged"
    assert sweep.classify(dict(base, status="error")) == "error"

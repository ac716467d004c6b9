"""The benchmark command runs and its results are consistent (no wall-clock thresholds)."""
import json

import numpy as np

from cosim import bench, cli


def test_benchmark_runs_and_cosimulation_equals_direct_loop(fmus, fmus3, tmp_path):
    fmu_dir = fmus["IWIPPlant"].parent
    res = bench.run_benchmark(fmu_dir, stop=0.5, repeat=1, log=lambda *a: None,
                              fmu3_dir=fmus3["IWIPPlant"].parent)
    assert res["steps"] == 500
    for key in ("a_floor", "b_direct", "c_cosim", "c3_cosim_fmi3", "d_scipy"):
        row = res["rows"][key]
        assert row["seconds"] > 0
        np.testing.assert_allclose(row["us_per_step"], row["seconds"] / 500 * 1e6)
    np.testing.assert_allclose(res["ratio_c_over_a"],
                               res["rows"]["c_cosim"]["seconds"] / res["rows"]["a_floor"]["seconds"])
    # the co-simulation computes exactly what the direct loop computes (measured 4e-15)
    assert res["cosim_vs_direct_max_relative_difference"] < 1e-12
    assert res["fmi3_vs_fmi2_max_abs_difference"] == 0.0          # same logic, same floats


def test_accuracy_study_is_first_order(fmus):
    """Zero-order hold of u: the error against the continuous loop halves with h."""
    study = bench.accuracy_study(fmus["IWIPPlant"].parent, names=("sim2",), steps=(2e-3, 1e-3),
                                 stop=3.0, log=lambda *a: None)
    rows = study["sim2"]
    assert 0.9 < rows["order_q1"] < 1.1
    assert rows["q1"][1] < rows["q1"][0]


def test_bench_cli_writes_json(fmus, tmp_path):
    out = tmp_path / "bench"
    code = cli.main(["bench", "--out", str(out), "--stop", "0.2", "--repeat", "1",
                     "--no-accuracy", "--fmu-dir", str(fmus["IWIPPlant"].parent)])
    assert code == 0
    data = json.loads((out / "bench.json").read_text())
    assert data["steps"] == 200 and "ratio_c_over_b" in data

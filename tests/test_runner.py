"""Scenario runs: result files every output interval, metrics from every step, sizes bounded,
a horizon too long to record refused with one line, figures drawn from an envelope."""
import json

import numpy as np
import pytest
from fmpy.util import read_csv

from cosim import cli
from cosim.core import metrics
from cosim.running import plots
from cosim import scenarios
from cosim.core.master import MasterError
from cosim.core.results import sample
from cosim.running.runner import DEFAULT_ROWS, output_stride, simulate


@pytest.fixture(scope="module")
def fmu_dir(fmus):
    return str(fmus["IWIPPlant"].parent)


def test_files_hold_every_output_interval_and_metrics_every_step(tmp_path, fmus, fmu_dir):
    """--output-interval 0.01 at h = 1 ms: 201 rows equal to the full-rate run's rows at
    t = 0, 0.01, ..., 2; metrics.json equals the metrics of the full-rate run, which differ
    from those of the sampled rows (measured IAE of q1: 0.133989 against 0.133992 rad.s), and
    names the signals' units."""
    assert cli.main(["run", "sim2", "--stop", "2", "--output-interval", "0.01", "--out",
                     str(tmp_path), "--fmu-dir", fmu_dir]) == 0
    s = scenarios.load("sim2")
    summary = json.loads((tmp_path / "sim2" / "metrics.json").read_text())
    assert summary["output_interval"] == pytest.approx(0.01)
    # the units of the recorded signals, as the IWIP's FMUs declare them (design.md section 6)
    assert {k: summary["units"][k] for k in ("q1", "q2", "p1", "u", "Hd")} == {
        "q1": "rad", "q2": "rad", "p1": "kg.m2/s", "u": "N.m", "Hd": "J"}
    for run in ("standard", "adaptive"):
        rows = read_csv(str(tmp_path / "sim2" / f"{run}.csv"))
        full, _ = simulate(s, run, fmus, stop=2.0)
        assert len(rows) == 201 and len(full) == 2001
        np.testing.assert_allclose(rows["time"], np.arange(201) * 0.01, atol=1e-12)
        for name in ("q1", "q2", "p1", "p2", "u", "theta_hat"):
            np.testing.assert_array_equal(rows[name], full[name][::10], err_msg=name)
        want = metrics.compute(full, s.loop.true_theta(s, fmus))
        coarse = metrics.compute(full[::10], s.loop.true_theta(s, fmus))
        for key in ("iae_q1", "int_u2", "peak_u", "final_theta_hat"):
            assert summary["runs"][run][key] == want[key], key
        assert summary["runs"][run]["iae_q1"] != coarse["iae_q1"]


def test_default_output_interval_keeps_long_horizons_small(tmp_path, fmu_dir):
    """About DEFAULT_ROWS rows whatever the horizon: sim7's 400 s at 1 ms get one row per
    40 ms. A run's CSV at that row count, measured on sim1 (20 s, stride 2), is 3.5 MB
    (about 350 bytes a row at 17 digits), so sim7 writes about 2 x 3.5 MB + figures, where it
    wrote 2 x 260 MB at every step."""
    assert output_stride(1e-3, 5.0) == 1
    assert output_stride(1e-3, 60.0) == 6
    assert output_stride(1e-3, 400.0) == 40
    assert cli.main(["run", "sim1", "--out", str(tmp_path), "--fmu-dir", fmu_dir]) == 0
    csv = tmp_path / "sim1" / "standard.csv"
    assert len(read_csv(str(csv))) == DEFAULT_ROWS + 1
    sim7_rows = 400.0 / (output_stride(1e-3, 400.0) * 1e-3) + 1
    total = sum(p.stat().st_size for p in (tmp_path / "sim1").iterdir())
    per_row = csv.stat().st_size / (DEFAULT_ROWS + 1)
    assert 2 * sim7_rows * per_row + total < 50e6


def test_output_interval_must_be_a_whole_number_of_steps(tmp_path, fmu_dir, capsys):
    with pytest.raises(MasterError, match="whole number"):
        output_stride(1e-3, 10.0, 0.0015)
    assert output_stride(1e-3, 10.0, 0.003) == 3
    code = cli.main(["run", "sim2", "--stop", "1", "--output-interval", "0.0015", "--out",
                     str(tmp_path), "--fmu-dir", fmu_dir])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "whole number" in err and len(err.splitlines()) == 1


def test_a_horizon_too_long_to_record_is_one_line(tmp_path, fmu_dir, capsys):
    """--stop 1e9 at 1 ms: 1e12 rows of 17 outputs (1.4e5 GB) are refused before any
    allocation, instead of a MemoryError traceback."""
    code = cli.main(["run", "sim1", "--stop", "1e9", "--out", str(tmp_path),
                     "--fmu-dir", fmu_dir])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "memory" in err and "GB" in err
    assert len(err.splitlines()) == 1 and "Traceback" not in err


def test_sample_keeps_the_last_row():
    data = np.zeros(11, dtype=[("time", float)])
    data["time"] = np.arange(11)
    assert list(sample(data, 3)["time"]) == [0, 3, 6, 9, 10]
    assert list(sample(data, 5)["time"]) == [0, 5, 10]
    assert sample(data, 1) is data


def test_envelope_keeps_every_bins_extremes_in_time_order():
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 10_007)
    y = np.sin(40 * t) + 0.3 * rng.standard_normal(t.size)
    te, ye = plots.envelope(t, y, bins=500)
    assert len(te) <= 2 * 500 + 10_007 % 500 + 1 and np.all(np.diff(te) > 0)
    size = t.size // 500
    for b in range(500):
        chunk = y[b * size:(b + 1) * size]
        assert chunk.max() in ye and chunk.min() in ye
    assert ye[0] == y[0] and ye[-1] == y[-1]
    short = np.arange(50.0)
    assert plots.envelope(short, short, bins=500)[1] is short


def test_figures_are_drawn_when_no_child_process_can_start(tmp_path, fmu_dir):
    """A script read from stdin cannot be imported by a spawned child: the figure is drawn
    in the process itself, and nothing is printed about a broken process pool."""
    import subprocess
    import sys

    script = ("from cosim import scenarios\nfrom cosim.running.runner import run_scenario\n"
              f"out = run_scenario(scenarios.load('sim1'), {str(tmp_path)!r}, "
              f"fmu_dir={fmu_dir!r}, stop=0.5, show_progress=False)\nprint(out['status'])\n")
    proc = subprocess.run([sys.executable, "-"], input=script, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr
    assert "Traceback" not in proc.stderr
    assert (tmp_path / "sim1" / "sim1.png").stat().st_size > 10000


class _Terminal:
    """A stream that says it is a terminal and keeps what is written."""

    def __init__(self):
        self.text = ""

    def isatty(self):
        return True

    def write(self, s):
        self.text += s

    def flush(self):
        pass


def test_progress_shows_done_total_rate_and_time_left_on_a_terminal_only():
    import io

    from cosim.running.runner import Progress

    quiet = io.StringIO()
    bar = Progress("sim7 adaptive", quiet)
    for k in range(0, 101, 10):
        bar(k, 100)
    assert quiet.getvalue() == ""                      # a log, a pipe, CI: nothing
    tty = _Terminal()
    bar = Progress("sim7 adaptive", tty, every=0.0)
    bar.t0 = 0.0
    assert bar.line(50, 200, now=10.0) == (
        "sim7 adaptive          [#######                       ] 50/200 steps, 5 steps/s, "
        "30 s left")
    assert bar.line(200, 200, now=130.0).endswith("200/200 steps, 1.54 steps/s, done in "
                                                  "2 min 10 s")
    bar(3, 10)
    bar(10, 10)
    assert tty.text.startswith("\rsim7 adaptive") and " 3/10 steps, " in tty.text
    assert tty.text.endswith("\x1b[K\n") and "10/10 steps" in tty.text


def test_a_sweep_shows_its_progress_on_a_terminal(tmp_path, fmus):
    import pytest

    pytest.importorskip("distributed")
    from cosim.studies import sweep

    spec = tmp_path / "two.toml"
    spec.write_text('name = "two"\nbase = "sim2"\nmode = "grid"\nstop = 0.5\n'
                    'runs = ["standard", "adaptive"]\n[grid]\n'
                    '"plant.A" = { values = [0.0, 1.0] }\n')
    tty = _Terminal()
    sweep.run_sweep(str(spec), tmp_path / "out", workers=1, fmu_dir=fmus["IWIPPlant"].parent,
                    stream=tty)
    last = tty.text.rstrip("\n").split("\r")[-1]
    assert last.startswith("sweep two") and "4/4 simulations, " in last and "done in" in last


def test_figure_worker_draws_in_its_child_reports_its_errors_and_falls_back(tmp_path):
    """The child process draws the figure (the fallback is not called), an error of drawing
    there is raised by wait(), and a child killed before its job makes the fallback draw."""
    from cosim import scenarios
    from cosim.running.figures import FigureWorker, figure_text
    from tests.test_results import _table

    text, called = figure_text(scenarios.load("sim2")), []
    results = {"standard": _table(), "adaptive": _table()}
    worker = FigureWorker(fallback=lambda *a, **k: called.append(a))
    worker.submit(text, results, tmp_path / "a.png", 0.8)
    worker.wait()
    assert (tmp_path / "a.png").stat().st_size > 0 and called == []
    worker = FigureWorker(fallback=lambda *a, **k: called.append(a))
    worker.submit(text, results, tmp_path / "missing" / "b.png", 0.8)
    with pytest.raises(FileNotFoundError):
        worker.wait()
    worker = FigureWorker(fallback=lambda *a, **k: called.append(a[2]))
    worker.child.kill()
    worker.child.wait()
    worker.submit(text, results, tmp_path / "c.png", 0.8)
    worker.wait()
    assert called == [tmp_path / "c.png"]

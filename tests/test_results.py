"""Result files respect the umask; the scenario figure's labels tell the truth."""
import os
import stat

import numpy as np
import pytest

from cosim.running import plots
from cosim import scenarios
from cosim.core.results import write_csv, write_json
from tests.figure_helpers import drawn_figures


@pytest.fixture
def umask():
    """Set the process umask for the test, restore it afterwards."""
    old = os.umask(0o022)
    os.umask(old)
    yield os.umask
    os.umask(old)


def _table(n=5):
    names = ("time", "q1", "q2", "p1", "p2", "u", "theta_hat", "Hd", "yd")
    data = np.zeros(n, dtype=[(k, float) for k in names])
    data["time"] = np.linspace(0.0, 1.0, n)
    data["q1"] = 0.2 * np.exp(-data["time"])
    return data


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_result_files_respect_the_umask(tmp_path, umask, mask, mode):
    umask(mask)
    for path in (write_csv(tmp_path / "standard.csv", _table()),
                 write_json(tmp_path / "metrics.json", {"status": "ok"})):
        assert stat.S_IMODE(path.stat().st_mode) == mode, path
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json", "standard.csv"]


def test_a_failed_write_leaves_no_file(tmp_path):
    with pytest.raises(TypeError):
        write_json(tmp_path / "summary.json", {"x": object()})
    assert list(tmp_path.iterdir()) == []


def _figure(monkeypatch, tmp_path, name):
    """Draw the scenario figure of ``name`` on made-up data; returns the matplotlib figure."""
    drawn = drawn_figures(monkeypatch)
    s = scenarios.load(name)
    path = plots.scenario_figure(s, {"standard": _table(), "adaptive": _table()},
                                 tmp_path / f"{name}.png", theta_true=0.5)
    assert path.exists() and len(drawn) == 1
    return drawn[0]


def _legend(fig):
    return [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


def _theta_axis(fig):
    return next(ax for ax in fig.axes if "theta" in ax.get_ylabel())


def test_a_run_without_adaptive_term_is_not_called_adaptive(monkeypatch, tmp_path):
    fig = _figure(monkeypatch, tmp_path, "sim1")                     # phi = 0
    assert _legend(fig) == ["standard IDA-PBC", "adaptive run, phi = 0 (no adaptive term)"]
    assert _theta_axis(fig).get_ylabel().endswith("[-]")
    fig = _figure(monkeypatch, tmp_path, "sim2")                     # phi = 1
    assert _legend(fig) == ["standard IDA-PBC", "adaptive IDA-PBC"]


@pytest.mark.parametrize("name, unit", [("sim2", "[N m]"), ("sim3", "[N m s/rad]"),
                                        ("sim6", "[1/(kg m$^2$)]")])
def test_theta_hat_axis_has_the_unit_of_the_estimated_parameter(monkeypatch, tmp_path, name,
                                                                unit):
    assert _theta_axis(_figure(monkeypatch, tmp_path, name)).get_ylabel().endswith(unit)


def test_csv_writer_writes_the_bytes_of_numpy_savetxt(tmp_path):
    """write_csv against numpy.savetxt(fmt="%.17g") on values that stress the format
    (signed zeros, subnormals, extremes, nan, inf, integers, 1/3) and over several chunks:
    the files are compared byte for byte."""
    from cosim.core import results

    rng = np.random.default_rng(7)
    n = 2 * results.CSV_CHUNK + 17
    data = np.zeros(n, dtype=[(k, float) for k in ("time", "q1", "u")] + [("k", np.int64)])
    data["time"] = np.arange(n) * 1e-3
    data["q1"] = rng.standard_normal(n) * 10.0 ** rng.integers(-300, 300, n)
    data["q1"][:8] = [0.0, -0.0, 5e-324, -1.7976931348623157e308, np.nan, np.inf, -np.inf,
                      1 / 3]
    data["u"] = rng.standard_normal(n)
    data["k"] = rng.integers(-2**40, 2**40, n)
    for rows in (data, data[:0], data[:1]):
        path = write_csv(tmp_path / "fast.csv", rows, ("time", "u"))
        names = ["time", "u", "q1", "k"]
        table = (np.column_stack([rows[k] for k in names]) if len(rows)
                 else np.zeros((0, len(names))))
        np.savetxt(tmp_path / "savetxt.csv", table, delimiter=",", fmt="%.17g",
                   header=",".join(f'"{k}"' for k in names), comments="")
        assert path.read_bytes() == (tmp_path / "savetxt.csv").read_bytes()

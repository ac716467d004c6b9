"""The figures: labels inside the figure and with units, the true theta visible on a
converged estimate, the standard trace visible under a long adaptive one."""
import json

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from cosim import scenarios
from cosim.running import plots
from tests.figure_helpers import drawn_figures


def _table(n=20000, theta=2e-5, stop=600.0):
    """A long run whose estimate converges to ``theta`` (values as the reaction wheel's)."""
    names = ("time", "q1", "q2", "p1", "p2", "u", "theta_hat", "Hd", "yd")
    data = np.zeros(n, dtype=[(k, float) for k in names])
    t = data["time"] = np.linspace(0.0, stop, n)
    data["q1"] = 0.2 * np.exp(-t) * np.cos(3 * t)
    data["p1"] = -1.3e-4 * np.exp(-t) * np.sin(3 * t)
    data["p2"] = 2.1e-5 * np.exp(-t)
    data["u"] = 3.3e-4 * np.exp(-t)
    data["theta_hat"] = theta * (1 - np.exp(-t / 20))
    data["theta_hat"][1:40] = -11 * theta          # a transient: wide tick labels (-0.00022)
    return data


def _figure(monkeypatch, tmp_path, name, theta=2e-5):
    drawn = drawn_figures(monkeypatch)
    s = scenarios.load(name)
    results = {"standard": _table(theta=0.0), "adaptive": _table(theta=theta)}
    plots.scenario_figure(s, results, tmp_path / f"{name}.png", theta_true=theta)
    fig = drawn[0]
    FigureCanvasAgg(fig).draw()
    return fig


@pytest.mark.parametrize("name, theta", [("reaction_wheel_friction", 2e-5), ("sim3", 0.0012),
                                         ("sim6", 15.0)])
def test_every_axis_label_is_inside_the_figure(monkeypatch, tmp_path, name, theta):
    fig = _figure(monkeypatch, tmp_path, name, theta)
    renderer = fig.canvas.get_renderer()
    width, height = fig.bbox.width, fig.bbox.height
    for ax in fig.axes:
        for label in (ax.yaxis.label, ax.xaxis.label):
            if label.get_text():
                box = label.get_window_extent(renderer)
                assert box.x0 >= 0 and box.x1 <= width and box.y0 >= 0 and box.y1 <= height, \
                    (label.get_text(), box)


def _theta_axis(fig):
    return next(ax for ax in fig.axes if "theta" in ax.get_ylabel())


def test_the_true_theta_is_drawn_over_the_estimate_in_its_own_style(monkeypatch, tmp_path):
    ax = _theta_axis(_figure(monkeypatch, tmp_path, "reaction_wheel_friction"))
    true = next(line for line in ax.get_lines() if line.get_label() == r"true $\theta$")
    estimates = [line for line in ax.get_lines() if line is not true]
    assert len(estimates) == 2
    assert true.get_zorder() > max(line.get_zorder() for line in estimates)
    assert true.get_color() not in {line.get_color() for line in estimates}


def test_the_standard_trace_is_drawn_over_the_adaptive_one(monkeypatch, tmp_path):
    fig = _figure(monkeypatch, tmp_path, "sim3")
    for ax in fig.axes:
        lines = {line.get_label(): line for line in ax.get_lines()}
        standard, adaptive = lines["standard IDA-PBC"], lines["adaptive IDA-PBC"]
        assert standard.get_zorder() > adaptive.get_zorder()
        assert adaptive.get_alpha() is not None and adaptive.get_alpha() < 1
        assert standard.get_linewidth() <= adaptive.get_linewidth()


def test_sweep_maps_have_units_on_their_axes(monkeypatch, tmp_path, fmus):
    """``K [1]``, ``r2 [N m s/rad]``, from the FMUs' declared units (and an uncertainty's from
    the estimate it is: D11 [1/(kg m$^2$)])."""
    import matplotlib.figure

    from cosim.studies import sweep, sweep_maps

    labels = []
    real_savefig = matplotlib.figure.Figure.savefig

    def savefig(self, *args, **kwargs):
        labels.append([(ax.get_xlabel(), ax.get_ylabel()) for ax in self.axes
                       if ax.get_xlabel()])
        return real_savefig(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    for name, expected in (("r2_K", ("r2 [N m s/rad]", "K [1]")),
                           ("D11_K", ("D11 [1/(kg m$^2$)]", "K [1]"))):
        spec = sweep.load_spec(name, fmus["IWIPPlant"].parent)
        xk, yk = list(spec["grid"])
        rows = [{"run": run, xk: x, yk: y, "class": "converged"} for run in spec["runs"]
                for x in spec["grid"][xk]["values"] for y in spec["grid"][yk]["values"]]
        labels.clear()
        files = sweep_maps.maps(spec, rows, tmp_path, sweep.CLASSES)
        assert len(files) == 3 and labels == [[expected]] * 3


def test_roa_figure_has_units_on_its_axes(monkeypatch, tmp_path, fmus):
    import matplotlib.figure

    from cosim.studies import certificate

    labels = []
    real_savefig = matplotlib.figure.Figure.savefig

    def savefig(self, *args, **kwargs):
        labels.extend((ax.get_xlabel(), ax.get_ylabel()) for ax in self.axes)
        return real_savefig(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    s = scenarios.load("sim2")
    E = certificate.Energy(s, fmus=fmus)
    rows = [{"plane": plane, "q1": 0.1, "q2": 0.0, "p1": 0.0, "class": "converged"}
            for plane in ("q1p1", "q1q2")]
    box = {"q1": 0.3, "q2": 1.0, "p1": 0.01}
    certificate._figure(s, E, rows, 0.1, 0.01, box, tmp_path / "roa.png")
    assert labels == [("q1(0) [rad]", "p1(0) [kg m2/s]"), ("q1(0) [rad]", "q2(0) [rad]")]

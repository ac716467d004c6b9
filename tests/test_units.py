"""Coordinate units (``[coordinates] units``): the FMUs declare them (state outputs, q_0 and
p_0, velocities, the controller's inputs), the figures label their axes with them, and a
description's unknown unit is refused; and the design report of a M(q) design names what the
designer did (the kinetic ODE, not the constant-M characteristics)."""

import tomllib

import numpy as np
import pytest
from fmpy import read_model_description

from controller import system as system_mod
from controller.errors import DescriptionError
from cosim import scenarios
from cosim.running import plots
from cosim.running.runner import signal_units
from tests.paths import SYSTEMS
from tests.figure_helpers import drawn_figures



@pytest.fixture(scope="module")
def bb_fmus(described_fmus):
    return described_fmus("ball_and_beam")


def _units(path):
    return {v.name: v.unit for v in read_model_description(str(path)).modelVariables}


def test_ball_and_beam_fmus_declare_the_balls_position_in_metres(bb_fmus):
    plant = _units(bb_fmus["BallAndBeamPlant"])
    assert (plant["q1"], plant["q1_0"], plant["dq1"]) == ("m", "m", "m/s")
    assert (plant["p1"], plant["p1_0"]) == ("kg.m/s", "kg.m/s")
    assert (plant["q2"], plant["q2_0"], plant["dq2"], plant["p2"]) == \
        ("rad", "rad", "rad/s", "kg.m2/s")
    controller = _units(bb_fmus["BallAndBeamIDAPBC"])
    assert (controller["q1"], controller["p1"], controller["q2"], controller["p2"]) == \
        ("m", "kg.m/s", "rad", "kg.m2/s")


def test_ball_and_beam_figure_labels_q1_in_metres(bb_fmus, monkeypatch, tmp_path):
    drawn = drawn_figures(monkeypatch)
    s = scenarios.load("ball_and_beam_regulation")
    names = ("time", "q1", "q2", "p1", "p2", "u", "theta_hat", "Hd", "yd")
    data = np.zeros(50, dtype=[(k, float) for k in names])
    data["time"] = np.linspace(0.0, 1.0, 50)
    units = signal_units(s.loop, bb_fmus)
    plots.scenario_figure(s, {"standard": data, "adaptive": data}, tmp_path / "bb.png",
                          units=units)
    labels = [ax.get_ylabel() for ax in drawn[0].axes]
    assert labels[:4] == ["$q_1$ [m]", "$q_2$ [rad]", "$p_1$ [kg m/s]", "$p_2$ [kg m$^2$/s]"]


def test_figure_labels_default_to_radians_and_follow_declared_units():
    assert plots.labels() == dict(plots.PANELS)
    assert plots.labels({"q1": "rad", "q2": "rad", "p1": "kg.m2/s", "p2": "kg.m2/s",
                         "u": "N.m"}) == dict(plots.PANELS)
    assert plots.labels({"q2": "m", "p2": "kg.m/s"})["q2"] == "$q_2$ [m]"


def test_cart_pole_declares_the_carts_position_in_metres():
    s = system_mod.load(SYSTEMS / "cart_pole.toml")
    assert [s.unit(i) for i in range(2)] == [("rad", "rad/s", "kg.m2/s"),
                                            ("m", "m/s", "kg.m/s")]
    iwip = system_mod.load(SYSTEMS / "iwip.toml")
    assert iwip.units == ("rad", "rad") and iwip.unit(1) == ("rad", "rad/s", "kg.m2/s")


@pytest.mark.parametrize("units", [["m"], ["m", "deg"], "m", [1, "rad"]])
def test_a_coordinate_unit_outside_the_table_is_refused(units):
    data = tomllib.loads((SYSTEMS / "ball_and_beam.toml").read_text())
    data["coordinates"]["units"] = units
    with pytest.raises(DescriptionError, match=r"\[coordinates\] units must be 2 units"):
        system_mod.from_dict(data, "bb.toml")


def test_design_report_of_ball_and_beam_names_the_kinetic_ode(capsys):
    from cosim import cli

    assert cli.main(["design", "ball_and_beam"]) == 0
    out = capsys.readouterr().out
    assert "kinetic ODE G_perp A G_perp^T = 0" in out
    assert "m11*m11'" in out                       # the ODE in the entries of Md(q1)
    assert "z = q2 - integral(lambda_2/lambda_1) dq1" in out
    assert "q = q0 + lambda tau" not in out        # the constant-M characteristics
    assert "lambda_1 keeps its sign there" in out


def test_the_pfl_cart_pole_declares_velocities_and_an_acceleration(described_fmus):
    """M = I makes its momenta velocities and its input a commanded acceleration: the
    description says so ([coordinates] momentum_units, [model] input_units), and both FMUs
    declare them (the defaults were kg.m2/s, kg.m/s and 1); velocities and positions keep
    the coordinates' units."""
    fmus = described_fmus("cart_pole_pfl")
    plant = _units(fmus["CartPolePflPlant"])
    ctrl = _units(fmus["CartPolePflIDAPBC"])
    assert (plant["p1"], plant["p2"], plant["p1_0"], plant["u"]) == ("rad/s", "m/s", "rad/s",
                                                                      "m/s2")
    assert (plant["q2"], plant["dq2"], plant["A"]) == ("m", "m/s", "m/s2")
    assert (ctrl["p1"], ctrl["p2"], ctrl["u"], ctrl["u_ida"]) == ("rad/s", "m/s", "m/s2",
                                                                  "m/s2")


@pytest.mark.parametrize("key, value, message", [
    (("coordinates", "momentum_units"), ["rad/s"], r"momentum_units must be 2 units"),
    (("coordinates", "momentum_units"), ["rad/s", "ft/s"], r"momentum_units: unit 'ft/s'"),
    (("model", "input_units"), ["m/s2", "N"], r"\[model\] input_units must be 1 units"),
    (("model", "input_units"), [2], r"\[model\] input_units must be 1 units")])
def test_a_declared_unit_the_fmus_cannot_carry_is_refused(key, value, message):
    data = tomllib.loads((SYSTEMS / "cart_pole_pfl.toml").read_text())
    data[key[0]][key[1]] = value
    with pytest.raises(DescriptionError, match=message):
        system_mod.from_dict(data, "pfl.toml")

"""The closed loop defined once: parameters typed and checked against the FMUs' model
descriptions, defaults from them, runs, uncertainty, the estimated parameter, and a second
closed loop added by one definition and one registry entry."""
import dataclasses

import numpy as np
import pytest
from fmpy import read_model_description

from cosim import systems as loop_mod
from cosim import scenarios
from cosim.running import parts as run_parts
from cosim.systems.iwip import LOOP
from cosim.running.runner import simulate
from tests import hand_iwip


def _scenario(tmp_path, text, name="user"):
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return scenarios.load(path)


def test_defaults_are_the_fmus_start_values(fmus):
    """Every parameter the loop fills in is the start value of the FMU's model description
    (K = 1 and q1_0 = 0.2 are written nowhere else)."""
    s = scenarios.load("sim1")
    values = LOOP.values(s, "adaptive", fmus)
    for comp, model in LOOP.components.items():
        md = read_model_description(str(fmus[model]))
        params = [v for v in md.modelVariables if v.causality == "parameter"]
        assert set(values[comp]) == {v.name for v in params}
        for v in params:
            if v.name in s.parameters.get(comp, {}) or v.name == "adaptive":
                continue
            start = {"true": True, "false": False}.get(v.start, v.start)
            assert values[comp][v.name] == type(values[comp][v.name])(float(start)), v.name
    assert values["controller"]["K"] == 1.0 and values["plant"]["q1_0"] == 0.2


def test_parameters_are_cast_to_the_fmu_types(fmus):
    params = LOOP.parameters(scenarios.load("sim3"), "standard", fmus)
    assert params["controller"] == {"phi": 2, "K": 2.08e-5, "theta_hat_0": 0.0,
                                    "adaptive": False}
    assert type(params["controller"]["phi"]) is int
    assert type(params["controller"]["adaptive"]) is bool
    assert LOOP.parameters(scenarios.load("sim3"), "adaptive", fmus)["controller"]["adaptive"]


def test_the_fmus_own_parameters_are_scenario_parameters(tmp_path, fmus):
    """input_coordinates is an FMU parameter that no hand list knew."""
    s = _scenario(tmp_path, "[controller]\ninput_coordinates = 1\nphi = 1\n")
    assert LOOP.parameters(s, "adaptive", fmus)["controller"]["input_coordinates"] == 1


@pytest.mark.parametrize("text, words", [
    ("[plant]\nfriction = 0.1\n", "unknown [plant] parameter 'friction' (known: A, B"),
    ("[controller]\nphi = 1.5\n", "[controller] phi = 1.5 must be an integer"),
    ("[controller]\ninput_coordinates = true\n", "input_coordinates = True must be an integer"),
    ("[controller]\nadaptive = true\n", "[controller] adaptive is set by each run (standard, "
                                         "adaptive, estimating, rates); remove it"),
    ("[plant]\nr2 = true\n", "[plant] r2 = True must be a number"),
    ("[plant]\ndM11 = 1.0\n[uncertainty]\nD11 = 15.0\n", "either [uncertainty] D11 or [plant] dM11"),
])
def test_bad_parameters_name_file_and_culprit(tmp_path, fmus, text, words):
    s = _scenario(tmp_path, text)
    with pytest.raises(loop_mod.LoopError) as err:
        LOOP.parameters(s, "adaptive", fmus)
    assert words in str(err.value) and str(tmp_path / "user.toml") in str(err.value)


@pytest.mark.parametrize("text, words", [
    ("[uncertainty]\nD12 = 1.0\n", "unknown [uncertainty] key(s) D12 (known: D11)"),
    ("[wheel]\nr2 = 1.0\n", "unknown key(s) wheel"),
    ('system = "cartpole"\n', "unknown closed loop 'cartpole'"),
    ("[experiment]\nstep = -1e-3\n", "[experiment] step = -0.001 must be > 0"),
    ('runs = ["fast"]\n', "runs must be a list of adaptive, estimating, rates, standard"),
])
def test_bad_scenario_structure_names_the_file(tmp_path, text, words):
    with pytest.raises(scenarios.ScenarioError) as err:
        _scenario(tmp_path, text)
    assert words in str(err.value) and str(tmp_path / "user.toml") in str(err.value)


def test_true_theta_follows_the_regressor(fmus):
    expected = {"sim1": None, "sim2": 0.8, "sim4": 0.0017, "sim7": -22.0}
    for name, theta in expected.items():
        assert LOOP.true_theta(scenarios.load(name), fmus) == theta


def test_uncertainty_D11_sets_the_plants_dM(fmus):
    """The structured dM of thesis 4.5 with c = (m1 + m2)/(m2 + m3) from the design's Md."""
    s = scenarios.load("sim6")
    plant = LOOP.parameters(s, "adaptive", fmus)["plant"]
    law = run_parts.models(LOOP).law(LOOP.values(s, "adaptive", fmus))
    (m1, m2), (_, m3) = hand_iwip.scenario_design(s, fmus=fmus).Md
    c = (m1 + m2) / (m2 + m3)
    np.testing.assert_allclose([plant["dM11"], plant["dM12"], plant["dM22"]],
                               [15.0, -15.0 * c, 15.0 * c ** 2], rtol=1e-14)


def test_check_name_lists_what_a_sweep_may_vary(fmus):
    assert LOOP.check_name("plant.r2", fmus) == "plant.r2"
    assert LOOP.check_name("uncertainty.D11", fmus) == "uncertainty.D11"
    with pytest.raises(loop_mod.LoopError, match="use plant.NAME, controller.NAME, "
                                                 "uncertainty.NAME"):
        LOOP.check_name("wheel.r2", fmus)
    with pytest.raises(loop_mod.LoopError, match="unknown \\[controller\\] parameter 'q1'"):
        LOOP.check_name("controller.q1", fmus)       # an input, not a parameter


#: A second closed loop: the same FMUs wired by physical coordinates (theta1, theta2 and
#: their rates), the controller told so by a run setting. One definition, nothing else.
PHYSICAL = dataclasses.replace(
    LOOP, name="iwip_physical",
    connections=tuple((f"plant.{v}", f"controller.{v}")
                      for v in ("theta1", "theta2", "dtheta1", "dtheta2"))
    + (("controller.u", "plant.u"),),
    runs={run: {"controller": dict(values["controller"], input_coordinates=1)}
          for run, values in LOOP.runs.items()})


def test_a_second_closed_loop_is_one_definition_and_one_registry_entry(tmp_path, fmus,
                                                                       monkeypatch):
    """Registered under a name, a scenario naming it runs through the same runner: the
    physical wiring gives the q, p loop's trajectory (measured 1e-15 rad on q1)."""
    monkeypatch.setitem(loop_mod.REGISTRY, "iwip_physical", "tests.test_loop:PHYSICAL")
    s = _scenario(tmp_path, 'system = "iwip_physical"\n[experiment]\nstop = 3.0\n'
                  "[plant]\nA = 0.8\n[controller]\nphi = 1\nK = 1.08\n")
    assert s.loop.name == "iwip_physical" and s.loop.connections == PHYSICAL.connections
    data, res = simulate(s, "adaptive", fmus)
    ref, _ = simulate(dataclasses.replace(s, system="iwip"), "adaptive", fmus)
    assert res.status == "ok" and len(data) == 3001
    for name in ("q1", "p1", "u", "theta_hat"):
        np.testing.assert_allclose(data[name], ref[name], rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(data["theta_hat"])) > 0.1

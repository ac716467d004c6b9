"""The inertia-estimating law (controller parameter law = 1): its certainty-equivalence law
against the nominal one, the estimator on the plant of simulations 7-10, refusals with the
same message in both runtimes, FMU state, and the frozen loops' stability map."""
import math
import random

import numpy as np
import pytest

from cosim import scenarios
from cosim import systems as loop_mod
from cosim.core.loading import release
from cosim.core.master import CoSimulation, MasterError
from cosim.running.runner import simulate
from cosim.studies import inertia
from fmu_src.adaptive_law import InertiaEstimatingLaw
from tests.fmu_helpers import open_fmu, step_pair

P, C = inertia.modules()
CV = {name: value for name, value, *_ in C.PARAMETERS}
ROWS = {row[0]: row[2] for row in C.ESTIMATOR}
NAMES = ("M11", "M12", "M22")
#: The true inertia of simulations 7-10 (D11 = -22 with the controller's design).
M_SIM7 = (1.1025142954, 1.9520319e-3, 4.2119857e-4)


def test_certainty_equivalence_at_the_nominal_inertia_is_the_nominal_law():
    """At Mhat = M the law, Hd and yd are the standard law's with p = M qdot (1e-12)."""
    model, est = C.MODEL(**CV), C.ESTIMATOR_MODEL(**CV)
    M = inertia.nominal_inertia(P)
    rng = random.Random(7)
    for _ in range(50):
        q1, q2, v1, v2 = (rng.uniform(-1, 1), rng.uniform(-50, 50), rng.uniform(-2, 2),
                          rng.uniform(-300, 300))
        p = (M[0] * v1 + M[1] * v2, M[1] * v1 + M[2] * v2)
        np.testing.assert_allclose(est.ce_law(0.0, q1, q2, v1, v2, *M),
                                   model.law(0.0, q1, q2, *p), rtol=1e-12, atol=1e-12)


def _plant(D11):
    from controller.reference import IDAPBCDesign

    pv = {name: value for name, value, *_ in P.PARAMETERS}
    pv.update(zip(("dM11", "dM12", "dM22"), IDAPBCDesign().structured_dM(D11)))
    return P.MODEL(**pv)


def test_the_estimate_reaches_the_plants_inertia_and_stays_in_its_box():
    """Simulation 7's plant (D11 = -22, M11 25 times the nominal): within 0.6 s the DREM
    estimate is the true inertia to 1e-5 relative, inside the box all along."""
    s = scenarios.load("sim7")
    c = s.parameters["controller"]
    low, high = [c[n + "_min"] for n in NAMES], [c[n + "_max"] for n in NAMES]
    law = InertiaEstimatingLaw(C.MODEL(**CV), C.ESTIMATOR_MODEL(**CV), c["estimator_gain"],
                               [ROWS[n + "_hat_0"] for n in NAMES], low, high,
                               labels=C.ESTIMATOR_CONDITIONS, names=NAMES)
    plant, x, h = _plant(-22.0), (0.2, 0.0, 0.0, 0.0), 1e-3
    for k in range(600):
        o = plant.outputs(*x)
        measured = (o[0], o[1], o[-2], o[-1])
        u = law.outputs(k * h, *measured)[0]
        law.advance(k * h, h, *measured)
        assert all(a <= v <= b for a, v, b in zip(low, law.theta, high))
        x = plant.step(k * h, x, u, h)
    np.testing.assert_allclose(law.theta, M_SIM7, rtol=1e-5)
    assert law.theta_hat == law.theta[0]


def test_without_excitation_the_estimate_does_not_move():
    """At the equilibrium the regression carries nothing: the estimate stays put."""
    law = InertiaEstimatingLaw(C.MODEL(**CV), C.ESTIMATOR_MODEL(**CV), 1e12,
                               [ROWS[n + "_hat_0"] for n in NAMES],
                               [ROWS[n + "_min"] for n in NAMES],
                               [ROWS[n + "_max"] for n in NAMES],
                               labels=C.ESTIMATOR_CONDITIONS, names=NAMES)
    start = law.theta
    for k in range(20):
        law.advance(k * 1e-3, 1e-3, 0.0, 0.0, 0.0, 0.0)
    assert law.theta == start


REFUSALS = [
    ({"law": 3}, "AdaptiveIDAPBC: law = 3 must be 0 (the regressor law), 1 or 2 (the "
     "inertia-estimating laws)"),
    ({"law": 1}, "AdaptiveIDAPBC: law = 1 (the inertia-estimating law) needs the measured "
     "rates: input_coordinates = 1, not 0"),
    ({"law": 2}, "AdaptiveIDAPBC: law = 2 (the inertia-estimating law) needs the measured "
     "rates: input_coordinates = 1, not 0"),
    ({"law": 2, "input_coordinates": 1, "M12_min": -1e-4},
     "AdaptiveIDAPBC: the certainty-equivalence design fails at the estimate (M11 = "),
    ({"law": 1, "input_coordinates": 1, "estimator_gain": 0.0},
     "AdaptiveIDAPBC: estimator_gain = 0.0 must be > 0 (law = 1)"),
    ({"law": 1, "input_coordinates": 1, "M11_min": 0.05},
     "AdaptiveIDAPBC: M11_hat_0 = 0.04364044816 must lie in [M11_min, M11_max] = [0.05, "),
    ({"law": 1, "input_coordinates": 1, "M22_max": float("inf")},
     "AdaptiveIDAPBC: M22_max = inf must be finite"),
    ({"law": 1, "input_coordinates": 1, "M12_min": -1e-4},
     "AdaptiveIDAPBC: the certainty-equivalence design fails at the estimate (M11 = "),
]


@pytest.mark.parametrize("values, words", REFUSALS)
def test_bad_estimator_parameters_are_refused_with_one_message(fmus, native_fmus, values,
                                                               words):
    """Both runtimes refuse at initialisation (the native FMU with fmi2Error) and log the
    same line, which the master reports."""
    loop = loop_mod.get("iwip")
    messages = {}
    for runtime, pair in (("python", fmus), ("native", native_fmus)):
        sim = CoSimulation(loop.component_fmus(pair), list(loop.connections),
                           {"controller": values})
        with pytest.raises(MasterError) as err:
            sim.run(stop=0.01, step=1e-3)
        messages[runtime] = str(err.value)
        assert "initialization refused" in messages[runtime] and words in messages[runtime]
    assert messages["python"] == messages["native"]


def test_the_regressor_law_ignores_the_estimator_parameters(fmus):
    """law = 0 (the default): a box that the estimating law would refuse changes nothing."""
    s = scenarios.load("sim2")
    a, _ = simulate(s, "adaptive", fmus, stop=0.5)
    s2 = scenarios.Scenario(**{**s.__dict__, "parameters": {
        **s.parameters, "controller": {**s.parameters["controller"], "M12_min": -1.0}}})
    b, _ = simulate(s2, "adaptive", fmus, stop=0.5)
    assert all(np.array_equal(a[k], b[k]) for k in ("q1", "q2", "u", "theta_hat"))


@pytest.mark.parametrize("which", ["python", "native"])
def test_state_rollback_reproduces_an_estimating_run(fmus, native_fmus, which):
    """The estimator's memory (estimate, Q, Y, the previous sample) is part of the FMU
    state: a rollback reproduces the run bit for bit."""
    pair = fmus if which == "python" else native_fmus
    s = scenarios.load("sim7")
    loop = s.loop
    params = loop.parameters(s, "estimating", pair)
    plant, pv = open_fmu(pair["IWIPPlant"], "p", params["plant"])
    ctrl, cv = open_fmu(pair["AdaptiveIDAPBC"], "c", params["controller"])
    meas = ("theta1", "theta2", "dtheta1", "dtheta2")

    def run(k, t0):
        return step_pair(plant, pv, ctrl, cv, meas, k, t0)

    try:
        run(60, 0.0)
        saved = (plant.getFMUstate(), ctrl.getFMUstate())
        first = run(120, 0.06)
        assert first[-1][-1] != first[0][-1]             # the estimate moves meanwhile
        plant.setFMUstate(saved[0])
        ctrl.setFMUstate(saved[1])
        assert run(120, 0.06) == first
    finally:
        release(plant)
        release(ctrl)


def test_the_pole_placing_law_at_the_nominal_inertia_is_the_nominal_law():
    """law = 2 at Mhat = M: its correction vanishes, the law is the standard one (1e-12)."""
    est = C.ESTIMATOR_MODEL(**CV)
    M = inertia.nominal_inertia(P)
    rng = random.Random(11)
    for _ in range(50):
        x = (rng.uniform(-1, 1), rng.uniform(-50, 50), rng.uniform(-2, 2),
             rng.uniform(-300, 300))
        np.testing.assert_allclose(est.placed_law(0.0, *x, *M), est.ce_law(0.0, *x, *M),
                                   rtol=1e-12, atol=1e-12)
    # its conditions: the certainty-equivalence design's, then det J / det J0, 1 at M and
    # for the IWIP (b g)^2 (M12 + M22)^2 / det(Mhat)^4 over its nominal value
    assert C.PLACED_CONDITIONS[:-1] == C.ESTIMATOR_CONDITIONS
    assert est.placed_conditions(*M)[:-1] == est.ce_conditions(*M)
    assert abs(est.placed_conditions(*M)[-1] - 1.0) < 1e-12
    M7 = M_SIM7
    hand = ((M7[1] + M7[2]) ** 2 / (M7[0] * M7[2] - M7[1] ** 2) ** 4) / (
        M[2] ** 2 / (M[0] * M[2]) ** 4)
    assert abs(est.placed_conditions(*M7)[-1] / hand - 1) < 1e-9


def _inertias():
    """The plants of simulations 7-10 and 11 and random inertias of the sweep's range."""
    M11, M12, M22 = inertia.nominal_inertia(P)
    rng = random.Random(5)
    out = [M_SIM7, (0.02637754394, -3.182413e-05, 4.175413e-04)]
    out += [(M11 * rng.uniform(0.5, 2), rng.uniform(-1e-5, 1e-4), M22 * rng.uniform(0.5, 2))
            for _ in range(6)]
    return out


@pytest.mark.parametrize("M", _inertias())
def test_the_pole_placing_law_has_the_nominal_loops_poles(M):
    """law = 2 frozen at the plant's inertia: the loop linearised by central differences
    (cosim.studies.inertia, the generated code the FMUs run) has the eigenvalues of the
    nominal design on the nominal plant (1e-5 relative; the certainty-equivalence law's are
    elsewhere, -9.6e-4 1/s at the plant of simulations 7-10)."""
    M0 = inertia.nominal_inertia(P)
    nominal = np.sort_complex(inertia.eigenvalues(
        np.array([[M0[0], M0[1]], [M0[1], M0[2]]])))
    Mm = np.array([[M[0], M[1]], [M[1], M[2]]])
    placed = np.sort_complex(inertia.eigenvalues(Mm, ("placed", M)))
    np.testing.assert_allclose(placed, nominal, rtol=1e-5)


def test_law_1_runs_alike_in_both_runtimes(fmus, native_fmus):
    """The certainty-equivalence law (law = 1), which no scenario runs: simulation 7's plant
    over 0.8 s (the estimate converges meanwhile), pythonfmu and native bit for bit."""
    s = scenarios.load("sim7")
    loop = s.loop
    runs = {}
    for name, pair in (("python", fmus), ("native", native_fmus)):
        params = loop.parameters(s, "estimating", pair)
        params["controller"]["law"] = 1
        sim = CoSimulation(loop.component_fmus(pair), list(loop.connections), params)
        runs[name] = sim.run(stop=0.8, step=1e-3).merged()
    for key in ("q1", "q2", "u", "theta_hat"):
        assert np.array_equal(runs["python"][key], runs["native"][key]), key
    assert abs(runs["native"]["theta_hat"][-1] / M_SIM7[0] - 1) < 1e-5


@pytest.mark.parametrize("law", [0, 2])
def test_the_estimate_is_an_output_in_both_runtimes(fmus, native_fmus, law):
    """M11_hat, M12_hat, M22_hat: with law = 2 the estimate (simulation 7's plant, 0.6 s:
    the true inertia to 1e-5), with law = 0 their start values; both runtimes alike."""
    s = scenarios.load("sim7")
    loop = s.loop
    outputs = ("M11_hat", "M12_hat", "M22_hat")
    seen = {}
    for which, pair in (("python", fmus), ("native", native_fmus)):
        params = loop.parameters(s, "estimating", pair)
        params["controller"]["law"] = law
        plant, pv = open_fmu(pair["IWIPPlant"], "p", params["plant"])
        ctrl, cv = open_fmu(pair["AdaptiveIDAPBC"], "c", params["controller"])
        meas = ("theta1", "theta2", "dtheta1", "dtheta2")
        try:
            for i in range(600):
                ctrl.setReal([cv[n] for n in meas], plant.getReal([pv[n] for n in meas]))
                plant.setReal([pv["u"]], ctrl.getReal([cv["u"]]))
                plant.doStep(i * 1e-3, 1e-3)
                ctrl.doStep(i * 1e-3, 1e-3)
            seen[which] = tuple(ctrl.getReal([cv[n] for n in outputs + ("theta_hat",)]))
        finally:
            release(plant)
            release(ctrl)
    assert seen["python"] == seen["native"]
    if law == 2:
        np.testing.assert_allclose(seen["native"][:3], M_SIM7, rtol=1e-5)
        assert seen["native"][3] == seen["native"][0]
    else:
        assert seen["native"][:3] == tuple(ROWS[n + "_0"] for n in outputs)


def test_stability_map_of_the_frozen_laws():
    """The frozen nominal law (true momentum) is stable for inertias 0.5x to 2x; fed the
    measured rates it is not at (2 I1, 0.5 I2); the certainty-equivalence law at the true
    inertia is, and at the nominal inertia it is the nominal law (eigenvalues -7.58 +- 1.05j,
    -1.449 +- 0.060j)."""
    rows = inertia.stability_map((0.5, 1.0, 2.0))
    for k1, k2, worst in rows:
        assert worst["nominal"] < -0.3 and worst["ce"] < -0.1, (k1, k2)
        assert abs(worst["placed"] + 1.44939) < 1e-4, (k1, k2)     # the nominal slowest pole
        assert (worst["nominal-rates"] > 0) == ((k1, k2) == (2.0, 0.5)), (k1, k2)
    M = inertia.nominal_inertia(P)
    nominal = np.sort_complex(inertia.eigenvalues(np.array([[M[0], M[1]], [M[1], M[2]]])))
    np.testing.assert_allclose(nominal, [-7.58236 - 1.05017j, -7.58236 + 1.05017j,
                                         -1.44939 - 0.059593j, -1.44939 + 0.059593j],
                               rtol=1e-5)
    Ms = np.array([[M_SIM7[0], M_SIM7[1]], [M_SIM7[1], M_SIM7[2]]])
    ce = np.sort(inertia.eigenvalues(Ms, M_SIM7).real)
    assert -1.2e-3 < ce[-1] < -0.8e-3          # the slow mode of simulations 7-10


def test_the_inertia_sweep_spec_gives_its_grid(fmus):
    """inertia_scale: I1 and I2 each 0.5x, 1x, 2x from q1(0) in {0.3, 1}, q2(0) in {0, 5},
    the three laws."""
    from cosim.studies import sweep

    spec = sweep.load_spec("inertia_scale", fmu_dir=fmus["IWIPPlant"].parent)
    pts = sweep.points(spec)
    assert len(pts) == 36 and len({tuple(sorted(p.items())) for p in pts}) == 36
    assert {p["plant.q2_0"] for p in pts} == {0.0, 5.0}
    assert tuple(spec["runs"]) == ("standard", "adaptive", "estimating")

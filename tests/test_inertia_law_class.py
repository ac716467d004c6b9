"""The inertia-estimating law (controller parameter law = 1) beyond the IWIP: the reaction
wheel pendulum and the flexible joint, the other constant-M descriptions with [measured].
Its certainty-equivalence law at the nominal inertia is the standard law; the DREM estimate
reaches the plant's inertia of each scenario (reaction_wheel_inertia, flexible_joint_inertia)
inside its box; the box check decides these descriptions' conditions; the flexible joint's
design off the nominal inertia keeps its equilibrium; and a short FMU run is the same bit for bit in both runtimes, FMI 2.0
and 3.0."""
import itertools
import math
import random

import numpy as np
import pytest

from cosim import scenarios
from cosim import systems as loop_mod
from cosim.core.master import CoSimulation
from cosim.studies import inertia
from cosim.systems import generated
from fmu_src.adaptive_law import InertiaEstimatingLaw
from tests.paths import c_compiler

NAMES = ("M11", "M12", "M22")
SCENARIO = {"reaction_wheel": "reaction_wheel_inertia",
            "flexible_joint": "flexible_joint_inertia"}
#: The plants' inertia in the scenarios (M11, M12, M22): the ring wheel (M22 = 2 I2, M11 =
#: d11 - I2 unchanged) and the link with its coaxial load (M11 = 1.5 J_l).
TRUE = {"reaction_wheel": (4.862e-3 - 64e-6, 0.0, 64e-6),
        "flexible_joint": (0.00885, 0.0, 0.0021)}


def _modules(system):
    """(plant module, controller module) of a system's generated runtime."""
    loop = loop_mod.get(system)
    files = generated.layout(generated.GEN_DIR.resolve() / system, system,
                             *loop.components.values())
    return inertia.modules({"plant": files["plant"], "controller": files["controller"]})


def _law(C, controller):
    """The Python law of the FMUs (law = 1) with a scenario's gain and box."""
    cv = {name: value for name, value, *_ in C.PARAMETERS}
    rows = {row[0]: row[2] for row in C.ESTIMATOR}
    return InertiaEstimatingLaw(C.MODEL(**cv), C.ESTIMATOR_MODEL(**cv),
                                controller["estimator_gain"],
                                [rows[n + "_hat_0"] for n in NAMES],
                                [controller[n + "_min"] for n in NAMES],
                                [controller[n + "_max"] for n in NAMES],
                                labels=C.ESTIMATOR_CONDITIONS, names=NAMES)


def _run(system, steps, h=1e-3):
    """The scenario's plant under the Python law for ``steps`` steps (Gauss-Seidel, as the
    master): ``(law, final state, [theta after each step])``."""
    P, C = _modules(system)
    s = scenarios.load(SCENARIO[system])
    plant_values = {name: value for name, value, *_ in P.PARAMETERS}
    plant_values.update({k: v for k, v in s.parameters["plant"].items() if k in plant_values})
    plant = P.MODEL(**plant_values)
    law = _law(C, s.parameters["controller"])
    x = tuple(float(s.parameters["plant"].get(f"{name}_0", 0.0)) for name, *_ in P.STATE)
    history = []
    for k in range(steps):
        o = plant.outputs(*x)
        measured = (o[0], o[1], o[-2], o[-1])
        u = law.outputs(k * h, *measured)[0]
        law.advance(k * h, h, *measured)
        history.append(law.theta)
        x = plant.step(k * h, x, u, h)
    return law, x, history


@pytest.mark.parametrize("system", list(SCENARIO))
def test_certainty_equivalence_at_the_nominal_inertia_is_the_nominal_law(system):
    """At Mhat = M the certainty-equivalence (u, Hd, yd) is the standard law's with p = M qdot
    (1e-12), at random states around the equilibrium."""
    P, C = _modules(system)
    cv = {name: value for name, value, *_ in C.PARAMETERS}
    model, est = C.MODEL(**cv), C.ESTIMATOR_MODEL(**cv)
    M = inertia.nominal_inertia(P)
    q_star = P.EQUILIBRIUM
    rng = random.Random(11)
    for _ in range(50):
        q1, q2 = (q_star[0] + rng.uniform(-1, 1), q_star[1] + rng.uniform(-20, 20))
        v1, v2 = rng.uniform(-2, 2), rng.uniform(-50, 50)
        p = (M[0] * v1 + M[1] * v2, M[1] * v1 + M[2] * v2)
        got = est.ce_law(0.0, q1, q2, v1, v2, *M)
        want = model.law(0.0, q1, q2, *p)[:3]
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    # and it is not the law at another inertia (the comparison can fail)
    other = est.ce_law(0.0, q_star[0] + 0.1, q_star[1], 0.5, 1.0, 1.5 * M[0], M[1], M[2])
    assert abs(other[0] - model.law(0.0, q_star[0] + 0.1, q_star[1],
                                    M[0] * 0.5, M[2] * 1.0)[0]) > 1e-3


@pytest.mark.parametrize("system", list(SCENARIO))
def test_the_estimate_reaches_the_plants_inertia_and_stays_in_its_box(system):
    """The scenario's plant, 0.5 s: the DREM estimate is the plant's inertia (measured:
    reaction wheel M11 6.3e-6 and M22 1.2e-9 relative; flexible joint M11 1.3e-5, M22 6.4e-5,
    the trapezoid rule's error), M12 stays 0, and every estimate lies in the box."""
    law, _, history = _run(system, 500)
    for theta in history:
        assert all(a <= v <= b for a, v, b in zip(law.low, theta, law.high))
    true = TRUE[system]
    np.testing.assert_allclose([law.theta[0], law.theta[2]], [true[0], true[2]], rtol=2e-4)
    assert law.theta[1] == 0.0
    assert law.theta_hat == law.theta[0]
    # converged within the first 0.1 s and stays
    np.testing.assert_allclose([history[100][0], history[100][2]], [true[0], true[2]],
                               rtol=2e-4)


def test_the_reaction_wheels_conditions_are_decided_at_the_corners():
    """Reaction wheel: the conditions reduce to Mhat > 0 and lambda_hat_1 < 0, i.e.
    (m1 + m2) M22_hat < (m2 + m3) M12_hat (the IWIP's kind): they hold on a grid over the
    scenario's box and also over a box with M12 free, whose corners pass."""
    _, C = _modules("reaction_wheel")
    est = C.ESTIMATOR_MODEL(**{name: value for name, value, *_ in C.PARAMETERS})
    c = scenarios.load("reaction_wheel_inertia").parameters["controller"]
    for m11, m22 in itertools.product(np.linspace(c["M11_min"], c["M11_max"], 21),
                                      np.linspace(c["M22_min"], c["M22_max"], 21)):
        assert min(est.ce_conditions(m11, 0.0, m22)) > 0
    # lambda_hat_1 < 0 is (m2 + m3) M12 + I1 M22 > 0: a negative M12 below -I1 M22 / (m2 + m3)
    # fails it (I1 = 4.798e-3, m2 + m3 = 0.011202), however large M11
    edge = -4.798e-3 * 32e-6 / 0.011202
    assert min(est.ce_conditions(4.798e-3, 0.99 * edge, 32e-6)) > 0
    assert min(est.ce_conditions(4.798e-3, 1.01 * edge, 32e-6)) <= 0


def test_the_flexible_joints_box_check_and_where_it_refuses():
    """Flexible joint (M12 = 0): the conditions hold iff M22 <= 0.93 J_h or M11 < 1.5623e-3
    M22 / (M22 - 1.9565e-3), a set that shrinks as either entry grows, so the corner
    (M11_max, M22_max) decides a box. The scenario's box passes everywhere; 1.1 J_h with
    2 J_l is refused, naming the Hessian of Vd_hat."""
    _, C = _modules("flexible_joint")
    cv = {name: value for name, value, *_ in C.PARAMETERS}
    est = C.ESTIMATOR_MODEL(**cv)
    c = scenarios.load("flexible_joint_inertia").parameters["controller"]
    for m11, m22 in itertools.product(np.linspace(c["M11_min"], c["M11_max"], 21),
                                      np.linspace(c["M22_min"], c["M22_max"], 21)):
        assert min(est.ce_conditions(m11, 0.0, m22)) > 0
    for m22 in (1.9e-3, 2.1e-3, 2.205e-3, 2.31e-3, 3e-3):
        bound = 1.5623405e-3 * m22 / (m22 - 1.9565217e-3) if m22 > 1.9565217e-3 else math.inf
        for m11 in (0.5e-3, 5.9e-3, 0.0118, 0.0236):
            holds = min(est.ce_conditions(m11, 0.0, m22)) > 0
            if abs(m11 - bound) > 1e-4:
                assert holds == (m11 < bound), (m11, m22)
    with pytest.raises(ValueError, match=r"argmin Vd_hat = q\* \(Hessian leading minor 2\)"):
        _law(C, {**c, "M22_max": 2.31e-3})


def test_off_the_nominal_inertia_the_flexible_joints_design_keeps_its_equilibrium():
    """The flexible joint's Phi places Vd's stationary point at q* = (pi, pi) with the
    nominal lambda (a linear term in z); the design at another estimate subtracts
    grad Vd_hat(q*)^T (q - q*), so at the true inertia of its scenario (M11 = 1.5 J_l)
    u(q*, 0) is 0 for law = 1 and law = 2 (without the shift it would be 1.915 N.m), and
    the loop under law = 1 comes to rest at q*. The reaction wheel's Vd_hat has q* = 0 as
    its stationary point at any estimate without a shift."""
    _, C = _modules("flexible_joint")
    est = C.ESTIMATOR_MODEL(**{name: value for name, value, *_ in C.PARAMETERS})
    pi = math.pi
    for M in ((0.0059, 0.0, 0.0021), TRUE["flexible_joint"], (0.004, 1e-4, 0.002)):
        assert abs(est.ce_law(0.0, pi, pi, 0.0, 0.0, *M)[0]) < 1e-12, M
        assert abs(est.placed_law(0.0, pi, pi, 0.0, 0.0, *M)[0]) < 1e-12, M
    assert min(est.ce_conditions(*TRUE["flexible_joint"])) > 0
    law, x, _ = _run("flexible_joint", 3000)
    np.testing.assert_allclose([x[0] - pi, x[1] - pi], [0.0, 0.0], atol=1e-6)
    assert max(abs(x[2]), abs(x[3])) < 1e-6           # at rest there
    _, C = _modules("reaction_wheel")
    est = C.ESTIMATOR_MODEL(**{name: value for name, value, *_ in C.PARAMETERS})
    assert est.ce_law(0.0, 0.0, 0.0, 0.0, 0.0, *TRUE["reaction_wheel"])[0] == 0.0


@pytest.fixture(scope="module")
def compiler():
    if c_compiler() is None:
        pytest.skip("no C compiler for the native FMUs (Debian: apt-get install gcc)")


def _fmu_run(system, pair, stop=0.3):
    """The scenario's loop through the FMUs with law = 1 set explicitly (the adaptive run's
    parameters, then law = 1 with the measured rates): the merged result."""
    s = scenarios.load(SCENARIO[system])
    loop = s.loop
    params = loop.parameters(s, "adaptive", pair)
    params["controller"].update(law=1, input_coordinates=1)
    sim = CoSimulation(loop.component_fmus(pair), list(loop.connections), params)
    res = sim.run(stop=stop, step=s.step)
    assert res.status == "ok", res.message
    return res.merged()


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("system", list(SCENARIO))
def test_both_runtimes_run_the_law_bit_for_bit(described_fmus, compiler, system, fmi):
    """0.3 s of the scenario with law = 1: the pythonfmu and the native FMUs record the same
    columns bit for bit, and the controller's theta_hat is the plant's M11."""
    ref = _fmu_run(system, described_fmus(system, fmi=fmi, runtime="python"))
    got = _fmu_run(system, described_fmus(system, fmi=fmi, runtime="native"))
    assert got.dtype.names == ref.dtype.names and len(got) == len(ref) == 301
    for column in ref.dtype.names:
        np.testing.assert_array_equal(got[column], ref[column], err_msg=column)
    assert np.ptp(ref["u"]) > 0.0
    assert ref["theta_hat"][-1] == pytest.approx(TRUE[system][0], rel=2e-4)


def test_the_loops_shape_offers_the_run_estimating_as_the_loop_does():
    """A scenario is checked against the loop's shape, read from the description without
    designing it: the two systems offer the runs estimating and rates (the standard law fed the
    measurements) as their generated loops do, the M(q) systems (no [measured], M depending
    on q) neither."""
    from cosim.systems import generated as gen

    for system in SCENARIO:
        assert gen.shape(system).runs == tuple(loop_mod.get(system).runs)
        assert {"estimating", "rates"} <= set(gen.shape(system).runs)
        assert loop_mod.get(system).runs["rates"] == {
            comp: {**values, "input_coordinates": 1}
            for comp, values in loop_mod.get(system).runs["standard"].items()}
    for system in ("ball_and_beam", "cart_pole", "tora"):
        assert not {"estimating", "rates"} & set(gen.shape(system).runs)
    for name in SCENARIO.values():
        assert scenarios.load(name).runs == ("standard", "adaptive", "estimating", "rates")

"""IDA-PBC with integral action on the passive output (cosim.studies.integral): KI = 0 is the
standard loop (and reproduces docs/design.md section 11's numbers), the equilibria and the
linearisation against a Jacobian built by hand from docs/design.md sections 2-4, the
conserved C = xi - k q, and what a constant matched disturbance does to each law."""
import numpy as np
import pytest

from cosim.core import metrics
from cosim.studies import inertia
from cosim.studies import integral as I

MODS = inertia.modules()

# docs/design.md sections 2-4, by hand (printed digits)
I1, I2, BG = 0.04364045, 4.176e-4, 2.042792
GAMMA1, GAMMA2, KP, KV = 6.1284, 542.447, 0.0011, 1.98
MD_INV = np.array([[17.8308, 6.53085], [6.53085, 4.35391]])
YD_ROW = np.array([-1.0, 1.0]) @ MD_INV                  # (2.28): -11.2999, -2.17694
DM_SIM7 = np.array([[-22.0, -4.23832], [-4.23832, -0.816517]])   # D11 = -22


def _hand_jacobian(KI, dM):
    """d(ds/dt)/ds at the origin of s = (q1, q2, p1, p2, xi) for u = u_ida - KI xi."""
    Minv = np.diag([1 / I1, 1 / I2]) + dM
    du = np.array([GAMMA1 + KP * GAMMA2, KP, -KV * YD_ROW[0], -KV * YD_ROW[1], -KI])
    J = np.zeros((5, 5))
    J[0:2, 2:4] = Minv                       # qdot = (M^-1 + dM) p
    J[2] = -du
    J[2, 0] += BG                            # pdot1 = b g sin q1 - u
    J[3] = du                                # pdot2 = u
    J[4, 2:4] = YD_ROW                       # xi' = yd
    return J


@pytest.mark.parametrize("D11", [-22.0, 15.0, 0.0])
def test_ki_zero_is_the_standard_loop(D11):
    """With KI = 0 the plant part of the loop is inertia.closed_loop's "nominal" loop (the
    standard law fed the true momentum) on the same plant, to 1e-12."""
    loop = I.IntegralLoop(D11=D11, KI=0.0, mods=MODS)
    f = inertia.closed_loop(loop.M_true, "nominal", MODS)
    rng = np.random.default_rng(3)
    for _ in range(20):
        s = np.concatenate([rng.uniform(-1, 1, 1), rng.uniform(-50, 50, 1),
                            rng.uniform(-0.1, 0.1, 2), rng.uniform(-5, 5, 1)])
        np.testing.assert_allclose(loop.rhs(0.0, s)[:4], f(s[:4]), rtol=1e-12, atol=1e-12)


def test_structured_dM_is_the_scenarios():
    """dM of D11 = -22 is docs/design.md section 4's (-22, -4.23832, -0.816517)."""
    loop = I.IntegralLoop(D11=-22.0, mods=MODS)
    np.testing.assert_allclose(loop.dM, (DM_SIM7[0, 0], DM_SIM7[0, 1], DM_SIM7[1, 1]),
                               rtol=1e-5)


def test_standard_law_reproduces_design_section_11():
    """The sampled standard loop of simulation 11 settles in 3.60 s with 21.8 % overshoot and
    q2(60 s) below 1e-12 rad, docs/design.md section 11's table to its printed digits."""
    _, m = I.run("sim11", KI=0.0, mods=MODS)
    assert f"{m['settling_time']:.2f}" == "3.60"
    assert f"{m['overshoot']:.1f}" == "21.8"
    assert abs(m["final_q2"]) < 1e-12


def test_rk4_hold_agrees_with_solve_ivp_hold():
    """The held steps integrated by the plant's RK4 and by solve_ivp agree (0.3 s)."""
    loop = I.IntegralLoop(D11=-22.0, KI=I.ki_rule(0.3, MODS), mods=MODS)
    a = I.simulate(loop, (0.2, 0, 0, 0), 0.3, integrator="rk4")
    b = I.simulate(loop, (0.2, 0, 0, 0), 0.3, integrator="solve_ivp")
    for k in ("q1", "q2", "xi", "u"):
        np.testing.assert_allclose(a[k], b[k], rtol=0, atol=1e-9 * max(1, np.abs(b[k]).max()))


@pytest.mark.parametrize("KI", [0.0, 0.287, 2.87])
def test_linearisation_against_the_hand_jacobian(KI):
    """The Jacobian at the origin against the one built by hand from docs/design.md (its
    printed digits: 1e-4 relative), and their eigenvalues."""
    loop = I.IntegralLoop(D11=-22.0, KI=KI, mods=MODS)
    J, H = loop.jacobian(), _hand_jacobian(KI, DM_SIM7)
    scale = np.abs(H).max(axis=1, keepdims=True)           # each row's size
    assert np.all(np.abs(J - H) <= 1e-4 * scale)
    ev_loop = np.sort_complex(np.linalg.eigvals(J))
    ev_hand = np.sort_complex(np.linalg.eigvals(H))
    np.testing.assert_allclose(ev_loop, ev_hand, rtol=1e-3, atol=1e-5)


def test_integral_law_has_a_line_of_equilibria():
    """For KI != 0 the row (-k, 0, 0, 1) is a left null vector of the Jacobian (C = xi - k q
    conserved), so one eigenvalue is 0 and the others have negative real parts."""
    loop = I.IntegralLoop(D11=-22.0, KI=I.ki_rule(1.0, MODS), mods=MODS)
    J = loop.jacobian()
    c = np.array([-loop.k[0], -loop.k[1], 0.0, 0.0, 1.0])
    assert np.abs(c @ J).max() < 1e-6 * np.abs(J).max()
    ev = loop.eigenvalues()
    assert abs(ev[0]) < 1e-6
    assert np.all(ev[1:].real < -0.1)


@pytest.mark.parametrize("output", ["passive", "position"])
@pytest.mark.parametrize("C", [0.0, 0.37])
def test_equilibrium_is_an_equilibrium(output, C):
    """equilibrium() is a rest point of the loop with a disturbance, q1 = 0 and p = 0."""
    loop = I.IntegralLoop(D11=15.0, KI=0.861, d=0.01, mods=MODS, output=output)
    eq = I.equilibrium(loop, C)
    assert np.abs(loop.rhs(0.0, eq)).max() < 1e-12
    assert eq[0] == 0 and eq[2] == 0 and eq[3] == 0
    if output == "passive":
        assert I.casimir(loop, eq) == pytest.approx(C, abs=1e-12)
    else:
        assert eq[1] == 0.0


def test_casimir_is_conserved_along_the_continuous_loop():
    """C = xi - k q stays constant over a 5 s transient of the integral law (1e-9), while xi
    and q2 move by order 1."""
    loop = I.IntegralLoop(D11=-22.0, KI=0.861, d=0.01, mods=MODS)
    rec = I.simulate(loop, (0.2, 0, 0, 0), 5.0, hold=False)
    s = np.stack([rec[k] for k in ("q1", "q2", "p1", "p2", "xi")], axis=1)
    C = I.casimir(loop, s)
    assert np.ptp(rec["xi"]) > 0.01 and np.ptp(rec["q2"]) > 1.0
    assert np.ptp(C) < 1e-9


def _from_rest(KI, output="passive", stop=60.0):
    loop = I.IntegralLoop(D11=15.0, KI=KI, d=0.01, mods=MODS, output=output)
    rec = I.simulate(loop, (0.0, 0.0, 0.0, 0.0), stop, hold=False)
    return loop, rec, metrics.compute(rec)


def test_matched_disturbance_standard_law():
    """d = 0.01 N.m on simulation 11's plant from rest: the standard law takes q1 to 0 (the
    plant's own equilibrium condition) but leaves the wheel at q2 = -d/Kp = -9.09 rad."""
    _, rec, m = _from_rest(0.0)
    assert m["ultimate_bound_q1"] < 1e-6
    assert rec["q2"][-1] == pytest.approx(-0.01 / KP, rel=1e-3)


def test_passive_integral_does_not_reject_the_disturbance_from_q2():
    """The passive-output integral also takes q1 to 0, and only stiffens the wheel's offset to
    -d / (Kp - KI k2) (C = 0 from rest): smaller than the standard law's, never 0."""
    KI = I.ki_rule(1.0, MODS)
    loop, rec, m = _from_rest(KI)
    assert m["ultimate_bound_q1"] < 1e-6
    q2_star = -0.01 / (KP - KI * loop.k[1])
    assert rec["q2"][-1] == pytest.approx(q2_star, rel=1e-3)
    assert 0.1 < abs(q2_star) < 0.01 / KP


def test_position_integral_rejects_the_disturbance():
    """The integral of the position k0 q (a non-passive output) takes q2 to 0 as well."""
    _, rec, m = _from_rest(I.ki_rule_position(0.3, MODS), output="position")
    assert m["ultimate_bound_q1"] < 1e-6
    assert abs(rec["q2"][-1]) < 1e-3
    assert np.abs(rec["q2"]).max() > 0.1          # it was displaced first

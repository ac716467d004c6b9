"""controller.design: Md, Vd, gains from the thesis values; matching conditions with sympy."""
import math

import numpy as np
import pytest
import sympy as sp

from controller import DesignError, Gains, IDAPBCDesign
from controller.verify import matching_conditions, u_ida_general


@pytest.fixture(scope="module")
def design():
    return IDAPBCDesign()


def test_md_matches_design_card(design):
    np.testing.assert_allclose(np.array(design.Md),
                               [[0.12446, -0.18669], [-0.18669, 0.50972]], atol=1e-5)
    assert design.m1 + design.m2 < 0
    assert np.all(np.linalg.eigvalsh(np.array(design.Md)) > 0)


def test_defining_ratios(design):
    d = design
    np.testing.assert_allclose(d.m2 / (d.m1 + d.m2), d.gamma1 / d.bg, rtol=1e-13)
    np.testing.assert_allclose((d.m2 + d.m3) / (d.m1 + d.m2), -d.gamma2 * d.I2 / d.I1, rtol=1e-13)
    np.testing.assert_allclose(d.I2 * (d.m1 + d.m2) / d.det_Md, -d.K1 / d.Kp, rtol=1e-13)
    # Kp as it comes out of energy shaping (thesis 4.2.1 with the design card's signs)
    np.testing.assert_allclose(-d.K1 * d.det_Md / (d.I2 * (d.m1 + d.m2)), d.Kp, rtol=1e-13)


def test_gains_k1_to_k4_against_thesis(design):
    """k1, k2, k4 reproduce the thesis' 0.5967, 0.0011, 4.3103; k3 comes out 22.374, not 22.3632.

    k3 = -Kv K2 gamma2 / I1 with I1 = I_A + M L^2 = 0.0436405 from Table 4.2; the printed
    22.3632 corresponds to I1 = 0.043661. We keep the printed gains gamma1..K1 and Table 4.2.
    """
    np.testing.assert_allclose(design.k1, 0.5967, atol=5e-5)
    np.testing.assert_allclose(design.k2, 0.0011, rtol=1e-12)
    np.testing.assert_allclose(design.k4, 4.3103, atol=5e-5)
    np.testing.assert_allclose(design.k3, 22.3738, atol=5e-4)
    assert abs(design.k3 - 22.3632) / 22.3632 < 1e-3


def test_matching_conditions_symbolically(design):
    a, b, c = matching_conditions(design)
    assert a == 0 and c == 0
    q1, q2 = sp.symbols("q1 q2", real=True)
    coeffs = [abs(float(v)) for v in sp.Poly(b.subs(sp.sin(q1), sp.Symbol("s")),
                                              sp.Symbol("s"), q2).coeffs()]
    assert max(coeffs, default=0.0) < 1e-12 * design.bg


def test_u_ida_equals_general_law(design):
    rng = np.random.default_rng(0)
    for _ in range(50):
        x = rng.uniform([-1, -100, -0.1, -0.3], [1, 100, 0.1, 0.3])
        np.testing.assert_allclose(design.u_ida(*x), u_ida_general(design, *x),
                                   rtol=1e-11, atol=1e-13)


def test_passive_output_forms_agree(design):
    p1, p2 = 0.013, -0.07
    qd1, qd2 = p1 / design.I1, p2 / design.I2
    np.testing.assert_allclose(design.yd(p1, p2), design.K2 * (qd2 + design.gamma2 * qd1),
                               rtol=1e-12)
    G = np.array([-1.0, 1.0])
    np.testing.assert_allclose(design.yd(p1, p2), G @ np.linalg.solve(np.array(design.Md),
                                                                      [p1, p2]), rtol=1e-12)


def test_vd_has_its_minimum_at_the_origin(design):
    """design.Vd itself (not a copy of its formula) on a grid: the lowest value is at the
    origin, and its Hessian there by central differences is positive definite."""
    q1 = np.linspace(-math.pi + 1e-3, math.pi - 1e-3, 401)
    q2 = np.linspace(-400, 400, 401)
    V = np.array([[design.Vd(a, b) for a in q1] for b in q2])
    i = np.unravel_index(np.argmin(V), V.shape)
    assert abs(q1[i[1]]) < 0.02 and abs(q2[i[0]]) < 2.0
    assert design.Vd(0, 0) <= V.min() + 1e-9
    h = (1e-4, 1e-1)
    def d2(i, j):
        e = [np.eye(2)[i] * h[i], np.eye(2)[j] * h[j]]
        f = lambda x: design.Vd(*x)                     # noqa: E731
        return (f(e[0] + e[1]) - f(e[0] - e[1]) - f(-e[0] + e[1]) + f(-e[0] - e[1])) / (
            4 * h[i] * h[j])
    H = np.array([[d2(0, 0), d2(0, 1)], [d2(1, 0), d2(1, 1)]])
    assert np.all(np.linalg.eigvalsh((H + H.T) / 2) > 0)
    assert design.dVd_dq(0.0, 0.0) == (0.0, 0.0)


def test_potential_matching_by_finite_differences(design):
    """G_perp grad V = G_perp Md M^-1 grad Vd (2.22b) at random states, with both gradients
    taken by central differences of V = b g (cos q1 + 1) and of design.Vd: independent of
    the design's own gradient formulas (a wrong sign in z = q2 + gamma2 q1 breaks it)."""
    rng = np.random.default_rng(3)
    (m1, m2), (_, m3) = design.Md
    A = np.array([[m1, m2], [m2, m3]]) @ np.diag([1 / design.I1, 1 / design.I2])
    for _ in range(20):
        q = rng.uniform([-1.2, -300.0], [1.2, 300.0])
        hq = np.array([1e-6, 1e-3])
        grad_Vd = np.array([(design.Vd(*(q + hq[k] * np.eye(2)[k]))
                             - design.Vd(*(q - hq[k] * np.eye(2)[k]))) / (2 * hq[k])
                            for k in range(2)])
        V = lambda q1: design.bg * (math.cos(q1) + 1)        # noqa: E731
        grad_V = np.array([(V(q[0] + 1e-6) - V(q[0] - 1e-6)) / 2e-6, 0.0])
        lhs, rhs = np.sum(grad_V), np.sum(A @ grad_Vd)
        np.testing.assert_allclose(rhs, lhs, atol=1e-6 * design.bg)


@pytest.mark.parametrize("gains, condition", [
    (Gains(gamma1=1.0), "Md > 0"),             # gamma1 < b g (thesis: gamma1 > b g)
    (Gains(gamma2=-542.447), "Md > 0"),
    (Gains(K1=-1e-6), "Md > 0"),
    (Gains(Kv=0.0), "Kv"),
    (Gains(Kp=0.0), "Kp"),
])
def test_failed_designs_are_refused_with_the_condition(gains, condition):
    with pytest.raises(DesignError, match=condition):
        IDAPBCDesign(gains=gains)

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
    q1 = np.linspace(-math.pi + 1e-3, math.pi - 1e-3, 401)
    q2 = np.linspace(-400, 400, 401)
    Q1, Q2 = np.meshgrid(q1, q2)
    V = design.a * np.cos(Q1) + 0.5 * design.K1 * (Q2 + design.gamma2 * Q1) ** 2
    i = np.unravel_index(np.argmin(V), V.shape)
    assert abs(Q1[i]) < 0.02 and abs(Q2[i]) < 2.0
    assert design.Vd(0, 0) == pytest.approx(V.min(), abs=1e-6)
    H = np.array([[-design.a + design.K1 * design.gamma2 ** 2, design.K1 * design.gamma2],
                  [design.K1 * design.gamma2, design.K1]])
    assert np.all(np.linalg.eigvalsh(H) > 0)
    assert design.dVd_dq(0.0, 0.0) == (0.0, 0.0)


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

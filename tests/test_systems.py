"""The shipped system descriptions (cosim/systems/*.toml) and bad ones.

Every shipped description loads, designs and passes check(); the matching condition (2.22b)
holds numerically at random states; the flexible joint's u_ida, Hd and yd equal a hand
derivation; the reaction wheel's numbers are those of its source (bad descriptions:
test_system_refusals). docs/systems.md describes the systems."""
import math
import re
import tomllib

import numpy as np
import pytest
import sympy as sp

from controller import symbolic, system
from cosim.systems import descriptions
from tests.paths import ROOT, SYSTEMS, system_data

SHIPPED = sorted(p.stem for p in SYSTEMS.glob("*.toml"))


@pytest.fixture(scope="module")
def designs():
    """The shipped designs as the product derives them (gains of [design.target] solved)."""
    return {name: symbolic.design(descriptions.load(name)) for name in SHIPPED}


def _named(d):
    """The description's values by name: {"J_l": 0.0059, ...}."""
    return {str(k): v for k, v in d.values().items()}


def _states(d, n=20, seed=7):
    """``n`` random states around q*: q within 3 rad of q*, p = diag(M) qdot, |qdot| < 8 rad/s
    (diag(M) at q* for an M(q)). A coordinate of the operating region narrower than that is
    drawn inside the region (the same draw mapped onto it): Vd may be undefined outside (the
    partially linearised cart-pole's is a logarithm that ends where lambda_1 vanishes)."""
    rng = np.random.default_rng(seed)
    s, v = d.system, d.values()
    Mdiag = np.diag(d.numeric(s.M.subs(dict(zip(s.q, s.equilibrium))), v))
    narrow = {s.q.index(x): (lo, hi) for x, (lo, hi) in s.region.items()
              if hi - lo < 6.0}
    out = []
    for _ in range(n):
        q = np.array(s.equilibrium) + rng.uniform(-3, 3, s.n)
        for i, (lo, hi) in narrow.items():
            q[i] = lo + (q[i] - s.equilibrium[i] + 3) / 6 * (hi - lo)
        p = Mdiag * rng.uniform(-8, 8, s.n)
        out.append(np.concatenate([q, p]))
    return out


def _residual_functions(d, Vd):
    """``G_perp (grad V - Md M^-1 grad Vd)`` and the size of its two terms, as functions of
    (q, p), not simplified: each state shows what floating point makes of it."""
    s, v = d.system, d.values()
    grad = sp.Matrix([sp.diff(s.V, q) for q in s.q])
    grad_d = sp.Matrix([sp.diff(Vd, q) for q in s.q])
    left = (d.G_perp * grad)[0].subs(v)
    right = (d.G_perp * s.Md * d.Minv * grad_d)[0].subs(v)
    x = list(s.q + s.p)
    return sp.lambdify([x], left - right, "math"), sp.lambdify([x], abs(left) + abs(right), "math")


def test_the_three_systems_are_shipped():
    assert {"iwip", "flexible_joint", "reaction_wheel"} <= set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_description_designs_and_passes_check(designs, name):
    d = designs[name]
    s = d.system
    if d.numerical:         # a Chebyshev series: the residual at 200 states of the region
        assert d.numerical["potential matching residual"] <= 1e-10
    else:
        assert d.matching_residual() == 0
    report = d.check()
    assert min(report["Md_eigenvalues"]) > 0 and min(report["Kv_eigenvalues"]) > 0
    assert min(report["Vd_hessian_eigenvalues"]) > 0
    eig = np.array(report["closed_loop_eigenvalues"])
    assert len(eig) == 2 * s.n and np.all(eig.real < 0)
    # q* is an equilibrium the input can hold: G_perp grad V(q*) = 0
    at = {**d.values(), **dict(zip(s.q, s.equilibrium))}
    assert abs(float((d.G_perp * sp.Matrix([sp.diff(s.V, q) for q in s.q]))[0].subs(at))) \
        < 1e-12
    # every uncertainty case got its regressor from (3.27)
    assert sorted(d.regressors) == [c.phi for c in s.uncertainty]


@pytest.mark.parametrize("name, expected", [
    ("flexible_joint", [-10.442944, -10.442944, -37.438872, -37.438872]),
    ("reaction_wheel", [-10.250109, -10.250109, -3.632037, -3.632037]),
])
def test_closed_loop_eigenvalues_are_those_of_docs_systems_md(designs, name, expected):
    eig = np.array(designs[name].check()["closed_loop_eigenvalues"])
    np.testing.assert_allclose(sorted(eig.real), sorted(expected), rtol=1e-6)


@pytest.mark.parametrize("name", SHIPPED)
def test_matching_condition_holds_at_random_states(designs, name):
    d = designs[name]
    residual, size = _residual_functions(d, d.Vd)
    tolerance = 1e-10 if d.numerical else 1e-12      # a series: to its stated tolerance
    for x in _states(d):
        assert abs(residual(x)) <= tolerance * size(x), (x, residual(x), size(x))


def test_the_matching_test_can_fail(designs):
    """A Vd off the solution by 1e-6 q1^2 J/rad2 breaks the same test at every state."""
    d = designs["flexible_joint"]
    wrong = d.Vd + sp.Rational(1, 10**6) * d.system.q[0] ** 2
    residual, size = _residual_functions(d, wrong)
    assert all(abs(residual(x)) > 1e-9 * size(x) for x in _states(d))


def _flexible_joint_by_hand(P, q1, q2, p1, p2):
    """u_ida, Hd and yd of the flexible joint, written out by hand.

    V = mgh (1 - cos q1) + Ks/2 (q1 - q2)^2, M = diag(Jl, Jh), G = (0, 1)^T, so G_perp =
    (1, 0) and the potential matching equation (2.22b) is

        (m1/Jl) dVd/dq1 + (m2/Jh) dVd/dq2 = mgh sin q1 + Ks (q1 - q2).

    With l1 = m1/Jl, l2 = m2/Jh it is solved by
        Vd = -(mgh/l1) cos q1 + Ks (l1 + l2) q1^2 / (2 l1^2) - Ks q1 q2 / l1 + Phi(z),
    z = q2 - (l2/l1) q1 (l1 dz/dq1 + l2 dz/dq2 = 0), and the description's
    Phi(z) = (Ks pi / l1) z + kappa/2 (z - zs)^2, zs = pi (1 - l2/l1) (z at q* = (pi, pi)).
    u_ida = [grad V - Md M^-1 grad Vd]_2 - Kv yd, yd = [Md^-1 p]_2.
    """
    Jl, Jh, Ks, mgh = P["J_l"], P["J_h"], P["K_s"], P["m"] * P["g"] * P["h"]
    m1, m2, m3, kappa, Kv = P["m1"], P["m2"], P["m3"], P["kappa"], P["Kv"]
    l1, l2 = m1 / Jl, m2 / Jh
    z = q2 - l2 / l1 * q1
    zs = math.pi * (1 - l2 / l1)
    dPhi = Ks * math.pi / l1 + kappa * (z - zs)
    Vd = (-mgh / l1 * math.cos(q1) + Ks * (l1 + l2) * q1 ** 2 / (2 * l1 ** 2)
          - Ks * q1 * q2 / l1 + Ks * math.pi / l1 * z + kappa / 2 * (z - zs) ** 2)
    dVd1 = (mgh / l1 * math.sin(q1) + Ks * (l1 + l2) * q1 / l1 ** 2 - Ks * q2 / l1
            - l2 / l1 * dPhi)
    dVd2 = -Ks * q1 / l1 + dPhi
    # the hand solution solves the matching equation
    assert math.isclose(l1 * dVd1 + l2 * dVd2, mgh * math.sin(q1) + Ks * (q1 - q2),
                        rel_tol=1e-12, abs_tol=1e-12 * (abs(l1 * dVd1) + abs(l2 * dVd2)))
    det = m1 * m3 - m2 ** 2
    yd = (m1 * p2 - m2 * p1) / det
    Hd = (m3 * p1 ** 2 - 2 * m2 * p1 * p2 + m1 * p2 ** 2) / (2 * det) + Vd
    terms = [-Ks * (q1 - q2), -m2 / Jl * dVd1, -m3 / Jh * dVd2, -Kv * yd]
    return sum(terms), Hd, yd, sum(abs(t) for t in terms)


def test_flexible_joint_law_and_energy_equal_the_hand_derivation(designs):
    d = designs["flexible_joint"]
    s, v = d.system, d.values()
    x = list(s.q + s.p)
    u, Hd, yd = (sp.lambdify([x], e.subs(v), "math") for e in (d.u_ida[0], d.Hd, d.yd[0]))
    P = _named(d)
    for state in _states(d, seed=11):
        u_h, Hd_h, yd_h, scale = _flexible_joint_by_hand(P, *state)
        assert abs(u(state) - u_h) <= 1e-12 * scale, (state, u(state), u_h)
        assert math.isclose(Hd(state), Hd_h, rel_tol=1e-12)
        assert math.isclose(yd(state), yd_h, rel_tol=1e-12, abs_tol=1e-12)


def test_flexible_joint_regressors_are_the_hand_ones(designs):
    """Input disturbance: Phi = sin(w t); motor friction b_m: the plant's -b_m qdot2 enters
    the actuated channel, so Phi b_m = -b_m p2/Jh (u = u_ida - Phi theta_hat cancels it)."""
    d = designs["flexible_joint"]
    s = d.system
    t, w = s.t, s.parameters["w"].symbol
    r = d.regressors
    assert [(c, r[c].kind, r[c].theta) for c in r] == [(1, "input", "A"), (2, "friction", "b_m")]
    assert sp.simplify(r[1].Phi[0] - sp.sin(w * t)) == 0
    assert sp.simplify(r[2].Phi[0] + s.p[1] / s.parameters["J_h"].symbol) == 0


def test_the_sources_numbers():
    """Flexible joint: Groves & Serrani, Table 1 (b_m = Kg^2 Km^2 / Rm); reaction wheel:
    Spong, Corke & Lozano 2001, Table 1, whose d11 and mbar agree with its own l1, lc1, m1,
    m2, I1, I2 to 0.4 %."""
    fj = {k: v["value"] for k, v in system_data("flexible_joint")["parameters"].items()}
    assert (fj["J_l"], fj["J_h"], fj["K_s"], fj["m"], fj["h"]) == (0.0059, 0.0021, 1.61, 0.403,
                                                                     0.06)
    assert math.isclose(fj["b_m"], 70 ** 2 * 0.00767 ** 2 / 2.6, rel_tol=1e-8)
    rw = {k: v["value"] for k, v in system_data("reaction_wheel")["parameters"].items()}
    assert (rw["d11"], rw["I_2"], rw["mbar"]) == (4.83e-3, 32e-6, 38.7e-3)
    l1, lc1, m1, m2, I1, I2 = 0.125, 0.063, 0.020, 0.300, 47e-6, 32e-6
    assert math.isclose(rw["d11"], m1 * lc1 ** 2 + m2 * l1 ** 2 + I1 + I2, rel_tol=4e-3)
    assert math.isclose(rw["mbar"], m1 * lc1 + m2 * l1, rel_tol=4e-3)


def test_reaction_wheel_inertia_regressor_is_the_one_in_docs(designs):
    """docs/systems.md rewrites the designer's Phi of case 3 (dM = D11 v v^T) by hand:
    Phi = I1 mbar g det sin q1 / ((m1 + m2)(m2 + m3)) - I1 K1 det c q1 / (I_2^2 (m1 + m2)^2
    (m2 + m3)) + K1 det c q2 / (I_2 (m1 + m2)(m2 + m3)^2), c = I1 (m2 + m3)^2 + I_2 (m1 + m2)^2."""
    d = designs["reaction_wheel"]
    s, v = d.system, d.values()
    P = _named(d)
    I1, I2, mbar, g, K1 = P["I1"], P["I_2"], P["mbar"], P["g"], P["K1"]
    m1, m2, m3 = P["m1"], P["m2"], P["m3"]
    det, c = m1 * m3 - m2 ** 2, I1 * (m2 + m3) ** 2 + I2 * (m1 + m2) ** 2
    x = list(s.q + s.p)
    phi = sp.lambdify([x], d.regressors[3].Phi[0].subs(v), "math")
    for q1, q2, p1, p2 in _states(d, seed=5):
        terms = [I1 * mbar * g * det * math.sin(q1) / ((m1 + m2) * (m2 + m3)),
                 -I1 * K1 * det * c * q1 / (I2 ** 2 * (m1 + m2) ** 2 * (m2 + m3)),
                 K1 * det * c * q2 / (I2 * (m1 + m2) * (m2 + m3) ** 2)]
        assert abs(phi([q1, q2, p1, p2]) - sum(terms)) <= 1e-12 * sum(map(abs, terms))
    np.testing.assert_allclose(d.numeric(d.regressors[3].direction, v).ravel(),
                               [1.0, -(m1 + m2) / (m2 + m3)], rtol=1e-12)


def test_the_minimal_example_of_docs_systems_md_designs():
    """The TOML block of docs/systems.md: Vd = k/2 (q1 - q2)^2 + kp/2 q2^2, u_ida = -kp q2 -
    kv p2/J2, the friction regressor -p2/J2."""
    text = (ROOT / "docs" / "systems.md").read_text()
    block = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
    d = symbolic.design(system.from_dict(tomllib.loads(block), "<docs/systems.md>"))
    report = d.check()
    assert np.all(np.array(report["closed_loop_eigenvalues"]).real < 0)
    s = d.system
    k, kp, kv, J2 = (sp.Symbol(n, real=True) for n in ("k", "kp", "kv", "J2"))
    (q1, q2), (p1, p2) = s.q, s.p
    assert sp.simplify(d.Vd - (k / 2 * (q1 - q2) ** 2 + kp / 2 * q2 ** 2)) == 0
    assert sp.simplify(d.u_ida[0] - (-kp * q2 - kv * p2 / J2)) == 0
    assert sp.simplify(d.regressors[1].Phi[0] + p2 / J2) == 0

"""The shipped system descriptions (cosim/systems/*.toml) and bad ones.

Every shipped description loads, designs and passes check(); the matching condition (2.22b)
holds numerically at random states; the flexible joint's u_ida, Hd and yd equal a hand
derivation; the reaction wheel's numbers are those of its source; each bad description is
refused with one error naming the problem. docs/systems.md describes the systems."""
import copy
import math
import re
import tomllib

import numpy as np
import pytest
import sympy as sp

from controller import symbolic, system
from cosim.systems import descriptions
from tests.paths import ROOT, SYSTEMS

SHIPPED = sorted(p.stem for p in SYSTEMS.glob("*.toml"))


def _data(name):
    return tomllib.loads((SYSTEMS / f"{name}.toml").read_text())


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
    fj = {k: v["value"] for k, v in _data("flexible_joint")["parameters"].items()}
    assert (fj["J_l"], fj["J_h"], fj["K_s"], fj["m"], fj["h"]) == (0.0059, 0.0021, 1.61, 0.403,
                                                                     0.06)
    assert math.isclose(fj["b_m"], 70 ** 2 * 0.00767 ** 2 / 2.6, rel_tol=1e-8)
    rw = {k: v["value"] for k, v in _data("reaction_wheel")["parameters"].items()}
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


# -- bad descriptions ------------------------------------------------------------------------

def _entry(data, key):
    """``(table, name)`` of a dotted ``key`` ("model.M") in description data."""
    *path, last = key.split(".")
    table = data
    for part in path:
        table = table[part]
    return table, last


def _fj(**changes):
    """The flexible joint's data with ``changes`` ({"model.M": [...]}) applied."""
    data = copy.deepcopy(_data("flexible_joint"))
    for key, value in changes.items():
        table, name = _entry(data, key)
        table[name] = value
    return data


def _three_dof():
    """Two links in series behind the motor (a second elastic joint): n = 3, one input."""
    data = _fj(**{"model.M": [["J_l", "0", "0"], ["0", "J_l", "0"], ["0", "0", "J_h"]],
                  "model.V": "mgh*(1 - cos(q1)) + K_s/2*(q1 - q2)**2 + K_s/2*(q2 - q3)**2",
                  "model.G": [["0"], ["0"], ["1"]],
                  "model.R": [["0", "0", "0"], ["0", "0", "0"], ["0", "0", "b_m"]],
                  "design.Md": [["m1", "m2", "0"], ["m2", "m3", "0"], ["0", "0", "m3"]],
                  "design.Phi": "kappa/2*(z1**2 + z2**2)",
                  "coordinates.q": ["q1", "q2", "q3"], "coordinates.p": ["p1", "p2", "p3"],
                  "coordinates.equilibrium": [math.pi, math.pi, math.pi]})
    del data["coordinates"]["q1"], data["coordinates"]["q2"]
    data.pop("measured", None)           # the two encoders of the flexible joint's rig
    return data


BAD = [
    ("non-symmetric M", lambda: _fj(**{"model.M": [["J_l", "0.001"], ["0", "J_h"]]}),
     symbolic.DesignFailure, "M must be symmetric"),
    ("indefinite M", lambda: _fj(**{"model.M": [["J_l", "0"], ["0", "-J_h"]]}),
     symbolic.DesignFailure, "M > 0 fails: smallest eigenvalue -0.0021"),
    ("underactuation degree two", _three_dof,
     system.DescriptionError, "[model] G is 3 x 1: the underactuation degree must be one"),
    ("Phi with the wrong sign: a saddle at q*",
     lambda: _fj(**{"design.Phi": "K_s*pi/lambda1*z - kappa/2*(z - z_s)**2"}),
     symbolic.DesignFailure,
     "argmin Vd = q* fails: the Hessian of Vd at q* has eigenvalue -9.08397 <= 0"),
    ("Phi's linear term with the wrong sign: no stationary point at q*",
     lambda: _fj(**{"design.Phi": "-K_s*pi/lambda1*z + kappa/2*(z - z_s)**2"}),
     symbolic.DesignFailure, "argmin Vd = q* fails: grad Vd(q*) = [-30.3477"),
    ("friction on the unactuated link: not matched",
     lambda: _fj(**{"uncertainty": [{"kind": "friction", "theta": "b_l"}]}),
     symbolic.DesignFailure, "uncertainty 1 (friction, theta = b_l): the unmatched part (3.25)"),
    ("a measured coordinate that is not linear in q",
     lambda: _fj(**{"measured": {"a": {"q": "q1"}, "b": {"q": "sin(q2)"}}}),
     system.DescriptionError, "<a measured coordinate that is not linear in q>: [measured] "
                              "coordinates must be linear in q with constant coefficients"),
    ("a measured coordinate that is not a table",
     lambda: _fj(**{"measured": {"a": "q1", "b": {"q": "q2"}}}),
     system.DescriptionError, "<a measured coordinate that is not a table>: [measured] a needs "
                              "{ q = \"expression of q1, q2\" }"),
    ("measured coordinates that do not determine q",
     lambda: _fj(**{"measured": {"a": {"q": "q1 - q2"}, "b": {"q": "2*q2 - 2*q1"}}}),
     system.DescriptionError, "[measured] coordinates do not determine q"),
    ("one measured coordinate for two q",
     lambda: _fj(**{"measured": {"a": {"q": "q1"}}}),
     system.DescriptionError, "[measured] needs one coordinate per q (2), not 1"),
    ("an unknown parameter rule",
     lambda: _fj(**{"parameters.J_l": {"value": 1.0, "rule": "< 0"}}),
     system.DescriptionError, "[parameters] J_l: rule '< 0' must be one of '> 0', '>= 0'"),
    ("an initial state of the wrong length",
     lambda: _fj(**{"coordinates.initial": [0.0, 0.0]}),
     system.DescriptionError, "[coordinates] initial must be 4 numbers"),
    ("one model name for both FMUs",
     lambda: _fj(**{"fmus": {"plant": "Arm", "controller": "Arm"}}),
     system.DescriptionError, "[fmus] plant and controller need different names"),
    ("an inertia that depends on both coordinates",
     lambda: _fj(**{"model.M": [["J_l + q1*q2", "0"], ["0", "J_h"]]}),
     symbolic.DesignFailure, "<an inertia that depends on both coordinates>: M, Md and G may "
     "depend on one coordinate q_r only; they depend on q1, q2: outside the class (the "
     "kinetic matching equation (2.22a) is then a PDE, not an ODE in q_r)"),
    ("an inertia whose matching integral sympy cannot trust",
     lambda: _fj(**{"model.M": [["J_l + q2**2", "0"], ["0", "J_h"]]}),
     symbolic.DesignFailure, "cannot be integrated in closed form"),
    ("a closed-loop inertia that depends on p",
     lambda: _fj(**{"design.Md": [["m1 + p1**2", "m2"], ["m2", "m3"]]}),
     symbolic.DesignFailure, "Md must be constant (it depends on p1)"),
    ("an input matrix that depends on both coordinates",
     lambda: _fj(**{"model.G": [["0"], ["cos(q1 - q2)"]]}),
     symbolic.DesignFailure, "they depend on q1, q2: outside the class"),
    ("an input matrix of rank zero", lambda: _fj(**{"model.G": [["0"], ["0"]]}),
     symbolic.DesignFailure, "G must have full column rank 1 (rank 0)"),
    ("friction not linear in its theta",
     lambda: _fj(**{"model.R": [["0", "0"], ["0", "b_m**2"]],
                    "uncertainty": [{"kind": "friction", "theta": "b_m"}]}),
     symbolic.DesignFailure, "uncertainty 1 (friction, theta = b_m): R must be linear in b_m"),
    ("a potential perturbation not linear in its theta",
     lambda: _fj(**{"model.dV": "b_m**2*cos(q1)",
                    "uncertainty": [{"kind": "potential", "theta": "b_m"}]}),
     symbolic.DesignFailure, "uncertainty 1 (potential, theta = b_m): dV must be linear in b_m"),
    ("a ragged matrix", lambda: _fj(**{"model.R": [["0", "0"], ["b_m"]]}),
     system.DescriptionError, "<a ragged matrix>: [model] R must be a list of equally long rows"),
    ("an unknown key in a parameter",
     lambda: _fj(**{"parameters.J_l": {"value": 1.0, "colour": "red"}}),
     system.DescriptionError, "<an unknown key in a parameter>: unknown key(s) colour in "
                              "[parameters] J_l (known: description, rule, unit, value)"),
    ("a derived quantity that is not a name",
     lambda: _fj(**{"design.derived": {"2x": "1"}}),
     system.DescriptionError, "<a derived quantity that is not a name>: [design.derived]: "
                              "'2x' is not a name"),
    ("an expression naming an unknown symbol",
     lambda: _fj(**{"model.V": "mgh*(1 - cos(q1)) + K/2*(q1 - q2)**2"}),
     system.DescriptionError, "[model] V: 'mgh*(1 - cos(q1)) + K/2*(q1 - q2)**2' names unknown K"),
]


@pytest.mark.parametrize("label, make, error, words", BAD, ids=[b[0] for b in BAD])
def test_a_bad_description_gives_one_clear_error(label, make, error, words):
    """``words`` is in the message; where it starts with the path ``<label>``, it is the
    whole message."""
    with pytest.raises(error, match=re.escape(words)) as err:
        symbolic.design(system.from_dict(make(), f"<{label}>")).check()
    assert not words.startswith(f"<{label}>") or str(err.value) == words


# The loader's and the designer's refusals that name their culprit.

def test_a_matching_equation_without_solution_is_named():
    """Md = [[0, 0], [0, m3]]: G_perp Md M^-1 = 0 while G_perp grad V = mgh sin q1 +
    Ks (q1 - q2) != 0."""
    data = _fj(**{"design.Md": [["0", "0"], ["0", "m3"]], "design.derived": {},
                  "design.Phi": "kappa/2*z**2"})
    with pytest.raises(symbolic.DesignFailure,
                       match=re.escape("the matching equation (2.22b) has no solution")):
        symbolic.design(system.from_dict(data, "<no solution>"))


def test_a_two_dof_system_without_input_names_the_degree():
    data = _fj(**{"model.G": [[], []]})
    with pytest.raises(system.DescriptionError) as err:
        symbolic.design(system.from_dict(data, "<no input>"))
    assert "underactuation degree" in str(err.value)


def test_a_vanishing_characteristic_direction_is_named():
    """Reaction wheel with Md = [[0.01, -0.01], [-0.01, 0.02]] > 0 given by free symbols
    m1, m2, m3: lambda1 = (m1 + m2)/I1 = 0 at these values, and already at design time the
    matching equation, in the symbols, has no closed-form integral along its characteristics
    (the integrand is named)."""
    data = copy.deepcopy(_data("reaction_wheel"))
    data["design"]["gains"] = {"m1": {"value": 0.01}, "m2": {"value": -0.01},
                               "m3": {"value": 0.02}, "K1": {"value": 4e-6},
                               "Kv": {"value": 0.3}}
    data["design"]["derived"] = {}
    with pytest.raises(symbolic.DesignFailure) as err:
        symbolic.design(system.from_dict(data, "<lambda1 = 0>")).check()
    assert str(err.value) == (
        "<lambda1 = 0>: the matching equation cannot be integrated in closed form along its "
        "characteristics (integral of -g*mbar*sin(z + I_2*lambda_k*tau*(m1 + m2)/(I1*(m2 + "
        "m3))) d tau)")


@pytest.mark.parametrize("changes, words", [
    ({"coordinates.equilibirum": [0.0, 0.0]}, "unknown key(s) equilibirum in [coordinates]"),
    ({"model.disturbence": ["0"]}, "unknown key(s) disturbence in [model]"),
    ({"design.Kvv": [["1"]]}, "unknown key(s) Kvv in [design]"),
    ({"model.inputs": ["K_s"]}, "[model] inputs: name 'K_s' is used twice or reserved"),
    ({"design.gains.K": {"value": 1.0}}, "[design.gains]: name 'K' is used twice or reserved"),
    ({"parameters.q1_0": {"value": 1.0}}, "[parameters]: name 'q1_0' is used twice or reserved"),
    ({"name": "my joint"}, "name 'my joint' must be an identifier"),
])
def test_misspelt_keys_and_clashing_names_are_refused(changes, words):
    """A misspelt key inside a table is refused, not ignored with its default taken, and so
    is an input named like a parameter (it would replace the parameter in the
    linearisation)."""
    with pytest.raises(system.DescriptionError) as err:
        system.from_dict(_fj(**changes), "<typo>")
    assert words in str(err.value)


@pytest.mark.parametrize("key, where", [("parameters.J_l.unit", "[parameters] J_l"),
                                        ("design.gains.kappa.unit", "[design.gains] kappa")])
def test_an_unknown_unit_is_named_where_it_is_written(key, where):
    """The loader refuses a unit the FMUs cannot declare, naming the table and name, before
    any design (the check the FMUs' unit definitions make)."""
    from fmu_src.fmu_units import UNITS

    with pytest.raises(system.DescriptionError) as err:
        system.from_dict(_fj(**{key: "furlong"}), "<unit>")
    assert str(err.value) == (f"<unit>: {where}: unit 'furlong': 'furlong' is not one of "
                              f"{', '.join(UNITS)}")


def test_a_matched_potential_perturbation_gets_the_regressor_of_3_27():
    """dV = theta q2**2 / 2 on the actuated coordinate of the flexible joint (G = e2): by
    (3.27), Phi = -d/dtheta (G^T G)^-1 G^T grad dV = -q2, and (3.25) holds."""
    data = _fj(**{"model.dV": "b_m*q2**2/2",
                  "uncertainty": [{"kind": "potential", "theta": "b_m"}]})
    d = symbolic.design(system.from_dict(data, "<potential>"))
    (reg,) = d.regressors.values()
    q2 = d.system.q[1]
    assert reg.kind == "potential" and sp.simplify(reg.Phi[0] + q2) == 0


def test_numbers_in_a_description_keep_their_type_and_text_defaults():
    """A TOML number in an expression is taken as written (0.25 a Float, 2 an Integer); a
    parameter without unit or description has unit "1" and description "", a measured
    coordinate without description "". """
    data = _fj(**{"model.M": [[0.25, 0], [0, 2]], "parameters.J_l": {"value": 1.0},
                  "measured": {"a": {"q": "q1"}, "b": {"q": "q2", "description": "motor"}}})
    s = system.from_dict(data, "<numbers>")
    assert [m.description for m in s.measured] == ["", "motor"]
    assert s.M == sp.Matrix([[sp.Float(0.25), 0], [0, 2]]) and s.M[1, 1].is_Integer
    assert (s.parameters["J_l"].unit, s.parameters["J_l"].description) == ("1", "")


def _without(data, key):
    table, name = _entry(data, key)
    del table[name]
    return data


LOADER_REFUSALS = [
    (lambda: _fj(colour=1), "unknown key(s) colour"),
    (lambda: _fj(name="my arm"), "name 'my arm' must be an identifier (letters, digits, _): "
                                 "it names the FMUs and the generated modules"),
    (lambda: _fj(**{"coordinates.q": "q1"}), "[coordinates] q must be a list of names"),
    (lambda: _fj(**{"coordinates.p": ["p1"]}), "[coordinates] p must have as many names as q"),
    (lambda: _fj(**{"coordinates.equilibrium": [0]}),
     "[coordinates] equilibrium must be 2 numbers"),
    (lambda: _fj(fmus={"plant": "1Arm"}),
     "[fmus] plant = '1Arm' must be an identifier (the FMU's model name)"),
    (lambda: _without(_fj(), "model.V"), "[model] needs V"),
    (lambda: _fj(**{"model.M": [["J_l"]]}), "[model] M must be 2 x 2, not 1 x 1"),
    (lambda: _fj(**{"model.G": [["0"], ["1"], ["0"]]}),
     "[model] G must have 2 rows (one per coordinate), not 3"),
    (lambda: _fj(**{"model.inputs": ["tau", "tau2"]}),
     "[model] inputs must name the 1 columns of G"),
    (lambda: _fj(**{"model.disturbance": ["0", "0"]}),
     "[model] disturbance must be a list of 1 expressions"),
    (lambda: _without(_fj(), "design.Md"), "[design] needs Md"),
    (lambda: _fj(**{"design.Md": [["m1"]]}), "[design] Md must be 2 x 2, not 1 x 1"),
    (lambda: _fj(**{"design.Kv": [["1", "0"], ["0", "1"]]}),
     "[design] Kv must be 1 x 1, not 2 x 2"),
    (lambda: _fj(**{"design.Kv": [["1", "0"]]}), "[design] Kv must be 1 x 1, not 1 x 2"),
    (lambda: _fj(**{"parameters.J_l": {"value": "big"}}),
     "[parameters] J_l: value 'big' must be a number"),
    (lambda: _fj(measured={"a": {"q": "q1", "colour": 1}, "b": {"q": "q2"}}),
     "unknown key(s) colour in [measured] a (known: description, q)"),
    (lambda: _fj(uncertainty=["x"]), "[[uncertainty]] 1 must be a table"),
    (lambda: _fj(uncertainty=[{"kind": "wind", "theta": "b_m"}]),
     "[[uncertainty]] 1: kind 'wind' must be one of input, friction, inertia, potential"),
    (lambda: _fj(uncertainty=[{"kind": "friction"}]),
     "[[uncertainty]] 1: theta must name the estimated parameter"),
    (lambda: _fj(uncertainty=[{"kind": "input", "theta": "A"}]),
     "[[uncertainty]] 1: an input disturbance needs regressor = \"...\" (in t)"),
    (lambda: _fj(uncertainty=[{"kind": "friction", "theta": "zz"}]),
     "[[uncertainty]] 1: theta 'zz' must be a parameter"),
    (lambda: _fj(**{"parameters.z1": {"value": 1.0}}),
     "[parameters]: name 'z1' is used twice or reserved"),
    (lambda: _fj(**{"model.M": [["J_l", "xx"], ["xx", "J_h"]]}),
     "[model] M[0][1]: 'xx' names unknown xx"),
    (lambda: _fj(**{"design.Md": [["yy", "m2"], ["m2", "m3"]]}),
     "[design] Md[0][0]: 'yy' names unknown yy"),
    (lambda: _fj(**{"design.Phi": "kappa*zz"}), "[design] Phi: 'kappa*zz' names unknown zz"),
    (lambda: _fj(**{"design.Kv": [["vv"]]}), "[design] Kv[0][0]: 'vv' names unknown vv"),
    (lambda: _fj(uncertainty=[{"kind": "input", "theta": "A", "regressor": "sin(v*t)"}]),
     "[[uncertainty]] 1 regressor: 'sin(v*t)' names unknown v"),
    (lambda: _fj(**{"coordinates.equilibrium": "0"}),
     "[coordinates] equilibrium must be 2 numbers"),
    (_three_dof, "[model] G is 3 x 1: the underactuation degree must be one (m = n - 1 = 2 "
                 "inputs), not 2"),
]


def test_a_singular_closed_loop_inertia_is_refused():
    with pytest.raises(symbolic.DesignFailure) as err:
        symbolic.design(system.from_dict(_fj(**{"design.Md": [["m1", "m1"], ["m1", "m1"]]}),
                                         "<x>"))
    assert str(err.value) == "<x>: Md is singular (det(Md) = 0)"


@pytest.mark.parametrize("make, message", LOADER_REFUSALS, ids=[m for _, m in LOADER_REFUSALS])
def test_the_loader_refuses_with_the_whole_message(make, message):
    with pytest.raises(system.DescriptionError) as err:
        system.from_dict(make(), "<x>")
    assert str(err.value) == f"<x>: {message}"


def test_momentum_names_are_the_descriptions_or_p1_p2():
    named = system.from_dict(_fj(**{"coordinates.p": ["h1", "h2"]}), "<p>")
    assert [x.name for x in named.p] == ["h1", "h2"]
    data = _fj()
    data["coordinates"].pop("p", None)
    assert [x.name for x in system.from_dict(data, "<p>").p] == ["p1", "p2"]


def test_three_coordinates_and_two_inputs_get_z1_z2_and_u1_u2():
    """n = 3, m = 2 (the motor and a second actuator): the free coordinates are z1, z2 (Phi
    may use both) and the inputs, unnamed, are u1, u2."""
    data = _three_dof()
    data["model"]["G"] = [["0", "0"], ["1", "0"], ["0", "1"]]
    data["model"].pop("inputs", None)
    data["model"]["disturbance"] = ["0", "0"]
    data["design"]["Kv"] = [["1", "0"], ["0", "1"]]
    data["uncertainty"] = []
    s = system.from_dict(data, "<two inputs>")
    assert s.inputs == ("u1", "u2")
    assert {x.name for x in s.Phi.free_symbols} >= {"z1", "z2"}


def test_uncertainty_descriptions_are_kept_or_empty():
    s = system.from_dict(_fj(uncertainty=[
        {"kind": "friction", "theta": "b_m", "description": "motor friction"},
        {"kind": "input", "theta": "A", "regressor": "sin(w*t)"}]), "<x>")
    assert [c.description for c in s.uncertainty] == ["motor friction", ""]


def test_an_expression_that_does_not_parse_names_the_parser_error():
    with pytest.raises(system.DescriptionError) as err:
        system.from_dict(_fj(**{"model.V": "mgh*("}), "<x>")
    assert str(err.value).startswith("<x>: [model] V: cannot parse 'mgh*(' (TokenError: ")

"""The ball and beam (cosim/systems/ball_and_beam.toml; docs/systems.md section 6): a design
with M(q1), Md(q1). The law, Hd and yd equal a hand derivation written here (its
own sympy and numpy, not the designer's) at 200 random states to 1e-12; the matching
residuals vanish symbolically; Hd' = -Kv yd^2 along the nominal closed loop; the generated
runtime computes the same; systems outside the class and designs that fail a condition are
refused by name."""
import copy
import re
import tomllib

import numpy as np
import pytest
import sympy as sp

from controller import runtime, symbolic, system
from tests import hand_mq
from tests.paths import SYSTEMS

PATH = SYSTEMS / "ball_and_beam.toml"


@pytest.fixture(scope="module")
def design():
    return symbolic.design(system.load(PATH))


def _hand(values):
    """The hand derivation at the description's values: returns f(q1, q2, p1, p2) ->
    (u, Hd, yd, plant rhs with u) built from the ODE solved by hand.

    G = (0, 1)^T, G_perp = (1, 0). With r = sqrt(L^2 + q1^2): Md = c [[sqrt(2) r, r^2],
    [r^2, k2 r^3]], lambda = (G_perp Md M^-1)^T = (sqrt(2) c r, c), the characteristic
    dq2/dq1 = 1/(sqrt(2) r), z = q2 - asinh(q1/L)/sqrt(2); lambda . grad Vd = g sin q2 gives
    Vd = -(g/c) cos q2 + kp/2 z^2. J2 = j S, with j solved from (2.22a) (linear in j):
    j = -G_perp(grad(p^T M^-1 p) - Md M^-1 grad(p^T Md^-1 p)) / (2 G_perp S Md^-1 p)."""
    L, g, c, k2, kp, Kv = (values[k] for k in ("L", "g", "c", "k2", "kp", "Kv"))
    q1, q2, p1, p2 = sp.symbols("q1 q2 p1 p2", real=True)
    rr = sp.sqrt(L ** 2 + q1 ** 2)
    Md = c * sp.Matrix([[sp.sqrt(2) * rr, rr ** 2], [rr ** 2, k2 * rr ** 3]])
    det = Md[0, 0] * Md[1, 1] - Md[0, 1] ** 2
    Mdinv = sp.Matrix([[Md[1, 1], -Md[0, 1]], [-Md[0, 1], Md[0, 0]]]) / det
    Minv = sp.diag(1, 1 / (L ** 2 + q1 ** 2))
    p = sp.Matrix([p1, p2])
    z = q2 - sp.asinh(q1 / L) / sp.sqrt(2)
    Vd = -(g / c) * sp.cos(q2) + kp / 2 * z ** 2
    V = g * q1 * sp.sin(q2)
    H = (p.T * Minv * p)[0] / 2 + V
    Hd = (p.T * Mdinv * p)[0] / 2 + Vd
    return hand_mq.law((q1, q2, p1, p2), Minv, Md, Mdinv, H, Hd, Kv)


def _states(n=200, seed=22):
    """Random states on the beam: |q1| < 0.5 m, |q2| < 0.5 rad, |p| < 2."""
    rng = np.random.default_rng(seed)
    return [np.concatenate([rng.uniform(-0.5, 0.5, 1), rng.uniform(-0.5, 0.5, 1),
                            rng.uniform(-2, 2, 2)]) for _ in range(n)]


def _named(d):
    return {str(k): v for k, v in d.values().items()}


def test_matching_residuals_vanish_symbolically(design):
    d = design
    assert d.varying and d.system.q[d.r].name == "q1"
    assert d.kinetic_ode == 0
    assert d.kinetic_residual() == 0
    assert d.matching_residual() == 0


def test_law_energy_and_output_equal_the_hand_derivation(design):
    hand_mq.assert_law_equals(design, _hand(_named(design)), _states())


def test_gyroscopic_term_is_the_reductions(design):
    """The designer's j (from beta of the reduction) equals j solved from (2.22a) directly."""
    d = design
    s = d.system
    hand = _hand(_named(d))
    j = sp.lambdify(list(s.q) + list(s.p), d.J2[0, 1].subs(d.values()), "math")
    for state in _states(50):
        assert j(*state) == pytest.approx(hand(*state)[4], rel=1e-11, abs=1e-12)


def test_plant_and_energy_decay_along_the_nominal_loop(design):
    """The designer's plant is qdot = M^-1 p, pdot = -grad H + G u (b = 0), and along the
    closed loop u = u_ida: Hd' = grad Hd . x' = -Kv yd^2."""
    hand_mq.assert_energy_decays(design, _hand(_named(design)), _states(), _named(design)["Kv"])


def test_the_generated_runtime_computes_the_law(design, tmp_path):
    d = design
    ns = {}
    exec(compile(runtime.controller_module(d), "controller", "exec"), ns)
    vals = _named(d)
    model = ns["MODEL"](**{name: vals[name] for name, *_ in ns["PARAMETERS"]})
    pns = {}
    exec(compile(runtime.plant_module(d), "plant", "exec"), pns)
    plant = pns["MODEL"](**{name: vals.get(name, 0.0) for name, *_ in pns["PARAMETERS"]})
    hand = _hand(vals)
    Hd0 = model.law(0.0, 0.0, 0.0, 0.0, 0.0)[1] - hand(0.0, 0.0, 0.0, 0.0)[1]
    for state in _states(50):
        u, hd, yd = model.law(0.0, *state)
        hu, hhd, hyd, hrhs, _ = hand(*state)
        assert u == pytest.approx(hu, rel=1e-12, abs=1e-12)
        assert hd - Hd0 == pytest.approx(hhd, rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(plant.rhs(0.0, *state, hu), hrhs, rtol=1e-12, atol=1e-12)
    assert all(c > 0 for c in model.conditions())
    strict = len(pns["CONDITIONS"])                   # then the minors of R, >= 0
    assert all(c > 0 for c in plant.conditions()[:strict])
    assert all(c >= 0 for c in plant.conditions()[strict:])


def test_check_reports_the_region_and_the_closed_loop(design):
    report = design.check()
    assert report["region"] == {"q1": [-0.5, 0.5]}
    assert report["Md_region_min_eigenvalue"] > 0
    eig = np.array(report["closed_loop_eigenvalues"])
    assert np.all(eig.real < 0)


def _data():
    return tomllib.loads(PATH.read_text())


def _with(**changes):
    data = copy.deepcopy(_data())
    for key, value in changes.items():
        table, _, name = key.rpartition(".")
        target = data
        for part in table.split(".") if table else []:
            target = target[part]
        if value is None:
            target.pop(name)
        else:
            target[name] = value
    return data


@pytest.mark.parametrize("changes, error, words", [
    ({"design.Md": [["c*sqrt(L**2 + q1**2)", "c*(L**2 + q1**2)"],
                    ["c*(L**2 + q1**2)", "k2*c*(L**2 + q1**2)**(3/2)"]]},
     symbolic.DesignFailure, "the kinetic matching equation (2.22a) fails"),
    ({"model.M": [["1", "0"], ["0", "L**2 + q1**2 + q2**2"]]},
     symbolic.DesignFailure, "they depend on q1, q2: outside the class"),
    ({"uncertainty": [{"kind": "inertia", "theta": "D11"}]},
     symbolic.DesignFailure, "regressor is not defined for M(q)"),
    ({"design.region": None}, symbolic.DesignFailure, "needs an operating region"),
    ({"design.region": {"q3": [0, 1]}}, system.DescriptionError, "'q3' is not a coordinate"),
    ({"design.region": {"q1": [1, 0]}}, system.DescriptionError, "low must be below high"),
    pytest.param(         # 35 s of design; the cart-pole's check names the same failure
        {"design.Md": [["sqrt(2)*c*sqrt(L**2 + q1**2)", "c*(L**2 + q1**2)"],
                       ["c*(L**2 + q1**2)", "c*(L**2 + q1**2)**(3/2)*(k2 - 30*q1**2)"]]},
        symbolic.DesignFailure, "Md loses definiteness there; Md > 0 holds on the grid for q1 "
                                "in [-0.49, 0.49]", marks=pytest.mark.slow),
])
def test_refusals_name_the_condition(changes, error, words):
    with pytest.raises(error, match=re.escape(words)):
        symbolic.design(system.from_dict(_with(**changes), "<bb>")).check()


def test_the_kinetic_refusal_names_the_ode_residual():
    bad = _with(**{"design.Md": [["c*sqrt(L**2 + q1**2)", "c*(L**2 + q1**2)"],
                                 ["c*(L**2 + q1**2)", "k2*c*(L**2 + q1**2)**(3/2)"]]})
    with pytest.raises(symbolic.DesignFailure) as err:
        symbolic.design(system.from_dict(bad, "<bb>"))
    assert "G_perp A G_perp^T = -c**2*q1 != 0" in str(err.value)


def test_underactuation_degree_two_is_refused():
    data = _with(**{"coordinates.q": ["q1", "q2", "q3"], "coordinates.p": ["p1", "p2", "p3"],
                    "coordinates.equilibrium": [0.0, 0.0, 0.0],
                    "coordinates.units": ["m", "rad", "rad"],
                    "coordinates.initial": [0.0] * 6,
                    "model.M": [["1", "0", "0"], ["0", "L**2 + q1**2", "0"], ["0", "0", "1"]],
                    "model.G": [["0"], ["1"], ["0"]]})
    with pytest.raises(system.DescriptionError, match="the underactuation degree must be one"):
        system.from_dict(data, "<bb3>")


def _with_potential(dV):
    data = copy.deepcopy(_data())
    data["parameters"]["Bk"] = {"value": 0.0, "unit": "1", "description": "potential perturbation"}
    data["model"]["dV"] = dV
    data["uncertainty"].append({"kind": "potential", "theta": "Bk"})
    return system.from_dict(data, "<bb+potential>")


def test_a_potential_case_with_m_of_q():
    """The potential case of (3.27) with M(q): a spring on the beam, dV = Bk q2^2/2, acts
    where the input does, so Phi = -q2 (u_adapt = Bk_hat q2 cancels -Bk q2); a perturbed
    gravity on the ball, dV = Bk q1 sin q2, is unmatched and refused naming (3.25)."""
    d = symbolic.design(_with_potential("Bk*q2**2/2"))
    case = d.regressors[3]
    assert case.kind == "potential" and case.theta == "Bk"
    (q2,) = case.Phi.free_symbols               # the designer's q2 (with its assumptions)
    assert str(q2) == "q2" and sp.simplify(case.Phi[0, 0] + q2) == 0
    with pytest.raises(symbolic.DesignFailure, match=re.escape("the unmatched part (3.25)")):
        symbolic.design(_with_potential("Bk*q1*sin(q2)"))

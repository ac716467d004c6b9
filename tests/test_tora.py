"""The TORA with the RTAC numbers (cosim/systems/tora.toml; docs/systems.md section 8), a design
with M(q2), Md(q2): the law, Hd and yd equal a hand derivation written here (own
sympy and numpy) at 200 random states to 1e-12; the matching residuals vanish symbolically;
Hd' = -Kv yd^2 along the nominal loop; check() passes over one rotor turn."""
import numpy as np
import pytest
import sympy as sp

from controller import symbolic, system
from tests import hand_mq
from tests.paths import SYSTEMS

PATH = SYSTEMS / "tora.toml"


@pytest.fixture(scope="module")
def design():
    return symbolic.design(system.load(PATH))


def _hand(vals):
    """By hand: M = [[m11, m12 c], [m12 c, m22]] (c = cos q2), V = ks q1^2/2, G = (0, 1)^T.
    Md11 = a1 (the kinetic ODE), Md12 = a1 (kz m12 c - m22)/(kz m11 - m12 c) makes
    lambda_1/lambda_2 = -kz, so z = q1 + kz q2 and, along the characteristics,
    Vd = -(ks/a1)(kz m11 q1 q2 + kz^2 m11 q2^2/2 - m12 q1 sin q2 + kz m12 c) + kp/2 z^2;
    j from (2.22a) (linear in j)."""
    mc, mp, ecc, Jr, ks, a1, kz, m22_0, kp, Kv = (
        vals[k] for k in ("mc", "mp", "ecc", "Jr", "ks", "a1", "kz", "m22_0", "kp", "Kv"))
    m11, m12, m22 = mc + mp, mp * ecc, Jr + mp * ecc ** 2
    q1, q2, p1, p2 = sp.symbols("q1 q2 p1 p2", real=True)
    c = sp.cos(q2)
    M = sp.Matrix([[m11, m12 * c], [m12 * c, m22]])
    md12 = a1 * (kz * m12 * c - m22) / (kz * m11 - m12 * c)
    Md = sp.Matrix([[a1, md12], [md12, md12 ** 2 / a1 + m22_0]])
    def inv2(X):                     # the 2x2 inverse by its formula (no sympy float blow-up)
        return sp.Matrix([[X[1, 1], -X[0, 1]], [-X[1, 0], X[0, 0]]]) / (
            X[0, 0] * X[1, 1] - X[0, 1] * X[1, 0])

    Minv, Mdinv = inv2(M), inv2(Md)
    p = sp.Matrix([p1, p2])
    z = q1 + kz * q2
    Vd = (-(ks / a1) * (kz * m11 * q1 * q2 + kz ** 2 * m11 * q2 ** 2 / 2
                        - m12 * q1 * sp.sin(q2) + kz * m12 * c) + kp / 2 * z ** 2)
    H = (p.T * Minv * p)[0] / 2 + ks * q1 ** 2 / 2
    Hd = (p.T * Mdinv * p)[0] / 2 + Vd
    at = hand_mq.law((q1, q2, p1, p2), Minv, Md, Mdinv, H, Hd, Kv)
    return lambda *x: at(*x)[:4]


def _states(n=200, seed=7):
    rng = np.random.default_rng(seed)
    return [np.concatenate([rng.uniform(-0.05, 0.05, 1), rng.uniform(-3.1, 3.1, 1),
                            rng.uniform(-0.2, 0.2, 1), rng.uniform(-0.02, 0.02, 1)])
            for _ in range(n)]


def _named(d):
    return {str(k): v for k, v in d.values().items()}


def test_matching_residuals_vanish_symbolically(design):
    assert design.varying and design.kinetic_ode == 0
    assert design.kinetic_residual() == 0 and design.matching_residual() == 0
    assert sp.simplify(design.z[0] - (design.system.q[0]
                                      + sp.Symbol("kz", real=True) * design.system.q[1])) == 0


def test_law_energy_and_output_equal_the_hand_derivation(design):
    hand_mq.assert_law_equals(design, _hand(_named(design)), _states())


def test_energy_decays_along_the_nominal_loop(design):
    hand_mq.assert_energy_decays(design, _hand(_named(design)), _states(100),
                                 _named(design)["Kv"], frictions=("b_r",))


def test_check_passes_over_one_rotor_turn(design):
    report = design.check()
    assert report["region"] == {"q2": [-3.15, 3.15]}
    assert report["Md_region_min_eigenvalue"] > 0.2
    assert min(report["Vd_hessian_eigenvalues"]) > 0
    assert all(ev.real < 0 for ev in report["closed_loop_eigenvalues"])

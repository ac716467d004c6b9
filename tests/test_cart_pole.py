"""The cart-pole in its partially linearised model (cosim/systems/cart_pole.toml;
docs/systems.md section 7), a design with M(q1), Md(q1): the law, Hd and yd equal a
hand derivation written here (own sympy and numpy) at 200 random states to 1e-12; the
matching residuals vanish symbolically; Hd' = -Kv yd^2 along the nominal loop; Md loses
definiteness at |q1| = pi/2, which check() names when the region reaches it."""
import copy
import re
import tomllib

import numpy as np
import pytest
import sympy as sp

from controller import symbolic, system
from tests import hand_mq
from tests.paths import SYSTEMS

PATH = SYSTEMS / "cart_pole.toml"


@pytest.fixture(scope="module")
def design():
    return symbolic.design(system.load(PATH))


def _hand(vals):
    """By hand: M = [[1, b c], [b c, m3]] (c = cos q1), V = a cos q1, G = (0, 1)^T. The second
    factor of the kinetic ODE with m11 = alpha c^3 gives m12 = alpha c^2 (3 m3 - b^2 c^2)/(2b);
    lambda = (-alpha c^3/2, 3 alpha c^2/(2b)), z = q2 + (3/b) ln(sec q1 + tan q1),
    Vd = a/(alpha c^2) + kp/2 z^2; j from (2.22a) (linear in j)."""
    l, g, m3, alpha, m22_0, kp, Kv = (vals[k] for k in
                                      ("l", "g", "m3", "alpha", "m22_0", "kp", "Kv"))
    a, b = g / l, 1 / l
    q1, q2, p1, p2 = sp.symbols("q1 q2 p1 p2", real=True)
    c = sp.cos(q1)
    M = sp.Matrix([[1, b * c], [b * c, m3]])
    m11 = alpha * c ** 3
    m12 = alpha * c ** 2 * (3 * m3 - b ** 2 * c ** 2) / (2 * b)
    Md = sp.Matrix([[m11, m12], [m12, m12 ** 2 / m11 + m22_0]])
    Minv = M.inv()
    Mdinv = Md.inv()
    p = sp.Matrix([p1, p2])
    z = q2 + (3 / b) * sp.log(1 / c + sp.tan(q1))
    Vd = a / (alpha * c ** 2) + kp / 2 * z ** 2
    H = (p.T * Minv * p)[0] / 2 + a * c
    Hd = (p.T * Mdinv * p)[0] / 2 + Vd
    at = hand_mq.law((q1, q2, p1, p2), Minv, Md, Mdinv, H, Hd, Kv)
    return lambda *x: at(*x)[:4]


def _states(n=200, seed=5):
    rng = np.random.default_rng(seed)
    return [np.concatenate([rng.uniform(-1.2, 1.2, 1), rng.uniform(-2, 2, 1),
                            rng.uniform(-2, 2, 2)]) for _ in range(n)]


def _named(d):
    return {str(k): v for k, v in d.values().items()}


def test_matching_residuals_vanish_symbolically(design):
    assert design.varying and design.kinetic_ode == 0
    assert design.kinetic_residual() == 0 and design.matching_residual() == 0


def test_law_energy_and_output_equal_the_hand_derivation(design):
    hand_mq.assert_law_equals(design, _hand(_named(design)), _states())


def test_energy_decays_along_the_nominal_loop(design):
    hand_mq.assert_energy_decays(design, _hand(_named(design)), _states(100),
                                 _named(design)["Kv"], frictions=("b_c",))


def test_check_names_where_md_loses_definiteness():
    data = tomllib.loads(PATH.read_text())
    data = copy.deepcopy(data)
    data["design"]["region"] = {"q1": [-2.0, 2.0]}
    with pytest.raises(symbolic.DesignFailure, match=re.escape("Md loses definiteness there; "
                                                               "Md > 0 holds on the grid for q1 "
                                                               "in [-1.56, 1.56]")):
        symbolic.design(system.from_dict(data, "<cp>")).check()


@pytest.mark.slow         # 40 s: two designs; test_check_names_where_md_loses_definiteness stays
def test_idapbc_design_reports_where_md_loses_definiteness(tmp_path, capsys):
    """What `idapbc design` prints: over the shipped region (|q1| <= 1.2) the design passes
    and names the smallest eigenvalue of Md there; a copy whose region reaches |q1| = pi/2
    is refused, naming the first point where Md fails and the interval where it holds."""
    from cosim import cli

    assert cli.main(["design", "cart_pole"]) == 0
    out = capsys.readouterr().out
    assert "over the region {'q1': [-1.2, 1.2]}" in out
    assert "its smallest eigenvalue is 0.0114477" in out
    text = PATH.read_text().replace('name = "cart_pole"', 'name = "wide_cart_pole"')
    text = text.replace("region = { q1 = [-1.2, 1.2] }", "region = { q1 = [-2.0, 2.0] }")
    (tmp_path / "wide.toml").write_text(text)
    assert cli.main(["design", str(tmp_path / "wide.toml")]) == 2
    err = capsys.readouterr().err
    assert "Md(q) > 0 fails on the region q1 in [-2, 2]" in err
    assert "Md > 0 holds on the grid for q1 in [-1.56, 1.56]" in err

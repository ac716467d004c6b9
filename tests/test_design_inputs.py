"""What users write, designed: the cart-pole in physical parameters (with the normalised
names derived, and written out), units composed of SI units, integrands sympy integrates
only in another form, ``idapbc design --set``, and the TORA's design report.

The physical cart-pole (mc = 1 kg, mp = 0.1 kg, l = 0.5 m) is checked against a hand
derivation of its own: ``M = c M_n`` with ``c = mp l^2`` and ``M_n`` the normalised model
(``b = 1/l``, ``m3 = (mc + mp)/(mp l^2)``, ``a = g/l``); the kinetic ODE is homogeneous in M, so
the normalised ``Md`` solves it, and ``lambda = lambda_n / c``, ``s = c s_n`` give
``Vd = c^2 a / (alpha cos^2 q1) + kp z^2 / 2`` with the normalised ``z``.
"""
import dataclasses
import tomllib
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import quad

from controller import calculus, series, symbolic, system, values
from cosim import cli
from cosim.fmus.build import build_fmus
from cosim.systems import descriptions, design_report, generated
from fmu_src.fmu_units import UNITS, base_units
from tests import hand_mq

HERE = Path(__file__).resolve().parent / "descriptions"
DERIVED, PHYSICAL = HERE / "cart_pole_derived.toml", HERE / "cart_pole_written_out.toml"


@pytest.fixture(scope="module")
def physical():
    return {path.stem: symbolic.design(system.load(path)) for path in (DERIVED, PHYSICAL)}


def _hand(vals):
    mc, mp, l, g = (vals[k] for k in ("mc", "mp", "l", "g"))
    alpha, m22_0, kp, Kv = (vals[k] for k in ("alpha", "m22_0", "kp", "Kv"))
    a, b, m3, scale = g / l, 1 / l, (mc + mp) / (mp * l ** 2), mp * l ** 2
    q1, q2, p1, p2 = sp.symbols("q1 q2 p1 p2", real=True)
    c = sp.cos(q1)
    M = scale * sp.Matrix([[1, b * c], [b * c, m3]])
    m11 = alpha * c ** 3
    m12 = alpha * c ** 2 * (3 * m3 - b ** 2 * c ** 2) / (2 * b)
    Md = sp.Matrix([[m11, m12], [m12, m12 ** 2 / m11 + m22_0]])
    Minv, Mdinv, p = M.inv(), Md.inv(), sp.Matrix([p1, p2])
    z = q2 + (3 / b) * sp.log(1 / c + sp.tan(q1))
    Vd = scale ** 2 * a / (alpha * c ** 2) + kp / 2 * z ** 2
    H = (p.T * Minv * p)[0] / 2 + scale * a * c
    Hd = (p.T * Mdinv * p)[0] / 2 + Vd
    at = hand_mq.law((q1, q2, p1, p2), Minv, Md, Mdinv, H, Hd, Kv)
    return lambda *x: at(*x)[:4]


@pytest.mark.parametrize("name", ["cart_pole_derived", "cart_pole_written_out"])
def test_the_physical_cart_pole_designs_and_its_law_is_the_hand_one(physical, name):
    """Both forms design (the derived one refused before: its kinetic ODE holds only through
    b = 1/l); u_ida, Hd and yd equal the hand derivation at 100 random states to 1e-12,
    both matching residuals vanish, and check() passes."""
    d = physical[name]
    assert d.kinetic_residual() == 0 and d.matching_residual() == 0
    vals = {str(k): x for k, x in d.values().items()}
    rng = np.random.default_rng(11)
    states = [np.concatenate([rng.uniform(-1.2, 1.2, 1), rng.uniform(-2, 2, 3)])
              for _ in range(100)]
    hand_mq.assert_law_equals(d, _hand(vals), states)
    d.check()


def test_both_forms_of_the_physical_cart_pole_have_the_same_closed_loop(physical):
    """The derived-name and written-out descriptions are one plant and one Md: their
    linearised loops have the same eigenvalues (to 1e-9), all in the left half-plane."""
    ev = [np.sort_complex(physical[k].eigenvalues()) for k in sorted(physical)]
    np.testing.assert_allclose(ev[0], ev[1], rtol=1e-9)
    assert np.all(ev[0].real < 0)


def _with_unit(tmp_path, unit):
    path = tmp_path / "cart_pole_unit.toml"
    text = PHYSICAL.read_text().replace('name = "cart_pole_written_out"', 'name = "cart_pole_unit"')
    path.write_text(text.replace('unit = "N.s/m"', f'unit = "{unit}"'))
    return path


def test_design_refuses_a_unit_outside_the_table_in_one_line(tmp_path, capsys):
    """``N.s/furlong``: refused by ``idapbc design`` when the description is loaded (exit 2,
    one line naming the parameter and the unknown name), before any design."""
    code = cli.main(["design", str(_with_unit(tmp_path, "N.s/furlong"))])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "[parameters] b_c: unit 'N.s/furlong': 'furlong' is not one of" in err


@pytest.mark.parametrize("unit, exponents", [
    ("N.s/m", {"kg": 1, "s": -1}), ("N/m", {"kg": 1, "s": -2}),
    ("W", {"kg": 1, "m": 2, "s": -3}), ("kg.m2/(s.rad)", {"kg": 1, "m": 2, "s": -1, "rad": -1}),
    ("m.s-2", {"m": 1, "s": -2}), ("1/(kg.m2)", {"kg": -1, "m": -2}), ("m/m", {})])
def test_composed_units_have_their_si_exponents(unit, exponents):
    """Exponents worked out by hand from N = kg m s^-2, J = N m, W = J/s."""
    assert base_units(unit) == exponents


@pytest.mark.parametrize("unit, words", [
    ("furlong", "'furlong' is not one of"), ("N/", "a factor is missing"),
    ("(kg", "parenthesis is not closed"), ("N m", "unexpected 'm'"), ("kg..m", "unexpected '.'")])
def test_malformed_units_are_refused_naming_the_part(unit, words):
    with pytest.raises(ValueError) as err:
        base_units(unit)
    assert words in str(err.value) and repr(unit) in str(err.value)


def test_a_composed_unit_reaches_the_fmu_with_its_base_exponents(tmp_path):
    """The physical cart-pole's plant FMU (FMI 2.0) declares b_c in N.s/m with the
    UnitDefinition kg = 1, s = -1, and every existing unit keeps its definition."""
    loop = generated.loop_for(str(PHYSICAL))
    plant = build_fmus(tmp_path, [loop.components["plant"]], loop=loop)[loop.components["plant"]]
    root = ET.fromstring(zipfile.ZipFile(plant).read("modelDescription.xml"))
    units = {u.get("name"): dict(u.find("BaseUnit").attrib) for u in root.iter("Unit")}
    assert units["N.s/m"] == {"kg": "1", "s": "-1"}
    for name, base in units.items():
        assert base == {k: str(e) for k, e in base_units(name).items()}
    b_c = next(v for v in root.iter("ScalarVariable") if v.get("name") == "b_c")
    assert b_c.find("Real").get("unit") == "N.s/m"


def test_the_vocabulary_is_the_si_units_a_mechanical_description_needs():
    assert set(UNITS) == {"kg", "m", "s", "rad", "N", "J", "W"}


def test_an_antiderivative_complex_at_the_equilibrium_is_made_real():
    """-3 (k cos q1 + 2 m)/(b k cos^2 q1), the characteristic of a cart-pole after partial
    feedback linearisation: simplified first, sympy integrates it through tan(q1/2) to an
    antiderivative with log(tan(q1/2) - 1), complex at q1* = 0. Its derivative is the
    integrand, which ``simplify`` does not show and the abstracted zero test does (logs as
    symbols, q1 = 2 w); the designer's antiderivative is real on the region (the log's
    argument negated) and its derivative is the integrand at 50 random points (central
    differences, to 1e-6)."""
    data = tomllib.loads(DERIVED.read_text())
    data["parameters"].update({n: {"value": x, "unit": "1", "rule": "> 0"}
                               for n, x in (("k", 1.3), ("m", 0.4), ("bb", 2.0))})
    s = system.from_dict(data, "<integrand>")
    q1 = s.q[0]
    k, m, bb = (s.parameters[n].symbol for n in ("k", "m", "bb"))
    integrand = -3 * (k * sp.cos(q1) + 2 * m) / (bb * k * sp.cos(q1) ** 2)
    to, _ = values.positive(s)
    naive = sp.integrate(sp.simplify(integrand.xreplace(to)), q1)
    at = {to[x.symbol]: x.value for x in s.parameters.values() if x.symbol in to}
    assert complex(naive.subs(at).subs(q1, 0.1)).imag != 0
    assert calculus.abstracted_zero(sp.diff(naive, q1) - integrand.xreplace(to)) is True
    F = calculus.integral(integrand, q1, s, "the test integrand")
    assert not F.has(sp.Integral)
    vals = {qty.symbol: qty.value for qty in s.parameters.values()}
    assert all(complex(F.subs(vals).subs(q1, x)).imag == 0 for x in (-1.1, 0.0, 0.5, 1.1))
    f, g = (sp.lambdify(q1, e.subs(vals), "math") for e in (F, integrand))
    h = 1e-6
    for x in np.random.default_rng(3).uniform(-1.2, 1.2, 50):
        assert (f(x + h) - f(x - h)) / (2 * h) == pytest.approx(g(x), rel=1e-6)


def test_an_integral_without_closed_form_names_the_integrand_and_the_forms_tried():
    """Without a region for its coordinate there is nothing to integrate numerically over."""
    s = dataclasses.replace(system.load(DERIVED), region={})
    q1 = s.q[0]
    with pytest.raises(symbolic.DesignFailure) as err:
        calculus.integral(sp.exp(sp.sin(q1)), q1, s, "the test integral")
    text = str(err.value)
    assert "the test integral cannot be integrated in closed form" in text
    assert "integral of exp(sin(q1)) dq1" in text
    assert "forms: simplified, rewritten in sin and cos" in text


def test_an_integral_without_closed_form_over_the_region_is_a_chebyshev_series():
    """exp(sin q1) over the region q1 in [-1.2, 1.2]: a series vanishing at q1* = 0 whose
    derivative is the integrand to 1e-13 at 50 random points (measured 4e-16), and whose
    values equal scipy's adaptive quadrature from 0 to 1e-12 (measured 2e-16)."""
    s = system.load(DERIVED)
    q1 = s.q[0]
    F = calculus.integral(sp.exp(sp.sin(q1)), q1, s, "the test integral")
    assert F.has(series.ChebyshevSeries) and float(F.subs(q1, 0.0)) == 0.0
    dF = sp.lambdify(q1, sp.diff(F, q1))
    Fn = sp.lambdify(q1, F)
    for x in np.random.default_rng(4).uniform(-1.2, 1.2, 50):
        assert abs(dF(x) - np.exp(np.sin(x))) <= 1e-13
        assert abs(Fn(x) - quad(lambda t: np.exp(np.sin(t)), 0.0, x, epsabs=1e-14,
                                epsrel=1e-14)[0]) <= 1e-12


def test_design_set_prints_the_eigenvalues_of_those_values(capsys):
    """``--set`` gives the shipped cart-pole the gains a user found by a grid (m22_0 = 300,
    kp = 0.01, Kv = 3000); the printed eigenvalues are check()'s at those values."""
    over = {"m22_0": 300.0, "kp": 0.01, "Kv": 3000.0}
    assert cli.main(["design", "cart_pole", *sum((["--set", f"{k}={v}"]
                                                    for k, v in over.items()), [])]) == 0
    out = capsys.readouterr().out
    d = symbolic.design(descriptions.load("cart_pole"))
    ev = d.check(over)["closed_loop_eigenvalues"]
    line = next(x for x in out.splitlines() if x.startswith("- Closed loop"))
    assert all(f"{complex(e).real:.6g}" in line for e in ev)
    assert ev != d.check()["closed_loop_eigenvalues"]
    assert "m22_0 = 300, kp = 0.01, Kv = 3000" in out


@pytest.mark.parametrize("arg, words", [("Kv", "expected NAME=VALUE"),
                                        ("Kv=x", "expected NAME=VALUE"),
                                        ("nosuch=1", "unknown parameter(s) nosuch")])
def test_design_set_refuses_bad_values_in_one_line(capsys, arg, words):
    assert cli.main(["design", "cart_pole", "--set", arg]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err


def test_the_tora_design_report(capsys):
    """The report that never finished: its law prints as derived (with its size), the
    tidied forms are there, and the eigenvalues are check()'s."""
    assert cli.main(["design", "tora"]) == 0
    out = capsys.readouterr().out
    d = symbolic.design(descriptions.load("tora"))
    ev = d.check()["closed_loop_eigenvalues"]
    line = next(x for x in out.splitlines() if x.startswith("- Closed loop"))
    assert all(f"{complex(e).real:.6g}" in line and f"{abs(complex(e).imag):.6g}" in line
               for e in ev)
    u_line = next(x for x in out.splitlines() if x.startswith("- u_ida"))
    assert "printed as derived" in u_line and "above the report's tidy limit" in u_line
    assert "Vd = `kp*q1**2/2" in out          # tidied: collected in the state


@pytest.mark.parametrize("rule", ["> 0", None])
def test_a_gain_taken_positive_decides_an_antiderivative(rule):
    """The characteristic lambda_2/lambda_1 of the cart-pole after partial feedback
    linearisation with Md11 = (1 - r^2)/((1 + r^2) l): with the gain r declared positive
    (rule "> 0", as parameters are) sympy integrates it in closed form, logs of r -+
    tan(q1/2), whose derivative is the integrand at 50 random points (central differences,
    to 1e-6); with r of unknown sign no form integrates, and without a region to integrate
    over numerically the designer refuses it, naming the rule."""
    data = tomllib.loads(DERIVED.read_text())
    data["design"]["gains"]["r"] = {"value": 0.4537, "unit": "1",
                                    **({"rule": rule} if rule else {})}
    data["design"].pop("region", None)
    s = system.from_dict(data, "<characteristic>")
    q1, r, l, m22 = s.q[0], s.gains["r"].symbol, sp.Symbol("l", real=True), sp.Rational(51, 50)
    lam1 = (1 - r ** 2) / ((1 + r ** 2) * l) - sp.cos(q1) / l
    lam2 = -1 + m22 * sp.cos(q1) / l
    integrand = (lam2 / lam1).subs(l, sp.Rational(1, 2))
    if rule is None:
        with pytest.raises(symbolic.DesignFailure, match='rule = "> 0"'):
            calculus.integral(integrand, q1, s, "the characteristic")
        return
    F = calculus.integral(integrand, q1, s, "the characteristic")
    assert not F.has(sp.Integral) and not F.has(series.ChebyshevSeries)
    f, g = (sp.lambdify(q1, e.subs(r, 0.4537), "math") for e in (F, integrand))
    h = 1e-6
    for x in np.random.default_rng(5).uniform(-0.8, 0.8, 50):
        assert (f(x + h) - f(x - h)) / (2 * h) == pytest.approx(g(x), rel=1e-6)


def test_a_simplification_is_done_once_per_process(monkeypatch):
    """``calculus.simplified`` at two descriptions that differ in a value only (a target's
    start and its solution) simplifies once: the second call returns the first's result,
    which takes the lengths with rule "> 0" positive (sqrt(l^2) = l) as sympy's simplify with
    positive symbols does. Counted by wrapping sympy's simplify as calculus calls it."""
    calls = []
    real = sp.simplify
    monkeypatch.setattr(calculus.sp, "simplify",
                        lambda e, *a, **k: calls.append(e) or real(e, *a, **k))
    data = tomllib.loads(DERIVED.read_text())
    data["parameters"]["l"]["rule"] = "> 0"
    first = system.from_dict(data, "<first>")
    data["parameters"]["l"]["value"] *= 2
    second = system.from_dict(data, "<second>")
    l, q1 = first.parameters["l"].symbol, first.q[0]
    expr = sp.sqrt(l ** 2) * sp.cos(q1) ** 2 + sp.sqrt(l ** 2) * sp.sin(q1) ** 2 + 7 * q1
    assert calculus.simplified(expr, first) == 7 * q1 + l and len(calls) == 1
    assert calculus.simplified(expr, second) == 7 * q1 + l and len(calls) == 1
    data["parameters"]["l"].pop("rule")            # another positivity: simplified again
    assert calculus.simplified(expr, system.from_dict(data, "<third>")) == \
        7 * q1 + sp.sqrt(l ** 2) and len(calls) == 2


def test_the_zero_test_abstracts_logs_half_angles_and_exponentials():
    """Identities the exact trigonometric test cannot read (logs, tan(q/2), exp(rho) beside
    exp(2 rho)) decided by ``calculus.abstracted_zero`` without ``simplify``: the derivative
    of the PFL cart-pole's characteristic term log(r + tan(q/2)) and a product in which a
    log multiplies an identity in the half angle; a nonzero expression is not decided
    (None), and ``is_zero`` then simplifies it and finds it nonzero."""
    q, rho, L = sp.symbols("q rho L", real=True)
    r = sp.exp(rho)
    t = sp.tan(q / 2)
    derivative = sp.diff(sp.log(r + t), q) - (1 + t ** 2) / (2 * (r + t))
    assert calculus.trig_polynomial_zero(derivative) is None
    assert calculus.abstracted_zero(derivative) is True
    half = sp.log(r ** 2 - t) * (sp.cos(q) - (1 - t ** 2) / (1 + t ** 2)) * sp.exp(2 * rho) \
        + sp.sqrt(L) * (sp.exp(2 * rho) - r ** 2)
    assert calculus.abstracted_zero(half) is True and calculus.is_zero(half)
    nonzero = sp.log(r + t) * (sp.cos(q) - (1 - t ** 2) / (1 + t))
    assert calculus.abstracted_zero(nonzero) is None and not calculus.is_zero(nonzero)
    assert calculus.abstracted_zero(sp.sin(q * rho)) is None      # not a rational angle


def test_an_expression_large_only_once_expanded_says_so():
    """(1 + q1 + q2 + p1 + p2)^8 has 5 operations and 2650 once expanded (sympy's
    count_ops): printed as derived, and the note gives both sizes (it gave the 5 alone, as
    if 5 were above the limit of 400)."""
    q1, q2, p1, p2 = sp.symbols("q1 q2 p1 p2", real=True)
    expr = (1 + q1 + q2 + p1 + p2) ** 8
    untidied = []
    assert design_report._tidy(expr, {q1, q2, p1, p2}, untidied) == expr
    size, expanded = untidied[0]
    assert size == sp.count_ops(expr) < design_report.TIDY_LIMIT < expanded
    assert expanded == sp.count_ops(sp.expand(expr))
    note = design_report._untidied_note(untidied)
    assert note == (f" (printed as derived: {size} operations, {expanded} once expanded, "
                    f"above the report's tidy limit of {design_report.TIDY_LIMIT})")

"""The designer's exact calculus: gradients, the tests that an expression is identically 0
(exact for trigonometric polynomials, else ``simplify``, or to a tolerance for numerical
parts) and antiderivatives in closed form, checked by differentiation, else as Chebyshev
series (:mod:`controller.numerical`). Design time only (sympy)."""
import math

import sympy as sp

from . import numerical
from .errors import DesignFailure
from .values import parameter_values, positive, with_definitions


#: ``simplified``'s results in this process, by expression and positive symbols.
_SIMPLIFIED = {}


def simplified(expr, s):
    """``simplify(expr)`` with the parameters and gains of ``s`` that have ``rule = "> 0"``
    taken positive (``sqrt(L^2) = L``), kept for the process: the designs of one description
    at two sets of values (a target's start and its solution) simplify the same expressions."""
    to, back = positive(s)
    key = (expr, frozenset(to))
    if key not in _SIMPLIFIED:
        _SIMPLIFIED[key] = sp.simplify(expr.xreplace(to)).xreplace(back)
    return _SIMPLIFIED[key]


def grad(f, xs):
    return sp.Matrix([sp.diff(f, x) for x in xs])


def is_zero(expr):
    """True when ``expr`` is identically 0: :func:`decided_zero` where it decides, else
    ``simplify``."""
    if numerical.has_series(expr):     # a numerical part: zero only to a tolerance
        return False
    decided = decided_zero(expr)
    if decided is not None:
        return decided
    return sp.simplify(sp.expand(expr)) == 0


def decided_zero(expr):
    """True, False, or None (not decided) without ``simplify``: the exact test of
    :func:`trig_polynomial_zero`, else :func:`abstracted_zero` (which decides zero only)."""
    decided = trig_polynomial_zero(expr)
    if decided is not None:
        return decided
    return abstracted_zero(expr)


def trig_polynomial_zero(expr):
    """True, False, or None (not decided): whether ``expr``, rational in symbols and in the
    sines and cosines of plain symbols, is identically 0. Each ``sin x``, ``cos x`` becomes a
    symbol ``S``, ``C``, the expression one fraction, and its numerator, expanded, is reduced
    modulo ``S^2 + C^2 - 1``: an exact test that needs no gcd (``simplify`` of a law in
    physical parameters runs for minutes in sympy's multivariate gcds)."""
    expr = sp.sympify(expr)
    if expr.has(sp.tan):
        expr = expr.rewrite(sp.sin, sp.cos)
    trig = expr.atoms(sp.sin, sp.cos)
    if any(not a.args[0].is_Symbol for a in trig):
        return None
    names = sorted({a.args[0] for a in trig}, key=str)
    S = {x: sp.Dummy(f"S_{x}") for x in names}
    C = {x: sp.Dummy(f"C_{x}") for x in names}
    body = expr.xreplace({**{sp.sin(x): S[x] for x in names},
                          **{sp.cos(x): C[x] for x in names}})
    if body.atoms(sp.Function) or any(not e.is_Integer for b, e in
                                       (a.as_base_exp() for a in body.atoms(sp.Pow))):
        return None
    num = sp.fraction(sp.together(body))[0]
    num = sp.expand(num)
    for x in names:
        num = sp.rem(num, S[x] ** 2 + C[x] ** 2 - 1, S[x]) if num.has(S[x]) else num
        num = sp.expand(num)
    return num == 0


def _rational_multiples(atoms):
    """``{symbol: d}``: the least common denominator ``d`` of the rational ``k`` in the
    arguments ``k x`` of ``atoms``; None if an argument is not of that form."""
    out = {}
    for atom in atoms:
        arg = atom.args[0]
        if len(arg.free_symbols) != 1:
            return None
        x = next(iter(arg.free_symbols))
        k = sp.cancel(arg / x)
        if not k.is_Rational:
            return None
        out[x] = math.lcm(out.get(x, 1), int(k.q))
    return out


def abstracted_zero(expr):
    """True when ``expr`` is identically 0 by :func:`trig_polynomial_zero` once its other
    functions are abstracted, else None (not decided): ``tan`` is written ``sin/cos``, a
    coordinate in half (or other rational) angles ``x = d w`` and the angles expanded, each
    ``exp(k x)`` as a power of ``exp(x/d)``, and every other function (``log``, ...) and
    non-integer power as a symbol of its own. Zero with those symbols free is zero for their
    true values; nonzero decides nothing (they are not independent). ``simplify`` of the
    matching residual of a characteristic in logs of ``r -+ tan(q1/2)`` takes seconds."""
    expr = sp.sympify(expr)
    angles = _rational_multiples(expr.atoms(sp.sin, sp.cos, sp.tan))
    if angles is None:
        return None
    body = expr.xreplace({t: sp.sin(t.args[0]) / sp.cos(t.args[0]) for t in expr.atoms(sp.tan)})
    body = sp.expand_trig(body.xreplace({x: d * sp.Dummy(f"w_{x}", real=True)
                                         for x, d in angles.items() if d != 1}))
    exps = [a for a in body.atoms(sp.exp) if len(a.args[0].free_symbols) == 1]
    scales = _rational_multiples(exps) or {}
    base = {x: sp.Dummy(f"E_{x}", positive=True) for x in scales}
    powers = {}
    for a in exps:
        x = next(iter(a.args[0].free_symbols))
        if x in base:
            powers[a] = base[x] ** int(sp.cancel(a.args[0] / x) * scales[x])
    body = body.xreplace(powers)
    others = sorted((f for f in body.atoms(sp.Function) if not isinstance(f, (sp.sin, sp.cos))),
                    key=sp.default_sort_key)
    body = body.xreplace({f: sp.Dummy(f"F{i}") for i, f in enumerate(others)})
    roots = sorted((p for p in body.atoms(sp.Pow) if not p.exp.is_Integer),
                   key=sp.default_sort_key)
    body = body.xreplace({p: sp.Dummy(f"P{i}") for i, p in enumerate(roots)})
    return True if trig_polynomial_zero(body) else None


def vanishes(expr, s):
    """True when ``expr`` simplifies to 0, as written or with the derived quantities of
    ``s`` replaced by their definitions (``b = 1/l`` with ``M`` in ``l``: an identity that
    holds only through a definition)."""
    if numerical.has_series(expr):
        return numerical.residual(expr, s, parameter_values(s)) <= numerical.TOLERANCE
    if is_zero(expr):
        return True
    to, _ = positive(s)
    expanded = with_definitions(expr, s)
    return expanded != expr and is_zero(expanded.xreplace(to))


def numerically_zero(expr, s, notes, label, what):
    """``notes[label]``: the relative residual of ``expr`` at random states of the region;
    refused naming ``what`` above :data:`controller.numerical.TOLERANCE`."""
    notes[label] = numerical.residual(expr, s, parameter_values(s))
    if not notes[label] <= numerical.TOLERANCE:
        raise DesignFailure(f"{s.path}: {what} holds only to {notes[label]:.3g} (relative, "
                            f"more than {numerical.TOLERANCE:g}) at random states of the "
                            "region")


def _integral_forms(expr, x):
    """``(label, form)`` of ``expr``, the forms :func:`integral` hands to sympy in turn:
    simplified, as given, expanded, as partial fractions in each trigonometric function of
    ``x`` (a polynomial fraction in ``cos x`` integrates term by term), and rewritten in
    sines and cosines."""
    yield "simplified", sp.simplify(expr)
    yield "as given", expr
    yield "expanded", sp.expand(expr)
    for f in sorted({a for a in expr.atoms(sp.cos, sp.sin, sp.tan) if a.has(x)}, key=str):
        c = sp.Dummy("c")
        body = expr.xreplace({f: c})
        if not body.has(x) and body.is_rational_function(c):
            yield f"partial fractions in {f}", sp.expand(sp.apart(sp.together(body), c)
                                                         .xreplace({c: f}))
    yield "rewritten in sin and cos", sp.expand(expr.rewrite(sp.cos))


def integral(expr, x, s, what, z=None):
    """An antiderivative of ``expr`` in ``x`` in closed form (parameters with rule "> 0" taken
    positive): the first of :func:`_integral_forms` whose sympy antiderivative has the
    integrand as its derivative; else, with a region for ``x``, a Chebyshev series
    (:func:`controller.numerical.integral`, ``expr`` may then be a sum of products of
    functions of ``z`` and of ``x``), or a :class:`DesignFailure` naming ``what``, the
    integrand and the forms tried. With ``[design] integrals = "numerical"`` sympy is not
    asked (its integrator can run for minutes on an integrand in many parameters)."""
    to, back = positive(s)
    given = expr.xreplace(to)
    tried, seen, out = [], set(), None
    forms = (() if numerical.has_series(given) or s.integrals == "numerical"
             else _integral_forms(given, x))
    for label, body in forms:
        if body in seen:
            continue
        seen.add(body)
        tried.append(label)
        candidate = sp.integrate(body, x)
        # sympy may return a wrong antiderivative when a sign is unknown (integrate(1/(a +
        # x**2), x) = 0 for a real a): the derivative is checked
        if not (candidate.has(sp.Integral) or candidate.has(sp.Piecewise)) and \
                vanishes(sp.diff(candidate, x) - body, s):
            out = candidate
            break
    if out is None and x in s.region:
        return numerical.integral(expr, x, s, what, parameter_values(s), z)
    if out is None:
        raise DesignFailure(f"{s.path}: {what} cannot be integrated in closed form "
                            f"(integral of {expr} d{x}; tried {len(tried)} forms: "
                            f"{', '.join(tried)}; a parameter whose sign decides the "
                            "antiderivative may need rule = \"> 0\")")
    out = out.xreplace(back)
    # log(X) with X < 0 at q* (sympy's integral of 1/cos is log(sin + 1)/2 - log(sin - 1)/2):
    # log(-X) has the same derivative and is real there
    at = {**parameter_values(s), **dict(zip(s.q, s.equilibrium)), **{z: 0 for z in s.z}}
    for atom in sorted(out.atoms(sp.log), key=str):
        value = complex(atom.args[0].subs(at).evalf())
        if value.imag == 0 and value.real < 0:
            out = out.xreplace({atom: sp.log(-atom.args[0])})
    return sp.simplify(out)

"""A description's numbers and definitions, as the designer's steps use them: the values of
its parameters, gains and derived quantities, the note a refusal gives of the values it
used, and its expressions with the derived quantities written out. Design time only
(sympy)."""
import dataclasses
import math

import sympy as sp

from .errors import DescriptionError, DesignFailure


def parameter_values(system, overrides=None):
    """``{symbol: float}`` of every parameter, gain and derived quantity of ``system`` (its
    defaults, ``overrides`` by name on top)."""
    s = system
    overrides = dict(overrides or {})
    out = {}
    for table in (s.parameters, s.gains):
        for name, qty in table.items():
            out[qty.symbol] = float(overrides.pop(name, qty.value))
    if overrides:
        raise DescriptionError(f"{s.path}: unknown parameter(s) "
                               f"{', '.join(sorted(overrides))}")
    for table in (s.derived, s.design_derived):
        for sym, expr in table.items():
            value = complex(expr.subs(out).evalf())
            if abs(value.imag) > 0 or not math.isfinite(value.real):
                raise DesignFailure(f"{s.path}: derived quantity {sym} = {expr} = {value} is "
                                    "not a finite real number"
                                    + values_note(s, out, (expr,)))
            out[sym] = value.real
    return out


def values_note(system, values, exprs):
    """`` (at a = 1, b = -0.2)``: the values a check used of the quantities ``exprs``
    name and of the parameters and gains those depend on through derived quantities."""
    derived = {**system.derived, **system.design_derived}
    direct = {x for e in exprs for x in getattr(e, "free_symbols", ())}
    seen, todo = set(), list(direct)
    while todo:
        x = todo.pop()
        if x not in seen:
            seen.add(x)
            todo.extend(getattr(derived.get(x), "free_symbols", ()))
    used = sorted((x for x in seen if x in values and (x in direct or x not in derived)),
                  key=lambda x: x.name)
    if not used:
        return ""
    return " (at " + ", ".join(f"{x.name} = {values[x]:.6g}" for x in used) + ")"


def with_definitions(expr, s):
    """``expr`` (scalar or matrix) with every derived quantity of ``s`` replaced by its
    definition (in the parameters and gains alone)."""
    for sym, definition in reversed(list(s.derived.items()) + list(s.design_derived.items())):
        expr = expr.xreplace({sym: definition})
    return expr


def defined(s):
    """The description ``s`` with the derived quantities in its model and design replaced
    by their definitions."""
    names = ("M", "V", "G", "R", "disturbance", "dV", "Md", "Phi", "Kv")
    values = {name: getattr(s, name) for name in names}
    return dataclasses.replace(s, **{name: with_definitions(
        x if isinstance(x, sp.MatrixBase) else sp.sympify(x), s) for name, x in values.items()})


def positive(s):
    """Positive dummies for the parameters and gains with ``rule = "> 0"`` (and back):
    sympy then integrates sqrt(L^2 + q^2) without case distinctions."""
    to = {q.symbol: sp.Dummy(q.name, positive=True)
          for table in (s.parameters, s.gains) for q in table.values() if q.rule == "> 0"}
    return to, {v: k for k, v in to.items()}

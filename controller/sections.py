"""The readers of a description's tables, in the order of a description: ``[coordinates]``,
``[fmus]``, ``[measured]``, ``[model]``, ``[design]`` (with its ``kinetic``, ``target`` and
``region``) and ``[[uncertainty]]``; each takes the :class:`~controller.reader.Reader` and
refuses the first key it cannot use, naming it. Design time (sympy)."""
import math

try:                                   # sympy: the extra [design]; without it this module
    import sympy as sp                 # still imports (the loader says what is missing)
except ImportError:
    sp = None

from . import family
from .description import (COORDINATE_UNITS, INTEGRALS, KINDS, Kinetic, Measured, Target,
                          Uncertainty)
from .reader import KEYS

def coordinates(r, data):
    """The fields of ``[coordinates]``: q, p, their texts, the equilibrium, the initial
    state, the units and, where given, the momenta's units."""
    coords = r.table(data, "coordinates")
    qn, pn = coords.get("q"), coords.get("p")
    if not (isinstance(qn, list) and qn):
        r.fail("[coordinates] q must be a list of names")
    pn = pn or [f"p{i + 1}" for i in range(len(qn))]
    if len(pn) != len(qn):
        r.fail("[coordinates] p must have as many names as q")
    r.keys(coords, {"q", "p", "equilibrium", "initial", "units", "momentum_units", *qn},
           "[coordinates]")
    q = tuple(r.symbol(x, "[coordinates] q") for x in qn)
    p = tuple(r.symbol(x, "[coordinates] p") for x in pn)
    for x in list(qn) + list(pn):                  # the FMUs' own names for the coordinates
        for derived in (f"{x}_0", f"d{x}"):
            r.names.setdefault(derived, None)
    n = len(q)
    eq = coords.get("equilibrium", [0.0] * n)
    if not (isinstance(eq, list) and len(eq) == n
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in eq)):
        r.fail(f"[coordinates] equilibrium must be {n} numbers")
    for i, x in enumerate(eq):
        r.finite(x, f"[coordinates] equilibrium[{i}]")
    initial = coords.get("initial", list(eq) + [0.0] * n)
    if not (isinstance(initial, list) and len(initial) == 2 * n
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in initial)):
        r.fail(f"[coordinates] initial must be {2 * n} numbers (q..., p...)")
    for i, x in enumerate(initial):
        r.finite(x, f"[coordinates] initial[{i}]")
    units = coords.get("units", ["rad"] * n)
    if not (isinstance(units, list) and len(units) == n
            and all(isinstance(x, str) and x in COORDINATE_UNITS for x in units)):
        r.fail(f"[coordinates] units must be {n} units, one per coordinate, each one of "
               f"{', '.join(repr(x) for x in COORDINATE_UNITS)} (the momentum's follows: "
               + ", ".join(f"{k} -> {v[1]}" for k, v in COORDINATE_UNITS.items()) + ")")
    return dict(q=q, p=p, coordinate_text={k: str(v) for k, v in coords.items() if k in qn},
                equilibrium=tuple(float(x) for x in eq),
                initial=tuple(float(x) for x in initial), units=tuple(units),
                momentum_units=r.units(coords.get("momentum_units"), n,
                                       "[coordinates] momentum_units"))


def fmu_names(r, data):
    """``[fmus]``: ``{"plant": ..., "controller": ...}``, different identifiers."""
    fmus = r.table(data, "fmus", required=False)
    r.keys(fmus, KEYS["fmus"], "[fmus]")
    for key, value in fmus.items():
        if not (isinstance(value, str) and value.isidentifier()):
            r.fail(f"[fmus] {key} = {value!r} must be an identifier (the FMU's model name)")
    if len(set(fmus.values())) < len(fmus):
        r.fail("[fmus] plant and controller need different names")
    return dict(fmus)


def measured(r, table, q):
    """The ``[measured]`` coordinates: none, or one per coordinate, ``T q`` with a constant
    invertible ``T``."""
    if not table:
        return ()
    if len(table) != len(q):
        r.fail(f"[measured] needs one coordinate per q ({len(q)}), not {len(table)}")
    out = []
    for name, spec in table.items():
        where = f"[measured] {name}"
        if not isinstance(spec, dict) or "q" not in spec:
            r.fail(f"{where} needs {{ q = \"expression of {', '.join(x.name for x in q)}\" }}")
        r.keys(spec, KEYS["measured"], where)
        r.symbol(name, "[measured]")
        r.names.setdefault(f"d{name}", None)
        expr = r.expr(spec["q"], f"{where} q")
        if not set(expr.free_symbols) <= set(q):
            r.fail(f"{where}: {spec['q']!r} may name only the coordinates q")
        out.append(Measured(name, expr, str(spec.get("description", ""))))
    T = sp.Matrix([[sp.diff(m.q, x) for x in q] for m in out])
    if T.free_symbols or any(sp.simplify(m.q - (T[i, :] * sp.Matrix(q))[0]) != 0
                             for i, m in enumerate(out)):
        r.fail("[measured] coordinates must be linear in q with constant coefficients")
    if T.det() == 0:
        r.fail(f"[measured] coordinates do not determine q (T = {T.tolist()} is singular)")
    return tuple(out)


def model(r, data, n):
    """The fields of ``[model]`` (``n`` coordinates): M, G (n x (n - 1)), R, the inputs
    (and, where given, their units), the time symbol t, the disturbance, V, dV and the
    rate."""
    model = r.table(data, "model")
    r.keys(model, KEYS["model"], "[model]")
    for key in ("M", "V", "G"):
        if key not in model:
            r.fail(f"[model] needs {key}")
    M = r.matrix(model["M"], "[model] M", (n, n))
    G = r.matrix(model["G"], "[model] G")
    if G.shape[0] != n:
        r.fail(f"[model] G must have {n} rows (one per coordinate), not {G.shape[0]}")
    m = G.shape[1]
    if m != n - 1:
        r.fail(f"[model] G is {n} x {m}: the underactuation degree must be one (m = n - 1 = "
               f"{n - 1} inputs), not {n - m}")
    R = r.matrix(model["R"], "[model] R", (n, n)) if "R" in model else sp.zeros(n, n)
    inputs = tuple(model.get("inputs", [f"u{i + 1}" for i in range(m)] if m > 1 else ["u"]))
    if len(inputs) != m:
        r.fail(f"[model] inputs must name the {m} columns of G")
    for name in inputs:
        r.symbol(name, "[model] inputs")            # a name of its own
    t = sp.Symbol("t", real=True)
    dist = model.get("disturbance", ["0"] * m)
    if not (isinstance(dist, list) and len(dist) == m):
        r.fail(f"[model] disturbance must be a list of {m} expressions")
    disturbance = sp.Matrix([r.expr(x, "[model] disturbance", {"t": t}) for x in dist])
    V = r.expr(model["V"], "[model] V")
    dV = r.expr(model.get("dV", "0"), "[model] dV")
    dM_names = {f"dM{i + 1}{j + 1}": sp.Symbol(f"dM{i + 1}{j + 1}", real=True)
                for i in range(n) for j in range(i, n)}
    rate = r.expr(model["rate"], "[model] rate", dM_names) if "rate" in model else None
    return dict(M=M, V=V, G=G, R=R, inputs=inputs, t=t, disturbance=disturbance, dV=dV,
                rate=rate, input_units=r.units(model.get("input_units"), m,
                                               "[model] input_units"))


def design(r, data, n, m, q, model):
    """The fields of ``[design]`` (``n`` coordinates, ``m`` inputs): the gains and their
    derived quantities, Md, Phi over the free coordinates z, Kv, the region and the
    target; without Md the designer's family (:mod:`controller.family`) over ``model =
    (M, G, values at q*)``."""
    design = r.table(data, "design")
    r.keys(design, KEYS["design"], "[design]")
    if family.is_family(design):
        design = family.automatic(design, model[0], model[1], q, model[2], r.fail)
    gains = r.quantities(r.table(design, "gains", required=False), "design.gains")
    design_derived = r.derived(r.table(design, "derived", required=False), "design.derived")
    for key in ("Md", "Phi", "Kv"):
        if key not in design:
            r.fail(f"[design] needs {key}")
    kinetic = _kinetic(r, design.get("kinetic"))
    Md = r.matrix(design["Md"], "[design] Md", (n, n),
                  {kinetic.unknown.name: kinetic.unknown} if kinetic else None)
    if kinetic and not Md.has(kinetic.unknown):
        r.fail(f"[design.kinetic] solve = {kinetic.unknown.name!r}: [design] Md does not "
               "use that name")
    zs = (sp.Symbol("z", real=True),) if n == 2 else tuple(
        sp.Symbol(f"z{i + 1}", real=True) for i in range(n - 1))
    Phi = r.expr(design["Phi"], "[design] Phi", {z.name: z for z in zs})
    Kv = r.matrix(design["Kv"], "[design] Kv", (m, m))
    region = _region(r, design.get("region", {}), q)
    target = _target(r, design.get("target"), n, gains)
    integrals = design.get("integrals", "closed form")
    if integrals not in INTEGRALS:
        r.fail(f"[design] integrals = {integrals!r} must be one of "
               + ", ".join(repr(x) for x in INTEGRALS))
    return dict(gains=gains, design_derived=design_derived, Md=Md, Phi=Phi, z=zs, Kv=Kv,
                region=region, target=target, kinetic=kinetic, integrals=integrals)


def _kinetic(r, table):
    """``[design.kinetic] solve = "m22", at = "m22_0"``: the entry of Md solved from the
    kinetic ODE, a new name, and its value at q*."""
    where = "[design.kinetic]"
    if r.required_table(table, where, ("solve", "at"), "kinetic",
                        '{ solve = "name", at = "value at q*" }') is None:
        return None
    unknown = r.symbol(table["solve"], f"{where} solve")
    r.names[unknown.name] = None        # a name of Md only: no other expression may use it
    return Kinetic(unknown, r.expr(table["at"], f"{where} at"))


def _target(r, table, n, gains):
    """``[design.target] poles = ["-2+2j", "-2-2j", ...], free = ["kp", ...]``: ``2n`` poles,
    complex ones in conjugate pairs, and the names of gains of ``[design.gains]``."""
    where = "[design.target]"
    if r.required_table(table, where, ("poles", "free"), "target",
                        "{ poles = [...], free = [...] }") is None:
        return None
    poles = table["poles"]
    if not isinstance(poles, list) or len(poles) != 2 * n:
        r.fail(f"{where} poles must be a list of 2n = {2 * n} poles (one per state), not "
               + (f"{len(poles)}" if isinstance(poles, list) else repr(poles)))
    values = []
    for i, text in enumerate(poles):
        value = None
        if isinstance(text, (int, float)) and not isinstance(text, bool):
            value = complex(text)
        elif isinstance(text, str):
            try:
                value = complex(text.replace(" ", ""))
            except ValueError:
                pass
        if value is None:
            r.fail(f"{where} poles[{i}] = {text!r} is not a number (write a complex pole as "
                   "text, \"-2+2j\")")
        if not (math.isfinite(value.real) and math.isfinite(value.imag)):
            r.fail(f"{where} poles[{i}] = {text!r} must be a finite number")
        values.append(value)
    for i, value in enumerate(values):
        if value.imag != 0 and values.count(value.conjugate()) != values.count(value):
            r.fail(f"{where} poles[{i}] = {poles[i]!r} has no conjugate {value.conjugate()!r}"
                   " in the list (the closed loop is real: complex poles come in pairs)")
    free = table["free"]
    if not (isinstance(free, list) and free and all(isinstance(x, str) for x in free)):
        r.fail(f"{where} free must be a list of names of [design.gains]")
    for name in free:
        if name not in gains:
            r.fail(f"{where} free: {name!r} is not a gain of [design.gains] (gains: "
                   f"{', '.join(gains) or 'none'})")
    if len(set(free)) < len(free):
        r.fail(f"{where} free names a gain twice")
    return Target(tuple(values), tuple(free))


def _region(r, table, q):
    """``[design] region = { q1 = [low, high], ... }``: the operating region over which
    ``check()`` samples ``Md(q) > 0`` (coordinates not named stay at q*)."""
    if not isinstance(table, dict):
        r.fail("[design] region must be a table { q1 = [low, high], ... }")
    names = {x.name: x for x in q}
    out = {}
    for name, bounds in table.items():
        where = f"[design] region {name}"
        if name not in names:
            r.fail(f"{where}: {name!r} is not a coordinate (q = {', '.join(names)})")
        if not (isinstance(bounds, list) and len(bounds) == 2
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in bounds)):
            r.fail(f"{where} must be [low, high] (two numbers)")
        for x in bounds:
            r.finite(x, where)
        if not bounds[0] < bounds[1]:
            r.fail(f"{where} = {bounds}: low must be below high")
        out[names[name]] = (float(bounds[0]), float(bounds[1]))
    return out


def uncertainties(r, data, params, t):
    """The ``[[uncertainty]]`` cases, numbered from 1, as :class:`Uncertainty`."""
    cases = []
    for i, case in enumerate(data.get("uncertainty", [])):
        where = f"[[uncertainty]] {i + 1}"
        if not isinstance(case, dict):
            r.fail(f"{where} must be a table")
        r.keys(case, KEYS["uncertainty"], where)
        kind = case.get("kind")
        if kind not in KINDS:
            r.fail(f"{where}: kind {kind!r} must be one of {', '.join(KINDS)}")
        theta = case.get("theta")
        if not isinstance(theta, str) or not theta.isidentifier():
            r.fail(f"{where}: theta must name the estimated parameter")
        regressor = None
        if kind == "input":
            if "regressor" not in case:
                r.fail(f"{where}: an input disturbance needs regressor = \"...\" (in t)")
            regressor = r.expr(case["regressor"], f"{where} regressor", {"t": t})
        if kind in ("friction", "potential") and theta not in params:
            r.fail(f"{where}: theta {theta!r} must be a parameter")
        cases.append(Uncertainty(kind, theta, i + 1, regressor, str(case.get("description", ""))))
    return tuple(cases)

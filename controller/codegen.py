"""Generate the FMUs' pure-Python runtime from sympy expressions, so the equations exist once.

A symbolic designer derives a plant's and a controller's equations as sympy expressions; this
module writes them out as the source text of a Python class that needs nothing but the
standard library's :mod:`math` (the FMU runtime is pure CPython)::

    src = python_class("IWIPModel", parameters,
                       [method("rhs", (t, q1, q2, p1, p2, u), rhs_exprs),
                        rk4_step_method(t, (q1, q2, p1, p2), (u,), rhs_exprs, rate=rate)])
    IWIPModel = compile_source(src)["IWIPModel"]
    model = IWIPModel.from_params(IWIPParameters(A=0.8))      # or IWIPModel(m=..., M=..., ...)
    model.step(t, q1, q2, p1, p2, u, h)                       # -> (q1, q2, p1, p2)

What the generated code computes, and where:

- ``__init__`` (once per parameter set): every maximal subexpression whose free symbols are
  parameters only, for all methods together, through one :func:`sympy.cse`. The methods find
  them in a tuple per method (``self._k_<method>``), unpacked into locals at each call.
- a plain method (:func:`method`): one :func:`sympy.cse` over all its outputs; returns a
  tuple (a sequence of outputs) or a value (a single expression).
- an RK4 step (:func:`rk4_step_method`): ``step(self, t, x..., u..., h)``, the classical RK4 of
  ``plant_model.dynamics.Integrator.step`` (same stages, same order of the operations, same
  substep rule, same refusal) with the right-hand side written out four times per substep
  (no call per stage). Loop-invariant work is moved out as far as it goes: subexpressions of
  the parameters and inputs only are computed once per call, those of time (and inputs) once
  per distinct stage time (stages 2 and 3 share theirs), the rest per stage.

Printing is sympy's :class:`~sympy.printing.pycode.PythonCodePrinter` (strict: an expression
it cannot write as plain Python is an error here, not a comment in the output), with ``math``
functions bound to locals in the per-call methods, floats written by ``repr`` (they round-trip
exactly) and rationals as exact divisions of integers (``(1/3)*x``). Nothing is evaluated with
``eval`` at run time. :func:`compile_source` executes the source (for tests and tools).
"""
import ast
from dataclasses import dataclass
import keyword
import math
import timeit

import mpmath
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from plant_model.dynamics import MAX_SUBSTEPS

__all__ = ["CodegenError", "Method", "method", "rk4_step_method", "python_class",
           "compile_source", "bench_step"]

#: Names the generated code defines or calls; symbols, methods and constants may not use them.
_RESERVED = frozenset({"self", "math", "cls", "PARAMETERS", "CONSTANTS", "MAX_SUBSTEPS",
                       "STATES", "INPUTS", "STATE_ARG", "from_params", "max_substep",
                       "params", "kwargs", "get", "max", "min", "abs", "range", "float",
                       "hasattr", "classmethod", "ValueError"})


#: Builtins the printer may call (Max, Min, Abs).
_BUILTINS = frozenset({"max", "min", "abs"})


class CodegenError(ValueError):
    """Expressions or names that cannot be generated; the message names the culprit."""


# -- what to generate ------------------------------------------------------------------------
@dataclass(frozen=True)
class Method:
    """One method of a generated class; build it with :func:`method` or :func:`rk4_step_method`."""

    name: str
    args: tuple             # argument symbols, in order (after ``self``)
    outputs: tuple          # output expressions, in order
    scalar: bool = False    # return outputs[0] rather than a tuple
    doc: str = ""
    # RK4 only
    kind: str = "plain"     # "plain" or "rk4"
    time: object = None
    states: tuple = ()
    inputs: tuple = ()
    step_size: str = "h"
    rate: object = None
    rate_factor: float = 0.01
    max_substep: float = 1e-3
    max_substeps: int = MAX_SUBSTEPS
    state_arg: str = None   # the state as one sequence argument of this name


def _flat(exprs):
    """A tuple of expressions from a sequence or a Matrix (row by row)."""
    return tuple(sp.sympify(e) for e in exprs)


def method(name, args, outputs, doc=""):
    """A method ``name(self, *args)`` returning ``outputs`` evaluated at the arguments.

    ``args``: the argument symbols, in order; ``outputs``: a sympy expression (the method
    returns its value) or a sequence / Matrix of expressions (it returns a tuple). The free
    symbols of the outputs must be parameters of the class or arguments.
    """
    scalar = isinstance(outputs, (sp.Basic, int, float)) and not isinstance(outputs, sp.MatrixBase)
    outs = (sp.sympify(outputs),) if scalar else _flat(outputs)
    if not outs:
        raise CodegenError(f"method {name}: no outputs")
    return Method(name=name, args=tuple(args), outputs=outs, scalar=scalar, doc=doc)


def rk4_step_method(time, states, inputs, rhs, *, rate=None, rate_factor=0.01,
                    max_substep=1e-3, max_substeps=MAX_SUBSTEPS, name="step", step_size="h",
                    state_arg=None, doc=""):
    """The method ``step(self, t, x1..xn, u1..um, h)`` -> ``(x1..xn)`` at ``t + h``.

    Classical RK4 of ``dx/dt = rhs(t, x, u)`` with ``u`` held over ``[t, t + h]`` on ``n``
    equal substeps, ``n = max(1, ceil(h / self.max_substep - 1e-9))``, exactly as
    ``plant_model.dynamics.Integrator.step`` (stage formulas, order of the operations, the
    refusal of ``h > max_substeps * max_substep`` with the same ValueError message).

    ``rate``: an expression of the parameters only, the fastest rate of the system [1/s];
    the generated ``__init__(..., max_substep=1e-3)`` sets
    ``self.max_substep = min(max_substep, rate_factor / rate) if rate > 0.0 else max_substep``
    (``max_substep`` must be > 0). Without ``rate``, ``self.max_substep = max_substep``.
    ``max_substep`` here is the default of that keyword. ``step_size`` names the step
    argument. ``state_arg="x"`` gives ``step(self, t, x, u1..um, h)`` instead, the state
    as one sequence (the signature of ``Integrator.step``, for a drop-in replacement). At
    most one RK4 method per class.
    """
    states, inputs, rhs = tuple(states), tuple(inputs), _flat(rhs)
    if len(rhs) != len(states):
        raise CodegenError(f"method {name}: {len(rhs)} right-hand sides for {len(states)} states")
    if not states:
        raise CodegenError(f"method {name}: no states")
    if not (isinstance(max_substep, (int, float)) and max_substep > 0.0):
        raise CodegenError(f"method {name}: max_substep = {max_substep!r} must be > 0")
    if not (isinstance(max_substeps, int) and max_substeps >= 1):
        raise CodegenError(f"method {name}: max_substeps = {max_substeps!r} must be an "
                           "integer >= 1")
    if not (isinstance(rate_factor, (int, float)) and rate_factor > 0.0):
        raise CodegenError(f"method {name}: rate_factor = {rate_factor!r} must be > 0")
    for what, arg in (("step_size", step_size), ("state_arg", state_arg)):
        if arg is not None and not (isinstance(arg, str) and arg.isidentifier()):
            raise CodegenError(f"method {name}: {what} {arg!r} is not an identifier")
    return Method(name=name, args=(time,) + states + inputs, outputs=rhs, doc=doc, kind="rk4",
                  time=time, states=states, inputs=inputs, step_size=step_size,
                  rate=None if rate is None else sp.sympify(rate),
                  rate_factor=float(rate_factor), max_substep=float(max_substep),
                  max_substeps=max_substeps, state_arg=state_arg)


# -- printing --------------------------------------------------------------------------------
class _Printer(PythonCodePrinter):
    """Strict Python printer: ``math`` only, functions as local aliases (``_sin``) or
    qualified (``math.sin``), floats by ``repr``."""

    def __init__(self, aliases):
        super().__init__({"strict": True, "standard": "python3"})
        self.aliases = aliases
        self.used = set()

    def _module_format(self, fqn, register=True):
        module, _, name = fqn.rpartition(".")
        if module != "math" or not hasattr(math, name):
            return fqn                  # a builtin (max, abs), or a name doprint refuses
        self.used.add(name)
        return f"_{name}" if self.aliases else fqn

    def doprint(self, expr):
        try:
            text = super().doprint(expr)
        except NotImplementedError as exc:      # strict: PrintMethodNotImplementedError
            raise CodegenError(f"cannot write {expr} as plain Python: {exc}") from None
        known = {s.name for s in sp.sympify(expr).free_symbols} | _BUILTINS
        known |= {f"_{n}" for n in self.used} if self.aliases else {"math"}
        foreign = set()
        for node in ast.walk(ast.parse(text, mode="eval")):
            if isinstance(node, ast.Name) and node.id not in known:
                foreign.add(node.id)
            elif isinstance(node, ast.Constant) and isinstance(node.value, complex):
                foreign.add("complex numbers")
        if foreign:         # sympy printed something the generated module cannot run
            raise CodegenError(f"cannot write {expr} as plain Python: it prints as {text}, "
                               f"which needs {', '.join(sorted(foreign))}")
        return text

    def _print_Pow(self, expr, rational=False):
        if self.aliases and expr.exp == 2 and expr.base.is_Symbol:
            name = self._print(expr.base)
            return f"({name}*{name})"             # exact, and cheaper than a call of pow
        return super()._print_Pow(expr, rational)

    def _print_Float(self, expr):
        return double_repr(expr)

    def alias_lines(self):
        return [f"_{n} = math.{n}" for n in sorted(self.used)]


def double_repr(number):
    """A sympy Float as the literal of the double it rounds to (``repr`` round-trips
    exactly); a Float beyond the range of a double (``Float("1e400")``) is refused."""
    value = float(number)
    if not math.isfinite(value):
        raise CodegenError(f"the number {mpmath.libmp.to_str(number._mpf_, 6)} is beyond "
                           "the range of a double")
    return repr(value)


def _docstring(text):
    """``text`` safe inside a triple-quoted docstring of the generated source."""
    return " ".join(str(text).split()).replace("\\", "\\\\").replace('"', '\\"')


def _check_name(name, what):
    if not (isinstance(name, str) and name.isidentifier()) or keyword.iskeyword(name):
        raise CodegenError(f"{what} {name!r} is not a Python identifier")
    if name.startswith("_") or name in _RESERVED:
        raise CodegenError(f"{what} {name!r}: names starting with '_' and {sorted(_RESERVED)} "
                           "are reserved for the generated code")
    return name


def _symbol_names(symbols, what):
    """The symbols, checked: sympy Symbols whose names :func:`_check_name` accepts (the
    printer writes such a symbol as its name: it renames only Python keywords)."""
    out = []
    for s in symbols:
        if not isinstance(s, sp.Symbol):
            raise CodegenError(f"{what} {s!r} is not a sympy Symbol")
        _check_name(s.name, what)
        out.append(s)
    return tuple(out)


def _trivial(e):
    """An atom (a symbol, a number, pi): nothing to compute."""
    return not e.args


# -- loop-invariant code motion --------------------------------------------------------------
class _Lifter:
    """Moves every maximal subexpression to the lowest level it can be computed at.

    ``levels`` maps symbols to levels (0 = parameters; higher = computed more often). A
    subexpression of level L inside an expression of level > L is replaced by a symbol, its
    body recorded in block L; in a sum or product the terms of lower levels are grouped first
    (``k1*k2*x`` -> ``c*x``, ``c = k1*k2``). Block 0 is shared by all methods of a class.
    """

    def __init__(self, levels, blocks, prefixes):
        self.levels, self.blocks, self.prefixes = levels, blocks, prefixes
        self._memo = {}

    def level(self, e):
        try:
            return self._memo[e]
        except KeyError:
            pass
        lv = 0
        for s in e.free_symbols:
            if s not in self.levels:
                raise CodegenError(f"symbol {s.name!r} in {e} is neither a parameter nor "
                                   "an argument of the method")
            lv = max(lv, self.levels[s])
        self._memo[e] = lv
        return lv

    def _register(self, e, lv, in_sum=False):
        if in_sum and isinstance(e, sp.Add) and e.could_extract_minus_sign():
            # a term -(a + b) of a sum: compute a + b once and subtract it (the sums
            # u + A sin(w t) and -u - A sin(w t) of two rows become one value)
            return -self._register(-e, lv)
        block = self.blocks[lv]
        if e not in block:
            body = self.lift(e, lv)         # (registers parts of lower levels only)
            block[e] = (sp.Symbol(f"{self.prefixes[lv]}{len(block)}"), body)
        return block[e][0]

    def lift(self, e, ctx, in_sum=False):
        """``e`` as computed at level ``ctx``, its lower-level parts replaced by symbols."""
        if _trivial(e):
            return e
        lv = self.level(e)
        if lv < ctx:
            return self._register(e, lv, in_sum)
        if isinstance(e, (sp.Add, sp.Mul)):
            low = [a for a in e.args if self.level(a) < lv]
            if low:                         # (one low term alone: as lifting it in place)
                rest = [a for a in e.args if self.level(a) == lv]
                group = self.lift(e.func(*low), lv, isinstance(e, sp.Add))
                return e.func(group, *[self.lift(a, lv) for a in rest])
        return e.func(*[self.lift(a, lv) for a in e.args])


def _cse(exprs, prefix, start):
    """``(temps, reduced)``: one sympy.cse over ``exprs``, temps named ``prefix<n>``."""
    if not exprs:
        return [], []
    temps, reduced = sp.cse(list(exprs), symbols=sp.numbered_symbols(prefix, start=start))
    return temps, reduced


# -- the class -------------------------------------------------------------------------------
def _prepare(name, parameters, methods, constants):
    """Check the names of a generated class (``name``; None for a C model, whose struct is
    always ``Model``) and its methods; returns ``(params, methods, constants, rk4 methods)``."""
    if name is not None:
        _check_name(name, "class name")
    params = _symbol_names(parameters, "parameter")
    methods = list(methods)
    constants = dict(constants or {})
    pnames = [p.name for p in params]
    if len(set(pnames)) != len(pnames):
        raise CodegenError(f"parameter names repeat: {pnames}")
    attrs = set(pnames)
    for cname in constants:
        _check_name(cname, "constant")
        if cname in attrs:
            raise CodegenError(f"constant {cname!r} clashes with a parameter or constant")
        attrs.add(cname)
    rk4 = [m for m in methods if m.kind == "rk4"]
    if len(rk4) > 1:
        raise CodegenError("at most one RK4 method per class (they share max_substep)")
    for m in methods:
        _check_name(m.name, "method")
        if m.name in attrs:
            raise CodegenError(f"method {m.name!r} clashes with a parameter, constant or method")
        attrs.add(m.name)
        args = _symbol_names(m.args, f"argument of {m.name}")
        anames = [a.name for a in args]
        if m.kind == "rk4":
            anames += [_check_name(m.step_size, f"step size argument of {m.name}")]
            if m.state_arg is not None:
                anames += [_check_name(m.state_arg, f"state argument of {m.name}")]
        if len(set(anames)) != len(anames) or set(anames) & set(pnames):
            raise CodegenError(f"method {m.name}: arguments {anames} repeat or are parameters")
    return params, methods, constants, rk4


def python_class(name, parameters, methods, constants=None, doc="", origin="sympy expressions"):
    """Source text of a pure-Python class ``name`` (imports: ``math`` only).

    ``parameters``: the parameter symbols in order: the arguments of the generated
    ``__init__(self, <parameters>[, *, max_substep=...])`` and its ``PARAMETERS``; each is kept
    as an attribute. ``methods``: :class:`Method` objects (:func:`method`,
    :func:`rk4_step_method`). ``constants``: optional ``{name: expression of the parameters}``
    set as attributes by ``__init__`` (``CONSTANTS`` lists their names). The generated
    ``from_params(params, **kw)`` takes the parameters from a mapping or from attributes.
    ``origin`` goes into the "generated by" line.
    """
    params, methods, constants, rk4 = _prepare(name, parameters, methods, constants)
    pnames = [p.name for p in params]
    levels0 = {p: 0 for p in params}
    consts = {}                                  # block 0, shared: expr -> (symbol, body)
    bodies = []
    for m in methods:
        bodies.append(_method_lines(m, levels0, consts))

    init = _init_lines(params, constants, consts, rk4[0] if rk4 else None, bodies)
    lines = [f"# generated by controller.codegen from {origin}; do not edit",
             "import math", "", "",
             f"class {name}:"]
    lines[0] = f"# generated by controller.codegen from {' '.join(origin.split())}; do not edit"
    origin = _docstring(origin)
    text = _docstring(doc) + "\n\n    " if doc.strip() else ""
    lines.append(f'    """{text}generated by controller.codegen from {origin}; do not edit"""')
    lines.append("")
    lines.append(f"    PARAMETERS = {tuple(pnames)!r}")
    lines.append(f"    CONSTANTS = {tuple(constants)!r}")
    if rk4:
        r = rk4[0]
        lines += [f"    MAX_SUBSTEPS = {r.max_substeps!r}",
                  f"    STATES = {tuple(x.name for x in r.states)!r}    # of {r.name}",
                  f"    INPUTS = {tuple(u.name for u in r.inputs)!r}",
                  f"    STATE_ARG = {r.state_arg!r}"]
    lines.append("")
    lines += ["    " + ln for ln in init]
    lines += ["", "    @classmethod",
              "    def from_params(cls, params, **kwargs):",
              '        """An instance with the parameters taken from a mapping or an object\'s '
              'attributes."""',
              "        get = params.__getitem__ if hasattr(params, 'keys') else "
              "params.__getattribute__",
              "        return cls(*[get(n) for n in cls.PARAMETERS], **kwargs)"]
    for m, (body, _) in zip(methods, bodies):
        lines.append("")
        lines += ["    " + ln for ln in body]
    source = "\n".join(lines) + "\n"
    compile(source, f"<generated {name}>", "exec")     # a syntax error is ours: fail here
    return source


def _init_program(params, constants, consts, rk4):
    """``(temps, assigns, const_values, rate)`` of ``__init__``: one cse over every
    parameter-only expression (block 0, the constants, the rate); ``assigns`` are the block-0
    symbols that are not a temp themselves, ``(symbol, expr)``. Shared by both printers."""
    for cname, e in constants.items():
        e = sp.sympify(e)
        if not e.free_symbols <= set(params):
            raise CodegenError(f"constant {cname} depends on {e.free_symbols - set(params)}, "
                               "not only on parameters")
    rate = None
    if rk4 is not None and rk4.rate is not None:
        rate = rk4.rate
        if not rate.free_symbols <= set(params):
            raise CodegenError(f"rate of {rk4.name} depends on "
                               f"{rate.free_symbols - set(params)}, not only on parameters")
    entries = list(consts.values())
    exprs = [body for _, body in entries] + [sp.sympify(e) for e in constants.values()]
    if rate is not None:
        exprs.append(rate)
    temps, reduced = _cse(exprs, "_p", 0)
    rename = {}
    for (s, _), e in zip(entries, reduced):
        if e in dict(temps) and e not in rename:
            rename[e] = s                     # the temp is that constant: give it its name
    temps = [(rename.get(s, s), e.xreplace(rename)) for s, e in temps]
    reduced = [e.xreplace(rename) for e in reduced]
    n = len(entries)
    assigns = [(s, e) for (s, _), e in zip(entries, reduced[:n]) if e != s]
    const_values = list(zip(constants, reduced[n:n + len(constants)]))
    return temps, assigns, const_values, (reduced[-1] if rate is not None else None)


def _init_lines(params, constants, consts, rk4, bodies):
    """``__init__``: the parameters kept, one cse over every parameter-only expression."""
    printer = _Printer(aliases=False)
    temps, assigns, const_values, rate = _init_program(params, constants, consts, rk4)
    sig = ", ".join(p.name for p in params)
    kw = f", *, max_substep={rk4.max_substep!r}" if rk4 is not None else ""
    out = [f"def __init__(self{', ' + sig if sig else ''}{kw}):"]
    if rk4 is not None:
        out += ["    if not max_substep > 0.0:",
                "        raise ValueError(f\"max_substep = {max_substep!r} must be > 0\")"]
    for p in params:
        out.append(f"    self.{p.name} = {p.name}")
    if temps + assigns:
        out.append("    # every parameter-only subexpression of the methods, computed once")
    for s, e in temps + assigns:
        out.append(f"    {s.name} = {printer.doprint(e)}")
    for cname, e in const_values:
        out.append(f"    self.{cname} = {printer.doprint(e)}")
    names = [s.name for s, _ in temps + assigns] + [f"self.{c}" for c, _ in const_values]
    if names:                   # a division by zero or an overflow: refused as in C
        out += ["    if not all(map(math.isfinite, (" + ", ".join(names) + ",))):",
                "        raise OverflowError(\"a parameter-only subexpression is not finite\")"]
    for _, (mname, used) in bodies:
        names = sorted(used, key=_const_key(params))
        if names:
            out.append(f"    self._k_{mname} = ({', '.join(names)},)")
    if rk4 is not None:
        if rate is not None:
            out += [f"    _rate = {printer.doprint(rate)}    # fastest rate [1/s]",
                    f"    self.max_substep = (min(max_substep, {rk4.rate_factor!r} / _rate) "
                    "if _rate > 0.0 else max_substep)"]
        else:
            out.append("    self.max_substep = max_substep")
        out.append(f"    self._max_h = {rk4.max_substeps!r} * self.max_substep")
    if len(out) == 1:
        out.append("    pass")                  # no parameters, nothing to compute
    return out


def _const_key(params):
    order = {p.name: i for i, p in enumerate(params)}

    def key(n):
        return (0, order[n]) if n in order else (1, int(n[2:]))
    return key


def _method_program(m, levels0, consts):
    """``(levels, temps, reduced, used)`` of a plain method: its outputs with the
    parameter-only parts lifted into ``consts`` (block 0), one cse over the rest, and the
    names of the level-0 symbols it reads. Shared by the Python and the C printers."""
    levels = dict(levels0)
    levels.update({a: 1 for a in m.args})
    lifter = _Lifter(levels, [consts, None], ["_c"])
    outs = [lifter.lift(e, 1) for e in m.outputs]
    temps, reduced = _cse(outs, "_x", 0)
    return levels, temps, reduced, _used_constants(levels, consts, temps, reduced)


def _method_lines(m, levels0, consts):
    """``(lines, (name, constant names used))`` of one method."""
    if m.kind == "rk4":
        return _rk4_lines(m, levels0, consts)
    levels, temps, reduced, used = _method_program(m, levels0, consts)
    printer = _Printer(aliases=True)
    body = [f"{s.name} = {printer.doprint(e)}" for s, e in temps]
    ret = (printer.doprint(reduced[0]) if m.scalar else
           "(" + ", ".join(printer.doprint(e) for e in reduced) + ("," if len(reduced) == 1
                                                                   else "") + ")")
    lines = [f"def {m.name}(self, {', '.join(a.name for a in m.args)}):"]
    if m.doc:
        lines.append(f'    """{_docstring(m.doc)}"""')
    if used:
        lines.append(_unpack_line(used, levels, m.name))
    lines += ["    " + ln for ln in printer.alias_lines()]
    lines += ["    " + ln for ln in body]
    lines.append(f"    return {ret}")
    return lines, (m.name, used)


def _used_constants(levels, consts, temps, exprs):
    """Names of the level-0 symbols (parameters, ``_c<n>``) that ``temps`` (pairs) and
    ``exprs`` read."""
    wanted = {s for s, _ in consts.values()} | {s for s, lv in levels.items() if lv == 0}
    found = set()
    for e in [e for _, e in temps] + list(exprs):
        found |= e.free_symbols & wanted
    return {s.name for s in found}


def _unpack_line(used, levels, name):
    """``a, b, _c0, = self._k_<name>``: the method's constants, in __init__'s order."""
    params = [s for s, lv in levels.items() if lv == 0]
    return f"    {', '.join(sorted(used, key=_const_key(params)))}, = self._k_{name}"


@dataclass
class _Rk4Program:
    """An RK4 step as statements that the Python and the C printers both write out:
    ``pre`` once per call (``(name, text)``), ``body`` per substep (``(name, text)`` or
    ``("#", comment)``), the texts printed by ``printer`` and otherwise made of names,
    ``+``, ``*`` and numbers, valid in both languages."""

    levels: dict
    used: set
    pre: list
    body: list


def _rk4_program(m, levels0, consts, printer):
    t, states, inputs = m.time, m.states, m.inputs
    levels = dict(levels0)
    levels.update({u: 1 for u in inputs})
    levels[t] = 2
    levels.update({x: 3 for x in states})
    blk_u, blk_t = {}, {}
    lifter = _Lifter(levels, [consts, blk_u, blk_t], ["_c", "_v", "_w"])
    outs = [lifter.lift(e, 3) for e in m.outputs]
    u_entries, t_entries = list(blk_u.values()), list(blk_t.values())
    u_temps, u_red = _cse([b for _, b in u_entries], "_v", len(u_entries))
    t_temps, t_red = _cse([b for _, b in t_entries], "_w", len(t_entries))
    x_temps, x_red = _cse(outs, "_x", 0)
    used = _used_constants(levels, consts, u_temps + t_temps + x_temps, u_red + t_red + x_red)
    P = printer.doprint
    stage_syms = set()
    for s, e in x_temps:
        stage_syms |= e.free_symbols
    for e in x_red:
        stage_syms |= e.free_symbols
    uses_time = bool(t_entries) or t in stage_syms     # (a level-2 entry is a function of t)
    used_states = [j for j, x in enumerate(states) if x in stage_syms]

    pre = []
    if u_entries:
        pre.append(("#", "once per step: inputs and parameters only"))
        pre += [(s.name, P(e)) for s, e in u_temps]
        pre += [(s.name, P(e)) for (s, _), e in zip(u_entries, u_red)]

    def time_block(tname):
        sub = {t: sp.Symbol(tname)}
        return ([(s.name, P(e.xreplace(sub))) for s, e in t_temps]
                + [(s.name, P(e.xreplace(sub))) for (s, _), e in zip(t_entries, t_red)])

    def stage(k, tname):
        sub = {x: (x if k == 1 else sp.Symbol(f"_y{j}")) for j, x in enumerate(states)}
        if uses_time:
            sub[t] = sp.Symbol(tname)
        temp_syms = {s for s, _ in x_temps}
        out_names = [f"_f{k}_{j}" for j in range(len(states))]
        renamed, direct = {}, []
        for j, e in enumerate(x_red):
            if e in temp_syms and e not in renamed:
                renamed[e] = sp.Symbol(out_names[j])
            else:
                direct.append(j)
        sub.update(renamed)
        out = [("#", f"stage {k}")]
        for s, e in x_temps:
            out.append((sub.get(s, s).name, P(e.xreplace(sub))))
        for j in direct:
            out.append((out_names[j], P(x_red[j].xreplace(sub))))
        return out

    body = []
    if uses_time:
        body.append(("_t1", f"{t.name} + _i * _dt"))
    body += time_block("_t1")
    body += stage(1, "_t1")
    if uses_time:
        body.append(("_t2", "_t1 + _half"))
    body += time_block("_t2")
    for k, coef in ((2, "_half"), (3, "_half"), (4, "_dt")):
        if k == 4:
            if uses_time:
                body.append(("_t3", "_t1 + _dt"))
            body += time_block("_t3")
        body += [(f"_y{j}", f"{states[j].name} + {coef} * _f{k - 1}_{j}") for j in used_states]
        body += stage(k, "_t2" if k < 4 else "_t3")
    body += [(x.name, f"{x.name} + _sixth * (_f1_{j} + 2.0 * (_f2_{j} + _f3_{j}) + _f4_{j})")
             for j, x in enumerate(states)]
    return _Rk4Program(levels, used, pre, body)


def _rk4_lines(m, levels0, consts):
    states = m.states
    printer = _Printer(aliases=True)
    prog = _rk4_program(m, levels0, consts, printer)
    used, levels = prog.used, prog.levels

    def py(stmt, ind):
        name, text = stmt
        if name == "#":
            return f"{ind}# {text}"
        if text.startswith(f"{name} + _sixth * "):           # the RK4 update
            return f"{ind}{name} += {text[len(name) + 3:]}"
        return f"{ind}{name} = {text}"

    h = m.step_size
    xs = ", ".join(x.name for x in states)
    if m.state_arg is None:
        sig = ", ".join(a.name for a in m.args)
    else:
        sig = ", ".join([m.time.name, m.state_arg] + [u.name for u in m.inputs])
    lines = [f"def {m.name}(self, {sig}, {h}):"]
    lines.append(f'    """{_docstring(m.doc or _rk4_doc(m))}"""')
    lines += [f"    if not {h} <= self._max_h:    # stiff parameters: refuse, never hang",
              f"        raise ValueError(f\"a step of {{{h}:g}} s needs more than "
              f"{{self.MAX_SUBSTEPS}} RK4 substeps \"",
              "                         f\"of at most {self.max_substep:.3g} s "
              "(stiff parameters)\")"]
    if used:
        lines.append(_unpack_line(used, levels, m.name))
    alias_at = len(lines)
    if m.state_arg is not None:
        lines.append(f"    {xs}{',' if len(states) == 1 else ''} = {m.state_arg}")
    lines += [f"    _n = max(1, math.ceil({h} / self.max_substep - 1e-9))",
              f"    _dt = {h} / _n",
              "    _half, _sixth = 0.5 * _dt, _dt / 6.0"]
    lines += [py(st, "    ") for st in prog.pre]
    lines.append("    for _i in range(_n):")
    lines += [py(st, "        ") for st in prog.body]
    lines.append(f"    return ({xs}{',' if len(states) == 1 else ''})")
    lines[alias_at:alias_at] = ["    " + ln for ln in printer.alias_lines()]
    return lines, (m.name, used)


def _rk4_doc(m):
    xs = ", ".join(x.name for x in m.states)
    us = ", ".join(u.name for u in m.inputs)
    held = f" with ({us}) held" if us else ""
    src = f" ({m.state_arg})" if m.state_arg else ""
    return (f"({xs}) at {m.time.name} + {m.step_size} from ({xs}){src} at {m.time.name}{held}: "
            f"classical RK4 on equal substeps of at most self.max_substep.")


# -- tools -----------------------------------------------------------------------------------
def compile_source(source, filename="<generated>"):
    """Execute generated ``source`` in a fresh namespace and return the namespace (a dict)."""
    namespace = {"__name__": "controller.codegen.generated"}
    exec(compile(source, filename, "exec"), namespace)
    return namespace


def bench_step(model, params=None, repeat=7, number=2000, h=1e-3, t=0.3,
               x=(0.2, 0.1, 0.01, -0.02), u=0.1):
    """Seconds per ``step`` call of a generated IWIP model class against the hand-written
    ``plant_model.Integrator.step``: the best of ``repeat`` interleaved timeit runs of
    ``number`` calls each (for ``idapbc bench``; nothing here asserts a time).

    ``model``: a generated class with ``from_params`` and ``step(t, q1, q2, p1, p2, u, h)``
    (or ``step(t, x, u, h)`` if generated with ``state_arg``); ``params``: an
    ``IWIPParameters`` (default: thesis Table 4.2). Returns seconds per call:
    ``"hand"`` (``step(t, x, u, h)``, the state a tuple, as the plant slave calls it),
    ``"generated"`` (called as the slave would with the state a tuple: ``step(t, x, u, h)``
    or ``step(t, *x, u, h)``), ``"generated_unpacked"`` (only for the unpacked signature:
    ``step(t, q1, q2, p1, p2, u, h)``), and ``"ratio"`` = generated / hand.
    """
    from plant_model import Integrator, IWIPParameters

    params = params if params is not None else IWIPParameters()
    ns = {"gen": model.from_params(params).step, "hand": Integrator(params).step,
          "t": t, "x": tuple(x), "u": u, "h": h}
    ns.update(zip(("q1", "q2", "p1", "p2"), x))
    timers = {"hand": timeit.Timer("hand(t, x, u, h)", globals=ns)}
    if getattr(model, "STATE_ARG", None):
        timers["generated"] = timeit.Timer("gen(t, x, u, h)", globals=ns)
    else:
        timers["generated"] = timeit.Timer("gen(t, *x, u, h)", globals=ns)
        timers["generated_unpacked"] = timeit.Timer("gen(t, q1, q2, p1, p2, u, h)", globals=ns)
    best = dict.fromkeys(timers, math.inf)
    for _ in range(repeat):
        for key, timer in timers.items():
            best[key] = min(best[key], timer.timeit(number) / number)
    best["ratio"] = best["generated"] / best["hand"]
    return best

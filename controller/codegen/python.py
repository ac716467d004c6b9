"""The code generator's Python printer: a model's methods as a pure-Python class.

The class needs nothing but the standard library's :mod:`math` (the FMU runtime is pure
CPython)::

    src = python_class("IWIPModel", parameters,
                       [method("rhs", (t, q1, q2, p1, p2, u), rhs_exprs),
                        rk4_step_method(t, (q1, q2, p1, p2), (u,), rhs_exprs, rate=rate)])
    IWIPModel = compile_source(src)["IWIPModel"]
    model = IWIPModel.from_params({"m": 0.2, ...})       # or IWIPModel(m=..., M=..., ...)
    model.step(t, q1, q2, p1, p2, u, h)                  # -> (q1, q2, p1, p2)

``__init__`` computes the parameter-only subexpressions of all methods once and keeps them
in a tuple per method (``self._k_<method>``), unpacked into locals at each call; a plain
method returns a tuple (a sequence of outputs) or a value (a single expression); the RK4
step is ``step(self, t, x..., u..., h)`` (:mod:`controller.codegen.program`).

Printing is sympy's :class:`~sympy.printing.pycode.PythonCodePrinter` (strict: an expression
it cannot write as plain Python is an error here, not a comment in the output), with ``math``
functions bound to locals in the per-call methods, floats written by ``repr`` (they round-trip
exactly) and rationals as exact divisions of integers (``(1/3)*x``). Nothing is evaluated with
``eval`` at run time. :func:`compile_source` executes the source (for tests and tools).
"""
import ast
import math
import textwrap
import timeit

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from fmu_src.contract import MESSAGES

from ..series import CHEBYSHEV_PY
from .program import (CodegenError, _const_key, _init_program, _method_program, _prepare,
                      _rk4_program, banner, double_repr)

__all__ = ["python_class", "compile_source", "bench_step"]

#: Builtins the printer may call (Max, Min, Abs).
_BUILTINS = frozenset({"max", "min", "abs"})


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
        known = {s.name for s in sp.sympify(expr).free_symbols} | _BUILTINS | {"_chebyshev"}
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

    def _print_ChebyshevSeries(self, expr):
        x, m, h, *c = expr.args
        return (f"_chebyshev({self._print(x)}, {double_repr(m)}, {double_repr(h)}, "
                f"({', '.join(double_repr(a) for a in c)},))")

    def alias_lines(self):
        return [f"_{n} = math.{n}" for n in sorted(self.used)]


def _docstring(text):
    """``text`` safe inside a triple-quoted docstring of the generated source."""
    return " ".join(str(text).split()).replace("\\", "\\\\").replace('"', '\\"')


def python_class(name, parameters, methods, constants=None, doc="", origin="sympy expressions",
                 generator="controller.codegen"):
    """Source text of a pure-Python class ``name`` (imports: ``math`` only).

    Parameters
    ----------
    name : str
        The class name.
    parameters : sequence of sympy.Symbol
        The parameters in order: the arguments of the generated ``__init__(self,
        <parameters>[, *, max_substep=...])`` and its ``PARAMETERS``; each is kept as an
        attribute. The generated ``from_params(params, **kw)`` takes them from a mapping or
        from attributes.
    methods : sequence of Method
        From :func:`~controller.codegen.program.method` and
        :func:`~controller.codegen.program.rk4_step_method`.
    constants : dict, optional
        ``{name: expression of the parameters}`` set as attributes by ``__init__``
        (``CONSTANTS`` lists their names).
    doc : str
        The class docstring.
    origin, generator : str
        What the source was generated from and by, for the banner
        (:func:`~controller.codegen.program.banner`): the first line of the module and the
        last paragraph of the class docstring.

    Returns
    -------
    str
        The module source.
    """
    params, methods, constants, rk4 = _prepare(name, parameters, methods, constants)
    pnames = [p.name for p in params]
    levels0 = {p: 0 for p in params}
    consts = {}                                  # block 0, shared: expr -> (symbol, body)
    bodies = []
    for m in methods:
        bodies.append(_method_lines(m, levels0, consts))

    init = _init_lines(params, constants, consts, rk4[0] if rk4 else None, bodies)
    head = banner(origin, generator)
    lines = [f"# {head}", "import math", "", "", f"class {name}:"]
    lines += _class_head(doc, head, pnames, constants, rk4[0] if rk4 else None)
    lines += ["    " + ln for ln in init]
    lines += ["", *_FROM_PARAMS]
    for m, (body, _) in zip(methods, bodies):
        lines.append("")
        lines += ["    " + ln for ln in body]
    if any("_chebyshev(" in ln for ln in lines):
        lines[2:2] = ["", *CHEBYSHEV_PY.rstrip("\n").split("\n"), ""]
    source = "\n".join(lines) + "\n"
    compile(source, f"<generated {name}>", "exec")     # a syntax error is ours: fail here
    return source


def _class_head(doc, head, pnames, constants, rk4):
    """The class's docstring (``doc``, then the banner ``head``) and its tables: the
    parameters, the constants and, with the RK4 method ``rk4``, its substeps, states and
    inputs."""
    text = _docstring(doc) + "\n\n    " if doc.strip() else ""
    lines = [f'    """{text}{_docstring(head)}"""', "",
             f"    PARAMETERS = {tuple(pnames)!r}",
             f"    CONSTANTS = {tuple(constants)!r}"]
    if rk4 is not None:
        lines += [f"    MAX_SUBSTEPS = {rk4.max_substeps!r}",
                  f"    STATES = {tuple(x.name for x in rk4.states)!r}    # of {rk4.name}",
                  f"    INPUTS = {tuple(u.name for u in rk4.inputs)!r}",
                  f"    STATE_ARG = {rk4.state_arg!r}"]
    return lines + [""]


#: The generated ``from_params`` (a class method, indented in the class).
_FROM_PARAMS = [
    "    @classmethod",
    "    def from_params(cls, params, **kwargs):",
    '        """An instance with the parameters taken from a mapping or an object\'s '
    'attributes."""',
    "        get = params.__getitem__ if hasattr(params, 'keys') else "
    "params.__getattribute__",
    "        return cls(*[get(n) for n in cls.PARAMETERS], **kwargs)"]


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


def _unpack_line(used, levels, name):
    """``a, b, _c0, = self._k_<name>``: the method's constants, in __init__'s order."""
    params = [s for s, lv in levels.items() if lv == 0]
    return f"    {', '.join(sorted(used, key=_const_key(params)))}, = self._k_{name}"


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
    refusal = textwrap.wrap(MESSAGES["substeps"].format(
        h=f"{{{h}:g}}", substeps="{self.MAX_SUBSTEPS}", max_substep="{self.max_substep:.3g}"),
        65 + len(h))                # the refusal of the contract, as an f-string
    pieces = [f'f"{piece} "' for piece in refusal[:-1]] + [f'f"{refusal[-1]}"']
    lines += [f"    if not {h} <= self._max_h:    # stiff parameters: refuse, never hang",
              f"        raise ValueError({pieces[0]}"]
    lines += [f"                         {piece}" for piece in pieces[1:]]
    lines[-1] += ")"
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


def bench_step(model, params, hand, repeat=7, number=2000, h=1e-3, t=0.3,
               x=(0.2, 0.1, 0.01, -0.02), u=0.1):
    """Seconds per ``step`` call of a generated model class and of another step to compare
    (the best of ``repeat`` interleaved timeit runs of ``number`` calls each; nothing here
    asserts a time).

    Parameters
    ----------
    model : type
        A generated class with ``from_params`` and ``step(t, x1..xn, u, h)``, or
        ``step(t, x, u, h)`` if generated with ``state_arg``.
    params : mapping or object
        The parameters ``model.from_params`` takes.
    hand : callable
        The step to compare, called ``hand(t, x, u, h)`` with the state a tuple (as the
        plant slave calls its step).
    repeat, number : int
        Timeit runs and calls per run.
    h, t, x, u : float, float, sequence of float, float
        Step size [s], time [s], state and input of every call.

    Returns
    -------
    dict
        Seconds per call: ``"hand"``, ``"generated"`` (called as the slave would, the state
        a tuple: ``step(t, x, u, h)`` or ``step(t, *x, u, h)``), ``"generated_unpacked"``
        (only for the unpacked signature: ``step(t, x1, .., xn, u, h)``), and ``"ratio"`` =
        generated / hand.
    """
    ns = {"gen": model.from_params(params).step, "hand": hand,
          "t": t, "x": tuple(x), "u": u, "h": h}
    states = [f"x{i}" for i in range(len(ns["x"]))]
    ns.update(zip(states, ns["x"]))
    timers = {"hand": timeit.Timer("hand(t, x, u, h)", globals=ns)}
    if getattr(model, "STATE_ARG", None):
        timers["generated"] = timeit.Timer("gen(t, x, u, h)", globals=ns)
    else:
        timers["generated"] = timeit.Timer("gen(t, *x, u, h)", globals=ns)
        timers["generated_unpacked"] = timeit.Timer(f"gen(t, {', '.join(states)}, u, h)",
                                                    globals=ns)
    best = dict.fromkeys(timers, math.inf)
    for _ in range(repeat):
        for key, timer in timers.items():
            best[key] = min(best[key], timer.timeit(number) / number)
    best["ratio"] = best["generated"] / best["hand"]
    return best

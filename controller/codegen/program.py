"""The code generator's program, shared by its Python and C printers.

A :class:`Method` is what one generated method computes: :func:`method` (outputs of its
arguments) or :func:`rk4_step_method` (the classical RK4 step of ``dx/dt = rhs(t, x, u)``
with ``u`` held, on equal substeps). From the methods of one model this module derives the
statements both printers write out, in the same order:

- ``__init__`` (:func:`_init_program`, once per parameter set): every maximal subexpression
  whose free symbols are parameters only, for all methods together, through one
  :func:`sympy.cse`;
- a plain method (:func:`_method_program`): the parameter-only parts lifted into
  ``__init__``, one :func:`sympy.cse` over all its outputs;
- an RK4 step (:func:`_rk4_program`): the right-hand side written out four times per
  substep; subexpressions of the parameters and inputs only are computed once per call,
  those of time (and inputs) once per distinct stage time (stages 2 and 3 share theirs),
  the rest per stage (:class:`_Lifter`).

:func:`_prepare` checks the names of a model; :data:`MAX_SUBSTEPS` bounds the substeps of
one generated step (a larger step is refused, never run for long).
"""
import keyword
import math
from dataclasses import dataclass

import mpmath
import sympy as sp

from ..errors import CodegenError

__all__ = ["CodegenError", "MAX_SUBSTEPS", "Method", "method", "rk4_step_method",
           "double_repr", "banner"]

#: Most RK4 substeps in one generated step: a step that needs more is refused (the Python
#: method raises ValueError, the C function returns 1).
MAX_SUBSTEPS = 100_000

#: Names the generated code defines or calls; symbols, methods and constants may not use them.
_RESERVED = frozenset({"self", "math", "cls", "PARAMETERS", "CONSTANTS", "MAX_SUBSTEPS",
                       "STATES", "INPUTS", "STATE_ARG", "from_params", "max_substep",
                       "params", "kwargs", "get", "max", "min", "abs", "range", "float",
                       "hasattr", "classmethod", "ValueError"})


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

    Parameters
    ----------
    name : str
        The method's name.
    args : sequence of sympy.Symbol
        Its arguments, in order (after ``self``).
    outputs : sympy expression, or sequence or Matrix of them
        A single expression (the method returns its value) or several (it returns a tuple,
        a Matrix row by row); their free symbols must be parameters of the class or
        arguments.
    doc : str
        The method's docstring.

    Returns
    -------
    Method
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
    equal substeps, ``n = max(1, ceil(h / self.max_substep - 1e-9))``; a step with
    ``h > max_substeps * self.max_substep`` is refused (ValueError in Python, 1 from C).

    Parameters
    ----------
    time : sympy.Symbol
        The time ``t`` [s].
    states, inputs : sequence of sympy.Symbol
        The state ``x`` and the inputs ``u``, held over the step.
    rhs : sequence or Matrix of sympy expressions
        ``dx/dt``, one per state.
    rate : sympy expression, optional
        The fastest rate of the system [1/s], of the parameters only: the generated
        ``__init__(..., max_substep=...)`` sets ``self.max_substep = min(max_substep,
        rate_factor / rate) if rate > 0.0 else max_substep``; without it
        ``self.max_substep = max_substep``.
    rate_factor : float
        Substeps per time constant of ``rate``, inverted (> 0).
    max_substep : float
        The default of that keyword of ``__init__`` [s] (> 0).
    max_substeps : int
        Most substeps in one step (>= 1).
    name, step_size : str
        The method's name and its step argument's.
    state_arg : str, optional
        ``"x"`` gives ``step(self, t, x, u1..um, h)``, the state as one sequence.
    doc : str
        The method's docstring (default: one generated from the names).

    Returns
    -------
    Method
        At most one RK4 method per class.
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


# -- shared by both printers ------------------------------------------------------------
def double_repr(number):
    """A sympy Float as the literal of the double it rounds to (``repr`` round-trips
    exactly); a Float beyond the range of a double (``Float("1e400")``) is refused."""
    value = float(number)
    if not math.isfinite(value):
        raise CodegenError(f"the number {mpmath.libmp.to_str(number._mpf_, 6)} is beyond "
                           "the range of a double")
    return repr(value)


def banner(origin, generator="controller.codegen"):
    """The first line of every generated file, without comment markers.

    Parameters
    ----------
    origin : str
        What the file was generated from (a file, a test), on one line.
    generator : str
        What wrote it or the command that writes it again.

    Returns
    -------
    str
        ``"Generated by GENERATOR from ORIGIN; do not edit."``
    """
    generator, origin = (" ".join(str(text).split()) for text in (generator, origin))
    return f"Generated by {generator} from {origin}; do not edit."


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


# -- the model -----------------------------------------------------------------------------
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


def _used_constants(levels, consts, temps, exprs):
    """Names of the level-0 symbols (parameters, ``_c<n>``) that ``temps`` (pairs) and
    ``exprs`` read."""
    wanted = {s for s, _ in consts.values()} | {s for s, lv in levels.items() if lv == 0}
    found = set()
    for e in [e for _, e in temps] + list(exprs):
        found |= e.free_symbols & wanted
    return {s.name for s in found}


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


@dataclass
class _Rk4Blocks:
    """An RK4 step's right-hand side lifted by level, one cse per block: the block ``u`` of
    the inputs and parameters (entries ``(symbol, body)``, temps, reduced bodies), the time
    block ``t`` likewise, the stage's outputs ``x``; whether a stage reads the time, and the
    states it reads."""

    time: object
    states: tuple
    u_entries: list
    u_temps: list
    u_red: list
    t_entries: list
    t_temps: list
    t_red: list
    x_temps: list
    x_red: list
    uses_time: bool
    used_states: list

    def once(self, P):
        """The statements of the block ``u``, computed once per call."""
        if not self.u_entries:
            return []
        return ([("#", "once per step: inputs and parameters only")]
                + [(s.name, P(e)) for s, e in self.u_temps]
                + [(s.name, P(e)) for (s, _), e in zip(self.u_entries, self.u_red)])

    def time_block(self, tname, P):
        """The statements of the time block at the stage time ``tname``."""
        sub = {self.time: sp.Symbol(tname)}
        return ([(s.name, P(e.xreplace(sub))) for s, e in self.t_temps]
                + [(s.name, P(e.xreplace(sub)))
                   for (s, _), e in zip(self.t_entries, self.t_red)])

    def stage(self, k, tname, P):
        """Stage ``k`` at the time ``tname``: ``_f<k>_<j>`` of ``_y<j>`` (stage 1: of x)."""
        states = self.states
        sub = {x: (x if k == 1 else sp.Symbol(f"_y{j}")) for j, x in enumerate(states)}
        if self.uses_time:
            sub[self.time] = sp.Symbol(tname)
        temp_syms = {s for s, _ in self.x_temps}
        out_names = [f"_f{k}_{j}" for j in range(len(states))]
        renamed, direct = {}, []
        for j, e in enumerate(self.x_red):
            if e in temp_syms and e not in renamed:
                renamed[e] = sp.Symbol(out_names[j])
            else:
                direct.append(j)
        sub.update(renamed)
        out = [("#", f"stage {k}")]
        for s, e in self.x_temps:
            out.append((sub.get(s, s).name, P(e.xreplace(sub))))
        for j in direct:
            out.append((out_names[j], P(self.x_red[j].xreplace(sub))))
        return out


def _rk4_blocks(m, levels, consts):
    """``(blocks, used)``: the :class:`_Rk4Blocks` of ``m`` at ``levels`` (parameter-only
    parts lifted into ``consts``) and the names of the level-0 symbols they read."""
    t, states = m.time, m.states
    blk_u, blk_t = {}, {}
    lifter = _Lifter(levels, [consts, blk_u, blk_t], ["_c", "_v", "_w"])
    outs = [lifter.lift(e, 3) for e in m.outputs]
    u_entries, t_entries = list(blk_u.values()), list(blk_t.values())
    u_temps, u_red = _cse([b for _, b in u_entries], "_v", len(u_entries))
    t_temps, t_red = _cse([b for _, b in t_entries], "_w", len(t_entries))
    x_temps, x_red = _cse(outs, "_x", 0)
    used = _used_constants(levels, consts, u_temps + t_temps + x_temps, u_red + t_red + x_red)
    stage_syms = set().union(*(e.free_symbols for _, e in x_temps),
                             *(e.free_symbols for e in x_red))
    uses_time = bool(t_entries) or t in stage_syms     # (a level-2 entry is a function of t)
    used_states = [j for j, x in enumerate(states) if x in stage_syms]
    return _Rk4Blocks(t, states, u_entries, u_temps, u_red, t_entries, t_temps, t_red,
                      x_temps, x_red, uses_time, used_states), used


def _rk4_program(m, levels0, consts, printer):
    """The :class:`_Rk4Program` of the RK4 method ``m``: its blocks once per call, then per
    substep the four stages at the times ``_t1``, ``_t2`` (stages 2 and 3) and ``_t3``, and
    the update of the state."""
    t, states, inputs = m.time, m.states, m.inputs
    levels = dict(levels0)
    levels.update({u: 1 for u in inputs})
    levels[t] = 2
    levels.update({x: 3 for x in states})
    blocks, used = _rk4_blocks(m, levels, consts)
    P = printer.doprint
    uses_time = blocks.uses_time
    body = []
    if uses_time:
        body.append(("_t1", f"{t.name} + _i * _dt"))
    body += blocks.time_block("_t1", P)
    body += blocks.stage(1, "_t1", P)
    if uses_time:
        body.append(("_t2", "_t1 + _half"))
    body += blocks.time_block("_t2", P)
    for k, coef in ((2, "_half"), (3, "_half"), (4, "_dt")):
        if k == 4:
            if uses_time:
                body.append(("_t3", "_t1 + _dt"))
            body += blocks.time_block("_t3", P)
        body += [(f"_y{j}", f"{states[j].name} + {coef} * _f{k - 1}_{j}")
                 for j in blocks.used_states]
        body += blocks.stage(k, "_t2" if k < 4 else "_t3", P)
    body += [(x.name, f"{x.name} + _sixth * (_f1_{j} + 2.0 * (_f2_{j} + _f3_{j}) + _f4_{j})")
             for j, x in enumerate(states)]
    return _Rk4Program(levels, used, blocks.once(P), body)

"""The code generator's C printer: a model's methods as C99 with ``<math.h>`` only (the
native FMUs' model), from the same program as the Python printer's.

The :class:`~controller.codegen.program.Method` objects that
:func:`~controller.codegen.python.python_class` writes as a Python class are written here as::

    typedef struct { double m, ..., _c0, ..., max_substep, max_h; } Model;
    static int model_init(Model *self, const double *params, double max_substep);
    static void model_<name>(const Model *self, const double *in, double *out);   /* plain */
    static int model_<step>(const Model *self, const double *in, double h, double *out);

Every plain method takes its arguments as one array ``in`` (in the order of ``Method.args``)
and writes its outputs to ``out``; the RK4 step takes ``in = (t, x..., u...)`` and writes
the state at ``t + h`` to ``out``, returning 1 (nothing written) when the step needs more
than ``MAX_SUBSTEPS`` substeps, as the Python method raises. ``model_init`` stores the
parameters and every parameter-only subexpression, and returns the position (from 1) of
the first subexpression that is not finite (a division by zero or an overflow in the
generated equations; the Python ``__init__`` raises OverflowError then), else 0. The
lifting of parameter-only parts, the common subexpressions and the RK4 statements are
:mod:`controller.codegen.program`'s, in the same order; floats are written by ``repr``
(exact), so the C code computes what the Python code computes, operation for operation.
"""

import re

import sympy as sp
from sympy.printing.c import C99CodePrinter

from ..series import EDGE
from .program import (CodegenError, _const_key, _init_program, _method_program, _prepare,
                      _rk4_program, banner, double_repr)

#: Names of <math.h> that printed expressions may use.
_C_MATH = frozenset("""sin cos tan asin acos atan atan2 sinh cosh tanh asinh acosh atanh exp
expm1 log log10 log2 log1p sqrt cbrt hypot pow fabs fmax fmin ceil floor erf erfc tgamma lgamma
NAN INFINITY""".split())
#: C keywords and names a symbol may not take (the generated code uses them).
_C_RESERVED = _C_MATH | frozenset("""auto break case char const continue default do double
else enum extern float for goto if inline int long register restrict return short signed
sizeof static struct switch typedef union unsigned void volatile while _Bool _Complex
_Imaginary fmod isfinite M_PI self in out Model""".split())
#: Names a printed Chebyshev series uses (:data:`CHEBYSHEV_C` defines the function).
_C_SERIES = frozenset({"idapbc_chebyshev", "const", "double"})
#: Clenshaw's recurrence for :class:`controller.series.ChebyshevSeries`, the operations of
#: :func:`controller.series.clenshaw` in its order (written once per translation unit).
CHEBYSHEV_C = """#ifndef IDAPBC_CHEBYSHEV
#define IDAPBC_CHEBYSHEV
/* sum_k c[k] T_k((x - m)/h): Clenshaw's recurrence (a Chebyshev series of the design),
   NaN beyond its interval */
static double idapbc_chebyshev(double x, double m, double h, int n, const double *c)
{
    const double t = (x - m) / h;
    const double t2 = t + t;
    double b1 = 0.0, b2 = 0.0, b0;
    int k;
    for (k = n - 1; k > 0; k--) {
        b0 = c[k] + t2 * b1 - b2;
        b2 = b1;
        b1 = b0;
    }
    if (!(fabs(t) <= 1.0 + @EDGE@)) return NAN;    /* outside the design's region */
    return c[0] + t * b1 - b2;
}
#endif
""".replace("@EDGE@", repr(EDGE))


class _CPrinter(C99CodePrinter):
    """C99 printer: math.h only (no M_PI: it is POSIX, not C99), floats and the constants pi
    and e by ``repr``, ``x**2`` of a symbol as ``(x*x)`` (as the Python printer writes it);
    an expression it cannot print is an error."""

    def __init__(self):
        super().__init__({"strict": True, "math_macros": {}})   # M_PI, M_SQRT2 are not C99

    def _print_NumberSymbol(self, expr):
        return repr(float(expr))        # pi, E as the doubles Python's math.pi, math.e hold

    _print_Pi = _print_Exp1 = _print_NumberSymbol

    def _print_Float(self, expr):
        return double_repr(expr)        # a finite float's repr has a '.' or an exponent

    def _print_Pow(self, expr):
        if expr.exp == 2 and expr.base.is_Symbol:
            name = self._print(expr.base)
            return f"({name}*{name})"
        return super()._print_Pow(expr)

    def _print_ChebyshevSeries(self, expr):
        x, m, h, *c = expr.args
        return (f"idapbc_chebyshev({self._print(x)}, {double_repr(m)}, {double_repr(h)}, "
                f"{len(c)}, (const double[]){{{', '.join(double_repr(a) for a in c)}}})")

    def _print_Mod(self, expr):
        raise CodegenError(f"cannot write {expr} as C: C's fmod and Python's % (sympy's Mod) "
                           "differ for operands of opposite signs")

    def doprint(self, expr):
        try:
            text = super().doprint(expr)
        except NotImplementedError as exc:
            raise CodegenError(f"cannot write {expr} as C: {exc}") from None
        known = {s.name for s in sp.sympify(expr).free_symbols} | _C_MATH | _C_SERIES
        foreign = set(re.findall(r"\b[A-Za-z_]\w*", text)) - known
        if foreign:         # sympy printed something that is not C (Sum(...), I)
            raise CodegenError(f"cannot write {expr} as C: it prints as {text}, which needs "
                               f"{', '.join(sorted(foreign))}")
        return text


def _c_name(name, what):
    if not name.isascii() or name in _C_RESERVED:
        raise CodegenError(f"{what} {name!r} cannot be a C name (non-ASCII or reserved in C)")
    return name


def c_model(parameters, methods, constants=None, doc="", origin="sympy expressions",
            generator="controller.codegen", prefix=""):
    """C source of the model of ``methods`` (see the module docstring).

    Parameters
    ----------
    parameters : sequence of sympy.Symbol
        The symbols ``params[i]`` of ``model_init``, in order.
    methods : sequence of Method
        As for :func:`~controller.codegen.python.python_class`; names are checked as there,
        and must be valid, non-reserved C names.
    constants : dict, optional
        ``{name: expression of the parameters}`` stored in the ``Model``.
    doc : str
        A comment on the second line.
    origin, generator : str
        What the source was generated from and by, for the banner on the first line
        (:func:`~controller.codegen.program.banner`).
    prefix : str
        Prepended to the model's names (``<prefix>Model``, ``<prefix>model_init``,
        ``<PREFIX>MODEL_N_PARAMS``, ...), so that a second model can follow the first in one
        translation unit; empty by default.

    Returns
    -------
    str
        The C source.
    """
    params, methods, constants, rk4 = _prepare(None, parameters, methods, constants)
    for p in params:
        _c_name(p.name, "parameter")
    for m in methods:
        for a in m.args:
            _c_name(a.name, f"argument of {m.name}")
    printer = _CPrinter()
    levels0 = {p: 0 for p in params}
    consts = {}
    bodies = [(_rk4_c(m, levels0, consts, printer, prefix) if m.kind == "rk4"
               else _plain_c(m, levels0, consts, printer, prefix)) for m in methods]
    big = prefix.upper()
    r = rk4[0] if rk4 else None
    program = _init_program(params, constants, consts, r)
    stored = [p.name for p in params] + [s.name for s, _ in consts.values()] + list(constants)
    lines = [f"/* {_comment(banner(origin, generator))} */",
             f"/* {_comment(doc)} */" if doc.strip() else "",
             "#include <math.h>", "",
             f"#define {big}MODEL_N_PARAMS {len(params)}",
             f"#define {big}MODEL_MAX_SUBSTEPS {r.max_substeps if r else 1}", "",
             "typedef struct {",
             "    double " + ", ".join(stored + ["max_substep", "max_h"]) + ";",
             f"}} {prefix}Model;", ""]
    lines += _init_c(params, consts, program, r, printer, prefix)
    for body in bodies:
        lines += body + [""]
    lines.append(f"static const char *const {big}MODEL_STORED[] = "
                 f"{{{', '.join(_c_str(n) for n in stored)}}};")
    if any("idapbc_chebyshev(" in ln for ln in lines):
        at = lines.index("#include <math.h>") + 1
        lines[at:at] = ["", *CHEBYSHEV_C.rstrip("\n").split("\n")]
    return "\n".join(lines) + "\n"


def _init_c(params, consts, program, r, printer, prefix):
    """``model_init``: the parameters and every parameter-only subexpression stored (the
    ``program`` of :func:`~controller.codegen.program._init_program`), the substep set from
    the rate of the RK4 method ``r``, and 1 + the position of the first value that is not
    finite returned (else 0)."""
    temps, assigns, const_values, rate = program
    init = [f"static int {prefix}model_init({prefix}Model *self, const double *params, "
            "double max_substep)" if prefix else
            "static int model_init(Model *self, const double *params, double max_substep)",
            "{"]
    init += [f"    const double {p.name} = params[{i}];" for i, p in enumerate(params)]
    init += [f"    const double {s.name} = {printer.doprint(e)};" for s, e in temps + assigns]
    init += [f"    self->{name} = {name};" for name in [p.name for p in params]
             + [s.name for s, _ in consts.values()]]
    init += [f"    self->{c} = {printer.doprint(e)};" for c, e in const_values]
    if r is not None and rate is not None:
        init += [f"    const double _rate = {printer.doprint(rate)};",
                 f"    self->max_substep = _rate > 0.0 ? fmin(max_substep, {r.rate_factor!r} "
                 "/ _rate) : max_substep;"]
    else:
        init.append("    self->max_substep = max_substep;")
    init.append(f"    self->max_h = {r.max_substeps if r else 1} * self->max_substep;")
    checked = [s.name for s, _ in temps + assigns] + [f"self->{c}" for c, _ in const_values]
    for i, name in enumerate(checked):      # as the Python __init__: all finite or refused
        init.append(f"    if (!isfinite({name})) return {i + 1};")
    return init + ["    return 0;", "}", ""]


def _comment(text):
    """``text`` on one line, safe inside a C comment (a ``*/`` in it would end the comment)."""
    return " ".join(str(text).split()).replace("*/", "* /")


def _c_str(text):
    return '"' + str(text).replace("\\", "\\\\").replace('"', '\\"') + '"'


def _unpack(used, params):
    """The method's constants as locals, in the order the Python ``__init__`` keeps them."""
    return [f"    const double {n} = self->{n};" for n in sorted(used, key=_const_key(params))]


def _plain_c(m, levels0, consts, printer, prefix=""):
    levels, temps, reduced, used = _method_program(m, levels0, consts)
    params = [s for s, lv in levels.items() if lv == 0]
    lines = [f"/* {_comment(m.doc or m.name)} */",
             f"static void {prefix}model_{m.name}(const {prefix}Model *self, const double *in, "
             "double *out)" if prefix else
             f"static void model_{m.name}(const Model *self, const double *in, double *out)",
             "{"]
    lines += _unpack(used, params)
    lines += [f"    const double {a.name} = in[{i}];" for i, a in enumerate(m.args)]
    lines.append("    (void)self; (void)in;")
    lines += [f"    const double {s.name} = {printer.doprint(e)};" for s, e in temps]
    lines += [f"    out[{i}] = {printer.doprint(e)};" for i, e in enumerate(reduced)]
    lines.append("}")
    return lines


def _rk4_c(m, levels0, consts, printer, prefix=""):
    prog = _rk4_program(m, levels0, consts, printer)
    params = [s for s, lv in prog.levels.items() if lv == 0]
    states = [x.name for x in m.states]
    h = m.step_size
    _c_name(h, f"step size of {m.name}")
    local = []
    for name, _ in prog.pre + prog.body:
        if name != "#" and name not in states and name not in local:
            local.append(name)
    lines = [f"/* {_comment(m.doc or 'RK4 step')} */",
             f"static int {prefix}model_{m.name}(const {prefix}Model *self, const double *in, "
             f"double {h}, "
             "double *out)", "{"]
    lines += _unpack(prog.used, params)
    lines.append(f"    const double {m.time.name} = in[0];")
    lines += [f"    double {x} = in[{1 + j}];" for j, x in enumerate(states)]
    lines += [f"    const double {u.name} = in[{1 + len(states) + j}];"
              for j, u in enumerate(m.inputs)]
    lines.append("    int _n, _i;")
    lines.append("    double _dt, _half, _sixth" + "".join(f", {n}" for n in local) + ";")
    lines.append(f"    (void){m.time.name};" + "".join(f" (void){u.name};" for u in m.inputs))
    lines += [f"    if (!({h} <= self->max_h)) return 1;    /* stiff parameters: refuse */",
              f"    _n = (int)ceil({h} / self->max_substep - 1e-9);",
              "    if (_n < 1) _n = 1;",
              f"    _dt = {h} / _n;",
              "    _half = 0.5 * _dt;", "    _sixth = _dt / 6.0;"]

    def c(stmt, ind):
        name, text = stmt
        return f"{ind}/* {text} */" if name == "#" else f"{ind}{name} = {text};"

    lines += [c(st, "    ") for st in prog.pre]
    lines.append("    for (_i = 0; _i < _n; _i++) {")
    lines += [c(st, "        ") for st in prog.body]
    lines.append("    }")
    lines += [f"    out[{j}] = {x};" for j, x in enumerate(states)]
    lines += ["    return 0;", "}"]
    return lines

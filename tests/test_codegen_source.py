"""controller.codegen: the generated source of the IWIP's plant and law (tests/codegen_iwip.py)
imports nothing but math, keeps every parameter-only computation in ``__init__``, prints
numbers exactly, refuses what it cannot run naming the culprit, writes RK4 steps of every
kind of term, and equals the golden files of tests/golden_models.py. No assertion here is
about time: :func:`bench_step` measures the cost of the generated step against the hand one.
"""
import ast
import math
import time

import numpy as np
import pytest
import sympy as sp

from controller import codegen
from controller.codegen import program, python as pyprinter
from tests import golden_models
from tests.codegen_iwip import assert_close, idapbc_source, iwip_class, iwip_source, m, u
from tests.hand_plant import Integrator, IWIPParameters


# -- the generated source ---------------------------------------------------------------------
def all_sources():
    return {"IWIPModel": iwip_source(), "IWIPModel(x)": iwip_source(state_arg="x"),
            "IDAPBCLaw": idapbc_source()}


@pytest.mark.parametrize("name", ["IWIPModel", "IWIPModel(x)", "IDAPBCLaw"])
def test_generated_source_imports_only_math(name):
    source = all_sources()[name]
    tree = ast.parse(source)
    imports = [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert len(imports) == 1 and isinstance(imports[0], ast.Import)
    assert [a.name for a in imports[0].names] == ["math"] and imports[0] in tree.body
    for word in ("numpy", "mpmath", "sympy", "eval", "exec", "__import__", "import sys"):
        assert word not in source, word
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    assert not names & {"eval", "exec", "compile", "open", "globals", "getattr"}
    ns = codegen.compile_source(source)
    assert set(ns) - {"__builtins__", "__name__"} == {"math", name.split("(")[0]}
    assert "do not edit" in source.splitlines()[0]


def argument_derived_names(fn):
    """Names of a function that depend on its arguments (other than self), by data flow."""
    derived = {a.arg for a in fn.args.args[1:]}
    assigns = [n for n in ast.walk(fn) if isinstance(n, (ast.Assign, ast.AugAssign, ast.For))]
    changed = True
    while changed:
        changed = False
        for node in assigns:
            value = node.iter if isinstance(node, ast.For) else node.value
            targets = [node.target] if not isinstance(node, ast.Assign) else node.targets
            if {n.id for n in ast.walk(value) if isinstance(n, ast.Name)} & derived:
                for target in targets:
                    for n in ast.walk(target):
                        if isinstance(n, ast.Name) and n.id not in derived:
                            derived.add(n.id)
                            changed = True
    return derived


def parameter_only_operations(source):
    """``(method, expression)`` for every operation in a per-call method whose operands do
    not depend on the method's arguments (work that belongs in __init__)."""
    found = []
    cls = next(n for n in ast.parse(source).body if isinstance(n, ast.ClassDef))
    for fn in cls.body:
        if not isinstance(fn, ast.FunctionDef) or fn.name in ("__init__", "from_params"):
            continue
        derived = argument_derived_names(fn)
        raises = {id(n) for r in ast.walk(fn) if isinstance(r, ast.Raise) for n in ast.walk(r)}
        for node in ast.walk(fn):
            if isinstance(node, (ast.BinOp, ast.UnaryOp, ast.Call, ast.Compare, ast.BoolOp,
                                 ast.IfExp)) and id(node) not in raises:
                names = {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}
                if names and not names & derived:     # (constants only: folded by CPython)
                    found.append((fn.name, ast.unparse(node)))
    return found


@pytest.mark.parametrize("name", ["IWIPModel", "IWIPModel(x)", "IDAPBCLaw"])
def test_parameter_only_work_is_in_init(name):
    source = all_sources()[name]
    assert parameter_only_operations(source) == []
    # e.g. no function of a parameter-only argument in the step, no 1/I_2 per call
    tree = ast.parse(source)
    cls = next(n for n in tree.body if isinstance(n, ast.ClassDef))
    init = next(f for f in cls.body if isinstance(f, ast.FunctionDef) and f.name == "__init__")
    assert "1/I_2" in ast.unparse(init).replace(" ", "")
    for fn in cls.body:
        if isinstance(fn, ast.FunctionDef) and fn.name != "__init__":
            assert "I_2" not in ast.unparse(fn)


def test_the_checker_finds_parameter_only_work():
    """parameter_only_operations is able to fail: hand-written offenders are reported."""
    bad = ("import math\nclass C:\n    def __init__(self, w):\n        self._k = (w,)\n"
           "    def f(self, t, q):\n        w, = self._k\n        s = math.sin(w)\n"
           "        return s * q + w * w + t\n")
    assert parameter_only_operations(bad) == [("f", "math.sin(w)"), ("f", "w * w")]


def test_floats_and_rationals_print_exactly():
    x, k = sp.symbols("x k")
    third = sp.Float(1.0) / 3.0                              # a 53-bit float, 1/3 rounded
    long = sp.Float("0.123456789012345678901234567890", 40)  # more digits than a double
    src = codegen.python_class("F", [k], [codegen.method(
        "f", (x,), [sp.Float(0.1) * x, sp.Rational(1, 3) * x, third * x, long * x,
                    sp.sqrt(2) * x, sp.pi * k * x, x**sp.Rational(3, 2), k / 7 + x])])
    assert "mpmath" not in src and "(1/3)*x" in src and repr(1.0 / 3.0) in src
    f = codegen.compile_source(src)["F"](2.5).f
    xv = 1.7
    assert f(xv) == (0.1 * xv, (1 / 3) * xv, (1.0 / 3.0) * xv,
                     0.12345678901234568 * xv, math.sqrt(2) * xv, math.pi * 2.5 * xv,
                     xv ** 1.5, 2.5 / 7 + xv)
    assert "sqrt(2)" not in src.split("def f")[1]           # the constant is in __init__


def test_generation_errors_name_the_culprit():
    x, y, k = sp.symbols("x y k")
    with pytest.raises(codegen.CodegenError, match="symbol 'y'"):
        codegen.python_class("C", [k], [codegen.method("f", (x,), [x + y])])
    with pytest.raises(codegen.CodegenError, match="_k"):
        codegen.python_class("C", [sp.Symbol("_k")], [codegen.method("f", (x,), [x])])
    with pytest.raises(codegen.CodegenError, match="plain Python"):
        codegen.python_class("C", [k], [codegen.method("f", (x,), [sp.Function("F")(x)])])
    with pytest.raises(codegen.CodegenError, match="rate"):
        codegen.python_class("C", [k], [codegen.rk4_step_method(sp.Symbol("t"), (x,), (),
                                                                [k * x], rate=x)])
    with pytest.raises(codegen.CodegenError, match="right-hand sides"):
        codegen.rk4_step_method(sp.Symbol("t"), (x, y), (), [x])
    with pytest.raises(codegen.CodegenError, match="'max'"):
        codegen.python_class("C", [sp.Symbol("max")], [codegen.method("f", (x,), [x])])
    with pytest.raises(codegen.CodegenError, match="repeat or are parameters"):
        codegen.python_class("C", [x], [codegen.method("f", (x,), [x])])


def reference_rk4(f, t0, x, h, n):
    """Textbook RK4 on n substeps, the rhs a Python function ``f(t, x) -> list``."""
    dt = h / n
    for i in range(n):
        ti = t0 + i * dt
        k1 = f(ti, x)
        k2 = f(ti + dt / 2, [a + dt / 2 * b for a, b in zip(x, k1)])
        k3 = f(ti + dt / 2, [a + dt / 2 * b for a, b in zip(x, k2)])
        k4 = f(ti + dt, [a + dt * b for a, b in zip(x, k3)])
        x = [a + dt / 6 * (b + 2 * (c + d) + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]
    return x


def test_rk4_of_a_system_with_every_kind_of_term():
    """Parameter-, input-, time- and state-dependent terms (each hoisted to its own level)
    against a textbook RK4; the substep count follows max_substep."""
    x, y, z, u1, u2, k, c, tt = sp.symbols("x y z u1 u2 k c t")
    f = [y, -k * sp.sin(x) - c * y + u1 * sp.cos(2 * tt) + u2**2 + k * c * sp.exp(-tt) * z,
         -c * z + sp.sqrt(k) * u1]
    src = codegen.python_class("Sys", [k, c], [codegen.rk4_step_method(
        tt, (x, y, z), (u1, u2), f, max_substep=1e-3)])
    step = codegen.compile_source(src)["Sys"](2.0, 0.3).step
    assert "_v0 = " in src and "_w0 = " in src            # per-call and per-stage-time blocks

    def rhs_py(s, v):
        return [v[1], -2.0 * math.sin(v[0]) - 0.3 * v[1] + 0.7 * math.cos(2 * s) + 0.25
                + 0.6 * math.exp(-s) * v[2], -0.3 * v[2] + math.sqrt(2.0) * 0.7]
    for h, n in ((1e-3, 1), (2.5e-3, 3), (0.05, 50)):
        ref = reference_rk4(rhs_py, 0.4, [0.5, -0.2, 1.5], h, n)
        assert_close(step(0.4, 0.5, -0.2, 1.5, 0.7, -0.5, h), tuple(ref), rtol=1e-14)


def test_rk4_with_shared_subexpressions_at_every_level():
    """Common subexpressions of the inputs (exp(u1 u2)), of the stage time (sin 3t cos t)
    and of the parameters (sqrt(k + c)) appear in both right-hand sides, so each level gets
    its own temporaries, and sin(x t) needs the stage time inside a stage; the step equals a
    textbook RK4 with every term evaluated at the stage times."""
    x, y, u1, u2, k, c, tt = sp.symbols("x y u1 u2 k c t")
    e_u, e_t, e_p = sp.exp(u1 * u2), sp.sin(3 * tt) * sp.cos(tt), sp.sqrt(k + c)
    f = [y * e_u + e_t * e_p + sp.sin(x * tt),                   # sin(x t): state and time
         -k * x * e_u - c * y * e_t + e_p * u1 * e_u + e_t ** 2]
    src = codegen.python_class("Shared", [k, c], [codegen.rk4_step_method(
        tt, (x, y), (u1, u2), f, max_substep=1e-3)])
    step = codegen.compile_source(src)["Shared"](2.0, 0.3).step
    U1, U2 = 0.7, -0.4
    eu, ep = math.exp(U1 * U2), math.sqrt(2.3)

    def rhs_py(s, v):
        et = math.sin(3 * s) * math.cos(s)
        return [v[1] * eu + et * ep + math.sin(v[0] * s),
                -2.0 * v[0] * eu - 0.3 * v[1] * et + ep * U1 * eu + et ** 2]
    for h, n in ((1e-3, 1), (0.01, 10), (0.05, 50)):
        ref = reference_rk4(rhs_py, 0.4, [0.5, -0.2], h, n)
        assert_close(step(0.4, 0.5, -0.2, U1, U2, h), tuple(ref), rtol=1e-13)


def test_rk4_of_a_linear_system_is_the_rk4_polynomial():
    """A generic check of the stages: dx/dt = lam x over one substep gives the degree-4
    Taylor polynomial of exp(lam h), for any system the generator is given."""
    x, lam, tt = sp.symbols("x lam t")
    cls = codegen.compile_source(codegen.python_class(
        "Lin", [lam], [codegen.rk4_step_method(tt, (x,), (), [lam * x])]))["Lin"]
    z = -0.3 * 1e-3
    poly = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    assert cls(-0.3).step(0.0, 2.0, 1e-3) == pytest.approx((2.0 * poly,), rel=1e-15)
    assert cls(-0.3).max_substep == 1e-3


# -- cost --------------------------------------------------------------------------------------
def bench_step(repeat=7, number=2000, params=None, state_arg=None):
    """Seconds per call of the generated IWIP step and of ``Integrator.step`` at h = 1 ms
    (best of ``repeat`` interleaved timeit runs); see :func:`controller.codegen.bench_step`."""
    params = params if params is not None else IWIPParameters()
    return codegen.bench_step(iwip_class(state_arg=state_arg), params, Integrator(params).step,
                              repeat=repeat, number=number)


@pytest.mark.parametrize("state_arg", [None, "x", "no attribute"])
def test_bench_step_calls_what_it_times(state_arg):
    """No speed is asserted (noisy CI). What is: each timer calls the step it names (the
    model's, and the given one for "hand") with the documented default arguments (t = 0.3,
    x = (0.2, 0.1, 0.01, -0.02), u = 0.1, h = 1e-3), ``repeat * number`` times (7 x 2000 by
    default); the result is seconds per call (so ``repeat * number`` calls of each fit in
    the wall time of the whole call) and the ratio is generated / hand. A model without
    ``STATE_ARG`` is called with the state unpacked."""

    calls, hand_calls = [], []

    class Counting:
        @classmethod
        def from_params(cls, params):
            calls.append(("params", params))
            return cls()

        def step(self, *args):
            calls.append(args)

    if state_arg != "no attribute":
        Counting.STATE_ARG = state_arg

    def hand(*args):
        hand_calls.append(args)

    start = time.perf_counter()
    out = codegen.bench_step(Counting, IWIPParameters(), hand, repeat=3, number=200)
    wall = time.perf_counter() - start
    x0 = (0.2, 0.1, 0.01, -0.02)
    packed = (0.3, x0, 0.1, 1e-3)
    unpacked = (0.3, *x0, 0.1, 1e-3)
    packs = state_arg == "x"
    assert calls[0] == ("params", IWIPParameters())
    keys = {"hand", "generated", "ratio"} | (set() if packs else {"generated_unpacked"})
    assert set(out) == keys
    assert calls[1:] == [packed if packs else unpacked] * (3 * 200 * (len(keys) - 2))
    assert hand_calls == [packed] * (3 * 200)
    assert all(0.0 < out[k] and 3 * 200 * out[k] < wall for k in keys - {"ratio"})
    assert out["ratio"] == out["generated"] / out["hand"]
    calls.clear()
    codegen.bench_step(Counting, IWIPParameters(A=0.8), hand, repeat=1, number=1)
    assert calls[0] == ("params", IWIPParameters(A=0.8))
    calls.clear()
    codegen.bench_step(Counting, {"k": 1.0}, hand, repeat=1, number=3, x=(1.0, 2.0), u=0.5)
    assert calls[1:] == [(0.3, (1.0, 2.0), 0.5, 1e-3) if packs else (0.3, 1.0, 2.0, 0.5, 1e-3)
                         ] * (3 * (1 if packs else 2))
    if packs:
        calls.clear()
        codegen.bench_step(Counting, IWIPParameters(), hand)
        assert len(calls) == 1 + 7 * 2000
    if state_arg == "no attribute":
        return
    timed = bench_step(repeat=1, number=5, state_arg=state_arg)       # the real IWIP step
    assert all(v > 0.0 and math.isfinite(v) for v in timed.values())


_t, _x, _y, _k = sp.symbols("t x y k")


@pytest.mark.parametrize("build, message", [
    (lambda: codegen.method("f", (_x,), []), "method f: no outputs"),
    (lambda: codegen.rk4_step_method(_t, (), (), []), "method step: no states"),
    (lambda: codegen.rk4_step_method(_t, (_x,), (), [_x], max_substep=0.0),
     "method step: max_substep = 0.0 must be > 0"),
    (lambda: codegen.rk4_step_method(_t, (_x,), (), [_x], max_substep="1"),
     "method step: max_substep = '1' must be > 0"),
    (lambda: codegen.rk4_step_method(_t, (_x,), (), [_x], max_substeps=0),
     "method step: max_substeps = 0 must be an integer >= 1"),
    (lambda: codegen.rk4_step_method(_t, (_x,), (), [_x], max_substeps=2.0),
     "method step: max_substeps = 2.0 must be an integer >= 1"),
    (lambda: codegen.rk4_step_method(_t, (_x,), (), [_x], rate_factor=0.0),
     "method step: rate_factor = 0.0 must be > 0"),
    (lambda: codegen.rk4_step_method(_t, (_x,), (), [_x], rate_factor=None),
     "method step: rate_factor = None must be > 0"),
    (lambda: codegen.rk4_step_method(_t, (_x,), (), [_x], step_size="1h"),
     "method step: step_size '1h' is not an identifier"),
    (lambda: codegen.rk4_step_method(_t, (_x,), (), [_x], state_arg=3),
     "method step: state_arg 3 is not an identifier"),
    (lambda: codegen.python_class("C", [sp.Symbol("lambda")], [codegen.method("f", (_x,), [_x])]),
     "parameter 'lambda' is not a Python identifier"),
    (lambda: codegen.python_class("C", [_k], [codegen.method("f", (1,), [_x])]),
     "argument of f 1 is not a sympy Symbol"),
    (lambda: codegen.python_class("C", [_k, _k], [codegen.method("f", (_x,), [_x])]),
     "parameter names repeat: ['k', 'k']"),
    (lambda: codegen.python_class("C", [_k], [codegen.method("k", (_x,), [_x])]),
     "method 'k' clashes with a parameter, constant or method"),
    (lambda: codegen.python_class("C", [_k], [codegen.rk4_step_method(_t, (_x,), (), [_x]),
                                               codegen.rk4_step_method(_t, (_y,), (), [_y],
                                                                       name="step2")]),
     "at most one RK4 method per class (they share max_substep)"),
    (lambda: codegen.python_class("1C", [_k], [codegen.method("f", (_x,), [_x])]),
     "class name '1C' is not a Python identifier"),
    (lambda: codegen.python_class("C", [_k], [codegen.method("f", (_x,), [_x])],
                                  constants={"_c": _k}),
     f"constant '_c': names starting with '_' and {sorted(program._RESERVED)} are reserved "
     "for the generated code"),
    (lambda: codegen.python_class("C", [_k], [codegen.method("for", (_x,), [_x])]),
     "method 'for' is not a Python identifier"),
    (lambda: codegen.python_class("C", [_k], [codegen.rk4_step_method(_t, (_x,), (), [_x],
                                                                       step_size="_h")]),
     f"step size argument of step '_h': names starting with '_' and "
     f"{sorted(program._RESERVED)} are reserved for the generated code"),
    (lambda: codegen.python_class("C", [_k], [codegen.method("f", (_x,), [_x + _y])]),
     "symbol 'y' in x + y is neither a parameter nor an argument of the method"),
    (lambda: codegen.python_class("C", [_k], [codegen.method("f", (_x,), [_x])],
                                  constants={"c": _x}),
     "constant c depends on {x}, not only on parameters"),
    (lambda: codegen.python_class("C", [_k], [codegen.method("f", (_x,), [
        sp.Float("1.23456789e400") * _x])]),
     "the number 1.23457e+400 is beyond the range of a double"),
    (lambda: codegen.python_class("C", [_k], [codegen.method("f", (_x,), [sp.I * _x])]),
     "cannot write I*x as plain Python: it prints as 1j*x, which needs complex numbers"),
    (lambda: codegen.python_class("C", [_k], [codegen.method("f", (_x,), [
        sp.ImmutableMatrix([[_x]])])]),
     "cannot write Matrix([[x]]) as plain Python: it prints as ImmutableDenseMatrix([[x]]), "
     "which needs ImmutableDenseMatrix"),
    (lambda: codegen.python_class("C", [_k], [codegen.method("f", (_x,), [_x])],
                                  constants={"k": 2 * _k}),
     "constant 'k' clashes with a parameter or constant"),
    (lambda: codegen.python_class("C", [_k], [codegen.method("f", (_x,), [_x])],
                                  constants={"f": 2 * _k}),
     "method 'f' clashes with a parameter, constant or method"),
    (lambda: codegen.python_class("C", [_k], [codegen.method("f", (_x,), [_x]),
                                              codegen.method("f", (_y,), [_y])]),
     "method 'f' clashes with a parameter, constant or method"),
    (lambda: codegen.python_class("C", [_k], [codegen.rk4_step_method(_t, (_x,), (), [_x],
                                                                       step_size="x")]),
     "method step: arguments ['t', 'x', 'x'] repeat or are parameters"),
    (lambda: codegen.python_class("C", [_k], [codegen.rk4_step_method(_t, (_x,), (), [_x],
                                                                       state_arg="h")]),
     "method step: arguments ['t', 'x', 'h', 'h'] repeat or are parameters"),
    (lambda: codegen.python_class("C", [_k], [codegen.rk4_step_method(_t, (_x,), (), [_x],
                                                                       state_arg="_s")]),
     f"state argument of step '_s': names starting with '_' and {sorted(program._RESERVED)} "
     "are reserved for the generated code"),
])
def test_refusals_name_the_culprit_in_full(build, message):
    with pytest.raises(codegen.CodegenError) as err:
        build()
    assert str(err.value) == message


def test_the_printer_refuses_what_the_generated_module_cannot_run():
    """An expression sympy cannot print (strict), and printed text that names what the
    generated module does not define (sympy writes a Sum with builtins.sum over range)."""
    with pytest.raises(codegen.CodegenError,
                       match=r"^cannot write F\(x\) as plain Python: Unsupported by "):
        pyprinter._Printer(aliases=True).doprint(sp.Function("F")(_x))
    i = sp.Symbol("i")
    with pytest.raises(codegen.CodegenError) as err:
        pyprinter._Printer(aliases=True).doprint(sp.Sum(_x ** i, (i, 0, 3)))
    assert str(err.value) == ("cannot write Sum(x**i, (i, 0, 3)) as plain Python: it prints as "
                              "(builtins.sum(x**i for i in range(0, 3+1))), which needs "
                              "builtins, i, range")


def test_rk4_defaults_are_the_documented_ones():
    """name step, step size h, max_substep 1e-3 s, rate_factor 0.01, MAX_SUBSTEPS substeps."""
    m = codegen.rk4_step_method(_t, (_x,), (), [-_x], rate=_k)
    assert (m.name, m.step_size, m.max_substep, m.rate_factor, m.max_substeps, m.state_arg) \
        == ("step", "h", 1e-3, 0.01, codegen.MAX_SUBSTEPS, None)
    assert m.rate == _k and codegen.rk4_step_method(_t, (_x,), (), [-_x]).rate is None
    assert codegen.method("f", (_x,), [_x]).doc == ""
    assert codegen.rk4_step_method(_t, (_x,), (), [-_x], max_substeps=1).max_substeps == 1
    assert codegen.rk4_step_method(_t, (_x,), (), [-_x], rate=2).rate == sp.Integer(2)


# -- the code shapes of tests/golden_models.py -------------------------------------------------
def test_generated_python_equals_the_golden_file():
    """The generated text of the golden models (every code shape, tests/golden_models.py)
    is pinned; after an intended change: python -m tests.golden_models."""
    assert golden_models.python_source() == (golden_models.GOLDEN / "models.py.txt").read_text(), \
        "tests/golden/models.py.txt is stale: python -m tests.golden_models"


def golden_classes():
    return codegen.compile_source(golden_models.python_source())


def test_golden_shapes_step_equals_a_textbook_rk4():
    """Shared input- and stage-time-level temporaries, sin(x t) inside the stages and the
    lifted sum with opposite signs in the two rows: the step against reference_rk4 on the
    rhs written by hand, the substep count from the rate sqrt(k + c)."""
    kk, cc, ww = 4.0, 0.3, 2.5
    model = golden_classes()["Shapes"](kk, cc, ww)
    assert model.max_substep == min(1e-3, 0.01 / math.sqrt(kk + cc))

    def f(tt, s, a=0.7, b=-0.4):
        xx, yy = s
        e_u, s_t, plus = math.exp(a * b), math.sin(3 * tt), a + kk * math.sin(ww * tt)
        return [yy + e_u * b + e_u * a * cc + s_t * math.cos(tt) + s_t * math.sqrt(kk + cc)
                + math.sin(xx * tt) + plus,
                -kk * xx - cc * yy ** 2 - plus + a / 3]
    n = math.ceil(0.05 / model.max_substep - 1e-9)
    got = model.step(0.4, [0.5, -0.2], 0.7, -0.4, 0.05)
    np.testing.assert_allclose(got, reference_rk4(f, 0.4, [0.5, -0.2], 0.05, n), rtol=1e-13)


def test_golden_plain_methods_one_state_and_no_parameters():
    ns = golden_classes()
    model = ns["Shapes"](4.0, 0.3, 2.5)
    assert model.kc == 4.0 * 0.3 + 2.5
    assert model.energy(-0.6, 0.2) == pytest.approx(
        (0.2 ** 2 / 2 + 4.0 * 0.36 / 2 + math.pi * 0.3 + math.e * 2.5,
         math.sqrt(2) * 0.6 + 0.2 + 1.5e-7 * -0.6), rel=1e-15)
    assert model.power(0.2, 3.0) == 0.2 * 3.0                # a scalar, not a tuple
    assert model.one(2.0) == (4.0 * 0.3 * 2.0,)              # a one-element list: a 1-tuple
    one = ns["OneState"](2.0)
    kh = 2.0 * 0.01                                          # one RK4 substep of -k x
    assert one.step(0.0, [1.5], 0.01) == pytest.approx(
        (1.5 * (1 - kh + kh ** 2 / 2 - kh ** 3 / 6 + kh ** 4 / 24),), rel=1e-15)
    assert len(one.step(0.0, (1.5,), 0.03)) == 1
    assert ns["NoParams"]().double(3.0) == (6.0,)
    assert ns["NoParams"].from_params({}).double(-1.0) == (-2.0,)


def test_golden_docstrings_module_and_file_name():
    """Docstrings as documented (the class doc, the RK4 default doc with and without inputs,
    a method doc with quotes), the namespace's module name and the file name tracebacks
    show."""
    ns = golden_classes()
    assert ns["Shapes"].__doc__ == ("every code shape\n\n    Generated by controller.codegen "
                                    "from tests/golden_models.py; do not edit.")
    assert ns["NoParams"].__doc__ == ("Generated by controller.codegen from sympy expressions; "
                                      "do not edit.")
    assert ns["Shapes"].step.__doc__ == (
        "(x, y) at t + h from (x, y) (s) at t with (u1, u2) held: classical RK4 on equal "
        "substeps of at most self.max_substep.")
    assert ns["OneState"].step.__doc__ == (
        "(x) at t + h from (x) (s) at t: classical RK4 on equal substeps of at most "
        "self.max_substep.")
    plain = codegen.compile_source(codegen.python_class("P", (), [codegen.rk4_step_method(
        _t, (_x, _y), (), [_y, -_x])]))["P"]
    assert plain.step.__doc__ == ("(x, y) at t + h from (x, y) at t: classical RK4 on equal "
                                  "substeps of at most self.max_substep.")
    assert ns["Shapes"].energy.__doc__ == 'kinetic plus potential [J]; a test "doc"'
    assert ns["Shapes"].__module__ == "controller.codegen.generated"
    assert ns["Shapes"].step.__code__.co_filename == "<generated>"
    escaped = codegen.compile_source(codegen.python_class(
        "Q", (), [codegen.method("f", (_x,), _x)], doc='a "quoted" C:\\temp'))["Q"]
    assert escaped.__doc__.startswith('a "quoted" C:\\temp\n')        # no tab


def test_lifted_sums_with_opposite_signs_are_one_value():
    """A sum of lower level that enters one row as +S and another as -S is computed once
    and subtracted (at every level: parameters, inputs, stage time); a product keeps its
    lower-level factors together; a term that is not in a sum is lifted as it is."""
    k, c, u, tt, x, v = sp.symbols("k c u t x v")
    levels = {k: 0, c: 0, u: 1, tt: 2, x: 3, v: 3}
    for s in (k + c, u + k, u + k * sp.sin(tt)):
        blocks = [{}, {}, {}]
        lifter = program._Lifter(levels, blocks, ["_c", "_v", "_w"])
        rows = [lifter.lift(e, 3) for e in (v + s, x - s)]
        (entry,) = [b for b in blocks if b]                  # one block, one entry
        assert list(entry) == [s]
        sym = entry[s][0]
        assert rows == [v + sym, x - sym]
    blocks = [{}, {}, {}]
    lifter = program._Lifter(levels, blocks, ["_c", "_v", "_w"])
    assert lifter.lift(k * c * x, 3) == sp.Symbol("_c0") * x and list(blocks[0]) == [k * c]
    assert lifter.lift(k * x, 3) == k * x and len(blocks[0]) == 1
    lifted = lifter.lift(x * sp.sin(-u - k), 3)
    assert list(blocks[1]) == [sp.sin(-u - k)] and lifted == x * sp.Symbol("_v0")


def test_a_rate_of_every_parameter_sets_the_substep():
    """A rate may use every parameter (a subset of them is not required)."""
    cls = codegen.compile_source(codegen.python_class("R", [_k], [codegen.rk4_step_method(
        _t, (_x,), (), [-_k * _x], rate=_k)]))["R"]
    assert cls(50.0).max_substep == 0.01 / 50.0 and cls(5.0).max_substep == 1e-3
    faster = codegen.compile_source(codegen.python_class("R", [_k], [codegen.rk4_step_method(
        _t, (_x,), (), [-_k * _x], rate=_k, rate_factor=0.5)]))["R"]
    assert faster(5000.0).max_substep == 0.5 / 5000.0          # rate_factor / rate

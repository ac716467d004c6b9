"""Small models with every code shape the generators write, and their generated text.

The IWIP's generated runtime (fmu_src/generated/iwip/, held byte for byte by test_generated) has only
some of the shapes controller.codegen's Python and C printers can write. These models have
the others: input-level and stage-time-level subexpressions shared by several lifted terms
(cse temporaries in both blocks), a state-and-time term inside the stages, one lifted sum
entering two rows with opposite signs, a constant, a rate, the state as one sequence
argument, a single state, a class without parameters, a one-element output list and the
printers' special cases (x**2, pi, e, sqrt(2), rationals, floats, Abs, Max). The tests hold
the generated text to tests/golden/ (test_codegen_source, test_ccodegen) and check what it computes;
after an intended change of the generators, refresh the files with::

    python -m tests.golden_models
"""
from pathlib import Path

import sympy as sp

from controller import codegen

GOLDEN = Path(__file__).with_name("golden")
t, x, y, u1, u2, k, c, w = sp.symbols("t x y u1 u2 k c w", real=True)
PARAMS = (k, c, w)
_E_U = sp.exp(u1 * u2)                      # input level, shared by two lifted terms
_S_T = sp.sin(3 * t)                        # stage-time level, shared by two lifted terms
_SUM = u1 + k * sp.sin(w * t)               # enters the rows with opposite signs


def shapes_methods():
    """The methods of ``Shapes``: an RK4 step of (x, y) with two inputs, the state as one
    sequence ``s``, and three plain methods."""
    rhs = [y + _E_U * u2 + _E_U * u1 * c + _S_T * sp.cos(t) + _S_T * sp.sqrt(k + c)
           + sp.sin(x * t) + _SUM,
           -k * x - c * y ** 2 - _SUM + sp.Rational(1, 3) * u1]
    return [
        codegen.rk4_step_method(t, (x, y), (u1, u2), rhs, rate=sp.sqrt(k + c), state_arg="s"),
        codegen.method("energy", (x, y), [y ** 2 / 2 + k * x ** 2 / 2 + sp.pi * c + sp.E * w,
                                          sp.sqrt(2) * sp.Abs(x) + sp.Max(x, y)
                                          + sp.Float(1.5e-7) * x],
                       doc="kinetic plus potential [J]; a test \"doc\""),
        codegen.method("power", (y, u1), y * u1),
        codegen.method("one", (x,), [k * c * x]),
    ]


def one_state_methods():
    """``OneState``: dx/dt = -k x on a single state passed as a sequence, no inputs."""
    return [codegen.rk4_step_method(t, (x,), (), [-k * x], state_arg="s", max_substep=0.01)]


def python_source():
    """The classes ``Shapes``, ``OneState``, ``NoParams`` (no parameters) and ``UnusedParam``
    (a parameter and nothing computed from it)."""
    return "\n\n".join([
        codegen.python_class("Shapes", PARAMS, shapes_methods(), constants={"kc": k * c + w},
                             doc="every code shape", origin="tests/golden_models.py"),
        codegen.python_class("OneState", (k,), one_state_methods(),
                             origin="tests/golden_models.py"),
        codegen.python_class("NoParams", (), [codegen.method("double", (x,), [2 * x])]),
        codegen.python_class("UnusedParam", (k,), [codegen.method("same", (x,), x)]),
    ])


def c_source():
    """The C models of ``Shapes`` and ``OneState``."""
    return "\n\n".join([
        codegen.c_model(PARAMS, shapes_methods(), constants={"kc": k * c + w},
                        doc="every code shape", origin="tests/golden_models.py"),
        codegen.c_model((k,), one_state_methods()),
    ])


SOURCES = {"models.py.txt": python_source, "models.c.txt": c_source}

if __name__ == "__main__":
    for name, source in SOURCES.items():
        (GOLDEN / name).write_text(source())
        print(f"wrote {GOLDEN / name}")

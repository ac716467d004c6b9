"""controller.runtime: the helpers that name and document the generated FMUs (the generated
code itself is checked against the hand derivation in test_generated and test_systems)."""
from pathlib import Path

import pytest

from controller import codegen, runtime, system
from fmu_src.fmu_common import UNITS

SYSTEMS = Path(__file__).resolve().parents[1] / "cosim" / "systems"


@pytest.mark.parametrize("name, prefix", [
    ("flexible_joint", "FlexibleJoint"), ("reaction-wheel", "ReactionWheel"),
    ("iwip", "Iwip"), ("a_bc_d", "ABcD"), ("x2y", "X2y"),
])
def test_class_prefix(name, prefix):
    assert runtime.class_prefix(name) == prefix


def test_model_names_come_from_the_fmus_table_or_the_system_name():
    assert runtime.model_names(system.load(SYSTEMS / "iwip.toml")) == ("IWIPPlant",
                                                                       "AdaptiveIDAPBC")
    assert runtime.model_names(system.load(SYSTEMS / "flexible_joint.toml")) == (
        "FlexibleJointPlant", "FlexibleJointIDAPBC")


def test_origin_is_relative_inside_the_project_and_absolute_outside(tmp_path):
    assert runtime.origin(system.load(SYSTEMS / "iwip.toml")) == "cosim/systems/iwip.toml"
    outside = tmp_path / "plant.toml"
    outside.write_bytes((SYSTEMS / "flexible_joint.toml").read_bytes())
    assert runtime.origin(system.load(outside)) == str(outside)


def test_an_unknown_unit_is_refused_with_the_known_ones():
    assert runtime._unit("", "[parameters] x") is None and runtime._unit(None, "w") is None
    assert runtime._unit("N.m", "[parameters] x") == "N.m"
    with pytest.raises(codegen.CodegenError) as err:
        runtime._unit("furlong", "[parameters] x")
    assert str(err.value) == (f"[parameters] x: unit 'furlong' has no definition (known: "
                              f"{', '.join(sorted(UNITS))})")


@pytest.mark.skipif(__import__("shutil").which("gcc") is None, reason="no C compiler")
@pytest.mark.parametrize("name", ["iwip", "flexible_joint", "reaction_wheel",
                                  "iwip without uncertainty"])
def test_the_c_models_of_every_shipped_system_compile_cleanly(name, tmp_path):
    """The C of both models (systems with and without measured coordinates, with and
    without an input disturbance, and the IWIP without uncertainty cases, whose table of
    codes is empty: C has no empty initialiser list) is valid C99 without a warning; the
    native FMUs compile it inside the wrapper (test_native runs them). Unused locals are
    allowed: a method unpacks all its arguments, and the IWIP's rhs does not use q2."""
    import subprocess
    import tomllib

    from controller import symbolic

    if name == "iwip without uncertainty":
        data = tomllib.loads((SYSTEMS / "iwip.toml").read_text())
        del data["uncertainty"]
        d = symbolic.design(system.from_dict(data, name))
        assert "#define N_CODES 0" in runtime.controller_c(d)
    else:
        d = symbolic.design(system.load(SYSTEMS / f"{name}.toml"))
    for which, source in (("plant", runtime.plant_c(d)), ("controller", runtime.controller_c(d))):
        path = tmp_path / f"{which}.c"
        path.write_text(source)
        done = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror",
                               "-Wno-unused-function", "-Wno-unused-const-variable",
                               "-Wno-unused-variable", "-Wno-unused-parameter",
                               "-fsyntax-only", str(path)], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr


def test_step_integral_closed_form_and_fallback():
    """sin(w t) integrates exactly over [t, t + h] (w taken non-zero); a regressor sympy
    cannot integrate (sin(sin t)) and one whose integral needs a case distinction (t**a:
    a = -1) fall back to h phi(t); a constant gives h times it."""
    import sympy as sp

    t, h, w, a = sp.symbols("t step_size w a", real=True)
    exact = runtime._step_integral(sp.sin(w * t), t, h)
    assert sp.simplify(exact - (sp.cos(w * t) - sp.cos(w * (t + h))) / w) == 0
    assert exact.free_symbols == {t, h, w}                  # the parameters are given back
    assert runtime._step_integral(sp.sin(sp.sin(t)), t, h) == h * sp.sin(sp.sin(t))
    assert runtime._step_integral(t ** a, t, h) == h * t ** a
    assert runtime._step_integral(sp.Integer(3), t, h) == 3 * h


def test_a_coordinate_without_text_is_described_by_its_name():
    """The plant's state table: the description's text of q1, q2, or "coordinate <name>"."""
    import tomllib

    from controller import symbolic

    data = tomllib.loads((SYSTEMS / "iwip.toml").read_text())
    del data["coordinates"]["q2"]
    rows = runtime.plant_parts(symbolic.design(system.from_dict(data, "x")))
    state = {row[0]: row[2] for row in rows.tables["STATE"]}
    assert state["q1"] == "pendulum angle from upright, theta1 [rad]"
    assert state["q2"] == "coordinate q2"

"""Bad system descriptions: each is refused with one error naming the problem (the loader's
and the designer's refusals, misspelt keys, clashing names, units, parse errors), and the
loader's defaults for what a description leaves out (momentum names, z and u names, types)."""
import copy
import math
import re

import pytest
import sympy as sp

from controller import symbolic, system
from tests.paths import system_data


def _entry(data, key):
    """``(table, name)`` of a dotted ``key`` ("model.M") in description data."""
    *path, last = key.split(".")
    table = data
    for part in path:
        table = table[part]
    return table, last


def _fj(**changes):
    """The flexible joint's data with ``changes`` ({"model.M": [...]}) applied."""
    data = copy.deepcopy(system_data("flexible_joint"))
    for key, value in changes.items():
        table, name = _entry(data, key)
        table[name] = value
    return data


def _three_dof():
    """Two links in series behind the motor (a second elastic joint): n = 3, one input."""
    data = _fj(**{"model.M": [["J_l", "0", "0"], ["0", "J_l", "0"], ["0", "0", "J_h"]],
                  "model.V": "mgh*(1 - cos(q1)) + K_s/2*(q1 - q2)**2 + K_s/2*(q2 - q3)**2",
                  "model.G": [["0"], ["0"], ["1"]],
                  "model.R": [["0", "0", "0"], ["0", "0", "0"], ["0", "0", "b_m"]],
                  "design.Md": [["m1", "m2", "0"], ["m2", "m3", "0"], ["0", "0", "m3"]],
                  "design.Phi": "kappa/2*(z1**2 + z2**2)",
                  "coordinates.q": ["q1", "q2", "q3"], "coordinates.p": ["p1", "p2", "p3"],
                  "coordinates.equilibrium": [math.pi, math.pi, math.pi]})
    del data["coordinates"]["q1"], data["coordinates"]["q2"]
    data.pop("measured", None)           # the two encoders of the flexible joint's rig
    return data


BAD = [
    ("non-symmetric M", lambda: _fj(**{"model.M": [["J_l", "0.001"], ["0", "J_h"]]}),
     symbolic.DesignFailure, "M must be symmetric"),
    ("indefinite M", lambda: _fj(**{"model.M": [["J_l", "0"], ["0", "-J_h"]]}),
     symbolic.DesignFailure, "M > 0 fails: smallest eigenvalue -0.0021"),
    ("underactuation degree two", _three_dof,
     system.DescriptionError, "[model] G is 3 x 1: the underactuation degree must be one"),
    ("Phi with the wrong sign: a saddle at q*",
     lambda: _fj(**{"design.Phi": "K_s*pi/lambda1*z - kappa/2*(z - z_s)**2"}),
     symbolic.DesignFailure,
     "argmin Vd = q* fails: the Hessian of Vd at q* has eigenvalue -9.08397 <= 0"),
    ("Phi's linear term with the wrong sign: no stationary point at q*",
     lambda: _fj(**{"design.Phi": "-K_s*pi/lambda1*z + kappa/2*(z - z_s)**2"}),
     symbolic.DesignFailure, "argmin Vd = q* fails: grad Vd(q*) = [-30.3477"),
    ("friction on the unactuated link: not matched",
     lambda: _fj(**{"uncertainty": [{"kind": "friction", "theta": "b_l"}]}),
     symbolic.DesignFailure, "uncertainty 1 (friction, theta = b_l): the unmatched part (3.25)"),
    ("a measured coordinate that is not linear in q",
     lambda: _fj(**{"measured": {"a": {"q": "q1"}, "b": {"q": "sin(q2)"}}}),
     system.DescriptionError, "<a measured coordinate that is not linear in q>: [measured] "
                              "coordinates must be linear in q with constant coefficients"),
    ("a measured coordinate that is not a table",
     lambda: _fj(**{"measured": {"a": "q1", "b": {"q": "q2"}}}),
     system.DescriptionError, "<a measured coordinate that is not a table>: [measured] a needs "
                              "{ q = \"expression of q1, q2\" }"),
    ("measured coordinates that do not determine q",
     lambda: _fj(**{"measured": {"a": {"q": "q1 - q2"}, "b": {"q": "2*q2 - 2*q1"}}}),
     system.DescriptionError, "[measured] coordinates do not determine q"),
    ("one measured coordinate for two q",
     lambda: _fj(**{"measured": {"a": {"q": "q1"}}}),
     system.DescriptionError, "[measured] needs one coordinate per q (2), not 1"),
    ("an unknown parameter rule",
     lambda: _fj(**{"parameters.J_l": {"value": 1.0, "rule": "< 0"}}),
     system.DescriptionError, "[parameters] J_l: rule '< 0' must be one of '> 0', '>= 0'"),
    ("an initial state of the wrong length",
     lambda: _fj(**{"coordinates.initial": [0.0, 0.0]}),
     system.DescriptionError, "[coordinates] initial must be 4 numbers"),
    ("one model name for both FMUs",
     lambda: _fj(**{"fmus": {"plant": "Arm", "controller": "Arm"}}),
     system.DescriptionError, "[fmus] plant and controller need different names"),
    ("an inertia that depends on both coordinates",
     lambda: _fj(**{"model.M": [["J_l + q1*q2", "0"], ["0", "J_h"]]}),
     symbolic.DesignFailure, "<an inertia that depends on both coordinates>: M, Md and G may "
     "depend on one coordinate q_r only; they depend on q1, q2: outside the class (the "
     "kinetic matching equation (2.22a) is then a PDE, not an ODE in q_r)"),
    ("an inertia whose matching integral sympy cannot trust",
     lambda: _fj(**{"model.M": [["J_l + q2**2", "0"], ["0", "J_h"]]}),
     symbolic.DesignFailure, "cannot be integrated in closed form"),
    ("a closed-loop inertia that depends on p",
     lambda: _fj(**{"design.Md": [["m1 + p1**2", "m2"], ["m2", "m3"]]}),
     symbolic.DesignFailure, "Md must be constant (it depends on p1)"),
    ("an input matrix that depends on both coordinates",
     lambda: _fj(**{"model.G": [["0"], ["cos(q1 - q2)"]]}),
     symbolic.DesignFailure, "they depend on q1, q2: outside the class"),
    ("an input matrix of rank zero", lambda: _fj(**{"model.G": [["0"], ["0"]]}),
     symbolic.DesignFailure, "G must have full column rank 1 (rank 0)"),
    ("friction not linear in its theta",
     lambda: _fj(**{"model.R": [["0", "0"], ["0", "b_m**2"]],
                    "uncertainty": [{"kind": "friction", "theta": "b_m"}]}),
     symbolic.DesignFailure, "uncertainty 1 (friction, theta = b_m): R must be linear in b_m"),
    ("a potential perturbation not linear in its theta",
     lambda: _fj(**{"model.dV": "b_m**2*cos(q1)",
                    "uncertainty": [{"kind": "potential", "theta": "b_m"}]}),
     symbolic.DesignFailure, "uncertainty 1 (potential, theta = b_m): dV must be linear in b_m"),
    ("a ragged matrix", lambda: _fj(**{"model.R": [["0", "0"], ["b_m"]]}),
     system.DescriptionError, "<a ragged matrix>: [model] R must be a list of equally long rows"),
    ("an unknown key in a parameter",
     lambda: _fj(**{"parameters.J_l": {"value": 1.0, "colour": "red"}}),
     system.DescriptionError, "<an unknown key in a parameter>: unknown key(s) colour in "
                              "[parameters] J_l (known: description, rule, unit, value)"),
    ("a derived quantity that is not a name",
     lambda: _fj(**{"design.derived": {"2x": "1"}}),
     system.DescriptionError, "<a derived quantity that is not a name>: [design.derived]: "
                              "'2x' is not a name"),
    ("an expression naming an unknown symbol",
     lambda: _fj(**{"model.V": "mgh*(1 - cos(q1)) + K/2*(q1 - q2)**2"}),
     system.DescriptionError, "[model] V: 'mgh*(1 - cos(q1)) + K/2*(q1 - q2)**2' names unknown K"),
]


@pytest.mark.parametrize("label, make, error, words", BAD, ids=[b[0] for b in BAD])
def test_a_bad_description_gives_one_clear_error(label, make, error, words):
    """``words`` is in the message; where it starts with the path ``<label>``, it is the
    whole message."""
    with pytest.raises(error, match=re.escape(words)) as err:
        symbolic.design(system.from_dict(make(), f"<{label}>")).check()
    assert not words.startswith(f"<{label}>") or str(err.value) == words


# The loader's and the designer's refusals that name their culprit.

def test_a_matching_equation_without_solution_is_named():
    """Md = [[0, 0], [0, m3]]: G_perp Md M^-1 = 0 while G_perp grad V = mgh sin q1 +
    Ks (q1 - q2) != 0."""
    data = _fj(**{"design.Md": [["0", "0"], ["0", "m3"]], "design.derived": {},
                  "design.Phi": "kappa/2*z**2"})
    with pytest.raises(symbolic.DesignFailure,
                       match=re.escape("the matching equation (2.22b) has no solution")):
        symbolic.design(system.from_dict(data, "<no solution>"))


def test_a_two_dof_system_without_input_names_the_degree():
    data = _fj(**{"model.G": [[], []]})
    with pytest.raises(system.DescriptionError) as err:
        symbolic.design(system.from_dict(data, "<no input>"))
    assert "underactuation degree" in str(err.value)


def test_a_vanishing_characteristic_direction_is_named():
    """Reaction wheel with Md = [[0.01, -0.01], [-0.01, 0.02]] > 0 given by free symbols
    m1, m2, m3: lambda1 = (m1 + m2)/I1 = 0 at these values, and already at design time the
    matching equation, in the symbols, has no closed-form integral along its characteristics
    (the integrand is named)."""
    data = copy.deepcopy(system_data("reaction_wheel"))
    data["design"]["gains"] = {"m1": {"value": 0.01}, "m2": {"value": -0.01},
                               "m3": {"value": 0.02}, "K1": {"value": 4e-6},
                               "Kv": {"value": 0.3}}
    data["design"]["derived"] = {}
    with pytest.raises(symbolic.DesignFailure) as err:
        symbolic.design(system.from_dict(data, "<lambda1 = 0>")).check()
    assert str(err.value) == (
        "<lambda1 = 0>: the matching equation cannot be integrated in closed form along its "
        "characteristics (integral of -g*mbar*sin(z + I_2*lambda_k*tau*(m1 + m2)/(I1*(m2 + "
        "m3))) d tau)")


@pytest.mark.parametrize("changes, words", [
    ({"coordinates.equilibirum": [0.0, 0.0]}, "unknown key(s) equilibirum in [coordinates]"),
    ({"model.disturbence": ["0"]}, "unknown key(s) disturbence in [model]"),
    ({"design.Kvv": [["1"]]}, "unknown key(s) Kvv in [design]"),
    ({"model.inputs": ["K_s"]}, "[model] inputs: name 'K_s' is used twice or reserved"),
    ({"design.gains.K": {"value": 1.0}}, "[design.gains]: name 'K' is used twice or reserved"),
    ({"parameters.q1_0": {"value": 1.0}}, "[parameters]: name 'q1_0' is used twice or reserved"),
    ({"name": "my joint"}, "name 'my joint' must be an identifier"),
])
def test_misspelt_keys_and_clashing_names_are_refused(changes, words):
    """A misspelt key inside a table is refused, not ignored with its default taken, and so
    is an input named like a parameter (it would replace the parameter in the
    linearisation)."""
    with pytest.raises(system.DescriptionError) as err:
        system.from_dict(_fj(**changes), "<typo>")
    assert words in str(err.value)


@pytest.mark.parametrize("key, where", [("parameters.J_l.unit", "[parameters] J_l"),
                                        ("design.gains.kappa.unit", "[design.gains] kappa")])
def test_an_unknown_unit_is_named_where_it_is_written(key, where):
    """The loader refuses a unit the FMUs cannot declare, naming the table and name, before
    any design (the check the FMUs' unit definitions make)."""
    from fmu_src.fmu_units import UNITS

    with pytest.raises(system.DescriptionError) as err:
        system.from_dict(_fj(**{key: "furlong"}), "<unit>")
    assert str(err.value) == (f"<unit>: {where}: unit 'furlong': 'furlong' is not one of "
                              f"{', '.join(UNITS)}")


def test_a_matched_potential_perturbation_gets_the_regressor_of_3_27():
    """dV = theta q2**2 / 2 on the actuated coordinate of the flexible joint (G = e2): by
    (3.27), Phi = -d/dtheta (G^T G)^-1 G^T grad dV = -q2, and (3.25) holds."""
    data = _fj(**{"model.dV": "b_m*q2**2/2",
                  "uncertainty": [{"kind": "potential", "theta": "b_m"}]})
    d = symbolic.design(system.from_dict(data, "<potential>"))
    (reg,) = d.regressors.values()
    q2 = d.system.q[1]
    assert reg.kind == "potential" and sp.simplify(reg.Phi[0] + q2) == 0


def test_numbers_in_a_description_keep_their_type_and_text_defaults():
    """A TOML number in an expression is taken as written (0.25 a Float, 2 an Integer); a
    parameter without unit or description has unit "1" and description "", a measured
    coordinate without description "". """
    data = _fj(**{"model.M": [[0.25, 0], [0, 2]], "parameters.J_l": {"value": 1.0},
                  "measured": {"a": {"q": "q1"}, "b": {"q": "q2", "description": "motor"}}})
    s = system.from_dict(data, "<numbers>")
    assert [m.description for m in s.measured] == ["", "motor"]
    assert s.M == sp.Matrix([[sp.Float(0.25), 0], [0, 2]]) and s.M[1, 1].is_Integer
    assert (s.parameters["J_l"].unit, s.parameters["J_l"].description) == ("1", "")


def _without(data, key):
    table, name = _entry(data, key)
    del table[name]
    return data


LOADER_REFUSALS = [
    (lambda: _fj(colour=1), "unknown key(s) colour"),
    (lambda: _fj(name="my arm"), "name 'my arm' must be an identifier (letters, digits, _): "
                                 "it names the FMUs and the generated modules"),
    (lambda: _fj(**{"coordinates.q": "q1"}), "[coordinates] q must be a list of names"),
    (lambda: _fj(**{"coordinates.p": ["p1"]}), "[coordinates] p must have as many names as q"),
    (lambda: _fj(**{"coordinates.equilibrium": [0]}),
     "[coordinates] equilibrium must be 2 numbers"),
    (lambda: _fj(fmus={"plant": "1Arm"}),
     "[fmus] plant = '1Arm' must be an identifier (the FMU's model name)"),
    (lambda: _without(_fj(), "model.V"), "[model] needs V"),
    (lambda: _fj(**{"model.M": [["J_l"]]}), "[model] M must be 2 x 2, not 1 x 1"),
    (lambda: _fj(**{"model.G": [["0"], ["1"], ["0"]]}),
     "[model] G must have 2 rows (one per coordinate), not 3"),
    (lambda: _fj(**{"model.inputs": ["tau", "tau2"]}),
     "[model] inputs must name the 1 columns of G"),
    (lambda: _fj(**{"model.disturbance": ["0", "0"]}),
     "[model] disturbance must be a list of 1 expressions"),
    (lambda: _without(_fj(), "design.Md"), "[design] needs Md"),
    (lambda: _fj(**{"design.Md": [["m1"]]}), "[design] Md must be 2 x 2, not 1 x 1"),
    (lambda: _fj(**{"design.Kv": [["1", "0"], ["0", "1"]]}),
     "[design] Kv must be 1 x 1, not 2 x 2"),
    (lambda: _fj(**{"design.Kv": [["1", "0"]]}), "[design] Kv must be 1 x 1, not 1 x 2"),
    (lambda: _fj(**{"parameters.J_l": {"value": "big"}}),
     "[parameters] J_l: value 'big' must be a number"),
    (lambda: _fj(measured={"a": {"q": "q1", "colour": 1}, "b": {"q": "q2"}}),
     "unknown key(s) colour in [measured] a (known: description, q)"),
    (lambda: _fj(uncertainty=["x"]), "[[uncertainty]] 1 must be a table"),
    (lambda: _fj(uncertainty=[{"kind": "wind", "theta": "b_m"}]),
     "[[uncertainty]] 1: kind 'wind' must be one of input, friction, inertia, potential"),
    (lambda: _fj(uncertainty=[{"kind": "friction"}]),
     "[[uncertainty]] 1: theta must name the estimated parameter"),
    (lambda: _fj(uncertainty=[{"kind": "input", "theta": "A"}]),
     "[[uncertainty]] 1: an input disturbance needs regressor = \"...\" (in t)"),
    (lambda: _fj(uncertainty=[{"kind": "friction", "theta": "zz"}]),
     "[[uncertainty]] 1: theta 'zz' must be a parameter"),
    (lambda: _fj(**{"parameters.z1": {"value": 1.0}}),
     "[parameters]: name 'z1' is used twice or reserved"),
    (lambda: _fj(**{"model.M": [["J_l", "xx"], ["xx", "J_h"]]}),
     "[model] M[0][1]: 'xx' names unknown xx"),
    (lambda: _fj(**{"design.Md": [["yy", "m2"], ["m2", "m3"]]}),
     "[design] Md[0][0]: 'yy' names unknown yy"),
    (lambda: _fj(**{"design.Phi": "kappa*zz"}), "[design] Phi: 'kappa*zz' names unknown zz"),
    (lambda: _fj(**{"design.Kv": [["vv"]]}), "[design] Kv[0][0]: 'vv' names unknown vv"),
    (lambda: _fj(uncertainty=[{"kind": "input", "theta": "A", "regressor": "sin(v*t)"}]),
     "[[uncertainty]] 1 regressor: 'sin(v*t)' names unknown v"),
    (lambda: _fj(**{"coordinates.equilibrium": "0"}),
     "[coordinates] equilibrium must be 2 numbers"),
    (_three_dof, "[model] G is 3 x 1: the underactuation degree must be one (m = n - 1 = 2 "
                 "inputs), not 2"),
]


def test_a_singular_closed_loop_inertia_is_refused():
    with pytest.raises(symbolic.DesignFailure) as err:
        symbolic.design(system.from_dict(_fj(**{"design.Md": [["m1", "m1"], ["m1", "m1"]]}),
                                         "<x>"))
    assert str(err.value) == "<x>: Md is singular (det(Md) = 0)"


@pytest.mark.parametrize("make, message", LOADER_REFUSALS, ids=[m for _, m in LOADER_REFUSALS])
def test_the_loader_refuses_with_the_whole_message(make, message):
    with pytest.raises(system.DescriptionError) as err:
        system.from_dict(make(), "<x>")
    assert str(err.value) == f"<x>: {message}"


def test_momentum_names_are_the_descriptions_or_p1_p2():
    named = system.from_dict(_fj(**{"coordinates.p": ["h1", "h2"]}), "<p>")
    assert [x.name for x in named.p] == ["h1", "h2"]
    data = _fj()
    data["coordinates"].pop("p", None)
    assert [x.name for x in system.from_dict(data, "<p>").p] == ["p1", "p2"]


def test_three_coordinates_and_two_inputs_get_z1_z2_and_u1_u2():
    """n = 3, m = 2 (the motor and a second actuator): the free coordinates are z1, z2 (Phi
    may use both) and the inputs, unnamed, are u1, u2."""
    data = _three_dof()
    data["model"]["G"] = [["0", "0"], ["1", "0"], ["0", "1"]]
    data["model"].pop("inputs", None)
    data["model"]["disturbance"] = ["0", "0"]
    data["design"]["Kv"] = [["1", "0"], ["0", "1"]]
    data["uncertainty"] = []
    s = system.from_dict(data, "<two inputs>")
    assert s.inputs == ("u1", "u2")
    assert {x.name for x in s.Phi.free_symbols} >= {"z1", "z2"}


def test_uncertainty_descriptions_are_kept_or_empty():
    s = system.from_dict(_fj(uncertainty=[
        {"kind": "friction", "theta": "b_m", "description": "motor friction"},
        {"kind": "input", "theta": "A", "regressor": "sin(w*t)"}]), "<x>")
    assert [c.description for c in s.uncertainty] == ["motor friction", ""]


def test_an_expression_that_does_not_parse_names_the_parser_error():
    with pytest.raises(system.DescriptionError) as err:
        system.from_dict(_fj(**{"model.V": "mgh*("}), "<x>")
    assert str(err.value).startswith("<x>: [model] V: cannot parse 'mgh*(' (TokenError: ")

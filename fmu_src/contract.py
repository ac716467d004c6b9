"""The FMU contract: every variable of the generated plant and controller FMUs, the runs, the
regressor codes, the limits and the refusal messages, in one place.

The pythonfmu slaves read it (``fmu_common``, ``adaptive_law``, ``generated_slave``), the
designer writes the generated modules' variable tables from it (:mod:`controller.runtime`),
the native FMUs get its orders, limits and messages in a generated ``contract.h``
(:func:`cosim.fmus.native.contract_h`), and docs/design.md section 6 is rendered from it
(``python -m cosim.fmus.contract_doc --write``). Standard library only: it runs inside the FMUs.
"""
from collections import namedtuple

#: One variable, or one family of variables, of an FMU.
#:
#: ``name`` is a name or a template: ``{q}`` a coordinate, ``{p}`` its momentum, ``{m}`` a
#: measured coordinate of the description's ``[measured]``, ``{x}`` a state variable
#: (``q..., p...``), ``{u}`` an input of the plant, ``{e}`` an estimated entry of M
#: (:data:`INERTIA_ENTRIES`), ``{name}`` a quantity of the description. ``causality``,
#: ``variability`` and ``type`` are the FMI 2.0 names. ``unit`` is a unit or a rule
#: (:data:`UNIT_RULES`), ``start`` a value or a rule (:data:`START_RULES`), ``description``
#: the text (a template over the same fields; ``{text}`` is the description's text of the
#: quantity, coordinate or measured coordinate: for a controller parameter its name when it
#: has none, for a gain ``gain {name}``, for a coordinate ``coordinate {q}``, for the plant's
#: measured coordinate ``measured {m}``). ``when`` says which FMUs have it (:data:`WHEN`).
Variable = namedtuple("Variable", "name causality variability type unit start description when")

#: What a unit rule means.
UNIT_RULES = {
    "description": "the description's unit of the quantity",
    "coordinate": "the unit of the coordinate (rad or m)",
    "state": "the unit of the state variable (a coordinate's or a momentum's)",
    "momentum": "the unit of the momentum (kg.m2/s on an angle, kg.m/s on a length, unless "
                "the description declares it: [coordinates] momentum_units)",
    "velocity": "the unit of the velocity (rad/s or m/s)",
    "input": "the unit of the plant's input (N.m on angles, N on lengths, 1 otherwise, unless "
             "the description declares it: [model] input_units)",
    "inverse inertia": "the unit of (M^-1)_ij (1/(kg.m2), 1/(kg.m), 1/kg)",
    "inertia": "the unit of M's entries (kg.m2 on angles, kg on lengths)",
}
#: What a start rule means.
START_RULES = {
    "description": "the description's value",
    "initial": "the description's initial state",
    "nominal": "the nominal value of the entry of M",
    "box low": "0.5 times the nominal value (M12: the nominal value)",
    "box high": "2 times the nominal value (M12: the nominal value)",
    "outputs": "the output at the default parameters and start values",
}
#: When a variable is there: in every FMU of its kind, with the description's ``[measured]``
#: coordinates, without them (the velocities of the coordinates take their place), or when
#: the design offers the inertia-estimating laws.
WHEN = {"always": "every FMU", "measured": "with measured coordinates",
        "velocities": "without measured coordinates",
        "estimator": "when the design offers the inertia-estimating laws"}

#: The estimated entries of M (n = 2), in the estimate's order.
INERTIA_ENTRIES = ("M11", "M12", "M22")

#: The default bounds of the estimate, +-1e300: no projection (a value every tool writes and
#: reads back exactly, unlike the largest double).
UNBOUNDED = 1e300


def _v(name, causality, type_, unit, start, description, when="always"):
    variability = "fixed" if causality == "parameter" else "continuous"
    return Variable(name, causality, variability, type_, unit, start, description, when)


#: The plant FMU's variables, in the order the slave registers them.
PLANT = (
    _v("{name}", "parameter", "Real", "description", "description", "{text}"),
    _v("dM{i}{j}", "parameter", "Real", "inverse inertia", 0.0,
       "inverse-inertia perturbation {name}: qdot = (M^-1 + dM) p"),
    _v("{x}_0", "parameter", "Real", "state", "initial", "initial value of {x}"),
    _v("{u}", "input", "Real", "input", 0.0, "input {u}"),
    _v("{q}", "output", "Real", "coordinate", "outputs", "{text}"),
    _v("{p}", "output", "Real", "momentum", "outputs", "momentum {p} (p = M qdot)"),
    _v("{m}", "output", "Real", "rad", "outputs", "{text}", "measured"),
    _v("d{q}", "output", "Real", "velocity", "outputs", "velocity of {q}"),
    _v("H", "output", "Real", "J", "outputs", "true total energy of the plant"),
    _v("d{m}", "output", "Real", "rad/s", "outputs", "rate of {m}", "measured"),
)

#: The controller FMU's variables, in the order the slave registers them.
CONTROLLER = (
    _v("{name}", "parameter", "Real", "description", "description", "nominal {text}"),
    _v("{gain}", "parameter", "Real", "description", "description", "{text}"),
    _v("adaptive", "parameter", "Boolean", None, True,
       "adaptation on (true) or standard IDA-PBC (false)"),
    _v("phi", "parameter", "Integer", None, 0, "regressor: {codes}"),
    _v("K", "parameter", "Real", "1", 1.0, "adaptation gain K > 0"),
    _v("theta_hat_0", "parameter", "Real", "1", 0.0, "initial estimate theta_hat(0)"),
    _v("theta_min", "parameter", "Real", "1", -UNBOUNDED, "lower bound of the estimate "
       "(projection; the default -1e300 leaves the thesis' law unbounded)"),
    _v("theta_max", "parameter", "Real", "1", UNBOUNDED,
       "upper bound of the estimate (projection)"),
    _v("law", "parameter", "Integer", None, 0, "adaptive law: 0 the regressor law "
       "(theta_hat' = K Phi yd, phi); inertia-estimating (DREM estimate of M projected onto "
       "its box, needs input_coordinates = 1): 1 the certainty-equivalence design at the "
       "estimate, 2 the same with the nominal loop's poles placed at the estimate",
       "estimator"),
    _v("estimator_gain", "parameter", "Real", "1/s", 1e12, "DREM gain of the inertia "
       "estimate (law = 1): the normalised mixed regression converges at the rate gain * "
       "kappa^2, kappa = det Q / (Q11 Q22 Q33) in [0, 1]", "estimator"),
    _v("{e}_hat_0", "parameter", "Real", "inertia", "nominal",
       "initial estimate of {e} (law = 1)", "estimator"),
    _v("{e}_min", "parameter", "Real", "inertia", "box low",
       "lower bound of the estimate of {e}", "estimator"),
    _v("{e}_max", "parameter", "Real", "inertia", "box high",
       "upper bound of the estimate of {e}", "estimator"),
    _v("input_coordinates", "parameter", "Integer", None, 0,
       "inputs used: 0 {states}; 1 {measured} (converted with the nominal inertia)"),
    _v("{q}", "input", "Real", "coordinate", 0.0, "measured {q}"),
    _v("{p}", "input", "Real", "momentum", 0.0, "measured {p}"),
    _v("{m}", "input", "Real", "rad", 0.0, "measured {text} (input_coordinates = 1)",
       "measured"),
    _v("d{m}", "input", "Real", "rad/s", 0.0,
       "measured rate of {m} (input_coordinates = 1)", "measured"),
    _v("d{q}", "input", "Real", "velocity", 0.0,
       "measured velocity of {q} (input_coordinates = 1)", "velocities"),
    _v("u", "output", "Real", "input", "outputs", "control torque u = u_ida + u_adapt"),
    _v("u_ida", "output", "Real", "input", "outputs",
       "IDA-PBC torque (energy shaping and damping injection)"),
    _v("u_adapt", "output", "Real", "input", "outputs", "adaptive term -Phi theta_hat"),
    _v("theta_hat", "output", "Real", "1", "outputs", "parameter estimate theta_hat"),
    _v("Hd", "output", "Real", "J", "outputs", "closed-loop energy Hd(q, p)"),
    _v("yd", "output", "Real", "1/s", "outputs", "passive output yd = G^T Md^-1 p"),
    _v("{e}_hat", "output", "Real", "inertia", "outputs",
       "estimate of {e} (law = 1, 2; {e}_hat_0 otherwise)", "estimator"),
)

#: The suffix of the descriptions of the inputs only ``input_coordinates = 0`` uses.
STATE_INPUT_SUFFIX = " (input_coordinates = 0)"


def rows(table, causality=None, when=None):
    """The rows of ``table`` (:data:`PLANT` or :data:`CONTROLLER`) of one causality and one
    :data:`WHEN`, in order (None: any)."""
    return tuple(v for v in table if causality in (None, v.causality)
                 and when in (None, v.when))


def text(row, **fields):
    """The description of ``row`` with its template's ``fields`` filled in."""
    return row.description.format(**fields)


def named(table, name):
    """The row of ``table`` whose name (or name template) is ``name``."""
    return next(v for v in table if v.name == name)


def expand(name, families):
    """The names a row's ``name`` stands for: its template filled in from ``families``
    (``{field: [values]}``; ``dM{i}{j}`` from ``families["ij"]``, pairs of 1-based
    indices); a fixed name stands for itself."""
    if "{i}" in name:
        return [name.format(i=i, j=j) for i, j in families["ij"]]
    fields = [f for f in families if "{" + f + "}" in name]
    if not fields:
        return [name]
    return [name.format(**{fields[0]: value}) for value in families[fields[0]]]


def fixed(table, causality, when="always"):
    """The rows of ``table`` with a fixed name (no template), of one causality and WHEN."""
    return tuple(v for v in rows(table, causality, when) if "{" not in v.name)


#: The controller's fixed outputs, in order (the order of the law's outputs tuple).
CONTROLLER_OUTPUTS = tuple(v.name for v in fixed(CONTROLLER, "output"))
#: Positions of the fixed outputs in the controller's outputs (``OUT_<NAME>`` of contract.h).
OUT_U, OUT_U_IDA, OUT_U_ADAPT, OUT_THETA_HAT, OUT_HD, OUT_YD = range(len(CONTROLLER_OUTPUTS))
#: Names of the fixed outputs (``NAME_<NAME>`` of contract.h): what the code that reads a
#: controller's recorded signals, CSV columns or results indexes them by.
NAME_U, NAME_U_IDA, NAME_U_ADAPT, NAME_THETA_HAT, NAME_HD, NAME_YD = CONTROLLER_OUTPUTS
#: The parameter that selects the controller's inputs (registered after the estimator's),
#: and its values: the state (q, p), or the measured angles and rates (the coordinates and
#: their velocities without measured coordinates), the momentum rebuilt with the nominal
#: inertia.
INPUT_COORDINATES = "input_coordinates"
#: The controller's fixed parameters beside its design's and the estimator's, in order.
CONTROLLER_PARAMETERS = tuple(v.name for v in fixed(CONTROLLER, "parameter")
                              if v.name != INPUT_COORDINATES)
STATE_COORDINATES, MEASURED_COORDINATES = 0, 1


def input_choices(inputs, measured, velocities):
    """``(state, measured)``: the positions in ``inputs`` (the controller's, in order) of
    ``(q..., p...)`` (``input_coordinates = 0``) and of the measured angles and rates
    (``input_coordinates = 1``): ``(q..., p..., theta..., dtheta...)`` with ``measured``
    coordinates, else ``(q..., p..., dq...)`` with ``velocities`` (n) of them."""
    if measured:
        n2 = len(inputs) // 2
        return tuple(range(n2)), tuple(range(n2, 2 * n2))
    n = velocities
    return tuple(range(2 * n)), tuple(range(n)) + tuple(range(2 * n, 3 * n))


#: The runs of every generated closed loop: the standard law, then the adaptive one.
RUNS = ("standard", "adaptive")
#: The regressor code without adaptation, and its label; the other codes are the
#: description's uncertainty cases, labelled ``"{code} {kind} (theta = {theta})"``.
PHI_NONE = (0, "none")
#: The kinds of uncertainty a regressor may stand for.
PHI_KINDS = ("input", "friction", "inertia", "potential")


def phi_labels(regressors):
    """``"0 none, 1 input (theta = A), ..."``: the regressor codes of a controller with
    ``regressors`` ``[(code, kind, theta)]``."""
    return ", ".join([f"{PHI_NONE[0]} {PHI_NONE[1]}"] + [
        f"{code} {kind} (theta = {theta})" for code, kind, theta in regressors])


# -- limits and refusal messages -----------------------------------------------------------
#: Largest state magnitude a plant accepts (sum of |x_i|); beyond it the run has blown up.
MAX_STATE = 1e8

#: The limits as the refusal messages print them (the fields of :data:`MESSAGES` that are
#: filled in here, not by the caller).
LIMITS = {"max_state": f"{MAX_STATE:g}"}

#: The refusal messages both runtimes write, one ``str.format`` template each: the fields
#: named in :data:`LIMITS` are filled in from there, the others are text the caller formats
#: (``repr`` of a value, ``:.6g`` of a time, a state tuple as ``str``). The native FMUs get
#: each template as a C format string, the limits written in and every other field ``%s``
#: (``contract.h``, generated by :func:`cosim.fmus.native.contract_h`).
MESSAGES = {
    "initial_not_finite": "initial value {name} = {value} must be finite",
    "initial_out_of_range": "initial state {x0} is outside the sane range sum |x_i| < "
                            "{max_state}",
    "state_out_of_range": "state {x} at t = {t} s left the sane range sum |x_i| < "
                          "{max_state}; step refused",
    "parameter_not_finite": "parameter {name} = {value} must be finite",
    "parameter_rule": "parameter {name} = {value} must be {rule}",
    "division": "the parameters give a division by zero or an overflow in the generated "
                "equations{zeros}",
    "parameters_at_zero": " (parameters at 0: {names})",
    "estimator_division": "the parameters give a division by zero or an overflow in the "
                          "generated equations of the inertia-estimating law",
    "input_coordinates": "input_coordinates = {value} must be 0 ({states}) or 1 ({measured})",
    "law_choice": "law = {law} must be 0 (the regressor law), 1 or 2 (the inertia-estimating "
                  "laws)",
    "law_needs_measured": "law = {law} (the inertia-estimating law) needs the measured rates: "
                          "input_coordinates = 1, not {input_coordinates}",
    "input_not_finite": "input {inputs} at t = {t} s is not finite; step refused",
    "input_set_not_finite": "input {inputs} is not finite: the next step is refused",
    "step_refused": "step refused: {error}",
    "step_failed": "the step at t = {t} s failed ({error}); step refused",
    "failure": "{kind}: {error}",
    "substeps": "a step of {h} s needs more than {substeps} RK4 substeps of at most "
                "{max_substep} s (stiff parameters)",
    "outputs_not_finite": "outputs not finite for inputs {inputs}; u = 0 until the inputs are "
                          "finite again",
    "state_outputs_not_finite": "outputs not finite for the state {x}; fail-safe zeros until "
                                "they can be computed",
    "overflow": "{what} would overflow at t = {t} s for inputs {inputs}; step refused",
    "inertia_estimate": "the inertia estimate",
    "not_finite": "{name} = {value} must be finite",
    "condition": "{label} = {value} must be {relation} 0",
    "plant_condition": "{condition} (check the parameters)",
    "design_condition": "the design fails: {condition}",
    "phi_not_code": "phi = {phi} is not a regressor code (0 none{codes})",
    "gain_not_positive": "K = {value} must be > 0 when adaptation is on",
    "outside_interval": "{name} = {value} must lie in [{low_name}, {high_name}] = [{low}, "
                        "{high}]",
    "estimator_gain_not_positive": "estimator_gain = {value} must be > 0 (law = 1)",
    "estimate_design_fails": "the certainty-equivalence design fails at the estimate "
                             "({estimate}): {label} = {value} must be > 0 (choose the box "
                             "{box} inside the region where it holds)",
    # access: a value reference the call cannot serve
    "access_refused": "{call}: value reference {vr} {why}",
    "vr_unknown": "does not exist",
    "vr_type": "is of another type",
    "vr_not_settable": "cannot be set",
    "vr_fixed": "is a fixed parameter: set it before exiting initialization mode",
    "vr_not_string": "is not a String",
    "not_provided": "{call} is not provided by this FMU",
    "not_a_state": "{call}: not a state of this model",
    "not_state_bytes": "{call}: the bytes are not a state of this model",
    "get_wrong_type": "{call} of {variable}: wrong type; nothing read ({placeholder} returned)",
    "set_wrong_type": "{call} of {variable}: wrong type; nothing set, every later step is "
                      "refused",
    "no_variable": "value reference {vr}, which is no variable of this FMU",
    "variable": "{name} (value reference {vr}), {article} {kind}",
}


def message(key, **fields):
    """The refusal message ``key`` of :data:`MESSAGES`, ``fields`` (text) and the limits
    filled in."""
    return MESSAGES[key].format(**LIMITS, **fields)

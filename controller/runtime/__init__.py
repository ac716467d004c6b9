"""The FMU runtime of a system, generated from its symbolic design (one source of truth).

:func:`plant_module` and :func:`controller_module` write the source of two pure-Python
modules (standard library only) from a :class:`controller.symbolic.SymbolicDesign`:

* the plant: a class with ``step(t, x, u..., h)`` (RK4 with the input held, the stages
  written out), ``outputs(q..., p...)`` (velocities and the true energy) and
  ``conditions()`` (the leading principal minors that must be positive: M, M^-1 + dM; and
  every principal minor of R, which must not be negative), plus the variable tables;
* the controller: a class with ``law(t, q..., p...)`` -> ``(u_ida..., Hd, yd...)``,
  ``phi_<code>(t, q..., p...)`` and ``phi_int_<code>(t, h, q..., p...)`` per uncertainty
  case (the regressor and its integral over a step with the state held: exact for a
  regressor of time alone), and ``conditions()`` (leading minors of Md, Kv and of the
  Hessian of Vd at q*), plus the variable tables.

The slaves ``fmu_src/generated_slave.py`` serve any such pair as FMUs. :func:`plant_c` and
:func:`controller_c` write the same models as C (the native FMUs). The parts both are
written from are :mod:`~controller.runtime.plant`'s and :mod:`~controller.runtime.controller`'s
(the inertia-estimating law's: :mod:`~controller.runtime.estimator`), their names and units
:mod:`~controller.runtime.parts`'. Design time only.
"""
from .. import codegen
from ..codegen.c import _c_str, c_model
from .controller import controller_parts
from .parts import STEP, Parts, banner, class_prefix, command, model_names, origin
from .plant import plant_parts

__all__ = ["plant_module", "controller_module", "plant_c", "controller_c", "plant_parts",
           "controller_parts", "Parts", "STEP", "banner", "class_prefix", "command",
           "model_names", "origin"]


# -- the Python runtime ----------------------------------------------------------------------
def _table(rows):
    return "(\n" + "".join(f"    {row!r},\n" for row in rows) + ")"


def _python(parts, comments=None):
    """The pure-Python module of ``parts``: the class and its tables."""
    comments = comments or {}
    src = codegen.python_class(parts.name + "Model", parts.params, parts.methods,
                               doc=parts.doc, origin=parts.origin,
                               generator=parts.generator)
    tail = ["", "", f"MODEL = {parts.name}Model"]
    if parts.second:
        second = codegen.python_class(parts.name + "EstimatorModel", parts.params,
                                      parts.second, doc=parts.doc + " The inertia-estimating "
                                      "law.", origin=parts.origin, generator=parts.generator)
        body = second.split("\n")
        start = next(i for i, line in enumerate(body) if line.startswith("class "))
        tail = ["", ""] + body[start:-1] + [f"MODEL = {parts.name}Model",
                                           f"ESTIMATOR_MODEL = {parts.name}EstimatorModel"]
    for key, value in parts.tables.items():
        text = _table(value) if isinstance(value, list) else repr(value)
        tail.append(f"{key} = {text}" + (f"   # {comments[key]}" if key in comments else ""))
    return src + "\n".join(tail + [""])       # (src ends with one newline)


def plant_module(d):
    """Source of the plant's runtime module for design ``d``."""
    return _python(plant_parts(d), {"NAME": "the FMU's model name", "CONDITIONS": "> 0",
                                    "DISSIPATION": ">= 0"})


def controller_module(d):
    """Source of the controller's runtime module for design ``d``."""
    return _python(controller_parts(d), {
        "NAME": "the FMU's model name", "REGRESSORS": "(phi code, kind, theta)",
        "MEASURED": "measured coordinates (input_coordinates = 1)",
        "VELOCITIES": "coordinates whose velocities are inputs (input_coordinates = 1)",
        "CONDITIONS": "> 0"})


# -- the native (C) runtime ------------------------------------------------------------------
_RULE_CODES = {"": 0, "> 0": 1, ">= 0": 2}


def _c_strings(name, values):
    items = ", ".join(_c_str(v) for v in values) or '""'
    return f"static const char *const {name}[] = {{{items}}};"


def _c_ints(name, values):
    return f"static const int {name}[] = {{{', '.join(str(int(v)) for v in values) or '0'}}};"


def _c_common(parts):
    """The C model of ``parts`` and the tables the native slave logic reads."""
    t = parts.tables
    rules = dict(t["RULES"])
    names = [row[0] for row in t["PARAMETERS"]]
    lines = [c_model(parts.params, parts.methods, doc=parts.doc, origin=parts.origin,
                     generator=parts.generator),
             f'#define MODEL_NAME "{parts.name}"',
             _c_strings("PARAM_NAMES", names),
             _c_ints("PARAM_RULES", [_RULE_CODES[rules.get(n, "")] for n in names]),
             _c_strings("INPUT_NAMES", [row[0] for row in t["INPUTS"]]),
             f"#define N_INPUTS {len(t['INPUTS'])}"]
    if parts.second:
        lines.append(c_model(parts.params, parts.second, doc=parts.doc + " The "
                             "inertia-estimating law.", origin=parts.origin,
                             generator=parts.generator, prefix="est_"))
        lines.append(_c_strings("EST_CONDITION_LABELS", t["ESTIMATOR_CONDITIONS"]))
        lines.append(_c_strings("EST_PLACED_CONDITION_LABELS", t["PLACED_CONDITIONS"]))
    return lines


def plant_c(d):
    """C source of the plant's native model (equations, as :func:`plant_module`, and the
    tables of its variables)."""
    parts = plant_parts(d)
    t = parts.tables
    outputs = next(m for m in parts.methods if m.name == "outputs")
    lines = _c_common(parts) + [
        "#define MODEL_KIND_PLANT 1",
        f"#define N_X {len(t['STATE'])}",
        f"#define N_OUT_EXTRA {len(outputs.outputs)}",
        f"#define N_STRICT {len(t['CONDITIONS'])}",
        f"#define N_COND {len(t['CONDITIONS']) + len(t['DISSIPATION'])}",
        _c_strings("STATE_NAMES", [row[0] for row in t["STATE"]]),
        _c_strings("COND_LABELS", list(t["CONDITIONS"]) + list(t["DISSIPATION"]))]
    return "\n".join(lines) + "\n"


def controller_c(d):
    """C source of the controller's native model: the law, the regressors and the adaptive
    law per case (:func:`controller_parts`), dispatched by the regressor code."""
    parts = controller_parts(d)
    t = parts.tables
    codes = [code for code, *_ in t["REGRESSORS"]]
    n_x = len(t["INPUTS"]) // 2 if t["MEASURED"] else 2 * t["VELOCITIES"]
    lines = _c_common(parts) + [
        "#define MODEL_KIND_PLANT 0",
        f"#define N_X {n_x}",
        f"#define N_MEASURED {t['MEASURED']}",
        f"#define N_STRICT {len(t['CONDITIONS'])}",
        f"#define N_COND {len(t['CONDITIONS'])}",
        f"#define N_CODES {len(codes)}",
        _c_ints("CODES", codes),
        _c_strings("COND_LABELS", t["CONDITIONS"])]
    for fn in ("adaptive", "increment"):
        lines += [f"static int model_{fn}(const Model *self, int code, const double *in, "
                  "double *out)", "{", "    switch (code) {"]
        lines += [f"    case {c}: model_{fn}_{c}(self, in, out); return 0;" for c in codes]
        lines += ["    default: (void)self; (void)in; (void)out; return 1;", "    }", "}"]
    return "\n".join(lines) + "\n"

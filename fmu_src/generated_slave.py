"""Slaves for the generated runtime of any system (``controller.runtime``): one plant, one
IDA-PBC controller, both driven by the variable tables of their generated module.

A generated FMU script binds them (FMI 2.0 or 3.0) to its module::

    import flexible_joint_plant as GENERATED
    class FlexibleJointPlant(GeneratedPlantLogic, Fmi2Slave):
        GENERATED = GENERATED

Refusals, guards and FMU state come from the shared slave logic (``fmu_common``,
``fmu_guards``): an invalid configuration is logged with status error naming the condition
and refuses every step; a non-finite input refuses the step; nothing raises. Standard library only.
"""
import math

from contract import (CONTROLLER, INPUT_COORDINATES, MAX_STATE, PLANT, input_choices, message,
                      named, phi_labels)
from contract import text as row_text
from fmu_common import AdaptiveLawState
from fmu_guards import guarded_initialization, guarded_outputs, guarded_step
from adaptive_law import GeneratedAdaptive, INERTIA_LAWS, PLACING_LAW, InertiaEstimatingLaw
from adaptive_law import OUTPUTS, THETA_HAT, controller_outputs
from adaptive_law import PARAMETERS as CONTROLLER_PARAMETERS


_RULES = {"> 0": lambda v: v > 0.0, ">= 0": lambda v: v >= 0.0}


def _model(gen, slave):
    """The generated model for the slave's parameter values (each must be finite and keep
    its rule, ``gen.RULES``); a division by zero or an overflow in the parameter-only
    subexpressions (a non-finite constant) is refused naming the parameters at 0."""
    values = {}
    for name, *_ in gen.PARAMETERS:
        value = float(getattr(slave, name))
        if not math.isfinite(value):
            raise ValueError(message("parameter_not_finite", name=name, value=repr(value)))
        values[name] = value
    for name, rule in gen.RULES:
        if not _RULES[rule](values[name]):
            raise ValueError(message("parameter_rule", name=name, value=repr(values[name]),
                                     rule=rule))
    try:
        return gen.MODEL(**values)
    except (ZeroDivisionError, OverflowError, ValueError, TypeError):
        # a parameter-only subexpression is not finite (or not real): refused, as the
        # native runtime refuses it (controller.codegen.c)
        zeros = [name for name, value in values.items() if value == 0.0]
        at_zero = message("parameters_at_zero", names=", ".join(zeros)) if zeros else ""
        raise ValueError(message("division", zeros=at_zero)) from None


def _conditions(model, labels, strict):
    """The first of ``model.conditions()`` that fails, as ``"label = value must be > 0"``,
    or None: the first ``strict`` must be > 0, the rest >= 0."""
    for i, (label, value) in enumerate(zip(labels, model.conditions())):
        if not (value > 0.0 if i < strict else value >= 0.0):
            return message("condition", label=label, value=f"{value:.6g}",
                           relation=">" if i < strict else ">=")
    return None


class GeneratedPlantLogic:
    """A generated plant; ``GENERATED`` is its module (set by the FMU script)."""

    GENERATED = None
    outputs_follow_inputs = False
    author = "adaptive-idapbc project"
    version = "0.1.0"
    experiment = (0.0, 20.0, 1e-3)
    internal_state = ("x", "error", "time")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        gen = self.GENERATED
        self.description = f"{gen.TITLE}: plant generated from its system description"
        for name, default, unit, text in gen.PARAMETERS:
            setattr(self, name, default)
            self.parameter(name, unit, text)
        self._state_names = [name + "_0" for name, _, _ in gen.STATE]
        for (name, unit, text), start in zip(gen.STATE, gen.INITIAL):
            setattr(self, name + "_0", start)
            self.parameter(name + "_0", unit, row_text(named(PLANT, "{x}_0"), x=name))
        self.time, self.x, self._model = 0.0, None, None
        self.real_inputs(gen.INPUTS)
        self.real_outputs(gen.OUTPUTS)
        self.apply_start_values()

    def _build(self):
        gen = self.GENERATED
        model = _model(gen, self)
        failed = _conditions(model, gen.CONDITIONS + gen.DISSIPATION, len(gen.CONDITIONS))
        if failed:
            raise ValueError(message("plant_condition", condition=failed))
        return model

    def _state(self):
        if self.x is not None:
            return self.x
        return tuple(float(getattr(self, n)) for n in self._state_names)

    @guarded_outputs
    def _outputs(self):
        out = self._out
        if out is None:
            x = self._state()
            model = self._model
            if model is None:
                try:
                    model = self._build()
                except (ValueError, ZeroDivisionError):
                    return (0.0,) * len(self._output_index)
            out = tuple(x) + tuple(model.outputs(*x))
            if self._model is not None:
                self._out = out
        return out

    def restored(self):
        self._out = None
        self.x = tuple(self.x) if self.x is not None else None
        self._model = self._build() if self.x is not None and self.error is None else None

    @guarded_initialization
    def exit_initialization_mode(self):
        try:
            self._model = self._build()
        except (ValueError, ZeroDivisionError) as err:
            return self.refuse(str(err))
        x0 = self._state()
        refusal = self.initial_state_refusal(self._state_names, x0)
        if refusal:
            return self.refuse(refusal)
        self.x = x0
        self._out = None

    @guarded_step
    def do_step(self, current_time, step_size):
        u = self.inputs
        if self.error is not None or not math.isfinite(sum(u)):
            return self.refuse_input(current_time, zip(self.input_names, u))
        x = self._model.step(current_time, self.x, *u, step_size)
        if not sum(abs(v) for v in x) < MAX_STATE:              # NaN fails too
            return self.refuse_state(x, current_time + step_size)
        self.x = x
        self.time = current_time + step_size
        self._out = None
        return True


class GeneratedControllerLogic(AdaptiveLawState):
    """A generated adaptive IDA-PBC controller; ``GENERATED`` is its module."""

    GENERATED = None
    author = "adaptive-idapbc project"
    version = "0.1.0"
    experiment = (0.0, 20.0, 1e-3)
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        gen = self.GENERATED
        self.description = (f"{gen.TITLE}: IDA-PBC with the adaptive term u = u_ida - Phi "
                            "theta_hat, generated from its system description")
        for name, default, unit, text in gen.PARAMETERS:
            setattr(self, name, default)
            self.parameter(name, unit, text)
        codes = phi_labels(gen.REGRESSORS)
        for name, kind, start, unit, about in CONTROLLER_PARAMETERS:
            setattr(self, name, start)
            self.parameter(name, unit, about.format(codes=codes), kind=kind)
        names = [name for name, *_ in gen.INPUTS]
        # the inputs of each input_coordinates: (q, p), the measured angles and rates
        self._choices = input_choices(names, gen.MEASURED, getattr(gen, "VELOCITIES", 0))
        self._n = len(self._choices[0])                                        # 2n: q, p
        self._estimator_rows = getattr(gen, "ESTIMATOR", ())
        for name, kind, start, unit, text in self._estimator_rows:
            setattr(self, name, start)
            self.parameter(name, unit, text, kind=kind)
        row = named(CONTROLLER, INPUT_COORDINATES)
        setattr(self, INPUT_COORDINATES, row.start)
        self._choice_text = [", ".join(names[i] for i in c) for c in self._choices]
        self.parameter(INPUT_COORDINATES, row.unit, row_text(
            row, states=self._choice_text[0], measured=self._choice_text[1]),
            kind=row.type.lower())
        self._picked = self._choices[0]
        self.time, self._law = 0.0, None
        self.real_inputs(gen.INPUTS)
        self._estimate_outputs = getattr(gen, "ESTIMATE_OUTPUTS", ())
        outputs = controller_outputs(gen)
        self._zeros = (0.0,) * len(outputs)
        self.real_outputs(outputs)
        self.apply_start_values()

    _measured = False
    _estimating = False
    internal_state = AdaptiveLawState.internal_state + ("estimator_memory",)

    @property
    def estimator_memory(self):
        """The inertia-estimating law's state (None for the regressor law)."""
        return self._law.memory() if self._estimating and self._law is not None else None

    @estimator_memory.setter
    def estimator_memory(self, value):
        self._estimator_restored = value

    def restored(self):
        memory = getattr(self, "_estimator_restored", None)
        if memory is None:
            return super().restored()
        self._law = None
        if self._initialized_restored and self.error is None:
            self._law = self._build()
            self._law.restore(memory)
        self._out = None

    def _build(self):
        gen = self.GENERATED
        model = _model(gen, self)
        failed = _conditions(model, gen.CONDITIONS, len(gen.CONDITIONS))
        if failed:
            raise ValueError(message("design_condition", condition=failed))
        if int(self.input_coordinates) not in (0, 1):
            raise ValueError(message(
                "input_coordinates", value=repr(self.input_coordinates),
                states=self._choice_text[0], measured=self._choice_text[1]))
        self._measured = int(self.input_coordinates) == 1
        self._picked = self._choices[self._measured]
        self._from_measured = model.from_measured
        self._estimating = False
        # the estimate's outputs under the other laws: their start values
        self._start_estimate = tuple(float(getattr(self, name + "_0"))
                                     for name, *_ in self._estimate_outputs)
        if self._estimator_rows:
            law = int(self.law)
            if law not in (0,) + INERTIA_LAWS:
                raise ValueError(message("law_choice", law=repr(law)))
            if law in INERTIA_LAWS and bool(self.adaptive):
                if not self._measured:
                    raise ValueError(message("law_needs_measured", law=str(law),
                                             input_coordinates=repr(self.input_coordinates)))
                self._estimating = True
                names = [row[0][:-len("_hat_0")] for row in self._estimator_rows
                         if row[0].endswith("_hat_0")]
                try:
                    estimator = gen.ESTIMATOR_MODEL(**{n: float(getattr(self, n))
                                                       for n in gen.ESTIMATOR_MODEL.PARAMETERS})
                except (ZeroDivisionError, OverflowError, ValueError, TypeError):
                    raise ValueError(message("estimator_division")) from None
                return InertiaEstimatingLaw(
                    model, estimator,
                    float(self.estimator_gain),
                    [float(getattr(self, n + "_hat_0")) for n in names],
                    [float(getattr(self, n + "_min")) for n in names],
                    [float(getattr(self, n + "_max")) for n in names],
                    labels=(gen.PLACED_CONDITIONS if law == PLACING_LAW
                            else gen.ESTIMATOR_CONDITIONS),
                    names=names, placed=law == PLACING_LAW)
        return GeneratedAdaptive(model, phi=int(self.phi), K=float(self.K),
                                 theta_hat_0=float(self.theta_hat_0),
                                 theta_min=float(self.theta_min),
                                 theta_max=float(self.theta_max),
                                 adaptive=bool(self.adaptive),
                                 codes=tuple(code for code, *_ in gen.REGRESSORS))

    @guarded_outputs
    def _outputs(self):
        out = self._out
        if out is None:
            law = self._law
            if law is None:
                if self.error is not None:
                    return self._zeros
                try:
                    law = self._build()
                except (ValueError, ZeroDivisionError):
                    return self._zeros
            if self._estimating:
                out = law.outputs(self.time, *self._selected()) + law.theta
            else:
                out = law.outputs(self.time, *self._state()) + self._start_estimate
            if not math.isfinite(sum(out)):
                self.log_error(f"{self.modelName}: "
                               + message("outputs_not_finite", inputs=str(self._used())))
                out = self._zeros
            self._out = out
        return out

    def _state(self):
        """``(q..., p...)`` from the inputs selected by input_coordinates."""
        x = self.inputs
        if self._measured:
            return self._from_measured(*self._selected())
        return x[:self._n]

    def _selected(self):
        """The values of the inputs selected by input_coordinates."""
        x = self.inputs
        return [x[i] for i in self._picked]

    def _used(self):
        """``[(name, value)]`` of the inputs selected by input_coordinates."""
        return [(self.input_names[i], self.inputs[i]) for i in self._picked]

    @guarded_initialization
    def exit_initialization_mode(self):
        try:
            self._law = self._build()
        except (ValueError, ZeroDivisionError) as err:
            return self.refuse(str(err))
        self._out = None

    @guarded_step
    def do_step(self, current_time, step_size):
        x = self._state() if self.error is None else (math.nan,)
        if self.error is not None or not math.isfinite(sum(x)):
            return self.refuse_input(current_time, self._used())
        if self._estimating:
            if not math.isfinite(self._law.advance(current_time, step_size,
                                                   *self._selected())):
                self.log_error(f"{self.modelName}: " + message(
                    "overflow", what=message("inertia_estimate"), t=f"{current_time:.6g}",
                    inputs=str(self._used())))
                return False
            self.time = current_time + step_size
            self._out = None
            return True
        before = self._law.theta_hat
        if not math.isfinite(self._law.advance(current_time, step_size, *x)):
            self._law.theta_hat = before
            self.log_error(f"{self.modelName}: " + message(
                "overflow", what=OUTPUTS[THETA_HAT][0], t=f"{current_time:.6g}",
                inputs=str(self._used())))
            return False
        self.time = current_time + step_size
        self._out = None
        return True

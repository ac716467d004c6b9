"""What every slave shares, independent of the FMI version: variables, caches, refusal, state.

Runs inside the FMUs and imports nothing but the standard library. The FMI bindings
(``fmu_fmi2.Fmi2Slave`` on pythonfmu, ``fmu_fmi3.Fmi3Slave`` on pythonfmu3) put this logic
on their package's slave class and supply the version-specific parts: ``_KINDS`` and
``_ENUMS`` (the package's variable classes and enumerations), ``_ERROR`` (the error status),
``_DefaultExperiment`` and the FMI function names. Beside it: the units (``fmu_units``), the
guarded callbacks (``fmu_guards``), the start values of the model description
(``fmu_starts``) and the binaries' finalization at exit (``fmu_exit``).
"""
import math
import os

try:                                # inside an FMU, beside contract
    from contract import MAX_STATE, message
    from fmu_guards import failure
    from fmu_starts import model_description_path, read_parameter_starts, typed_start
    from fmu_units import base_units
except ImportError:                 # the package, imported by the tools
    from fmu_src.contract import MAX_STATE, message
    from fmu_src.fmu_guards import failure
    from fmu_src.fmu_starts import model_description_path, read_parameter_starts, typed_start
    from fmu_src.fmu_units import base_units

#: Model metadata the bindings copy into the model description.
METADATA = ("author", "description", "version", "license", "copyright")

class SlaveLogic:
    """Version-neutral slave behaviour; mixed in before the FMI binding's slave class.

    A refused configuration is logged with status error (naming the parameter and the rule)
    and every later step is refused (discard). No callback raises: the slaves wrap theirs in
    ``fmu_guards.guarded_step``, ``guarded_initialization`` and ``guarded_outputs``.

    Inputs live in the list ``self.inputs`` and outputs come from one tuple computed by
    ``self._outputs()`` and cached in ``self._out`` until an input or the state changes;
    the bindings' block getters and setters serve whole blocks of them without a Python
    call per variable.

    A slave's ``__init__`` ends with :meth:`apply_start_values` (its defaults set and its
    variables registered), which takes the parameter start values of the FMU's own
    modelDescription.xml.
    """

    error = None
    _out = None
    #: False when the outputs do not depend on the inputs (no direct feedthrough).
    outputs_follow_inputs = True
    #: (start time, stop time, step size) of the default experiment [s].
    experiment = (0.0, 20.0, 1e-3)
    #: Attribute names of the internal state saved with the FMU state besides the variables.
    internal_state = ()

    def apply_start_values(self):
        """Set each parameter whose start value in the FMU's modelDescription.xml differs from
        the code default; returns ``{name: value}`` of those set.

        All or nothing, and never raises: when the file is absent (not an unzipped FMU, e.g.
        at build time) nothing happens; when it cannot be read, describes another model, or
        a start value does not match the parameter's type, the code defaults stay and a
        warning is logged.
        """
        done, path = [], None
        try:
            path = model_description_path(getattr(self, "resources", None))
            if path is None or not os.path.isfile(path):
                return {}
            params = {v.name: v for v in self.vars.values()
                      if getattr(v.causality, "name", None) == "parameter"}
            changes = []
            for name, (kind, text) in read_parameter_starts(path, self.modelName).items():
                var = params.get(name)
                if var is None or not isinstance(var, self._KINDS[kind]) or var.setter is None:
                    raise ValueError(f"parameter {name!r} ({kind}) is not one of this slave's")
                value = typed_start(kind, text)
                current = var.getter()
                if current != value or type(current) is not type(value):
                    changes.append((var, current, value))
            for var, current, value in changes:
                var.setter(value)
                done.append((var, current))
            self._out = None
            return {var.name: value for var, _, value in changes}
        except Exception as err:                # keep the code defaults, never raise
            try:
                for var, current in reversed(done):
                    var.setter(current)
            except Exception:
                pass
            try:
                status = getattr(type(self._ERROR), "warning", self._ERROR)
                self.log(f"{self.modelName}: start values of {path} not applied "
                         f"({failure(err)}); the built-in defaults are used", status)
            except Exception:
                pass
            return {}

    # -- registration ------------------------------------------------------------------
    def _variable(self, kind, name, unit=None, causality=None, variability=None,
                  initial=None, **kwargs):
        """A variable of the binding's package: ``kind`` "real", "integer" or "boolean";
        ``causality``, ``variability`` and ``initial`` by their FMI names."""
        causalities, variabilities, initials = self._ENUMS
        extra = {}
        if kind == "real":
            self._check_unit(name, unit)
            extra["unit"] = unit
        return self._KINDS[kind](name, causality=getattr(causalities, causality),
                                 variability=getattr(variabilities, variability),
                                 initial=getattr(initials, initial) if initial else None,
                                 **extra, **kwargs)

    def _default_experiment(self):
        start, stop, step = self.experiment
        return self._DefaultExperiment(start_time=start, stop_time=stop, step_size=step)

    def real_inputs(self, spec):
        """Register Real inputs ``[(name, unit, description)]``, stored in ``self.inputs``."""
        self.inputs = [0.0] * len(spec)
        self.input_names = tuple(name for name, _, _ in spec)
        self._input_index = {}
        for i, (name, unit, text) in enumerate(spec):
            var = self._variable("real", name, unit=unit, causality="input",
                                 variability="continuous", description=text,
                                 getter=lambda i=i: self.inputs[i],
                                 setter=lambda v, i=i: self._set_input(i, v))
            self.register_variable(var)
            self._input_index[var.value_reference] = i

    def real_outputs(self, spec):
        """Register Real outputs ``[(name, unit, description)]``, served from ``_outputs()``."""
        self._output_index = {}
        for i, (name, unit, text) in enumerate(spec):
            var = self._variable("real", name, unit=unit, causality="output",
                                 variability="continuous", initial="exact", description=text,
                                 getter=lambda i=i: self._outputs()[i])
            self.register_variable(var)
            self._output_index[var.value_reference] = i

    def parameter(self, name, unit, description, kind="real"):
        """Register a fixed parameter stored in the attribute of the same name.

        ``kind`` is ``"real"``, ``"integer"`` or ``"boolean"``.
        """
        self.register_variable(self._variable(kind, name, unit=unit, causality="parameter",
                                              variability="fixed", initial="exact",
                                              description=description))

    # -- block access (the bindings route their get/set functions here) -------------------
    def _set_input(self, i, value):
        self.inputs[i] = value
        if self.outputs_follow_inputs:
            self._out = None

    # The bindings use these two as their fmi2GetReal/fmi3GetFloat64 and SetReal/SetFloat64
    # callbacks directly (no extra call per FMI call); ``_get_other_reals`` and
    # ``_set_other_reals`` are their package's own methods, for parameters and the like,
    # behind ``fmu_guards.checked_get`` and ``checked_set``.
    def _get_reals(self, vrs):
        index = self._output_index
        try:
            positions = [index[vr] for vr in vrs]
        except KeyError:
            return self._get_other_reals(vrs)   # parameters, inputs; checked_get
        out = self._outputs()
        return [out[j] for j in positions]

    def _set_reals(self, vrs, values):
        index, inputs = self._input_index, self.inputs
        try:
            positions = [index[vr] for vr in vrs]
        except KeyError:
            positions = None
        if positions is None:                   # parameters: outputs may depend on them
            self._set_other_reals(vrs, values)
        else:
            for j, value in zip(positions, values):
                inputs[j] = value
            if not math.isfinite(sum(values)):
                self._log_bad_inputs()
            if not self.outputs_follow_inputs:
                return
        self._out = None

    def _log_bad_inputs(self):
        bad = [f"{n} = {x!r}" for n, x in zip(self.input_names, self.inputs)
               if not math.isfinite(x)]
        self.log_error(f"{self.modelName}: " + message(
            "input_set_not_finite", inputs=", ".join(bad) or "(sum)"))

    # -- errors ----------------------------------------------------------------------------
    def log_error(self, message):
        """Queue ``message`` for the host's logger with status error."""
        self.log(message, self._ERROR)

    def refuse(self, message):
        """Log ``message`` with status error and refuse all further steps."""
        self.error = message
        self.log_error(f"{self.modelName}: {message}")

    def refuse_input(self, current_time, inputs):
        """Log why the step at ``current_time`` is refused, a refused configuration or the
        non-finite ones of ``inputs`` (``[(name, value)]``); returns False (discard)."""
        if not self.step_refused():
            bad = [f"{name} = {v!r}" for name, v in inputs if not math.isfinite(v)]
            self.log_error(f"{self.modelName}: " + message(
                "input_not_finite", inputs=", ".join(bad) or "sum", t=f"{current_time:.6g}"))
        return False

    def refuse_state(self, x, t):
        """Log that the state ``x`` reached at ``t`` left the sane range; returns False."""
        self.log_error(f"{self.modelName}: "
                       + message("state_out_of_range", x=str(x), t=f"{t:.6g}"))
        return False

    def step_refused(self):
        """True (after logging why) when the instance must not step."""
        if self.error is not None:
            self.log_error(f"{self.modelName}: " + message("step_refused", error=self.error))
            return True
        return False

    # -- experiment and FMU state -------------------------------------------------------------
    def start_experiment(self, start_time):
        """The host announced the start time [s]: the slave's clock ``self.time``.

        From fmi2SetupExperiment (FMI 2.0) or fmi3EnterInitializationMode (FMI 3.0).
        """
        self.time = start_time

    def initial_state_refusal(self, names, x0):
        """Why the initial state ``x0`` (values of the parameters ``names``) is refused, or
        None: every value finite and sum |x_i| < :data:`MAX_STATE`."""
        for name, value in zip(names, x0):
            if not math.isfinite(value):
                return message("initial_not_finite", name=name, value=repr(value))
        if not sum(abs(v) for v in x0) < MAX_STATE:
            return message("initial_out_of_range", x0=str(x0))
        return None

    def _get_fmu_state(self):
        """Variables and internal state (pythonfmu saves registered variables only)."""
        state = {v.name: v.getter() for v in self.vars.values() if v.setter is not None}
        for name in self.internal_state:
            state["_" + name] = getattr(self, name)
        return state

    def _set_fmu_state(self, state):
        by_name = {v.name: v for v in self.vars.values()}
        try:
            for name, value in state.items():
                if name.startswith("_"):
                    setattr(self, name[1:], value)
                else:
                    by_name[name].setter(value)
            self.restored()
        except Exception as err:                # a state from elsewhere: refuse, never raise
            self.refuse(f"restoring the FMU state failed ({failure(err)})")

    def restored(self):
        """Rebuild what is derived from parameters after a state was restored."""

    def used_units(self):
        """Sorted names of the units the registered variables use."""
        return sorted({v.unit for v in self.vars.values() if getattr(v, "unit", None)})

    def _check_unit(self, name, unit):
        if unit is not None:
            try:
                base_units(unit)
            except ValueError as err:
                raise ValueError(f"{err} (the unit of {name})") from None


class AdaptiveLawState:
    """The FMU state of a controller slave whose law lives in ``self._law`` (built by
    ``self._build()``) with the estimate ``theta_hat``: saved with the variables, and the
    law rebuilt with the saved estimate when a state is restored. Mixed in before
    :class:`SlaveLogic`'s binding."""

    internal_state = ("theta_hat", "time", "initialized", "error")

    @property
    def theta_hat(self):
        return self._law.theta_hat if self._law is not None else float(self.theta_hat_0)

    @theta_hat.setter
    def theta_hat(self, value):
        self._theta_hat_restored = value

    @property
    def initialized(self):
        return self._law is not None

    @initialized.setter
    def initialized(self, value):
        self._initialized_restored = bool(value)

    def restored(self):
        self._law = None
        if self._initialized_restored and self.error is None:
            self._law = self._build()
            self._law.theta_hat = float(self._theta_hat_restored)
        self._out = None

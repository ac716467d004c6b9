"""Helpers shared by the pythonfmu slaves: variables with units, unit definitions.

Runs inside the FMUs (standard library and pythonfmu only).
"""
import math
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer
from pythonfmu import Real as _Real
from pythonfmu.enums import Fmi2Status

#: SI base-unit exponents of every unit used by the FMUs (FMI 2.0 UnitDefinitions).
UNITS = {
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "1/s": {"s": -1},
    "s": {"s": 1},
    "kg": {"kg": 1},
    "m": {"m": 1},
    "m/s2": {"m": 1, "s": -2},
    "kg.m": {"kg": 1, "m": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "kg.m2/s": {"kg": 1, "m": 2, "s": -1},
    "1/(kg.m2)": {"kg": -1, "m": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "J/rad2": {"kg": 1, "m": 2, "s": -2, "rad": -2},
    "N.m.s": {"kg": 1, "m": 2, "s": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "1": {},
}


class Real(_Real):
    """pythonfmu Real with a ``unit`` attribute."""

    def __init__(self, name, unit=None, **kwargs):
        super().__init__(name, **kwargs)
        if unit is not None and unit not in UNITS:
            raise ValueError(f"unit {unit!r} of {name} has no definition")
        self.unit = unit

    def to_xml(self):
        node = super().to_xml()
        if self.unit is not None:
            node.find("Real").set("unit", self.unit)
        return node


class Slave(Fmi2Slave):
    """Fmi2Slave that writes UnitDefinitions and offers one-line variable registration.

    A refused configuration is logged with status error (naming the parameter and the rule)
    and every later step is refused (fmi2Discard). pythonfmu turns a Python exception into
    fmi2Fatal, drops the queued log messages and, after many such exceptions, corrupted the
    interpreter in our property-based tests, so no slave callback raises: they log and
    refuse instead.
    """

    error = None

    # Inputs live in the list ``self.inputs`` and outputs come from one tuple computed by
    # ``self._outputs()`` and cached in ``self._out`` until an input or the state changes;
    # get_real/set_real serve whole blocks of them without a Python call per variable.
    _out = None
    #: False when the outputs do not depend on the inputs (no direct feedthrough).
    outputs_follow_inputs = True

    def real_inputs(self, spec):
        """Register Real inputs ``[(name, unit, description)]``, stored in ``self.inputs``."""
        self.inputs = [0.0] * len(spec)
        self._input_index = {}
        for i, (name, unit, text) in enumerate(spec):
            self.register_variable(Real(name, unit=unit, causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous,
                                        description=text, getter=lambda i=i: self.inputs[i],
                                        setter=lambda v, i=i: self._set_input(i, v)))
            self._input_index[self.vars[len(self.vars) - 1].value_reference] = i

    def real_outputs(self, spec):
        """Register Real outputs ``[(name, unit, description)]``, served from ``_outputs()``."""
        self._output_index = {}
        for i, (name, unit, text) in enumerate(spec):
            self.register_variable(Real(name, unit=unit, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous,
                                        initial=Fmi2Initial.exact, description=text,
                                        getter=lambda i=i: self._outputs()[i]))
            self._output_index[self.vars[len(self.vars) - 1].value_reference] = i

    def _set_input(self, i, value):
        self.inputs[i] = value
        if self.outputs_follow_inputs:
            self._out = None

    def get_real(self, vrs):
        index = self._output_index
        try:
            positions = [index[vr] for vr in vrs]
        except KeyError:
            return super().get_real(vrs)        # parameters, inputs; TypeError if not Real
        out = self._outputs()
        return [out[j] for j in positions]

    def set_real(self, vrs, values):
        index, inputs = self._input_index, self.inputs
        try:
            positions = [index[vr] for vr in vrs]
        except KeyError:
            positions = None
        if positions is None:                   # parameters: outputs may depend on them
            super().set_real(vrs, values)
        else:
            for j, value in zip(positions, values):
                inputs[j] = value
            if not math.isfinite(sum(values)):
                self._log_bad_inputs()
            if not self.outputs_follow_inputs:
                return
        self._out = None

    def _log_bad_inputs(self):
        names = [v.name for v in self.vars.values() if v.causality == Fmi2Causality.input]
        bad = [f"{n} = {x!r}" for n, x in zip(names, self.inputs) if not math.isfinite(x)]
        self.log(f"{self.modelName}: input {', '.join(bad) or '(sum)'} is not finite: "
                 "the next step is refused",
                 Fmi2Status.error)

    def set_integer(self, vrs, values):
        super().set_integer(vrs, values)
        self._out = None

    def set_boolean(self, vrs, values):
        super().set_boolean(vrs, values)
        self._out = None

    def refuse(self, message):
        """Log ``message`` with status error and refuse all further steps."""
        self.error = message
        self.log(f"{self.modelName}: {message}", Fmi2Status.error)

    #: Attribute names of the internal state saved by fmi2GetFMUstate besides the variables.
    internal_state = ()

    def _get_fmu_state(self):
        """Variables and internal state (pythonfmu saves registered variables only)."""
        state = {v.name: v.getter() for v in self.vars.values() if v.setter is not None}
        for name in self.internal_state:
            state["_" + name] = getattr(self, name)
        return state

    def _set_fmu_state(self, state):
        by_name = {v.name: v for v in self.vars.values()}
        for name, value in state.items():
            if name.startswith("_"):
                setattr(self, name[1:], value)
            else:
                by_name[name].setter(value)
        self.restored()

    def restored(self):
        """Rebuild what is derived from parameters after a state was restored."""

    def step_refused(self):
        """True (after logging why) when the instance must not step."""
        if self.error is not None:
            self.log(f"{self.modelName}: step refused: {self.error}", Fmi2Status.error)
            return True
        return False

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        used = sorted({v.unit for v in self.vars.values() if getattr(v, "unit", None)})
        if used:
            defs = Element("UnitDefinitions")
            for name in used:
                unit = SubElement(defs, "Unit", name=name)
                SubElement(unit, "BaseUnit", {k: str(e) for k, e in UNITS[name].items()})
            children = list(root)
            index = next(i for i, c in enumerate(children) if c.tag == "CoSimulation") + 1
            root.insert(index, defs)
        # output dependencies: on the inputs (direct feedthrough) or on none of them
        inputs = [str(i + 1) for i, v in enumerate(self.vars.values())
                  if v.causality == Fmi2Causality.input]
        deps = " ".join(inputs) if self.outputs_follow_inputs else ""
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", deps)
        return root

    def parameter(self, name, unit, description, kind=Real, **kwargs):
        """Register a fixed parameter stored in the attribute of the same name."""
        extra = {"unit": unit} if kind is Real else {}
        self.register_variable(kind(name, causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed,
                                    initial=Fmi2Initial.exact, description=description,
                                    **extra, **kwargs))


__all__ = ["Boolean", "Integer", "Real", "Slave"]

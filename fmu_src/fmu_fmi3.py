"""FMI 3.0 binding of the slaves: :class:`fmu_common.SlaveLogic` on pythonfmu3's Fmi3Slave.

Runs inside the FMI 3.0 FMUs (standard library and pythonfmu3 only). Adds what FMI 3.0
needs beyond pythonfmu3: the independent variable ``time``, UnitDefinitions for the units
the variables use, output dependencies (value references) in ModelStructure, and the
model metadata given as class attributes.

The class is called ``Fmi3Slave`` like pythonfmu3's own: pythonfmu3's loader finds the
slave class of an FMU by looking for ``Fmi3Slave`` in its ``class`` line.
"""
import math
from ctypes import c_uint64

from pythonfmu3 import (Boolean, DefaultExperiment, Enumeration, Fmi3Causality, Fmi3Initial,
                        Fmi3Slave as _Base, Fmi3Status, Fmi3Variability, Float64, Int32, Int64,
                        String, UInt64, Unit)

from fmu_common import METADATA, SlaveLogic
from fmu_exit import finalize_at_exit
from fmu_guards import checked_get, checked_set
from fmu_units import base_units

_KINDS = {"real": Float64, "integer": Int32, "boolean": Boolean}


class Fmi3Slave(SlaveLogic, _Base):
    """A pythonfmu3 FMI 3.0 slave with the project's shared slave logic."""

    _ERROR = Fmi3Status.error
    _KINDS = _KINDS
    _ENUMS = (Fmi3Causality, Fmi3Variability, Fmi3Initial)
    _DefaultExperiment = DefaultExperiment
    time = 0.0

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for attr in METADATA:                  # pythonfmu3 resets them on the instance
            if getattr(type(self), attr, None) is not None:
                setattr(self, attr, getattr(type(self), attr))
        finalize_at_exit(self.resources)           # pythonfmu3's use after free at exit
        self.default_experiment = self._default_experiment()
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous, unit="s",
                                       description="simulation time",
                                       getter=lambda: self.time, setter=None))

    get_float64 = SlaveLogic._get_reals
    set_float64 = SlaveLogic._set_reals
    # A wrong-type access or an unknown value reference: status error (logged), not the
    # fatal status of pythonfmu3's TypeError (fmu_common.checked_get and checked_set).
    _get_other_reals = checked_get("fmi3GetFloat64", Float64, math.nan, _Base.get_float64)
    _set_other_reals = checked_set("fmi3SetFloat64", Float64, _Base.set_float64)
    get_int32 = checked_get("fmi3GetInt32", Int32, 0, _Base.get_int32)
    set_int32 = checked_set("fmi3SetInt32", Int32, _Base.set_int32)
    get_int64 = checked_get("fmi3GetInt64", (Int64, Enumeration), 0, _Base.get_int64)
    set_int64 = checked_set("fmi3SetInt64", (Int64, Enumeration), _Base.set_int64)
    get_uint64 = checked_get("fmi3GetUInt64", UInt64, c_uint64(0), _Base.get_uint64)
    set_uint64 = checked_set("fmi3SetUInt64", UInt64, _Base.set_uint64)
    get_boolean = checked_get("fmi3GetBoolean", Boolean, False, _Base.get_boolean)
    set_boolean = checked_set("fmi3SetBoolean", Boolean, _Base.set_boolean)
    get_string = checked_get("fmi3GetString", String, "", _Base.get_string)
    set_string = checked_set("fmi3SetString", String, _Base.set_string)

    def setup_experiment(self, start_time):
        self.start_experiment(start_time)

    def to_xml(self, model_options=dict()):
        self.register_units([Unit(name, **base_units(name)) for name in self.used_units()])
        root = super().to_xml(model_options)
        # output dependencies: on the inputs (direct feedthrough) or on none of them
        inputs = [str(v.value_reference) for v in self.vars.values()
                  if v.causality == Fmi3Causality.input]
        deps = " ".join(inputs) if self.outputs_follow_inputs else ""
        structure = root.find("ModelStructure")
        for output in structure.iter("Output"):
            output.set("dependencies", deps)
        return root

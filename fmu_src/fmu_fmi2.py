"""FMI 2.0 binding of the slaves: :class:`fmu_common.SlaveLogic` on pythonfmu's Fmi2Slave.

Runs inside the FMI 2.0 FMUs (standard library and pythonfmu only). Adds what FMI 2.0
needs beyond pythonfmu: a ``unit`` on Real variables with UnitDefinitions, output
dependencies (1-based variable indices) in ModelStructure, and a guard against a reference
counting bug of pythonfmu 0.7.0 (:func:`_hold_module_namespace`).
"""
import math
import sys
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import (Boolean, DefaultExperiment, Fmi2Causality, Fmi2Initial, Fmi2Slave as _Base,
                       Fmi2Variability, Integer, Real as _Real, String)
from pythonfmu.enums import Fmi2Status

from fmu_common import SlaveLogic
from fmu_exit import finalize_at_exit
from fmu_guards import checked_get, checked_set
from fmu_units import base_units

#: References given back to the slave modules' namespaces (see _hold_module_namespace).
_NAMESPACE_REFS = []
_NAMESPACE_FLOOR = {}


def _hold_module_namespace(cls):
    """Keep the reference count of the namespace of ``cls``'s module from falling.

    pythonfmu 0.7.0's fmi2Instantiate drops one reference to the slave module's __dict__
    that it never took, before it creates the instance (measured: sys.getrefcount of the
    namespace falls by one per instantiation). The cause is a latent pythonfmu bug in
    ``findClass`` (PySlaveInstance.cpp): it gets the namespace with ``PyModule_GetDict``,
    a borrowed reference, and ends with ``Py_DECREF(pGlobals)`` (and again on its compile
    error path). pythonfmu3 0.3.4 finds the class by a regular expression over the file
    and does not have it. With few functions in the module the
    namespace is freed after a couple of instantiations and its memory reused: the next
    one fails with "module has no attribute ..." or the process crashes (PythonFMU issue
    #228). Called when the slave class is defined and by every instance, this tops the
    count up to what it was at definition plus one spare, so the list grows by the number
    of references lost and no more.
    """
    module = sys.modules.get(cls.__module__)
    if module is None:
        return
    namespace = module.__dict__
    floor = _NAMESPACE_FLOOR.setdefault(cls.__module__, sys.getrefcount(namespace) + 1)
    while sys.getrefcount(namespace) < floor:
        _NAMESPACE_REFS.append(namespace)


class Real(_Real):
    """pythonfmu Real with a ``unit`` attribute."""

    def __init__(self, name, unit=None, **kwargs):
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self):
        node = super().to_xml()
        if self.unit is not None:
            node.find("Real").set("unit", self.unit)
        return node


_KINDS = {"real": Real, "integer": Integer, "boolean": Boolean}


class Fmi2Slave(SlaveLogic, _Base):
    """A pythonfmu FMI 2.0 slave with the project's shared slave logic."""

    _ERROR = Fmi2Status.error
    _KINDS = _KINDS
    _ENUMS = (Fmi2Causality, Fmi2Variability, Fmi2Initial)
    _DefaultExperiment = DefaultExperiment

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        _hold_module_namespace(cls)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        _hold_module_namespace(type(self))
        finalize_at_exit(self.resources)           # pythonfmu's use after free at exit
        self.default_experiment = self._default_experiment()

    get_real = SlaveLogic._get_reals
    set_real = SlaveLogic._set_reals
    # A wrong-type access or an unknown value reference: status error (logged), not the
    # fatal status of pythonfmu's TypeError (fmu_common.checked_get and checked_set).
    _get_other_reals = checked_get("fmi2GetReal", _Real, math.nan, _Base.get_real)
    _set_other_reals = checked_set("fmi2SetReal", _Real, _Base.set_real)
    get_integer = checked_get("fmi2GetInteger", Integer, 0, _Base.get_integer)
    set_integer = checked_set("fmi2SetInteger", Integer, _Base.set_integer)
    get_boolean = checked_get("fmi2GetBoolean", Boolean, False, _Base.get_boolean)
    set_boolean = checked_set("fmi2SetBoolean", Boolean, _Base.set_boolean)
    get_string = checked_get("fmi2GetString", String, "", _Base.get_string)
    set_string = checked_set("fmi2SetString", String, _Base.set_string)

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_experiment(start_time)

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        used = self.used_units()
        if used:
            defs = Element("UnitDefinitions")
            for name in used:
                unit = SubElement(defs, "Unit", name=name)
                SubElement(unit, "BaseUnit", {k: str(e) for k, e in base_units(name).items()})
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

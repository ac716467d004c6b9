"""One FMU instance through fmpy's low-level API, for tests that drive FMI calls by hand."""
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.simulation import apply_start_values

from cosim.master import release

_EXTRACTED = {}


def open_fmu(path, name="probe", parameters=None, initialize=True):
    """``(fmu, vr)``: an instantiated FMU2Slave with ``parameters`` applied by name (fmpy's
    apply_start_values) and, if ``initialize``, initialisation done. ``vr`` maps names to
    value references. Free it with :func:`cosim.master.release`."""
    path = str(path)
    if path not in _EXTRACTED:
        _EXTRACTED[path] = (read_model_description(path), extract(path))
    md, unzipdir = _EXTRACTED[path]
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    if initialize:
        fmu.setupExperiment(startTime=0.0)
        apply_start_values(fmu, md, dict(parameters or {}))
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
    return fmu, vr


__all__ = ["open_fmu", "release"]

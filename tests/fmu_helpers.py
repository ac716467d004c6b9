"""One FMU instance through fmpy's low-level API, for tests that drive FMI calls by hand."""
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.simulation import apply_start_values

from cosim.core.loading import counted, load_fmu, release


class Fmi3AsFmi2:
    """An fmpy FMU3Slave answering to the FMI 2.0 method names the tests use.

    getReal/setReal are fmi3GetFloat64/SetFloat64, setInteger is fmi3SetInt32, the FMU-state
    functions take their FMI 3.0 names, and setupExperiment only records the start time that
    fmi3EnterInitializationMode takes. Everything else goes to the FMU3Slave.
    """

    def __init__(self, fmu):
        self._fmu = fmu
        self._start = 0.0

    def __getattr__(self, name):
        return getattr(self._fmu, name)

    def getReal(self, vrs):
        return self._fmu.getFloat64(vrs)

    def setReal(self, vrs, values):
        self._fmu.setFloat64(vrs, values)

    def setInteger(self, vrs, values):
        self._fmu.setInt32(vrs, values)

    def setupExperiment(self, startTime=0.0, stopTime=None):
        self._start = startTime

    def enterInitializationMode(self):
        self._fmu.enterInitializationMode(startTime=self._start)

    def getFMUstate(self):
        return self._fmu.getFMUState()

    def setFMUstate(self, state):
        self._fmu.setFMUState(state)

    def serializeFMUstate(self, state):
        return self._fmu.serializeFMUState(state)

    def deSerializeFMUstate(self, blob):
        return self._fmu.deserializeFMUState(blob)


def step_pair(plant, pv, ctrl, cv, signals, k, t0, h=1e-3):
    """``k`` Gauss-Seidel steps of ``h`` [s] from ``t0`` of a plant and controller opened with
    :func:`open_fmu` (``pv``, ``cv`` their value references), wired by ``signals`` (the
    plant's outputs the controller reads, by the same names) and ``u``; returns per step the
    signals after it and the controller's ``(u, theta_hat)`` before it."""
    rows = []
    for i in range(k):
        t = t0 + i * h
        ctrl.setReal([cv[n] for n in signals], plant.getReal([pv[n] for n in signals]))
        u = ctrl.getReal([cv["u"], cv["theta_hat"]])
        plant.setReal([pv["u"]], [u[0]])
        plant.doStep(t, h)
        ctrl.doStep(t, h)
        rows.append(tuple(plant.getReal([pv[n] for n in signals])) + tuple(u))
    return rows


def open_fmu(path, name="probe", parameters=None, initialize=True):
    """``(fmu, vr)``: an instantiated FMU with ``parameters`` applied by name (fmpy's
    apply_start_values) and, if ``initialize``, initialisation done. ``vr`` maps names to
    value references. An FMI 3.0 FMU comes wrapped in :class:`Fmi3AsFmi2`. Free it with
    :func:`cosim.core.loading.release`. The FMU is unpacked where the master unpacks it
    (:func:`cosim.core.loading.load_fmu`)."""
    md, unzipdir = load_fmu(path)
    kwargs = dict(guid=md.guid, unzipDirectory=unzipdir,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    if md.fmiVersion.startswith("3"):
        raw = FMU3Slave(**kwargs)
        raw.instantiate()
        fmu = Fmi3AsFmi2(raw)
    else:
        fmu = FMU2Slave(**kwargs)
        fmu.instantiate()
    counted(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    if initialize:
        fmu.setupExperiment(startTime=0.0)
        apply_start_values(fmu, md, dict(parameters or {}))
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
    return fmu, vr


__all__ = ["open_fmu", "release"]

"""The FMI 2.0 and FMI 3.0 bindings of one instantiated FMU: the same three calls for both.

A :class:`Component` offers ``get(instance, vrs, n, address)``, ``set(instance, vrs, n,
buffer)`` and ``step(instance, t, h, noSetFMUStatePriorToCurrentPoint)`` over its version's
functions (fmi2GetReal/fmi3GetFloat64, fmi2SetReal/fmi3SetFloat64, fmi2DoStep/fmi3DoStep);
each returns the FMI status. For FMI 2.0 they are the raw ctypes functions. ``get`` writes
the outputs to a memory address (the recorder's row), so no value passes through Python.
"""
from ctypes import (
    CFUNCTYPE,
    POINTER,
    byref,
    c_bool,
    c_double,
    c_int,
    c_size_t,
    c_uint,
    c_void_p,
    cast,
)

from cosim.core.fmi import value_type
from cosim.core.loading import (
    OK_OR_WARNING,
    MasterError,
    instantiate,
    is_pythonfmu,
    load_fmu,
    release,
)

_GET_REAL_AT = CFUNCTYPE(c_int, c_void_p, POINTER(c_uint), c_size_t, c_void_p)
_GET_FLOAT64_AT = CFUNCTYPE(c_int, c_void_p, POINTER(c_uint), c_size_t, c_void_p, c_size_t)


class TerminateRequested(MasterError):
    """An FMI 3.0 FMU set terminateSimulation in fmi3DoStep: the run ends as "stopped"."""


class Component:
    """One instantiated FMU (FMI 2.0 or 3.0): its variables, Real outputs and FMI calls.

    Parameters
    ----------
    name : str
        The component's name in the co-simulation (the FMU's instance name).
    path : str or Path
        The FMU file.
    """

    def __init__(self, name, path):
        self.name = name
        self.md, unzipdir = load_fmu(path)
        self.fmi = 3 if self.md.fmiVersion.startswith("3") else 2
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.outputs = [v for v in self.md.modelVariables
                        if v.causality == "output" and value_type(v) == "Real"]
        self.out_index = {v.name: i for i, v in enumerate(self.outputs)}
        self.nout = len(self.outputs)
        # direct feedthrough unless every output declares dependencies without inputs
        self.feedthrough = any(
            u.dependencies is None or any(d.causality == "input" for d in u.dependencies)
            for u in self.md.outputs)
        self.out_vr = (c_uint * self.nout)(*[v.valueReference for v in self.outputs])
        self.messages = []
        self.fmu, self._keep = instantiate(self.md, unzipdir, name, self.messages)
        if self.fmi == 2:
            self._bind_fmi2()
        else:
            self._bind_fmi3()
        self.instance = self.fmu.component
        # the get, set and step functions' addresses, for the C loop
        self.addresses = [cast(getattr(self.fmu.dll, name), c_void_p).value
                          for name in self.names.values()]
        self.pythonfmu = is_pythonfmu(self.fmu)

    def _bind_fmi2(self):
        # the library's functions as attributes of fmpy's public ``dll`` (the ctypes objects
        # fmpy gave its argtypes; its ``_functions`` is private, absent before fmpy 0.3.26)
        dll = self.fmu.dll
        self.names = {"get": "fmi2GetReal", "set": "fmi2SetReal", "step": "fmi2DoStep"}
        # fmi2GetReal taking the value buffer as an address, for the record buffers
        self.get = _GET_REAL_AT(cast(dll.fmi2GetReal, c_void_p).value)
        self.set = dll.fmi2SetReal
        self.step = dll.fmi2DoStep

    def _bind_fmi3(self):
        dll = self.fmu.dll
        self.names = {"get": "fmi3GetFloat64", "set": "fmi3SetFloat64", "step": "fmi3DoStep"}
        get = _GET_FLOAT64_AT(cast(dll.fmi3GetFloat64, c_void_p).value)
        set_ = dll.fmi3SetFloat64
        do_step = dll.fmi3DoStep
        event, terminate, early, last = c_bool(), c_bool(), c_bool(), c_double()
        flags = (byref(event), byref(terminate), byref(early), byref(last))

        def step(c, t, h, no_set_state_before):
            status = do_step(c, t, h, no_set_state_before, *flags)
            if terminate.value and status <= OK_OR_WARNING:
                raise TerminateRequested(self.terminated(t + h))
            return status

        self.get = lambda c, vr, n, address: get(c, vr, n, address, n)
        self.set = lambda c, vr, n, buffer: set_(c, vr, n, buffer, n)
        self.step = step

    def terminated(self, t):
        """The message of an FMI 3.0 request to end the simulation at ``t`` [s]."""
        return f"{self.name}: the FMU asked to end the simulation at t = {t:.6g} s" \
            f"{self.last_message()}"

    def last_message(self):
        """The FMU's last error message, or an empty string."""
        return f": {self.messages[-1]}" if self.messages else ""

    def fail(self, call, status, where=""):
        """Raise the :class:`MasterError` of FMI call ``call`` ("get", "set", "step")."""
        raise MasterError(f"{self.name}: {self.names[call]}{where} failed with status "
                          f"{status}{self.last_message()}")

    def enter_initialization(self, start, stop):
        """setupExperiment and enterInitializationMode (FMI 3.0: one call)."""
        if self.fmi == 2:
            self.fmu.setupExperiment(startTime=start, stopTime=stop)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=start, stopTime=stop)

    def advance(self, t, h):
        """doStep from ``t`` to ``t + h`` [s]."""
        status = self.step(self.instance, t, h, 1)
        if status > OK_OR_WARNING:
            self.fail("step", status, f" at t = {t:.6g} s")

    def reset(self):
        """fmi2Reset/fmi3Reset: back to the state after instantiation, for the next run."""
        try:
            self.fmu.terminate()
            self.fmu.reset()
        except Exception:
            raise MasterError(f"{self.name}: reset failed{self.last_message()}") from None
        self.messages.clear()

    def c_data(self, rec, stride):
        """This component as :class:`cosim.core.native_loop.Program` wants it, its outputs
        recorded from address ``rec`` on, ``stride`` values per row."""
        get, set_, step = self.addresses
        return {"instance": self.instance, "fmi": self.fmi, "get": get, "set": set_,
                "step": step, "out_vr": self.out_vr, "nout": self.nout, "rec": rec,
                "stride": stride, "feedthrough": self.feedthrough}

    def free(self):
        """fmi2Terminate/fmi3Terminate and :func:`cosim.core.loading.release`."""
        try:
            self.fmu.terminate()
        except Exception:
            pass
        release(self.fmu)


def free_all(comps):
    """Free every component of ``{name: component}``."""
    for c in comps.values():
        c.free()

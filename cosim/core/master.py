"""A fixed-step co-simulation master for FMI 2.0 and FMI 3.0 co-simulation FMUs, on fmpy.

Components are connected by variable name (``"plant.q1" -> "controller.q1"``). At every
communication point ``t_k``:

* Gauss-Seidel (default): connections are resolved in the order given; each reads its source
  output *now*, so a direct-feedthrough controller placed after the plant's outputs gives an
  exact zero-order-hold controller with no delay (docs/design.md section 7).
* Jacobi: every source output is read first, then all inputs are set, so a direct-feedthrough
  output lags one step.

Then every component steps from ``t_k`` to ``t_k + h``. Every output of every component is
recorded at ``t_0 .. t_N``. fmpy loads, instantiates and configures the FMUs
(``read_model_description``, ``extract``, ``FMU2Slave`` or ``FMU3Slave``,
``apply_start_values``); the step loop calls the FMI functions with preallocated buffers,
in C (:mod:`cosim.core.native_loop`, no Python per step) for FMUs that need no Python and
through fmpy's ctypes bindings in Python otherwise. FMI 2.0 and FMI 3.0 components can be mixed in one system: each
component offers the same three calls (get outputs, set inputs, step) over its version's
functions (fmi2GetReal/fmi3GetFloat64, fmi2SetReal/fmi3SetFloat64, fmi2DoStep/fmi3DoStep).
"""
import atexit
import math
import os
import shutil
import tempfile
import time
import warnings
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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pythonfmu.builder  # noqa: F401  the installed packages win over copies inside FMUs

try:
    import pythonfmu3.builder  # noqa: F401
except ImportError:            # optional: FMI 3.0 FMUs then use the copy they carry
    pass
from fmpy import extract
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Slave
from fmpy.simulation import apply_start_values

from cosim.core import native_loop
from cosim.core.fmi import model_description, value_type

GAUSS_SEIDEL, JACOBI = "gauss-seidel", "jacobi"
#: Step loops: the C loop (:mod:`cosim.core.native_loop`), the Python loop, or (``auto``) the
#: C loop where no component is a pythonfmu FMU and the C loop compiles here. Both make the
#: same FMI calls and give the same results bit for bit.
C_LOOP, PYTHON_LOOP, AUTO = "c", "python", "auto"
_OK_OR_WARNING = 1


class MasterError(RuntimeError):
    """A co-simulation that cannot run or that an FMU stopped; the message says why."""


class _TerminateRequested(MasterError):
    """An FMI 3.0 FMU set terminateSimulation in fmi3DoStep: the run ends as "stopped"."""


@dataclass
class RunResult:
    """Recorded outputs: ``outputs[component]`` is a structured array with a ``time`` field;
    ``table`` is all of them in one array (``merged``)."""

    outputs: dict
    status: str = "ok"
    message: str = ""
    steps: int = 0
    table: np.ndarray = None

    def merged(self):
        """One structured array with ``time`` and all outputs (clashing names get a prefix):
        the master's record itself, a view (no copy)."""
        return self.table


def _merged_labels(names):
    """``["time", ...]``: the outputs' labels in a merged table, component by component
    (``names = {component: output names}``); a name two components share gets the
    component as a prefix."""
    seen = {}
    for outputs in names.values():
        for name in outputs:
            seen[name] = seen.get(name, 0) + 1
    return ["time"] + [name if seen[name] == 1 else f"{comp}.{name}"
                       for comp, outputs in names.items() for name in outputs]


_UNZIPPED = {}


def load_fmu(path):
    """``(model_description, unzip_dir)`` of an FMU file, extracted once per file version.

    The archive is unpacked next to the FMU (``.NAME.<mtime>/``), not in a temporary
    directory, so a long run never loses its binaries to a temp-directory cleaner and later
    processes reuse the extraction.
    """
    path = Path(path).resolve()
    if not path.is_file():
        raise MasterError(f"FMU file not found: {path}")
    stamp = path.stat().st_mtime_ns
    key = (str(path), stamp)
    if key not in _UNZIPPED:
        target = path.parent / f".{path.stem}.{stamp}"
        try:
            md = model_description(path)
            if not (target / "modelDescription.xml").is_file():
                tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.stem}.tmp"))
                extract(str(path), unzipdir=str(tmp))
                try:
                    tmp.rename(target)
                except OSError:              # another process got there first
                    shutil.rmtree(tmp, ignore_errors=True)
                for old in path.parent.glob(f".{path.stem}.[0-9]*"):
                    if old != target:
                        shutil.rmtree(old, ignore_errors=True)
        except MasterError:
            raise
        except Exception as err:  # fmpy raises several types for a corrupt archive
            raise MasterError(f"cannot read FMU {path}: {err}") from None
        if md.coSimulation is None:
            raise MasterError(f"FMU {path} does not support co-simulation")
        _UNZIPPED[key] = (md, str(target))
    return _UNZIPPED[key]


def release(fmu):
    """Free an fmpy FMU instance but keep its shared library loaded.

    fmpy's ``freeInstance`` also unloads the library (dlclose). A pythonfmu FMU lives inside
    this interpreter, and objects it created can still be collected after the unload, which
    crashes the process (seen in the property-based tests); keeping the library mapped is safe.
    """
    free_instance = getattr(fmu, "fmi3FreeInstance", None) or fmu.fmi2FreeInstance
    try:
        free_instance(fmu.component)
    except Exception:
        pass
    _KEEP_LOADED.append(fmu.dll)
    _pythonfmu_released(fmu.dll)


_KEEP_LOADED = []

# pythonfmu's export library (pythonfmu 0.6.4 to 0.7.0, pythonfmu3 0.3.4; the binary of every
# pythonfmu FMU) resets a file-level std::shared_ptr from an __attribute__((destructor)) that
# runs at exit after the C++ runtime destroyed the static: a use after free that valgrind
# shows on every run and that glibc turns into an abort at exit now and then ("corrupted
# double-linked list", exit 134). Its exported finalizePythonInterpreter() empties the static
# while the process runs, after which both exit-time steps touch nothing: the master calls it
# after the last instance of a binary it created is freed, and at exit for every pythonfmu
# binary it loaded (our FMUs' slaves also do the latter: fmu_common.finalize_at_exit).
_PYTHONFMU_LIVE = {}        # handle of a pythonfmu binary -> [live instances, its finalizer]


def _finalizer(dll):
    """The ``finalizePythonInterpreter`` of a loaded FMU binary, or None (not pythonfmu)."""
    try:
        finalize = dll.finalizePythonInterpreter
    except AttributeError:
        return None
    finalize.restype, finalize.argtypes = None, []
    return finalize


def _pythonfmu_entry(dll):
    """``[live instances, finalizer]`` of a pythonfmu binary (its exit handler registered
    when first seen), or None for another binary."""
    handle = getattr(dll, "_handle", None)
    if handle not in _PYTHONFMU_LIVE:
        finalize = _finalizer(dll)
        _PYTHONFMU_LIVE[handle] = None if finalize is None else [0, finalize]
        if finalize is not None:
            atexit.register(finalize)
    return _PYTHONFMU_LIVE[handle]


def _pythonfmu_instantiated(dll):
    entry = _pythonfmu_entry(dll)
    if entry is not None:
        entry[0] += 1


def _pythonfmu_released(dll):
    """After fmi2FreeInstance/fmi3FreeInstance: the last instance of a pythonfmu binary (or
    one the master did not count, from fmpy directly) empties the binary's static now."""
    entry = _pythonfmu_entry(dll)
    if entry is not None:
        entry[0] = max(0, entry[0] - 1)
        if entry[0] == 0:
            entry[1]()


class _Component:
    """One instantiated FMU (FMI 2.0 or 3.0) and its three calls at a communication point.

    ``get(instance, vrs, n, address)``, ``set(instance, vrs, n, buffer)`` and
    ``step(instance, t, h, noSetFMUStatePriorToCurrentPoint)`` are the same calls for both
    versions and return the FMI status; for FMI 2.0 they are the raw ctypes functions. The
    outputs are read straight into the recorder's row of the current point (:meth:`begin`),
    once until an input of a direct-feedthrough FMU changes.
    """

    def __init__(self, name, path, logger=None):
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
        # the record table, its address, row width and this component's first column (set by
        # the _Recorder); the offset of the current row's block and its address
        self.rec, self.addr, self.stride, self.offset = None, 0, 0, 0
        self.base, self.at = 0, 0
        self.messages = []
        kwargs = dict(guid=self.md.guid, unzipDirectory=unzipdir,
                      modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        if self.fmi == 2:
            self.fmu = FMU2Slave(**kwargs)
            self._callbacks = fmi2CallbackFunctions()
            self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
            self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
            self._bind_fmi2()
        else:
            self.fmu = FMU3Slave(**kwargs)
            self.fmu.instantiate(loggingOn=True, logMessage=self._log3)
            self._bind_fmi3()
        self._c = self.fmu.component
        # the get, set and step functions' addresses, for the C loop
        self.addresses = [cast(getattr(self.fmu.dll, name), c_void_p).value
                          for name in self.names.values()]
        self.pythonfmu = _pythonfmu_entry(self.fmu.dll) is not None
        _pythonfmu_instantiated(self.fmu.dll)
        self.fresh = False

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
            if terminate.value and status <= _OK_OR_WARNING:
                raise _TerminateRequested(self.terminated(t + h))
            return status

        self.get = lambda c, vr, n, address: get(c, vr, n, address, n)
        self.set = lambda c, vr, n, buffer: set_(c, vr, n, buffer, n)
        self.step = step

    def _log(self, env, instance, status, category, message):
        if status > _OK_OR_WARNING:
            self.messages.append(message.decode("utf-8", "replace"))

    def _log3(self, env, status, category, message):
        self._log(env, None, status, category, message)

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

    # -- one communication point -------------------------------------------------------------
    def begin(self, k):
        """Communication point ``k``: outputs go to row ``k`` of the record, unread."""
        self.base = base = k * self.stride + self.offset
        self.at = self.addr + 8 * base
        self.fresh = False

    def read(self):
        """Read every Real output into the current record row (once until an input of a
        direct-feedthrough FMU changes)."""
        if not self.fresh:
            status = self.get(self._c, self.out_vr, self.nout, self.at)
            if status > _OK_OR_WARNING:
                self.fail("get", status)
            self.fresh = True

    def advance(self, t, h):
        """doStep from ``t`` to ``t + h`` [s]."""
        status = self.step(self._c, t, h, 1)
        if status > _OK_OR_WARNING:
            self.fail("step", status, f" at t = {t:.6g} s")

    def reset(self):
        """fmi2Reset/fmi3Reset: back to the state after instantiation, for the next run."""
        try:
            self.fmu.terminate()
            self.fmu.reset()
        except Exception:
            raise MasterError(f"{self.name}: reset failed{self.last_message()}") from None
        self.messages.clear()
        self.fresh = False

    def c_data(self):
        """This component as :class:`cosim.core.native_loop.Program` wants it."""
        get, set_, step = self.addresses
        return {"instance": self._c, "fmi": self.fmi, "get": get, "set": set_, "step": step,
                "out_vr": self.out_vr, "nout": self.nout,
                "rec": self.addr + 8 * self.offset, "stride": self.stride,
                "feedthrough": self.feedthrough}

    def free(self):
        try:
            self.fmu.terminate()
        except Exception:
            pass
        release(self.fmu)


_GET_REAL_AT = CFUNCTYPE(c_int, c_void_p, POINTER(c_uint), c_size_t, c_void_p)
_GET_FLOAT64_AT = CFUNCTYPE(c_int, c_void_p, POINTER(c_uint), c_size_t, c_void_p, c_size_t)


class _Link:
    """All connections into one destination component, set with one fmi2SetReal/fmi3SetFloat64.

    :meth:`gather` copies the sources' current outputs (read if needed) into the input
    buffer, :meth:`apply` sets it; initialisation and every step use these two.
    """

    def __init__(self, dst, sources, dst_vrs):
        self.dst = dst
        groups = {}
        for i, (src, j) in enumerate(sources):       # [(component, output index)]
            groups.setdefault(src, []).append((i, j))
        self.groups = list(groups.items())
        self.n = len(dst_vrs)
        self.vr = (c_uint * self.n)(*dst_vrs)
        self.buf = (c_double * self.n)()

    def gather(self):
        buf = self.buf
        for src, pairs in self.groups:
            src.read()
            rec, base = src.rec, src.base
            for i, j in pairs:
                buf[i] = rec[base + j]

    def apply(self):
        dst = self.dst
        status = dst.set(dst._c, self.vr, self.n, self.buf)
        if status > _OK_OR_WARNING:
            dst.fail("set", status)
        if dst.feedthrough:
            dst.fresh = False


#: Recording may use at most this share of the machine's physical memory.
MEMORY_SHARE = 0.5


def _physical_memory():
    """Physical memory of this machine [bytes], or None where the OS does not say."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, OSError, ValueError):
        return None


class _Recorder:
    """Every Real output of every component at ``t_0 .. t_N``: one preallocated table with a
    row ``(time, outputs of each component...)`` per point, each component's block of row
    ``k`` written by its get call at point ``k``, the times at the end."""

    def __init__(self, comps, n):
        rows = n + 1
        width = 1 + sum(c.nout for c in comps)
        need = 8 * rows * width
        memory = _physical_memory()
        if memory is not None and need > MEMORY_SHARE * memory:
            raise MasterError(f"recording {rows:.4g} communication points of "
                              f"{width - 1} outputs needs {need / 1e9:.3g} GB of "
                              f"memory, more than half of this machine's {memory / 1e9:.3g} GB: "
                              "shorten the run (stop) or lengthen the step")
        try:   # numpy's empty array: the pages are zeroed by the OS when first written
            self.table = np.empty((rows, width))
        except MemoryError:
            raise MasterError(f"not enough memory to record {rows:.4g} communication "
                              "points: shorten the run (stop) or lengthen the step") from None
        view = (c_double * self.table.size).from_buffer(self.table)   # the Python loop's
        offset = 1
        for c in comps:
            c.rec, c.stride, c.offset = view, width, offset
            c.addr = self.table.ctypes.data
            offset += c.nout
        self.comps, self.width = comps, width

    def result(self, rows, start, step):
        """``(outputs, table)`` of the first ``rows`` rows: ``{component: structured array
        with time}`` and the merged table (:meth:`RunResult.merged`), views of the record."""
        table = self.table[:rows]
        table[:, 0] = start + np.arange(rows) * step
        labels = _merged_labels({c.name: [v.name for v in c.outputs] for c in self.comps})
        merged = table.view([(label, float) for label in labels]).reshape(rows)
        outputs = {}
        for c in self.comps:
            dtype = np.dtype({"names": ["time"] + [v.name for v in c.outputs],
                              "formats": [float] * (c.nout + 1),
                              "offsets": [0] + [8 * (c.offset + j) for j in range(c.nout)],
                              "itemsize": 8 * self.width})
            outputs[c.name] = table.view(dtype).reshape(rows)
        return outputs, merged


def _split(ref):
    comp, _, var = ref.partition(".")
    if not var:
        raise MasterError(f"connection end {ref!r} must be 'component.variable'")
    return comp, var


@dataclass(frozen=True)
class Settle:
    """The settling event of a run (docs/certificates.md): with ``Hd`` and ``theta_hat`` the
    outputs ``hd`` and ``theta_hat`` of ``component``, the run ends at the first recorded
    point where

        W = Hd - hd_min + (theta_hat - theta)^2 / (2 K) < w_level,   Hd - hd_min < s_level
        and   theta_low < theta_hat < theta_high

    (``hd_min`` the lowest Hd [J], ``theta`` the true parameter, ``K`` the adaptation gain,
    the levels in J), at a point no later than ``until`` [s]. The C loop evaluates the same
    expressions in the same order."""

    component: str
    hd: str
    theta_hat: str
    hd_min: float
    theta: float
    K: float
    w_level: float
    s_level: float
    theta_low: float = -math.inf
    theta_high: float = math.inf
    until: float = math.inf

    def event(self, hd, theta_hat):
        """W [J] where the event holds at these outputs, else None."""
        s = hd - self.hd_min
        e = theta_hat - self.theta
        w = s + e * e * (0.5 / self.K)
        inside = self.theta_low < theta_hat < self.theta_high
        return w if w < self.w_level and s < self.s_level and inside else None

    def message(self, w, t):
        return (f"settled: W = {w:.6g} J < {self.w_level:.6g} J, Hd - Hd_min < "
                f"{self.s_level:.6g} J at t = {t:.6g} s")


@dataclass
class CoSimulation:
    """A set of FMUs, their connections and parameters.

    Parameters
    ----------
    fmus : dict
        ``{component_name: path_to_fmu}``.
    connections : list of (str, str)
        ``("plant.q1", "controller.q1")`` pairs, source output to destination input, in
        Gauss-Seidel resolution order.
    parameters : dict
        ``{component_name: {variable_name: value}}``, applied by name with fmpy's
        ``apply_start_values`` (the right setter per type); unknown names are an error.
    order : str
        ``"gauss-seidel"`` (default) or ``"jacobi"``.
    initial_exchange : bool
        Resolve the connections once in initialization mode (default), so the first step
        already uses consistent inputs. False keeps the inputs' start values for the first
        step, as fmpy's ``simulate_ssp`` does.
    step_loop : str
        ``"auto"`` (default): the C loop (:mod:`cosim.core.native_loop`) where no component
        is a pythonfmu FMU, else the Python loop; ``"c"`` or ``"python"`` to choose. Both
        make the same FMI calls in the same order: the results are equal bit for bit.
    """

    fmus: dict
    connections: list
    parameters: dict = field(default_factory=dict)
    order: str = GAUSS_SEIDEL
    initial_exchange: bool = True
    step_loop: str = AUTO

    def run(self, stop, step, start=0.0, progress=None, stop_when=None, reuse=False,
            settle_when=None):
        """Co-simulate from ``start`` to ``stop`` [s] with communication step ``step`` [s].

        ``progress(k, n)`` is called about a hundred times. ``stop_when = (component,
        output, limit)`` ends the run early (``status = "stopped"``) once ``|output| > limit``
        or the output is not finite; so does an FMI 3.0 FMU that asks to terminate. An FMU
        error ends the run: the returned result keeps what was computed and has
        ``status = "error"`` and the message.

        ``settle_when``: a :class:`Settle`; the run ends with ``status = "settled"`` at the
        first recorded point (after ``stop_when``'s check) where its event holds.

        ``reuse``: keep the instantiated FMUs of a closed loop that needs no Python (native
        FMUs) in this process and reset them for the next run of the same FMUs and
        connections, instead of instantiating them anew (what sweeps do, run after run).
        """
        n = self._steps(stop, step, start)
        key = (tuple(sorted((k, str(v), _mtime(v)) for k, v in self.fmus.items())),
               tuple(self.connections))
        comps = _POOL.pop(key, None) if reuse else None
        if comps is not None:
            try:
                for c in comps.values():
                    c.reset()
            except MasterError:
                _free(comps)
                comps = None
        keep = False
        try:
            if comps is None:
                comps = {}
                self._instantiate(comps)
            links, recorder = self._prepare(comps, n, start, stop)
            c_loop = self._c_loop(comps)
            keep = reuse and not any(c.pythonfmu for c in comps.values())
            loop = self._loop_c if c_loop else self._loop
            return loop(comps, links, recorder, start, step, n, progress, stop_when,
                        settle_when)
        finally:
            if keep:
                _POOL[key] = comps
            elif comps:
                _free(comps)

    def floor(self, stop, step, start=0.0):
        """Wall time [s] of the bare FMI calls of ``(stop - start) / step`` communication
        steps in C (``lc_floor``: each link's get and set, every component's step; no
        recording, no bookkeeping): the floor the bench sets the step loops against."""
        n = self._steps(stop, step, start)
        comps = {}
        try:
            self._instantiate(comps)
            links, _ = self._prepare(comps, 0, start, stop)    # row 0: the floor's outputs
            program = self._program(list(comps.values()), links)
            t0 = time.perf_counter()
            status = program.floor(start, step, n)
            seconds = time.perf_counter() - t0
        finally:
            _free(comps)
        if status:
            raise MasterError(f"the FMI floor failed with status {status}")
        return seconds

    def _instantiate(self, comps):
        """Instantiate every FMU into ``comps`` (``{name: component}``, filled as they come,
        so that the caller frees those made before a failure)."""
        for name, path in self.fmus.items():
            comps[name] = _Component(name, path)

    def _prepare(self, comps, n, start, stop):
        """``(links, recorder)`` of a run of ``n`` steps, the FMUs initialised."""
        links = self._links(comps)
        recorder = _Recorder(list(comps.values()), n)
        self._initialize(comps, links, start, stop)
        return links, recorder

    @staticmethod
    def _program(clist, links):
        """The C loop's data (:class:`cosim.core.native_loop.Program`) of the components
        and links."""
        index = {id(c): i for i, c in enumerate(clist)}
        return native_loop.Program(
            [c.c_data() for c in clist],
            [{"dst": index[id(ln.dst)], "vr": ln.vr, "buf": ln.buf,
              "sources": [source for _, source in sorted(
                  (i, (index[id(src)], j)) for src, pairs in ln.groups for i, j in pairs)]}
             for ln in links])

    def _steps(self, stop, step, start):
        """The number of communication steps, or the :class:`MasterError` of bad arguments."""
        if self.order not in (GAUSS_SEIDEL, JACOBI):
            raise MasterError(f"unknown master order {self.order!r} "
                              f"(use {GAUSS_SEIDEL} or {JACOBI})")
        if self.step_loop not in (AUTO, C_LOOP, PYTHON_LOOP):
            raise MasterError(f"unknown step loop {self.step_loop!r} "
                              f"(use {AUTO}, {C_LOOP} or {PYTHON_LOOP})")
        if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
            raise MasterError(f"communication step {step!r} must be > 0")
        if not (math.isfinite(stop) and stop >= start + step * (1 - 1e-9)):
            raise MasterError(f"stop time {stop!r} must be at least one step ({step} s) "
                              f"after the start time {start!r}")
        n = int(round((stop - start) / step))
        if abs(start + n * step - stop) > 1e-9 * max(1.0, abs(stop)):
            raise MasterError(f"stop time {stop} is not a whole number of steps of {step} s")
        return n

    def _c_loop(self, comps):
        """Whether this run steps in the C loop (``step_loop`` and the components decide)."""
        if self.step_loop == PYTHON_LOOP:
            return False
        if self.step_loop == AUTO and any(c.pythonfmu for c in comps.values()):
            return False                # pythonfmu FMUs keep the Python loop unless asked
        try:
            native_loop.library()
        except native_loop.NativeLoopUnavailable as err:
            if self.step_loop == C_LOOP:
                raise MasterError(str(err)) from None
            if not _WARNED:
                _WARNED.append(True)
                warnings.warn(f"{err}; the Python step loop runs instead", stacklevel=3)
            return False
        return True

    # -- setup ---------------------------------------------------------------------------
    def _links(self, comps):
        grouped = {}
        for src_ref, dst_ref in self.connections:
            (s, sv), (d, dv) = _split(src_ref), _split(dst_ref)
            for c, v, kind in ((s, sv, "output"), (d, dv, "input")):
                if c not in comps:
                    raise MasterError(f"connection names unknown component {c!r}")
                var = comps[c].vars.get(v)
                if var is None or var.causality != kind:
                    raise MasterError(f"{c}.{v} is not an {kind} of {c}")
            grouped.setdefault(d, []).append((comps[s], comps[s].out_index[sv],
                                              comps[d].vars[dv].valueReference))
        return [_Link(comps[d], [(s, j) for s, j, _ in conns], [vr for _, _, vr in conns])
                for d, conns in grouped.items()]

    def _initialize(self, comps, links, start, stop):
        for name in self.parameters:
            if name not in comps:
                raise MasterError(f"parameters given for unknown component {name!r}")
        for name, c in comps.items():
            values = dict(self.parameters.get(name, {}))
            for var in values:
                v = c.vars.get(var)
                if v is None or v.causality not in ("parameter", "input"):
                    raise MasterError(f"{name} has no parameter {var!r}")
            apply_start_values(c.fmu, c.md, values)
            try:
                c.enter_initialization(start, stop)
            except Exception as err:
                raise MasterError(f"{name}: enterInitializationMode failed: {err}") from None
        if self.initial_exchange:   # consistent initial inputs, resolved in Gauss-Seidel order
            for c in comps.values():
                c.begin(0)
            for link in links:
                link.gather()
                link.apply()
        for name, c in comps.items():
            try:
                c.fmu.exitInitializationMode()
            except Exception:           # fmi2Error: refused if the FMU said why
                raise MasterError(f"{name}: initialization "
                                  + (f"refused{c.last_message()}" if c.messages else
                                     "failed - check its parameters")) from None
            if c.messages:
                raise MasterError(f"{name}: initialization refused{c.last_message()}")
            c.fresh = False

    # -- time loop -------------------------------------------------------------------------
    @staticmethod
    def _watch(comps, stop_when):
        """``(component, output index, limit)`` of ``stop_when``, or None."""
        if stop_when is None:
            return None
        w_comp, w_var, w_limit = stop_when
        if w_comp not in comps or w_var not in comps[w_comp].out_index:
            raise MasterError(f"stop condition names unknown output {w_comp}.{w_var}")
        return comps[w_comp], comps[w_comp].out_index[w_var], float(w_limit)

    @staticmethod
    def _exceeded(watch, value, t):
        """The message of the stop condition ``watch`` met by ``value`` at ``t`` [s]."""
        w, j, limit = watch
        return (f"{w.name}.{w.outputs[j].name} = {value:.6g} exceeded {limit:.6g} at "
                f"t = {t:.6g} s")

    @staticmethod
    def _result(recorder, recorded, start, step, n, progress, status, message):
        """The :class:`RunResult` of ``recorded`` complete rows (and the last progress)."""
        if progress is not None:
            progress(n, n)
        outputs, table = recorder.result(recorded, start, step)
        return RunResult(outputs=outputs, status=status, message=message,
                         steps=max(recorded - 1, 0), table=table)

    @staticmethod
    def _settle(comps, settle):
        """``(component, Hd index, theta_hat index, settle)`` of a :class:`Settle`, or None."""
        if settle is None:
            return None
        c = comps.get(settle.component)
        for var in (settle.hd, settle.theta_hat):
            if c is None or var not in c.out_index:
                raise MasterError(f"settling event names unknown output "
                                  f"{settle.component}.{var}")
        return c, c.out_index[settle.hd], c.out_index[settle.theta_hat], settle

    def _loop(self, comps, links, recorder, start, step, n, progress, stop_when,
              settle_when=None):
        clist = list(comps.values())
        watch = self._watch(comps, stop_when)
        settle = self._settle(comps, settle_when)
        jacobi = self.order == JACOBI
        report = max(1, n // 100)
        status, message, recorded = "ok", "", 0
        try:
            for k in range(n + 1):
                t = start + k * step
                for c in clist:
                    c.begin(k)
                if jacobi:                   # every output before any input changes
                    for c in clist:
                        c.read()
                    for link in links:
                        link.gather()
                    for link in links:
                        link.apply()
                else:                        # each connection reads its source now
                    for link in links:
                        link.gather()
                        link.apply()
                    for c in clist:
                        c.read()
                recorded = k + 1                   # row k is complete
                if watch is not None:
                    w, j, limit = watch
                    value = w.rec[w.base + j]
                    if not abs(value) <= limit:
                        status, message = "stopped", self._exceeded(watch, value, t)
                        break
                if settle is not None and t <= settle[3].until:
                    c, i, j, ev = settle
                    w = ev.event(c.rec[c.base + i], c.rec[c.base + j])
                    if w is not None:
                        status, message = "settled", ev.message(w, t)
                        break
                if k == n:
                    break
                for c in clist:
                    c.advance(t, step)
                if progress is not None and k % report == 0:
                    progress(k, n)
        except _TerminateRequested as err:
            status, message = "stopped", str(err)
        except MasterError as err:
            status, message = "error", str(err)
        return self._result(recorder, recorded, start, step, n, progress, status, message)

    def _loop_c(self, comps, links, recorder, start, step, n, progress, stop_when,
                settle_when=None):
        """:meth:`_loop` in C: the same FMI calls, in chunks of a hundredth of the run."""
        clist = list(comps.values())
        watch = self._watch(comps, stop_when)
        watched = None if watch is None else (clist.index(watch[0]), *watch[1:])
        settle = self._settle(comps, settle_when)
        event = None
        if settle is not None:
            c, i, j, ev = settle
            event = native_loop.lc_settle(clist.index(c), i, j, ev.hd_min, ev.theta,
                                          0.5 / ev.K, ev.w_level, ev.s_level, ev.theta_low,
                                          ev.theta_high, ev.until)
        program = self._program(clist, links)
        report = max(1, n // 100)
        k = 0
        while True:
            r = program.run(self.order == JACOBI, start, step, k, k + report, n, watched,
                            event)
            if r.why != native_loop.RUNNING:
                break
            k += report
            if progress is not None:
                progress(k, n)
        status, message = "ok", ""
        if r.why == native_loop.STOPPED:
            status, message = "stopped", self._exceeded(watch, r.value, r.t)
        elif r.why == native_loop.SETTLED:
            status, message = "settled", settle[3].message(r.value, r.t)
        elif r.why == native_loop.TERMINATE:
            status, message = "stopped", clist[r.comp].terminated(r.t + step)
        elif r.why == native_loop.ERROR:
            call = native_loop.CALLS[r.call]
            try:
                clist[r.comp].fail(call, r.fmi_status,
                                   f" at t = {r.t:.6g} s" if call == "step" else "")
            except MasterError as err:
                status, message = "error", str(err)
        return self._result(recorder, r.recorded, start, step, n, progress, status, message)


#: Instantiated components kept for the next run of the same FMUs (``run(reuse=True)``).
_POOL = {}
_WARNED = []


def _mtime(path):
    """Modification time of an FMU file [ns] (a rebuilt FMU is not the pooled one), or None."""
    try:
        return os.stat(path).st_mtime_ns
    except OSError:
        return None


def _free(comps):
    for c in comps.values():
        c.free()


@atexit.register
def _free_pool():
    while _POOL:
        _free(_POOL.popitem()[1])

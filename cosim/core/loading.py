"""Loading FMUs for the master: extraction, instantiation through fmpy, release.

An FMU file is unpacked once per file version next to it (:func:`load_fmu`) and
instantiated with fmpy's ``FMU2Slave`` or ``FMU3Slave`` (:func:`instantiate`), its error
messages collected in a list. :func:`release` frees an instance and keeps its library
loaded.

pythonfmu's export library (pythonfmu 0.6.4 to 0.7.0, pythonfmu3 0.3.4; the binary of every
pythonfmu FMU) resets a file-level ``std::shared_ptr`` from an ``__attribute__((destructor))``
that runs at exit after the C++ runtime destroyed the static: a use after free that valgrind
shows on every run and that glibc turns into an abort at exit now and then ("corrupted
double-linked list", exit 134). Its exported ``finalizePythonInterpreter()`` empties the
static while the process runs, after which both exit-time steps touch nothing. This module
calls it after the last instance of a binary it counted is freed, and at exit for every
pythonfmu binary it loaded (our FMUs' slaves also do the latter:
``fmu_exit.finalize_at_exit``).
"""
import atexit
import shutil
import tempfile
from pathlib import Path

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

from cosim.core.fmi import model_description

#: The highest FMI status of a successful call (fmi2Warning, fmi3Warning).
OK_OR_WARNING = 1


class MasterError(RuntimeError):
    """A co-simulation that cannot run or that an FMU stopped; the message says why."""


def load_fmu(path):
    """``(model_description, unzip_dir)`` of an FMU file, extracted once per file version.

    The archive is unpacked next to the FMU (``.NAME.<mtime>/``), not in a temporary
    directory, so a long run never loses its binaries to a temp-directory cleaner and later
    processes reuse the extraction.
    """
    path = Path(path).resolve()
    if not path.is_file():
        raise MasterError(f"FMU file not found: {path}")
    target = path.parent / f".{path.stem}.{path.stat().st_mtime_ns}"
    try:
        md = model_description(path)
        if not (target / "modelDescription.xml").is_file():
            _extract(path, target)
    except Exception as err:  # fmpy raises several types for a corrupt archive
        raise MasterError(f"cannot read FMU {path}: {err}") from None
    if md.coSimulation is None:
        raise MasterError(f"FMU {path} does not support co-simulation")
    return md, str(target)


def _extract(path, target):
    """Unpack the FMU ``path`` into ``target`` (atomically) and remove older extractions."""
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.stem}.tmp"))
    extract(str(path), unzipdir=str(tmp))
    try:
        tmp.rename(target)
    except OSError:              # another process got there first
        shutil.rmtree(tmp, ignore_errors=True)
    for old in path.parent.glob(f".{path.stem}.[0-9]*"):
        if old != target:
            shutil.rmtree(old, ignore_errors=True)


def instantiate(md, unzipdir, name, messages):
    """``(fmu, keep)``: an instantiated fmpy ``FMU2Slave`` or ``FMU3Slave`` of the FMU
    ``md`` unpacked in ``unzipdir``, counted for :func:`release`.

    The messages the FMU logs with a status above warning are appended to ``messages``;
    ``keep`` holds the ctypes callbacks, which must live as long as the instance.
    """
    kwargs = dict(guid=md.guid, unzipDirectory=unzipdir,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)

    def log(status, message):
        if status > OK_OR_WARNING:
            messages.append(message.decode("utf-8", "replace"))

    if md.fmiVersion.startswith("3"):
        fmu = FMU3Slave(**kwargs)
        keep = lambda env, status, category, message: log(status, message)  # noqa: E731
        fmu.instantiate(loggingOn=True, logMessage=keep)
    else:
        fmu = FMU2Slave(**kwargs)
        keep = fmi2CallbackFunctions()
        keep.logger = fmi2CallbackLoggerTYPE(
            lambda env, instance, status, category, message: log(status, message))
        keep.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        keep.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        fmu.instantiate(callbacks=keep, loggingOn=True)
    counted(fmu)
    return fmu, keep


def release(fmu):
    """Free an fmpy FMU instance but keep its shared library loaded.

    fmpy's ``freeInstance`` also unloads the library (dlclose); this calls the FMU's
    fmi2FreeInstance/fmi3FreeInstance only (ctypes itself never unloads a library). A
    pythonfmu FMU lives inside this interpreter, and objects it created can still be
    collected after an unload, which crashes the process; a library kept mapped is safe.
    The last counted instance of a pythonfmu binary (or one not counted) empties the
    binary's static now.
    """
    free_instance = getattr(fmu, "fmi3FreeInstance", None) or fmu.fmi2FreeInstance
    try:
        free_instance(fmu.component)
    except Exception:
        pass
    entry = _pythonfmu_binary(fmu.dll)
    if entry is not None:
        entry[0] = max(0, entry[0] - 1)
        if entry[0] == 0:
            entry[1]()


def counted(fmu):
    """Count an instantiated fmpy FMU of a pythonfmu binary (:func:`release` uncounts it)."""
    entry = _pythonfmu_binary(fmu.dll)
    if entry is not None:
        entry[0] += 1


def is_pythonfmu(fmu):
    """Whether an fmpy FMU's binary is pythonfmu's (it runs Python in this process)."""
    return _pythonfmu_binary(fmu.dll) is not None


#: ``{library handle: [live instances, finalizer] or None}``, read through
#: :func:`_pythonfmu_binary` only.
_BINARIES = {}


def _pythonfmu_binary(dll):
    """``[live instances, finalizer]`` of a pythonfmu binary (its exit handler registered
    when first seen), or None for another binary."""
    handle = getattr(dll, "_handle", None)
    if handle not in _BINARIES:
        finalize = _finalizer(dll)
        _BINARIES[handle] = None if finalize is None else [0, finalize]
        if finalize is not None:
            atexit.register(finalize)
    return _BINARIES[handle]


def _finalizer(dll):
    """The ``finalizePythonInterpreter`` of a loaded FMU binary, or None (not pythonfmu)."""
    try:
        finalize = dll.finalizePythonInterpreter
    except AttributeError:
        return None
    finalize.restype, finalize.argtypes = None, []
    return finalize

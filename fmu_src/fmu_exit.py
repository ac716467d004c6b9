"""The FMU's binaries finalized at a Python host's exit, before the C++ runtime frees their
Python state (pythonfmu's use after free at exit, below).

Runs inside the FMUs and imports nothing but the standard library.
"""
import atexit
import ctypes
import glob
import os
import threading

try:                                # inside an FMU, beside fmu_starts
    from fmu_starts import model_description_path
except ImportError:                 # the package, imported by the tools
    from fmu_src.fmu_starts import model_description_path

# pythonfmu's export library (pythonfmu 0.6.4 to 0.7.0, pythonfmu3 0.3.4), the FMU's binary,
# keeps its Python state in a file-level std::shared_ptr and resets it from an
# __attribute__((destructor)) onLibraryUnload(). The library never unloads before exit (its
# STB_GNU_UNIQUE symbols make it NODELETE), so at exit() the C++ runtime destroys the static
# first, freeing its 128-byte block, and _dl_fini then runs onLibraryUnload, which decrements
# a word inside the freed block: valgrind sees it on every run, and glibc aborts now and then
# ("corrupted double-linked list", exit code 134). Calling the library's exported
# finalizePythonInterpreter() while the process still runs empties the static, and both
# exit-time steps then touch nothing.
_EXIT_FINALIZED = set()


def _finalize_loaded_binaries(paths):
    """Call finalizePythonInterpreter() of each of ``paths`` that is loaded in the process.

    Only on the process's main thread: that is where a Python host's interpreter exits.
    When the FMU's library started the interpreter itself (a host not written in Python),
    this runs inside that library's own exit-time teardown, on its interpreter thread, where
    the call would release the state a second time; then nothing is done."""
    if threading.get_native_id() != os.getpid():
        return
    for path in paths:
        try:
            lib = ctypes.CDLL(path, mode=os.RTLD_NOW | os.RTLD_NOLOAD)   # only if loaded
            finalize = lib.finalizePythonInterpreter
        except (OSError, AttributeError):
            continue
        finalize.restype, finalize.argtypes = None, []
        finalize()


def finalize_at_exit(resources):
    """Register, once per FMU, a Python exit handler that calls finalizePythonInterpreter()
    of the FMU's binaries (``<unzipdir>/binaries/*/*``, next to ``resources``) that are
    loaded: in a Python host (fmpy, our master) the use after free above is then gone.
    Never raises; does nothing outside a POSIX system or an unzipped FMU."""
    try:
        if os.name != "posix" or not hasattr(os, "RTLD_NOLOAD"):
            return
        if model_description_path(resources) is None:
            return
        root = os.path.dirname(os.path.normpath(resources))
        if root in _EXIT_FINALIZED:
            return
        paths = sorted(p for p in glob.glob(os.path.join(root, "binaries", "*", "*"))
                       if p.endswith((".so", ".dylib")))
        _EXIT_FINALIZED.add(root)
        atexit.register(_finalize_loaded_binaries, paths)
    except Exception:
        pass

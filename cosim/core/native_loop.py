"""The master's step loop in C (``native_loop.c``), compiled once per source and machine.

:func:`library` compiles ``native_loop.c`` with CMake into the user's cache
(``$IDAPBC_CACHE``, else ``$XDG_CACHE_HOME/idapbc``, else ``~/.cache/idapbc``), named by
the digest of the source, and loads it with ctypes. :class:`Program` holds the closed loop
as the C structures ``lc_component`` and ``lc_link`` (FMU instances, their FMI functions,
the record buffers, the links) and runs chunks of communication points with one call each.
"""
import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from ctypes import POINTER, Structure, c_double, c_int, c_long, c_size_t, c_uint, c_void_p
from pathlib import Path

from controller.cache import cache_dir

SOURCE = Path(__file__).with_name("native_loop.c")

#: ``lc_result.why``: the chunk ended, the last point was recorded, the stop condition
#: fired, an FMI 3.0 FMU asked to terminate, an FMI call failed, the settling event fired.
RUNNING, DONE, STOPPED, TERMINATE, ERROR, SETTLED = range(6)
#: ``lc_result.call``: the FMI call that failed.
CALLS = ("get", "set", "step")

_CMAKE = """cmake_minimum_required(VERSION 3.10)
project(native_loop C)
add_library(native_loop SHARED native_loop.c)
set_target_properties(native_loop PROPERTIES C_STANDARD 99 C_EXTENSIONS OFF)
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(native_loop PRIVATE -ffp-contract=off)
  target_link_libraries(native_loop m)
endif()
"""


class NativeLoopUnavailable(RuntimeError):
    """The C loop cannot be compiled or loaded here; the message says what is missing.

    ``announced``: whether the Python loop's fallback has been announced for this failure
    (:func:`library` finds it once per process and raises it again after).
    """

    announced = False


class lc_component(Structure):
    _fields_ = [("instance", c_void_p), ("fmi", c_int), ("get", c_void_p), ("set", c_void_p),
                ("step", c_void_p), ("out_vr", POINTER(c_uint)), ("nout", c_size_t),
                ("rec", c_void_p), ("stride", c_size_t), ("feedthrough", c_int), ("base", c_size_t),
                ("fresh", c_int)]


class lc_link(Structure):
    _fields_ = [("dst", c_int), ("n", c_size_t), ("vr", POINTER(c_uint)),
                ("buf", POINTER(c_double)), ("src", POINTER(c_int)),
                ("index", POINTER(c_size_t))]


class lc_settle(Structure):
    _fields_ = [("comp", c_int), ("hd", c_size_t), ("th", c_size_t), ("hd_min", c_double),
                ("theta", c_double), ("inv2K", c_double), ("w_level", c_double),
                ("s_level", c_double), ("th_low", c_double), ("th_high", c_double),
                ("until", c_double)]


class lc_result(Structure):
    _fields_ = [("recorded", c_long), ("why", c_int), ("comp", c_int), ("call", c_int),
                ("fmi_status", c_int), ("t", c_double), ("value", c_double)]


def _digest():
    text = SOURCE.read_bytes() + _CMAKE.encode() + sys.platform.encode()
    return hashlib.sha1(text).hexdigest()[:16]


def _compile(target):
    """Compile ``native_loop.c`` into ``target`` (atomically: concurrent processes agree)."""
    if shutil.which("cmake") is None:
        raise NativeLoopUnavailable("the C loop needs CMake: pip install cmake (the extra "
                                    "[native]) and a C compiler (Debian: apt-get install gcc)")
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=".native_loop.") as tmp:
        src, build = Path(tmp) / "src", Path(tmp) / "build"
        src.mkdir()
        shutil.copy(SOURCE, src / SOURCE.name)
        (src / "CMakeLists.txt").write_text(_CMAKE)
        for cmd in (["cmake", "-S", str(src), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release"],
                    ["cmake", "--build", str(build), "--config", "Release"]):
            done = subprocess.run(cmd, capture_output=True, text=True)
            if done.returncode != 0:
                tail = (done.stdout + done.stderr).strip().splitlines()[-8:]
                raise NativeLoopUnavailable("compiling the C loop failed: " + " ".join(cmd[:2])
                                            + ":\n" + "\n".join(tail))
        built = [p for p in build.rglob("*native_loop*")
                 if p.is_file() and p.suffix in (".so", ".dylib", ".dll")]
        if not built:
            raise NativeLoopUnavailable(f"compiling the C loop gave no library in {build}")
        part = target.with_name(f".{target.name}.{os.getpid()}")
        shutil.copy(built[0], part)
        part.replace(target)
    for old in target.parent.glob("native_loop-*"):    # compiled from older sources
        if old != target:
            old.unlink(missing_ok=True)


_LIBRARY = []     # the library, or the NativeLoopUnavailable of its failure


def library():
    """The compiled C loop (ctypes library), compiled on first use; where it cannot be, the
    same :class:`NativeLoopUnavailable` on every call."""
    if not _LIBRARY:
        try:
            _LIBRARY.append(_load())
        except NativeLoopUnavailable as err:
            _LIBRARY.append(err)
    if isinstance(_LIBRARY[0], NativeLoopUnavailable):
        raise _LIBRARY[0].with_traceback(None)
    return _LIBRARY[0]


def _load():
    """Compile the C loop into the cache if needed and load it."""
    suffix = {"win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")
    target = cache_dir() / f"native_loop-{_digest()}{suffix}"
    if not target.is_file():
        try:
            _compile(target)
        except OSError as err:
            raise NativeLoopUnavailable(f"cannot compile the C loop into {target.parent}: "
                                        f"{err}") from None
    try:
        lib = ctypes.CDLL(str(target))
    except OSError as err:
        raise NativeLoopUnavailable(f"cannot load the C loop {target}: {err}") from None
    lib.lc_run.restype = c_int
    lib.lc_run.argtypes = [POINTER(lc_component), c_int, POINTER(lc_link), c_int, c_int,
                           c_double, c_double, c_long, c_long, c_long, c_int, c_size_t,
                           c_double, POINTER(lc_settle), POINTER(lc_result)]
    lib.lc_floor.restype = c_int
    lib.lc_floor.argtypes = [POINTER(lc_component), c_int, POINTER(lc_link), c_int,
                             c_double, c_double, c_long]
    return lib


class Program:
    """A closed loop as the C loop's data.

    Parameters
    ----------
    components : list of dict
        Per component: ``instance`` (address), ``fmi`` (2 or 3), ``get``, ``set``, ``step``
        (function addresses), ``out_vr`` (ctypes unsigned array), ``nout``, ``rec``
        (address of its first output in row 0 of the record), ``stride`` (values per record
        row), ``feedthrough`` (bool).
    links : list of dict
        Per destination: ``dst`` (component index), ``vr`` (ctypes unsigned array), ``buf``
        (ctypes double array), ``sources`` (``[(component index, output index)]``, one per
        value).
    """

    def __init__(self, components, links):
        self.lib = library()
        self.nc, self.nl = len(components), len(links)
        self.comps = (lc_component * max(1, self.nc))()
        for slot, c in zip(self.comps, components):
            slot.instance, slot.fmi = c["instance"], c["fmi"]
            slot.get, slot.set, slot.step = c["get"], c["set"], c["step"]
            slot.out_vr = ctypes.cast(c["out_vr"], POINTER(c_uint))
            slot.nout, slot.rec, slot.stride = c["nout"], c["rec"], c["stride"]
            slot.feedthrough = int(c["feedthrough"])
        self.links = (lc_link * max(1, self.nl))()
        self._keep = []
        for slot, ln in zip(self.links, links):
            n = len(ln["sources"])
            src = (c_int * n)(*[s for s, _ in ln["sources"]])
            index = (c_size_t * n)(*[j for _, j in ln["sources"]])
            self._keep += [src, index, ln["vr"], ln["buf"]]
            slot.dst, slot.n = ln["dst"], n
            slot.vr = ctypes.cast(ln["vr"], POINTER(c_uint))
            slot.buf = ctypes.cast(ln["buf"], POINTER(c_double))
            slot.src, slot.index = src, index
        self.result = lc_result()

    def run(self, jacobi, start, step, k0, k1, n, watch=None, settle=None):
        """Points ``k0 .. k1 - 1`` (``n``: the last); ``watch = (component index, output
        index, limit)`` or None; ``settle``: an :class:`lc_settle` or None. Returns the
        :class:`lc_result` (``why``: RUNNING, DONE, STOPPED, TERMINATE, ERROR or SETTLED)."""
        wc, wi, limit = watch if watch is not None else (-1, 0, 0.0)
        self.lib.lc_run(self.comps, self.nc, self.links, self.nl, int(jacobi), start, step,
                        k0, k1, n, wc, wi, limit,
                        ctypes.byref(settle) if settle is not None else None,
                        ctypes.byref(self.result))
        return self.result

    def floor(self, start, step, n):
        """``n`` steps of the bare FMI calls (no recording); 0 or the first failing status."""
        return self.lib.lc_floor(self.comps, self.nc, self.links, self.nl, start, step, n)

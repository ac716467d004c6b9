"""Build a closed loop's FMUs: FMI 2.0 with pythonfmu, FMI 3.0 with pythonfmu3.

The scripts and the files each FMU carries come from the :class:`~cosim.core.loop.ClosedLoop`
definition (the IWIP's by default); this module only knows how to build and check them.
"""
import contextlib
import io
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

from fmpy import platform, platform_tuple, sharedLibraryExtension

# Import the installed builders before any FMU runs in this process: each FMU puts its
# resources/ (with an embedded copy of pythonfmu or pythonfmu3, without the binaries) on
# sys.path, and a builder imported from that copy writes FMUs without binaries.
from pythonfmu.builder import FmuBuilder as Fmi2Builder

try:                                    # FMI 3.0 is the optional extra [fmi3]
    from pythonfmu3.builder import FmuBuilder as Fmi3Builder
except ImportError:
    Fmi3Builder = None

import fmu_src
from cosim import systems
from cosim.core.fmi import model_description
from cosim.fmus import parts as fmu_parts
from cosim.fmus.native import TOOL as NATIVE_TOOL
from cosim.fmus.native import NativeBuildError, build_native_fmu, sources
from cosim.fmus.native import sources as native_sources

SRC = Path(fmu_src.__file__).resolve().parent
#: Where ``idapbc build`` writes the FMUs of each FMI version.
DEFAULT_DIRS = {2: Path("dist") / "fmu", 3: Path("dist") / "fmu3"}
DEFAULT_DIR = DEFAULT_DIRS[2]
#: Where ``idapbc build --runtime native`` writes the native FMUs of each FMI version.
NATIVE_DIRS = {2: Path("dist") / "native", 3: Path("dist") / "native3"}
RUNTIMES = ("python", "native")


def default_dir(fmi=2, runtime="python"):
    """The build directory of FMI version ``fmi`` and ``runtime`` (python or native)."""
    return (NATIVE_DIRS if runtime == "native" else DEFAULT_DIRS)[fmi]
#: The FMI binding and the version-neutral slave logic every FMU of that version carries.
_COMMON = [SRC / f for f in ("contract.py", "fmu_units.py", "fmu_guards.py", "fmu_starts.py",
                             "fmu_exit.py", "fmu_common.py")]
_BINDING = {2: _COMMON + [SRC / "fmu_fmi2.py"], 3: _COMMON + [SRC / "fmu_fmi3.py"]}
_STATE_OPTIONS = {2: {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True},
                  3: {"canGetAndSetFMUState": True, "canSerializeFMUState": True,
                      "canHandleVariableCommunicationStepSize": True}}


class BuildError(RuntimeError):
    """The FMUs cannot be built here; the message says what is missing."""


def _loop(loop):
    return systems.get() if loop is None else loop


def _check_version(fmi, runtime="python"):
    if fmi not in _BINDING:
        raise BuildError(f"FMI version {fmi!r} is not built here (use 2 or 3)")
    if runtime not in RUNTIMES:
        raise BuildError(f"runtime {runtime!r} is not built here (use python or native)")


def project_files(name=None, fmi=2, loop=None):
    """Files bundled into FMU ``name``: the FMI binding, the slave logic, the models."""
    _check_version(fmi)
    return _BINDING[fmi] + list(fmu_parts.sources(_loop(loop)).slave_files.get(name, []))


def fmu_paths(out_dir=DEFAULT_DIR, fmi=2, loop=None):
    """``{model: path}`` of the loop's FMUs in ``out_dir``."""
    _check_version(fmi)
    return {name: Path(out_dir) / f"{name}.fmu"
            for name in fmu_parts.sources(_loop(loop)).scripts[fmi]}


def _builder(fmi):
    if fmi == 2:
        return Fmi2Builder
    if Fmi3Builder is None:
        raise BuildError("FMI 3.0 FMUs need pythonfmu3: pip install "
                         "'adaptive-idapbc[fmi3]' (or pip install pythonfmu3)")
    return Fmi3Builder


def build_fmus(out_dir=DEFAULT_DIR, names=None, scripts=None, fmi=2, loop=None,
               runtime="python"):
    """Build FMUs into ``out_dir``; returns ``{model: path}``.

    ``fmi`` is 2 (pythonfmu, FMI 2.0) or 3 (pythonfmu3, FMI 3.0); ``scripts`` (``{model:
    script}``) defaults to the loop's scripts of that version. Built with
    ``needsExecutionTool=false`` and with FMU-state support declared, so importers that
    refuse execution tools accept them. Each FMU is written next to its target and renamed
    into place, so a process reading the old file never sees half a new one.
    ``runtime="native"`` compiles the C twins instead (:mod:`cosim.fmus.native`).
    """
    _check_version(fmi, runtime)
    loop = _loop(loop)
    if runtime == "native":
        return _build_native(out_dir, names, loop, fmi=fmi)
    scripts = scripts or fmu_parts.sources(loop).scripts[fmi]
    builder = _builder(fmi)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    built = {}
    if str(SRC) not in sys.path:        # generated scripts import the slave logic from here
        sys.path.append(str(SRC))
    for name in names or scripts:
        tmp = Path(tempfile.mkdtemp(dir=out_dir, prefix=f".{name}.build"))
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                path = builder.build_FMU(scripts[name], dest=tmp,
                                         project_files=project_files(name, fmi, loop),
                                         needsExecutionTool=False, **_STATE_OPTIONS[fmi])
            _check_binary(Path(path), fmi)
            built[name] = out_dir / Path(path).name
            Path(path).replace(built[name])
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return built


def build_native_floor(out_dir, loop=None):
    """The loop's native no-op FMUs (same interfaces, nothing computed); ``{component:
    path}``."""
    loop = _loop(loop)
    return {comp: path for comp, path in zip(
        loop.components, _build_native(out_dir, list(loop.components.values()), loop,
                                       noop=True).values())}


def _build_native(out_dir, names, loop, noop=False, fmi=2):

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    built = {}
    try:
        for name in names or fmu_parts.sources(loop).scripts[fmi]:
            sources(loop, name, fmi)
            tmp = Path(tempfile.mkdtemp(dir=out_dir, prefix=f".{name}.python"))
            try:
                python = build_fmus(tmp, [name], loop=loop, fmi=fmi)[name]
                built[name] = build_native_fmu(python, loop, name, out_dir / f"{name}.fmu",
                                               noop, fmi)
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
    except NativeBuildError as err:
        raise BuildError(str(err)) from None
    return built


def _check_binary(path, fmi):
    """Refuse an FMU that lacks the shared library for this platform."""
    folder = platform if fmi == 2 else platform_tuple      # linux64 / x86_64-linux
    with zipfile.ZipFile(path) as z:
        wanted = f"binaries/{folder}/{path.stem}{sharedLibraryExtension}"
        if wanted not in z.namelist():
            raise BuildError(f"{path} was built without {wanted}; is "
                             f"{'pythonfmu' if fmi == 2 else 'pythonfmu3'} installed with "
                             "its binaries?")


def _generation_tool(path):
    """The ``generationTool`` of an FMU file's model description ("" if unreadable)."""
    try:
        return model_description(path).generationTool or ""
    except Exception:       # fmpy raises several types for a corrupt archive: rebuild it
        return ""


def stale_fmus(out_dir=DEFAULT_DIR, fmi=2, loop=None, runtime="python"):
    """``{model: reason}`` of the loop's FMUs in ``out_dir`` that are missing or older than
    one of the sources they carry (or, native, are compiled from)."""
    loop = _loop(loop)
    stale = {}
    for name, path in fmu_paths(out_dir, fmi, loop).items():
        if not path.exists():
            stale[name] = "missing"
            continue
        built_native = _generation_tool(path) == NATIVE_TOOL
        if built_native != (runtime == "native"):
            stale[name] = (f"a {'native' if built_native else 'pythonfmu'} FMU where the "
                           f"{runtime} runtime is wanted")
            continue
        sources = [fmu_parts.sources(loop).scripts[fmi][name]]
        for f in project_files(name, fmi, loop):
            sources += list(f.glob("*.py")) if f.is_dir() else [f]
        if runtime == "native":

            sources += native_sources(loop, name, fmi)
        newer = [s for s in sources if s.stat().st_mtime > path.stat().st_mtime]
        if newer:
            stale[name] = f"older than {newer[0].name}"
    return stale


def ensure_fmus(out_dir=DEFAULT_DIR, fmi=2, loop=None, log=None, runtime="python"):
    """Build the FMUs that are missing or older than their sources; returns ``{model: path}``.

    ``log(message)`` (default: nothing) is told which FMU is rebuilt and why.
    """
    loop = _loop(loop)
    _check_version(fmi, runtime)
    paths = fmu_paths(out_dir, fmi, loop)
    stale = stale_fmus(out_dir, fmi, loop, runtime)
    if stale:
        for name, why in stale.items():
            if log is not None:
                native = ", native" if runtime == "native" else ""
                log(f"building {paths[name]} (FMI {fmi}.0{native}; {why})")
        paths.update(build_fmus(out_dir, list(stale), fmi=fmi, loop=loop, runtime=runtime))
    return paths


def default_fmus(loop, fmus=None, fmi=2):
    """``fmus`` (``{model: path}``) or, when None, ``loop``'s FMUs of FMI version ``fmi`` in
    the default build directory, built when missing or stale (the runner's and the studies'
    policy; a loop itself never builds)."""
    if fmus is not None:
        return fmus
    return ensure_fmus(DEFAULT_DIRS[fmi], fmi, loop=loop)


def build_floor(out_dir, loop=None):
    """The loop's no-op FMUs (same interfaces, no computation); ``{component: path}``."""
    loop = _loop(loop)
    floor = fmu_parts.sources(loop).floor
    scripts = {model: script for model, script in floor.values()}
    built = build_fmus(out_dir, scripts=scripts, loop=loop)
    return {comp: built[model] for comp, (model, _) in floor.items()}


def stderr_log(message):
    """A ``log`` for :func:`ensure_fmus` that writes one line to stderr."""
    print(f"idapbc: {message}", file=sys.stderr)

"""Build the IWIPPlant and AdaptiveIDAPBC FMUs: FMI 2.0 with pythonfmu, FMI 3.0 with pythonfmu3."""
from pathlib import Path
import contextlib
import io

# Import the installed builders before any FMU runs in this process: each FMU puts its
# resources/ (with an embedded copy of pythonfmu or pythonfmu3, without the binaries) on
# sys.path, and a builder imported from that copy writes FMUs without binaries.
from pythonfmu.builder import FmuBuilder as Fmi2Builder
try:                                    # FMI 3.0 is the optional extra [fmi3]
    from pythonfmu3.builder import FmuBuilder as Fmi3Builder
except ImportError:
    Fmi3Builder = None

import controller
import fmu_src
import plant_model

SRC = Path(fmu_src.__file__).resolve().parent
#: ``{fmi_version: {model_name: script}}``; both versions bind the same slave logic.
SCRIPTS_BY_VERSION = {
    2: {"IWIPPlant": SRC / "iwip_plant.py", "AdaptiveIDAPBC": SRC / "adaptive_idapbc.py"},
    3: {"IWIPPlant": SRC / "iwip_plant_fmi3.py",
        "AdaptiveIDAPBC": SRC / "adaptive_idapbc_fmi3.py"},
}
SCRIPTS = SCRIPTS_BY_VERSION[2]
#: Benchmark floor: the same interfaces and slave base with no computation (FMI 2.0).
NOOP_SCRIPTS = {"NoopPlant": SRC / "noop_plant.py", "NoopController": SRC / "noop_controller.py"}
#: Where ``idapbc build`` writes the FMUs of each FMI version.
DEFAULT_DIRS = {2: Path("dist") / "fmu", 3: Path("dist") / "fmu3"}
DEFAULT_DIR = DEFAULT_DIRS[2]
_BINDING = {2: "fmu_fmi2.py", 3: "fmu_fmi3.py"}
_SLAVE_LOGIC = {"IWIPPlant": "plant_slave.py", "AdaptiveIDAPBC": "controller_slave.py"}


class BuildError(RuntimeError):
    """The FMUs cannot be built here; the message says what is missing."""


def _check_version(fmi):
    if fmi not in SCRIPTS_BY_VERSION:
        raise BuildError(f"FMI version {fmi!r} is not built here (use 2 or 3)")


def _model_packages():
    """The package directories the plant and controller slaves carry."""
    return [Path(plant_model.__file__).resolve().parent,
            Path(controller.__file__).resolve().parent]


def project_files(name=None, fmi=2):
    """Files bundled into an FMU: the shared slave logic, the FMI binding, the models."""
    _check_version(fmi)
    files = [SRC / "fmu_common.py", SRC / _BINDING[fmi]]
    if name in _SLAVE_LOGIC:
        files += [SRC / _SLAVE_LOGIC[name]] + _model_packages()
    return files


def fmu_paths(out_dir=DEFAULT_DIR, fmi=2):
    """``{name: path}`` of the FMUs in ``out_dir``."""
    _check_version(fmi)
    return {name: Path(out_dir) / f"{name}.fmu" for name in SCRIPTS_BY_VERSION[fmi]}


def build_fmus(out_dir=DEFAULT_DIR, names=None, scripts=None, fmi=2):
    """Build the FMUs into ``out_dir``; returns ``{name: path}``.

    ``fmi`` is 2 (pythonfmu, FMI 2.0) or 3 (pythonfmu3, FMI 3.0); ``scripts`` defaults to
    the plant and the controller of that version. Built with ``needsExecutionTool=false``
    (``--no-external-tool``) and with FMU-state support declared, so importers that refuse
    execution tools accept them.
    """
    _check_version(fmi)
    scripts = scripts or SCRIPTS_BY_VERSION[fmi]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if fmi == 2:
        builder, state = Fmi2Builder, {"canGetAndSetFMUstate": True,
                                       "canSerializeFMUstate": True}
    else:
        if Fmi3Builder is None:
            raise BuildError("FMI 3.0 FMUs need pythonfmu3: pip install "
                             "'adaptive-idapbc[fmi3]' (or pip install pythonfmu3)")
        builder, state = Fmi3Builder, {"canGetAndSetFMUState": True,
                                       "canSerializeFMUState": True,
                                       "canHandleVariableCommunicationStepSize": True}
    built = {}
    for name in names or scripts:
        with contextlib.redirect_stdout(io.StringIO()):
            path = builder.build_FMU(scripts[name], dest=out_dir,
                                     project_files=project_files(name, fmi),
                                     needsExecutionTool=False, **state)
        built[name] = Path(path)
        _check_binary(built[name], fmi)
    return built


def _check_binary(path, fmi):
    """Refuse an FMU that lacks the shared library for this platform."""
    import zipfile

    from fmpy import platform, platform_tuple, sharedLibraryExtension

    folder = platform if fmi == 2 else platform_tuple      # linux64 / x86_64-linux
    with zipfile.ZipFile(path) as z:
        wanted = f"binaries/{folder}/{path.stem}{sharedLibraryExtension}"
        if wanted not in z.namelist():
            raise BuildError(f"{path} was built without {wanted}; is "
                               f"{'pythonfmu' if fmi == 2 else 'pythonfmu3'} installed with "
                               "its binaries?")


def ensure_fmus(out_dir=DEFAULT_DIR, fmi=2):
    """Build the FMUs that are missing or older than their sources; returns ``{name: path}``."""
    paths = fmu_paths(out_dir, fmi)
    sources = list(SRC.glob("*.py"))
    for d in _model_packages():
        sources += list(d.glob("*.py"))
    newest = max(p.stat().st_mtime for p in sources)
    stale = [n for n, p in paths.items() if not p.exists() or p.stat().st_mtime < newest]
    if stale:
        paths.update(build_fmus(out_dir, stale, fmi=fmi))
    return paths

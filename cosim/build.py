"""Build the IWIPPlant and AdaptiveIDAPBC FMUs with pythonfmu (FMI 2.0 co-simulation)."""
from pathlib import Path
import contextlib
import io

# Import the installed pythonfmu before any FMU runs in this process: each FMU puts its
# resources/ (with an embedded copy of pythonfmu, without the binaries) on sys.path, and a
# builder imported from that copy writes FMUs without binaries.
from pythonfmu.builder import FmuBuilder

import controller
import fmu_src
import plant_model

SRC = Path(fmu_src.__file__).resolve().parent
SCRIPTS = {"IWIPPlant": SRC / "iwip_plant.py", "AdaptiveIDAPBC": SRC / "adaptive_idapbc.py"}
#: Benchmark floor: the same interfaces and slave base with no computation.
NOOP_SCRIPTS = {"NoopPlant": SRC / "noop_plant.py", "NoopController": SRC / "noop_controller.py"}
DEFAULT_DIR = Path("dist") / "fmu"


def project_files():
    """Files bundled into both FMUs: the shared slave helpers and the model packages."""
    return [SRC / "fmu_common.py", Path(plant_model.__file__).resolve().parent,
            Path(controller.__file__).resolve().parent]


def fmu_paths(out_dir=DEFAULT_DIR):
    """``{name: path}`` of the FMUs in ``out_dir``."""
    return {name: Path(out_dir) / f"{name}.fmu" for name in SCRIPTS}


def build_fmus(out_dir=DEFAULT_DIR, names=None, scripts=SCRIPTS):
    """Build the FMUs into ``out_dir``; returns ``{name: path}``.

    Built with ``needsExecutionTool=false`` (``--no-external-tool``) and with FMU-state
    support declared, so importers that refuse execution tools accept them.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    built = {}
    for name in names or scripts:
        files = project_files() if scripts is SCRIPTS else [SRC / "fmu_common.py"]
        with contextlib.redirect_stdout(io.StringIO()):
            path = FmuBuilder.build_FMU(scripts[name], dest=out_dir,
                                        project_files=files,
                                        needsExecutionTool=False,
                                        canGetAndSetFMUstate=True,
                                        canSerializeFMUstate=True)
        built[name] = Path(path)
        _check_binary(built[name])
    return built


def _check_binary(path):
    """Refuse an FMU that lacks the shared library for this platform."""
    import zipfile

    from fmpy import platform, sharedLibraryExtension

    with zipfile.ZipFile(path) as z:
        wanted = f"binaries/{platform}/{path.stem}{sharedLibraryExtension}"
        if wanted not in z.namelist():
            raise RuntimeError(f"{path} was built without {wanted}; is pythonfmu installed "
                               "with its binaries?")


def ensure_fmus(out_dir=DEFAULT_DIR):
    """Build the FMUs that are missing or older than their sources; returns ``{name: path}``."""
    paths = fmu_paths(out_dir)
    sources = [p for p in SRC.glob("*.py")]
    for d in project_files()[1:]:
        sources += list(d.glob("*.py"))
    newest = max(p.stat().st_mtime for p in sources)
    stale = [n for n, p in paths.items() if not p.exists() or p.stat().st_mtime < newest]
    if stale:
        paths.update(build_fmus(out_dir, stale))
    return paths

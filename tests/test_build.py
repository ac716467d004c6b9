"""Building the closed loop's FMUs: missing or stale FMUs are rebuilt, and it is said why."""
import os

from cosim.fmus import build
from cosim.fmus import parts as fmu_parts
from cosim.systems.iwip import LOOP


def test_stale_and_missing_fmus_are_rebuilt_and_reported(tmp_path):
    built = build.build_fmus(tmp_path)
    assert build.stale_fmus(tmp_path) == {}
    plant, controller = built["IWIPPlant"], built["AdaptiveIDAPBC"]
    old = fmu_parts.sources(LOOP).scripts[2]["IWIPPlant"].stat().st_mtime - 3600
    os.utime(plant, (old, old))                      # older than the sources it carries
    controller.unlink()
    newer = _newest_name(plant)
    assert build.stale_fmus(tmp_path) == {"IWIPPlant": f"older than {newer}",
                                          "AdaptiveIDAPBC": "missing"}
    said = []
    paths = build.ensure_fmus(tmp_path, log=said.append)
    assert said == [f"building {plant} (FMI 2.0; older than {newer})",
                    f"building {controller} (FMI 2.0; missing)"]
    assert paths == built and plant.stat().st_mtime > old and controller.exists()
    said.clear()
    build.ensure_fmus(tmp_path, log=said.append)
    assert said == []                                 # up to date: nothing built, nothing said


def test_fmus_of_the_other_runtime_are_stale(tmp_path, fmus, native_fmus):
    """A directory holding pythonfmu FMUs is stale for the native runtime and the other way
    round, so `--runtime native` never runs pythonfmu FMUs found where it looks."""
    import shutil

    for src, wanted, found in ((fmus, "native", "pythonfmu"), (native_fmus, "python", "native")):
        folder = tmp_path / wanted
        folder.mkdir()
        for path in src.values():
            shutil.copy2(path, folder / path.name)
        assert build.stale_fmus(folder, runtime=wanted) == {
            name: f"a {found} FMU where the {wanted} runtime is wanted" for name in src}
        assert build.stale_fmus(folder, runtime="python" if wanted == "native" else "native") \
            == {}


def _newest_name(fmu):
    """The first carried source that is newer than ``fmu``, as stale_fmus names it."""
    sources = [fmu_parts.sources(LOOP).scripts[2][fmu.stem]]
    for f in build.project_files(fmu.stem):
        sources += list(f.glob("*.py")) if f.is_dir() else [f]
    return next(s.name for s in sources if s.stat().st_mtime > fmu.stat().st_mtime)


def test_built_fmus_carry_the_loops_slave_files(tmp_path):
    import zipfile

    built = build.build_fmus(tmp_path, names=["AdaptiveIDAPBC"])
    with zipfile.ZipFile(built["AdaptiveIDAPBC"]) as z:
        names = set(z.namelist())
    for f in ("fmu_common.py", "fmu_units.py", "fmu_guards.py", "fmu_starts.py", "fmu_exit.py",
              "fmu_fmi2.py", "generated_slave.py", "adaptive_law.py",
              "generated_iwip_controller.py", "adaptiveidapbc_fmi2.py"):
        assert f"resources/{f}" in names, f
    # the generated runtime only: neither the hand derivation nor the plant's module
    assert not any(n.startswith(("resources/controller/", "resources/plant_model/",
                                 "resources/generated_iwip_plant")) for n in names)

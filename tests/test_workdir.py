"""The test suite writes into temporary folders only, never into the checkout (dist/,
results/); the hidden extraction folders next to each FMU are replaced, not piled up."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

from cosim.core import loading

ROOT = Path(__file__).resolve().parents[1]


def test_the_session_runs_in_a_temporary_working_directory(work_dir):
    assert Path.cwd() == work_dir and ROOT not in Path.cwd().parents


def test_tests_that_use_the_default_folders_leave_a_copy_of_the_project_clean(tmp_path):
    """The tests that build FMUs into the default folder (``default_fmus(loop)``, dist/fmu
    below the working directory) and generate a described system (dist/generated), run from
    a copy of the tests: the copy's folder gets no dist/ and no results/."""
    copy = tmp_path / "clone"
    shutil.copytree(ROOT / "tests", copy / "tests",
                    ignore=shutil.ignore_patterns("__pycache__", "test_workdir.py"))
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST")}
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
         "tests/test_scenarios.py::test_every_scenario_file_loads_with_the_thesis_values",
         "tests/test_cli.py::test_build_refuses_a_design_that_design_refuses_and_keeps_the_fmus"],
        cwd=copy, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    left = sorted(p.name for p in copy.iterdir())
    assert left == ["tests"], left


def test_a_newer_fmu_replaces_its_extraction_folder(fmus, tmp_path):
    """``load_fmu`` unpacks an FMU once per file version into ``.NAME.<mtime>/`` next to it;
    a newer file version gets a new folder and the stale one is removed."""
    fmu = tmp_path / "IWIPPlant.fmu"
    shutil.copy(fmus["IWIPPlant"], fmu)
    first = Path(loading.load_fmu(fmu)[1])
    assert first.parent == tmp_path and first.name == f".IWIPPlant.{fmu.stat().st_mtime_ns}"
    stat = fmu.stat()
    os.utime(fmu, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))    # a rebuilt FMU
    second = Path(loading.load_fmu(fmu)[1])
    assert second != first and (second / "modelDescription.xml").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == [second.name, "IWIPPlant.fmu"]

"""Processes that ran pythonfmu FMUs exit cleanly: no use after free at exit under valgrind.

pythonfmu's export library (the binary of every pythonfmu FMU; pythonfmu 0.6.4 to 0.7.0,
pythonfmu3 0.3.4) resets a file-level std::shared_ptr from an __attribute__((destructor))
that runs at exit after the C++ runtime destroyed the static. valgrind shows the invalid
read in finalizePythonInterpreter on every run; glibc aborts now and then ("corrupted
double-linked list", exit code 134). The fix calls the exported finalizePythonInterpreter()
while the process runs: the FMUs' slaves at interpreter exit (fmu_exit.finalize_at_exit)
and the master after the last free and at exit (cosim.core.loading). Each host in
tests/exit_hosts.py runs under ``PYTHONMALLOC=malloc valgrind`` with the suppressions of
tests/valgrind-python.supp (CPython 3.11's and ld.so's own reports, present without any FMU).
"""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).parent
pytestmark = pytest.mark.skipif(shutil.which("valgrind") is None,
                                reason="valgrind is not installed (Debian: apt-get install "
                                       "valgrind)")


def _valgrind(*args):
    """``(exit code, valgrind's report)`` of ``tests/exit_hosts.py args`` under valgrind."""
    env = dict(os.environ, PYTHONMALLOC="malloc")
    run = subprocess.run(
        ["valgrind", f"--suppressions={HERE / 'valgrind-python.supp'}", "--error-exitcode=99",
         sys.executable, str(HERE / "exit_hosts.py"), *map(str, args)],
        capture_output=True, text=True, env=env, timeout=600, cwd=HERE.parent)
    return run.returncode, run.stdout + run.stderr


def _clean(code, log):
    assert code == 0 and "Invalid" not in log, log[-4000:]
    assert "ERROR SUMMARY: 0 errors" in log


def test_a_dlopen_host_exits_without_a_use_after_free(any_fmus):
    """Instantiate, free, dlclose, exit: measured before the fix "Invalid read of size 4 at
    finalizePythonInterpreter ... 8 bytes inside a block of size 128 free'd" (exit 99),
    about 7 s each (the plant's binary is the same library: the slow tests run it)."""
    _clean(*_valgrind("dlopen", any_fmus["AdaptiveIDAPBC"]))


@pytest.fixture(scope="module")
def plain_fmu(tmp_path_factory):
    """A pythonfmu FMU as pythonfmu's documentation builds one (none of our slave code)."""
    folder = tmp_path_factory.mktemp("plain")
    (folder / "plainslave.py").write_text(
        "from pythonfmu import Fmi2Causality, Fmi2Slave, Real\n\n\n"
        "class PlainSlave(Fmi2Slave):\n"
        "    def __init__(self, **kwargs):\n"
        "        super().__init__(**kwargs)\n"
        "        self.y = 0.0\n"
        "        self.register_variable(Real('y', causality=Fmi2Causality.output))\n\n"
        "    def do_step(self, current_time, step_size):\n"
        "        self.y = current_time\n"
        "        return True\n")
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f",
                    str(folder / "plainslave.py"), "-d", str(folder)],
                   check=True, capture_output=True)
    return folder / "PlainSlave.fmu"


@pytest.mark.slow
def test_valgrind_sees_the_bug_in_a_plain_pythonfmu_fmu_and_the_master_fixes_it(plain_fmu):
    """The control: a pythonfmu FMU without our slaves shows the invalid read in a dlopen
    host (the exposure of hosts that are not ours, docs/using-the-fmus.md); run through the
    master it is gone (the master's own fix, for any pythonfmu FMU)."""
    code, log = _valgrind("dlopen", plain_fmu)
    assert code == 99 and "finalizePythonInterpreter" in log, log[-4000:]
    _clean(*_valgrind("master", plain_fmu))


@pytest.mark.slow
def test_the_master_and_simulate_fmu_exit_without_a_use_after_free(any_fmus):
    """The closed loop through the master (about 30 s under valgrind) and fmpy.simulate_fmu
    of each FMU (about 15 s each)."""
    _clean(*_valgrind("master", any_fmus["IWIPPlant"], any_fmus["AdaptiveIDAPBC"]))
    _clean(*_valgrind("simulate", any_fmus["IWIPPlant"], any_fmus["AdaptiveIDAPBC"]))


def test_the_c_step_loop_has_no_memory_error(native_fmus):
    """The C step loop over the native pair under valgrind (runs, reset and reuse, Jacobi,
    an FMU error mid-setup, the settling event, the floor; about 40 s): no invalid access,
    no error."""
    code, log = _valgrind("c-loop", native_fmus["IWIPPlant"], native_fmus["AdaptiveIDAPBC"])
    _clean(code, log)
    assert "c-loop ok ok error settled 0 50 steps" in log


def test_the_native_inertia_estimating_law_has_no_memory_error(native_fmus):
    """The native controller's estimator and the pole-placing law (law = 2, 0.6 s of
    simulation 7, the estimate converged) and a refused box under valgrind: no invalid
    access, the estimate at the plant's M11 = 1.102514 kg.m2."""
    code, log = _valgrind("estimating", native_fmus["IWIPPlant"],
                          native_fmus["AdaptiveIDAPBC"])
    _clean(code, log)
    assert "estimating ok 1.102514, refused" in log

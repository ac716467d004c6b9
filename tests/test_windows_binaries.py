"""The native FMUs' Windows binaries (mingw-w64, run under wine) against their Linux binaries.

``tests/win_host.c`` is compiled twice per FMI version: with mingw-w64 for Windows, run under
wine on the FMU's ``binaries/win64`` (``x86_64-windows``) DLL, and with this machine's C
compiler on the FMU's Linux binary. Both hosts get the same script: the controller's law
(every output) at random states under every thesis scenario's controller configuration, the
plant's outputs over random inputs under every scenario's plant parameters, and Gauss-Seidel
closed loops of thesis scenarios for a few seconds. The two outputs (doubles as their IEEE 754
bits, log messages) are compared; the Linux host's closed loop is also compared with our
master's run of the same FMUs. Where mingw-w64 or wine is missing, every test here skips and
says which."""
import math
import os
import random
import shutil
import struct
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from cosim import scenarios
from cosim.fmus.native import BINARY_DIRS, MINGW, cross_compiler
from cosim.running.runner import simulate
from tests.paths import c_compiler

pytestmark = pytest.mark.wine

HOST = Path(__file__).resolve().parent / "win_host.c"
#: The thesis' simulations 1-11 (docs/design.md section 8).
THESIS = [n for n in scenarios.available() if n.startswith("sim") and n[3:].isdigit()]
#: Closed loops run in both hosts: a disturbance, a friction and an inertia scenario, every
#: run (standard, adaptive, estimating), LOOP_SECONDS each.
LOOPS = ("sim2", "sim5", "sim7")
LOOP_SECONDS = 3.0


def _wine():
    for name in ("wine64", "wine"):
        if shutil.which(name):
            return shutil.which(name)
    return "/usr/lib/wine/wine64" if os.access("/usr/lib/wine/wine64", os.X_OK) else None


@pytest.fixture(scope="session")
def hosts(tmp_path_factory):
    """``{(fmi, "windows" | "linux"): command}``: the test host compiled for each."""
    if fmpy.system != "linux":
        pytest.skip("the Windows binaries are cross-compiled and run under wine on Linux")
    if cross_compiler() is None:
        pytest.skip(f"{MINGW} not found (Debian: apt-get install gcc-mingw-w64-x86-64): "
                    "no Windows binaries to test")
    wine = _wine()
    if wine is None:
        pytest.skip("wine not found (Debian: apt-get install wine64): the Windows binaries "
                    "cannot be run")
    cc = c_compiler(("cc", "gcc"))
    if cc is None:
        pytest.skip("no C compiler for the Linux host")
    out = tmp_path_factory.mktemp("hosts")
    # a wine prefix of our own (filled at the first run, about 5 s) and its server kept
    # running between the runs (each run then starts in 0.1 s instead of 0.4 s)
    os.environ["WINEPREFIX"] = str(tmp_path_factory.mktemp("wineprefix"))
    server = shutil.which("wineserver") or "/usr/lib/wine/wineserver"
    persistent = subprocess.Popen([server, "-p", "60"], env=_wine_env())
    include = Path(fmpy.__file__).resolve().parent / "c-code"
    built = {}
    for fmi in (2, 3):
        for system, compiler, exe, libs in (("windows", cross_compiler(), "host.exe", []),
                                            ("linux", cc, "host", ["-ldl"])):
            target = out / f"fmi{fmi}_{exe}"
            subprocess.run([compiler, "-std=c99", "-O2", "-Wall", "-Werror",
                            f"-DFMI_VERSION={fmi}", f"-I{include}", str(HOST), *libs,
                            "-o", str(target)], check=True, capture_output=True, text=True)
            built[fmi, system] = [wine, str(target)] if system == "windows" else [str(target)]
    # the first run fills the prefix and leaves wine's services running: their output
    # goes nowhere, so that they hold no pipe of a later run
    subprocess.run(built[2, "windows"], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, env=_wine_env(), timeout=300)
    yield built
    subprocess.run([server, "-k"], env=_wine_env(), capture_output=True)   # our prefix's
    persistent.wait(timeout=30)


def _wine_env():
    return dict(os.environ, WINEDEBUG="-all", WINEDLLOVERRIDES="mscoree,mshtml=")


def _run(command, script):
    done = subprocess.run(command, input=script, capture_output=True, text=True,
                          env=_wine_env(), timeout=300)
    assert done.returncode == 0, (command, done.stdout[-2000:], done.stderr[-2000:])
    assert "error:" not in done.stdout, done.stdout[-2000:]
    return done.stdout


def _hex(v):
    return f"{struct.unpack('<Q', struct.pack('<d', float(v)))[0]:016x}"


class Binary:
    """One FMU's binaries, extracted, and what a script needs from its model description."""

    def __init__(self, path, folder):
        self.md = read_model_description(str(path))
        self.fmi = int(self.md.fmiVersion[0])
        with zipfile.ZipFile(path) as z:
            z.extractall(folder)
        ident = self.md.coSimulation.modelIdentifier
        self.paths = {system: folder / "binaries" / BINARY_DIRS[system][self.fmi] / (
            ident + (".dll" if system == "windows" else ".so")) for system in BINARY_DIRS}
        self.token = self.md.guid or self.md.instantiationToken
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.outputs = [v for v in self.md.modelVariables if v.causality == "output"]

    def set(self, k, name, value):
        v = self.vars[name]
        kind = {"Real": "r", "Float64": "r", "Integer": "i", "Int32": "i"}.get(v.type, "b")
        text = _hex(value) if kind == "r" else str(int(value))
        return f"{kind} {k} {v.valueReference} {text}\n"

    def get(self, k):
        return f"g {k} " + " ".join(str(v.valueReference) for v in self.outputs) + "\n"


def _both(hosts, fmi, script_for):
    """Run ``script_for(system)`` in the Windows and the Linux host; both stdouts."""
    return {system: _run(hosts[fmi, system], script_for(system)) for system in BINARY_DIRS}


def _values(text):
    """Every double of a host's output (g and row lines), and the other lines."""
    digits, other = [], []
    for line in text.splitlines():
        words = line.split()
        if words and words[0] in ("g", "row"):
            digits += words[(1 if words[0] == "g" else 2):]
        else:
            other.append(line)
    return _doubles(digits), other


def _doubles(digits):
    """The doubles of 16-hex-digit IEEE 754 bit patterns (most significant digit first)."""
    return np.frombuffer(bytes.fromhex("".join(digits)), dtype=">u8").astype(
        np.uint64).view(np.float64)


def _difference(texts):
    """``(values compared, values not bit for bit equal, largest relative difference)``
    of the two hosts' outputs, whose other lines (logs, statuses) must be equal."""
    (a, la), (b, lb) = (_values(texts[s]) for s in BINARY_DIRS)
    assert la == lb
    assert a.shape == b.shape and a.size > 0
    assert np.all(np.isfinite(a))
    differ = int(np.count_nonzero(a.view(np.uint64) != b.view(np.uint64)))
    worst = float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))
    return a.size, differ, worst


@pytest.fixture(scope="module", params=[2, 3], ids=["fmi2", "fmi3"])
def binaries(request, hosts, tmp_path_factory):
    fmus = request.getfixturevalue("native_fmus" if request.param == 2 else "native_fmus3")
    root = tmp_path_factory.mktemp(f"fmi{request.param}")
    return fmus, {model: Binary(path, root / model) for model, path in fmus.items()}


def test_every_native_fmu_carries_a_valid_windows_binary(binaries, described_fmus):
    """The Windows DLL sits beside the Linux binary in every native FMU (the IWIP's and a
    described system's), imports only the Windows C runtime and the kernel, and the FMU
    still validates (fmpy, and fmu-manipulation-toolbox where installed)."""
    fmus, bins = binaries
    fmi = next(iter(bins.values())).fmi
    others = described_fmus("ball_and_beam", fmi=fmi, runtime="native")
    objdump = shutil.which("x86_64-w64-mingw32-objdump")
    for model, path in {**fmus, **others}.items():
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
        for system in BINARY_DIRS:
            ext = ".dll" if system == "windows" else ".so"
            assert f"binaries/{BINARY_DIRS[system][fmi]}/{model}{ext}" in names, model
        assert not [n for n in names if n.endswith((".lib", ".a"))], model
        assert validate_fmu(str(path)) == [], model
    try:
        import fmu_manipulation_toolbox.checker as checker
        import fmu_manipulation_toolbox.operations as ops
    except ImportError:
        checker = None
    for model, path in fmus.items():
        if checker is not None:
            fmu = ops.FMU(str(path))
            generic, semantic = checker.OperationGenericCheck(), checker.OperationSemanticCheck()
            fmu.apply_operation(generic)
            fmu.apply_operation(semantic)
            assert generic.compliant_with_version == f"{fmi}.0" and semantic.errors == []
        if objdump:
            dump = subprocess.run([objdump, "-p", str(bins[model].paths["windows"])],
                                  capture_output=True, text=True, check=True).stdout
            dlls = sorted(line.split(":")[1].strip().lower() for line in dump.splitlines()
                          if "DLL Name:" in line)
            assert dlls == ["kernel32.dll", "msvcrt.dll"], (model, dlls)


def _configurations(binaries, component):
    """Every thesis scenario's parameters of ``component``, one set per run (duplicates
    dropped), as ``[(name, value)]``."""
    fmus = binaries[0]
    seen = []
    for name in THESIS:
        s = scenarios.load(name)
        for run in s.runs:
            values = sorted((n, v) for comp, n, _, v in s.loop.typed_parameters(s, run, fmus)
                            if comp == component)
            if values not in seen:
                seen.append(values)
    return seen


def test_the_controllers_law_under_wine_equals_the_linux_binarys(binaries, hosts):
    """Every output of the controller at 40 random states (1 ms steps apart, so the
    estimates move) under each thesis configuration, and the refusal of a bad one."""
    bins = binaries[1]
    ctrl = bins["AdaptiveIDAPBC"]
    rng = random.Random(34)
    states = [[rng.uniform(-1, 1), rng.uniform(-10, 10), rng.uniform(-0.2, 0.2),
               rng.uniform(-0.01, 0.01), rng.uniform(-1, 1), rng.uniform(-10, 10),
               rng.uniform(-5, 5), rng.uniform(-30, 30)] for _ in range(40)]
    inputs = ("q1", "q2", "p1", "p2", "theta1", "theta2", "dtheta1", "dtheta2")
    configs = _configurations(binaries, "controller") + [[("Kv", -1.0)]]

    def script(system):
        lines = []
        for config in configs:
            lines.append(f"load 0 {ctrl.paths[system]} {ctrl.token}\n")
            lines += [ctrl.set(0, n, v) for n, v in config]
            lines += [f"enter 0 {_hex(0.0)}\n", "exit 0\n"]
            for k, x in enumerate(states):
                lines += [ctrl.set(0, n, v) for n, v in zip(inputs, x)]
                lines += [ctrl.get(0), f"step 0 {_hex(k * 1e-3)} {_hex(1e-3)}\n"]
            lines.append("free 0\n")
        return "".join(lines)

    texts = _both(hosts, ctrl.fmi, script)
    n, differ, worst = _difference(texts)
    print(f"\ncontroller FMI {ctrl.fmi}.0: {len(configs)} configurations, {n} values, "
          f"{differ} not bit for bit equal, largest relative difference {worst:.3g}")
    assert "the design fails: Kv > 0" in texts["windows"]       # the refusal, word for word
    assert worst <= 1e-12           # the tolerance the native FMUs meet against pythonfmu's


def test_the_plants_step_under_wine_equals_the_linux_binarys(binaries, hosts):
    """Every output of the plant over 40 steps of 1 ms with random torques, from a random
    start, under each thesis scenario's plant parameters."""
    plant = binaries[1]["IWIPPlant"]
    configs = _configurations(binaries, "plant")
    rng = random.Random(35)
    starts = [{"q1_0": rng.uniform(-1, 1), "q2_0": rng.uniform(-10, 10),
               "p1_0": rng.uniform(-0.2, 0.2), "p2_0": rng.uniform(-0.01, 0.01)}
              for _ in configs]
    torques = [[rng.uniform(-3, 3) for _ in range(40)] for _ in configs]

    def script(system):
        lines = []
        for config, start, us in zip(configs, starts, torques):
            lines.append(f"load 0 {plant.paths[system]} {plant.token}\n")
            lines += [plant.set(0, n, v) for n, v in {**start, **dict(config)}.items()]
            lines += [f"enter 0 {_hex(0.0)}\n", "exit 0\n"]
            for k, u in enumerate(us):
                lines += [plant.set(0, "u", u), plant.get(0),
                          f"step 0 {_hex(k * 1e-3)} {_hex(1e-3)}\n"]
            lines += [plant.get(0), "free 0\n"]
        return "".join(lines)

    n, differ, worst = _difference(_both(hosts, plant.fmi, script))
    print(f"\nplant FMI {plant.fmi}.0: {len(configs)} configurations, {n} values, {differ} "
          f"not bit for bit equal, largest relative difference {worst:.3g}")
    assert worst <= 1e-12


def _loop_script(s, run, fmus, bins, system, steps):
    loop = s.loop
    index = {comp: k for k, comp in enumerate(loop.components)}
    lines = [f"load {index[comp]} {bins[model].paths[system]} {bins[model].token}\n"
             for comp, model in loop.components.items()]
    for comp, name, _, value in loop.typed_parameters(s, run, fmus):
        lines.append(bins[loop.components[comp]].set(index[comp], name, value))
    for src, dst in loop.connections:
        (sc, sv), (dc, dv) = src.split("."), dst.split(".")
        lines.append(f"link {index[sc]} {bins[loop.components[sc]].vars[sv].valueReference} "
                     f"{index[dc]} {bins[loop.components[dc]].vars[dv].valueReference}\n")
    lines += [f"enter {k} {_hex(0.0)}\n" for k in index.values()]
    lines.append("xchg\n")                                  # the master's initial exchange
    lines += [f"exit {k} \n" for k in index.values()]
    for comp, model in loop.components.items():
        lines += [f"rec {index[comp]} {v.valueReference}\n" for v in bins[model].outputs]
    lines.append(f"loop {steps} {_hex(0.0)} {_hex(s.step)}\n")
    return "".join(lines)


def _rows(text):
    return np.array([_doubles(line.split()[2:]) for line in text.splitlines()
                     if line.startswith("row")])


def _relative(a, b):
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))


def test_closed_loops_under_wine_equal_the_linux_binarys(binaries, hosts):
    """Gauss-Seidel closed loops, LOOP_SECONDS of each run of the LOOPS scenarios, every
    output of both FMUs at every step. The Linux pair in the host equals our master's run
    of the same FMUs bit for bit (the host's loop is the master's). The Windows pair differs
    from the Linux pair by no more than the Linux pair differs from itself when the initial
    angle q1_0 is moved by one ulp either way (the last-bit differences of the C
    runtimes' libm, carried by the loop as a rounding of the start is)."""
    fmus, bins = binaries
    fmi = next(iter(bins.values())).fmi
    plant = bins[scenarios.load(LOOPS[0]).loop.components["plant"]]
    total = differ_all = 0
    worst_all = 0.0
    for name in LOOPS:
        s = scenarios.load(name)
        steps = int(round(LOOP_SECONDS / s.step))
        for run in s.runs:
            texts = _both(hosts, fmi, lambda system: _loop_script(s, run, fmus, bins, system,
                                                                  steps))
            n, differ, worst = _difference(texts)
            total, differ_all, worst_all = total + n, differ_all + differ, max(worst_all, worst)
            ours, _ = simulate(s, run, fmus, stop=LOOP_SECONDS, stop_when=None)
            names = [v.name for model in s.loop.components.values()
                     for v in bins[model].outputs]
            rows = _rows(texts["linux"])
            expected = np.column_stack([ours[v] for v in names])
            assert rows.shape == expected.shape == (steps + 1, len(names)), (name, run)
            assert np.array_equal(rows.view(np.uint64), expected.view(np.uint64)), (name, run)
            q1_0 = s.loop.values(s, run, fmus)["plant"]["q1_0"]
            script = _loop_script(s, run, fmus, bins, "linux", steps)
            moved = [_rows(_run(hosts[fmi, "linux"], script.replace(
                plant.set(0, "q1_0", q1_0), plant.set(0, "q1_0", math.nextafter(q1_0, to)))))
                for to in (math.inf, -math.inf)]
            one_ulp = min(_relative(m, rows) for m in moved)
            print(f"\n{name} {run}: Windows - Linux {worst:.3g} ({differ} of {n} values "
                  f"differ), Linux with q1_0 moved by one ulp {one_ulp:.3g}")
            assert worst <= one_ulp, (name, run)
    print(f"closed loops FMI {fmi}.0 ({', '.join(LOOPS)}, every run, {LOOP_SECONDS:g} s): "
          f"{total} values, {differ_all} not bit for bit equal, largest relative difference "
          f"{worst_all:.3g}")

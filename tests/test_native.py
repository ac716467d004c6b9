"""Native FMUs (C, cosim.fmus.native) against the pythonfmu FMUs: the same interface, the same
closed loops to 1e-12 in every pairing, fmi2Error with the pythonfmu FMUs' messages for
invalid parameters and non-finite inputs, FMU state and its serialization, no libpython,
and a seeded fuzz of parameters, states, inputs and steps with the same refusals."""
from ctypes import c_double, c_int, c_uint
import math
import random
import subprocess
import zipfile

import numpy as np
import pytest
from fmpy import calloc, free, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                       fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE)
from fmpy.validation import validate_fmu

from cosim import systems as loop_mod
from cosim import scenarios
from cosim.core.loading import release
from cosim.core.master import CoSimulation, MasterError
from cosim.running.runner import simulate
from tests.fmu_helpers import open_fmu, step_pair

SIGNALS = ("q1", "q2", "p1", "p2", "u", "theta_hat", "Hd", "yd")
THESIS = [n for n in scenarios.available() if scenarios.load(n).system == "iwip"]
PAIRINGS = {"native/native": ("native", "native"), "native/python": ("native", "python"),
            "python/native": ("python", "native")}


def _pair(fmus, native_fmus, pairing):
    plant, ctrl = PAIRINGS[pairing]
    pick = {"python": fmus, "native": native_fmus}
    return {"IWIPPlant": pick[plant]["IWIPPlant"], "AdaptiveIDAPBC": pick[ctrl]["AdaptiveIDAPBC"]}


def _worst(a, b):
    return max(float(np.max(np.abs(a[k] - b[k])) / max(1.0, float(np.max(np.abs(a[k])))))
               for k in SIGNALS)


def _compare(name, fmus, native_fmus, pairing, stop=None):
    s = scenarios.load(name)
    worst = 0.0
    for run in s.runs:
        a, ra = simulate(s, run, fmus, stop=stop)
        b, rb = simulate(s, run, _pair(fmus, native_fmus, pairing), stop=stop)
        assert (ra.status, len(a)) == (rb.status, len(b)), run
        worst = max(worst, _worst(a, b))
    return worst


@pytest.mark.parametrize("pairing", list(PAIRINGS))
@pytest.mark.parametrize("name", THESIS)
def test_native_loops_equal_the_pythonfmu_loop(fmus, native_fmus, name, pairing):
    """First 2 s of every thesis scenario, both runs, each pairing of plant/controller
    runtimes against python/python: bit for bit, since both runtimes run the same generated
    functions (the plant's step, the law and the adaptive law of each case)."""
    assert _compare(name, fmus, native_fmus, pairing, stop=2.0) == 0.0


@pytest.mark.parametrize("name", THESIS)
def test_native_fmi3_loops_equal_the_pythonfmu3_loop(fmus3, native_fmus3, name):
    """FMI 3.0: the native pair against the pythonfmu3 pair, first 2 s, both runs, bit for
    bit."""
    assert _compare(name, fmus3, native_fmus3, "native/native", stop=2.0) == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("name", THESIS)
def test_native_loops_equal_the_pythonfmu_loop_over_the_full_horizon(fmus, native_fmus, name):
    assert _compare(name, fmus, native_fmus, "native/native") == 0.0


def test_same_interface_as_the_pythonfmu_fmus(native_pairs):
    """Names, value references, types, causalities, variabilities, units, descriptions,
    start values, output dependencies, default experiment: equal; the CoSimulation flags
    declare FMU state and serialization (FMI 2.0 and FMI 3.0)."""
    fmus, native_fmus = native_pairs
    for model in fmus:
        a, b = (read_model_description(str(p)) for p in (fmus[model], native_fmus[model]))
        key = lambda v: (v.name, v.valueReference, v.type, v.causality, v.variability,  # noqa
                         v.unit, v.description, v.start, v.initial)
        assert [key(v) for v in a.modelVariables] == [key(v) for v in b.modelVariables]
        assert ([(u.variable.name, [d.name for d in u.dependencies or []]) for u in a.outputs]
                == [(u.variable.name, [d.name for d in u.dependencies or []]) for u in b.outputs])
        assert (a.defaultExperiment.stopTime, a.defaultExperiment.stepSize) == \
            (b.defaultExperiment.stopTime, b.defaultExperiment.stepSize)
        assert b.coSimulation.canGetAndSetFMUstate and b.coSimulation.canSerializeFMUstate
        assert not b.coSimulation.needsExecutionTool
        token = (lambda md: md.guid or md.instantiationToken)
        assert token(b) != token(a) and "native" in b.generationTool


def test_native_fmus_validate_carry_sources_and_need_no_python(native_pairs, tmp_path):
    native_fmus = native_pairs[1]
    fmi = 3 if read_model_description(str(native_fmus["IWIPPlant"])).fmiVersion == "3.0" else 2
    from fmpy.model_description import read_build_description

    for model, path in native_fmus.items():
        assert validate_fmu(str(path)) == [], model
        configs = read_build_description(str(path), validate=True)   # fmi3BuildDescription.xsd
        assert [f for c in configs for s in c.sourceFileSets for f in s.sourceFiles] == \
            [f"fmi{fmi}_slave.c"]
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            z.extractall(tmp_path / model)
        for f in (f"sources/fmi{fmi}_slave.c", "sources/model.c", "sources/variables.c",
                  "sources/buildDescription.xml", f"sources/fmi{fmi}Functions.h"):
            assert f in names, f
        assert not any(n.startswith("resources/") for n in names)     # no Python inside
        folder = "linux64" if fmi == 2 else "x86_64-linux"
        so = tmp_path / model / "binaries" / folder / f"{model}.so"
        ldd = subprocess.run(["ldd", "-r", str(so)], capture_output=True, text=True)
        assert ldd.returncode == 0 and "python" not in ldd.stdout + ldd.stderr
        assert "undefined symbol" not in ldd.stdout + ldd.stderr


def test_sources_compile_elsewhere_with_fmpy(native_fmus, tmp_path):
    """A user's tool compiles the FMU from sources/ alone: fmpy's build of the extracted
    FMU (binaries removed) gives a binary that runs the same loop."""
    from cosim.fmus.native import _compile

    rebuilt = {}
    for model, path in native_fmus.items():
        unzip = tmp_path / model
        with zipfile.ZipFile(path) as z:
            z.extractall(unzip)
        for so in (unzip / "binaries").rglob("*"):
            if so.is_file():
                so.unlink()
        _compile(unzip, tmp_path / f"build-{model}", model)
        out = tmp_path / f"{model}.fmu"
        with zipfile.ZipFile(out, "w") as z:
            for f in unzip.rglob("*"):
                if f.is_file():
                    z.write(f, f.relative_to(unzip).as_posix())
        rebuilt[model] = out
    s = scenarios.load("sim3")
    a, _ = simulate(s, "adaptive", native_fmus, stop=1.0)
    b, _ = simulate(s, "adaptive", rebuilt, stop=1.0)
    assert _worst(a, b) == 0.0


# -- refusals ---------------------------------------------------------------------------------
REFUSALS = [
    ("plant", {"I_2": -1.0}, "IWIPPlant: parameter I_2 = -1.0 must be > 0"),
    ("plant", {"r2": -0.1}, "IWIPPlant: parameter r2 = -0.1 must be >= 0"),
    ("plant", {"m": float("nan")}, "IWIPPlant: parameter m = nan must be finite"),
    ("plant", {"dM22": -5000.0}, "IWIPPlant: M^-1 + dM leading minor 2 = "),
    ("plant", {"q1_0": float("inf")}, "IWIPPlant: initial value q1_0 = inf must be finite"),
    ("plant", {"q2_0": 2e8}, "IWIPPlant: initial state (0.2, 200000000.0, 0.0, 0.0) is outside"),
    ("controller", {"Kv": -1.0}, "AdaptiveIDAPBC: the design fails: Kv > 0 (leading minor 1) "
     "= -1 must be > 0"),
    ("controller", {"phi": 7}, "AdaptiveIDAPBC: phi = 7 is not a regressor code (0 none, 1, 2, 3)"),
    ("controller", {"phi": 2, "K": 0.0}, "AdaptiveIDAPBC: K = 0.0 must be > 0 when adaptation "
     "is on"),
    ("controller", {"input_coordinates": 2}, "AdaptiveIDAPBC: input_coordinates = 2 must be 0"),
    ("controller", {"theta_hat_0": float("inf")}, "AdaptiveIDAPBC: theta_hat_0 = inf must be "
     "finite"),
]


@pytest.mark.parametrize("comp, values, words", REFUSALS)
def test_invalid_parameters_are_refused_with_the_pythonfmu_message(native_pairs, comp,
                                                                   values, words):
    """The native FMU returns fmi2Error (fmi3Error) from ExitInitializationMode (the
    pythonfmu FMU logs and returns OK, as pythonfmu cannot return an error there); both log
    the same message, which the master reports."""
    fmus, native_fmus = native_pairs
    loop = loop_mod.get("iwip")
    messages = {}
    for runtime, pair in (("python", fmus), ("native", native_fmus)):
        sim = CoSimulation(loop.component_fmus(pair), list(loop.connections), {comp: values})
        with pytest.raises(MasterError) as err:
            sim.run(stop=0.01, step=1e-3)
        messages[runtime] = str(err.value)
        assert "initialization refused" in messages[runtime] and words in messages[runtime]
    assert messages["python"] == messages["native"]


def _instance(path):
    """``(fmu, vr, messages)``: an instantiated FMU whose error messages are collected."""
    from fmpy import extract

    md = read_model_description(str(path))
    unzip = _UNZIPPED.setdefault(str(path), extract(str(path)))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fuzz")
    messages = []

    def log(env, name, status, category, message):
        if status > 1:
            messages.append(message.decode("utf-8", "replace"))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    fmu.instantiate(callbacks=cb, loggingOn=True)
    fmu._keep = (cb, log)
    return fmu, {v.name: v for v in md.modelVariables}, messages


_UNZIPPED = {}


def _call(fmu, name, *args):
    """The raw status of an fmi2 function (fmpy raises on error; the fuzz wants the status)."""
    return fmu._functions[name](fmu.component, *args)


def _set(fmu, var, value):
    vr = (c_uint * 1)(var.valueReference)
    if var.type == "Real":
        return _call(fmu, "fmi2SetReal", vr, 1, (c_double * 1)(value))
    if var.type == "Integer":
        return _call(fmu, "fmi2SetInteger", vr, 1, (c_int * 1)(int(value)))
    return _call(fmu, "fmi2SetBoolean", vr, 1, (c_int * 1)(int(bool(value))))


def _outputs(fmu, variables):
    outs = [v for v in variables.values() if v.causality == "output"]
    buf = (c_double * len(outs))()
    status = _call(fmu, "fmi2GetReal", (c_uint * len(outs))(*[v.valueReference for v in outs]),
                   len(outs), buf)
    return status, list(buf)


def _trace(path, case):
    """What an FMU does with one fuzz case: statuses classified as ok/refused (refused: a
    status above warning or an error message), the last message of each call, outputs."""
    fmu, variables, messages = _instance(path)
    out = []
    try:
        _call(fmu, "fmi2SetupExperiment", 0, c_double(0.0), c_double(0.0), 0, c_double(0.0))
        for name, value in case["parameters"].items():
            _set(fmu, variables[name], value)
        _call(fmu, "fmi2EnterInitializationMode")
        for step, (inputs, h) in enumerate([(None, None)] + case["steps"]):
            if step == 0:
                del messages[:]
                status = _call(fmu, "fmi2ExitInitializationMode")
            else:
                for name, value in inputs.items():
                    _set(fmu, variables[name], value)
                del messages[:]
                status = _call(fmu, "fmi2DoStep", c_double(case["t"][step - 1]), c_double(h), 1)
            refused = status > 1 or bool(messages)
            said = messages[-1] if messages else ""
            gstatus, values = _outputs(fmu, variables)
            out.append((refused, said, values))
            if refused:
                break
    finally:
        release(fmu)
    return out


def _cases(n, seed, fmus):
    rng = random.Random(seed)
    loop = loop_mod.get("iwip")
    iface = loop.interface(fmus)
    bad = [0.0, -1.0, float("nan"), float("inf"), -float("inf"), 1e300]
    cases = []
    for i in range(n):
        comp = rng.choice(("plant", "controller"))
        params = {}
        for name, var in iface[comp].items():
            if var.causality != "parameter" or rng.random() > 0.3:
                continue
            if var.type == "Real":
                r = rng.random()
                base = var.start if var.start else 0.1
                params[name] = (rng.choice(bad) if r < 0.05 else
                                base * rng.uniform(0.5, 1.5) if r < 0.85 else
                                rng.uniform(-1.0, 1.0))
            elif var.type == "Integer":
                params[name] = rng.choice([0, 1, 2, 3, 3, 2, 1, 7, -1])
            else:
                params[name] = rng.random() < 0.7
        inputs = [v for v in iface[comp].values() if v.causality == "input"]
        steps, t = [], [0.0]
        for k in range(3):
            h = rng.choice([1e-3, 1e-3, 1e-3, 1e-3, 5e-3, rng.uniform(1e-4, 0.05), 1e4])
            u = {}
            for v in inputs:
                r = rng.random()
                u[v.name] = (rng.choice(bad) if r < 0.05 else rng.gauss(0.0, 0.3) if r < 0.9
                             else rng.gauss(0.0, 50.0))
            steps.append((u, h))
            t.append(t[-1] + h)
        cases.append({"component": comp, "parameters": params, "steps": steps, "t": t})
    return cases


def _fuzz(fmus, native_fmus, n, seed, overflows=None):
    """Refused cases of ``n``; ``overflows`` collects the message pairs of refusals for an
    overflow, where the runtimes may name different reasons: Python's ``x**2`` raises
    OverflowError where C's pow gives inf, so a configuration with a parameter of 1e300 is
    refused by both, at the same call, the native FMU for the condition the inf fails."""
    loop = loop_mod.get("iwip")
    refusals = 0
    overflows = [] if overflows is None else overflows
    for i, case in enumerate(_cases(n, seed, fmus)):
        model = loop.components[case["component"]]
        a = _trace(fmus[model], case)
        b = _trace(native_fmus[model], case)
        assert len(a) == len(b), (i, case, a, b)
        for (ra, ma, va), (rb, mb, vb) in zip(a, b):
            assert ra == rb, (i, case, ma, mb)
            if "overflow" not in ma + mb and "Overflow" not in ma + mb:
                assert ma == mb, (i, case)       # the reason too, but for overflows (below)
            elif ma != mb:
                overflows.append((ma, mb))
            assert all(math.isfinite(x) for x in vb), (i, case, vb)       # no silent NaN
            if not ra:
                np.testing.assert_allclose(vb, va, rtol=1e-12, atol=1e-300, err_msg=str(i))
        refusals += a[-1][0]
    return refusals


def test_fuzz_both_runtimes_agree(fmus, native_fmus):
    """300 seeded cases (parameters, bad values, integer codes, inputs, step sizes up to a
    refused 1e4 s): the same refusals at the same calls with the same messages, outputs
    equal to 1e-12 where both accept, no non-finite output. Measured: 197 of the 300 cases
    end refused; 1 names a different reason (an overflow, see _fuzz)."""
    overflows = []
    refused = _fuzz(fmus, native_fmus, 300, seed=13, overflows=overflows)
    assert 100 < refused < 280                       # the generator hits both outcomes
    assert len(overflows) <= 3


@pytest.mark.slow
def test_fuzz_both_runtimes_agree_on_2000_cases(fmus, native_fmus):
    """Measured: 1294 of 2000 end refused; 1 names a different reason (an overflow)."""
    overflows = []
    refused = _fuzz(fmus, native_fmus, 2000, seed=2026, overflows=overflows)
    assert 600 < refused < 1800
    assert len(overflows) <= 20


# -- FMU state --------------------------------------------------------------------------------
def test_state_rollback_and_serialization_reproduce_a_run_bit_for_bit(native_pairs):
    native_fmus = native_pairs[1]
    params = {"A": 0.8, "phi": 1, "K": 1.08, "adaptive": True}
    plant, pv = open_fmu(native_fmus["IWIPPlant"], "p", {k: v for k, v in params.items()
                                                          if k == "A"})
    ctrl, cv = open_fmu(native_fmus["AdaptiveIDAPBC"], "c", {k: v for k, v in params.items()
                                                              if k != "A"})
    x = ("q1", "q2", "p1", "p2")

    def run(k, t0):
        return step_pair(plant, pv, ctrl, cv, x, k, t0)

    try:
        run(100, 0.0)
        saved = (plant.getFMUstate(), ctrl.getFMUstate())
        blobs = (plant.serializeFMUstate(saved[0]), ctrl.serializeFMUstate(saved[1]))
        first = run(200, 0.1)
        plant.setFMUstate(saved[0])
        ctrl.setFMUstate(saved[1])
        assert run(200, 0.1) == first
        plant.setFMUstate(plant.deSerializeFMUstate(blobs[0]))
        ctrl.setFMUstate(ctrl.deSerializeFMUstate(blobs[1]))
        assert run(200, 0.1) == first
        plant.setReal([pv["u"]], [float("nan")])
        with pytest.raises(Exception):
            plant.doStep(0.3, 1e-3)                  # fmi2Error
        plant.setFMUstate(saved[0])                  # a rollback after the refusal
        ctrl.setFMUstate(saved[1])
        assert run(200, 0.1) == first
        with pytest.raises(Exception):
            plant.deSerializeFMUstate(bytes(blobs[0][:-1]))   # a truncated state: refused
    finally:
        release(plant)
        release(ctrl)


# -- hosts without Python -----------------------------------------------------------------------
from cosim.running import external
from cosim.fmus import ssp

STOP, STEP = 2.0, 1e-3
STATES = ("q1", "q2", "theta_hat")


@pytest.fixture(scope="module")
def jacobi_native(native_fmus):
    """sim2 adaptive in our master, Jacobi order (the engines' order), native pair."""
    return simulate(scenarios.load("sim2"), "adaptive", native_fmus, stop=STOP,
                    order="jacobi")[0]


def _scale(x):
    return max(1.0, float(np.max(np.abs(x))))


@pytest.mark.skipif(not external.available("ecos"), reason="ecospy or Debian's libtbb12 missing")
@pytest.mark.parametrize("parameter_set", ["sim2", None])
def test_ecos_binary_runs_the_native_ssp_with_nothing_preloaded(native_fmus, jacobi_native,
                                                                tmp_path, parameter_set):
    """The ecos command line (a C++ host, no interpreter, LD_PRELOAD unset) runs the native
    package, with its parameter set and without one, and gives our master's Jacobi run to
    the six decimals of its CSV. Without a parameter set the native FMUs start from the
    start values compiled into them (the nominal plant) unless ecos applies the .ssv, so
    that run is sim2 only with the set; without it, the nominal closed loop."""
    package = ssp.export_ssp(scenarios.load("sim2"), tmp_path / "sim2.ssp", native_fmus)
    ec = external.run_ecos_cli(package, STOP, STEP, parameter_set, tmp_path, preload=False)
    n = len(ec)
    assert n >= 1999
    if parameter_set:
        for name in STATES:
            assert np.max(np.abs(ec[name] - jacobi_native[name][:n])) <= 5.1e-7, name
    else:
        nominal = simulate(scenarios.load("sim1"), "standard", native_fmus, stop=STOP,
                           order="jacobi")[0]
        assert np.max(np.abs(ec["q1"] - nominal["q1"][:n])) <= 5.1e-7


@pytest.mark.skipif(not external.available("libcosim"), reason="libcosimpy not installed")
def test_libcosim_runs_the_native_pair(native_fmus, jacobi_native):
    lc = external.isolated(external.run_libcosim, native_fmus, scenarios.load("sim2"),
                           "adaptive", STOP, STEP)
    jac = jacobi_native[1:]
    for name in STATES + ("u",):
        assert np.max(np.abs(lc[name] - jac[name])) < 1e-12 * _scale(jac[name]), name


@pytest.mark.skipif(not external.available("ecos"), reason="ecospy or Debian's libtbb12 missing")
def test_ecospy_runs_the_native_pair(native_fmus, jacobi_native):
    ec = external.isolated(external.run_ecos, native_fmus, scenarios.load("sim2"), "adaptive",
                           STOP, STEP)
    for name in STATES:
        assert np.max(np.abs(ec[name] - jacobi_native[name])) < 1e-12 * _scale(
            jacobi_native[name]), name


def test_fmpy_simulate_fmu_runs_each_native_fmu(native_fmus):
    """fmpy's own simulate_fmu on each native FMU alone (inputs held at their start values):
    the plant falls from q1 = 0.2 as the uncontrolled pendulum does in our master, and the
    controller's u is the law at the zero state."""
    from fmpy import simulate_fmu

    res = simulate_fmu(str(native_fmus["IWIPPlant"]), stop_time=1.0, output_interval=1e-3)
    ref = simulate(scenarios.load("sim1"), "standard", native_fmus, stop=1.0)[0]
    assert res["q1"][0] == pytest.approx(0.2) and res["q1"][-1] > 0.3
    free = CoSimulation({"plant": native_fmus["IWIPPlant"]}, [], {}).run(1.0, 1e-3).merged()
    np.testing.assert_allclose(res["q1"], free["q1"][:len(res)], rtol=1e-12)
    assert not np.allclose(free["q1"], ref["q1"])         # the controller matters
    ctrl = simulate_fmu(str(native_fmus["AdaptiveIDAPBC"]), stop_time=0.01,
                        output_interval=1e-3)
    assert np.all(ctrl["u"] == 0.0)                         # u_ida(0) = 0


def test_fmpy_container_fmu_runs_the_native_pair(native_fmus, tmp_path):
    """The closed loop as one fmpy container FMU (fmpy's C container binary stepping the
    two native FMUs, parameters of sim2's adaptive run as its start values), simulated by
    fmpy.simulate_fmu: it gives our Gauss-Seidel master's run of the same pair (measured:
    equal to the last bit on q1, q2, u, theta_hat over 2 s)."""
    from fmpy import simulate_fmu

    s = scenarios.load("sim2")
    path = external.container_fmu(s, "adaptive", native_fmus, tmp_path / "sim2.fmu")
    res = simulate_fmu(str(path), stop_time=STOP, output_interval=STEP, step_size=STEP)
    ours = simulate(s, "adaptive", native_fmus, stop=STOP)[0]
    for name in ("q1", "q2", "u", "theta_hat"):
        comp = "controller" if name in ("u", "theta_hat") else "plant"
        np.testing.assert_allclose(res[f"{comp}.{name}"], ours[name], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("name", ["flexible_joint_friction", "reaction_wheel_disturbance"])
def test_described_systems_native_fmus_equal_their_pythonfmu_fmus(native_fmus, tmp_path, name):
    """The other systems' FMUs built both ways (`idapbc build --system NAME --runtime
    native`): their closed loops are equal bit for bit over 2 s, both runs."""
    from cosim.fmus.build import build_fmus

    s = scenarios.load(name)
    py = build_fmus(tmp_path / "py", loop=s.loop)
    nat = build_fmus(tmp_path / "nat", loop=s.loop, runtime="native")
    for run in s.runs:
        a, ra = simulate(s, run, py, stop=2.0)
        b, rb = simulate(s, run, nat, stop=2.0)
        assert ra.status == rb.status == "ok"
        assert max(float(np.max(np.abs(a[k] - b[k])) / max(1.0, float(np.max(np.abs(a[k])))))
                   for k in ("u", "theta_hat", "Hd", "yd")) == 0.0


@pytest.mark.skipif(not external.available("ecos"), reason="ecospy or Debian's libtbb12 missing")
def test_ecos_binary_runs_the_native_fmi3_ssp_with_nothing_preloaded(native_fmus3,
                                                                     jacobi_native, tmp_path):
    """The FMI 3.0 native pair in an SSP package, run by the ecos command line without any
    interpreter: our master's Jacobi run of the FMI 2.0 native pair, to the CSV's digits."""
    package = ssp.export_ssp(scenarios.load("sim2"), tmp_path / "sim2.ssp", native_fmus3)
    ec = external.run_ecos_cli(package, STOP, STEP, "sim2", tmp_path, preload=False)
    n = len(ec)
    assert n >= 1999
    for name in STATES:
        assert np.max(np.abs(ec[name] - jacobi_native[name][:n])) <= 5.1e-7, name


def test_native_controller_in_physical_input_coordinates(fmus, native_pairs):
    """input_coordinates = 1, the plant wired by theta1, theta2 and their rates: the native
    pair gives the pythonfmu pair's loop in those coordinates (and the q, p loop to 1e-9)."""
    from cosim.systems.iwip import LOOP

    py, nat = native_pairs
    s = scenarios.load("sim2")
    physical = [(f"plant.{v}", f"controller.{v}") for v in
                ("theta1", "theta2", "dtheta1", "dtheta2")] + [("controller.u", "plant.u")]
    runs = {}
    for name, pair in (("python", py), ("native", nat)):
        params = LOOP.parameters(s, "adaptive", fmus)
        ctrl = dict(params["controller"], input_coordinates=1)
        sim = CoSimulation({"plant": pair["IWIPPlant"], "controller": pair["AdaptiveIDAPBC"]},
                           physical, {"plant": params["plant"], "controller": ctrl})
        runs[name] = sim.run(stop=3.0, step=1e-3).merged()
    qp = simulate(s, "adaptive", nat, stop=3.0)[0]
    for v in ("q1", "q2", "p1", "p2", "u", "theta_hat"):
        np.testing.assert_allclose(runs["native"][v], runs["python"][v], rtol=1e-12,
                                   atol=1e-15)
        np.testing.assert_allclose(runs["native"][v], qp[v], rtol=1e-9, atol=1e-12)

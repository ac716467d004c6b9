"""The systems with an inertia M(q) or an input matrix G(q) (ball and beam, the three
cart-poles, TORA) in both runtimes and both FMI versions: each system's FMUs built four ways
(pythonfmu FMI 2.0, pythonfmu3 FMI 3.0, native C FMI 2.0 and FMI 3.0) declare the same
variables with the same units and run each of its scenarios, both laws, to the same recorded
columns bit for bit (first second of each run, so the test stays fast; the generated Python
and C compute the same functions, and both bindings serve the same slave logic). The
controllers' outputs read in initialisation mode, before any input is set, are the law at
the start values in every variant. And the units the FMUs declare follow each coordinate's
unit (m or rad): the state, its velocity and momentum, the friction and the disturbance on
it, the input, the inverse-inertia perturbation."""
import math
import shutil

import numpy as np
import pytest
from fmpy import extract, read_model_description

from controller import system as system_mod
from cosim import scenarios
from cosim.running.runner import simulate
from tests import paths

SYSTEMS = {"ball_and_beam": ("ball_and_beam_regulation", "ball_and_beam_disturbance"),
           "cart_pole": ("cart_pole_regulation", "cart_pole_disturbance"),
           "cart_pole_physical": ("cart_pole_physical_regulation",
                                  "cart_pole_physical_disturbance"),
           "cart_pole_pfl": ("cart_pole_pfl_regulation", "cart_pole_pfl_disturbance"),
           "tora": ("tora_regulation", "tora_disturbance")}
#: (runtime, FMI version) of each variant; the first is the one the others are held to.
VARIANTS = {"python2": ("python", 2), "python3": ("python", 3),
            "native2": ("native", 2), "native3": ("native", 3)}
STOP = 1.0          # s of each run (1000 communication steps at the scenarios' 1 ms)


@pytest.fixture(scope="module")
def built(described_fmus):
    """``get(system)`` -> ``{variant: {model: path}}``, each system built once, four ways."""
    if paths.c_compiler() is None:
        pytest.skip("no C compiler for the native FMUs (Debian: apt-get install gcc)")

    def get(system):
        return {v: described_fmus(system, fmi=fmi, runtime=runtime)
                for v, (runtime, fmi) in VARIANTS.items()}
    return get


def _interface(path):
    md = read_model_description(str(path))
    return [(v.name, v.causality, v.variability, v.type, v.unit, v.start)
            for v in md.modelVariables if v.name != "time"]


@pytest.mark.parametrize("system", list(SYSTEMS))
def test_the_four_variants_declare_the_same_interface(built, system):
    fmus = built(system)
    for model, path in fmus["python2"].items():
        ref = _interface(path)
        for variant, paths in fmus.items():
            got = _interface(paths[model])
            # FMI 3.0 names the types Float64 / Int32, FMI 2.0 Real / Integer
            norm = {"Float64": "Real", "Int32": "Integer"}
            got = [(n, c, va, norm.get(t, t), u, s) for n, c, va, t, u, s in got]
            assert [x[:3] + x[4:5] for x in got] == [x[:3] + x[4:5] for x in ref], \
                (variant, model)
            assert [x[3] for x in got] == [norm.get(x[3], x[3]) for x in ref], (variant, model)


#: The variants compared with the pythonfmu FMI 2.0 FMUs.
COMPARED = [v for v in VARIANTS if v != "python2"]


@pytest.fixture(scope="module")
def reference_runs(built):
    cache = {}

    def get(system, name, run):
        if (name, run) not in cache:
            s = scenarios.load(name)
            data, res = simulate(s, run, built(system)["python2"], stop=STOP)
            assert res.status == "ok", (run, res.message)
            assert len(data) == round(STOP / s.step) + 1
            assert np.ptp(data["u"]) > 0.0 and np.ptp(data["q1"]) > 0.0   # the loop moved
            cache[name, run] = data
        return cache[name, run]
    return get


@pytest.mark.parametrize("variant", COMPARED)
@pytest.mark.parametrize("system, name", [(s, n) for s, names in SYSTEMS.items()
                                          for n in names])
def test_both_runtimes_and_both_fmi_versions_run_the_same_columns(built, reference_runs,
                                                                  system, name, variant):
    """Every recorded column of both runs equals the pythonfmu FMI 2.0 run's, bit for bit."""
    s = scenarios.load(name)
    for run in s.runs:
        ref = reference_runs(system, name, run)
        data, res = simulate(s, run, built(system)[variant], stop=STOP)
        assert (res.status, len(data)) == ("ok", len(ref)), (run, res.message)
        assert data.dtype.names == ref.dtype.names
        for column in ref.dtype.names:
            np.testing.assert_array_equal(data[column], ref[column], err_msg=f"{run} {column}")


def _initial_outputs(path):
    """The controller's (u, u_ida, u_adapt, theta_hat, Hd, yd) read in initialisation mode,
    nothing set: the law at the start values of the parameters and inputs."""
    md = read_model_description(str(path))
    unzipped = extract(str(path))
    names = ("u", "u_ida", "u_adapt", "theta_hat", "Hd", "yd")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    if md.fmiVersion.startswith("3"):
        from fmpy.fmi3 import FMU3Slave as Slave
    else:
        from fmpy.fmi2 import FMU2Slave as Slave
    fmu = Slave(guid=md.guid, unzipDirectory=unzipped,
                modelIdentifier=md.coSimulation.modelIdentifier, instanceName="c")
    try:
        fmu.instantiate()
        if md.fmiVersion.startswith("3"):
            fmu.enterInitializationMode(startTime=0.0)
            out = fmu.getFloat64([vr[n] for n in names])
        else:
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            out = fmu.getReal([vr[n] for n in names])
        fmu.exitInitializationMode()
        fmu.terminate()
    finally:
        fmu.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)
    return out


@pytest.mark.parametrize("variant", COMPARED)
@pytest.mark.parametrize("system", list(SYSTEMS))
def test_controller_outputs_in_initialisation_mode_are_the_same(built, system, variant):
    """Every input starts at 0 (the target), so u = u_ida = 0 and Hd = Vd(q*), in every
    variant; a law evaluated from anything else (an unset flag, memory not cleared) shows
    here before the first step."""
    fmus = built(system)
    model = next(m for m in fmus["python2"] if m.endswith("IDAPBC"))
    ref = _initial_outputs(fmus["python2"][model])
    assert ref[0] == 0.0 and math.isfinite(ref[4])
    assert _initial_outputs(fmus[variant][model]) == ref


# What a quantity's unit is on a coordinate in rad or in m (an FMU unit; "1" where the FMU
# unit table, fmu_src/fmu_units.py UNITS, has no N or N.s/m: the description says the unit
# in words, and the cart-pole's partially linearised model is normalised anyway).
FORCE = {"rad": {"N.m"}, "m": {"N", "1"}}
FRICTION = {"rad": {"N.m.s/rad"}, "m": {"N.s/m", "1"}}
INVERSE_INERTIA = {("rad", "rad"): "1/(kg.m2)", ("m", "m"): "1/kg", ("m", "rad"): "1/(kg.m)",
                   ("rad", "m"): "1/(kg.m)"}


def _described(system):
    return system_mod.load(paths.SYSTEMS / f"{system}.toml")


def _actuated(s):
    """Index of the coordinate the input acts on (G = e_k)."""
    (k,) = [i for i in range(len(s.q)) if s.G[i, 0] != 0]
    return k


@pytest.mark.parametrize("system", list(SYSTEMS))
def test_state_units_follow_the_coordinates(built, system):
    s = _described(system)
    fmus = built(system)["python2"]
    plant, controller = (_units(fmus[m]) for m in sorted(fmus, key=lambda m: "IDAPBC" in m))
    for i, (q, p) in enumerate(zip(s.q, s.p)):
        unit, velocity, momentum = s.unit(i)
        assert (plant[q.name], plant[f"{q.name}_0"], plant[f"d{q.name}"]) == \
            (unit, unit, velocity), q.name
        assert (plant[p.name], plant[f"{p.name}_0"]) == (momentum, momentum), p.name
        assert (controller[q.name], controller[p.name]) == (unit, momentum), q.name


@pytest.mark.parametrize("system", list(SYSTEMS))
def test_friction_and_disturbance_units_follow_their_coordinate(built, system):
    """The friction R[k, k] on coordinate k and the input disturbance's amplitude (acting where
    G does) carry a unit per radian only on a coordinate in rad; the amplitude is in the
    input's declared unit where the description declares one (the PFL cart-pole: m/s2)."""
    s = _described(system)
    plant = _units(next(p for m, p in built(system)["python2"].items() if "IDAPBC" not in m))
    for k in range(len(s.q)):
        for name in (str(x) for x in s.R[k, k].free_symbols):
            assert plant[name] in FRICTION[s.units[k]], (name, s.units[k])
    # G(q1) of the partially linearised cart-pole acts on an angle and a length: unit "1"
    acted = {s.units[i] for i in range(len(s.q)) if s.G[i, 0] != 0}
    expected = FORCE[acted.pop()] if len(acted) == 1 else {"1"}
    if s.input_units:
        expected = {s.input_units[0]}
    for case in s.uncertainty:
        if case.kind == "input":
            assert plant[case.theta] in expected, (case.theta, s.units)


def test_the_input_unit_follows_the_actuated_coordinate(built):
    s = _described("cart_pole")
    fmus = built("cart_pole")["python2"]
    plant, controller = (_units(fmus[m]) for m in sorted(fmus, key=lambda m: "IDAPBC" in m))
    expected = FORCE[s.units[_actuated(s)]]
    assert plant["u"] in expected and controller["u"] in expected


@pytest.mark.parametrize("system", list(SYSTEMS))
def test_inverse_inertia_perturbation_units_follow_the_coordinates(built, system):
    s = _described(system)
    plant = _units(next(p for m, p in built(system)["python2"].items() if "IDAPBC" not in m))
    for i in range(len(s.q)):
        for j in range(i, len(s.q)):
            assert plant[f"dM{i + 1}{j + 1}"] == INVERSE_INERTIA[s.units[i], s.units[j]], (i, j)


def _units(path):
    return {v.name: v.unit for v in read_model_description(str(path)).modelVariables}

"""The C step loop (cosim.core.native_loop) against the Python loop (cosim.core.steploop): the
same FMI calls, so the same results bit for bit (every recorded value, status, message and
step count), in both master orders and FMI versions, with the stop condition, FMU errors and
FMUs reset and reused between runs."""
import copy
import dataclasses
import warnings

import numpy as np
import pytest

from cosim import scenarios
from cosim.core import bindings, native_loop, steploop
from cosim.core.pool import pool
from cosim.core.master import C_LOOP, JACOBI, PYTHON_LOOP, CoSimulation, MasterError
from cosim.running import parts as run_parts

THESIS = [n for n in scenarios.available() if scenarios.load(n).system == "iwip"]
OTHERS = [n for n in scenarios.available() if scenarios.load(n).system != "iwip"]


def _both(sim, stop, step, stop_when=None, **kw):
    """``{loop: RunResult}`` of the same CoSimulation in the Python and the C loop."""
    return {mode: dataclasses.replace(sim, step_loop=mode, **kw).run(stop, step,
                                                                      stop_when=stop_when)
            for mode in (PYTHON_LOOP, C_LOOP)}


def _assert_same(results):
    a, b = results[PYTHON_LOOP], results[C_LOOP]
    assert (a.status, a.message, a.steps) == (b.status, b.message, b.steps)
    assert a.outputs.keys() == b.outputs.keys()
    for comp in a.outputs:
        assert a.outputs[comp].dtype == b.outputs[comp].dtype
        assert a.outputs[comp].tobytes() == b.outputs[comp].tobytes(), comp


def _scenario_runs(name, fmus, stop=2.0, order=None):
    s = scenarios.load(name)
    for run in s.runs:
        sim = CoSimulation.of(s.loop, s, run, fmus, order)
        res = _both(sim, min(stop, s.stop), s.step, run_parts.models(s.loop).stop_when)
        _assert_same(res)
        yield run, res[C_LOOP]


@pytest.mark.parametrize("name", THESIS)
def test_c_loop_equals_the_python_loop_on_every_thesis_scenario(native_fmus, name):
    """First 2 s of both runs, Gauss-Seidel, FMI 2.0: equal bit for bit."""
    assert [r.status for _, r in _scenario_runs(name, native_fmus)]


@pytest.mark.parametrize("name", ["sim2", "sim5", "sim8"])
def test_c_loop_equals_the_python_loop_in_fmi3_and_jacobi(native_fmus3, native_fmus, name):
    """The FMI 3.0 pair (Gauss-Seidel) and the FMI 2.0 pair in Jacobi order; sim5 falls,
    so the stop condition ends its runs in both loops at the same point."""
    for _, r in _scenario_runs(name, native_fmus3):
        assert r.steps > 0
    for _, r in _scenario_runs(name, native_fmus, order=JACOBI):
        assert r.steps > 0
    if name == "sim5":
        assert r.status == "stopped" and "exceeded" in r.message


@pytest.fixture(scope="module")
def other_native(described_fmus):
    """``get(loop)``: native FMI 2.0 FMUs of another system's loop."""
    return lambda loop: described_fmus(loop.name, runtime="native")


@pytest.mark.parametrize("name", ["cart_pole_regulation", "tora_disturbance"])
def test_c_loop_equals_the_python_loop_with_an_inertia_that_depends_on_q(other_native, name):
    """Two systems with M(q) (their own FMUs, other names and sizes): equal bit for bit."""
    loop = scenarios.load(name).loop
    assert [r.status for _, r in _scenario_runs(name, other_native(loop))]


@pytest.mark.slow
@pytest.mark.parametrize("name", THESIS + OTHERS)
def test_c_loop_equals_the_python_loop_over_the_full_horizon(native_fmus, other_native, name):
    loop = scenarios.load(name).loop
    fmus = native_fmus if loop.name == "iwip" else other_native(loop)
    assert [r.status for _, r in _scenario_runs(name, fmus, stop=float("inf"))]


def test_fmu_errors_give_the_python_loops_status_and_message(native_fmus):
    """A plant too stiff for its substep limit (r2 = 1e5: fmi2DoStep fails at t = 0) and an
    adaptation gain so large that the plant's state leaves its range in the third step: the
    same error rows and messages."""
    s = scenarios.load("sim2")
    sim = CoSimulation.of(s.loop, s, "adaptive", native_fmus)
    stiff = copy.deepcopy(sim.parameters)
    stiff["plant"]["r2"] = 1e5
    res = _both(sim, 1.0, 1e-3, parameters=stiff)
    _assert_same(res)
    assert res[C_LOOP].status == "error" and "fmi2DoStep at t = 0 s failed" in \
        res[C_LOOP].message and "RK4 substeps" in res[C_LOOP].message
    wild = copy.deepcopy(sim.parameters)
    wild["controller"]["K"] = 1e306
    res = _both(sim, 1.0, 1e-3, parameters=wild)
    _assert_same(res)
    assert res[C_LOOP].status == "error" and "left the sane range" in res[C_LOOP].message
    assert res[C_LOOP].steps == 2           # rows 0-2 recorded, the step from t = 2 ms failed


def test_reused_fmus_give_the_runs_of_fresh_ones(native_fmus, monkeypatch):
    """run(reuse=True): the second and third runs reset the same instances (one pool entry),
    and each result equals a run with freshly instantiated FMUs bit for bit."""
    pool().clear()
    s = scenarios.load("sim3")
    a = CoSimulation.of(s.loop, s, "adaptive", native_fmus)
    b = dataclasses.replace(a, parameters=copy.deepcopy(a.parameters))
    b.parameters["plant"]["q1_0"] = -0.4
    fresh = [sim.run(3.0, 1e-3).merged() for sim in (a, b)]
    made = []
    real = bindings.Component
    monkeypatch.setattr(bindings, "Component", lambda *args: made.append(args) or real(*args))
    reused = [sim.run(3.0, 1e-3, reuse=True).merged() for sim in (a, b, a)]
    assert len(made) == 2 and len(pool()) == 1
    assert [r.tobytes() for r in reused] == [f.tobytes() for f in fresh + fresh[:1]]
    assert fresh[0].tobytes() != fresh[1].tobytes()
    pool().clear()
    assert not len(pool())


def test_the_c_loop_can_run_pythonfmu_fmus_when_asked(fmus):
    """``step_loop="c"`` with the pythonfmu pair: the same results; ``auto`` keeps Python."""
    s = scenarios.load("sim2")
    sim = CoSimulation.of(s.loop, s, "adaptive", fmus)
    _assert_same(_both(sim, 1.0, 1e-3))
    comps = {name: bindings.Component(name, path) for name, path in sim.fmus.items()}
    try:
        assert not steploop.use_c_loop(sim.step_loop, comps)
        assert steploop.use_c_loop(C_LOOP, comps)
    finally:
        bindings.free_all(comps)


def test_without_a_compiler_auto_falls_back_and_c_says_why(native_fmus, monkeypatch):
    unavailable = native_loop.NativeLoopUnavailable("the C loop needs CMake: pip install cmake")

    def missing():          # as library(): the same failure on every call
        raise unavailable

    monkeypatch.setattr(native_loop, "library", missing)
    s = scenarios.load("sim2")
    sim = CoSimulation.of(s.loop, s, "adaptive", native_fmus)
    with pytest.warns(UserWarning, match="needs CMake.*Python step loop runs instead"):
        assert sim.run(0.01, 1e-3).status == "ok"
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # said once per process
        sim.run(0.01, 1e-3)
    with pytest.raises(MasterError, match="needs CMake"):
        dataclasses.replace(sim, step_loop=C_LOOP).run(0.01, 1e-3)
    with pytest.raises(MasterError, match="unknown step loop 'fast'"):
        dataclasses.replace(sim, step_loop="fast").run(0.01, 1e-3)


def test_the_library_is_compiled_once_into_the_cache(tmp_path, monkeypatch):
    """A new cache directory gets one library named by the source's digest; loading it again
    compiles nothing."""
    monkeypatch.setenv("IDAPBC_CACHE", str(tmp_path))
    monkeypatch.setattr(native_loop, "_LIBRARY", [])
    native_loop.library()
    built = list(tmp_path.glob("native_loop-*"))
    assert len(built) == 1 and native_loop._digest() in built[0].name
    stamp = built[0].stat().st_mtime_ns
    monkeypatch.setattr(native_loop, "_LIBRARY", [])
    monkeypatch.setattr(native_loop, "_compile", lambda target: pytest.fail("compiled again"))
    native_loop.library()
    assert built[0].stat().st_mtime_ns == stamp


def test_the_floor_times_the_bare_calls_and_reports_a_failing_one(native_fmus):
    """CoSimulation.floor: 1000 steps of the pair's bare FMI calls take a positive time
    (the bench's C floor row); a plant whose step fails (r2 = 1e5) fails the floor."""
    s = scenarios.load("sim2")
    sim = CoSimulation.of(s.loop, s, "adaptive", native_fmus)
    assert 0.0 < sim.floor(1.0, 1e-3) < 1.0
    stiff = copy.deepcopy(sim.parameters)
    stiff["plant"]["r2"] = 1e5
    with pytest.raises(MasterError, match="the FMI floor failed with status 3"):
        dataclasses.replace(sim, parameters=stiff).floor(1.0, 1e-3)


def test_the_settling_event_ends_both_loops_at_the_same_point(native_fmus):
    """sim3's adaptive run from q1(0) = 0.2 with roa's settling event (certificate.settle_spec,
    the band of q1(0) = 0.2): both loops end with status "settled" at the same step, with the
    same message and records bit for bit; with levels of 0 J the event never fires and the
    run reaches its stop."""
    from cosim.studies import certificate, sweep_points

    s = scenarios.load("sim3")
    spec = certificate.settle_spec(s)
    event = sweep_points.settle_event(spec, {"plant.q1_0": 0.2}, 20.0, s.step)
    sim = CoSimulation.of(s.loop, s, "adaptive", native_fmus)
    res = {mode: dataclasses.replace(sim, step_loop=mode).run(
        20.0, s.step, stop_when=run_parts.models(s.loop).stop_when, settle_when=event)
        for mode in (PYTHON_LOOP, C_LOOP)}
    _assert_same(res)
    assert res[C_LOOP].status == "settled" and 0 < res[C_LOOP].steps < 20000
    never = dataclasses.replace(event, w_level=0.0, s_level=0.0)
    assert dataclasses.replace(sim, step_loop=C_LOOP).run(
        2.0, s.step, settle_when=never).status == "ok"

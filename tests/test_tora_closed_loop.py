"""The TORA in closed loop through its generated FMUs (docs/systems.md section 8): the
regulation scenario's measured outcome and the plant's RK4 step against solve_ivp. The
disturbance scenario (30 s) is marked slow."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim import scenarios
from cosim.core import metrics
from cosim.running import parts as run_parts
from cosim.running.runner import simulate


@pytest.fixture(scope="module")
def tora_fmus(described_fmus):
    return described_fmus("tora")


def _run(fmus, name, run):
    s = scenarios.load(name)
    data, res = simulate(s, run, fmus)
    return data, metrics.compute(data, s.loop.true_theta(s, fmus), res.status, run_parts.models(s.loop).target)


def test_regulation_as_measured(tora_fmus):
    """From the cart 25 mm off: both settle into 2 % of 25 mm (1.54 s, 1.85 s), crossing to
    -22 mm first; the friction estimate ends at 0.00629 against b_r = 0.002."""
    for run, settle in (("standard", 1.538), ("adaptive", 1.849)):
        _, m = _run(tora_fmus, "tora_regulation", run)
        assert m["verdict"] == "converged"
        assert m["settling_time"] == pytest.approx(settle, abs=0.02)
    assert m["final_theta_hat"] == pytest.approx(0.006291, rel=0.02)


@pytest.mark.slow
def test_disturbance_as_measured(tora_fmus):
    """The claim holds only partly: the rotor absorbs the disturbance, the cart stays within
    14 um under the standard law, and the estimate moves to 0.068 only (A = 0.5)."""
    _, std = _run(tora_fmus, "tora_disturbance", "standard")
    _, ada = _run(tora_fmus, "tora_disturbance", "adaptive")
    assert std["verdict"] == "converged" and std["ultimate_bound_q1"] < 2e-5
    assert ada["final_theta_hat"] == pytest.approx(0.06825, rel=0.02)


def test_the_plant_step_against_solve_ivp(tora_fmus):
    """One 1 ms plant step against solve_ivp at random states with rotor speeds to ~36 rad/s:
    below 1e-10 (3.7e-9 with 1 ms RK4 substeps; the description's rate = 150 1/s gives
    67 us substeps)."""
    from cosim import systems as loop_mod

    loop = loop_mod.get("tora")
    s = scenarios.load("tora_regulation")
    model = run_parts.models(loop).plant(loop.values(s, "standard", tora_fmus))
    rng = np.random.default_rng(4)
    for _ in range(50):
        x0 = np.concatenate([rng.uniform(-0.05, 0.05, 1), rng.uniform(-3, 3, 1),
                             rng.uniform(-0.2, 0.2, 1), rng.uniform(-0.02, 0.02, 1)])
        u = rng.uniform(-5, 5)
        step = model.step(0.0, tuple(x0), u, 1e-3)
        ref = solve_ivp(lambda t, x: model.rhs(t, *x, u), (0, 1e-3), x0, rtol=1e-12,
                        atol=1e-14, method="DOP853").y[:, -1]
        assert np.max(np.abs(np.array(step) - ref)) < 1e-10


@pytest.mark.parametrize("name", ["tora_regulation", "tora_disturbance"])
def test_the_plant_step_at_the_scenarios_fastest_states(tora_fmus, name):
    """The shipped scenarios spin the rotor to 142 rad/s in their first seconds, beyond the
    random states above: one 1 ms step from each run's 30 fastest recorded states, with that
    step's u, against solve_ivp: below 1e-10 (measured 1.1e-12 with rate = 150 1/s; 2.2e-10
    with rate = 40, which assumed 40 rad/s)."""
    from cosim import systems as loop_mod

    loop = loop_mod.get("tora")
    s = scenarios.load(name)
    for run in s.runs:
        data, res = simulate(s, run, tora_fmus, stop=3.0)
        assert res.status == "ok" and np.max(np.abs(data["dq2"])) > 100.0
        model = run_parts.models(loop).plant(loop.values(s, run, tora_fmus))
        x = np.column_stack([data[k] for k in ("q1", "q2", "p1", "p2")])
        for k in np.argsort(-np.abs(data["dq2"]))[:30]:
            t, u = data["time"][k], data["u"][k]
            step = model.step(t, tuple(x[k]), u, 1e-3)
            ref = solve_ivp(lambda tt, y: model.rhs(tt, *y, u), (t, t + 1e-3), x[k],
                            rtol=1e-13, atol=1e-15, method="DOP853").y[:, -1]
            assert np.max(np.abs(np.array(step) - ref)) < 1e-10

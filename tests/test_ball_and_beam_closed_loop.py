"""The ball and beam in closed loop through its generated FMUs (docs/systems.md section 6):
the scenarios' measured outcomes with the ball on the beam, the energy certificate
d/dt (Hd + (theta_hat - theta)^2 / 2K) = -Kv yd^2 to the sampling error, the plant's energy
balance H' = u q2' - b q2'^2 and its RK4 step against solve_ivp."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim import scenarios
from cosim.core import metrics
from cosim.running import parts as run_parts
from cosim.running.runner import simulate
from tests.test_cosim import certificate_residual

SCENARIOS = ("ball_and_beam_regulation", "ball_and_beam_disturbance")
BEAM = 0.5          # m, the description's region: the ball must stay within it


@pytest.fixture(scope="module")
def bb_fmus(described_fmus):
    return described_fmus("ball_and_beam")


@pytest.fixture(scope="module")
def runs(bb_fmus):
    cache = {}

    def get(name, run, **kw):
        key = (name, run, tuple(sorted(kw.items())))
        if key not in cache:
            s = scenarios.load(name)
            data, res = simulate(s, run, bb_fmus, **kw)
            cache[key] = (s, data, res)
        return cache[key]
    return get


def _metrics(s, data, res, fmus):
    return metrics.compute(data, s.loop.true_theta(s, fmus), res.status, run_parts.models(s.loop).target)


@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("run", ["standard", "adaptive"])
def test_the_ball_stays_on_the_beam(runs, name, run):
    """From 0.4 m at rest the ball never passes its start and dips at most 0.092 m past the
    pivot (the adaptive law under the disturbance); the beam turns less than 0.03 rad."""
    s, data, res = runs(name, run)
    assert res.status == "ok"
    assert np.max(data["q1"]) <= 0.4 + 1e-12 and np.min(data["q1"]) > -BEAM
    assert np.max(np.abs(data["q2"])) < 0.03


def test_regulation_as_measured(runs, bb_fmus):
    """Both laws settle in 7.08 s (2 % band) with 4.3 % overshoot; beam friction b = 0.05
    hardly acts (the beam hardly turns), and the friction estimate stays at -1.1e-4."""
    for run in ("standard", "adaptive"):
        m = _metrics(*runs("ball_and_beam_regulation", run), bb_fmus)
        assert m["verdict"] == "converged"
        assert m["settling_time"] == pytest.approx(7.08, abs=0.05)
        assert m["overshoot"] == pytest.approx(4.32, abs=0.05)
    m = _metrics(*runs("ball_and_beam_regulation", "adaptive"), bb_fmus)
    assert m["final_theta_hat"] == pytest.approx(-1.12e-4, rel=0.05)


def test_disturbance_is_compensated(runs, bb_fmus):
    """Standard: the ball keeps swinging (0.0556 m in the last 10 %); adaptive: settles in
    14.4 s, theta_hat -> 0.502 (A = 0.5)."""
    std = _metrics(*runs("ball_and_beam_disturbance", "standard"), bb_fmus)
    ada = _metrics(*runs("ball_and_beam_disturbance", "adaptive"), bb_fmus)
    assert std["verdict"] == "bounded"
    assert std["ultimate_bound_q1"] == pytest.approx(0.0556, rel=0.02)
    assert ada["verdict"] == "converged" and ada["settling_time"] == pytest.approx(14.4, abs=0.1)
    assert ada["final_theta_hat"] == pytest.approx(0.5, abs=0.005)


@pytest.mark.parametrize("name", SCENARIOS)
def test_energy_certificate_along_the_cosimulation(runs, bb_fmus, name):
    """W(t) - W(0) + int Kv yd^2 over 10 s: small against the dissipated energy and halving
    with h (the zero-order hold of u); with the wrong sign of theta it fails where the
    estimate moves (the disturbance; with the friction theta_hat stays near 0, so the sign
    of theta = b hardly changes W)."""
    res = {}
    for h in (1e-3, 5e-4):
        s, data, r = runs(name, "adaptive", step=h, stop=10.0)
        loop = s.loop
        values = loop.values(s, "adaptive", bb_fmus)
        theta, K = loop.true_theta(s, bb_fmus), values["controller"]["K"]
        resid, dissipated = certificate_residual(data, values["controller"]["Kv"],
                                                 theta, K)
        res[h] = np.max(np.abs(resid))
    assert res[1e-3] < 0.02 * dissipated
    np.testing.assert_allclose(res[1e-3] / res[5e-4], 2.0, rtol=0.15)
    if name == "ball_and_beam_disturbance":
        wrong, _ = certificate_residual(data, values["controller"]["Kv"], -theta, K)
        assert np.max(np.abs(wrong)) > 10 * res[5e-4]


def test_the_plants_energy_balance(runs):
    """H(t_k+1) - H(t_k) = u_k (q2(t_k+1) - q2(t_k)) - b int q2'^2 dt over each step (u held):
    the integrator's and the trapezoid's error only (b = 0.05)."""
    s, data, _ = runs("ball_and_beam_regulation", "standard")
    b = s.parameters["plant"]["b"]
    dH = np.diff(data["H"])
    supplied = data["u"][:-1] * np.diff(data["q2"])
    lost = b * 0.5 * np.diff(data["time"]) * (data["dq2"][1:] ** 2 + data["dq2"][:-1] ** 2)
    residual = dH - supplied + lost
    assert np.max(np.abs(residual)) < 1e-8 * max(1.0, np.sum(np.abs(supplied)))


def test_the_plant_step_against_solve_ivp(bb_fmus):
    """One RK4 step of h = 1 ms of the generated plant, u held, at random states on the beam:
    error below 1e-10 against solve_ivp (rtol 1e-12)."""
    from cosim import systems as loop_mod

    loop = loop_mod.get("ball_and_beam")
    s = scenarios.load("ball_and_beam_regulation")
    values = loop.values(s, "standard", bb_fmus)
    model = run_parts.models(loop).plant(values)
    rng = np.random.default_rng(3)
    for _ in range(50):
        x0 = np.concatenate([rng.uniform(-0.5, 0.5, 1), rng.uniform(-0.3, 0.3, 1),
                             rng.uniform(-2, 2, 2)])
        u = rng.uniform(-10, 10)
        step = model.step(0.0, tuple(x0), u, 1e-3)
        ref = solve_ivp(lambda t, x: model.rhs(t, *x, u), (0, 1e-3), x0, rtol=1e-12,
                        atol=1e-14, method="DOP853").y[:, -1]
        assert np.max(np.abs(np.array(step) - ref)) < 1e-10

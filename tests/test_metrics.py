"""cosim.metrics on signals with known answers."""
import math

import numpy as np
import pytest

from cosim import metrics

T = np.linspace(0.0, 10.0, 10001)                       # 1 ms samples


def _run(q1, u=None, q2=None, theta_hat=None):
    run = np.zeros(len(T), dtype=[(n, float) for n in ("time", "q1", "q2", "u", "theta_hat")])
    run["time"], run["q1"] = T, q1
    run["u"] = 0.0 if u is None else u
    run["q2"] = 0.0 if q2 is None else q2
    run["theta_hat"] = 0.0 if theta_hat is None else theta_hat
    return run


def test_decaying_exponential_settles_when_it_enters_the_2_percent_band():
    """q1 = 0.2 exp(-t): |q1| <= 0.02 * 0.2 from t = ln(50) = 3.912 s on."""
    m = metrics.compute(_run(0.2 * np.exp(-T)))
    assert m["settling_time"] == pytest.approx(math.log(1 / metrics.BAND), abs=1e-3)
    assert m["verdict"] == "converged" and m["fallen_at"] is None
    assert m["iae_q1"] == pytest.approx(0.2 * (1 - math.exp(-10.0)), rel=1e-6)
    assert m["overshoot"] == 0.0


def test_a_fall_is_dated_and_diverges():
    """q1 = 0.2 exp(t / 2) passes pi/2 at t = 2 ln(pi / 0.4) = 4.122 s."""
    m = metrics.compute(_run(0.2 * np.exp(T / 2)))
    assert m["fallen_at"] == pytest.approx(2 * math.log(math.pi / 0.4), abs=1e-3)
    assert m["verdict"] == "diverged"


def test_a_swing_up_that_arrives_and_stays_has_not_fallen():
    """From q1 = pi - 0.001 down to 0 as pi exp(-2 t): within pi/2 from t = ln(2)/2 on."""
    m = metrics.compute(_run((math.pi - 0.001) * np.exp(-2 * T)))
    assert m["fallen_at"] is None
    assert m["verdict"] == "converged"
    assert m["settling_time"] == pytest.approx(math.log(1 / metrics.BAND) / 2, abs=1e-3)


def test_a_swing_up_that_arrives_and_leaves_has_fallen_when_it_leaves():
    """q1 = pi - t until t = 3 (within pi/2 from t = pi/2), then falling through the upright
    at 2 rad/s: it leaves again where q1 = -pi/2."""
    q1 = np.where(T < 3.0, math.pi - T, math.pi - 3.0 - 2.0 * (T - 3.0))   # down, then past
    m = metrics.compute(_run(q1))
    arrive = math.pi - math.pi / 2                               # |q1| <= pi/2 from t = pi/2
    exit_ = 3.0 + (math.pi / 2 + math.pi - 3.0) / 2.0            # q1 = -pi/2 again
    assert arrive < 3.0 and m["fallen_at"] == pytest.approx(exit_, abs=1e-3)
    assert m["verdict"] == "diverged"


def test_a_run_that_never_arrives_has_fallen_from_the_start():
    m = metrics.compute(_run(np.full(len(T), 3.0)))
    assert m["fallen_at"] == 0.0 and m["verdict"] == "diverged"

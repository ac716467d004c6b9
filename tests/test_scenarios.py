"""Thesis simulations 3-11: each scenario's outcome asserted from measured values, and the
energy certificate (docs/design.md section 5) for the friction and inertia cases.

Where the thesis' claim is not reproduced, the test asserts what we measure; the reason is
in docs/reproduction.md. Scenarios with 120-400 s horizons are marked slow.
"""
import numpy as np
import pytest

from cosim.core import metrics
from cosim.running import reference
from cosim.running import parts as run_parts
from cosim import scenarios
from cosim.running.reference import make_law
from cosim.studies.report import energy_budget, stalled_estimate
from cosim.running.runner import simulate
from tests.test_cosim import certificate_residual
from tests import hand_iwip
from cosim.fmus.build import default_fmus

_CACHE = {}


@pytest.fixture(scope="module")
def measure(fmus):
    """``measure(name, run)`` -> metrics of a full scenario run (cached per session)."""
    def get(name, run):
        if (name, run) not in _CACHE:
            s = scenarios.load(name)
            data, res = simulate(s, run, fmus)
            _CACHE[name, run] = metrics.compute(data, s.loop.true_theta(s, fmus), res.status)
        return _CACHE[name, run]
    return get


def test_every_scenario_file_loads_with_the_thesis_values():
    expected = {"sim1": (0, None, None), "sim2": (1, 1.08, 0.8), "sim3": (2, 2.08e-5, 0.0012),
                "sim4": (2, 2.08e-5, 0.0017), "sim5": (2, 2.08e-5, 0.02),
                "sim6": (3, 7.08e3, 15.0), "sim7": (3, 7.08e3, -22.0),
                "sim8": (3, 7.08e3, -22.0), "sim9": (3, 7.08e3, -22.0),
                "sim10": (3, 7.08e4, -22.0), "sim11": (3, 7.08e4, 15.0)}
    assert [n for n in scenarios.available() if scenarios.load(n).system == "iwip"] \
        == list(expected)
    for name, (phi, K, theta) in expected.items():
        s = scenarios.load(name)
        values = s.loop.values(s, "adaptive", default_fmus(s.loop))
        assert values["controller"]["phi"] == phi
        if K is not None:
            assert values["controller"]["K"] == K and s.loop.true_theta(s, default_fmus(s.loop)) == theta
        assert run_parts.models(s.loop).initial_state(values) == (0.2, 0.0, 0.0, 0.0)
    assert scenarios.load("sim8").parameters["controller"]["theta_hat_0"] == -25.0
    assert scenarios.load("sim9").parameters["controller"]["theta_hat_0"] == 25.0


def test_structured_dM_from_D11():
    """sim6's plant perturbation is the one Prop. 3.2 needs for the inertia regressor: fed to
    the general formula (3.25, 3.27) at random states, its unmatched part vanishes and its
    matched part is D11 Phi with D11 = 15 (a dM12 or dM22 off by a sign or a factor leaves an
    unmatched part; see test_regressors for the unstructured case)."""
    from controller.reference import regressors
    from controller.reference.verify import phi_theta_general

    s = scenarios.load("sim6")
    d = hand_iwip.scenario_design(s, "adaptive")
    p = s.loop.parameters(s, "adaptive", default_fmus(s.loop))["plant"]
    dM = (p["dM11"], p["dM12"], p["dM22"])
    rng = np.random.default_rng(3)
    for x in rng.uniform([-1, -100, -0.1, -0.3], [1, 100, 0.1, 0.3], size=(20, 4)):
        matched, unmatched = phi_theta_general(d, *x, dM=dM)
        phi = regressors.phi(regressors.INERTIA, 0.0, *x, d)
        np.testing.assert_allclose(matched, 15.0 * phi, rtol=1e-10, atol=1e-13)
        assert abs(unmatched) < 1e-12 * (abs(matched) + 1e-3)
    # perturbed inertia (M^-1 + dM)^-1; the thesis prints [[0.0264, -1.8e-5], [., 0.0004]]
    Mt = np.linalg.inv(np.diag([1 / d.I1, 1 / d.I2]) + np.array([[p["dM11"], p["dM12"]],
                                                                  [p["dM12"], p["dM22"]]]))
    np.testing.assert_allclose(Mt[0, 0], 0.0264, atol=5e-5)
    np.testing.assert_allclose(Mt[0, 1], -3.18e-5, atol=1e-7)      # not -1.8e-5


@pytest.mark.parametrize("name", ["sim3", "sim6", "sim11"])
def test_energy_certificate_friction_and_inertia(fmus, name):
    """Residual of W' = -Kv yd^2 along the co-simulation: measured 0.19 % (sim3) and 0.76 %
    (sim6, sim11: 2 %) of the dissipated energy at h = 1 ms, halving with h. With the wrong
    sign of the true theta the residual is O(W) instead."""
    s = scenarios.load(name)
    law = make_law(s, "adaptive", fmus)
    d, theta, K = hand_iwip.scenario_design(s), s.loop.true_theta(s, fmus), law.K
    res = {}
    for h in (1e-3, 5e-4):
        data, _ = simulate(s, "adaptive", fmus, step=h, stop=20.0)
        r, dissipated = certificate_residual(data, d.Kv, theta, K)
        res[h] = np.max(np.abs(r))
    assert res[1e-3] < 0.025 * dissipated
    np.testing.assert_allclose(res[1e-3] / res[5e-4], 2.0, rtol=0.1)
    wrong, _ = certificate_residual(data, d.Kv, -theta, K)
    assert np.max(np.abs(wrong)) > 20 * res[5e-4]


@pytest.mark.parametrize("name", ["sim2", "sim3", "sim6"])
def test_energy_certificate_in_continuous_time(name):
    """The continuous-time closed loop (scipy, rtol 1e-12) satisfies the certificate to the
    integration error (dissipation by Simpson's rule on 1 ms samples): measured 5e-10 J."""
    from scipy.integrate import cumulative_simpson

    s = scenarios.load(name)
    ref = reference.continuous(s, "adaptive", stop=10.0, step=1e-3)
    law = make_law(s, "adaptive")
    d, K = hand_iwip.scenario_design(s), law.K
    Hd = np.array([d.Hd(*x) for x in zip(ref["q1"], ref["q2"], ref["p1"], ref["p2"])])
    yd = np.array([d.yd(a, b) for a, b in zip(ref["p1"], ref["p2"])])
    W = Hd + (ref["theta_hat"] - s.loop.true_theta(s, default_fmus(s.loop))) ** 2 / (2 * K)
    dissipated = cumulative_simpson(d.Kv * yd ** 2, x=ref["time"], initial=0.0)
    r = W - W[0] + dissipated
    assert np.max(np.abs(r)) < 1e-7 * dissipated[-1]


def test_sim3_both_converge_adaptive_faster(measure):
    """Measured (h = 1 ms, 2 % band): standard settles in 10.291 s, adaptive in 6.804 s;
    theta_hat ends at 4.439e-4 against r2 = 1.2e-3 (it need not converge, thesis 3.2)."""
    std, ada = measure("sim3", "standard"), measure("sim3", "adaptive")
    assert std["verdict"] == ada["verdict"] == "converged"
    assert std["settling_time"] == pytest.approx(10.291, rel=0.02)
    assert ada["settling_time"] == pytest.approx(6.804, rel=0.02)
    assert ada["final_theta_hat"] == pytest.approx(4.439e-4, rel=0.02)


def test_sim5_both_fall_not_as_in_the_thesis(measure):
    """Thesis Fig. 4.18: adaptive stabilises at r2 = 0.02. Measured: both fall (|q1| > pi/2),
    the standard at 0.637 s and the adaptive at 0.669 s; the Lyapunov budget explains it."""
    std, ada = measure("sim5", "standard"), measure("sim5", "adaptive")
    assert std["verdict"] == ada["verdict"] == "diverged"
    assert std["fallen_at"] == pytest.approx(0.637, abs=0.005)
    assert ada["fallen_at"] == pytest.approx(0.669, abs=0.005)
    b = energy_budget(scenarios.load("sim5"))
    assert b["parameter"] > b["well"] > energy_budget(scenarios.load("sim3"))["total"]


def test_sim6_both_converge_adaptive_faster_smoother_than_nominal(measure):
    """Measured: standard settles in 3.601 s with 21.83 % overshoot (sim1: 2.882 s, 29.75 %),
    adaptive in 3.055 s; theta_hat ends at -5.759, far from D11 = 15."""
    std, ada = measure("sim6", "standard"), measure("sim6", "adaptive")
    nominal = measure("sim1", "standard")
    assert std["verdict"] == ada["verdict"] == "converged"
    assert std["settling_time"] == pytest.approx(3.601, rel=0.02)
    assert ada["settling_time"] == pytest.approx(3.055, rel=0.02)
    assert std["overshoot"] == pytest.approx(21.83, abs=0.3)
    assert nominal["overshoot"] == pytest.approx(29.75, abs=0.3)
    assert nominal["settling_time"] == pytest.approx(2.882, rel=0.02)
    assert ada["final_theta_hat"] == pytest.approx(-5.759, rel=0.02)


def test_sim11_large_K_worse_than_sim6(measure):
    """Measured: K = 7.08e4 settles in 12.014 s (sim6, K = 7.08e3: 3.055 s), with 64.7 %
    overshoot; the estimate stalls at theta* and q2 at 192.7 rad."""
    ada, ref = measure("sim11", "adaptive"), measure("sim6", "adaptive")
    assert ada["verdict"] == "converged"
    assert ada["settling_time"] == pytest.approx(12.014, rel=0.02)
    assert ref["settling_time"] == pytest.approx(3.055, rel=0.02)
    assert ada["overshoot"] == pytest.approx(64.69, abs=0.5)
    assert ada["final_q2"] == pytest.approx(192.73, rel=0.02)
    assert ada["final_theta_hat"] == pytest.approx(stalled_estimate(scenarios.load("sim11")),
                                                   abs=1e-3)


def test_stalled_estimate_makes_every_wheel_angle_an_equilibrium():
    """theta_hat* = -Kp/(N1 N3): with q1 = 0 and p = 0 the adaptive torque vanishes for any q2."""
    from controller.reference import AdaptiveIDAPBC, regressors

    s = scenarios.load("sim7")
    th = stalled_estimate(s)
    np.testing.assert_allclose(th, -22.906, atol=1e-3)
    law = AdaptiveIDAPBC(hand_iwip.scenario_design(s, "adaptive"), phi=regressors.INERTIA, K=7.08e3,
                         theta_hat_0=th)
    for q2 in (-300.0, 1.0, 118.4):
        assert abs(law.outputs(0.0, 0.0, q2, 0.0, 0.0)[0]) < 1e-15 * max(1.0, abs(q2))
        assert law.adaptation_rate(0.0, 0.0, q2, 0.0, 0.0) == 0.0


@pytest.mark.slow
def test_sim4_adaptive_converges_standard_falls(measure):
    """Measured: the standard law falls at 48.238 s; the adaptive settles in 7.116 s with
    theta_hat -> 1.082e-3 (r2 = 1.7e-3)."""
    std, ada = measure("sim4", "standard"), measure("sim4", "adaptive")
    assert ada["verdict"] == "converged"
    assert ada["settling_time"] == pytest.approx(7.116, rel=0.02)
    assert ada["final_theta_hat"] == pytest.approx(1.082e-3, rel=0.02)
    assert std["verdict"] == "diverged"
    assert std["fallen_at"] == pytest.approx(48.238, abs=0.5)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sim7", "sim10"])
def test_sim7_sim10_adaptive_slower_than_standard(measure, name):
    """Measured: the standard law settles in 7.462 s; the adaptive in 56.245 s (sim7,
    K = 7.08e3) and 108.424 s (sim10, K = 7.08e4), q2 stalling at 118.39 / 138.90 rad."""
    settle, q2 = {"sim7": (56.245, 118.39), "sim10": (108.424, 138.90)}[name]
    std, ada = measure(name, "standard"), measure(name, "adaptive")
    assert std["verdict"] == ada["verdict"] == "converged"
    assert std["settling_time"] == pytest.approx(7.462, rel=0.02)
    assert ada["settling_time"] == pytest.approx(settle, rel=0.02)
    assert ada["final_q2"] == pytest.approx(q2, rel=0.02)
    assert ada["final_theta_hat"] == pytest.approx(stalled_estimate(scenarios.load(name)),
                                                   abs=1e-3)


@pytest.mark.slow
def test_sim8_worse_and_sim9_better_than_sim7(measure):
    """Measured against sim7's 56.245 s: theta_hat(0) = -25 settles in 88.316 s with peak
    |u| 0.577 N.m, theta_hat(0) = 25 in 14.017 s with peak |u| 2.097 N.m (standard 1.337)."""
    ref, sim8 = measure("sim7", "adaptive"), measure("sim8", "adaptive")
    sim9 = measure("sim9", "adaptive")
    assert ref["settling_time"] < sim8["settling_time"]
    assert sim8["settling_time"] == pytest.approx(88.316, rel=0.02)
    assert sim8["peak_u"] == pytest.approx(0.577, rel=0.02)
    assert sim9["settling_time"] == pytest.approx(14.017, rel=0.02)
    assert sim9["peak_u"] == pytest.approx(2.097, rel=0.02)
    assert measure("sim9", "standard")["peak_u"] == pytest.approx(1.337, rel=0.02)

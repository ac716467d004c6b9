"""cosim.certificate: the certified level c*, the tuned gain and the certified set, against
the hand derivation and against runs through the FMUs."""
import math
from dataclasses import replace

import numpy as np
import pytest

from cosim import certificate, cli, scenarios
from cosim.metrics import FALLEN_ANGLE
from cosim.runner import simulate
from tests import hand_iwip


def test_level_is_minus_a_on_the_fall_boundary():
    """For the IWIP Vd = a cos q1 + K1/2 z^2: on |q1| = pi/2 the lowest Hd - Hd_min is -a
    (at z = 0, p = 0), below the saddle value -2a at q1 = pi."""
    s = scenarios.load("sim3")
    d = hand_iwip.scenario_design(s)
    lv = certificate.level(s)
    np.testing.assert_allclose(lv["c_star"], -d.a, rtol=1e-9)
    np.testing.assert_allclose(lv["rim"], -2 * d.a, rtol=1e-12)
    q1, q2 = lv["at"][:2]
    assert abs(q1) == FALLEN_ANGLE
    assert abs(q2 + d.gamma2 * q1) < 1e-3 * d.gamma2          # z = q2 + gamma2 q1 = 0


def test_tuned_gain_for_sim5_from_the_hand_design():
    """K_min = Delta^2 / (2 (c* - (Hd(x0) - Hd_min))) with Delta = r2 = 0.02 (theta_hat(0) =
    0): 1.43e-4, between the r2_K sweep's falling K = 2.08e-5 and holding K = 2.08e-4."""
    s = scenarios.load("sim5")
    d = hand_iwip.scenario_design(s)
    t = certificate.tune(s)
    state = d.Hd(0.2, 0.0, 0.0, 0.0) - d.Hd_min()
    np.testing.assert_allclose(t["state"], state, rtol=1e-12)
    np.testing.assert_allclose(t["K_min"], 0.02 ** 2 / (2 * (-d.a - state)), rtol=1e-9)
    assert 2.08e-5 < t["K_min"] < 2.08e-4
    assert not t["certified"] and t["K"] == 2.08e-5


def test_sim5_with_the_tuned_gain_does_not_fall(native_fmus):
    """With K = 1.01 K_min the certificate holds (W(0) < c*): the run stays up, and W never
    rises above W(0) (beyond the sampling error); the thesis' K = 2.08e-5 falls."""
    s = scenarios.load("sim5")
    t = certificate.tune(s)
    tuned = replace(s, parameters={**s.parameters, "controller": {
        **s.parameters["controller"], "K": 1.01 * t["K_min"]}})
    data, res = simulate(tuned, "adaptive", native_fmus, stop=20.0)
    assert res.status == "ok" and np.max(np.abs(data["q1"])) < FALLEN_ANGLE
    Hd_min = data["Hd"][0] - t["state"]
    W = data["Hd"] - Hd_min + (data["theta_hat"] - 0.02) ** 2 / (2 * 1.01 * t["K_min"])
    assert W[0] < t["c_star"] and np.max(W) <= W[0] * (1 + 1e-3)
    fell, res = simulate(s, "adaptive", native_fmus, stop=20.0)
    assert np.max(np.abs(fell["q1"])) > FALLEN_ANGLE


def test_certified_states_near_the_boundary_never_fall(native_fmus):
    """40 seeded initial states with W(0) between 0.9 c* and c* (in the (q1, p1) and (q1, q2)
    planes), 10 s each through the native FMUs: none reaches |q1| = pi/2 (the certificate
    says none can); measured max |q1| over them 1.476 rad, 0.095 rad from the fall."""
    s = scenarios.load("sim3")
    t = certificate.tune(s)
    c, param = t["c_star"], t["delta"] ** 2 / (2 * t["K"])
    rng = np.random.default_rng(7)
    found, worst = 0, 0.0
    while found < 40:
        x = [rng.uniform(-1.5, 1.5), 0.0, 0.0, 0.0]
        if found % 2:
            x[1] = rng.uniform(-2500, 2500)
        else:
            x[2] = rng.uniform(-0.6, 0.6)
        w0 = certificate.energy(s, x) + param
        if not 0.9 * c < w0 < c:
            continue
        found += 1
        start = replace(s, parameters={**s.parameters, "plant": {
            **s.parameters["plant"], "q1_0": x[0], "q2_0": x[1], "p1_0": x[2]}})
        data, _ = simulate(start, "adaptive", native_fmus, stop=10.0)
        worst = max(worst, float(np.max(np.abs(data["q1"]))))
    assert worst < FALLEN_ANGLE


def test_tune_command(capsys):
    assert cli.main(["tune", "sim5"]) == 0
    out = capsys.readouterr().out
    assert "smallest certified K: 0.0001431" in out and "not certified" in out
    assert cli.main(["tune", "sim3", "--theta-bound", "-1"]) == 2
    assert cli.main(["tune", "sim1"]) == 2                   # phi = 0: nothing estimated
    err = capsys.readouterr().err
    assert "estimates nothing" in err and "--theta-bound -1" in err

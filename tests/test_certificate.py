"""cosim.studies.certificate: the certified level c*, the tuned gain and the certified set, against
the hand derivation and against runs through the FMUs."""
import math
from dataclasses import replace

import numpy as np
import pytest

from cosim.studies import certificate
from cosim import cli
from cosim import scenarios
from cosim.core.metrics import FALLEN_ANGLE
from cosim.running.runner import simulate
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


@pytest.mark.parametrize("system, scenario", [("iwip", "sim7"),
                                              ("reaction_wheel", "reaction_wheel_friction")])
def test_the_inertia_stall_is_where_the_estimated_inverse_inertia_is_singular(system,
                                                                             scenario):
    """theta* of the report (the estimate at which the adaptive torque vanishes for every
    wheel angle, computed from the generated law) equals -1/(v^T M v) of the designer, the
    theta at which M^-1 + theta v v^T loses rank (IWIP: -22.906; reaction wheel: -208.17)."""
    from controller import symbolic

    from cosim.systems import descriptions, design_report
    from cosim.studies.report import stalled_estimate

    d = symbolic.design(descriptions.load(system))
    (case,) = [r for r in d.regressors.values() if r.direction is not None]
    s = scenarios.load(scenario)
    s = replace(s, parameters={**s.parameters, "controller": {
        **s.parameters["controller"], "phi": case.phi, "K": 1.0}})
    star = design_report.inertia_stall(d, case)
    np.testing.assert_allclose(stalled_estimate(s), star, rtol=1e-12)
    v = d.numeric(case.direction, d.values()).ravel()
    Minv = np.linalg.inv(d.numeric(d.system.M, d.values()))
    assert abs(np.linalg.det(Minv + star * np.outer(v, v))) < 1e-9 * abs(np.linalg.det(Minv))
    assert "stalls at theta*" in design_report.report(d)


def test_projection_keeps_the_estimate_in_its_interval_and_the_certificate(fmus,
                                                                            native_fmus):
    """sim7 with theta in [-22.5, 25] (the true D11 = -22 inside, theta* = -22.906 outside):
    the estimate rides on the bound, W does not increase beyond the sampling error (both
    runtimes, equal to 1e-12), and
    the run settles sooner than the thesis' unbounded law (measured 34.6 s against 56.2 s
    over 400 s; q2 still drifts: 89 rad at the end against 118)."""
    s = scenarios.load("sim7")
    ctrl = {**s.parameters["controller"], "theta_min": -22.5, "theta_max": 25.0}
    bounded = replace(s, parameters={**s.parameters, "controller": ctrl})
    runs = {}
    for name, pair in (("python", fmus), ("native", native_fmus)):
        runs[name], res = simulate(bounded, "adaptive", pair, stop=60.0)
        assert res.status == "ok"
    a, b = runs["python"], runs["native"]
    for k in ("q1", "q2", "u", "theta_hat"):
        np.testing.assert_allclose(b[k], a[k], rtol=1e-12, atol=1e-12)
    assert a["theta_hat"].min() == -22.5 and a["theta_hat"].max() <= 25.0
    assert np.mean(a["theta_hat"] == -22.5) > 0.5            # the bound is active
    K, theta = ctrl["K"], -22.0
    W = a["Hd"] + (a["theta_hat"] - theta) ** 2 / (2 * K)
    # W' = -Kv yd^2 up to the sampling error (the zero-order hold of u: 2.5e-6 J in the
    # first step, with and without the bound, against a drop of 0.063 J over 60 s)
    assert np.max(W) <= W[0] + 1e-3 * (W[0] - W.min()) and W[-1] < W[0] - 0.05
    free, _ = simulate(s, "adaptive", native_fmus, stop=60.0)
    assert free["theta_hat"].min() < -22.906                  # unbounded: passes theta*


def test_roa_runs_both_planes_on_one_cluster_with_the_native_fmus(native_fmus, tmp_path,
                                                                  monkeypatch):
    """idapbc roa's Monte Carlo: both planes' sweeps share one dask cluster and run the
    native FMUs of the folder given at the horizon given; no certified start of this small
    map falls."""
    pytest.importorskip("distributed")
    from cosim.studies import sweep

    started = []
    real = sweep._client
    monkeypatch.setattr(sweep, "_client", lambda *a: started.append(a) or real(*a))
    s = scenarios.load("sim3")
    r = certificate.roa(s, tmp_path / "roa", samples=12, stop=3.0, workers=1,
                        fmu_dir=native_fmus["IWIPPlant"].parent, log=lambda line: None)
    assert len(started) == 1
    assert r["samples"] == 12 and r["stop"] == 3.0 and r["runtime"] == "native"
    assert r["certified_fallen"] == 0 and r["certified"] >= 1
    assert (tmp_path / "roa" / "roa.png").is_file()
    assert 'base = "sim3"' in (tmp_path / "roa" / "q1p1.toml").read_text()   # no path
    for plane in ("q1p1", "q1q2"):
        rows = sweep.read_done(tmp_path / "roa" / plane / "points.jsonl")
        assert len(rows) == 6 and all(row["class"] != "error" for row in rows.values())


def test_runs_ended_by_the_settling_event_keep_the_classes_of_the_full_horizon(native_fmus):
    """120 initial states of sim3's roa planes (seeded, half in each plane, over roa's boxes)
    and three starts of the 20,000-sample map that a weaker event (W < c* and the band's
    energy alone) called converged, which the full horizon classes "diverged" (the estimate
    past the frozen loop's stable interval, the swing regrowing from 40 s): run to 60 s and
    again with the settling event, the classes are equal state by state, and the event ends
    most converging runs (measured: 116 of the 118), at a median of 15.1 s."""
    import numpy as np

    from cosim.studies import sweep_points

    s = scenarios.load("sim3")
    spec = certificate.settle_spec(s)
    blobs = {n: open(p, "rb").read() for n, p in native_fmus.items()}
    rng = np.random.default_rng(3)
    points = [{"plant.q1_0": rng.uniform(-np.pi / 2, np.pi / 2),
               **({"plant.p1_0": rng.uniform(-0.594, 0.594)} if i % 2 else
                  {"plant.q2_0": rng.uniform(-2508.0, 2508.0)})} for i in range(120)]
    points += [{"plant.q1_0": q1, "plant.q2_0": q2} for q1, q2 in (
        (0.6995365924, 2228.426639), (-0.560424606, -2113.389738), (0.6278338816, 2194.48232))]

    def rows(settle):
        return sweep_points.evaluate_batch([{"key": str(i), "run": "adaptive", "point": p,
                                             "stop": 60.0, "step": s.step, "scenario": s,
                                             "settle": settle}
                                            for i, p in enumerate(points)], blobs)

    full, early = rows(None), rows(spec)
    assert [r["class"] for r in full[-3:]] == ["diverged"] * 3
    assert [r["class"] for r in early] == [r["class"] for r in full]
    assert all(r["error"] == "" for r in full + early)
    ended = [r["settled_at"] for r in early if "settled_at" in r]
    assert len(ended) >= 0.9 * sum(r["class"] == "converged" for r in full)
    assert np.median(ended) < 0.5 * 60.0

"""cosim.core.metrics on signals with known answers, and the units of its report rows
(fmu_src.fmu_units' products of the signals' units)."""
import math

import numpy as np
import pytest

from cosim.core import metrics
from fmu_src.fmu_units import unit_factors, unit_product, unit_text

T = np.linspace(0.0, 10.0, 10001)                       # 1 ms samples
FALLEN = metrics.FALLEN_ANGLE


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


def test_damped_oscillation_overshoot_and_the_tail():
    """q1 = 0.2 exp(-t) cos(2t): its first negative extremum is at t = (pi - atan(1/2))/2,
    -0.2 * 0.23443 (overshoot 23.44 %); over the last 10 % (t >= 9) |q1| <= 0.2 e^-9; the tail
    against the 50-60 % window decays as about e^-4."""
    m = metrics.compute(_run(0.2 * np.exp(-T) * np.cos(2 * T)))
    ts = (math.pi - math.atan(0.5)) / 2
    expected = -math.exp(-ts) * math.cos(2 * ts) * 100.0
    assert m["overshoot"] == pytest.approx(expected, rel=1e-5)
    assert m["ultimate_bound_q1"] <= 0.2 * math.exp(-9.0) * (1 + 1e-9)
    assert m["ultimate_bound_q1"] > 0.1 * 0.2 * math.exp(-10.0)
    assert m["max_abs_q1"] == 0.2 and m["verdict"] == "converged"
    plain = metrics.compute(_run(0.2 * np.exp(-T)))      # tail max at t = 9, window max at 5
    assert plain["tail_growth"] == pytest.approx(math.exp(-4.0), rel=1e-9)


def test_torque_peak_and_effort_of_a_sine():
    """u = 1.5 sin(t) on [0, 10] s: peak 1.5, integral of u^2 = 2.25 (5 - sin(20)/4)."""
    m = metrics.compute(_run(0.2 * np.exp(-T), u=1.5 * np.sin(T)))
    assert m["peak_u"] == pytest.approx(1.5, rel=1e-6)
    assert m["int_u2"] == pytest.approx(2.25 * (5.0 - math.sin(20.0) / 4.0), rel=1e-6)


def test_estimate_wheel_angle_status_and_duration():
    theta_hat = 0.8 * (1.0 - np.exp(-T))
    m = metrics.compute(_run(0.2 * np.exp(-T), q2=-3.0 + T, theta_hat=theta_hat),
                        theta_true=0.8, status="stopped")
    assert m["final_theta_hat"] == pytest.approx(0.8 * (1.0 - math.exp(-10.0)), rel=1e-12)
    assert m["theta_error"] == pytest.approx(-0.8 * math.exp(-10.0), rel=1e-9)
    assert m["theta_true"] == 0.8 and m["final_q2"] == 7.0
    assert (m["status"], m["duration"], m["samples"]) == ("stopped", 10.0, len(T))
    default = metrics.compute(_run(0.2 * np.exp(-T)))
    assert default["status"] == "ok" and default["theta_error"] is None


def test_coordinates_are_measured_from_the_target():
    """A flexible joint's upright is q* = (pi, pi): the same decay about it gives the same
    metrics as about 0, and a run sitting at 0 is pi away from it (fallen from the start)."""
    about0 = metrics.compute(_run(0.2 * np.exp(-T), q2=0.1 * np.exp(-T)))
    target = {"q1": math.pi, "q2": math.pi}
    aboutpi = metrics.compute(_run(math.pi + 0.2 * np.exp(-T), q2=math.pi + 0.1 * np.exp(-T)),
                              target=target)
    assert (aboutpi["verdict"], aboutpi["fallen_at"]) == (about0["verdict"], None)
    for key in ("settling_time", "overshoot", "iae_q1", "ultimate_bound_q1", "final_q2"):
        assert aboutpi[key] == pytest.approx(about0[key], rel=1e-9, abs=1e-12), key
    at_zero = metrics.compute(_run(np.zeros(len(T))), target={"q1": math.pi})
    assert at_zero["fallen_at"] == 0.0 and at_zero["verdict"] == "diverged"


def test_a_swing_that_never_settles_is_bounded_and_nan_diverges():
    m = metrics.compute(_run(0.1 * np.cos(T)))
    assert m["settling_time"] is None and m["verdict"] == "bounded"
    q1 = 0.2 * np.exp(-T)
    q1[5000] = np.nan
    assert metrics.compute(_run(q1))["verdict"] == "diverged"
    assert metrics.compute(_run(np.zeros(len(T))))["settling_time"] == 0.0


def test_the_terminal_table():
    """Every column shows its metric (4 significant digits) right-aligned in its width; a
    missing metric is '-'."""
    m = metrics.compute(_run(0.2 * np.exp(-T), u=np.sin(T), theta_hat=0.3 + 0 * T),
                        theta_true=0.5)
    lines = metrics.table([("sim0 adaptive", m), ("sim0 standard", {"verdict": "bounded"})])
    head, row, empty = lines.splitlines()
    widths = [22, 9, 9, 8, 9, 8, 9, 8, 10, 10, 9, 9]
    keys = [None, "verdict", "settling_time", "overshoot", "state_settling_time", "peak_u",
            "int_u2", "iae_q1", "final_theta_hat", "theta_error", "ultimate_bound_q1",
            "final_q2"]
    names = ["run", "verdict", "settle[s]", "overs[%]", "state[s]", "peak|u|", "int u^2",
             "IAE q1", "theta^", "err", "bound q1", "q2(T)"]
    assert len(head) == len(row) == len(empty) == sum(widths) + 2 * (len(widths) - 1)
    start = 0
    for w, key, name in zip(widths, keys, names):
        cell, head_cell, blank = row[start:start + w], head[start:start + w], empty[start:start + w]
        if key is None:
            assert (cell.rstrip(), head_cell.rstrip()) == ("sim0 adaptive", name)
        else:
            value = m[key]
            text = value if isinstance(value, str) else f"{value:.4g}"
            assert (cell, head_cell) == (f"{text:>{w}}", f"{name:>{w}}"), key
            assert blank == f"{'bounded' if key == 'verdict' else '-':>{w}}", key
        start += w + 2


def test_a_run_starting_at_the_target_has_no_overshoot_and_a_fixed_band():
    """q1 = 0.05 t exp(-t) starts at 0: no overshoot (None), and the band is 1e-4 rad, left
    for good where 0.05 t e^-t = 1e-4 (t = 8.336 s on the grid)."""
    q1 = 0.05 * T * np.exp(-T)
    m = metrics.compute(_run(q1))
    assert m["overshoot"] is None
    last_outside = np.nonzero(np.abs(q1) > 1e-4)[0][-1]
    assert m["settling_time"] == pytest.approx(T[last_outside + 1], abs=1e-12)
    assert 8.3 < m["settling_time"] < 8.4


def test_settling_is_the_first_time_inside_the_band_for_good():
    """A ramp 0.2 (1 - t/5) to 0 at t = 5: inside 2 % of 0.2 (0.004) from t = 4.9 s on, the
    first grid point inside; the clock starts at the run's first time (shifted: 5 s)."""
    q1 = np.clip(0.2 * (1.0 - T / 5.0), 0.0, None)
    m = metrics.compute(_run(q1))
    assert m["settling_time"] == pytest.approx(4.9, abs=1e-9)
    assert m["tail_growth"] is None                                  # zero over 50-60 %
    shifted = _run(q1)
    shifted["time"] = T + 5.0
    s = metrics.compute(shifted)
    assert s["settling_time"] == pytest.approx(4.9, abs=1e-9) and s["duration"] == 10.0


def test_the_tail_and_window_include_their_boundary_samples():
    """The last 10 % starts at sample int(0.9 (N - 1)) and the 50-60 % window spans samples
    int(0.5 (N - 1)) to int(0.6 (N - 1)) inclusive (N = 10001: samples 9000, 5000, 6000)."""
    for index, key in ((9000, "ultimate_bound_q1"), (5000, "tail_growth"),
                       (6000, "tail_growth")):
        q1 = 0.2 * np.exp(-T)
        q1[index] = 0.05
        m = metrics.compute(_run(q1))
        if key == "ultimate_bound_q1":
            assert m[key] == 0.05
        else:
            assert m[key] == pytest.approx(0.2 * math.exp(-9.0) / 0.05, rel=1e-12)
    q1 = 0.2 * np.exp(-T)
    q1[6001] = 0.05                         # just after the window: not in it
    assert metrics.compute(_run(q1))["tail_growth"] == pytest.approx(math.exp(-4.0), rel=1e-9)


def test_a_late_excursion_keeps_the_run_bounded():
    """Settled by the end but out of the band within the last 10 % (a kick at t = 9.5 s):
    the ultimate bound exceeds the band, so the verdict is bounded, not converged."""
    q1 = 0.2 * np.exp(-T)
    q1[9500] = 0.05
    m = metrics.compute(_run(q1))
    assert m["settling_time"] == pytest.approx(9.501, abs=1e-9)
    assert m["verdict"] == "bounded"


def test_edges_of_the_fall():
    """Exactly at pi/2 is still upright; a single upright sample among fallen ones is an
    arrival and the next sample the fall; a non-finite torque alone is diverged."""
    at_edge = metrics.compute(_run(np.full(len(T), FALLEN)))
    assert at_edge["fallen_at"] is None
    q1 = np.full(len(T), 3.0)
    q1[500] = 0.0
    m = metrics.compute(_run(q1))
    assert m["fallen_at"] == pytest.approx(T[501], abs=1e-12)
    u = np.zeros(len(T))
    u[100] = np.inf
    assert metrics.compute(_run(0.2 * np.exp(-T), u=u))["verdict"] == "diverged"


def test_per_coordinate_and_whole_state_settling():
    """q1 = 0.2 e^-t, q2 = 3 e^-t cos(2 t) from q2(0) = 3 rad, then q2(0) = 0 with a bump:
    each coordinate's band (2 % of its start, or 0.05 rad from a zero start), its settling
    time (checked against the last sample outside, computed here), overshoot in % of its
    start and final value; the whole state settles when the later coordinate does."""
    q1 = 0.2 * np.exp(-T)
    q2 = 3.0 * np.exp(-T) * np.cos(2 * T)
    m = metrics.compute(_run(q1, q2=q2))
    c = m["coordinates"]
    assert c["q1"]["band"] == pytest.approx(0.004) and c["q2"]["band"] == pytest.approx(0.06)
    last = np.nonzero(np.abs(q2) > 0.06)[0][-1]
    assert c["q2"]["settling_time"] == pytest.approx(T[last + 1])
    assert c["q1"]["settling_time"] == m["settling_time"]
    assert m["state_settling_time"] == max(c["q1"]["settling_time"], c["q2"]["settling_time"])
    assert m["settling_time_q2"] == c["q2"]["settling_time"]
    assert m["overshoot_q2"] == pytest.approx(100 * np.max(-q2) / 3.0)
    assert c["q2"]["final"] == q2[-1] and c["q1"]["peak"] == pytest.approx(0.2)
    bump = 0.3 * T * np.exp(-T)
    z = metrics.compute(_run(q1, q2=bump),
                        bands=metrics.coordinate_bands(_run(q1, q2=bump), units={"q2": "m"}))
    assert z["coordinates"]["q2"]["band"] == metrics.ZERO_START_BANDS["m"]
    assert z["coordinates"]["q2"]["overshoot"] is None
    last = np.nonzero(bump > 0.01)[0][-1]
    assert z["settling_time_q2"] == pytest.approx(T[last + 1])
    never = metrics.compute(_run(q1, q2=0.5 + 0 * T))
    assert never["state_settling_time"] is None and never["settling_time"] is not None


@pytest.mark.parametrize("unit, powers", [
    ("N.m", {"N": 1, "m": 1}), ("kg.m2/s", {"kg": 1, "m": 2, "s": -1}),
    ("m/s2", {"m": 1, "s": -2}), ("1", {}), ("1/(kg.m2)", {"kg": -1, "m": -2}),
    ("N.s/m", {"N": 1, "s": 1, "m": -1}), ("rad/s", {"rad": 1, "s": -1})])
def test_units_are_read_as_written_and_written_back(unit, powers):
    """The FMUs' unit texts (contract.UNIT_RULES' examples) read into the exponents of their
    units as written here by hand, and written back as the same text."""
    assert unit_factors(unit) == powers
    assert unit_text(powers) == unit


@pytest.mark.parametrize("pairs, want", [
    ((("N.m", 2), ("s", 1)), "N2.m2.s"),        # the IWIP's torque
    ((("N", 2), ("s", 1)), "N2.s"),             # a cart's force
    ((("m/s2", 2), ("s", 1)), "m2/s3"),         # an acceleration: (m/s2)^2 s
    ((("1", 2), ("s", 1)), "s"),
    ((("m", 1), ("s", 1)), "m.s"), ((("kg.m/s", 1), ("s", -1)), "kg.m/s2")])
def test_a_product_of_units(pairs, want):
    """Each product worked out by hand."""
    assert unit_product(*pairs) == want


def test_report_rows_carry_the_units_of_the_loops_signals():
    """The rows of the metrics made of q1, q2 and u: in the IWIP's units (rad, rad, N.m)
    as the report has always written them, and in a cart-pole's (q2 in m, u in N); a metric
    whose signal declares no unit is written without one."""
    rows = {m.name: m for m in metrics.METRICS}
    iwip = {"q1": "rad", "q2": "rad", "u": "N.m"}
    cart = {"q1": "rad", "q2": "m", "u": "N"}
    assert [rows[n].row(iwip) for n in ("peak_u", "int_u2", "iae_q1", "final_q2")] == [
        "peak abs(u) [N.m]", "integral u^2 [N2.m2.s]", "IAE q1 [rad.s]", "final q2 [rad]"]
    assert [rows[n].row(cart) for n in ("peak_u", "int_u2", "final_q2",
                                         "ultimate_bound_q1")] == [
        "peak abs(u) [N]", "integral u^2 [N2.s]", "final q2 [m]",
        "max abs(q1), last 10 % [rad]"]
    assert rows["settling_time"].row({}) == "settling time [s]"
    assert rows["final_q2"].row({"q1": "rad"}) == "final q2"

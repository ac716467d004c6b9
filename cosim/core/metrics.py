"""Metrics of one closed-loop run, from the recorded outputs; :data:`METRICS` declares them."""
from dataclasses import dataclass
import math
import re

import numpy as np

from fmu_src.contract import NAME_THETA_HAT, NAME_U
from fmu_src.fmu_units import unit_product

FALLEN_ANGLE = math.pi / 2
BAND = 0.02           # settling band, fraction of |q1(0)|
TAIL = 0.10           # fraction of the run over which the ultimate bound is taken
#: The settling band of a coordinate that starts at its target, by the coordinate's unit
#: (as its FMU declares it); :data:`ZERO_START` in any other unit.
ZERO_START_BANDS = {"rad": 0.05, "m": 0.01}
ZERO_START = 0.05


@dataclass(frozen=True)
class Metric:
    """A metric of a run: its key, unit and meaning, and how the two tables show it.

    ``unit`` is a unit, or a product made of the recorded signals' units: a tuple of
    ``(signal, power)`` pairs and units, ``(("u", 2), "s")`` for the integral of ``u^2``, so
    that a metric of a cart's position is in m and of a force in N, as the FMUs declare them.
    ``label``/``fmt``: its row in the reproduction report (none if ``label`` is empty);
    ``heading``/``width``: its column in :func:`table` (none if ``heading`` is empty).
    """

    name: str
    doc: str
    unit: object = ""
    text: bool = False          # a text, not a number
    label: str = ""
    fmt: str = "{:.3g}"
    heading: str = ""
    width: int = 9

    def unit_in(self, signals):
        """The metric's unit with the signals' units ``{signal: unit}`` (as the FMUs declare
        them); "" if it has none or a signal it is made of has none."""
        if isinstance(self.unit, str):
            return self.unit
        pairs = []
        for part in self.unit:
            if isinstance(part, str):
                pairs.append((part, 1))
            elif signals.get(part[0]):
                pairs.append((signals[part[0]], part[1]))
            else:
                return ""
        return unit_product(*pairs)

    def row(self, signals):
        """The report's row label, with the unit in ``signals``: ``settling time [s]``,
        ``peak abs(u) [N.m]``."""
        unit = self.unit_in(signals)
        return f"{self.label} [{unit}]" if unit else self.label


#: Every metric of a run, in the order of the report's rows and of the terminal's columns.
#: :func:`compute` returns all but ``message``, which the runner adds when a run stops early.
METRICS = (
    Metric("verdict", "converged, bounded or diverged", text=True, label="verdict", fmt="{}",
           heading="verdict"),
    Metric("settling_time", "time to enter the 2 % band of |q1(0)| and stay inside to the end; "
           "None if never", "s", label="settling time", heading="settle[s]"),
    Metric("overshoot", "largest excursion of q1 past zero, of |q1(0)|", "%",
           label="overshoot", heading="overs[%]", width=8),
    Metric("state_settling_time", "time from which every coordinate q_i stays inside its band "
           "(``coordinates``); None if never", "s", label="whole-state settling time",
           heading="state[s]"),
    Metric("settling_time_q2", "time from which q2 stays inside its band; None if never", "s",
           label="q2 settling time"),
    Metric("overshoot_q2", "largest excursion of q2 past its target, of |q2(0) - q2*|; None if "
           "q2 starts there", "%"),
    Metric("peak_u", "max |u|", ((NAME_U, 1),), label="peak abs(u)", heading="peak|u|", width=8),
    Metric("int_u2", "integral of u^2", ((NAME_U, 2), "s"), label="integral u^2", heading="int u^2"),
    Metric("iae_q1", "integral of |q1|", (("q1", 1), "s"), label="IAE q1", heading="IAE q1", width=8),
    Metric("final_theta_hat", "theta_hat at the end", label="final theta_hat", fmt="{:.4g}",
           heading="theta^", width=10),
    Metric("theta_error", "final theta_hat minus the true theta; None if unknown",
           label="theta_hat - theta", heading="err", width=10),
    Metric("ultimate_bound_q1", "max |q1| over the last 10 % of the run", (("q1", 1),),
           label="max abs(q1), last 10 %", heading="bound q1"),
    Metric("final_q2", "q2 at the end", (("q2", 1),), label="final q2", fmt="{:.4g}",
           heading="q2(T)"),
    Metric("fallen_at", "first time |q1| > pi/2 after the run has been within pi/2 (a swing-up "
           "has not fallen when it arrives and stays; the start if it never arrives); None if "
           "never", "s", label="fallen at"),
    Metric("status", "the master's status of the run: ok, stopped or error", text=True),
    Metric("message", "the master's message when a run stops early", text=True),
    Metric("duration", "simulated time", "s"),
    Metric("samples", "number of recorded samples"),
    Metric("theta_true", "the true value of the estimated parameter; None if unknown"),
    Metric("max_abs_q1", "max |q1| over the run", (("q1", 1),)),
    Metric("tail_growth", "max |q1| over the last 10 % of the run divided by its max over "
           "50-60 %: above 1 the swing grows; None if that max is 0"),
    Metric("coordinates", "per coordinate q_i: ``{band, settling_time, overshoot, final, "
           "peak}`` (its band, the time from which it stays inside, its largest excursion past "
           "the target in % of |q_i(0) - q_i*| (None if it starts there), its value at the "
           "end and its largest |q_i - q_i*|, in its unit)", text=True),
)


def coordinates(result):
    """The configuration coordinates ``q1, q2, ...`` a result records, in order."""
    return [n for n in result.dtype.names if re.fullmatch(r"q\d+", n)]


def coordinate_bands(result, target=None, units=None):
    """``{coordinate: band}`` in each coordinate's unit: ``BAND |q_i(0) - q_i*|``, or for a
    coordinate that starts at its target :data:`ZERO_START_BANDS` of its unit (``units``:
    ``{name: unit}``, as the FMUs declare them), else :data:`ZERO_START`."""
    target, units = target or {}, units or {}
    out = {}
    for name in coordinates(result):
        start = abs(float(result[name][0]) - target.get(name, 0.0))
        out[name] = (BAND * start if start > 0
                     else ZERO_START_BANDS.get(units.get(name), ZERO_START))
    return out


def _settling(t, deviation, band):
    """Time [s] from which ``|deviation| <= band`` to the end (0 if throughout); None if the
    last sample is outside."""
    outside = np.nonzero(np.abs(deviation) > band)[0]
    if len(outside) == 0:
        return 0.0
    if outside[-1] == len(t) - 1:
        return None
    return float(t[outside[-1] + 1] - t[0])


def _coordinate(t, deviation, band):
    """The per-coordinate metrics of one coordinate's deviation from its target."""
    start = deviation[0]
    past = -np.sign(start) * deviation
    return {"band": float(band), "settling_time": _settling(t, deviation, band),
            "overshoot": (float(max(0.0, np.nanmax(past)) / abs(start) * 100.0)
                          if start != 0 else None),
            "final": float(deviation[-1]), "peak": float(np.nanmax(np.abs(deviation)))}


def compute(result, theta_true=None, status="ok", target=None, bands=None):
    """Metrics of a run.

    Parameters
    ----------
    result : structured array with fields time, q1, q2, u, theta_hat
    theta_true : float or None
        True value of the estimated parameter.
    status : str
        The master's status of the run (``ok``, ``stopped``, ``error``), returned as is.
    target : dict or None
        ``{"q1": value, "q2": value}``: the equilibrium the loop regulates to (0 where not
        given); q1 and q2 are measured from it.
    bands : dict or None
        ``{coordinate: band}`` in each coordinate's unit, for the per-coordinate and
        whole-state settling (default: :func:`coordinate_bands` without units).

    Returns
    -------
    dict
        ``{name: value}`` of every metric of :data:`METRICS` but ``message``.
    """
    target = target or {}
    t, q1 = result["time"], result["q1"] - target.get("q1", 0.0)
    u, q2 = result[NAME_U], result["q2"] - target.get("q2", 0.0)
    q10 = q1[0]
    band = BAND * abs(q10) if q10 != 0 else 1e-4
    abs_q1 = np.abs(q1)
    past = -np.sign(q10) * q1 if q10 != 0 else abs_q1
    tail = abs_q1[int((1.0 - TAIL) * (len(t) - 1)):]
    window = abs_q1[int(0.5 * (len(t) - 1)):int(0.6 * (len(t) - 1)) + 1]
    theta_hat = float(result[NAME_THETA_HAT][-1])
    out = {
        "status": status, "duration": float(t[-1] - t[0]), "samples": int(len(t)),
        "fallen_at": _fallen_at(t, q1),
        "settling_time": _settling(t, q1, band),
        "overshoot": float(max(0.0, np.nanmax(past)) / abs(q10) * 100.0) if q10 != 0 else None,
        "peak_u": float(np.nanmax(np.abs(u))),
        "int_u2": float(np.trapezoid(u ** 2, t)),
        "iae_q1": float(np.trapezoid(abs_q1, t)),
        "final_theta_hat": theta_hat,
        "theta_true": theta_true,
        "theta_error": theta_hat - theta_true if theta_true is not None else None,
        "ultimate_bound_q1": float(np.nanmax(tail)),
        "final_q2": float(q2[-1]),
        "max_abs_q1": float(np.nanmax(abs_q1)),
        "tail_growth": (float(np.nanmax(tail) / np.nanmax(window))
                        if len(window) and np.nanmax(window) > 0 else None),
    }
    finite = bool(np.all(np.isfinite(q1)) and np.all(np.isfinite(u)))
    out["verdict"] = _verdict(out, finite, band)
    out.update(_whole_state(result, target, bands))
    return out


def _fallen_at(t, q1):
    """:data:`METRICS`' ``fallen_at`` of the deviation ``q1`` [rad] at times ``t`` [s]."""
    upright = np.abs(q1) <= FALLEN_ANGLE                 # NaN is not upright
    arrived = np.nonzero(upright)[0]
    if len(arrived) == 0:
        return float(t[0])
    fallen = np.nonzero(~upright[arrived[0]:])[0]
    return float(t[arrived[0] + fallen[0]]) if len(fallen) else None


def _verdict(out, finite, band):
    """converged (settled and the tail inside ``band``), bounded, or diverged (not finite
    or fallen)."""
    if not finite or out["fallen_at"] is not None:
        return "diverged"
    if out["settling_time"] is not None and out["ultimate_bound_q1"] <= band:
        return "converged"
    return "bounded"


def _whole_state(result, target, bands):
    """The per-coordinate metrics (``coordinates``), the whole-state settling time and
    q2's settling and overshoot."""
    t = result["time"]
    limits = coordinate_bands(result, target) if bands is None else bands
    per = {name: _coordinate(t, result[name] - target.get(name, 0.0), limits[name])
           for name in coordinates(result)}
    times = [c["settling_time"] for c in per.values()]
    q2 = per.get("q2", {})
    return {"state_settling_time": None if None in times else max(times, default=0.0),
            "settling_time_q2": q2.get("settling_time"), "overshoot_q2": q2.get("overshoot"),
            "coordinates": per}


def table(rows):
    """A plain-text table of ``[(label, metrics)]`` for the terminal: the metrics of
    :data:`METRICS` with a ``heading``, numbers with 4 significant digits."""
    cols = [("run", 22, None)] + [(m.heading, m.width, m.name) for m in METRICS if m.heading]
    lines = ["  ".join(f"{name:>{w}}" if i else f"{name:<{w}}"
                       for i, (name, w, _) in enumerate(cols))]
    for label, m in rows:
        cells = []
        for i, (_, w, key) in enumerate(cols):
            if key is None:
                cells.append(f"{label:<{w}}")
                continue
            v = m.get(key)
            if v is None:
                s = "-"
            elif isinstance(v, str):
                s = v
            else:
                s = f"{v:.4g}"
            cells.append(f"{s:>{w}}")
        lines.append("  ".join(cells))
    return "\n".join(lines)

"""Certified regions of attraction and adaptation gains from the energy certificate.

Along the adaptive closed loop (Propositions 3.1/3.2, docs/design.md section 5)
``W = Hd - Hd_min + (theta_hat - theta)^2 / (2K)`` has ``W' = -Kv yd^2 <= 0``, so ``W(t) <=
W(0)``. Where ``Hd - Hd_min >= c*`` on the boundary of the region a run must not leave
(``|q1 - q1*| = pi/2`` for a pendulum, the fall of :mod:`cosim.core.metrics`; or the lowest saddle
of Hd, the loop's ``rim``), every initial state with

    Hd(x0) - Hd_min + Delta^2 / (2K) < c*,     |theta - theta_hat(0)| <= Delta,

stays inside: it cannot fall. :func:`level` computes ``c*`` from the controller's own
(generated) Hd, :func:`tune` the smallest ``K`` that certifies a scenario's initial state,
:func:`roa` runs a Monte Carlo of initial states through the FMUs on Dask
(:mod:`cosim.studies.sweep`) and sets each beside the certificate.
"""
import csv
import json
import math
from pathlib import Path

import numpy as np

from cosim.core.metrics import BAND, FALLEN_ANGLE
from cosim.core.results import write_json
from cosim.fmus.build import default_fmus
from cosim.running import parts as run_parts
from cosim.scenarios import SCENARIO_DIR
from cosim.studies import parts as study_parts
from cosim.studies.sweep import cluster, run_sweep
from fmu_src.adaptive_law import HD
from fmu_src.contract import NAME_HD, NAME_THETA_HAT


class CertificateError(ValueError):
    """A scenario the certificate cannot be computed for; the message says why."""


class Energy:
    """``Hd(x) - Hd(x*)`` [J] of a scenario's controller (x = (q..., p...)), built once:
    ``law`` (the controller object), ``x0`` (the initial state), ``eq`` (the target
    state), ``fmus`` (whose interface gave the parameters)."""

    def __init__(self, scenario, run="adaptive", fmus=None):
        self.fmus = default_fmus(scenario.loop, fmus)
        self.law, _, x0 = run_parts.model(scenario.loop, scenario, run, self.fmus)
        self.x0, self.eq = tuple(x0), run_parts.target_state(scenario.loop)
        self._law = self.law.model.law
        self._H0 = self._law(0.0, *self.eq)[HD]

    def __call__(self, x):
        return self._law(0.0, *x)[HD] - self._H0


def energy(scenario, x, run="adaptive"):
    """``Hd(x) - Hd(x*)`` [J] of the scenario's controller (see :class:`Energy`)."""
    return Energy(scenario, run)(tuple(x))


def level(scenario, boundary=FALLEN_ANGLE, E=None):
    """``c*`` [J]: the lowest ``Hd - Hd_min`` on ``|q1 - q1*| = boundary`` (p = 0 there, as
    the kinetic energy is >= 0; minimised over the other coordinates) and at the loop's rim
    (the lowest saddle of Hd), and where each is; ``{"c_star", "boundary", "rim", "at"}``.
    ``E``: the scenario's :class:`Energy`, if already built."""
    # imported here: cosim.cli imports this module for every command, and scipy.optimize
    # (~0.2 s) or matplotlib (~0.2 s) at the top would add to each command's start-up
    from scipy.optimize import minimize

    E = E or Energy(scenario)
    eq = E.eq
    n = len(eq) // 2
    best, at = math.inf, None
    for side in (-1.0, 1.0):
        q1 = eq[0] + side * boundary

        def f(rest):
            return E((q1, *rest, *(0.0,) * n))

        start = np.array(eq[1:n], dtype=float)
        if n == 1:
            value, point = f(()), ()
        else:
            res = minimize(f, start, method="Nelder-Mead",
                           options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 20000})
            res2 = minimize(f, res.x, method="BFGS")
            value, point = min((res.fun, tuple(res.x)), (res2.fun, tuple(res2.x)))
        if value < best:
            best, at = float(value), (q1, *point, *(0.0,) * n)
    rim = None
    at_rim = study_parts.analysis(scenario.loop).rim
    if at_rim is not None:
        rim = E(tuple(at_rim(scenario.loop.values(scenario, "adaptive", E.fmus))))
    c_star = min(best, rim) if rim is not None else best
    if not c_star > 0.0:
        raise CertificateError(f"{scenario.name}: Hd - Hd_min is {c_star:.6g} J on the "
                               "boundary: no certified region")
    return {"c_star": c_star, "boundary": best, "rim": rim, "at": at}


def _theta(scenario):
    theta = scenario.loop.true_theta(scenario, default_fmus(scenario.loop))
    if theta is None:
        raise CertificateError(f"{scenario.name}: the adaptive law estimates nothing "
                               "(phi = 0): no parameter term to certify")
    return theta


def tune(scenario, delta=None):
    """The smallest adaptation gain certifying the scenario's initial state.

    ``delta``: the prior bound ``|theta - theta_hat(0)|`` (default: the scenario's actual
    ``|theta - theta_hat(0)|``). Returns ``{"c_star", "state", "delta", "K_min", "K",
    "budget", "certified"}``: ``K_min = delta^2 / (2 (c* - state))`` (None when the state
    term alone reaches c*: no K certifies that start), the scenario's own K, and its budget
    ``state + delta^2 / 2K`` against ``c*``.
    """
    E = Energy(scenario)
    law = E.law
    theta = _theta(scenario)
    if delta is None:
        delta = abs(theta - law.theta_hat)
    if not (math.isfinite(delta) and delta >= 0.0):
        raise CertificateError(f"--theta-bound {delta!r} must be a number >= 0")
    c = level(scenario, E=E)["c_star"]
    state = E(E.x0)
    margin = c - state
    K_min = (delta ** 2 / (2.0 * margin) if delta > 0 else 0.0) if margin > 0 else None
    budget = state + (delta ** 2 / (2.0 * law.K) if delta > 0 else 0.0)
    return {"c_star": c, "state": state, "delta": delta, "K_min": K_min, "K": law.K,
            "budget": budget, "certified": budget < c}


#: The Monte Carlo's horizon [s]: at 10 s, 17 certified starts of sim3's map (q2(0) near the
#: set's edge) still swing and are classed "diverged", at 40 s 8 of 20,000 (|q2(0)| near 1540
#: rad); at 60 s none (docs/certificates.md).
ROA_STOP = 60.0


#: The settling event's decay rate [1/s]: the loop with the estimate frozen at theta_hat must
#: have all eigenvalues at the equilibrium left of -SETTLE_RATE.
SETTLE_RATE = 0.1


def frozen_rate(scenario, theta_hat, fmus=None):
    """Largest real part [1/s] of the eigenvalues of the adaptive closed loop linearised at
    its equilibrium with the estimate frozen at ``theta_hat`` (``u = u_ida - Phi theta_hat``,
    the plant of the scenario; central differences of the generated ``rhs`` and law)."""
    from fmu_src.adaptive_law import U

    law, params, _ = run_parts.model(scenario.loop, scenario, "adaptive",
                                     default_fmus(scenario.loop, fmus))
    eq = np.array(run_parts.target_state(scenario.loop), dtype=float)
    rhs, n, eps = run_parts.models(scenario.loop).rhs, len(eq), 1e-7

    def f(x):
        return np.array(rhs(0.0, x, law.control(0.0, *x, theta_hat)[U], params))

    J = np.zeros((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = eps
        J[:, i] = (f(eq + e) - f(eq - e)) / (2 * eps)
    return float(np.max(np.linalg.eigvals(J).real))


def frozen_interval(scenario, rate=SETTLE_RATE, fmus=None):
    """``(low, high)``: the interval of estimates around the true theta on which the loop
    with the estimate frozen decays faster than ``rate`` [1/s] (:func:`frozen_rate`), each end
    found by doubling a step from theta and bisecting (to 1e-6 of the step); ``None`` when
    the loop at the true theta is not that fast."""
    theta = _theta(scenario)

    def fast(th):
        return frozen_rate(scenario, th, fmus) < -rate

    if not fast(theta):
        return None
    ends = []
    for side in (-1.0, 1.0):
        step = 1e-3 * max(abs(theta), 1e-3)
        while fast(theta + side * step) and step < 1e6 * max(abs(theta), 1.0):
            step *= 2.0
        if fast(theta + side * step):
            ends.append(side * math.inf)
            continue
        lo, hi = 0.0, step
        while hi - lo > 1e-6 * step:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if fast(theta + side * mid) else (lo, mid)
        ends.append(theta + side * lo)
    return tuple(ends)


def settle_spec(scenario, E=None, c=None):
    """The settling event of :func:`roa`'s runs (:func:`cosim.studies.sweep_points.settle_event`):
    a run ends, classed converged, once (i) ``W < c*`` with the true theta (it cannot fall
    any more), (ii) ``Hd - Hd_min`` is below the lowest value it takes on the edge of the
    run's settling band ``|q1 - q1*| = BAND |q1(0) - q1*|`` (scaled from that edge at the
    widest band, ``BAND pi/2``) and (iii) the estimate lies in :func:`frozen_interval`, where
    the loop with the estimate frozen decays faster than :data:`SETTLE_RATE` (beyond it a
    state at rest is driven off again while the estimate adapts back). ``E``, ``c``: the
    scenario's :class:`Energy` and ``c*`` when already computed. None when the loop at the
    true theta decays slower than :data:`SETTLE_RATE`."""
    E = E or Energy(scenario)
    c = level(scenario, E=E)["c_star"] if c is None else c
    interval = frozen_interval(scenario, fmus=E.fmus)
    if interval is None:
        return None
    b_ref = BAND * FALLEN_ANGLE
    return dict(component="controller", hd=NAME_HD, theta_hat=NAME_THETA_HAT,
                hd_min=E._H0, theta=_theta(scenario), K=E.law.K, w_level=c,
                theta_low=interval[0], theta_high=interval[1],
                q1_key="plant.q1_0", q1_eq=E.eq[0], b_ref=b_ref,
                s_ref=level(scenario, boundary=b_ref, E=E)["boundary"])


def roa(scenario, out_dir, samples=2000, delta=None, seed=1, stop=ROA_STOP, workers=None,
        runtime="native", log=print, fmu_dir=None, full_horizon=False):
    """Monte Carlo of initial states in the (q1, p1) plane (q2 = p2 = 0) and the (q1, q2)
    plane (p = 0), half each, drawn from boxes 1.5 times the certified set's extent, run
    through the FMUs on Dask with the adaptive law; each run's class beside the certificate.
    The runs use the ``runtime`` FMUs in ``fmu_dir`` (default: dist/native or dist/fmu),
    built there when missing or stale. A run ends at its fall (the loop's stop condition)
    or at its settling event (:func:`settle_spec`), unless ``full_horizon``. Writes
    ``roa.json`` and ``roa.png`` into ``out_dir``; returns the summary."""
    t = tune(scenario, delta)
    c, delta, K = t["c_star"], t["delta"], t["K"]
    parameter = delta ** 2 / (2.0 * K)
    if not parameter < c:
        raise CertificateError(f"{scenario.name}: the parameter term Delta^2/2K = "
                               f"{parameter:.4g} J alone reaches c* = {c:.4g} J: the certified "
                               "set is empty (idapbc tune gives the K that makes room)")
    E = Energy(scenario)
    eq = E.eq
    extent = {}
    for axis in (0, 1, 2):                  # q1, q2, p1: where W = c* along the axis
        def w(v, axis=axis):
            x = list(eq)
            x[axis] = eq[axis] + v
            return E(x) + parameter - c
        hi = 1.0
        while w(hi) < 0 and hi < 1e9:
            hi *= 2.0
        lo = 0.0
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if w(mid) < 0 else (lo, mid)
        extent[axis] = hi
    box = {"q1": min(1.5 * extent[0], FALLEN_ANGLE), "q2": 1.5 * extent[1],
           "p1": 1.5 * extent[2]}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    settle = None if full_horizon else settle_spec(scenario, E, c)
    rows = []
    with cluster(workers=workers) as client:       # one start-up for both planes
        for plane, axes in (("q1p1", {"plant.q1_0": box["q1"], "plant.p1_0": box["p1"]}),
                            ("q1q2", {"plant.q1_0": box["q1"], "plant.q2_0": box["q2"]})):
            rows += _plane(scenario, E, out, plane, axes, eq, samples, seed, stop, runtime,
                           fmu_dir, client, parameter, c, log, settle)
    cert = [r for r in rows if r["certified"]]
    up = [r for r in rows if r["class"] in ("converged", "bounded")]
    result = {
        "scenario": scenario.name, "c_star": c, "delta": delta, "K": K,
        "parameter_term": parameter, "samples": len(rows), "certified": len(cert),
        "certified_fallen": sum(r["class"] == "fallen" for r in cert),
        "certified_not_up": sum(r["class"] not in ("converged", "bounded") for r in cert),
        "up": len(up), "up_outside_certified": sum(not r["certified"] for r in up),
        "box": box, "stop": stop, "runtime": runtime, "full_horizon": bool(full_horizon)}
    result["conservatism"] = (result["up_outside_certified"] / len(up)) if up else None
    write_json(out / "roa.json", result)
    with open(out / "samples.json", "w") as f:
        json.dump(rows, f)
    _figure(scenario, E, rows, c, parameter, box, out / "roa.png")
    return result


def _plane(scenario, E, out, plane, axes, eq, samples, seed, stop, runtime, fmu_dir, client,
           parameter, c, log, settle=None):
    """The Monte Carlo of one plane of :func:`roa`: its rows (state, class, W(0),
    certified)."""
    rows = []
    spec = out / f"{plane}.toml"
    shipped = Path(scenario.source).resolve() == SCENARIO_DIR / f"{scenario.name}.toml"
    base = scenario.name if shipped else scenario.source    # no machine's path in the spec
    lines = [f'name = "roa_{scenario.name}_{plane}"', f'base = "{base}"',
             'mode = "monte-carlo"', f"samples = {samples // 2}", f"seed = {seed}",
             f"stop = {stop!r}", 'runs = ["adaptive"]', "", "[monte-carlo]"]
    centres = {"plant.q1_0": eq[0], "plant.q2_0": eq[1], "plant.p1_0": 0.0}
    for key, half in axes.items():
        centre = centres[key]
        lines.append(f'"{key}" = {{ low = {centre - half!r}, high = {centre + half!r} }}')
    spec.write_text("\n".join(lines) + "\n")
    log(f"{plane}: {samples // 2} initial states, {stop:g} s each ({runtime} FMUs)")
    summary = run_sweep(str(spec), out / plane, runtime=runtime, fmu_dir=fmu_dir,
                        client=client, settle=settle)
    with open(Path(summary["dir"]) / "results.csv") as f:
        for r in csv.DictReader(f):
            x = [float(r["plant.q1_0"]), float(r.get("plant.q2_0") or 0.0),
                 float(r.get("plant.p1_0") or 0.0), 0.0]
            w0 = E(x) + parameter
            rows.append({"plane": plane, "q1": x[0], "q2": x[1], "p1": x[2],
                         "class": r["class"], "W0": w0, "certified": w0 < c})
    return rows


def _figure(scenario, E, rows, c, parameter, box, path):
    import matplotlib  # here, not at the top: start-up cost (see level)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"converged": "tab:green", "bounded": "tab:blue", "fallen": "tab:red",
              "diverged": "tab:orange", "error": "black"}
    eq = E.eq
    plant = scenario.loop.interface(E.fmus).get("plant", {})
    unit = {x: (plant[f"{x}_0"].unit.replace(".", " ") if f"{x}_0" in plant else "")
            for x in ("q1", "q2", "p1")}
    label = lambda x: f"{x}(0) [{unit[x]}]" if unit[x] else f"{x}(0)"     # noqa: E731
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    for ax, plane, (xn, yn), (xs, ys) in (
            (axes[0], "q1p1", ("q1", "p1"), (0, 2)), (axes[1], "q1q2", ("q1", "q2"), (0, 1))):
        pts = [r for r in rows if r["plane"] == plane]
        for cls, color in colors.items():
            sel = [r for r in pts if r["class"] == cls]
            if sel:
                ax.scatter([r[xn] for r in sel], [r[yn] for r in sel], s=6, c=color,
                           label=f"{cls} ({len(sel)})", alpha=0.7)
        gx = np.linspace(eq[0] - box["q1"], eq[0] + box["q1"], 161)
        gy = np.linspace(eq[ys] - box[yn], eq[ys] + box[yn], 161)
        Z = np.empty((len(gy), len(gx)))
        for i, yv in enumerate(gy):
            for j, xv in enumerate(gx):
                x = list(eq)
                x[xs], x[ys] = xv, yv
                Z[i, j] = E(x) + parameter
        ax.contour(gx, gy, Z, levels=[c], colors="k", linewidths=1.5)
        ax.set_xlabel(label(xn))
        ax.set_ylabel(label(yn))
        ax.set_title(f"{plane[:2]}-{plane[2:]} plane: certified set W(0) < c* (black)")
        ax.legend(fontsize=8, loc="upper right")
    fig.suptitle(f"{scenario.name}: c* = {c:.4g} J, Delta^2/2K = {parameter:.3g} J")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

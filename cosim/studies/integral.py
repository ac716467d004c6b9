"""IDA-PBC with integral action on the passive output, on the IWIP of simulations 7-11.

The robust alternative to the inertia-estimating law (``docs/integral_action.md``): the
standard IDA-PBC law of the committed generated controller module plus an integrator on its
passive output ``yd = G^T Md^-1 p`` (the integral action of Donaire and Junco 2009, on the
passive output),

.. code-block:: text

    u   = u_ida(q, p) - KI xi          [N.m]
    xi' = yd = G^T Md^-1 p             [1/s],  xi(0) = 0

with ``u_ida`` and ``yd`` the generated ``law`` (fed the plant's true momentum, as the
thesis' scenarios do: ``input_coordinates = 0``), closed around the generated plant's
``rhs`` with its inverse-inertia perturbation ``dM`` (``qdot = (M^-1 + dM) p``) and an
optional constant matched input disturbance ``d`` [N.m] (the plant receives ``u + d``).
``KI = 0`` is the standard loop. The loop is simulated with :func:`scipy.integrate.solve_ivp`
(DOP853, tight tolerances) and sampled on the co-simulation's grid, so that the metrics of
:mod:`cosim.core.metrics` apply unchanged; its linearisation at an equilibrium is taken by
central differences.

A property that decides the whole comparison (``docs/integral_action.md``): for a constant
true inertia ``M_t`` the passive output is an exact derivative, ``yd = k qdot`` with ``k =
G^T Md^-1 M_t``, so ``C = xi - k q`` is conserved by the closed loop whatever ``KI`` and
``d`` (:func:`casimir`). The "integral" is a spring anchored at the initial position; the
equilibria form a line parametrised by ``C`` (:func:`equilibrium`), and the linearisation has
one eigenvalue exactly 0.

Standard library, numpy, scipy and the generated modules only (no sympy).
"""
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from cosim import scenarios
from cosim.core import metrics
from cosim.studies import inertia
from fmu_src.contract import NAME_THETA_HAT, NAME_U

#: Relative step of the central differences (on a state of order 1).
EPS = 1e-7
#: Integrator tolerances of :func:`simulate`.
RTOL, ATOL = 1e-11, 1e-13
#: The multiples ``rho`` of :func:`ki_rule` compared in :func:`comparison`.
RHOS = (0.1, 0.3, 1.0)


def _values(params):
    return {name: value for name, value, *_ in params}


@dataclass
class IntegralLoop:
    """The IWIP closed loop with the standard law plus ``-KI xi``, ``xi' = yd``.

    Parameters
    ----------
    D11 : float
        Structured inverse-inertia perturbation [1/(kg.m2)]: ``dM = D11 v v^T`` with ``v``
        the generated controller's ``direction_3`` (as the scenario layer sets it); ignored
        when ``dM`` is given.
    KI : float
        Integral gain [N.m]; 0 is the standard law.
    d : float
        Constant matched input disturbance [N.m], added to ``u`` at the plant's input.
    dM : tuple of float or None
        ``(dM11, dM12, dM22)`` [1/(kg.m2)], the plant's inverse-inertia perturbation.
    output : str
        What ``xi`` integrates: ``"passive"`` (default), the passive output ``yd`` [1/s], so
        ``xi`` [1] and ``KI`` [N.m]; or ``"position"``, the position ``k0 q`` whose rate is
        ``yd`` on the nominal plant (``k0 = G^T Md^-1 M``, nominal ``M``) [1], so ``xi`` [s]
        and ``KI`` [N.m/s]: an integral of a non-passive output, outside the energy argument.
    mods : tuple or None
        ``(plant module, controller module)``; default :func:`cosim.studies.inertia.modules`.
    """

    D11: float = 0.0
    KI: float = 0.0
    d: float = 0.0
    dM: tuple = None
    mods: tuple = None
    output: str = "passive"

    def __post_init__(self):
        P, C = self.mods = self.mods or inertia.modules()
        self.controller_values = _values(C.PARAMETERS)
        self.model = C.MODEL(**self.controller_values)
        if self.dM is None:
            v = self.model.direction_3()
            self.dM = (self.D11 * v[0] * v[0], self.D11 * v[0] * v[1], self.D11 * v[1] * v[1])
        pv = _values(P.PARAMETERS)
        pv.update(dM11=self.dM[0], dM12=self.dM[1], dM22=self.dM[2])
        self.plant = P.MODEL(**pv)
        M0 = inertia.nominal_inertia(P)
        self.M_nominal = np.array([[M0[0], M0[1]], [M0[1], M0[2]]])
        dM = np.array([[self.dM[0], self.dM[1]], [self.dM[1], self.dM[2]]])
        #: The plant's true inertia ``(M^-1 + dM)^-1`` [kg.m2].
        self.M_true = np.linalg.inv(np.linalg.inv(self.M_nominal) + dM)
        # yd is linear in p: its row G^T Md^-1 [1/(kg.m2)] from unit momenta
        self.yd_row = np.array([self.model.law(0.0, 0.0, 0.0, *e)[2]
                                for e in ((1.0, 0.0), (0.0, 1.0))])
        #: ``k = G^T Md^-1 M_true`` [1/rad]: ``yd = k qdot`` on this plant.
        self.k = self.yd_row @ self.M_true
        #: ``k0 = G^T Md^-1 M`` [1/rad] with the nominal inertia (``K2 (gamma2, 1)``).
        self.k0 = self.yd_row @ self.M_nominal
        if self.output not in ("passive", "position"):
            raise ValueError(f"output = {self.output!r}: 'passive' or 'position'")

    def integrand(self, s, yd):
        """``xi'`` at the loop state ``s`` given its ``yd`` [1/s]: ``yd`` or ``k0 q``."""
        return yd if self.output == "passive" else float(self.k0 @ np.asarray(s[:2]))

    def control(self, s):
        """``(u, u_ida, yd)`` at the loop state ``s = (q1, q2, p1, p2, xi)``: ``u`` [N.m] the
        controller's output (without ``d``), ``u_ida`` [N.m] the standard law, ``yd`` [1/s]."""
        u_ida, _, yd = self.model.law(0.0, *s[:4])
        return u_ida - self.KI * s[4], u_ida, yd

    def rhs(self, t, s):
        """``ds/dt`` of the loop state ``s = (q1, q2, p1, p2, xi)`` [rad, rad, kg.m2/s,
        kg.m2/s, 1] at time ``t`` [s]."""
        u, _, yd = self.control(s)
        return np.array(self.plant.rhs(t, *s[:4], u + self.d) + (self.integrand(s, yd),))

    def jacobian(self, at=None):
        """The Jacobian of :meth:`rhs` at ``at`` (default the origin), central differences.

        Returns
        -------
        ndarray, shape (5, 5)
            ``d(ds/dt)/ds`` with the units of the state's entries.
        """
        at = np.zeros(5) if at is None else np.asarray(at, dtype=float)
        J = np.zeros((5, 5))
        for i in range(5):
            e = np.zeros(5)
            e[i] = EPS * max(1.0, abs(at[i]))
            J[:, i] = (self.rhs(0.0, at + e) - self.rhs(0.0, at - e)) / (2 * e[i])
        return J

    def eigenvalues(self, at=None):
        """Eigenvalues [1/s] of the linearisation at ``at`` (default: the equilibrium of
        :func:`equilibrium` with ``C = 0``), sorted by real part, largest first. With ``KI =
        0`` the ``xi`` row decouples and one eigenvalue 0 belongs to ``xi`` alone; for ``KI !=
        0`` it is the conserved ``C`` (module docstring)."""
        at = equilibrium(self, 0.0) if at is None else at
        ev = np.linalg.eigvals(self.jacobian(at))
        return ev[np.argsort(-ev.real)]


def casimir(loop, s):
    """``C = xi - k q`` [1], conserved along the loop with ``output = "passive"`` for constant
    inertia (``k = G^T Md^-1 M_true``): ``C' = yd - k M_true^-1 p = 0``."""
    s = np.asarray(s, dtype=float)
    return s[..., 4] - s[..., :2] @ loop.k


def equilibrium(loop, C=0.0):
    """The loop's equilibrium on the level ``C`` of :func:`casimir`.

    Every equilibrium has ``p = 0`` and, from ``pdot2 = u + d = 0`` and ``pdot1 = b g sin q1
    - u - d = 0``, ``q1 = 0`` (upright) and ``u = -d``; ``u`` is affine in ``q2`` and ``xi =
    C + k2 q2`` there, which fixes ``q2``. With ``output = "position"`` (``C`` ignored)
    ``xi' = k0 q = 0`` fixes ``q2 = 0`` and ``u = -d`` fixes ``xi`` (``KI != 0``).

    Returns
    -------
    ndarray
        ``(q1, q2, p1, p2, xi)`` = ``(0, q2*, 0, 0, C + k2 q2*)``.
    """
    if loop.output == "position" and loop.KI != 0:
        u0 = loop.control((0.0, 0.0, 0.0, 0.0, 0.0))[0]
        return np.array([0.0, 0.0, 0.0, 0.0, (u0 + loop.d) / loop.KI])

    def residual(q2):
        return loop.control((0.0, q2, 0.0, 0.0, C + loop.k[1] * q2))[0] + loop.d
    r0, r1 = residual(0.0), residual(1.0)
    q2 = -r0 / (r1 - r0)
    return np.array([0.0, q2, 0.0, 0.0, C + loop.k[1] * q2])


def nominal_slowest_rate(mods=None):
    """``|Re|`` [1/s] of the slowest eigenvalue of the standard loop on the nominal plant
    (``cosim.studies.inertia.eigenvalues``, ``"nominal"``): 1.45 1/s for the IWIP."""
    mods = mods or inertia.modules()
    M = inertia.nominal_inertia(mods[0])
    ev = inertia.eigenvalues(np.array([[M[0], M[1]], [M[1], M[2]]]), "nominal", mods)
    return float(-np.max(ev.real))


def ki_rule(rho, mods=None):
    """The integral gain of the stated rule, ``KI = rho Kv |lambda_slow|`` [N.m].

    The damping injection ``-Kv yd`` is the proportional part acting on ``yd``; a PI on
    ``yd``, ``-Kv (yd + xi / Ti)``, with the integral time ``Ti = 1 / (rho |lambda_slow|)``
    (``lambda_slow`` the slowest eigenvalue of the nominal loop on the nominal plant) gives
    this ``KI``: ``rho = 1`` integrates at the speed of the nominal loop's slowest mode. Fixed
    from the nominal design only, not from the scenario's plant.
    """
    mods = mods or inertia.modules()
    Kv = _values(mods[1].PARAMETERS)["Kv"]
    return rho * Kv * nominal_slowest_rate(mods)


def ki_rule_position(rho, mods=None):
    """The gain of the position integral (``output = "position"``), ``KI = rho^2 Kv
    |lambda_slow|^2`` [N.m/s]: :func:`ki_rule`'s ``KI`` over the same integral time ``Ti``
    (``xi`` of the position variant is the integral of the passive variant's ``xi``)."""
    mods = mods or inertia.modules()
    return ki_rule(rho, mods) * rho * nominal_slowest_rate(mods)


def simulate(loop, x0, stop, step=1e-3, xi0=0.0, hold=True, integrator="rk4", rtol=RTOL,
             atol=ATOL):
    """Simulate the loop from the plant state ``x0`` and ``xi(0) = xi0``.

    ``hold = True`` (default): the sampled-data loop of the co-simulation (docs/design.md
    section 7): at each ``t_k = k step`` the controller reads the plant's state and outputs
    ``u_k``, held over ``[t_k, t_k + step]``; ``xi`` integrates its integrand held likewise,
    ``xi_(k+1) = xi_k + step xi'_k`` (exact for the held input, as the controller FMU
    integrates ``theta_hat``). Each held step is integrated by the generated plant's own
    ``step`` (classical RK4, the FMU's integrator; ``integrator = "rk4"``) or by ``solve_ivp``
    (``integrator = "solve_ivp"``, slow: for checks). ``hold = False``: the continuous loop,
    one ``solve_ivp`` call (DOP853) sampled every ``step``.

    Parameters
    ----------
    loop : IntegralLoop
    x0 : sequence of 4 floats
        ``(q1, q2, p1, p2)`` at ``t = 0`` [rad, rad, kg.m2/s, kg.m2/s].
    stop : float
        Horizon [s].
    step : float
        Sampling interval of the record [s] (the co-simulation's communication step).
    hold : bool
        Sampled-data (zero-order hold) or continuous loop.
    integrator : str
        ``"rk4"`` or ``"solve_ivp"``, for the held steps.
    rtol, atol : float
        Tolerances of ``solve_ivp`` (DOP853).

    Returns
    -------
    ndarray
        Structured array with fields ``time`` [s], ``q1``, ``q2`` [rad], ``p1``, ``p2``
        [kg.m2/s], ``xi`` [1], ``u`` [N.m] (the controller's output) and ``theta_hat``
        (= ``xi``, for :func:`cosim.core.metrics.compute`).
    """
    n = int(round(stop / step))
    t = np.linspace(0.0, n * step, n + 1)
    s0 = np.array(list(x0) + [xi0], dtype=float)
    if hold:
        y = _held(loop, t, s0, step, integrator, rtol, atol)
    else:
        sol = solve_ivp(loop.rhs, (0.0, t[-1]), s0, method="DOP853", t_eval=t, rtol=rtol,
                        atol=atol)
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed: {sol.message}")
        y = sol.y
    return _record(loop, t, y)


def _held(loop, t, s0, step, integrator, rtol, atol):
    """``(5, len(t))`` array of ``(q1, q2, p1, p2, xi)`` at the times ``t`` of the
    sampled-data loop from ``s0``: ``u`` and ``xi``'s integrand held over each ``step``
    (:func:`simulate`)."""
    y = np.empty((5, len(t)))
    y[:, 0] = s0
    x, xi = tuple(s0[:4]), s0[4]
    for k in range(len(t) - 1):
        u, _, yd = loop.control(x + (xi,))
        rate = loop.integrand(x, yd)
        if integrator == "rk4":
            x = loop.plant.step(t[k], x, u + loop.d, step)
        else:
            sol = solve_ivp(lambda tt, z: loop.plant.rhs(tt, *z, u + loop.d),
                            (t[k], t[k + 1]), x, method="DOP853", rtol=rtol, atol=atol)
            x = tuple(sol.y[:, -1])
        xi = xi + step * rate
        y[:4, k + 1], y[4, k + 1] = x, xi
    return y


def _record(loop, t, y):
    """The structured record of :func:`simulate` from the states ``y`` at the times ``t``,
    with the controller's output ``u`` at each."""
    out = np.zeros(len(t), dtype=[(k, float) for k in
                                  ("time", "q1", "q2", "p1", "p2", "xi", NAME_U, NAME_THETA_HAT)])
    out["time"] = t
    for i, k in enumerate(("q1", "q2", "p1", "p2", "xi")):
        out[k] = y[i]
    out[NAME_U] = [loop.control(y[:, j])[0] for j in range(len(t))]
    out[NAME_THETA_HAT] = y[4]
    return out


def scenario(name):
    """``(D11 [1/(kg.m2)], x0, stop [s], step [s])`` of a shipped scenario (e.g. ``"sim7"``)."""
    sc = scenarios.load(name)
    plant = sc.parameters.get("plant", {})
    x0 = tuple(plant.get(k, 0.0) for k in ("q1_0", "q2_0", "p1_0", "p2_0"))
    return sc.uncertainty.get("D11", 0.0), x0, sc.stop, sc.step


def run(name, KI=0.0, d=0.0, mods=None, stop=None, hold=True, output="passive", x0=None):
    """Simulate a scenario's plant and initial state (or ``x0``) with the integral law.

    Returns
    -------
    (ndarray, dict)
        The record of :func:`simulate` and its metrics (:func:`cosim.core.metrics.compute`)
        plus ``final_abs_dq2`` [rad/s], ``slowest`` (largest real part of the linearisation's
        eigenvalues other than the conserved ``C``'s 0 [1/s]) and ``q2_equilibrium`` [rad]
        (the equilibrium on the run's level of ``C``).
    """
    D11, x0_sc, T, h = scenario(name)
    loop = IntegralLoop(D11=D11, KI=KI, d=d, mods=mods, output=output)
    rec = simulate(loop, x0_sc if x0 is None else x0, T if stop is None else stop, h,
                   hold=hold)
    m = metrics.compute(rec)
    last = np.array([rec[k][-1] for k in ("q1", "q2", "p1", "p2", "xi")])
    m["final_abs_dq2"] = abs(float(loop.plant.rhs(0.0, *last[:4], 0.0)[1]))
    C = float(casimir(loop, last))
    eq = equilibrium(loop, C)
    ev = loop.eigenvalues(eq)
    if output == "passive" or KI == 0:           # drop the eigenvalue 0 (C or, KI = 0, xi)
        ev = ev[np.argsort(np.abs(ev))][1:]
    rest = ev
    m["slowest"] = float(np.max(rest.real))
    m["q2_equilibrium"] = float(eq[1])
    m["casimir"] = C
    return rec, m


#: The rows of the comparison: (label, scenario whose plant and start are used).
CASES = (("sim7-10", "sim7"), ("sim11", "sim11"))


def comparison(rhos=RHOS, d=0.0, mods=None, hold=True, output="passive", x0=None):
    """``[(case, label, KI, metrics)]``: the standard law (``KI = 0``) and the integral law at
    ``KI = ki_rule(rho)`` (``ki_rule_position`` for ``output = "position"``) for each case of
    :data:`CASES`, with the disturbance ``d`` [N.m], sampled (``hold``) or continuous, from
    the scenario's start or ``x0``."""
    mods = mods or inertia.modules()
    rule = ki_rule if output == "passive" else ki_rule_position
    rows = []
    for case, name in CASES:
        for rho in (0.0,) + tuple(rhos):
            KI = rule(rho, mods) if rho else 0.0
            label = "standard" if rho == 0 else f"{output} integral, rho = {rho:g}"
            rows.append((case, label, KI, run(name, KI, d, mods, hold=hold, output=output,
                                              x0=x0)[1]))
    return rows


def table(rows):
    """Markdown table of :func:`comparison`'s rows."""
    def fmt(v, f):
        return "-" if v is None else format(v, f)
    lines = ["| case | law | KI | settling [s] | overshoot [%] | q2(T) [rad] | "
             "q2 equilibrium [rad] | max abs(q1), last 10 % [rad] | slowest Re [1/s] |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    # settling "-": never inside the band at the end; overshoot "-": q1(0) = 0
    for case, label, KI, m in rows:
        lines.append(f"| {case} | {label} | {KI:.3g} | {fmt(m['settling_time'], '.2f')} | "
                     f"{fmt(m['overshoot'], '.1f')} | {m['final_q2']:.3g} | "
                     f"{m['q2_equilibrium']:.3g} | {m['ultimate_bound_q1']:.2g} | "
                     f"{m['slowest']:.3g} |")
    return "\n".join(lines)


def figures(outdir, mods=None, d=0.01):
    """q1, q2 and u of simulation 7's plant (standard and integral laws), without and with
    the disturbance ``d`` [N.m], written as PNGs into ``outdir``; returns their paths."""
    # imported here: matplotlib.use selects the backend of the whole process, which only
    # drawing these figures may do (not importing this module)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mods = mods or inertia.modules()
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    for tag, dist, case in (("sim7", 0.0, "sim7"), ("sim7_disturbance", d, "sim7"),
                            ("sim11", 0.0, "sim11")):
        fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
        stop = 60.0
        for rho in (0.0,) + RHOS:
            KI = ki_rule(rho, mods) if rho else 0.0
            rec, _ = run(case, KI, dist, mods, stop=stop)
            label = "standard" if rho == 0 else f"integral, KI = {KI:.3g} N m"
            axes[0].plot(rec["time"], rec["q1"], label=label)
            axes[1].plot(rec["time"], rec["q2"], label=label)
            axes[2].plot(rec["time"], rec[NAME_U], label=label)
        axes[0].set_ylabel(r"$q_1$ [rad]")
        axes[1].set_ylabel(r"$q_2$ [rad]")
        axes[2].set_ylabel(r"$u$ [N m]")
        axes[2].set_xlabel("time [s]")
        title = {"sim7": "plant and start of simulations 7-10 (D11 = -22)",
                 "sim7_disturbance": f"simulations 7-10, constant matched disturbance "
                                     f"d = {d:g} N m",
                 "sim11": "plant and start of simulation 11 (D11 = 15)"}[tag]
        axes[0].set_title(title)
        axes[0].legend(fontsize=8)
        for ax in axes:
            ax.grid(True, alpha=0.3)
        fig.tight_layout()
        path = outdir / f"{tag}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


#: The constant matched input disturbance of the comparison [N.m].
DISTURBANCE = 0.01


def main():
    """Print the comparison tables in Markdown (about a minute)."""
    mods = inertia.modules()
    print(f"nominal slowest rate {nominal_slowest_rate(mods):.6g} 1/s; KI rule: "
          + ", ".join(f"rho = {r:g}: KI = {ki_rule(r, mods):.4g} N.m" for r in RHOS)
          + "; position rule: "
          + ", ".join(f"{ki_rule_position(r, mods):.4g} N.m/s" for r in RHOS))
    print("\nsampled (h = 1 ms, zero-order hold), no disturbance")
    print(table(comparison(mods=mods)))
    print("\ncontinuous, no disturbance")
    print(table(comparison(mods=mods, hold=False)))
    print(f"\nsampled, d = {DISTURBANCE} N.m, from the scenario's start")
    print(table(comparison(d=DISTURBANCE, mods=mods)))
    print(f"\nsampled, d = {DISTURBANCE} N.m, from rest at the origin")
    print(table(comparison(d=DISTURBANCE, mods=mods, x0=(0.0, 0.0, 0.0, 0.0))))
    print(f"\nsampled, d = {DISTURBANCE} N.m, from the scenario's start, position integral")
    print(table(comparison(d=DISTURBANCE, mods=mods, output="position")))


if __name__ == "__main__":
    main()

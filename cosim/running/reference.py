"""Monolithic reference solutions of the closed loop, integrated with scipy.

They call the very functions the FMUs run (the generated modules of the system
description: the plant's field ``rhs`` and RK4 ``step``, which :mod:`plant_model` builds, and
the controller's law), which the scenario's closed loop names (``law``, ``plant``, ``rhs``,
``integrator``), with the parameter values the FMUs get; they import no designer (no
sympy):

* :func:`continuous`: the continuous-time closed loop ``[q, p, theta_hat]`` with
  ``u = u_ida - Phi theta_hat`` evaluated continuously (what the thesis analyses).
* :func:`zero_order_hold`: the sampled-data loop the Gauss-Seidel co-simulation realises:
  ``u`` and the adaptation increment computed at ``t_k`` and held over the step, the plant
  integrated between samples by ``solve_ivp``.
"""
import numpy as np
from scipy.integrate import solve_ivp

from cosim.fmus.build import default_fmus
from cosim.running import parts as run_parts
from fmu_src.adaptive_law import U
from fmu_src.contract import NAME_THETA_HAT, NAME_U

RTOL, ATOL = 1e-12, 1e-14
FIELDS = ("q1", "q2", "p1", "p2", NAME_THETA_HAT, NAME_U)


def make_law(scenario, run, fmus=None):
    """The controller of ``scenario`` for ``run`` (``"standard"`` or ``"adaptive"``)."""
    return run_parts.model(scenario.loop, scenario, run,
                           default_fmus(scenario.loop, fmus))[0]


def _table(t, z, law):
    out = np.zeros(len(t), dtype=[("time", float)] + [(f, float) for f in FIELDS])
    out["time"] = t
    for i, f in enumerate(FIELDS[:5]):
        out[f] = z[i]
    out[NAME_U] = [law.control(ti, *zi[:4], zi[4])[U] for ti, zi in zip(t, np.transpose(z))]
    return out


def _setup(scenario, run, stop, step, fmus):
    """``(step, n, law, params, x0)`` of a reference run: the step [s] and number of steps
    (the scenario's where not given), the loop's law model, the plant's parameters and its
    initial state."""
    stop = scenario.stop if stop is None else stop
    step = scenario.step if step is None else step
    law, params, x0 = run_parts.model(scenario.loop, scenario, run,
                                      default_fmus(scenario.loop, fmus))
    return step, int(round(stop / step)), law, params, x0


def continuous(scenario, run, stop=None, step=None, fmus=None):
    """Continuous closed loop sampled at the communication points ``0, h, ..., stop``."""
    step, n, law, params, x0 = _setup(scenario, run, stop, step, fmus)
    rhs = run_parts.models(scenario.loop).rhs
    t_eval = np.arange(n + 1) * step

    def f(t, z):
        u = law.control(t, z[0], z[1], z[2], z[3], z[4])[U]
        return (*rhs(t, z[:4], u, params), law.adaptation_rate(t, *z[:4]))

    z0 = (*x0, law.theta_hat)
    sol = solve_ivp(f, (0.0, t_eval[-1]), z0, method="DOP853", t_eval=t_eval,
                    rtol=RTOL, atol=ATOL)
    return _table(sol.t, sol.y, law)


def zero_order_hold(scenario, run, stop=None, step=None, fmus=None):
    """Sampled-data closed loop: ``u_k`` held on ``[t_k, t_k + h)``, plant by ``solve_ivp``."""
    step, n, law, params, x0 = _setup(scenario, run, stop, step, fmus)
    rhs = run_parts.models(scenario.loop).rhs
    z = np.zeros((5, n + 1))
    x = np.array(x0, dtype=float)
    for k in range(n + 1):
        t = k * step
        z[:4, k], z[4, k] = x, law.theta_hat
        if k == n:
            break
        u = law.outputs(t, *x)[U]
        law.advance(t, step, *x)
        sol = solve_ivp(lambda s, y: rhs(s, y, u, params), (t, t + step), x,
                        method="DOP853", rtol=RTOL, atol=ATOL)
        x = sol.y[:, -1]
    law_for_u = make_law(scenario, run, fmus)
    return _table(np.arange(n + 1) * step, z, law_for_u)


def direct_loop(scenario, run, stop=None, step=None, fmus=None):
    """The co-simulation's computation without FMI: the FMUs' own integrator and law called
    in a Python loop in Gauss-Seidel order. Returns the table of :func:`continuous`."""
    step, n, law, params, x0 = _setup(scenario, run, stop, step, fmus)
    integ = run_parts.models(scenario.loop).integrator(params)
    z = np.zeros((6, n + 1))
    x = tuple(float(v) for v in x0)
    t0 = 0.0
    for k in range(n + 1):
        t = t0 + k * step
        u = law.outputs(t, *x)[U]
        z[0, k], z[1, k], z[2, k], z[3, k] = x
        z[4, k], z[5, k] = law.theta_hat, u
        if k == n:
            break
        law.advance(t, step, *x)
        x = integ.step(t, x, u, step)
    out = np.zeros(n + 1, dtype=[("time", float)] + [(f, float) for f in FIELDS])
    out["time"] = np.arange(n + 1) * step
    for i, f in enumerate(FIELDS):
        out[f] = z[i]
    return out

"""The controller FMU's parts (:class:`~controller.runtime.parts.Parts`): the law, each
uncertainty case's regressor, its step integral and the adaptive law composed symbolically
per case, the state from what ``input_coordinates = 1`` reads, the conditions, the
inertia-estimating law's model where the design offers it
(:mod:`controller.runtime.estimator`), and the variable tables. Design time only.
"""
import sympy as sp

from plant_model.hamiltonian import leading_minors as _minors, sensors as _measured

from fmu_src.contract import (CONTROLLER, CONTROLLER_OUTPUTS, OUT_THETA_HAT, STATE_INPUT_SUFFIX,
                              named)
from fmu_src.contract import text as row_text

from .. import codegen
from .estimator import INERTIA_ENTRIES, estimating, estimation, estimator_parts
from .parts import (STEP, Parts, command, expanded, fmu_unit, inertia_unit, input_unit,
                    model_names, origin, rules)


def controller_parts(d):
    """The :class:`Parts` of the controller of design ``d``: the law, each case's regressor
    and its step integral, and the adaptive law composed symbolically per case (Propositions
    3.1/3.2: ``u = u_ida - Phi theta_hat``; the increment ``K yd integral(Phi)`` of
    ``theta_hat`` over a step with the state held), which the C runtime calls."""
    s = d.system
    x = list(s.q) + list(s.p)
    law = [expanded(d, e) for e in list(d.u_ida) + [d.Hd] + list(d.yd)]
    conditions, labels = _conditions(d)
    methods = [codegen.method("law", [s.t] + x, law, doc="(u_ida..., Hd, yd...)")]
    exprs = list(law) + conditions
    _, Tinv = _measured(s)
    measured, p_of, angles, rates = _from_measured(d, Tinv)
    methods.append(measured)
    exprs += p_of
    for code, r in sorted(d.regressors.items()):
        case_methods, case_exprs = _case_methods(d, code, r, law, x)
        methods += case_methods
        exprs += case_exprs
    methods.append(codegen.method("conditions", (), conditions, doc="must all be > 0"))
    estimator, est_methods = [], []
    if Tinv is not None and estimating(d):
        est_methods, exprs_e, estimator = estimator_parts(d, Tinv, angles, rates)
        exprs += exprs_e
    params = _controller_parameters(d, exprs)
    return Parts(model_names(s)[1], params, methods,
                 f"{s.title or s.name}: IDA-PBC law (generated).", origin(s),
                 f"`{command(s)}`", _tables(d, params, labels, estimator), est_methods)


def _conditions(d):
    """``(conditions, labels)``: the leading minors of Md (at q* for M(q)), of Kv and of the
    Hessian of Vd at q*, which must all be > 0."""
    s = d.system
    hess = sp.hessian(d.Vd, s.q).subs(dict(zip(s.q, s.equilibrium)))
    Md = s.Md.subs(dict(zip(s.q, s.equilibrium))) if d.varying else s.Md    # M(q): at q*
    conditions = [expanded(d, c) for c in _minors(Md) + _minors(s.Kv) + _minors(hess)]
    labels = ([f"Md > 0 (leading minor {k}{' at q*' if d.varying else ''})"
               for k in range(1, s.n + 1)]
              + [f"Kv > 0 (leading minor {k})" for k in range(1, s.Kv.shape[0] + 1)]
              + [f"argmin Vd = q* (Hessian leading minor {k})" for k in range(1, s.n + 1)])
    return conditions, labels


def _case_methods(d, code, r, law, x):
    """``(methods, expressions)`` of the uncertainty case ``code`` (regressor ``r``): Phi,
    its integral over a step, with one input the adaptive law and the increment of
    theta_hat, and the direction v of an inertia case."""
    s = d.system
    h = sp.Symbol(STEP, positive=True)
    phi = expanded(d, r.Phi[0])
    integral = step_integral(phi, s.t, h) if r.time_only else h * phi
    methods = [codegen.method(f"phi_{code}", [s.t] + x, phi, doc=f"Phi of case {code}"),
               codegen.method(f"phi_int_{code}", [s.t, h] + x, integral,
                              doc=f"integral of Phi of case {code} over [t, t + h]")]
    exprs = [phi, integral]
    if len(d.u_ida) == 1:
        theta = sp.Symbol(CONTROLLER_OUTPUTS[OUT_THETA_HAT], real=True)
        gain = sp.Symbol("K", real=True)
        u_adapt = -phi * theta
        methods += [
            codegen.method(f"adaptive_{code}", [s.t] + x + [theta],
                           [law[0] + u_adapt, law[0], u_adapt, law[1], law[2]],
                           doc=f"(u, u_ida, u_adapt, Hd, yd) of case {code}"),
            codegen.method(f"increment_{code}", [s.t, h] + x + [gain],
                           gain * law[2] * integral,
                           doc=f"increment of theta_hat over [t, t + h], case {code}")]
    if r.direction is not None:
        v = [expanded(d, e) for e in r.direction]
        methods.append(codegen.method(f"direction_{code}", (), v,
                                      doc=f"v of case {code}: dM = theta v v^T"))
        exprs += v
    return methods, exprs


def step_integral(phi, t, h):
    """``integral of phi over [t, t + h]`` for a regressor of time alone, in closed form
    (parameters taken non-zero, so that no case distinction is left: sin(w t) gives
    (cos(w t) - cos(w (t + h))) / w); ``h phi(t)`` where sympy finds no closed form."""
    tau = sp.Symbol("tau", real=True)
    nonzero = {sym: sp.Dummy(sym.name, nonzero=True, real=True)
               for sym in phi.free_symbols - {t}}
    body = phi.xreplace(nonzero).subs(t, tau)
    integral = sp.integrate(body, (tau, t, t + h))
    if integral.has(sp.Integral) or integral.has(sp.Piecewise):
        return h * phi
    return sp.simplify(integral).xreplace({v: k for k, v in nonzero.items()})


def _controller_parameters(d, exprs):
    s = d.system
    used = set().union(*(e.free_symbols for e in exprs))
    physical = [q.symbol for q in s.parameters.values() if q.symbol in used]
    gains = [q.symbol for q in s.gains.values() if q.name not in d.fixed()]
    return physical + [g for g in gains if g not in physical]


def _tables(d, params, labels, estimator):
    """The controller's variable tables: its parameters ``params`` and gains, inputs,
    regressors, condition ``labels`` and, with the ``estimator``'s parameter rows, the
    inertia-estimating law's."""
    s = d.system
    info = [(q.name, q.value, fmu_unit(q.unit, f"[parameters] {q.name}"),
             row_text(named(CONTROLLER, "{name}"), text=q.description or q.name))
            for q in s.parameters.values() if q.symbol in params]
    info += [(q.name, q.value, fmu_unit(q.unit, f"[design.gains] {q.name}"),
              row_text(named(CONTROLLER, "{gain}"), text=q.description or f"gain {q.name}"))
             for q in s.gains.values() if q.name not in d.fixed()]
    inputs = _controller_inputs(s)
    tables = {"NAME": model_names(s)[1], "TITLE": s.title, "PARAMETERS": info,
              "INPUTS": inputs,
              **({"INPUT_UNIT": input_unit(s, 0)} if input_unit(s, 0) != "N.m" else {}),
              "REGRESSORS": [(code, r.kind, r.theta)
                             for code, r in sorted(d.regressors.items())],
              "MEASURED": len(s.measured),
              **({} if s.measured else {"VELOCITIES": s.n}),
              "RULES": rules(q for q in s.parameters.values() if q.symbol in params),
              "CONDITIONS": tuple(labels)}
    if estimator:
        tables["ESTIMATOR"] = estimator
        tables["ESTIMATOR_CONDITIONS"] = tuple(estimation(d).labels)
        tables["PLACED_CONDITIONS"] = tuple(estimation(d).placed_labels)
        row = named(CONTROLLER, "{e}_hat")
        tables["ESTIMATE_OUTPUTS"] = tuple(
            (row.name.format(e=n), inertia_unit(s), row_text(row, e=n))
            for n in INERTIA_ENTRIES)
    return tables


def _from_measured(d, Tinv):
    """``(method, momenta, angles, rates)``: the generated ``from_measured``, ``(q..., p...)``
    from what ``input_coordinates = 1`` reads with ``p = M(q) qdot`` and the nominal M: the
    measured angles and rates ``theta = T q`` (``Tinv`` = T^-1), or, without measured
    coordinates (``Tinv`` None), the coordinates and their velocities."""
    s = d.system
    if Tinv is None:
        velocities = [sp.Symbol(f"d{q.name}", real=True) for q in s.q]
        p_of = [expanded(d, e) for e in s.M * sp.Matrix(velocities)]
        return (codegen.method("from_measured", list(s.q) + velocities, list(s.q) + p_of,
                               doc="(q..., p...) from the coordinates and their velocities, "
                               "p = M(q) qdot with the nominal M"), p_of, None, None)
    angles = [sp.Symbol(m.name, real=True) for m in s.measured]
    rates = [sp.Symbol(f"d{m.name}", real=True) for m in s.measured]
    q_of = Tinv * sp.Matrix(angles)
    M = s.M.subs(dict(zip(s.q, q_of)), simultaneous=True) if d.varying else s.M
    p_of = [expanded(d, e) for e in M * Tinv * sp.Matrix(rates)]
    return (codegen.method("from_measured", angles + rates, list(q_of) + p_of,
                           doc="(q..., p...) from the measured angles and rates, p = M qdot "
                           "with the nominal M"), p_of, angles, rates)


def _controller_inputs(s):
    """The controller's inputs ``[(name, unit, description)]`` (the contract's rows): q, p,
    then the measured angles and rates when the description has them."""
    q_row, p_row = named(CONTROLLER, "{q}"), named(CONTROLLER, "{p}")
    suffix = STATE_INPUT_SUFFIX if s.measured else ""     # q: used by both choices
    inputs = ([(q.name, s.unit(i)[0], row_text(q_row, q=q.name) + suffix)
               for i, q in enumerate(s.q)]
              + [(p.name, s.unit(i)[2], row_text(p_row, p=p.name) + STATE_INPUT_SUFFIX)
                 for i, p in enumerate(s.p)])
    m_row, dm_row = named(CONTROLLER, "{m}"), named(CONTROLLER, "d{m}")
    inputs += [(m_row.name.format(m=m.name), m_row.unit,
                row_text(m_row, text=m.description or m.name)) for m in s.measured]
    inputs += [(dm_row.name.format(m=m.name), dm_row.unit, row_text(dm_row, m=m.name))
               for m in s.measured]
    if not s.measured:
        dq_row = named(CONTROLLER, "d{q}")
        inputs += [(dq_row.name.format(q=q.name), s.unit(i)[1], row_text(dq_row, q=q.name))
                   for i, q in enumerate(s.q)]
    return inputs

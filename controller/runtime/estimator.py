"""The inertia-estimating law's model in the controller FMU (certainty equivalence, DREM;
docs/design.md section 11): the certainty-equivalence and pole-placing laws over the
estimate ``Mhat`` and their conditions, the velocities from the measured rates, the step
regression accumulated into ``Q``, ``Y``, the DREM update of the estimate, and the
estimator's parameter rows. Design time only.
"""
import sympy as sp

from fmu_src.contract import CONTROLLER, INERTIA_ENTRIES, named
from fmu_src.contract import text as row_text

from .. import codegen
from ..estimation import estimation_design
from ..values import parameter_values
from .parts import STEP, expanded, inertia_unit

#: The estimator's accumulated data in order: the symmetric 3 x 3 excitation Q (upper
#: triangle by rows), then the extended regression Y.
ESTIMATOR_DATA = tuple("est_" + n for n in ("Q11", "Q12", "Q13", "Q22", "Q23", "Q33",
                                             "Y1", "Y2", "Y3"))


def estimating(d):
    """True when the design offers the inertia-estimating law: constant M, n = 2, one input
    (its velocities come from the measured rates)."""
    s = d.system
    return not d.varying and s.n == 2 and s.G.shape[1] == 1


_ESTIMATIONS = {}


def estimation(d):
    """:func:`controller.estimation.estimation_design` of ``d``, derived once per design."""
    if id(d) not in _ESTIMATIONS:
        _ESTIMATIONS.clear()
        _ESTIMATIONS[id(d)] = (d, estimation_design(d))
    return _ESTIMATIONS[id(d)][1]


def estimator_parts(d, Tinv, angles, rates):
    """``(methods, expressions, parameter rows)`` of the inertia-estimating law: the
    certainty-equivalence law and its conditions over ``Mhat``, the velocities from the
    measured rates (``Tinv`` = T^-1 of the measured ``angles``, ``rates``), the step
    regression accumulated into ``Q``, ``Y`` and the DREM update of the estimate."""
    s = d.system
    e = estimation(d)
    q, v, ent = list(s.q), list(e.v), list(e.entries)
    law = [expanded(d, x) for x in (e.u, e.Hd, e.yd)]
    placed = [expanded(d, e.placed_u)] + law[1:]
    conds = [expanded(d, x) for x in e.conditions]
    placed_conds = [expanded(d, x) for x in e.placed_conditions]
    h = sp.Symbol(STEP, positive=True)
    gain = sp.Symbol("est_gain", real=True)
    data, accumulate, update = _regression(d, e, h, gain)
    methods = [
        codegen.method("ce_law", [s.t] + q + v + ent, law,
                       doc="(u, Hd, yd) of the certainty-equivalence law at the estimate"),
        codegen.method("ce_conditions", ent, conds,
                       doc="conditions of the certainty-equivalence design (> 0)"),
        codegen.method("placed_law", [s.t] + q + v + ent, placed,
                       doc="(u, Hd, yd) of the pole-placing law at the estimate: the "
                           "certainty-equivalence law with the nominal loop's poles"),
        codegen.method("placed_conditions", ent, placed_conds,
                       doc="conditions of the pole-placing law (> 0)"),
        codegen.method("velocities_from_measured", angles + rates,
                       list(Tinv * sp.Matrix(angles)) + list(Tinv * sp.Matrix(rates)),
                       doc="(q..., qdot...) from the measured angles and rates"),
        codegen.method("accumulate", [h] + data + list(e.previous) + q + v, accumulate,
                       doc="(Q..., Y...) after the regression of one step"),
        codegen.method("drem", [gain, h] + data + ent, update,
                       doc="the estimate after one DREM step (needs Q11 Q22 Q33 > 0)")]
    exprs = law + placed + conds + placed_conds + accumulate
    return methods, exprs, _estimator_rows(s)


def _regression(d, e, h, gain):
    """``(data, accumulate, update)``: the symbols of :data:`ESTIMATOR_DATA`, ``(Q..., Y...)``
    after one step's regression ``Mhat phi = y`` (``Q + Phi Phi^T``, ``Y + Phi y``), and the
    estimate after one implicit DREM step of gain ``gain`` over the step ``h``, mixed by
    ``adj(Q)`` and normalised by Hadamard's ratio ``det Q / prod diag Q``."""
    data = [sp.Symbol(name, real=True) for name in ESTIMATOR_DATA]
    Q = sp.Matrix([[data[0], data[1], data[2]], [data[1], data[3], data[4]],
                   [data[2], data[4], data[5]]])
    Y = sp.Matrix(data[6:9])
    f1, f2 = e.phi
    Phi = sp.Matrix([[f1, 0], [f2, f1], [0, f2]])            # Phi^T theta = Mhat phi
    y = sp.Matrix([expanded(d, x) for x in e.y])
    Qn, Yn = Q + Phi * Phi.T, Y + Phi * y
    accumulate = [Qn[0, 0], Qn[0, 1], Qn[0, 2], Qn[1, 1], Qn[1, 2], Qn[2, 2]] + list(Yn)
    scale = Q[0, 0] * Q[1, 1] * Q[2, 2]
    kappa = Q.det() / scale                     # det Q / prod diag Q in [0, 1] (Hadamard)
    mixed = Q.adjugate() * Y / scale            # adj(Q) Y = det(Q) theta, scaled likewise
    theta = sp.Matrix(list(e.entries))
    g = gain * h
    update = [(theta[i] + g * kappa * mixed[i]) / (1 + g * kappa ** 2) for i in range(3)]
    return data, accumulate, update


def _estimator_rows(s):
    """The estimator's parameter rows ``(name, type, start, unit, description)``: the
    contract's fixed ones, then the start and the box of each estimated entry of M (0.5x to
    2x its nominal value; M12 at its nominal value)."""
    values = parameter_values(s)
    nominal = [float(x.subs(values)) for x in (s.M[0, 0], s.M[0, 1], s.M[1, 1])]
    unit = inertia_unit(s)
    fixed_rows = [v for v in CONTROLLER if v.when == "estimator" and v.causality == "parameter"
                  and "{" not in v.name]
    rows = [(v.name, v.type.lower(), v.start, v.unit, v.description) for v in fixed_rows]
    for name, value in zip(INERTIA_ENTRIES, nominal):
        lo, hi = (0.5 * value, 2.0 * value) if name != "M12" else (value, value)
        starts = {"nominal": value, "box low": lo, "box high": hi}
        rows += [(v.name.format(e=name), v.type.lower(), starts[v.start], unit,
                  row_text(v, e=name))
                 for v in (named(CONTROLLER, f"{{e}}{suffix}")
                           for suffix in ("_hat_0", "_min", "_max"))]
    return rows

"""The inertia-estimating law's design (docs/design.md section 11): certainty equivalence over
an estimated constant inertia ``Mhat`` (n = 2, one input), the estimate's regression over
one communication step, and the pole-placing correction that gives the loop at the estimate
the nominal loop's poles. Design time only (sympy)."""
import dataclasses
from dataclasses import dataclass, field

import sympy as sp

from . import cache
from .calculus import grad, is_zero
from .errors import DesignFailure
from .symbolic import design
from .description import Quantity
from .values import parameter_values

#: Names of the estimated inertia entries of an n = 2 system, in the estimate's order.
INERTIA_ENTRIES = ("M11", "M12", "M22")


@dataclass
class EstimationDesign:
    """The certainty-equivalence design over an estimated inertia ``Mhat`` (constant M,
    n = 2, one input): the description's ``Md``, ``Phi(z)`` and ``Kv`` kept, the matching
    PDE solved again with ``lambda_hat = (G_perp Md Mhat^-1)^T`` (``Vd_hat`` shifted by a
    linear function so that it stays stationary at ``q*``), the momentum rebuilt from
    the measured velocities, ``p_hat = Mhat qdot``, and the plant's regression over one
    communication step ``Mhat (qdot - qdot_prev) = y`` (the estimator's data)."""

    Mhat: sp.Matrix               # symmetric, the symbols of INERTIA_ENTRIES
    entries: tuple                # those symbols, in the estimate's order
    v: tuple                      # velocity symbols (one per coordinate)
    u: sp.Expr                    # the law u(q, v; Mhat)
    Hd: sp.Expr                   # Hd_hat(q, Mhat v)
    yd: sp.Expr                   # yd_hat(q, Mhat v)
    conditions: list              # must all be > 0: Mhat, Md, Kv, Hessian of Vd_hat at q*
    labels: list
    previous: tuple               # (q_prev..., v_prev..., u_prev) symbols
    phi: tuple                    # qdot - qdot_prev
    y: tuple                      # the step integral of -grad V + G u - R qdot (trapezoid)
    placed_u: sp.Expr = None      # u + dk(Mhat) . (x - x*): the nominal loop's poles at Mhat
    placed_conditions: list = field(default_factory=list)   # conditions, then det J / det J0
    placed_labels: list = field(default_factory=list)


def estimation_design(d):
    """The :class:`EstimationDesign` of a constant-M design ``d`` with n = 2 and one input,
    or a :class:`DesignFailure` naming why the class does not hold (derived once per
    description content and designer, as :func:`design`)."""
    return cache.memoized("estimation", d.system, lambda: _derive_estimation(d), lambda e: e)


def _derive_estimation(d):
    s = d.system
    if d.varying or s.n != 2 or s.G.shape[1] != 1:
        raise DesignFailure(f"{s.path}: the inertia-estimating law is derived for constant M, "
                            "n = 2 coordinates and one input")
    values = parameter_values(s)
    entries = tuple(sp.Symbol(name + "_hat", real=True) for name in INERTIA_ENTRIES)
    Mhat = sp.Matrix([[entries[0], entries[1]], [entries[1], entries[2]]])
    nominal = d.numeric(s.M, values)
    extra = {e.name: Quantity(e.name, e, float(nominal[i, j]), "kg.m2")
             for e, (i, j) in zip(entries, ((0, 0), (0, 1), (1, 1)))}
    ce = design(dataclasses.replace(s, M=Mhat, parameters={**s.parameters, **extra},
                                    uncertainty=()))
    u_ida, Hd_ce = _stationary_at_equilibrium(s, ce, Mhat)
    v = tuple(sp.Symbol(f"d{q.name}", real=True) for q in s.q)
    p_hat = Mhat * sp.Matrix(v)
    at_p = dict(zip(s.p, p_hat))
    u = u_ida.subs(at_p, simultaneous=True)
    Hd = Hd_ce.subs(at_p, simultaneous=True)
    yd = ce.yd[0].subs(at_p, simultaneous=True)
    eq = dict(zip(s.q, s.equilibrium))
    hess = sp.hessian(ce.Vd, s.q).subs(eq)
    conds = ([Mhat[0, 0], Mhat.det()] + [s.Md[:k, :k].det() for k in (1, 2)]
             + [s.Kv[0, 0]] + [hess[0, 0], hess.det()])
    labels = (["Mhat > 0 (leading minor 1)", "Mhat > 0 (leading minor 2)",
               "Md > 0 (leading minor 1)", "Md > 0 (leading minor 2)", "Kv > 0",
               "argmin Vd_hat = q* (Hessian leading minor 1)",
               "argmin Vd_hat = q* (Hessian leading minor 2)"])
    h = sp.Symbol("step_size", positive=True)
    q_prev = tuple(sp.Symbol(f"{q.name}_prev", real=True) for q in s.q)
    v_prev = tuple(sp.Symbol(f"d{q.name}_prev", real=True) for q in s.q)
    u_prev = sp.Symbol("u_prev", real=True)
    grad_V = grad(s.V, s.q)
    grad_prev = grad_V.subs(dict(zip(s.q, q_prev)), simultaneous=True)
    dq = sp.Matrix(s.q) - sp.Matrix(q_prev)
    y = h * s.G * u_prev - h / 2 * (grad_V + grad_prev) - s.R * dq
    phi = tuple(a - b for a, b in zip(v, v_prev))
    placed_u, det_ratio = _pole_placement(s, u, Mhat, v)
    return EstimationDesign(Mhat=Mhat, entries=entries, v=v, u=u, Hd=Hd, yd=yd,
                            conditions=conds, labels=labels,
                            previous=q_prev + v_prev + (u_prev,), phi=phi, y=tuple(y),
                            placed_u=placed_u, placed_conditions=conds + [det_ratio],
                            placed_labels=labels + [_PLACEMENT_LABEL])


_PLACEMENT_LABEL = "pole placement defined (det J / det J at the nominal M)"


def _stationary_at_equilibrium(s, ce, Mhat):
    """``(u_ida, Hd)`` of the design ``ce`` at ``Mhat`` with ``Vd_hat`` made stationary at
    ``q*`` for every estimate: ``Vd_hat - g^T (q - q*)``, ``g = grad Vd_hat(q*)``.

    The description's ``Phi`` may place the minimum at ``q*`` through the nominal design (a
    linear term in ``z`` with the nominal ``lambda``); at another estimate ``g != 0`` and
    ``q*`` would not be an equilibrium. Since ``G_perp grad V(q*) = 0``, the matching gives
    ``lambda_hat . g = 0``, so the linear function ``g^T q`` solves the homogeneous equation
    and the shifted ``Vd_hat`` still matches; its Hessian is unchanged. At ``Mhat = M``,
    ``g = 0``."""
    star = [sp.nsimplify(x, [sp.pi]) for x in s.equilibrium]      # exact: pi, not 3.14159...
    eq = dict(zip(s.q, star))
    g = sp.Matrix([sp.simplify(sp.diff(ce.Vd, x).subs(eq)) for x in s.q])
    if g.is_zero_matrix:
        return ce.u_ida[0], ce.Hd
    if not is_zero(sp.simplify((ce.lam.T * g)[0])):
        raise DesignFailure(f"{s.path}: lambda_hat . grad Vd_hat(q*) is not 0: q* is not an "
                            "equilibrium the input can hold, the estimating laws do not apply")
    shift = (g.T * (sp.Matrix(s.q) - sp.Matrix(star)))[0]
    u_ida = ce.u_ida[0] + ((s.G.T * s.G).inv() * s.G.T * s.Md * ce.Minv * g)[0]
    return u_ida, ce.Hd - shift


def _pole_placement(s, u, Mhat, v):
    """``(u_placed, det J / det J0)``: the certainty-equivalence law ``u(q, v; Mhat)`` with
    a linear correction ``dk(Mhat) . (x - x*)``, ``x = (q, v)``, that gives its loop
    linearised at ``(q*, 0)`` the characteristic polynomial of the nominal design's loop
    (the same law at ``Mhat = M``), and the ratio of the placement's determinant to its
    nominal value (> 0 where the placement is defined).

    The plant linearised at the estimate is ``xdot = A x + B u``, ``A = [[0, I], [-Mhat^-1
    H, -Mhat^-1 R]]``, ``B = [0; Mhat^-1 G]`` (``H`` the Hessian of ``V`` at ``q*``). With
    one input the coefficients of ``det(sI - A - B k^T)`` are affine in ``k``, ``c = a + J
    k``: ``k = J^-1 (c0 - a)`` (Cramer's rule, no pivoting), ``c0`` the coefficients of the
    nominal loop. At ``Mhat = M``, ``dk = 0``."""
    n = s.n
    q, x = list(s.q), list(s.q) + list(v)
    at = {**dict(zip(s.q, s.equilibrium)), **{w: 0 for w in v}}
    k_ce = sp.Matrix([[sp.diff(u, w).subs(at) for w in x]])
    hess = sp.hessian(s.V, q).subs(at)
    lam = sp.Dummy("s")
    k = sp.Matrix([sp.symbols(f"_k0:{2 * n}")])

    def coefficients(M, gains):
        Minv = M.inv()
        A = sp.zeros(2 * n, 2 * n)
        A[:n, n:] = sp.eye(n)
        A[n:, :n], A[n:, n:] = -Minv * hess, -Minv * s.R
        B = sp.zeros(2 * n, 1)
        B[n:, 0] = Minv * s.G
        char = (lam * sp.eye(2 * n) - A - B * gains).det(method="berkowitz")
        return sp.Poly(sp.expand(char), lam).all_coeffs()[1:]

    nominal = dict(zip((Mhat[0, 0], Mhat[0, 1], Mhat[1, 1]),
                       (s.M[0, 0], s.M[0, 1], s.M[1, 1])))
    target = coefficients(s.M, k_ce.subs(nominal, simultaneous=True))
    J, rhs = sp.linear_eq_to_matrix([c - c0 for c, c0 in zip(coefficients(Mhat, k), target)],
                                    list(k))
    det = J.det(method="berkowitz")
    gains = J.adjugate(method="berkowitz") * rhs / det
    dk = [gains[i] - k_ce[i] for i in range(2 * n)]
    offset = [w - at.get(w, 0) for w in x]
    placed = u + sum(g * w for g, w in zip(dk, offset))
    return placed, sp.cancel(det / det.subs(nominal, simultaneous=True))

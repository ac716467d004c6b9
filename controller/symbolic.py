"""The symbolic IDA-PBC designer for constant-inertia systems of underactuation degree one.

From a :class:`controller.system.SystemDescription` it derives, with sympy:

* the potential matching equation (2.22b) ``G_perp grad V = G_perp Md M^-1 grad Vd``, a
  first-order linear PDE ``lambda . grad Vd = s(q)`` with ``lambda = (G_perp Md M^-1)^T`` and
  ``s = G_perp grad V``, solved along its characteristics ``q = q0 + lambda tau``:
  ``Vd = F(tau, z) + Phi(z)`` with ``tau = q_k / lambda_k`` (``lambda_k`` the first non-zero
  entry), ``z_i = q_i - (lambda_i / lambda_k) q_k`` (i != k) the free coordinates,
  ``F`` an antiderivative of ``s`` along the line and ``Phi`` the description's free part.
  The kinetic equation (2.22a) holds trivially: M and Md are constant and J2 = 0;
* ``Hd = p^T Md^-1 p / 2 + Vd``, the passive output ``yd = G^T Md^-1 p`` (2.28) and the law
  ``u_ida = (G^T G)^-1 G^T (grad V - Md M^-1 grad Vd) - Kv yd`` (2.20 with R2 = G Kv G^T);
* the regressor ``Phi`` of each uncertainty case from the general formula (3.27),
  ``Phi theta = [I_m 0] (phi1 - phi2)`` with ``T = [(G^T G)^-1 G^T; G_perp]``, after checking
  that the unmatched part (3.25) ``[0 I_r] (phi1 - phi2)`` vanishes; for the inertia case the
  structured perturbation ``dM = theta v v^T``, ``v`` spanning the null space of
  ``G_perp Md`` (the relaxed condition of thesis 4.5), which makes it vanish;
* the plant ``qdot = (M^-1 + dM) p``, ``pdot = -grad (V + dV) - R qdot + G (u + delta(t))``.

:meth:`SymbolicDesign.check` tests the conditions at parameter values (Md > 0, argmin Vd = q*
a strict minimum, Kv > 0) and reports the closed-loop linearisation's eigenvalues; a failed
condition raises :class:`DesignFailure` naming it and by how much. Design time only.

This module derives a design (:func:`design`, kept in the design cache), completed here with
its plant and regressors; the parts live in :mod:`controller.constant` (constant M),
:mod:`controller.varying` (M(q)), :mod:`controller.symbolic_design` (the result and its
checks), :mod:`controller.calculus` and :mod:`controller.values` (the steps they share); the
inertia-estimating law's design in :mod:`controller.estimation`.
"""
import dataclasses

import sympy as sp

from plant_model.hamiltonian import port_hamiltonian

from . import cache, numerical
from .calculus import grad, is_zero, numerically_zero, vanishes
from .constant import constant_design
from .errors import DescriptionError, DesignFailure
from .symbolic_design import Regressor, SymbolicDesign
from .values import parameter_values, with_definitions
from .varying import varying_design

__all__ = ["design", "SymbolicDesign", "Regressor", "parameter_values", "with_definitions",
           "DescriptionError", "DesignFailure"]


def design(system):
    """The :class:`SymbolicDesign` of a system description, derived symbolically once per
    description content and designer (kept in the user's cache, :mod:`controller.cache`)."""
    return cache.memoized("design", system, lambda: _derive(system),
                          lambda d: dataclasses.replace(d, system=dataclasses.replace(
                              d.system, path=system.path)))


def _derive(system):
    """Derive the :class:`SymbolicDesign` of a system description (symbolically): with M,
    Md or G depending on the configuration (not the momenta) by :mod:`controller.varying`,
    else by :mod:`controller.constant`; then completed (:func:`_completed`)."""
    s = system
    depends = s.M.free_symbols | s.Md.free_symbols | s.G.free_symbols
    if depends & set(s.q) and not depends & set(s.p):
        return _completed(varying_design(s))
    return _completed(constant_design(s))


def _completed(d):
    """``d`` checked against the potential matching (2.22b), with its plant and the
    regressors of its system's uncertainty cases."""
    path = d.system.path
    residual = d.matching = d.matching_residual()
    if numerical.has_series(d.z[0] if d.varying else 0):
        d.numerical["z"] = "Chebyshev series (integral of lambda_s / lambda_r)"
    if d.varying and numerical.has_series(d.Vd - d.system.Phi.subs(d.system.z[0], d.z[0])):
        d.numerical["Vd"] = "Chebyshev series (integrals along the characteristics)"
    if numerical.has_series(residual):
        numerically_zero(residual, d.system, d.numerical, "potential matching residual",
                         "the potential matching equation (2.22b) with the derived Vd")
    elif residual != 0 and not vanishes(residual, d.system):
        raise DesignFailure(f"{path}: the derived Vd does not solve (2.22b): residual {residual}")
    _plant(d)
    for case in d.system.uncertainty:
        d.regressors[case.phi] = _regressor(d, case)
    return d


def _plant(d):
    """The plant's ``dM``, ``qdot``, ``pdot`` (:func:`plant_model.hamiltonian.port_hamiltonian`)."""
    plant = port_hamiltonian(d.system, d.Minv, d.inputs, d.varying)
    d.dM, d.qdot, d.pdot = plant.dM, plant.qdot, plant.pdot


def _regressor(d, case):
    """``Phi`` of one uncertainty case from (3.27), after checking (3.25)."""
    s = d.system
    m = s.G.shape[1]
    where = f"{s.path}: uncertainty {case.phi} ({case.kind}, theta = {case.theta})"
    if case.kind == "input":
        if m != 1:
            raise DesignFailure(f"{where}: an input disturbance regressor needs m = 1 input")
        return Regressor(case.phi, case.kind, case.theta, sp.Matrix([case.regressor]), True)
    theta = sp.Symbol(case.theta, real=True)
    n, p_vec = s.n, sp.Matrix(s.p)
    T = ((s.G.T * s.G).inv() * s.G.T).col_join(d.G_perp)
    grad_Hd_q = grad(d.Vd, s.q)
    zero = sp.zeros(n, 1)
    direction = None
    if case.kind == "friction":
        R_theta = sp.diff(s.R, theta) * theta
        if not is_zero(sp.diff(s.R, theta, 2).norm()):
            raise DesignFailure(f"{where}: R must be linear in {theta}")
        phi1, phi2 = zero, T * R_theta * d.Minv * p_vec
    elif case.kind == "potential":
        phi1, phi2 = zero, T * grad(s.dV, s.q)
        if not is_zero(sp.diff(s.dV, theta, 2)):
            raise DesignFailure(f"{where}: dV must be linear in {theta}")
    else:                                                # inertia
        if d.varying:
            raise DesignFailure(
                f"{where}: the structured inertia case (thesis section 4.5) is derived for "
                "constant M and Md: dM = theta v v^T is a constant perturbation with v "
                "spanning the null space of G_perp Md; with Md(q) that null space turns with "
                "q, and the derivation of (3.27) for this case uses a constant Md, so its "
                "regressor is not defined for M(q) (the friction, input and potential cases "
                "are)")
        null = (d.G_perp * s.Md).nullspace()
        if len(null) != 1:
            raise DesignFailure(f"{where}: the structured inertia perturbation needs n = 2 "
                                f"(the null space of G_perp Md has dimension {len(null)})")
        v = null[0]
        v = sp.simplify(v / v[0]) if not is_zero(v[0]) else v
        direction = v
        dM = theta * v * v.T
        phi1, phi2 = T * s.Md * dM * grad_Hd_q, zero
    diff = phi1 - phi2
    unmatched = sp.simplify(diff[m])
    if unmatched != 0 and not vanishes(unmatched, s):
        raise DesignFailure(f"{where}: the unmatched part (3.25) [0 I_r](phi1 - phi2) = "
                            f"{unmatched} is not zero: Proposition 3.2 does not apply")
    Phi = sp.Matrix([sp.diff(diff[i], theta) for i in range(m)])
    if any(not is_zero(sp.diff(x, theta)) for x in Phi):
        raise DesignFailure(f"{where}: (3.27) is not linear in {theta}")
    return Regressor(case.phi, case.kind, case.theta, Phi, False, direction)

"""The design for constant M, Md, G, any n (underactuation degree one; docs/design.md
section 10): the kinetic matching (2.22a) holds trivially (J2 = 0); the potential matching
(2.22b), ``lambda . grad Vd = s(q)`` with ``lambda = (G_perp Md M^-1)^T`` and ``s = G_perp
grad V``, is solved along its characteristics ``q = q0 + lambda tau``; then the law (2.20).
Design time only (sympy)."""
import sympy as sp

from .calculus import grad, is_zero
from .errors import DesignFailure
from .symbolic_design import SymbolicDesign
from .values import parameter_values


def constant_design(s):
    """The :class:`SymbolicDesign` of the description ``s`` with constant M, Md and G:
    ``Vd`` along the characteristics of the first entry ``lambda_k`` non-zero at the
    description's values, ``Hd``, ``yd`` and ``u_ida``; before its check against (2.22b),
    its plant and regressors (:func:`controller.symbolic.design` completes it)."""
    q, p, path = s.q, s.p, s.path
    _check_matrices(s)
    Minv = s.M.inv()
    perp = s.G.T.nullspace()
    G_perp = perp[0].T
    lam = (G_perp * s.Md * Minv).T
    src = (G_perp * grad(s.V, q))[0]
    k = _direction(s, lam, src)
    if s.Md.det() == 0:
        raise DesignFailure(f"{path}: Md is singular (det(Md) = 0)")
    Mdinv = s.Md.inv()
    z, Vd = _potential(s, lam, src, k)
    p_vec = sp.Matrix(p)
    Hd = (p_vec.T * Mdinv * p_vec)[0] / 2 + Vd
    yd = s.G.T * Mdinv * p_vec
    GtG_inv_Gt = (s.G.T * s.G).inv() * s.G.T
    u_es = GtG_inv_Gt * (grad(s.V, q) - s.Md * Minv * grad(Vd, q))
    u_ida = u_es - s.Kv * yd
    return SymbolicDesign(system=s, Minv=Minv, Mdinv=Mdinv, G_perp=G_perp, lam=lam, k=k,
                          z=z, Vd=Vd, Hd=Hd, yd=yd, u_es=u_es, u_ida=u_ida)


def _constant(matrix, q, p, name, path):
    """Refuse ``matrix`` (``name``) when it depends on the coordinates or the momenta."""
    on = matrix.free_symbols & (set(q) | set(p))
    if on:
        raise DesignFailure(f"{path}: {name} must be constant (it depends on "
                            f"{', '.join(sorted(str(x) for x in on))})")


def _check_matrices(s):
    """M and Md constant and symmetric, G constant with full column rank m; the first that
    is not is refused."""
    q, p, path = s.q, s.p, s.path
    m = s.G.shape[1]
    for name, mat in (("M", s.M), ("Md", s.Md)):
        _constant(mat, q, p, name, path)
        if not (mat - mat.T).is_zero_matrix:
            raise DesignFailure(f"{path}: {name} must be symmetric ({name} - {name}^T = "
                                f"{(mat - mat.T).tolist()})")
    _constant(s.G, q, p, "G", path)            # (m = n - 1: checked by the loader)
    if s.G.rank() != m:
        raise DesignFailure(f"{path}: G must have full column rank {m} (rank {s.G.rank()})")


def _direction(s, lam, src):
    """``k``: the first entry of ``lambda`` that is not 0 at the description's values;
    without one, (2.22b) has every Vd or none as its solution, either refused."""
    defaults = parameter_values(s)
    nonzero = [i for i in range(s.n) if not is_zero(lam[i])
               and abs(float(lam[i].subs(defaults))) > 1e-12 * max(
                   1.0, *(abs(float(x.subs(defaults))) for x in lam))]
    if not nonzero:
        if is_zero(src):
            raise DesignFailure(f"{s.path}: G_perp Md M^-1 = 0: every Vd matches; choose "
                                "another Md")
        raise DesignFailure(f"{s.path}: the matching equation (2.22b) has no solution: "
                            f"G_perp Md M^-1 = 0 but G_perp grad V = {src} != 0")
    return nonzero[0]


def _potential(s, lam, src, k):
    """``(z, Vd)``: the free coordinates ``z_i = q_i - (lambda_i / lambda_k) q_k`` (i != k)
    and ``Vd = F(tau, z) + Phi(z)``, ``F`` an antiderivative of ``s`` along the line ``q_k =
    lambda_k tau``, ``q_i = z_i + lambda_i tau``, at ``tau = q_k / lambda_k``."""
    q, n = s.q, s.n
    lk = sp.Symbol("lambda_k", nonzero=True, real=True)
    tau = sp.Symbol("tau", real=True)
    zfree = [i for i in range(n) if i != k]
    zsym = dict(zip(zfree, s.z))
    # the line through (z, tau): q_k = lambda_k tau, q_i = z_i + lambda_i tau
    line = {q[k]: lk * tau}
    line.update({q[i]: zsym[i] + lam[i] / lam[k] * lk * tau for i in zfree})
    integrand = src.subs(line, simultaneous=True)
    F = sp.integrate(integrand, tau)
    if F.has(sp.Integral):
        raise DesignFailure(f"{s.path}: the matching equation cannot be integrated in closed "
                            f"form along its characteristics (integral of {integrand} d tau)")
    # along q(tau) = (z, 0) + lambda tau, d Vd / d tau = lambda . grad Vd = s(q(tau))
    z_of_q = {zsym[i]: q[i] - lam[i] / lam[k] * q[k] for i in zfree}
    tau_of_q = q[k] / lk
    Vd = (F.subs(tau, tau_of_q).subs(lk, lam[k]) + s.Phi).subs(z_of_q, simultaneous=True)
    Vd = sp.simplify(Vd) if Vd.count_ops() < 200 else Vd
    return tuple(z_of_q[zsym[i]] for i in zfree), Vd

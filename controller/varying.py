"""The design for M(q), Md(q), G(q) depending on one coordinate q_r (n = 2, m = 1; Acosta,
Ortega, Astolfi, Mahindrakar 2005; docs/design.md section 10): the kinetic matching
(2.22a) as an ODE in q_r, with ``[design.kinetic]``'s entry of Md solved from it, ``J2 = j
S``, and the potential matching (2.22b) along the characteristics of ``lambda(q_r)``.
Design time only (sympy)."""
import dataclasses
from dataclasses import dataclass

import sympy as sp

from . import numerical
from .calculus import grad, integral, is_zero, numerically_zero, simplified, vanishes
from .errors import DesignFailure
from .symbolic_design import SymbolicDesign, kinetic_residual_of
from .values import defined, parameter_values


def varying_design(s):
    """The design for M(q), Md(q), G(q) depending on one coordinate q_r (n = 2, m = 1;
    Acosta, Ortega, Astolfi, Mahindrakar 2005): Md(q_r) must solve the kinetic ODE
    ``G_perp A G_perp^T = 0``, ``A = (G_perp e_r) Md (M^-1)' Md + (G_perp Md M^-1 e_r) Md'``
    (:func:`_kinetic_matching`); then ``J2 = j S``. Potential matching along the
    characteristics of ``lambda(q_r) = (G_perp Md M^-1)^T`` (:func:`_potential_matching`).
    The law ``u = (G^T G)^-1 G^T (grad_q H - Md M^-1 grad_q Hd + J2 Md^-1 p) - Kv G^T Md^-1
    p``. The :class:`SymbolicDesign` before its check against (2.22b), its plant and
    regressors (:func:`controller.symbolic.design` completes it)."""
    c = _varying_frame(s)
    kinetic = _kinetic_matching(c)
    if kinetic is None:
        # Md solves the ODE through the definitions of derived quantities only (b = 1/l with
        # M in l): the design is derived with every definition written out, so that no step
        # mixes a derived name with the parameters it stands for
        return varying_design(defined(s))
    s, Mdinv, J2, ode, notes, given = kinetic
    lam, z_of_q, Vd = _potential_matching(c, s)
    p_vec = sp.Matrix(s.p)
    Hd = (p_vec.T * Mdinv * p_vec)[0] / 2 + Vd
    H = (p_vec.T * c.Minv * p_vec)[0] / 2 + s.V
    yd = s.G.T * Mdinv * p_vec
    GtG_inv_Gt = ((s.G.T * s.G).inv() * s.G.T).applyfunc(c.simp)
    u_es = GtG_inv_Gt * (grad(H, s.q) - s.Md * c.Minv * grad(Hd, s.q) + J2 * Mdinv * p_vec)
    u_ida = u_es - s.Kv * yd
    return SymbolicDesign(system=s, Minv=c.Minv, Mdinv=Mdinv, G_perp=c.G_perp, lam=lam, k=c.r,
                          z=(z_of_q,), Vd=Vd, Hd=Hd, yd=yd, u_es=u_es, u_ida=u_ida, r=c.r,
                          J2=J2, kinetic_ode=ode, numerical=notes, numerical_inputs=given)


@dataclass(frozen=True)
class _Frame:
    """What every step of a design with M(q_r) shares: the coordinate ``r``, ``M^-1``,
    ``G_perp``, ``e_r`` and the simplification (positive parameters taken positive)."""

    s: object
    r: int
    Minv: sp.Matrix
    G_perp: sp.Matrix
    e_r: sp.Matrix
    simp: object

    @property
    def qr(self):
        return self.s.q[self.r]

    @property
    def qs(self):
        return self.s.q[1 - self.r]

    def kinetic_ode(self, Md):
        """``(A, G_perp A G_perp^T)`` of the kinetic matching for ``Md``."""
        A = ((self.G_perp * self.e_r)[0] * Md * sp.diff(self.Minv, self.qr) * Md
             + (self.G_perp * Md * self.Minv * self.e_r)[0] * sp.diff(Md, self.qr))
        return A, self.simp((self.G_perp * A * self.G_perp.T)[0])


def _varying_frame(s):
    """The :class:`_Frame` of ``s``, after the class's conditions (n = 2, one coordinate,
    M and Md symmetric and regular, G not 0), each refused naming it."""
    q, n, path = s.q, s.n, s.path
    depends = sorted((s.M.free_symbols | s.Md.free_symbols | s.G.free_symbols) & set(q),
                     key=q.index)
    names = ", ".join(x.name for x in depends)
    if n != 2:
        raise DesignFailure(f"{path}: M(q), Md(q) or G(q) depending on the configuration "
                            f"({names}) needs n = 2 degrees of freedom and one input (the "
                            f"class of the kinetic ODE), not n = {n} (underactuation degree "
                            "one with more inputs is outside it)")
    if len(depends) != 1:
        raise DesignFailure(f"{path}: M, Md and G may depend on one coordinate q_r only; they "
                            f"depend on {names}: outside the class (the kinetic matching "
                            "equation (2.22a) is then a PDE, not an ODE in q_r)")
    for name, mat in (("M", s.M), ("Md", s.Md)):
        if not (mat - mat.T).is_zero_matrix:
            raise DesignFailure(f"{path}: {name} must be symmetric ({name} - {name}^T = "
                                f"{(mat - mat.T).tolist()})")
    if s.G.is_zero_matrix:
        raise DesignFailure(f"{path}: G must have full column rank 1 (G = 0)")
    if sp.simplify(s.M.det()) == 0:
        raise DesignFailure(f"{path}: M is singular (det(M) = 0)")
    if sp.simplify(s.Md.det()) == 0:
        raise DesignFailure(f"{path}: Md is singular (det(Md) = 0)")

    def simp(expr):                  # sqrt(L^2) = L for the parameters with rule "> 0"
        if numerical.has_series(expr):
            return expr
        return simplified(expr, s)

    r = q.index(depends[0])
    G_perp = sp.Matrix([[s.G[1], -s.G[0]]])
    if not s.G.free_symbols & set(q):
        G_perp = s.G.T.nullspace()[0].T             # as for constant M
    return _Frame(s, r, s.M.inv().applyfunc(simp), G_perp, sp.Matrix([1 - r, r]), simp)


def _kinetic_matching(c):
    """``(s, Md^-1, J2, ode, notes, given)``: the kinetic matching (2.22a) of the frame's
    description, with ``[design.kinetic]``'s entry solved (``s`` then has it in Md), the
    ODE's residual (0), ``J2 = j S`` with ``j = beta^T Md^-1 p``, ``beta = -A w/|w|^2 + (w^T
    A w) w/(2|w|^4)``, ``w = (G_perp S)^T`` (tests/test_kinetic_reduction.py); None when Md
    solves the ODE only through derived definitions. A failed equation is refused."""
    s, path, qr = c.s, c.s.path, c.qr
    notes, given = {}, sp.Matrix([list(s.Md)])
    if s.kinetic is not None:
        f = sp.Function(f"{s.kinetic.unknown.name}_of")(qr)
        _, ode = c.kinetic_ode(s.Md.xreplace({s.kinetic.unknown: f}))
        entry, how = numerical.kinetic_entry(s, ode.doit(), f, qr, parameter_values(s),
                                             lambda e, x, what: integral(e, x, s, what))
        notes[f"Md entry {s.kinetic.unknown.name}"] = how
        given = sp.Matrix([[*s.Md, s.kinetic.at]])
        s = dataclasses.replace(s, Md=s.Md.xreplace({s.kinetic.unknown: entry}), kinetic=None)
    Mdinv = s.Md.inv().applyfunc(c.simp)
    A, ode = c.kinetic_ode(s.Md)
    if numerical.has_series(ode):
        numerically_zero(ode, s, notes, "kinetic ODE residual",
                         "the kinetic matching equation (2.22a) G_perp A G_perp^T = 0 with "
                         "the numerical Md")
        ode = sp.Integer(0)
    if ode != 0 and vanishes(ode, s):
        return None
    if ode != 0:
        raise DesignFailure(
            f"{path}: the kinetic matching equation (2.22a) fails: with M, Md depending on "
            f"{qr} it holds for some J2 = j S iff G_perp A G_perp^T = 0, A = (G_perp e_r) Md "
            f"(M^-1)' Md + (G_perp Md M^-1 e_r) Md' (' = d/d{qr}); here G_perp A G_perp^T = "
            f"{ode} != 0: choose Md({qr}) solving this ODE")
    S = sp.Matrix([[0, 1], [-1, 0]])
    w = (c.G_perp * S).T
    w2 = c.simp((w.T * w)[0])
    beta = (-A * w / w2 + (w.T * A * w)[0] * w / (2 * w2 ** 2)).applyfunc(c.simp)
    j = sp.factor(c.simp((beta.T * Mdinv * sp.Matrix(s.p))[0]))
    J2 = j * S
    kinetic = kinetic_residual_of(s, c.Minv, Mdinv, c.G_perp, J2)
    if numerical.has_series(kinetic):
        numerically_zero(kinetic, s, notes, "kinetic matching residual",
                         "the kinetic matching equation (2.22a) with J2 = j S and the "
                         "numerical Md")
    elif kinetic != 0 and not vanishes(kinetic, s):
        raise DesignFailure(f"{path}: the kinetic matching equation (2.22a) does not vanish "
                            f"with J2 = j S, j = {j}: residual {kinetic}")
    return s, Mdinv, J2, ode, notes, given


def _potential_matching(c, s):
    """``(lambda, z, Vd)`` of the potential matching (2.22b) along the characteristics of
    ``lambda(q_r)``: ``z = q_s - integral(lambda_s / lambda_r) dq_r`` and ``Vd = F +
    Phi(z)``, F a particular solution: F(q_r) when s / lambda_r depends on q_r only, F(q_s)
    when s / lambda_s depends on q_s only, else along the characteristics."""
    r, qr, qs, simp = c.r, c.qr, c.qs, c.simp
    lam = (c.G_perp * s.Md * c.Minv).T.applyfunc(simp)
    if vanishes(lam[r], s):
        raise DesignFailure(f"{s.path}: the characteristic direction lambda = (G_perp Md "
                            f"M^-1)^T has lambda_{r + 1} = 0: z = {qs} - integral(lambda_s / "
                            f"lambda_r) d{qr} is undefined")
    src = simp((c.G_perp * grad(s.V, s.q))[0])
    zsym = s.z[0]
    shift = integral(lam[1 - r] / lam[r], qr, s, "the characteristic (z = q_s - integral "
                     "lambda_s / lambda_r dq_r)")
    z_of_q = qs - shift
    by_r, by_s = simp(src / lam[r]), (simp(src / lam[1 - r])
                                      if not is_zero(lam[1 - r]) else None)
    if qs not in by_r.free_symbols:
        F = integral(by_r, qr, s, "the potential matching equation (2.22b)")
    elif by_s is not None and qr not in by_s.free_symbols:
        F = integral(by_s, qs, s, "the potential matching equation (2.22b)")
    else:
        along = simp(by_r.subs(qs, zsym + shift))
        F = integral(along, qr, s, "the potential matching equation (2.22b) along its "
                     "characteristics", zsym).subs(zsym, z_of_q)
    Vd = F + s.Phi.subs(zsym, z_of_q)
    return lam, z_of_q, (simp(Vd) if Vd.count_ops() < 200 else Vd)

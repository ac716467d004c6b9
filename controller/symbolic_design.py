"""What the designer derives (:class:`SymbolicDesign`, with the regressor of each
uncertainty case, :class:`Regressor`), as sympy expressions in the description's symbols:
its numbers at parameter values, the checks of its conditions (Md > 0, argmin Vd = q* a
strict minimum, Kv > 0; for M(q) over the description's region), the nominal closed loop
and its eigenvalues, and the matching residuals (2.22a), (2.22b). Design time only."""
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from . import numerical
from .calculus import decided_zero, grad, simplified
from .errors import DesignFailure
from .values import parameter_values, positive, values_note, with_definitions


@dataclass
class Regressor:
    """The adaptive term of one uncertainty case: ``u = u_ida - Phi theta_hat``."""

    phi: int                     # regressor code (the controller FMU's parameter phi)
    kind: str
    theta: str
    Phi: sp.Matrix               # m x 1
    time_only: bool              # Phi depends on t only (exact integral over a step)
    direction: sp.Matrix = None  # inertia: dM = theta v v^T


@dataclass
class SymbolicDesign:
    """Everything the designer derives, as sympy expressions in the description's symbols."""

    system: object
    Minv: sp.Matrix
    Mdinv: sp.Matrix
    G_perp: sp.Matrix
    lam: sp.Matrix
    k: int
    z: tuple                     # expressions of q
    Vd: sp.Expr
    Hd: sp.Expr
    yd: sp.Matrix
    u_es: sp.Matrix
    u_ida: sp.Matrix
    regressors: dict = field(default_factory=dict)     # phi code -> Regressor
    dM: sp.Matrix = None         # symmetric symbols dM11, dM12, ...
    qdot: sp.Matrix = None
    pdot: sp.Matrix = None
    # M(q): the coordinate q_r that M, Md, G depend on (None: constant), the
    # gyroscopic term J2 = j S of the kinetic matching and its ODE G_perp A G_perp^T (= 0)
    r: int = None
    J2: sp.Matrix = None
    kinetic_ode: sp.Expr = None
    # the parts found numerically (Chebyshev series at the description's values): what ->
    # how, and the largest matching residuals at random states of the region
    numerical: dict = field(default_factory=dict)
    numerical_inputs: sp.Matrix = None      # the Md of the description (and Md(q*) given)
    matching: sp.Expr = None     # the simplified residual of (2.22b), once derived
    fixed_at: dict = None        # fixed(), once asked

    @property
    def varying(self):
        """True when M, Md or G depend on the configuration (one coordinate q_r)."""
        return self.r is not None

    # -- numbers ------------------------------------------------------------------------
    def values(self, overrides=None):
        """``{symbol: float}`` of every parameter, gain and derived quantity (defaults of
        the description, ``overrides`` by name on top). A design with numerical parts
        refuses other values of the quantities they were computed at."""
        fixed = self.fixed()
        moved = sorted(name for name, value in (overrides or {}).items()
                       if name in fixed and float(value) != fixed[name])
        if moved:
            parts = ", ".join(k for k, v in self.numerical.items() if isinstance(v, str))
            raise DesignFailure(
                f"{self.system.path}: {', '.join(moved)} cannot take other values in this "
                f"design: its numerical parts ({parts}) were computed at "
                + ", ".join(f"{n} = {fixed[n]:g}" for n in moved)
                + "; change the description and design again")
        return parameter_values(self.system, overrides)

    def fixed(self):
        """``{name: value}`` of the parameters and gains the numerical parts were computed
        at (empty for a design in closed form): those of M, V, G and the given Md; found
        once, then kept (the runtime writer asks for every expression it writes)."""
        if not self.numerical:
            return {}
        if self.fixed_at is None:
            s = self.system
            used = set().union(*(with_definitions(sp.sympify(x), s).free_symbols
                                 for x in (s.M, s.V, s.G, self.numerical_inputs)))
            self.fixed_at = {q.name: q.value for table in (s.parameters, s.gains)
                             for q in table.values() if q.symbol in used}
        return self.fixed_at

    def numeric(self, expr, values):
        """``expr`` (scalar or matrix) with ``values`` substituted, as float / numpy array."""
        if isinstance(expr, sp.MatrixBase):
            return np.array(expr.subs(values).evalf(), dtype=float)
        return float(expr.subs(values).evalf())

    def check(self, overrides=None):
        """Test the design conditions at the description's values (``overrides`` by name);
        returns a report dict, raises :class:`DesignFailure` for the first failed one."""
        s, v = self.system, self.values(overrides)
        eq = dict(zip(s.q, s.equilibrium))
        at = {**v, **eq, **{p: 0.0 for p in s.p}}
        report = {}

        def fail(message, *exprs):          # the file, the condition, the values it used
            raise DesignFailure(f"{s.path}: {message}{values_note(s, v, exprs)}")

        if self.varying:
            self._check_region(v, report, fail)
            return self._check_equilibrium(v, at, report, fail, overrides)
        lam = self.numeric(self.lam, v).ravel()
        if not abs(lam[self.k]) > 1e-12 * max(1.0, float(np.max(np.abs(lam)))):
            fail(f"the characteristic direction vanishes: lambda_{self.k + 1} = "
                 f"{lam[self.k]:.6g} at these values (lambda = {lam.tolist()}), "
                 "so the free coordinate z is undefined", self.lam)
        eig_M = np.linalg.eigvalsh(self.numeric(s.M, v))
        if not eig_M.min() > 0:
            fail(f"M > 0 fails: smallest eigenvalue {eig_M.min():.6g}", s.M)
        eig_Md = np.linalg.eigvalsh(self.numeric(s.Md, v))
        report["Md_eigenvalues"] = eig_Md.tolist()
        if not eig_Md.min() > 0:
            fail(f"Md > 0 fails: smallest eigenvalue {eig_Md.min():.6g} <= 0", s.Md)
        return self._check_equilibrium(v, at, report, fail, overrides)

    def _check_equilibrium(self, v, at, report, fail, overrides):
        """Kv > 0, argmin Vd = q* (a strict minimum), the closed loop's eigenvalues."""
        s = self.system
        eig_Kv = np.linalg.eigvalsh(self.numeric((s.Kv + s.Kv.T) / 2, v))
        report["Kv_eigenvalues"] = eig_Kv.tolist()
        if not eig_Kv.min() > 0:
            fail(f"damping injection fails: Kv has eigenvalue {eig_Kv.min():.6g} <= 0", s.Kv)
        grad_Vd = self.numeric(grad(self.Vd, s.q), at).ravel()
        scale = max(1.0, float(np.max(np.abs(self.numeric(grad(s.V, s.q), {**at, **{
            q: 0.3 for q in s.q}})))))
        report["grad_Vd_at_equilibrium"] = grad_Vd.tolist()
        if not np.max(np.abs(grad_Vd)) <= 1e-9 * scale:             # NaN fails too
            fail(f"argmin Vd = q* fails: grad Vd(q*) = {grad_Vd.tolist()} != 0", self.Vd)
        hess = self.numeric(sp.hessian(self.Vd, s.q), at)
        if not np.all(np.isfinite(hess)):
            fail("argmin Vd = q* fails: the Hessian of Vd at q* is not finite", self.Vd)
        eig_H = np.linalg.eigvalsh((hess + hess.T) / 2)
        report["Vd_hessian_eigenvalues"] = eig_H.tolist()
        if not eig_H.min() > 0:
            fail(f"argmin Vd = q* fails: the Hessian of Vd at q* has eigenvalue "
                 f"{eig_H.min():.6g} <= 0 (no strict minimum)", self.Vd)
        report["closed_loop_eigenvalues"] = self.eigenvalues(overrides).tolist()
        return report

    def _check_region(self, v, report, fail):
        """M(q) > 0, Md(q) > 0 and lambda_r(q) != 0 on a grid over the description's region
        (201 points per named coordinate, the others at q*), and at q*; names the first
        point where one fails and the sub-interval of q_r where Md stays definite."""
        s = self.system
        if not s.region:
            fail("a design with M(q) needs an operating region over which Md(q) > 0 is "
                 "checked: [design] region = { "
                 f"{s.q[self.r].name} = [low, high] }}")
        axes = [np.linspace(*s.region[x], 201) if x in s.region else np.array([q0])
                for x, q0 in zip(s.q, s.equilibrium)]
        grid = [g.ravel() for g in np.meshgrid(*axes, indexing="ij")]
        grid = [np.concatenate([g, [q0]]) for g, q0 in zip(grid, s.equilibrium)]

        def smallest(matrix):
            f = sp.lambdify(list(s.q), matrix.subs(v), "numpy")
            out = []
            for point in zip(*grid):
                a = np.array(f(*point), dtype=float)
                out.append(np.linalg.eigvalsh((a + a.T) / 2).min())
            return np.array(out)

        def where(i):
            return ", ".join(f"{x.name} = {g[i]:.6g}" for x, g in zip(s.q, grid))

        region = ", ".join(f"{x.name} in [{lo:g}, {hi:g}]" for x, (lo, hi) in s.region.items())
        report["region"] = {x.name: list(b) for x, b in s.region.items()}
        eig_M = smallest(s.M)
        if not np.all(eig_M > 0):
            i = int(np.argmax(~(eig_M > 0)))
            fail(f"M(q) > 0 fails on the region {region}: smallest eigenvalue {eig_M[i]:.6g} "
                 f"at {where(i)}", s.M)
        eig_Md = smallest(s.Md)
        report["Md_eigenvalues"] = np.linalg.eigvalsh(self.numeric(
            s.Md.subs(dict(zip(s.q, s.equilibrium))), v)).tolist()
        report["Md_region_min_eigenvalue"] = float(eig_Md.min())
        if not np.all(eig_Md > 0):
            bad = ~(eig_Md > 0)
            i = int(np.argmax(bad))
            qr, g = s.q[self.r], grid[self.r]
            good = g[~bad]
            held = (f"; Md > 0 holds on the grid for {qr.name} in [{good.min():.6g}, "
                    f"{good.max():.6g}]" if len(good) else "")
            fail(f"Md(q) > 0 fails on the region {region}: smallest eigenvalue "
                 f"{eig_Md[i]:.6g} <= 0 at {where(i)} (Md loses definiteness there{held})",
                 s.Md)
        lam_r = sp.lambdify(list(s.q), self.lam[self.r].subs(v), "numpy")
        lr = np.array([float(lam_r(*point)) for point in zip(*grid)])
        if not np.all(np.abs(lr) > 0) or not (np.all(lr > 0) or np.all(lr < 0)):
            i = int(np.argmin(np.abs(lr)))
            fail(f"the characteristic direction vanishes on the region {region}: lambda_"
                 f"{self.r + 1} = {lr[i]:.6g} at {where(i)}, so z is undefined there",
                 self.lam)

    def closed_loop(self):
        """``(x, f)``: the state ``(q, p)`` and the nominal closed loop's vector field
        ``f(x) = (qdot, pdot)`` with ``u = u_ida``, ``dM = 0`` and no disturbance."""
        s = self.system
        x = list(s.q) + list(s.p)
        u = dict(zip(self.inputs, self.u_ida))
        nominal = {**{d: 0 for d in self.dM}, s.t: 0}
        f = sp.Matrix(list(self.qdot) + list(self.pdot)).subs(u).subs(nominal)
        f = f.subs({sym: 0 for sym in s.disturbance.free_symbols - set(x) - {s.t}} or {})
        return x, f

    def eigenvalues(self, overrides=None):
        """Eigenvalues of the nominal closed loop ``u = u_ida`` linearised at ``(q*, 0)``."""
        s, v = self.system, self.values(overrides)
        x, f = self.closed_loop()
        at = {**v, **dict(zip(s.q, s.equilibrium)), **{p: 0.0 for p in s.p}}
        J = self.numeric(f.jacobian(x), at)
        return np.linalg.eigvals(J)

    @property
    def inputs(self):
        return tuple(sp.Symbol(name, real=True) for name in self.system.inputs)

    def kinetic_residual(self):
        """``G_perp {grad_q(p^T M^-1 p) - Md M^-1 grad_q(p^T Md^-1 p) + 2 J2 Md^-1 p}``
        (2.22a), simplified: 0 for a solution (identically 0 for constant M, Md, J2 = 0)."""
        if not self.varying:
            return sp.Integer(0)
        return kinetic_residual_of(self.system, self.Minv, self.Mdinv, self.G_perp, self.J2)

    def matching_residual(self):
        """``G_perp (grad V - Md M^-1 grad Vd)`` (2.22b), simplified: 0 for a solution (the
        designer's, kept with the design; a simplification can take seconds)."""
        if self.matching is not None:
            return self.matching
        s = self.system
        residual = (self.G_perp * (grad(s.V, s.q) - s.Md * self.Minv
                                   * grad(self.Vd, s.q)))[0]
        if numerical.has_series(residual):
            return residual
        to, _ = positive(s)
        written_out = with_definitions(residual, s).xreplace(to)
        if decided_zero(written_out):
            return sp.Integer(0)
        if self.varying:                  # sqrt(L^2) = L for the parameters with rule "> 0"
            return simplified(residual, s)
        return sp.simplify(residual)


def kinetic_residual_of(s, Minv, Mdinv, G_perp, J2):
    """The kinetic matching residual (2.22a), simplified."""
    p_vec = sp.Matrix(s.p)
    res = G_perp * (grad((p_vec.T * Minv * p_vec)[0], s.q)
                    - s.Md * Minv * grad((p_vec.T * Mdinv * p_vec)[0], s.q)
                    + 2 * J2 * Mdinv * p_vec)
    if numerical.has_series(res[0]):
        return res[0]
    to, _ = positive(s)
    written_out = with_definitions(res[0], s).xreplace(to)
    if decided_zero(written_out):
        return sp.Integer(0)
    return simplified(res[0], s)

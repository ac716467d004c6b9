"""The design report of ``idapbc design SYSTEM``: markdown, formulas as text or LaTeX."""
import numpy as np
import sympy as sp

from controller import tuning
from controller.series import ChebyshevSeries


#: The largest expression, in sympy operations, that the report tidies (expands and collects
#: in the state): a larger one, or one whose expanded form exceeds this, prints as derived.
#: Expanding a rational law multiplies out its numerators (the TORA's u_ida: 786 operations,
#: 200849 expanded), which is both unreadable and slower than the design itself.
TIDY_LIMIT = 400


def _tidy(expr, state, untidied=None):
    """``expr`` collected in the state and its functions, each coefficient factored; printed
    as derived when it or its expanded form exceeds :data:`TIDY_LIMIT` operations (then
    ``(its size, its expanded size or None)`` is appended to ``untidied``)."""
    if isinstance(expr, sp.MatrixBase):
        return expr.applyfunc(lambda e: _tidy(e, state, untidied))
    expr = sp.sympify(expr)
    size = sp.count_ops(expr)
    if size > TIDY_LIMIT:
        return _keep(expr, (size, None), untidied)
    expanded = sp.expand(expr)
    expanded_size = sp.count_ops(expanded)
    if expanded_size > TIDY_LIMIT:
        return _keep(expr, (size, expanded_size), untidied)
    atoms = sorted({a for a in expanded.atoms(sp.Function) if a.free_symbols & state}, key=str)
    return sp.collect(expanded, atoms + sorted(state & expanded.free_symbols, key=str),
                      sp.factor)


def _keep(expr, sizes, untidied):
    if untidied is not None:
        untidied.append(sizes)
    return expr


def _untidied_note(untidied):
    """The note on an expression printed as derived: the size that exceeded the limit."""
    size, expanded = max(untidied, key=lambda sizes: sizes[1] or sizes[0])
    what = f"{size} operations" + (f", {expanded} once expanded" if expanded else "")
    return f" (printed as derived: {what}, above the report's tidy limit of {TIDY_LIMIT})"


def _fmt(expr, latex):
    if isinstance(expr, (float, int, np.floating)):
        return f"{float(expr):.6g}"
    if latex:
        return f"${sp.latex(expr)}$"
    return f"`{sp.sstr(expr.tolist() if isinstance(expr, sp.MatrixBase) else expr)}`"


def series_names(d):
    """``({series: name}, lines)``: the design's Chebyshev series as ``C1(q_r)``, ... and
    their derivatives as ``C1'(q_r)``, ``C1''(q_r)`` (where they are the series'
    derivatives), with one line per named series (degree, interval, where it is used)."""
    bases, names, lines = [], {}, []
    s = d.system
    parts = [("Md", s.Md), ("z", sp.Matrix(d.z)), ("Vd", sp.Matrix([d.Vd]))]
    for where, expr in parts:
        for atom in sorted(expr.atoms(ChebyshevSeries), key=sp.default_sort_key):
            if atom in names:
                continue
            base = sp.Function(f"C{len(bases) + 1}")
            bases.append(atom)
            x = atom.args[0]
            names[atom] = base(x)
            first = sp.diff(atom, x)
            names.setdefault(first, sp.Derivative(base(x), x))
            names.setdefault(sp.diff(first, x), sp.Derivative(base(x), x, 2))
            low, high = atom.interval
            c = np.abs(atom.coefficients)
            tail = float(np.max(c[-8:]) / np.max(c)) if np.max(c) > 0 else 0.0
            lines.append(f"| C{len(bases)}({x}) | {where} | {len(atom.coefficients) - 1} | "
                         f"[{low:g}, {high:g}] | {tail:.1e} | "
                         f"{atom.subs(x, s.equilibrium[s.q.index(x)]):.10g} |")
    return names, lines


def _numeric(expr, values):
    """``expr`` with the parameter values substituted, floats to 6 digits."""
    return sp.N(expr.subs(values), 6)


def inertia_stall(d, regressor, overrides=None):
    """``theta* = -1 / (v^T M v)`` of an inertia case: the theta at which the estimated
    inverse inertia ``M^-1 + theta v v^T`` is singular, and at which the adaptive law's
    torque vanishes at every ``(q1*, q2, p = 0)`` (equal to :func:`cosim.studies.report
    .stalled_estimate` on the IWIP, -22.906, and on the reaction wheel, to 1e-15)."""
    v = d.values(overrides)
    vec = d.numeric(regressor.direction, v).ravel()
    return float(-1.0 / (vec @ d.numeric(d.system.M, v) @ vec))


def kinetic_ode(d):
    """The kinetic ODE ``G_perp A G_perp^T`` of a design with M(q) in the generic entries
    ``m11, m12, m22`` of ``Md(q_r)`` and their derivatives ``m11', ...`` (what a user's Md
    must solve; the designer's ``d.kinetic_ode`` is it with the description's Md, 0)."""
    qr = d.system.q[d.r]
    names = ("m11", "m12", "m22")
    m11, m12, m22 = (sp.Function(name)(qr) for name in names)
    Md = sp.Matrix([[m11, m12], [m12, m22]])
    e_r = sp.Matrix([1 - d.r, d.r])
    A = ((d.G_perp * e_r)[0] * Md * sp.diff(d.Minv, qr) * Md
         + (d.G_perp * Md * d.Minv * e_r)[0] * sp.diff(Md, qr))
    ode = sp.factor(sp.simplify((d.G_perp * A * d.G_perp.T)[0]))
    ode = ode.xreplace({sp.Derivative(m, qr): sp.Symbol(f"{name}'", real=True)
                        for m, name in zip((m11, m12, m22), names)})
    ode = ode.xreplace({m: sp.Symbol(name, real=True) for m, name in zip((m11, m12, m22), names)})
    # the shorter of the factored form and the numerator collected in the derivatives
    num, den = sp.fraction(sp.together(ode))
    derivs = sorted((x for x in num.free_symbols if x.name.endswith("'")), key=str)
    collected = sp.collect(sp.expand(num), derivs, sp.factor) / den
    return min((ode, collected), key=sp.count_ops)


def _kinetic_line(d, f, latex):
    """The kinetic matching of a design with M(q)."""
    s = d.system
    qr = s.q[d.r]
    notes = d.numerical
    solved = (f"The description's Md solves it (G_perp A G_perp^T simplifies to "
              f"{f(d.kinetic_ode)})" if "kinetic ODE residual" not in notes else
              "The designer's Md solves it numerically (relative residual "
              f"{notes['kinetic ODE residual']:.3g}, Numerical parts below)")
    whole = ("simplifies to 0" if "kinetic matching residual" not in notes else
             f"is {notes['kinetic matching residual']:.3g} relative to its terms")
    return (f"- Kinetic equation (2.22a): M, Md, G depend on {qr} only; with J2 = j S, "
            f"S = [[0, 1], [-1, 0]], it reduces to the kinetic ODE G_perp A G_perp^T = 0, A = "
            f"(G_perp e_r) Md (M^-1)' Md + (G_perp Md M^-1 e_r) Md' (' = d/d{qr}); in the "
            f"entries of Md({qr}) = [[m11, m12], [m12, m22]] it reads {_fmt(kinetic_ode(d), latex)} = 0. "
            f"{solved}; then j = beta^T Md^-1 p, beta = -A w/|w|^2 + (w^T A w) "
            f"w/(2|w|^4), w = (G_perp S)^T, gives j = {f(d.J2[0, 1])}, and the whole residual "
            f"of (2.22a) with this J2 {whole}.")


def _characteristics_lines(d, f, n):
    """The potential matching of a design with M(q), along the characteristics of
    lambda(q_r)."""
    s = d.system
    qr, qs = s.q[d.r], s.q[1 - d.r]
    lr, ls = f"lambda_{d.r + 1}", f"lambda_{2 - d.r}"
    return [f"- Solved along the characteristics of lambda({qr}), d{qs}/d{qr} = {ls}/{lr}: "
            f"the free coordinate z = {qs} - integral({ls}/{lr}) d{qr} = "
            f"{f(sp.Matrix(d.z).T)} is constant along them ({lr} must not vanish: check() "
            f"tests its sign over the operating region), Phi(z) = {f(s.Phi)} (the "
            "description's choice), and Vd = F + Phi(z) with F a particular solution "
            f"(by quadrature in {qr}, in {qs}, or along the characteristics), so",
            f"  Vd = {f(d.Vd)}, at the description's values {n(d.Vd)}."]


def report(d, latex=False, overrides=None):
    """The design ``d`` (a :class:`controller.symbolic.SymbolicDesign`) as markdown: the
    model, the solved matching equation, the law, the regressors, the numbers and checks."""
    s = d.system
    v = d.values(overrides)
    named, series_lines = series_names(d)
    f, n = _printers(d, latex, named, v)
    checks = d.check(overrides)
    lines = (_header_lines(s, overrides) + _model_lines(s, f) + _matching_lines(d, f, n, latex)
             + _law_lines(d, f, n) + _regressor_lines(d, f, n, overrides)
             + _number_lines(d, v) + _check_lines(d, checks))
    if named:
        lines += _numerical_lines(d, series_lines)
    if s.target is not None:
        lines += _target_lines(d, checks["closed_loop_eigenvalues"], overrides)
    return "\n".join(lines)


def _printers(d, latex, named, values):
    """``(f, n)``: an expression as text, tidied where that is cheap (else marked as
    derived), and the same at the description's ``values``; the numerical parts printed by
    their ``named`` series."""
    state = set(d.system.q) | set(d.system.p) | {d.system.t}

    def f(expr):
        untidied = []
        expr = expr.xreplace(named) if named else expr
        text = _fmt(_tidy(expr, state, untidied), latex)
        return text + (_untidied_note(untidied) if untidied else "")

    def n(expr):
        return f(_numeric(expr.xreplace(named) if named else expr, values))

    return f, n


def _header_lines(s, overrides):
    """The title, the source and the values set instead of the description's."""
    lines = [f"# IDA-PBC design: {s.title or s.name} (`{s.name}`)", ""]
    if s.source:
        lines += [f"Source: {s.source}. Description: `{s.path}`.", ""]
    if overrides:
        lines += ["Set instead of the description's values (every number below, \"at the "
                  "description's values\" included, is at these): "
                  + ", ".join(f"{k} = {float(x):g}" for k, x in overrides.items()) + ".", ""]
    return lines


def _model_lines(s, f):
    """The coordinates, M, V, G, R and the perturbations of the description ``s``."""
    return ["## Model", "",
            f"- coordinates q = {f(sp.Matrix(s.q).T)}, p = M qdot = {f(sp.Matrix(s.p).T)}; "
            f"target q* = {list(s.equilibrium)}",
            f"- M = {f(s.M)}, V = {f(s.V)}, G = {f(s.G)}, R = {f(s.R)}",
            f"- disturbance in the input channel: {f(s.disturbance)}; potential "
            f"perturbation dV = {f(s.dV)}", ""]


def _matching_lines(d, f, n, latex):
    """The matching equations (2.22): kinetic, potential, their solution and residual."""
    s = d.system
    of_r = f"({s.q[d.r]})" if d.varying else ""        # lambda(q_r) for M(q)
    return ["## Matching (2.22)", "",
            _kinetic_line(d, f, latex) if d.varying else
            "- Kinetic equation (2.22a): holds trivially, M and Md are constant and J2 = 0.",
            f"- Potential equation (2.22b): lambda{of_r} . grad Vd = s(q) with "
            f"G_perp = {f(d.G_perp)}, lambda = (G_perp Md M^-1)^T = {f(d.lam.T)}, "
            f"s = G_perp grad V = {f((d.G_perp * sp.Matrix([sp.diff(s.V, x) for x in s.q]))[0])}.",
            *(_characteristics_lines(d, f, n) if d.varying else [
                f"- Solved along the characteristics q = q0 + lambda tau: free coordinate(s) "
                f"z = {f(sp.Matrix(d.z).T)}, Phi(z) = {f(s.Phi)} (the description's choice), "
                "so", f"  Vd = {f(d.Vd)}, at the description's values {n(d.Vd)}."]),
            "- The residual G_perp (grad V - Md M^-1 grad Vd) "
            + ("simplifies to 0." if "potential matching residual" not in d.numerical else
               f"is {d.numerical['potential matching residual']:.3g} relative to its terms "
               "at random states of the region."), ""]


def _law_lines(d, f, n):
    """The control law: Md, Kv, Hd, yd and u_ida."""
    s = d.system
    return ["## Control law", "",
            f"- Md = {f(s.Md)}, Kv = {f(s.Kv)}",
            f"- Hd = p^T Md^-1 p / 2 + Vd; yd = G^T Md^-1 p = {f(d.yd.T)}, at the "
            f"description's values {n(d.yd.T)}",
            (f"- u_ida = (G^T G)^-1 G^T (grad_q H - Md M^-1 grad_q Hd + J2 Md^-1 p) - Kv yd"
             if d.varying else
             "- u_ida = (G^T G)^-1 G^T (grad V - Md M^-1 grad Vd) - Kv yd")
            + f" = {f(d.u_ida.T)}",
            f"- at the description's values: u_ida = {n(d.u_ida.T)}", ""]


def _regressor_lines(d, f, n, overrides):
    """The adaptive regressors (3.27): each case's Phi and, for an inertia case, where the
    estimate stalls."""
    lines = ["## Adaptive regressors (3.27): u = u_ida - Phi theta_hat, "
             "theta_hat' = K Phi^T yd", ""]
    if not d.regressors:
        return lines + ["No uncertainty cases in the description."]
    lines += ["| phi | case | theta | Phi | Phi at the description's values |",
              "| --- | --- | --- | --- | --- |"]
    for code, r in d.regressors.items():
        extra = (f"; dM = theta v v^T, v = {f(r.direction.T)} = {n(r.direction.T)}"
                 if r.direction is not None else "")
        lines.append(f"| {code} | {r.kind}{extra} | {r.theta} | {f(r.Phi.T)} | "
                     f"{n(r.Phi.T)} |")
    lines += ["", "Each case's unmatched part (3.25) [0 I_r](phi1 - phi2) simplifies to 0."]
    for code, r in d.regressors.items():
        if r.direction is not None:
            star = inertia_stall(d, r, overrides)
            lines += ["", f"Case {code}: the estimate stalls at theta* = -1/(v^T M v) = "
                      f"{star:.6g}, where the estimated inverse inertia M^-1 + theta v "
                      "v^T is singular (det = det(M^-1) (1 + theta v^T M v)); there the "
                      "adaptive torque vanishes at every (q1*, q2, p = 0), so the "
                      "estimate should be kept away from it (theta_min, theta_max of the "
                      "controller FMU)."]
    return lines


def _number_lines(d, v):
    """The derived numbers, Md and lambda at the description's values ``v`` (at q* for M(q))."""
    s = d.system
    lines = ["", "## Numbers at the description's values", "",
             "| quantity | value |", "| --- | --- |"]
    for sym in list(s.derived) + list(s.design_derived):
        lines.append(f"| {sym} | {v[sym]:.10g} |")
    at = dict(zip(s.q, s.equilibrium)) if d.varying else {}      # M(q): the numbers at q*
    Md = d.numeric(s.Md.subs(at), v)
    star = " at q*" if d.varying else ""
    return lines + [
        f"| Md{star} | {np.array2string(Md, precision=6)} |".replace("\n", " "),
        f"| lambda{star} | {tuning.numbers(d.numeric(d.lam.subs(at), v).ravel())} |", ""]


def _check_lines(d, checks):
    """The design's checks: Md > 0, argmin Vd = q*, Kv > 0, the linearised closed loop."""
    star = " at q*" if d.varying else ""
    return ["## Checks", "",
            f"- Md > 0: eigenvalues {tuning.numbers(checks['Md_eigenvalues'])}{star}: holds"
            + (f"; over the region {checks['region']} (grid of 201 points per coordinate) "
               f"its smallest eigenvalue is {checks['Md_region_min_eigenvalue']:.6g}; M(q) > 0 "
               f"and lambda_{d.r + 1} keeps its sign there (z is defined)."
               if d.varying else "."),
            "- argmin Vd = q*: grad Vd(q*) = "
            f"{tuning.numbers(checks['grad_Vd_at_equilibrium'])}, "
            f"Hessian eigenvalues {tuning.numbers(checks['Vd_hessian_eigenvalues'])}: a strict "
            "minimum.",
            f"- Kv > 0: eigenvalues {tuning.numbers(checks['Kv_eigenvalues'])}: holds.",
            f"- Closed loop u = u_ida linearised at (q*, 0): eigenvalues "
            f"{tuning.numbers(checks['closed_loop_eigenvalues'])}.", ""]


def _numerical_lines(d, series_lines):
    """The design's numerical parts: each series and the matching residuals."""
    notes = d.numerical
    fixed = d.fixed()
    return ["## Numerical parts", "",
            "Where no closed form exists the designer solved numerically, at the "
            "description's values: "
            + "; ".join(f"{k}: {v}" for k, v in notes.items() if isinstance(v, str)) + ". "
            "Each is a Chebyshev series over the region (C1, C2, ...; C' its derivative, the "
            "derivative series), evaluated by the same Clenshaw recurrence in both runtimes.",
            "", "| series | in | degree | interval | error (largest of the last 8 coefficients, "
            "relative) | value at q* |", "| --- | --- | --- | --- | --- | --- |",
            *series_lines, "",
            "Largest residuals at 200 random states of the region, relative to the size of "
            "their terms: " + ", ".join(f"{k} {v:.3g}" for k, v in notes.items()
                                        if not isinstance(v, str)) + ".",
            "The design holds at these values only (they may not be set otherwise): "
            + ", ".join(f"{k} = {v:.10g}" for k, v in fixed.items()) + ".", ""]


def _target_lines(d, eigenvalues, overrides):
    """The ``[design.target]`` section: the target poles, the solved gains, the achieved
    poles (paired with the targets) and whether each is within ``tuning.TOLERANCE``."""
    s = d.system
    poles, errors = tuning.paired(eigenvalues, s.target.poles)
    reached = bool(np.max(errors) <= tuning.TOLERANCE)
    at = "at these values" if overrides else "at the solved gains"
    lines = ["## Target poles (local dynamics assignment)", "",
             f"- Target poles of the loop linearised at (q*, 0): {tuning.numbers(s.target.poles)}",
             "- Free gains, solved for them (the description's values were the start): "
             + ", ".join(f"{name} = {s.gains[name].value:.10g}" for name in s.target.free),
             f"- Achieved poles {at}: {tuning.numbers(poles)} (smallest damping ratio "
             f"{tuning.damping_ratio(poles):.4g}; largest error relative to the target's "
             f"magnitude {np.max(errors):.3g})",
             f"- Target {'reached' if reached else 'not reached'} (every pole within "
             f"{tuning.TOLERANCE:g} of its target, relative to its magnitude)"
             + ("" if reached else ": missed " + tuning.numbers(
                 [x for x, e in zip(s.target.poles, errors) if not e <= tuning.TOLERANCE])),
             ""]
    return lines

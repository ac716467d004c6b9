"""Where the frozen laws stay stable when the plant's inertia differs from the design's.

The closed loop of a generated system's plant and controller (their committed modules, the
same code the FMUs run), linearised at the equilibrium by central differences, for a plant
whose inertia is ``M_true`` (set through the plant's inverse-inertia perturbation ``dM =
M_true^-1 - M^-1``) and a law frozen at one of:

* ``"nominal"``: the standard IDA-PBC law with the design's nominal inertia, fed the true
  momentum (``input_coordinates = 0``, the thesis' scenarios);
* ``"nominal-rates"``: the same law fed the measured angles and rates, the momentum rebuilt
  with the nominal inertia (``input_coordinates = 1``);
* an estimate ``(M11, M12, M22)``: the certainty-equivalence law of the inertia-estimating
  law (``law = 1``) with its estimate frozen there;
* ``("placed", estimate)``: the pole-placing law (``law = 2``) frozen at an estimate.

The largest real part of the eigenvalues at the equilibrium says whether the frozen loop is
exponentially stable; ``docs/design.md`` section 11 maps it over inertias scaled 0.5x to 2x and beyond.
Standard library, numpy and the generated modules only.
"""
import importlib.util
import itertools

import numpy as np

from cosim.systems.iwip import SOURCES

#: Relative step of the central differences (on a state of order 1).
EPS = 1e-7


def _load(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def modules(sources=SOURCES):
    """``(plant module, controller module)`` of a generated runtime's files."""
    return (_load(sources["plant"], "_inertia_plant"),
            _load(sources["controller"], "_inertia_controller"))


def nominal_inertia(plant_module):
    """``(M11, M12, M22)`` of the plant's default parameters (the design's nominal M)."""
    P = plant_module
    values = {name: value for name, value, *_ in P.PARAMETERS}
    model = P.MODEL(**values)
    # qdot = M^-1 p: the velocities of unit momenta give the columns of M^-1
    x = [0.0] * len(P.STATE)
    n = len(P.STATE) // 2
    Minv = np.zeros((n, n))
    for j in range(n):
        x[n + j] = 1.0
        Minv[:, j] = model.rhs(0.0, *x, 0.0)[:n]
        x[n + j] = 0.0
    M = np.linalg.inv(Minv)
    return M[0, 0], M[0, 1], M[1, 1]


def closed_loop(M_true, law="nominal", mods=None):
    """``f(x)``: the closed loop's ``xdot`` at the plant state ``x = (q, p)``, plant inertia
    ``M_true`` (a symmetric 2 x 2 array), the law frozen as the module docstring says."""
    placed = isinstance(law, tuple) and law[0] == "placed"
    if placed:
        law = tuple(law[1])
    P, C = mods or modules()
    pv = {name: value for name, value, *_ in P.PARAMETERS}
    M0 = np.array(nominal_inertia(P))
    M0 = np.array([[M0[0], M0[1]], [M0[1], M0[2]]])
    dM = np.linalg.inv(M_true) - np.linalg.inv(M0)
    pv.update(dM11=dM[0, 0], dM12=dM[0, 1], dM22=dM[1, 1])
    plant = P.MODEL(**pv)
    cv = {name: value for name, value, *_ in C.PARAMETERS}
    model = C.MODEL(**cv)
    est = C.ESTIMATOR_MODEL(**cv) if getattr(C, "ESTIMATOR_MODEL", None) else None
    n = len(P.STATE) // 2

    def measured(x):
        out = plant.outputs(*x)                  # (angles..., qdot..., H, rates...)
        return tuple(out[:n]) + tuple(out[2 * n + 1:3 * n + 1])

    def control(x):
        if law == "nominal":
            return model.law(0.0, *x)[0]
        if law == "nominal-rates":
            return model.law(0.0, *model.from_measured(*measured(x)))[0]
        frozen = est.placed_law if placed else est.ce_law
        return frozen(0.0, *est.velocities_from_measured(*measured(x)), *law)[0]

    def f(x):
        return np.array(plant.rhs(0.0, *x, control(x)))
    return f


def eigenvalues(M_true, law="nominal", mods=None):
    """Eigenvalues of the frozen closed loop linearised at its equilibrium ``(q*, 0)`` (the
    plant module's ``EQUILIBRIUM``)."""
    mods = mods or modules()
    f = closed_loop(np.asarray(M_true, dtype=float), law, mods)
    star = np.concatenate([mods[0].EQUILIBRIUM, np.zeros(len(mods[0].EQUILIBRIUM))])
    n = len(star)
    J = np.zeros((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = EPS
        J[:, i] = (f(star + e) - f(star - e)) / (2 * EPS)
    return np.linalg.eigvals(J)


def stability_map(scales=(0.5, 0.75, 1.0, 1.5, 2.0),
                  laws=("nominal", "nominal-rates", "ce", "placed"), mods=None):
    """``[(k1, k2, {law: largest real part})]`` over the plant inertias ``diag(k1 M11, k2
    M22)``; the laws ``"ce"`` and ``"placed"`` are the certainty-equivalence and the
    pole-placing law at the true inertia (the estimate converged)."""
    mods = mods or modules()
    M11, M12, M22 = nominal_inertia(mods[0])
    rows = []
    for k1, k2 in itertools.product(scales, scales):
        M = np.array([[k1 * M11, M12], [M12, k2 * M22]])
        out = {}
        for law in laws:
            true = (M[0, 0], M[0, 1], M[1, 1])
            frozen = {"ce": true, "placed": ("placed", true)}.get(law, law)
            out[law] = float(np.max(eigenvalues(M, frozen, mods).real))
        rows.append((k1, k2, out))
    return rows

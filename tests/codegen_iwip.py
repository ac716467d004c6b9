"""The IWIP plant (docs/design.md section 2) and its IDA-PBC law (controller/reference/design.py)
written by hand in sympy, as the symbolic designer derives them, the classes and sources
the code generator makes of them, and the relative comparisons of the codegen tests
(test_codegen, test_codegen_source)."""
import functools

import sympy as sp

from controller import codegen

RTOL = 1e-12

PLANT_PARAMETERS = sp.symbols("m M l L I_A I_2 g r1 r2 A w dM11 dM12 dM22 B")
(m, M, l, L, I_A, I_2, g, r1, r2, A, w, dM11, dM12, dM22, B) = PLANT_PARAMETERS
GAINS = sp.symbols("gamma1 gamma2 Kp Kv K1")
gamma1, gamma2, Kp, Kv, K1 = GAINS
CONTROLLER_PARAMETERS = PLANT_PARAMETERS[:7] + GAINS
t, q1, q2, p1, p2, u = sp.symbols("t q1 q2 p1 p2 u")
STATE = (q1, q2, p1, p2)



# -- the IWIP and the IDA-PBC law, by hand in sympy ----------------------------------------
def iwip_equations(flip=None):
    """``(rhs, outputs, rate, constants)`` of docs/design.md section 2.

    ``flip`` makes one equation wrong on purpose: ``"G2"`` the input sign on the wheel,
    ``"r2"`` the sign of the wheel friction in pdot2, ``"dM12"`` the off-diagonal inverse
    inertia perturbation in qdot2.
    """
    I1 = I_A + M * L**2
    b = M * L + m * l
    Minv = sp.Matrix([[1 / I1 + dM11, dM12], [dM12, 1 / I_2 + dM22]])
    p = sp.Matrix([p1, p2])
    qdot = Minv * p
    R = sp.Matrix([[r1 + r2, -r2], [-r2, r2]])
    G = sp.Matrix([-1, 1])
    pdot = sp.Matrix([(b * g + B) * sp.sin(q1), 0]) - R * qdot + G * (u + A * sp.sin(w * t))
    f = list(qdot) + list(pdot)
    if flip == "G2":
        f[3] = f[3] - 2 * (u + A * sp.sin(w * t))
    elif flip == "r2":
        f[3] = f[3] - 2 * r2 * (qdot[0] - qdot[1])
    elif flip == "dM12":
        f[1] = f[1] - 2 * dM12 * p1
    elif flip is not None:
        raise ValueError(flip)
    H = (p.T * Minv * p)[0] / 2 + (b * g + B) * (sp.cos(q1) + 1)
    outputs = [qdot[0], qdot[1], H]
    a, c, d, gb = Minv[0, 0], Minv[0, 1], Minv[1, 1], b * g + B
    # fastest rate of the plant, as Integrator.__init__ computes it
    rate = sp.Max(sp.sqrt(sp.Abs(gb * a)), (r1 + r2) * (sp.Abs(a) + sp.Abs(d) + 2 * sp.Abs(c)))
    return f, outputs, rate, {"I1": I1, "b": b}


def iwip_source(flip=None, state_arg=None):
    f, outputs, rate, constants = iwip_equations(flip)
    return codegen.python_class(
        "IWIPModel", PLANT_PARAMETERS,
        [codegen.method("rhs", (t,) + STATE + (u,), f, doc="[qdot1, qdot2, pdot1, pdot2]"),
         codegen.method("outputs", STATE, outputs, doc="(dq1, dq2, H)"),
         codegen.rk4_step_method(t, STATE, (u,), f, rate=rate, state_arg=state_arg)],
        constants=constants, doc="Inertia wheel inverted pendulum (docs/design.md 2).",
        origin="tests/test_codegen.py::iwip_equations")


@functools.lru_cache(maxsize=None)
def iwip_class(flip=None, state_arg=None):
    return codegen.compile_source(iwip_source(flip, state_arg))["IWIPModel"]


def idapbc_equations(flip=None):
    """``u_ida``, ``Hd``, ``yd`` and the design constants of controller/reference/design.py.

    ``flip="k4"`` flips the sign of the p2 term of u_ida, ``"n12"`` the cross term of Hd.
    """
    I1 = I_A + M * L**2
    bg = (M * L + m * l) * g
    K2 = -K1 / Kp
    s2 = gamma1 / bg
    s1 = 1 - s2
    s3 = -gamma2 * I_2 / I1 - s2
    s = I_2 / (K2 * (s1 * s3 - s2**2))
    m1, m2, m3 = s1 * s, s2 * s, s3 * s
    det = m1 * m3 - m2**2
    a = I1 * bg / (m1 + m2)
    n11, n12, n22 = m3 / det, -m2 / det, m1 / det
    k1, k2, k3, k4 = Kp * gamma2, Kp, -Kv * K2 * gamma2 / I1, -Kv * K2 / I_2
    if flip == "k4":
        k4 = -k4
    u_ida = gamma1 * sp.sin(q1) + k1 * q1 + k2 * q2 + k3 * p1 + k4 * p2
    beta = q2 + gamma2 * q1
    cross = -2 * n12 if flip == "n12" else 2 * n12
    Hd = (n11 * p1**2 + cross * p1 * p2 + n22 * p2**2) / 2 + a * sp.cos(q1) + K1 / 2 * beta**2
    yd = (n12 - n11) * p1 + (n22 - n12) * p2
    constants = {"m1": m1, "m2": m2, "m3": m3, "a": a, "k1": k1, "k2": k2, "k3": k3, "k4": k4}
    return u_ida, Hd, yd, constants


@functools.lru_cache(maxsize=None)
def idapbc_source(flip=None):
    u_ida, Hd, yd, constants = idapbc_equations(flip)
    return codegen.python_class(
        "IDAPBCLaw", CONTROLLER_PARAMETERS,
        [codegen.method("u_ida", STATE, u_ida), codegen.method("Hd", STATE, Hd),
         codegen.method("yd", (p1, p2), yd), codegen.method("outputs", STATE, [u_ida, Hd, yd])],
        constants=constants, origin="tests/test_codegen.py::idapbc_equations")


def idapbc_class(flip=None):
    return codegen.compile_source(idapbc_source(flip))["IDAPBCLaw"]


def law_of(design, cls):
    p, k = design.params, design.gains
    return cls(p.m, p.M, p.l, p.L, p.I_A, p.I_2, p.g, k.gamma1, k.gamma2, k.Kp, k.Kv, k.K1)


def rel(a, b, scale=0.0):
    """``|a - b| / max(|a|, |b|, scale)`` (0 when both are 0)."""
    den = max(abs(a), abs(b), scale)
    return abs(a - b) / den if den else 0.0


def worst(pairs):
    return max(rel(*p) for p in pairs)


def assert_close(a, b, rtol=RTOL, scale=0.0, what=""):
    """Raise AssertionError when any component differs by more than ``rtol`` relative."""
    a, b = (tuple(a), tuple(b)) if isinstance(a, tuple) else ((a,), (b,))
    assert len(a) == len(b), what
    err = max(rel(x, y, scale) for x, y in zip(a, b))
    assert err <= rtol, f"{what}: {a} vs {b}, relative difference {err:.3g} > {rtol:g}"
    return err

"""controller.codegen: the runtime generated from sympy expressions against the hand code (the
generated source's shape, refusals and golden files: test_codegen_source).

The IWIP plant (docs/design.md section 2) and the IDA-PBC law (controller/reference/design.py)
are written here by hand in sympy, as the symbolic designer will derive them; the generated
classes must reproduce ``hand_plant.rhs``, ``hand_plant.Integrator.step`` and
``controller.reference.IDAPBCDesign`` to 1e-12 relative, import nothing but math, and keep every
parameter-only computation in ``__init__``. Each comparison is also shown to fail on a
deliberately wrong equation (a sign flip). No assertion here is about time:
:func:`bench_step` measures the cost of the generated step against the hand one.
"""
import math
import random

import pytest

from controller.reference import Gains, IDAPBCDesign
from tests.codegen_iwip import (PLANT_PARAMETERS, RTOL, STATE, assert_close, idapbc_class,
                                iwip_class, law_of, rel, t, u, worst)
from tests.hand_plant import MAX_SUBSTEPS, Integrator, IWIPParameters, rhs
from controller import codegen


# -- comparisons -----------------------------------------------------------------------------
#: keyword arguments of IWIPParameters; the objects are made in the tests, not at import
#: (a mutation run imports the tests before it applies a mutant)
CASES = {
    "nominal": {},
    "sim2": dict(A=0.8, w=1.0),
    "friction": dict(r1=0.001, r2=0.02),                  # substeps shrink to 1.97e-4 s
    "inertia": dict(dM11=15.0, dM12=2.8898, dM22=0.5567, B=0.05),
    "all": dict(r1=0.002, r2=0.0017, A=0.3, w=2.5, dM11=-3.0, dM12=1.1, dM22=-20.0, B=-0.04),
}


def case(name):
    return IWIPParameters(**CASES[name])


def random_parameters(rng):
    base = IWIPParameters()
    p = base.with_values(
        **{n: getattr(base, n) * rng.uniform(0.5, 2.0) for n in ("m", "M", "l", "L", "I_A",
                                                                   "I_2", "g")},
        r1=rng.choice((0.0, rng.uniform(0.0, 0.01))), r2=rng.choice((0.0, 0.0017, 0.02)),
        A=rng.choice((0.0, rng.uniform(0.1, 1.0))), w=rng.uniform(0.5, 5.0),
        dM11=rng.uniform(-5.0, 5.0), dM12=rng.uniform(-1.0, 1.0), dM22=rng.uniform(-50, 50),
        B=rng.uniform(-0.1, 0.1))
    return p.validate()


def parameter_sets():
    rng = random.Random(7)
    return [case(n) for n in CASES] + [random_parameters(rng) for _ in range(6)]


def samples(rng, n):
    for _ in range(n):
        x = (rng.uniform(-1.0, 1.0), rng.uniform(-50.0, 50.0), rng.uniform(-0.1, 0.1),
             rng.uniform(-0.3, 0.3))
        yield rng.uniform(0.0, 60.0), x, rng.uniform(-2.0, 2.0)


def rhs_scale(tt, x, uu, p):
    """The magnitude of the terms of each component of the rhs (docs/design.md 2).

    A component is a sum that may cancel (pdot1 = -9e-5 from terms of 2 N.m happens), so
    it is compared relative to the sum of its terms' magnitudes, the size of the rounding
    errors any order of the operations makes: 1e-12 of that is still 1e4 roundings.
    """
    a, c, d = 1.0 / p.I1 + p.dM11, p.dM12, 1.0 / p.I_2 + p.dM22
    v1, v2 = abs(a * x[2]) + abs(c * x[3]), abs(c * x[2]) + abs(d * x[3])
    tau = abs(uu) + abs(p.A * math.sin(p.w * tt))
    fr = p.r2 * (v1 + v2)
    return (v1, v2, abs((p.b * p.g + p.B) * math.sin(x[0])) + p.r1 * v1 + fr + tau, fr + tau)


def plant_differences(cls, params, n=40, seed=1, steps=(1e-3, 1e-2, 3.7e-4)):
    """Largest relative differences ``(rhs, outputs, step)`` of a generated class to the
    hand code, and the count of bit-identical steps. rhs: relative to :func:`rhs_scale`;
    outputs (velocities, energy) and step (the new state): relative to the values (a
    step's value also to ``|x| + h * rhs_scale``, which only matters near zero)."""
    gen, hand = cls.from_params(params), Integrator(params)
    err_rhs = err_out = err_step = 0.0
    same = total = 0
    for tt, x, uu in samples(random.Random(seed), n):
        scale = rhs_scale(tt, x, uu, params)
        err_rhs = max(err_rhs, *(rel(a, b, s) for a, b, s in
                                 zip(gen.rhs(tt, *x, uu), rhs(tt, x, uu, params), scale)))
        out = gen.outputs(*x)
        err_out = max(err_out, worst(zip(out, hand.velocities(x) + (hand.energy(x),))))
        for h in steps:
            a, b = gen.step(tt, *x, uu, h), hand.step(tt, x, uu, h)
            err_step = max(err_step, *(rel(ai, bi, abs(xi) + h * si) for ai, bi, xi, si in
                                       zip(a, b, x, scale)))
            same += a == b
            total += 1
    return err_rhs, err_out, err_step, same, total


# -- the plant -------------------------------------------------------------------------------
@pytest.mark.parametrize("params", parameter_sets(),
                         ids=list(CASES) + [f"random{i}" for i in range(6)])
def test_generated_plant_matches_hand_code(params):
    cls = iwip_class()
    gen, hand = cls.from_params(params), Integrator(params)
    assert gen.max_substep == hand.max_substep          # the same substep rule, exactly
    err_rhs, err_out, err_step, same, total = plant_differences(cls, params)
    assert err_rhs <= RTOL and err_out <= RTOL and err_step <= RTOL, (err_rhs, err_out,
                                                                      err_step)
    assert gen.I1 == pytest.approx(params.I1, rel=1e-15) and gen.b == params.b


def test_generated_step_is_bit_identical_for_the_nominal_plant():
    """Where the expression order allows (no friction, no dM), the floats are the same."""
    *_, same, total = plant_differences(iwip_class(), case("nominal"), n=60)
    assert same == total
    *_, same, total = plant_differences(iwip_class(), case("sim2"), n=60)
    assert same == total


def test_state_as_one_argument_is_a_drop_in_for_integrator():
    cls = iwip_class(state_arg="x")
    assert cls.STATE_ARG == "x" and cls.STATES == ("q1", "q2", "p1", "p2")
    for params in map(case, CASES):
        gen, hand = cls.from_params(params), Integrator(params)
        for tt, x, uu in samples(random.Random(3), 10):
            assert_close(gen.step(tt, x, uu, 1e-3), hand.step(tt, x, uu, 1e-3))


def test_from_params_takes_mappings_and_keywords():
    p = case("all")
    values = {n: getattr(p, n) for n in iwip_class().PARAMETERS}
    a, b = iwip_class().from_params(values), iwip_class()(**values)
    x = (0.3, 1.0, 0.02, -0.1)
    assert a.step(0.5, *x, 0.2, 1e-3) == b.step(0.5, *x, 0.2, 1e-3)
    assert iwip_class().PARAMETERS == tuple(s.name for s in PLANT_PARAMETERS)


def test_the_substep_limit_of_the_generator_is_the_reference_integrators():
    """The generator's own limit (controller.codegen.MAX_SUBSTEPS, the default of every
    generated step) and tests/hand_plant.py's copy for the hand Integrator are one number."""
    assert codegen.MAX_SUBSTEPS == MAX_SUBSTEPS
    assert codegen.rk4_step_method(t, STATE, (u,), [u] * 4).max_substeps == MAX_SUBSTEPS


def test_substep_rule_and_refusals_match_integrator():
    cls = iwip_class()
    for params in parameter_sets():
        for max_substep in (1e-3, 1e-4, 0.05):
            gen = cls.from_params(params, max_substep=max_substep)
            assert gen.max_substep == Integrator(params, max_substep).max_substep
    assert cls.MAX_SUBSTEPS == MAX_SUBSTEPS
    stiff = IWIPParameters(B=1e300)
    with pytest.raises(ValueError) as hand_error:
        Integrator(stiff).step(0.0, (0.1, 0.0, 0.0, 0.0), 0.0, 1e-3)
    with pytest.raises(ValueError) as gen_error:
        cls.from_params(stiff).step(0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 1e-3)
    assert str(gen_error.value) == str(hand_error.value)
    assert "RK4 substeps" in str(gen_error.value)
    for bad in (0.0, -1e-3, float("nan")):
        with pytest.raises(ValueError) as hand_error:
            Integrator(IWIPParameters(), bad)
        with pytest.raises(ValueError) as gen_error:
            cls.from_params(IWIPParameters(), max_substep=bad)
        assert str(gen_error.value) == str(hand_error.value)


@pytest.mark.parametrize("flip, case_name", [("G2", "nominal"), ("r2", "friction"),
                                             ("dM12", "inertia")])
def test_a_sign_flip_in_the_plant_is_caught(flip, case_name):
    """The same comparisons fail, far beyond the tolerance, on a deliberately wrong rhs."""
    err_rhs, err_out, err_step, same, _ = plant_differences(iwip_class(flip), case(case_name),
                                                            n=10)
    assert err_rhs > 1e3 * RTOL and err_step > 1e3 * RTOL and same == 0
    with pytest.raises(AssertionError):
        assert_close(iwip_class(flip).from_params(case(case_name)).step(1.0, 0.2, 1.0, 0.05, -0.1,
                                                                    0.3, 1e-3),
                     Integrator(case(case_name)).step(1.0, (0.2, 1.0, 0.05, -0.1), 0.3, 1e-3))
    # the unflipped class passes the very same check
    assert_close(iwip_class().from_params(case(case_name)).step(1.0, 0.2, 1.0, 0.05, -0.1, 0.3,
                                                            1e-3),
                 Integrator(case(case_name)).step(1.0, (0.2, 1.0, 0.05, -0.1), 0.3, 1e-3))


# -- the controller --------------------------------------------------------------------------
def designs():
    rng = random.Random(11)
    out = [IDAPBCDesign()]
    for _ in range(5):
        base = IWIPParameters()
        params = base.with_values(**{n: getattr(base, n) * rng.uniform(0.8, 1.25)
                                     for n in ("m", "M", "l", "L", "I_A", "I_2", "g")})
        k = Gains()
        gains = Gains(gamma1=k.gamma1 * rng.uniform(0.8, 1.25),
                      gamma2=k.gamma2 * rng.uniform(0.8, 1.25), Kp=k.Kp * rng.uniform(0.5, 2),
                      Kv=k.Kv * rng.uniform(0.5, 2), K1=k.K1 * rng.uniform(0.5, 2))
        out.append(IDAPBCDesign(params, gains, check=False))
    return out


def controller_differences(cls, design, n=50, seed=5):
    """Largest relative differences of u_ida, Hd, yd (each against the magnitude of its
    terms, so that a sum that happens to cancel is not misread) and of the outputs tuple."""
    law = law_of(design, cls)
    d = design
    errs = {"u_ida": 0.0, "Hd": 0.0, "yd": 0.0, "outputs": 0.0}
    for _, (x1, x2, y1, y2), _ in samples(random.Random(seed), n):
        u_scale = (abs(d.gamma1 * math.sin(x1)) + abs(d.k1 * x1) + abs(d.k2 * x2)
                   + abs(d.k3 * y1) + abs(d.k4 * y2))
        kin = abs(d.n11 * y1 * y1) + abs(2 * d.n12 * y1 * y2) + abs(d.n22 * y2 * y2)
        hd_scale = 0.5 * kin + abs(d.a * math.cos(x1)) + 0.5 * d.K1 * d.beta(x1, x2) ** 2
        yd_scale = abs((d.n12 - d.n11) * y1) + abs((d.n22 - d.n12) * y2)
        hand = (d.u_ida(x1, x2, y1, y2), d.Hd(x1, x2, y1, y2), d.yd(y1, y2))
        gen = (law.u_ida(x1, x2, y1, y2), law.Hd(x1, x2, y1, y2), law.yd(y1, y2))
        for key, a, b, scale in zip(("u_ida", "Hd", "yd"), gen, hand,
                                    (u_scale, hd_scale, yd_scale)):
            errs[key] = max(errs[key], rel(a, b, scale))
        out = law.outputs(x1, x2, y1, y2)
        errs["outputs"] = max(errs["outputs"], *(rel(a, b, s) for a, b, s in
                                                 zip(out, hand, (u_scale, hd_scale, yd_scale))))
    return errs


@pytest.mark.parametrize("design", designs(), ids=["thesis"] + [f"random{i}" for i in range(5)])
def test_generated_control_law_matches_design(design):
    cls = idapbc_class()
    errs = controller_differences(cls, design)
    assert max(errs.values()) <= RTOL, errs
    law = law_of(design, cls)
    for name in ("m1", "m2", "m3", "a", "k1", "k2", "k3", "k4"):
        assert rel(getattr(law, name), getattr(design, name)) <= RTOL, name
    assert isinstance(law.u_ida(0.1, 0.0, 0.0, 0.0), float)     # a scalar method


@pytest.mark.parametrize("flip, key", [("k4", "u_ida"), ("n12", "Hd")])
def test_a_sign_flip_in_the_law_is_caught(flip, key):
    errs = controller_differences(idapbc_class(flip), IDAPBCDesign(), n=10)
    assert errs[key] > 1e3 * RTOL and errs["outputs"] > 1e3 * RTOL
    d, law = IDAPBCDesign(), law_of(IDAPBCDesign(), idapbc_class(flip))
    with pytest.raises(AssertionError):
        assert_close(getattr(law, key)(0.2, 1.0, 0.05, -0.1), getattr(d, key)(0.2, 1.0, 0.05,
                                                                               -0.1))

"""controller.regressors: each Phi derived from the general formula (3.27) of Prop. 3.2."""
import math

import numpy as np
import pytest

from controller import IDAPBCDesign, regressors
from controller.verify import phi_theta_general

RNG = np.random.default_rng(7)
STATES = RNG.uniform([-1, -100, -0.1, -0.3], [1, 100, 0.1, 0.3], size=(40, 4))


@pytest.fixture(scope="module")
def design():
    return IDAPBCDesign()


@pytest.mark.parametrize("r2", [0.0012, 0.0017, 0.02])
def test_wheel_friction_regressor_from_general_formula(design, r2):
    for x in STATES:
        matched, unmatched = phi_theta_general(design, *x, r2=r2)
        phi = regressors.phi(regressors.WHEEL_FRICTION, 0.0, *x, design)
        np.testing.assert_allclose(matched, phi * r2, rtol=1e-12, atol=1e-15)
        assert unmatched == 0.0                    # (4.29) with r1 = 0


@pytest.mark.parametrize("D11", [15.0, -22.0])
def test_inertia_regressor_from_general_formula(design, D11):
    dM = design.structured_dM(D11)
    for x in STATES:
        matched, unmatched = phi_theta_general(design, *x, dM=dM)
        phi = regressors.phi(regressors.INERTIA, 0.0, *x, design)
        np.testing.assert_allclose(matched, phi * D11, rtol=1e-10, atol=1e-13)
        # relaxed condition of Prop. 3.2 holds for the structured dM
        assert abs(unmatched) < 1e-12 * (abs(matched) + 1e-3)


def test_closed_form_constants(design):
    """N1 N2 and N1 N3 from thesis 4.5 equal the general formula's coefficients."""
    d = design
    m12, m23 = d.m1 + d.m2, d.m2 + d.m3
    np.testing.assert_allclose(d.N1 * d.N2, d.det_Md * d.I1 * d.bg / (m23 * m12), rtol=1e-13)
    np.testing.assert_allclose(d.N1 * d.N3, d.det_Md * d.K1 * (d.gamma2 - d.c) / m23, rtol=1e-13)


def test_conditions_that_the_thesis_says_fail(design):
    """Pendulum friction r1 (4.29) and potential uncertainty B (4.38) leave unmatched terms."""
    x = (0.2, 0.1, 0.01, 0.002)
    _, un_r1 = phi_theta_general(design, *x, r1=0.01)
    np.testing.assert_allclose(un_r1, -0.01 * x[2] / design.I1, rtol=1e-12)
    _, un_B = phi_theta_general(design, *x, B=0.1)
    # thesis (4.38) prints the phi2 term, -B sin q1; phi1 - phi2 carries the opposite sign
    np.testing.assert_allclose(un_B, 0.1 * math.sin(x[0]), rtol=1e-12)
    # an unstructured dM breaks the relaxed condition too
    _, un_dm = phi_theta_general(design, *x, dM=(15.0, 0.0, 0.0))
    assert abs(un_dm) > 1e-6


def test_input_disturbance_regressor_and_exact_step_integral(design):
    w, t, h = 1.3, 2.0, 1e-3
    assert regressors.phi(regressors.INPUT_DISTURBANCE, t, 0, 0, 0, 0, design, w) == math.sin(w * t)
    exact = (math.cos(w * t) - math.cos(w * (t + h))) / w
    assert regressors.phi_integral(regressors.INPUT_DISTURBANCE, t, h, 0, 0, 0, 0, design, w) \
        == pytest.approx(exact, rel=1e-15)


def test_unknown_code_is_refused():
    with pytest.raises(ValueError, match="phi = 7"):
        regressors.check_code(7)

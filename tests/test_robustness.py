"""Property-based tests (hypothesis) on the controller FMU through fmpy: random parameters and
inputs never crash the host and never yield a non-finite output with an OK status."""
import math

import pytest
from fmpy.fmi1 import FMICallException
from hypothesis import HealthCheck, given, settings, strategies as st

from tests.fmu_helpers import open_fmu, release

ANY_FLOAT = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                      st.floats(min_value=-1e3, max_value=1e3))
PARAMS = st.fixed_dictionaries({}, optional={
    "m": ANY_FLOAT, "I_2": ANY_FLOAT, "I_A": ANY_FLOAT, "L": ANY_FLOAT,
    "gamma1": ANY_FLOAT, "gamma2": ANY_FLOAT, "Kp": ANY_FLOAT, "Kv": ANY_FLOAT,
    "K1": ANY_FLOAT, "K": ANY_FLOAT, "theta_hat_0": ANY_FLOAT, "w": ANY_FLOAT,
    "phi": st.integers(-3, 6), "adaptive": st.booleans()})
INPUTS = st.lists(st.tuples(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT), min_size=1, max_size=4)


@pytest.fixture(scope="module")
def controller(fmus):
    return fmus["AdaptiveIDAPBC"]


@pytest.fixture(scope="module")
def controller3(fmus3):
    return fmus3["AdaptiveIDAPBC"]


def _run(path, params, inputs):
    fmu, vr = open_fmu(path, "prop", initialize=False)
    outs = [vr[n] for n in ("u", "u_ida", "u_adapt", "theta_hat", "Hd", "yd")]
    checked = steps = 0
    try:
        fmu.setupExperiment(startTime=0.0)
        for name, value in params.items():        # by hand: apply_start_values checks values
            setter = (fmu.setInteger if name == "phi" else
                      fmu.setBoolean if name == "adaptive" else fmu.setReal)
            setter([vr[name]], [value])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        t = 0.0
        for x in inputs:
            fmu.setReal([vr[n] for n in ("q1", "q2", "p1", "p2")], list(x))
            try:
                values = fmu.getReal(outs)          # raises unless the status is OK/warning
            except FMICallException:
                break
            assert all(math.isfinite(v) for v in values), (params, x, values)
            checked += 1
            try:
                fmu.doStep(t, 1e-3)
            except FMICallException:
                break
            steps += 1
            t += 1e-3
    except FMICallException:
        pass
    finally:
        release(fmu)
    return checked, steps


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(params=PARAMS, inputs=INPUTS)
def test_random_parameters_and_inputs_never_give_non_finite_ok_outputs(controller, params, inputs):
    _run(controller, params, inputs)


@settings(max_examples=30, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(params=PARAMS, inputs=INPUTS)
def test_the_same_holds_for_the_fmi3_controller(controller3, params, inputs):
    _run(controller3, params, inputs)


@pytest.mark.parametrize("version", ["fmi2", "fmi3"])
def test_valid_configuration_is_checked_end_to_end(controller, controller3, version):
    """The properties above are not vacuous: a valid configuration reads outputs and steps
    every time; a NaN input gives the fail-safe outputs (finite) and a refused step."""
    controller = controller if version == "fmi2" else controller3
    assert _run(controller, {"phi": 1, "K": 1.0}, [(0.1, 0.0, 0.0, 0.0)] * 3) == (3, 3)
    assert _run(controller, {"phi": 1}, [(float("nan"), 0.0, 0.0, 0.0)]) == (1, 0)
    assert _run(controller, {"Kv": 0.0}, [(0.1, 0.0, 0.0, 0.0)]) == (1, 0)

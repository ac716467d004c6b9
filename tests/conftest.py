"""Shared fixtures: the FMUs are built once per test session into a temporary directory."""
import pytest

from cosim.build import build_fmus


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """``{"IWIPPlant": path, "AdaptiveIDAPBC": path}`` freshly built with pythonfmu."""
    return build_fmus(tmp_path_factory.mktemp("fmu"))


@pytest.fixture(scope="session")
def fmus3(tmp_path_factory):
    """The same two FMUs as FMI 3.0 co-simulation FMUs, built with pythonfmu3."""
    return build_fmus(tmp_path_factory.mktemp("fmu3"), fmi=3)


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def any_fmus(request):
    """The FMI 2.0 pair, then the FMI 3.0 pair: for tests that must hold for both."""
    return request.getfixturevalue("fmus" if request.param == 2 else "fmus3")

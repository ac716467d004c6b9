"""Shared fixtures: the FMUs are built once per test session into a temporary directory."""
import pytest

from cosim.build import build_fmus


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """``{"IWIPPlant": path, "AdaptiveIDAPBC": path}`` freshly built with pythonfmu."""
    return build_fmus(tmp_path_factory.mktemp("fmu"))

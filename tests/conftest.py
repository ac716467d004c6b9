"""Shared fixtures: the FMUs are built once per test session into a temporary directory."""
from pathlib import Path

import pytest

from cosim.fmus.build import build_fmus
from tests import tiers
from tests.paths import c_compiler


def pytest_configure(config):
    for name in tiers.MARKERS:
        config.addinivalue_line("markers", f"{name}: see tests/tiers.py")


def pytest_collection_modifyitems(config, items):
    """Each test gets its module's tier and its markers (tests/tiers.py); a module without
    a tier, or a unit-tier test that builds FMUs, stops the collection."""
    for item in items:
        module = Path(str(item.fspath)).stem
        if tiers.tier_of(module) is None:
            raise pytest.UsageError(f"{module}.py has no tier: add it to tests/tiers.py")
        if tiers.tier_of(module) == "unit" and tiers.FMU_FIXTURES & set(item.fixturenames):
            raise pytest.UsageError(f"{item.nodeid} builds FMUs (fixtures "
                                    f"{sorted(tiers.FMU_FIXTURES & set(item.fixturenames))})"
                                    ": its module is not of the unit tier (tests/tiers.py)")
        for name in tiers.markers_of(module, item.nodeid, item.fixturenames):
            item.add_marker(name)


@pytest.fixture(scope="session", autouse=True)
def work_dir(tmp_path_factory):
    """The session runs in a temporary working directory: whatever a test writes to a default,
    relative place (dist/fmu, dist/generated, results/, docs/reproduction.md) lands there, not
    in the checkout (test_workdir.py checks it)."""
    import os

    here, work = os.getcwd(), tmp_path_factory.mktemp("work")
    os.chdir(work)
    yield work
    os.chdir(here)


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """``{"IWIPPlant": path, "AdaptiveIDAPBC": path}`` freshly built with pythonfmu."""
    return build_fmus(tmp_path_factory.mktemp("fmu"))


@pytest.fixture(scope="session")
def fmus3(tmp_path_factory):
    """The same two FMUs as FMI 3.0 co-simulation FMUs, built with pythonfmu3."""
    return build_fmus(tmp_path_factory.mktemp("fmu3"), fmi=3)


@pytest.fixture(scope="session")
def native_fmus(tmp_path_factory):
    """The same two FMUs as native (C) FMI 2.0 FMUs (cosim.fmus.native; CMake and a C compiler,
    which .ci/run installs: without a compiler these tests are skipped, saying so)."""
    if c_compiler() is None:
        pytest.skip("no C compiler for the native FMUs (Debian: apt-get install gcc)")
    return build_fmus(tmp_path_factory.mktemp("native"), runtime="native")


@pytest.fixture(scope="session")
def native_fmus3(tmp_path_factory, native_fmus):
    """The native pair as FMI 3.0 FMUs (after the FMI 2.0 pair: skipped alike)."""
    return build_fmus(tmp_path_factory.mktemp("native3"), fmi=3, runtime="native")


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def native_pairs(request):
    """``(pythonfmu pair, native pair)`` of FMI 2.0, then of FMI 3.0."""
    if request.param == 2:
        return request.getfixturevalue("fmus"), request.getfixturevalue("native_fmus")
    return request.getfixturevalue("fmus3"), request.getfixturevalue("native_fmus3")


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def any_fmus(request):
    """The FMI 2.0 pair, then the FMI 3.0 pair: for tests that must hold for both."""
    return request.getfixturevalue("fmus" if request.param == 2 else "fmus3")


@pytest.fixture(scope="session")
def described_fmus(tmp_path_factory):
    """``get(system, fmi=2, runtime="python")`` -> ``{model: path}``: a described system's
    FMUs, built once per session for every test file that runs them (read only)."""
    from cosim import systems as loop_mod

    built = {}

    def get(system, fmi=2, runtime="python"):
        key = (system, fmi, runtime)
        if key not in built:
            built[key] = build_fmus(tmp_path_factory.mktemp(f"{system}_{runtime}{fmi}"),
                                    loop=loop_mod.get(system), fmi=fmi, runtime=runtime)
        return built[key]
    return get

"""The tiers of tests/tiers.py cover every test module once (a new module must be placed;
removing a module's line from TIERS fails the first test, naming it)."""
from pathlib import Path

from tests import tiers

HERE = Path(__file__).resolve().parent


def test_every_test_module_has_exactly_one_tier():
    modules = sorted(p.stem for p in HERE.glob("test_*.py"))
    placed = [m for names in tiers.TIERS.values() for m in names]
    assert [m for m in modules if m not in placed] == []
    assert sorted(m for m in set(placed) if placed.count(m) > 1) == []


def test_the_markers_name_existing_modules():
    modules = {p.stem for p in HERE.glob("test_*.py")}
    named = {m for names in tiers.MODULE_MARKERS.values() for m in names}
    assert named - modules == set()


def test_a_test_gets_its_tier_and_markers():
    assert tiers.markers_of("test_native", "tests/test_native.py::test_x", ()) == \
        ["fmu", "native"]
    assert tiers.markers_of("test_cli", "tests/test_cli.py::test_ecos_row", ("native_fmus",)) \
        == ["system", "interop", "native"]

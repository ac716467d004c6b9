"""The design cache (controller.cache): a kept design is the derived one, a corrupt entry is
derived again and rewritten, the key follows the content and holds every module a design
imports, and ``idapbc build --system`` designs once. Each test has a cache folder of its own (``IDAPBC_CACHE``)."""
import dataclasses

import pytest
import sympy as sp

from controller import cache, symbolic
from cosim import cli
from cosim.systems import descriptions
from tests import test_layers


@pytest.fixture
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("IDAPBC_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("IDAPBC_DESIGN_CACHE", raising=False)
    monkeypatch.delenv("MUTANT_UNDER_TEST", raising=False)
    return tmp_path / "cache"


@pytest.fixture
def derivations(monkeypatch):
    """The descriptions :func:`symbolic._derive` is called with, in order."""
    calls, derive = [], symbolic._derive

    def counted(system):
        calls.append(system)
        return derive(system)
    monkeypatch.setattr(symbolic, "_derive", counted)
    return calls


def _same(a, b):
    for name in ("Vd", "Hd", "u_ida", "yd", "lam", "J2", "qdot", "pdot"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None and y is None) or sp.simplify(sp.Matrix([x]) - sp.Matrix([y])) \
            .is_zero_matrix, name
    assert {k: r.Phi for k, r in a.regressors.items()} == \
        {k: r.Phi for k, r in b.regressors.items()}


def test_a_kept_design_is_the_derived_one(own_cache, derivations, monkeypatch):
    """The ball and beam (M(q)): derived once, then read (no second derivation) with the
    same law, energy, regressors and plant as a derivation with the cache off; the read
    design names the caller's file."""
    s = descriptions.load("ball_and_beam")
    first = symbolic.design(s)
    kept = symbolic.design(s)
    assert len(derivations) == 1 and kept is not first
    monkeypatch.setenv("IDAPBC_DESIGN_CACHE", "off")
    fresh = symbolic.design(s)
    assert len(derivations) == 2
    _same(kept, fresh)
    moved = dataclasses.replace(s, path="/elsewhere/ball_and_beam.toml")
    monkeypatch.delenv("IDAPBC_DESIGN_CACHE")
    assert symbolic.design(moved).system.path == "/elsewhere/ball_and_beam.toml"
    assert len(derivations) == 2                 # same content elsewhere: read, not derived


@pytest.mark.parametrize("damage", ["flip", "truncate", "empty", "foreign"])
def test_a_corrupt_entry_is_derived_again_and_rewritten(own_cache, derivations, damage):
    """A flipped payload byte, a truncated file, an empty one or one with another header:
    never used; the design is derived again, equal to the first, and the entry rewritten
    sound (read back without a derivation)."""
    s = descriptions.load("iwip")
    first = symbolic.design(s)
    entry = cache.entry("design", s)
    blob = bytearray(entry.read_bytes())
    if damage == "flip":
        blob[-20] ^= 0x40
    elif damage == "truncate":
        blob = blob[:len(blob) // 2]
    elif damage == "empty":
        blob = b""
    else:
        blob = b"not a design\n" + blob
    entry.write_bytes(bytes(blob))
    assert cache.read(entry) is None
    again = symbolic.design(s)
    assert len(derivations) == 2
    _same(first, again)
    assert cache.read(entry) is not None
    symbolic.design(s)
    assert len(derivations) == 2


def test_the_key_follows_the_content_and_the_designer(own_cache, monkeypatch):
    """A changed gain, another sympy version or another designer source: another entry; the
    file's path alone: the same."""
    s = descriptions.load("iwip")
    key = cache.entry("design", s)
    gains = dict(s.gains)
    name = next(iter(gains))
    gains[name] = dataclasses.replace(gains[name], value=gains[name].value * 2)
    assert cache.entry("design", dataclasses.replace(s, gains=gains)) != key
    assert cache.entry("design", dataclasses.replace(s, path="/x/iwip.toml")) == key
    assert cache.entry("estimation", s) != key
    monkeypatch.setattr(cache, "_SOURCE_DIGEST", ["another designer"])
    assert cache.entry("design", s) != key


def test_the_cache_can_be_switched_off(own_cache, derivations, monkeypatch):
    monkeypatch.setenv("IDAPBC_DESIGN_CACHE", "off")
    s = descriptions.load("reaction_wheel")
    symbolic.design(s)
    symbolic.design(s)
    assert len(derivations) == 2 and not (own_cache / "designs").exists()


def test_build_system_designs_once(own_cache, derivations, tmp_path, capsys):
    """``idapbc build --system``: the refusal check and the build share one derivation of
    the description (the inertia-estimating law's design at Mhat is another system)."""
    s = descriptions.load("flexible_joint")
    assert cli.main(["build", "--system", "flexible_joint", "--out", str(tmp_path / "fmu")]) == 0
    mine = [x for x in derivations if cache.fingerprint(x) == cache.fingerprint(s)]
    assert len(mine) == 1
    assert "FlexibleJoint" in capsys.readouterr().out


def test_the_key_holds_every_module_a_design_imports():
    """The designer's source in the key (``cache._DESIGNER``) holds every module of
    ``controller`` and ``plant_model`` that ``controller.symbolic`` and
    ``controller.estimation`` import, directly or through another (read by
    tests/test_layers.py's import reader), so that a change to any of them derives the
    designs again. Checked: ``"values"`` taken out of the list failed this test."""
    mods = test_layers._modules()
    todo, seen = ["controller.symbolic", "controller.estimation"], set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        f = mods[name]
        for target in test_layers.imported(name, f.read_text(), f.name == "__init__.py", mods):
            target = test_layers._resolve(target, mods)
            if target and target.split(".")[0] in ("controller", "plant_model"):
                todo.append(target)
    assert len(seen) >= 10
    keyed = {path.resolve() for path in cache._DESIGNER}
    assert sorted(n for n in seen if mods[n].resolve() not in keyed) == []

"""tests/mutation.py, the mutation-testing helpers: the score from mutmut's result files,
the seeded sample and the Wilson interval."""
import json
from pathlib import Path

import numpy as np
import pytest

from tests import mutation


@pytest.fixture
def mutants(tmp_path):
    (tmp_path / "controller").mkdir()
    codes = {f"controller.system.x_load__mutmut_{i}": c
             for i, c in enumerate([1] * 7 + [0, 0, 36, 33, None])}
    (tmp_path / "controller" / "system.py.meta").write_text(json.dumps({"exit_code_by_key": codes}))
    (tmp_path / "plant_model.py.meta").write_text(json.dumps({"exit_code_by_key": {
        "plant_model.x_f__mutmut_1": None}}))
    return tmp_path


def test_score_counts_a_timeout_as_caught_and_leaves_out_what_did_not_run(mutants):
    rows = mutation.score(root=mutants)
    assert [r[:7] for r in rows] == [("controller.system", 12, 10, 7, 1, 2, 1)]
    assert rows[0][7] == 8 / 10
    only = mutation.score(["plant_model"], root=mutants)
    assert [r[:8] for r in only] == [("plant_model", 1, 0, 0, 0, 0, 0, None)]


def test_score_of_a_sample_and_the_total_row(mutants):
    names = {"controller.system.x_load__mutmut_0", "controller.system.x_load__mutmut_7",
             "plant_model.x_f__mutmut_1"}
    rows = mutation.score(["controller.system", "plant_model"], names, root=mutants)
    assert [r[:8] for r in rows] == [("controller.system", 2, 2, 1, 0, 1, 0, 0.5),
                                     ("plant_model", 1, 0, 0, 0, 0, 0, None),
                                     ("total", 3, 2, 1, 0, 1, 0, 0.5)]


def test_sample_is_seeded_and_takes_at_most_all(mutants):
    a = mutation.sample(["controller.system"], 5, root=mutants)
    assert a == mutation.sample(["controller.system"], 5, root=mutants) and len(set(a)) == 5
    assert a != mutation.sample(["controller.system"], 5, seed=16, root=mutants)
    assert len(mutation.sample(["controller.system"], 50, root=mutants)) == 12
    assert len(mutation.sample(["controller.system=3"], 50, root=mutants)) == 3
    with pytest.raises(SystemExit, match="no mutants of cosim.core.master under"):
        mutation.sample(["cosim.core.master"], 5, root=mutants)


def test_a_group_samples_the_union_of_its_modules(mutants):
    """A package names its modules (controller.runtime: __init__'s 3 and plant's 4
    mutants); ``a+b`` joins modules; the draw is from the union."""
    (mutants / "controller" / "runtime").mkdir()
    for module, k in (("__init__", 3), ("plant", 4)):
        (mutants / "controller" / "runtime" / f"{module}.py.meta").write_text(json.dumps(
            {"exit_code_by_key": {f"controller.runtime.{module}.x_f__mutmut_{i}": 1
                                  for i in range(k)}}))
    package = mutation.sample(["controller.runtime"], 50, root=mutants)
    assert sorted(package) == sorted([f"controller.runtime.__init__.x_f__mutmut_{i}"
                                      for i in range(3)]
                                     + [f"controller.runtime.plant.x_f__mutmut_{i}"
                                        for i in range(4)])
    both = mutation.sample(["controller.system+plant_model=13"], 50, root=mutants)
    assert len(both) == 13 and "plant_model.x_f__mutmut_1" in both
    assert mutation.members("controller.run", mutation.results(mutants)) == []
    assert mutation.members("runtime", mutation.results(mutants)) == [
        "controller.runtime.__init__", "controller.runtime.plant"]


def test_wilson_interval():
    """Against the textbook values: 8 of 10 gives 0.490-0.943, 0 of 0 the whole range; it
    contains the proportion and narrows as n grows."""
    np.testing.assert_allclose(mutation.wilson(8, 10), (0.4902, 0.9433), atol=1e-4)
    assert mutation.wilson(0, 0) == (0.0, 1.0)
    lo, hi = mutation.wilson(180, 200)
    assert lo < 0.9 < hi and hi - lo < 0.9433 - 0.4902


def test_every_module_of_a_group_exists():
    """The sampled parts name the designer's, the loader's and the runtime writer's modules
    as they are in the tree (a module that moves must move here too)."""
    root = Path(__file__).resolve().parents[1]
    for group, modules in mutation.GROUPS.items():
        for module in modules:
            path = root.joinpath(*module.split("."))
            assert path.with_suffix(".py").is_file() or (path / "__init__.py").is_file(), \
                (group, module)

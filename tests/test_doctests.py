"""The examples in the docstrings run (numpydoc ``Examples`` sections, as doctests)."""

from __future__ import annotations

import doctest
import importlib

import pytest
from conftest import ROOT

#: every module with examples; the public API's are required to have some
MODULES = ["mocap_retarget", "mocap_retarget._moved", "mocap_retarget.bvh", "mocap_retarget.bvh.reader", "mocap_retarget.bvh.writer",
           "mocap_retarget.core.motion", "mocap_retarget.core.skeleton", "mocap_retarget.core.filters",
           "mocap_retarget.core.arrays",
           "mocap_retarget.rig.target", "mocap_retarget.method.options", "mocap_retarget.method.pipeline",
           "mocap_retarget.method.feet", "mocap_retarget.method.distances", "mocap_retarget.method.problem",
           "mocap_retarget.method.refine",
           "mocap_retarget.core.kinematics", "mocap_retarget.ops", "mocap_retarget.ops.frames", "mocap_retarget.ops.rate",
           "mocap_retarget.ops.sides", "mocap_retarget.ops.travel", "mocap_retarget.ops.steps"]
#: the target side (mocap_retarget.rig): a doctest example for every public function and class
RIG = ["mocap_retarget.rig." + m for m in ("body", "parts", "analysis", "reference", "joint_map",
                                           "alignment", "sides")]
MODULES += RIG


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name, monkeypatch):
    monkeypatch.chdir(ROOT)  # the examples read data/table1_walk.bvh
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS, verbose=False)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0


@pytest.mark.parametrize("name", RIG + ["mocap_retarget.rig.target"])
def test_every_public_name_has_an_example(name):
    module = importlib.import_module(name)
    public = [getattr(module, n) for n in module.__all__]
    missing = [obj.__name__ for obj in public if callable(obj) and "Examples" not in (obj.__doc__ or "")]
    assert not missing, f"{name}: no example for {missing}"


@pytest.mark.parametrize("name", ["read_bvh", "write_bvh", "parse_bvh", "format_bvh", "Motion", "Skeleton",
                                  "make_target", "retarget", "RetargetOptions", "RetargetResult"])
def test_each_public_name_has_an_example_of_its_own(name):
    """Its own docstring has a doctest example (not only its module's)."""
    import mocap_retarget

    obj = getattr(mocap_retarget, name)
    tests = doctest.DocTestFinder(recurse=False).find(obj, name)
    assert tests and tests[0].examples, f"{name} has no example in its docstring"

"""The examples in the docstrings run (numpydoc ``Examples`` sections, as doctests)."""

from __future__ import annotations

import doctest
import importlib

import pytest
from conftest import ROOT

#: every module with examples; the public API's are required to have some
MODULES = ["mocap_retarget", "mocap_retarget.bvh", "mocap_retarget.bvh.reader", "mocap_retarget.bvh.writer",
           "mocap_retarget.core.motion", "mocap_retarget.core.skeleton", "mocap_retarget.core.filters",
           "mocap_retarget.method.target", "mocap_retarget.method.options", "mocap_retarget.method.pipeline",
           "mocap_retarget.method.feet", "mocap_retarget.method.distances", "mocap_retarget.core.kinematics",
           "mocap_retarget.ops", "mocap_retarget.ops.frames", "mocap_retarget.ops.rate", "mocap_retarget.ops.sides",
           "mocap_retarget.ops.travel", "mocap_retarget.ops.steps"]


@pytest.mark.parametrize("name", MODULES)
def test_examples_run(name, monkeypatch):
    monkeypatch.chdir(ROOT)  # the examples read data/table1_walk.bvh
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS, verbose=False)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0

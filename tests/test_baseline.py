"""Rotation copy's measures beside the method's (``--report``/``--plot``)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import shared

from mocap_retarget.cli import commands as cli
from mocap_retarget.cli.jobs import run_retarget
from mocap_retarget.measures.report import CLIP_KEYS, MEASURED_KEYS, SOLVE_KEYS

WALK = "cmu_02_01_walk.bvh"
RUNS = {"scales": ["--scale", "legs=1.3", "--scale", "arms=0.9"], "target": ["--target", "cmu_12_01_walk.bvh"]}


def _retarget(tmp_path, name: str, args: list[str], method: str) -> dict:
    args = [str(shared(a)) if a.endswith(".bvh") else a for a in args]
    out, rep = tmp_path / f"{name}_{method}.bvh", tmp_path / f"{name}_{method}.json"
    assert cli.main(["retarget", str(shared(WALK)), "-o", str(out), *args, "--method", method, "--report", str(rep),
                     "--quiet"]) == 0
    return json.loads(rep.read_text())


@pytest.fixture(scope="module", params=list(RUNS))
def reports(request, tmp_path_factory):
    """(the distance method's report, ``--method copy``'s report) of the same run."""
    tmp = tmp_path_factory.mktemp("baseline")
    args = RUNS[request.param]
    return _retarget(tmp, request.param, args, "distance"), _retarget(tmp, request.param, args, "copy")


def test_baseline_is_the_copy_runs_measures(reports):
    ours, copy = reports
    base = ours["baseline"]
    assert base["method"] == "copy" and "baseline" not in copy
    assert set(base["per_frame"]) == set(MEASURED_KEYS) and not set(SOLVE_KEYS) & set(base["per_frame"])
    assert len(MEASURED_KEYS) >= 6
    for key in MEASURED_KEYS:
        np.testing.assert_array_equal(base["per_frame"][key], copy["per_frame"][key], err_msg=key)
        assert base["summary"][key] == copy["summary"][key], key
    for key in ("contacts", "planted_fraction"):
        assert base["summary"][key] == copy["summary"][key]
    # the method differs from copy (the comparison is not of a clip with itself)
    assert ours["summary"]["distance_error"]["mean"] < copy["summary"]["distance_error"]["mean"]


def test_no_baseline_unless_a_report_or_plot_asks(tmp_path):
    src = str(shared(WALK))
    report = run_retarget(src, str(tmp_path / "a.bvh"), scales={"legs": "1.3"})  # the batch runner's call
    assert "baseline" not in report


def test_clip_values_of_the_baseline(reports):
    ours, copy = reports
    for key in CLIP_KEYS:
        assert ours["baseline"]["summary"][key]["clip"] == copy["summary"][key]["clip"]

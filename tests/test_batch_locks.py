"""Issue #20: a finished batch leaves only outputs and reports in OUT_DIR, no lock files; what a
killed run leaves (its lock file and per-output locks) a rerun takes over and cleans up."""

from __future__ import annotations

import shutil

import pytest
from conftest import ROOT, shared

from mocap_retarget.cli import commands as cli
from mocap_retarget.cli.batch import LOCK_NAME, LOG_NAME, OUTPUT_LOCKS

pytestmark = pytest.mark.batch


def _folder(tmp_path):
    src = tmp_path / "in"
    src.mkdir()
    shutil.copy(ROOT / "data" / "table1_walk.bvh", src / "walk.bvh")
    shutil.copy(shared("cmu_02_01_walk.bvh"), src / "cmu.bvh")
    (src / "broken.bvh").write_text("HIERARCHY\nROOT x\n")
    return src


def _left(out):
    return sorted(p.relative_to(out).as_posix() for p in out.rglob("*"))


def test_a_finished_batch_leaves_no_lock_files(tmp_path, capsys):
    src, out = _folder(tmp_path), tmp_path / "out"
    code = cli.main(["batch", str(src), str(out), "--scale", "legs=1.3", "--workers", "2", "--quiet"])
    assert code == 1  # the broken file failed, the run finished
    assert _left(out) == sorted(["cmu.bvh", "cmu.bvh.json", "walk.bvh", "walk.bvh.json", LOG_NAME])


def test_a_rerun_cleans_up_what_a_killed_run_left(tmp_path, capsys):
    src, out = _folder(tmp_path), tmp_path / "out"
    out.mkdir()
    (out / LOCK_NAME).write_text("")  # as a killed run leaves them (the OS dropped its flocks)
    (out / OUTPUT_LOCKS).mkdir()
    (out / OUTPUT_LOCKS / "0007").write_text("")
    code = cli.main(["batch", str(src), str(out), "--scale", "legs=1.3", "--workers", "1", "--quiet"])
    assert code == 1
    assert LOCK_NAME not in _left(out) and not any(p.startswith(OUTPUT_LOCKS) for p in _left(out))
    assert {"cmu.bvh", "walk.bvh"} <= set(_left(out))

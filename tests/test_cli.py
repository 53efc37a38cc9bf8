"""The command line end to end, in a subprocess as a user runs it."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, shared

from mocap_retarget.bvh import read_bvh


def run(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "mocap_retarget", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout)


@pytest.mark.parametrize("mode", ["rotations", "positions"])
def test_retarget_end_to_end(tmp_path, mode):
    src = shared("cmu_02_01_walk.bvh")
    out, rep, png = tmp_path / "out.bvh", tmp_path / "r.json", tmp_path / "p.png"
    r = run("retarget", src, "-o", out, "--scale", "legs=1.3", "--mode", mode, "--report", rep, "--plot", png)
    assert r.returncode == 0, r.stderr
    motion = read_bvh(out)
    assert motion.n_frames == read_bvh(src).n_frames
    report = json.loads(rep.read_text())
    F = motion.n_frames
    for key in ("stress", "bone_error", "distance_error", "iterations"):
        assert len(report["per_frame"][key]) == F
    assert report["command"][:2] == ["mocap-retarget", "retarget"]
    assert "numpy" in report["versions"]
    if mode == "rotations":
        assert report["summary"]["bone_error"]["max"] <= 1e-6
    assert report["summary"]["distance_error"]["median"] < 0.04
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    png2 = tmp_path / "again.png"
    r = run("plot", rep, "-o", png2)
    assert r.returncode == 0, r.stderr
    assert png2.stat().st_size > 10_000


def test_target_file_and_copy_method(tmp_path):
    out = tmp_path / "o.bvh"
    r = run("retarget", shared("cmu_02_01_walk.bvh"), "-o", out, "--target", shared("cmu_12_01_walk.bvh"),
            "--method", "copy", "--quiet")
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""
    tgt = read_bvh(shared("cmu_12_01_walk.bvh")).skeleton
    got = read_bvh(out).skeleton
    np.testing.assert_allclose(got.offsets[1:], tgt.offsets[1:])


def test_one_way_reaches_the_solve(tmp_path):
    """``--one-way`` onto a rig writes what ``RetargetOptions(both_ways=False)`` gives, the default
    what ``both_ways=True`` gives, and the two differ (CMU 12_01's first 300 frames onto PyMO's rig,
    where the backward solve is kept on a stretch)."""
    from mocap_retarget import RetargetOptions, make_target, retarget
    from mocap_retarget.bvh import format_bvh, parse_bvh

    src_motion = read_bvh(shared("cmu_12_01_walk.bvh"))
    src = tmp_path / "walk.bvh"
    src.write_text(format_bvh(type(src_motion)(src_motion.skeleton, src_motion.values[:300].copy(),
                                               src_motion.frame_time)))
    rig = shared("pymo_av_8walk_xyz.bvh")
    motion = parse_bvh(src.read_text())
    target = make_target(motion, target=read_bvh(rig))
    written = []
    for flag, both in (([], True), (["--one-way"], False)):
        out = tmp_path / f"o{both}.bvh"
        r = run("retarget", src, "-o", out, "--target", rig, "--quiet", *flag)
        assert r.returncode == 0, r.stderr
        lib = retarget(motion, target, options=RetargetOptions(both_ways=both, n_jobs=1))
        written.append(out.read_text())
        assert written[-1] == format_bvh(lib.motion), flag
    assert written[0] != written[1]


def test_info_json(shared_file):
    r = run("info", shared_file, "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    motion = read_bvh(shared_file)
    assert info["joints"] == motion.skeleton.n_joints and info["frames"] == motion.n_frames
    assert [j["name"] for j in info["joint_list"]] == motion.skeleton.names
    assert set(info["groups"]) >= {"spine", "legs", "arms", "all"}


def test_info_text():
    r = run("info", shared("cmu_02_01_walk.bvh"))
    assert r.returncode == 0 and "legs" in r.stdout and "LeftUpLeg" in r.stdout


@pytest.mark.parametrize("args, code, fragment", [
    (["retarget", "MISSING.bvh", "-o", "{tmp}/o.bvh"], 1, "MISSING.bvh"),
    (["retarget", "{walk}", "-o", "{tmp}/o.bvh", "--scale", "legs=-1"], 2,
     "--scale legs=-1: the factor must be a positive number"),
    (["retarget", "{walk}", "-o", "{tmp}/o.bvh", "--scale", "wings=1.1"], 2, "--scale wings=1.1: unknown group"),
    (["retarget", "{walk}", "-o", "{tmp}/o.bvh", "--scale", "legs"], 2, "--scale legs: expected GROUP=FACTOR"),
    (["retarget", "{walk}"], 2, "--output"),
    (["retarget", "{walk}", "-o", "{walk}"], 1, "overwrite"),
    (["frobnicate"], 2, "invalid choice"),
])
def test_errors_are_one_line(tmp_path, args, code, fragment):
    walk = shared("cmu_02_01_walk.bvh")
    args = [a.format(tmp=tmp_path, walk=walk) for a in args]
    r = run(*args)
    assert r.returncode == code
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "o.bvh").exists()


def test_help_lists_commands():
    r = run("--help")
    assert r.returncode == 0 and "retarget" in r.stdout and "info" in r.stdout


def test_progress_file_lists_the_stages(tmp_path):
    """``--progress-file``: one line per stage, in order, ending at ``done 1.00`` when the output is
    written; a failing run stops at its stage (the output is not written)."""
    walk = ROOT / "data" / "table1_walk.bvh"
    out, prog = tmp_path / "o.bvh", tmp_path / "progress.txt"
    r = run("retarget", walk, "-o", out, "--scale", "legs=1.3", "--quiet", "--progress-file", prog)
    assert r.returncode == 0, r.stderr
    lines = [ln.split() for ln in prog.read_text().splitlines()]
    assert [name for name, _ in lines] == ["read", "solve", "fit", "write", "done"]
    fractions = [float(f) for _, f in lines]
    assert fractions == sorted(fractions) and fractions[0] == 0.0 and fractions[-1] == 1.0
    assert out.is_file()
    out.unlink()
    r = run("retarget", walk, "-o", out, "--scale-bone", "Tail=1.2", "--progress-file", prog)
    assert r.returncode == 1 and "unknown joint 'Tail'" in r.stderr
    assert prog.read_text().split() == ["read", "0.00"] and not out.exists()
    r = run("retarget", walk, "-o", out, "--progress-file", walk)
    assert r.returncode == 1 and "would overwrite the input" in r.stderr


@pytest.mark.parametrize("args", [("--target", "pymo_av_8walk_xyz.bvh"), ("--scale", "legs=1.2")],
                         ids=["onto-another-rig", "same-skeleton"])
def test_a_clip_of_no_frame_is_retargeted_without_numpy_warnings(tmp_path, args):
    """A source of 0 frames gives the target skeleton alone and says so, and no numpy warning
    reaches the user (the pair ratios from posed frames and the report's stature were means and
    medians over no frame: 'Mean of empty slice')."""
    text = shared("cmu_02_01_walk.bvh").read_text().split("\n")
    at = next(i for i, line in enumerate(text) if line.startswith("Frames:"))
    src = tmp_path / "zero.bvh"
    src.write_text("\n".join(text[:at] + ["Frames: 0", text[at + 1]]) + "\n")
    extra = [shared(a) if a.endswith(".bvh") else a for a in args]
    out, rep = tmp_path / "out.bvh", tmp_path / "r.json"
    r = subprocess.run([sys.executable, "-W", "error::RuntimeWarning", "-m", "mocap_retarget", "retarget", str(src),
                        *map(str, extra), "-o", str(out), "--report", str(rep)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert "RuntimeWarning" not in r.stderr and "0 frames" in r.stderr + r.stdout
    assert read_bvh(out).n_frames == 0
    assert json.loads(rep.read_text())["summary"]["key_contacts"] == 0

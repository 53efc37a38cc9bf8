"""Degenerate but valid input (issue #4): zero-length bones, joints that coincide in some frames,
a single joint, 1 and 0 frames, bones scaled to near zero.

No NaN or inf may reach an output file, a report or a plot, and a result that is not meaningful
carries a warning (in the report's ``warnings`` and on stderr). Each case runs through the
command line (subprocess) and through the API.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, TESTS, shared

from mocap_retarget import make_target, parse_bvh, read_bvh, retarget
from mocap_retarget.bvh import format_bvh

FIXTURES = TESTS / "fixtures"
sys.path.insert(0, str(FIXTURES))
import make_fixtures as mf  # noqa: E402


def _zero_length_bones() -> str:
    """The humanoid with zero-length bones: a leaf (toe), an inner link (Spine0) and End Sites."""
    body = mf.humanoid()
    joints = {j.name: j for j in mf.joints_of(body)}
    joints["LeftToeBase"].offset = np.zeros(3)
    joints["LeftToeBase"].end = [0, 0, 0]
    spine = joints["Spine"]
    body.children[2] = mf.J("Spine0", [0, 0, 0], [spine])
    joints["Neck"].offset = np.zeros(3)  # the head hangs on the chest: Chest-Neck has length 0
    return mf.build(body, n_frames=12)


def _hands_touching() -> str:
    """Two arms whose hands meet exactly in front of the chest in the frames where the shoulders do
    not turn (frames 0, 4, 8, ...); in the other frames the arms open."""
    a, b = 20.0, 15.0
    arm = lambda side, s: mf.J(f"{side}Shoulder", [s * a, 0, 0], [mf.J(f"{side}Hand", [-s * a, 0, b], end=[0, 0, 5])])
    chest = mf.J("Chest", [0, 30, 0], [mf.J("Head", [0, 20, 0], end=[0, 10, 0]), arm("Left", 1), arm("Right", -1)])
    leg = lambda side, s: mf.J(f"{side}UpLeg", [s * 10, 0, 0], [mf.J(f"{side}Leg", [0, -45, 0], [
        mf.J(f"{side}Foot", [0, -45, 0], end=[0, -5, 10])])])
    root = mf.J("Hips", [0, 0, 0], [leg("Left", 1), leg("Right", -1), chest])
    names = [j.name for j in mf.joints_of(root)]

    def angles(ang):
        ang = ang.copy()
        ang[:, 0] = 0.0  # the root does not turn: hands meet exactly
        for j, n in enumerate(names):
            if n.endswith("Shoulder"):
                open_ = (np.arange(ang.shape[0]) % 4 != 0) * 30.0
                ang[:, j] = 0.0
                ang[:, j, 1] = open_ * (1 if n.startswith("Left") else -1)
            if n in ("Chest", "Head", "LeftHand", "RightHand"):
                ang[:, j] = 0.0
        return ang

    return mf.build(root, n_frames=12, angles=angles)


CASES = {
    # name: (BVH text or fixture path, extra CLI args, expected warning substring or None)
    "zero-length bones": (_zero_length_bones, ["--scale", "legs=1.3"], None),
    "zero-length bones, scaled": (_zero_length_bones, ["--scale", "all=0.8", "--scale-bone", "LeftToeBase=2"], None),
    "hands touching": (_hands_touching, ["--scale", "arms=1.2"], None),
    "hands touching, positions": (_hands_touching, ["--scale", "spine=0.7", "--mode", "positions"], None),
    "single joint": (FIXTURES / "single_joint.bvh", [], "single-joint"),
    "single joint, positions": (FIXTURES / "single_joint.bvh", ["--mode", "positions"], "single-joint"),
    "one frame": (FIXTURES / "one_frame.bvh", ["--scale", "arms=0.8"], None),
    "zero frames": (FIXTURES / "zero_frames.bvh", ["--scale", "legs=1.2"], "0 frames"),
    "zero frames, positions": (FIXTURES / "zero_frames.bvh", ["--mode", "positions"], "0 frames"),
    "bone scaled to 1e-9": (FIXTURES / "base_walk.bvh", ["--scale-bone", "LeftForeArm=1e-9"], "near) zero"),
    "bone scaled to 1e-9, positions": (FIXTURES / "base_walk.bvh", ["--scale-bone", "LeftLeg=1e-9", "--mode",
                                                                     "positions"], "near) zero"),
    "legs scaled to 1e-9": (FIXTURES / "base_walk.bvh", ["--scale", "legs=1e-9"], "near) zero"),
    "rotation copy, bone 1e-9": (FIXTURES / "base_walk.bvh", ["--scale-bone", "RightArm=1e-9", "--method", "copy"],
                                 "near) zero"),
}


# the command line runs these (about 2 s each with the plot); the API runs every case
CLI_CASES = ["zero-length bones", "hands touching", "single joint, positions", "one frame", "zero frames",
             "bone scaled to 1e-9", "legs scaled to 1e-9", "rotation copy, bone 1e-9"]


def _source(case, tmp_path: Path) -> Path:
    src = case[0]
    if isinstance(src, Path):
        return src
    p = tmp_path / "src.bvh"
    p.write_text(src())
    return p


def _strict_json(text: str):
    def refuse(name):
        raise AssertionError(f"report holds {name}")
    return json.loads(text, parse_constant=refuse)


def _finite_file(path: Path) -> None:
    m = read_bvh(path)  # the reader refuses NaN / inf in the file
    assert np.isfinite(m.values).all() and np.isfinite(m.positions()).all()


def _cli_run(name: str, tmp_path: Path):
    case = CASES[name]
    src = _source(case, tmp_path)
    out, rep, png = tmp_path / "out.bvh", tmp_path / "r.json", tmp_path / "p.png"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.run([sys.executable, "-m", "mocap_retarget", "retarget", str(src), "-o", str(out),
                           "--report", str(rep), "--plot", str(png), *case[1]],
                          capture_output=True, text=True, timeout=120, env=env, cwd=ROOT)
    return proc, out, rep, png


@pytest.fixture(scope="module")
def cli_runs(tmp_path_factory) -> dict:
    """Every case through the command line, two processes at a time."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {n: pool.submit(_cli_run, n, tmp_path_factory.mktemp("degenerate")) for n in CLI_CASES}
        return {n: f.result() for n, f in futures.items()}


@pytest.mark.parametrize("name", CLI_CASES)
def test_cli(name, cli_runs):
    case = CASES[name]
    proc, out, rep, png = cli_runs[name]
    assert proc.returncode == 0, proc.stderr
    assert "nan" not in proc.stderr.lower().replace("nan ", "") and "inf " not in proc.stderr
    _finite_file(out)
    text = out.read_text()
    assert "nan" not in text.lower() and "inf" not in text.lower()
    report = _strict_json(rep.read_text())
    assert png.stat().st_size > 1000
    for w in report["warnings"]:
        assert f"warning: {w}" in proc.stderr
    if case[2]:
        assert any(case[2] in w for w in report["warnings"]), f"no warning about {case[2]!r}: {report['warnings']}"
    for key, values in report["per_frame"].items():
        assert all(np.isfinite(v) for v in values), key


@pytest.mark.parametrize("name", list(CASES))
def test_api(name, tmp_path):
    case = CASES[name]
    motion = read_bvh(_source(case, tmp_path))
    args = case[1]
    scales = dict(a.split("=") for flag, a in zip(args[::2], args[1::2]) if flag == "--scale")
    bones = dict(a.split("=") for flag, a in zip(args[::2], args[1::2]) if flag == "--scale-bone")
    mode = "positions" if "positions" in args else "rotations"
    target = make_target(motion, scales=scales, bone_scales=bones)
    assert np.isfinite(target.offsets).all()
    res = retarget(motion, target, mode=mode)
    assert res.motion.n_frames == motion.n_frames
    assert np.isfinite(res.motion.values).all() and np.isfinite(res.motion.positions()).all()
    assert np.isfinite(res.stress).all()
    again = parse_bvh(format_bvh(res.motion))
    assert again.n_frames == motion.n_frames


def test_hands_really_touch():
    """The fixture is what it claims: the hands coincide exactly in frames 0, 4, 8."""
    m = parse_bvh(_hands_touching())
    sk = m.skeleton
    pos = m.positions()
    d = np.linalg.norm(pos[:, sk.index("LeftHand")] - pos[:, sk.index("RightHand")], axis=1)
    assert (d[::4] == 0).all() and (d[1::4] > 1).all()


def test_hands_touching_keep_touching(tmp_path):
    """Scaling the legs (no bone on the hands' path changes) keeps the hands (nearly) together."""
    m = parse_bvh(_hands_touching())
    res = retarget(m, make_target(m, scales={"legs": 1.3}))
    sk = m.skeleton
    pos = res.motion.positions()
    d = np.linalg.norm(pos[:, sk.index("LeftHand")] - pos[:, sk.index("RightHand")], axis=1)
    scale = np.ptp(pos[0], axis=0).max()
    assert (d[::4] < 1e-2 * scale).all(), d[::4]  # how close is issue #3's business (contacts)


def test_zero_length_bones_of_cmu(tmp_path):
    """CMU's 10 zero-length bones, with the legs and a zero-length bone scaled."""
    motion = read_bvh(shared("cmu_02_01_walk.bvh"))
    motion = type(motion)(motion.skeleton, motion.values[:20], motion.frame_time)
    res = retarget(motion, make_target(motion, scales={"legs": 1.2}, bone_scales={"LHipJoint": 3.0}))
    assert np.isfinite(res.motion.values).all()

"""The clip's own steps (issue 23): --frames, --fps, --mirror, --in-place, --root-motion.

Every figure is checked on the written file with an independent reader and forward kinematics
(tests/ops_support.py: the text split by hand, rotations by scipy), on CMU 02_01 (120 frames/s,
Y-up, the hips the root), Bandai's bow (30 frames/s, a floor root ``joint_Root``, a rest pose lying
along x; read from the shared folder, skipped where absent), PyMO's walk (its two sides mirror
images) and the other files of tests/data. Stature: the head -> pelvis -> ankle path length.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import ops_support as ind
import pytest
from conftest import DATA, Cache, shared
from scipy.spatial.transform import Rotation, Slerp

import mocap_retarget as mr
from mocap_retarget.bvh import read_bvh, write_bvh
from mocap_retarget.cli.jobs import run_retarget
from mocap_retarget.errors import UsageError

CMU, PYMO, BANDAI = "cmu_02_01_walk.bvh", "pymo_av_8walk_xyz.bvh", "bandai_bow_old_001.bvh"
#: per file: head, pelvis, ankle (the stature's path), the hips (left, right), the toes, the key joints
_CMU_NAMES = dict(head="Head", pelvis="Hips", ankle="LeftFoot", hips=("LeftUpLeg", "RightUpLeg"),
                  toes=("LeftToeBase", "RightToeBase"),
                  key=["Hips", "Head"] + [f"{s}{p}" for s in ("Left", "Right")
                                          for p in ("UpLeg", "Leg", "Foot", "ToeBase", "Arm", "ForeArm", "Hand")])
BODY = {
    CMU: _CMU_NAMES, PYMO: _CMU_NAMES, "cmu_12_01_walk.bvh": _CMU_NAMES, "cmu_01_01_jumps_long.bvh": _CMU_NAMES,
    BANDAI: dict(head="Head", pelvis="Hips", ankle="Foot_L", hips=("UpperLeg_L", "UpperLeg_R"),
                 toes=("Toes_L", "Toes_R"),
                 key=["Hips", "Head"] + [f"{p}_{s}" for s in "LR" for p in ("UpperLeg", "LowerLeg", "Foot", "Toes",
                                                                              "UpperArm", "LowerArm", "Hand")]),
    "xsens_style_test2_yxz.bvh": dict(head="Head", pelvis="Hips", ankle="LeftAnkle", hips=("LeftHip", "RightHip")),
    "bvhio_biovision_example.bvh": dict(head="Head", pelvis="Hips", ankle="LeftFoot", hips=("LeftUpLeg", "RightUpLeg")),
    "bvhtoolbox_walk01_exp3.bvh": dict(head="Head", pelvis="Hips", ankle="LeftFoot", hips=("LeftUpLeg", "RightUpLeg")),
    "pybvh_test3_60j_mixed_orders.bvh": dict(head="Head", pelvis="Hips", ankle="LeftFoot",
                                             hips=("LeftUpLeg", "RightUpLeg")),
}
WITH_BODY = sorted(BODY)  # every file with a pelvis and two legs (the synthetic 4-joint file has none)
UP = np.array([0.0, 1.0, 0.0])  # the three main files are Y-up


def path_of(name: str) -> Path:
    return shared(name)


def stature(clip: ind.Clip, name: str) -> float:
    b = BODY[name]
    return ind.stature(clip, b["head"], b["pelvis"], b["ankle"])


def level(v: np.ndarray, up: np.ndarray = UP) -> np.ndarray:
    return ind.level(v, up)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """run_retarget outputs, made on first use: (source name, scales, steps) -> (path, report)."""
    tmp = tmp_path_factory.mktemp("ops")

    def make(key):
        name, scales, steps, extra = key
        out = tmp / f"{len(list(tmp.iterdir()))}.bvh"
        options = dict(steps)
        kw = dict(extra)
        report = run_retarget(str(path_of(name)), str(out), scales=dict(scales), extra_options=options or None, **kw)
        return out, report

    return Cache(make)


def run(runs, name, scales=(("legs", "1.3"),), extra=(), **steps):
    """The output of a retarget of ``name`` with ``steps``, read independently."""
    out, report = runs[(name, tuple(scales), tuple(sorted(steps.items())), tuple(extra))]
    return ind.read(out), report


def written(tmp_path: Path, motion: mr.Motion, label: str) -> ind.Clip:
    out = tmp_path / f"{label}.bvh"
    write_bvh(motion, out)
    return ind.read(out)


# ------------------------------------------------------------------------------ bones
def _bones(src: ind.Clip, pos: np.ndarray) -> tuple[list[int], np.ndarray]:
    """Joints joined to their parent by a bone (constant length over the source's frames), and
    their lengths."""
    lengths = ind.bone_lengths(src, pos)
    scale = max(float(lengths.max()), 1e-12)
    keep = [j for j in range(1, len(src.names))
            if np.ptp(lengths[:, j]) <= 1e-9 * scale and lengths[0, j] > 1e-9 * scale]
    return keep, lengths[0, keep]


OPERATIONS = {
    "resample 30": lambda m: mr.resample(m, 30),
    "resample 50": lambda m: mr.resample(m, 50),  # frames between the source's: slerp
    "cut": lambda m: mr.cut(m, m.n_frames // 4, -(m.n_frames // 4) or None),
    "mirror": lambda m: mr.mirror(m),
    "in place": lambda m: mr.in_place(m),
    "root motion": lambda m: mr.root_motion(m),
}


@pytest.mark.parametrize("op", list(OPERATIONS))
@pytest.mark.parametrize("name", sorted({p.name for p in DATA.glob("*.bvh")} | {BANDAI}))
def test_bones_exact_on_every_output(name, op, tmp_path):
    """Every operation keeps every bone's length (1e-6 relative), on every frame of the file as
    written; a skeleton without a pelvis and two legs is refused by those that need the body."""
    src_motion = read_bvh(path_of(name))
    if name not in BODY and op in ("mirror", "in place", "root motion"):
        with pytest.raises(ValueError, match="no pelvis"):
            OPERATIONS[op](src_motion)
        return
    src = ind.read(path_of(name))
    out = written(tmp_path, OPERATIONS[op](src_motion), "out")
    bones, lengths = _bones(src, ind.positions(src))
    got = ind.bone_lengths(out, ind.positions(out))[:, [out.index(src.names[j]) for j in bones]]
    assert np.abs(got / lengths - 1).max() <= 1e-6
    assert out.n_frames > 0


# ------------------------------------------------------------------------------ --fps
@pytest.mark.parametrize("name,fps", [(CMU, 30), (CMU, 50), (BANDAI, 24), (BANDAI, 60), (PYMO, 25)])
def test_resample_exact_on_frames_slerp_between(name, fps, tmp_path):
    """Frame count floor((F - 1) * frame_time * N) + 1 (the rate a whole number where the file
    rounds its frame time), frame time 1/N; on a source frame, that frame's values exactly;
    between, each joint's local rotation the slerp (scipy's) of the two frames' and the root's
    position the straight line."""
    src = ind.read(path_of(name))
    rate = round(1 / src.frame_time)
    assert abs(1 / src.frame_time - rate) < 1e-4 * rate
    out = written(tmp_path, mr.resample(read_bvh(path_of(name)), fps), "out")
    assert out.n_frames == int(np.floor((src.n_frames - 1) / rate * fps + 1e-9)) + 1
    assert out.frame_time == pytest.approx(1 / fps, rel=1e-12)
    s = np.arange(out.n_frames) * rate / fps
    on = np.abs(s - np.round(s)) < 1e-9
    assert on.any()
    np.testing.assert_allclose(out.values[on], src.values[np.round(s[on]).astype(int)], rtol=0, atol=1e-6)
    rs, ts = ind.local(src)
    ro, to = ind.local(out)
    frames = np.arange(src.n_frames)
    for j in range(len(src.names)):
        ref = Slerp(frames, Rotation.from_matrix(rs[:, j]))(s).as_matrix()
        assert np.abs(ro[:, j] - ref).max() < 1e-7, src.names[j]
    root = np.array([np.interp(s, frames, ts[:, 0, k]) for k in range(3)]).T
    np.testing.assert_allclose(to[:, 0], root, rtol=0, atol=1e-5)


KEY_BAR_FPS = 5e-3  # median over the key joints and frames, of the stature
KEY_BAR_RANGE = 2e-3


@pytest.mark.parametrize("name,fps", [(CMU, 30), (CMU, 50), (PYMO, 30), (BANDAI, 24)])
def test_retarget_at_lower_rate_agrees_with_full_rate(runs, name, fps):
    """``--scale legs=1.3 --fps N``: at each output time, the full-rate retarget's joints (on its
    frames, or interpolated between two) within 5e-3 of the stature, median over key joints."""
    full, _ = run(runs, name)
    low, report = run(runs, name, fps=fps)
    s = np.arange(low.n_frames) * round(1 / full.frame_time) / fps
    err = ind.key_errors(full, ind.positions(low), ind.at_times(ind.positions(full), s), BODY[name]["key"],
                         stature(full, name))
    assert np.median(err) <= KEY_BAR_FPS
    assert report["frames"] == low.n_frames and len(report["per_frame"]["distance_error"]) == low.n_frames
    assert report["frame_time"] == pytest.approx(1 / fps)


# ------------------------------------------------------------------------------ --frames
@pytest.mark.parametrize("name,frames", [(CMU, (20, 150)), (CMU, (-200, -150)), (PYMO, (300, 600)),
                                         (BANDAI, (30, 120)), ("cmu_01_01_jumps_long.bvh", (500, 1000))])
def test_frames_are_the_full_runs_frames(runs, name, frames):
    """``--frames A:B``: the full run's frames A..B-1, every one within 2e-3 of the stature."""
    full, _ = run(runs, name)
    part, report = run(runs, name, frames=frames)
    a, b = (f % full.n_frames for f in frames)
    assert part.n_frames == b - a == report["frames"]
    err = ind.key_errors(full, ind.positions(part), ind.positions(full)[a:b], BODY[name]["key"], stature(full, name))
    assert err.max() <= KEY_BAR_RANGE


# ------------------------------------------------------------------------------ --in-place
@pytest.mark.parametrize("name", [CMU, PYMO, BANDAI])
def test_in_place(runs, name):
    """The pelvis over its first frame's horizontal position on every frame; its height and every
    joint relative to it as in the plain run (1e-5 of the stature)."""
    plain, _ = run(runs, name)
    still, _ = run(runs, name, in_place=True)
    f = ind.in_place_figures(plain, still, "Hips", UP, stature(plain, name))
    assert max(f["drift"], f["start"], f["height"], f["posture"]) <= 1e-5
    assert f["travel"] > (0.01 if name == BANDAI else 0.5)  # there was travel to take out


def test_in_place_on_a_z_up_rig(runs):
    """Onto a Z-up rig (the 60-joint file, ``--target-up z``): the travel taken out across that
    rig's own up axis, the height (its z) kept."""
    extra = (("target_path", str(DATA / "pybvh_test3_60j_mixed_orders.bvh")), ("target_up", "z"))
    plain, _ = run(runs, CMU, scales=(), extra=extra)
    still, _ = run(runs, CMU, scales=(), extra=extra, in_place=True)
    f = ind.in_place_figures(plain, still, "Hips", np.array([0.0, 0.0, 1.0]),
                             ind.stature(plain, "Head", "Hips", "LeftFoot"))
    assert max(f["drift"], f["start"], f["height"], f["posture"]) <= 1e-5 and f["travel"] > 0.5


# ------------------------------------------------------------------------------ --root-motion
@pytest.mark.parametrize("name", [CMU, PYMO, BANDAI])
def test_root_motion(runs, name):
    """A root on the floor carries the travel and the facing: one height (1e-3 of the stature), the
    toes' lowest point; under the pelvis (0.1 of the stature); its yaw with the hips' left-right
    axis (median within 20 degrees), smoothed (its yaw's frame-to-frame acceleration a tenth of the
    hips' at most); every other joint where the plain run has it (1e-5 of the stature)."""
    plain, _ = run(runs, name)
    game, report = run(runs, name, root_motion=True)
    if name == BANDAI:
        assert game.names[0] == "joint_Root" and game.names == plain.names  # the rig's own floor root
    else:
        assert game.names[0] == "Root" and game.names[1:] == plain.names and game.parents[1] == 0
        assert game.channels[0][:3] == ["Xposition", "Yposition", "Zposition"] and len(game.channels[0]) == 6
    b = BODY[name]
    f = ind.root_motion_figures(plain, game, "Hips", b["hips"], b["toes"], UP, stature(plain, name))
    assert f["height"] <= 1e-3 and f["floor"] <= 1e-3 and f["follow"] <= 0.1 and f["others"] <= 1e-5
    assert f["facing"] <= 20 and f["wobble"] <= 0.1
    assert report["joints"] == len(plain.names)  # the report measures the retarget, on its joints


# ------------------------------------------------------------------------------ --mirror
def test_mirror_on_a_symmetric_skeleton(tmp_path):
    """PyMO (its sides mirror images): every joint relative to the pelvis the reflection of the
    other side's within 1e-5 of the stature, the pelvis path reflected."""
    src = ind.read(path_of(PYMO))
    out = written(tmp_path, mr.mirror(read_bvh(path_of(PYMO))), "mirrored")
    f = ind.mirror_figures(src, out, "Hips", BODY[PYMO]["hips"], UP, stature(src, PYMO))
    assert f["swapped"] <= 1e-5 and f["path"] <= 1e-5
    assert out.names == src.names and np.array_equal(out.offsets, src.offsets)


@pytest.mark.parametrize("name", [CMU, BANDAI, "bvhtoolbox_walk01_exp3.bvh", "xsens_style_test2_yxz.bvh"])
def test_mirror_on_skeletons_whose_sides_differ(name, tmp_path):
    """Sides that differ (CMU's by 0.26 units, Bandai's rest lying along x): the file's own rest
    pose and bones (tested above), and the sides swapped: each joint near its partner's
    reflection (within the two sides' difference), far from its own."""
    src = ind.read(path_of(name))
    out = written(tmp_path, mr.mirror(read_bvh(path_of(name))), "mirrored")
    f = ind.mirror_figures(src, out, "Hips", BODY[name]["hips"], UP, stature(src, name))
    assert f["swapped"] <= 0.05 and f["kept"] > 5 * f["swapped"]
    assert np.array_equal(out.offsets, src.offsets)


def test_mirror_then_retarget(runs):
    """``--mirror --scale legs=1.3`` on PyMO: the mirrored source retargeted is the plain run mirrored."""
    plain, _ = run(runs, PYMO)
    mirrored, _ = run(runs, PYMO, mirror=True)
    f = ind.mirror_figures(plain, mirrored, "Hips", BODY[PYMO]["hips"], UP, stature(plain, PYMO))
    assert f["swapped"] <= 1e-3 and f["path"] <= 1e-3


def test_mirror_onto_a_rig_takes_the_rigs_sides(runs):
    """``--mirror --target PYMO`` from CMU: the rig's left limbs do what the plain run's right ones
    do, reflected (the rig's sides; not its own left's)."""
    extra = (("target_path", str(path_of(PYMO))),)
    plain, _ = run(runs, CMU, scales=(), extra=extra)
    mirrored, _ = run(runs, CMU, scales=(), extra=extra, mirror=True)
    f = ind.mirror_figures(plain, mirrored, "Hips", BODY[PYMO]["hips"], UP,
                           ind.stature(plain, "Head", "Hips", "LeftFoot"), reflect_with=ind.read(path_of(CMU)))
    assert f["swapped_median"] <= 0.02 and f["kept_median"] > 3 * f["swapped_median"]


# ------------------------------------------------------------------------------ the command line
def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mocap_retarget", *map(str, args)], capture_output=True, text=True,
                          timeout=600, cwd=cwd)


BAD = [
    (["--fps", "0"], "--fps"), (["--fps", "-30"], "--fps"), (["--fps", "abc"], "--fps"), (["--fps", "nan"], "--fps"),
    (["--frames", "400:100"], "--frames"), (["--frames", "5:5"], "--frames"), (["--frames", "x:y"], "--frames"),
    (["--frames", "0:99999999"], "--frames"), (["--frames", "-9999:"], "--frames"), (["--frames", "3"], "--frames"),
    (["--in-place", "--root-motion"], "--root-motion"),
]


@pytest.mark.parametrize("args,option", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_values_refused(args, option, tmp_path):
    """One line naming the option, exit code 2, nothing written (retarget and batch)."""
    out = tmp_path / "out.bvh"
    r = cli("retarget", DATA / CMU, "-o", out, "--report", tmp_path / "r.json", *args)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and option in lines[0], r.stderr
    assert lines[0].startswith("mocap-retarget retarget: error: "), r.stderr  # as argparse words its own
    past = any("99999999" in a or "-9999:" in a for a in args)
    if past:
        assert "343 frames" in lines[0]
    assert list(tmp_path.iterdir()) == []
    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "walk.bvh").write_bytes((DATA / CMU).read_bytes())
    r = cli("batch", folder, tmp_path / "batch_out", "--quiet", *args)
    if past:  # known only per file: that file fails, named
        assert r.returncode == 1 and "343 frames" in r.stderr and "--frames" in r.stderr
        assert not list((tmp_path / "batch_out").rglob("*.bvh"))
    else:
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and option in r.stderr
        assert not (tmp_path / "batch_out").exists()


STEPS_ALONE = [
    (["--fps", "30"], lambda m: mr.resample(m, 30)),
    (["--frames", "100:-43"], lambda m: mr.cut(m, 100, -43)),
    (["--frames", "-60:"], lambda m: mr.cut(m, -60)),
    (["--mirror"], lambda m: mr.mirror(m)),
    (["--in-place"], lambda m: mr.in_place(m)),
    (["--root-motion"], lambda m: mr.root_motion(m)),
    (["--frames", "40:", "--fps", "24", "--mirror", "--in-place"],
     lambda m: mr.in_place(mr.resample(mr.mirror(mr.cut(m, 40)), 24))),
]


@pytest.mark.parametrize("args,op", STEPS_ALONE, ids=[" ".join(a) for a, _ in STEPS_ALONE])
def test_steps_alone(args, op, tmp_path):
    """Without --scale, --scale-bone or --target the steps alone run: the output is the source with
    them (the library's functions, to the file's digits), and no word of nothing to retarget."""
    out = tmp_path / "out.bvh"
    r = cli("retarget", DATA / CMU, "-o", out, *args)
    assert r.returncode == 0, r.stderr
    assert "warning" not in r.stderr and "nothing" not in r.stderr.lower()
    got, want = ind.read(out), op(read_bvh(DATA / CMU))
    assert got.names == want.skeleton.names and got.n_frames == want.n_frames
    np.testing.assert_allclose(ind.positions(got), want.positions(), rtol=0, atol=1e-5)


def test_report_and_plot_follow_the_output(tmp_path):
    """--frames 20:300 --fps 30 --root-motion with a report and a plot: the report's frames, frame
    time and every per-frame curve (the baseline's too) are the output's."""
    out, rep, png = tmp_path / "o.bvh", tmp_path / "r.json", tmp_path / "p.png"
    r = cli("retarget", DATA / CMU, "-o", out, "--scale", "legs=1.2", "--frames", "20:300", "--fps", "30",
            "--root-motion", "--report", rep, "--plot", png)
    assert r.returncode == 0, r.stderr
    clip = ind.read(out)
    report = json.loads(rep.read_text())
    assert report["frames"] == clip.n_frames == 70 and report["frame_time"] == pytest.approx(1 / 30)
    for curves in (report["per_frame"], report["baseline"]["per_frame"]):
        assert {len(v) for v in curves.values()} == {clip.n_frames}
    assert report["options"]["frames"] == [20, 300] and report["options"]["root_motion"] is True
    assert png.stat().st_size > 10_000
    assert cli("plot", rep, "-o", tmp_path / "again.png").returncode == 0


def test_batch_passes_the_steps(tmp_path):
    """``batch IN OUT --fps 30 --in-place``: every output at 30 frames/s, in place; each sidecar's
    report on the output's frames."""
    folder = tmp_path / "in"
    folder.mkdir()
    for name in (CMU, "cmu_12_01_walk.bvh"):
        (folder / name).write_bytes((DATA / name).read_bytes())
    r = cli("batch", folder, tmp_path / "out", "--scale", "arms=0.9", "--fps", "30", "--in-place", "--quiet",
            "--workers", "1")
    assert r.returncode == 0, r.stderr
    for name in (CMU, "cmu_12_01_walk.bvh"):
        clip = ind.read(tmp_path / "out" / name)
        src = ind.read(DATA / name)
        assert clip.frame_time == pytest.approx(1 / 30)
        assert clip.n_frames == (src.n_frames - 1) // 4 + 1
        pel = ind.positions(clip)[:, clip.index("Hips")]
        assert np.abs(level(pel - pel[0])).max() <= 1e-5 * ind.stature(clip, "Head", "Hips", "LeftFoot")
        side = json.loads((tmp_path / "out" / (name + ".json")).read_text())
        assert side["report"]["frames"] == clip.n_frames


# ------------------------------------------------------------------------------ the library
def test_public_api_and_options():
    from mocap_retarget import ops

    for name in ("cut", "resample", "mirror", "in_place", "root_motion"):
        assert getattr(mr, name) is getattr(ops, name) and name in mr.__all__
        assert "Examples" in getattr(mr, name).__doc__ and "Returns" in getattr(mr, name).__doc__
    with pytest.raises(UsageError, match="--fps"):
        mr.RetargetOptions(fps=-1)
    with pytest.raises(UsageError, match="--in-place and --root-motion"):
        mr.RetargetOptions(in_place=True, root_motion=True)
    with pytest.raises(UsageError, match="--frames 5:2"):
        mr.RetargetOptions(frames="5:2")
    walk = read_bvh(DATA / CMU)
    before = walk.values.copy()
    for op in OPERATIONS.values():
        op(walk)
    assert np.array_equal(walk.values, before)  # the input is never changed


def test_retarget_result_holds_the_clips_on_the_outputs_frames():
    walk = read_bvh(DATA / CMU)
    result = mr.retarget(walk, mr.make_target(walk, {"legs": 1.3}),
                         options=mr.RetargetOptions(frames=(50, 250), fps=30, root_motion=True))
    K = result.motion.n_frames
    assert K == 50 and result.source.n_frames == result.retargeted.n_frames == result.copy.n_frames == K
    assert result.iterations.shape == result.converged.shape == (K,)
    assert result.motion.skeleton.names[0] == "Root" and result.retargeted.skeleton.names == walk.skeleton.names

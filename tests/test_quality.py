"""Issues #3, #13: exact bones, planted feet, kept contacts, identity, better than rotation copy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import shared

from mocap_retarget.bvh import format_bvh, parse_bvh, read_bvh
from mocap_retarget.core.kinematics import fit_rotations, matrix_to_euler
from mocap_retarget.core.motion import Motion
from mocap_retarget.measures.report import evaluate
from mocap_retarget.method.feet import two_bone_ik
from mocap_retarget.method.options import RetargetOptions
from mocap_retarget.method.pipeline import retarget
from mocap_retarget.rig.target import make_target

DATA = Path(__file__).resolve().parents[1] / "data"
ALL_ON = RetargetOptions(anchor=0.2, bone_weight=5.0, contact_weight=5.0, smooth=0.1, foot_lock=True)


def _written(res):
    return parse_bvh(format_bvh(res.motion))


def test_defaults_are_all_on():
    d = RetargetOptions()
    assert (d.anchor, d.bone_weight, d.contact_weight, d.smooth, d.foot_lock) == (0.2, 8.0, 5.0, 0.1, True)


@pytest.mark.parametrize("name", ["table1_walk.bvh", "bandai_bow_old_001.bvh", "cmu_02_01_walk.bvh"])
def test_own_skeleton_is_unchanged_with_everything_on(name):
    m = read_bvh(DATA / name) if (DATA / name).exists() else read_bvh(shared(name))
    m.values = m.values[:200]
    res = retarget(m, make_target(m), options=ALL_ON)
    src = m.positions()
    height = np.ptp(src[0], axis=0).max()
    assert np.abs(res.motion.positions() - src).max() <= 1e-4 * height


def test_planted_foot_stays_planted():
    """The sample walk has planted feet; after legs +30% they stay within 1% of a leg length."""
    m = read_bvh(DATA / "table1_walk.bvh")
    target = make_target(m, {"legs": 1.3})
    res = retarget(m, target)
    copy = retarget(m, target, options=RetargetOptions(method="copy"))
    out, cp = _written(res), _written(copy)
    e_out, e_copy = evaluate(m, out, res), evaluate(m, cp, copy)
    # stated tolerance: planted feet move less than 0.01 leg lengths per second on average
    assert e_out["clip_foot_skating"] < 0.01
    # toe contacts as papers measure them (landing and take-off frames included): at most half
    # of rotation copy's skating, never above the source's own, and no catch-up after the lock
    assert e_out["clip_contact_skating"] <= 0.5 * e_copy["clip_contact_skating"]
    assert e_out["clip_contact_skating"] <= e_out["source_contact_skating"]
    assert e_out["worst_toe_catch_up"] <= 0.05
    # and over a whole stance, a planted toe drifts less than 1% of the leg
    from mocap_retarget.rig.parts import foot_joints
    from mocap_retarget.method.contacts import planted
    from mocap_retarget.method.contacts import runs as _runs
    info = res.analysis
    feet = foot_joints(m.skeleton, info.parts)
    mask, lowest = planted(m.positions(), feet, info.parts.up, 1.0, m.frame_time)
    pos = out.positions()
    leg = 1.3 * (0.435 + 0.453 + 0.125)
    drifts = []
    for k in range(len(feet)):
        for a, b in _runs(mask[:, k]):
            for j in np.unique(lowest[a:b, k]):
                frames = np.arange(a, b)[lowest[a:b, k] == j]
                p = pos[frames, j]
                p = p - (p @ info.parts.up)[:, None] * info.parts.up
                drifts.append(np.ptp(p, axis=0).max() / leg)
    assert max(drifts) < 0.01
    assert e_out["clip_floor_penetration"] <= 1e-6


def _hands_together_clip(n_frames: int = 90) -> Motion:
    """The Table I skeleton with both wrists held together in front of the belly, swaying."""
    walk = read_bvh(DATA / "table1_walk.bvh")
    sk = walk.skeleton
    base = Motion(sk, np.zeros((n_frames, sk.n_channels)), 1 / 60)
    t = np.arange(n_frames) / 60
    base.values[:, 1] = 1.0  # root height
    base.values[:, 3:6] = np.stack([4 * np.sin(2 * t), 6 * np.sin(1.3 * t), 3 * np.sin(t)], axis=1)  # root sway
    rot, pos = base.world()
    chest = pos[:, sk.index("Chest")]
    fwd = rot[:, 0] @ np.array([0, 0, 1.0])
    target = chest + 0.22 * fwd - np.array([0, 0.05, 0])
    for side, sign in (("Right", -1), ("Left", 1)):
        s, e, w = (sk.index(side + n) for n in ("Shoulder", "Elbow", "Wrist"))
        wrist_goal = target + sign * 0.01 * (rot[:, 0] @ np.array([1.0, 0, 0]))
        elbow, wrist = two_bone_ik(pos[:, s], pos[:, e] + 0.05 * fwd, pos[:, w], wrist_goal)
        pos[:, e], pos[:, w] = elbow, wrist
    local = fit_rotations(sk.parents, sk.offsets, pos, base.local_rotations())
    values = base.values.copy()
    for j in range(sk.n_joints):
        order = sk.rotation_order(j)
        cols = [c for n, c in sk.channel_columns(j).items() if n.endswith("rotation")]
        values[:, cols] = matrix_to_euler(local[:, j], order)
    return Motion(sk, values, 1 / 60)


@pytest.mark.parametrize("factor", [0.85, 1.2])
def test_hands_touching_still_touch(factor):
    m = _hands_together_clip()
    sk = m.skeleton
    lw, rw = sk.index("LeftWrist"), sk.index("RightWrist")
    src = m.positions()
    tau_src = 2 * (0.072 + 0.158 + 0.273 + 0.258)
    d_src = np.linalg.norm(src[:, lw] - src[:, rw], axis=1) / tau_src
    assert d_src.max() < 0.05  # the source's hands touch
    target = make_target(m, {"arms": factor})
    res = retarget(m, target)
    copy = retarget(m, target, options=RetargetOptions(method="copy"))
    tau_tgt = 2 * (0.072 + 0.158) + 2 * factor * (0.273 + 0.258)
    d_out = np.linalg.norm(_written(res).positions()[:, lw] - _written(res).positions()[:, rw], axis=1) / tau_tgt
    d_copy = np.linalg.norm(copy.motion.positions()[:, lw] - copy.motion.positions()[:, rw], axis=1) / tau_tgt
    assert np.abs(d_out - d_src).max() < 0.02  # still touching (normalized distance kept within 0.02)
    assert np.abs(d_out - d_src).mean() < 0.5 * np.abs(d_copy - d_src).mean()  # rotation copy breaks it


@pytest.mark.parametrize("scale", [{"spine": 1.6}, {"legs": 0.8}, {"arms": 1.2}])
def test_better_than_rotation_copy_on_a_real_walk(scale):
    m = read_bvh(shared("cmu_02_01_walk.bvh"))
    target = make_target(m, scale)
    res, copy = retarget(m, target), retarget(m, target, options=RetargetOptions(method="copy"))
    a, b = evaluate(m, _written(res), res), evaluate(m, _written(copy), copy)
    assert a["bone_error"].max() <= 1e-6
    assert np.median(a["distance_error"]) <= 0.8 * np.median(b["distance_error"])
    assert a["clip_foot_skating"] <= 0.8 * b["clip_foot_skating"]
    assert a["clip_contact_skating"] <= 0.5 * b["clip_contact_skating"]
    assert a["clip_contact_skating"] <= a["source_contact_skating"]
    assert a["worst_toe_catch_up"] <= 0.05
    assert a["clip_jitter"] <= 1.05 * b["clip_jitter"]
    assert a["clip_floor_penetration"] <= b["clip_floor_penetration"] + 1e-9


def test_each_part_can_be_switched_off():
    m = read_bvh(DATA / "table1_walk.bvh")
    target = make_target(m, {"legs": 1.3})
    plain = retarget(m, target, options=RetargetOptions(anchor=0, bone_weight=1, contact_weight=0, smooth=0,
                                                        foot_lock=False))
    full = retarget(m, target)
    e_plain, e_full = evaluate(m, plain.motion, plain), evaluate(m, full.motion, full)
    assert e_full["clip_foot_skating"] < 0.5 * e_plain["clip_foot_skating"]
    assert not np.allclose(plain.motion.values, full.motion.values)

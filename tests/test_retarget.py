"""The pipeline on real clips: identity, uniform scale, exact bones, both output modes."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared

from mocap_retarget.bvh import format_bvh, parse_bvh, read_bvh
from mocap_retarget.measures.metrics import bone_error
from mocap_retarget.measures.report import evaluate, make_report
from mocap_retarget.method.options import RetargetOptions
from mocap_retarget.method.pipeline import retarget
from mocap_retarget.rig.target import make_target

TABLE2 = [("spine", f) for f in (0.8, 0.9, 1.1, 1.2, 1.3, 1.4, 1.6)] + \
         [("legs", f) for f in (0.8, 0.85, 0.9, 1.1, 1.15, 1.2, 1.3)] + \
         [("arms", f) for f in (0.85, 0.9, 0.95, 1.05, 1.1, 1.15, 1.2)]


@pytest.fixture(scope="module")
def walk():
    m = read_bvh(shared("cmu_02_01_walk.bvh"))
    m.values = m.values[:120]
    return m


def _height(pos):
    return float(np.ptp(pos[0], axis=0).max())


@pytest.mark.parametrize("name", ["cmu_02_01_walk.bvh", "bandai_bow_old_001.bvh", "pymo_av_8walk_xyz.bvh"])
def test_identity_reproduces_source(name):
    m = read_bvh(shared(name))
    m.values = m.values[:150]
    res = retarget(m, make_target(m))
    src = m.positions()
    assert np.abs(res.motion.positions() - src).max() <= 1e-4 * _height(src)


@pytest.mark.parametrize("s", [0.7, 1.5])
def test_uniform_scale(walk, s):
    res = retarget(walk, make_target(walk, {"all": s}))
    src = walk.positions()
    out = res.motion.positions()
    assert np.abs(out - s * src).max() <= 1e-4 * s * _height(src)


@pytest.mark.parametrize("group, factor", TABLE2)
def test_bones_exact_in_rotations_mode(walk, group, factor):
    target = make_target(walk, {group: factor})
    res = retarget(walk, target)
    written = parse_bvh(format_bvh(res.motion))  # as the file holds it
    lengths = np.where(res.analysis.bones, np.linalg.norm(target.offsets, axis=1), 0.0)
    err = bone_error(written.positions(), walk.skeleton.parents, lengths, res.analysis.bones)
    assert err.max() <= 1e-6
    assert res.converged.all()


def test_method_beats_rotation_copy_on_distances(walk):
    target = make_target(walk, {"legs": 1.3})
    res = retarget(walk, target)
    copy = retarget(walk, target, options=RetargetOptions(method="copy"))
    d_res = np.median(evaluate(walk, res.motion, res)["distance_error"])
    d_copy = np.median(evaluate(walk, copy.motion, copy)["distance_error"])
    assert d_res < 0.9 * d_copy


def test_mode_of_the_options_is_kept(walk):
    # ``mode`` overrides the options only when given
    target = make_target(walk, {"arms": 1.2})
    res = retarget(walk, target, options=RetargetOptions(mode="positions"))
    assert all(c[:3] == ("Xposition", "Yposition", "Zposition") for c in res.motion.skeleton.channels)
    res = retarget(walk, target, mode="rotations", options=RetargetOptions(mode="positions"))
    assert res.motion.skeleton.channels == walk.skeleton.channels


def test_positions_mode_writes_the_solution(walk):
    target = make_target(walk, {"arms": 1.2})
    res = retarget(walk, target, mode="positions")
    sk = res.motion.skeleton
    assert all(c[:3] == ("Xposition", "Yposition", "Zposition") for c in sk.channels)
    rot = retarget(walk, target, mode="rotations")
    # the fitted rotations are those of rotations mode; positions mode only adds translations
    out = res.motion.positions()
    assert np.isfinite(out).all()
    m = evaluate(walk, res.motion, res)
    assert m["distance_error"].max() < evaluate(walk, rot.motion, rot)["distance_error"].max()
    assert m["bone_error"].max() > 1e-4  # solved positions do not keep bone lengths exactly


def test_report_has_no_nan_and_every_key(walk):
    target = make_target(walk, {"spine": 1.6})
    res = retarget(walk, target)
    rep = make_report(walk, res.motion, res, command=["x"])
    for key in ("stress", "bone_error", "distance_error", "iterations"):
        assert len(rep["per_frame"][key]) == walk.n_frames
        assert all(np.isfinite(rep["per_frame"][key]))
        assert set(rep["summary"][key]) == {"median", "mean", "max"}
    assert rep["summary"]["solve_seconds"] > 0
    # the toe-contact measures beside the planted-feet one (issue #13)
    for key in ("foot_skating", "contact_skating", "toe_catch_up"):
        assert len(rep["per_frame"][key]) == walk.n_frames and all(np.isfinite(rep["per_frame"][key]))
    summary = rep["summary"]
    assert summary["contact_skating"]["clip"] >= 0 and summary["contact_skating"]["source"] > 0
    assert 0 < summary["contact_fraction"] < 1
    worst = summary["toe_catch_up"]["worst_frame"]
    assert 0 <= worst < walk.n_frames
    assert rep["per_frame"]["toe_catch_up"][worst] == summary["toe_catch_up"]["max"]


def test_cap_is_flagged(walk):
    target = make_target(walk, {"legs": 1.3})
    res = retarget(walk, target, options=RetargetOptions(max_iter=2, tol=1e-12))
    assert not res.converged.all()


def test_retarget_and_write_leave_no_reference_cycles(tmp_path):
    """Nothing of a conversion waits for the garbage collector: a batch worker converting clip
    after clip frees each one's arrays (hundreds of MB on long clips) as soon as it is done.
    (A recursive closure in the foot lock once kept the output rotations alive.)"""
    import gc

    from mocap_retarget.bvh import write_bvh

    m = read_bvh(shared("cmu_02_01_walk.bvh"))
    target = make_target(m, scales={"legs": 1.3})
    write_bvh(retarget(m, target).motion, tmp_path / "warm.bvh")
    gc.collect()
    was_enabled = gc.isenabled()
    gc.disable()
    gc.set_debug(gc.DEBUG_SAVEALL)
    try:
        res = retarget(m, target)
        write_bvh(res.motion, tmp_path / "out.bvh")
        assert res.motion.n_frames == m.n_frames
        del res
        gc.collect()
        ours = [o for o in gc.garbage
                if (getattr(o, "__module__", None) or type(o).__module__ or "").startswith("mocap_retarget")]
        assert not ours, [getattr(o, "__qualname__", type(o).__name__) for o in ours]
    finally:
        gc.set_debug(0)
        gc.garbage.clear()
        if was_enabled:
            gc.enable()


def test_result_does_not_depend_on_where_a_static_root_is():
    """Bandai's static joint_Root (at the origin, above the moving Hips) shares no pair with the
    body and is left out of the solve: moving the clip away from it changes no joint angle. It
    used to stay in, and its distance from the body loosened the relative stopping test (up to
    1.8 degrees of difference for a 300-unit move)."""
    from mocap_retarget.core.motion import Motion

    m = read_bvh(shared("bandai_bow_old_001.bvh"))
    sk = m.skeleton
    moved = m.values.copy()
    moved[:, sk.channel_columns(sk.index("Hips"))["Xposition"]] += 300.0
    target = make_target(m, {"legs": 1.3})
    a = retarget(m, target)
    b = retarget(Motion(sk, moved, m.frame_time), target)
    rot = [c for j in range(sk.n_joints) for n, c in sk.channel_columns(j).items() if n.endswith("rotation")]
    assert np.abs(a.motion.values[:, rot] - b.motion.values[:, rot]).max() < 0.01
    # the stopping test as tight in both (counts equal here; rounding may move one by a step)
    assert abs(int(a.iterations.sum()) - int(b.iterations.sum())) <= 0.01 * a.iterations.sum()

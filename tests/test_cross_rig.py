"""The distance method onto another character's rig (issue #12): ``retarget --target RIG`` where
RIG has other joint names, counts, tree, rest pose or up axis."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import Cache, ROOT, bvhio_positions, shared
from mocap_retarget import RetargetOptions, make_target, parse_bvh, read_bvh, retarget
from mocap_retarget.bvh import format_bvh
from mocap_retarget.rig.parts import axis_vector
from mocap_retarget.core.motion import Motion
from mocap_retarget.core.skeleton import Skeleton
from mocap_retarget.measures.report import evaluate
from mocap_retarget.rig.analysis import analyse
from mocap_retarget.rig.alignment import rig_copy
from mocap_retarget.rig.sides import RigTarget

WALKS = ["cmu_02_01_walk.bvh", "pymo_av_8walk_xyz.bvh", "bvhtoolbox_walk01_exp3.bvh"]
RIGS = ["bandai_bow_old_001.bvh", "xsens_style_test2_yxz.bvh", "pybvh_test3_60j_mixed_orders.bvh",
        "bvhio_biovision_example.bvh"]


def _cut(m: Motion, n: int) -> Motion:
    return m if m.n_frames <= n else Motion(m.skeleton, m.values[:n], m.frame_time)


def _height(pos: np.ndarray) -> float:
    return float(np.ptp(pos[0], axis=0).max())


@pytest.fixture(scope="module")
def clips():
    return Cache(lambda name: _cut(read_bvh(shared(name)), 400))


@pytest.fixture(scope="module")
def runs(clips):
    """(source, rig) -> the method's and rotation copy's outputs as written, and their measures."""

    def run(pair):
        src, rig = clips[pair[0]], read_bvh(shared(pair[1]))
        info = analyse(src)
        target = make_target(src, target=rig, analysis=info)
        out = {}
        for method in ("distance", "copy"):
            res = retarget(src, target, analysis=info, options=RetargetOptions(method=method))
            written = parse_bvh(format_bvh(res.motion), check_with_bvhio=False)
            out[method] = (res, written, evaluate(src, written, res))
        return out

    return Cache(run)


def _renamed(sk: Skeleton, scale: float = 1.0) -> Skeleton:
    return Skeleton([f"mixamorig:{n}" for n in sk.names], sk.parents, scale * sk.offsets, sk.channels,
                    {k: scale * v for k, v in sk.end_sites.items()})


# ------------------------------------------------------------------------------ identity
@pytest.mark.parametrize("scale", [1.0, 2.0])
def test_the_source_renamed_gives_the_clip_back(scale):
    """A rig that is the source's skeleton renamed (mixamorig:...), or renamed and twice as big:
    the clip back (times 2), to rounding."""
    src = read_bvh(shared("cmu_12_01_walk.bvh"))
    rig = Motion(_renamed(src.skeleton, scale), np.zeros((0, src.skeleton.n_channels)), src.frame_time)
    target = make_target(src, target=rig)
    assert isinstance(target, RigTarget) and len(target.joint_map.pairs) == src.skeleton.n_joints
    res = retarget(src, target)
    pos, want = res.motion.positions(), scale * src.positions()
    assert np.abs(pos - want).max() <= 1e-9 * _height(want)


# ------------------------------------------------------------------------------ what is written
@pytest.mark.parametrize("rig_name", RIGS)
def test_output_has_the_rigs_hierarchy_bones_and_the_sources_frames(rig_name, runs, clips):
    src, rig = clips["cmu_02_01_walk.bvh"], read_bvh(shared(rig_name))
    res, written, m = runs[("cmu_02_01_walk.bvh", rig_name)]["distance"]
    sk, rsk = written.skeleton, rig.skeleton
    assert sk.names == rsk.names and np.array_equal(sk.parents, rsk.parents)
    assert sk.channels == rsk.channels  # in the rig's order, its rotation orders
    np.testing.assert_allclose(sk.offsets, rsk.offsets, rtol=0, atol=1e-6 * np.abs(rsk.offsets).max())
    assert sorted(sk.end_sites) == sorted(rsk.end_sites)
    assert written.n_frames == src.n_frames and written.frame_time == src.frame_time
    assert m["bone_error"].max() < 1e-6  # the rig's bone lengths, exactly (to the written precision)


def test_the_output_is_in_the_rigs_up_axis(runs):
    """The 60-joint file is Z-up in motion (its rest stands Y-up): a Y-up walk on it is Z-up."""
    res, written, _ = runs[("cmu_02_01_walk.bvh", "pybvh_test3_60j_mixed_orders.bvh")]["distance"]
    assert np.allclose(analyse(written).parts.up, [0, 0, 1])
    assert np.allclose(res.side.G @ [0, 1, 0], [0, 0, 1]) and np.allclose(res.side.G @ [0, 0, 1], [0, -1, 0])


def test_target_up_overrides_the_rigs(clips):
    """A rig file without frames standing Y-up at rest, told it is Z-up: the clip comes out Z-up."""
    src = clips["pymo_av_8walk_xyz.bvh"]
    cmu = read_bvh(shared("cmu_02_01_walk.bvh"))
    rig = Motion(cmu.skeleton, np.zeros((0, cmu.skeleton.n_channels)), cmu.frame_time)
    plain = retarget(src, make_target(src, target=rig))
    turned = retarget(src, make_target(src, target=rig, target_up="z"))
    assert np.allclose(analyse(plain.motion).parts.up, [0, 1, 0])
    assert np.allclose(analyse(turned.motion).parts.up, [0, 0, 1])
    assert np.allclose(turned.side.G, [[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    assert np.allclose(axis_vector("z"), turned.side.info.parts.up)


@pytest.mark.parametrize("frames", [0, 1])
def test_a_rig_of_0_or_1_frames_gives_what_its_whole_clip_gives(frames, clips):
    """Only the rig's hierarchy and rest pose are used (its frames tell its up axis and help find
    its sides): a CMU rig with 1 frame gives what its whole clip gives; with none, the joint map
    comes from its rest pose alone, which may pair a finger the clip's poses leave unpaired, and
    the rest of the body is the same."""
    src = clips["pymo_av_8walk_xyz.bvh"]
    cmu = read_bvh(shared("cmu_12_01_walk.bvh"))
    whole = retarget(src, make_target(src, target=cmu))
    part = retarget(src, make_target(src, target=Motion(cmu.skeleton, cmu.values[:frames], cmu.frame_time)))
    sk = cmu.skeleton
    hands = {sk.names[c] for w in ("LeftHand", "RightHand") for c in sk.subtree(sk.index(w))[1:]}
    body = {k: v for k, v in whole.side.joint_map.pairs.items() if v not in hands}
    assert {k: v for k, v in part.side.joint_map.pairs.items() if v not in hands} == body
    if frames:
        assert part.side.joint_map.pairs == whole.side.joint_map.pairs
    keep = [j for j in range(sk.n_joints) if sk.names[j] not in hands]
    p, q = part.motion.positions()[:, keep], whole.motion.positions()[:, keep]
    # with one more pair (a thumb) the problem is another, solved to the same tolerance: 2.5e-5
    # of the height apart here; with the same pairs, the same solution
    assert np.abs(p - q).max() <= (1e-6 if part.side.joint_map.pairs == whole.side.joint_map.pairs else 1e-4) * _height(q)


# ------------------------------------------------------------------------------ better than the copy
@pytest.mark.parametrize("walk", WALKS)
@pytest.mark.parametrize("rig_name", RIGS + WALKS)
def test_better_than_rotation_copy_across_rigs(walk, rig_name, runs):
    """On real walks onto other rigs, measured as written over the joints the two share, the issue's
    bars: distance error at most 0.9x rotation copy's, planted-foot skating at most 0.8x copy's,
    jitter at most 1.1x copy's; and contact skating at most half of copy's (and never above the
    source's own), the toe never racing the source's."""
    if walk == rig_name:
        pytest.skip("the same file")
    a = runs[(walk, rig_name)]["distance"][2]
    b = runs[(walk, rig_name)]["copy"][2]
    assert a["bone_error"].max() < 1e-6
    assert np.median(a["distance_error"]) <= 0.9 * np.median(b["distance_error"])
    assert a["clip_foot_skating"] <= 0.8 * b["clip_foot_skating"]
    assert a["clip_contact_skating"] <= 0.5 * b["clip_contact_skating"]
    assert a["clip_contact_skating"] <= a["source_contact_skating"]
    assert a["clip_jitter"] <= 1.1 * b["clip_jitter"]
    assert a["worst_toe_catch_up"] <= 0.2


def test_a_pair_the_rig_holds_rigid_is_measured_against_the_rigs_own_distance(runs, clips):
    """PyMO's two collars start at one point of its spine; bvh-toolbox's leave its chest 11 cm
    apart, rigidly. Against ratio x the source's distance (0) that pair's error is the same in
    every output the rig can hold (the method's and rotation copy's alike): the distance error
    measures it against the rig's own distance, the target the solve is given, and finds 0 there;
    the pairs a posture changes are measured as before."""
    from mocap_retarget.measures.metrics import pair_metrics

    src = clips["pymo_av_8walk_xyz.bvh"]
    res, written, m = runs[("pymo_av_8walk_xyz.bvh", "bvhtoolbox_walk01_exp3.bvh")]["distance"]
    copy_written = runs[("pymo_av_8walk_xyz.bvh", "bvhtoolbox_walk01_exp3.bvh")]["copy"][1]
    pr = res.problem
    names = [written.skeleton.names[j] for j in pr.target_joints[pr.points.point_joint]]
    u, v = names.index("LeftShoulder"), names.index("RightShoulder")
    assert pr.pi[u, v] > 0 and pr.fixed[u, v] == pytest.approx(2 * 5.72, abs=0.01)
    S = pr.source_points(src.positions())
    assert np.abs(S[:, u] - S[:, v]).max() < 1e-9  # the source's collars: one point
    for out in (written, copy_written):
        P = pr.target_points(out.positions())
        assert np.linalg.norm(P[:, u] - P[:, v], axis=-1) == pytest.approx(pr.fixed[u, v], rel=1e-6)
    # the measure with the rigid pairs at the rig's distance equals the literal one with those
    # pairs' error taken out of its numerator (their delta^2 stays in its denominator)
    P, fixed = pr.target_points(written.positions()), pr.fixed
    held = np.isfinite(fixed) & (pr.pi > 0)
    assert held[u, v]
    iu = np.triu_indices(pr.n_points, 1)
    d_out = np.linalg.norm(P[:, iu[0]] - P[:, iu[1]], axis=-1)
    d_src = np.linalg.norm(S[:, iu[0]] - S[:, iu[1]], axis=-1)
    w, rigid = pr.pi[iu], held[iu]
    # the pairs that follow the source: ratio x its distance, the statures' ratio where it holds
    # them in touch (method.problem.Touches: the target the solve is given there)
    follow = pr.touches.target_ratio(pr.ratio[iu], d_src, pr.touches.pairs[iu], pr.touches.scale[iu]) * d_src
    delta = np.where(rigid, fixed[iu], follow)
    num = (w * (~rigid) * (d_out - follow) ** 2).sum(axis=1)
    assert np.allclose(np.sqrt(num / (w * delta ** 2).sum(axis=1)), m["distance_error"], rtol=1e-6, atol=1e-12)
    literal = pair_metrics(P, S, pr.ratio, pr.pi)["distance_error"]
    assert np.all(literal > m["distance_error"])


@pytest.mark.parametrize("rig_name", ["bandai_bow_old_001.bvh", "xsens_style_test2_yxz.bvh", "cmu_02_01_walk.bvh"])
def test_a_source_without_toes_keeps_the_rigs_whole_foot_still(rig_name, runs, clips):
    """A walk whose feet are the ankles alone (RightFoot/LeftFoot end in End Sites) onto a rig
    with toes: while the source's ankle is in contact, the rig's ankle and its toe both stand
    still (the foot is flat, not rolling about a held toe). Over the source's ankle contacts each
    moves at most half as fast as rotation copy's, and the planted-foot measure (the rig's ankle)
    is at most 0.8x copy's (before: the toe held, the ankle rolling, 1.34x copy's onto Bandai's)."""
    from mocap_retarget.rig.parts import foot_joints, leg_length, toe_joints
    from mocap_retarget.measures import metrics as mt

    walk = "bvhtoolbox_walk01_exp3.bvh"
    src = clips[walk]
    info = analyse(src)
    feet = foot_joints(src.skeleton, info.parts)
    assert all(len(f) == 1 for f in feet)  # the ankle alone
    leg_src = leg_length(src.skeleton, info.parts, info.offsets, info.bones)
    src_pos = src.positions()
    speeds = {}
    for method in ("distance", "copy"):
        res, written, m = runs[(walk, rig_name)][method]
        side = res.side
        legs = side.leg_pairs()
        rig_feet = foot_joints(side.skeleton, side.info.parts)
        toes = toe_joints([rig_feet[kk] for _, kk in legs])
        ankles = [side.foot_joint_map(feet)[feet[k][0]] for k, _ in legs]
        assert all(a != t for a, t in zip(ankles, toes))  # the rig has toes
        contacts = mt.toe_contacts(src_pos, [feet[k][0] for k, _ in legs], info.parts.up, leg_src, src.frame_time)
        assert contacts.sum() > 20
        pos, up = written.positions(), side.info.parts.up
        leg = leg_length(side.skeleton, side.info.parts, side.skeleton.offsets, side.info.bones)
        speeds[method] = {name: mt.contact_skating(pos, contacts, joints, up, leg, src.frame_time)[1]
                          for name, joints in (("ankle", ankles), ("toe", toes))}
        speeds[method]["planted"] = m["clip_foot_skating"]
    a, b = speeds["distance"], speeds["copy"]
    assert a["ankle"] <= 0.5 * b["ankle"] and a["toe"] <= 0.5 * b["toe"], speeds
    assert a["planted"] <= 0.8 * b["planted"], speeds
    assert runs[(walk, rig_name)]["distance"][2]["worst_toe_catch_up"] <= 0.05


def test_copy_through_the_map_is_the_rest_aligned_copy(runs, clips):
    """``--method copy`` onto a rig is :func:`~mocap_retarget.method.rig.rig_copy`: the baseline."""
    res = runs[("cmu_02_01_walk.bvh", "bandai_bow_old_001.bvh")]["copy"][0]
    rc = rig_copy(clips["cmu_02_01_walk.bvh"], read_bvh(shared("bandai_bow_old_001.bvh")))
    assert np.array_equal(res.motion.values, rc.motion.values)


# ------------------------------------------------------------------------------ the command line
def _cli(*args):
    return subprocess.run([sys.executable, "-m", "mocap_retarget", *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT, timeout=300)


def test_command_line_onto_another_rig_read_by_bvhio(tmp_path):
    src, rig = shared("cmu_02_01_walk.bvh"), shared("xsens_style_test2_yxz.bvh")
    out, rep = tmp_path / "out.bvh", tmp_path / "out.json"
    r = _cli("retarget", src, "--target", rig, "-o", out, "--report", rep)
    assert r.returncode == 0, r.stderr
    report = json.loads(rep.read_text())
    assert report["joint_map"]["pairs"]["LeftArm"] == "LeftShoulder"  # Xsens' "shoulder" is the upper arm
    assert "baseline" in report and report["summary"]["bone_error"]["max"] < 1e-6
    written = read_bvh(out)
    names, pos = bvhio_positions(out, frames=[0, 100, 300])
    ours = written.positions()[[0, 100, 300]][:, [written.skeleton.index(n) for n in names]]
    assert np.abs(ours - pos).max() <= 1e-4 * _height(ours)  # a real client reads what we mean


def test_user_map_overrides_the_automatic_one(tmp_path):
    """A map that leaves a pair out: the report says so, and that rig joint is placed by the fit."""
    src, rig = shared("cmu_02_01_walk.bvh"), shared("bvhio_biovision_example.bvh")
    auto = json.loads(_cli("map", src, rig, "--json").stdout)
    assert auto["pairs"]["LeftForeArm"] == "LeftLowArm"
    mapfile = tmp_path / "map.json"
    mapfile.write_text(json.dumps({"pairs": {}, "unmatched_source": ["LeftForeArm"]}))
    out, rep = tmp_path / "out.bvh", tmp_path / "out.json"
    r = _cli("retarget", src, "--target", rig, "--map", mapfile, "-o", out, "--report", rep, "--quiet")
    assert r.returncode == 0, r.stderr
    jm = json.loads(rep.read_text())["joint_map"]
    assert "LeftForeArm" not in jm["pairs"] and "LeftForeArm" in jm["unmatched_source"]
    assert "LeftLowArm" in jm["unmatched_target"]
    assert json.loads(rep.read_text())["summary"]["bone_error"]["max"] < 1e-6


def test_batch_onto_a_rig_with_a_map(tmp_path):
    """``batch --target RIG --map MAP``: every output on the rig; a rerun skips them; a changed map
    converts them again."""
    db, out = tmp_path / "db", tmp_path / "out"
    (db / "a").mkdir(parents=True)
    for name, dst in (("cmu_02_01_walk.bvh", db / "walk.bvh"), ("pymo_av_8walk_xyz.bvh", db / "a" / "pymo.bvh")):
        m = _cut(read_bvh(shared(name)), 60)
        dst.write_text(format_bvh(m))
    rig = shared("xsens_style_test2_yxz.bvh")
    mapfile = tmp_path / "map.json"
    mapfile.write_text(json.dumps({"pairs": {}}))
    args = ["batch", db, out, "--target", rig, "--map", mapfile, "--workers", "1", "--quiet"]
    r = _cli(*args)
    assert r.returncode == 0, r.stderr
    names = read_bvh(rig).skeleton.names
    outputs = sorted(out.rglob("*.bvh"))
    assert [p.relative_to(out).as_posix() for p in outputs] == ["a/pymo.bvh", "walk.bvh"]
    assert all(read_bvh(p).skeleton.names == names for p in outputs)
    stamps = [p.stat().st_mtime_ns for p in outputs]
    assert _cli(*args).returncode == 0
    assert [p.stat().st_mtime_ns for p in outputs] == stamps  # up to date: skipped
    mapfile.write_text(json.dumps({"pairs": {}, "unmatched_source": ["LeftForeArm"]}))
    assert _cli(*args).returncode == 0
    assert all(a != p.stat().st_mtime_ns for a, p in zip(stamps, outputs))  # the map changed: converted again


def test_a_plain_skeleton_of_another_rig_is_taken_as_a_rig(runs, clips):
    """``retarget(src, result.target)`` (the rig's Skeleton, as a previous run returns it) maps the
    joints as ``make_target(src, target=skeleton)`` does, instead of failing on the other joint count."""
    pair = ("cmu_02_01_walk.bvh", "xsens_style_test2_yxz.bvh")
    src, first = clips[pair[0]], runs[pair]["distance"][0]
    assert first.target.n_joints != src.skeleton.n_joints
    again = retarget(src, first.target, analysis=first.analysis)
    made = retarget(src, make_target(src, target=first.target, analysis=first.analysis), analysis=first.analysis)
    assert again.target.names == first.target.names
    assert np.array_equal(again.motion.values, made.motion.values)


# ------------------------------------------------------------------------------ the checks, distance method
@pytest.mark.parametrize("name", ["cmu_02_01_walk.bvh", "cmu_12_01_walk.bvh", "xsens_style_test2_yxz.bvh",
                                  "pybvh_test3_60j_mixed_orders.bvh", "bvhtoolbox_walk01_exp3.bvh",
                                  "pymo_av_8walk_xyz.bvh", "bvhio_biovision_example.bvh",
                                  "bandai_bow_old_001.bvh"])
@pytest.mark.parametrize("seed", [0, 1])
def test_distance_method_through_a_re_expressed_rig_gives_the_source(name, seed):
    """The issue's first check for the distance method (rotation copy: tests/test_rig.py): every
    matched joint where the source's is (the issue's bound: 1e-3 of the height; measured 7e-10 at
    worst) and turned as the source's once the rest swing is accounted for (bound 2 degrees)."""
    import rig_support as rs
    from test_rig import _angle

    src = _cut(read_bvh(shared(name)), 200)
    rig, names, kept, turn = rs.re_expressed(src, seed)
    res = retarget(src, make_target(src, target=rig))
    G = res.side.G
    S, (w_src, _) = src.positions() @ G.T, src.world()
    P, (w_out, _) = res.motion.positions(), res.motion.world()
    h = float(np.ptp(src.skeleton.rest_positions(src.realised_offsets()), axis=0).max())
    checked = 0
    for i, n in enumerate(names):
        if n is None:
            continue
        k = src.skeleton.index(n)
        assert np.abs(P[:, i] - S[:, k]).max() < 1e-6 * h, n
        T = turn[kept.index(n)]
        assert _angle(np.swapaxes(w_out[:, i], -1, -2) @ G @ w_src[:, k] @ T.T).max() < 0.01, n
        checked += 1
    assert checked >= 15


@pytest.mark.parametrize("there, back", [("cmu_02_01_walk.bvh", "bandai_bow_old_001.bvh"),
                                         ("pymo_av_8walk_xyz.bvh", "bvhio_biovision_example.bvh"),
                                         ("cmu_02_01_walk.bvh", "pybvh_test3_60j_mixed_orders.bvh"),
                                         ("bandai_bow_old_001.bvh", "xsens_style_test2_yxz.bvh"),
                                         ("cmu_12_01_walk.bvh", "pymo_av_8walk_xyz.bvh"),
                                         ("bvhtoolbox_walk01_exp3.bvh", "cmu_02_01_walk.bvh")])
def test_distance_method_there_and_back_comes_home(there, back):
    """The issue's round trip, distance method both ways: the posture (joints paired both ways,
    relative to the pelvis) within 3% of the height on average (measured 0.34-2.5%), the pelvis
    within 10% of the length of the path it travels (measured 1.8-9.1%)."""
    import rig_support as rs

    src = _cut(read_bvh(shared(there)), 200)
    first = retarget(src, make_target(src, target=read_bvh(shared(back))))
    home = retarget(first.motion, make_target(first.motion, target=src))
    posture, path, n_both = rs.round_trip(src, first, home)
    assert n_both >= 15
    assert posture < 0.03
    assert path < 0.10


@pytest.mark.parametrize("name", ["cmu_02_01_walk.bvh", "cmu_12_01_walk.bvh", "xsens_style_test2_yxz.bvh",
                                  "pymo_av_8walk_xyz.bvh", "bvhtoolbox_walk01_exp3.bvh",
                                  "pybvh_test3_60j_mixed_orders.bvh", "bvhio_biovision_example.bvh",
                                  "bandai_bow_old_001.bvh"])
def test_distance_method_on_the_rescaled_re_expressed_rig_is_what_scale_gives(name):
    """The issue's second check for the distance method (rotation copy: tests/test_rig.py): the
    re-expressed rig (renamed, bones swung at rest by up to 40 degrees, no fingers) with legs x1.25
    and arms x0.85 gives what ``--scale legs=1.25 --scale arms=0.85`` gives, within 2% of the height
    on average (measured 3.7e-10 to 3.6e-5 of it): a rig whose bones are the source's times a few
    factors keeps the same-tree method's path ratios, and the solve keeps the fingers it lacks (the
    60-joint file's 36 of 60 joints: without them 8.2% of the height)."""
    import rig_support as rs

    src = _cut(read_bvh(shared(name)), 200)
    target = make_target(src, scales={"legs": 1.25, "arms": 0.85})
    rig, kept = rs.rescaled_re_expressed(src, target)
    same = retarget(src, target).motion.positions()
    res = retarget(src, make_target(src, target=rig))
    want = same[:, [src.skeleton.index(n) for n in kept]] @ res.side.G.T
    h = float(np.ptp(src.skeleton.rest_positions(src.realised_offsets()), axis=0).max())
    assert np.linalg.norm(res.motion.positions() - want, axis=-1).mean() < 0.02 * h


def test_the_solve_keeps_the_fingers_a_rescaled_copy_lacks_and_no_other_rig_gets_them():
    """The source's joints a rescaled re-expressed rig lacks below a shared joint are points of the
    solve only (:meth:`OtherRig.solve_problem`): the 60-joint file's 36 finger joints, on the bones
    of the hand they hang from scaled as it is; the problem the metrics read and the output keep the
    rig's joints. A real rig (CMU onto PyMO's) poses its shared joints alone."""
    import rig_support as rs

    src = _cut(read_bvh(shared("pybvh_test3_60j_mixed_orders.bvh")), 60)
    target = make_target(src, scales={"legs": 1.25, "arms": 0.85})
    rig, kept = rs.rescaled_re_expressed(src, target)
    res = retarget(src, make_target(src, target=rig))
    side, J = res.side, rig.skeleton.n_joints
    plain, solve = side.problem(), side.solve_problem()
    assert plain.rescaled and plain.target_joints.max() < J
    leaves = solve.source_joints[solve.target_joints >= J]
    names = src.skeleton.names
    assert len(leaves) == src.skeleton.n_joints - J == 36
    assert not set(names[j] for j in leaves) & set(kept)
    assert all("Hand" in names[j] or "Thumb" in names[j] or "Index" in names[j] or "Middle" in names[j]
               or "Ring" in names[j] or "Pinky" in names[j] for j in leaves), [names[j] for j in leaves]
    # the leaves' rig bones are the source's times the arm's factor (the hand's bone, arms x0.85)
    assert np.allclose(side._leaves.factor, 0.85)
    assert res.motion.skeleton.n_joints == J and res.motion.values.shape[1] == rig.skeleton.n_channels
    assert res.problem is plain

    cmu = _cut(read_bvh(shared("cmu_12_01_walk.bvh")), 60)
    other = retarget(cmu, make_target(cmu, target=read_bvh(shared("pymo_av_8walk_xyz.bvh")))).side
    assert not other.problem().rescaled and other.solve_problem() is other.problem()


def test_the_readme_figure_of_a_cmu_walk_on_a_bandai_rig_and_back(tmp_path):
    """``scripts/rig_figure.py`` (README's figure): it draws the trip and writes its measures; the
    way back meets the issue's round-trip bars (measured 1.59% of the height, 4.6% of the path)."""
    import re

    shared("bandai_bow_old_001.bvh")  # skips, with the reason, where the CC BY-NC file is absent
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "rig_figure.py"), "--out", str(tmp_path)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    png = (tmp_path / "rig_cmu_bandai.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    md = (tmp_path / "rig_cmu_bandai.md").read_text()
    ratio = float(re.search(r"distance error over the shared joints \(median\) \| [\d.]+ \| [\d.]+ \| ([\d.]+)", md)[1])
    posture, path = map(float, re.search(r"relative to the pelvis\) ([\d.]+)% of the height.*pelvis ([\d.]+)%", md)
                        .groups())
    assert ratio < 0.9 and posture < 3.0 and path < 10.0, (ratio, posture, path)

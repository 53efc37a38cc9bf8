"""Rotation copy onto another character's rig through a joint map (issue #12, ``--method copy``).

What is checked, on the shared files and on rigs made from them (tests/rig_support.py):

* a rig that is the source with other joint names gives the channel values of the same-tree
  rotation copy (retarget.rotation_copy) to 1e-9 where the source's curves are continuous, and
  its world positions everywhere; other rotation orders and child orders give the same positions;
* a rig that is the source turned to Z-up gives G x the source's positions (End Sites too);
* an A-pose rig (arms' offsets turned down 45 degrees) gives the source's world positions of
  every joint and End Site (the twist is carried: fingers, thumbs);
* a floor root, twist leaves, eyes, a split spine bone keep the shared joints' positions or bone
  directions; the output's skeleton is the rig's, bone lengths the rig's;
* CMU -> Bandai -> CMU and other round trips give the bones back;
* outputs written to files are read back by bvhio (and Blender, marked ``blender``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import rig_support as rs
from blender_support import blender, blender_positions, requires_blender
from conftest import Cache, bvhio_positions, shared

from mocap_retarget.bvh import format_bvh, parse_bvh, read_bvh, write_bvh
from mocap_retarget.core.kinematics import (
    axis_matrices,
    euler_to_matrix,
    matrix_to_euler,
)
from mocap_retarget.core.motion import Motion
from mocap_retarget.core.skeleton import Skeleton
from mocap_retarget.rig.body import find_body
from mocap_retarget.method.pipeline import rotation_copy as same_tree_copy
from mocap_retarget.rig.alignment import continuous_euler, up_axis
from mocap_retarget.rig.alignment import rig_copy as rotation_copy
from mocap_retarget.rig.target import make_target

HUMANOIDS = ["bandai_bow_old_001.bvh", "bvhio_biovision_example.bvh", "bvhtoolbox_walk01_exp3.bvh",
             "cmu_01_01_jumps_long.bvh", "cmu_02_01_walk.bvh", "cmu_12_01_walk.bvh",
             "pybvh_test3_60j_mixed_orders.bvh", "pymo_av_8walk_xyz.bvh", "xsens_style_test2_yxz.bvh"]
#: sources whose own angle curves never jump (no wrap at +-180, no branch flip): their values come back
CONTINUOUS = ["bvhtoolbox_walk01_exp3.bvh", "cmu_02_01_walk.bvh", "pybvh_test3_60j_mixed_orders.bvh",
              "xsens_style_test2_yxz.bvh"]
TOL = 1e-9  # of the skeleton height


def _clip(name: str, n: int | None = 400) -> Motion:
    m = read_bvh(shared(name))
    return m if n is None or m.n_frames <= n else Motion(m.skeleton, m.values[:n], m.frame_time)


def _height(m: Motion) -> float:
    return float(np.ptp(m.skeleton.rest_positions(m.realised_offsets()), axis=0).max())


def _sites(m: Motion) -> np.ndarray:
    """End Site world positions, (F, E, 3), in joint order."""
    e = m.end_site_positions()
    return np.stack([e[j] for j in sorted(e)], axis=1) if e else np.zeros((m.n_frames, 0, 3))


def _rig_motion(sk: Skeleton, like: Motion) -> Motion:
    """A rig with one frame: the source's first frame (offsets as the source realises them)."""
    return Motion(sk, like.values[:1], like.frame_time)


def _as_rig(sk: Skeleton, src: Motion) -> Skeleton:
    """``sk`` with the source's realised offsets (for rigs written without motion)."""
    return Skeleton(list(sk.names), sk.parents, src.realised_offsets(), sk.channels, sk.end_sites)


# ------------------------------------------------------------------------------ Euler angles
def _rotation_path(n: int = 400, seed: int = 1) -> np.ndarray:
    """A smooth path of rotations whose ZXY middle angle goes past 90 degrees and back."""
    t = np.linspace(0, 1, n)
    a = 300 * t - 40
    b = 30 + 80 * np.sin(np.pi * t) + 5 * np.sin(9 * t)  # up to ~112 degrees
    c = 150 * np.cos(3 * t)
    return euler_to_matrix(np.stack([a, b, c], -1), "ZXY")


def test_continuous_euler_is_the_frame_by_frame_nearest():
    R = _rotation_path()
    got = continuous_euler(R, "ZXY")
    ref = [matrix_to_euler(R[0], "ZXY")]
    for r in R[1:]:
        ref.append(matrix_to_euler(r, "ZXY", near_deg=ref[-1]))
    np.testing.assert_allclose(got, np.array(ref), atol=1e-9)
    np.testing.assert_allclose(euler_to_matrix(got, "ZXY"), R, atol=1e-12)
    assert np.abs(np.diff(got, axis=0)).max() < 10  # steps of a few degrees, no 180/360 jumps
    assert got[:, 1].max() > 100  # the middle angle went past 90 (the other branch), continuously


def test_continuous_euler_is_one_function():
    """The rig's Euler angles and the core's are one implementation (it was written twice)."""
    from mocap_retarget.core import kinematics
    assert continuous_euler is kinematics.continuous_euler


def test_continuous_euler_starts_near_the_reference():
    R = _rotation_path(50)
    got = continuous_euler(R, "ZXY", reference=np.array([320.0, 150.0, 510.0]))
    np.testing.assert_allclose(euler_to_matrix(got, "ZXY"), R, atol=1e-12)
    assert abs(got[0, 0] - 320) < 180 and abs(got[0, 2] - 510) < 180


def test_the_compiled_continuous_euler_takes_numpys_steps(monkeypatch):
    """The compiled tail of :func:`continuous_euler` (branch parity, unwrap, shift of frame 0) on
    paths that switch branch, turn many times round, pass through gimbal lock and sit on
    +-180 degrees: numpy's angles, to rounding, with and without a reference."""
    from mocap_retarget.core import _fastkin, kinematics
    from mocap_retarget.method.refine import _rotvec_matrices

    rng = np.random.default_rng(4)
    paths = [_rotation_path(), euler_to_matrix(np.tile([0.0, 90.0, 30.0], (300, 1)), "ZXY"),
             euler_to_matrix(np.tile([180.0, 0.0, -180.0], (300, 1)), "ZXY")]
    paths += [_rotvec_matrices(np.cumsum(rng.normal(size=(800, 3)) * s, axis=0)) for s in (0.05, 0.7, 3.0)]
    for R in paths:
        for order in ("ZXY", "XYZ", "YXZ"):
            for ref in (None, np.array([320.0, -150.0, 510.0])):
                sol = kinematics.matrix_to_euler(R, order)
                got = _fastkin.continuous(sol, ref)
                with monkeypatch.context() as mp:  # numpy's tail after the same principal angles
                    mp.setattr(kinematics, "_compiled", lambda n: None)
                    mp.setattr(kinematics, "matrix_to_euler", lambda *a, **k: sol)
                    want = kinematics.continuous_euler(R, order, ref)
                np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    assert kinematics._compiled(10**6) is not None  # the compiled tail runs in continuous_euler on long clips


# ------------------------------------------------------------------------------ up axis
def test_up_axis_from_motion_else_rest():
    bandai = read_bvh(shared("bandai_bow_old_001.bvh"))
    sixty = read_bvh(shared("pybvh_test3_60j_mixed_orders.bvh"))
    assert np.array_equal(up_axis(bandai), [0, 1, 0])
    assert np.array_equal(up_axis(bandai.skeleton), [1, 0, 0])  # its rest pose lies along x
    assert np.array_equal(up_axis(sixty), [0, 0, 1])  # Z-up in motion
    assert np.array_equal(up_axis(sixty.skeleton), [0, 1, 0])  # Y-up at rest
    assert np.array_equal(up_axis(read_bvh(shared("cmu_02_01_walk.bvh")).skeleton), [0, 1, 0])
    assert np.array_equal(up_axis(bandai, "-z"), [0, 0, -1])


# ------------------------------------------------------------------------------ identity through a renamed rig
@pytest.mark.parametrize("name", CONTINUOUS)
def test_renamed_rig_gives_same_tree_copy_values(name):
    src = _clip(name)
    rig_sk, _ = rs.renamed(src.skeleton, lambda n: f"rig:{n}")
    rc = rotation_copy(src, _rig_motion(rig_sk, src))
    base = same_tree_copy(src, make_target(src, target=_rig_motion(src.skeleton, src))).motion
    assert len(rc.joint_map.pairs) == src.skeleton.n_joints
    np.testing.assert_allclose(rc.motion.values, base.values, rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", HUMANOIDS)
def test_renamed_reordered_rig_gives_the_source_positions(name):
    """Other names, rotation orders and child order (a rig file without frames): the same world
    positions and rotations, and continuous angle curves even where the source's wrap at +-180."""
    src = _clip(name)
    sk = src.skeleton
    orders = ["XYZ", "YZX", "ZXY", "XZY", "YXZ", "ZYX"]

    def permute(j):
        rot = [c for c in sk.channels[j] if c.endswith("rotation")]
        pos = [c for c in sk.channels[j] if c.endswith("position")]
        return tuple(pos) + tuple(f"{a}rotation" for a in orders[j % 6]) if len(rot) == 3 else sk.channels[j]

    rig_sk, origin = rs.shuffled(Skeleton([f"x_{n}" for n in sk.names], sk.parents, src.realised_offsets(),
                                          [permute(j) for j in range(sk.n_joints)], sk.end_sites), seed=5)
    rc = rotation_copy(src, rs.zero_frames(rig_sk), rig_up="y" if name.startswith("bandai") else None)
    idx = [rig_sk.index(f"x_{n}") for n in sk.names]
    out, G = rc.motion, rc.G  # G = I but for the 60-joint file: Y-up at rest (no frames here), Z-up in motion
    assert np.allclose(G, np.eye(3)) != name.startswith("pybvh_test3")
    h = _height(src)
    assert np.abs(out.positions()[:, idx] - src.positions() @ G.T).max() < TOL * h
    w_out, _ = out.world()
    w_src, _ = src.world()
    # both rests are the same pose, so every joint's alignment is G (the rig's rest is the source's
    # rest, which G turns into the rig's world): W_rig = G W_src G^T A = G W_src
    assert np.abs(rc.align - G).max() < 1e-12
    assert np.abs(w_out[:, idx] - G @ w_src).max() < 1e-9
    jumps = np.abs(np.diff(out.values[:, [c for j in range(rig_sk.n_joints) for c in rig_sk.rotation_columns(j)]],
                           axis=0))
    assert jumps.max(initial=0) < 300, "an angle wrapped"


# ------------------------------------------------------------------------------ other rest poses
@pytest.mark.parametrize("name", HUMANOIDS)
def test_z_up_rig_gives_G_times_the_source(name):
    src = _clip(name)
    rig_sk, _ = rs.z_up(_as_rig(src.skeleton, src))
    rc = rotation_copy(src, rs.zero_frames(rig_sk), rig_up="z")
    G = rc.G
    if np.array_equal(up_axis(src), [0, 1, 0]):
        np.testing.assert_allclose(G, axis_matrices(np.pi / 2, "X"), atol=1e-15)
        np.testing.assert_allclose(G @ [0, 0, 1], [0, -1, 0], atol=1e-15)  # +Z forward becomes -Y (Blender)
    h = _height(src)
    assert np.abs(rc.motion.positions() - src.positions() @ G.T).max() < TOL * h
    assert np.abs(_sites(rc.motion) - _sites(src) @ G.T).max() < TOL * h


@pytest.mark.parametrize("name", ["cmu_12_01_walk.bvh", "pybvh_test3_60j_mixed_orders.bvh",
                                  "bandai_bow_old_001.bvh", "xsens_style_test2_yxz.bvh", "pymo_av_8walk_xyz.bvh"])
def test_a_pose_rig_gives_the_source_positions(name):
    """Arms' offsets and End Sites turned down 45 degrees: every joint and End Site where the
    source's is (cmu_12_01: thumbs off-axis; 60 joints: fingers off-axis)."""
    src = _clip(name)
    rig_sk, _ = rs.a_pose(src)
    rig_up = "y" if name.startswith("bandai") else None  # Bandai's rest lies along x
    rc = rotation_copy(src, rs.zero_frames(rig_sk), rig_up=rig_up)
    G, h = rc.G, _height(src)
    assert np.abs(rig_sk.rest_positions() - _as_rig(src.skeleton, src).rest_positions()).max() > 0.1 * h
    assert np.abs(rc.motion.positions() - src.positions() @ G.T).max() < TOL * h
    assert np.abs(_sites(rc.motion) - _sites(src) @ G.T).max() < TOL * h
    # orientations once the rest swing R is accounted for: W_rig R = G W_src on every arm joint
    # (the twist carried down the chain, not just the bone directions), G W_src elsewhere
    body = find_body(src)
    w_out, _ = rc.motion.world()
    w_src, _ = src.world()
    want = G @ w_src
    for side, R in rs.a_pose_turns(src).items():
        arm = src.skeleton.subtree(body.arms[side].root)
        want[:, arm] = G @ w_src[:, arm] @ R.T
    assert np.abs(w_out - want).max() < 1e-9


def _angle(R: np.ndarray) -> np.ndarray:
    """Angles (degrees) of rotation matrices (..., 3, 3), precise near 0 (atan2 of sine and cosine)."""
    sin = np.linalg.norm(R - np.swapaxes(R, -1, -2), axis=(-2, -1)) / (2 * np.sqrt(2))
    return np.degrees(np.arctan2(sin, (np.trace(R, axis1=-2, axis2=-1) - 1) / 2))


@pytest.mark.parametrize("name", ["cmu_02_01_walk.bvh", "cmu_12_01_walk.bvh", "xsens_style_test2_yxz.bvh",
                                  "pybvh_test3_60j_mixed_orders.bvh", "bvhtoolbox_walk01_exp3.bvh",
                                  "pymo_av_8walk_xyz.bvh", "bvhio_biovision_example.bvh",
                                  "bandai_bow_old_001.bvh"])
@pytest.mark.parametrize("seed", range(5))
def test_re_expressed_rig(name, seed):
    """The issue's first check: every joint renamed, every single-child joint's bone swung at rest
    by up to 40 degrees, rotation orders permuted, the fingers dropped, a spine bone split in two,
    a static root above the pelvis (a rig file without frames). Every shared joint lands where the
    source's does (1e-9 of the height), and its world orientation is the source's once the rest
    swing is accounted for: W_rig = G W_src T^T, T the turn its bones took at rest."""
    src = _clip(name, 200)
    rig, names, kept, turn = rs.re_expressed(src, seed)
    sk = rig.skeleton
    rc = rotation_copy(src, rig)
    pairs = {s: r for s, r in rc.joint_map.pairs.items()}
    want = {n: sk.names[i] for i, n in enumerate(names) if n is not None}
    assert pairs == want, {s: (pairs.get(s), r) for s, r in want.items() if pairs.get(s) != r}
    G = rc.G  # the identity, but for the 60-joint file (Z-up in motion, Y-up at rest)
    assert np.allclose(G, np.eye(3)) != name.startswith("pybvh_test3")
    S, (w_src, _) = src.positions() @ G.T, src.world()
    P, (w_out, _) = rc.motion.positions(), rc.motion.world()
    h = _height(src)
    for i, n in enumerate(names):
        if n is None:
            continue
        k = src.skeleton.index(n)
        assert np.abs(P[:, i] - S[:, k]).max() < TOL * h, n
        T = turn[kept.index(n)]
        assert _angle(np.swapaxes(w_out[:, i], -1, -2) @ G @ w_src[:, k] @ T.T).max() < 1e-6, n
    if name.startswith("bandai"):  # a rest that lies along x: the source's up, which target_up can say
        assert not rig.n_frames and np.array_equal(up_axis(sk), [1, 0, 0])
        np.testing.assert_array_equal(up_axis(sk, prior=np.array([0.0, 1.0, 0.0])), [0, 1, 0])
        again = rotation_copy(src, rig, rig_up="y")
        assert again.joint_map.pairs == pairs
        assert np.array_equal(again.motion.values, rc.motion.values)


@pytest.mark.parametrize("name", ["cmu_02_01_walk.bvh", "xsens_style_test2_yxz.bvh", "pybvh_test3_60j_mixed_orders.bvh",
                                  "pymo_av_8walk_xyz.bvh"])
def test_re_expressed_rig_with_other_proportions_is_the_scaled_copy(name):
    """The issue's second check, for rotation copy: the re-expressed rig (renamed, bones swung at
    rest, no fingers) with legs x1.25 and arms x0.85 gives what the same-tree copy on
    ``--scale legs=1.25 --scale arms=0.85`` gives (there: on every shared joint, to rounding)."""
    src = _clip(name, 200)
    target = make_target(src, scales={"legs": 1.25, "arms": 0.85})
    same_tree = same_tree_copy(src, target).motion.positions()
    rig, kept = rs.rescaled_re_expressed(src, target)
    rc = rotation_copy(src, rig)
    assert rc.leg_ratio == pytest.approx(1.25, rel=1e-12)
    want = same_tree[:, [src.skeleton.index(n) for n in kept]] @ rc.G.T
    assert np.abs(rc.motion.positions() - want).max() < TOL * _height(src)


@pytest.mark.parametrize("degrees", [90, 180, -90])
def test_rig_facing_another_way_at_rest(degrees, cmu):
    """A CMU-like rig whose rest faces another way (turned about up): the output still faces
    where the source does (CMU's Hips has no bone of its own: the rest facings are compared)."""
    rig_sk, _ = rs.turned(_as_rig(cmu.skeleton, cmu), axis_matrices(np.radians(degrees), "Y"))
    rc = rotation_copy(cmu, rs.zero_frames(rig_sk))
    assert np.abs(rc.motion.positions() - cmu.positions()).max() < TOL * _height(cmu)


def test_crooked_rest_takes_the_source_up_axis(cmu):
    """Bones swung at rest until the head-over-feet line is more than 30 degrees off any axis: the
    rig is taken to share the source's up axis (a rest pose that clearly stands along an axis, and a
    rig with frames, say their own)."""
    for seed in range(40):
        sk, _, _ = rs.swung(_as_rig(cmu.skeleton, cmu), 40.0, seed)
        body = find_body(rs.zero_frames(sk))
        rest = sk.rest_positions()
        v = rest[body.head] - np.mean([rest[leg.end] for leg in body.legs.values()], axis=0)
        v /= np.linalg.norm(v)
        if np.abs(v).max() < np.cos(np.radians(30)) and v[1] > np.cos(np.radians(60)):
            break
    else:
        pytest.fail("no crooked rig among the seeds")
    y = np.array([0.0, 1.0, 0.0])
    assert not np.array_equal(up_axis(sk), y)  # on its own, the crooked rest says another axis
    np.testing.assert_array_equal(up_axis(sk, prior=y), y)
    z_up, _ = rs.z_up(_as_rig(cmu.skeleton, cmu))  # a rest that clearly stands along Z says Z
    np.testing.assert_array_equal(up_axis(z_up, prior=y), [0, 0, 1])


# ------------------------------------------------------------------------------ extra and missing joints
@pytest.fixture(scope="module")
def cmu():
    return _clip("cmu_12_01_walk.bvh")


def _shared_positions_equal(rc, src, origin):
    idx = [(src.skeleton.index(o), r) for r, o in enumerate(origin) if o is not None]
    s, r = zip(*idx)
    err = np.abs(rc.motion.positions()[:, list(r)] - src.positions()[:, list(s)]).max()
    assert err < TOL * _height(src), err


def test_floor_root_rig_carries_the_translation_below_it(cmu):
    rig_sk, origin = rs.floor_root(_as_rig(cmu.skeleton, cmu))
    rc = rotation_copy(cmu, rs.zero_frames(rig_sk))
    assert rig_sk.names[rc.carrier] == "Hips" and rc.kind[0] == "follow"
    root_cols = rig_sk.channel_columns(0)
    assert np.all(rc.motion.values[:, list(root_cols.values())] == 0)  # the static root restates its offset
    _shared_positions_equal(rc, cmu, origin)


def test_bandai_rig_translation_goes_to_hips(cmu):
    rig = read_bvh(shared("bandai_bow_old_001.bvh"))
    rc = rotation_copy(cmu, rig)
    sk = rig.skeleton
    assert sk.names[rc.carrier] == "Hips"
    out = rc.motion
    pelvis_src = cmu.positions()[:, cmu.skeleton.index("Hips")]
    np.testing.assert_allclose(out.positions()[:, sk.index("Hips")], rc.leg_ratio * pelvis_src @ rc.G.T, atol=1e-9)
    realised = rig.realised_offsets()
    for j in range(sk.n_joints):  # every other position channel restates the rig's offsets
        if j != rc.carrier:
            for axis, name in enumerate(("Xposition", "Yposition", "Zposition")):
                col = sk.channel_columns(j).get(name)
                if col is not None:
                    assert np.all(out.values[:, col] == realised[j, axis])


@pytest.mark.parametrize("kind", ["twist leaves", "eyes"])
def test_leaf_extras_follow_their_parents(kind, cmu):
    sk = _as_rig(cmu.skeleton, cmu)
    leaves = {"twist leaves": [(f"{s}ArmTwist", f"{s}Arm", 0.5 * sk.offsets[sk.index(f"{s}ForeArm")])
                               for s in ("Left", "Right")],
              "eyes": [("LeftEye", "Head", [0.4, 0.8, 1.0]), ("RightEye", "Head", [-0.4, 0.8, 1.0])]}[kind]
    rig_sk, origin = rs.add_leaves(sk, leaves)
    rc = rotation_copy(cmu, rs.zero_frames(rig_sk))
    _shared_positions_equal(rc, cmu, origin)
    w, _ = rc.motion.world()
    for name, parent, _ in leaves:
        j = rig_sk.index(name)
        assert rc.kind[j] == "follow"
        np.testing.assert_allclose(w[:, j], w[:, rig_sk.index(parent)], atol=1e-12)  # local identity


def test_split_spine_bone_keeps_the_paired_bone_directions(cmu):
    """The bone Spine -> Spine1 split in two on the rig: the rig's Spine bone (to the new joint)
    points where the source's Spine bone points; every bone between two directly connected
    paired joints points where the source's does."""
    sk = _as_rig(cmu.skeleton, cmu)
    rig_sk, origin = rs.insert_joint(sk, "Spine1", "SpineMid", 0.5)
    rc = rotation_copy(cmu, rs.zero_frames(rig_sk))
    jm = rc.joint_map
    assert "SpineMid" in jm.unmatched_target and rc.kind[rig_sk.index("SpineMid")] == "chain"
    P, S = rc.motion.positions(), cmu.positions()
    ssk = cmu.skeleton

    def angle(a, b):  # degrees, atan2 of sine and cosine: exact near 0
        return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, -1))).max()

    checked = 0
    for s, r in jm.pairs.items():
        k, j = ssk.index(s), rig_sk.index(r)
        for c in rig_sk.children(j):
            d = c if rig_sk.names[c] in set(jm.pairs.values()) else next(iter(rig_sk.children(c)), None)
            if d is None or rig_sk.names[d] not in set(jm.pairs.values()):
                continue
            kd = ssk.index(next(x for x, y in jm.pairs.items() if y == rig_sk.names[d]))
            if np.linalg.norm(S[0, kd] - S[0, k]) < 1e-9 or np.linalg.norm(P[0, c] - P[0, j]) < 1e-9:
                continue
            assert angle(P[:, c] - P[:, j], S[:, kd] - S[:, k]) < 1e-6, (s, rig_sk.names[c])
            checked += 1
    assert checked > 15
    assert angle(P[:, rig_sk.index("SpineMid")] - P[:, rig_sk.index("Spine")],
                 S[:, ssk.index("Spine1")] - S[:, ssk.index("Spine")]) < 1e-6


def test_a_rig_bone_spanning_a_moving_source_joint_points_where_the_source_chain_ends(cmu):
    """CMU without its Spine joint (LowerBack -> Spine1 one bone): on every frame the rig's bone
    points where the source's LowerBack -> Spine -> Spine1 chain ends (its chord, which turns in
    LowerBack's frame as Spine moves), and everything from Spine1 up turns as the source's."""
    sk = _as_rig(cmu.skeleton, cmu)
    gone = sk.index("Spine")
    keep = [j for j in range(sk.n_joints) if j != gone]
    new = {old: i for i, old in enumerate(keep)}
    parents = [new[int(sk.parents[gone])] if sk.parents[j] == gone else (new[int(sk.parents[j])] if sk.parents[j] >= 0
               else -1) for j in keep]
    offsets = np.array([sk.offsets[j] + (sk.offsets[gone] if sk.parents[j] == gone else 0.0) for j in keep])
    rig_sk = Skeleton([sk.names[j] for j in keep], np.array(parents), offsets, [sk.channels[j] for j in keep],
                      {new[j]: e for j, e in sk.end_sites.items() if j in new})
    rc = rotation_copy(cmu, rs.zero_frames(rig_sk))
    assert "Spine" in rc.joint_map.unmatched_source and len(rc.joint_map.pairs) == rig_sk.n_joints
    P, S = rc.motion.positions(), cmu.positions()
    (w_out, _), (w_src, _) = rc.motion.world(), cmu.world()
    ssk = cmu.skeleton
    lb, s1 = ssk.index("LowerBack"), ssk.index("Spine1")
    d_src, d_rig = S[:, s1] - S[:, lb], P[:, rig_sk.index("Spine1")] - P[:, rig_sk.index("LowerBack")]

    def angle(a, b):  # degrees, atan2 of sine and cosine: exact near 0
        return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, -1)))

    local = np.einsum("fji,fj->fi", w_src[:, lb], d_src)  # the chord in LowerBack's frame turns
    assert angle(local, local[:1]).max() > 1.0
    assert angle(d_rig, d_src).max() < 1e-6
    for name in ("Spine1", "Neck", "Head", "LeftArm", "RightHand"):
        assert _angle(np.swapaxes(w_out[:, rig_sk.index(name)], -1, -2) @ w_src[:, ssk.index(name)]).max() < 1e-6


def test_joint_without_rotation_channels(cmu):
    sk = _as_rig(cmu.skeleton, cmu)
    channels = [() if n in ("LThumb", "RThumb") else c for n, c in zip(sk.names, sk.channels)]
    rig_sk = Skeleton([f"r_{n}" for n in sk.names], sk.parents, sk.offsets, channels, sk.end_sites)
    rc = rotation_copy(cmu, rs.zero_frames(rig_sk))
    assert rc.motion.values.shape == (cmu.n_frames, rig_sk.n_channels)
    keep = [j for j, n in enumerate(sk.names) if n not in ("LThumb", "RThumb")]
    assert np.abs(rc.motion.positions()[:, keep] - cmu.positions()[:, keep]).max() < TOL * _height(cmu)


def test_rig_that_cannot_move(cmu):
    """A root without position channels (nothing can carry the translation): the rig turns in place."""
    sk = _as_rig(cmu.skeleton, cmu)
    channels = [tuple(c for c in sk.channels[0] if c.endswith("rotation"))] + list(sk.channels[1:])
    rc = rotation_copy(cmu, rs.zero_frames(Skeleton(list(sk.names), sk.parents, sk.offsets, channels, sk.end_sites)))
    assert rc.carrier is None
    assert np.allclose(rc.motion.positions()[:, 0], sk.offsets[0])


# ------------------------------------------------------------------------------ real rigs
PAIRS = [("cmu_02_01_walk.bvh", "bandai_bow_old_001.bvh"), ("bandai_bow_old_001.bvh", "cmu_02_01_walk.bvh"),
         ("cmu_02_01_walk.bvh", "pybvh_test3_60j_mixed_orders.bvh"),
         ("pybvh_test3_60j_mixed_orders.bvh", "xsens_style_test2_yxz.bvh"),
         ("xsens_style_test2_yxz.bvh", "pymo_av_8walk_xyz.bvh"),
         ("pymo_av_8walk_xyz.bvh", "bvhio_biovision_example.bvh"),
         ("bvhtoolbox_walk01_exp3.bvh", "cmu_12_01_walk.bvh")]


@pytest.fixture(scope="module")
def copies():
    return Cache(lambda pair: rotation_copy(_clip(pair[0], 60), read_bvh(shared(pair[1]))))


@pytest.mark.parametrize("pair", PAIRS)
def test_output_has_the_rig_skeleton_and_bone_lengths(pair, copies):
    a, b = pair
    rig, src, rc = read_bvh(shared(b)), _clip(a, 60), copies[pair]
    written = parse_bvh(format_bvh(rc.motion), "out.bvh")
    sk, rsk = written.skeleton, rig.skeleton
    assert sk.names == rsk.names and np.array_equal(sk.parents, rsk.parents)
    assert np.array_equal(sk.offsets, rsk.offsets) and sk.channels == rsk.channels
    assert sk.end_sites.keys() == rsk.end_sites.keys()
    assert all(np.array_equal(sk.end_sites[j], rsk.end_sites[j]) for j in sk.end_sites)
    assert written.n_frames == src.n_frames and written.frame_time == src.frame_time
    P = written.positions()
    bones = ~rig.moving_links()
    want = np.linalg.norm(rig.realised_offsets(), axis=1)
    par = np.where(rsk.parents < 0, 0, rsk.parents)
    got = np.linalg.norm(P - P[:, par], axis=-1)
    assert np.abs(got[:, bones] - want[bones]).max() < 1e-5 * _height(rig)
    # what phase 2 builds on: the copy's world rotations and positions are those of the written file
    p = written.positions()
    assert np.abs(p - rc.positions).max() < 1e-5 * _height(rig)
    assert rc.align.shape == (rsk.n_joints, 3, 3) and rc.world_rotations.shape == (src.n_frames, rsk.n_joints, 3, 3)


@pytest.mark.parametrize("pair", PAIRS)
def test_output_stands_up_in_the_rigs_up_axis(pair, copies):
    """The rig's head is above its feet along the rig's up axis, by about the source's margin scaled."""
    a, b = pair
    rc = copies[pair]
    body = find_body(read_bvh(shared(b)))
    P = rc.positions
    head = P[:, body.head] @ rc.rig_up
    feet = np.mean([P[:, leg.end] @ rc.rig_up for leg in body.legs.values()], axis=0)
    assert np.all(head - feet > 0.5 * _height(read_bvh(shared(b))) * 0.5)


@pytest.mark.parametrize("there, back", [("cmu_02_01_walk.bvh", "bandai_bow_old_001.bvh"),
                                         ("pymo_av_8walk_xyz.bvh", "bvhio_biovision_example.bvh"),
                                         ("cmu_02_01_walk.bvh", "pybvh_test3_60j_mixed_orders.bvh"),
                                         ("bandai_bow_old_001.bvh", "xsens_style_test2_yxz.bvh")])
def test_round_trip_gives_the_bones_back(there, back):
    """Source -> rig -> source: every bone between two joints paired both ways points where it
    did, and the pelvis is where it was."""
    src = _clip(there, 120)
    first = rotation_copy(src, read_bvh(shared(back)))
    home = rotation_copy(first.motion, src)
    P0, P2 = src.positions(), home.motion.positions()
    sk = src.skeleton
    both = {sk.index(s) for s, r in first.joint_map.pairs.items() if home.joint_map.pairs.get(r) == s}
    checked = 0
    for j in both:
        p = int(sk.parents[j])
        if p in both and np.linalg.norm(sk.rest_positions(src.realised_offsets())[j]
                                        - sk.rest_positions(src.realised_offsets())[p]) > 1e-9:
            d0, d2 = P0[:, j] - P0[:, p], P2[:, j] - P2[:, p]
            cos = np.sum(d0 * d2, -1) / np.linalg.norm(d0, axis=-1) / np.linalg.norm(d2, axis=-1)
            assert cos.min() > 1 - 1e-12, sk.names[j]
            checked += 1
    assert checked >= 12
    pelvis = sk.index("Hips")
    assert np.abs(P2[:, pelvis] - P0[:, pelvis]).max() < 1e-9 * _height(src)


# ------------------------------------------------------------------------------ real clients read the output
@pytest.fixture(scope="module")
def written(tmp_path_factory, copies):
    """The copy of each pair written to a file, made when a test asks for it (a pair whose real
    file is absent skips that test)."""
    work = tmp_path_factory.mktemp("rig_outputs")

    def write(pair):
        path = work / f"{pair[0][:-4]}_on_{pair[1]}"
        write_bvh(copies[pair].motion, path)
        return path

    return Cache(write)


@pytest.mark.parametrize("pair", PAIRS)
def test_bvhio_reads_the_rig_outputs(pair, written):
    path = written[pair]
    names, theirs = bvhio_positions(path)
    ours = read_bvh(path)
    idx = [ours.skeleton.index(n) for n in names]
    assert np.abs(theirs - ours.positions()[:, idx]).max() < 1e-5 * _height(ours)


@blender
@requires_blender
@pytest.mark.parametrize("pair", PAIRS)
def test_blender_imports_the_rig_outputs(pair, written):
    path = written[pair]
    names, heads = blender_positions(path)
    ours = read_bvh(path)
    idx = [ours.skeleton.index(n) for n in names]
    assert np.abs(heads - ours.positions()[:, idx]).max() < 1e-4 * _height(ours)


# ------------------------------------------------------------------------------ vendor-like rigs
@pytest.mark.parametrize("there", [True, False])
def test_hand_turns_as_the_source_hand_through_carpal_links(there):
    """The 60-joint file's index, ring and pinky start with carpal links (``HandRing``: 0.37 from
    the wrist, its knuckle ``HandRing1`` 3.55 out) that a Mixamo-style hand lacks: onto it and
    from it, the rig's hand is fitted to the bones from the wrist to the knuckles (through the
    carpals), not to the carpals' own short links, so the middle finger's knuckle (no carpal on
    either side) leaves the wrist within 4 degrees of the source's on every frame (the hands'
    rest shapes differ by 2.8); fitted to the carpal links it was 11.6."""
    sixty = read_bvh(shared("pybvh_test3_60j_mixed_orders.bvh"))
    mixamo = read_bvh(Path(__file__).parent / "fixtures" / "mixamo55_walk.bvh")
    src, rig = (mixamo, rs.zero_frames(sixty.skeleton)) if there else (sixty, rs.zero_frames(mixamo.skeleton))
    rc = rotation_copy(src, rig)
    P, Q = src.positions() @ rc.G.T, rc.positions
    for side in ("Left", "Right"):
        name = {sk: [next(n for n in sk.names if n.endswith(f"{side}Hand{j}")) for j in ("", "Middle1")]
                for sk in (src.skeleton, rig.skeleton)}
        (a0, a1), (b0, b1) = ([sk.index(n) for n in name[sk]] for sk in (src.skeleton, rig.skeleton))
        a, b = P[:, a1] - P[:, a0], Q[:, b1] - Q[:, b0]
        cos = np.sum(a * b, axis=-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
        assert np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).max() < 4.0, side


@pytest.mark.parametrize("name", ["cmu_02_01_walk.bvh", "bandai_bow_old_001.bvh", "pybvh_test3_60j_mixed_orders.bvh"])
def test_onto_unreal_like_rig_and_back(name, tmp_path):
    """Onto a Z-up A-pose rig with a floor root, IK helpers and twist leaves: Z-up output whose head
    stands above its feet, readable by bvhio; and back onto the source's skeleton, every bone
    between joints paired both ways points where it did."""
    src = _clip(name, 120)
    rig = rs.zero_frames(rs.unreal_like())
    rc = rotation_copy(src, rig)
    assert np.array_equal(rc.rig_up, [0, 0, 1])
    sk = rig.skeleton
    z = rc.positions @ rc.rig_up
    feet = np.minimum(z[:, sk.index("foot_l")], z[:, sk.index("foot_r")])
    assert np.all(z[:, sk.index("head")] - feet > 0.5 * _height(rig))
    path = tmp_path / "out.bvh"
    write_bvh(rc.motion, path)
    names, theirs = bvhio_positions(path)
    ours = read_bvh(path)
    assert np.abs(theirs - ours.positions()[:, [ours.skeleton.index(n) for n in names]]).max() < 1e-5 * _height(ours)
    home = rotation_copy(rc.motion, src)
    P0, P2 = src.positions(), home.motion.positions()
    ssk = src.skeleton
    both = {ssk.index(s) for s, r in rc.joint_map.pairs.items() if home.joint_map.pairs.get(r) == s}
    rest = ssk.rest_positions(src.realised_offsets())
    checked = 0
    for j in both:
        p = int(ssk.parents[j])
        if p in both and np.linalg.norm(rest[j] - rest[p]) > 1e-9:
            d0, d2 = P0[:, j] - P0[:, p], P2[:, j] - P2[:, p]
            sin = np.linalg.norm(np.cross(d0, d2), axis=-1) / np.linalg.norm(d0, axis=-1) / np.linalg.norm(d2, axis=-1)
            assert sin.max() < 1e-9, ssk.names[j]
            checked += 1
    assert checked >= 12

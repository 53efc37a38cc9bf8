"""Rotations, forward kinematics and rotation fitting."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import shared
from mocap_retarget import read_bvh

from mocap_retarget.core.kinematics import (
    euler_to_matrix,
    fit_rotations,
    forward_kinematics,
    matrix_to_euler,
    minimal_rotation,
    wahba_rotation,
)

ORDERS = ["".join(p) for p in itertools.permutations("XYZ")]
rng = np.random.default_rng(0)


@pytest.mark.parametrize("order", ORDERS)
def test_euler_matches_scipy_intrinsic(order):
    angles = rng.uniform(-180, 180, size=(200, 3))
    ours = euler_to_matrix(angles, order)
    ref = Rotation.from_euler(order, angles, degrees=True).as_matrix()  # upper case: intrinsic
    np.testing.assert_allclose(ours, ref, atol=1e-12)
    back = matrix_to_euler(ours, order)
    np.testing.assert_allclose(euler_to_matrix(back, order), ours, atol=1e-10)


@pytest.mark.parametrize("order", ORDERS)
def test_euler_near_reference_and_gimbal(order):
    angles = rng.uniform(-170, 170, size=(100, 3))
    m = euler_to_matrix(angles, order)
    shifted = angles + 360.0 * rng.integers(-2, 3, size=angles.shape)
    near = matrix_to_euler(m, order, near_deg=shifted)
    np.testing.assert_allclose(near, shifted, atol=1e-8)
    lock = angles.copy()
    lock[:, 1] = 90.0
    m = euler_to_matrix(lock, order)
    np.testing.assert_allclose(euler_to_matrix(matrix_to_euler(m, order), order), m, atol=1e-7)


def test_minimal_and_wahba_rotations():
    a = rng.normal(size=(50, 3))
    b = rng.normal(size=(50, 3))
    R = minimal_rotation(a, b)
    np.testing.assert_allclose(np.einsum("fij,fj->fi", R, a / np.linalg.norm(a, axis=1, keepdims=True)),
                               b / np.linalg.norm(b, axis=1, keepdims=True), atol=1e-12)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    R2 = minimal_rotation(a, -a)
    np.testing.assert_allclose(np.einsum("fij,fj->fi", R2, a), -a, atol=1e-10)
    Q = Rotation.random(20, random_state=1).as_matrix()
    dirs = rng.normal(size=(20, 3, 3))
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    fitted = wahba_rotation(dirs, np.einsum("fij,fkj->fki", Q, dirs), np.ones(3), prior=0.0)
    np.testing.assert_allclose(fitted, Q, atol=1e-10)


def _random_tree_motion(F=30, J=9):
    parents = np.array([-1, 0, 1, 2, 1, 4, 1, 6, 0])[:J]
    offsets = rng.normal(size=(J, 3))
    offsets[0] = 0
    local = Rotation.random(F * J, random_state=2).as_matrix().reshape(F, J, 3, 3)
    trans = np.broadcast_to(offsets, (F, J, 3)).copy()
    trans[:, 0] = rng.normal(size=(F, 3))
    return parents, offsets, local, trans


def test_fit_rotations_reproduces_positions():
    parents, offsets, local, trans = _random_tree_motion()
    _, pos = forward_kinematics(parents, local, trans)
    # start from other rotations: the fit must still point every bone where it belongs
    ref = Rotation.random(local.shape[0] * local.shape[1], random_state=3).as_matrix().reshape(local.shape)
    fitted = fit_rotations(parents, offsets, pos, ref)
    _, pos2 = forward_kinematics(parents, fitted, trans)
    np.testing.assert_allclose(pos2, pos, atol=1e-8)
    # with the true rotations as reference, the true rotations come back
    exact = fit_rotations(parents, offsets, pos, local)
    np.testing.assert_allclose(exact, local, atol=1e-9)


@pytest.mark.parametrize("n_frames", [5, 300, 2000])  # the numpy path, and the compiled kernels
def test_fit_rotations_in_place_and_in_blocks(n_frames):
    """``out=reference`` (in place) and frame blocks give the whole-clip result bit for bit."""
    from mocap_retarget.core.motion import frame_blocks

    parents, offsets, local, trans = _random_tree_motion(n_frames)
    _, pos = forward_kinematics(parents, local, trans)
    ref = Rotation.random(local.shape[0] * local.shape[1], random_state=4).as_matrix().reshape(local.shape)
    whole = fit_rotations(parents, offsets, pos, ref)
    inplace = ref.copy()
    assert fit_rotations(parents, offsets, pos, inplace, out=inplace) is inplace
    np.testing.assert_array_equal(inplace, whole)
    blocks = np.empty_like(ref)
    spans = frame_blocks(n_frames, len(parents), block_bytes=72 * len(parents) * 256)
    assert spans[0][0] == 0 and spans[-1][1] == n_frames and min(b - a for a, b in spans) >= min(256, n_frames)
    assert len(spans) == max(1, n_frames // 256)
    for a, b in spans:
        fit_rotations(parents, offsets, pos[a:b], ref[a:b], out=blocks[a:b])
    np.testing.assert_array_equal(blocks, whole)
    with pytest.raises(ValueError, match="out must be"):
        fit_rotations(parents, offsets, pos, ref, out=np.empty((n_frames, len(parents), 3, 3), dtype=np.float32))


def test_blockwise_positions_and_retarget_match_whole_clip(monkeypatch):
    """Forward kinematics and the retarget run block by block (``motion.frame_blocks``): tiny
    blocks give the same positions and the same retargeted clip as one block."""
    from conftest import shared

    from mocap_retarget.bvh import read_bvh
    from mocap_retarget.core import motion as motion_mod
    from mocap_retarget.core.kinematics import fk_positions
    from mocap_retarget.method.pipeline import retarget
    from mocap_retarget.rig.target import make_target

    path = shared("bandai_bow_old_001.bvh")  # moving links (position channels on every joint)
    m = read_bvh(path)
    m = motion_mod.Motion(m.skeleton, np.concatenate([m.values] * 4), m.frame_time)  # 688 frames
    whole = fk_positions(m.skeleton.parents, m.local_rotations(), m.local_translations())
    target = make_target(m, scales={"legs": 1.3})
    ref = retarget(m, target).motion.values
    monkeypatch.setattr(motion_mod, "BLOCK_BYTES", 72 * m.skeleton.n_joints * 256)  # 256-frame blocks
    assert len(motion_mod.frame_blocks(m.n_frames, m.skeleton.n_joints)) == 2  # 256 + 432 frames
    np.testing.assert_array_equal(m.positions(), whole)
    np.testing.assert_array_equal(retarget(m, target).motion.values, ref)


def test_frame_blocks_never_leave_a_short_block():
    from mocap_retarget.core.motion import MIN_BLOCK, frame_blocks

    for F in (0, 1, MIN_BLOCK - 1, MIN_BLOCK, 2 * MIN_BLOCK + 1, 7772, 27520, 100_000):
        for J in (5, 31, 60):
            for size in (None, 72 * J * MIN_BLOCK):
                spans = frame_blocks(F, J, block_bytes=size)
                assert spans[0][0] == 0 and spans[-1][1] == F
                assert all(b == c for (_, b), (c, _) in zip(spans, spans[1:]))
                if F >= MIN_BLOCK:  # the compiled kernels' threshold: no block falls back to numpy
                    assert min(b - a for a, b in spans) >= MIN_BLOCK


@pytest.mark.parametrize("mode", ["rotations", "positions"])
def test_blockwise_retarget_with_a_moving_link_among_siblings(monkeypatch, mode):
    """A joint with position channels that move, beside other children of its parent (its
    bone weighs in the parent's fit by its first-frame length), and a last block of one frame
    before merging: block-by-block gives the whole-clip result bit for bit."""
    from conftest import shared

    from mocap_retarget.bvh import read_bvh
    from mocap_retarget.core import motion as motion_mod
    from mocap_retarget.core.skeleton import Skeleton
    from mocap_retarget.rig.analysis import analyse
    from mocap_retarget.method.pipeline import retarget
    from mocap_retarget.rig.target import make_target

    m = read_bvh(shared("pymo_av_8walk_xyz.bvh"))
    sk = m.skeleton
    j = sk.index("LeftShoulder")
    assert len(sk.children(sk.parents[j])) >= 2
    F = 2 * motion_mod.MIN_BLOCK + 1
    values = np.concatenate([m.values, m.values[::-1]])[:F]
    t = np.arange(F) * m.frame_time
    moving = np.array([2.0, -1.0, 0.5]) * (1 + 0.6 * np.sin(2 * np.pi * 0.7 * t))[:, None]
    start = min(sk.channel_columns(j).values())
    channels = list(sk.channels)
    channels[j] = ("Xposition", "Yposition", "Zposition") + tuple(channels[j])
    sk2 = Skeleton(sk.names, sk.parents, sk.offsets, channels, sk.end_sites)
    m2 = motion_mod.Motion(sk2, np.concatenate([values[:, :start], moving, values[:, start:]], axis=1),
                           m.frame_time)
    assert analyse(m2).moving[j]
    target = make_target(m2, scales={"legs": 1.3})
    whole = retarget(m2, target, mode=mode).motion.values
    monkeypatch.setattr(motion_mod, "BLOCK_BYTES", 72 * sk.n_joints * motion_mod.MIN_BLOCK)
    assert len(motion_mod.frame_blocks(F, sk.n_joints)) == 2
    np.testing.assert_array_equal(retarget(m2, target, mode=mode).motion.values, whole)


@pytest.mark.parametrize("name", ["pybvh_test3_60j_mixed_orders.bvh", "bandai_bow_old_001.bvh"])
def test_world_rotation_of_one_joint_equals_forward_kinematics(name):
    """``Motion.world_rotation`` converts only the path's angles; it gives FK's world rotation."""
    from conftest import shared

    from mocap_retarget.bvh import read_bvh

    m = read_bvh(shared(name))
    world, _ = forward_kinematics(m.skeleton.parents, m.local_rotations(), m.local_translations())
    for j in range(m.skeleton.n_joints):
        np.testing.assert_allclose(m.world_rotation(j), world[:, j], atol=1e-12)
        np.testing.assert_allclose(m.world_rotation(j, 5, 40), world[5:40, j], atol=1e-12)


def test_threaded_stages_match_one_thread(monkeypatch):
    """FK, fit, Euler conversion, smoothing and formatting give the same file in 1 or 2 threads
    (only the solve's chunks may differ, so the solve is kept on one thread here)."""
    from conftest import shared

    from mocap_retarget.bvh import format_bvh, read_bvh
    from mocap_retarget.core import motion as motion_mod
    from mocap_retarget.method import solver
    from mocap_retarget.method.options import RetargetOptions
    from mocap_retarget.method.pipeline import retarget
    from mocap_retarget.rig.target import make_target

    m = read_bvh(shared("cmu_01_01_jumps_long.bvh"))  # 2752 frames: threaded by default
    target = make_target(m, scales={"legs": 1.3})
    one = format_bvh(retarget(m, target, options=RetargetOptions(n_jobs=1)).motion, n_jobs=1)
    plain = solver.solve_sequence
    monkeypatch.setattr(solver, "solve_sequence", lambda *a, **k: plain(*a, **{**k, "n_jobs": 1}))
    monkeypatch.setattr(motion_mod, "BLOCK_BYTES", 72 * m.skeleton.n_joints * 1024)  # blocks of 512 frames
    two = format_bvh(retarget(m, target, options=RetargetOptions(n_jobs=2)).motion, n_jobs=2)
    assert two == one


def test_threaded_stages_onto_another_rig_match_one_thread(monkeypatch):
    """Onto another family's rig, the rotation copy (the source's FK, the rig's Euler angles) and
    stage 10 (its keyframes' steps, its frames' angles) give the same file in 1 or 2 threads (the
    solve, both ways, kept on one thread)."""
    from conftest import shared

    from mocap_retarget.bvh import format_bvh, read_bvh
    from mocap_retarget.method import solver
    from mocap_retarget.method.options import RetargetOptions
    from mocap_retarget.method.pipeline import retarget
    from mocap_retarget.rig.target import make_target

    m = read_bvh(shared("cmu_01_01_jumps_long.bvh"))
    target = make_target(m, target=read_bvh(shared("pymo_av_8walk_xyz.bvh")))
    one = retarget(m, target, options=RetargetOptions(n_jobs=1))
    plain = solver.solve_sequence
    monkeypatch.setattr(solver, "solve_sequence", lambda *a, **k: plain(*a, **{**k, "n_jobs": 1}))
    two = retarget(m, target, options=RetargetOptions(n_jobs=2))
    assert np.array_equal(two.copy.values, one.copy.values)
    assert format_bvh(two.motion, n_jobs=1) == format_bvh(one.motion, n_jobs=1)


@pytest.mark.parametrize("name", ["cmu_01_01_jumps_long.bvh", "pybvh_test3_60j_mixed_orders.bvh"])
def test_world_by_joint_is_world_joint_major(name):
    """Motion.world_by_joint: world()'s rotations joint-major, C-contiguous, and its positions;
    on a clip of one rotation order (straight from the channels) and of mixed orders."""
    m = read_bvh(shared(name))
    w, p = m.world()
    wj, pj = m.world_by_joint()
    assert wj.shape == (m.skeleton.n_joints, m.n_frames, 3, 3) and wj.flags.c_contiguous
    np.testing.assert_allclose(wj, np.swapaxes(w, 0, 1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(pj, p, rtol=0, atol=1e-12 * np.abs(p).max())
    wt, pt = m.world_by_joint(n_jobs=3)  # frames in three threads: the same numbers
    assert np.array_equal(wt, wj) and np.array_equal(pt, pj)

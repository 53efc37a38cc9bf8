"""Stage 10 onto another rig: the upper body re-solved on the rig's own rotations
(mocap_retarget.method.refine)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, shared
from mocap_retarget import RetargetOptions, TargetError, make_target, read_bvh, retarget
from mocap_retarget.core.motion import Motion
from mocap_retarget.measures.metrics import jitter, pair_metrics
from mocap_retarget.method.refine import movable_joints


def _cut(m: Motion, n: int) -> Motion:
    return Motion(m.skeleton, m.values[:n], m.frame_time)


@pytest.fixture(scope="module")
def cmu_onto_pymo():
    """CMU 12 (whose first frame jumps) onto PyMO's rig, with and without the stage."""
    src = _cut(read_bvh(shared("cmu_12_01_walk.bvh")), 300)
    target = make_target(src, target=read_bvh(shared("pymo_av_8walk_xyz.bvh")))
    return (src, retarget(src, target, options=RetargetOptions(refine=3)),
            retarget(src, target, options=RetargetOptions(refine=0)))


def _distance_error(res, src, problem=None) -> float:
    pr = res.problem if problem is None else problem
    m = pair_metrics(pr.target_points(res.motion.positions()), pr.source_points(src.positions()), pr.ratio, pr.pi,
                     fixed=pr.fixed, touches=pr.touches)  # the report's measure: the targets the stage is given
    return float(np.median(m["distance_error"]))


def test_the_stage_lowers_the_distance_error_and_leaves_legs_pelvis_and_root_as_the_feet_left_them(cmu_onto_pymo):
    src, on, off = cmu_onto_pymo
    sk = on.motion.skeleton
    legs = {int(j) for chain in on.side.info.parts.leg_chains for j in chain}
    turned = set(movable_joints(sk.parents, on.problem.target_joints[on.problem.points.point_joint],
                                sorted(legs)).tolist())
    assert turned and not turned & legs and 0 not in turned
    for j in range(sk.n_joints):  # every joint it does not turn keeps its channels bit for bit
        cols = list(sk.channel_columns(j).values())
        if j not in turned:
            assert np.array_equal(on.motion.values[:, cols], off.motion.values[:, cols]), sk.names[j]
    P_on, P_off = on.motion.positions(), off.motion.positions()
    assert np.array_equal(P_on[:, sorted(legs)], P_off[:, sorted(legs)])  # the planted feet do not move
    bones = np.linalg.norm(P_on[:, 1:] - P_on[:, sk.parents[1:]], axis=-1)
    assert np.abs(bones - np.linalg.norm(sk.offsets[1:], axis=-1)).max() < 1e-9 * bones.max()
    assert _distance_error(on, src) < _distance_error(off, src)
    leg = float(np.linalg.norm(sk.offsets[1:], axis=-1).sum())
    assert jitter(P_on, leg, src.frame_time)[1] < 1.1 * jitter(P_off, leg, src.frame_time)[1]


def test_on_pymo_onto_the_xsens_style_rig_the_stage_takes_the_distance_error_under_the_bar():
    """PyMO's walk onto the Xsens-style rig: 0.93x rotation copy's distance error without the
    stage, 0.89x with it over the whole clip; here, on 300 frames, at least 2% lower, and at most
    0.9x copy's."""
    src = _cut(read_bvh(shared("pymo_av_8walk_xyz.bvh")), 300)
    target = make_target(src, target=read_bvh(shared("xsens_style_test2_yxz.bvh")))
    on, off = (retarget(src, target, options=RetargetOptions(refine=k)) for k in (3, 0))
    copy = retarget(src, target, options=RetargetOptions(method="copy"))
    e_on, e_off, e_copy = (_distance_error(r, src, on.problem) for r in (on, off, copy))
    assert e_on < 0.98 * e_off and e_on <= 0.9 * e_copy, (e_on, e_off, e_copy)


def test_no_turn_about_an_axis_no_distance_sees(cmu_onto_pymo):
    """A joint whose only shared joint below is one point (a neck over its head, a forearm over its
    hand) is not twisted about the line to it: the stage's turn there is what the distances ask,
    not what a damping by axis left (measured here: 2.0 degrees at worst, against 32 with each
    axis damped by its own diagonal entry)."""
    src, on, off = cmu_onto_pymo
    sk = on.motion.skeleton
    pts = on.problem.target_joints[on.problem.points.point_joint]
    legs = sorted({int(j) for chain in on.side.info.parts.leg_chains for j in chain})
    free = np.array([len(set(sk.rotation_order(j))) == 3 for j in range(sk.n_joints)])
    below = {j: [p for p in pts if p != j and j in sk.path_to_root(int(p))] for j in range(sk.n_joints)}
    checked, worst = 0, 0.0
    for j in movable_joints(sk.parents, pts, legs, free):
        if len(below[j]) != 1:
            continue
        k = below[j][0]
        R_on, R_off = on.motion.local_rotation(int(j)), off.motion.local_rotation(int(j))
        D = R_on @ np.swapaxes(R_off, -1, -2)  # the stage's turn, in the parent's frame
        W = on.motion.world_rotation(int(sk.parents[j]))
        axis = np.einsum("fba,fb->fa", W, on.motion.positions()[:, k] - on.motion.positions()[:, j])
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        w = np.stack([D[:, 2, 1] - D[:, 1, 2], D[:, 0, 2] - D[:, 2, 0], D[:, 1, 0] - D[:, 0, 1]], axis=-1) / 2
        twist = np.degrees(np.abs(np.arcsin(np.clip((w * axis).sum(axis=-1), -1, 1))))
        worst = max(worst, float(twist.max()))
        checked += 1
    assert checked >= 1 and worst < 3.0, (checked, worst)


def test_a_first_frame_unlike_the_next_does_not_spread_over_the_frames_after_it(cmu_onto_pymo):
    """CMU 12's first frame jumps to the second (a hand 29 leg-lengths/s^2 apart): the keyframe
    steps are median-filtered (mirrored at the ends), so the frames after it move no more than
    without the stage (a keyframe step of frame 0 carried into frames 1-6 made them 10x)."""
    src, on, off = cmu_onto_pymo
    d2 = [np.linalg.norm(np.diff(r.motion.positions()[:12], 2, axis=0), axis=-1).max(axis=1) for r in (on, off)]
    assert (d2[0][1:] <= 1.5 * d2[1][1:] + 1e-9).all(), (d2[0], d2[1])


def test_no_refining_in_positions_mode_on_the_same_skeleton_or_with_zero_steps():
    src = _cut(read_bvh(shared("cmu_12_01_walk.bvh")), 120)
    rig = make_target(src, target=read_bvh(shared("pymo_av_8walk_xyz.bvh")))
    for mode in ("positions",):
        a = retarget(src, rig, options=RetargetOptions(mode=mode, refine=3)).motion.values
        b = retarget(src, rig, options=RetargetOptions(mode=mode, refine=0)).motion.values
        assert np.array_equal(a, b)
    same = make_target(src, {"legs": 1.2})
    a = retarget(src, same, options=RetargetOptions(refine=3))
    b = retarget(src, same, options=RetargetOptions(refine=0))
    assert np.array_equal(a.motion.values, b.motion.values)
    assert retarget(src, rig, options=RetargetOptions(refine=0)).seconds["refine"] < 1e-3


def test_movable_joints_are_above_a_shared_joint_and_carry_no_leg():
    #        0 root
    #        1 pelvis ---- 2 hip - 3 knee - 4 ankle      (leg)
    #        |
    #        5 spine - 6 chest - 7 neck - 8 head
    #                     \- 9 arm - 10 hand - 11 finger (not shared)
    parents = np.array([-1, 0, 1, 2, 3, 1, 5, 6, 7, 6, 9, 10])
    points = np.array([1, 2, 3, 4, 5, 6, 8, 10])  # the shared joints (7, 9 and 11 are the rig's own)
    got = movable_joints(parents, points, legs=[2, 3, 4])
    assert got.tolist() == [5, 6, 7, 9]  # not the root, the pelvis (legs below), the legs, nor 8, 10, 11
    hinge = np.ones(12, dtype=bool)
    hinge[6] = False  # the chest with one rotation channel cannot take a turn
    assert movable_joints(parents, points, legs=[2, 3, 4], free=hinge).tolist() == [5, 7, 9]


def _random_tree(f: int, rng, rotations_seed: int):
    """The tree of the test above (parents, shared points, movers) with random local rotations and
    translations on ``f`` frames: (parents, points, movers, L (f, J, 3, 3), T (f, J, 3))."""
    from scipy.spatial.transform import Rotation

    parents = np.array([-1, 0, 1, 2, 3, 1, 5, 6, 7, 6, 9, 10])
    points = np.array([1, 2, 3, 4, 5, 6, 8, 10])
    movers = movable_joints(parents, points, legs=[2, 3, 4])
    J = parents.size
    L = Rotation.random(f * J, random_state=rotations_seed).as_matrix().reshape(f, J, 3, 3)
    return parents, points, movers, L, rng.normal(size=(f, J, 3))


def _turned_points(parents, points, movers, L, T, steps):
    """The shared points (f, n, 3) once ``turn`` has turned the movers by ``steps`` (f, q, 3)."""
    from mocap_retarget.core.kinematics import forward_kinematics
    from mocap_retarget.method.refine import turn

    Lt = L.copy()
    turn(Lt, forward_kinematics(parents, L, T)[0], parents, movers, steps)
    return forward_kinematics(parents, Lt, T)[1][:, points]


def _central_differences(residuals, f: int, q: int):
    """The Jacobian (f, m, 3q) of ``residuals`` (steps (f, q, 3) -> (f, m)) by central differences,
    and the residuals at no step (f, m)."""
    h = 1e-6
    r = residuals(np.zeros((f, q, 3)))
    Jac = np.empty(r.shape + (3 * q,))
    for c in range(3 * q):
        e = np.zeros((f, q, 3))
        e[:, c // 3, c % 3] = h
        Jac[:, :, c] = (residuals(e) - residuals(-e)) / (2 * h)
    return Jac, r


def _assert_normal_equations(JtJ, Jtr, Jac, r):
    assert np.allclose(JtJ, np.swapaxes(Jac, 1, 2) @ Jac, atol=1e-7 * np.abs(JtJ).max())
    assert np.allclose(Jtr[..., 0], (np.swapaxes(Jac, 1, 2) @ r[..., None])[..., 0], atol=1e-7 * np.abs(Jtr).max())


def test_normal_equations_are_those_of_the_residuals_finite_differences_give():
    """J^T J and J^T r of :func:`normal_equations` against the Jacobian of the pair residuals taken
    by central differences of :func:`turn` (world-frame turns about each mover), on the tree of
    the test above with random rotations: 2 frames, every pair of the shared joints."""
    from mocap_retarget.core.kinematics import forward_kinematics
    from mocap_retarget.method.refine import below, normal_equations

    rng = np.random.default_rng(3)
    f = 2
    parents, points, movers, L, T = _random_tree(f, rng, 4)
    a, b = np.triu_indices(points.size, 1)
    under = below(parents)
    Du, Dv = under[np.ix_(movers, points[a])], under[np.ix_(movers, points[b])]
    sw = np.sqrt(rng.uniform(0.2, 1.0, size=(f, a.size)))
    delta = rng.uniform(0.5, 3.0, size=(f, a.size))

    def residuals(steps):
        P = _turned_points(parents, points, movers, L, T, steps)
        return sw * (np.linalg.norm(P[:, a] - P[:, b], axis=-1) - delta)

    Jac, r = _central_differences(residuals, f, movers.size)
    X = forward_kinematics(parents, L, T)[1]
    JtJ, Jtr = normal_equations(X, points, movers, a, b, Du, Dv, sw, delta)
    assert np.abs(Jac).max() > 0.1  # the turns move the pairs
    _assert_normal_equations(JtJ, Jtr, Jac, r)


def test_side_equations_are_those_of_the_residuals_finite_differences_give():
    """The rows :func:`side_equations` adds, against the Jacobian of its residuals (a point on the
    wrong side of the frontal plane, or nearer it than the margin: ``w (side * s - margin)``; 0
    on the source's side) taken by central differences of :func:`turn`; the plane's normal held
    as it is (it is the rig's pelvis and hips, which the stage does not turn)."""
    from mocap_retarget.core.kinematics import forward_kinematics
    from mocap_retarget.method.refine import SIDE_MARGIN, below, side_equations
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(5)
    f = 3
    parents, points, movers, L, T = _random_tree(f, rng, 6)
    normal = Rotation.random(f, random_state=7).apply([0.0, 0.0, 1.0])
    X = forward_kinematics(parents, L, T)[1]
    P = X[:, points]
    dist = np.einsum("fnk,fk->fn", P - P[:, :1], normal)
    # the source's sides: half the points on the other side (active), half well on the same one
    want = np.where(rng.random(dist.shape) < 0.5, -1.0, 1.0) * np.sign(dist) * rng.uniform(0.2, 0.6, dist.shape)
    want[:, 0] = 0.0
    sw = rng.uniform(0.5, 1.5, size=dist.shape)
    held = (want, sw, normal, below(parents)[np.ix_(movers, points)], 0)

    def residuals(steps):
        Q = _turned_points(parents, points, movers, L, T, steps)
        d = np.einsum("fnk,fk->fn", Q - Q[:, :1], normal)
        return sw * np.minimum(0.0, np.sign(want) * d - SIDE_MARGIN * np.abs(want))

    q = movers.size
    Jac, r = _central_differences(residuals, f, q)
    JtJ, Jtr = side_equations(X, points, movers, held, np.zeros((f, 3 * q, 3 * q)), np.zeros((f, 3 * q, 1)))
    assert (r < 0).sum() >= 3 and np.abs(Jac).max() > 0.1  # some points are held, and the turns move them
    _assert_normal_equations(JtJ, Jtr, Jac, r)


def _random_pairs(f: int, seed: int):
    """The random tree (:func:`_random_tree`) posed on ``f`` frames, with every pair of its shared
    points weighted and given a target: (the generator, for what a test draws next, positions X
    (f, J, 3), points, movers, the pairs' ends a and b, ``below``'s (J, J), square-root weights
    and targets (f, m))."""
    from mocap_retarget.core.kinematics import forward_kinematics
    from mocap_retarget.method.refine import below

    rng = np.random.default_rng(seed)
    parents, points, movers, L, T = _random_tree(f, rng, 12)
    X = forward_kinematics(parents, L, T)[1]
    a, b = np.triu_indices(points.size, 1)
    sw = np.sqrt(rng.uniform(0.2, 1.0, size=(f, a.size)))
    delta = rng.uniform(0.5, 3.0, size=(f, a.size))
    return rng, X, points, movers, a, b, below(parents), sw, delta


def test_the_compiled_steps_are_numpys_with_and_without_the_sides():
    """:func:`~mocap_retarget.method._fastrefine.refine_steps` (the stage's kernel: each pair's
    blocks alone, Cholesky) gives :func:`~mocap_retarget.method.refine._step`'s damped steps on
    the random tree, with and without side rows; and a pair no mover changes adds nothing."""
    from mocap_retarget.method._fastrefine import pair_movers, point_movers, refine_steps
    from mocap_retarget.method.refine import DAMPING, SIDE_MARGIN, _step
    from scipy.spatial.transform import Rotation

    f = 40
    rng, X, points, movers, a, b, under, sw, delta = _random_pairs(f, 11)
    Du, Dv = under[np.ix_(movers, points[a])], under[np.ix_(movers, points[b])]
    normal = Rotation.random(f, random_state=13).apply([0.0, 0.0, 1.0])
    P = X[:, points]
    dist = np.einsum("fnk,fk->fn", P - P[:, :1], normal)
    want = np.where(rng.random(dist.shape) < 0.5, -1.0, 1.0) * np.sign(dist) * rng.uniform(0.2, 0.6, dist.shape)
    ssw = np.where(rng.random(dist.shape) < 0.3, 0.0, rng.uniform(0.5, 1.5, size=dist.shape))
    U = under[np.ix_(movers, points)]
    for held in (None, (want, ssw, normal, U, 0)):
        expected = _step(X, points, movers, a, b, Du, Dv, sw, delta, held)
        kernel_held = None if held is None else (want, ssw, normal, 0, point_movers(U))
        got = refine_steps(X, points, movers, a, b, pair_movers(Du, Dv), sw, delta, kernel_held, SIDE_MARGIN, DAMPING)
        assert np.abs(expected).max() > 0.05  # steps that move
        assert np.allclose(got, expected, rtol=0, atol=1e-9 * np.abs(expected).max())
    ptr, idx, sgn = pair_movers(Du, Dv)
    assert np.array_equal(np.diff(ptr), (Du ^ Dv).sum(axis=0))  # each pair's movers: above one end only
    assert np.array_equal(sgn > 0, Du[idx, np.repeat(np.arange(a.size), np.diff(ptr))])


def test_the_compiled_steps_in_threads_are_the_same_steps():
    """refine_steps with the keyframes split over threads: each keyframe's step is its own, so the
    same numbers as in one thread, with and without side rows."""
    from mocap_retarget.method._fastrefine import pair_movers, point_movers, refine_steps
    from mocap_retarget.method.refine import DAMPING, SIDE_MARGIN

    f = 301
    rng, X, points, movers, a, b, under, sw, delta = _random_pairs(f, 5)
    pairs = pair_movers(under[np.ix_(movers, points[a])], under[np.ix_(movers, points[b])])
    normal = np.tile([0.0, 0.0, 1.0], (f, 1))
    want = rng.uniform(-0.6, 0.6, size=(f, points.size))
    ssw = rng.uniform(0.0, 1.5, size=(f, points.size))
    for held in (None, (want, ssw, normal, 0, point_movers(under[np.ix_(movers, points)]))):
        one = refine_steps(X, points, movers, a, b, pairs, sw, delta, held, SIDE_MARGIN, DAMPING)
        for jobs in (2, 3):
            assert np.array_equal(refine_steps(X, points, movers, a, b, pairs, sw, delta, held, SIDE_MARGIN,
                                               DAMPING, jobs), one)


def test_the_compiled_rotation_vectors_are_rodrigues():
    """The kernel's rotation matrices of rotation vectors (tiny, ordinary, near pi) are numpy's
    Rodrigues matrices, and rotations."""
    from mocap_retarget.method._fastrefine import rotvec_matrices
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(2)
    w = np.concatenate([rng.normal(size=(300, 3)) * s for s in (1e-10, 1e-5, 0.3, 1.0)]
                       + [rng.normal(size=(300, 3))])
    w[-300:] *= (np.pi - 1e-6) / np.linalg.norm(w[-300:], axis=1, keepdims=True)
    R = rotvec_matrices(w)
    assert np.allclose(R, Rotation.from_rotvec(w).as_matrix(), rtol=0, atol=1e-12)
    assert R.shape == (1500, 3, 3)


@pytest.mark.parametrize("bad", [-1, 1.5, True])
def test_a_bad_refine_is_a_one_line_error(bad):
    with pytest.raises(TargetError, match="refine"):
        RetargetOptions(refine=bad)


def test_the_command_line_takes_refine_and_refuses_a_negative_one(tmp_path):
    from mocap_retarget import write_bvh

    src = tmp_path / "src.bvh"
    write_bvh(_cut(read_bvh(shared("cmu_12_01_walk.bvh")), 40), src)
    rig = shared("pymo_av_8walk_xyz.bvh")
    out = tmp_path / "out.bvh"
    ok = subprocess.run([sys.executable, "-m", "mocap_retarget", "retarget", str(src), "--target", str(rig),
                         "--refine", "1", "-o", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert ok.returncode == 0, ok.stderr
    assert read_bvh(out).n_frames == 40
    bad = subprocess.run([sys.executable, "-m", "mocap_retarget", "retarget", str(src), "--target", str(rig),
                          "--refine", "-1", "-o", str(tmp_path / "bad.bvh")], capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "--refine -1: must be a whole number >= 0" in bad.stderr, bad.stderr  # a usage error
    assert len(bad.stderr.strip().splitlines()) == 1, bad.stderr
    assert "Traceback" not in bad.stderr and not (tmp_path / "bad.bvh").exists()


def test_the_contact_fade_is_the_solves():
    import inspect

    from mocap_retarget.method import refine, solver

    assert inspect.signature(solver.solve_sequence).parameters["contact_range"].default == refine.CONTACT_RANGE


def test_the_floor_script_finds_what_no_output_on_the_rigs_bones_beats():
    """``scripts/distance_floor.py``: its per-frame search over the rig's rotations ends at or
    below both outputs' errors on the same frames, and above zero (the rig's bones cannot give
    every target distance), CMU 12 onto PyMO's rig on 6 frames."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import distance_floor

    copy, method, floor = distance_floor.measure("cmu_12_01_walk.bvh", "pymo_av_8walk_xyz.bvh", 6)
    assert 0.5 * copy < floor <= method < copy, (copy, method, floor)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_clips_of_one_two_and_three_frames_onto_a_rig(n):
    """No keyframes to step between on one frame (the stage then leaves it: it divided by zero), two
    and three frames take it."""
    src = _cut(read_bvh(shared("cmu_12_01_walk.bvh")), n)
    res = retarget(src, make_target(src, target=read_bvh(shared("pymo_av_8walk_xyz.bvh"))))
    assert res.motion.n_frames == n and np.isfinite(res.motion.values).all()


def test_a_pair_the_rig_does_not_reach_swings_no_arm():
    """H36M's walk holds its left wrist 0.14-0.15 of the stature from its hip, where the 60-joint
    file's rig posed alike has 0.08-0.10: pulled there against the pairs that oppose it, the arm
    swung in and out at the walk's pace (the left hand and its fingers 1.32x rotation copy's
    jitter, the clip 1.13x). Out of reach, the pair gives way but for its slow part."""
    src = read_bvh(ROOT / "tests" / "fixtures" / "h36m17_walk.bvh")
    target = make_target(src, target=read_bvh(shared("pybvh_test3_60j_mixed_orders.bvh")))
    res, copy = retarget(src, target), retarget(src, target, options=RetargetOptions(method="copy"))
    names = res.motion.skeleton.names
    hand = [i for i, n in enumerate(names) if n.startswith("LeftHand")]
    ours = jitter(res.motion.positions()[:, hand], 1.0, src.frame_time)[1]
    theirs = jitter(copy.motion.positions()[:, hand], 1.0, src.frame_time)[1]
    assert ours <= 1.25 * theirs, ours / theirs


def test_pairs_in_contact_or_on_target_keep_the_full_step():
    """:func:`refine._within_reach` changes nothing where every pair is held in contact by the
    source, nor where every pair is at its target."""
    from mocap_retarget.method.refine import _Reach, _within_reach

    rng = np.random.default_rng(3)
    K, m = 7, 4
    X = rng.normal(size=(K, 5, 3))
    points, a, b = np.arange(5), np.array([0, 1, 2, 3]), np.array([4, 4, 0, 1])
    dist = np.linalg.norm(X[:, a] - X[:, b], axis=-1)
    sw = np.full((K, m), 0.7)
    full = rng.normal(size=(K, 2, 3))

    def steps_at(_, weights):  # a step that moves with the weights, as the real one does
        return full * (weights / sw).mean(axis=1)[:, None, None]

    far = dist + 1.0  # every pair a whole unit from its target
    held = _within_reach(full, steps_at, X, points, a, b, sw, far, _Reach(0.01, 1.0, np.ones((K, m))))
    assert np.allclose(held, full)
    at = _within_reach(full, steps_at, X, points, a, b, sw, dist, _Reach(0.01, 1.0, np.zeros((K, m))))
    assert np.allclose(at, full)
    loose = _within_reach(full, steps_at, X, points, a, b, sw, far, _Reach(0.01, 1.0, np.zeros((K, m))))
    assert not np.allclose(loose, full)  # out of reach and in no contact: the step's fast part gives way


@pytest.fixture(scope="module")
def pymo_onto_60j():
    """PyMO's walk onto the 60-joint file, with and without the stage: its hands pass its hips
    for a few tenths of a second each stride."""
    src = read_bvh(shared("pymo_av_8walk_xyz.bvh"))
    target = make_target(src, target=read_bvh(shared("pybvh_test3_60j_mixed_orders.bvh")))
    return (src, target, retarget(src, target, options=RetargetOptions(refine=3)),
            retarget(src, target, options=RetargetOptions(refine=0)))


def test_a_contact_between_keyframes_is_kept_on_the_frames_between_them(pymo_onto_60j):
    """On the frames between the stage's keyframes where the source's key joints touch, the
    written clip's contact error (read and posed by the tests' own reader) is no larger with the
    stage than as the fit and the feet left it. The keyframes' steps alone took it from 0.0150 to
    0.0155 of the stature there (the hand passing the hip got the average of its neighbours'
    steps); kept on every key of the contact, 0.0139."""
    import bvh_oracle as bo

    from mocap_retarget.bvh import format_bvh
    from mocap_retarget.measures import key_contacts as kc
    from mocap_retarget.method.refine import RATE

    src, _, on, off = pymo_onto_60j
    keys = kc.key_joints(src)
    S = bo.parse(format_bvh(src)).positions()
    h_src = kc.stature(S, src.skeleton.parents, keys)
    F = src.n_frames
    between = np.ones(F, dtype=bool)  # the stage's keyframes, as it spaces them
    between[np.round(np.linspace(0, F - 1, min(F, int(np.ceil((F - 1) * src.frame_time * RATE)) + 1))).astype(int)] = False
    errors = []
    for res in (on, off):
        out = bo.parse(format_bvh(res.motion))
        pairs = res.side.joint_map.pairs
        out_keys = {r: out.names.index(pairs[src.skeleton.names[j]]) for r, j in keys.items()
                    if src.skeleton.names[j] in pairs}
        P = out.positions()
        per_frame, _, _ = kc.key_contact_error(S, keys, h_src, P, out_keys, kc.stature(P, out.parents, out_keys))
        touching = between & (per_frame > 0)
        assert touching.sum() >= 50
        errors.append(float(per_frame[touching].mean()))
    assert errors[0] <= errors[1], errors


def test_the_contacts_pass_gives_the_same_values_in_any_number_of_threads(pymo_onto_60j, monkeypatch):
    """Stage 10 with the contacts kept on every key (refine._contacts_kept), its keys in several
    chunks: the same numbers in one, two and three threads; and the pass ran (the clip is not the
    keyframes' steps alone)."""
    from mocap_retarget.method import refine

    src, target, _, _ = pymo_onto_60j
    captured = {}
    real = refine.refine_target

    def capture(*args, **kwargs):
        captured["args"] = args
        return real(*args, **kwargs)

    monkeypatch.setattr(refine, "refine_target", capture)
    retarget(src, target)
    monkeypatch.setattr(refine, "refine_target", real)
    monkeypatch.setattr(refine, "_CONTACT_KEYS", 64)  # several chunks
    args = captured["args"]
    one = refine.refine_target(*args, n_jobs=1).values
    for jobs in (2, 3):
        assert np.array_equal(refine.refine_target(*args, n_jobs=jobs).values, one)
    monkeypatch.setattr(refine, "_contacts_kept", lambda *a, **k: None)
    assert not np.allclose(refine.refine_target(*args, n_jobs=1).values, one)


def test_the_contacts_pass_turns_the_limbs_joints_not_only_their_last():
    """Stage 10's contacts pass turns the limbs: a collar, an upper arm, a forearm, a hand over its
    fingers, a neck; not a chest over both arms and the head (the pass's first form counted each
    mover as a branch apart from itself, and so left every joint with another below it to the
    trunk: a single arm's chain turned only at its forearm, a hand with fingers not at all)."""
    from mocap_retarget.method.refine import _trunk, below
    # 0 pelvis, 1 chest; left arm 2 collar, 3 upper arm, 4 forearm, 5 hand, 6-7 two fingers;
    # right arm 8 upper arm, 9 forearm (wrist); 10 neck, 11 head
    parents = np.array([-1, 0, 1, 2, 3, 4, 5, 5, 1, 8, 1, 10])
    under = below(parents)
    movers = np.arange(1, 12)
    ends = np.array([5, 9, 11])  # the wrists and the head
    trunk = dict(zip(movers.tolist(), _trunk(under, movers, ends).tolist()))
    assert trunk == {1: True, **{j: False for j in range(2, 12)}}
    # without the body's chain ends: a single chain has no branches apart
    chain = np.array([-1, 0, 1, 2, 3])
    assert not _trunk(below(chain), np.arange(1, 5)).any()
    # ... and a joint over two branches is the trunk's
    assert _trunk(under, movers).tolist()[0]

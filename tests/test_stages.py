"""Each stage of the per-clip pipeline on its own (method/: analysis, problem, reference, feet,
placement, fit, channels), and the pipeline as the list of them."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT, shared

from mocap_retarget import make_target, parse_bvh, read_bvh, retarget
from mocap_retarget.core.kinematics import euler_to_matrix
from mocap_retarget.core.motion import Motion
from mocap_retarget.rig.analysis import analyse, leg_ratio
from mocap_retarget.method.channels import channel_values
from mocap_retarget.method.feet import body_shift, hold_feet, lock_strength, planted_feet
from mocap_retarget.method.fit import body_joint, fit_target
from mocap_retarget.method.options import RetargetOptions
from mocap_retarget.method.placement import place
from mocap_retarget.method.problem import Solution, distance_problem, pose_problem, solve, solve_input
from mocap_retarget.rig.reference import copy_motion, reference_postures
from mocap_retarget.rig.sides import target_side

WALK = ROOT / "data" / "table1_walk.bvh"


def _cut(path, frames):
    text = path.read_bytes().decode().replace("\r\n", "\n")
    head, _, rest = text.partition("\nMOTION\n")
    lines = [s for s in rest.split("\n") if s.strip()]
    return parse_bvh(head + f"\nMOTION\nFrames: {frames}\n{lines[1]}\n" + "\n".join(lines[2:2 + frames]) + "\n",
                     path, check_with_bvhio=False)


@pytest.fixture(scope="module")
def walk():
    m = read_bvh(WALK)
    info = analyse(m)
    target = make_target(m, {"legs": 1.3}, analysis=info)
    return m, info, target


def _height(m):
    p = m.positions()
    return float(np.ptp(p @ analyse(m).parts.up, axis=1).max())


# ------------------------------------------------------------------------------ 1. analysis
def test_analyse_finds_bones_moving_links_and_parts():
    cmu = _cut(shared("cmu_02_01_walk.bvh"), 50)
    info = analyse(cmu)
    assert info.moving.tolist() == [True] + [False] * (cmu.skeleton.n_joints - 1)
    assert np.array_equal(info.bones, ~info.moving)
    assert len(info.parts.leg_chains) == 2 and np.allclose(info.parts.up, [0, 1, 0])


def test_analyse_finds_the_link_that_carries_the_body():
    bandai = _cut(shared("bandai_bow_old_001.bvh"), 50)
    bi = analyse(bandai)
    moving = [bandai.skeleton.names[j] for j in np.flatnonzero(bi.moving)]
    assert moving == ["joint_Root", "Hips"]  # the static root and the link that carries the body
    assert np.allclose(bi.parts.up, [0, 1, 0])  # from the motion, though the rest pose lies along x


def test_leg_ratio(walk):
    m, info, target = walk
    assert leg_ratio(m, info, target) == pytest.approx(1.3)  # every leg bone is scaled
    assert leg_ratio(m, info, make_target(m, {"arms": 2.0}, analysis=info)) == pytest.approx(1.0)


# ------------------------------------------------------------------------------ 2. distance problem
def test_distance_problem_merges_zero_bones_and_scales_paths():
    cmu = _cut(shared("cmu_02_01_walk.bvh"), 10)
    info = analyse(cmu)
    same = distance_problem(info, make_target(cmu, analysis=info))
    assert same.n_points == 21  # 31 joints, 10 zero-length bones merged
    reach = same.pi > 0
    assert np.allclose(same.ratio[reach], 1.0)
    legs = distance_problem(info, make_target(cmu, {"legs": 1.3}, analysis=info))
    assert legs.ratio[reach].max() == pytest.approx(1.3) and legs.ratio[reach].min() == pytest.approx(1.0)


# ------------------------------------------------------------------------------ 3. reference postures
def test_reference_postures(walk):
    m, info, target = walk
    ratio = leg_ratio(m, info, target)
    post = reference_postures(m, info, target, ratio)
    assert post.source.shape == post.copy.shape == (m.n_frames, m.skeleton.n_joints, 3)
    assert np.allclose(post.source, m.positions(), atol=1e-12)
    copy = copy_motion(m, info, target, ratio)
    assert np.allclose(post.copy, copy.positions(), atol=1e-9)  # the copy clip's FK is the copy posture
    lengths = np.linalg.norm(post.copy - post.copy[:, np.maximum(m.skeleton.parents, 0)], axis=-1)[:, 1:]
    assert np.allclose(lengths, target.bone_lengths()[1:], atol=1e-9)
    same = reference_postures(m, info, make_target(m, analysis=info), 1.0)
    assert np.allclose(same.copy, same.source, atol=1e-12)


# ------------------------------------------------------------------------------ 4. planted feet
def test_planted_feet_on_the_sample_walk(walk):
    m, info, target = walk
    strength = lock_strength(target_side(m, info, target, pose_problem), None, m.n_frames, foot_lock=True,
                             foot_strength=1.0)
    assert strength == 1.0
    # a uniform scale asks for no clean-up (bone ratios equal but for rounding)
    uniform = target_side(m, info, make_target(m, {"all": 1.2}, analysis=info), pose_problem)
    assert lock_strength(uniform, None, m.n_frames, foot_lock=True, foot_strength=1.0) < 1e-20
    plant = planted_feet(m, info, m.positions(), leg_ratio(m, info, target))
    assert plant.contacts.shape == (m.n_frames, 2)
    assert 0.3 < plant.contacts.mean() < 0.9  # a walk: each foot in contact for part of the cycle
    assert plant.contacts.any(axis=1).mean() > 0.9  # nearly always one foot down
    assert [foot[-1] for foot in plant.feet] == plant.toes
    assert np.allclose(plant.guide, 1.3 * m.positions()[:, plant.toes])  # the source's toes, scaled


# ------------------------------------------------------------------------------ 5. weighted problem, solve
def test_solve_input_weights_body_and_anchors():
    bandai = _cut(shared("bandai_bow_old_001.bvh"), 40)
    info = analyse(bandai)
    target = make_target(bandai, {"arms": 0.9}, analysis=info)
    problem = distance_problem(info, target)
    post = reference_postures(bandai, info, target, leg_ratio(bandai, info, target))
    setup = solve_input(problem, post, None, anchor=0.2, bone_weight=5.0, contact_weight=5.0, start="warm",
                        foot_weight=2.0, foot_strength=1.0, foot_blend_frames=3.0)
    root_point = problem.points.joint_point[bandai.skeleton.index("joint_Root")]
    assert not setup.body[root_point] and setup.body.sum() == problem.n_points - 1  # the static root is out
    m = int(setup.body.sum())
    assert setup.source.shape == setup.anchors.shape == (40, m, 3) and setup.mode == "warm_start"
    keep = np.flatnonzero(setup.body)
    bones = (problem.counts[np.ix_(keep, keep)] == 2) & (problem.pi[np.ix_(keep, keep)] > 0)
    assert np.allclose(setup.weights[bones], 5.0 * problem.pi[np.ix_(keep, keep)][bones])
    assert setup.contact_weight[problem.counts[np.ix_(keep, keep)] >= 4].min() == 5.0


def test_solve_on_the_own_skeleton_gives_the_source(walk):
    m, info, _ = walk
    target = make_target(m, analysis=info)
    problem = distance_problem(info, target)
    post = reference_postures(m, info, target, 1.0)
    setup = solve_input(problem, post, None, anchor=0.2, bone_weight=5.0, contact_weight=5.0, start="warm",
                        foot_weight=2.0, foot_strength=1.0, foot_blend_frames=3.0)
    sol = solve(setup, tol=1e-8)
    assert sol.converged.all()
    assert np.abs(sol.points - setup.source).max() < 1e-6 * _height(m)


# ------------------------------------------------------------------------------ 6. placement
def test_place_turns_an_unanchored_solution_back_and_moves_it_onto_the_copy(walk):
    m, info, target = walk
    problem = distance_problem(info, target)
    post = reference_postures(m, info, target, leg_ratio(m, info, target))
    ref = problem.points.to_points(post.copy)
    angle = np.deg2rad(40.0)
    R = euler_to_matrix(np.array([0.0, 40.0, 0.0]), "XYZ")
    assert abs(np.arccos((np.trace(R) - 1) / 2) - angle) < 1e-12
    turned = (ref - ref[:, :1]) @ R.T + 5.0  # turned about the root and moved away
    F = m.n_frames
    sol = Solution(turned, np.ones(problem.n_points, dtype=bool), ref, np.zeros(F, int), np.zeros(F), np.ones(F, bool))
    back = place(sol, anchored=False, smooth_frames=0.0)
    assert np.abs(back - ref).max() < 1e-9 * _height(m)
    kept = problem.points.to_joints(place(sol, anchored=True, smooth_frames=0.0))  # anchored: only moved
    assert np.allclose(kept[:, 0], post.copy[:, 0]) and not np.allclose(kept, post.copy, atol=1e-3)


# ------------------------------------------------------------------------------ 7-9. fit, feet, channels
def _copy(m, info, target):
    return copy_motion(m, info, target, leg_ratio(m, info, target))


def test_fit_reproduces_the_copy_and_keeps_bones_exact(walk):
    m, info, target = walk
    copy = _copy(m, info, target)
    post = reference_postures(m, info, target, leg_ratio(m, info, target))
    fitted = fit_target(copy, info, post.copy, mode="rotations", keep_legs=True)
    out = channel_values(fitted, copy, post.copy, mode="rotations", body=body_joint(info))
    assert np.abs(out.positions() - post.copy).max() < 1e-6 * _height(m)  # the copy's own rotations back
    noisy = post.copy + np.random.default_rng(0).normal(scale=0.01 * _height(m), size=post.copy.shape)
    out = channel_values(fit_target(copy, info, noisy, mode="rotations", keep_legs=False), copy, noisy,
                         mode="rotations", body=body_joint(info))
    p = out.positions()
    lengths = np.linalg.norm(p - p[:, np.maximum(m.skeleton.parents, 0)], axis=-1)[:, 1:]
    assert np.abs(lengths - target.bone_lengths()[1:]).max() < 1e-5  # exact, to the written precision


def test_positions_mode_channels_give_the_solved_positions(walk):
    m, info, target = walk
    copy = _copy(m, info, target)
    post = reference_postures(m, info, target, leg_ratio(m, info, target))
    solved = post.copy + 0.01 * np.sin(np.arange(m.n_frames))[:, None, None]
    fitted = fit_target(copy, info, solved, mode="positions", keep_legs=False)
    out = channel_values(fitted, copy, solved, mode="positions", body=body_joint(info))
    assert all(c[:3] == ("Xposition", "Yposition", "Zposition") for c in out.skeleton.channels)
    assert np.abs(out.positions() - solved).max() < 1e-9 * _height(m)


def test_hold_feet_stills_the_planted_feet(walk):
    m, info, target = walk
    ratio = leg_ratio(m, info, target)
    copy = _copy(m, info, target)
    post = reference_postures(m, info, target, ratio)
    plant = planted_feet(m, info, post.source, ratio)
    body = body_joint(info)
    before = channel_values(fit_target(copy, info, post.copy, mode="rotations", keep_legs=True), copy, post.copy,
                            mode="rotations", body=body).positions()
    fitted = fit_target(copy, info, post.copy, mode="rotations", keep_legs=True)
    shift = hold_feet(fitted, copy, info, plant, ratio, strength=1.0, blend=0.1, root_smooth=0.0)
    after = channel_values(fitted, copy, post.copy, mode="rotations", body=body, shift=shift).positions()
    up = info.parts.up

    def slide(p):  # toe speed over steps held still by the source (its toe slower than 0.2 leg/s)
        still = (plant.contacts[:-1] & plant.contacts[1:]) & (plant.hold > 0.999)
        d = np.diff(p[:, plant.toes], axis=0)
        d -= (d @ up)[..., None] * up
        return np.linalg.norm(d, axis=-1)[still].mean()

    assert slide(after) < 0.2 * slide(before)  # longer legs slide under the copy; held, they stand
    lengths = np.linalg.norm(after - after[:, np.maximum(m.skeleton.parents, 0)], axis=-1)[:, 1:]
    assert np.abs(lengths - target.bone_lengths()[1:]).max() < 1e-6


def test_pipeline_is_the_list_of_stages(walk):
    """retarget() equals the stages called by hand, byte for byte in the channel values."""
    m, info, target = walk
    opts = RetargetOptions()
    res = retarget(m, target, options=opts, analysis=info)
    ratio = leg_ratio(m, info, target)
    copy = copy_motion(m, info, target, ratio)
    problem = distance_problem(info, target)
    post = reference_postures(m, info, target, ratio)
    strength = lock_strength(target_side(m, info, target, pose_problem), problem, m.n_frames, foot_lock=True,
                             foot_strength=1.0)
    plant = planted_feet(m, info, post.source, ratio)
    post.copy[:, m.skeleton.subtree(body_joint(info))] += body_shift(
        post.copy, plant, strength=strength, blend_frames=opts.foot_blend / m.frame_time,
        smooth_frames=opts.root_smooth / m.frame_time)[:, None, :]
    setup = solve_input(problem, post, plant, anchor=opts.anchor, bone_weight=opts.bone_weight,
                        contact_weight=opts.contact_weight, start=opts.start, foot_weight=opts.foot_weight,
                        foot_strength=strength, foot_blend_frames=opts.foot_blend / m.frame_time,
                        temporal_weight=opts.anchor * opts.temporal / m.frame_time)
    sol = solve(setup, tol=opts.tol, max_iter=opts.max_iter)
    solved = problem.points.to_joints(place(sol, anchored=True, smooth_frames=opts.smooth / m.frame_time))
    fitted = fit_target(copy, info, solved, mode="rotations", keep_legs=True)
    shift = hold_feet(fitted, copy, info, plant, ratio, strength=strength, blend=opts.foot_blend,
                      root_smooth=opts.root_smooth)
    out = channel_values(fitted, copy, solved, mode="rotations", body=body_joint(info), shift=shift)
    assert np.array_equal(out.values, res.motion.values)
    assert isinstance(out, Motion) and np.array_equal(sol.iterations, res.iterations)
    baseline = retarget(m, target, options=RetargetOptions(method="copy"), analysis=info)
    assert np.array_equal(baseline.motion.values, copy.values)  # --method copy is stage 3's clip

"""The per-clip pipeline: :func:`retarget` runs the method's stages in order.

========================  ==============================  ===========================================
stage                     module                          hands on
========================  ==============================  ===========================================
0. the clip's steps       ``ops.steps``                   the source up to the range's end, mirrored (F', C)
1. analyse the source     ``rig.analysis``                realised offsets, bones, body parts
2. distance problem       :mod:`.problem`                 points, tau1/tau2, priorities (n, n)
3. reference postures     ``rig.sides`` (the side)        rotation copy's clip on the target (F, C);
                                                          FK of the source and the copy (F, J, 3)
4. planted feet           :mod:`.feet` / :mod:`.contacts` planted mask and lowest joint (F, K)
5. weighted solve         :mod:`.problem` / :mod:`.solver` solved points of the body (F, m, 3)
6. placement              :mod:`.placement`               target joint positions (F, J, 3)
7. fit rotations          :mod:`.fit`                     local rotations on the target (F, k, 3, 3)
8. feet                   :mod:`.feet`                    legs turned, body shifted (F, 3)
9. channel values         :mod:`.channels`                the output clip (F, C)
10. refine (another rig)  :mod:`.refine`                  its upper body re-solved on its bones (F, C)
11. the clip's steps      :mod:`mocap_retarget.ops`       the range, the rate; in place or root motion (K, C')
========================  ==============================  ===========================================

Stages 0 and 11 are the clip's own steps (``RetargetOptions.frames``, ``fps``, ``mirror``;
``in_place``, ``root_motion``; :mod:`mocap_retarget.ops.steps` says what runs where, and why):
the stages between see the prepared clip as the source, and none of them knows the steps exist.

Stages 7-9 read only the target side: rotation copy's clip on the target skeleton (its rotations
fix each joint's twist and its angles the Euler branch) and the target's analysis, so a target
with other joints than the source needs another stage 3 (a copy through a joint map), not other
fit, feet or channel stages.

``method="copy"`` stops after rotation copy (the target side's
:attr:`~mocap_retarget.rig.sides.TargetSide.copy`): the baseline.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .. import _jit
from ..core.motion import Motion
from ..core.skeleton import Skeleton
from ..ops.steps import finish, prepare
from ..rig.analysis import SourceAnalysis, analyse
from .channels import channel_values
from .distances import DistanceProblem
from .feet import body_shift, hold_feet, lock_strength, planted_feet
from .fit import body_joint, fit_target
from .options import RetargetOptions
from .placement import place
from .problem import hip_points, pose_problem, solve, solve_input, with_touches
from ..rig.sides import RigTarget, target_side

__all__ = ["RetargetResult", "retarget", "rotation_copy"]


@dataclass
class RetargetResult:
    """Output of :func:`retarget`: the new clip and what the solve did.

    Attributes
    ----------
    motion : Motion
        The retargeted clip.
    iterations : ndarray, shape (F,), int
    stress : ndarray, shape (F,)
    converged : ndarray, shape (F,), bool
    seconds : dict of str to float
        Wall time of each stage.
    problem : DistanceProblem or None
        The distance problem (None for rotation copy).
    leg_ratio : float
        Target / source leg length.
    analysis : SourceAnalysis
        The source's.
    target : Skeleton
        The output's skeleton.
    side : TargetSide
        The target's side (:mod:`mocap_retarget.rig.sides`): its analysis, the joints the two
        share, the copy.
    source : Motion or None
        The source as the output's frames see it: mirrored, its range at the output's rate (the
        source itself without steps). ``iterations``, ``stress``, ``converged`` are on those frames.
    retargeted : Motion or None
        The output before its travel step (in place, root motion): ``motion`` itself without it.
    copy : Motion or None
        Rotation copy on the target, on the output's frames (the baseline the report measures).

    Examples
    --------
    >>> from mocap_retarget import RetargetResult, make_target, read_bvh, retarget
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> result = retarget(walk, make_target(walk, {"legs": 1.3}))
    >>> isinstance(result, RetargetResult), result.motion.n_frames, result.iterations.shape
    (True, 360, (360,))
    >>> round(result.leg_ratio, 6), bool(result.converged.all()), result.problem is not None
    (1.3, True, True)
    >>> sorted(result.seconds)[:3]
    ['fit', 'fk', 'place']
    """

    motion: Motion
    iterations: np.ndarray
    stress: np.ndarray
    converged: np.ndarray
    seconds: dict[str, float] = field(default_factory=dict)
    problem: DistanceProblem | None = None
    leg_ratio: float = 1.0
    analysis: SourceAnalysis | None = None
    target: Skeleton | None = None
    side: object = None
    source: Motion | None = None
    retargeted: Motion | None = None
    copy: Motion | None = None


def retarget(motion: Motion, target: Skeleton, mode: str | None = None,
             options: RetargetOptions | None = None,
             progress: Callable[[int], None] | None = None,
             analysis: SourceAnalysis | None = None) -> RetargetResult:
    """Retarget a clip onto a target skeleton.

    Parameters
    ----------
    motion : Motion
        Source clip.
    target : Skeleton or RigTarget
        From :func:`~mocap_retarget.rig.target.make_target`: the source's joints and channels
        with other offsets, or another character's rig and the joint map (a plain
        :class:`Skeleton` with other joints is taken as a rig, its joints matched automatically);
        or a kind of target of one's own, which gives its side
        (:func:`~mocap_retarget.rig.sides.target_side`).
    mode : {'rotations', 'positions'}, optional
        Output kind; overrides ``options.mode`` when given (default: ``options.mode``).
    options : RetargetOptions, optional
    progress : callable, optional
        Called with the number of frames finished since the last call.
    analysis : SourceAnalysis, optional
        Reuse an earlier :func:`~mocap_retarget.rig.analysis.analyse` of ``motion`` (not
        reused when stage 0 changes the clip).

    Returns
    -------
    RetargetResult
        ``.motion`` is the retargeted clip; iterations, stress and convergence per frame.

    Notes
    -----
    The call leaves the process as it found it (no malloc tuning: the command line and the batch
    workers enter :func:`mocap_retarget.cli.heap.heap_kept` for that).

    Examples
    --------
    >>> from mocap_retarget import make_target, read_bvh, retarget
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> result = retarget(walk, make_target(walk, {"legs": 1.3}))
    >>> result.motion.n_frames == walk.n_frames, bool(result.converged.all())
    (True, True)
    """
    opts = (options or RetargetOptions()).with_mode(mode)
    clock: dict[str, float] = {}
    t0 = time.perf_counter()
    # 0. the clip's own steps before the retarget: the source up to the range's end, mirrored
    source, kept = prepare(motion, frames=opts.frames, fps=opts.fps, mirror=opts.mirror, up=opts.up)
    if source is not motion:
        motion, analysis = source, None
    F = motion.n_frames
    # 1. analyse the source: real bones, moving links, body parts
    info = analysis or analyse(motion, up=opts.up)
    # 3. rotation copy on the target: the baseline, and the fit's reference rotations (the
    #    target's side: the source's skeleton rescaled, or another rig through a joint map)
    jobs = int(opts.n_jobs) if opts.n_jobs is not None else _jit.default_jobs(F)
    side = target_side(motion, info, target, pose_problem, n_jobs=jobs)
    if opts.method == "copy":
        if progress:
            progress(F)
        return _finished(RetargetResult(side.copy, np.zeros(F, dtype=np.int64), np.zeros(F), np.ones(F, dtype=bool),
                                        leg_ratio=side.ratio, analysis=info, target=side.skeleton, side=side,
                                        source=motion), kept, opts)
    # 2. the distance problem of the two skeletons
    problem = with_touches(side.problem(), side.source_info)
    strength = lock_strength(side, problem, F, foot_lock=opts.foot_lock, foot_strength=opts.foot_strength)
    # 3-5. reference postures (FK of source and copy), planted feet, the weighted problem solved
    #    (the solve's problem may hold more points: the source's fingers a rig lacks)
    solve_problem = with_touches(side.solve_problem(), side.source_info)
    solution, planted = _solve(motion, side, solve_problem, strength, opts, jobs, clock, t0)
    if progress:
        progress(F)
    with _timed(clock, "place"):  # 6. placed on rotation copy, the correction low-passed
        placed = place(solution, anchored=opts.anchor > 0, smooth_frames=opts.smooth / motion.frame_time, n_jobs=jobs)
        solution.points = solution.reference = None  # each stage's arrays freed once the next has read them
        solved = side.joints(placed, solve_problem)
        del placed
    with _timed(clock, "fit"):
        # 7. rotations fitted on the target skeleton
        fitted = fit_target(side.copy, side.info, solved, mode=opts.mode, keep_legs=planted is not None,
                            targets=side.fit_targets, n_jobs=jobs)
        if opts.mode != "positions" and not fitted.moving_links:
            solved = None  # stage 9 reads the solution only there
        # 8. feet: the body shifted and the legs turned so the planted feet stand still
        shift = None
        if planted is not None:
            shift = hold_feet(fitted, side.copy, side.info, planted, side.ratio, strength=strength,
                              blend=opts.foot_blend, root_smooth=opts.root_smooth, n_jobs=jobs)
        # 9. channel values
        out = channel_values(fitted, side.copy, solved, mode=opts.mode, body=body_joint(side.info), shift=shift,
                             n_jobs=jobs)
    with _timed(clock, "refine"):  # 10. onto another rig: its upper body re-solved on its own bones
        if problem.target_joints is not None:  # (refine_target's own first test: the module loaded where needed)
            from .refine import refine_target

            out = refine_target(out, motion, problem, side.info, opts, n_jobs=jobs)
    return _finished(RetargetResult(out, solution.iterations, solution.stress, solution.converged, clock, problem,
                                    side.ratio, info, side.skeleton, side, source=motion), kept, opts)


def _finished(result: RetargetResult, kept, opts: RetargetOptions) -> RetargetResult:
    """Stage 11, the clip's own steps after the solve: the output's frames kept (the range, the
    rate), then its travel taken out or carried by a root (on the output's own up axis)."""
    on_frames = kept.frames(result.source)
    result.copy = kept.clip(result.side.copy)
    result.retargeted = kept.clip(result.motion)
    result.source = kept.clip(result.source)
    if not kept.everything:
        result.iterations, result.stress, result.converged = (
            np.asarray(a)[on_frames] for a in (result.iterations, result.stress, result.converged))
    result.motion = finish(result.retargeted, in_place=opts.in_place, root_motion=opts.root_motion,
                           up=result.side.info.parts.up)
    return result


def _solve(motion, side, problem, strength, opts, jobs, clock, t0):
    """Stages 3-5: reference postures, planted feet, the weighted problem solved.

    Returns the :class:`~.problem.Solution` and the :class:`~.contacts.FootContacts` on the
    target's feet (None when the feet are not held); the (F, J, 3) postures and the solve's input
    are freed on return.
    """
    postures = side.postures(motion, n_jobs=jobs)
    clock["fk"] = time.perf_counter() - t0
    planted = None
    if strength > 0:
        planted = side.feet(planted_feet(motion, side.source_info, postures.source, side.ratio,
                                         toes=side.toe_sources()))
        # the reference (and so the solution) walks on feet that stand still
        shift = body_shift(postures.copy, planted, strength=strength, blend_frames=opts.foot_blend / motion.frame_time,
                           smooth_frames=opts.root_smooth / motion.frame_time)
        for j in side.skeleton.subtree(body_joint(side.info)):  # in place, joint by joint (no copy of the subtree)
            postures.copy[:, j] += shift
    postures = side.solve_postures(postures)
    with _timed(clock, "solve"):
        setup = solve_input(problem, postures, planted, anchor=opts.anchor, bone_weight=opts.bone_weight,
                            contact_weight=opts.contact_weight, start=opts.start, foot_weight=opts.foot_weight,
                            foot_strength=strength, foot_blend_frames=opts.foot_blend / motion.frame_time,
                            release=True, temporal_weight=_temporal_weight(opts, motion.frame_time),
                            hips=hip_points(problem, side.source_info))
        del postures
        solution = solve(setup, method=opts.solver, tol=opts.tol, max_iter=opts.max_iter, n_jobs=jobs,
                         overwrite=True, both_ways=opts.both_ways and problem.target_joints is not None)
    return solution, planted


def _temporal_weight(opts: RetargetOptions, frame_time: float) -> float:
    """The solve's pull towards the previous frame's correction (:attr:`RetargetOptions.temporal`),
    per frame: ``anchor * temporal / frame_time``, a time constant in seconds, so the same motion
    is smoothed alike at any frame rate."""
    return opts.anchor * opts.temporal / frame_time if frame_time > 0 else 0.0


@contextmanager
def _timed(clock: dict[str, float], stage: str):
    t = time.perf_counter()
    try:
        yield
    finally:
        clock[stage] = time.perf_counter() - t


def rotation_copy(motion: Motion, target: Skeleton | RigTarget, analysis: SourceAnalysis | None = None) -> RetargetResult:
    """The baseline: source rotations on the target's offsets, translation scaled by the leg ratio
    (:func:`retarget` with ``method="copy"``)."""
    return retarget(motion, target, options=RetargetOptions(method="copy"), analysis=analysis)

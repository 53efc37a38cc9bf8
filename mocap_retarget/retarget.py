"""The per-clip pipeline: target skeleton, per-frame distance solve, placement, rotation fit.

``retarget(motion, target)`` runs, for a whole clip at once (arrays batched over frames):

1. forward kinematics of the source: joint positions (F, J, 3), local rotations;
2. the skeleton-independent distance problem (:mod:`.distances`): zero-length bones merged,
   links that move over time (a root's child carrying the translation) cut from the tree;
3. the per-frame weighted-stress solve (:mod:`.solver`), frame 0 from the source posture, each
   next frame from the previous solution moved by the source's frame-to-frame motion;
4. placement: the root follows the source's root trajectory scaled by the leg-length ratio,
   the posture is turned (rigidly, about the root) to the source's orientation;
5. output: rotations fitted on the target skeleton (``mode="rotations"``: bone lengths exact)
   or the solved positions as position channels on every joint (``mode="positions"``).

``method="copy"`` is plain rotation copy (the source's rotation channels on the target's
offsets, root translation scaled by the leg ratio): the baseline the method is measured against.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .errors import SkeletonMismatchError, TargetError
from .kinematics import (fit_children, fit_rotations, fk_positions, forward_kinematics,
                         matrix_to_euler, world_rotation)
from .motion import Motion, frame_blocks, run_blocks
from .skeleton import GROUP_NAMES, POSITION_CHANNELS, BodyParts, Skeleton, find_body_parts, leg_length

__all__ = ["RetargetOptions", "make_target", "retarget", "rotation_copy", "SourceAnalysis", "analyse"]

MODES = ("rotations", "positions")
METHODS = ("distance", "copy")


@dataclass
class RetargetOptions:
    """Options of :func:`retarget`.

    Attributes
    ----------
    mode : {'rotations', 'positions'}
        Rotation channels fitted on the target skeleton (bones exact), or the solved positions.
    method : {'distance', 'copy'}
        The distance-geometry method, or plain rotation copy.
    solver : {'spectral', 'lbfgs'}
        'spectral' is the paper's non-monotone spectral gradient method.
    tol : float
        Relative gradient tolerance of each frame's solve.
    max_iter : int
        Iteration cap per frame; a frame that hits it is re-solved by the fallback method and,
        if still not converged, flagged in the report.
    start : {'warm', 'source'}
        'warm': previous frame's solution moved by the source's frame-to-frame motion (frame 0
        from the source posture); 'source': every frame from the source posture (the paper).
        With ``anchor > 0`` the postures moved are the anchors (rotation copy) instead.
    n_jobs : int or None
        Threads for the solve, forward kinematics, rotation fit and smoothing (None: all cores
        on clips of 2000 frames or more, else 1). Only the solve's results depend on it (each
        thread's chunk of frames is warm-started on its own); the other stages' do not.
    up : str or None
        Up axis ('y', 'z', ...); detected from the motion when None.
    anchor : float
        Weight mu of 1/2 mu ||x_i - c_i||^2 holding each point near the rotation copy's posture
        c where no distance asks otherwise (the stress has nearly flat directions: limb twists).
        0 switches it off (the paper's problem).
    contact_weight : float
        Extra priority of pairs at least three bones apart while the source holds them in
        contact (normalized distance D < 0.1, fading out by 0.2). 0: off.
    bone_weight : float
        Priority of bones, times the paper's (bones are exact in the output anyway).
    smooth : float
        Seconds: Gaussian low-pass of the method's correction of rotation copy (solved minus
        copy positions), which removes jumps between nearby minima. 0: off.
    foot_lock : bool
        Hold planted feet (planted in the source) still and feet above the floor: a rigid shift
        of the body, then two-bone IK on each leg; also anchors planted feet in the solve.
    foot_blend, foot_weight, foot_strength, root_smooth : float
        Fade time around planted runs (s), anchor weight of planted feet in the solve, fraction
        of the sliding removed, time scale (s) of the low-pass on the body shift.
    """

    mode: str = "rotations"
    method: str = "distance"
    solver: str = "spectral"
    tol: float = 1e-5
    max_iter: int = 2000
    start: str = "warm"
    n_jobs: int | None = None
    up: str | None = None
    anchor: float = 0.2
    contact_weight: float = 5.0
    bone_weight: float = 5.0
    smooth: float = 0.1
    foot_lock: bool = True
    foot_blend: float = 0.1
    foot_weight: float = 2.0
    foot_strength: float = 1.0
    root_smooth: float = 0.05

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise TargetError(f"mode {self.mode!r}: use one of {', '.join(MODES)}")
        if self.method not in METHODS:
            raise TargetError(f"method {self.method!r}: use one of {', '.join(METHODS)}")
        if not (self.tol > 0 and math.isfinite(self.tol)):
            raise TargetError(f"tolerance {self.tol!r} must be a positive number")
        if self.max_iter < 1:
            raise TargetError(f"max_iter {self.max_iter!r} must be at least 1")
        if self.start not in ("warm", "source"):
            raise TargetError(f"start {self.start!r}: use 'warm' or 'source'")
        for name in ("anchor", "contact_weight", "smooth", "foot_blend", "foot_weight", "root_smooth"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise TargetError(f"{name.replace('_', '-')} {v!r} must be a number >= 0")
        if not (math.isfinite(self.bone_weight) and self.bone_weight > 0):
            raise TargetError(f"bone-weight {self.bone_weight!r} must be a positive number")
        if not (0 <= self.foot_strength <= 1):
            raise TargetError(f"foot-strength {self.foot_strength!r} must be between 0 and 1")


# ------------------------------------------------------------------------------ source analysis
@dataclass
class SourceAnalysis:
    """What a clip's motion says about its skeleton.

    Attributes
    ----------
    offsets : ndarray, shape (J, 3)
        Offsets as the motion realises them (constant position channels replace OFFSET).
    bones : ndarray, shape (J,), bool
        Joints that end a real bone: not a root, not a link whose translation moves.
    moving : ndarray, shape (J,), bool
        Roots and joints whose position channels change over time.
    parts : BodyParts
    """

    offsets: np.ndarray
    bones: np.ndarray
    moving: np.ndarray
    parts: BodyParts


def analyse(motion: Motion, up: str | None = None) -> SourceAnalysis:
    """Realised offsets, real bones and body parts of a clip."""
    sk = motion.skeleton
    offsets = motion.realised_offsets()
    moving = motion.moving_links()
    bones = ~moving
    pose = None
    if motion.n_frames:
        f = 0 if motion.n_frames < 3 else motion.n_frames // 2  # FK of that frame alone
        pose = Motion(motion.skeleton, motion.values[f:f + 1], motion.frame_time).positions()[0]
    parts = find_body_parts(sk, offsets, up=up, bones=bones, pose=pose)
    return SourceAnalysis(offsets, bones, moving, parts)


# ------------------------------------------------------------------------------ target skeleton
def _check_factor(label: str, value) -> float:
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise TargetError(f"scale factor for {label!r} is not a number: {value!r}") from None
    if not (math.isfinite(f) and f > 0):
        raise TargetError(f"scale factor for {label!r} must be a positive number, got {value!r}")
    return f


def make_target(motion: Motion, scales: dict[str, float] | None = None,
                bone_scales: dict[str, float] | None = None, target: Motion | Skeleton | None = None,
                analysis: SourceAnalysis | None = None) -> Skeleton:
    """The target skeleton: the source's, with other bone lengths.

    Parameters
    ----------
    motion : Motion
        The source clip.
    scales : dict of str to float
        Factor per body-part group (``spine``, ``legs``, ``arms``, ``head``, ``hips``,
        ``shoulders``, ``all``); factors of overlapping groups multiply.
    bone_scales : dict of str to float
        Factor per bone, named by the joint the bone ends at.
    target : Motion or Skeleton, optional
        Take every offset from another file's skeleton with the same joint names and tree.
    analysis : SourceAnalysis, optional
        Reuse an earlier :func:`analyse` of ``motion``.

    Returns
    -------
    Skeleton
        Source joint names, tree and channels, with the target's offsets (as the target's
        motion realises them) and End Sites.

    Raises
    ------
    TargetError, SkeletonMismatchError
    """
    sk = motion.skeleton
    info = analysis or analyse(motion)
    offsets = info.offsets.copy()
    end_sites = {k: v.copy() for k, v in sk.end_sites.items()}
    if target is not None:
        tsk = target.skeleton if isinstance(target, Motion) else target
        only_src = sorted(set(sk.names) - set(tsk.names))
        only_tgt = sorted(set(tsk.names) - set(sk.names))
        if only_src or only_tgt:
            parts = []
            if only_src:
                parts.append("only in source: " + ", ".join(only_src[:12]) + (" ..." if len(only_src) > 12 else ""))
            if only_tgt:
                parts.append("only in target: " + ", ".join(only_tgt[:12]) + (" ..." if len(only_tgt) > 12 else ""))
            raise SkeletonMismatchError("target skeleton's joints differ from the source's (" + "; ".join(parts) + ")")
        order = [tsk.index(n) for n in sk.names]
        tparent = [tsk.parents[k] for k in order]
        for j, (n, tp) in enumerate(zip(sk.names, tparent)):
            src_parent = sk.names[sk.parents[j]] if sk.parents[j] >= 0 else None
            tgt_parent = tsk.names[tp] if tp >= 0 else None
            if src_parent != tgt_parent:
                raise SkeletonMismatchError(
                    f"joint {n!r} has parent {src_parent!r} in the source but {tgt_parent!r} in the target")
        toff = target.realised_offsets() if isinstance(target, Motion) else tsk.offsets
        toff = toff[order]
        keep = info.moving  # roots and moving links: their offsets are not bones
        offsets = np.where(keep[:, None], offsets, toff)
        end_sites = {}
        for j in sk.end_sites:
            k = order[j]
            end_sites[j] = tsk.end_sites.get(k, sk.end_sites[j]).copy()
    factor = np.ones(sk.n_joints)
    for group, value in (scales or {}).items():
        g = group.lower()
        f = _check_factor(group, value)
        if g not in GROUP_NAMES:
            raise TargetError(f"unknown group {group!r}: use one of {', '.join(GROUP_NAMES)}")
        joints = info.parts.groups.get(g, [])
        if not joints:
            found = [n for n in GROUP_NAMES if info.parts.groups.get(n)]
            raise TargetError(f"this skeleton has no {g!r} group (found: {', '.join(found) or 'none'}; "
                              "use --scale-bone JOINT=FACTOR)")
        factor[joints] *= f
    for name, value in (bone_scales or {}).items():
        f = _check_factor(name, value)
        if name not in sk.names:
            raise TargetError(f"unknown joint {name!r} for --scale-bone")
        j = sk.index(name)
        if not info.bones[j]:
            raise TargetError(f"joint {name!r} does not end a bone (it is a root or moves freely)")
        factor[j] *= f
    factor[info.moving] = 1.0
    offsets = offsets * factor[:, None]
    # roots and moving links are no bones: their OFFSET stays as written (channels replace it)
    offsets[info.moving] = sk.offsets[info.moving]
    for j in end_sites:
        end_sites[j] = end_sites[j] * factor[j]
    return Skeleton(list(sk.names), sk.parents.copy(), offsets, list(sk.channels), end_sites)


# ------------------------------------------------------------------------------ helpers
def _angles(matrices: np.ndarray, order: str, near: np.ndarray) -> np.ndarray:
    """Euler angles for a joint's rotation channels, near the source's values."""
    if len(order) == 3 and len(set(order)) == 3:
        return matrix_to_euler(matrices, order, near_deg=near)
    # fewer (or repeated) axes: complete to three distinct axes, keep the channels' ones
    full = "".join(dict.fromkeys(order + "ZXY"))[:3]
    full_near = np.zeros(matrices.shape[:-2] + (3,))
    for k, a in enumerate(order):
        if a in full:
            full_near[..., full.index(a)] = near[..., k]
    ang = matrix_to_euler(matrices, full, near_deg=full_near)
    return np.stack([ang[..., full.index(a)] for a in order], axis=-1)


def _kabsch_about(points: np.ndarray, reference: np.ndarray, centre: int) -> np.ndarray:
    """Rotate each frame of ``points`` about point ``centre`` onto ``reference`` (least squares).

    points, reference : (F, n, 3). Returns the rotated points, shape (F, n, 3).
    """
    a = points - points[:, centre:centre + 1]
    b = reference - reference[:, centre:centre + 1]
    H = np.einsum("fni,fnj->fij", b, a)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.ones(U.shape[:-1])
    D[:, 2] = np.where(d == 0, 1.0, d)
    R = (U * D[:, None, :]) @ Vt
    return points[:, centre:centre + 1] + np.einsum("fij,fnj->fni", R, a)


def _output_skeleton(motion: Motion, target: Skeleton, mode: str) -> Skeleton:
    """The target skeleton with the output's channels: the source's layout in ``rotations``
    mode; position channels (then the rotation ones) on every joint in ``positions`` mode."""
    if mode != "positions":
        return target
    src = motion.skeleton
    return target.with_channels([POSITION_CHANNELS + tuple(c for c in src.channels[j] if c.endswith("rotation"))
                                 for j in range(src.n_joints)])


def _put_angles(values: np.ndarray, out_sk: Skeleton, motion: Motion, joints, rotations: np.ndarray,
                a: int, b: int) -> None:
    """Write the Euler angles of ``joints`` for frames ``a:b`` into ``values`` (F, C).

    ``rotations`` (b - a, len(joints), 3, 3) are their local rotations; the angles are those
    nearest to the source's values (continuous curves)."""
    src = motion.skeleton
    for i, j in enumerate(joints):
        order = src.rotation_order(j)
        if not order:
            continue
        ang = _angles(rotations[:, i], order, motion.rotation_angles(j, a, b))
        cols = out_sk.channel_columns(j)
        for k, axis in enumerate(order):
            values[a:b, cols[axis + "rotation"]] = ang[:, k]


def _put_translations(values: np.ndarray, out_sk: Skeleton, trans: np.ndarray) -> None:
    """Write the local translations (F, J, 3) into the position channels of ``values``."""
    for j in range(out_sk.n_joints):
        cols = out_sk.channel_columns(j)
        for axis, name in enumerate(POSITION_CHANNELS):
            if name in cols:
                values[:, cols[name]] = trans[:, j, axis]


def _written_rotations(written: Motion) -> np.ndarray:
    """Local rotations (F, J, 3, 3) as the written angles give them, joint by joint."""
    out = np.empty((written.n_frames, written.skeleton.n_joints, 3, 3))
    for j in range(written.skeleton.n_joints):
        out[:, j] = written.local_rotation(j)
    return out


def _kept_joints(sk: Skeleton, info: SourceAnalysis, moving_links: list[int], lock: bool, mode: str) -> np.ndarray:
    """Joints whose fitted rotations are needed after the fit (the others go straight to Euler
    angles block by block): the legs and feet with their ancestors for the foot lock, the
    moving links' parents with theirs, every joint in ``positions`` mode. Sorted (parents first)."""
    if mode == "positions":
        return np.arange(sk.n_joints)
    need: set[int] = set()
    if lock:
        for chain in info.parts.leg_chains:
            need.update(int(j) for j in chain)
        need.add(_body_joint(info))
    need.update(int(sk.parents[j]) for j in moving_links)
    keep: set[int] = set()
    for j in need:
        keep.update(sk.path_to_root(j))
    return np.array(sorted(keep), dtype=np.int64)


def _sub_tree(parents: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of each joint among ``keep`` (J,) (-1 if not kept), and the parents (k,) of the kept
    joints in those indices (``keep`` holds every kept joint's ancestors, sorted)."""
    sub = np.full(len(parents), -1, dtype=np.int64)
    sub[keep] = np.arange(keep.size)
    return sub, np.array([sub[parents[j]] if parents[j] >= 0 else -1 for j in keep], dtype=np.int64)


# ------------------------------------------------------------------------------ pipeline
@dataclass
class RetargetResult:
    """Output of :func:`retarget`: the new clip and what the solve did.

    Attributes
    ----------
    motion : Motion
    iterations : ndarray, shape (F,), int
    stress : ndarray, shape (F,)
    converged : ndarray, shape (F,), bool
    seconds : dict of str to float
        Wall time of each stage.
    problem : object
        The :class:`~mocap_retarget.distances.DistanceProblem` (None for rotation copy).
    """

    motion: Motion
    iterations: np.ndarray
    stress: np.ndarray
    converged: np.ndarray
    seconds: dict[str, float] = field(default_factory=dict)
    problem: object = None
    leg_ratio: float = 1.0
    analysis: SourceAnalysis | None = None
    target: Skeleton | None = None


def _leg_ratio(motion: Motion, info: SourceAnalysis, target: Skeleton) -> float:
    src = leg_length(motion.skeleton, info.parts, info.offsets)
    tgt = leg_length(motion.skeleton, info.parts, target.offsets)
    return tgt / src if src > 0 else 1.0


def rotation_copy(motion: Motion, target: Skeleton, analysis: SourceAnalysis | None = None) -> RetargetResult:
    """The baseline: source rotations on the target's offsets, translation scaled by the leg ratio."""
    info = analysis or analyse(motion)
    ratio = _leg_ratio(motion, info, target)
    values = motion.values.copy()
    sk = motion.skeleton
    for j in range(sk.n_joints):
        cols = sk.channel_columns(j)
        for axis, name in enumerate(POSITION_CHANNELS):
            if name in cols:
                if info.moving[j]:
                    values[:, cols[name]] *= ratio
                else:
                    values[:, cols[name]] = target.offsets[j, axis]
    out = Motion(target, values, motion.frame_time)
    F = motion.n_frames
    return RetargetResult(out, np.zeros(F, dtype=np.int64), np.zeros(F), np.ones(F, dtype=bool),
                          leg_ratio=ratio, analysis=info, target=target)


def retarget(motion: Motion, target: Skeleton, mode: str | None = None,
             options: RetargetOptions | None = None,
             progress: Callable[[int], None] | None = None,
             analysis: SourceAnalysis | None = None) -> RetargetResult:
    """Retarget a clip onto a target skeleton.

    Parameters
    ----------
    motion : Motion
        Source clip.
    target : Skeleton
        Target skeleton from :func:`make_target` (same joints and channels as the source).
    mode : {'rotations', 'positions'}, optional
        Output kind; overrides ``options.mode`` when given (default: ``options.mode``).
    options : RetargetOptions, optional
    progress : callable, optional
        Called with the number of frames finished since the last call.
    analysis : SourceAnalysis, optional
        Reuse an earlier :func:`analyse` of ``motion``.

    Returns
    -------
    RetargetResult
        ``.motion`` is the retargeted clip; iterations, stress and convergence per frame.

    Notes
    -----
    The conversion runs inside :func:`mocap_retarget.heap_kept`: glibc's malloc thresholds are
    raised so that the large arrays it frees are reused (within the conversion and by the next
    ones) instead of being handed back and faulted in again. The process keeps that memory; see
    :mod:`mocap_retarget._heap`.
    """
    from ._heap import heap_kept

    with heap_kept():  # freed arrays reused within the conversion and by the next ones (see ._heap)
        return _retarget(motion, target, mode, options, progress, analysis)


def _retarget(motion: Motion, target: Skeleton, mode: str | None = None,
              options: RetargetOptions | None = None,
              progress: Callable[[int], None] | None = None,
              analysis: SourceAnalysis | None = None) -> RetargetResult:
    """The body of :func:`retarget`."""
    from . import _jit, distances, solver

    opts = options or RetargetOptions()
    if mode is not None and mode != opts.mode:
        opts = RetargetOptions(**{**opts.__dict__, "mode": mode})
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    info = analysis or analyse(motion, up=opts.up)
    if opts.method == "copy":
        res = rotation_copy(motion, target, info)
        if progress:
            progress(motion.n_frames)
        return res
    sk = motion.skeleton
    F, J = motion.n_frames, sk.n_joints
    ratio = _leg_ratio(motion, info, target)
    jobs = int(opts.n_jobs) if opts.n_jobs is not None else _jit.default_jobs(F)
    # rotation copy on the target skeleton (the reference for placement and orientation) and the
    # source, by forward kinematics block by block (blocks in ``jobs`` threads): no (F, J, 3, 3)
    # array of rotations is kept
    src_t_local = motion.local_translations()
    static = info.bones
    src_pos, copy_pos = np.empty((F, J, 3)), np.empty((F, J, 3))

    def fk_block(a, b):
        r = motion.local_rotations(a, b)
        src_pos[a:b] = fk_positions(sk.parents, r, src_t_local[a:b])
        copy_t = src_t_local[a:b].copy()
        copy_t[:, static] = target.offsets[static]
        copy_t[:, info.moving] *= ratio
        copy_pos[a:b] = fk_positions(sk.parents, r, copy_t)

    run_blocks(fk_block, frame_blocks(F, J, n_jobs=jobs), jobs)
    del src_t_local
    times["fk"] = time.perf_counter() - t0

    # distance problem over real bones: moving links are cut from the tree
    parents_d = np.where(info.bones, sk.parents, -1)
    len1 = np.where(info.bones, np.linalg.norm(info.offsets, axis=1), 0.0)
    len2 = np.where(info.bones, np.linalg.norm(target.offsets, axis=1), 0.0)
    problem = distances.build_problem(parents_d, len1, len2)
    foot_strength = opts.foot_strength * cleanup_strength(len1, len2) if opts.foot_lock else 0.0
    pm = problem.points
    lock = bool(foot_strength > 0 and info.parts.leg_chains and F > 1)
    planted = _planted_feet(motion, info, src_pos) if lock else None  # for the anchors and the lock

    t1 = time.perf_counter()
    src_pts = np.ascontiguousarray(pm.to_points(src_pos))
    copy_pts = np.ascontiguousarray(pm.to_points(copy_pos))
    W = problem.pi.copy()
    if opts.bone_weight != 1.0:
        W[problem.counts == 2] *= opts.bone_weight
    kw = {}
    if opts.anchor > 0:
        anchor_pts, mu = copy_pts, opts.anchor
        if lock and opts.foot_weight > 0:
            anchor_pts, mu = _planted_anchors(motion, info, copy_pos, pm, opts, foot_strength, planted)
        kw.update(start=anchor_pts, anchor_weight=mu, mode="warm_start" if opts.start == "warm" else "start")
    else:
        kw.update(mode="warm" if opts.start == "warm" else "start")
    if opts.contact_weight > 0:
        far = problem.counts >= 4
        kw.update(contact_weight=np.where(far, opts.contact_weight, 0.0),
                  inv_tau=np.divide(1.0, problem.tau1, out=np.zeros_like(problem.tau1), where=problem.tau1 > 0))
    # the main body: the tree (component) with the most points is solved; the others (a static
    # root above a moving link, as Bandai's joint_Root) share no weighted pair with it and
    # follow rotation copy, so they are left out of the solve
    comp = _components(pm.point_parents)
    main = np.bincount(comp).argmax() if comp.size else 0
    in_main = comp == main
    ratio_m = problem.ratio
    if not in_main.all():
        keep = np.flatnonzero(in_main)
        pair = np.ix_(keep, keep)
        src_pts, W, ratio_m = np.ascontiguousarray(src_pts[:, keep]), W[pair], ratio_m[pair]
        for key in ("contact_weight", "inv_tau"):
            if key in kw:
                kw[key] = kw[key][pair]
        if "start" in kw:
            kw["start"] = np.ascontiguousarray(kw["start"][:, keep])
        if isinstance(kw.get("anchor_weight"), np.ndarray):
            kw["anchor_weight"] = np.ascontiguousarray(kw["anchor_weight"][:, keep])
    sol = solver.solve_sequence(src_pts, ratio_m, W, tol=opts.tol, max_iter=opts.max_iter,
                                method=opts.solver, n_jobs=jobs, **kw)
    times["solve"] = time.perf_counter() - t1
    if progress:
        progress(F)

    t2 = time.perf_counter()
    ref_pts = copy_pts
    del copy_pos, kw, src_pts
    if opts.anchor > 0:
        del anchor_pts, mu
    centre_point = int(np.flatnonzero(in_main)[0])
    main_pts = sol.X
    if opts.anchor <= 0:  # unanchored solutions drift in orientation: turn them back onto the source's
        main_pts = _kabsch_about(main_pts, ref_pts[:, in_main], 0)
    pts = ref_pts.copy()
    pts[:, in_main] = main_pts + (ref_pts[:, centre_point:centre_point + 1] - main_pts[:, :1])
    if opts.smooth > 0 and F > 2:
        # the method's correction of rotation copy varies slowly: low-pass it in time
        pts = ref_pts + gaussian_smooth(pts - ref_pts, opts.smooth / motion.frame_time, n_jobs=jobs)
    solved = pm.to_joints(pts)
    times["place"] = time.perf_counter() - t2

    t3 = time.perf_counter()
    # local translations: target offsets on bones; moving links and roots follow the solution
    trans = np.broadcast_to(target.offsets, (F, J, 3)).copy()
    # block by block from the source's rotations, fitted in place of them; the translations
    # used while fitting (moving links as solved) and the children each joint follows are those
    # of the whole clip. The joints nothing needs afterwards go straight to Euler angles; the
    # rotations of the others (legs, feet and their ancestors for the foot lock) are kept, so no
    # (F, J, 3, 3) array is held in rotations mode.
    moving_links = [j for j in np.flatnonzero(info.moving) if sk.parents[j] >= 0]
    moved = _moving_translations(motion, solved, trans, moving_links)
    children = fit_children(sk.parents, target.offsets, moved, varying=info.moving)
    keep = _kept_joints(sk, info, moving_links, lock, opts.mode)
    sub, parents_k = _sub_tree(sk.parents, keep)
    others = [j for j in range(J) if sub[j] < 0]
    out_sk = _output_skeleton(motion, target, opts.mode)
    values = np.zeros((F, out_sk.n_channels))
    local_k = np.empty((F, keep.size, 3, 3))
    blocks = frame_blocks(F, J, n_jobs=jobs)

    def fit_block(a, b):
        r = motion.local_rotations(a, b)
        fit_rotations(sk.parents, target.offsets, solved[a:b], r, translations=moved[a:b], out=r,
                      children=children, n_jobs=1)
        local_k[a:b] = r[:, keep]
        _put_angles(values, out_sk, motion, others, r[:, others], a, b)

    run_blocks(fit_block, blocks, jobs)
    del moved
    for j in np.flatnonzero(info.moving & (sk.parents < 0)):
        trans[:, j] = solved[:, j]
    for j in moving_links:  # translation in the parent's frame, from the parent's world rotation
        p = sk.parents[j]
        trans[:, j] = np.einsum("fba,fb->fa", world_rotation(parents_k, local_k, sub[p]), solved[:, j] - solved[:, p])
    if lock:
        local_k, shift = _lock_feet(motion, info, target, local_k, keep, trans, ratio, opts.foot_blend,
                                    foot_strength, opts.root_smooth, planted)
        if opts.mode == "positions" or moving_links:  # the solution is read again below
            body = _body_joint(info)
            solved = solved.copy()
            solved[:, sk.subtree(body)] += shift[:, None, :]
    run_blocks(lambda a, b: _put_angles(values, out_sk, motion, keep, local_k[a:b], a, b), blocks, jobs)
    del local_k
    _put_translations(values, out_sk, trans)
    written = Motion(out_sk, values, motion.frame_time)  # (a view of the values as written so far)
    if opts.mode == "positions":
        w_r, _ = forward_kinematics(sk.parents, _written_rotations(written), trans)
        for j in range(J):
            p = sk.parents[j]
            t = solved[:, j] if p < 0 else np.einsum("fba,fb->fa", w_r[:, p], solved[:, j] - solved[:, p])
            cols = out_sk.channel_columns(j)
            for axis, name in enumerate(POSITION_CHANNELS):
                values[:, cols[name]] = t[:, axis]
    elif moving_links:
        # moving links were fitted with the rotations as computed; refresh with those written
        # (the parent's world rotation from the written angles, along its path only)
        for j in moving_links:
            p = sk.parents[j]
            if p >= 0:
                t = np.einsum("fba,fb->fa", written.world_rotation(p), solved[:, j] - solved[:, p])
                cols = out_sk.channel_columns(j)
                for axis, name in enumerate(POSITION_CHANNELS):
                    if name in cols:
                        values[:, cols[name]] = t[:, axis]
    times["fit"] = time.perf_counter() - t3
    out = Motion(out_sk, values, motion.frame_time)
    return RetargetResult(out, sol.iterations, sol.stress, sol.converged, times, problem, ratio, info, target)


#: proportion change (max relative bone-length change) from which the feet are fully cleaned up
CLEANUP_CHANGE = 0.01


def cleanup_strength(src_lengths: np.ndarray, tgt_lengths: np.ndarray) -> float:
    """How much foot clean-up a target asks for: 0 for the source's proportions, 1 from 1% change.

    Retargeting a clip to its own skeleton, or to a uniformly scaled copy of it, must give back
    the clip (scaled), so the clean-up of planted feet (which also removes the source's own foot
    sliding) ramps in smoothly as the largest change of proportions (bone-length ratio relative
    to the median ratio) grows from 0 to CLEANUP_CHANGE.
    """
    ok = (src_lengths > 0) & (tgt_lengths > 0)
    if not ok.any():
        return 0.0
    ratios = tgt_lengths[ok] / src_lengths[ok]
    change = float(np.max(np.abs(ratios / np.median(ratios) - 1.0)))
    u = min(change / CLEANUP_CHANGE, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _planted_feet(motion: Motion, info: SourceAnalysis, src_pos: np.ndarray):
    """Feet joints, planted mask (F, K), lowest joint (F, K), source leg length and floor."""
    from .metrics import floor_level, foot_joints, planted

    sk = motion.skeleton
    foot = foot_joints(sk, info.parts)
    leg_src = leg_length(sk, info.parts, info.offsets)
    floor_src = floor_level(src_pos, foot, info.parts.up)
    mask, lowest = planted(src_pos, foot, info.parts.up, leg_src, motion.frame_time, floor_src)
    return foot, mask, lowest, floor_src


def _planted_anchors(motion: Motion, info: SourceAnalysis, copy_pos: np.ndarray, pm,
                     opts: RetargetOptions, strength: float, planted) -> tuple[np.ndarray, np.ndarray]:
    """Anchor postures and weights (F, n) for the solve: rotation copy, with planted feet held.

    While a source foot is planted, the points of that foot are anchored (weight
    ``opts.foot_weight``, faded in and out) at the rotation copy's foot shifted to stand still.
    ``planted`` is :func:`_planted_feet` of the source.
    """
    from . import feet as ft

    foot, mask, lowest, _ = planted
    corr, weight = ft.lock_corrections(copy_pos, mask, lowest, info.parts.up,
                                       opts.foot_blend / motion.frame_time, with_weights=True)
    anchors = copy_pos.copy()
    mu = np.full((motion.n_frames, pm.n_points), opts.anchor)
    for k, joints in enumerate(foot):
        anchors[:, joints] += strength * corr[:, k, None, :]
        points = np.unique(pm.joint_point[joints])
        mu[:, points] = np.maximum(mu[:, points], strength * opts.foot_weight * weight[:, k, None])
    return np.ascontiguousarray(pm.to_points(anchors)), mu


def _body_joint(info: SourceAnalysis) -> int:
    """The joint whose translation carries the body: the last root or moving link (Bandai's Hips)."""
    return int(np.flatnonzero(info.moving)[-1]) if info.moving.any() else 0


def _lock_feet(motion: Motion, info: SourceAnalysis, target: Skeleton, local_k: np.ndarray, keep: np.ndarray,
               trans: np.ndarray, ratio: float, blend: float, strength: float, root_smooth: float,
               planted) -> tuple[np.ndarray, np.ndarray]:
    """Hold the feet where the source's are planted, and above the floor (see :mod:`.feet`).

    ``local_k`` (F, k, 3, 3) are the local rotations of the joints ``keep`` (k,) only: the legs,
    the feet and all their ancestors (sorted, so each joint's parent is kept before it).
    Returns the new rotations of those joints (F, k, 3, 3) and the world shift of the body
    (F, 3), which is also added to the body's translation in ``trans`` (F, J, 3) (in place).
    ``planted`` is :func:`_planted_feet` of the source.
    """
    from . import feet as ft

    sk = motion.skeleton
    up = info.parts.up
    sub, parents_k = _sub_tree(sk.parents, keep)
    trans_k = np.ascontiguousarray(trans[:, keep])
    foot, mask, lowest, floor_src = planted
    foot_k = [[int(sub[j]) for j in f] for f in foot]
    lowest_k = sub[lowest]
    # of the kept joints only, on the path (compiled or numpy) the whole skeleton would take
    pos = fk_positions(parents_k, local_k, trans_k, size=motion.n_frames * sk.n_joints)
    # 1. move the whole body so the planted feet stand still (no distance changes)
    shift = strength * ft.root_shift(pos, mask, lowest_k, up, blend / motion.frame_time)
    if root_smooth > 0:
        shift = gaussian_smooth(shift, root_smooth / motion.frame_time)
    body = _body_joint(info)
    p = parents_k[sub[body]]
    delta = shift if p < 0 else np.einsum("fba,fb->fa", world_rotation(parents_k, local_k, p), shift)
    trans[:, body] += delta
    trans_k[:, sub[body]] += delta
    pos += shift[:, None, :]
    # 2. what is left (double support, legs that disagree): two-bone IK on each leg
    corr = strength * ft.lock_corrections(pos, mask, lowest_k, up, blend / motion.frame_time)
    lengths = np.where(info.bones, np.linalg.norm(target.offsets, axis=1), 0.0)[keep]
    legs_k = [[int(sub[j]) for j in chain] for chain in info.parts.leg_chains]
    return ft.lock_feet(parents_k, local_k, trans_k, legs_k, lengths, corr, ratio * floor_src, up, foot_k,
                        lift=strength, positions=pos), shift


def _moving_translations(motion: Motion, solved: np.ndarray, trans: np.ndarray, links: list[int]) -> np.ndarray:
    """Local translations used while fitting: ``trans`` (target offsets), with the moving links
    ``links`` (non-root joints) as solved, in their parent's frame of the source's rotations
    (block by block)."""
    sk = motion.skeleton
    if not links:
        return trans
    out = trans.copy()
    for a, b in frame_blocks(motion.n_frames, sk.n_joints):
        for j in links:
            p = sk.parents[j]
            out[a:b, j] = np.einsum("fba,fb->fa", motion.world_rotation(p, a, b), solved[a:b, j] - solved[a:b, p])
    return out


def gaussian_smooth(x: np.ndarray, sigma: float, n_jobs: int | None = None) -> np.ndarray:
    """Gaussian low-pass along axis 0 (frames), ``sigma`` in frames, edges reflected.

    Parameters
    ----------
    x : ndarray, shape (F, ...)
    sigma : float
    n_jobs : int, optional
        Threads of the compiled convolution (default: up to 2 cores on long clips).

    Returns
    -------
    ndarray, shape (F, ...)
    """
    F = x.shape[0]
    if sigma <= 0 or F < 2:
        return x.copy()
    radius = int(min(max(1, round(3.0 * sigma)), F - 1))
    k = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    k /= k.sum()
    padded = np.concatenate([x[radius:0:-1], x, x[-2:-radius - 2:-1]], axis=0)
    from . import _jit

    if _jit.ready() and F >= 256:  # compiled (both cores on long clips): one pass, not k.size
        from ._fastkin import convolve_frames

        flat = padded.reshape(padded.shape[0], -1)
        jobs = min(2, os.cpu_count() or 1) if n_jobs is None else n_jobs
        return convolve_frames(flat, k, F, n_jobs=jobs).reshape(x.shape)
    out = np.zeros_like(x)
    for i, w in enumerate(k):
        out += w * padded[i:i + F]
    return out


def _components(parents: np.ndarray) -> np.ndarray:
    """Component (tree) index of each node of a forest, shape (n,)."""
    comp = np.empty(parents.size, dtype=np.int64)
    k = 0
    for i, p in enumerate(parents):
        if p < 0:
            comp[i] = k
            k += 1
        else:
            comp[i] = comp[p]
    return comp

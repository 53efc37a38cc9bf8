"""Stage 7, feet: hold the feet where the source's are planted, keep them above the floor.

The source's planted feet (:func:`planted_feet`, see :mod:`.contacts`) are anchored still in the
solve (:func:`planted_anchors`), and after the fit :func:`hold_feet` moves the whole body so they
stand still (rigidly: no distance changes), then corrects what is left on each leg. That last step
is a post-process on local rotations (bone lengths stay exact): for each leg, a two-bone inverse
kinematics (hip and knee rotations, the knee kept in its bend plane) moves the ankle by a
correction, and the ankle keeps its world orientation, so the whole foot moves rigidly.

* While the source foot is planted (:func:`mocap_retarget.method.contacts.planted`), the joint that is
  the source's lowest is held at one horizontal position: the mean of its positions over the
  run of frames where it is the lowest.
* Around each planted run the correction fades in and out over ``blend`` seconds (smoothstep).
* In every frame the lowest foot joint is lifted to the floor if it is below it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.body import foot_joints, leg_length
from ..core.filters import gaussian_smooth
from ..core.kinematics import (
    _matmul,
    _matvec,
    fk_positions,
    minimal_rotation,
    world_rotation,
)
from ..core.motion import Motion
from ..core.skeleton import Skeleton
from . import contacts
from .analysis import SourceAnalysis, bone_lengths
from .fit import Fitted, body_joint

__all__ = ["CLEANUP_CHANGE", "Planted", "lock_strength", "cleanup_strength", "planted_feet", "planted_anchors",
           "hold_feet", "lock_corrections", "root_shift", "two_bone_ik", "lock_feet"]

#: proportion change (max relative bone-length change) from which the feet are fully cleaned up
CLEANUP_CHANGE = 0.01


@dataclass
class Planted:
    """The source's planted feet, and how strongly the output holds them.

    Attributes
    ----------
    feet : list of list of int
        Per leg, the foot joints (ankle and below).
    mask : ndarray, shape (F, K), bool
        Frames where foot k is planted in the source.
    lowest : ndarray, shape (F, K), int
        Foot k's lowest joint in frame f.
    floor : float
        The source's floor height along ``up``.
    up : ndarray, shape (3,)
        The source's up axis.
    strength : float
        Fraction of the sliding removed (0 to 1).
    """

    feet: list[list[int]]
    mask: np.ndarray
    lowest: np.ndarray
    floor: float
    up: np.ndarray
    strength: float


def cleanup_strength(src_lengths: np.ndarray, tgt_lengths: np.ndarray) -> float:
    """How much foot clean-up a target asks for: 0 for the source's proportions, 1 from 1% change.

    Retargeting a clip to its own skeleton, or to a uniformly scaled copy of it, must give back
    the clip (scaled), so the clean-up of planted feet (which also removes the source's own foot
    sliding) ramps in smoothly as the largest change of proportions (bone-length ratio relative
    to the median ratio) grows from 0 to CLEANUP_CHANGE.

    Examples
    --------
    >>> import numpy as np
    >>> from mocap_retarget.method.feet import cleanup_strength
    >>> cleanup_strength(np.array([1.0, 2.0]), np.array([1.1, 2.2]))  # uniform scale
    0.0
    >>> cleanup_strength(np.array([1.0, 2.0]), np.array([1.3, 2.0]))
    1.0
    """
    ok = (src_lengths > 0) & (tgt_lengths > 0)
    if not ok.any():
        return 0.0
    ratios = tgt_lengths[ok] / src_lengths[ok]
    change = float(np.max(np.abs(ratios / np.median(ratios) - 1.0)))
    u = min(change / CLEANUP_CHANGE, 1.0)
    return u * u * (3.0 - 2.0 * u)


def lock_strength(info: SourceAnalysis, target: Skeleton, n_frames: int, *, foot_lock: bool,
                  foot_strength: float) -> float:
    """How strongly the feet are held: ``foot_strength`` times :func:`cleanup_strength`; 0 when
    the lock is off, the skeleton has no legs or the clip has fewer than 2 frames."""
    if not foot_lock or not info.parts.leg_chains or n_frames < 2:
        return 0.0
    return foot_strength * cleanup_strength(bone_lengths(info, info.offsets), bone_lengths(info, target.offsets))


def planted_feet(motion: Motion, info: SourceAnalysis, source_positions: np.ndarray, strength: float) -> Planted:
    """The source's planted feet (:func:`~mocap_retarget.method.contacts.planted`).

    Parameters
    ----------
    motion : Motion
    info : SourceAnalysis
    source_positions : ndarray, shape (F, J, 3)
    strength : float
        From :func:`lock_strength`.

    Returns
    -------
    Planted
    """
    sk = motion.skeleton
    foot = foot_joints(sk, info.parts)
    leg_src = leg_length(sk, info.parts, info.offsets)
    floor_src = contacts.floor_level(source_positions, foot, info.parts.up)
    mask, lowest = contacts.planted(source_positions, foot, info.parts.up, leg_src, motion.frame_time, floor_src)
    return Planted(foot, mask, lowest, floor_src, info.parts.up, strength)


def planted_anchors(copy_positions: np.ndarray, plant: Planted, points, anchor: float, foot_weight: float,
                    blend_frames: float) -> tuple[np.ndarray, np.ndarray]:
    """Anchor postures and weights for the solve: rotation copy, with planted feet held still.

    While a source foot is planted, the points of that foot are anchored (weight ``foot_weight``,
    faded in and out over ``blend_frames``) at the rotation copy's foot shifted to stand still.

    Parameters
    ----------
    copy_positions : ndarray, shape (F, J, 3)
        Rotation copy's postures.
    plant : Planted
    points : PointModel
        The distance problem's points.
    anchor : float
        Anchor weight of every other point.

    Returns
    -------
    anchors : ndarray, shape (F, n, 3)
    weights : ndarray, shape (F, n)
    """
    corr, weight = lock_corrections(copy_positions, plant.mask, plant.lowest, plant.up, blend_frames,
                                    with_weights=True)
    anchors = copy_positions.copy()
    mu = np.full((copy_positions.shape[0], points.n_points), anchor)
    for k, joints in enumerate(plant.feet):
        anchors[:, joints] += plant.strength * corr[:, k, None, :]
        pts = np.unique(points.joint_point[joints])
        mu[:, pts] = np.maximum(mu[:, pts], plant.strength * foot_weight * weight[:, k, None])
    return np.ascontiguousarray(points.to_points(anchors)), mu


def hold_feet(fitted: Fitted, reference: Motion, info: SourceAnalysis, plant: Planted, ratio: float, *,
              blend: float, root_smooth: float) -> np.ndarray:
    """Hold the feet where the source's are planted, and above the floor.

    Moves the whole body horizontally so the planted feet stand still (rigid, so no distance
    changes), low-passed over ``root_smooth`` seconds, then turns each leg by two-bone IK for
    what is left (double support) and to keep every foot above the floor (the source's scaled by
    ``ratio``), fading in and out over ``blend`` seconds.

    ``fitted.local`` (the kept joints: legs, feet and their ancestors) and the body's translation
    in ``fitted.translations`` are changed in place. ``reference`` is rotation copy on the target
    skeleton, ``info`` the target skeleton's bones and body parts.

    Returns
    -------
    ndarray, shape (F, 3)
        The world shift given to the body.
    """
    sk = reference.skeleton
    frame_time = reference.frame_time
    up = plant.up
    local_k, keep, trans = fitted.local, fitted.kept, fitted.translations
    sub, parents_k = fitted.index, fitted.kept_parents
    trans_k = np.ascontiguousarray(trans[:, keep])
    foot_k = [[int(sub[j]) for j in f] for f in plant.feet]
    lowest_k = sub[plant.lowest]
    strength = plant.strength
    # of the kept joints only, on the path (compiled or numpy) the whole skeleton would take
    pos = fk_positions(parents_k, local_k, trans_k, size=reference.n_frames * sk.n_joints)
    # 1. move the whole body so the planted feet stand still (no distance changes)
    shift = strength * root_shift(pos, plant.mask, lowest_k, up, blend / frame_time)
    if root_smooth > 0:
        shift = gaussian_smooth(shift, root_smooth / frame_time)
    body = body_joint(info)
    p = parents_k[sub[body]]
    delta = shift if p < 0 else np.einsum("fba,fb->fa", world_rotation(parents_k, local_k, p), shift)
    trans[:, body] += delta
    trans_k[:, sub[body]] += delta
    pos += shift[:, None, :]
    # 2. what is left (double support, legs that disagree): two-bone IK on each leg
    corr = strength * lock_corrections(pos, plant.mask, lowest_k, up, blend / frame_time)
    lengths = bone_lengths(info, sk.offsets)[keep]
    legs_k = [[int(sub[j]) for j in chain] for chain in info.parts.leg_chains]
    fitted.local = lock_feet(parents_k, local_k, trans_k, legs_k, lengths, corr, ratio * plant.floor, up, foot_k,
                             lift=strength, positions=pos)
    return shift


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open runs [a, b) of True values in a 1-D boolean array."""
    if mask.size == 0:
        return []
    m = np.concatenate(([False], mask, [False])).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def lock_corrections(positions: np.ndarray, planted: np.ndarray, lowest: np.ndarray, up: np.ndarray,
                     blend_frames: float, with_weights: bool = False):
    """Horizontal corrections of each foot that hold planted joints in place.

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
        Output positions before the lock.
    planted, lowest : ndarray, shape (F, K)
        The source's planted frames and lowest foot joint (see :func:`metrics.planted`).
    up : ndarray, shape (3,)
    blend_frames : float
        Fade-in/out length around planted runs, in frames.

    with_weights : bool
        Also return the fade weights.

    Returns
    -------
    ndarray, shape (F, K, 3)
        Horizontal correction to add to every joint of foot k in frame f.
    weights : ndarray, shape (F, K)
        1 in planted frames, fading to 0 around them (only with ``with_weights``).
    """
    F, K = planted.shape
    corr = np.zeros((F, K, 3))
    weight = np.zeros((F, K))
    for k in range(K):
        for a, b in _runs(planted[:, k]):
            # sub-runs where one joint is the lowest: hold that joint still
            seg = lowest[a:b, k]
            starts = np.concatenate(([0], np.flatnonzero(np.diff(seg)) + 1, [b - a]))
            for s, e in zip(starts[:-1], starts[1:]):
                j = seg[s]
                p = positions[a + s:a + e, j]
                if s == 0:
                    target = p.mean(axis=0)
                else:  # the lowest joint changed (heel off): continue from the last correction
                    target = p[0] + corr[a + s - 1, k]
                c = target - p
                corr[a + s:a + e, k] = c - (c @ up)[:, None] * up
            weight[a:b, k] = 1.0
            n = int(np.ceil(blend_frames))
            for i in range(1, n + 1):  # fade the run's end corrections out, both sides
                u = 1.0 - i / (n + 1)
                w = u * u * (3.0 - 2.0 * u)
                if a - i >= 0 and weight[a - i, k] < w:
                    weight[a - i, k] = w
                    corr[a - i, k] = corr[a, k]
                if b - 1 + i < F and weight[b - 1 + i, k] < w:
                    weight[b - 1 + i, k] = w
                    corr[b - 1 + i, k] = corr[b - 1, k]
    if with_weights:
        return corr * weight[..., None], weight
    return corr * weight[..., None]


def root_shift(positions: np.ndarray, planted: np.ndarray, lowest: np.ndarray, up: np.ndarray,
               blend_frames: float) -> np.ndarray:
    """Horizontal shift of the whole body that holds the planted feet still.

    The body moves rigidly, so no distance between joints changes. While feet are planted, the
    shift cancels the mean horizontal velocity of their lowest joints (double support: the
    mean of both); elsewhere it keeps its value. Planted weights fade over ``blend_frames``.

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
    planted, lowest : ndarray, shape (F, K)
    up : ndarray, shape (3,)
    blend_frames : float

    Returns
    -------
    ndarray, shape (F, 3)
        World-space shift to add to the body in each frame (0 in frame 0).
    """
    F, K = planted.shape
    shift = np.zeros((F, 3))
    if F < 2 or K == 0:
        return shift
    f = np.arange(F - 1)
    both = (planted[:-1] & planted[1:]).astype(np.float64)
    if blend_frames >= 2:
        both = np.minimum(both, gaussian_smooth(both, blend_frames / 3.0) * 1.5)
    vel = np.zeros((F - 1, K, 3))
    for k in range(K):
        j = lowest[:-1, k]
        d = positions[f + 1, j] - positions[f, j]
        vel[:, k] = d - (d @ up)[:, None] * up
    total = both.sum(axis=1)
    step = -(both[..., None] * vel).sum(axis=1) / np.maximum(total, 1.0)[:, None]
    shift[1:] = np.cumsum(step, axis=0)
    return shift


def two_bone_ik(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, target: np.ndarray):
    """New knee positions putting the ankle at ``target``, the knee kept in its bend plane.

    All arrays have shape (F, 3). Unreachable targets are clamped to the leg's reach.

    Returns
    -------
    knee_new, ankle_new : ndarray, shape (F, 3)
    """
    l1 = np.linalg.norm(knee - hip, axis=-1)
    l2 = np.linalg.norm(ankle - knee, axis=-1)
    d = target - hip
    dist = np.linalg.norm(d, axis=-1)
    lo = np.abs(l1 - l2) + 1e-9 * (l1 + l2)
    hi = (l1 + l2) * (1.0 - 1e-9)
    dist_c = np.clip(dist, lo, hi)
    u = np.where(dist[:, None] > 0, d / np.maximum(dist, 1e-300)[:, None], ankle - hip)
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    pole = (knee - hip) - np.sum((knee - hip) * u, axis=-1, keepdims=True) * u
    pn = np.linalg.norm(pole, axis=-1, keepdims=True)
    # straight leg: bend towards the current knee direction of the ankle line, else any normal
    fallback = np.cross(u, np.where(np.abs(u[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    pole = np.where(pn > 1e-9 * l1[:, None], pole / np.maximum(pn, 1e-300), fallback / np.linalg.norm(fallback, axis=-1, keepdims=True))
    a = (l1 ** 2 - l2 ** 2 + dist_c ** 2) / (2.0 * dist_c)
    h = np.sqrt(np.maximum(l1 ** 2 - a ** 2, 0.0))
    knee_new = hip + a[:, None] * u + h[:, None] * pole
    ankle_new = hip + dist_c[:, None] * u
    return knee_new, ankle_new


def lock_feet(parents: np.ndarray, local_r: np.ndarray, trans: np.ndarray, legs: list[list[int]],
              bone_lengths: np.ndarray, corrections: np.ndarray, floor: float, up: np.ndarray,
              feet: list[list[int]], lift: float = 1.0, positions: np.ndarray | None = None) -> np.ndarray:
    """Apply per-foot corrections (and the floor) to a leg's rotations by two-bone IK.

    Parameters
    ----------
    parents : ndarray, shape (J,)
    local_r : ndarray, shape (F, J, 3, 3)
        Local rotations (modified copy returned).
    trans : ndarray, shape (F, J, 3)
        Local translations.
    legs : list of list of int
        Each leg's chain from the hip joint down.
    bone_lengths : ndarray, shape (J,)
    corrections : ndarray, shape (F, K, 3)
        From :func:`lock_corrections`.
    floor : float
        Floor height along ``up``; foot joints are lifted to it.
    feet : list of list of int
        Each leg's foot joints (ankle and below), in the same order as ``legs``.
    lift : float
        Fraction of the depth below the floor to lift (1: onto the floor).
    positions : ndarray, shape (F, J, 3), optional
        Forward kinematics of ``local_r`` and ``trans``, if already computed. The world
        rotations of the few joints a leg needs are computed along their paths (no (F, J, 3, 3)
        array), before that leg's rotations change.

    Returns
    -------
    ndarray, shape (F, J, 3, 3)
        ``local_r``, modified in place: the legs are disjoint subtrees, so one forward
        kinematics serves them all.
    """
    out = local_r
    pos = positions if positions is not None else fk_positions(parents, out, trans)
    eye = np.eye(3)
    cache: dict[int, np.ndarray] = {}

    def world_of(j: int) -> np.ndarray:
        """World rotation (F, 3, 3) of joint j, from the root down (each joint's once). Not
        recursive: a closure that calls itself is a reference cycle, which would keep ``out``
        and the cache alive after the return until the garbage collector runs."""
        if j < 0:
            return np.broadcast_to(eye, (out.shape[0], 3, 3))
        path = []
        k = j
        while k >= 0 and k not in cache:
            path.append(k)
            k = int(parents[k])
        for k in reversed(path):
            p = int(parents[k])
            cache[k] = out[:, k].copy() if p < 0 else _matmul(cache[p], out[:, k])
        return cache[j]

    for k, chain in enumerate(legs):
        ends = [j for j in chain[1:] if bone_lengths[j] > 0]
        if len(ends) < 2:
            continue
        knee_j, ankle_j = ends[0], ends[1]
        r1, r2 = int(parents[knee_j]), int(parents[ankle_j])
        c = corrections[:, k].copy()
        # lift to the floor: the lowest foot joint after the horizontal correction
        h = (pos[:, feet[k]] @ up).min(axis=1)
        c += lift * np.maximum(0.0, floor - h)[:, None] * up
        moving = np.linalg.norm(c, axis=-1) > 0
        if not moving.any():
            continue
        hip_p, knee_p, ankle_p = pos[:, r1], pos[:, knee_j], pos[:, ankle_j]
        knee_n, ankle_n = two_bone_ik(hip_p, knee_p, ankle_p, ankle_p + c)
        q1 = minimal_rotation(knee_p - hip_p, knee_n - hip_p)
        thigh_child = _matvec(q1, ankle_p - knee_p)
        q2 = minimal_rotation(thigh_child, ankle_n - knee_n)
        q1 = np.where(moving[:, None, None], q1, eye)
        q2 = np.where(moving[:, None, None], q2, eye)
        # this leg's world rotations, all taken before any of its local rotations change
        w_p1, w_r1, w_p2, w_r2, w_pa, w_a = (world_of(int(j)) for j in (
            parents[r1], r1, parents[r2], r2, parents[ankle_j], ankle_j))
        # r1: world' = q1 world
        out[:, r1] = _matmul(_matmul(w_p1, q1, transpose_a=True), w_r1)
        # r2: world' = q2 q1 world; its parent's world (r1 or a zero-length joint under it) is q1 world
        q21 = _matmul(q2, q1)
        wp2 = _matmul(q1, w_p2)
        out[:, r2] = _matmul(_matmul(wp2, q21, transpose_a=True), w_r2)
        # the ankle keeps its world orientation: the foot moves rigidly
        wpa = _matmul(q21, w_pa)
        out[:, ankle_j] = _matmul(wpa, w_a, transpose_a=True)
    return out

"""Stages 4 and 8, feet: toes that stay where they landed while the source's foot is in contact.

The source's foot contacts (:func:`planted_feet`, detected by :mod:`.contacts` with hysteresis
and minimum durations) shape the solve: the reference walks on feet that stand still
(:func:`body_shift` of rotation copy's posture) and the feet in contact are anchored there
(:func:`planted_anchors`); after the fit, :func:`hold_feet` does the same to the output.

A post-process on local rotations (bone lengths stay exact), in three parts:

* a rigid horizontal shift of the whole body (:func:`root_shift`; no distance between joints
  changes) so the toes in contact move as the lock asks, high-passed so that over times longer
  than :data:`~.contacts.PATH_HOLD` seconds the body keeps to rotation copy's path (the shift
  does not drift), and an upward one where a foot would go below the floor (:func:`floor_lift`; the
  target's floor is where rotation copy's feet are lowest);
* for what is left (double support, legs that disagree), horizontal corrections of each foot
  (:func:`hold_corrections`): over every step touching a contact of the source
  (:mod:`.contacts`) the toe makes its own step, never longer than the source's
  toe's scaled by the leg ratio, and none while the source's toe is still; after the contact the
  correction blends out;
* two-bone inverse kinematics on each leg (:func:`lock_feet`: hip and knee rotations, the knee
  kept in its bend plane) moving the ankle by the correction while the ankle keeps its world
  orientation, so the whole foot moves rigidly and its heel rolls about the held toe;
* where the held joint is the ankle (a source whose foot is its ankle alone, onto a rig with
  toes: :attr:`~.contacts.FootContacts.flat`), the foot turned about the ankle so its toe stands
  still too (:func:`flat_feet`): the foot stays flat while the source's ankle is planted.
"""

from __future__ import annotations

import numpy as np

from .. import _jit
from ..rig.parts import foot_joints, leg_length, lowest_foot_height, toe_joints
from ..core.arrays import along, horizontal, median0, unique_ints
from ..core.filters import gaussian_smooth, smoothstep
from ..core.kinematics import (
    _matmul,
    _matvec,
    fk_positions,
    minimal_rotation,
    world_rotation,
)
from ..core.motion import Motion, frame_blocks, run_blocks
from . import contacts
from ..rig.analysis import SourceAnalysis, bone_lengths
from ..rig.sides import TargetSide
from .contacts import FootContacts, runs
from .fit import Fitted, body_joint

__all__ = ["CLEANUP_CHANGE", "lock_strength", "cleanup_strength", "planted_feet", "body_shift", "planted_anchors",
           "hold_feet", "held_steps", "hold_corrections", "root_shift", "floor_lift", "two_bone_ik", "lock_feet",
           "release_weights", "flat_feet", "KNEE_SOFT"]

#: proportion change (max relative bone-length change) from which the feet are fully cleaned up
CLEANUP_CHANGE = 0.01
#: the lock's soft knee near a straight leg, as a fraction of the shorter leg bone
#: (:func:`two_bone_ik`'s ``soft``; the floor is held exactly all the same, :func:`lock_feet`)
KNEE_SOFT = 0.1


def cleanup_strength(src_lengths: np.ndarray, tgt_lengths: np.ndarray) -> float:
    """How much foot clean-up a target asks for: 0 for the source's proportions, 1 from 1% change.

    Retargeting a clip to its own skeleton, or to a uniformly scaled copy of it, must give back
    the clip (scaled), so the clean-up of the feet (which also removes the source's own foot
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
    change = float(np.max(np.abs(ratios / float(median0(ratios)) - 1.0)))
    return smoothstep(min(change / CLEANUP_CHANGE, 1.0))


def lock_strength(side: TargetSide, problem, n_frames: int, *, foot_lock: bool, foot_strength: float) -> float:
    """How strongly the feet are held: ``foot_strength`` times :func:`cleanup_strength` of the
    bones the source and the target share (:meth:`~mocap_retarget.rig.sides.TargetSide.shared_bones`
    of the distance problem ``problem``); 0 when the lock is off, either skeleton has no legs or
    the clip has fewer than 2 frames."""
    if not foot_lock or not side.info.parts.leg_chains or not side.source_info.parts.leg_chains or n_frames < 2:
        return 0.0
    return foot_strength * cleanup_strength(*side.shared_bones(problem))


def planted_feet(motion: Motion, info: SourceAnalysis, source_positions: np.ndarray, ratio: float,
                 toes: list[int] | None = None) -> FootContacts:
    """The source's foot contacts as the lock uses them (:func:`~.contacts.foot_contacts`).

    Parameters
    ----------
    motion : Motion
    info : SourceAnalysis
    source_positions : ndarray, shape (F, J, 3)
    ratio : float
        Target / source leg length: how far the target's toes may move in a step.
    toes : list of int, optional
        For each foot, the source joint that makes its contacts (default: its toe; a target side
        gives its own, :meth:`~mocap_retarget.rig.sides.TargetSide.toe_sources`).

    Returns
    -------
    FootContacts
        On the source's feet (a target side puts them on the target's:
        :meth:`~mocap_retarget.rig.sides.TargetSide.feet`).
    """
    sk = motion.skeleton
    foot = foot_joints(sk, info.parts)
    leg_src = leg_length(sk, info.parts, info.offsets, info.bones)
    floor_src = contacts.floor_level(source_positions, foot, info.parts.up)
    return contacts.foot_contacts(source_positions, foot, toe_joints(foot) if toes is None else toes, info.parts.up,
                                  leg_src, motion.frame_time, floor_src, ratio)


def body_shift(positions: np.ndarray, plant: FootContacts, *, strength: float, blend_frames: float,
               smooth_frames: float, toes: list[int] | None = None) -> np.ndarray:
    """Horizontal shift of the whole body that keeps the toes in contact where the lock wants them.

    :func:`root_shift` times ``strength``, high-passed over ``plant.path_hold`` seconds (over longer
    times the body keeps to the path it had: it does not drift), low-passed over ``smooth_frames``
    (Gaussian sigmas).

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
        Postures on the target skeleton (rotation copy before the solve, the fitted output after).
    plant : FootContacts
    toes : list of int, optional
        The toe joints in ``positions`` (default: ``plant.toes``).

    Returns
    -------
    ndarray, shape (F, 3)
    """
    toes = plant.toes if toes is None else toes
    leash = plant.path_hold / plant.frame_time if plant.frame_time > 0 else 0.0
    shift = strength * root_shift(positions, plant.contacts, toes, plant.up, blend_frames, plant.guide, plant.hold,
                                  leash)
    if smooth_frames > 0:
        shift = gaussian_smooth(shift, smooth_frames)
    return shift


def planted_anchors(copy_positions: np.ndarray, plant: FootContacts, problem, *, anchor: float, foot_weight: float,
                    strength: float, blend_frames: float) -> tuple[np.ndarray, np.ndarray]:
    """Anchor postures and weights for the solve: rotation copy, with the feet in contact held.

    While a source foot is in contact, the points of that foot are anchored (weight
    ``foot_weight``, released after) at the rotation copy's foot moved so that its toe stays
    where it landed (:func:`hold_corrections`).

    Parameters
    ----------
    copy_positions : ndarray, shape (F, J, 3)
        Rotation copy's postures on the target (walking on held feet: :func:`body_shift`).
    plant : FootContacts
        On the target's feet.
    problem : DistanceProblem
        Its points (the target's joints it shares with the source).
    anchor : float
        Anchor weight of every other point.
    strength : float
        From :func:`lock_strength`.
    blend_frames : float
        Release after a contact, in frames.

    Returns
    -------
    anchors : ndarray, shape (F, n, 3)
    weights : ndarray, shape (F, n)
    """
    corr, weight = hold_corrections(copy_positions, plant.contacts, plant.toes, plant.up, blend_frames, plant.guide,
                                    plant.hold, with_weights=True)
    # the feet moved on the points (each point is its representative joint's position), not on
    # a copy of every joint: the same values
    anchors = problem.taken_target_points(copy_positions)
    rep = problem.target_points(np.arange(copy_positions.shape[1])[:, None])[:, 0]  # joint of each point
    mu = np.full((copy_positions.shape[0], problem.n_points), anchor)
    point_of = problem.target_point_of(copy_positions.shape[1])
    for k, joints in enumerate(plant.feet):
        anchors[:, np.flatnonzero(np.isin(rep, joints))] += strength * corr[:, k, None, :]
        pts = unique_ints(point_of[joints])
        pts = pts[pts >= 0]  # a foot joint the source lacks has no point
        mu[:, pts] = np.maximum(mu[:, pts], strength * foot_weight * weight[:, k, None])
    return anchors, mu


def hold_feet(fitted: Fitted, reference: Motion, info: SourceAnalysis, plant: FootContacts, ratio: float, *,
              strength: float, blend: float, root_smooth: float, n_jobs: int = 1) -> np.ndarray:
    """Keep the toes where the source's feet are in contact, and the feet above the floor.

    Moves the whole body (no distance changes) so the toes in contact move as the lock asks
    (:func:`body_shift`, low-passed over ``root_smooth`` seconds) and up where a foot would go
    below the floor (the source's scaled by ``ratio``; :func:`floor_lift`), then turns each leg
    by two-bone IK for what is left (double support; :func:`hold_corrections`, released over
    ``blend`` seconds after each contact).

    ``fitted.local`` (the kept joints: legs, feet and their ancestors) and the body's translation
    in ``fitted.translations`` are changed in place. ``reference`` is rotation copy on the target
    skeleton, ``info`` the target skeleton's bones and body parts. ``n_jobs`` threads turn the legs'
    blocks of frames (the results do not depend on it).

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
    trans_k = trans.joints(keep)
    foot_k = [[int(sub[j]) for j in f] for f in plant.feet]
    toes_k = [int(sub[j]) for j in plant.toes]
    # of the kept joints only, on the path (compiled or numpy) the whole skeleton would take
    pos = fk_positions(parents_k, local_k, trans_k, size=reference.n_frames * sk.n_joints)
    # 1. move the whole body (no distance changes) so the toes in contact stand still, and up
    #    where a foot is below the floor
    shift = body_shift(pos, plant, strength=strength, blend_frames=blend / frame_time,
                       smooth_frames=root_smooth / frame_time, toes=toes_k)
    shift += strength * floor_lift(pos + shift[:, None, :], foot_k, up, ratio * plant.floor,
                                   root_smooth / frame_time)[:, None] * up
    body = body_joint(info)
    p = parents_k[sub[body]]
    delta = shift if p < 0 else np.einsum("fba,fb->fa", world_rotation(parents_k, local_k, p), shift)
    trans.add(body, delta)
    trans_k[:, sub[body]] += delta
    pos += shift[:, None, :]
    # 2. what is left (double support, legs that disagree): two-bone IK on each leg
    corr = hold_corrections(pos, plant.contacts, toes_k, up, blend / frame_time, plant.guide, plant.hold)
    lengths = bone_lengths(info, sk.offsets)[keep]
    legs = [next(c for c in info.parts.leg_chains if foot[0] in c) for foot in plant.feet]  # in the feet's order
    legs_k = [[int(sub[j]) for j in chain] for chain in legs]
    fitted.local = lock_feet(parents_k, local_k, trans_k, legs_k, lengths, strength * corr, ratio * plant.floor, up,
                             foot_k, lift=strength, positions=pos, n_jobs=n_jobs)
    # 3. a foot held at its ankle (a source without toes onto a rig with them): turned about the
    #    ankle so its toe stands still too
    if plant.flat is not None:
        flat_k = [int(sub[t]) if t >= 0 else -1 for t in plant.flat]
        fitted.local = flat_feet(parents_k, fitted.local, trans_k, toes_k, flat_k, plant, blend / frame_time,
                                 ratio * plant.floor, strength=strength)
    return shift


def flat_feet(parents: np.ndarray, local_r: np.ndarray, trans: np.ndarray, pivots: list[int], toes: list[int],
              plant: FootContacts, release_frames: float, floor: float, *, strength: float) -> np.ndarray:
    """Turn each foot about its held joint so a toe below it is held still too (the foot is flat).

    Where the source's foot is its ankle alone and the target's has toes, the lock holds the
    target's ankle (``pivots``, :attr:`~.contacts.FootContacts.toes`); its toe would swing with
    the ankle's rotation. Here the toe gets its own correction (:func:`hold_corrections` with the
    same contacts, guide and hold: still while the source's ankle is still, released after) and
    the pivot's world rotation is turned by the smallest rotation taking the toe there, its
    distance to the pivot kept (the toe's height follows, never below ``floor`` unless it was
    there already). Only the pivot's rotation changes, so every bone length stays exact.

    Parameters
    ----------
    parents : ndarray, shape (J,)
    local_r : ndarray, shape (F, J, 3, 3)
        Local rotations after :func:`lock_feet` (modified in place and returned).
    trans : ndarray, shape (F, J, 3)
    pivots, toes : list of int
        For each foot of ``plant``, the held joint and the toe below it (-1: none; the foot is
        left as it is).
    plant : FootContacts
    release_frames : float
    floor : float
        Floor height along ``plant.up``.
    strength : float
        From :func:`lock_strength`.

    Returns
    -------
    ndarray, shape (F, J, 3, 3)
    """
    ks = [k for k, t in enumerate(toes) if t >= 0 and t != pivots[k]]
    if not ks or strength <= 0:
        return local_r
    up = plant.up
    pos = fk_positions(parents, local_r, trans)
    corr = strength * hold_corrections(pos, plant.contacts[:, ks], [toes[k] for k in ks], up, release_frames,
                                       plant.guide[:, ks], plant.hold[:, ks])
    eye = np.eye(3)
    for i, k in enumerate(ks):
        a, t = pivots[k], toes[k]
        moving = np.linalg.norm(corr[:, i], axis=-1) > 0
        if not moving.any():
            continue
        v = pos[:, t] - pos[:, a]
        length = np.linalg.norm(v, axis=-1)
        h = v @ up
        flat = horizontal(v, up) + corr[:, i]
        n = np.linalg.norm(flat, axis=-1)
        flat *= np.minimum(1.0, length / np.maximum(n, 1e-300))[:, None]
        rise = np.copysign(np.sqrt(np.maximum(length ** 2 - np.sum(flat * flat, axis=-1), 0.0)), h)
        # no lower than the floor (unless the toe is there already): the toe comes in instead
        low = np.minimum(floor - pos[:, a] @ up, h)
        rise = np.minimum(np.maximum(rise, low), length)
        n = np.linalg.norm(flat, axis=-1)
        flat *= (np.sqrt(np.maximum(length ** 2 - rise ** 2, 0.0)) / np.maximum(n, 1e-300))[:, None]
        want = flat + rise[:, None] * up
        ok = moving & (length > 0) & (np.linalg.norm(want, axis=-1) > 0)
        q = np.where(ok[:, None, None], minimal_rotation(np.where(ok[:, None], v, up), np.where(ok[:, None], want, up)),
                     eye)
        p = int(parents[a])
        w_a = world_rotation(parents, local_r, a)
        turned = _matmul(np.ascontiguousarray(q), w_a)
        local_r[:, a] = turned if p < 0 else _matmul(world_rotation(parents, local_r, p), turned, transpose_a=True)
    return local_r


def release_weights(n: int) -> np.ndarray:
    """Weights (n,) of the n frames after a contact: from near 1 down to near 0 (smoothstep)."""
    return smoothstep(1.0 - np.arange(1, n + 1) / (n + 1.0))


def held_steps(toes: np.ndarray, guide: np.ndarray, hold: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Horizontal steps (F-1, K, 3) of the toes the lock asks for.

    Each toe makes its own step (``toes``, the output's toe positions (F, K, 3)), shortened to
    at most the guide's (the source's toe scaled by the leg ratio, (F, K, 3)), times 1 - hold
    ((F-1, K): 0 where the toe is held still).
    """
    d = horizontal(np.diff(toes, axis=0), up)
    n = np.linalg.norm(d, axis=-1)
    g = np.linalg.norm(horizontal(np.diff(guide, axis=0), up), axis=-1)
    scale = np.divide(g, n, out=np.ones_like(n), where=n > g)
    return d * (scale * (1.0 - hold))[..., None]


def hold_corrections(positions: np.ndarray, contacts: np.ndarray, toes: list[int], up: np.ndarray,
                     release_frames: float, guide: np.ndarray, hold: np.ndarray, with_weights: bool = False):
    """Horizontal corrections of each foot that keep its toe where it landed, then let it go.

    Over every step that touches a contact [a, b) of foot k (steps a-1 -> a to b-1 -> b) the
    toe joint moves by ``steps`` (:func:`held_steps`): not at all while the source's toe is
    still, as the source's toe scaled by the leg ratio while it lands and takes off, so the
    output's toe is never faster there than the source's (scaled). The walk starts from where
    the output's toe is in frame a-1 (with the correction carried in). Moving the whole foot by
    the correction keeps its orientation: the heel rolls about the toe as the source's does.
    After frame b the correction blends out over ``release_frames`` frames (smoothstep); a
    contact that starts before it has gone carries the rest.

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
        Output positions before the lock.
    contacts : ndarray, shape (F, K), bool
        The source's contacts (:func:`mocap_retarget.contacts.detect_contacts`).
    toes : list of int
        The toe joint of each foot (indices into ``positions``).
    up : ndarray, shape (3,)
    release_frames : float
        Length of the release after each contact, in frames.
    guide : ndarray, shape (F, K, 3)
        The source's toe positions times the leg ratio (:class:`~.contacts.FootContacts`).
    hold : ndarray, shape (F - 1, K)
        How firmly each step of each toe is held (1: still; :func:`~.contacts.hold_strength`).
    with_weights : bool
        Also return the weights.

    Returns
    -------
    ndarray, shape (F, K, 3)
        Horizontal correction to add to every joint of foot k in frame f.
    weights : ndarray, shape (F, K)
        1 where the lock leads the toe, the release weight after (only with ``with_weights``).
    """
    F, K = contacts.shape
    corr = np.zeros((F, K, 3))
    weight = np.zeros((F, K))
    steps = held_steps(positions[:, toes], guide, hold, up)
    n = int(np.ceil(release_frames))
    w_rel = release_weights(n)
    for k in range(K):
        u = horizontal(positions[:, toes[k]], up)
        for a, b in runs(contacts[:, k]):
            e, x = max(a - 1, 0), min(b, F - 1)
            path = np.empty((x - e + 1, 3))
            path[0] = u[e] + corr[e, k]
            np.cumsum(steps[e:x, k], axis=0, out=path[1:])
            path[1:] += path[0]
            corr[e:x + 1, k] = path - u[e:x + 1]
            weight[e:x + 1, k] = np.maximum(weight[e:x + 1, k], (np.arange(e, x + 1) >= a) * 1.0)
            m = min(n, F - 1 - x)
            if m > 0:
                corr[x + 1:x + 1 + m, k] = corr[x, k] * w_rel[:m, None]
                weight[x + 1:x + 1 + m, k] = w_rel[:m]
    if with_weights:
        return corr, weight
    return corr


def root_shift(positions: np.ndarray, contacts: np.ndarray, toes: list[int], up: np.ndarray,
               blend_frames: float, guide: np.ndarray | None = None, hold: np.ndarray | None = None,
               leash_frames: float = 0.0) -> np.ndarray:
    """Horizontal shift of the whole body that holds the toes in contact still.

    The body moves rigidly, so no distance between joints changes. While feet are in contact,
    the shift cancels the mean horizontal velocity of their toes (double support: the mean of
    both); elsewhere it keeps its value. Contact weights fade over ``blend_frames``. With
    ``leash_frames``, the sum is high-passed (its Gaussian low-pass of that sigma taken off, zero
    phase): over longer times the body keeps to the path it had, the correction does not
    accumulate. A frame's shift then depends on the frames up to 3 sigmas after it.

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
    contacts : ndarray, shape (F, K), bool
    toes : list of int
        The toe joint of each foot.
    up : ndarray, shape (3,)
    blend_frames : float
    guide, hold : ndarray, optional
        As in :func:`hold_corrections`: the steps the toes should make (:func:`held_steps`);
        default: stand still.
    leash_frames : float
        Sigma, in frames, of the high-pass (0: none, the shift accumulates).

    Returns
    -------
    ndarray, shape (F, 3)
        World-space shift to add to the body in each frame (0 in frame 0 without ``leash_frames``).
    """
    F, K = contacts.shape
    shift = np.zeros((F, 3))
    if F < 2 or K == 0:
        return shift
    both = (contacts[:-1] & contacts[1:]).astype(np.float64)
    if blend_frames >= 2:
        both = np.minimum(both, gaussian_smooth(both, blend_frames / 3.0) * 1.5)
    vel = horizontal(np.diff(positions[:, toes], axis=0), up)
    if guide is not None:
        vel -= held_steps(positions[:, toes], guide, hold, up)
    total = both.sum(axis=1)
    step = -(both[..., None] * vel).sum(axis=1) / np.maximum(total, 1.0)[:, None]
    shift[1:] = np.cumsum(step, axis=0)
    if leash_frames > 0:
        shift -= gaussian_smooth(shift, leash_frames)
    return shift


def floor_lift(positions: np.ndarray, feet: list[list[int]], up: np.ndarray, floor: float,
               smooth_frames: float) -> np.ndarray:
    """Upward shift (F,) of the whole body that keeps the feet above the floor.

    The depth of the lowest foot joint below ``floor`` is spread to the frames around it (a
    running maximum over two ``smooth_frames`` on each side) and low-passed (Gaussian of
    ``smooth_frames``), so the body rises smoothly before a foot would go through the floor.
    The body moves rigidly: no distance between joints changes (the legs' IK lifts what is left).

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
    feet : list of list of int
        Each foot's joints.
    up : ndarray, shape (3,)
    floor : float
        Floor height along ``up``.
    smooth_frames : float

    Returns
    -------
    ndarray, shape (F,)
    """
    F = positions.shape[0]
    if F == 0 or not feet:
        return np.zeros(F)
    low = lowest_foot_height(positions, feet, up)
    need = np.maximum(0.0, floor - low)
    if smooth_frames <= 0 or not need.any():
        return need
    r = int(max(1, round(2 * smooth_frames)))
    padded = np.concatenate([np.zeros(r), need, np.zeros(r)])
    spread = np.lib.stride_tricks.sliding_window_view(padded, 2 * r + 1).max(axis=1)
    return gaussian_smooth(spread, smooth_frames)


def two_bone_ik(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, target: np.ndarray,
                hint: np.ndarray | None = None, soft: float = 0.0):
    """New knee positions putting the ankle at ``target``, the knee kept in its bend plane.

    All arrays have shape (F, 3). Unreachable targets are clamped to the leg's reach; a target
    at the current ankle gives the current knee (with ``soft`` too).

    Parameters
    ----------
    hip, knee, ankle, target : ndarray, shape (F, 3)
    hint : ndarray, shape (F, 3), optional
        A direction the knee bends towards (the foot's forward direction). A nearly straight leg
        has no bend plane to keep (its knee's small offset from the hip-ankle line turns from
        frame to frame): bending it further goes towards ``hint``.
    soft : float
        A soft knee near a straight leg (0: exact): the bend (the knee's distance h from the
        hip-ankle line) changes by sqrt(h_new^2 + e^2) - sqrt(h_now^2 + e^2), e = ``soft`` x the
        shorter bone, instead of h_new - h_now. Exact IK bends a nearly straight leg by the square
        root of the shortening (dh/dd without bound: on a leg straight to 1.4e-4 of its reach, a
        target that moves 3e-5 of the leg each frame moves the knee 16x as far, a held toe's
        noise made a knee wobble); the soft one bends it at most l1 l2 / (L e) per unit of reach
        (2.8x there, with ``soft`` 0.1), and where the leg is bent (h >> e) the reach changes
        as exact IK's to e^2 / 2h^2 of the change. The ankle then stops short of the target along the hip-target
        line by what the bend did not give (bones exact).

    Returns
    -------
    knee_new, ankle_new : ndarray, shape (F, 3)
    """
    l1 = np.linalg.norm(knee - hip, axis=-1)
    l2 = np.linalg.norm(ankle - knee, axis=-1)
    d = target - hip
    dist = np.linalg.norm(d, axis=-1)
    lo = np.maximum(np.abs(l1 - l2), 1e-12 * (l1 + l2))
    hi = l1 + l2  # a reachable target (the current ankle) is kept: the leg does not move
    dist_c = np.clip(dist, lo, hi)
    u = np.where(dist[:, None] > 0, d / np.maximum(dist, 1e-300)[:, None], ankle - hip)
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    a = (l1 ** 2 - l2 ** 2 + dist_c ** 2) / (2.0 * dist_c)
    h = np.sqrt(np.maximum(l1 ** 2 - a ** 2, 0.0))
    if soft > 0:
        h, a, dist_c = _soft_bend(l1, l2, np.linalg.norm(ankle - hip, axis=-1), h, a, dist_c, soft)
    pole = (knee - hip) - np.sum((knee - hip) * u, axis=-1, keepdims=True) * u
    if hint is not None:  # the bend added beyond the current one goes towards the hint
        side = hint - np.sum(hint * u, axis=-1, keepdims=True) * u
        sn = np.linalg.norm(side, axis=-1, keepdims=True)
        side = np.divide(side, sn, out=np.zeros_like(side), where=sn > 0)
        pole = pole + np.maximum(h - np.linalg.norm(pole, axis=-1), 0.0)[:, None] * side
    pn = np.linalg.norm(pole, axis=-1, keepdims=True)
    # straight leg: bend towards the current knee direction of the ankle line, else any normal
    fallback = np.cross(u, np.where(np.abs(u[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    pole = np.where(pn > 1e-9 * l1[:, None], pole / np.maximum(pn, 1e-300), fallback / np.linalg.norm(fallback, axis=-1, keepdims=True))
    knee_new = hip + a[:, None] * u + h[:, None] * pole
    ankle_new = hip + dist_c[:, None] * u
    return knee_new, ankle_new


def _soft_bend(l1, l2, d_now, h, a, dist, soft):
    """The knee's bend (its distance from the hip-ankle line) ``h`` changed from the current
    leg's by sqrt(h^2 + e^2) - sqrt(h_now^2 + e^2), e = ``soft`` x the shorter bone: the same
    change where the leg is bent (to e^2 / 2h^2 of it), a bounded one near straight, where the
    exact bend changes as the square root of the reach (dh/dd without bound); the ankle's reach
    along the hip-target line follows from the bend (bones exact). Returns h, a, dist."""
    e = soft * np.minimum(l1, l2)
    a_now = (l1 ** 2 - l2 ** 2 + d_now ** 2) / (2.0 * np.maximum(d_now, 1e-300))
    h_now = np.sqrt(np.maximum(l1 ** 2 - a_now ** 2, 0.0))
    h2 = np.minimum(h_now + np.sqrt(h ** 2 + e ** 2) - np.sqrt(h_now ** 2 + e ** 2), np.minimum(l1, l2))
    h2 = np.maximum(h2, 0.0)
    a2 = np.where(a < 0, -1.0, 1.0) * np.sqrt(np.maximum(l1 ** 2 - h2 ** 2, 0.0))
    b2 = np.where(dist - a < 0, -1.0, 1.0) * np.sqrt(np.maximum(l2 ** 2 - h2 ** 2, 0.0))
    return h2, a2, a2 + b2


def lock_feet(parents: np.ndarray, local_r: np.ndarray, trans: np.ndarray, legs: list[list[int]],
              bone_lengths: np.ndarray, corrections: np.ndarray, floor: float, up: np.ndarray,
              feet: list[list[int]], lift: float = 1.0, positions: np.ndarray | None = None,
              n_jobs: int = 1) -> np.ndarray:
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
        From :func:`hold_corrections`.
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
    n_jobs : int
        Threads turning the blocks of frames (the results do not depend on it).

    Returns
    -------
    ndarray, shape (F, J, 3, 3)
        ``local_r``, modified in place: the legs are disjoint subtrees, so one forward
        kinematics serves them all.
    """
    out = local_r
    pos = positions if positions is not None else fk_positions(parents, out, trans)
    plan = []
    for k, chain in enumerate(legs):
        ends = [j for j in chain[1:] if bone_lengths[j] > 0]
        if len(ends) < 2:
            continue
        c = corrections[:, k].copy()
        # lift to the floor: the lowest foot joint after the horizontal correction
        h = along(pos[:, feet[k]], up).min(axis=1)
        c += lift * np.maximum(0.0, floor - h)[:, None] * up
        moving = np.linalg.norm(c, axis=-1) > 0
        if moving.any():  # (with the height the lowest foot joint must keep: the floor's, or the lift's)
            plan.append((k, ends[0], ends[1], c, moving, h, np.minimum(h + c @ up, floor)))
    # block by block of frames (each frame is turned on its own: the same rotations as all frames
    # at once, without (F, 3, 3) arrays of every step)
    if plan:
        run_blocks(lambda a, b: _lock_block(parents, out, pos, feet, plan, up, a, b),
                   frame_blocks(out.shape[0], out.shape[1], n_jobs=n_jobs), n_jobs)
    return out


def _leg_turns(hip_p, knee_p, ankle_p, c, hint, room, up, moving):
    """The thigh's and the shin's world turns (f, 3, 3) that put the ankle at ``ankle_p + c``
    (two-bone IK with a soft knee, :data:`KNEE_SOFT`): where that leaves a foot lower than
    ``room`` (f,) allows, exactly up to it; the identity where not ``moving`` (f,). The compiled
    kernel (:func:`._fastfeet.leg_turns`) where kernels are loaded, the same steps in numpy else."""
    if _jit.ready():
        from ._fastfeet import leg_turns

        return leg_turns(hip_p, knee_p, ankle_p, c, hint, KNEE_SOFT, room, up, moving)
    knee_n, ankle_n = two_bone_ik(hip_p, knee_p, ankle_p, ankle_p + c, hint, soft=KNEE_SOFT)
    # the foot moves with the ankle (it keeps its world orientation): below the floor, lifted exactly
    short = np.maximum(room - (ankle_n - ankle_p) @ up, 0.0)
    lifted = np.flatnonzero(short > 0)  # (those frames only: a frame's turn is its own, whatever its block)
    if lifted.size:
        knee_n[lifted], ankle_n[lifted] = two_bone_ik(
            hip_p[lifted], knee_n[lifted], ankle_n[lifted], ankle_n[lifted] + short[lifted, None] * up,
            None if hint is None else hint[lifted])
    q1 = minimal_rotation(knee_p - hip_p, knee_n - hip_p)
    thigh_child = _matvec(q1, ankle_p - knee_p)
    q2 = minimal_rotation(thigh_child, ankle_n - knee_n)
    eye = np.eye(3)
    return np.where(moving[:, None, None], q1, eye), np.where(moving[:, None, None], q2, eye)


def _lock_block(parents: np.ndarray, local_r: np.ndarray, pos: np.ndarray, feet: list[list[int]], plan: list,
                up: np.ndarray, a: int, b: int) -> None:
    """:func:`lock_feet` on frames a:b: each leg of ``plan`` (k, knee, ankle, correction (F, 3),
    moving (F,), the lowest foot joint's height (F,) and the least it may end at (F,)) turned by
    two-bone IK, in place in ``local_r``: with a soft knee near a straight leg (:data:`KNEE_SOFT`),
    then, where that leaves a foot lower than the floor (or the lift) allows, exactly up to it."""
    out = local_r[a:b]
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

    for k, knee_j, ankle_j, c, moving, low, least in plan:
        r1, r2 = int(parents[knee_j]), int(parents[ankle_j])
        c, moving = c[a:b], moving[a:b]
        hip_p, knee_p, ankle_p = pos[a:b, r1], pos[a:b, knee_j], pos[a:b, ankle_j]
        hint = pos[a:b, feet[k][-1]] - ankle_p if feet[k][-1] != ankle_j else None  # the toes point forward
        q1, q2 = _leg_turns(hip_p, knee_p, ankle_p, c, hint, least[a:b] - low[a:b], up, moving)
        # this leg's world rotations, all taken before any of its local rotations change
        w_p1, w_r1, w_p2, w_r2, w_pa, w_a = (world_of(int(j)) for j in (
            parents[r1], r1, parents[r2], r2, parents[ankle_j], ankle_j))
        # r1: world' = q1 world
        out[:, r1] = _matmul(_matmul(w_p1, q1, transpose_a=True), w_r1)
        # r2: world' = q2 q1 world; its parent's world (r1 or a zero-length joint under it) is q1 world
        q21 = _matmul(q2, q1)
        wp2 = _matmul(q1, w_p2)
        out[:, r2] = _matmul(_matmul(wp2, q21, transpose_a=True), w_r2)
        # the ankle keeps its world orientation: the foot moves rigidly (about the held toe)
        wpa = _matmul(q21, w_pa)
        out[:, ankle_j] = _matmul(wpa, w_a, transpose_a=True)


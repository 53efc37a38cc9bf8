"""Stage 1, analyse the source: what a clip's motion says about its skeleton.

The OFFSETs a file writes are not always the bones its motion realises (position channels
replace them), a joint whose position channels move over time is no bone (Bandai's ``Hips``
under a static ``joint_Root``), and body parts are found from the tree and a pose of the clip.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .body import Body, _find_in, _View
from .parts import BodyParts, body_parts, leg_length
from ..core.motion import Motion
from ..core.skeleton import Skeleton

__all__ = ["SourceAnalysis", "analyse", "bone_lengths", "leg_ratio"]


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
        The groups, leg chains and up axis (:func:`~.parts.body_parts` of ``body``).
    body : Body or None
        The body found (:func:`~.body.find_body`): pelvis, chest, head, limbs and their roles.
    animated : ndarray, shape (J,), bool, optional
        Bones whose translation the clip animates (position channels that vary, as on every
        joint of a creature file): ``offsets`` holds their first frame's, and a target scales
        each frame's (:func:`~.reference.target_translations`). None: no bone is animated.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> info = analyse(walk)
    >>> info.offsets.shape, int(info.bones.sum()), int(info.moving.sum())  # the root moves
    ((22, 3), 21, 1)
    """

    offsets: np.ndarray
    bones: np.ndarray
    moving: np.ndarray
    parts: BodyParts
    body: Body | None = None
    animated: np.ndarray | None = None


def analyse(motion: Motion, up: str | None = None) -> SourceAnalysis:
    """Realised offsets, real bones, the body and its parts of a clip (the body found once, by
    :func:`~.body.find_body`: the groups of ``--scale``, ``info`` and the joint map read the same).

    Parameters
    ----------
    motion : Motion
    up : str, optional
        Up axis (``'y'``, ``'-z'``...); found from the middle frame's pose when omitted.

    Returns
    -------
    SourceAnalysis

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> info = analyse(walk)
    >>> info.parts.up.tolist(), walk.skeleton.names[info.body.pelvis]
    ([0.0, 1.0, 0.0], 'Hips')
    """
    sk = motion.skeleton
    offsets = motion.realised_offsets()
    moving = motion.moving_links()
    bones = ~moving
    pose = None
    if motion.n_frames:
        f = 0 if motion.n_frames < 3 else motion.n_frames // 2  # FK of that frame alone
        pose = Motion(motion.skeleton, motion.values[f:f + 1], motion.frame_time).positions()[0]
    body = _find_in(_View.of(motion, offsets, moving))  # find_body(motion), the offsets and links read once
    parts = body_parts(body, sk, offsets, up=up, bones=bones, pose=pose)
    animated = animated_bones(motion, bones)
    return SourceAnalysis(offsets, bones, moving, parts, body, animated if animated.any() else None)


def animated_bones(motion: Motion, bones: np.ndarray, rtol: float = 1e-6) -> np.ndarray:
    """Bones whose position channels vary over the clip (by more than ``rtol`` of the largest
    OFFSET, as :meth:`~mocap_retarget.core.motion.Motion.moving_links` counts a variation), (J,) bool."""
    sk = motion.skeleton
    out = np.zeros(sk.n_joints, dtype=bool)
    if motion.n_frames < 2:
        return out
    limit = rtol * max(float(np.abs(sk.offsets).max()) if sk.n_joints else 0.0, 1.0)
    for j in np.flatnonzero(bones):
        cols = [c for n, c in sk.channel_columns(int(j)).items() if n.endswith("position")]
        if cols:
            v = motion.values[:, cols]
            out[j] = float((v.max(axis=0) - v.min(axis=0)).max()) > limit
    return out


def bone_lengths(info: SourceAnalysis, offsets: np.ndarray) -> np.ndarray:
    """Length of the bone ending at each joint, shape (J,); 0 where the joint ends no real bone
    (roots, moving links). ``offsets`` (J, 3) are the source's (``info.offsets``) or a target's.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> lengths = bone_lengths(analyse(walk), walk.skeleton.offsets)
    >>> lengths.shape, float(lengths[0])  # the root ends no bone
    ((22,), 0.0)
    """
    return np.where(info.bones, np.linalg.norm(offsets, axis=1), 0.0)


def leg_ratio(motion: Motion, info: SourceAnalysis, target: Skeleton) -> float:
    """Target leg length over the source's: the scale of the root trajectory (1 if no legs).

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> from mocap_retarget import make_target
    >>> info = analyse(walk)
    >>> round(leg_ratio(walk, info, make_target(walk, {"legs": 1.3}, analysis=info)), 6)
    1.3
    """
    src = leg_length(motion.skeleton, info.parts, info.offsets, info.bones)
    tgt = leg_length(motion.skeleton, info.parts, target.offsets, info.bones)
    return tgt / src if src > 0 else 1.0

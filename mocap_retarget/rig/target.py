"""The target: the source's joints with other bone lengths, or another character's rig.

:func:`make_target` scales body-part groups (of the body found from the tree and a pose, see
:func:`~.parts.body_parts`) or single bones, or takes the bones of another file with the same
joints; a file with other joint names, counts or tree is a rig (:class:`~.sides.RigTarget`), its
joints matched to the source's by :func:`~.joint_map.find_map`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .parts import GROUP_NAMES
from ..core.motion import Motion
from ..core.skeleton import Skeleton
from ..errors import TargetError
from .analysis import SourceAnalysis, analyse
from .sides import RigTarget

if TYPE_CHECKING:  # (imported where a rig is met)
    from .joint_map import JointMap

__all__ = ["make_target", "same_tree"]


def same_tree(a: Skeleton, b: Skeleton) -> bool:
    """Whether two skeletons have the same joint names and the same parent for each.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> tall = make_target(walk, {"legs": 1.3})
    >>> same_tree(walk.skeleton, tall), same_tree(walk.skeleton, read_bvh("tests/data/cmu_02_01_walk.bvh").skeleton)
    (True, False)
    """
    if set(a.names) != set(b.names) or len(a.names) != len(b.names):
        return False
    for j, name in enumerate(a.names):
        k = b.index(name)
        pa = a.names[a.parents[j]] if a.parents[j] >= 0 else None
        pb = b.names[b.parents[k]] if b.parents[k] >= 0 else None
        if pa != pb:
            return False
    return True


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
                analysis: SourceAnalysis | None = None, *, joint_map: JointMap | dict | str | None = None,
                target_up: str | None = None) -> Skeleton | RigTarget:
    """The target: the source's skeleton with other bone lengths, or another character's rig.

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
        Another file's skeleton. With the source's joint names and tree, every offset is taken
        from it (a :class:`Skeleton` is returned); with other names, joint counts or tree (another
        character's rig), the joints are matched automatically (:func:`~.mapping.find_map`) and a
        :class:`~.targets.RigTarget` is returned: the output then has the rig's hierarchy exactly.
        A rig's frames, if any, only tell its up axis.
    analysis : SourceAnalysis, optional
        Reuse an earlier :func:`analyse` of ``motion``.
    joint_map : JointMap, dict or str, optional
        For a rig: the map to use (a :class:`~.mapping.JointMap`), or a user's map (its JSON
        object or file, whose pairs override and extend the automatic ones). Given with a target
        of the source's own tree, the rig path is taken all the same.
    target_up : str, optional
        For a rig: its up axis ('y', 'z', '-y'...), found from it when omitted.

    Returns
    -------
    Skeleton or RigTarget
        Source joint names, tree and channels, with the target's offsets (as the target's
        motion realises them) and End Sites; or the rig and the joint map.

    Raises
    ------
    TargetError, MapError
        A factor that is not a positive number, a group the skeleton lacks, an unknown joint;
        scale factors given with a rig; a rig whose legs and arms are not found (and no map
        given), or a map naming a joint that does not exist or pairing one rig joint twice.

    Examples
    --------
    >>> from mocap_retarget import make_target, read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> tall = make_target(walk, {"legs": 1.3})
    >>> knee = walk.skeleton.index("LeftKnee")  # the thigh: the bone that ends at the knee
    >>> round(float(tall.bone_lengths()[knee] / walk.skeleton.bone_lengths()[knee]), 6)
    1.3
    >>> make_target(walk, {"tail": 2})
    Traceback (most recent call last):
    ...
    mocap_retarget.errors.TargetError: unknown group 'tail': use one of spine, legs, arms, head, hips, shoulders, all
    """
    sk = motion.skeleton
    info = analysis or analyse(motion)
    offsets = info.offsets.copy()
    end_sites = {k: v.copy() for k, v in sk.end_sites.items()}
    if target is not None:
        tsk = target.skeleton if isinstance(target, Motion) else target
        if joint_map is not None or not same_tree(sk, tsk):
            if scales or bone_scales:
                raise TargetError("--scale and --scale-bone change the source's own skeleton: with another "
                                  "character's rig as the target, its bones are the rig's")
            return RigTarget.of(motion, target, joint_map, target_up)
        order = [tsk.index(n) for n in sk.names]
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

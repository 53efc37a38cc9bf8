"""The target skeleton: the source's joints with other bone lengths.

:func:`make_target` scales body-part groups (found from the tree, see
:func:`~mocap_retarget.core.body.find_body_parts`) or single bones, or takes the bones of another
file with the same joints.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.body import GROUP_NAMES
from ..core.motion import Motion
from ..core.skeleton import Skeleton
from ..errors import SkeletonMismatchError, TargetError
from .analysis import SourceAnalysis, analyse

__all__ = ["make_target"]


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
        A factor that is not a positive number, a group the skeleton lacks, an unknown joint, a
        ``target`` with other joints.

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

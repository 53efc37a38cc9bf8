"""A skeleton's body parts as the stages use them: the groups of ``--scale``, the legs, the up axis.

:func:`body_parts` reads them off the body :func:`~.body.find_body` found (the one body finder:
the joint map reads the same body): ``legs``, ``arms``, ``spine``... are joint lists, the leg
chains run from each hip down, and the up axis is told by a pose. :func:`leg_length` and
:func:`foot_joints` are what the metrics and the foot stage measure with.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.arrays import along, percentile
from ..core.skeleton import Skeleton
from .body import AXES, Body, axis_vector, find_body

__all__ = ["GROUP_NAMES", "BodyParts", "body_parts", "leg_length", "toe_joints", "foot_joints", "floor_level",
           "lowest_foot_height"]

GROUP_NAMES = ("spine", "legs", "arms", "head", "hips", "shoulders", "all")


@dataclass
class BodyParts:
    """Body-part structure of a skeleton (:func:`body_parts` of its :class:`~.body.Body`).

    Attributes
    ----------
    groups : dict of str to list of int
        For each group, the joints whose bone (the bone that ends at the joint) it holds.
    pelvis, chest : int or None
        The joint where the legs and the spine branch, and where the arms and the neck branch.
    leg_roots, arm_roots : list of int
        Hip and shoulder joints (where the long limb bones start).
    leg_chains : list of list of int
        For each leg, the joints from its hip down to its end.
    up : ndarray, shape (3,)
        Up direction of the rest pose.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> from mocap_retarget.rig.analysis import analyse
    >>> parts = analyse(walk).parts
    >>> sorted(g for g, joints in parts.groups.items() if joints)
    ['all', 'arms', 'head', 'hips', 'legs', 'shoulders', 'spine']
    >>> [[walk.skeleton.names[j] for j in chain] for chain in parts.leg_chains][0]
    ['RightHip', 'RightKnee', 'RightAnkle', 'RightToe']
    """

    groups: dict[str, list[int]]
    pelvis: int | None
    chest: int | None
    leg_roots: list[int]
    arm_roots: list[int]
    leg_chains: list[list[int]]
    up: np.ndarray


def body_parts(body: Body, sk: Skeleton, offsets: np.ndarray | None = None, up: str | None = None,
               bones: np.ndarray | None = None, pose: np.ndarray | None = None) -> BodyParts:
    """The groups, leg chains and up axis of the body :func:`~.body.find_body` found.

    Parameters
    ----------
    body : Body
        Of ``sk`` (:func:`~.body.find_body`).
    sk : Skeleton
    offsets : ndarray, shape (J, 3), optional
        Offsets as the motion realises them (default: the skeleton's).
    up : str, optional
        Up axis (``'y'``, ``'z'``, ``'-z'``...); told by ``pose`` when omitted.
    bones : ndarray, shape (J,), bool, optional
        Which joints end a real bone (default: every non-root joint).
    pose : ndarray, shape (J, 3), optional
        Joint positions that tell up from down (default: the rest pose). Pass a frame of the
        motion where the rest pose is not upright (Bandai's rest pose lies along x).

    Returns
    -------
    BodyParts

    Notes
    -----
    * Legs and arms are the body's (``body.leg_limbs``, ``body.arm_limbs``), in the order of the
      trunk's child each starts from; a leg chain runs from the hip to the end of the foot.
    * ``spine``: bones from the pelvis up to the chest. ``legs``: every bone below the hips.
      ``arms``: every bone beyond the shoulders (upper arm, forearm, hand, fingers).
      ``head``: neck and head. ``hips``: pelvis to hip joints. ``shoulders``: chest to
      shoulder joints (collar bones). ``all``: every bone.
    * Up: the axis nearest to the direction from the mean of the pelvis's other children's
      subtrees to the mean of its largest child's (the spine's) in ``pose``; without a pelvis,
      the axis along which ``pose`` spans farthest.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> from mocap_retarget.rig.body import find_body
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> parts = body_parts(find_body(walk), walk.skeleton)
    >>> [walk.skeleton.names[j] for j in parts.leg_roots], parts.up.tolist()
    (['RightHip', 'LeftHip'], [0.0, 1.0, 0.0])
    >>> [walk.skeleton.names[j] for j in parts.groups["legs"]][:3]
    ['RightKnee', 'RightAnkle', 'RightToe']
    """
    off = sk.offsets if offsets is None else offsets
    lengths = sk.bone_lengths(off)
    if bones is not None:
        lengths = np.where(bones, lengths, 0.0)
    rest = sk.rest_positions(off) if pose is None else np.asarray(pose, dtype=np.float64)
    groups: dict[str, list[int]] = {g: [] for g in GROUP_NAMES}
    groups["all"] = [j for j in range(sk.n_joints) if lengths[j] > 0]
    pelvis = body.pelvis
    if pelvis is None:
        return BodyParts(groups, None, None, [], [], [], axis_vector(up) if up else _span_axis(sk, rest))
    up_vec = axis_vector(up) if up else _pelvis_up(sk, pelvis, rest)
    leg_roots, leg_chains = [], []
    for leg in _by_first_joint(body.leg_limbs):
        leg_roots.append(leg.root)
        leg_chains.append(_path(sk, leg.root, leg.end) + list(leg.extremity))
        groups["legs"] += [j for j in sk.subtree(leg.root) if j != leg.root]
        groups["hips"] += leg.base + [leg.root]
    chest, arm_roots = body.chest, []
    if chest is not None:
        groups["spine"] = body.spine + [chest]
        if body.head is not None:
            groups["head"] = sk.subtree((body.neck + [body.head])[0])
        for arm in _by_first_joint(body.arm_limbs):
            arm_roots.append(arm.root)
            groups["arms"] += [j for j in sk.subtree(arm.root) if j != arm.root]
            groups["shoulders"] += arm.base + [arm.root]
    for g in groups:
        groups[g] = sorted(j for j in set(groups[g]) if lengths[j] > 0)
    return BodyParts(groups, pelvis, chest, leg_roots, arm_roots, leg_chains, up_vec)


def _span_axis(sk: Skeleton, rest: np.ndarray) -> np.ndarray:
    """The axis along which a pose (J, 3) spans farthest (y for a point)."""
    span = np.ptp(rest, axis=0) if sk.n_joints > 1 else np.array([0, 1.0, 0])
    return AXES["xyz"[int(np.argmax(span))]] if span.max() > 0 else AXES["y"]


def _pelvis_up(sk: Skeleton, pelvis: int, rest: np.ndarray) -> np.ndarray:
    """The axis from the pelvis's other children's subtrees (legs, a tail) to its largest child's
    (the spine's) in a pose (J, 3), signed, shape (3,)."""
    kids = sk.children(pelvis)
    spine_child = max(kids, key=lambda c: len(sk.subtree(c)))
    others = [c for c in kids if c != spine_child]
    upper = rest[sk.subtree(spine_child)].mean(axis=0)
    lower = np.mean([rest[sk.subtree(c)].mean(axis=0) for c in others], axis=0)
    v = upper - lower
    k = int(np.argmax(np.abs(v)))
    return np.sign(v[k]) * AXES["xyz"[k]] if abs(v[k]) > 0 else AXES["y"]


def _by_first_joint(limbs: list) -> list:
    """Limbs in the order of the trunk's child each starts from."""
    return sorted(limbs, key=lambda limb: (limb.base + [limb.root])[0])


def _path(sk: Skeleton, top: int, bottom: int) -> list[int]:
    """Joints from ``top`` down to its descendant ``bottom``, both included."""
    up = sk.path_to_root(bottom)
    return up[: up.index(top) + 1][::-1]


def find_body_parts(sk: Skeleton, offsets: np.ndarray | None = None, up: str | None = None,
                    bones: np.ndarray | None = None, pose: np.ndarray | None = None) -> BodyParts:
    """:func:`body_parts` of the body :func:`~.body.find_body` finds in ``sk`` posed with
    ``offsets`` (the entry point of ``mocap_retarget.core.body``, kept for one release)."""
    off = sk.offsets if offsets is None else np.asarray(offsets, dtype=np.float64)
    return body_parts(find_body(sk.with_offsets(off)), sk, off, up, bones, pose)


def leg_length(sk: Skeleton, parts: BodyParts, offsets: np.ndarray | None = None,
               bones: np.ndarray | None = None) -> float:
    """Mean length of the legs (hip to the chain's end), or of all the skeleton's bones if none.

    Parameters
    ----------
    sk : Skeleton
    parts : BodyParts
    offsets : ndarray, shape (J, 3), optional
        Offsets to measure (default: the skeleton's).
    bones : ndarray, shape (J,), bool, optional
        Joints that end a real bone (default: every non-root joint). Links whose translation
        moves are no bones: their length is not a proportion of the body (a target keeps them
        as written while the source's realise another length), so they are not counted.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> from mocap_retarget.rig.analysis import analyse
    >>> round(leg_length(walk.skeleton, analyse(walk).parts), 4)  # metres, hip to toe
    1.013
    """
    off = sk.offsets if offsets is None else offsets
    lengths = sk.bone_lengths(off)
    if bones is not None:
        lengths = np.where(bones, lengths, 0.0)
    if parts.leg_chains:
        return float(np.mean([lengths[chain[1:]].sum() for chain in parts.leg_chains]))
    return float(lengths.sum())


def toe_joints(feet: list[list[int]]) -> list[int]:
    """Each foot's toe joint: the last joint of the foot chain (the ankle where there is none).

    Examples
    --------
    >>> toe_joints([[16, 17], [20]])
    [17, 20]
    """
    return [int(f[-1]) for f in feet]


def foot_joints(skeleton: Skeleton, parts: BodyParts) -> list[list[int]]:
    """For each leg, the joints from the ankle down (ankle, foot, toes).

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> from mocap_retarget.rig.analysis import analyse
    >>> [[walk.skeleton.names[j] for j in foot] for foot in foot_joints(walk.skeleton, analyse(walk).parts)]
    [['RightAnkle', 'RightToe'], ['LeftAnkle', 'LeftToe']]
    """
    feet = []
    lengths = skeleton.bone_lengths()
    for chain in parts.leg_chains:
        ends = [j for j in chain[1:] if lengths[j] > 0] or chain[1:]
        if len(ends) >= 2:
            feet.append(chain[chain.index(ends[1]):])
        elif ends:
            feet.append([ends[-1]])
    return feet


def floor_level(positions: np.ndarray, feet: list[list[int]], up: np.ndarray) -> float:
    """Floor of a clip: the 2nd percentile over frames of the lowest foot joint's height.

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
    feet : list of list of int
        Each foot's joints.
    up : ndarray, shape (3,)

    Returns
    -------
    float
        Along ``up``; 0 without frames or feet.

    Examples
    --------
    >>> import numpy as np
    >>> from mocap_retarget.rig.parts import floor_level
    >>> pos = np.zeros((100, 2, 3))
    >>> pos[:, 1, 1] = np.linspace(-1.0, 1.0, 100)  # joint 1 goes from -1 up to 1
    >>> round(floor_level(pos, [[1]], np.array([0.0, 1.0, 0.0])), 2)
    -0.96
    """
    if not feet or positions.shape[0] == 0:
        return 0.0
    return float(percentile(lowest_foot_height(positions, feet, up), 2))


def lowest_foot_height(positions: np.ndarray, feet: list[list[int]], up: np.ndarray) -> np.ndarray:
    """Height along ``up`` of the lowest joint of any foot in each frame, shape (F,).

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
    feet : list of list of int
        Each foot's joints (at least one foot).
    up : ndarray, shape (3,)

    Examples
    --------
    >>> import numpy as np
    >>> from mocap_retarget.rig.parts import lowest_foot_height
    >>> pos = np.array([[[0.0, 2.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.7, 0.0]]])
    >>> lowest_foot_height(pos, [[1], [2]], np.array([0.0, 1.0, 0.0]))
    array([0.5])
    """
    return np.min([along(positions[:, f], up).min(axis=1) for f in feet], axis=0)

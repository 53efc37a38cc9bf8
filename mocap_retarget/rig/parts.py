"""Body parts of a skeleton, found from its tree and a pose rather than from joint names.

:func:`find_body_parts` finds the pelvis, spine, chest, neck/head, arm and leg chains and the up
axis; the scale groups of ``--scale`` (``legs``, ``arms``, ...) are its joint lists;
:func:`leg_length` and :func:`foot_joints` are what the metrics and the foot stage measure with.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.skeleton import Skeleton

GROUP_NAMES = ("spine", "legs", "arms", "head", "hips", "shoulders", "all")

AXES = {"x": np.array([1.0, 0, 0]), "y": np.array([0, 1.0, 0]), "z": np.array([0, 0, 1.0])}


def axis_vector(up: str) -> np.ndarray:
    """``'y'``, ``'+z'``, ``'-y'`` ... -> unit vector, shape (3,)."""
    s = up.strip().lower()
    sign = -1.0 if s.startswith("-") else 1.0
    s = s.lstrip("+-")
    if s not in AXES:
        raise ValueError(f"up axis {up!r}: use x, y, z, optionally with a sign")
    return sign * AXES[s]


@dataclass
class BodyParts:
    """Body-part structure found from the tree and the rest pose.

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
    """

    groups: dict[str, list[int]]
    pelvis: int | None
    chest: int | None
    leg_roots: list[int]
    arm_roots: list[int]
    leg_chains: list[list[int]]
    up: np.ndarray


def _main_chain(sk: Skeleton, start: int, lengths: np.ndarray) -> list[int]:
    """From ``start``, follow the child whose subtree reaches farthest (sum of bone lengths)."""
    n = sk.n_joints
    reach = np.zeros(n)
    for j in range(n - 1, -1, -1):
        kids = sk.children(j)
        if kids:
            reach[j] = max(reach[c] + lengths[c] for c in kids)
    chain = [start]
    while True:
        kids = sk.children(chain[-1])
        if not kids:
            return chain
        chain.append(max(kids, key=lambda c: reach[c] + lengths[c]))


def _nonzero_bones(chain: list[int], lengths: np.ndarray) -> list[int]:
    """Joints of ``chain`` (after its first) that end a bone of non-zero length."""
    return [c for c in chain[1:] if lengths[c] > 0]


def _hip(sk: Skeleton, chain: list[int], lengths: np.ndarray) -> int:
    """Start of the longest pair of consecutive bones of a leg chain (thigh and shin)."""
    ends = _nonzero_bones(chain, lengths)
    if len(ends) < 2:
        return chain[0] if not ends else int(sk.parents[ends[0]])
    k = max(range(len(ends) - 1), key=lambda i: lengths[ends[i]] + lengths[ends[i + 1]])
    return int(sk.parents[ends[k]])


def _shoulder(sk: Skeleton, chain: list[int], lengths: np.ndarray) -> int:
    """Start of the upper arm: two bones above the wrist.

    The wrist is the first joint of the chain where it branches (fingers), else its end.
    """
    wrist = next((j for j in chain[1:] if len(sk.children(j)) >= 2), chain[-1])
    ends = _nonzero_bones(chain[: chain.index(wrist) + 1], lengths)
    if not ends:
        return chain[1] if len(chain) > 1 else chain[0]
    start = int(sk.parents[ends[-2] if len(ends) >= 2 else ends[-1]])
    return start if start in chain[1:] else chain[1]


def find_body_parts(sk: Skeleton, offsets: np.ndarray | None = None, up: str | None = None,
                    bones: np.ndarray | None = None, pose: np.ndarray | None = None) -> BodyParts:
    """Find legs, spine, arms, head from the tree and the rest pose.

    Parameters
    ----------
    sk : Skeleton
    offsets : ndarray, shape (J, 3), optional
        Offsets as the motion realises them (default: the skeleton's).
    up : str, optional
        Up axis (``'y'``, ``'z'``, ``'-z'``...); detected from the rest pose when omitted.
    bones : ndarray, shape (J,), bool, optional
        Which joints end a real bone (default: every non-root joint).
    pose : ndarray, shape (J, 3), optional
        Joint positions used to tell up from down (default: the rest pose). Pass a frame of the
        motion where the rest pose is not upright (Bandai's rest pose lies along x).

    Notes
    -----
    * The pelvis is the first joint, going down from the root through single children, with
      three or more children. Its child whose subtree holds the most joints is the spine
      branch; the (at most two) other children whose subtrees reach lowest are the legs.
    * The chest is the first joint of the spine branch with two or more children. Of its
      children, the one whose main chain is shortest is the head branch (neck and head are
      shorter than an arm); the two largest others are the arms.
    * In each limb the main chain follows the child that reaches farthest (zero-length bones are
      skipped). The hip is where the longest pair of consecutive leg bones (thigh and shin)
      starts; the shoulder is two bones above the wrist, the wrist being the first joint of the
      arm chain that branches (fingers), else the chain's end.
    * ``spine``: bones from the pelvis up to the chest. ``legs``: every bone below the hips.
      ``arms``: every bone beyond the shoulders (upper arm, forearm, hand, fingers).
      ``head``: neck and head. ``hips``: pelvis to hip joints. ``shoulders``: chest to
      shoulder joints (collar bones). ``all``: every bone.
    """
    off = sk.offsets if offsets is None else offsets
    lengths = sk.bone_lengths(off)
    if bones is not None:
        lengths = np.where(bones, lengths, 0.0)
    rest = sk.rest_positions(off) if pose is None else np.asarray(pose, dtype=np.float64)
    groups: dict[str, list[int]] = {g: [] for g in GROUP_NAMES}
    groups["all"] = [j for j in range(sk.n_joints) if lengths[j] > 0]

    def extent(j: int) -> int:
        return len(sk.subtree(j))

    pelvis = 0
    while len(sk.children(pelvis)) == 1:
        pelvis = sk.children(pelvis)[0]
    kids = sk.children(pelvis)
    up_vec = axis_vector(up) if up else None
    if len(kids) < 3:
        if up_vec is None:
            span = np.ptp(rest, axis=0) if sk.n_joints > 1 else np.array([0, 1.0, 0])
            up_vec = AXES["xyz"[int(np.argmax(span))]] if span.max() > 0 else AXES["y"]
        return BodyParts(groups, None, None, [], [], [], up_vec)
    spine_child = max(kids, key=extent)
    others = [c for c in kids if c != spine_child]
    if up_vec is None:
        upper = rest[sk.subtree(spine_child)].mean(axis=0)
        lower = np.mean([rest[sk.subtree(c)].mean(axis=0) for c in others], axis=0)
        v = upper - lower
        k = int(np.argmax(np.abs(v)))
        up_vec = np.sign(v[k]) * AXES["xyz"[k]] if abs(v[k]) > 0 else AXES["y"]
    height = rest @ up_vec
    legs = sorted(others, key=lambda c: height[sk.subtree(c)].min())[:2]
    legs = [c for c in legs if height[sk.subtree(c)].min() < height[pelvis]]
    leg_roots, leg_chains = [], []
    for c in sorted(legs):
        chain = [pelvis] + _main_chain(sk, c, lengths)
        hip = _hip(sk, chain, lengths)
        leg_roots.append(hip)
        leg_chains.append(chain[chain.index(hip):])
        groups["legs"] += [j for j in sk.subtree(hip) if j != hip]
        groups["hips"] += [j for j in chain[1:chain.index(hip) + 1]]
    chest = spine_child
    while len(sk.children(chest)) == 1:
        chest = sk.children(chest)[0]
    groups["spine"] = [j for j in sk.subtree(spine_child) if j in _path(sk, spine_child, chest)]
    arm_roots: list[int] = []
    top = sk.children(chest)
    if len(top) >= 2:
        reach = {c: lengths[_main_chain(sk, c, lengths)].sum() for c in top}
        head = min(top, key=lambda c: reach[c])
        groups["head"] = sk.subtree(head)
        arms = sorted([c for c in top if c != head], key=extent, reverse=True)[:2]
        for c in sorted(arms):
            chain = [chest] + _main_chain(sk, c, lengths)
            shoulder = _shoulder(sk, chain, lengths)
            arm_roots.append(shoulder)
            groups["arms"] += [j for j in sk.subtree(shoulder) if j != shoulder]
            groups["shoulders"] += chain[1:chain.index(shoulder) + 1]
    for g in groups:
        groups[g] = sorted(j for j in set(groups[g]) if lengths[j] > 0)
    return BodyParts(groups, pelvis, chest, leg_roots, arm_roots, leg_chains, up_vec)


def _path(sk: Skeleton, top: int, bottom: int) -> list[int]:
    """Joints from ``top`` down to its descendant ``bottom``, both included."""
    up = sk.path_to_root(bottom)
    return up[: up.index(top) + 1][::-1]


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
    """
    off = sk.offsets if offsets is None else offsets
    lengths = sk.bone_lengths(off)
    if bones is not None:
        lengths = np.where(bones, lengths, 0.0)
    if parts.leg_chains:
        return float(np.mean([lengths[chain[1:]].sum() for chain in parts.leg_chains]))
    return float(lengths.sum())


def toe_joints(feet: list[list[int]]) -> list[int]:
    """Each foot's toe joint: the last joint of the foot chain (the ankle where there is none)."""
    return [int(f[-1]) for f in feet]


def foot_joints(skeleton: Skeleton, parts: BodyParts) -> list[list[int]]:
    """For each leg, the joints from the ankle down (ankle, foot, toes)."""
    feet = []
    lengths = skeleton.bone_lengths()
    for chain in parts.leg_chains:
        ends = [j for j in chain[1:] if lengths[j] > 0] or chain[1:]
        if len(ends) >= 2:
            feet.append(chain[chain.index(ends[1]):])
        elif ends:
            feet.append([ends[-1]])
    return feet

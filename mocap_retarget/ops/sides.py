"""Sides: a clip mirrored, left and right swapped (``--mirror``).

The clip is reflected across the skeleton's own side plane, each side's motion driving the other
side's joints. With S the reflection (normal n, the hips' left-right axis), m(j) the joint on the
other side that plays joint j's part (j itself on the midline) and G the joints' world rotations,
joint j takes the world rotation

    G'_j = S G_m(j) S Q_j

where Q_j is the rest turn that takes j's own bones onto the directions S gives its partner's
(the identity on a skeleton whose two sides are mirror images). Only rotations change, and
the translations of links that move (the root, Bandai's ``Hips``), so the skeleton keeps its own
rest pose and bone lengths; where the two sides are equal, every joint lands on the reflection of
its partner exactly.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..core.kinematics import wahba_rotation
from ..core.motion import Motion, frame_blocks
from ..core.skeleton import Skeleton
from ._body import ClipBody, clip_body
from ._channels import put_rotation, put_translation

__all__ = ["mirror", "side_normal", "partners"]

#: siblings off the midline (eyes, a jaw's corners) are each other's mirror images when the
#: reflection of one's direction is within this cosine of the other's
SIBLING_COS = 0.95
#: children of two paired joints are matched by trying every assignment up to this many
MAX_BRUTE = 6


def mirror(motion: Motion, up: str | np.ndarray | None = None, frame: int = 0) -> Motion:
    """The clip with left and right swapped, reflected across the skeleton's side plane.

    Parameters
    ----------
    motion : Motion
    up : str or ndarray (3,), optional
        The clip's up axis where known; found from the clip when omitted.
    frame : int
        The frame whose pelvis the side plane passes through (the first frame a range keeps).

    Returns
    -------
    Motion
        The same skeleton, rest pose and frames. The side plane passes through that frame's
        pelvis, normal to the hips' left-right axis at rest made horizontal (:func:`side_normal`);
        the sides are the body finder's (from the geometry), each joint paired with the one its
        position plays on the other side (:func:`partners`). Where the sides' bones are mirror
        images, every joint relative to the pelvis is the reflection of its partner's, and the
        pelvis path is reflected; elsewhere, the skeleton keeps its own bone lengths.

    Raises
    ------
    ValueError
        No pelvis with a left and a right leg (nothing to tell the sides by).

    Examples
    --------
    >>> import numpy as np
    >>> from mocap_retarget import mirror, read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> other = mirror(walk)
    >>> names = walk.skeleton.names
    >>> left, right = names.index("LeftWrist"), names.index("RightWrist")
    >>> p, q = walk.positions()[100], other.positions()[100]
    >>> flip = np.array([-1.0, 1.0, 1.0])  # the walk's hips lie along x
    >>> bool(np.allclose(q[left] - q[0], flip * (p[right] - p[0])))
    True
    >>> bool(np.allclose(mirror(other).values, walk.values))  # twice is the clip again
    True
    """
    body = clip_body(motion, up)
    sk = motion.skeleton
    offsets = motion.realised_offsets()
    normal = side_normal(motion, body, offsets, frame)
    S = np.eye(3) - 2.0 * np.outer(normal, normal)
    partner = partners(sk, body, offsets, S)
    moving = motion.moving_links()
    turns = _rest_turns(sk, offsets, partner, S, moving)
    values = motion.values.copy()
    if motion.n_frames == 0:
        return Motion(sk, values, motion.frame_time)
    centre = Motion(sk, motion.values[frame:frame + 1], motion.frame_time).positions()[0, body.pelvis]
    flips = _sign_flips(sk, partner, normal, turns)
    for a, b in frame_blocks(motion.n_frames, sk.n_joints):
        values[a:b] = _mirrored(Motion(sk, motion.values[a:b], motion.frame_time), partner, S, turns, moving,
                                centre, flips)
    return Motion(sk, values, motion.frame_time)


def side_normal(motion: Motion, body: ClipBody, offsets: np.ndarray | None = None, frame: int = 0) -> np.ndarray:
    """The side plane's normal, shape (3,): the hips' left-right axis (right hip to left), at rest,
    made horizontal; where the rest pose does not stand (Bandai's lies along x: its hips' axis is
    vertical), the hips' axis on ``frame``, made horizontal.

    >>> from mocap_retarget import read_bvh
    >>> from mocap_retarget.ops._body import clip_body
    >>> from mocap_retarget.ops.sides import side_normal
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> side_normal(walk, clip_body(walk)).tolist()  # its left is +x
    [1.0, 0.0, 0.0]
    """
    sk = motion.skeleton
    rest = sk.rest_positions(motion.realised_offsets() if offsets is None else offsets)
    left, right = body.hips
    up = body.up

    def level(v):
        return v - (v @ up) * up

    axis = level(rest[left] - rest[right])
    if not body.stands or np.linalg.norm(axis) <= 0.5 * np.linalg.norm(rest[left] - rest[right]):
        if motion.n_frames:
            first = Motion(sk, motion.values[frame:frame + 1], motion.frame_time).positions()[0]
            axis = level(first[left] - first[right])
    norm = np.linalg.norm(axis)
    if norm <= 0:
        raise ValueError("the hips have no left-right axis to mirror across")
    return axis / norm


def partners(sk: Skeleton, body: ClipBody, offsets: np.ndarray, S: np.ndarray) -> np.ndarray:
    """For each joint, the joint that plays its part on the other side, shape (J,) int.

    Each pair of limbs the body finder gives (legs, arms: left and right from the geometry) is
    paired down their subtrees, children matched by where their subtrees reach at rest (the one
    side's reflected onto the other's); children off the midline that are each other's mirror
    images (eyes) are paired the same way. Every other joint (the spine, the head, a joint one
    side has and the other lacks) is its own partner.

    Returns
    -------
    ndarray, shape (J,), int
        ``partner[partner[j]] == j``.

    >>> import numpy as np
    >>> from mocap_retarget import read_bvh
    >>> from mocap_retarget.ops._body import clip_body
    >>> from mocap_retarget.ops.sides import partners
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> names = walk.skeleton.names
    >>> m = partners(walk.skeleton, clip_body(walk), walk.realised_offsets(), np.diag([-1.0, 1, 1]))
    >>> names[m[names.index("LeftKnee")]], names[m[names.index("Head")]]
    ('RightKnee', 'Head')
    """
    J = sk.n_joints
    partner = np.arange(J)
    rest = sk.rest_positions(offsets)
    kids = [sk.children(j) for j in range(J)]
    reach = _reaches(sk, rest)
    scale = max(float(np.ptp(rest, axis=0).max()), 1e-12)

    def pair(a: int, b: int) -> None:
        partner[a], partner[b] = b, a
        for c, d in _match(kids[a], kids[b], reach, S, sk):
            pair(c, d)

    in_limbs = set()
    for a, b in body.limbs:
        pair(a, b)
        in_limbs.update(sk.subtree(a) + sk.subtree(b))
    for j in range(J):
        if j in in_limbs:
            continue
        free = [c for c in kids[j] if partner[c] == c and c not in in_limbs]
        lateral = [c for c in free  # off the midline: its reflection lies elsewhere
                   if np.linalg.norm(reach[c] - S @ reach[c]) > 0.1 * max(np.linalg.norm(reach[c]), 1e-9 * scale)]
        for c, d in itertools.combinations(lateral, 2):
            if partner[c] != c or partner[d] != d or len(sk.subtree(c)) != len(sk.subtree(d)):
                continue
            if _cos(S @ reach[c], reach[d]) > SIBLING_COS:
                pair(c, d)
    return partner


def _reaches(sk: Skeleton, rest: np.ndarray) -> np.ndarray:
    """Rest direction (J, 3) from each joint's parent to the middle of its subtree (its joints and
    End Sites): what tells a toe from a heel, a thumb from a finger."""
    out = np.zeros((sk.n_joints, 3))
    for j in range(sk.n_joints):
        sub = sk.subtree(j)
        sites = [rest[k] + sk.end_sites[k] for k in sub if k in sk.end_sites]
        pts = np.vstack([rest[sub]] + ([np.array(sites)] if sites else []))
        base = rest[sk.parents[j]] if sk.parents[j] >= 0 else rest[j]
        out[j] = pts.mean(axis=0) - base
    return out


def _cos(a: np.ndarray, b: np.ndarray) -> float:
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    return float(a @ b / (na * nb)) if na > 0 and nb > 0 else (1.0 if na == nb == 0 else 0.0)


def _match(ka: list[int], kb: list[int], reach: np.ndarray, S: np.ndarray, sk: Skeleton) -> list[tuple[int, int]]:
    """Pairs of the children of two paired joints: the assignment whose reflected rest reaches
    agree best (equal subtree sizes first); children left over have no partner."""
    if not ka or not kb:
        return []
    if len(ka) == 1 and len(kb) == 1:
        return [(ka[0], kb[0])]
    small, large, flip = (ka, kb, False) if len(ka) <= len(kb) else (kb, ka, True)

    def score(c: int, d: int) -> float:
        a, b = (d, c) if flip else (c, d)
        return _cos(S @ reach[a], reach[b]) - (len(sk.subtree(a)) != len(sk.subtree(b)))

    if len(large) <= MAX_BRUTE:
        best = max(itertools.permutations(large, len(small)),
                   key=lambda perm: sum(score(c, d) for c, d in zip(small, perm)))
        pairs = list(zip(small, best))
    else:  # greedy, best pairs first
        cands = sorted(((score(c, d), c, d) for c in small for d in large), reverse=True)
        used, pairs = set(), []
        for _, c, d in cands:
            if c not in used and d not in used:
                used.update((c, d))
                pairs.append((c, d))
    return [(d, c) if flip else (c, d) for c, d in pairs]


def _rest_turns(sk: Skeleton, offsets: np.ndarray, partner: np.ndarray, S: np.ndarray,
                moving: np.ndarray) -> np.ndarray:
    """Q (J, 3, 3): for each joint, the rotation taking its bones (to its children and End Site)
    onto the reflections of its partner's, fitted over them (the identity where they agree, or
    where the joint has no bone to compare)."""
    J = sk.n_joints
    turns = np.broadcast_to(np.eye(3), (J, 3, 3)).copy()
    scale = max(float(np.abs(offsets).max()) if offsets.size else 0.0, 1e-12)
    for j in range(J):
        m = int(partner[j])
        own, theirs = [], []
        for c in sk.children(j):
            d = int(partner[c])
            if sk.parents[d] == m and not moving[c] and not moving[d]:
                own.append(offsets[c])
                theirs.append(S @ offsets[d])
        if j in sk.end_sites and m in sk.end_sites:
            own.append(sk.end_sites[j])
            theirs.append(S @ sk.end_sites[m])
        keep = [(a, b) for a, b in zip(own, theirs)
                if np.linalg.norm(a) > 1e-9 * scale and np.linalg.norm(b) > 1e-9 * scale]
        if not keep:
            continue
        a = np.array([v / np.linalg.norm(v) for v, _ in keep])
        b = np.array([v / np.linalg.norm(v) for _, v in keep])
        if np.abs(a - b).max() <= 1e-12:
            continue
        w = np.array([np.linalg.norm(u) * np.linalg.norm(v) for u, v in keep])
        turns[j] = wahba_rotation(a, b, w / w.max())
    return turns


def _sign_flips(sk: Skeleton, partner: np.ndarray, normal: np.ndarray, turns: np.ndarray) -> dict[int, np.ndarray]:
    """Joints whose mirrored Euler angles are their partner's with signs flipped: where the plane
    is normal to an axis (S R_u(a) S is R_u(a) about the normal, R_u(-a) about the other two), and
    the two have the same rotation order. Joint -> the signs (k,) of its channels.

    Exact where neither the joint nor its parent has a rest turn and the partner's parent is the
    parent's partner; elsewhere the flipped angles are only where the Euler solution is sought.
    """
    axis = int(np.argmax(np.abs(normal)))
    if abs(normal[axis]) < 1.0 - 1e-12:
        return {}
    out = {}
    for j in range(sk.n_joints):
        order = sk.rotation_order(j)
        if order and sk.rotation_order(int(partner[j])) == order:
            out[j] = np.array([1.0 if "XYZ".index(a) == axis else -1.0 for a in order])
    return out


def _exact(sk: Skeleton, partner: np.ndarray, turns: np.ndarray, j: int) -> bool:
    """Whether joint ``j``'s mirrored local rotation is S R_m(j) S (see :func:`_sign_flips`)."""
    m, p = int(partner[j]), int(sk.parents[j])
    eye = np.eye(3)
    if np.abs(turns[j] - eye).max() > 1e-12:
        return False
    if p < 0:
        return sk.parents[m] < 0
    return sk.parents[m] == partner[p] and np.abs(turns[p] - eye).max() <= 1e-12


def _mirrored(block: Motion, partner: np.ndarray, S: np.ndarray, turns: np.ndarray, moving: np.ndarray,
              centre: np.ndarray, flips: dict[int, np.ndarray]) -> np.ndarray:
    """The mirrored channel values (n, C) of a block of frames."""
    sk = block.skeleton
    G, X = block.world()
    values = block.values.copy()
    world = np.einsum("ab,fjbc,cd,jde->fjae", S, G[:, partner], S, turns)  # G'_j = S G_m(j) S Q_j
    for j in range(sk.n_joints):
        m, p = int(partner[j]), int(sk.parents[j])
        flipped = flips[j] * block.values[:, sk.rotation_columns(m)] if j in flips else None
        if flipped is not None and _exact(sk, partner, turns, j):
            values[:, sk.rotation_columns(j)] = flipped
        elif sk.rotation_order(j):
            local = world[:, j] if p < 0 else np.swapaxes(world[:, p], -1, -2) @ world[:, j]
            put_rotation(values, sk, j, local, near=flipped)
        if p < 0:
            put_translation(values, sk, j, centre + (X[:, m] - centre) @ S.T)
        elif moving[j]:
            rel = (X[:, m] - X[:, partner[p]]) @ S.T
            put_translation(values, sk, j, np.einsum("fba,fb->fa", world[:, p], rel))
    return values

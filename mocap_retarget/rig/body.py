"""The body of a skeleton, found from its tree and a pose (:func:`find_body`), not from joint names.

1. the pelvis (where the spine and two legs branch), the chest (where two arms branch), the head,
   and in each limb its root, middle and end joints (hip, knee, ankle / shoulder, elbow, wrist),
   the toes and the fingers;
2. left and right come from geometry: the feet point forward and the knees bend forward, so
   with the body's up axis they tell which leg is on which side (names only where the geometry
   says nothing, and to confirm); a rest pose read without frames that does not stand (Bandai's:
   every bone along its joint's x axis) has no such geometry: names, else the usual BVH left
   (+X, or the one the rig's given up axis implies).

Names only break ties (``Left``/``Right``, ``L``/``R``, ``_l``, ``.L``, ``prefix:`` namespaces,
finger names, ``_End`` tips, ``Twist``/``Roll`` joints: :func:`name_tokens`, :func:`name_side`):
joint *roles* never come from names, since they lie (Xsens-style ``RightShoulder`` is the upper
arm, CMU's is the clavicle).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from ..core.arrays import unique_ints
from ..core.motion import Motion
from ..core.skeleton import Skeleton

__all__ = ["AXES", "FINGERS", "axis_vector", "Body", "Limb", "find_body", "name_side", "name_tokens",
           "rest_stands"]

AXES = {"x": np.array([1.0, 0, 0]), "y": np.array([0, 1.0, 0]), "z": np.array([0, 0, 1.0])}


def axis_vector(up: str) -> np.ndarray:
    """``'y'``, ``'+z'``, ``'-y'`` ... -> unit vector, shape (3,).

    Examples
    --------
    >>> axis_vector("-z").tolist()
    [-0.0, -0.0, -1.0]
    """
    s = up.strip().lower()
    sign = -1.0 if s.startswith("-") else 1.0
    s = s.lstrip("+-")
    if s not in AXES:
        raise ValueError(f"up axis {up!r}: use x, y, z, optionally with a sign")
    return sign * AXES[s]


#: poses sampled from a clip to find its body (sides, heights)
N_POSES = 32
#: a geometric left/right cue (forward foot reach + knee bend over a clip, in leg lengths) must
#: exceed this; in a rest pose (feet only) REST_SIDE_CUE: real rest feet reach forward 0.15-0.27
#: leg lengths on the shared files, a foot pointing down swung by 40 degrees at most 0.06
SIDE_CUE = 0.02
REST_SIDE_CUE = 0.1
#: a rest pose with an ankle this many leg lengths above the pelvis (along the pelvis-to-chest
#: line) does not stand (:func:`rest_stands`): Bandai's folded left leg is 0.43-0.97 above with
#: its bones swung at rest by up to 40 degrees (the issue's check, 40 seeds), a CMU rest's
#: swung legs at most 0.12
STAND_ANKLE = 0.25
#: in an arm, bones at least this fraction of the longest are "long" (collar, upper arm, forearm)
LONG_BONE = 0.5

# ------------------------------------------------------------------------------ names
_TOKEN = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")
_SIDE_WORDS = {"l": "L", "left": "L", "lft": "L", "r": "R", "right": "R", "rt": "R", "rgt": "R"}
_TIP_WORDS = {"end", "nub", "top", "tip", "site", "endsite"}
_TWIST_WORDS = {"twist", "roll"}
FINGERS = ("thumb", "index", "middle", "ring", "pinky")
_FINGER_WORDS = {"thumb": "thumb", "pollex": "thumb", "index": "index", "pointer": "index",
                 "middle": "middle", "mid": "middle", "ring": "ring", "pinky": "pinky",
                 "pinkie": "pinky", "little": "pinky"}


def name_tokens(name: str) -> list[str]:
    """Lower-case words of a joint name without its namespace: ``mixamorig:LeftUpLeg`` ->
    ``['left', 'up', 'leg']``, ``upperarm.L`` -> ``['upperarm', 'l']``, ``LHipJoint`` ->
    ``['l', 'hip', 'joint']``.

    Examples
    --------
    >>> name_tokens("mixamorig:LeftUpLeg"), name_tokens("upperarm.L"), name_tokens("LHipJoint")
    (['left', 'up', 'leg'], ['upperarm', 'l'], ['l', 'hip', 'joint'])
    """
    base = re.split(r"[:|]", name)[-1]
    return [t.lower() for t in _TOKEN.findall(base)]


def name_side(name: str) -> str | None:
    """``'L'``, ``'R'`` or None: the side a joint name says (Left/Right, L/R, _l, .L, l/r prefixes).

    Examples
    --------
    >>> name_side("LHipJoint"), name_side("upperarm.R"), name_side("Spine")
    ('L', 'R', None)
    """
    sides = {_SIDE_WORDS[t] for t in name_tokens(name) if t in _SIDE_WORDS}
    return sides.pop() if len(sides) == 1 else None


def _is_tip(name: str) -> bool:
    """A name that says the joint only marks an end (``HeadTop_End``, ``Toe0Nub``)."""
    return any(t in _TIP_WORDS for t in name_tokens(name))


def _is_twist(name: str) -> bool:
    return any(t in _TWIST_WORDS for t in name_tokens(name))


def _finger_name(names: list[str]) -> str | None:
    """The finger a path's joint names say (thumb, index, middle, ring, pinky; 3ds Max
    ``Finger0``..``Finger4``), or None."""
    found = set()
    for n in names:
        tokens = name_tokens(n)
        found.update(_FINGER_WORDS[t] for t in tokens if t in _FINGER_WORDS)
        for a, b in zip(tokens, tokens[1:]):
            if a == "finger" and b.isdigit() and int(b) < 5:
                found.add(FINGERS[int(b)])
    return found.pop() if len(found) == 1 else None


def _bare(name: str) -> tuple[str, ...]:
    """Name words without side words: what two names must share to 'agree'."""
    return tuple(t for t in name_tokens(name) if t not in _SIDE_WORDS)


# ------------------------------------------------------------------------------ skeleton view
@dataclass
class _View:
    """A skeleton with what the body search reads: lengths, rest pose, sampled poses."""

    sk: Skeleton
    offsets: np.ndarray          # (J, 3) as the motion realises them
    lengths: np.ndarray          # (J,) bone length ending at each joint; 0 for roots, moving links
    rest: np.ndarray             # (J, 3) rest positions
    rest_sites: dict             # joint -> (3,) End Site position at rest
    poses: np.ndarray            # (P, J, 3) positions of sampled frames (the rest pose if none)
    pose_sites: dict             # joint -> (P, 3) End Site positions in those poses
    children: list = field(default_factory=list)
    size: np.ndarray = None      # (J,) joints in each subtree
    frame: np.ndarray = None     # (3, 3) rest body frame (forward, left, up), once the legs are found
    moving_clip: bool = False    # the poses are frames of a clip (else the rest pose)
    reach: np.ndarray = None     # (J,) longest path of bones below each joint

    @classmethod
    def of(cls, x: Motion | Skeleton, offsets: np.ndarray | None = None, moving: np.ndarray | None = None) -> "_View":
        """The view of a clip (its realised ``offsets`` (J, 3) and ``moving`` links (J,), where the
        caller has them) or of a skeleton at rest."""
        motion = x if isinstance(x, Motion) else None
        sk = x.skeleton if motion is not None else x
        if motion is not None and motion.n_frames:
            if offsets is None or moving is None:
                offsets, moving = motion.realised_offsets(), motion.moving_links()
        else:
            offsets, moving = sk.offsets.copy(), sk.parents < 0
        lengths = np.where(moving, 0.0, sk.bone_lengths(offsets))
        rest = sk.rest_positions(offsets)
        rest_sites = {j: rest[j] + e for j, e in sk.end_sites.items()}
        if motion is not None and motion.n_frames:
            idx = unique_ints(np.linspace(0, motion.n_frames - 1, min(N_POSES, motion.n_frames)).astype(int))
            rot, poses = Motion(sk, motion.values[idx], motion.frame_time).world()
            pose_sites = {j: poses[:, j] + rot[:, j] @ e for j, e in sk.end_sites.items()}
        else:
            poses, pose_sites = rest[None], {j: p[None] for j, p in rest_sites.items()}
        children = [[] for _ in range(sk.n_joints)]
        for j, p in enumerate(sk.parents):
            if p >= 0:
                children[p].append(j)
        size = np.ones(sk.n_joints, dtype=np.int64)
        for j in range(sk.n_joints - 1, 0, -1):
            if sk.parents[j] >= 0:
                size[sk.parents[j]] += size[j]
        reach = np.zeros(sk.n_joints)
        for j in range(sk.n_joints - 1, -1, -1):
            if children[j]:
                reach[j] = max(reach[c] + lengths[c] for c in children[j])
        return cls(sk, offsets, lengths, rest, rest_sites, poses, pose_sites, children, size,
                   moving_clip=motion is not None and motion.n_frames > 0, reach=reach)

    @property
    def scale(self) -> float:
        return max(float(self.lengths.sum()), 1e-12)

    def name(self, j: int) -> str:
        return self.sk.names[j]

    def chain(self, start: int) -> list[int]:
        """From ``start``, the child whose subtree reaches farthest (sum of bone lengths) at each
        step, down to a leaf."""
        out = [start]
        while self.children[out[-1]]:
            out.append(max(self.children[out[-1]], key=lambda c: self.reach[c] + self.lengths[c]))
        return out

    def n_bones(self, chain: list[int]) -> int:
        return int(sum(self.lengths[j] > 1e-9 * self.scale for j in chain))

    def tip(self, j: int, rest: bool = False) -> np.ndarray:
        """Where joint ``j``'s own bone ends when it is a leaf: its End Site, else itself;
        shape (3,) at rest, (P, 3) in the poses."""
        if rest:
            site = self.rest_sites.get(j)
            return site if site is not None else self.rest[j]
        site = self.pose_sites.get(j)
        return site if site is not None else self.poses[:, j]

    def link_direction(self, j: int) -> np.ndarray | None:
        """Rest direction from joint ``j``'s parent to it if they are apart (an eye, a hand's end
        joint), else :meth:`reach_direction`; shape (3,) or None."""
        p = int(self.sk.parents[j])
        d = self.rest[j] - self.rest[p] if p >= 0 else np.zeros(3)
        n = np.linalg.norm(d)
        return d / n if n > 1e-9 * self.scale else self.reach_direction(j)

    def reach_direction(self, j: int) -> np.ndarray | None:
        """Rest direction of joint ``j``'s bone: to its first descendant at a distance along its
        main chain, else to its End Site; None if it has neither (shape (3,))."""
        for k in self.chain(j)[1:]:
            d = self.rest[k] - self.rest[j]
            if np.linalg.norm(d) > 1e-9 * self.scale:
                return d / np.linalg.norm(d)
        k = self.chain(j)[-1]
        d = self.tip(k, rest=True) - self.rest[j]
        n = np.linalg.norm(d)
        return d / n if n > 1e-9 * self.scale else None


def _path_down(sk: Skeleton, top: int, bottom: int) -> list[int]:
    """Joints from ``top`` down to its descendant ``bottom``, both included."""
    up = sk.path_to_root(bottom)
    return up[: up.index(top) + 1][::-1]


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


# ------------------------------------------------------------------------------ body
@dataclass
class Limb:
    """One arm or leg.

    Attributes
    ----------
    side : {'L', 'R'}
    root, mid, end : int
        Hip, knee, ankle (leg) or shoulder, elbow, wrist (arm).
    base : list of int
        Joints between the trunk joint (pelvis, chest) and ``root``: CMU's ``LHipJoint``, collars.
    upper, lower : list of int
        Joints between ``root`` and ``mid``, and between ``mid`` and ``end`` (in-chain twists).
    extremity : list of int
        Leg: the joints after the ankle along the foot (toes, toe tip).
    fingers : dict of str to list of int
        Arm: each finger's joints from the wrist's child to its tip, by name (thumb, index,
        middle, ring, pinky).
    side_from : str
        How the side was decided: ``geometry``, ``names`` or ``guess``.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> leg = find_body(walk).legs["L"]
    >>> [walk.skeleton.names[j] for j in (leg.root, leg.mid, leg.end, *leg.extremity)], leg.side_from
    (['LeftHip', 'LeftKnee', 'LeftAnkle', 'LeftToe'], 'geometry')
    """

    side: str
    root: int
    mid: int
    end: int
    base: list[int]
    upper: list[int]
    lower: list[int]
    extremity: list[int] = field(default_factory=list)
    fingers: dict[str, list[int]] = field(default_factory=dict)
    side_from: str = "geometry"


@dataclass
class Body:
    """A skeleton's body found from its tree and a pose (:func:`find_body`).

    Attributes
    ----------
    pelvis, chest, head : int or None
    root_path : list of int
        Joints from the root down to the pelvis, the pelvis excluded (a static ``joint_Root``).
    spine : list of int
        Joints between the pelvis and the chest.
    neck : list of int
        Joints between the chest and the head.
    legs, arms : dict of str to Limb
        By side, ``'L'`` and ``'R'``.
    leg_limbs, arm_limbs : list of Limb
        Every leg and arm found, in the order of the trunk's child each starts from (whether or
        not their sides could be told): what the groups of :func:`~.parts.body_parts` hold.
    frame : ndarray, shape (3, 3)
        Rest-pose body frame: columns forward, left, up (from the rest pose itself, so a rest
        pose lying along x has its own frame).
    missing : list of str
        Parts not found (``'left leg'``, ``'chest'``...).
    notes : list of str
        How the sides were decided, and where names disagree.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> body = find_body(walk)
    >>> [walk.skeleton.names[j] for j in (body.pelvis, body.chest, body.head)], body.missing
    (['Hips', 'Chest3', 'Head'], [])
    >>> body.frame.shape  # forward, left, up
    (3, 3)
    """

    pelvis: int | None = None
    chest: int | None = None
    head: int | None = None
    root_path: list[int] = field(default_factory=list)
    spine: list[int] = field(default_factory=list)
    neck: list[int] = field(default_factory=list)
    legs: dict[str, Limb] = field(default_factory=dict)
    arms: dict[str, Limb] = field(default_factory=dict)
    leg_limbs: list[Limb] = field(default_factory=list)
    arm_limbs: list[Limb] = field(default_factory=list)
    frame: np.ndarray = field(default_factory=lambda: np.eye(3))
    missing: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _find_pelvis(v: _View) -> tuple[int, int, list[int]] | None:
    """(pelvis, spine child, leg candidates): going down the largest subtree from the root, the
    first joint with two or more other children whose chains hold two bones or more, each of
    them a smaller subtree than the spine's (which carries the chest, the arms and the head: at a
    quadruped's chest a front leg is as large as the other, and no branch is a pelvis)."""
    j = 0
    while v.children[j]:
        kids = v.children[j]
        big = max(kids, key=lambda c: v.size[c])
        legs = [c for c in kids if c != big and v.n_bones(v.chain(c)) >= 2]
        if len(legs) >= 2 and all(v.size[c] < v.size[big] for c in legs):
            return j, big, legs
        j = big
    return None


def _body_axis(v: _View, low: int, high: int) -> np.ndarray:
    """Per pose, the unit direction from joint ``low`` to joint ``high``, shape (P, 3)."""
    return _unit(v.poses[:, high] - v.poses[:, low])


def _pick_legs(v: _View, pelvis: int, spine: int, legs: list[int]) -> list[int]:
    """The two leg candidates whose subtrees reach lowest (along the pelvis-to-spine axis)."""
    if len(legs) <= 2:
        return legs
    up = _unit(v.poses[:, v.sk.subtree(spine)].mean(axis=1) - v.poses[:, pelvis])
    depth = {c: float(np.mean(np.min(np.einsum("pjk,pk->pj", v.poses[:, v.sk.subtree(c)], up), axis=1)))
             for c in legs}
    return sorted(sorted(legs, key=lambda c: depth[c])[:2])


#: bones an arm's chain holds from the chest (collar, upper arm, forearm); arms of two bones (no
#: collar, or no forearm) are taken where no joint of the spine has two arms of three
ARM_BONES = (3, 2)


def _find_chest(v: _View, spine: int) -> int | None:
    """Up the spine (largest subtree), the first joint with two children of :data:`ARM_BONES`
    bones or more (three; two on a skeleton with no such joint)."""
    for bones in ARM_BONES:
        j = spine
        while v.children[j]:
            if sum(v.n_bones(v.chain(c)) >= bones for c in v.children[j]) >= 2:
                return j
            j = max(v.children[j], key=lambda c: v.size[c])
    return None


def _segments(v: _View, chain: list[int]) -> list[tuple[int, int, float]]:
    """Bones of a limb chain as (start, end, length): zero-length links skipped, a joint named
    as a twist merged into the bone it splits. ``chain[0]`` is the trunk joint; a segment starts
    at the previous one's end (the first at ``chain[1]``)."""
    segs, start, acc = [], chain[1], 0.0
    for j in chain[1:]:
        acc += float(v.lengths[j])
        if acc > 1e-9 * v.scale and not (_is_twist(v.name(j)) and j != chain[-1]):
            if start == j:  # the chain's first joint ends the link from the trunk
                segs.append((chain[0], j, acc))
            else:
                segs.append((start, j, acc))
            start, acc = j, 0.0
    return segs


def _leg_roles(v: _View, chain: list[int]) -> tuple[int, int, int] | None:
    """Hip, knee, ankle: where the longest pair of consecutive bones (thigh, shin) starts, bends, ends."""
    segs = [s for s in _segments(v, chain) if s[0] != chain[0]] or _segments(v, chain)
    if len(segs) < 2:
        return None
    k = max(range(len(segs) - 1), key=lambda i: segs[i][2] + segs[i + 1][2])
    return segs[k][0], segs[k][1], segs[k + 1][1]


def _arm_roles(v: _View, chain: list[int]) -> tuple[int, int, int] | None:
    """Shoulder, elbow, wrist: the chain is cut where it branches into fingers (a joint with two
    children that have children of their own); there, the last two consecutive long bones
    (>= LONG_BONE of the longest) are the upper arm and the forearm (the hand and finger bones
    after them are short; collar bones before them)."""
    cut = len(chain)
    for i, j in enumerate(chain[1:], start=1):
        if sum(bool(v.children[c]) for c in v.children[j]) >= 2:
            cut = i + 1
            break
    segs = _segments(v, chain[:cut])
    if len(segs) < 2:
        return None
    top = max(s[2] for s in segs)
    pairs = [i for i in range(len(segs) - 1) if min(segs[i][2], segs[i + 1][2]) >= LONG_BONE * top]
    k = pairs[-1] if pairs else max(range(len(segs) - 1), key=lambda i: segs[i][2] + segs[i + 1][2])
    if segs[k][0] == chain[0]:  # the upper arm cannot start at the chest: it starts at the chain's first joint
        return chain[1], segs[k][1], segs[k + 1][1]
    return segs[k][0], segs[k][1], segs[k + 1][1]


def _between(sk: Skeleton, top: int, bottom: int) -> list[int]:
    """Joints strictly between ``top`` and its descendant ``bottom``."""
    return _path_down(sk, top, bottom)[1:-1]


def _make_limb(v: _View, trunk: int, first: int, arm: bool) -> Limb | None:
    chain = [trunk] + v.chain(first)
    roles = _arm_roles(v, chain) if arm else _leg_roles(v, chain)
    if roles is None:
        return None
    root, mid, end = roles
    limb = Limb("?", root, mid, end, _between(v.sk, trunk, root), _between(v.sk, root, mid),
                _between(v.sk, mid, end))
    if arm:
        limb.fingers = _fingers(v, end)
    else:
        limb.extremity = chain[chain.index(end) + 1:]
    return limb


def _fingers(v: _View, wrist: int) -> dict[str, list[int]]:
    """Each finger's joints (wrist's child to tip), named by their names or else ordered by how
    far forward they leave the hand at rest (thumb first, then index to pinky). Leaves named as
    tips or twists on their own are not fingers."""
    paths = []
    for leaf in v.sk.subtree(wrist)[1:]:
        if v.children[leaf]:
            continue
        path = _path_down(v.sk, wrist, leaf)[1:]
        if len(path) == 1 and (_is_tip(v.name(leaf)) or _is_twist(v.name(leaf))):
            continue
        paths.append(path)
    if not paths:
        return {}
    forward = v.frame[:, 0] if v.frame is not None else np.array([0.0, 0.0, 1.0])

    def base(p: list[int]) -> np.ndarray:
        """Where the finger leaves the hand: its first joint away from the wrist (a swing of the
        finger's own bones moves its tip, not this), else its tip."""
        for j in p:
            if np.linalg.norm(v.rest[j] - v.rest[wrist]) > 1e-9 * v.scale:
                return v.rest[j]
        return v.tip(p[-1], rest=True)

    ahead = {id(p): float((base(p) - v.rest[wrist]) @ forward) for p in paths}
    out: dict[str, list[int]] = {}
    for p in paths:
        label = _finger_name([v.name(j) for j in p])
        if label and label not in out:
            out[label] = p
    rest = [p for p in sorted(paths, key=lambda p: -ahead[id(p)]) if all(p is not q for q in out.values())]
    free = [f for f in FINGERS if f not in out]
    for p, label in zip(rest, free):
        out[label] = p
    return _own_joints({f: out[f] for f in FINGERS if f in out}, v)


def _own_joints(fingers: dict[str, list[int]], v: _View) -> dict[str, list[int]]:
    """Give a joint shared by several fingers' paths (the 60-joint file's thumb hangs off
    ``HandIndex``) to one finger only: the one its name says, else the one its main chain
    continues into; the others' paths start below it."""
    owner: dict[int, str] = {}
    for f, path in fingers.items():
        for j in path:
            sharing = [g for g, p in fingers.items() if j in p]
            if len(sharing) < 2:
                continue
            said = _finger_name([v.name(j)])
            nxt = v.chain(j)[1] if len(v.chain(j)) > 1 else None
            owner[j] = said if said in sharing else next((g for g in sharing if nxt in fingers[g]), sharing[0])
    return {f: [j for j in p if owner.get(j, f) == f] for f, p in fingers.items() if any(owner.get(j, f) == f for j in p)}


def _side_cue(v: _View, pelvis: int, chest: int, a: Limb, b: Limb) -> float:
    """How far forward (in leg lengths) the feet reach, and in a clip the knees bend, if leg
    ``a`` is the left one: positive means ``a`` is left. Forward = (hip_a - hip_b) x up, up =
    pelvis to chest. A rest pose's knees are straight: there only the feet count."""
    P = v.poses
    up = _body_axis(v, pelvis, chest)
    fwd = _unit(np.cross(P[:, a.root] - P[:, b.root], up))
    cue = 0.0
    for leg in (a, b):
        length = float(np.mean(np.linalg.norm(P[:, leg.mid] - P[:, leg.root], axis=-1)
                               + np.linalg.norm(P[:, leg.end] - P[:, leg.mid], axis=-1)))
        if length <= 0:
            continue
        foot = leg.extremity[-1] if leg.extremity else leg.end
        ahead = v.tip(foot) - P[:, leg.end]
        if v.moving_clip:
            ahead = ahead + P[:, leg.mid] - 0.5 * (P[:, leg.root] + P[:, leg.end])
        cue += float(np.mean(np.sum(ahead * fwd, axis=-1))) / length
    return cue / 2


def _limb_name_side(v: _View, limb: Limb, extra: list[int]) -> str | None:
    votes = [name_side(v.name(j)) for j in [limb.root, limb.mid, limb.end] + limb.base + extra]
    n_left, n_right = votes.count("L"), votes.count("R")
    return "L" if n_left > n_right else "R" if n_right > n_left else None


def rest_stands(rest: np.ndarray, pelvis: int, chest: int, legs: list[Limb]) -> bool:
    """Whether a rest pose stands: no ankle more than :data:`STAND_ANKLE` leg lengths above the
    pelvis along the pelvis-to-chest line.

    Bandai's rest (every bone along its joint's x axis) does not: its left leg is folded up beside
    the spine, its right one hangs down, its hips lie along that line's normal and its shoulders
    along another (the chest is turned 90 degrees from the pelvis). Such a rest is no body pose:
    it tells neither the sides nor the up axis (:func:`rig.up_axis`).

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> body = find_body(walk)
    >>> rest_stands(walk.skeleton.rest_positions(), body.pelvis, body.chest, list(body.legs.values()))
    True
    """
    up = _unit(rest[chest] - rest[pelvis])
    for leg in legs:
        length = np.linalg.norm(rest[leg.mid] - rest[leg.root]) + np.linalg.norm(rest[leg.end] - rest[leg.mid])
        if float((rest[leg.end] - rest[pelvis]) @ up) > STAND_ANKLE * length:
            return False
    return True


def _convention_left(up: np.ndarray | None) -> np.ndarray:
    """The left of a character whose geometry does not tell it: facing +Z if Y-up, -Y if Z-up
    (both give +X, the usual BVH left); without an up axis, +X (a crooked rest's own up, snapped,
    could be another axis: a CMU rest with its bones swung by 40 degrees)."""
    if up is None:
        return np.array([1.0, 0.0, 0.0])
    up = np.asarray(up, dtype=np.float64)
    conv = np.array([0.0, 0.0, 1.0]) if abs(up[2]) < 0.7 * np.linalg.norm(up) else np.array([0.0, -1.0, 0.0])
    return np.cross(up, conv)


def _reach(v: _View, limb: Limb, extra: list[int]) -> np.ndarray:
    """Mean rest position of a limb's joints (root to end, and ``extra``)."""
    joints = _path_down(v.sk, limb.root, limb.end) + list(extra)
    return v.rest[joints].mean(axis=0)


def _assign_sides(v: _View, body: Body, pelvis: int, chest: int, legs: list[Limb], arms: list[Limb],
                  up: np.ndarray | None = None) -> None:
    """Sides of the legs (geometry first, then names, else a guess) and of the arms (which side
    of the body they are on, relative to the legs' left).

    A rest pose that does not stand (:func:`rest_stands`, read without frames) has no geometry
    to tell sides by: names, else the convention (:func:`_convention_left`, ``up`` the axis the
    caller knows, if any) by which limb of each pair lies farther toward the left, arms as legs.
    A standing rest's guess (no cue, no names) is the same convention on the hips."""
    a, b = legs
    lying = not v.moving_clip and not rest_stands(v.rest, pelvis, chest, legs)
    cue = 0.0 if lying else _side_cue(v, pelvis, chest, a, b)
    names = (_limb_name_side(v, a, a.extremity), _limb_name_side(v, b, b.extremity))
    named = names[0] if names[0] and names[1] and names[0] != names[1] else None
    if abs(cue) >= (SIDE_CUE if v.moving_clip else REST_SIDE_CUE):
        a_side, how = ("L" if cue > 0 else "R"), "geometry"
        if named and named != a_side:
            body.notes.append(f"legs: the names say the other side ({v.name(a.root)} is {named}); "
                              "the geometry (feet and knees point forward) wins")
    elif named:
        a_side, how = named, "names"
        body.notes.append("legs: sides from the names (the feet and knees do not tell forward)")
    elif lying:
        left = _convention_left(up)
        a_side, how = ("L" if (_reach(v, a, a.extremity) - _reach(v, b, b.extremity)) @ left > 0 else "R"), "guess"
        body.notes.append("legs: sides guessed (the rest pose does not stand, no side in the names): "
                          f"the left is {np.round(left, 3).tolist()}, facing +Z (Y-up) or -Y (Z-up)")
    else:
        left = _convention_left(up)
        a_side, how = ("L" if (v.rest[a.root] - v.rest[b.root]) @ left > 0 else "R"), "guess"
        body.notes.append("legs: sides guessed (no geometric cue, no side in the names): facing +Z "
                          "(Y-up) or -Y (Z-up) assumed")
    a.side, b.side = a_side, "R" if a_side == "L" else "L"
    a.side_from = b.side_from = how
    body.legs = {a.side: a, b.side: b}
    left_hip, right_hip = body.legs["L"].root, body.legs["R"].root
    if len(arms) != 2:
        return
    lat = v.poses[:, left_hip] - v.poses[:, right_hip]
    side_a = 0.0 if lying else float(np.mean(np.sum((v.poses[:, arms[0].root] - v.poses[:, arms[1].root]) * lat,
                                                    axis=-1)))
    arm_names = tuple(_limb_name_side(v, arm, []) for arm in arms)
    if abs(side_a) > 1e-9 * v.scale ** 2:
        first, how = ("L" if side_a > 0 else "R"), "geometry"
    elif arm_names[0] and arm_names[0] != arm_names[1]:
        first, how = arm_names[0], "names"
    elif lying:
        left = _convention_left(up)
        first, how = ("L" if (_reach(v, arms[0], []) - _reach(v, arms[1], [])) @ left > 0 else "R"), "guess"
    else:
        first, how = "L", "guess"
    arms[0].side, arms[1].side = first, "R" if first == "L" else "L"
    arms[0].side_from = arms[1].side_from = how
    if arm_names[0] and arm_names[1] and arm_names[0] != arm_names[1] and arm_names[0] != first:
        body.notes.append(f"arms: the names say the other side ({v.name(arms[0].root)} is {arm_names[0]}); "
                          "the geometry wins")
    body.arms = {arm.side: arm for arm in arms}


def _rest_frame(v: _View, pelvis: int, chest: int, left_hip: int, right_hip: int) -> np.ndarray:
    """Columns forward, left, up of the rest pose (up: pelvis to chest; left: right hip to left)."""
    up = _unit(v.rest[chest] - v.rest[pelvis])
    lat = v.rest[left_hip] - v.rest[right_hip]
    left = _unit(lat - (lat @ up) * up)
    return np.stack([np.cross(left, up), left, up], axis=1)


def _head_chain(v: _View, pelvis: int, chest: int, arms: list[int]) -> list[int]:
    """Neck joints then the head: the chest child (not an arm) whose chain ends highest; end
    joints (named as tips) and leaves beside others (eyes, jaw) are the head's, not the chain's."""
    others = [c for c in v.children[chest] if c not in arms]
    if not others:
        return []
    up = _body_axis(v, pelvis, chest)
    head = max(others, key=lambda c: float(np.mean(np.sum((v.poses[:, v.chain(c)[-1]] - v.poses[:, chest]) * up,
                                                          axis=-1))))
    chain = v.chain(head)
    while len(chain) > 1 and (_is_tip(v.name(chain[-1])) or len(v.children[chain[-2]]) >= 2):
        chain = chain[:-1]
    return chain


def _arm_children(v: _View, chest: int) -> list[int]:
    """The chest's two children whose chains (:data:`ARM_BONES` bones or more) reach farthest: the arms."""
    for bones in ARM_BONES:
        kids = [c for c in v.children[chest] if v.n_bones(v.chain(c)) >= bones]
        if len(kids) >= 2:
            break
    reach = {c: float(v.lengths[v.chain(c)].sum()) for c in kids}
    return sorted(sorted(kids, key=lambda c: -reach[c])[:2])


def find_body(x: Motion | Skeleton, up: np.ndarray | str | None = None) -> Body:
    """Find a skeleton's body: pelvis, spine, chest, neck, head, legs, arms, fingers, sides.

    Parameters
    ----------
    x : Motion or Skeleton
        With frames, a sample of up to :data:`N_POSES` frames is the pose read (Bandai's rest
        pose lies along x); else the rest pose.
    up : ndarray (3,) or str, optional
        The skeleton's up axis where known ('y', 'z'...): only the convention that guesses sides
        where neither the geometry nor the names tell them uses it (:func:`_assign_sides`).

    Returns
    -------
    Body
        ``missing`` lists the parts not found.

    Notes
    -----
    * The pelvis: going down the largest subtree from the root, the first joint with at least
      two other children whose chains hold two bones or more, each a smaller subtree than its
      largest child's (static roots, a floor root and one-bone helpers such as IK targets are
      skipped; a quadruped has no such joint); its largest child starts the spine, the two
      other chains reaching lowest are the legs.
    * The chest: up the spine, the first joint with two children of three bones or more (the
      arms; of two bones where no joint has two of three: arms without a collar or a forearm);
      the head branch is its other child whose chain ends highest.
    * Hip, knee, ankle: where the longest pair of consecutive leg bones starts, bends and ends.
      Shoulder, elbow, wrist: the last two consecutive long bones before the fingers branch.
    * Left and right: see :func:`_side_cue`; arms by which side of the body they are on.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> body = find_body(walk)
    >>> sorted(body.legs), sorted(body.arms), walk.skeleton.names[body.arms["R"].end]
    (['L', 'R'], ['L', 'R'], 'RightWrist')
    """
    return _find_in(_View.of(x), up)


def _find_in(v: _View, up: np.ndarray | str | None = None) -> Body:
    """:func:`find_body` on a skeleton's view."""
    body = Body()
    found = _find_pelvis(v)
    if found is None:
        body.missing = ["pelvis", "left leg", "right leg", "chest", "left arm", "right arm"]
        return body
    pelvis, spine_child, leg_kids = found
    body.pelvis = pelvis
    body.root_path = v.sk.path_to_root(pelvis)[1:][::-1]
    legs = [limb for c in _pick_legs(v, pelvis, spine_child, leg_kids)
            if (limb := _make_limb(v, pelvis, c, arm=False)) is not None]
    chest = _find_chest(v, spine_child)
    body.chest = chest
    arm_kids = _arm_children(v, chest) if chest is not None else []
    if chest is not None:
        body.spine = _between(v.sk, pelvis, chest)
    if len(legs) == 2 and chest is not None:
        left0, right0 = legs[0].root, legs[1].root  # provisional frame: fingers are ordered along forward
        v.frame = _rest_frame(v, pelvis, chest, left0, right0)
    arms = [limb for c in arm_kids if (limb := _make_limb(v, chest, c, arm=True)) is not None]
    body.leg_limbs, body.arm_limbs = legs, arms
    if len(legs) == 2 and chest is not None:
        if isinstance(up, str):
            up = axis_vector(up)
        _assign_sides(v, body, pelvis, chest, legs, arms, up)
        body.frame = _rest_frame(v, pelvis, chest, body.legs["L"].root, body.legs["R"].root)
        if body.frame[:, 0] @ v.frame[:, 0] < 0:  # the provisional forward was backwards: reorder fingers
            v.frame = body.frame
            for arm in arms:
                arm.fingers = _fingers(v, arm.end)
    else:
        for limb in legs:
            limb.side = name_side(v.name(limb.root)) or "?"
        body.legs = {limb.side: limb for limb in legs}
    if chest is not None:
        chain = _head_chain(v, pelvis, chest, arm_kids)
        if chain:
            body.head, body.neck = chain[-1], chain[:-1]
    for side, word in (("L", "left"), ("R", "right")):
        if side not in body.legs:
            body.missing.append(f"{word} leg")
    if chest is None:
        body.missing.append("chest (where the arms branch)")
    for side, word in (("L", "left"), ("R", "right")):
        if side not in body.arms:
            body.missing.append(f"{word} arm")
    return body

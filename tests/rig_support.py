"""Synthetic rigs made from a real file's skeleton, for the cross-skeleton tests.

Every builder returns a new :class:`Skeleton` and ``names``: for each joint of the new skeleton,
the name of the original joint it is (None for a joint the original does not have), so a test
knows which pairs a correct map must hold.
"""

from __future__ import annotations

import numpy as np

from mocap_retarget.core.kinematics import axis_matrices
from mocap_retarget.core.motion import Motion
from mocap_retarget.core.skeleton import Skeleton
from mocap_retarget.rig.body import find_body


def zero_frames(sk: Skeleton, frame_time: float = 1 / 30) -> Motion:
    """A clip of 0 frames: the skeleton alone, as a rig file without motion."""
    return Motion(sk, np.zeros((0, sk.n_channels)), frame_time)


def rebuild(sk: Skeleton, order: list[int], names: list[str] | None = None, offsets=None,
            channels=None, end_sites=None) -> Skeleton:
    """The joints ``order`` (old indices; parents before children) as a new skeleton."""
    new = {old: i for i, old in enumerate(order)}
    off = sk.offsets if offsets is None else offsets
    ch = sk.channels if channels is None else channels
    es = sk.end_sites if end_sites is None else end_sites
    return Skeleton([names[o] if names else sk.names[o] for o in order],
                    [new[sk.parents[o]] if sk.parents[o] >= 0 else -1 for o in order],
                    [off[o] for o in order], [ch[o] for o in order],
                    {new[o]: e for o, e in es.items() if o in new})


def renamed(sk: Skeleton, fn) -> tuple[Skeleton, list[str]]:
    """Every joint renamed by ``fn(name)``."""
    return Skeleton([fn(n) for n in sk.names], sk.parents, sk.offsets, sk.channels, sk.end_sites), list(sk.names)


def shuffled(sk: Skeleton, seed: int = 0) -> tuple[Skeleton, list[str]]:
    """The same tree written with every joint's children in another order."""
    rng = np.random.default_rng(seed)
    kids = [[] for _ in range(sk.n_joints)]
    for j, p in enumerate(sk.parents):
        if p >= 0:
            kids[p].append(j)
    order: list[int] = []

    def visit(j: int) -> None:
        order.append(j)
        for c in rng.permutation(kids[j]) if kids[j] else []:
            visit(int(c))

    visit(0)
    out = rebuild(sk, order)
    return out, [sk.names[o] for o in order]


def insert_joint(sk: Skeleton, child: str, name: str, fraction: float = 0.5,
                 channels=("Zrotation", "Xrotation", "Yrotation")) -> tuple[Skeleton, list[str | None]]:
    """A joint ``name`` inserted on the bone that ends at ``child``, at ``fraction`` of it."""
    c = sk.index(child)
    names = list(sk.names) + [name]
    parents = list(sk.parents) + [int(sk.parents[c])]
    offsets = np.vstack([sk.offsets, fraction * sk.offsets[c]])
    chans = list(sk.channels) + [tuple(channels)]
    k = sk.n_joints
    parents[c] = k
    offsets[c] = (1 - fraction) * sk.offsets[c]
    tmp = _Loose(names, parents, offsets, chans, dict(sk.end_sites))
    return tmp.ordered(), tmp.origin(list(sk.names) + [None])


def add_leaves(sk: Skeleton, leaves: list[tuple[str, str, np.ndarray]]) -> tuple[Skeleton, list[str | None]]:
    """Leaf joints (name, parent name, offset), each with a short End Site along its offset."""
    names, parents = list(sk.names), list(sk.parents)
    offsets, chans, es = list(sk.offsets), list(sk.channels), dict(sk.end_sites)
    for name, parent, off in leaves:
        names.append(name)
        parents.append(sk.index(parent))
        offsets.append(np.asarray(off, dtype=float))
        chans.append(("Zrotation", "Xrotation", "Yrotation"))
        es[len(names) - 1] = 0.2 * np.asarray(off, dtype=float)
    tmp = _Loose(names, parents, np.array(offsets), chans, es)
    return tmp.ordered(), tmp.origin(list(sk.names) + [None] * len(leaves))


def without(sk: Skeleton, drop: list[str]) -> tuple[Skeleton, list[str]]:
    """The joints ``drop`` and their subtrees removed; a parent left childless gets an End Site
    where the dropped child was."""
    gone = set()
    for n in drop:
        gone.update(sk.subtree(sk.index(n)))
    keep = [j for j in range(sk.n_joints) if j not in gone]
    es = dict(sk.end_sites)
    for n in drop:
        p = int(sk.parents[sk.index(n)])
        if not any(int(sk.parents[c]) == p for c in keep):
            es[p] = sk.offsets[sk.index(n)].copy()
    return rebuild(sk, keep, end_sites=es), [sk.names[j] for j in keep]


def collapsed(sk: Skeleton, drop: list[str]) -> tuple[Skeleton, list[str]]:
    """The joints ``drop`` removed, their children hung from the removed joint's parent with the
    offsets summed (every other joint's rest position unchanged): a finger's carpal link taken
    out, its knuckle on the hand."""
    gone = {sk.index(n) for n in drop}
    off = sk.offsets.copy()
    parents = sk.parents.copy()
    for j in range(sk.n_joints):
        while parents[j] in gone:
            off[j] = off[j] + off[parents[j]]
            parents[j] = sk.parents[parents[j]]
    keep = [j for j in range(sk.n_joints) if j not in gone]
    tmp = Skeleton(list(sk.names), parents, off, sk.channels, sk.end_sites)
    return rebuild(tmp, keep), [sk.names[j] for j in keep]


def floor_root(sk: Skeleton, name: str = "Root") -> tuple[Skeleton, list[str | None]]:
    """A static root at the floor above the old root, which keeps its position channels (Bandai)."""
    names = [name] + list(sk.names)
    parents = [-1] + [p + 1 if p >= 0 else 0 for p in sk.parents]
    offsets = np.vstack([np.zeros(3), sk.offsets])
    chans = [("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")] + list(sk.channels)
    es = {j + 1: e for j, e in sk.end_sites.items()}
    return Skeleton(names, parents, offsets, chans, es), [None] + list(sk.names)


def turned(sk: Skeleton, R: np.ndarray) -> tuple[Skeleton, list[str]]:
    """The whole rest pose turned by ``R`` (every offset and End Site)."""
    return (Skeleton(list(sk.names), sk.parents, sk.offsets @ R.T, sk.channels,
                     {j: R @ e for j, e in sk.end_sites.items()}), list(sk.names))


def z_up(sk: Skeleton) -> tuple[Skeleton, list[str]]:
    """The rest pose turned from Y-up to Z-up (+90 degrees about X)."""
    return turned(sk, axis_matrices(np.pi / 2, "X"))


def a_pose_turns(x: Motion | Skeleton, degrees: float = 45.0) -> dict[str, np.ndarray]:
    """Per side, the turn :func:`a_pose` gives the arm: ``degrees`` down about the rest forward
    axis made exactly perpendicular to the upper arm (a swing of the arm, no twist about it)."""
    sk = x.skeleton if isinstance(x, Motion) else x
    body = find_body(x)
    off = x.realised_offsets() if isinstance(x, Motion) and x.n_frames else sk.offsets
    fwd = body.frame[:, 0]
    out = {}
    for side, sign in (("L", -1.0), ("R", 1.0)):
        u = off[body.arms[side].mid] / np.linalg.norm(off[body.arms[side].mid])
        out[side] = rotation_about(fwd - (fwd @ u) * u, sign * np.radians(degrees))
    return out


def a_pose(x: Motion | Skeleton, degrees: float = 45.0) -> tuple[Skeleton, list[str]]:
    """Each arm beyond the shoulder turned down by ``degrees`` (:func:`a_pose_turns`): every
    offset below the shoulder and every End Site from the shoulder on (a rest pose posed anew)."""
    sk = x.skeleton if isinstance(x, Motion) else x
    body = find_body(x)
    off = (x.realised_offsets() if isinstance(x, Motion) and x.n_frames else sk.offsets).copy()
    es = {j: e.copy() for j, e in sk.end_sites.items()}
    turns = a_pose_turns(x, degrees)
    for side in ("L", "R"):
        R = turns[side]
        arm = sk.subtree(body.arms[side].root)
        off[arm[1:]] = off[arm[1:]] @ R.T
        for j in arm:
            if j in es:
                es[j] = R @ es[j]
    return Skeleton(list(sk.names), sk.parents, off, sk.channels, es), list(sk.names)


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` radians about the unit ``axis``."""
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


class _Loose:
    """Joints in any order (a parent may come after its child): written out depth first."""

    def __init__(self, names, parents, offsets, channels, end_sites):
        self.names, self.parents = names, parents
        self.offsets, self.channels, self.end_sites = np.asarray(offsets), channels, end_sites
        kids = [[] for _ in names]
        for j, p in enumerate(parents):
            if p >= 0:
                kids[p].append(j)
        self.order: list[int] = []
        stack = [j for j, p in enumerate(parents) if p < 0]
        while stack:
            j = stack.pop()
            self.order.append(j)
            stack.extend(sorted(kids[j], reverse=True))

    def ordered(self) -> Skeleton:
        new = {old: i for i, old in enumerate(self.order)}
        return Skeleton([self.names[o] for o in self.order],
                        [new[self.parents[o]] if self.parents[o] >= 0 else -1 for o in self.order],
                        self.offsets[self.order], [self.channels[o] for o in self.order],
                        {new[o]: e for o, e in self.end_sites.items()})

    def origin(self, per_joint: list) -> list:
        return [per_joint[o] for o in self.order]


def swung(sk: Skeleton, max_degrees: float = 40.0, seed: int = 0) -> tuple[Skeleton, list[str], np.ndarray]:
    """Every joint with one child re-posed at rest by a swing of up to ``max_degrees`` (about an
    axis perpendicular to its bone, random): the offsets and End Sites of its subtree turned.

    Returns the skeleton, the names (same joints) and, per joint, the turn its bones took at rest
    (J, 3, 3) (the product of its own swing and its ancestors'): a rig joint's world rotation
    should be the source's times its transpose.
    """
    rng = np.random.default_rng(seed)
    off = sk.offsets.copy()
    es = {j: e.copy() for j, e in sk.end_sites.items()}
    turn = np.broadcast_to(np.eye(3), (sk.n_joints, 3, 3)).copy()
    for j in range(sk.n_joints):
        kids = sk.children(j)
        if len(kids) != 1 or np.linalg.norm(off[kids[0]]) < 1e-9:
            continue
        bone = off[kids[0]] / np.linalg.norm(off[kids[0]])
        axis = np.cross(bone, rng.normal(size=3))
        R = rotation_about(axis, np.radians(rng.uniform(-max_degrees, max_degrees)))
        sub = sk.subtree(j)
        off[sub[1:]] = off[sub[1:]] @ R.T
        for k in sub:
            if k in es:
                es[k] = R @ es[k]
            turn[k] = R @ turn[k]
    return Skeleton(list(sk.names), sk.parents, off, sk.channels, es), list(sk.names), turn


# ------------------------------------------------------------------------------ vendor-like rigs
_MIXAMO = [  # name, parent, offset (cm, Y-up, facing +Z, T-pose): the layout of Mixamo's exports
    ("Hips", None, (0, 104, 0)), ("Spine", "Hips", (0, 9.9, -1.2)), ("Spine1", "Spine", (0, 11.7, 0)),
    ("Spine2", "Spine1", (0, 13.3, 0)), ("Neck", "Spine2", (0, 15.0, 0.9)), ("Head", "Neck", (0, 10.3, 3.1)),
    ("HeadTop_End", "Head", (0, 18.5, 6.6)),
]
_MIXAMO_SIDE = [
    ("{S}Shoulder", "Spine2", (6.1, 9.1, 0.8)), ("{S}Arm", "{S}Shoulder", (12.9, 0, 0)),
    ("{S}ForeArm", "{S}Arm", (27.4, 0, 0)), ("{S}Hand", "{S}ForeArm", (27.7, 0, 0)),
    ("{S}HandThumb1", "{S}Hand", (2.7, -1.3, 3.0)), ("{S}HandThumb2", "{S}HandThumb1", (2.3, -0.9, 2.3)),
    ("{S}HandThumb3", "{S}HandThumb2", (2.0, -0.7, 1.8)), ("{S}HandThumb4", "{S}HandThumb3", (1.9, -0.6, 1.6)),
    ("{S}HandIndex1", "{S}Hand", (9.4, 0.1, 2.6)), ("{S}HandIndex2", "{S}HandIndex1", (3.4, 0, 0)),
    ("{S}HandIndex3", "{S}HandIndex2", (2.7, 0, 0)), ("{S}HandIndex4", "{S}HandIndex3", (2.3, 0, 0)),
    ("{S}HandMiddle1", "{S}Hand", (9.6, 0.2, 0.3)), ("{S}HandMiddle2", "{S}HandMiddle1", (3.6, 0, 0)),
    ("{S}HandMiddle3", "{S}HandMiddle2", (2.9, 0, 0)), ("{S}HandMiddle4", "{S}HandMiddle3", (2.5, 0, 0)),
    ("{S}HandRing1", "{S}Hand", (9.0, 0.1, -1.8)), ("{S}HandRing2", "{S}HandRing1", (3.2, 0, 0)),
    ("{S}HandRing3", "{S}HandRing2", (2.6, 0, 0)), ("{S}HandRing4", "{S}HandRing3", (2.3, 0, 0)),
    ("{S}HandPinky1", "{S}Hand", (8.2, -0.3, -3.8)), ("{S}HandPinky2", "{S}HandPinky1", (2.7, 0, 0)),
    ("{S}HandPinky3", "{S}HandPinky2", (1.9, 0, 0)), ("{S}HandPinky4", "{S}HandPinky3", (1.9, 0, 0)),
    ("{S}UpLeg", "Hips", (9.1, -6.6, -0.2)), ("{S}Leg", "{S}UpLeg", (0, -44.5, 0.3)),
    ("{S}Foot", "{S}Leg", (0, -44.2, -2.9)), ("{S}ToeBase", "{S}Foot", (0, -5.9, 13.9)),
    ("{S}Toe_End", "{S}ToeBase", (0, 0, 8.6)),
]
#: Unreal mannequin names for the Mixamo table's joints (and its extra joints)
_UNREAL_NAMES = {
    "Hips": "pelvis", "Spine": "spine_01", "Spine1": "spine_02", "Spine2": "spine_03", "Neck": "neck_01",
    "Head": "head", "{S}Shoulder": "clavicle_{s}", "{S}Arm": "upperarm_{s}", "{S}ForeArm": "lowerarm_{s}",
    "{S}Hand": "hand_{s}", "{S}UpLeg": "thigh_{s}", "{S}Leg": "calf_{s}", "{S}Foot": "foot_{s}",
    "{S}ToeBase": "ball_{s}", **{f"{{S}}Hand{f}{i}": f"{f.lower()}_0{i}_{{s}}"
                                 for f in ("Thumb", "Index", "Middle", "Ring", "Pinky") for i in (1, 2, 3)},
}


def _table(rows, sides) -> list[tuple[str, str | None, np.ndarray]]:
    out = [(n, p, np.array(o, dtype=float)) for n, p, o in rows]
    for side, sign in sides:
        for n, p, o in _MIXAMO_SIDE:
            off = np.array(o, dtype=float) * [sign, 1, 1]
            out.append((n.format(S=side), p.format(S=side), off))
    return out


def _build(rows: list[tuple[str, str | None, np.ndarray]]) -> Skeleton:
    names = [n for n, _, _ in rows]
    parents = [names.index(p) if p else -1 for _, p, _ in rows]
    kids = {j: [k for k, q in enumerate(parents) if q == j] for j in range(len(names))}
    chans = [("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation") if p < 0
             else ("Zrotation", "Xrotation", "Yrotation") for p in parents]
    es = {j: 0.5 * rows[j][2] for j in range(len(names)) if not kids[j]}
    loose = _Loose(names, parents, np.array([o for _, _, o in rows]), chans, es)
    return loose.ordered()


def mixamo_like() -> Skeleton:
    """A Mixamo-like rig (``mixamorig:`` names, 3 spine joints, 5 fingers of 4 joints, end joints
    ``HeadTop_End`` and ``Toe_End``), Y-up T-pose, in cm."""
    rows = _table(_MIXAMO, (("Left", 1.0), ("Right", -1.0)))
    return _build([(f"mixamorig:{n}", f"mixamorig:{p}" if p else None, o) for n, p, o in rows])


def unreal_like() -> Skeleton:
    """An Unreal-mannequin-like rig: Z-up (facing -Y), A-pose (arms 40 degrees down), a ``root``
    at the floor above ``pelvis``, IK helper bones under the root (``ik_foot_root`` ->
    ``ik_foot_l``, ``ik_hand_root`` -> ``ik_hand_gun`` -> ``ik_hand_l``), twist leaves on the
    upper arms, forearms, thighs and calves, 3-joint fingers, no end joints."""
    rows = []
    for n, p, o in _table(_MIXAMO, (("Left", 1.0), ("Right", -1.0))):
        base = n.replace("Left", "{S}").replace("Right", "{S}")
        side = "l" if n.startswith("Left") else "r"
        new = _UNREAL_NAMES.get(base)
        if new is None:
            continue
        pb = p.replace("Left", "{S}").replace("Right", "{S}") if p else None
        rows.append((new.format(s=side), _UNREAL_NAMES[pb].format(s=side) if pb else None, o))
    sk = _build(rows)
    pos = sk.rest_positions()
    extra = [("root", None, np.zeros(3))]
    for s, sign in (("l", 1.0), ("r", -1.0)):
        for bone, child in (("upperarm", "lowerarm"), ("lowerarm", "hand"), ("thigh", "calf"), ("calf", "foot")):
            extra.append((f"{bone}_twist_01_{s}", f"{bone}_{s}", 0.5 * sk.offsets[sk.index(f"{child}_{s}")]))
    extra += [("ik_foot_root", "root", np.zeros(3)), ("ik_hand_root", "root", np.zeros(3)),
              ("ik_hand_gun", "ik_hand_root", pos[sk.index("hand_r")])]
    extra += [(f"ik_foot_{s}", "ik_foot_root", pos[sk.index(f"foot_{s}")]) for s in ("l", "r")]
    extra += [("ik_hand_l", "ik_hand_gun", pos[sk.index("hand_l")] - pos[sk.index("hand_r")]),
              ("ik_hand_r", "ik_hand_gun", np.zeros(3))]
    rows = [(n, sk.names[int(sk.parents[j])] if sk.parents[j] >= 0 else "root", sk.offsets[j])
            for j, n in enumerate(sk.names)]
    rows[0] = ("pelvis", "root", sk.offsets[0])
    out = _build(extra[:1] + rows + extra[1:])
    out, _ = a_pose(out, 40.0)
    return turned(out, axis_matrices(np.pi / 2, "X"))[0]


def re_expressed(src: Motion, seed: int) -> tuple[Motion, list[str | None], list[str], np.ndarray]:
    """The cross-skeleton issue's first check's rig, from ``src``'s skeleton (its offsets as its
    motion realises them): every joint renamed, single-child bones swung at rest by up to 40
    degrees, rotation orders permuted, the fingers dropped, a spine bone split in two, a static
    root above the pelvis; a file without frames.

    Returns the rig, the source joint name of each rig joint (None for the rig's own), the kept
    source joints and the rest turn of each kept joint (K, 3, 3)."""
    sk = Skeleton(list(src.skeleton.names), src.skeleton.parents, src.realised_offsets(), src.skeleton.channels,
                  src.skeleton.end_sites)
    body = find_body(src)
    fingers = [src.skeleton.names[p[0]] for arm in body.arms.values() for p in arm.fingers.values()]
    sk, kept = without(sk, fingers) if fingers else (sk, list(sk.names))
    sk, _, turn = swung(sk, 40.0, seed)
    orders = ["XYZ", "YZX", "ZXY", "XZY", "YXZ", "ZYX"]
    channels = [tuple(c for c in ch if c.endswith("position")) + tuple(f"{a}rotation" for a in orders[(j + seed) % 6])
                if sum(c.endswith("rotation") for c in ch) == 3 else ch for j, ch in enumerate(sk.channels)]
    sk = Skeleton([f"J{j:02d}" for j in range(sk.n_joints)], sk.parents, sk.offsets, channels, sk.end_sites)
    sk, origin = insert_joint(sk, sk.names[kept.index(src.skeleton.names[body.chest])], "extra", 0.5)
    sk, _ = floor_root(sk)
    names = [kept[int(o[1:])] if o and o.startswith("J") else None for o in [None, *origin]]
    return zero_frames(sk), names, kept, turn


def rescaled_re_expressed(src: Motion, target: Skeleton, seed: int = 7) -> tuple[Motion, list[str]]:
    """The first check's rig without its split bone and floor root, made from ``target`` (the
    source's skeleton with other bone lengths, as ``make_target(src, scales=...)`` gives): renamed,
    fingers dropped, single-child bones swung at rest by up to 40 degrees; a file without frames.
    Returns the rig and the source joint of each of its joints."""
    body = find_body(src)
    fingers = [src.skeleton.names[p[0]] for arm in body.arms.values() for p in arm.fingers.values()]
    sk = Skeleton(list(target.names), target.parents, target.offsets, target.channels, target.end_sites)
    sk, kept = without(sk, fingers) if fingers else (sk, list(sk.names))
    sk, _, _ = swung(sk, 40.0, seed=seed)
    rig = Skeleton([f"J{j:02d}" for j in range(sk.n_joints)], sk.parents, sk.offsets, sk.channels, sk.end_sites)
    return zero_frames(rig), kept


def round_trip(src: Motion, there, home, home_motion: Motion | None = None) -> tuple[float, float, int]:
    """Issue #12's round trip measures of a clip taken onto a rig (``there``, a RetargetResult) and
    back (``home``, the RetargetResult onto the source's skeleton; ``home_motion``, if given, its
    clip as written): the posture error (the joints paired both ways, relative to the pelvis,
    mean over frames and joints) as a fraction of the source's height, the pelvis error as a
    fraction of the length of the path it travels, and how many joints are paired both ways."""
    back_pairs = home.side.joint_map.pairs
    sk = src.skeleton
    both = [sk.index(s) for s, r in there.side.joint_map.pairs.items() if back_pairs.get(r) == s]
    pelvis = find_body(src).pelvis
    P0 = src.positions()
    P2 = (home.motion if home_motion is None else home_motion).positions()
    height = float(np.ptp(sk.rest_positions(src.realised_offsets()), axis=0).max())
    posture = np.linalg.norm((P2[:, both] - P2[:, pelvis:pelvis + 1]) - (P0[:, both] - P0[:, pelvis:pelvis + 1]),
                             axis=-1).mean() / height
    travelled = np.linalg.norm(np.diff(P0[:, pelvis], axis=0), axis=-1).sum()
    path = np.linalg.norm(P2[:, pelvis] - P0[:, pelvis], axis=-1).mean() / travelled
    return float(posture), float(path), len(both)

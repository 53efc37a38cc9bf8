"""Rigs and clips for issue #22's cross-rig checks, built from the files at hand.

* :func:`re_express` -- a clip's own skeleton re-expressed, *with its motion*: every joint
  renamed, single-child joints' rest bones swung by up to 40 degrees about an axis across the
  bone as the swings above left it (a swing, no twist about the bone; the motion turned so the
  world pose is the same), rotation orders permuted, the fingers dropped (the hand's End Site
  where its main finger started), a spine bone split in two (the new joint on the old bone, still
  in the pose), a static root above the pelvis. :meth:`Expressed.rig` gives it as a rig file with
  every frame, with one frame or with none.
* :func:`proportioned` -- the same rig with legs x1.25 and arms x0.85 (the groups ``--scale``
  scales), to compare with ``--scale legs=1.25 --scale arms=0.85``.
* :func:`touching` -- a clip edited by two-bone IK so the hands touch (clasped in front of the
  body) or a hand rests on the hip, for seconds.
* :func:`key_errors`, :func:`round_trip_errors` -- the targets' measures, on the package's
  outputs as written, read and posed by :mod:`bvh_oracle` (no code of the package).

Plain Python (no pytest): ``scripts/quality.py`` builds the same rigs and touch clips. The
package is used only to *find* body parts (which joints are fingers, the chest, the key joints:
:func:`mocap_retarget.measures.key_contacts.key_joints`), never to pose or measure.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from bvh_oracle import Clip, dumps, euler, parse, unwrap_degrees

ORDERS = ["XYZ", "YZX", "ZXY", "XZY", "YXZ", "ZYX"]
SWING_DEGREES = 40.0
SPLIT_FRACTION = 0.4


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` radians about ``axis`` (3,)."""
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _package_motion(clip: Clip):
    """The clip as the package's Motion (to find its body: roles only)."""
    from mocap_retarget.bvh import parse_bvh

    return parse_bvh(dumps(clip), "<clip>", check_with_bvhio=False)


def moving(clip: Clip) -> np.ndarray:
    """Joints whose position channels change over the clip (a root, Bandai's Hips), (J,) bool."""
    out = clip.parents < 0
    for j, ch in enumerate(clip.channels):
        cols = [clip.columns[j] + i for i, c in enumerate(ch) if c.endswith("position")]
        if cols and clip.n_frames and np.ptp(clip.values[:, cols], axis=0).max() > 1e-6:
            out[j] = True
    return out


def _rest_pose(clip: Clip) -> np.ndarray:
    """Joint positions of the rest pose (every rotation the identity, offsets as realised), (J, 3)."""
    off = realised_offsets(clip)
    out = np.zeros_like(off)
    for j, p in enumerate(clip.parents):
        out[j] = off[j] + (out[p] if p >= 0 else 0.0)
    return out


def realised_offsets(clip: Clip) -> np.ndarray:
    """Offsets as the first frame realises them (position channels replace the OFFSET), (J, 3)."""
    return clip.local([0])[1][0] if clip.n_frames else clip.offsets.copy()


# ------------------------------------------------------------------------------ the re-expressed clip
@dataclass
class Expressed:
    """A clip re-expressed on another skeleton layout with the same world pose.

    Attributes
    ----------
    clip : Clip
        The new layout with every frame (its FK is the truth the checks compare with).
    origin : list of int or None
        For each joint of ``clip``, the source joint it is (None: the split bone's new joint, the
        static root).
    split : tuple of int
        (new joint, source joint above it, source joint below it): the new joint lies on the
        segment between them, at ``SPLIT_FRACTION`` of the way down.
    sites : dict of str to int
        ``head``, ``hand_L``... -> the joint of ``clip`` whose End Site is that tip.
    src_sites : dict of str to (int, ndarray)
        The same tips on the source: (joint, offset from it in its frame) -- an End Site, or a
        dropped finger's first joint.
    keys : dict of str to int
        Key role -> joint of ``clip`` (:func:`~mocap_retarget.measures.key_contacts.key_joints`
        of the source, through ``origin``).
    src_keys : dict of str to int
    height : float
        The source's stature (:func:`~mocap_retarget.measures.key_contacts.stature`).
    """

    clip: Clip
    origin: list
    split: tuple
    sites: dict
    src_sites: dict
    keys: dict
    src_keys: dict
    height: float
    notes: dict = field(default_factory=dict)

    def rig(self, frames: str = "all") -> Clip:
        """The rig file: ``all`` frames, ``one`` (the first) or ``none``."""
        c = self.clip
        vals = {"all": c.values, "one": c.values[:1], "none": c.values[:0]}[frames]
        return Clip(list(c.names), c.parents.copy(), c.offsets.copy(), list(c.channels), dict(c.end_sites),
                    vals.copy(), c.frame_time)

    def text(self, frames: str = "all") -> str:
        return dumps(self.rig(frames))


class _Tree:
    """A skeleton being edited: lists per joint, motion as world rotations and translations."""

    def __init__(self, clip: Clip):
        W, _, _ = clip.world()
        _, trans = clip.local()
        self.names = list(clip.names)
        self.parents = [int(p) for p in clip.parents]
        self.channels = [tuple(c) for c in clip.channels]
        self.trans = [trans[:, j].copy() for j in range(len(self.names))]  # (F, 3) local translation
        self.world = [W[:, j].copy() for j in range(len(self.names))]       # (F, 3, 3)
        self.sites = dict(clip.end_sites)
        self.origin: list = list(range(len(self.names)))
        self.moving = list(moving(clip))
        self.frame_time = clip.frame_time

    def children(self, j: int) -> list:
        return [k for k, p in enumerate(self.parents) if p == j]

    def subtree(self, j: int) -> list:
        out, stack = [], [j]
        while stack:
            k = stack.pop()
            out.append(k)
            stack.extend(self.children(k))
        return out

    def remove(self, gone: set) -> None:
        keep = [j for j in range(len(self.names)) if j not in gone]
        new = {old: i for i, old in enumerate(keep)}
        self.sites = {new[j]: e for j, e in self.sites.items() if j in new}
        for attr in ("names", "channels", "trans", "world", "origin", "moving"):
            setattr(self, attr, [getattr(self, attr)[j] for j in keep])
        self.parents = [new[self.parents[j]] if self.parents[j] >= 0 else -1 for j in keep]

    def insert_above(self, c: int, name: str, fraction: float, channels: tuple, origin=None) -> int:
        """A joint between ``c`` and its parent, at ``fraction`` of the bone (local identity)."""
        p = self.parents[c]
        k = len(self.names)
        self.names.append(name)
        self.parents.append(p)
        self.channels.append(channels)
        self.trans.append(fraction * self.trans[c])
        self.world.append(self.world[p].copy() if p >= 0 else np.broadcast_to(np.eye(3), self.world[c].shape).copy())
        self.origin.append(origin)
        self.moving.append(False)
        self.trans[c] = (1 - fraction) * self.trans[c]
        self.parents[c] = k
        return k

    def ordered(self) -> list[int]:
        """Joints depth first (a BVH file's order), children in their current order."""
        out, stack = [], [j for j, p in enumerate(self.parents) if p < 0][::-1]
        while stack:
            j = stack.pop()
            out.append(j)
            stack.extend(self.children(j)[::-1])
        return out

    def to_clip(self, orders: dict[int, str] | None = None) -> tuple[Clip, list[int]]:
        """Write the tree as a clip: rotation channels from the local rotations (in each joint's
        order: its channels', or ``orders``), position channels from the local translations."""
        order = self.ordered()
        new = {old: i for i, old in enumerate(order)}
        F = self.world[0].shape[0]
        cols, channels, offsets = [], [], []
        for j in order:
            p = self.parents[j]
            local = self.world[j] if p < 0 else np.swapaxes(self.world[p], -1, -2) @ self.world[j]
            ch = self.channels[j]
            rot_axes = "".join(c[0].upper() for c in ch if c.endswith("rotation"))
            if orders and j in orders and len(rot_axes) == 3:
                rot_axes = orders[j]
                ch = tuple(c for c in ch if c.endswith("position")) + tuple(f"{a}rotation" for a in rot_axes)
            block = np.zeros((F, len(ch)))
            ang = unwrap_degrees(euler(local, rot_axes)) if len(rot_axes) == 3 else None
            if rot_axes and len(rot_axes) != 3:
                raise ValueError("re-expressing joints with fewer than three rotation channels is not supported")
            ri = 0
            for i, c in enumerate(ch):
                if c.endswith("position"):
                    block[:, i] = self.trans[j][:, "XYZ".index(c[0].upper())]
                else:
                    block[:, i] = ang[:, ri]
                    ri += 1
            cols.append(block)
            channels.append(ch)
            offsets.append(self.trans[j][0] if F else np.zeros(3))
        parents = np.array([new[self.parents[j]] if self.parents[j] >= 0 else -1 for j in order])
        values = np.concatenate(cols, axis=1) if cols else np.zeros((F, 0))
        clip = Clip([self.names[j] for j in order], parents, np.array(offsets), channels,
                    {new[j]: e for j, e in self.sites.items()}, values, self.frame_time)
        return clip, order


def _swing(tree: _Tree, rng: np.random.Generator, max_degrees: float, leaves: bool = True) -> dict[int, float]:
    """Every joint with one child that ends a real bone, and (``leaves``) every leaf with an End
    Site away from it: its rest bone (and its subtree's rest)
    swung by up to ``max_degrees`` about an axis perpendicular to it; the motion turned so the
    world pose stays (W' = W T^T, translations below turned by T). Returns the swing angles."""
    n = len(tree.names)
    turn = [np.eye(3) for _ in range(n)]
    done = {}
    for j in tree.ordered():
        p = tree.parents[j]
        T_p = turn[p] if p >= 0 else np.eye(3)
        kids = tree.children(j)
        T = T_p
        bone = None
        if len(kids) == 1 and not tree.moving[kids[0]]:
            bone = tree.trans[kids[0]][0]
        elif not kids and leaves and j in tree.sites:  # a leaf's bone: to its End Site
            bone = tree.sites[j]
        if bone is not None:
            bone = T_p @ bone  # the bone as its ancestors' swings left it: a swing, no twist about it
            if np.linalg.norm(bone) > 1e-6 * max(1.0, np.abs(bone).max()):
                axis = np.cross(bone / np.linalg.norm(bone), rng.normal(size=3))
                angle = np.radians(rng.uniform(-max_degrees, max_degrees))
                T = rotation_about(axis, angle) @ T_p
                done[j] = float(np.degrees(angle))
        turn[j] = T
    for j in range(n):
        p = tree.parents[j]
        T_p = turn[p] if p >= 0 else np.eye(3)
        tree.trans[j] = tree.trans[j] @ T_p.T       # expressed in the turned parent frame
        tree.world[j] = tree.world[j] @ turn[j].T   # same world pose of the turned rest
        if j in tree.sites:
            tree.sites[j] = turn[j] @ tree.sites[j]
    return done


def _main_child(tree: _Tree, j: int, rest: np.ndarray) -> int | None:
    """The child of ``j`` whose subtree reaches farthest from ``j`` at rest."""
    kids = tree.children(j)
    if not kids:
        return None
    return max(kids, key=lambda c: max(np.linalg.norm(rest[k] - rest[j]) for k in tree.subtree(c)))


def _tips(body, n_src: int, children, end_sites: dict, rest: np.ndarray) -> dict[str, int]:
    """Source joint of each tip (head, hands, feet): the last joint of the head chain, the wrist,
    the foot chain's last joint."""
    out = {}
    if body.head is not None:
        j = body.head
        while children[j]:
            j = max(children[j], key=lambda c: np.linalg.norm(rest[c] - rest[j]))
        out["head"] = j
    for s, arm in body.arms.items():
        out[f"hand_{s}"] = arm.end
    for s, leg in body.legs.items():
        out[f"foot_{s}"] = leg.extremity[-1] if leg.extremity else leg.end
    return out


def re_express(src: Clip, seed: int = 0, *, swing: float = SWING_DEGREES, split: bool = True,
               root: bool = True, rename: bool = True, orders: bool = True, leaves: bool = False) -> Expressed:
    """The issue's identity rig, with its motion (see the module docstring). Each step can be
    left out; ``leaves`` also swings every leaf's End Site (not a single-child joint: the issue's
    rigs leave them)."""
    from mocap_retarget.measures.key_contacts import key_joints, stature
    from mocap_retarget.rig.body import find_body

    motion = _package_motion(src)
    body = find_body(motion)
    src_keys = key_joints(motion)
    height = stature(src.positions(), src.parents, src_keys)
    rng = np.random.default_rng(seed)
    tree = _Tree(src)
    rest = _rest_pose(src)
    children = [src.children(j) for j in range(len(src.names))]
    # the tips on the source: an End Site, or the first joint of the dropped finger it reaches through
    tips = _tips(body, len(src.names), children, src.end_sites, rest)
    src_sites = {}
    fingers = set()
    for s, arm in body.arms.items():
        for path in arm.fingers.values():
            fingers.add(path[0])
    for role, j in tips.items():
        if j in src.end_sites and not children[j]:
            src_sites[role] = (j, src.end_sites[j].copy())
    # drop the fingers: each hand's End Site where its main finger (the one reaching farthest
    # from the wrist at rest) ends, rigid in the hand's frame
    gone = set()
    for f in fingers:
        gone.update(tree.subtree(f))
    rest_sites = {j: rest[j] + e for j, e in src.end_sites.items()}
    for s, arm in body.arms.items():
        w = arm.end
        kids = [c for c in tree.children(w) if c in gone]
        if kids:
            points = [p for c in kids for k in tree.subtree(c) for p in (rest[k], rest_sites.get(k))
                      if p is not None]
            far = max(points, key=lambda p: np.linalg.norm(p - rest[w]))
            tree.sites[w] = far - rest[w]  # rest frames are world-aligned
            src_sites[f"hand_{s}"] = (w, far - rest[w])
    tree.remove(gone)
    idx = {o: i for i, o in enumerate(tree.origin)}
    # split the spine bone that ends at the chest
    new_split = None
    if split and body.chest is not None and src.parents[body.chest] >= 0:
        c = idx[body.chest]
        upper = src.parents[body.chest]
        new_split = tree.insert_above(c, "split", SPLIT_FRACTION, ("Zrotation", "Xrotation", "Yrotation"))
        split_info = (upper, body.chest)
    # a static root above the root
    if root:
        r0 = tree.parents.index(-1)
        k = len(tree.names)
        F = tree.world[0].shape[0]
        tree.names.append("static_root")
        tree.parents.append(-1)
        tree.channels.append(("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"))
        tree.trans.append(np.zeros((F, 3)))
        tree.world.append(np.broadcast_to(np.eye(3), (F, 3, 3)).copy())
        tree.origin.append(None)
        tree.moving.append(False)
        tree.parents[r0] = k
        if not any(c.endswith("position") for c in tree.channels[r0]):
            raise ValueError("the root has no position channels")
    swings = _swing(tree, rng, swing, leaves) if swing > 0 else {}
    joint_orders = None
    if orders:
        joint_orders = {j: ORDERS[(j + seed) % 6] for j in range(len(tree.names))
                        if sum(c.endswith("rotation") for c in tree.channels[j]) == 3}
    clip, order = tree.to_clip(joint_orders)
    new_of = {old: i for i, old in enumerate(order)}
    origin = [tree.origin[old] for old in order]
    if rename:
        clip.names = [f"J{i:02d}" for i in range(len(clip.names))]
    pos_of = {o: i for i, o in enumerate(origin) if o is not None}
    sites = {}
    for role, j in tips.items():
        if j in pos_of and pos_of[j] in clip.end_sites:
            sites[role] = pos_of[j]
    keys = {r: pos_of[j] for r, j in src_keys.items() if j in pos_of}
    split_t = (new_of[new_split], *split_info) if new_split is not None else None
    return Expressed(clip, origin, split_t, sites, src_sites, keys, src_keys, height,
                     {"swings": swings, "orders": joint_orders})


def proportioned(ex: Expressed, src: Clip, legs: float = 1.25, arms: float = 0.85, frames: str = "none") -> Clip:
    """The re-expressed rig with the bones of ``--scale``'s ``legs`` and ``arms`` groups (found on
    the source by the package's body parts) scaled, End Sites with them; ``frames`` as for
    :meth:`Expressed.rig` (position channels that restate a scaled bone are scaled with it: the
    motion is the re-expressed one on the new bones)."""
    from mocap_retarget.rig.analysis import analyse

    groups = analyse(_package_motion(src)).parts.groups
    factor = np.ones(len(src.names))
    factor[groups.get("legs", [])] *= legs
    factor[groups.get("arms", [])] *= arms
    rig = ex.rig(frames)
    off = rig.offsets.copy()
    sites = {j: e.copy() for j, e in rig.end_sites.items()}
    for i, o in enumerate(ex.origin):
        if o is None:
            if ex.split is not None and i == ex.split[0]:
                continue
            continue
        off[i] = off[i] * factor[o]
        if i in sites:
            sites[i] = sites[i] * factor[o]
    # the split bone's lower part ends at the chest: scaled as the chest's bone
    if ex.split is not None:
        k, _, chest = ex.split
        off[k] = off[k] * factor[chest]
    if rig.n_frames:
        mov = moving(ex.clip)
        for i in range(len(rig.names)):
            if mov[i] or not np.any(off[i] != rig.offsets[i]):
                continue
            f = np.linalg.norm(off[i]) / max(np.linalg.norm(rig.offsets[i]), 1e-300)
            for c, name in enumerate(rig.channels[i]):
                if name.endswith("position"):
                    rig.values[:, rig.columns[i] + c] *= f
    rig.offsets, rig.end_sites = off, sites
    return rig


# ------------------------------------------------------------------------------ touch cases
def _two_bone(S, E, Wr, target, a, b):
    """Elbow position of a two-bone chain from shoulder S (F, 3) reaching ``target`` (F, 3),
    bones a, b, bending in the plane of the current elbow E (F, 3)."""
    d = target - S
    L = np.linalg.norm(d, axis=-1, keepdims=True)
    L = np.clip(L, abs(a - b) + 1e-6, a + b - 1e-6)
    u = d / np.linalg.norm(d, axis=-1, keepdims=True)
    target = S + u * L
    pole = E - S
    pole = pole - (pole * u).sum(-1, keepdims=True) * u
    pole /= np.maximum(np.linalg.norm(pole, axis=-1, keepdims=True), 1e-12)
    x = (a * a - b * b + L * L) / (2 * L)
    y = np.sqrt(np.maximum(a * a - x * x, 0.0))
    return S + u * x + pole * y, target


def _turn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotations (F, 3, 3) taking directions a (F, 3) onto b (F, 3)."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    v = np.cross(a, b)
    c = (a * b).sum(-1)
    K = np.zeros(a.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return np.eye(3) + K + K @ K / (1 + c)[..., None, None]


def _smooth_window(F: int, start: int, end: int, ramp: int) -> np.ndarray:
    t = np.arange(F, dtype=float)
    up = np.clip((t - start + ramp) / ramp, 0, 1)
    down = np.clip((end + ramp - t) / ramp, 0, 1)
    w = np.minimum(up, down)
    return w * w * (3 - 2 * w)


def touching(src: Clip, kind: str = "clasp", *, start: float = 0.2, end: float = 0.8, ramp: float = 0.3) -> Clip:
    """The clip with its arms re-posed by two-bone IK so that, from ``start`` to ``end`` (fractions
    of the clip) with ``ramp`` seconds to get there, the hands touch:

    * ``clasp``: both wrists in front of the body at the chest's height minus a third of the
      trunk, 0.04 of the stature apart;
    * ``hip``: the left wrist beside the left hip (0.05 of the stature out from it).

    The rotations of every other joint are the clip's; the arms' twist is kept (each bone turned
    by the smallest turn onto its new direction)."""
    from mocap_retarget.measures.key_contacts import key_joints, stature

    motion = _package_motion(src)
    keys = key_joints(motion)
    W, P, _ = src.world()
    rot, _ = src.local()
    F = src.n_frames
    H = stature(P, src.parents, keys)
    ft = src.frame_time
    w = _smooth_window(F, int(start * F), int(end * F), max(1, int(ramp / ft)))
    pelvis = P[:, keys["pelvis"]]
    left = P[:, keys["hip_L"]] - P[:, keys["hip_R"]]
    left /= np.linalg.norm(left, axis=-1, keepdims=True)
    up = P[:, keys["head"]] - pelvis
    up -= (up * left).sum(-1, keepdims=True) * left
    up /= np.linalg.norm(up, axis=-1, keepdims=True)
    fwd = np.cross(left, up)
    goals = {}
    if kind == "clasp":
        shoulders = 0.5 * (P[:, keys["shoulder_L"]] + P[:, keys["shoulder_R"]])
        centre = shoulders - 0.3 * (shoulders - pelvis) + 0.2 * H * fwd
        goals["L"] = centre + 0.02 * H * left
        goals["R"] = centre - 0.02 * H * left
    elif kind == "hip":
        goals["L"] = P[:, keys["hip_L"]] + 0.05 * H * left + 0.02 * H * up
    else:
        raise ValueError(kind)
    Wn = W.copy()
    for s, goal in goals.items():
        sh, el, wr = keys[f"shoulder_{s}"], keys[f"elbow_{s}"], keys[f"wrist_{s}"]
        S, E, Wp = P[:, sh], P[:, el], P[:, wr]
        a = float(np.median(np.linalg.norm(E - S, axis=-1)))
        b = float(np.median(np.linalg.norm(Wp - E, axis=-1)))
        target = Wp + w[:, None] * (goal - Wp)
        E2, T2 = _two_bone(S, E, Wp, target, a, b)
        # the chain shoulder .. elbow .. wrist may hold joints between (twists): turn the shoulder
        # joint so the elbow lands on E2, then the elbow joint so the wrist lands on T2
        R1 = _turn(E - S, E2 - S)
        Wn[:, sh] = R1 @ W[:, sh]
        sub = [k for k in range(len(src.names)) if _below(src.parents, k, sh) and k != sh]
        for k in sub:
            Wn[:, k] = R1 @ W[:, k]
        E_new = S + np.einsum("fij,fj->fi", R1, E - S)
        W_now = np.einsum("fij,fj->fi", R1, Wp - S) + S
        R2 = _turn(W_now - E_new, T2 - E_new)
        for k in [el] + [k for k in sub if _below(src.parents, k, el) and k != el]:
            Wn[:, k] = R2 @ Wn[:, k]
    # back to local rotations, in each joint's channel order
    values = src.values.copy()
    for j, ch in enumerate(src.channels):
        axes = "".join(c[0].upper() for c in ch if c.endswith("rotation"))
        if len(axes) != 3:
            continue
        p = src.parents[j]
        local = Wn[:, j] if p < 0 else np.swapaxes(Wn[:, p], -1, -2) @ Wn[:, j]
        if np.abs(local - rot[:, j]).max() < 1e-12:
            continue
        ang = unwrap_degrees(euler(local, axes))
        cols = [src.columns[j] + i for i, c in enumerate(ch) if c.endswith("rotation")]
        # start near the clip's own angles (same branch where the rotation is unchanged)
        ang -= 360.0 * np.round((ang[:1] - src.values[:1, cols]) / 360.0)
        values[:, cols] = ang
    return Clip(list(src.names), src.parents.copy(), src.offsets.copy(), list(src.channels), dict(src.end_sites),
                values, src.frame_time)


def _below(parents: np.ndarray, k: int, top: int) -> bool:
    while k >= 0:
        if k == top:
            return True
        k = int(parents[k])
    return False


# ------------------------------------------------------------------------------ measures
def clip_of(motion) -> Clip:
    """A package Motion (an output) as written and read back here."""
    from mocap_retarget.bvh import format_bvh

    return parse(format_bvh(motion))


def tip_positions(clip: Clip, sites: dict) -> dict[str, np.ndarray]:
    """World positions (F, 3) of End Site tips ``role -> joint`` of ``clip``."""
    _, _, es = clip.world()
    return {r: es[j] for r, j in sites.items()}


def key_errors(ex: Expressed, out: Clip, G: np.ndarray | None = None) -> dict[str, float]:
    """Largest distance over frames, in units of the stature, between the output's key joints and
    End Site tips and the re-expressed clip's (the truth), per role; ``G`` turns the truth into
    the output's world (default identity)."""
    G = np.eye(3) if G is None else G
    _, P, es = ex.clip.world()
    _, Po, eso = out.world()
    name_of = {n: i for i, n in enumerate(out.names)}
    idx = [name_of[ex.clip.names[i]] for i in range(len(ex.clip.names))]
    err = {}
    for r, j in ex.keys.items():
        err[r] = float(np.linalg.norm(Po[:, idx[j]] - P[:, j] @ G.T, axis=-1).max() / ex.height)
    for r, j in ex.sites.items():
        err[f"tip:{r}"] = float(np.linalg.norm(eso[idx[j]] - es[j] @ G.T, axis=-1).max() / ex.height)
    return err


def split_off_segment(ex: Expressed, out: Clip, src: Clip) -> float:
    """How far (units of stature, max over frames) the output's split joint is from the source
    bone's segment it splits (the source's two joints posed by the source's FK, in the output's
    world: the re-expressed truth has them where the source has them)."""
    if ex.split is None:
        return 0.0
    k, a, b = ex.split
    name = ex.clip.names[k]
    P = src.positions()
    x = out.positions()[:, out.names.index(name)]
    A, B = P[:, a], P[:, b]
    d = B - A
    t = np.clip(((x - A) * d).sum(-1) / (d * d).sum(-1), 0, 1)
    return float(np.linalg.norm(x - (A + t[:, None] * d), axis=-1).max() / ex.height)


def posture_errors(src: Clip, src_keys: dict, home: Clip, home_keys: dict, height: float) -> tuple[float, float, float]:
    """Round trip: (mean, max) over frames and key joints of the distance between the home clip's
    key joints relative to its pelvis and the source's, and the mean distance between the two
    pelvis paths, each in units of the source's stature."""
    P, Q = src.positions(), home.positions()
    roles = [r for r in src_keys if r in home_keys and r != "pelvis"]
    a = np.array([src_keys[r] for r in roles])
    b = np.array([home_keys[r] for r in roles])
    rel_p = P[:, a] - P[:, [src_keys["pelvis"]]]
    rel_q = Q[:, b] - Q[:, [home_keys["pelvis"]]]
    e = np.linalg.norm(rel_q - rel_p, axis=-1) / height
    path = np.linalg.norm(Q[:, home_keys["pelvis"]] - P[:, src_keys["pelvis"]], axis=-1).mean() / height
    return float(e.mean()), float(e.max()), float(path)


def _angle_deg(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Angle (degrees) of A^T B for rotation stacks (..., 3, 3), precise near 0."""
    R = np.swapaxes(A, -1, -2) @ B
    sin = np.linalg.norm(R - np.swapaxes(R, -1, -2), axis=(-2, -1)) / (2 * np.sqrt(2))
    return np.degrees(np.arctan2(sin, (np.trace(R, axis1=-2, axis2=-1) - 1) / 2))


def turn_errors(ex: Expressed, out: Clip) -> dict[str, float]:
    """Largest angle (degrees, over frames) between the output's world rotation of each key joint
    and tip joint and the re-expressed clip's: a twist about a bone shows here, not in positions."""
    W, _, _ = ex.clip.world()
    Wo, _, _ = out.world()
    name_of = {n: i for i, n in enumerate(out.names)}
    err = {}
    for r, j in list(ex.keys.items()) + [(f"tip:{r}", j) for r, j in ex.sites.items()]:
        err[r] = float(_angle_deg(W[:, j], Wo[:, name_of[ex.clip.names[j]]]).max())
    return err


def proportion_errors(ex: Expressed, out: Clip, same: Clip, G: np.ndarray | None = None) -> tuple[float, float]:
    """Mean and max over frames and key joints of the distance between the output on the
    proportioned rig and the same-skeleton output on ``--scale`` (through the rig's origins), in
    units of the source's stature; ``G`` turns the same-skeleton output into the rig's world."""
    G = np.eye(3) if G is None else G
    Po, Ps = out.positions(), same.positions()
    name_of = {n: i for i, n in enumerate(out.names)}
    rows = [(name_of[ex.clip.names[j]], ex.src_keys[r]) for r, j in ex.keys.items()]
    a = np.array([x for x, _ in rows])
    b = np.array([y for _, y in rows])
    e = np.linalg.norm(Po[:, a] - Ps[:, b] @ G.T, axis=-1) / ex.height
    return float(e.mean()), float(e.max())

"""Joint correspondence between two skeletons: which rig joint plays each source joint's part.

:func:`find_map` pairs the joints of a source skeleton with those of another character's rig
(other names, other joint counts, another rest pose) from the body's structure:

1. each skeleton's body is found from its tree and a pose (:func:`~.body.find_body`: pelvis,
   chest, head, each limb's root, middle and end joints, toes and fingers; left and right from
   geometry);
2. the parts are paired role by role; the joints between two roles (spine, neck, collar, twist
   joints, phalanges) are paired along their chains, at the ends and proportionally in between
   (by where each joint lies along the chain), so 3 spine joints pair with 1 and Neck + Neck1
   with Neck; a finger's carpal link that the other finger lacks is left out, so knuckles pair
   with knuckles (:func:`_base_links`);
3. joints still unpaired under paired parents (eyes, twist leaves, end joints) are paired by
   the direction of their bone in the body's frame.

A user's map (:func:`load_map`, the JSON that ``mocap-retarget map --json`` prints) overrides
and extends the automatic pairs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.motion import Motion
from ..core.skeleton import Skeleton
from ..errors import MapError
from .body import FINGERS, Body, Limb, _bare, _is_tip, _View, find_body

__all__ = ["JointMap", "find_map", "load_map"]

#: leftover children are paired when their bone directions (body frame) agree this well (cosine)
LEFTOVER_COS = 0.7

# ------------------------------------------------------------------------------ matching
@dataclass
class JointMap:
    """Which rig joint plays each source joint's part.

    Attributes
    ----------
    source_names, rig_names : list of str
        The two skeletons' joint names, in file order.
    pairs : dict of str to str
        Source joint -> rig joint, in source file order; one source and one rig joint per pair.
    unmatched_source, unmatched_target : list of str
        Joints of either side left out, in file order.
    parts : list of tuple (str, str or None, str or None)
        Rows (part, source joint, rig joint), the roles found: ``('left leg: knee', 'LeftLeg',
        'LowerLeg_L')``; a role found on one side only has None on the other.
    notes : list of str
        How sides were decided, where names disagree with the structure, user-map changes.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> cmu = read_bvh("tests/data/cmu_02_01_walk.bvh")
    >>> jm = find_map(walk, cmu)
    >>> jm.source_index.shape, jm.rig_to_source().shape, sorted(jm.to_json())
    ((22,), (31,), ['pairs', 'unmatched_source', 'unmatched_target'])
    """

    source_names: list[str]
    rig_names: list[str]
    pairs: dict[str, str]
    unmatched_source: list[str]
    unmatched_target: list[str]
    parts: list[tuple[str, str | None, str | None]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def source_index(self) -> np.ndarray:
        """Source joint index of each pair, shape (K,), in source file order."""
        return np.array([self.source_names.index(s) for s in self.pairs], dtype=np.int64)

    @property
    def rig_index(self) -> np.ndarray:
        """Rig joint index of each pair, shape (K,), aligned with :attr:`source_index`."""
        return np.array([self.rig_names.index(r) for r in self.pairs.values()], dtype=np.int64)

    def rig_to_source(self) -> np.ndarray:
        """For each rig joint, its source joint's index or -1, shape (J_rig,)."""
        out = np.full(len(self.rig_names), -1, dtype=np.int64)
        out[self.rig_index] = self.source_index
        return out

    def to_json(self) -> dict:
        """The JSON object ``mocap-retarget map --json`` prints and ``--map`` reads."""
        return {"pairs": dict(self.pairs), "unmatched_source": list(self.unmatched_source),
                "unmatched_target": list(self.unmatched_target)}

    def table(self) -> str:
        """A human-readable table: each part with its two joints, then what is left out."""
        rows = [("part", "source", "rig")] + [(p, s or "-", r or "-") for p, s, r in self.parts]
        w0, w1 = max(len(r[0]) for r in rows), max(len(r[1]) for r in rows)
        lines = [f"{p:<{w0}}  {s:<{w1}}  {r}" for p, s, r in rows]
        lines.append(f"{len(self.pairs)} pairs; unmatched source ({len(self.unmatched_source)}): "
                     + (", ".join(self.unmatched_source) or "none"))
        lines.append(f"unmatched rig ({len(self.unmatched_target)}): " + (", ".join(self.unmatched_target) or "none"))
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)


def _chain_positions(v: _View, start: int | None, joints: list[int], end: int) -> np.ndarray:
    """Where each joint lies along the chain ``start -> joints -> end``, as a fraction of the
    chain's rest length, shape (len(joints),); equal spacing where the chain has no length.
    (Positions, not the bones' middles: a rig that splits a source bone in two then keeps the
    source's joints paired with themselves, the new one between them unpaired.)"""
    path = ([start] if start is not None else []) + list(joints) + [end]
    arc = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(v.rest[path], axis=0), axis=1))))
    if arc[-1] <= 1e-9 * v.scale:
        arc = np.arange(len(path), dtype=float)
    off = 1 if start is not None else 0
    return arc[off:off + len(joints)] / arc[-1]


def _finger_reach(v: _View, wrist: int, fingers: dict[str, list[int]]) -> tuple[dict[int, float], float]:
    """Where each finger joint lies from the wrist along the tree (the sum of the links on the
    path, through joints another finger owns: the 60-joint file's pinky hangs off ``HandRing``),
    and the hand's reach: the longest such path to a finger's far end (its last joint's End
    Site, else the joint). Returns ({joint: distance}, reach)."""
    out, reach = {}, 0.0
    for path in fingers.values():
        down = v.sk.path_to_root(path[-1])
        down = down[: down.index(wrist) + 1][::-1]
        pts = np.vstack([v.rest[down], v.tip(path[-1], rest=True)[None]])
        arc = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))))
        out.update({j: float(arc[down.index(j)]) for j in path})
        reach = max(reach, float(arc[-1]))
    return out, reach


def _base_links(a: list[float], b: list[float]) -> tuple[int, int]:
    """How many leading joints of two fingers to leave out so that their knuckles pair: ``a``,
    ``b`` where each finger's joints lie from the wrist (fractions of their hand's reach,
    :func:`_finger_reach`). Of the shifts that leave out the first i joints of one finger (i >= 0),
    the one whose overlapping joints lie closest to each other along the finger (the least mean
    |a - b| over the joints it pairs): a finger that starts with a carpal or metacarpal link the
    other lacks (the 60-joint file's ``HandRing``, 0.05 of its hand's reach out, before its
    knuckle ``HandRing1`` at 0.49, onto a Mixamo-like knuckle at 0.51) leaves the link out; links
    on both fingers (a carpal at 0.05 and a metacarpal at 0.3) pair with each other, whatever
    their places. The same answer, swapped, whichever finger is the source."""
    if not a or not b:
        return 0, 0
    best, cost = (0, 0), np.inf
    for i, j in [(0, 0)] + [(k, 0) for k in range(1, len(a))] + [(0, k) for k in range(1, len(b))]:
        n = min(len(a) - i, len(b) - j)
        c = float(np.mean(np.abs(np.asarray(a[i:i + n]) - np.asarray(b[j:j + n]))))
        if c < cost - 1e-12:
            best, cost = (i, j), c
    return best


def _align(a: np.ndarray, b: np.ndarray, a_names: list[str], b_names: list[str]) -> list[tuple[int, int]]:
    """Monotone pairing of min(len(a), len(b)) positions of two chains, least total |a_i - b_j|
    (names that agree break ties). Returns index pairs (i, j)."""
    n, m = len(a), len(b)
    if n == 0 or m == 0:
        return []
    swap = n > m
    if swap:
        a, b, a_names, b_names, n, m = b, a, b_names, a_names, m, n
    cost = np.abs(a[:, None] - b[None, :]) + 1e-3 * np.array([[_bare(x) != _bare(y) for y in b_names] for x in a_names])
    D = np.full((n + 1, m + 1), np.inf)
    D[0, :] = 0.0
    for i in range(1, n + 1):
        for j in range(i, m + 1):
            D[i, j] = min(D[i, j - 1], D[i - 1, j - 1] + cost[i - 1, j - 1])
    out, i, j = [], n, m
    while i > 0:
        if j > i and D[i, j] == D[i, j - 1]:
            j -= 1
        else:
            out.append((i - 1, j - 1))
            i, j = i - 1, j - 1
    out.reverse()
    return [(q, p) for p, q in out] if swap else out


#: two fingers pair only if their angles from the forearm differ by less than this (degrees)
FINGER_SPREAD = 30.0


def _spread(v: _View, arm: Limb, path: list[int]) -> float | None:
    """Rest angle (degrees) between the forearm and the direction from the wrist to the far end
    of a finger (its last joint's End Site, else the joint); None where either has no length."""
    fore = v.rest[arm.end] - v.rest[arm.mid]
    d = v.tip(path[-1], rest=True) - v.rest[arm.end]
    if np.linalg.norm(d) <= 1e-9 * v.scale:
        d = v.rest[path[-1]] - v.rest[arm.end]
    n = np.linalg.norm(fore) * np.linalg.norm(d)
    if n <= 1e-18 * v.scale ** 2:
        return None
    return float(np.degrees(np.arccos(np.clip(fore @ d / n, -1.0, 1.0))))


def _same_spread(sv: _View, s_arm: Limb, s_path: list[int], rv: _View, r_arm: Limb, r_path: list[int]) -> bool:
    """Whether two fingers leave their hands at about the same angle from the forearm (unknown
    counts as the same): what is left of a finger's name when names say nothing."""
    a, b = _spread(sv, s_arm, s_path), _spread(rv, r_arm, r_path)
    return a is None or b is None or abs(a - b) < FINGER_SPREAD


#: a lone leaf under paired joints pairs with the other's if their bends from the bone before
#: them agree this well (degrees): a limb turned at rest moves the body frame, not the bend
LEAF_BEND = 45.0


def _bend(v: _View, j: int) -> float | None:
    """Rest angle (degrees) between joint ``j``'s link (:meth:`_View.link_direction`) and the
    bone that ends at its parent; None where either has no length."""
    d, p = v.link_direction(j), int(v.sk.parents[j])
    g = int(v.sk.parents[p]) if p >= 0 else -1
    if d is None or g < 0:
        return None
    prev = v.rest[p] - v.rest[g]
    n = np.linalg.norm(prev)
    return None if n <= 1e-9 * v.scale else float(np.degrees(np.arccos(np.clip(d @ prev / n, -1.0, 1.0))))


class _Matcher:
    """Pairs two bodies' joints role by role, then along chains, then leftovers."""

    def __init__(self, sv: _View, sb: Body, rv: _View, rb: Body):
        self.sv, self.sb, self.rv, self.rb = sv, sb, rv, rb
        self.pairs: dict[int, int] = {}
        self.used: set[int] = set()
        self.parts: list[tuple[str, int | None, int | None]] = []

    def add(self, s: int | None, r: int | None, part: str) -> None:
        self.parts.append((part, s, r))
        if s is None or r is None or s in self.pairs or r in self.used:
            return
        self.pairs[s] = r
        self.used.add(r)

    def chain(self, part: str, s_start, s_joints, s_end, r_start, r_joints, r_end) -> None:
        """Pair the joints between two paired roles, proportionally along the two chains."""
        if not s_joints and not r_joints:
            return
        a = _chain_positions(self.sv, s_start, s_joints, s_end) if s_joints else np.zeros(0)
        b = _chain_positions(self.rv, r_start, r_joints, r_end) if r_joints else np.zeros(0)
        done = set()
        for i, j in _align(a, b, [self.sv.name(k) for k in s_joints], [self.rv.name(k) for k in r_joints]):
            self.add(s_joints[i], r_joints[j], part)
            done.add(i)
        for i, s in enumerate(s_joints):
            if i not in done:
                self.parts.append((part, s, None))
        paired = {r for _, _, r in self.parts if r is not None}
        for r in r_joints:
            if r not in paired:
                self.parts.append((part, None, r))

    def path(self, part: str, s_path: list[int], r_path: list[int], tip_s: bool, tip_r: bool,
             lead: tuple[int, int] = (0, 0)) -> None:
        """Pair two paths (a finger, a foot) at their first joints, at their tips (when both are
        named as tips, or neither is) and proportionally in between. ``lead``: how many leading
        joints of each (a finger's carpal link, :func:`_base_links`) are left out first; the
        tips stay paired."""
        anchored = tip_s == tip_r and len(s_path) > 1 and len(r_path) > 1
        i, j = (min(lead[0], len(s_path) - 1), min(lead[1], len(r_path) - 1))  # the knuckle is kept
        if i > 0 or j > 0:
            self.parts += [(part, s, None) for s in s_path[:i]] + [(part, None, r) for r in r_path[:j]]
            s_path, r_path = s_path[i:], r_path[j:]
        if not s_path or not r_path:
            for s in s_path:
                self.parts.append((part, s, None))
            for r in r_path:
                self.parts.append((part, None, r))
            return
        self.add(s_path[0], r_path[0], part)
        s_rest, r_rest = s_path[1:], r_path[1:]
        if s_rest and r_rest and tip_s == tip_r:
            self.add(s_rest[-1], r_rest[-1], part)
            self.chain(part, s_path[0], s_rest[:-1], s_rest[-1], r_path[0], r_rest[:-1], r_rest[-1])
        else:
            self.chain(part, s_path[0], s_rest, s_rest[-1] if s_rest else s_path[0],
                       r_path[0], r_rest, r_rest[-1] if r_rest else r_path[0])

    def limb(self, word: str, s: Limb | None, r: Limb | None, trunk_s, trunk_r, arm: bool) -> None:
        names = ("shoulder", "elbow", "wrist") if arm else ("hip", "knee", "ankle")
        if s is None or r is None:
            for n, k in zip(names, ("root", "mid", "end")):
                self.parts.append((f"{word}: {n}", getattr(s, k) if s else None, getattr(r, k) if r else None))
            return
        for n, k in zip(names, ("root", "mid", "end")):
            self.add(getattr(s, k), getattr(r, k), f"{word}: {n}")
        self.chain(f"{word}: {'collar' if arm else 'hip link'}", trunk_s, s.base, s.root, trunk_r, r.base, r.root)
        self.chain(f"{word}: {'upper arm' if arm else 'thigh'}", s.root, s.upper, s.mid, r.root, r.upper, r.mid)
        self.chain(f"{word}: {'forearm' if arm else 'shin'}", s.mid, s.lower, s.end, r.mid, r.lower, r.end)
        if arm:
            (at_s, reach_s), (at_r, reach_r) = _finger_reach(self.sv, s.end, s.fingers), _finger_reach(self.rv, r.end, r.fingers)
            for f in FINGERS:
                if f in s.fingers or f in r.fingers:
                    sp, rp = s.fingers.get(f, []), r.fingers.get(f, [])
                    if sp and rp and not _same_spread(self.sv, s, sp, self.rv, r, rp):
                        sp, rp = [], []  # a thumb is not a hand's end joint
                    lead = (0, 0)
                    if reach_s > 1e-9 * self.sv.scale and reach_r > 1e-9 * self.rv.scale:
                        lead = _base_links([at_s[k] / reach_s for k in sp], [at_r[k] / reach_r for k in rp])
                    self.path(f"{word}: {f}", sp, rp, bool(sp) and _is_tip(self.sv.name(sp[-1])),
                              bool(rp) and _is_tip(self.rv.name(rp[-1])), lead)
        else:
            sx, rx = s.extremity, r.extremity
            self.path(f"{word}: toes", sx, rx, bool(sx) and _is_tip(self.sv.name(sx[-1])),
                      bool(rx) and _is_tip(self.rv.name(rx[-1])))

    def leftovers(self) -> None:
        """Unpaired children of paired joints (eyes, twist leaves, ends), paired when their links
        point the same way in the two bodies' rest frames, bend as much from the bone before them
        and agree on being named as tips (or are both leaves: a hand's end joint whose name no
        longer says so)."""
        queue = list(self.pairs.items())
        while queue:
            s, r = queue.pop()
            cs = [c for c in self.sv.children[s] if c not in self.pairs]
            cr = [c for c in self.rv.children[r] if c not in self.used]
            if not cs or not cr:
                continue
            ds = {c: self.sv.link_direction(c) for c in cs}
            dr = {c: self.rv.link_direction(c) for c in cr}
            scores, fits = [], []
            for a in cs:
                for b in cr:
                    leaves = not self.sv.children[a] and not self.rv.children[b]
                    if _is_tip(self.sv.name(a)) != _is_tip(self.rv.name(b)) and not leaves:
                        continue
                    bend_a, bend_b = _bend(self.sv, a), _bend(self.rv, b)
                    if bend_a is not None and bend_b is not None and abs(bend_a - bend_b) >= LEAF_BEND:
                        continue  # a thumb across the hand is not the hand's end joint along it
                    fits.append((a, b, leaves and bend_a is not None and bend_b is not None))
                    if ds[a] is None or dr[b] is None:
                        score = 1.0 if len(cs) == len(cr) == 1 and ds[a] is None and dr[b] is None else -1.0
                    else:
                        score = float((self.sb.frame.T @ ds[a]) @ (self.rb.frame.T @ dr[b]))
                    if score >= LEFTOVER_COS:
                        scores.append((score, a, b))
            if not scores:  # a limb turned at rest moves the body frame, not the bends: two leaves
                for a, b, bent in fits:  # that are each other's only fit (a hand's end joint) pair
                    if bent and sum(x == a for x, _, _ in fits) == 1 and sum(y == b for _, y, _ in fits) == 1:
                        scores.append((0.0, a, b))
            for score, a, b in sorted(scores, reverse=True):
                if a not in self.pairs and b not in self.used:
                    self.add(a, b, "other")
                    queue.append((a, b))

    def run(self) -> None:
        sb, rb = self.sb, self.rb
        if sb.pelvis is None or rb.pelvis is None:
            return
        self.add(sb.pelvis, rb.pelvis, "pelvis")
        # from the pelvis up: a rig with more static roots than the source (a floor root above
        # Bandai's joint_Root) pairs the source's with those nearest the pelvis
        a = 1.0 - _chain_positions(self.sv, None, sb.root_path, sb.pelvis)[::-1] if sb.root_path else np.zeros(0)
        b = 1.0 - _chain_positions(self.rv, None, rb.root_path, rb.pelvis)[::-1] if rb.root_path else np.zeros(0)
        s_up, r_up = sb.root_path[::-1], rb.root_path[::-1]
        done = _align(a, b, [self.sv.name(k) for k in s_up], [self.rv.name(k) for k in r_up])
        for i, j in done:
            self.add(s_up[i], r_up[j], "root")
        self.parts += [("root", s, None) for i, s in enumerate(s_up) if i not in {i for i, _ in done}]
        self.parts += [("root", None, r) for j, r in enumerate(r_up) if j not in {j for _, j in done}]
        for side, word in (("L", "left"), ("R", "right")):
            self.limb(f"{word} leg", sb.legs.get(side), rb.legs.get(side), sb.pelvis, rb.pelvis, arm=False)
        if sb.chest is not None and rb.chest is not None:
            self.add(sb.chest, rb.chest, "chest")
            self.chain("spine", sb.pelvis, sb.spine, sb.chest, rb.pelvis, rb.spine, rb.chest)
            if sb.head is not None and rb.head is not None:
                self.add(sb.head, rb.head, "head")
                self.chain("neck", sb.chest, sb.neck, sb.head, rb.chest, rb.neck, rb.head)
            for side, word in (("L", "left"), ("R", "right")):
                self.limb(f"{word} arm", sb.arms.get(side), rb.arms.get(side), sb.chest, rb.chest, arm=True)
        self.leftovers()


def _describe_missing(label: str, body: Body) -> str:
    return f"{label}: no {', '.join(body.missing)} found"


def find_map(source: Motion | Skeleton, rig: Motion | Skeleton, user_map: dict | str | Path | None = None, *,
             source_label: str = "source", rig_label: str = "rig", map_label: str | None = None,
             rig_up: str | None = None) -> JointMap:
    """Pair the source's joints with the rig's, automatically, then apply a user's map.

    Parameters
    ----------
    source, rig : Motion or Skeleton
        With frames, their motion helps (poses for left/right and heights); without, the rest pose.
    user_map : dict, str or Path, optional
        A map (:func:`load_map`'s object, or its file): its pairs override and extend the
        automatic ones; joints it lists as unmatched are left out.
    source_label, rig_label, map_label : str
        Names used in error messages (the files).
    rig_up : str, optional
        The rig's up axis where the user gives it ('y', 'z'...): for a rig without frames whose
        rest pose tells no sides (:func:`find_body`).

    Returns
    -------
    JointMap

    Raises
    ------
    MapError
        A body that lacks two legs and two arms (and no user map), or a bad user map.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> cmu = read_bvh("tests/data/cmu_02_01_walk.bvh")
    >>> jm = find_map(walk, cmu)
    >>> len(jm.pairs), jm.pairs["LeftHip"], jm.pairs["RightWrist"], jm.unmatched_target[:2]
    (22, 'LeftUpLeg', 'RightHand', ['LHipJoint', 'RHipJoint'])
    """
    sv, rv = _View.of(source), _View.of(rig)
    sb, rb = find_body(source), find_body(rig, rig_up)
    user = None
    if user_map is not None:
        if isinstance(user_map, (str, Path)):
            map_label = map_label or str(user_map)
            user_map = load_map(user_map)
        user = _check_user_map(user_map, sv.sk, rv.sk, map_label or "map", source_label, rig_label)
    elif sb.missing or rb.missing:
        raise MapError("; ".join(_describe_missing(lbl, b) for lbl, b in ((source_label, sb), (rig_label, rb))
                                 if b.missing) + " (give a joint map with --map)")
    m = _Matcher(sv, sb, rv, rb)
    m.run()
    notes = [f"source: {n}" for n in sb.notes] + [f"rig: {n}" for n in rb.notes]
    pairs = dict(m.pairs)
    if user is not None:
        pairs = _merge(pairs, user, sv.sk, rv.sk, notes)
    order = sorted(pairs)
    named = {sv.name(s): rv.name(pairs[s]) for s in order}
    used = set(pairs.values())
    parts = [(p, sv.name(s) if s is not None else None, rv.name(r) if r is not None else None) for p, s, r in m.parts]
    return JointMap(list(sv.sk.names), list(rv.sk.names), named,
                    [n for j, n in enumerate(sv.sk.names) if j not in pairs],
                    [n for j, n in enumerate(rv.sk.names) if j not in used], parts, notes)


# ------------------------------------------------------------------------------ user maps
_MAP_KEYS = ("pairs", "unmatched_source", "unmatched_target")


def load_map(path: str | Path) -> dict:
    """Read a joint map file: ``{"pairs": {"<source joint>": "<rig joint>", ...},
    "unmatched_source": [...], "unmatched_target": [...]}`` (both lists optional).

    Raises
    ------
    MapError
        Unreadable, not JSON, or not of that shape; a source joint listed twice.

    Examples
    --------
    >>> import json, os, tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = os.path.join(tmp, "map.json")
    ...     with open(path, "w") as f:
    ...         json.dump({"pairs": {"LeftHip": "LeftUpLeg"}}, f)
    ...     load_map(path)
    {'pairs': {'LeftHip': 'LeftUpLeg'}, 'unmatched_source': [], 'unmatched_target': []}
    """
    import json

    label = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise MapError(f"{label}: cannot read the joint map: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise MapError(f"{label}: the joint map is not UTF-8 text") from None

    def no_duplicates(items):
        seen = {}
        for k, v in items:
            if k in seen:
                raise MapError(f"{label}: {k!r} is listed twice in one JSON object")
            seen[k] = v
        return seen

    try:
        data = json.loads(text, object_pairs_hook=no_duplicates)
    except json.JSONDecodeError as exc:
        raise MapError(f"{label}:{exc.lineno}: the joint map is not JSON ({exc.msg})") from None
    return _check_shape(data, label)


def _check_shape(data, label: str) -> dict:
    if not isinstance(data, dict):
        raise MapError(f"{label}: a joint map is a JSON object {{\"pairs\": {{source: rig}}, ...}}, "
                       f"not a {type(data).__name__}")
    extra = [k for k in data if k not in _MAP_KEYS]
    if extra:
        raise MapError(f"{label}: unknown key {extra[0]!r} in the joint map (expected {', '.join(_MAP_KEYS)})")
    if "pairs" not in data:
        raise MapError(f"{label}: the joint map has no \"pairs\" object")
    pairs = data["pairs"]
    if not isinstance(pairs, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in pairs.items()):
        raise MapError(f"{label}: \"pairs\" must be an object of source joint name -> rig joint name (strings)")
    for key in _MAP_KEYS[1:]:
        value = data.get(key, [])
        if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
            raise MapError(f"{label}: \"{key}\" must be a list of joint names")
    return {"pairs": dict(pairs), "unmatched_source": list(data.get("unmatched_source", [])),
            "unmatched_target": list(data.get("unmatched_target", []))}


def _check_user_map(data: dict, src: Skeleton, rig: Skeleton, label: str, src_label: str, rig_label: str) -> dict:
    """Check a map's joints against the two skeletons: each name on its own side, no rig joint
    paired twice, no joint both paired and unmatched."""
    data = _check_shape(data, label)
    src_names, rig_names = set(src.names), set(rig.names)

    def check(name: str, side: str) -> None:
        names, other = (src_names, rig_names) if side == "source" else (rig_names, src_names)
        if name in names:
            return
        where = src_label if side == "source" else rig_label
        hint = (f" (it is a {'rig' if side == 'source' else 'source'} joint: pairs go source joint -> rig joint)"
                if name in other else "")
        raise MapError(f"{label}: {side} joint {name!r} is not in the {side} skeleton {where}{hint}")

    seen: dict[str, str] = {}
    for s, r in data["pairs"].items():
        check(s, "source")
        check(r, "rig")
        if r in seen:
            raise MapError(f"{label}: rig joint {r!r} is paired twice (with {seen[r]!r} and {s!r})")
        seen[r] = s
    for s in data["unmatched_source"]:
        check(s, "source")
        if s in data["pairs"]:
            raise MapError(f"{label}: source joint {s!r} is both paired and listed as unmatched")
    for r in data["unmatched_target"]:
        check(r, "rig")
        if r in seen:
            raise MapError(f"{label}: rig joint {r!r} is both paired and listed as unmatched")
    return data


def _merge(auto: dict[int, int], user: dict, src: Skeleton, rig: Skeleton, notes: list[str]) -> dict[int, int]:
    """The automatic pairs with the user's: theirs replace any automatic pair of the same source
    or rig joint; joints they list as unmatched lose their automatic pair."""
    out = dict(auto)
    drop_s = {src.index(n) for n in user["unmatched_source"]}
    drop_r = {rig.index(n) for n in user["unmatched_target"]}
    for s, r in user["pairs"].items():
        drop_s.add(src.index(s))
        drop_r.add(rig.index(r))
    changed = [s for s, r in out.items() if s in drop_s or r in drop_r]
    out = {s: r for s, r in out.items() if s not in drop_s and r not in drop_r}
    for s, r in user["pairs"].items():
        out[src.index(s)] = rig.index(r)
    if user["pairs"] or changed:
        notes.append(f"user map: {len(user['pairs'])} pair(s) given, {len(changed)} automatic pair(s) replaced or dropped")
    return out

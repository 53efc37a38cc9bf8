"""Another character's rig: its up axis, and rotation copy onto it through a joint map.

:func:`rig_copy` is the rest-aligned rotation copy that Blender add-ons do (``--method copy``
across skeletons, the baseline the distance method is measured against):

* G, the smallest rotation taking the source's up axis onto the rig's (Y-up onto Z-up: +90
  degrees about X, the usual BVH -> Blender convention, so a source facing +Z faces -Y);
* in BVH every rest local frame is world-aligned, so two rigs differ at rest only in the
  directions of their bones. Each rig joint j gets a rest alignment A_j with A_j d_rig ~ G d_src
  for its own bones (:func:`_targets`: the same bones whichever skeleton is the rig, so round
  trips come home), d the rest vector of the piece of the bone to the next paired joint below
  that the joint's own rotation turns (:func:`_first_piece`: the whole bone, or, where either
  skeleton has unpaired joints along it, its first piece): a Wahba fit where there are several
  (pelvis, chest, a hand with fingers; it also aligns the two rigs' rest facings), else the
  smallest turn after the parent's, A_j = minimal_rotation(A_parent d_rig, G d_src) @ A_parent,
  which carries the facing and the twist down the chain (an A-pose arm, or any bone swung at
  rest, is turned as a whole onto the source's). A joint with no paired joint below uses its
  End Site (:func:`_leaf`: where only one of the two is a leaf, the End Site stands for the
  other's point below nearest in direction, a toe or the main finger); a joint with no bone of
  its own takes its parent's, and the first paired joint with none (CMU's Hips, whose children
  all start where it is) the axis rotation that best aligns the two rest body frames
  (:func:`_rest_facing`);
* a paired rig joint j (source joint k) turns as its source joint does, relative to the rest:
  W_rig(j) = G W_src(k) G^T A_j. The rig's joints that split a source bone (chain joints: an
  extra spine joint between two paired ones) turn with the paired joint above them, each aligned
  after its parent so its piece lies along the source's bone (the last piece aimed so the bone's
  end lies on it: :func:`_chain_alignment`), since that bone is one rigid segment in the source:
  an identity rig with a bone split in two at a bend gives the source back. Where a rig's bone
  spans source joints that move (a rig with fewer spine joints), the alignment is taken per
  frame onto the source's chord through them (:func:`_frame_alignments`), so the rig's bone
  points where the source's chain ends. Any other unpaired rig joint keeps its parent's rotation
  (local identity relative to the alignment): eyes, twist leaves, a floor root. Local rotations
  are W_rig(parent)^T W_rig(j);
* the rig's pelvis is placed at leg ratio x G x the source's pelvis position (leg ratio = rig
  hip-to-ankle length / source's), written into the deepest joint with position channels on the
  rig's root-to-pelvis path (Bandai's ``Hips`` under its static ``joint_Root``); every other
  position channel restates the rig's offset.

Facing convention: the output faces where the source faces, carried by G. The rigs' rest facings
do not matter (the pelvis alignment turns the rig's rest onto the source's), and neither does the
direction the rig's own clip faces: a Y-up source facing +Z on a Z-up rig faces -Y.

Up axes (:func:`up_axis`): from the motion where a skeleton has frames, else from its rest pose;
a rest pose more than 30 degrees off every axis (bones swung at rest) takes the source's, and so
does one that does not stand (:func:`mapping.rest_stands`: Bandai's lies along x, its left leg
folded up beside the spine, yet its clips are Y-up): such a rest tells nothing of the world
(``rig_up``/``target_up`` says it). The rest facings (:func:`_rest_facing`) compare rest bodies,
so there a rest that does not stand gives the axis it lies along (pelvis to spine).

For the distance method built on it (phase 2), :class:`RigCopy` keeps the map's index arrays,
G, every A_j, and the copy's world rotations and positions on the rig.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.kinematics import (
    _matmul,
    continuous_euler,
    euler_to_matrix,
    minimal_rotation,
    wahba_rotation,
)
from ..core.motion import Motion
from ..core.skeleton import POSITION_CHANNELS, Skeleton
from .body import AXES, _View, axis_vector, find_body, rest_stands
from .joint_map import JointMap, find_map
from .parts import body_parts

# continuous_euler: core.kinematics' (one implementation), still importable from here
__all__ = ["RigCopy", "up_axis", "rig_copy", "continuous_euler"]


# ------------------------------------------------------------------------------ up axis
def _snap(v: np.ndarray) -> np.ndarray:
    """The signed coordinate axis nearest to ``v``, shape (3,)."""
    k = int(np.argmax(np.abs(v)))
    return np.sign(v[k]) * AXES["xyz"[k]] if abs(v[k]) > 0 else AXES["y"].copy()


#: a rest pose's head-over-feet direction must be this close to an axis to say it (degrees)
CLEAR_UP = 30.0
#: else the prior (the source's up axis) is taken if the direction is this close to it
PRIOR_UP = 60.0


def up_axis(x: Motion | Skeleton, override: str | None = None, body=None,
            prior: np.ndarray | None = None) -> np.ndarray:
    """A skeleton's up axis, shape (3,): the axis along which its head stands above its feet.

    In the middle frame of its motion where it has frames (Bandai's rest pose lies along x yet
    its clips are Y-up; the 60-joint file stands Y-up at rest and is Z-up in motion), else in its
    rest pose. ``override`` ('y', '-z'...) wins. Without a head and two legs, the direction from
    the legs to the spine branch (:func:`~.parts.body_parts`). ``body``: an earlier
    :func:`~.body.find_body` of ``x``.

    A rest pose says an axis when its head-over-feet direction is within :data:`CLEAR_UP`
    degrees of it; a crooked one (bones swung at rest) that does not, takes ``prior`` (the
    source's up axis) if within :data:`PRIOR_UP` degrees of it, else the nearest axis. A rest
    that does not stand (:func:`mapping.rest_stands`: an ankle well above the pelvis) takes ``prior``,
    else the axis it lies along (:func:`_lying_axis`).

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> up_axis(walk).tolist(), up_axis(walk, "-z").tolist()
    ([0.0, 1.0, 0.0], [-0.0, -0.0, -1.0])
    """
    if override:
        return axis_vector(override)
    motion = x if isinstance(x, Motion) else None
    sk = motion.skeleton if motion is not None else x
    if motion is not None and motion.n_frames:
        f = motion.n_frames // 2
        pose = Motion(sk, motion.values[f:f + 1], motion.frame_time).positions()[0]
        offsets = motion.realised_offsets()
    else:
        pose, offsets = None, sk.offsets
    body = body or find_body(x)
    if body.head is None or len(body.legs) != 2:
        return body_parts(body, sk, offsets, pose=pose).up
    p = pose if pose is not None else sk.rest_positions(offsets)
    if pose is None and _lying(p, body):  # the rest tells nothing of the world
        return np.asarray(prior, dtype=np.float64).copy() if prior is not None else _lying_axis(p, body)
    v = p[body.head] - np.mean([p[leg.end] for leg in body.legs.values()], axis=0)
    axis = _snap(v)
    if pose is not None or prior is None:
        return axis
    cos = v @ np.asarray(prior, dtype=np.float64) / max(np.linalg.norm(v), 1e-300)
    if axis @ v / np.linalg.norm(v) < np.cos(np.radians(CLEAR_UP)) and cos >= np.cos(np.radians(PRIOR_UP)):
        return np.asarray(prior, dtype=np.float64).copy()
    return axis


def _lying(rest: np.ndarray, body) -> bool:
    """Whether a rest pose with a chest and two legs does not stand (:func:`mapping.rest_stands`)."""
    return body.chest is not None and not rest_stands(rest, body.pelvis, body.chest, list(body.legs.values()))


def _lying_axis(rest: np.ndarray, body) -> np.ndarray:
    """The axis a rest pose that does not stand lies along: from the pelvis to the first joint
    apart from it up the spine (the pelvis's own offset: a bone swung at rest above it does not
    tilt it), snapped to the nearest axis."""
    for j in body.spine + [body.chest]:
        d = rest[j] - rest[body.pelvis]
        if np.linalg.norm(d) > 1e-9 * max(float(np.ptp(rest, axis=0).max()), 1e-300):
            return _snap(d)
    return _snap(rest[body.chest] - rest[body.pelvis])


def _rest_axis(sk: Skeleton, prior: np.ndarray) -> np.ndarray:
    """The axis a rest pose's body stands, or lies, along (``sk``'s offsets as realised): where it
    stands, :func:`up_axis` of the rest (``prior`` for a crooked one); where it does not
    (Bandai's), :func:`_lying_axis`. What :func:`_rest_facing` compares: rest bodies, not worlds."""
    body = find_body(sk)
    rest = sk.rest_positions()
    if body.head is not None and len(body.legs) == 2 and _lying(rest, body):
        return _lying_axis(rest, body)
    return up_axis(sk, body=body, prior=prior)


def _channel_angles(R: np.ndarray, channels_order: str, reference: np.ndarray | None) -> np.ndarray:
    """Angles for a joint's rotation channels (any count, repeats allowed), shape (F, k).

    Three distinct axes: :func:`continuous_euler`. Otherwise the rotation is decomposed on three
    distinct axes starting with the channels' own, and each channel axis takes its angle (a
    repeated axis the first time only): the closest the channels can hold."""
    if len(channels_order) == 3 and len(set(channels_order)) == 3:
        return continuous_euler(R, channels_order, reference)
    full = "".join(dict.fromkeys(channels_order + "ZXY"))[:3]
    ang = continuous_euler(R, full)
    out, seen = np.zeros((R.shape[0], len(channels_order))), set()
    for i, a in enumerate(channels_order):
        if a not in seen:
            out[:, i] = ang[:, full.index(a)]
            seen.add(a)
    return out


# ------------------------------------------------------------------------------ rotation copy
@dataclass
class RigCopy:
    """Rotation copy onto a rig, with what the distance method (phase 2) builds on.

    Attributes
    ----------
    motion : Motion
        The clip on the rig's skeleton (names, tree, OFFSETs, CHANNELS, End Sites), the source's
        frame count and frame time.
    joint_map : JointMap
        ``joint_map.source_index`` / ``rig_index``: the shared joints as index arrays (K,).
    G : ndarray, shape (3, 3)
        Source world -> rig world (the smallest turn of the source's up axis onto the rig's).
    align : ndarray, shape (J_rig, 3, 3)
        Rest alignment A_j of each rig joint.
    positions : ndarray, shape (F, J_rig, 3)
        World position of every rig joint.
    source_positions : ndarray, shape (F, J_src, 3), or None
        The source's joint positions the copy was made from (FK of ``source``), for a caller
        that needs them next: the target side's postures take them and set None (a run of
        rotation copy alone, which poses no postures, keeps them with the copy).
    leg_ratio : float
        Rig hip-to-ankle length / source's: the scale of the root trajectory.
    carrier : int or None
        Rig joint whose position channels carry the translation (None: the rig cannot move).
    kind : list of str, length J_rig
        ``'paired'``, ``'chain'`` (unpaired, between a paired joint and the one paired joint
        below it: where phase 2 interpolates along the chain) or ``'follow'`` (any other
        unpaired joint). Both unpaired kinds keep their parent's rotation here.
    chains : dict of int to (int, int, float)
        For each chain joint: the paired joint above it, the paired joint below it, and the
        fraction of the rest length between them at which it lies.
    source_up, rig_up : ndarray, shape (3,)

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> cmu = read_bvh("tests/data/cmu_02_01_walk.bvh")
    >>> rc = rig_copy(walk, cmu)
    >>> rc.motion.values.shape, rc.positions.shape, rc.align.shape, cmu.skeleton.names[rc.carrier]
    ((360, 96), (360, 31, 3), (31, 3, 3), 'Hips')
    """

    motion: Motion
    joint_map: JointMap
    G: np.ndarray
    align: np.ndarray
    positions: np.ndarray
    leg_ratio: float
    carrier: int | None
    kind: list[str]
    chains: dict[int, tuple[int, int, float]]
    source_up: np.ndarray
    rig_up: np.ndarray
    source_positions: np.ndarray | None = None

    @property
    def world_rotations(self) -> np.ndarray:
        """World rotation of every rig joint (F, J_rig, 3, 3), as the written channels give them:
        FK of :attr:`motion`, computed on each access (the copy holds no (F, J, 3, 3) array; a
        caller that reads it more than once keeps the array itself)."""
        return self.motion.world()[0]


def _first_paired_below(rv: _View, j: int, src_of: np.ndarray) -> list[int]:
    """Paired rig joints first reached down each branch below ``j``."""
    out, stack = [], list(rv.children[j])
    while stack:
        c = stack.pop()
        if src_of[c] >= 0:
            out.append(c)
        else:
            stack.extend(rv.children[c])
    return sorted(out)


def _targets(rv: _View, sv: _View, j: int, src_of: np.ndarray, spans: "_Spans") -> list[tuple]:
    """(rig, source) rest vectors of paired joint ``j``'s own bones, the same set whichever of
    the two skeletons is the rig (so a round trip gives the rotations back), with the paired rig
    joint t each bone ends at: (d_rig, d_src, t). Each vector is the piece of the bone its
    joint's own rotation turns (:func:`_first_piece`): where either skeleton has unpaired joints
    along the bone (a split spine bone), its first piece; where the source's joints along it
    move, the source's chord (:class:`_Spans`).

    A paired joint t below ``j`` whose source joint is below ``j``'s counts if no other paired
    joint lies between them in both trees (the 60-joint file's thumb hangs off HandIndex, an
    Unreal-like one's off the hand: both count the thumb). Paired joints at no distance from
    ``j`` in both skeletons (CMU's Hips -> LowerBack onto a CMU-like rig) have bones of their own,
    turned by their own rotation in both: they block what lies below them and are no bones of
    ``j`` (a swing of theirs at rest would tilt ``j``'s frame). At no distance on one side only
    (CMU's LowerBack paired with the 60-joint file's Spine) they are seen through: the next one
    gives the direction (the spine's).
    """
    k = int(src_of[j])
    eps_r, eps_s = 1e-9 * rv.scale, 1e-9 * sv.scale
    s_below = set(sv.sk.subtree(k)[1:])
    found = {}  # rig joint -> (d_rig, d_src, seen through)
    for t in rv.sk.subtree(j)[1:]:
        if src_of[t] < 0 or int(src_of[t]) not in s_below:
            continue
        d_r = rv.rest[t] - rv.rest[j]
        d_s = sv.rest[src_of[t]] - sv.rest[k]
        far_r, far_s = np.linalg.norm(d_r) > eps_r, np.linalg.norm(d_s) > eps_s
        found[t] = (d_r, d_s, far_r != far_s, far_r and far_s)
    out = []
    for t, (d_r, d_s, _, real) in found.items():
        if not real:
            continue
        r_path = set(rv.sk.path_to_root(t)[1:])
        s_path = set(sv.sk.path_to_root(int(src_of[t]))[1:])
        if not any(u in r_path and int(src_of[u]) in s_path and not through
                   for u, (_, _, through, _) in found.items() if u != t):
            out.append((_first_piece(rv, j, t, spans.base_r), spans.rest(k, int(src_of[t])), t))
    return out


def _first_piece(v: _View, top: int, bottom: int, through: frozenset = frozenset()) -> np.ndarray:
    """Rest vector from ``top`` to the first joint apart from it on the path down to ``bottom``
    (its descendant): the piece of the bone to ``bottom`` that ``top``'s own rotation turns (the
    whole bone where no joint lies between; joints at ``top``'s place are seen through, and so
    are those of ``through``: a finger's carpal links, :func:`_finger_bases`)."""
    path = v.sk.path_to_root(bottom)
    path = path[: path.index(top)][::-1]
    eps = 1e-9 * v.scale
    for r in path:
        d = v.rest[r] - v.rest[top]
        if r not in through and np.linalg.norm(d) > eps:
            return d
    return v.rest[bottom] - v.rest[top]


def _finger_bases(v: _View, body, paired: np.ndarray) -> frozenset:
    """A skeleton's finger joints that come before their finger's first paired joint, the
    finger's knuckle (``paired`` (J,) bool): the carpal links a joint map leaves out where the
    other skeleton has none (the 60-joint file's ``HandIndex``, ``HandRing``, ``HandPinky``).
    The hand's own rotation turns its knuckles through them: its bones to the knuckles are the
    whole way there on both skeletons (:func:`_first_piece`), at rest (:class:`_Spans`). A
    carpal's own turns are what the other skeleton cannot carry; followed per frame they would
    tilt the hand and its other fingers, and a round trip onto a rig without carpals and back
    would not bring the hand home. Fingers with no paired joint give none."""
    out = set()
    for arm in body.arms.values():
        for path in arm.fingers.values():
            first = next((i for i, j in enumerate(path) if paired[j]), None)
            if first:
                down = v.sk.path_to_root(path[first])
                out.update(down[1: down.index(arm.end)])
    return frozenset(j for j in out if not paired[j])


def _tip(v: _View, j: int) -> np.ndarray | None:
    """A leaf joint's own rest direction: to its End Site (None if it has none of any length, or
    is not a leaf)."""
    site = v.rest_sites.get(j)
    if v.children[j] or site is None or np.linalg.norm(site - v.rest[j]) <= 1e-9 * v.scale:
        return None
    return site - v.rest[j]


def _axis_rotations() -> list[np.ndarray]:
    """The 24 rotations that permute the coordinate axes with signs."""
    out = []
    for perm in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
        for signs in np.array(np.meshgrid([1, -1], [1, -1], [1, -1])).T.reshape(-1, 3):
            P = np.zeros((3, 3))
            P[np.arange(3), perm] = signs
            if np.linalg.det(P) > 0:
                out.append(P)
    return out


def _rest_facing(source: Motion, rig: Motion | Skeleton, sb, rb, G: np.ndarray, s_up: np.ndarray,
                 r_up: np.ndarray) -> np.ndarray:
    """The reference alignment of a paired joint with no paired joint above it and no bones of
    its own (CMU's Hips, all of whose children start where it is): the axis rotation that takes
    the rig's rest up axis onto G x the source's rest up axis (rest poses need not stand as the
    clips do: the 60-joint file) and, of those four, best aligns the two rest body frames
    (forward, left, up). Rigs differ in rest facing by quarter turns (+Z, -Z, -Y...); a crooked
    rest pose's tilt is ignored."""
    if len(sb.legs) != 2 or len(rb.legs) != 2 or sb.chest is None or rb.chest is None:
        return G.copy()
    src_sk = source.skeleton
    rig_sk = rig.skeleton if isinstance(rig, Motion) else rig
    rest_s = _rest_axis(src_sk.with_offsets(source.realised_offsets()), s_up)
    rest_r = _rest_axis(rig_sk.with_offsets(_View.of(rig).offsets), r_up)
    want = G @ sb.frame @ rb.frame.T
    fits = [P for P in _axis_rotations() if np.allclose(P @ rest_r, G @ rest_s, atol=1e-6)]
    return max(fits, key=lambda P: np.trace(want.T @ P)) if fits else G.copy()


def _alignments(rv: _View, sv: _View, src_of: np.ndarray, G: np.ndarray, kind: list[str],
                facing: np.ndarray, chains: dict[int, tuple[int, int, float]], spans: "_Spans") -> np.ndarray:
    """Rest alignment A_j of every rig joint, shape (J_rig, 3, 3) (see the module's notes);
    ``facing`` is the reference of the first paired joints (:func:`_rest_facing`), ``chains``
    each chain joint's paired joints above and below (:func:`_kinds`), ``spans`` the source's
    bones between paired joints."""
    n = rv.sk.n_joints
    A = np.empty((n, 3, 3))
    below_pair = np.zeros(n, dtype=bool)  # a paired joint above
    x: dict[int, np.ndarray] = {}  # chain joints: where each is from its paired joint above, aligned
    for j in range(n):
        p = int(rv.sk.parents[j])
        below_pair[j] = p >= 0 and (below_pair[p] or kind[p] == "paired")
        if kind[j] == "chain":
            x[j] = x.get(p, 0.0) + A[p] @ (rv.rest[j] - rv.rest[p])
            A[j] = _chain_alignment(rv, sv, src_of, G, j, *chains[j][:2], A[p], x[j], spans)
            continue
        if kind[j] != "paired":
            A[j] = A[p] if p >= 0 else np.eye(3)
            continue
        ref = A[p] if below_pair[j] else facing
        A[j] = _fit(*_bones(rv, sv, j, src_of, G, ref, spans), ref)
    return A


#: a source chord whose direction in its joint's frame stays this close to its mean on every frame
#: (a unit vector's components) comes from joints held rigid between (a rig copy's own split bone)
RIGID = 1e-7


class _Spans:
    """The source's bones between paired joints (k to kd, its descendant), as the alignments take
    them: where unpaired source joints lie along the bone and move (one apart from k, and the
    chord from k to kd turns in k's frame over the clip by more than :data:`RIGID`: CMU's Spine
    under a rig's single LowerBack -> chest bone), the chord, at rest and per frame
    (:func:`_frame_alignments`); else the first piece at rest (:func:`_first_piece`): a bone,
    joints between that a rig copy of ours wrote rigid (the inverse of what wrote them: round
    trips come home), one seen through a paired joint, and joints at k's own place (CMU's
    LHipJoint and LowerBack at its Hips: a second rotation of k's, as a rig joint at its
    parent's place takes the parent's alignment). Following those per frame made the pelvis a
    fit of CMU's hip joints' own turns, which left the distance method's contact error 0.0053
    where it was 0.0022 (CMU 02_01 onto Bandai; 38 of 54 walks within the bar, from 40).

    ``w_src`` joint-major (J_s, F, 3, 3), ``p_src`` (F, J_s, 3): the source's motion."""

    def __init__(self, sv: _View, src_of: np.ndarray, G: np.ndarray, w_src: np.ndarray, p_src: np.ndarray,
                 base_s: frozenset = frozenset(), base_r: frozenset = frozenset()):
        self.sv, self.G, self.w, self.p = sv, G, w_src, p_src
        self.base_s, self.base_r = base_s, base_r  # the fingers' carpal links (:func:`_finger_bases`)
        self.paired = set(int(k) for k in src_of[src_of >= 0])
        self._moving: dict[tuple[int, int], bool] = {}

    def chord(self, k: int, kd: int) -> np.ndarray:
        """(F, 3): the source's k -> kd in k's rest frame on every frame, turned by G."""
        return np.einsum("fji,fj->fi", self.w[k], self.p[:, kd] - self.p[:, k]) @ self.G.T

    def moving(self, k: int, kd: int) -> bool:
        key = (k, kd)
        if key not in self._moving:
            path = self.sv.sk.path_to_root(kd)
            between = path[1: path.index(k)] if k in path else []
            apart = any(np.linalg.norm(self.sv.rest[r] - self.sv.rest[k]) > 1e-9 * self.sv.scale
                        for r in between if r not in self.base_s)
            ok = apart and not any(r in self.paired for r in between) and self.p.shape[0] > 1
            if ok:
                d = self.chord(k, kd)
                u = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-300)
                ok = bool(np.abs(u - u.mean(axis=0)).max() > RIGID)
            self._moving[key] = ok
        return self._moving[key]

    def rest(self, k: int, kd: int) -> np.ndarray:
        """The source's rest vector (3,) of the bone k -> kd (not turned by G)."""
        if self.moving(k, kd):
            return self.sv.rest[kd] - self.sv.rest[k]
        return _first_piece(self.sv, k, kd, self.base_s)


def _frame_alignments(rv: _View, sv: _View, src_of: np.ndarray, G: np.ndarray, kind: list[str],
                      chains: dict[int, tuple[int, int, float]], A: np.ndarray, facing: np.ndarray,
                      spans: _Spans) -> dict[int, np.ndarray]:
    """Alignments per frame, (F, 3, 3), of the rig joints with a bone over source joints that
    move (:class:`_Spans`), and of the chain joints below them: the fit of :func:`_alignments`
    onto where each bone of the source goes in its joint's frame on that frame (the source's
    chord to the next paired joint, through the joints between), so the rig's bone points where
    the source's chain ends. Every other joint keeps its rest alignment."""
    n = rv.sk.n_joints
    out: dict[int, np.ndarray] = {}
    F = spans.p.shape[0]
    if F == 0:
        return out
    below_pair = np.zeros(n, dtype=bool)
    x: dict[int, np.ndarray] = {}
    for j in range(n):
        p = int(rv.sk.parents[j])
        below_pair[j] = p >= 0 and (below_pair[p] or kind[p] == "paired")
        if kind[j] == "paired":
            ref = A[p] if below_pair[j] else facing
            d_r, d_s, ends = _bones(rv, sv, j, src_of, G, ref, spans)
            k = int(src_of[j])
            moving = [i for i, t in enumerate(ends) if t >= 0 and spans.moving(k, int(src_of[t]))]
            if moving:
                d_f = np.broadcast_to(d_s, (F,) + d_s.shape).copy()
                for i in moving:
                    d_f[:, i] = spans.chord(k, int(src_of[ends[i]]))
                out[j] = _fit(d_r, d_f, ends, ref, rest_s=d_s)
        elif kind[j] == "chain":
            up, down, _ = chains[j]
            k, kd = int(src_of[up]), int(src_of[down])
            if kd not in sv.sk.subtree(k)[1:]:
                continue
            ref = out.get(p, A[p])
            x[j] = x.get(p, 0.0) + np.einsum("...ij,j->...i", ref, rv.rest[j] - rv.rest[p])
            if p in out or spans.moving(k, kd):
                out[j] = _chain_alignment(rv, sv, src_of, G, j, up, down, ref, x[j], spans,
                                          spans.chord(k, kd) if spans.moving(k, kd) else None)
    return out


def _bones(rv: _View, sv: _View, j: int, src_of: np.ndarray, G: np.ndarray, ref: np.ndarray, spans: "_Spans"):
    """Paired rig joint ``j``'s own bones (:func:`_targets`, else its leaf's: :func:`_leaf`): rig
    rest vectors (K, 3), the source's turned by G (K, 3), and the paired rig joints they end at
    (K,) (-1: an End Site). ``ref``: the alignment before ``j``'s (its parent's)."""
    pairs = _targets(rv, sv, j, src_of, spans)
    if not pairs:
        pairs = _leaf(rv, sv, j, int(src_of[j]), G, ref)
    if not pairs:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    return (np.array([d for d, _, _ in pairs]), np.array([s for _, s, _ in pairs]) @ G.T,
            np.array([t for _, _, t in pairs], dtype=np.int64))


def _leaf(rv: _View, sv: _View, j: int, k: int, G: np.ndarray, ref: np.ndarray) -> list:
    """The bone of a paired joint with no paired joint below, [(d_rig, d_src, -1)] or []: where
    both are leaves, their End Sites; where one is a leaf and the other has joints below (a
    source hand with fingers onto a rig's hand that ends in an End Site, a source foot with toes
    onto a rig whose ankle ends in one), the leaf's End Site and, of the other's points below
    (joints and End Sites apart from it), the one nearest in direction once the parent's
    alignment ``ref`` has turned the rig's: the End Site stands for that point. The same pick
    whichever skeleton is the rig (so a round trip gives the rotation back)."""
    t_r, t_s = _tip(rv, j), _tip(sv, k)
    if t_r is not None and t_s is not None:
        return [(t_r, t_s, -1)]
    if t_r is not None and sv.children[k]:
        pts = _points_below(sv, k)
        if len(pts):
            u = ref @ t_r
            cos = (pts @ G.T) @ u / np.linalg.norm(pts, axis=1)
            return [(t_r, pts[int(np.argmax(cos))], -1)]
    if t_s is not None and rv.children[j]:
        pts = _points_below(rv, j)
        if len(pts):
            u = G @ t_s
            cos = (pts @ ref.T) @ u / np.linalg.norm(pts, axis=1)
            return [(pts[int(np.argmax(cos))], t_s, -1)]
    return []


def _points_below(v: _View, j: int) -> np.ndarray:
    """Rest vectors (P, 3) from joint ``j`` to every joint and End Site below it that is apart
    from it."""
    below = v.sk.subtree(j)[1:]
    pts = [v.rest[t] for t in below] + [v.rest_sites[t] for t in below + [j] if t in v.rest_sites]
    d = np.array(pts).reshape(-1, 3) - v.rest[j]
    return d[np.linalg.norm(d, axis=1) > 1e-9 * v.scale]


def _fit(d_r: np.ndarray, d_s: np.ndarray, ends: np.ndarray, ref: np.ndarray, rest_s: np.ndarray | None = None):
    """The alignment taking rig vectors ``d_r`` (K, 3) onto source vectors ``d_s`` ((K, 3), or
    (F, K, 3): one set per frame), after ``ref`` ((3, 3), or (F, 3, 3)): a Wahba fit where
    neither side's directions are collinear (at rest: ``rest_s``, default ``d_s``), else the
    smallest turn of their mean after ``ref``; ``ref`` where there are none. Shape (3, 3) or
    (F, 3, 3)."""
    if not len(d_r):
        return ref
    rest_s = d_s if rest_s is None else rest_s
    u_r = d_r / np.linalg.norm(d_r, axis=-1, keepdims=True)
    u_s = d_s / np.linalg.norm(d_s, axis=-1, keepdims=True)
    w = np.sqrt(np.linalg.norm(d_r, axis=1) * np.linalg.norm(rest_s, axis=-1))
    w = w / w.max()
    rest_u = rest_s / np.linalg.norm(rest_s, axis=-1, keepdims=True)
    spread = min(np.linalg.svd(u, compute_uv=False)[1] if len(d_r) >= 2 else 0.0 for u in (u_r, rest_u))
    if spread > 1e-6:  # neither side collinear: the fit is unique (no prior needed)
        return wahba_rotation(u_r, u_s, w, prior=0.0)
    # one direction (or collinear ones on either side: pymo's chest has its head and both
    # collars straight up): the smallest turn of their mean after the parent's
    a, b = w @ u_r, np.einsum("k,...ki->...i", w, u_s)
    if min(np.linalg.norm(a), np.linalg.norm(w @ rest_u)) < 1e-6 * w.sum():
        i = int(np.argmax(w))
        a, b = u_r[i], u_s[..., i, :]
    return minimal_rotation(ref @ a, b) @ ref


def _chain_alignment(rv: _View, sv: _View, src_of: np.ndarray, G: np.ndarray, j: int, up: int, down: int,
                     ref: np.ndarray, x: np.ndarray, spans: "_Spans", u: np.ndarray | None = None) -> np.ndarray:
    """Alignment of chain joint ``j`` (unpaired, between paired ``up`` and ``down``), after its
    parent's (``ref``, (3, 3) or per frame (F, 3, 3)): its own piece of the rig's bone turned
    onto the direction ``u`` the source's bone leaves ``up``'s source joint in (default: at rest,
    :meth:`_Spans.rest`; (F, 3) per frame), by the smallest turn, so every piece of a source
    bone the rig splits lies along it. The last piece (ending at ``down``) is aimed so ``down``
    lies on that line from ``up`` (``x``: where ``j`` is from ``up``, aligned): where ``up``
    could not lay its first piece along the source's (a pelvis fitted to several bones), the
    rig's chord still follows the source's. ``ref`` where either has no length, and for a joint
    at its parent's place (CMU's LHipJoint at Hips): its piece is its parent's, which the parent
    aligned with its other bones."""
    k, kd = int(src_of[up]), int(src_of[down])
    p = int(rv.sk.parents[j])
    if kd not in sv.sk.subtree(k)[1:] or np.linalg.norm(rv.rest[j] - rv.rest[p]) <= 1e-9 * rv.scale:
        return ref
    d_s = G @ spans.rest(k, kd) if u is None else u
    d_r = _first_piece(rv, j, down)
    if np.linalg.norm(d_r) / rv.scale <= 1e-9 or np.min(np.linalg.norm(d_s, axis=-1)) / sv.scale <= 1e-9:
        return ref
    d_s = d_s / np.linalg.norm(d_s, axis=-1, keepdims=True)
    if np.allclose(rv.rest[j] + d_r, rv.rest[down], rtol=0, atol=1e-9 * rv.scale):  # the last piece: aimed
        along = np.sum(x * d_s, axis=-1, keepdims=True)
        off = x - along * d_s
        reach = np.sqrt(np.maximum(np.sum(d_r * d_r) - np.sum(off * off, axis=-1, keepdims=True), 0.0))
        d_s = (along + reach) * d_s - x
        n = np.linalg.norm(d_s, axis=-1, keepdims=True)
        if np.min(n) <= 1e-9 * rv.scale:
            return ref
    return minimal_rotation(np.einsum("...ij,j->...i", ref, d_r), d_s) @ ref


def _kinds(rv: _View, src_of: np.ndarray) -> tuple[list[str], list[int], list[int], np.ndarray]:
    """Per rig joint: 'paired', 'chain' (unpaired, between a paired ancestor a and the single
    paired joint b below it) or 'follow'; with a, b and the fraction of the a-to-b length at
    which the joint lies (chain joints only)."""
    sk = rv.sk
    n = sk.n_joints
    kind, anchor, below, frac = ["follow"] * n, [-1] * n, [-1] * n, np.zeros(n)
    for j in range(n):
        if src_of[j] >= 0:
            kind[j] = "paired"
            continue
        up = next((a for a in sk.path_to_root(j)[1:] if src_of[a] >= 0), None)
        down = _first_paired_below(rv, j, src_of)
        if up is None or len(down) != 1:
            continue
        path = sk.path_to_root(down[0])
        path = path[: path.index(up) + 1][::-1]
        arc = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(rv.rest[path], axis=0), axis=1))))
        i = path.index(j)
        kind[j], anchor[j], below[j] = "chain", up, down[0]
        frac[j] = arc[i] / arc[-1] if arc[-1] > 1e-9 * rv.scale else i / (len(path) - 1)
    return kind, anchor, below, frac


def _leg_length(v: _View, body) -> float | None:
    """Mean hip-to-ankle length along the legs (None without two legs)."""
    if len(body.legs) != 2:
        return None
    total = []
    for leg in body.legs.values():
        path = v.sk.path_to_root(leg.end)
        path = path[: path.index(leg.root)]
        total.append(float(v.lengths[path].sum()))
    return float(np.mean(total))


def _mapped_length(v: _View, joints: np.ndarray) -> float:
    """Sum of the rest distances from each of ``joints`` to its nearest ancestor among them."""
    inside = set(int(j) for j in joints)
    total = 0.0
    for j in joints:
        up = next((a for a in v.sk.path_to_root(int(j))[1:] if a in inside), None)
        if up is not None:
            total += float(np.linalg.norm(v.rest[j] - v.rest[up]))
    return total


def _carrier(sk: Skeleton, pelvis: int) -> int | None:
    """The deepest joint with position channels on the root-to-pelvis path."""
    return next((j for j in sk.path_to_root(pelvis) if sk.has_position_channels(j)), None)


def _times(R: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``R @ M`` for a C-contiguous stack R (F, 3, 3) and one matrix M (3, 3), as (3n, 3) x (3, 3)
    products of 2048 frames at a time (M made contiguous: numpy's product with a transposed 3x3
    view runs about 100x slower than through BLAS; in blocks, each product stays below the size
    OpenBLAS spreads over threads, which made it 5-7x slower here: the same values)."""
    M = np.ascontiguousarray(M)
    out = np.empty(R.shape)
    for a in range(0, R.shape[0], 2048):
        out[a:a + 2048] = (R[a:a + 2048].reshape(-1, 3) @ M).reshape(-1, 3, 3)
    return out


def _write_rotations(w_src: np.ndarray, G: np.ndarray, A: np.ndarray, rig_sk: Skeleton, source: Motion,
                     src_of: np.ndarray, values: np.ndarray, paired: np.ndarray | None = None,
                     per_frame: dict[int, np.ndarray] | None = None, n_jobs: int = 1) -> np.ndarray:
    """Write each rig joint's local rotation into its rotation channels of ``values`` (F, C_rig)
    and return the world rotations the written angles give, joint-major (J_rig, F, 3, 3).

    ``w_src`` are the source's world rotations, joint-major (J_src, F, 3, 3); ``src_of`` the source
    joint each rig joint turns with (-1: none), ``paired`` (J_rig,) bool the rig joints that are
    that joint's pair (default: all that turn with one; a chain joint turns with its paired
    ancestor's). A joint that turns with source joint k has the world rotation Q_k A_j with
    Q_k = G W_src(k) G^T (its turn from the aligned rest); any other joint, its parent's wanted
    one (local identity relative to the alignment). ``per_frame``: joints whose alignment
    changes from frame to frame, (F, 3, 3) each (:func:`_frame_alignments`). A joint with
    fewer than three rotation channels holds what it can, and its children are written relative
    to what it holds. With ``n_jobs`` > 1, the angles of joints with three rotation axes (which
    nothing after them reads) are taken in ``n_jobs`` - 1 threads beside the loop (compiled
    kernels, which release the GIL): the same values.
    """
    n, F = rig_sk.n_joints, w_src.shape[1]
    pool = None
    if n_jobs > 1 and F >= 512:
        from concurrent.futures import ThreadPoolExecutor

        pool = ThreadPoolExecutor(n_jobs - 1)
    try:
        world = _rotations_into(w_src, G, A, rig_sk, source, src_of, values, paired, per_frame, pool)
    finally:
        if pool is not None:
            pool.shutdown()
    return world


def _rotations_into(w_src, G, A, rig_sk, source, src_of, values, paired, per_frame, pool) -> np.ndarray:
    """:func:`_write_rotations`' loop, the angles of three-axis joints taken in ``pool`` when given."""
    n, F = rig_sk.n_joints, w_src.shape[1]
    pending = []
    world = np.empty((n, F, 3, 3))
    wanted: dict[int, np.ndarray] = {}  # wanted world rotations that the channels could not hold
    first = source.values[0] if F else None
    identity = np.allclose(G, np.eye(3), rtol=0, atol=1e-15)
    for j in range(n):
        p = int(rig_sk.parents[j])
        k = int(src_of[j])
        if k >= 0:  # G W G^T A = ((G (W G^T))) A, each a product with one matrix
            q = w_src[k] if identity else np.ascontiguousarray(
                np.swapaxes(_times(np.ascontiguousarray(np.swapaxes(_times(w_src[k], G.T), -1, -2)), G.T), -1, -2))
            want = _times(q, A[j]) if j not in (per_frame or {}) else _matmul(q, per_frame[j])
        elif p >= 0:
            want = wanted.get(p, world[p])
        else:
            want = np.broadcast_to(A[j], (F, 3, 3)).copy()
        order = rig_sk.rotation_order(j)
        if not order:
            world[j] = np.eye(3) if p < 0 else world[p]
            wanted[j] = want
            continue
        local = want if p < 0 else _matmul(world[p], want, transpose_a=True)
        own = k >= 0 and (paired is None or paired[j])
        near = (first[source.skeleton.rotation_columns(k)]
                if first is not None and own and source.skeleton.rotation_order(k) == order else None)
        if pool is not None and len(order) == 3 and len(set(order)) == 3:
            pending.append((pool.submit(_channel_angles, local, order, near), rig_sk.rotation_columns(j)))
            world[j] = want
            continue
        ang = _channel_angles(local, order, near)
        values[:, rig_sk.rotation_columns(j)] = ang
        if len(order) == 3 and len(set(order)) == 3:
            world[j] = want
        else:
            written = euler_to_matrix(ang, order)
            world[j] = written if p < 0 else _matmul(world[p], written)
            wanted[j] = want
    for angles, cols in pending:
        values[:, cols] = angles.result()
    return world


def _leg_ratio(sv: _View, sb, rv: _View, rb, jm: JointMap) -> float:
    """Rig hip-to-ankle length / source's; without two legs on both, the ratio of the lengths
    between paired joints."""
    s_len, r_len = _leg_length(sv, sb), _leg_length(rv, rb)
    if s_len and r_len:
        return r_len / s_len
    s_m, r_m = _mapped_length(sv, jm.source_index), _mapped_length(rv, jm.rig_index)
    return r_m / s_m if s_m > 0 else 1.0


def _place(values: np.ndarray, world: np.ndarray, rig_sk: Skeleton, offsets: np.ndarray, carrier: int | None,
           rig_pelvis: int, goal: np.ndarray) -> np.ndarray:
    """Put the rig's pelvis at ``goal`` (F, 3) through the carrier's position channels, every other
    position channel restating ``offsets``; ``world`` joint-major (J_rig, F, 3, 3). Returns the
    joints' positions (F, J_rig, 3)."""
    n, F = world.shape[:2]
    trans = np.broadcast_to(offsets, (F, n, 3)).copy()
    pos = _fk_positions(rig_sk.parents, world, offsets)
    if carrier is not None and F:
        cp = int(rig_sk.parents[carrier])
        frame = world[cp] if cp >= 0 else np.broadcast_to(np.eye(3), (F, 3, 3))
        shift = np.einsum("fji,fj->fi", frame, goal - pos[:, rig_pelvis])  # in the carrier's parent frame
        cols = rig_sk.channel_columns(carrier)
        shift[:, [name not in cols for name in POSITION_CHANNELS]] = 0.0  # a missing component stays
        trans[:, carrier] += shift
        pos[:, rig_sk.subtree(carrier)] += np.einsum("fij,fj->fi", frame, shift)[:, None]
    for j in range(n):
        cols = rig_sk.channel_columns(j)
        for axis, name in enumerate(POSITION_CHANNELS):
            if name in cols:
                values[:, cols[name]] = trans[:, j, axis]
    return pos


def rig_copy(source: Motion, rig: Motion | Skeleton, joint_map: JointMap | None = None, *,
                  source_up: str | None = None, rig_up: str | None = None,
                  user_map: dict | str | None = None, n_jobs: int = 1) -> RigCopy:
    """Copy the source's rotations onto another character's rig, rest poses aligned.

    Parameters
    ----------
    source : Motion
        The clip.
    rig : Motion or Skeleton
        The character: its hierarchy and rest pose are used, its motion (if any) only for its
        up axis, its offsets as the motion realises them.
    joint_map : JointMap, optional
        Default: :func:`mapping.find_map` (with ``user_map``).
    source_up, rig_up : str, optional
        Override the up axes ('y', 'z', '-y'...).
    user_map : dict or str, optional
        A user's map, when ``joint_map`` is not given.
    n_jobs : int
        Threads for the source's forward kinematics and the rig's Euler angles (compiled kernels
        over frames, and joints): the same copy with any count.

    Returns
    -------
    RigCopy

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> cmu = read_bvh("tests/data/cmu_02_01_walk.bvh")
    >>> rc = rig_copy(walk, cmu)
    >>> rc.motion.skeleton is cmu.skeleton, bool(abs(rc.G - np.eye(3)).max() == 0)  # both Y-up
    (True, True)
    """
    rig_sk = rig.skeleton if isinstance(rig, Motion) else rig
    sv, rv = _View.of(source), _View.of(rig)
    sb, rb = find_body(source), find_body(rig, rig_up)
    jm = joint_map if joint_map is not None else find_map(source, rig, user_map, rig_up=rig_up)
    src_of = jm.rig_to_source()
    s_up = up_axis(source, source_up, sb)
    r_up = up_axis(rig, rig_up, rb, prior=s_up)
    G = minimal_rotation(s_up, r_up)
    kind, anchor, below, frac = _kinds(rv, src_of)
    chains = {j: (anchor[j], below[j], float(frac[j])) for j in range(rig_sk.n_joints) if kind[j] == "chain"}
    w_src, p_src = source.world_by_joint(n_jobs)  # joint-major: each joint's frames contiguous
    spans = _Spans(sv, src_of, G, w_src, p_src, _finger_bases(sv, sb, np.isin(np.arange(sv.sk.n_joints), jm.source_index)),
                   _finger_bases(rv, rb, src_of >= 0))
    facing = _rest_facing(source, rig, sb, rb, G, s_up, r_up)
    A = _alignments(rv, sv, src_of, G, kind, facing, chains, spans)

    values = np.zeros((source.n_frames, rig_sk.n_channels))
    turns_with = src_of.copy()  # the source joint each rig joint turns with: its pair, a chain joint its anchor's
    for j, (up, _, _) in chains.items():
        turns_with[j] = src_of[up]
    per_frame = _frame_alignments(rv, sv, src_of, G, kind, chains, A, facing, spans)
    world = _write_rotations(w_src, G, A, rig_sk, source, turns_with, values, src_of >= 0, per_frame, n_jobs)
    del w_src, spans

    ratio = _leg_ratio(sv, sb, rv, rb, jm)
    s_pelvis = sb.pelvis if sb.pelvis is not None else 0
    paired_pelvis = np.flatnonzero(src_of == s_pelvis)
    r_pelvis = int(paired_pelvis[0]) if paired_pelvis.size else (rb.pelvis or 0)
    carrier = _carrier(rig_sk, r_pelvis)
    pos = _place(values, world, rig_sk, rv.offsets, carrier, r_pelvis, ratio * (p_src[:, s_pelvis] @ G.T))
    motion = Motion(rig_sk, values, source.frame_time)
    return RigCopy(motion, jm, G, A, pos, float(ratio), carrier, kind, chains, s_up, r_up, p_src)


def _fk_positions(parents: np.ndarray, world: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Joint positions from joint-major world rotations (J, F, 3, 3) and local translations that
    are the same on every frame (J, 3), shape (F, J, 3)."""
    n, F = world.shape[:2]
    pos = np.empty((F, n, 3))
    for j, p in enumerate(parents):
        pos[:, j] = offsets[j] if p < 0 else pos[:, p] + world[p] @ offsets[j]
    return pos

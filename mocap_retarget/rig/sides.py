"""The target's side of the pipeline: the source's own skeleton rescaled, or another character's rig.

The pipeline (:mod:`.pipeline`) is the same list of stages for both; what differs between them is
handed to it by a target side, which provides those stages:

=====================  ====================================  ==================================
stage                  :class:`SameSkeleton`                 :class:`OtherRig`
=====================  ====================================  ==================================
rotation copy (3)      the source's channels on the target   :func:`~.rig.rig_copy` through the
                       (:func:`~.reference.copy_motion`)     joint map, rest poses aligned
distance problem (2)   every joint (:func:`~.problem.        the joints the two share
                       distance_problem`)                    (:func:`~.distances.build_mapped_problem`;
                                                             the solve's also the source's fingers
                                                             a rescaled copy of it lacks)
reference postures     FK of source and copy together        FK of the source; the copy's own
feet (4)               the source's feet                     the rig's feet of the same legs
placement (6)          points to joints                      shared joints solved, the rig's
                                                             own joints placed by the fit
refine (10)            none                                  the upper body re-solved on the
                                                             rig's own rotations
                                                             (:func:`~.refine.refine_on_bones`)
=====================  ====================================  ==================================

Both give the fit, feet and channel stages the same things: rotation copy's clip on the target
skeleton (:attr:`copy`) and the target skeleton's analysis (:attr:`info`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .parts import foot_joints, leg_length, toe_joints
from ..core.motion import Motion
from ..core.skeleton import Skeleton
from ..method import distances
from .analysis import SourceAnalysis, analyse, bone_lengths, leg_ratio
from ..method.contacts import FootContacts, foot_contacts
from ..method.feet import cleanup_strength, lock_strength
from .joint_map import JointMap, find_map
from ..method.problem import distance_problem
from .reference import Postures, copy_motion, reference_postures
from .body import _View
from ..method.refine import refine_on_bones
from .alignment import _kinds, rig_copy

__all__ = ["RigTarget", "SameSkeleton", "OtherRig", "target_side"]


@dataclass
class RigTarget:
    """Another character's skeleton as a target (:func:`~.target.make_target` with a ``target``
    whose joints or tree differ from the source's).

    Attributes
    ----------
    rig : Motion
        The rig's file: its hierarchy and rest pose are used, its frames (if any) only to tell its
        up axis.
    joint_map : JointMap
        Source joint -> rig joint (:func:`~.mapping.find_map`, a user's map applied).
    up : str or None
        The rig's up axis ('y', 'z', '-y'...) when given; else found from the rig.
    """

    rig: Motion
    joint_map: JointMap
    up: str | None = None

    @property
    def skeleton(self) -> Skeleton:
        return self.rig.skeleton

    @classmethod
    def of(cls, motion: Motion, rig: Motion | Skeleton, joint_map: JointMap | dict | str | None = None,
           up: str | None = None) -> RigTarget:
        """``rig`` (a file, or a skeleton alone: a rig without frames) as the target of ``motion``,
        with ``joint_map`` if it is a :class:`~.mapping.JointMap`, else the automatic map with the
        user's map (its JSON object or file) applied (:func:`~.mapping.find_map`)."""
        if not isinstance(rig, Motion):
            rig = Motion(rig, np.zeros((0, rig.n_channels)), motion.frame_time)
        jm = joint_map if isinstance(joint_map, JointMap) else find_map(motion, rig, joint_map, rig_up=up)
        return cls(rig, jm, up)


class SameSkeleton:
    """A target with the source's joints and tree, other bone lengths (:func:`~.target.make_target`).

    Attributes
    ----------
    skeleton : Skeleton
    copy : Motion
        Rotation copy on ``skeleton``: the source's rotation channels, moving links scaled.
    info : SourceAnalysis
        The source's (the target has its bones, moving links and body parts).
    ratio : float
        Target / source leg length.
    G : ndarray, shape (3, 3)
        Source world -> target world: the identity.
    """

    kind = "same"

    def __init__(self, motion: Motion, info: SourceAnalysis, target: Skeleton):
        self.skeleton = target
        self.info = self.source_info = info
        self.ratio = leg_ratio(motion, info, target)
        self.copy = copy_motion(motion, info, target, self.ratio)
        self.G = np.eye(3)

    def problem(self) -> distances.DistanceProblem:
        return distance_problem(self.info, self.skeleton)

    def postures(self, motion: Motion, n_jobs: int = 1) -> Postures:
        return reference_postures(motion, self.info, self.skeleton, self.ratio, n_jobs=n_jobs)

    def solve_problem(self) -> distances.DistanceProblem:
        """The problem the solve poses: :meth:`problem`'s (every joint is the target's)."""
        return self.problem()

    def solve_postures(self, postures: Postures) -> Postures:
        return postures

    def refine(self, out: Motion, motion: Motion, problem, options) -> Motion:
        """The clip as written: the solve's bones are nearly the target's (no re-solve)."""
        return out

    def lock_strength(self, problem, n_frames: int, *, foot_lock: bool, foot_strength: float) -> float:
        return lock_strength(self.info, self.skeleton, n_frames, foot_lock=foot_lock, foot_strength=foot_strength)

    def feet(self, planted: FootContacts, motion: Motion, source_positions: np.ndarray) -> FootContacts:
        return planted

    def joints(self, points: np.ndarray, problem: distances.DistanceProblem) -> np.ndarray:
        """Placed point positions (F, n, 3) -> target joint positions (F, J, 3)."""
        return problem.points.to_joints(points)

    #: joints the fit points bones at (None: every joint)
    fit_targets = None

    def leg_pairs(self) -> list[tuple[int, int]]:
        """(source leg, target leg) indices of the legs the two share."""
        return [(k, k) for k in range(len(self.info.parts.leg_chains))]

    def foot_joint_map(self, source_feet: list[list[int]]) -> dict[int, int]:
        """Target joint of each source foot joint."""
        return {j: j for foot in source_feet for j in foot}

    def toe_sources(self, source_feet: list[list[int]]) -> list[int]:
        """For each shared leg, the source joint the target's toe is compared with: the source's toe."""
        return [int(f[-1]) for f in source_feet]


class OtherRig:
    """Another character's rig: other joint names, counts, tree, rest pose or up axis.

    Attributes
    ----------
    skeleton : Skeleton
        The rig's, exactly (names, tree, OFFSETs, CHANNELS, End Sites).
    copy : Motion
        :func:`~.rig.rig_copy`'s clip on the rig (the rest-aligned rotation copy).
    rig_copy : RigCopy
        With the joint map, G, the alignments and the copy's positions (F, J_rig, 3).
    info : SourceAnalysis
        The rig's bones, moving links (the joint carrying the translation) and body parts, from
        the copy's motion, on the rig's up axis.
    ratio : float
        Rig / source leg length (hip to ankle).
    G : ndarray, shape (3, 3)
        Source world -> rig world.
    """

    kind = "rig"

    def __init__(self, motion: Motion, info: SourceAnalysis, target: RigTarget):
        rc = rig_copy(motion, target.rig, target.joint_map, source_up=_axis_name(info.parts.up), rig_up=target.up)
        self.rig_copy = rc
        self.source_parents = motion.skeleton.parents
        self.skeleton = target.skeleton
        self.joint_map = target.joint_map
        self.copy = rc.motion
        self.ratio = rc.leg_ratio
        self.G = rc.G
        self.source_info = info
        self.info = analyse(rc.motion, up=_axis_name(rc.rig_up))
        s, t = info, self.info
        idx = _sample(motion.n_frames)  # frames whose poses tell each pair's ratio
        src_parents, src_bones = np.where(s.bones, self.source_parents, -1), bone_lengths(s, s.offsets)
        rig_parents, rig_bones = np.where(t.bones, self.skeleton.parents, -1), bone_lengths(t, self.skeleton.offsets)
        src_poses = Motion(motion.skeleton, motion.values[idx], motion.frame_time).positions()
        self._problem = distances.build_mapped_problem(
            src_parents, src_bones, rig_parents, rig_bones, self.joint_map.source_index, self.joint_map.rig_index,
            tgt_offsets=self.skeleton.offsets, src_poses=src_poses, tgt_poses=rc.positions[idx])
        # a rig that is the source's skeleton re-expressed and rescaled (renamed, rest swung, split
        # bones, body parts scaled: :func:`~.distances.build_mapped_problem` kept the path ratios)
        # poses the same-tree problem: the source's joints it lacks below a shared one (fingers)
        # are points of the solve too. Not on other rigs: there they made the distance error over
        # the joints the two share worse on 12 of the 13 quality rows they changed (CMU 12 onto
        # PyMO: 0.93x of rotation copy's became 1.01x), since the rig's hand is no scaled source hand
        self._leaves = None
        if self._problem.rescaled:
            self._leaves = _SourceLeaves.of(src_parents, src_bones, s.offsets, self.joint_map, self._problem,
                                            self.G, self.skeleton.n_joints)
        self._solve_problem = self._problem
        if self._leaves is not None:
            lv = self._leaves
            self._solve_problem = distances.build_mapped_problem(
                src_parents, src_bones, np.concatenate([rig_parents, lv.parents]),
                np.concatenate([rig_bones, lv.bones]),
                np.concatenate([self.joint_map.source_index, lv.joints]),
                np.concatenate([self.joint_map.rig_index, self.skeleton.n_joints + np.arange(lv.joints.size)]),
                tgt_offsets=np.concatenate([self.skeleton.offsets, lv.offsets]), src_poses=src_poses,
                tgt_poses=lv.extend(rc.positions[idx], src_poses))
            lv.unfix(self._solve_problem, self.skeleton.n_joints)
        # the rig's joints outside the problem (its own, and pairs the source cannot place): a
        # chain joint between two solved ones takes their corrections in proportion; any other
        # keeps its parent's correction and is no target of the fit (its rotation stays the
        # copy's: eyes, twist leaves, a floor root)
        solved = np.full(self.skeleton.n_joints, -1, dtype=np.int64)
        solved[self._problem.target_joints] = self._problem.source_joints
        self._kinds, above, below, frac = _kinds(_View.of(target.rig), solved)
        self._chains = {j: (above[j], below[j], float(frac[j])) for j, k in enumerate(self._kinds) if k == "chain"}
        self.fit_targets = np.array([k != "follow" for k in self._kinds])

    def problem(self) -> distances.DistanceProblem:
        """On the pairs of the joint map the source can place (:func:`~.distances.build_mapped_problem`)."""
        return self._problem

    def postures(self, motion: Motion, n_jobs: int = 1) -> Postures:
        """FK of the source, and the copy's positions on the rig (the same array as
        ``rig_copy.positions``: the feet stage's shift of the reference moves both)."""
        return Postures(motion.positions(), self.rig_copy.positions)

    def solve_problem(self) -> distances.DistanceProblem:
        """The problem the solve poses: :meth:`problem`'s, and on a rig that is the source's
        skeleton re-expressed and rescaled (:attr:`~.distances.DistanceProblem.rescaled`) the
        source's joints the rig lacks below a shared joint too (its fingers onto the rig without
        them), on the source's bones scaled as the shared bone they hang from: the solve is then
        the same-tree method's, and the shared joints stand where the whole source body puts
        them. The placement drops those points."""
        return self._solve_problem

    def refine(self, out: Motion, motion: Motion, problem, options) -> Motion:
        """Stage 10: the rig's upper body re-solved on its own rotations (:func:`~.refine.refine_on_bones`,
        ``options.refine`` steps, rotations mode), its legs, pelvis and root as the feet left them.
        Not on a rig that is the source's skeleton re-expressed and rescaled: it poses the
        same-tree problem, and gives what the same tree gives."""
        if options.mode != "rotations" or options.refine <= 0 or self._problem.rescaled:
            return out
        legs = sorted({int(j) for chain in self.info.parts.leg_chains for j in chain})
        return refine_on_bones(out, motion, problem, legs, iterations=options.refine, contact_weight=options.contact_weight)

    def solve_postures(self, postures: Postures) -> Postures:
        """The postures of :meth:`solve_problem`: the copy, (F, J_rig + V, 3), carries the
        source's V leaves rigidly on the rig's joints they hang from (scaled, in the rig's world)."""
        if self._leaves is None:
            return postures
        return Postures(postures.source, self._leaves.extend(postures.copy, postures.source))

    def lock_strength(self, problem, n_frames: int, *, foot_lock: bool, foot_strength: float) -> float:
        """As for the same skeleton, with the lengths of the shared skeleton's bones (the paths
        between a shared joint and its shared parent): a rig that is the source renamed (or
        uniformly scaled) asks for no clean-up."""
        if not foot_lock or not self.info.parts.leg_chains or not self.source_info.parts.leg_chains or n_frames < 2:
            return 0.0
        bones = problem.counts == 2
        return foot_strength * cleanup_strength(problem.tau1[bones], problem.tau2[bones])

    def leg_pairs(self) -> list[tuple[int, int]]:
        """(source leg, rig leg) indices: the rig leg holding the joints paired with the source leg's."""
        to_rig = dict(zip(self.joint_map.source_index.tolist(), self.joint_map.rig_index.tolist()))
        rig_legs = self.info.parts.leg_chains
        out = []
        for k, chain in enumerate(self.source_info.parts.leg_chains):
            mapped = [to_rig[j] for j in chain if j in to_rig]
            for kk, rchain in enumerate(rig_legs):
                if mapped and set(mapped) & set(rchain):
                    out.append((k, kk))
                    break
        return out

    def foot_joint_map(self, source_feet: list[list[int]]) -> dict[int, int]:
        """Rig joint of each source foot joint: its pair, else the rig leg's toe."""
        to_rig = dict(zip(self.joint_map.source_index.tolist(), self.joint_map.rig_index.tolist()))
        rig_toes = toe_joints(foot_joints(self.skeleton, self.info.parts))
        out = {}
        for k, kk in self.leg_pairs():
            for j in source_feet[k]:
                out[j] = to_rig.get(j, rig_toes[kk])
        return out

    def toe_sources(self, source_feet: list[list[int]]) -> list[int]:
        """For each shared leg, the source joint the rig's toe is compared with: the one paired with
        it (a rig without toes has its ankle paired), else the source's toe."""
        to_source = dict(zip(self.joint_map.rig_index.tolist(), self.joint_map.source_index.tolist()))
        rig_toes = toe_joints(foot_joints(self.skeleton, self.info.parts))
        return [to_source.get(rig_toes[kk], int(source_feet[k][-1])) for k, kk in self.leg_pairs()]

    def feet(self, planted: FootContacts, motion: Motion, source_positions: np.ndarray) -> FootContacts:
        """The source's foot contacts on the rig's feet of the same legs, in the rig's world, made by
        the source joints the rig's toes stand for (:meth:`toe_sources`: the source's toes, or its
        ankles on a rig without toes), which also give the path the held joints follow.

        The lock holds the rig joint paired with the source joint that makes the contact. A source
        whose foot is its ankle alone onto a rig with toes: the rig's ankle is held (the source
        says the foot is planted when its ankle is still), and the rig's toe with it by turning the
        foot about the ankle (``flat``: the foot stays flat rather than rolling about its toe)."""
        rig_feet = foot_joints(self.skeleton, self.info.parts)
        feet = [rig_feet[kk] for _, kk in self.leg_pairs()]
        s = self.source_info
        leg = leg_length(motion.skeleton, s.parts, s.offsets, s.bones)
        sources = self.toe_sources(planted.feet)
        fc = foot_contacts(source_positions, feet, sources, s.parts.up, leg, motion.frame_time, planted.floor,
                           self.ratio)
        to_rig = dict(zip(self.joint_map.source_index.tolist(), self.joint_map.rig_index.tolist()))
        toes = toe_joints(feet)
        held = [to_rig[j] if to_rig.get(j, -1) in foot else t for j, t, foot in zip(sources, toes, feet)]
        flat = [t if h != t else -1 for h, t in zip(held, toes)]
        return FootContacts(feet, held, fc.contacts, fc.floor, self.info.parts.up, fc.guide @ self.G.T,
                            fc.hold, flat if any(t >= 0 for t in flat) else None)

    def joints(self, points: np.ndarray, problem: distances.DistanceProblem) -> np.ndarray:
        """Placed point positions (F, n, 3) -> rig joint positions (F, J_rig, 3).

        The shared joints take their solved positions; the rig's own joints move with them:
        a chain joint by the corrections (solved minus copy) of the shared joints above and below
        it, in proportion to where it lies between them; any other by its parent's correction.
        """
        copy_positions = self.rig_copy.positions  # the reference of the solve (feet held)
        pairs = problem.points.to_joints(points)  # (F, K, 3)
        ti = problem.target_joints
        rig = ti < copy_positions.shape[1]  # the source's leaves of the solve are no rig joints
        if not rig.all():
            pairs, ti = pairs[:, rig], ti[rig]
        corr_pairs = pairs - copy_positions[:, ti]
        F, J = copy_positions.shape[:2]
        corr = np.zeros((F, J, 3))
        corr[:, ti] = corr_pairs
        parents = self.skeleton.parents
        for j in range(J):
            kind = self._kinds[j]
            if kind == "chain":
                a, b, f = self._chains[j]
                corr[:, j] = (1.0 - f) * corr[:, a] + f * corr[:, b]
            elif kind == "follow" and parents[j] >= 0:
                corr[:, j] = corr[:, parents[j]]
        out = copy_positions + corr
        out[:, ti] = pairs
        return out


@dataclass
class _SourceLeaves:
    """The source's joints a rig lacks that hang below a shared joint, with no shared joint
    below them (its fingers onto a rig without fingers): V points the solve adds to the rig.

    Attributes
    ----------
    joints : (V,) int
        The source joints, parents first.
    parents : (V,) int
        Parent of each in the extended rig (rig joints, then the leaves: ``J_rig + k``).
    anchor_source, anchor_rig : (V,) int
        The shared joint each hangs from (source and rig indices).
    factor : (V,) float
        Scale of its bones: the rig's over the source's length of the shared bone it hangs from.
    bones : (V,) float
        Its bone lengths on the rig (the source's times ``factor``).
    offsets : (V, 3) float
        Its offsets in the rig's world (the source's turned by G, times ``factor``).
    G : (3, 3) float
    """

    joints: np.ndarray
    parents: np.ndarray
    anchor_source: np.ndarray
    anchor_rig: np.ndarray
    factor: np.ndarray
    bones: np.ndarray
    offsets: np.ndarray
    G: np.ndarray

    @classmethod
    def of(cls, parents: np.ndarray, bones: np.ndarray, offsets: np.ndarray, joint_map: JointMap,
           problem: distances.DistanceProblem, G: np.ndarray, n_rig: int) -> _SourceLeaves | None:
        """From the source's ``parents`` (J,) (moving links cut), ``bones`` (J,), ``offsets`` (J, 3),
        the map and the shared problem (None when the rig lacks no such joint)."""
        J = parents.size
        to_rig = dict(zip(joint_map.source_index.tolist(), joint_map.rig_index.tolist()))
        shared_below = distances.ancestor_matrix(parents)[list(to_rig)].any(axis=0)  # a shared joint in its subtree
        # each shared pair's edge factor: rig over source length to its shared parent (a rescaled
        # copy's body part factor)
        pm = problem.points
        edge = {}
        for k, sj in enumerate(problem.source_joints.tolist()):
            a = int(pm.joint_point[k])
            b = int(pm.point_parents[a])
            if b >= 0 and problem.tau1[a, b] > 0:
                edge[sj] = float(problem.tau2[a, b] / problem.tau1[a, b])
        leaf_of: dict[int, int] = {}
        rows = []
        for j in range(J):
            p = int(parents[j])
            if j in to_rig or shared_below[j] or p < 0:
                continue
            if p in to_rig and p in edge:
                anchor, f, vp = p, edge[p], to_rig[p]
            elif p in leaf_of:
                anchor, f, vp = rows[leaf_of[p]][1], rows[leaf_of[p]][2], n_rig + leaf_of[p]
            else:
                continue
            leaf_of[j] = len(rows)
            rows.append((j, anchor, f, vp))
        if not rows:
            return None
        v = np.array([r[0] for r in rows], dtype=np.int64)
        a = np.array([r[1] for r in rows], dtype=np.int64)
        f = np.array([r[2] for r in rows])
        return cls(v, np.array([r[3] for r in rows], dtype=np.int64), a,
                   np.array([to_rig[int(x)] for x in a], dtype=np.int64), f, f * np.asarray(bones)[v],
                   f[:, None] * (np.asarray(offsets, dtype=np.float64)[v] @ G.T), G)

    def extend(self, rig_positions: np.ndarray, source_positions: np.ndarray) -> np.ndarray:
        """Rig positions (F, J_rig, 3) with the leaves appended, (F, J_rig + V, 3): each carried
        rigidly from the source on the rig's joint it hangs from (scaled, turned by G)."""
        rel = (source_positions[:, self.joints] - source_positions[:, self.anchor_source]) @ self.G.T
        leaves = rig_positions[:, self.anchor_rig] + self.factor[:, None] * rel
        return np.concatenate([rig_positions, leaves], axis=1)

    def unfix(self, problem: distances.DistanceProblem, n_rig: int) -> None:
        """A leaf and a rig joint hanging from one joint are two rest frames apart: the distance
        between them is no rigid one (their bones are)."""
        if problem.fixed is None:
            return
        leaf = problem.target_joints[problem.points.point_joint] >= n_rig
        mixed = (leaf[:, None] != leaf[None, :]) & (problem.counts != 2)
        problem.fixed[mixed] = np.nan


def _sample(n_frames: int, count: int = 200) -> np.ndarray:
    """Up to ``count`` frame indices spread evenly over a clip, shape (P,)."""
    return np.unique(np.linspace(0, max(n_frames - 1, 0), min(count, n_frames)).astype(np.int64))


def _axis_name(v: np.ndarray) -> str:
    """'y', '-z'... of a signed coordinate axis (3,)."""
    k = int(np.argmax(np.abs(v)))
    return ("-" if v[k] < 0 else "") + "xyz"[k]


def target_side(motion: Motion, info: SourceAnalysis, target: Skeleton | RigTarget):
    """The side object for a target: :class:`SameSkeleton` or :class:`OtherRig`.

    A :class:`Skeleton` with other joints than the source's (another run's ``result.target``, a
    rig's skeleton read by hand) is taken as a rig, its joints matched automatically."""
    if isinstance(target, Skeleton) and not (
            list(target.names) == list(motion.skeleton.names)
            and np.array_equal(target.parents, motion.skeleton.parents)):
        target = RigTarget.of(motion, target)
    if isinstance(target, RigTarget):
        return OtherRig(motion, info, target)
    return SameSkeleton(motion, info, target)

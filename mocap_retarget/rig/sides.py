"""The target side: what the stages of the method ask of a target, for each kind of target.

The pipeline (:mod:`mocap_retarget.method.pipeline`) is one list of stages for every target; what
differs between targets it asks of a :class:`TargetSide` (:func:`target_side` makes it), never of
the target's kind:

=====================  ====================================  ==================================
asked                  :class:`SameSkeleton`                 :class:`OtherRig`
=====================  ====================================  ==================================
rotation copy (3)      the source's channels on the target   :func:`~.alignment.rig_copy` through
``copy``               (:func:`~.reference.copy_motion`)     the joint map, rest poses aligned
distance problem (2)   one tree: every joint                 the joints the two share, their
``trees``                                                    paths on each tree (the solve's also
                                                             the source's fingers a rescaled copy
                                                             of it lacks)
reference postures     FK of source and copy together        FK of the source; the copy's own
feet (4)               the source's feet                     the rig's feet of the same legs
placement (6)          points to joints                      shared joints solved, the rig's
                                                             own joints placed by the fit
=====================  ====================================  ==================================

The side holds data and geometry only: the method poses its problems (``pose``, given by the
pipeline), holds its feet, and re-solves a rig's upper body (stage 10, on any problem posed on
two trees); this subpackage imports nothing of :mod:`mocap_retarget.method`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np

from ..core.arrays import unique_ints
from ..core.motion import Motion
from ..core.skeleton import Skeleton
from .analysis import SourceAnalysis, analyse, bone_lengths, leg_ratio
from .body import _View
from .parts import floor_level, foot_joints, toe_joints
from .reference import Postures, copy_motion, reference_postures

if TYPE_CHECKING:  # (.joint_map and .alignment are imported where a rig is met)
    from .joint_map import JointMap

__all__ = ["ProblemTrees", "TargetSide", "RigTarget", "SameSkeleton", "OtherRig", "target_side"]


@dataclass
class ProblemTrees:
    """The two trees the distance problem compares, as a target side gives them to the method
    (:func:`mocap_retarget.method.problem.pose_problem` poses their problem).

    Attributes
    ----------
    source_parents : ndarray, shape (J_s,), int
        The source's tree, links that move over time cut (-1).
    source_bones : ndarray, shape (J_s,)
        Length of the bone ending at each source joint (0: a root, a moving link).
    target_parents : ndarray, shape (J_t,), int
    target_bones : ndarray, shape (J_t,)
    target_offsets : ndarray, shape (J_t, 3)
        The target's offsets: what it holds rigid (a bone, two bones from one joint).
    pairs : tuple of two ndarrays of shape (K,), int, or None
        The source and the target joint of each pair the two share; None: one tree (the target
        has the source's joints and tree, ``J_t == J_s``, every joint its own pair).
    poses : tuple of ndarrays of shape (P, J_s, 3) and (P, J_t, 3), or None
        Frames of the source and the same frames of its rotation copy on the target: with them a
        pair's target ratio is that of its two distances where it is well apart in the source.
    animated : ndarray, shape (J_t,), bool, or None
        On one tree: bones whose translation the clip animates (``SourceAnalysis.animated``);
        they have no one length, so no distance of theirs is held rigid.

    Examples
    --------
    >>> import numpy as np
    >>> chain = np.array([-1, 0, 1])
    >>> trees = ProblemTrees(chain, np.array([0.0, 1, 1]), chain, np.array([0.0, 2, 2]), np.zeros((3, 3)))
    >>> trees.pairs is None  # one tree
    True
    """

    source_parents: np.ndarray
    source_bones: np.ndarray
    target_parents: np.ndarray
    target_bones: np.ndarray
    target_offsets: np.ndarray
    pairs: tuple[np.ndarray, np.ndarray] | None = None
    poses: tuple[np.ndarray, np.ndarray] | None = None
    animated: np.ndarray | None = None


class TargetSide:
    """What the stages ask of a target: one interface for every kind of target (a new kind is one
    more subclass; the stages are not edited).

    A kind sets the attributes below and says :meth:`postures`; everything else has a default
    read off them (the problem posed from :attr:`trees`, the legs and feet from :attr:`pairs`),
    which a kind overrides where it knows better (:class:`SameSkeleton`: every joint its own;
    :class:`OtherRig`: the solve's extra points, the placement of the rig's own joints).
    F frames, J_s source joints, J_t target joints.

    Attributes
    ----------
    skeleton : Skeleton
        The output's skeleton (J_t joints).
    source_skeleton : Skeleton
        The source's (J_s joints).
    copy : Motion
        Rotation copy on :attr:`skeleton`, (F, C_t) values: the baseline (``--method copy``) and
        the reference of the fit, the feet and the channel stages.
    info : SourceAnalysis
        The target skeleton's bones, moving links and body parts (:attr:`copy`'s).
    source_info : SourceAnalysis
        The source's.
    ratio : float
        Target / source leg length: the scale of the root's path.
    G : ndarray, shape (3, 3)
        Source world -> target world.
    pairs : tuple of two ndarrays of shape (K,), int
        The source and the target joint of each joint the two share (source file order).
    trees : ProblemTrees
        What the distance problem compares.
    fit_targets : ndarray, shape (J_t,), bool, or None
        The joints the fit points bones at (None: every joint).
    step_ratio : float or None
        The leg ratio a target toe's steps are measured against, where the two legs are not
        measured alike (a rig's, hip to ankle); None: the target's leg length over the source's.

    Methods
    -------
    problem, solve_problem
        The distance problem (posed with ``pose``), and the one the solve poses (more points).
    postures(motion, n_jobs) -> Postures
        FK of the source (F, J_s, 3) and of :attr:`copy` (F, J_t, 3).
    solve_postures(postures) -> Postures
        The postures of :meth:`solve_problem` (the copy with the points it adds).
    joints(points, problem) -> ndarray (F, J_t, 3)
        Placed points (F, n, 3) of ``problem`` -> the target's joints.
    shared_bones(problem) -> (ndarray (B,), ndarray (B,))
        Source and target lengths of the bones the two share (the feet's clean-up strength).
    leg_pairs, foot_joint_map, toe_sources, feet
        The source's legs and feet on the target's.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> from mocap_retarget import make_target, retarget
    >>> side = retarget(walk, make_target(walk, {"legs": 1.3})).side
    >>> isinstance(side, TargetSide), side.copy.values.shape, side.pairs[0].shape, side.G.shape
    (True, (360, 69), (22,), (3, 3))
    """

    skeleton: Skeleton
    source_skeleton: Skeleton
    copy: Motion
    info: SourceAnalysis
    source_info: SourceAnalysis
    ratio: float
    G: np.ndarray
    pairs: tuple[np.ndarray, np.ndarray]
    trees: ProblemTrees
    #: joints the fit points bones at (None: every joint)
    fit_targets = None
    _pose: Callable

    @property
    def step_ratio(self) -> float | None:
        return self.ratio

    def problem(self):
        """The distance problem of :attr:`trees` (a ``DistanceProblem``, posed by the ``pose``
        the pipeline gave :func:`target_side`)."""
        return self._pose(self.trees)

    def solve_problem(self):
        """The problem the solve poses: :meth:`problem`'s."""
        return self.problem()

    def postures(self, motion: Motion, n_jobs: int = 1) -> Postures:
        """FK of the source (F, J_s, 3) and of :attr:`copy` (F, J_t, 3)."""
        raise NotImplementedError

    def solve_postures(self, postures: Postures) -> Postures:
        """The postures of :meth:`solve_problem`: ``postures``."""
        return postures

    def joints(self, points: np.ndarray, problem) -> np.ndarray:
        """Placed point positions (F, n, 3) -> target joint positions (F, J_t, 3): every target
        joint is a point's."""
        return problem.points.to_joints(points)

    def shared_bones(self, problem) -> tuple[np.ndarray, np.ndarray]:
        """The lengths of the shared skeleton's bones (the paths between a shared joint and its
        shared parent: ``problem``'s pairs one bone apart) on the source and on the target, (B,)
        each: a target that is the source renamed (or uniformly scaled) asks for no clean-up of
        the feet."""
        bones = problem.counts == 2
        return problem.tau1[bones], problem.tau2[bones]

    def _to_target(self) -> dict[int, int]:
        return dict(zip(self.pairs[0].tolist(), self.pairs[1].tolist()))

    def leg_pairs(self) -> list[tuple[int, int]]:
        """(source leg, target leg) indices: the target leg holding the joints paired with the source leg's."""
        to_rig = self._to_target()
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
        """Target joint of each source foot joint: its pair, else the target leg's toe."""
        to_rig = self._to_target()
        rig_toes = toe_joints(foot_joints(self.skeleton, self.info.parts))
        out = {}
        for k, kk in self.leg_pairs():
            for j in source_feet[k]:
                out[j] = to_rig.get(j, rig_toes[kk])
        return out

    def toe_sources(self, source_feet: list[list[int]] | None = None) -> list[int]:
        """For each shared leg, the source joint the target's toe is compared with: the one paired
        with it (a rig without toes has its ankle paired), else the source's toe. ``source_feet``:
        the source's feet (default :func:`~.parts.foot_joints` of the source)."""
        if source_feet is None:
            source_feet = foot_joints(self.source_skeleton, self.source_info.parts)
        to_source = dict(zip(self.pairs[1].tolist(), self.pairs[0].tolist()))
        rig_toes = toe_joints(foot_joints(self.skeleton, self.info.parts))
        return [to_source.get(rig_toes[kk], int(source_feet[k][-1])) for k, kk in self.leg_pairs()]

    def feet(self, planted):
        """The source's foot contacts (a ``FootContacts`` made by the source joints
        :meth:`toe_sources` names, which also give the path the held joints follow) on the
        target's feet of the same legs, in the target's world.

        The lock holds the target joint paired with the source joint that makes the contact. A
        source whose foot is its ankle alone onto a target with toes: the target's ankle is held
        (the source says the foot is planted when its ankle is still), and its toe with it by
        turning the foot about the ankle (``flat``: the foot stays flat rather than rolling about
        its toe)."""
        rig_feet = foot_joints(self.skeleton, self.info.parts)
        feet = [rig_feet[kk] for _, kk in self.leg_pairs()]
        to_rig = self._to_target()
        toes = toe_joints(feet)
        held = [to_rig[j] if to_rig.get(j, -1) in foot else t for j, t, foot in zip(planted.toes, toes, feet)]
        flat = [t if h != t else -1 for h, t in zip(held, toes)]
        # the floor the target's feet keep above: where the copy has them lowest (another foot
        # stands otherwise on the same ground: H36M's ankle is the lowest joint of its foot, a
        # foot with toes reaches lower), in the source's units as ``planted.floor`` is
        floor = planted.floor
        if self.ratio > 0:
            floor = floor_level(self.copy_positions(), feet, self.info.parts.up) / self.ratio
        return dataclasses.replace(planted, feet=feet, toes=held, up=self.info.parts.up, guide=planted.guide @ self.G.T,
                                   flat=flat if any(t >= 0 for t in flat) else None, floor=floor)

    def copy_positions(self) -> np.ndarray:
        """FK of :attr:`copy`, (F, J_t, 3)."""
        return self.copy.positions()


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
        Source joint -> rig joint (:func:`~.joint_map.find_map`, a user's map applied).
    up : str or None
        The rig's up axis ('y', 'z', '-y'...) when given; else found from the rig.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> cmu = read_bvh("tests/data/cmu_02_01_walk.bvh")
    >>> rig = RigTarget.of(walk, cmu)
    >>> rig.skeleton is cmu.skeleton, rig.joint_map.pairs["LeftKnee"]
    (True, 'LeftLeg')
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
        with ``joint_map`` if it is a :class:`~.joint_map.JointMap`, else the automatic map with the
        user's map (its JSON object or file) applied (:func:`~.joint_map.find_map`)."""
        from .joint_map import JointMap, find_map

        if not isinstance(rig, Motion):
            rig = Motion(rig, np.zeros((0, rig.n_channels)), motion.frame_time)
        jm = joint_map if isinstance(joint_map, JointMap) else find_map(motion, rig, joint_map, rig_up=up)
        return cls(rig, jm, up)


class SameSkeleton(TargetSide):
    """A target with the source's joints and tree, other bone lengths (:func:`~.target.make_target`).

    Attributes
    ----------
    info : SourceAnalysis
        The source's (the target has its bones, moving links and body parts).
    G : ndarray, shape (3, 3)
        The identity.
    pairs : tuple of two ndarrays of shape (J,)
        Every joint with itself.
    step_ratio : None
        The two legs are measured alike.

    Examples
    --------
    >>> from mocap_retarget import make_target, read_bvh
    >>> from mocap_retarget.method.problem import pose_problem
    >>> from mocap_retarget.rig.analysis import analyse
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> info = analyse(walk)
    >>> side = SameSkeleton(walk, info, make_target(walk, {"arms": 0.8}, analysis=info), pose_problem)
    >>> side.leg_pairs(), side.problem().n_points <= walk.skeleton.n_joints
    ([(0, 0), (1, 1)], True)
    """

    step_ratio = None

    def __init__(self, motion: Motion, info: SourceAnalysis, target: Skeleton, pose: Callable):
        self.skeleton = target
        self.source_skeleton = motion.skeleton
        self.info = self.source_info = info
        self.ratio = leg_ratio(motion, info, target)
        self.copy = copy_motion(motion, info, target, self.ratio)
        self.G = np.eye(3)
        every = np.arange(target.n_joints)
        self.pairs = (every, every)
        parents = np.where(info.bones, target.parents, -1)
        self.trees = ProblemTrees(parents, bone_lengths(info, info.offsets), parents,
                                  bone_lengths(info, target.offsets), target.offsets, animated=info.animated)
        self._pose = pose

    def postures(self, motion: Motion, n_jobs: int = 1) -> Postures:
        """FK of the source and of the copy, block by block (:func:`~.reference.reference_postures`)."""
        return reference_postures(motion, self.info, self.skeleton, self.ratio, n_jobs=n_jobs)

    def shared_bones(self, problem) -> tuple[np.ndarray, np.ndarray]:
        """Every bone's length, the source's and the target's (J,) each."""
        return bone_lengths(self.info, self.info.offsets), bone_lengths(self.info, self.skeleton.offsets)

    def leg_pairs(self) -> list[tuple[int, int]]:
        """(source leg, target leg) indices of the legs the two share: each with itself."""
        return [(k, k) for k in range(len(self.info.parts.leg_chains))]

    def foot_joint_map(self, source_feet: list[list[int]]) -> dict[int, int]:
        """Target joint of each source foot joint: itself."""
        return {j: j for foot in source_feet for j in foot}

    def toe_sources(self, source_feet: list[list[int]] | None = None) -> list[int]:
        """For each shared leg, the source joint the target's toe is compared with: the source's toe."""
        if source_feet is None:
            source_feet = foot_joints(self.source_skeleton, self.source_info.parts)
        return [int(f[-1]) for f in source_feet]

    def feet(self, planted):
        """The source's foot contacts as they are (the same feet, the same world)."""
        return planted


class OtherRig(TargetSide):
    """Another character's rig: other joint names, counts, tree, rest pose or up axis.

    Attributes
    ----------
    skeleton : Skeleton
        The rig's, exactly (names, tree, OFFSETs, CHANNELS, End Sites).
    copy : Motion
        :func:`~.alignment.rig_copy`'s clip on the rig (the rest-aligned rotation copy).
    rig_copy : RigCopy
        With the joint map, G, the alignments and the copy's positions (F, J_rig, 3).
    joint_map : JointMap
    info : SourceAnalysis
        The rig's bones, moving links (the joint carrying the translation) and body parts, from
        the copy's motion, on the rig's up axis.
    ratio : float
        Rig / source leg length (hip to ankle).
    G : ndarray, shape (3, 3)
        Source world -> rig world.
    pairs : tuple of two ndarrays of shape (K,)
        The joint map's pairs (source, rig).
    fit_targets : ndarray, shape (J_rig,), bool
        All but the rig's joints that follow their parent (eyes, twist leaves, a floor root).

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> from mocap_retarget.method.problem import pose_problem
    >>> from mocap_retarget.rig.analysis import analyse
    >>> walk, rig = read_bvh("data/table1_walk.bvh"), read_bvh("tests/data/cmu_02_01_walk.bvh")
    >>> side = OtherRig(walk, analyse(walk), RigTarget.of(walk, rig), pose_problem)
    >>> side.skeleton.n_joints, side.copy.values.shape == (walk.n_frames, rig.skeleton.n_channels)
    (31, True)
    >>> side.joint_map.pairs["LeftHip"]
    'LeftUpLeg'
    """

    def __init__(self, motion: Motion, info: SourceAnalysis, target: RigTarget, pose: Callable, n_jobs: int = 1):
        from .alignment import _kinds, rig_copy

        rc = rig_copy(motion, target.rig, target.joint_map, source_up=_axis_name(info.parts.up), rig_up=target.up,
                      n_jobs=n_jobs)
        self.rig_copy = rc
        self._motion = motion  # whose FK the copy holds (rc.source_positions), until postures takes it
        self.source_skeleton = motion.skeleton
        self.source_parents = motion.skeleton.parents
        self.skeleton = target.skeleton
        self.joint_map = target.joint_map
        self.pairs = (self.joint_map.source_index, self.joint_map.rig_index)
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
        self.trees = ProblemTrees(src_parents, src_bones, rig_parents, rig_bones, self.skeleton.offsets, self.pairs,
                                  (src_poses, rc.positions[idx]))
        self._problem = pose(self.trees)
        # a rig that is the source's skeleton re-expressed and rescaled (renamed, rest swung, split
        # bones, body parts scaled: the mapped problem kept the path ratios) poses the same-tree
        # problem: the source's joints it lacks below a shared one (fingers) are points of the
        # solve too. Not on other rigs: there they made the distance error over the joints the two
        # share worse on 12 of the 13 quality rows they changed (CMU 12 onto PyMO: 0.93x of
        # rotation copy's became 1.01x), since the rig's hand is no scaled source hand
        self._leaves = None
        if self._problem.rescaled:
            self._leaves = _SourceLeaves.of(src_parents, src_bones, s.offsets, self.joint_map, self._problem,
                                            self.G, self.skeleton.n_joints)
        self._solve_problem = self._problem
        if self._leaves is not None:
            lv = self._leaves
            self._solve_problem = pose(ProblemTrees(
                src_parents, src_bones, np.concatenate([rig_parents, lv.parents]), np.concatenate([rig_bones, lv.bones]),
                np.concatenate([self.skeleton.offsets, lv.offsets]),
                (np.concatenate([self.joint_map.source_index, lv.joints]),
                 np.concatenate([self.joint_map.rig_index, self.skeleton.n_joints + np.arange(lv.joints.size)])),
                (src_poses, lv.extend(rc.positions[idx], src_poses))))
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

    def problem(self):
        """On the pairs of the joint map the source can place (the mapped problem)."""
        return self._problem

    def postures(self, motion: Motion, n_jobs: int = 1) -> Postures:
        """FK of the source, and the copy's positions on the rig (the same array as
        ``rig_copy.positions``: the feet stage's shift of the reference moves both)."""
        rc = self.rig_copy
        mine = rc.source_positions is not None and rc.source_positions.shape[0] == motion.n_frames and (
            motion is self._motion)
        source = rc.source_positions if mine else motion.positions()  # the copy's FK of this clip: the same array
        rc.source_positions = self._motion = None
        return Postures(source, rc.positions)

    def copy_positions(self) -> np.ndarray:
        """The copy's positions on the rig, ``rig_copy.positions`` (F, J_rig, 3)."""
        return self.rig_copy.positions

    def solve_problem(self):
        """The problem the solve poses: :meth:`problem`'s, and on a rig that is the source's
        skeleton re-expressed and rescaled (the problem's ``rescaled``) the source's joints the rig
        lacks below a shared joint too (its fingers onto the rig without them), on the source's
        bones scaled as the shared bone they hang from: the solve is then the same-tree method's,
        and the shared joints stand where the whole source body puts them. The placement drops
        those points."""
        return self._solve_problem

    def solve_postures(self, postures: Postures) -> Postures:
        """The postures of :meth:`solve_problem`: the copy, (F, J_rig + V, 3), carries the
        source's V leaves rigidly on the rig's joints they hang from (scaled, in the rig's world)."""
        if self._leaves is None:
            return postures
        return Postures(postures.source, self._leaves.extend(postures.copy, postures.source))

    def joints(self, points: np.ndarray, problem) -> np.ndarray:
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
    def of(cls, parents: np.ndarray, bones: np.ndarray, offsets: np.ndarray, joint_map: JointMap, problem,
           G: np.ndarray, n_rig: int) -> _SourceLeaves | None:
        """From the source's ``parents`` (J,) (moving links cut), ``bones`` (J,), ``offsets`` (J, 3),
        the map and the shared problem (a ``DistanceProblem``; None when the rig lacks no such joint)."""
        J = parents.size
        to_rig = dict(zip(joint_map.source_index.tolist(), joint_map.rig_index.tolist()))
        shared_below = np.zeros(J, dtype=bool)  # a shared joint in its subtree (itself included)
        for u in to_rig:
            while u >= 0 and not shared_below[u]:
                shared_below[u] = True
                u = int(parents[u])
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

    def unfix(self, problem, n_rig: int) -> None:
        """A leaf and a rig joint hanging from one joint are two rest frames apart: the distance
        between them is no rigid one (their bones are)."""
        if problem.fixed is None:
            return
        leaf = problem.target_joints[problem.points.point_joint] >= n_rig
        mixed = (leaf[:, None] != leaf[None, :]) & (problem.counts != 2)
        problem.fixed[mixed] = np.nan


def _sample(n_frames: int, count: int = 200) -> np.ndarray:
    """Up to ``count`` frame indices spread evenly over a clip, shape (P,)."""
    return unique_ints(np.linspace(0, max(n_frames - 1, 0), min(count, n_frames)).astype(np.int64))


def _axis_name(v: np.ndarray) -> str:
    """'y', '-z'... of a signed coordinate axis (3,)."""
    k = int(np.argmax(np.abs(v)))
    return ("-" if v[k] < 0 else "") + "xyz"[k]


def target_side(motion: Motion, info: SourceAnalysis, target: Skeleton | RigTarget, pose,
                n_jobs: int = 1) -> TargetSide:
    """The side of a target: :class:`SameSkeleton` or :class:`OtherRig`.

    Parameters
    ----------
    motion : Motion
        The source clip.
    info : SourceAnalysis
        The source's (:func:`~.analysis.analyse`).
    target : Skeleton, RigTarget or a kind of target of one's own
        From :func:`~.target.make_target`. A :class:`Skeleton` with other joints than the
        source's (another run's ``result.target``, a rig's skeleton read by hand) is taken as a
        rig, its joints matched automatically. Any other target gives its side itself:
        ``target.side(motion, info, pose)`` (a kind of target of one's own: one class).
    pose : callable
        :class:`ProblemTrees` -> the distance problem of those trees: the method's
        (:func:`mocap_retarget.method.problem.pose_problem`), which the side poses its
        :meth:`~TargetSide.problem` with.
    n_jobs : int
        Threads for another rig's rotation copy (:func:`~.alignment.rig_copy`: the same copy).

    Returns
    -------
    TargetSide

    Examples
    --------
    >>> from mocap_retarget import make_target, read_bvh
    >>> from mocap_retarget.method.problem import pose_problem
    >>> from mocap_retarget.rig.analysis import analyse
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> info = analyse(walk)
    >>> side = target_side(walk, info, make_target(walk, {"legs": 1.3}, analysis=info), pose_problem)
    >>> type(side).__name__, side.copy.values.shape == walk.values.shape, round(side.ratio, 6)
    ('SameSkeleton', True, 1.3)
    """
    if isinstance(target, Skeleton):
        if list(target.names) == list(motion.skeleton.names) and np.array_equal(target.parents,
                                                                                motion.skeleton.parents):
            return SameSkeleton(motion, info, target, pose)
        target = RigTarget.of(motion, target)
    if isinstance(target, RigTarget):
        return OtherRig(motion, info, target, pose, n_jobs=n_jobs)
    return target.side(motion, info, pose)  # a kind of target of one's own

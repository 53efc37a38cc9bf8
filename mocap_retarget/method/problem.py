"""Stages 2 and 5: the distance problem of the two skeletons, and its per-frame solve.

:func:`distance_problem` is the paper's set-up for a source/target pair (tree paths, path lengths
tau, priorities pi, on points: joints joined by zero-length bones merged, links that move over
time cut from the tree). :func:`solve_input` turns it and the reference postures into the
weighted problem each frame solves (bone and contact priorities, anchors at rotation copy with the
planted feet held, only the main body), and :func:`solve` runs the solver over every frame.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..core.filters import smoothstep
from ..core.skeleton import Skeleton
from . import distances, solver
from ..rig.analysis import SourceAnalysis, bone_lengths
from .contacts import FootContacts
from .feet import planted_anchors
from ..rig.reference import Postures
from ..rig.sides import ProblemTrees

__all__ = ["distance_problem", "pose_problem", "Touches", "with_touches", "SolveInput", "solve_input", "Solution",
           "solve", "hip_points", "RIGID_WEIGHT", "TOUCH_RANGE", "TOUCH_PATH", "TURN_LIMIT", "TURN_WEIGHT"]

#: the pairs the target holds rigid (bones, two bones from one joint) weigh this many times a
#: bone: no posture of the target changes them
RIGID_WEIGHT = 1.0
#: how far (degrees) the solved pelvis's hip line (left hip - right hip) may turn from rotation
#: copy's before the turn guard holds it (:func:`~.solver.turn_guard`). Rotation copy's pelvis
#: turns as the source's does, and its legs are where the anchors hold the solved knees and feet,
#: so a turn of the pelvis against them is a turn of each hip joint about the thigh: beyond 45
#: degrees, the hip's range of axial rotation (internal about 40, external about 45), it is no
#: posture of a body (a pelvis facing sideways or backwards over its own legs, the thighs
#: crossed). The solve's own turns where proportions and touches ask for them are mostly within it
#: (a hand passing a rig's narrow hips in a walk: 30-50 degrees onto Bandai's rig, the frames past
#: 45 held there)
TURN_LIMIT = 45.0
#: the guard's weight beyond :data:`TURN_LIMIT`, times a bone's: the hip line's arc past the limit
#: costs what ten bones' errors of that length do (stiff: on the Bandai bow's way back from
#: H36M's rig the solved line stops 0.3 degrees past the limit, 2.8 at one bone's weight)
TURN_WEIGHT = 10.0


def distance_problem(info: SourceAnalysis, target: Skeleton) -> distances.DistanceProblem:
    """The distance problem of the source's and the target's bones.

    Links that move over time (roots, Bandai's ``Hips``) are no bones: they are cut from the tree,
    which may then be a forest (pairs in different trees are left unconstrained).

    Parameters
    ----------
    info : SourceAnalysis
    target : Skeleton
        Same joints as the source, the target's offsets.

    Returns
    -------
    DistanceProblem
        On n points (J joints merged). Pairs the target holds rigid (a bone; two bones from one
        joint, as a pelvis's hips) have the target's own distance as a fixed target
        (``problem.fixed``), so the solved posture is one the exact-bone fit can reach.
    """
    return _one_tree(np.where(info.bones, target.parents, -1), bone_lengths(info, info.offsets),
                     bone_lengths(info, target.offsets), target.offsets, info.animated)


def _one_tree(parents: np.ndarray, src_lengths: np.ndarray, tgt_lengths: np.ndarray,
              offsets: np.ndarray, animated: np.ndarray | None = None) -> distances.DistanceProblem:
    problem = distances.build_problem(parents, src_lengths, tgt_lengths)
    # what the target holds rigid (a bone, two bones from one joint) keeps the target's distance
    fixed = distances.rigid_distances(parents, tgt_lengths, problem.points.point_joint, offsets)
    fixed[problem.pi <= 0] = np.nan
    if animated is not None:  # a bone the clip animates has no one length: it follows the source
        moved = animated[problem.points.point_joint]
        fixed[moved, :] = np.nan
        fixed[:, moved] = np.nan
    problem.fixed = fixed
    return problem


def pose_problem(trees: ProblemTrees) -> distances.DistanceProblem:
    """Stage 2: the distance problem of the two trees a target side gives
    (:attr:`~mocap_retarget.rig.sides.TargetSide.trees`).

    On one tree (``trees.pairs`` None: the source's skeleton rescaled) it is
    :func:`distance_problem`'s, on every joint; on two trees, the problem of the joints they
    share, with each tree's own path lengths (:func:`~.distances.build_mapped_problem`, pair
    ratios from ``trees.poses`` where a pair is well apart). Either way, what the target holds
    rigid keeps the target's distance (``problem.fixed``).

    Parameters
    ----------
    trees : ProblemTrees

    Returns
    -------
    DistanceProblem

    Examples
    --------
    >>> import numpy as np
    >>> from mocap_retarget.rig.sides import ProblemTrees
    >>> chain = np.array([-1, 0, 1])
    >>> one = pose_problem(ProblemTrees(chain, np.array([0.0, 1, 1]), chain, np.array([0.0, 2, 2]), np.eye(3)))
    >>> float(one.ratio[0, 2]), one.target_joints is None
    (2.0, True)
    >>> two = pose_problem(ProblemTrees(chain, np.array([0.0, 1, 1]), np.array([-1, 0]), np.array([0.0, 3]),
    ...                                 np.eye(2, 3), pairs=(np.array([0, 2]), np.array([0, 1]))))
    >>> float(two.ratio[0, 1]), two.target_joints.tolist()
    (1.5, [0, 1])
    """
    if trees.pairs is None:
        return _one_tree(trees.target_parents, trees.source_bones, trees.target_bones, trees.target_offsets,
                         trees.animated)
    src_poses, tgt_poses = trees.poses if trees.poses is not None else (None, None)
    return distances.build_mapped_problem(trees.source_parents, trees.source_bones, trees.target_parents,
                                          trees.target_bones, trees.pairs[0], trees.pairs[1],
                                          tgt_offsets=trees.target_offsets, src_poses=src_poses, tgt_poses=tgt_poses)


#: a pair of the source is in touch while its :attr:`Touches.scale`-d distance (the larger of its
#: distance over the source's stature and :data:`TOUCH_PATH` times its distance over its path) is
#: below the first value, and is not from the second on (a smooth step between): the contact
#: error's touch is a pair within 0.1 of the stature
TOUCH_RANGE = (0.1, 0.2)
#: the share of a pair's path its distance must stay under to be a touch: 0.1 / 0.8 = 0.125 of it
#: (a folded chain), gone by 0.25 (the distance from which a pair is well apart and takes rotation
#: copy's ratio, :func:`~.distances.build_mapped_problem`): two joints near each other because the
#: path between them is short (the head and a shoulder, an elbow hanging by the spine) are no touch
TOUCH_PATH = 0.8


@dataclass
class Touches:
    """What a touch of the source is on another rig.

    Two joints that touch in the source (a hand on the hip, hands together, an elbow at the waist)
    touch on the rig: their gap is a fraction of the body's size, not of the tree path between
    them, which on another family's rig has other proportions (a PyMO hand on its hip onto
    Bandai's rig: a path ratio of 1.99 where the statures' is 2.29). So while the source holds a
    pair in touch, its target distance scales by the ratio of the two statures instead of the
    pair's own ratio (the path's, or rotation copy's where it is well apart), blended between by
    :data:`TOUCH_RANGE`, and its contact weight is told by the same measure.

    Attributes
    ----------
    ratio : float
        Target stature / source stature (head -> pelvis -> ankle, each skeleton's own path).
    scale : ndarray, shape (n, n)
        What a source pair's distance is multiplied by to be compared with ``range``: the larger of
        1 / the source's stature and :data:`TOUCH_PATH` / the pair's path length.
    pairs : ndarray, shape (n, n), bool
        The pairs that may touch: at least three bones apart on the problem's tree, not both on
        the legs (the gap of two legs passing is the rig's stance, set by the pelvis it holds
        rigid: pulled to the source's, the solve bends the pelvis the fit then unbends, and the
        knees end further apart than rotation copy's).
    range : tuple of float
        :data:`TOUCH_RANGE`.
    body : tuple of int, optional
        The points of the source's pelvis, left hip and right hip (None where a hip is not among
        the points): with :attr:`up`, the body's frontal plane, whose side of it a touching hand
        keeps on the rig (:func:`~.refine.side_equations`).
    up : ndarray, shape (3,), optional
        The source's up axis.
    stature : float
        The source's (head -> pelvis -> ankle along its tree).

    Examples
    --------
    >>> import numpy as np
    >>> t = Touches(2.0, np.full((2, 2), 1.0), np.array([[False, True], [True, False]]))
    >>> t.target_ratio(np.array([1.5]), np.array([[0.05, 0.15, 0.3]]).T).ravel().tolist()
    [2.0, 1.75, 1.5]
    """

    ratio: float
    scale: np.ndarray
    pairs: np.ndarray
    range: tuple[float, float] = TOUCH_RANGE
    body: tuple[int, int, int] | None = None
    up: np.ndarray | None = None
    stature: float = 0.0

    def target_ratio(self, ratio: np.ndarray, ds: np.ndarray, pairs: np.ndarray | None = None,
                     scale: np.ndarray | float = 1.0) -> np.ndarray:
        """Each pair's ratio in each frame, shape (f, m): ``ratio`` (m,) blended to :attr:`ratio`
        where the source distance ``ds`` (f, m) times ``scale`` (m,) (the pairs' :attr:`scale`)
        is in touch; ``pairs`` (m,) bool, which of them may touch (default: all)."""
        lo, hi = self.range
        s = smoothstep(np.clip((hi - ds * scale) / (hi - lo), 0.0, 1.0))
        if pairs is not None:
            s = s * pairs
        return ratio + s * (self.ratio - ratio)


def with_touches(problem: distances.DistanceProblem, source_info: SourceAnalysis) -> distances.DistanceProblem:
    """The problem with its :class:`Touches` (a new problem; ``problem`` itself is not changed).

    Only where it is posed on the joints two trees share (another rig) and is no rescaled copy of
    one tree (that keeps the same-tree method's ratios, contacts included), and the source's
    pelvis, head and an ankle are among those joints (else ``problem`` itself). The statures are
    the problem's own path lengths: head -> pelvis plus the mean pelvis -> ankle of ``tau1`` and
    ``tau2`` (each skeleton's bones along its own tree).

    Parameters
    ----------
    problem : DistanceProblem
    source_info : SourceAnalysis
        The source's (its body says which joints are the pelvis, the head, the ankles and the legs).

    Returns
    -------
    DistanceProblem

    Examples
    --------
    >>> from mocap_retarget import make_target, read_bvh
    >>> from mocap_retarget.method.problem import pose_problem
    >>> from mocap_retarget.rig.analysis import analyse
    >>> from mocap_retarget.rig.sides import target_side
    >>> walk, rig = read_bvh("data/table1_walk.bvh"), read_bvh("tests/data/bvhio_biovision_example.bvh")
    >>> info = analyse(walk)
    >>> side = target_side(walk, info, make_target(walk, target=rig), pose_problem)
    >>> problem = side.problem()
    >>> touched = with_touches(problem, info)
    >>> touched is not problem, problem.touches is None, bool(touched.touches.pairs.any())
    (True, True, True)
    >>> same = target_side(walk, info, make_target(walk, {"legs": 1.2}), pose_problem).problem()
    >>> with_touches(same, info) is same  # the source's own skeleton: as it was
    True
    """
    if problem.source_joints is None or problem.rescaled or problem.touches is not None:
        return problem
    body = source_info.body
    if body is None or body.pelvis is None or body.head is None:
        return problem
    point = _source_points(problem)
    ankles = [point[int(leg.end)] for leg in body.legs.values() if int(leg.end) in point]
    if not ankles or int(body.pelvis) not in point or int(body.head) not in point:
        return problem
    pelvis, head = point[int(body.pelvis)], point[int(body.head)]

    def stature(tau: np.ndarray) -> float:
        legs = [float(tau[pelvis, a]) for a in ankles]
        return float(tau[head, pelvis]) + float(np.mean(legs)) if tau[head, pelvis] > 0 and min(legs) > 0 else 0.0

    h_src, h_tgt = stature(problem.tau1), stature(problem.tau2)
    if h_src <= 0 or h_tgt <= 0:
        return problem
    legs = {int(j) for chain in source_info.parts.leg_chains for j in chain}
    leg = np.zeros(problem.n_points, dtype=bool)
    leg[[p for j, p in point.items() if j in legs]] = True
    pairs = (problem.counts >= 4) & (problem.pi > 0) & ~(leg[:, None] & leg[None, :])
    inv_tau = np.divide(1.0, problem.tau1, out=np.zeros_like(problem.tau1), where=problem.tau1 > 0)
    scale = np.maximum(1.0 / h_src, TOUCH_PATH * inv_tau)
    hips = [point.get(int(body.legs[k].root)) for k in ("L", "R") if k in body.legs]
    frame = (pelvis, hips[0], hips[1]) if len(hips) == 2 and None not in hips else None
    return dataclasses.replace(problem, touches=Touches(h_tgt / h_src, scale, pairs, body=frame,
                                                        up=np.asarray(source_info.parts.up, dtype=np.float64),
                                                        stature=h_src))


@dataclass
class SolveInput:
    """The weighted problem of every frame, on the m points of the main body.

    Attributes
    ----------
    source : ndarray, shape (F, m, 3)
        Source postures (points): each frame's target distances are ``ratio`` times theirs.
    ratio : ndarray, shape (m, m)
        tau2 / tau1.
    weights : ndarray, shape (m, m)
        Priorities, bones raised by the bone weight.
    mode : str
        The solver's start mode (``warm``, ``start``, ``warm_start``).
    anchors : ndarray, shape (F, m, 3), or None
        Postures each point is held near (rotation copy, planted feet held still).
    anchor_weight : float or ndarray, shape (F, m), or None
        Weight mu of the anchors.
    contact_weight, inv_tau : ndarray, shape (m, m), or None
        Extra priority of pairs held in contact, and 1 / tau1 to tell contacts.
    fixed : ndarray, shape (m, m), or None
        Target distances the target holds rigid (NaN elsewhere; another character's rig).
    body : ndarray, shape (n,), bool
        The points of the main body among all n (the others follow rotation copy).
    reference : ndarray, shape (F, n, 3)
        Rotation copy's postures (points): where placement puts the solution.
    touches : Touches or None
        The problem's (their pairs on the m points).
    temporal_weight : float
        Per frame: weight of each point's pull towards its warm start (the previous frame's
        correction of the anchors carried over; :func:`~.solver.solve_sequence`). 0: off.
    turn : tuple of (int, int), float, float, or None
        The turn guard (:func:`~.solver.turn_guard`): the two hips' points among the m, the limit
        (radians) and the weight; None: no guard.
    """

    source: np.ndarray
    ratio: np.ndarray
    weights: np.ndarray
    mode: str
    anchors: np.ndarray | None
    anchor_weight: float | np.ndarray | None
    contact_weight: np.ndarray | None
    inv_tau: np.ndarray | None
    body: np.ndarray
    reference: np.ndarray
    fixed: np.ndarray | None = None
    touches: Touches | None = None
    temporal_weight: float = 0.0
    turn: tuple[tuple[int, int], float, float] | None = None


def hip_points(problem: distances.DistanceProblem, source_info: SourceAnalysis) -> tuple[int, int] | None:
    """The points of the source's left and right hips (its legs' roots) in ``problem``, or None
    (a leg missing, a hip not among the problem's joints, or both hips one point)."""
    body = source_info.body
    if body is None or "L" not in body.legs or "R" not in body.legs:
        return None
    point = _source_points(problem)
    hips = tuple(point.get(int(body.legs[k].root)) for k in ("L", "R"))
    return None if None in hips or hips[0] == hips[1] else hips


def _source_points(problem: distances.DistanceProblem) -> dict[int, int]:
    """The point of each source joint ``problem`` poses (every joint on one tree; the shared
    joints on two)."""
    if problem.source_joints is None:
        return {j: int(p) for j, p in enumerate(problem.points.joint_point)}
    return {int(j): int(problem.points.joint_point[k]) for k, j in enumerate(problem.source_joints)}


def solve_input(problem: distances.DistanceProblem, postures: Postures, planted: FootContacts | None, *,
                anchor: float, bone_weight: float, contact_weight: float, start: str,
                foot_weight: float, foot_strength: float, foot_blend_frames: float,
                release: bool = False, temporal_weight: float = 0.0,
                hips: tuple[int, int] | None = None) -> SolveInput:
    """The weighted problem of every frame.

    Parameters
    ----------
    problem : DistanceProblem
    postures : Postures
        Source and rotation copy, (F, J, 3) each.
    planted : FootContacts or None
        The source's foot contacts, anchored where the lock holds them (None: no foot lock).
    anchor : float
        Weight holding each point near rotation copy (0: the paper's problem, unanchored).
    bone_weight : float
        Factor on the bones' priority.
    contact_weight : float
        Extra priority of pairs at least three bones apart while in contact (0: off).
    start : {'warm', 'source'}
        Warm start from the previous frame, or each frame from the source (or anchor) posture.
    foot_weight : float
        Anchor weight of the feet in contact (0: they are not anchored).
    foot_strength : float
        How strongly the feet are held (:func:`~.feet.lock_strength`).
    foot_blend_frames : float
        Release of the feet's anchors after a contact, in frames.
    release : bool
        Drop ``postures.source`` and ``postures.copy`` (set them to None) once they are read, for
        a caller that needs them no more (the pipeline): the (F, J, 3) postures are not all held
        at once with the points made of them.
    temporal_weight : float
        Per frame: weight of each point's pull towards its warm start (0: off; the pipeline gives
        ``anchor * temporal / frame time``: :attr:`SolveInput.temporal_weight`).
    hips : (int, int), optional
        The points of the source's hips (:func:`hip_points`): with anchors, their line is held
        within :data:`TURN_LIMIT` of rotation copy's (:attr:`SolveInput.turn`).

    Returns
    -------
    SolveInput
        The main body (the tree with the most points) only: the other trees (a static root
        above a moving link, as Bandai's ``joint_Root``) share no weighted pair with it.
    """
    pm = problem.points
    src_pts = problem.taken_source_points(postures.source)
    if release:
        postures.source = None
    copy_pts = problem.taken_target_points(postures.copy)
    W = problem.pi.copy()
    if bone_weight != 1.0:
        W[problem.counts == 2] *= bone_weight
    if problem.fixed is not None:  # what the target holds rigid weighs RIGID_WEIGHT bones
        rigid = np.isfinite(problem.fixed) & (problem.counts != 2)
        W[rigid] *= RIGID_WEIGHT * bone_weight
        W[np.isfinite(problem.fixed) & (problem.counts == 2)] *= RIGID_WEIGHT
    anchors, mu = None, None
    if anchor > 0:
        anchors, mu = copy_pts, anchor
        if planted is not None and foot_weight > 0:
            anchors, mu = planted_anchors(postures.copy, planted, problem, anchor=anchor, foot_weight=foot_weight,
                                          strength=foot_strength, blend_frames=foot_blend_frames)
        mode = "warm_start" if start == "warm" else "start"
    else:
        mode = "warm" if start == "warm" else "start"
    if release:
        postures.copy = None
    cw = inv_tau = None
    touches = problem.touches
    if contact_weight > 0:
        cw = np.where(problem.counts >= 4, contact_weight, 0.0)
        inv_tau = np.divide(1.0, problem.tau1, out=np.zeros_like(problem.tau1), where=problem.tau1 > 0)
        if touches is not None:  # a touch is told as the touch ratio is (Touches.scale)
            inv_tau = np.where(touches.pairs, touches.scale, inv_tau)
    comp = _components(pm.point_parents)
    body = comp == (np.bincount(comp).argmax() if comp.size else 0)
    ratio, fixed = problem.ratio, problem.fixed
    if not body.all():
        keep = np.flatnonzero(body)
        pair = np.ix_(keep, keep)
        src_pts, W, ratio = np.ascontiguousarray(src_pts[:, keep]), W[pair], ratio[pair]
        if fixed is not None:
            fixed = fixed[pair]
        if cw is not None:
            cw, inv_tau = cw[pair], inv_tau[pair]
        if touches is not None:
            touches = dataclasses.replace(touches, pairs=touches.pairs[pair], scale=touches.scale[pair])
        if anchors is not None:
            anchors = np.ascontiguousarray(anchors[:, keep])
        if isinstance(mu, np.ndarray):
            mu = np.ascontiguousarray(mu[:, keep])
    if fixed is not None:
        ratio, fixed = _fold_fixed(src_pts, ratio, fixed)
    turn = None
    if anchors is not None and hips is not None and body[list(hips)].all():
        at = np.cumsum(body) - 1  # a point's index among the main body's
        turn = ((int(at[hips[0]]), int(at[hips[1]])), float(np.radians(TURN_LIMIT)), TURN_WEIGHT * bone_weight)
    return SolveInput(src_pts, ratio, W, mode, anchors, mu, cw, inv_tau, body, copy_pts, fixed, touches,
                      float(temporal_weight), turn)


def _fold_fixed(src_pts: np.ndarray, ratio: np.ndarray, fixed: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Fixed target distances of pairs whose source distance is constant too (a bone, or two
    bones from one joint, in the source as in the target) folded into their ratio (fixed / the
    source's distance): the solver then needs no per-frame distances (an (F, pairs) array) for
    them. Returns the ratio (m, m) and what is left fixed (None when nothing is)."""
    u, v = np.nonzero(np.triu(np.isfinite(fixed), 1))
    if u.size == 0 or src_pts.shape[0] == 0:
        return ratio, None
    d0, lo, hi = np.empty(u.size), np.empty(u.size), np.empty(u.size)
    for k in range(u.size):  # pair by pair: no (F, pairs, 3) temporary
        d = np.linalg.norm(src_pts[:, u[k]] - src_pts[:, v[k]], axis=-1)  # (F,)
        d0[k], lo[k], hi[k] = d[0], d.min(), d.max()
    scale = max(float(hi.max()), 1e-300)
    still = (hi - lo <= 1e-9 * scale) & (d0 > 1e-9 * scale)
    ratio, fixed = ratio.copy(), fixed.copy()
    r = fixed[u[still], v[still]] / d0[still]
    ratio[u[still], v[still]] = ratio[v[still], u[still]] = r
    fixed[u[still], v[still]] = fixed[v[still], u[still]] = np.nan
    return ratio, (fixed if np.isfinite(fixed).any() else None)


@dataclass
class Solution:
    """The solved postures, with what placement needs of the problem.

    Attributes
    ----------
    points : ndarray, shape (F, m, 3)
        Solved points of the main body.
    body : ndarray, shape (n,), bool
        Which of the n points they are.
    reference : ndarray, shape (F, n, 3)
        Rotation copy's points.
    iterations : ndarray, shape (F,), int
    stress : ndarray, shape (F,)
        Weighted stress of each solved frame.
    converged : ndarray, shape (F,), bool
    """

    points: np.ndarray
    body: np.ndarray
    reference: np.ndarray
    iterations: np.ndarray
    stress: np.ndarray
    converged: np.ndarray


def _warm_up(setup: SolveInput) -> int:
    """Frames each thread's chunk solves (and drops) before its own (the solver's ``overlap``):
    10, or three time constants of the temporal pull on the points only the anchors hold, so a
    chunk's start joins the serial solution."""
    mu = np.asarray(setup.anchor_weight if setup.anchor_weight is not None else 0.0)
    least = float(mu[mu > 0].min()) if np.any(mu > 0) else 0.0
    if setup.temporal_weight <= 0 or least <= 0:
        return 10
    return max(10, int(np.ceil(3.0 * setup.temporal_weight / least)))


def solve(setup: SolveInput, *, method: str = "spectral", tol: float = 1e-5, max_iter: int = 2000,
          n_jobs: int = 1, overwrite: bool = False, both_ways: bool = False) -> Solution:
    """Solve every frame (see :func:`~mocap_retarget.method.solver.solve_sequence`).

    Parameters
    ----------
    setup : SolveInput
    method : {'spectral', 'lbfgs'}
    tol : float
        Relative gradient tolerance.
    max_iter : int
        Iteration cap per frame (then the other method finishes it).
    n_jobs : int
        Threads, each solving a contiguous chunk of frames warm-started inside.
    overwrite : bool
        Centre ``setup.source`` and ``setup.anchors`` in place (each frame about its first point)
        instead of centred copies, and drop them from ``setup`` when solved: for a caller that
        needs them no more (the pipeline), two (F, m, 3) arrays fewer. Same solution.
    both_ways : bool
        Also solve the clip from its last frame back to its first (each frame warm-started from
        the next) and, on each stretch between frames where the two solutions meet, keep the one
        of clearly lower stress (:func:`_two_ways`): a warm start that follows one local minimum
        until it jumps to a deeper one (the Bandai bow onto H36M's rig: the stress climbs from
        0.065 to 0.076 and falls to 0.059 in two frames, the wrists dipping 0.03 of the stature
        towards the pelvis and back) is replaced by the solution that was in the deeper one all
        along. Twice the solve's time.

    Returns
    -------
    Solution

    Notes
    -----
    Each frame is solved about its first point (the source's for the distances, the anchors'
    for the posture) and moved back, so where the clip is in the world (300 units from its
    origin, or at it) changes no rounding of the solve.
    """
    F = setup.source.shape[0]
    back = _backwards(setup, method=method, tol=tol, max_iter=max_iter, n_jobs=n_jobs) if both_ways and F > 2 else None
    if overwrite:
        (src, centre), start = _centre(setup.source), None
        if setup.anchors is not None:  # (rotation copy's points themselves without a foot lock: not in place)
            start, centre = _centre(setup.anchors.copy() if np.may_share_memory(setup.anchors, setup.reference)
                                    else setup.anchors)
        setup.source = setup.anchors = None
    else:
        src = setup.source - setup.source[:, :1]
        start, centre = (None, setup.source[:, :1]) if setup.anchors is None else (
            setup.anchors - setup.anchors[:, :1], setup.anchors[:, :1])
    sol = solver.solve_sequence(src, setup.ratio, setup.weights, tol=tol, max_iter=max_iter, method=method,
                                n_jobs=n_jobs, start=start, anchor_weight=setup.anchor_weight,
                                mode=setup.mode, contact_weight=setup.contact_weight, inv_tau=setup.inv_tau,
                                fixed=setup.fixed, temporal_weight=setup.temporal_weight,
                                overlap=_warm_up(setup), **_touch_args(setup.touches), **_turn_args(setup.turn))
    del src, start
    X = sol.X
    X += centre  # in place: X is the solver's own
    out = Solution(X, setup.body, setup.reference, sol.iterations, sol.stress, sol.converged)
    if back is not None:
        take = _two_ways(X, sol.stress, back.points, back.stress)
        X[take] = back.points[take]
        out.stress = np.where(take, back.stress, out.stress)
        out.converged = np.where(take, back.converged, out.converged)
        out.iterations = np.where(take, back.iterations, out.iterations)
    return out


#: :func:`_two_ways`: the two solutions meet on a frame where no point of one is further than
#: this (times the posture's RMS radius) from the other's
MEET = 1e-3
#: :func:`_two_ways`: the backward solution is kept on a stretch where its mean stress is below
#: this times the forward one's
DEEPER = 0.95


def _backwards(setup: SolveInput, **kw) -> Solution:
    """:func:`solve` of the clip's frames in reverse order, returned in the clip's order."""
    F = setup.source.shape[0]

    def rev(a):
        return np.ascontiguousarray(a[::-1]) if isinstance(a, np.ndarray) and a.ndim >= 2 and a.shape[0] == F else a

    back = dataclasses.replace(setup, source=rev(setup.source), anchors=rev(setup.anchors),
                               anchor_weight=rev(setup.anchor_weight), reference=None)
    sol = solve(back, overwrite=True, **kw)
    return Solution(np.ascontiguousarray(sol.points[::-1]), sol.body, None, sol.iterations[::-1], sol.stress[::-1],
                    sol.converged[::-1])


def _two_ways(X: np.ndarray, stress: np.ndarray, Xb: np.ndarray, stress_b: np.ndarray) -> np.ndarray:
    """Frames (F,) bool on which the backward solution ``Xb`` (F, m, 3) replaces the forward one
    ``X``: the clip is cut on the frames where the two meet (:data:`MEET`; of each run of such
    frames, the closest), so a change of solution moves no point further than that, and each
    piece between cuts takes the backward solution where its mean stress is below
    :data:`DEEPER` times the forward one's (a warm start kept in a shallower local minimum).

    >>> X = np.zeros((6, 2, 3)); X[:, 1, 0] = 1.0
    >>> Xb = X.copy(); Xb[:3, 1, 1] = 0.5
    >>> _two_ways(X, np.array([2.0, 2, 2, 1, 1, 1]), Xb, np.array([1.0, 1, 1, 1, 1, 1])).tolist()
    [True, True, True, False, False, False]
    """
    F = stress.size
    radius = np.sqrt(((X - X.mean(axis=1, keepdims=True)) ** 2).sum(axis=-1).mean())
    gap = np.linalg.norm(Xb - X, axis=-1).max(axis=1)
    meet = gap <= MEET * radius
    cuts, f = [0], 0
    while f < F:
        if meet[f]:
            e = f
            while e < F and meet[e]:
                e += 1
            cuts.append(f + int(np.argmin(gap[f:e])))
            f = e
        else:
            f += 1
    cuts.append(F)
    take = np.zeros(F, dtype=bool)
    for s, e in zip(cuts[:-1], cuts[1:]):
        if e > s and stress_b[s:e].mean() < DEEPER * stress[s:e].mean():
            take[s:e] = True
    return take


def _centre(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``points - points[:, :1]`` computed in ``points`` itself (the same values), and the first
    point's positions before, (F, 1, 3)."""
    centre = points[:, :1].copy()
    points -= centre
    return points, centre


def _touch_args(touches: Touches | None) -> dict:
    """The solver's keywords of the touches (none without)."""
    if touches is None:
        return {}
    return {"touch_ratio": np.where(touches.pairs, touches.ratio, 0.0), "touch_scale": touches.scale,
            "touch_range": touches.range}


def _turn_args(turn) -> dict:
    """The solver's keywords of the turn guard (none without)."""
    if turn is None:
        return {}
    return {"turn_points": turn[0], "turn_limit": turn[1], "turn_weight": turn[2]}


def _components(parents: np.ndarray) -> np.ndarray:
    """Component (tree) index of each node of a forest, shape (n,)."""
    comp = np.empty(parents.size, dtype=np.int64)
    k = 0
    for i, p in enumerate(parents):
        if p < 0:
            comp[i] = k
            k += 1
        else:
            comp[i] = comp[p]
    return comp

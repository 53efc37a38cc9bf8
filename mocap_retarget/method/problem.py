"""Stages 2 and 5: the distance problem of the two skeletons, and its per-frame solve.

:func:`distance_problem` is the paper's set-up for a source/target pair (tree paths, path lengths
tau, priorities pi, on points: joints joined by zero-length bones merged, links that move over
time cut from the tree). :func:`solve_input` turns it and the reference postures into the
weighted problem each frame solves (bone and contact priorities, anchors at rotation copy with the
planted feet held, only the main body), and :func:`solve` runs the solver over every frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.skeleton import Skeleton
from . import distances, solver
from ..rig.analysis import SourceAnalysis, bone_lengths
from .contacts import FootContacts
from .feet import planted_anchors
from ..rig.reference import Postures
from ..rig.sides import ProblemTrees

__all__ = ["distance_problem", "pose_problem", "SolveInput", "solve_input", "Solution", "solve", "RIGID_WEIGHT"]

#: the pairs the target holds rigid (bones, two bones from one joint) weigh this many times a
#: bone: no posture of the target changes them
RIGID_WEIGHT = 1.0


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


def solve_input(problem: distances.DistanceProblem, postures: Postures, planted: FootContacts | None, *,
                anchor: float, bone_weight: float, contact_weight: float, start: str,
                foot_weight: float, foot_strength: float, foot_blend_frames: float,
                release: bool = False) -> SolveInput:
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
    if contact_weight > 0:
        cw = np.where(problem.counts >= 4, contact_weight, 0.0)
        inv_tau = np.divide(1.0, problem.tau1, out=np.zeros_like(problem.tau1), where=problem.tau1 > 0)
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
        if anchors is not None:
            anchors = np.ascontiguousarray(anchors[:, keep])
        if isinstance(mu, np.ndarray):
            mu = np.ascontiguousarray(mu[:, keep])
    if fixed is not None:
        ratio, fixed = _fold_fixed(src_pts, ratio, fixed)
    return SolveInput(src_pts, ratio, W, mode, anchors, mu, cw, inv_tau, body, copy_pts, fixed)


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


def solve(setup: SolveInput, *, method: str = "spectral", tol: float = 1e-5, max_iter: int = 2000,
          n_jobs: int = 1, overwrite: bool = False) -> Solution:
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

    Returns
    -------
    Solution

    Notes
    -----
    Each frame is solved about its first point (the source's for the distances, the anchors'
    for the posture) and moved back, so where the clip is in the world (300 units from its
    origin, or at it) changes no rounding of the solve.
    """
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
                                fixed=setup.fixed)
    del src, start
    X = sol.X
    X += centre  # in place: X is the solver's own
    return Solution(X, setup.body, setup.reference, sol.iterations, sol.stress, sol.converged)


def _centre(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``points - points[:, :1]`` computed in ``points`` itself (the same values), and the first
    point's positions before, (F, 1, 3)."""
    centre = points[:, :1].copy()
    points -= centre
    return points, centre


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

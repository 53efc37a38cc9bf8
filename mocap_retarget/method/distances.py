"""Skeleton-independent distance matrices (Mucherino et al. 2017, Section II).

Everything here is pure numpy and batched over frames.  Conventions:

* A skeleton is a forest given by ``parents`` (J,) int with ``-1`` for roots and
  ``parents[j] < j`` for every non-root joint.
* ``bone_lengths`` (J,) float is the length of the bone that *ends* at joint ``j``
  (the bone from ``parents[j]`` to ``j``); roots have no bone and their entry is
  ignored (treated as 0).
* ``|P_uv|`` ("counts") is the number of joints on the tree path from ``u`` to ``v``
  (1 on the diagonal, 2 for a bone, 0 for pairs in different trees of a forest,
  which are *unreachable*).
* ``tau_uv`` is the sum of bone lengths along that path (0 on the diagonal and
  for unreachable pairs).

Zero-length bones make ``tau`` vanish between distinct joints, so the distance
problem is posed on *points*: every joint whose bone has (near) zero length in
either skeleton is merged into its parent's point (:func:`merge_points`).
:func:`build_problem` does the whole set-up for a source/target pair.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.arrays import nanmedian_columns, unique_ints

__all__ = [
    "PointModel",
    "DistanceProblem",
    "ancestor_matrix",
    "tree_paths",
    "path_weights",
    "reachable",
    "merge_points",
    "pairwise_distances",
    "normalized_distances",
    "priorities",
    "target_distances",
    "build_problem",
    "build_mapped_problem",
    "rigid_distances",
]


def _check_parents(parents) -> np.ndarray:
    p = np.asarray(parents, dtype=np.int64).reshape(-1)
    idx = np.arange(p.size)
    bad = (p >= idx) | (p < -1)
    if np.any(bad):
        j = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"parents[{j}] = {int(p[j])}: every parent must be -1 or a smaller joint index"
        )
    return p


def ancestor_matrix(parents) -> np.ndarray:
    """Ancestor-or-self indicator matrix.

    Parameters
    ----------
    parents : (J,) int array
        Parent of each joint, -1 for roots, ``parents[j] < j``.

    Returns
    -------
    A : (J, J) bool array
        ``A[j, k]`` is True when ``k`` is ``j`` or an ancestor of ``j``.
    """
    p = _check_parents(parents)
    J = p.size
    A = np.zeros((J, J), dtype=bool)
    for j in range(J):  # loop over joints only
        if p[j] >= 0:
            A[j] = A[p[j]]
        A[j, j] = True
    return A


def tree_paths(parents) -> np.ndarray:
    """Number of joints on the tree path between every pair of joints.

    Parameters
    ----------
    parents : (J,) int array
        Parent of each joint, -1 for roots (several roots = a forest).

    Returns
    -------
    counts : (J, J) int64 array
        ``|P_uv|``: 1 on the diagonal, 2 for a bone, ``depth_u + depth_v -
        2 depth_lca + 1`` in general, and 0 for pairs in different trees.
    """
    A = ancestor_matrix(parents).astype(np.int64)
    common = A @ A.T  # number of common ancestors = depth(lca) + 1, 0 if no lca
    a = np.diag(common)  # depth + 1
    counts = a[:, None] + a[None, :] - 2 * common + 1
    counts[common == 0] = 0
    return counts


def reachable(parents) -> np.ndarray:
    """(J, J) bool array: True when ``u`` and ``v`` are in the same tree."""
    A = ancestor_matrix(parents).astype(np.int64)
    return (A @ A.T) > 0


def path_weights(parents, bone_lengths) -> np.ndarray:
    """Sum of bone lengths along the tree path between every pair of joints.

    Computed as ``tau_uv = r_u + r_v - 2 r_lca(u,v)`` with ``r`` the distance
    from the root along the tree; no loop over pairs.

    Parameters
    ----------
    parents : (J,) int array
        Parent of each joint, -1 for roots.
    bone_lengths : (J,) float array
        Length of the bone ending at each joint (root entries are ignored).

    Returns
    -------
    tau : (J, J) float64 array
        Symmetric, >= 0, exactly 0 on the diagonal and for unreachable pairs.
    """
    p = _check_parents(parents)
    bl = np.asarray(bone_lengths, dtype=np.float64).reshape(-1)
    if bl.shape != p.shape:
        raise ValueError(f"bone_lengths has shape {bl.shape}, expected {p.shape}")
    if not np.all(np.isfinite(bl)):
        raise ValueError("bone_lengths must be finite")
    bl = np.where(p >= 0, np.abs(bl), 0.0)
    A = ancestor_matrix(p)
    Af = A.astype(np.float64)
    r = Af @ bl  # distance from the root
    r_lca = (Af * bl[None, :]) @ Af.T  # sum of bone lengths over common ancestors
    tau = r[:, None] + r[None, :] - 2.0 * r_lca
    tau = np.maximum(tau, 0.0)
    tau = 0.5 * (tau + tau.T)
    Ai = A.astype(np.int64)
    tau[(Ai @ Ai.T) == 0] = 0.0
    np.fill_diagonal(tau, 0.0)
    return tau


@dataclass
class PointModel:
    """Joints merged into points (joints linked by zero-length bones coincide).

    Attributes
    ----------
    joint_point : (J,) int64
        Point index of each joint.
    point_joint : (n,) int64
        Representative joint of each point: the topmost joint of its group
        (the one whose own bone is non-zero, or a root).  Sorted increasingly,
        so ``point_parents[i] < i``.
    point_parents : (n,) int64
        Tree over points (-1 for roots).
    joint_parents : (J,) int64
        The original joint tree.
    merged : (J,) bool
        True for joints merged into their parent's point.
    """

    joint_point: np.ndarray
    point_joint: np.ndarray
    point_parents: np.ndarray
    joint_parents: np.ndarray
    merged: np.ndarray

    @property
    def n_points(self) -> int:
        return int(self.point_joint.size)

    @property
    def n_joints(self) -> int:
        return int(self.joint_point.size)

    def to_points(self, X: np.ndarray) -> np.ndarray:
        """Joint positions (..., J, 3) -> point positions (..., n, 3) (representative joints)."""
        X = np.asarray(X)
        if X.shape[-2] != self.n_joints:
            raise ValueError(f"expected {self.n_joints} joints on axis -2, got shape {X.shape}")
        return X[..., self.point_joint, :]

    def to_joints(self, P: np.ndarray) -> np.ndarray:
        """Point positions (..., n, 3) -> joint positions (..., J, 3) (each point copied to its joints)."""
        P = np.asarray(P)
        if P.shape[-2] != self.n_points:
            raise ValueError(f"expected {self.n_points} points on axis -2, got shape {P.shape}")
        return P[..., self.joint_point, :]

    def point_matrix(self, M: np.ndarray) -> np.ndarray:
        """Restrict a joint-pair matrix (..., J, J) to the representative joints (..., n, n)."""
        M = np.asarray(M)
        return M[..., self.point_joint[:, None], self.point_joint[None, :]]


def _default_tol(*bone_lengths) -> float:
    scale = 0.0
    for bl in bone_lengths:
        if bl is not None and np.size(bl):
            scale = max(scale, float(np.max(np.abs(bl))))
    return 1e-6 * (scale if scale > 0 else 1.0)


def merge_points(parents, bone_lengths_a, bone_lengths_b=None, tol: float | None = None) -> PointModel:
    """Merge joints whose bone has (near) zero length in either skeleton.

    Parameters
    ----------
    parents : (J,) int array
        Parent of each joint, -1 for roots.
    bone_lengths_a, bone_lengths_b : (J,) float arrays
        Bone lengths in the source and (optionally) target skeleton.
    tol : float, optional
        A bone with ``|length| <= tol`` in either skeleton is zero-length.
        Default ``1e-6 * max |bone length|``: positions computed in float32
        (bvhio) leave zero-OFFSET bones at ~5e-8 of the largest bone.

    Returns
    -------
    PointModel
    """
    p = _check_parents(parents)
    J = p.size
    bla = np.abs(np.asarray(bone_lengths_a, dtype=np.float64).reshape(-1))
    if bla.shape != (J,):
        raise ValueError(f"bone_lengths_a has shape {bla.shape}, expected {(J,)}")
    blb = None
    if bone_lengths_b is not None:
        blb = np.abs(np.asarray(bone_lengths_b, dtype=np.float64).reshape(-1))
        if blb.shape != (J,):
            raise ValueError(f"bone_lengths_b has shape {blb.shape}, expected {(J,)}")
    if tol is None:
        tol = _default_tol(bla, blb)
    zero = bla <= tol
    if blb is not None:
        zero |= blb <= tol
    merged = zero & (p >= 0)
    rep = np.arange(J)
    for j in range(J):  # loop over joints: parents come first
        if merged[j]:
            rep[j] = rep[p[j]]
    point_joint = np.flatnonzero(~merged).astype(np.int64)
    lookup = -np.ones(J, dtype=np.int64)
    lookup[point_joint] = np.arange(point_joint.size)
    joint_point = lookup[rep]
    pp = p[point_joint]
    point_parents = np.where(pp >= 0, joint_point[np.maximum(pp, 0)], -1).astype(np.int64)
    return PointModel(
        joint_point=joint_point.astype(np.int64),
        point_joint=point_joint,
        point_parents=point_parents,
        joint_parents=p,
        merged=merged,
    )


def pairwise_distances(X: np.ndarray) -> np.ndarray:
    """Euclidean distances between all pairs of points.

    Parameters
    ----------
    X : (F, n, 3) or (n, 3) float array

    Returns
    -------
    d : (F, n, n) float64 array (a leading axis of 1 is added for (n, 3) input)
    """
    X = np.asarray(X, dtype=np.float64)
    if X.ndim == 2:
        X = X[None]
    if X.ndim != 3:
        raise ValueError(f"X must have shape (F, n, dim) or (n, dim), got {X.shape}")
    d2 = np.zeros((X.shape[0], X.shape[1], X.shape[1]))
    for k in range(X.shape[2]):  # avoid an (F, n, n, 3) temporary
        c = X[:, :, k]
        diff = c[:, :, None] - c[:, None, :]
        d2 += diff * diff
    return np.sqrt(d2)


def normalized_distances(X: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Skeleton-independent distance matrix ``D_uv = ||x_u - x_v|| / tau_uv``.

    Parameters
    ----------
    X : (F, n, 3) or (n, 3) float array
        Point positions.
    tau : (n, n) float array
        Path weights (:func:`path_weights`).

    Returns
    -------
    D : (F, n, n) float64 array
        0 on the diagonal and wherever ``tau <= 0`` (zero-length paths,
        unreachable pairs); never NaN or inf for finite input.  Give those
        pairs priority 0.
    """
    d = pairwise_distances(X)
    tau = np.asarray(tau, dtype=np.float64)
    if tau.shape != d.shape[1:]:
        raise ValueError(f"tau has shape {tau.shape}, expected {d.shape[1:]}")
    ok = tau > 0
    safe = np.where(ok, tau, 1.0)
    D = np.where(ok, d / safe, 0.0)
    idx = np.arange(D.shape[1])
    D[:, idx, idx] = 0.0
    return D


def priorities(counts_a: np.ndarray, counts_b: np.ndarray | None = None) -> np.ndarray:
    """Priority levels ``pi_uv = (|Pmax| - |P_uv| + 2) / |Pmax|``.

    Parameters
    ----------
    counts_a : (n, n) int array
        ``|P_uv|`` on the source skeleton (:func:`tree_paths`); it gives the
        per-pair ``|P_uv|``.
    counts_b : (n, n) int array, optional
        ``|P_uv|`` on the target skeleton; only used for ``|Pmax|``, the
        longest path over both skeletons.

    Returns
    -------
    pi : (n, n) float64 array
        1 for bones, ``2/|Pmax|`` for the farthest pairs, 0 on the diagonal and
        for unreachable pairs (count 0).
    """
    ca = np.asarray(counts_a, dtype=np.int64)
    pmax = int(ca.max()) if ca.size else 0
    if counts_b is not None:
        cb = np.asarray(counts_b, dtype=np.int64)
        if cb.size:
            pmax = max(pmax, int(cb.max()))
    pi = np.zeros(ca.shape, dtype=np.float64)
    if pmax < 2:
        return pi
    ok = ca >= 2
    pi[ok] = (pmax - ca[ok] + 2) / pmax
    return pi


def target_distances(D: np.ndarray, tau2: np.ndarray) -> np.ndarray:
    """Target distances ``delta = tau2 * D``.

    Parameters
    ----------
    D : (F, n, n) or (n, n) float array
    tau2 : (n, n) float array

    Returns
    -------
    delta : same shape as ``D``
    """
    return np.asarray(D, dtype=np.float64) * np.asarray(tau2, dtype=np.float64)


@dataclass
class DistanceProblem:
    """Everything the solver needs for a source/target skeleton pair, on points.

    Attributes
    ----------
    points : PointModel
    counts : (n, n) int64  ``|P_uv|`` on the point tree (0 = unreachable)
    tau1, tau2 : (n, n) float64  path weights on source / target
    ratio : (n, n) float64  ``tau2 / tau1`` (0 where ``tau1 == 0``); the target
        distances of a frame are ``delta = ratio * ||x_u - x_v||`` of the source.
    pi : (n, n) float64  priorities (0 on the diagonal, for unreachable and
        zero-weight pairs)
    source_joints, target_joints : (K,) int64 or None
        On two skeletons with other trees (:func:`build_mapped_problem`), the joints
        the points stand for on each side (None: the same joints, every one).
    fixed : (n, n) float64 or None
        Target distances the target skeleton holds rigid whatever the source does
        (NaN elsewhere; :func:`build_mapped_problem`).
    rescaled : bool
        On two skeletons with other trees: the target is the source's skeleton re-expressed, body
        parts rescaled (:func:`build_mapped_problem` kept the path ratios).
    touches : Touches or None
        On another rig: what a touch of the source is on the target (the pairs that may touch,
        the ratio they take while they do: :func:`mocap_retarget.method.problem.with_touches`);
        None: every pair keeps ``ratio``.
    """

    points: PointModel
    counts: np.ndarray
    tau1: np.ndarray
    tau2: np.ndarray
    ratio: np.ndarray
    pi: np.ndarray
    source_joints: np.ndarray | None = None
    target_joints: np.ndarray | None = None
    fixed: np.ndarray | None = None
    rescaled: bool = False
    touches: object = None

    @property
    def n_points(self) -> int:
        return self.points.n_points

    def source_points(self, X: np.ndarray) -> np.ndarray:
        """Source joint positions (..., J_src, 3) -> point positions (..., n, 3)."""
        return self.points.to_points(X if self.source_joints is None else X[..., self.source_joints, :])

    def target_points(self, X: np.ndarray) -> np.ndarray:
        """Target joint positions (..., J_tgt, 3) -> point positions (..., n, 3)."""
        return self.points.to_points(X if self.target_joints is None else X[..., self.target_joints, :])

    def taken_source_points(self, X: np.ndarray) -> np.ndarray:
        """:meth:`source_points` as a new C-contiguous array (``np.take``: one gather, where the
        indexing's result would be copied again to be made contiguous)."""
        idx = self.points.point_joint if self.source_joints is None else self.source_joints[self.points.point_joint]
        return np.take(np.asarray(X), idx, axis=-2)

    def taken_target_points(self, X: np.ndarray) -> np.ndarray:
        """:meth:`target_points` as a new C-contiguous array (see :meth:`taken_source_points`)."""
        idx = self.points.point_joint if self.target_joints is None else self.target_joints[self.points.point_joint]
        return np.take(np.asarray(X), idx, axis=-2)

    def target_point_of(self, n_target_joints: int) -> np.ndarray:
        """Point of each target joint, shape (J_tgt,) (-1 for a joint the source does not share)."""
        if self.target_joints is None:
            return self.points.joint_point
        out = np.full(n_target_joints, -1, dtype=np.int64)
        out[self.target_joints] = self.points.joint_point
        return out

    def target_distances(self, src_points: np.ndarray) -> np.ndarray:
        """``delta`` (F, n, n) for source point positions (F, n, 3) or (n, 3)."""
        return self.ratio * pairwise_distances(src_points)

    def normalized_distances(self, src_points: np.ndarray) -> np.ndarray:
        """``D`` (F, n, n) for source point positions."""
        return normalized_distances(src_points, self.tau1)


def build_problem(parents, src_bone_lengths, tgt_bone_lengths, tol: float | None = None,
                  counts_b=None) -> DistanceProblem:
    """Build the point model, path weights, ratio and priorities for a pair of skeletons.

    Parameters
    ----------
    parents : (J,) int array
        Joint tree shared by both skeletons (-1 roots; a forest is allowed,
        pairs in different trees get priority 0 and are left unconstrained).
    src_bone_lengths, tgt_bone_lengths : (J,) float arrays
        Bone lengths (bone ending at each joint) of source and target.
    tol : float, optional
        Zero-length tolerance for merging (see :func:`merge_points`).
    counts_b : (n, n) int array, optional
        Path counts of a differently shaped target, for ``|Pmax|`` only.

    Returns
    -------
    DistanceProblem
    """
    p = _check_parents(parents)
    pm = merge_points(p, src_bone_lengths, tgt_bone_lengths, tol=tol)
    tau1 = pm.point_matrix(path_weights(p, src_bone_lengths))
    tau2 = pm.point_matrix(path_weights(p, tgt_bone_lengths))
    counts = tree_paths(pm.point_parents)
    ok = (tau1 > 0) & (tau2 > 0) & (counts >= 2)
    ratio = np.where(ok, tau2 / np.where(tau1 > 0, tau1, 1.0), 0.0)
    pi = np.where(ok, priorities(counts, counts_b), 0.0)
    return DistanceProblem(points=pm, counts=counts, tau1=tau1, tau2=tau2, ratio=ratio, pi=pi)


def build_mapped_problem(src_parents, src_bone_lengths, tgt_parents, tgt_bone_lengths, src_index, tgt_index,
                         tol: float | None = None, tgt_offsets=None, src_poses=None, tgt_poses=None) -> DistanceProblem:
    """The distance problem of two skeletons with other trees, on the joints they share.

    The K shared joints are the pairs ``(src_index[k], tgt_index[k])``. Path lengths are each
    skeleton's own: ``tau1`` between two pairs' source joints on the source tree, ``tau2``
    between their target joints on the target tree, so a chain of three spine joints in one and
    one in the other still compares the whole chain. ``|P_uv|`` (priorities, bones) is counted on
    the tree the target's induces on the shared joints (each pair's parent is the pair of its
    nearest shared ancestor). Pairs joined by a zero-length path in the target are merged into
    one point; a pair whose path from its shared parent has zero length in the source only is
    left out (the source does not say where that bone points: the target's fit places it); pairs
    in different trees of either forest get no priority.

    Parameters
    ----------
    src_parents, tgt_parents : (J_src,), (J_tgt,) int arrays
        The two trees (-1 roots; links that move over time cut, as in :func:`build_problem`).
    src_bone_lengths, tgt_bone_lengths : (J_src,), (J_tgt,) float arrays
    src_index, tgt_index : (K,) int arrays
        The shared joints, in any order.
    tol : float, optional
        Zero-length tolerance (see :func:`merge_points`).
    tgt_offsets : (J_tgt, 3) float array, optional
        The target's offsets: pairs it holds rigid (a bone; two bones from one joint) get its own
        distance as a fixed target (:attr:`DistanceProblem.fixed`), since no posture of the target
        changes it whatever the source's shape there (another rig's pelvis is its own triangle).
    src_poses, tgt_poses : (P, J_src, 3), (P, J_tgt, 3) float arrays, optional
        Frames of the source and the same frames of its rotation copy on the target (the target
        posed as the source, bone by bone). With them each pair's ratio is the median over those
        frames of the ratio of its two distances, rather than the ratio of the path lengths: the
        same where the paths are straight, and right where one skeleton's path bends where the
        other's does not (a Biovision collar rising from a low chest joint, a CMU one starting at
        its chest). Only frames where the pair is well apart in the source count (normalized
        distance above 0.25, so contacts keep the path ratio and stay contacts), and only pairs
        apart in a fifth of them or more take it.

    Returns
    -------
    DistanceProblem
        On the shared joints, in the target's file order (``source_joints``, ``target_joints``:
        the pairs' joint indices, so :meth:`DistanceProblem.source_points` and
        :meth:`DistanceProblem.target_points` take whole postures of either skeleton).

    Examples
    --------
    >>> import numpy as np
    >>> from mocap_retarget.method.distances import build_mapped_problem
    >>> # a 3-joint chain (root, mid, tip) onto a 2-joint one, tips paired: the whole chain is one bone
    >>> p = build_mapped_problem([-1, 0, 1], [0, 1, 1], [-1, 0], [0, 3], [0, 2], [0, 1])
    >>> float(p.tau1[0, 1]), float(p.tau2[0, 1]), float(p.ratio[0, 1])
    (2.0, 3.0, 1.5)
    """
    sp, tp = _check_parents(src_parents), _check_parents(tgt_parents)
    si = np.asarray(src_index, dtype=np.int64).reshape(-1)
    ti = np.asarray(tgt_index, dtype=np.int64).reshape(-1)
    if si.shape != ti.shape or unique_ints(ti).size != ti.size or unique_ints(si).size != si.size:
        raise ValueError("src_index and tgt_index must pair distinct joints one to one")
    order = np.argsort(ti, kind="stable")  # target file order: parents come first
    si, ti = si[order], ti[order]
    tau_s_all = path_weights(sp, src_bone_lengths)
    tau_t_all = path_weights(tp, tgt_bone_lengths)
    reach_s, reach_t = reachable(sp), reachable(tp)
    if tol is None:
        tol = _default_tol(src_bone_lengths, tgt_bone_lengths)
    while True:
        tau_s, tau_t = tau_s_all[np.ix_(si, si)], tau_t_all[np.ix_(ti, ti)]
        reach = reach_s[np.ix_(si, si)] & reach_t[np.ix_(ti, ti)]
        parents = _induced_parents(tp, ti, reach)
        idx = np.arange(ti.size)
        has = parents >= 0
        edge_s = np.where(has, tau_s[idx, np.maximum(parents, 0)], 0.0)
        edge_t = np.where(has, tau_t[idx, np.maximum(parents, 0)], 0.0)
        # a pair where the source's two joints coincide but the target's do not (CMU's collar
        # starts where its chest is, a Biovision collar is a bone): the source says nothing of
        # that bone's direction, so the pair is left out and the target places it by the fit
        lost = has & (edge_s <= tol) & (edge_t > tol)
        if not lost.any():
            break
        si, ti = si[~lost], ti[~lost]
    pm = merge_points(parents, edge_s, edge_t, tol=tol)
    tau1, tau2 = pm.point_matrix(tau_s), pm.point_matrix(tau_t)
    counts = tree_paths(pm.point_parents)
    ok = (tau1 > 0) & (tau2 > 0) & (counts >= 2) & pm.point_matrix(reach)
    ratio = np.where(ok, tau2 / np.where(tau1 > 0, tau1, 1.0), 0.0)
    rescaled = _rescaled_copy(has, edge_s, edge_t, tol)
    if src_poses is not None and tgt_poses is not None and not rescaled and len(src_poses) > 0:
        ds = pairwise_distances(np.asarray(src_poses, dtype=np.float64)[:, si[pm.point_joint]])
        dt = pairwise_distances(np.asarray(tgt_poses, dtype=np.float64)[:, ti[pm.point_joint]])
        apart = ok & (ds > 0.25 * tau1)  # (P, n, n): frames where the pair is well apart
        r = np.where(apart, dt / np.where(apart, ds, 1.0), np.nan)
        enough = apart.mean(axis=0) >= 0.2
        ratio = ratio.copy()
        ratio[enough] = nanmedian_columns(r[:, enough])
    pi = np.where(ok, priorities(counts), 0.0)
    fixed = rigid_distances(tp, tgt_bone_lengths, ti[pm.point_joint], tgt_offsets)
    fixed[~ok] = np.nan
    return DistanceProblem(points=pm, counts=counts, tau1=tau1, tau2=tau2, ratio=ratio, pi=pi,
                           source_joints=si, target_joints=ti, fixed=fixed, rescaled=rescaled)


#: a target whose bones are the source's times at most this many factors is the source's skeleton
#: rescaled by body part (what ``--scale`` makes): its pairs keep the path ratio
RESCALED_FACTORS = 7


def _rescaled_copy(has: np.ndarray, edge_s: np.ndarray, edge_t: np.ndarray, tol: float) -> bool:
    """Whether every edge of the shared tree (each pair to its shared parent, lengths along each
    skeleton's path) is the source's times one of at most :data:`RESCALED_FACTORS` factors: the
    target is then the source's own skeleton re-expressed (renamed, rest swung, split bones) with
    body parts rescaled, and the same-tree method's path ratios are its ratios exactly."""
    real = has & (edge_s > tol) & (edge_t > tol)
    if not real.any() or np.any(has & ((edge_s > tol) != (edge_t > tol))):
        return False
    f = np.sort(edge_t[real] / edge_s[real])
    distinct = 1 + int(np.count_nonzero(np.diff(f) > 1e-6 * f[1:]))
    return distinct <= RESCALED_FACTORS


def _induced_parents(tgt_parents: np.ndarray, tgt_index: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """The tree the target's induces on the shared joints ``tgt_index`` (K,) (sorted): each pair's
    parent is the pair of its nearest shared ancestor (-1 if none, or not reachable in both)."""
    pair_of = np.full(tgt_parents.size, -1, dtype=np.int64)
    pair_of[tgt_index] = np.arange(tgt_index.size)
    parents = np.full(tgt_index.size, -1, dtype=np.int64)
    for k, j in enumerate(tgt_index):
        a = tgt_parents[j]
        while a >= 0 and pair_of[a] < 0:
            a = tgt_parents[a]
        if a >= 0 and reach[k, pair_of[a]]:
            parents[k] = pair_of[a]
    return parents


def rigid_distances(parents: np.ndarray, bone_lengths, joints: np.ndarray, offsets) -> np.ndarray:
    """Distances a tree holds rigid between ``joints`` (n,), shape (n, n): a bone's length, two
    bones from one joint (siblings: ``|offset_u - offset_v|``); NaN for the others (and without
    ``offsets``). ``parents`` (J,) with links that move cut, ``bone_lengths`` (J,), ``offsets`` (J, 3)."""
    n = joints.size
    out = np.full((n, n), np.nan)
    if offsets is None:
        return out
    off = np.asarray(offsets, dtype=np.float64).reshape(-1, 3)
    bl = np.abs(np.asarray(bone_lengths, dtype=np.float64))
    for a in range(n):
        u = joints[a]
        for b in range(a + 1, n):
            v = joints[b]
            if parents[v] == u or parents[u] == v:
                d = bl[v] if parents[v] == u else bl[u]
            elif parents[u] >= 0 and parents[u] == parents[v]:
                d = float(np.linalg.norm(off[u] - off[v]))
            else:
                continue
            out[a, b] = out[b, a] = d
    return out


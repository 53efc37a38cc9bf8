"""Vectorised rotations, forward kinematics and rotation fitting.

Conventions (those of BVH): angles in degrees, intrinsic, applied in CHANNELS order, so a joint
with ``Zrotation Xrotation Yrotation`` has local rotation ``Rz @ Rx @ Ry``. A joint's local
transform is ``T(t) @ R`` where ``t`` is its OFFSET with any position channel replacing that
component. Every function is batched over leading axes (frames first).
"""

from __future__ import annotations

import os

import numpy as np

_AXIS = {"X": 0, "Y": 1, "Z": 2}

#: batch size (frames x joints) from which the compiled kernels (:mod:`._fastkin`) are used once
#: numba is loaded or the AOT-compiled kernels are built (:mod:`._jit`); numba is never imported
#: here just for them
_COMPILED_MIN_ITEMS = 256


def _compiled(n_items: int):
    """The compiled kernels (:mod:`._fastkin`), or None (a small batch, or no AOT kernels and numba
    not loaded)."""
    if n_items < _COMPILED_MIN_ITEMS:
        return None
    from .. import _jit

    if not _jit.ready():
        return None
    try:
        from . import _fastkin
    except ImportError:  # pragma: no cover - numba missing
        return None
    return _fastkin


def _matmul(A: np.ndarray, B: np.ndarray, transpose_a: bool = False) -> np.ndarray:
    """``A @ B`` (``A^T @ B``) for (F, 3, 3) stacks, compiled when worth it."""
    fast = _compiled(A.shape[0]) if A.ndim == 3 and B.ndim == 3 else None
    if fast is not None:
        return fast.matmul33(A, B, transpose_a)
    return (np.swapaxes(A, -1, -2) if transpose_a else A) @ B


def _matvec(A: np.ndarray, v: np.ndarray, transpose_a: bool = False) -> np.ndarray:
    """``A @ v`` (``A^T @ v``) for A (F, 3, 3) and v (F, 3), compiled when worth it."""
    fast = _compiled(A.shape[0]) if A.ndim == 3 and v.ndim == 2 else None
    if fast is not None:
        return fast.matvec33(A, v, transpose_a)
    return np.einsum("fji,fj->fi" if transpose_a else "fij,fj->fi", A, v)


def axis_matrices(angles: np.ndarray, axis: str) -> np.ndarray:
    """Rotation matrices about one axis.

    Parameters
    ----------
    angles : ndarray, shape (...)
        Angles in radians.
    axis : {'X', 'Y', 'Z'}

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    angles = np.asarray(angles, dtype=np.float64)
    c, s = np.cos(angles), np.sin(angles)
    out = np.zeros(angles.shape + (3, 3))
    i = _AXIS[axis]
    j, k = (i + 1) % 3, (i + 2) % 3
    out[..., i, i] = 1.0
    out[..., j, j] = c
    out[..., k, k] = c
    out[..., j, k] = -s
    out[..., k, j] = s
    return out


def euler_to_matrix(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles (degrees, in ``order``) to matrices.

    Parameters
    ----------
    angles_deg : ndarray, shape (..., k)
        One angle per letter of ``order``.
    order : str
        Axes in application order, e.g. ``"ZXY"``; any length, repeats allowed.

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    angles = np.deg2rad(np.asarray(angles_deg, dtype=np.float64))
    fast = _compiled(angles.size // max(len(order), 1)) if order else None
    if fast is not None:
        return fast.compose_axes(np.cos(angles), np.sin(angles), np.array([_AXIS[a] for a in order]))
    out = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3)).copy()
    for n, axis in enumerate(order):
        out = out @ axis_matrices(angles[..., n], axis)
    return out


def matrix_to_euler(matrices: np.ndarray, order: str, near_deg: np.ndarray | None = None) -> np.ndarray:
    """Matrices to intrinsic Euler angles in degrees.

    Parameters
    ----------
    matrices : ndarray, shape (..., 3, 3)
    order : str
        Three distinct axes, e.g. ``"ZXY"``.
    near_deg : ndarray, shape (..., 3), optional
        Reference angles: of the two Euler solutions, and of their 360 degree shifts, return the
        one nearest to these (keeps curves continuous and close to the source's).

    Returns
    -------
    ndarray, shape (..., 3)
    """
    if len(order) != 3 or len(set(order)) != 3:
        raise ValueError(f"rotation order {order!r}: three distinct axes are needed")
    R = np.asarray(matrices, dtype=np.float64)
    i, j, k = (_AXIS[a] for a in order)
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    fast = _compiled(R.shape[0]) if R.ndim == 3 else None
    if fast is not None:
        return fast.matrix_to_euler(R, i, j, k, sign, None if near_deg is None else np.asarray(near_deg).reshape(-1, 3))
    sb = np.clip(sign * R[..., i, k], -1.0, 1.0)
    beta = np.arcsin(sb)
    cb = np.sqrt(np.maximum(0.0, 1.0 - sb * sb))
    regular = cb > 1e-9
    alpha = np.arctan2(-sign * R[..., j, k], R[..., k, k])
    gamma = np.arctan2(-sign * R[..., i, j], R[..., i, i])
    if not regular.all():  # gimbal lock: put everything on alpha
        alpha_lock = np.arctan2(sign * R[..., k, j], R[..., j, j])
        alpha = np.where(regular, alpha, alpha_lock)
        gamma = np.where(regular, gamma, 0.0)
    sol = np.stack([alpha, beta, gamma], axis=-1)
    if near_deg is None:
        return np.rad2deg(sol)
    ref = np.deg2rad(np.asarray(near_deg, dtype=np.float64))
    alt = np.stack([alpha + np.pi, np.pi - beta, gamma + np.pi], axis=-1)
    two_pi = 2.0 * np.pi
    sol = sol + two_pi * np.round((ref - sol) / two_pi)
    alt = alt + two_pi * np.round((ref - alt) / two_pi)
    use_alt = (np.abs(alt - ref).sum(-1) < np.abs(sol - ref).sum(-1)) & regular
    return np.rad2deg(np.where(use_alt[..., None], alt, sol))


def continuous_euler(matrices: np.ndarray, order: str, reference: np.ndarray | None = None) -> np.ndarray:
    """Euler angles (degrees) of rotations over time, continuous from frame to frame.

    Of each frame's two Euler solutions (and their 360-degree shifts), the one nearest to the
    previous frame's: which of the two is nearer does not depend on the previous frame's choice,
    so the branch is a running parity over the frames and the shifts an unwrap (batched, no loop).

    Parameters
    ----------
    matrices : ndarray, shape (F, 3, 3)
    order : str
        Three distinct axes, e.g. ``"ZXY"``.
    reference : ndarray, shape (3,), optional
        Angles frame 0 is nearest to (default: the principal solution, middle angle within 90).

    Returns
    -------
    ndarray, shape (F, 3)

    Examples
    --------
    >>> import numpy as np
    >>> from mocap_retarget.core.kinematics import continuous_euler, euler_to_matrix
    >>> turn = np.c_[np.zeros(5), np.zeros(5), np.linspace(150, 230, 5)]  # about Y, through 180
    >>> continuous_euler(euler_to_matrix(turn, "ZXY"), "ZXY")[:, 2].round(6).tolist()
    [150.0, 170.0, 190.0, 210.0, 230.0]
    """
    sol = matrix_to_euler(matrices, order)
    if sol.shape[0] == 0:
        return sol
    fast = _compiled(sol.shape[0])
    if fast is not None:  # the same steps, frame by frame
        return fast.continuous(sol, reference)
    other = sol + np.array([180.0, 0.0, 180.0])
    other[:, 1] = 180.0 - sol[:, 1]

    def turn(x):  # into [-180, 180)
        return (x + 180.0) % 360.0 - 180.0

    switch = np.zeros(sol.shape[0], dtype=bool)
    switch[1:] = np.abs(turn(other[1:] - sol[:-1])).sum(-1) < np.abs(turn(sol[1:] - sol[:-1])).sum(-1)
    start = reference is not None and bool(np.abs(turn(other[0] - reference)).sum()
                                           < np.abs(turn(sol[0] - reference)).sum())
    use_other = (np.cumsum(switch) % 2).astype(bool) ^ start
    out = np.unwrap(np.where(use_other[:, None], other, sol), period=360.0, axis=0)
    ref = np.zeros(3) if reference is None else np.asarray(reference, dtype=np.float64)
    return out - 360.0 * np.round((out[0] - ref) / 360.0)


def channel_angles(matrices: np.ndarray, order: str, near: np.ndarray | None = None,
                   reference: np.ndarray | None = None) -> np.ndarray:
    """Angles for one joint's rotation channels, any number of them, shape (F, k).

    Parameters
    ----------
    matrices : ndarray, shape (F, 3, 3)
    order : str
        The channels' axes in CHANNELS order (``"ZXY"``, ``"Z"``, ``"ZYZ"``...).
    near : ndarray, shape (F, k), optional
        Angles to stay nearest to, frame by frame (:func:`matrix_to_euler`'s ``near_deg``);
        without them the angles are continuous over the frames (:func:`continuous_euler`,
        frame 0 nearest ``reference`` (k,) when given).

    Returns
    -------
    ndarray, shape (F, k)
        Fewer or repeated axes: the rotation decomposed on three distinct axes starting with the
        channels' own, each channel taking its axis' angle (the closest the channels can hold).
    """
    if len(order) == 3 and len(set(order)) == 3:
        if near is not None:
            return matrix_to_euler(matrices, order, near_deg=near)
        return continuous_euler(matrices, order, reference)
    full = "".join(dict.fromkeys(order + "ZXY"))[:3]
    given = near if near is not None else reference
    full_near = None
    if given is not None:
        given = np.asarray(given, dtype=np.float64)
        full_near = np.zeros(given.shape[:-1] + (3,))
        for k, a in enumerate(order):
            if a in full:
                full_near[..., full.index(a)] = given[..., k]
    if near is not None:
        ang = matrix_to_euler(matrices, full, near_deg=full_near)
    else:
        ang = continuous_euler(matrices, full, full_near)
    return np.stack([ang[..., full.index(a)] for a in order], axis=-1)


def forward_kinematics(parents: np.ndarray, local_rotations: np.ndarray,
                       local_translations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rotations and positions of every joint.

    Parameters
    ----------
    parents : ndarray, shape (J,)
        Parent of each joint (-1 for roots), ``parents[j] < j``.
    local_rotations : ndarray, shape (F, J, 3, 3)
    local_translations : ndarray, shape (F, J, 3)

    Returns
    -------
    world_rotations : ndarray, shape (F, J, 3, 3)
    positions : ndarray, shape (F, J, 3)
    """
    fast = _compiled(local_rotations.shape[0] * local_rotations.shape[1]) if local_rotations.ndim == 4 else None
    if fast is not None:
        return fast.forward_kinematics(parents, local_rotations, local_translations)
    world_r = np.empty_like(local_rotations)
    pos = np.empty_like(local_translations)
    for j, p in enumerate(parents):
        if p < 0:
            world_r[:, j] = local_rotations[:, j]
            pos[:, j] = local_translations[:, j]
        else:
            world_r[:, j] = world_r[:, p] @ local_rotations[:, j]
            pos[:, j] = pos[:, p] + np.einsum("fab,fb->fa", world_r[:, p], local_translations[:, j])
    return world_r, pos


def fk_positions(parents: np.ndarray, local_rotations: np.ndarray, local_translations: np.ndarray,
                 size: int | None = None) -> np.ndarray:
    """World positions of every joint, shape (F, J, 3): :func:`forward_kinematics` without the
    (F, J, 3, 3) world rotations (the compiled path never holds them).

    The compiled kernel runs from 256 frames x joints (numpy below, which agrees to rounding);
    ``size`` counts those items instead (a part of a skeleton computed as the whole would be)."""
    n = local_rotations.shape[0] * local_rotations.shape[1] if size is None else size
    fast = _compiled(n) if local_rotations.ndim == 4 else None
    if fast is not None:
        return fast.fk_positions(parents, local_rotations, local_translations)
    return forward_kinematics(parents, local_rotations, local_translations)[1]


def world_rotation(parents: np.ndarray, local_rotations: np.ndarray, joint: int) -> np.ndarray:
    """World rotation of one joint, shape (F, 3, 3): the product of the local rotations from the
    root down to ``joint`` (cheaper than full forward kinematics when few joints are needed)."""
    path = []
    j = int(joint)
    while j >= 0:
        path.append(j)
        j = int(parents[j])
    out = np.array(local_rotations[:, path[-1]], dtype=np.float64, copy=True)
    for j in reversed(path[:-1]):
        out = _matmul(out, local_rotations[:, j])
    return out


def minimal_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotations turning directions ``a`` onto ``b``.

    Parameters
    ----------
    a, b : ndarray, shape (..., 3)
        Non-zero vectors (normalised here).

    Returns
    -------
    ndarray, shape (..., 3, 3)
        For opposite vectors, a half turn about an axis perpendicular to ``a``.
    """
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    v = np.cross(a, b)
    c = np.sum(a * b, axis=-1)
    # Rodrigues with k = v/|v|, sin = |v|, cos = c: R = I + [v]x + [v]x^2 / (1 + c)
    vx = np.zeros(v.shape[:-1] + (3, 3))
    vx[..., 0, 1], vx[..., 0, 2] = -v[..., 2], v[..., 1]
    vx[..., 1, 0], vx[..., 1, 2] = v[..., 2], -v[..., 0]
    vx[..., 2, 0], vx[..., 2, 1] = -v[..., 1], v[..., 0]
    opposite = c < -1.0 + 1e-10
    denom = np.where(opposite, 1.0, 1.0 + c)
    R = np.eye(3) + vx + (vx @ vx) / denom[..., None, None]
    if opposite.any():
        ax = np.where(np.abs(a[..., :1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
        k = np.cross(a, ax)
        k /= np.linalg.norm(k, axis=-1, keepdims=True)
        half = 2.0 * k[..., :, None] * k[..., None, :] - np.eye(3)
        R = np.where(opposite[..., None, None], half, R)
    return R


def wahba_rotation(a: np.ndarray, b: np.ndarray, weights: np.ndarray, prior: float = 1e-10) -> np.ndarray:
    """Rotations Q minimising sum_c w_c |Q a_c - b_c|^2, nudged towards the identity.

    Parameters
    ----------
    a, b : ndarray, shape (..., K, 3)
        Unit directions before and after.
    weights : ndarray, shape (K,)
    prior : float
        Weight of the identity as an extra observation (fixes the rotation about a single
        direction, or several collinear ones, to the smallest one).

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    B = np.einsum("k,...ki,...kj->...ij", weights, b, a) + prior * float(np.sum(weights)) * np.eye(3)
    U, _, Vt = np.linalg.svd(B)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.ones(U.shape[:-1])
    D[..., 2] = d
    return (U * D[..., None, :]) @ Vt


def _fit_scale(offsets: np.ndarray) -> float:
    return max(float(np.abs(offsets).max()) if offsets.size else 1.0, 1e-12)


def fit_children(parents: np.ndarray, offsets: np.ndarray, translations: np.ndarray | None = None,
                 varying: np.ndarray | None = None) -> tuple[list[list[int]], list[list[float]]]:
    """The children :func:`fit_rotations` points each joint's bones at, and their weights.

    A child is followed when its translation (``translations`` (F, J, 3), default the offsets)
    is never zero in the clip; with several children, each weighs the length of its bone in the
    first frame. ``varying`` (J,) bool, if given, marks the joints whose translation may change
    over the clip; the others are read in the first frame only (same result, no pass over F).

    Returns
    -------
    kids : list of list of int
        Per joint, the children followed.
    weights : list of list of float
        Per joint, the weights of those children.
    """
    n_joints = len(parents)
    trans = offsets[None] if translations is None else translations
    scale = _fit_scale(offsets)
    children: list[list[int]] = [[] for _ in range(n_joints)]
    for j, p in enumerate(parents):
        if p >= 0:
            children[p].append(j)
    if trans.shape[0] == 0:
        return [[] for _ in range(n_joints)], [[] for _ in range(n_joints)]
    def shortest(c: int) -> float:
        if varying is not None and not varying[c]:
            return float(np.linalg.norm(trans[0, c]))
        return float(np.linalg.norm(trans[:, c], axis=-1).min())

    kids = [[c for c in children[j] if shortest(c) > 1e-9 * scale] for j in range(n_joints)]
    weights = [[float(x) for x in np.linalg.norm(trans[0, k], axis=-1)] if k else [] for k in kids]
    return kids, weights


def fit_rotations(parents: np.ndarray, offsets: np.ndarray, positions: np.ndarray,
                  reference_local: np.ndarray, fit_mask: np.ndarray | None = None,
                  root_positions: np.ndarray | None = None,
                  translations: np.ndarray | None = None, out: np.ndarray | None = None,
                  children: tuple[list[list[int]], list[list[float]]] | None = None,
                  n_jobs: int | None = None) -> np.ndarray:
    """Local rotations that make forward kinematics follow given joint positions.

    Each joint starts from its reference local rotation (the source's, which fixes the twist
    about a bone) and is turned by the smallest rotation that points its bones at the target
    positions of its children (several children: a weighted Wahba fit).

    Parameters
    ----------
    parents : ndarray, shape (J,)
    offsets : ndarray, shape (J, 3)
        Target skeleton's offsets (bone vectors in the parent's frame).
    positions : ndarray, shape (F, J, 3)
        Positions to follow.
    reference_local : ndarray, shape (F, J, 3, 3)
        Local rotations to start from.
    fit_mask : ndarray, shape (J,), bool, optional
        Joints whose rotation may be changed (default: all).
    translations : ndarray, shape (F, J, 3), optional
        Local translations to use instead of ``offsets`` (joints with moving position channels).
    out : ndarray, shape (F, J, 3, 3), optional
        Where to write the result; may be ``reference_local`` itself (every reference rotation is
        read before its slot is written), which saves an (F, J, 3, 3) array on long clips.
    children : (kids, weights), optional
        :func:`fit_children` of the whole clip, when this call fits a block of its frames (the
        children followed and their weights must not depend on the block).
    n_jobs : int, optional
        Threads of the compiled fit (default: up to 2 cores on long clips). Results do not
        depend on it.

    Returns
    -------
    ndarray, shape (F, J, 3, 3)
        Local rotations (``out`` when given).
    """
    n_frames, n_joints = positions.shape[:2]
    if out is not None and (out.shape != reference_local.shape or out.dtype != np.float64
                            or not out.flags.c_contiguous):
        raise ValueError(f"out must be a C-contiguous float64 array of shape {reference_local.shape}")
    if n_frames == 0:  # a clip of 0 frames: nothing to fit
        return np.array(reference_local, dtype=np.float64, copy=True) if out is None else out
    if fit_mask is None:
        fit_mask = np.ones(n_joints, dtype=bool)
    trans = np.broadcast_to(offsets, (n_frames, n_joints, 3)) if translations is None else translations
    scale = _fit_scale(offsets)
    all_kids, all_weights = children if children is not None else fit_children(parents, offsets, trans)
    fast = _compiled(n_frames * n_joints)
    if fast is not None:
        return fast.fit_rotations(parents, np.ascontiguousarray(np.broadcast_to(trans, (n_frames, n_joints, 3))),
                                  positions, reference_local, fit_mask, all_kids, all_weights, 1e-9 * scale, 1e-10,
                                  n_jobs=min(2, os.cpu_count() or 1) if n_jobs is None else n_jobs, out=out)
    local = reference_local.copy()
    world = np.empty_like(reference_local)
    for j in range(n_joints):
        p = parents[j]
        w = reference_local[:, j] if p < 0 else _matmul(world[:, p], reference_local[:, j])
        kids = all_kids[j]
        if fit_mask[j] and kids:
            a = np.einsum("fab,fkb->fka", w, trans[:, kids])
            b = positions[:, kids] - positions[:, j:j + 1]
            bn = np.linalg.norm(b, axis=-1)
            ok = bn > 1e-9 * scale
            b = np.where(ok[..., None], b, a)
            if len(kids) == 1:
                q = minimal_rotation(a[:, 0], b[:, 0])
            else:
                lengths = np.array(all_weights[j])
                an = a / np.linalg.norm(a, axis=-1, keepdims=True)
                bu = b / np.linalg.norm(b, axis=-1, keepdims=True)
                q = wahba_rotation(an, bu, lengths)
            w = _matmul(q, w)
            local[:, j] = w if p < 0 else _matmul(world[:, p], w, transpose_a=True)
        world[:, j] = w
    if out is not None:
        out[...] = local
        return out
    return local

"""Frame rate: a clip resampled to another number of frames per second (``--fps``)."""

from __future__ import annotations

import math

import numpy as np

from ..core.motion import Motion, frame_blocks
from ._channels import put_rotation, put_translation

__all__ = ["resample", "source_rate", "resampled_times", "slerp", "slerp_vectors"]

#: a frame rate within this fraction of a whole number is that number: files write the frame
#: time rounded (CMU's ``0.008333`` is 120.0048 frames/s), and 120 -> 30 must land on every 4th frame
WHOLE_RATE = 1e-4
#: a sample time within this many source frames of a frame is that frame
ON_FRAME = 1e-6


def source_rate(motion: Motion) -> float:
    """Frames per second of ``motion``: 1 / frame time, or the whole number it rounds.

    A file writes its frame time with a few digits (``Frame Time: 0.008333`` for 120 frames/s);
    a rate within :data:`WHOLE_RATE` of a whole number is taken as that number.

    >>> from mocap_retarget import read_bvh
    >>> from mocap_retarget.ops.rate import source_rate
    >>> cmu = read_bvh("tests/data/cmu_02_01_walk.bvh")
    >>> round(1 / cmu.frame_time, 4), source_rate(cmu)
    (120.0048, 120.0)
    """
    rate = 1.0 / motion.frame_time
    whole = round(rate)
    return float(whole) if whole > 0 and abs(rate - whole) <= WHOLE_RATE * rate else rate


def resampled_times(n_frames: int, rate: float, fps: float) -> np.ndarray:
    """Where each output frame falls in the source, in source frames, shape (K,).

    Output frame k is at t = k / fps for every t within the source's span (F - 1) / rate, so
    K = floor((F - 1) * fps / rate) + 1; a time within :data:`ON_FRAME` of a source frame is
    that frame exactly.

    >>> from mocap_retarget.ops.rate import resampled_times
    >>> resampled_times(10, 120.0, 30.0).tolist()
    [0.0, 4.0, 8.0]
    >>> resampled_times(4, 30.0, 45.0).tolist()
    [0.0, 0.6666666666666666, 1.3333333333333333, 2.0, 2.6666666666666665]
    """
    if n_frames <= 0:
        return np.zeros(0)
    count = int(math.floor((n_frames - 1) * fps / rate + ON_FRAME)) + 1
    s = np.arange(count) * (rate / fps)
    whole = np.round(s)
    s = np.where(np.abs(s - whole) < ON_FRAME, whole, s)
    return np.minimum(s, n_frames - 1)


def resample(motion: Motion, fps: float) -> Motion:
    """The clip at ``fps`` frames per second.

    Parameters
    ----------
    motion : Motion
        F frames at :func:`source_rate`.
    fps : float
        Output frames per second, > 0.

    Returns
    -------
    Motion
        Frame time 1 / fps; frames at t = k / fps over the source's span
        (:func:`resampled_times`). A frame that falls on a source frame is that frame's values
        exactly (120 -> 30: every 4th); one between two frames takes their joints' local
        rotations interpolated on the sphere (slerp) and their position channels linearly, so
        every bone keeps its length; its Euler angles are those nearest the two frames' values.

    Raises
    ------
    ValueError
        ``fps`` not a positive number.

    Examples
    --------
    >>> import numpy as np
    >>> from mocap_retarget import read_bvh, resample
    >>> walk = read_bvh("data/table1_walk.bvh")  # 360 frames at 60 frames/s
    >>> half = resample(walk, 30)
    >>> half.n_frames, half.frame_time == 1 / 30, bool(np.array_equal(half.values[7], walk.values[14]))
    (180, True, True)
    >>> double = resample(walk, 120)  # a frame between each two: slerp
    >>> double.n_frames, bool(np.allclose(double.skeleton.bone_lengths(), walk.skeleton.bone_lengths()))
    (719, True)
    """
    fps = float(fps)
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"frames per second {fps!r} must be a positive number")
    sk = motion.skeleton
    s = resampled_times(motion.n_frames, source_rate(motion), fps)
    lo = np.floor(s).astype(np.int64)
    u = s - lo
    hi = np.minimum(lo + 1, max(motion.n_frames - 1, 0))
    values = motion.values[lo].copy()
    between = np.flatnonzero(u > 0)
    moving = motion.moving_links()
    for a, b in frame_blocks(between.size, sk.n_joints):
        idx = between[a:b]
        if idx.size:
            values[idx] = _between(motion, lo[idx], hi[idx], u[idx], moving)
    return Motion(sk, values, 1.0 / fps)


def _between(motion: Motion, lo: np.ndarray, hi: np.ndarray, u: np.ndarray, moving: np.ndarray) -> np.ndarray:
    """Channel values (n, C) a fraction ``u`` (n,) of the way from frames ``lo`` to ``hi``."""
    sk = motion.skeleton
    v0, v1 = motion.values[lo], motion.values[hi]
    out = v0 + u[:, None] * (v1 - v0)  # position channels (and the Euler hint): linear; v0 where equal
    r0 = Motion(sk, v0, motion.frame_time).local_rotations()
    r1 = Motion(sk, v1, motion.frame_time).local_rotations()
    rot = slerp(r0, r1, u[:, None])
    for j in range(sk.n_joints):
        cols = sk.rotation_columns(j)
        if cols:
            put_rotation(out, sk, j, rot[:, j], near=out[:, cols])
    bones = [j for j in range(sk.n_joints) if sk.has_position_channels(j) and not moving[j]]
    if bones:  # a bone carried by position channels (positions mode) turns, its length interpolated
        t0 = Motion(sk, v0, motion.frame_time).local_translations()[:, bones]
        t1 = Motion(sk, v1, motion.frame_time).local_translations()[:, bones]
        n0, n1 = np.linalg.norm(t0, axis=-1), np.linalg.norm(t1, axis=-1)
        turn = slerp_vectors(t0 / np.maximum(n0, 1e-300)[..., None], t1 / np.maximum(n1, 1e-300)[..., None],
                             u[:, None])
        t = turn * (n0 + u[:, None] * (n1 - n0))[..., None]
        for i, j in enumerate(bones):
            put_translation(out, sk, j, t[:, i])
    return out


def slerp_vectors(a: np.ndarray, b: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Unit vectors a fraction ``u`` (broadcast to shape (...)) of the way from unit vectors ``a``
    to ``b`` (..., k) on the great circle (the straight path, normalised, where they coincide or
    are opposite).

    >>> import numpy as np
    >>> from mocap_retarget.ops.rate import slerp_vectors
    >>> slerp_vectors(np.array([1.0, 0, 0]), np.array([0.0, 1, 0]), np.array(0.5)).round(6).tolist()
    [0.707107, 0.707107, 0.0]
    """
    dot = np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)
    angle = np.arccos(dot)
    u = np.broadcast_to(np.asarray(u, dtype=np.float64), angle.shape)
    plain = (angle < 1e-8) | (angle > np.pi - 1e-8)
    sin = np.where(plain, 1.0, np.sin(angle))
    wa = np.where(plain, 1.0 - u, np.sin((1.0 - u) * angle) / sin)
    wb = np.where(plain, u, np.sin(u * angle) / sin)
    v = wa[..., None] * a + wb[..., None] * b
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


def slerp(a: np.ndarray, b: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Rotations a fraction ``u`` of the way from ``a`` to ``b`` on the shortest arc.

    Parameters
    ----------
    a, b : ndarray, shape (..., 3, 3)
    u : ndarray, broadcastable to shape (...)

    Returns
    -------
    ndarray, shape (..., 3, 3)

    >>> import numpy as np
    >>> from mocap_retarget.core.kinematics import euler_to_matrix
    >>> from mocap_retarget.ops.rate import slerp
    >>> half = slerp(euler_to_matrix([10.0], "Z"), euler_to_matrix([70.0], "Z"), np.array(0.5))
    >>> bool(np.allclose(half, euler_to_matrix([40.0], "Z")))
    True
    """
    qa, qb = _quaternions(a), _quaternions(b)
    flip = np.sum(qa * qb, axis=-1) < 0  # q and -q are one rotation: the nearer of the two
    return _matrices(slerp_vectors(qa, np.where(flip[..., None], -qb, qb), u))


def _quaternions(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) of rotation matrices (..., 3, 3) (Shepperd's method: from the
    largest of the four diagonal combinations, so no division by a small number)."""
    m = R
    d = np.stack([1 + m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2], 1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
                  1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], 1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2]], -1)
    big = np.sqrt(np.maximum(d, 1e-300)) / 2
    f = 0.25 / big
    wx, wy, wz = m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]
    xy, xz, yz = m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1]
    cands = np.stack([
        np.stack([big[..., 0], wx * f[..., 0], wy * f[..., 0], wz * f[..., 0]], -1),
        np.stack([wx * f[..., 1], big[..., 1], xy * f[..., 1], xz * f[..., 1]], -1),
        np.stack([wy * f[..., 2], xy * f[..., 2], big[..., 2], yz * f[..., 2]], -1),
        np.stack([wz * f[..., 3], xz * f[..., 3], yz * f[..., 3], big[..., 3]], -1)], -2)
    pick = np.argmax(d, axis=-1)
    return np.take_along_axis(cands, pick[..., None, None], axis=-2)[..., 0, :]


def _matrices(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (w, x, y, z)."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)

"""Stage 6, placement: the solved postures put where rotation copy is, smoothed in time.

The stress has no net force or torque, so a solution's place and (unanchored) orientation come
from outside: the solved body is translated onto rotation copy's (whose root follows the source's
trajectory scaled by the leg ratio) and, when no anchor held it, turned about its root onto rotation
copy's orientation. The method's correction of rotation copy (solved minus copy) varies slowly, so
a Gaussian low-pass of it removes jumps between nearby minima without touching the source's motion.
"""

from __future__ import annotations

import numpy as np

from ..core.filters import gaussian_smooth
from .problem import Solution

__all__ = ["place"]


def place(solution: Solution, *, anchored: bool, smooth_frames: float, n_jobs: int = 1) -> np.ndarray:
    """The solved clip's points, placed and smoothed.

    Parameters
    ----------
    solution : Solution
    anchored : bool
        Whether the solve held the posture near rotation copy (then its orientation is right).
    smooth_frames : float
        Sigma of the low-pass of the correction, in frames (0: none).
    n_jobs : int
        Threads of the filter.

    Returns
    -------
    ndarray, shape (F, n, 3)
        Placed points; those outside the main body are rotation copy's (the target side turns
        them into joint positions).
    """
    ref = solution.reference
    body = solution.body
    centre = int(np.flatnonzero(body)[0])
    main = solution.points
    if not anchored:  # unanchored solutions drift in orientation: turn them back onto the source's
        main = _kabsch_about(main, ref[:, body], 0)
    moved = ref[:, centre:centre + 1] - main[:, :1]  # (F, 1, 3)
    if body.all():
        pts = np.add(main, moved, out=np.empty_like(ref))
    else:
        pts = ref.copy()
        pts[:, body] = main + moved
    if smooth_frames > 0 and ref.shape[0] > 2:  # (in place: the same values as ref + smooth(pts - ref))
        pts -= ref
        pts = gaussian_smooth(pts, smooth_frames, n_jobs=n_jobs)
        pts += ref
    return pts


def _kabsch_about(points: np.ndarray, reference: np.ndarray, centre: int) -> np.ndarray:
    """Rotate each frame of ``points`` about point ``centre`` onto ``reference`` (least squares).

    points, reference : (F, n, 3). Returns the rotated points, shape (F, n, 3).
    """
    a = points - points[:, centre:centre + 1]
    b = reference - reference[:, centre:centre + 1]
    H = np.einsum("fni,fnj->fij", b, a)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.ones(U.shape[:-1])
    D[:, 2] = np.where(d == 0, 1.0, d)
    R = (U * D[:, None, :]) @ Vt
    return points[:, centre:centre + 1] + np.einsum("fij,fnj->fni", R, a)

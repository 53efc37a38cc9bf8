"""Stage 10 on another rig: its upper body turned to the distances its own bones can give.

The solve places free points and the fit (stage 7) turns the rig's bones along them; where the
rig's proportions are not the solve's (another family's collar, spine or shoulder), pointing
bones along solved directions gives back part of what the solve gained (CMU 12 onto the
Biovision rig: 0.85x rotation copy's distance error as solved, 0.91x once fitted). This stage
solves the same weighted distance problem once more on the rig's own parameters: a few damped
Gauss-Newton (Levenberg-Marquardt) steps on the rotations of the joints above a shared joint that
carry no leg (the legs, the pelvis and the root keep what the foot stage gave them, so no planted
foot moves), bones exact by construction.

The steps are taken on keyframes (:data:`RATE` per second), low-passed over time
(:data:`SMOOTH`, so a step follows the clip, not the frame) and interpolated to every frame as
rotation vectors of each joint's correction in its parent's frame.
"""

from __future__ import annotations

import numpy as np

from ..core.kinematics import forward_kinematics
from ..core.motion import Motion, frame_blocks
from .channels import put_angles
from .distances import DistanceProblem

__all__ = ["RATE", "SMOOTH", "DAMPING", "CONTACT_RANGE", "movable_joints", "refine_on_bones"]

#: keyframes per second the steps are taken on
RATE = 10.0
#: standard deviation (s) of the Gaussian each step is low-passed with over time
SMOOTH = 0.1
#: Marquardt damping of each step (times the diagonal of the normal equations)
DAMPING = 0.5
#: contact weight fade, the solve's (:func:`~.solver.solve_sequence` ``contact_range``; a test holds them equal)
CONTACT_RANGE = (0.1, 0.15)
_CHUNK = 512


def movable_joints(parents: np.ndarray, points: np.ndarray, legs: list[int]) -> np.ndarray:
    """Joints the stage turns, shape (q,), sorted: those with a shared joint below them and no
    leg joint in their subtree (nor a leg joint themselves), roots excepted.

    ``parents`` (J,), ``points`` (n,) the rig joints of the problem's points, ``legs`` the rig's
    leg joints (hips to toes)."""
    J = parents.size
    below = _below(parents)
    carries = below[:, points].any(axis=1)
    leg = np.zeros(J, dtype=bool)
    leg[list(legs)] = True
    has_leg = leg | (below & leg[None, :]).any(axis=1)
    return np.flatnonzero(carries & ~has_leg & (parents >= 0))


def _below(parents: np.ndarray) -> np.ndarray:
    """(J, J) bool: ``[j, k]`` when k is strictly below j."""
    J = parents.size
    below = np.zeros((J, J), dtype=bool)
    for k in range(J):
        p = parents[k]
        while p >= 0:
            below[p, k] = True
            p = parents[p]
    return below


def _rotvec_matrices(w: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3)."""
    from scipy.spatial.transform import Rotation

    shape = w.shape[:-1]
    return Rotation.from_rotvec(w.reshape(-1, 3)).as_matrix().reshape(shape + (3, 3))


def refine_on_bones(out: Motion, source: Motion, problem: DistanceProblem, legs: list[int], *, iterations: int = 2,
           contact_weight: float = 0.0) -> Motion:
    """The rig's upper body turned to the problem's target distances (rotations mode).

    Parameters
    ----------
    out : Motion
        The clip on the rig as the channel stage wrote it.
    source : Motion
        The source clip (its frames give each frame's target distances).
    problem : DistanceProblem
        The shared joints' problem: priorities, ratios, the joints on each side.
    legs : list of int
        The rig's leg joints (left alone, with everything above them).
    iterations : int
        Gauss-Newton steps (0: the clip as it is).
    contact_weight : float
        Extra weight of pairs at least three bones apart while the source holds them in contact,
        as in the solve.

    Returns
    -------
    Motion
        The same skeleton and frames, the turned joints' angles rewritten.
    """
    # scipy only here: a run onto the source's own skeleton never imports it (start-up time)
    from scipy.interpolate import make_interp_spline
    from scipy.ndimage import gaussian_filter1d, median_filter
    from scipy.spatial.transform import Rotation

    sk, F = out.skeleton, out.n_frames
    parents = sk.parents
    points = problem.target_joints[problem.points.point_joint]
    movers = movable_joints(parents, points, legs)
    if iterations <= 0 or F == 0 or movers.size == 0:
        return out
    # keyframes evenly spaced from the first frame to the last, about RATE per second
    n_keys = min(F, int(np.ceil((F - 1) * out.frame_time * RATE)) + 1)
    keys = np.unique(np.round(np.linspace(0, F - 1, n_keys)).astype(np.int64))
    step = (F - 1) / max(keys.size - 1, 1)
    n = problem.n_points
    iu = np.triu_indices(n, 1)
    use = problem.pi[iu] > 0
    a, b = iu[0][use], iu[1][use]
    src = problem.source_points(Motion(source.skeleton, source.values[keys], source.frame_time).positions())
    ds = np.linalg.norm(src[:, a] - src[:, b], axis=-1)  # (K, m)
    delta = problem.ratio[iu][use] * ds
    w = np.broadcast_to(problem.pi[iu][use], ds.shape).copy()
    if contact_weight > 0:
        far = problem.counts[iu][use] >= 4
        tau1 = problem.tau1[iu][use]
        D = ds / np.where(tau1 > 0, tau1, 1.0)
        lo, hi = CONTACT_RANGE
        u = np.clip((hi - D) / (hi - lo), 0.0, 1.0)
        w += far * contact_weight * u * u * (3.0 - 2.0 * u)
    sw = np.sqrt(w)
    below = _below(parents)
    Du, Dv = below[np.ix_(movers, points[a])], below[np.ix_(movers, points[b])]  # (q, m)
    keyed = Motion(sk, out.values[keys], out.frame_time)
    L, T = keyed.local_rotations(), keyed.local_translations()
    C = np.broadcast_to(np.eye(3), (keys.size, movers.size, 3, 3)).copy()  # corrections, parent frame
    sigma = SMOOTH / (step * out.frame_time)
    for _ in range(iterations):
        W, X = forward_kinematics(parents, L, T)
        steps = np.empty((keys.size, movers.size, 3))
        for s in range(0, keys.size, _CHUNK):
            e = slice(s, s + _CHUNK)
            steps[e] = _step(X[e], points, movers, a, b, Du, Dv, sw[e], delta[e])
        if keys.size >= 3:  # a keyframe unlike both neighbours (a glitch in the source) is no guide
            steps = median_filter(steps, size=(3, 1, 1), mode="mirror")
        if sigma > 0.3:
            steps = gaussian_filter1d(steps, sigma, axis=0, mode="nearest")
        for i, j in enumerate(movers):
            Wp = W[:, parents[j]]
            R = np.swapaxes(Wp, -1, -2) @ _rotvec_matrices(steps[:, i]) @ Wp
            L[:, j] = R @ L[:, j]
            C[:, i] = R @ C[:, i]
    c = Rotation.from_matrix(C.reshape(-1, 3, 3)).as_rotvec().reshape(keys.size, movers.size, 3)
    # a cubic through the keyframes: piecewise-linear corrections would kink at every keyframe
    curve = make_interp_spline(keys, c, k=min(3, keys.size - 1), axis=0) if keys.size > 1 else None
    values = out.values.copy()
    for s, e in frame_blocks(F, sk.n_joints):
        cf = curve(np.arange(s, e)) if curve is not None else np.broadcast_to(c, (e - s,) + c.shape[1:])
        local = np.stack([out.local_rotation(int(j), s, e) for j in movers], axis=1)
        put_angles(values, sk, out, movers, _rotvec_matrices(cf) @ local, s, e)
    return Motion(sk, values, out.frame_time)


def _step(X: np.ndarray, points: np.ndarray, movers: np.ndarray, a: np.ndarray, b: np.ndarray, Du: np.ndarray,
          Dv: np.ndarray, sw: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """One damped Gauss-Newton step (f, q, 3): world-frame rotation vectors, each about its joint,
    for positions X (f, J, 3), pair weights ``sw`` (f, m) (square roots) and targets (f, m)."""
    f = X.shape[0]
    P = X[:, points]
    diff = P[:, a] - P[:, b]
    dist = np.linalg.norm(diff, axis=-1)
    unit = diff / np.maximum(dist, 1e-12)[..., None]
    r = sw * (dist - delta)
    xj = X[:, movers]  # (f, q, 3)
    # a turn w about joint j moves every point below it by w x (x - x_j): the pair's distance
    # changes by w . ((x_u - x_j) x e) for u below j, minus the same for v, that is
    # w . (Du (x_u x e) - Dv (x_v x e) - (Du - Dv) (x_j x e))
    ua, ub = np.cross(P[:, a], unit), np.cross(P[:, b], unit)  # (f, m, 3)
    Dd = (Du ^ Dv).astype(np.float64) * np.where(Du, 1.0, -1.0)  # Du - Dv, (q, m)
    Duf, Dvf = Du.astype(np.float64), Dv.astype(np.float64)
    Jac = np.empty((f, a.size, movers.size, 3))
    e = [unit[:, None, :, k] for k in range(3)]  # (f, 1, m)
    x = [xj[:, :, None, k] for k in range(3)]  # (f, q, 1)
    for k, (i1, i2) in enumerate(((1, 2), (2, 0), (0, 1))):
        xe = x[i1] * e[i2] - x[i2] * e[i1]  # (x_j x e)_k, (f, q, m)
        gk = (Duf[None] * ua[:, None, :, k] - Dvf[None] * ub[:, None, :, k] - Dd[None] * xe)
        Jac[..., k] = np.swapaxes(gk, 1, 2) * sw[:, :, None]
    Jac = Jac.reshape(f, a.size, -1)
    JtJ = np.swapaxes(Jac, 1, 2) @ Jac
    Jtr = np.swapaxes(Jac, 1, 2) @ r[..., None]
    diag = np.einsum("fii->fi", JtJ)
    # a direction no pair sees (a turn about a bone with nothing off its axis) has a zero column:
    # the floor keeps the system regular, and its step is 0
    floor = np.maximum(1e-12 * diag.mean(axis=1, keepdims=True), np.finfo(np.float64).tiny)
    A = JtJ + (DAMPING * diag + floor)[..., None] * np.eye(JtJ.shape[1])
    return -np.linalg.solve(A, Jtr)[..., 0].reshape(f, movers.size, 3)

"""Stage 10 on another rig: its upper body turned to the distances its own bones can give.

The solve places free points and the fit (stage 7) turns the rig's bones along them; where the
rig's proportions are not the solve's (another family's collar, spine or shoulder), pointing
bones along solved directions gives back part of what the solve gained (CMU 12 onto the
Biovision rig: 0.85x rotation copy's distance error as solved, 0.91x once fitted). This stage
solves the same weighted distance problem once more on the rig's own parameters: a few damped
Gauss-Newton (Levenberg-Marquardt) steps on the rotations of the joints above a shared joint that
carry no leg (the legs, the pelvis and the root keep what the foot stage gave them, so no planted
foot moves), bones exact by construction.

The steps are taken on keyframes (:data:`RATE` per second), median-filtered over three keyframes
and low-passed over time (:data:`SMOOTH`, so a step follows the clip, not the frame), and carried
to every frame by a uniform cubic B-spline on the rotation vectors of each joint's correction in
its parent's frame (twice differentiable: no kink at a keyframe; it passes through the end
keyframes and, between them, smooths once more: (c[i-1] + 4 c[i] + c[i+1]) / 6 at keyframe i).
The steps follow the clip, not each frame: a frame's own error may rise a little where its
neighbours' fall. A pair the rig's bones do not bring to its target (another family's pelvis
and build) gives way but for the slow part of its pull, unless the source holds it in contact
(:func:`_within_reach`): the compromise it forces moves with the posture, at the walk's pace.
The pairs the source holds in contact then take the fast part of their pull on each key of the
contact, at twice the keyframes' rate, by the limbs' turns (:func:`_contacts_kept`): a hand that
passes the hip for a few tenths of a second is no keyframe's.
Pure numpy: a run onto a rig imports no scipy (its import alone took 0.5-0.65 s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _jit
from ..core.arrays import median0, unique_ints
from ..core.filters import gaussian_smooth, smoothstep
from ..core.kinematics import _matmul, fk_positions, forward_kinematics
from ..core.motion import Motion, frame_blocks, run_blocks
from ..rig.analysis import SourceAnalysis
from .channels import put_angles
from .distances import DistanceProblem, ancestor_matrix
from .options import RetargetOptions
from .solver import CONTACT_RANGE

__all__ = ["RATE", "SMOOTH", "DAMPING", "SIDE_CLEAR", "SIDE_MARGIN", "SIDE_WEIGHT", "REACH", "REACH_TIME",
           "movable_joints",
           "below", "normal_equations", "frontal_normal", "source_sides", "side_equations", "turn", "refine_on_bones",
           "refine_target"]

#: keyframes per second the steps are taken on
RATE = 10.0
#: standard deviation (s) of the Gaussian each step is low-passed with over time
SMOOTH = 0.1
#: Marquardt damping of each step (times the diagonal of the normal equations)
DAMPING = 0.5
#: :func:`side_equations`: a point is held on the source's side of the body's frontal plane while
#: it touches another (:func:`source_sides`) and the source has it at least this far (times its
#: stature) from that plane, fully from twice it (a hand in the plane has no side to keep)
SIDE_CLEAR = 0.02
#: ... at least this share of the source's distance from the plane (times the statures' ratio)
SIDE_MARGIN = 0.5
#: ... with this weight, times the median weight of the problem's pairs
SIDE_WEIGHT = 20.0
#: :func:`_within_reach`: a pair's gap from its target (times the rig's stature, its root mean
#: square over :data:`REACH_TIME`) at which its weight is halved, unless the source holds it in
#: contact
REACH = 0.03
#: ... the time (s) over which a gap counts, and over which what those pairs give up is kept
REACH_TIME = 1.0
_CHUNK = 128
#: :func:`_contacts_kept`'s keys per chunk
_CONTACT_KEYS = 1024


def movable_joints(parents: np.ndarray, points: np.ndarray, legs: list[int],
                   free: np.ndarray | None = None) -> np.ndarray:
    """Joints the stage turns, shape (q,), sorted: those with a shared joint below them and no
    leg joint in their subtree (nor a leg joint themselves), roots excepted.

    ``parents`` (J,), ``points`` (n,) the rig joints of the problem's points, ``legs`` the rig's
    leg joints (hips to toes); ``free`` (J,) bool, if given, the joints whose channels can take
    any rotation (three rotation channels): a hinge or a joint without rotation channels cannot
    take the stage's turn, so it is not turned."""
    J = parents.size
    under = below(parents)
    carries = under[:, points].any(axis=1)
    leg = np.zeros(J, dtype=bool)
    leg[list(legs)] = True
    has_leg = leg | (under & leg[None, :]).any(axis=1)
    ok = carries & ~has_leg & (parents >= 0)
    if free is not None:
        ok &= np.asarray(free, dtype=bool)
    return np.flatnonzero(ok)


def below(parents: np.ndarray) -> np.ndarray:
    """(J, J) bool: ``[j, k]`` when k is strictly below j (:func:`~.distances.ancestor_matrix`
    turned round, the diagonal off)."""
    A = ancestor_matrix(parents).T
    np.fill_diagonal(A, False)
    return A


def turn(L: np.ndarray, W: np.ndarray, parents: np.ndarray, movers: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Apply world-frame turns ``steps`` (f, q, 3), each about its joint ``movers[i]``, to the local
    rotations ``L`` (f, J, 3, 3) in place; ``W`` (f, J, 3, 3) are the world rotations they were
    linearised at. Returns the turns in each joint's parent frame, (f, q, 3, 3)."""
    out = np.empty(steps.shape[:2] + (3, 3))
    for i, j in enumerate(movers):
        R = _rotvec_matrices(steps[:, i])
        p = parents[j]
        if p >= 0:
            Wp = W[:, p]
            R = _matmul(_matmul(Wp, R, transpose_a=True), Wp)
        L[:, j] = _matmul(R, L[:, j])
        out[:, i] = R
    return out


def _rotvec_matrices(w: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3) (Rodrigues; compiled where
    kernels are loaded and the stack is large)."""
    if w.size >= 3 * 256 and _jit.ready():
        from ._fastrefine import rotvec_matrices

        return rotvec_matrices(w)
    th = np.linalg.norm(w, axis=-1)
    small = th < 1e-8
    s = np.where(small, 1.0 - th ** 2 / 6.0, np.sin(th) / np.where(small, 1.0, th))  # sin(t)/t
    c = np.where(small, 0.5 - th ** 2 / 24.0, (1.0 - np.cos(th)) / np.where(small, 1.0, th) ** 2)  # (1-cos t)/t^2
    K = np.zeros(w.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    return np.eye(3) + s[..., None, None] * K + c[..., None, None] * (K @ K)


def _matrix_rotvecs(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) of rotation matrices (..., 3, 3) (the log map, angles in [0, pi])."""
    cos = np.clip((np.einsum("...ii->...", R) - 1.0) * 0.5, -1.0, 1.0)
    th = np.arccos(cos)
    v = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    small = th < 1e-6
    near_pi = th > np.pi - 1e-4  # sin(th) vanishes: the axis from the symmetric part instead
    sin = np.sin(np.where(small | near_pi, 1.0, th))
    f = np.where(small, 0.5 + th ** 2 / 12.0, th / (2.0 * sin))
    out = f[..., None] * v
    if near_pi.any():
        S = 0.5 * (R[near_pi] + np.swapaxes(R[near_pi], -1, -2)) + np.eye(3)  # 2 n n^T, near pi
        k = np.argmax(np.einsum("...ii->...i", S), axis=-1)
        n = np.take_along_axis(S, k[:, None, None], axis=1)[:, 0]
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        n *= np.where((n * v[near_pi]).sum(axis=-1) < 0, -1.0, 1.0)[:, None]  # the side v points to
        out[near_pi] = th[near_pi][:, None] * n
    return out


def _median3(x: np.ndarray) -> np.ndarray:
    """Median of each keyframe and its two neighbours along axis 0 (K >= 3); at an end, of the
    three keyframes there (a first keyframe unlike the next two, or a second one, is no guide)."""
    a, b, c = x[:-2], x[1:-1], x[2:]  # the median of three, by comparisons (a value of theirs, exactly)
    out = np.maximum(np.minimum(a, b), np.minimum(np.maximum(a, b), c))
    return np.concatenate([out[:1], out, out[-1:]], axis=0)


def _bspline(c: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Uniform cubic B-spline with control points ``c`` (K, ...) at 0..K-1, at ``t`` (f,) in
    [0, K-1]; the ends extended linearly, so it starts at ``c[0]`` and ends at ``c[-1]``."""
    ext = np.concatenate([2 * c[:1] - c[1:2], c, 2 * c[-1:] - c[-2:-1]], axis=0)  # ext[i + 1] = c[i]
    i = np.clip(np.floor(t).astype(np.int64), 0, c.shape[0] - 2)
    u = (t - i).reshape((-1,) + (1,) * (c.ndim - 1))
    w0, w1 = (1 - u) ** 3 / 6, (3 * u ** 3 - 6 * u ** 2 + 4) / 6
    w2, w3 = (-3 * u ** 3 + 3 * u ** 2 + 3 * u + 1) / 6, u ** 3 / 6
    return w0 * ext[i] + w1 * ext[i + 1] + w2 * ext[i + 2] + w3 * ext[i + 3]


def _turns_at(c: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The rotations (f, q, 3, 3) of the corrections ``c`` (K, q, 3) (rotation vectors on keys at
    0..K-1) at times ``t`` (f,): their cubic B-spline (:func:`_bspline`), or ``c``'s one key."""
    return _rotvec_matrices(_bspline(c, t) if c.shape[0] > 1 else np.broadcast_to(c, (t.size,) + c.shape[1:]))


def refine_target(out: Motion, source: Motion, problem: DistanceProblem, info: SourceAnalysis,
                  options: RetargetOptions, n_jobs: int = 1) -> Motion:
    """Stage 10: the target's upper body re-solved on its own bones (:func:`refine_on_bones`,
    ``options.refine`` steps), its legs (``info``'s leg chains), pelvis and root as the feet left them.

    Only where the problem is posed on the joints two trees share (``problem.target_joints``: a
    rig's own joints are placed by the fit, and pointing its bones along solved directions gives
    back part of what the solve gained) and is no rescaled copy of one tree (``problem.rescaled``:
    it gives what the same tree gives); on one tree the solve's bones are the target's already.
    Rotations mode only.

    Parameters
    ----------
    out : Motion
        The clip as the channel stage wrote it.
    source : Motion
    problem : DistanceProblem
        The target side's (:meth:`~mocap_retarget.rig.sides.TargetSide.problem`).
    info : SourceAnalysis
        The target skeleton's.
    options : RetargetOptions
    n_jobs : int
        Threads (:func:`refine_on_bones`: the same values with any count).

    Returns
    -------
    Motion
        ``out`` itself where nothing is re-solved.
    """
    if options.mode != "rotations" or options.refine <= 0 or problem.target_joints is None or problem.rescaled:
        return out
    legs = sorted({int(j) for chain in info.parts.leg_chains for j in chain})
    return refine_on_bones(out, source, problem, legs, iterations=options.refine, contact_weight=options.contact_weight,
                           up=info.parts.up, n_jobs=n_jobs, ends=chain_ends(info))


def chain_ends(info: SourceAnalysis) -> np.ndarray | None:
    """The ends of the rig's upper chains, its head and each arm's wrist (joint indices), or None
    where its body is not found: a joint above two of them is the trunk (:func:`_trunk`)."""
    body = info.body
    if body is None:
        return None
    ends = [int(arm.end) for arm in body.arms.values()]
    if body.head is not None:
        ends.append(int(body.head))
    return np.array(sorted(ends), dtype=np.int64) if ends else None


def refine_on_bones(out: Motion, source: Motion, problem: DistanceProblem, legs: list[int], *, iterations: int = 2,
           contact_weight: float = 0.0, up: np.ndarray | None = None, n_jobs: int = 1,
           ends: np.ndarray | None = None) -> Motion:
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
    up : ndarray, shape (3,), optional
        The rig's up axis: with it (and the problem's touches), a point the source holds in touch
        keeps the source's side of the body's frontal plane (:func:`side_equations`).
    n_jobs : int
        Threads for the keyframes' steps (compiled) and the frames' rewritten angles: the same
        values with any count.

    Returns
    -------
    Motion
        The same skeleton and frames, the turned joints' angles rewritten.
    """
    sk, F = out.skeleton, out.n_frames
    parents = sk.parents
    points = problem.target_joints[problem.points.point_joint]
    free = np.array([len(set(sk.rotation_order(j))) == 3 for j in range(sk.n_joints)])
    movers = movable_joints(parents, points, legs, free)
    if iterations <= 0 or F < 2 or movers.size == 0:  # one frame: no keyframes to step between
        return out
    # keyframes evenly spaced from the first frame to the last, about RATE per second
    n_keys = min(F, int(np.ceil((F - 1) * out.frame_time * RATE)) + 1)
    keys = unique_ints(np.round(np.linspace(0, F - 1, n_keys)).astype(np.int64))
    step = (F - 1) / max(keys.size - 1, 1)
    n = problem.n_points
    iu = np.triu_indices(n, 1)
    use = problem.pi[iu] > 0
    a, b = iu[0][use], iu[1][use]
    src = problem.source_points(Motion(source.skeleton, source.values[keys], source.frame_time).positions())
    ds, delta, w = _pair_terms(src, problem, iu, use, contact_weight)  # (K, m)
    touches = problem.touches
    under = below(parents)
    Du, Dv = under[np.ix_(movers, points[a])], under[np.ix_(movers, points[b])]  # (q, m)
    seen = (Du != Dv).any(axis=0)  # pairs a turn changes (the others, as two feet, add nothing)
    if not seen.any():
        return out
    a, b, Du, Dv, sw, delta = a[seen], b[seen], Du[:, seen], Dv[:, seen], np.sqrt(w)[:, seen], delta[:, seen]
    lone = _lone_points(under, movers, points)
    keyed = Motion(sk, out.values[keys], out.frame_time)
    L, T = keyed.local_rotations(), keyed.local_translations()
    C = np.broadcast_to(np.eye(3), (keys.size, movers.size, 3, 3))  # corrections, parent frame
    sigma = SMOOTH / (step * out.frame_time)
    weight_scale = float(median0(w.ravel()))
    sides = _sides(src, touches, up, under[np.ix_(movers, points)], weight_scale)
    steps_at = _stepper(points, movers, a, b, Du, Dv, sw, delta, sides, None if sides is None else touches.body, up,
                        n_jobs)
    reach = _reach(ds[:, seen], touches, iu, use, seen, step * out.frame_time)
    for _ in range(iterations):
        W, X = forward_kinematics(parents, L, T)
        steps = _within_reach(steps_at(X), steps_at, X, points, a, b, sw, delta, reach)
        if keys.size >= 3:  # a keyframe unlike both neighbours (a glitch in the source) is no guide
            steps = _median3(steps)
        if sigma > 0.3:
            steps = gaussian_smooth(steps, sigma)
        steps = _untwisted(steps, X, movers, lone)
        C = turn(L, W, parents, movers, steps) @ C
    c = _matrix_rotvecs(C)
    fine = None
    if reach is not None:  # the contacts on every key of them
        fine = _contacts_kept(out, source, problem, iu, use, seen, contact_weight, up, under, movers, lone, iterations,
                              c, keys, step, src, weight_scale, n_jobs, ends)
    return _corrected(out, movers, c, step, n_jobs, fine)


def _pair_terms(src: np.ndarray, problem: DistanceProblem, iu, use: np.ndarray, contact_weight: float):
    """The problem's pairs ``iu`` [``use``] for source points ``src`` (f, n, 3): their source
    distances, targets (the solve's: a touch of the source scales by the statures) and weights
    (the paper's priorities and the contact weight), each (f, m)."""
    a, b = iu[0][use], iu[1][use]
    ds = np.linalg.norm(src[:, a] - src[:, b], axis=-1)
    touches = problem.touches
    if touches is None:
        delta = problem.ratio[iu][use] * ds
    else:
        delta = touches.target_ratio(problem.ratio[iu][use], ds, touches.pairs[iu][use], touches.scale[iu][use]) * ds
    w = np.broadcast_to(problem.pi[iu][use], ds.shape).copy()
    if contact_weight > 0:
        far = problem.counts[iu][use] >= 4
        tau1 = problem.tau1[iu][use]
        D = ds / np.where(tau1 > 0, tau1, 1.0)
        w += far * contact_weight * _contact_fade(D)
    return ds, delta, w


def _contacts_kept(out: Motion, source: Motion, problem: DistanceProblem, iu, use: np.ndarray, seen: np.ndarray,
                   contact_weight: float, up, under: np.ndarray, movers: np.ndarray, lone: np.ndarray, iterations: int,
                   c: np.ndarray, keyframes: np.ndarray, step: float, key_src: np.ndarray, weight_scale: float,
                   n_jobs: int, ends: np.ndarray | None = None):
    """The pairs the source holds in contact brought to their targets on each key of the contact:
    ``(c2, fine_step, limb)``, the further corrections (K2, p, 3) of the movers ``movers[limb]``
    (rotation vectors in each joint's parent frame, on keys ``fine_step`` frames apart), for
    :func:`_corrected`; None where the source holds no pair in contact.

    The keyframes' steps follow the clip, not the frame: a hand passing the hip in a walk, in
    contact for a few tenths of a second, gets the average of its neighbours' steps, median-
    filtered over three keyframes (PyMO's walk onto the 60-joint file: wrist-hip 0.0107 of the
    stature off as fitted, 0.0140 once stage 10 had run). So on the keys where the source holds a
    pair in contact (the solve's contact weight's measure, :func:`_contact_fade`), the same damped
    steps are taken once more, each key its own, on the clip as the keyframes' corrections ``c``
    (K, q, 3) left it, and on fixed targets: every pair where the keyframes left it, ``d``, and a
    pair in contact moved by the fast part of ``contact (delta - d)``, the part left once its
    low-pass over :data:`REACH_TIME` is taken off (the slow part is the keyframes' to weigh
    against the other pairs: pulled on each frame, it cost other pairs their distances, CMU 12
    onto Bandai's rig 0.891x -> 0.902x rotation copy's distance error). Only the limbs turn (no
    mover with two of the rig's upper chain ends below it, the head and the wrists ``ends``,
    :func:`_trunk`): a spine turned to keep a hand's contact moves the head and the other arm.
    A point the source holds on one side of the body's frontal plane is held no nearer the plane
    than the keyframes left it (nor than :func:`side_equations` asks). Each iteration's steps are
    median-filtered over three keys and low-passed over :data:`SMOOTH`, as the keyframes' are.

    The keys are the keyframes (``keyframes``, ``step`` frames apart, their source points
    ``key_src`` (K, n, 3)) and the frames halfway between: twice :data:`RATE`, two keys per
    :data:`SMOOTH`, whose low-pass leaves nothing the keys do not sample; a B-spline carries the
    corrections to the frames between, as the keyframes'. The keys are taken in chunks of
    :data:`_CONTACT_KEYS`, each with the keys around it that its low-passes reach (the same
    values as in one piece, to rounding): the source's points are posed on the new keys only, the
    rig's postures only in chunks the source holds a contact in, the pulls only on the pairs that
    may touch, and no array spans the clip but the corrections. The chunks are fixed, so
    ``n_jobs`` threads (a chunk each) give the same values as one."""
    touches = problem.touches
    sk, F = out.skeleton, out.n_frames
    limb = ~_trunk(under, movers, ends)
    if not limb.any():
        return None
    points = problem.target_joints[problem.points.point_joint]
    lm, lone = movers[limb], lone[limb]
    pairs = _limb_pairs(problem, iu, use, seen, under, lm, points)
    if pairs is None:
        return None
    a, b, Du, Dv, pick, on_may, ma, mb = pairs
    ja, jb = points[ma], points[mb]  # the rig joints of the pairs that may touch
    scale, ratio = touches.scale[ma, mb], problem.ratio[ma, mb]
    # the keys: the keyframes and the frames halfway between (those are new: their source points)
    keys = unique_ints(np.concatenate([keyframes, (keyframes[:-1] + keyframes[1:]) // 2]))
    K2 = keys.size
    at_key = np.searchsorted(keyframes, keys)
    new = keyframes[np.minimum(at_key, keyframes.size - 1)] != keys
    fine_step = (F - 1) / max(K2 - 1, 1)
    key_time = fine_step * out.frame_time
    sigma, sigma_reach = SMOOTH / key_time, REACH_TIME / key_time
    # the keys each chunk's low-passes reach: each iteration's median and Gaussian (3 sigma)
    halo = iterations * (max(1, int(round(3.0 * sigma))) + 2)
    far = max(1, int(round(3.0 * sigma_reach)))
    c2 = np.zeros((K2, lm.size, 3))

    def keyed(rows):
        return _keyed_turned(Motion(sk, out.values[keys[rows]], out.frame_time), keys[rows], movers, c, step)

    def chunk(s, e):
        lo, hi = max(0, s - halo), min(K2, e + halo)  # the keys the steps are taken on
        plo, phi = max(0, lo - far), min(K2, hi + far)  # ... and those the pull's low-pass reaches
        src = _key_points(problem, source, keys[plo:phi], new[plo:phi], key_src[at_key[plo:phi][~new[plo:phi]]])
        ds = np.linalg.norm(src[:, ma] - src[:, mb], axis=-1)  # (k, p)
        contact = _contact_fade(ds * scale)
        held = (contact > 0).any(axis=1)
        rows = np.flatnonzero(held[lo - plo:hi - plo])  # the keys in contact among lo:hi
        if rows.size == 0:
            return
        L, T = keyed(np.arange(lo, hi))
        W, X = forward_kinematics(sk.parents, L, T)
        # what the contacts ask beyond the keyframes' steps: on the keys in contact, the pull
        # low-passed over REACH_TIME; its fast part is this pass's
        at = rows + (lo - plo)  # ... their rows of src
        d = np.zeros(ds.shape)
        d[at] = np.linalg.norm(X[rows][:, ja] - X[rows][:, jb], axis=-1)
        out_of = held.copy()
        out_of[lo - plo:hi - plo] = False  # the keys in contact the steps do not reach
        if out_of.any():
            Xo = fk_positions(sk.parents, *keyed(np.flatnonzero(out_of) + plo))
            d[out_of] = np.linalg.norm(Xo[:, ja] - Xo[:, jb], axis=-1)
        pull = np.where(contact > 0, contact * (touches.target_ratio(ratio, ds, None, scale) * ds - d), 0.0)
        pull -= gaussian_smooth(pull, sigma_reach, n_jobs=1)  # its slow part is the keyframes'
        Pk = X[rows][:, points]
        target = np.linalg.norm(Pk[:, a] - Pk[:, b], axis=-1)
        target[:, on_may] += pull[at]
        _, _, w = _pair_terms(src[at], problem, iu, pick, contact_weight)
        sides = _no_nearer(_sides(src[at], touches, up, under[np.ix_(lm, points)], weight_scale), Pk, touches, up)
        steps_at = _stepper(points, lm, a, b, Du, Dv, np.sqrt(w), target, sides,
                            None if sides is None else touches.body, up, 1)
        C = _turned(L, T, W, X, sk.parents, lm, lone, rows, steps_at, iterations, sigma)
        c2[s:e] = _matrix_rotvecs(C[s - lo:e - lo])

    run_blocks(chunk, [(s, min(K2, s + _CONTACT_KEYS)) for s in range(0, K2, _CONTACT_KEYS)], n_jobs)
    if not c2.any():
        return None
    return c2, fine_step, np.flatnonzero(limb)


def _key_points(problem: DistanceProblem, source: Motion, frames: np.ndarray, new: np.ndarray,
                known: np.ndarray) -> np.ndarray:
    """The problem's source points (f, n, 3) on the clip's ``frames`` (f,): ``known`` (those of
    the frames not ``new``, in order), the ``new`` ones posed."""
    src = np.empty((frames.size,) + known.shape[1:])
    src[~new] = known
    if new.any():
        src[new] = problem.source_points(Motion(source.skeleton, source.values[frames[new]], source.frame_time).positions())
    return src


def _limb_pairs(problem: DistanceProblem, iu, use: np.ndarray, seen: np.ndarray, under: np.ndarray, lm: np.ndarray,
                points: np.ndarray):
    """:func:`_contacts_kept`'s pairs: of the problem's pairs ``iu`` [``use``][``seen``], those a
    turn of the limbs' movers ``lm`` changes, ``a``, ``b`` (points), ``Du``, ``Dv`` (q, m) (their
    ends below each mover), ``pick`` (the same pairs as a mask over ``iu``), ``on_may`` (which of
    them may touch, :attr:`~.problem.Touches.pairs`) and those pairs' points; None where none
    may touch."""
    pa, pb = iu[0][use][seen], iu[1][use][seen]
    Du, Dv = under[np.ix_(lm, points[pa])], under[np.ix_(lm, points[pb])]
    lp = (Du != Dv).any(axis=0)  # the pairs a limb's turn changes
    may = lp & (problem.touches.pairs[pa, pb] > 0)  # ... of them, those that may touch
    if not may.any():
        return None
    pick = np.zeros_like(use)
    pick[np.flatnonzero(use)[seen][lp]] = True
    return pa[lp], pb[lp], Du[:, lp], Dv[:, lp], pick, np.flatnonzero(may[lp]), pa[may], pb[may]


def _no_nearer(sides, P: np.ndarray, touches, up: np.ndarray):
    """:func:`_sides`' terms with each point held no nearer the body's frontal plane than it is in
    ``P`` (f, n, 3) (the keys' points as the keyframes left them), and not held where it is on
    the other side; None stays None."""
    if sides is None:
        return None
    want, ssw, pelvis = sides[0], sides[1], sides[3]
    normal = frontal_normal(P, touches.body, up)
    have = np.sign(want) * np.einsum("fnk,fk->fn", P - P[:, pelvis:pelvis + 1], normal)
    want = np.sign(want) * np.minimum(np.abs(want), np.maximum(have, 0.0) / SIDE_MARGIN)
    return (want, np.where(have > 0, ssw, 0.0)) + sides[2:]


def _turned(L: np.ndarray, T: np.ndarray, W: np.ndarray, X: np.ndarray, parents: np.ndarray, movers: np.ndarray,
            lone: np.ndarray, rows: np.ndarray, steps_at, iterations: int, sigma: float) -> np.ndarray:
    """The keys' corrections (k, q, 3, 3) (parent frame) of ``iterations`` steps of ``steps_at``
    on the keys ``rows`` (the others step by the smoothing alone): each iteration's steps
    median-filtered over three keys, low-passed over ``sigma`` keys, untwisted and turned into the
    local rotations ``L`` (k, J, 3, 3) in place; ``W``, ``X`` their FK with ``T``."""
    k = L.shape[0]
    C = np.broadcast_to(np.eye(3), (k, movers.size, 3, 3))
    for it in range(iterations):
        if it:
            W, X = forward_kinematics(parents, L, T)
        steps = np.zeros((k, movers.size, 3))
        steps[rows] = steps_at(np.ascontiguousarray(X[rows]))
        if k >= 3:  # as the keyframes' steps: a key unlike both neighbours is no guide
            steps = _median3(steps)
        steps = gaussian_smooth(steps, sigma, n_jobs=1)
        R = turn(L, W, parents, movers, _untwisted(steps, X, movers, lone))
        C = _matmul(R.reshape(-1, 3, 3), np.ascontiguousarray(C).reshape(-1, 3, 3)).reshape(R.shape)
    return C


def _keyed_turned(m: Motion, frames: np.ndarray, movers: np.ndarray, c: np.ndarray, step: float):
    """Local rotations and translations (f, J, 3, 3), (f, J, 3) of ``m``, the clip's ``frames``
    (f,), with the keyframes' corrections ``c`` (K, q, 3) of ``movers`` (keyframes ``step``
    frames apart) taken, as :func:`_corrected` takes them."""
    L, T = m.local_rotations(), m.local_translations()
    R = _turns_at(c, frames / step)
    for i, j in enumerate(movers):
        L[:, j] = _matmul(R[:, i], L[:, j])
    return L, T


def _trunk(under: np.ndarray, movers: np.ndarray, ends: np.ndarray | None = None) -> np.ndarray:
    """(q,) bool: the movers of the trunk, those with two of the upper chains' ends ``ends`` (the
    head, the wrists: :func:`chain_ends`) below them (a spine over both arms, a chest over an arm
    and the head); a collar, an upper arm, a hand over its fingers or a neck is a limb's. Without
    ``ends``, the movers with two others below them on separate branches. ``under`` (J, J) says
    which joint is below which (strictly).

    Examples
    --------
    >>> under = below(np.array([-1, 0, 1, 2, 1, 4, 1]))  # a chest (1) over two arms (2-3, 4-5) and a head (6)
    >>> _trunk(under, np.array([1, 2, 3, 4, 5, 6]), np.array([3, 5, 6])).tolist()
    [True, False, False, False, False, False]
    >>> _trunk(under, np.array([1, 2, 3, 4, 5, 6])).tolist()
    [True, False, False, False, False, False]
    """
    if ends is not None and len(ends):
        return under[np.ix_(movers, np.asarray(ends, dtype=np.int64))].sum(axis=1) >= 2
    um = under[np.ix_(movers, movers)]
    apart = ~(um | um.T)  # pairs of movers neither of which is below the other
    np.fill_diagonal(apart, False)  # (a mover is no branch apart from itself)
    return np.array([bool(apart[np.ix_(um[i], um[i])].any()) for i in range(movers.size)], dtype=bool)


def _corrected(out: Motion, movers: np.ndarray, c: np.ndarray, step: float, n_jobs: int, fine=None) -> Motion:
    """``out`` with the movers' local rotations turned by the keyframes' corrections ``c``
    (K, q, 3) (rotation vectors, keyframes ``step`` frames apart), each frame's by their cubic
    B-spline (piecewise-linear corrections would kink at every keyframe), block by block in up
    to ``n_jobs`` threads (each block writes its own frames)."""
    sk = out.skeleton
    values = out.values.copy()

    def rewrite(s, e):
        local = np.stack([out.local_rotation(int(j), s, e) for j in movers], axis=1)
        R = _turns_at(c, np.arange(s, e) / step)
        if fine is not None:  # the contacts' corrections on top (:func:`_contacts_kept`)
            c2, fine_step, idx = fine
            R2 = _turns_at(c2, np.arange(s, e) / fine_step)
            R[:, idx] = _matmul(R2.reshape(-1, 3, 3), np.ascontiguousarray(R[:, idx]).reshape(-1, 3, 3)).reshape(R2.shape)
        put_angles(values, sk, out, movers, _matmul(R.reshape(-1, 3, 3), local.reshape(-1, 3, 3)).reshape(R.shape),
                   s, e)

    run_blocks(rewrite, frame_blocks(out.n_frames, sk.n_joints, n_jobs=n_jobs), n_jobs)
    return Motion(sk, values, out.frame_time)


def _stepper(points, movers, a, b, Du, Dv, sw, delta, sides, body, up, n_jobs=1):
    """The keyframes' damped Gauss-Newton steps as a function of their positions X (K, J, 3) ->
    (K, q, 3): :func:`_step` (with :func:`side_equations` where ``sides`` holds some), or its
    compiled kernel (:func:`._fastrefine.refine_steps`, keyframes in ``n_jobs`` threads) where
    kernels cost nothing to load. An optional second argument (K, m) takes the place of the
    square-root weights ``sw``."""
    if _jit.ready():
        from ._fastrefine import pair_movers, point_movers, refine_steps

        by_pair = pair_movers(Du, Dv)
        by_point = None if sides is None else point_movers(sides[2])
        sw, delta = np.ascontiguousarray(sw), np.ascontiguousarray(delta)

        def compiled(X, weights=None):
            held = None if sides is None else (sides[0], sides[1], frontal_normal(X[:, points], body, up), sides[3],
                                               by_point)
            w = sw if weights is None else np.ascontiguousarray(weights)
            return refine_steps(X, points, movers, a, b, by_pair, w, delta, held, SIDE_MARGIN, DAMPING, n_jobs)

        return compiled

    def chunked(X, weights=None):
        w = sw if weights is None else weights
        steps = np.empty((X.shape[0], movers.size, 3))
        for s in range(0, X.shape[0], _CHUNK):
            e = slice(s, s + _CHUNK)
            steps[e] = _step(X[e], points, movers, a, b, Du, Dv, w[e], delta[e], None if sides is None else (
                sides[0][e], sides[1][e], frontal_normal(X[e][:, points], body, up)) + sides[2:])
        return steps

    return chunked


def _contact_fade(d: np.ndarray) -> np.ndarray:
    """The solve's contact weight's fade for scaled distances ``d``: 1 below
    :data:`~.solver.CONTACT_RANGE`'s start, 0 from its end, smooth between."""
    lo, hi = CONTACT_RANGE
    return smoothstep(np.clip((hi - d) / (hi - lo), 0.0, 1.0))


@dataclass
class _Reach:
    """What :func:`_within_reach` needs (:func:`_reach`): the gap (rig units) at which a weight is
    halved, the time (keyframes) over which a gap counts and the slow part is kept, and each
    pair's contact (K, m) in [0, 1], whose weight is kept."""

    gap: float
    sigma: float
    contact: np.ndarray


def _reach(ds: np.ndarray, touches, iu, use: np.ndarray, seen: np.ndarray, key_time: float) -> _Reach | None:
    """:func:`_within_reach`'s terms for the pairs ``iu`` [``use``][``seen``] (source distances ``ds``
    (K, m) at keyframes ``key_time`` seconds apart): the rig's stature times :data:`REACH`,
    :data:`REACH_TIME` in keyframes, and how far each pair is in contact in the source, as the
    solve's contact weight tells it (:attr:`~.problem.Touches.scale`-d distance within
    :data:`~.solver.CONTACT_RANGE`, pairs that may touch); None without touches."""
    if touches is None or touches.stature <= 0:
        return None
    contact = _contact_fade(ds * touches.scale[iu][use][seen]) * touches.pairs[iu][use][seen]
    return _Reach(REACH * touches.stature * touches.ratio, REACH_TIME / key_time, contact)


def _within_reach(steps: np.ndarray, steps_at, X: np.ndarray, points: np.ndarray, a: np.ndarray, b: np.ndarray,
                  sw: np.ndarray, delta: np.ndarray, reach: _Reach | None) -> np.ndarray:
    """The keyframes' steps (K, q, 3) with the pairs the rig does not reach giving way (``steps``
    itself where ``reach`` is None: no touches, no stature).

    A pair whose target the rig's own bones cannot give (its rigid pelvis, another family's
    build: H36M's wrist beside its hip, 0.15 of the stature, is 0.09 on the 60-joint file's rig
    posed alike) pulls the posture to a compromise with the pairs that oppose it, and that
    compromise moves with the posture: the arm swung in and out at the walk's pace, which is no
    motion of the source's (1.13x rotation copy's jitter there). So each pair's weight falls with
    its gap from its target over the last second or so (Cauchy: ``1 / (1 + (g / gap)^2)``, ``g``
    the gap's root mean square over ``sigma`` keyframes), except while the source holds the pair in
    contact; and of what the full step would have added, only the slow part (the same time) is
    kept, so the pull such a pair keeps on average stays, without its swing.

    ``steps`` the full steps at ``X`` (K, J, 3); ``steps_at`` the stepper (:func:`_stepper`);
    ``points``, ``a``, ``b``, ``sw``, ``delta`` as there."""
    if reach is None:
        return steps
    P = X[:, points]
    gap = (np.linalg.norm(P[:, a] - P[:, b], axis=-1) - delta) / reach.gap
    gap2 = gaussian_smooth(gap ** 2, reach.sigma) if gap.shape[0] > 1 else gap ** 2
    weight = reach.contact + (1.0 - reach.contact) / (1.0 + gap2)
    held = steps_at(X, sw * np.sqrt(weight))
    gone = steps - held
    if gone.shape[0] >= 3:
        gone = _median3(gone)
    return held + gaussian_smooth(gone, reach.sigma)


def _sides(src: np.ndarray, touches, up: np.ndarray | None, under: np.ndarray, weight_scale: float):
    """What :func:`side_equations` needs but the rig's normal, for the keyframes' source points
    ``src`` (K, n, 3): the source's signed distances in the rig's units (K, n), the square-root
    weights (K, n) (``weight_scale``, the median weight of the problem's pairs, times
    :data:`SIDE_WEIGHT`), ``under`` (q, n) and the pelvis point; None where nothing is held (no up
    axis, no touches or no body in them, no point in touch clear of the plane)."""
    if up is None or touches is None or touches.body is None:
        return None
    dist, weight = source_sides(src, touches, under.any(axis=0))  # the points a turn moves
    if not weight.any():
        return None
    return dist * touches.ratio, weight * np.sqrt(SIDE_WEIGHT * weight_scale), under, touches.body[0]


def _lone_points(under: np.ndarray, movers: np.ndarray, points: np.ndarray) -> np.ndarray:
    """For each mover (q,), the rig joint of its one shared point below (a forearm's hand, a
    neck's head), -1 where it has none or several: ``under`` (J, J) says which joint is below which."""
    lone = np.full(movers.size, -1, dtype=np.int64)
    for i, j in enumerate(movers):
        ks = {int(p) for p in points if p != j and under[j, p]}
        if len(ks) == 1:
            lone[i] = ks.pop()
    return lone


def _untwisted(steps: np.ndarray, X: np.ndarray, movers: np.ndarray, lone: np.ndarray) -> np.ndarray:
    """Steps (f, q, 3) without their turn about the line from a mover to its lone shared point
    below (:func:`_lone_points`): no distance sees that turn, so it is no step of the problem's,
    only what the smoothing of the steps and their coupling left (6.6 degrees of a CMU 12
    forearm's twist on its jumping first frame onto PyMO's rig, with the source's touches)."""
    k = np.flatnonzero(lone >= 0)
    if k.size == 0:
        return steps
    axis = X[:, lone[k]] - X[:, movers[k]]  # (f, k, 3), world frame as the steps are
    axis /= np.maximum(np.linalg.norm(axis, axis=-1, keepdims=True), 1e-300)
    steps = steps.copy()
    steps[:, k] -= (steps[:, k] * axis).sum(axis=-1, keepdims=True) * axis
    return steps


def normal_equations(X: np.ndarray, points: np.ndarray, movers: np.ndarray, a: np.ndarray, b: np.ndarray,
                     Du: np.ndarray, Dv: np.ndarray, sw: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton normal equations of the pair residuals ``sw * (|x_a - x_b| - delta)`` in the
    world-frame rotation vectors of ``movers`` (q,), each about its joint: ``J^T J`` (f, 3q, 3q) and
    ``J^T r`` (f, 3q, 1), for positions X (f, J, 3), the rig joint of each point ``points`` (n,),
    pairs ``a``, ``b`` (m,) of points, ``Du``, ``Dv`` (q, m) whether each pair's ends are below
    each mover, square-root weights ``sw`` (f, m) and targets ``delta`` (f, m)."""
    f = X.shape[0]
    P = X[:, points]
    diff = P[:, a] - P[:, b]
    dist = np.linalg.norm(diff, axis=-1)
    unit = diff / np.maximum(dist, 1e-12)[..., None]
    r = sw * (dist - delta)
    x = X[:, movers]  # (f, q, 3)
    # a turn w about joint j moves every point below it by w x (x - x_j): the pair's distance
    # changes by w . ((x_u - x_j) x e) for u below j, minus the same for v. As e is along
    # x_a - x_b, x_a x e = x_b x e (the pair line's moment c), so the row of mover j is
    # (Du - Dv) (c - x_j x e), written straight into J^T, (f, q, 3, m)
    c = np.cross(P[:, a], unit)  # (f, m, 3)
    scale = ((Du ^ Dv) * np.where(Du, 1.0, -1.0))[None] * sw[:, None, :]  # (Du - Dv) sqrt(w), (f, q, m)
    Jt = np.empty((f, movers.size, 3, a.size))
    for k, (i1, i2) in enumerate(((1, 2), (2, 0), (0, 1))):
        xe = x[:, :, None, i1] * unit[:, None, :, i2] - x[:, :, None, i2] * unit[:, None, :, i1]  # (x_j x e)_k
        np.multiply(c[:, None, :, k] - xe, scale, out=Jt[:, :, k])
    Jt = Jt.reshape(f, 3 * movers.size, a.size)
    return Jt @ np.swapaxes(Jt, 1, 2), Jt @ r[..., None]


def frontal_normal(P: np.ndarray, body: tuple[int, int, int], up: np.ndarray) -> np.ndarray:
    """The body's forward normal (f, 3): (left hip - right hip) x up, of unit length, for points
    P (f, n, 3) and ``body`` the points of the pelvis and the two hips; 0 on a frame whose hip line
    is within 30 degrees of the up axis (a body lying on its side has no frontal plane here).

    >>> P = np.array([[[0.0, 1, 0], [0.1, 1, 0], [-0.1, 1, 0]]])  # x: the body's left, y: up
    >>> frontal_normal(P, (0, 1, 2), np.array([0.0, 1, 0])).round(6).tolist()  # facing +z
    [[0.0, 0.0, 1.0]]
    """
    side = P[:, body[1]] - P[:, body[2]]
    n = np.cross(side, np.asarray(up, dtype=np.float64))
    size = np.linalg.norm(n, axis=-1, keepdims=True)
    ok = size > 0.5 * np.linalg.norm(side, axis=-1, keepdims=True)
    return np.where(ok, n / np.where(ok, size, 1.0), 0.0)


def source_sides(src: np.ndarray, touches, only: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """For the source's points ``src`` (f, n, 3): each point's signed distance from the body's
    frontal plane through the pelvis (f, n), and the weight (f, n) in [0, 1] of keeping that side
    on the rig: the point touches another (its :attr:`~.problem.Touches.scale`-d distance within
    :data:`~.solver.CONTACT_RANGE`, the contact weight's fade) and is clear of the plane
    (:data:`SIDE_CLEAR`); ``only`` (n,) bool, if given, the points whose weight is wanted (the
    others' is 0)."""
    normal = frontal_normal(src, touches.body, touches.up)
    p = touches.body[0]
    dist = np.einsum("fnk,fk->fn", src - src[:, p:p + 1], normal)
    touch = np.zeros(dist.shape)  # the contact weight's fade: a point pulled to another keeps its side meanwhile
    U, V = np.nonzero(np.triu(touches.pairs, 1))
    if only is not None:
        U, V = U[only[U] | only[V]], V[only[U] | only[V]]
    t = _contact_fade(np.linalg.norm(src[:, U] - src[:, V], axis=-1) * touches.scale[U, V])  # (f, pairs)
    for u in unique_ints(np.concatenate([U, V])):
        if only is None or only[u]:
            touch[:, u] = np.maximum(0.0, t[:, (U == u) | (V == u)].max(axis=1))
    H = touches.stature
    clear = smoothstep(np.clip((np.abs(dist) / H - SIDE_CLEAR) / SIDE_CLEAR, 0.0, 1.0)) if H > 0 else 0.0 * dist
    return dist, touch * clear


def side_equations(X: np.ndarray, points: np.ndarray, movers: np.ndarray, held, JtJ: np.ndarray,
                   Jtr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The normal equations with the sides kept: where a point the source holds in touch lies on
    the other side of the body's frontal plane than the source's (or nearer it than
    :data:`SIDE_MARGIN` of the source's distance), the residual ``sqrt(w) (side * s - margin)``
    of its signed distance ``s`` joins them.

    The distance problem cannot tell the two sides apart: a hand held at the pelvis is as far from
    the pelvis and the hips in front of the body as behind it. On a rig of other proportions the
    solve and the fit can put it behind (the Bandai bow onto H36M's rig, the whole bow), or let it
    pass from one side to the other and back (onto the 60-joint file, over 20-30 frames twice: the
    jitter of the clip).

    ``held``: the source's signed distances times the statures' ratio (f, n), the weights (f, n)
    (:func:`source_sides` times ``sqrt`` of the stage's weight), the rig's frontal normal (f, 3),
    ``under`` (q, n) which points are below each mover, and the pelvis point. ``JtJ`` (f, 3q, 3q)
    and ``Jtr`` (f, 3q, 1) from :func:`normal_equations`; new arrays are returned."""
    want, sw, normal, under, pelvis = held
    P = X[:, points]
    dist = np.einsum("fnk,fk->fn", P - P[:, pelvis:pelvis + 1], normal)
    sign = np.sign(want)
    r = np.minimum(0.0, sign * dist - SIDE_MARGIN * np.abs(want))  # (f, n): 0 on the source's side
    f, q = X.shape[0], movers.size
    for u in np.flatnonzero(((r < 0) & (sw > 0)).any(axis=0)):
        above = np.flatnonzero(under[:, u])
        if above.size == 0:
            continue
        w = sw[:, u] * (r[:, u] < 0)
        J = np.zeros((f, 1, 3 * q))
        for i in above:
            # a turn w about mover j moves the point by w x (x_u - x_j): its distance from the
            # plane changes by w . ((x_u - x_j) x n)
            J[:, 0, 3 * i:3 * i + 3] = (sign[:, u] * w)[:, None] * np.cross(P[:, u] - X[:, movers[i]], normal)
        Jt = np.swapaxes(J, 1, 2)
        JtJ = JtJ + Jt @ J
        Jtr = Jtr + Jt * (w * r[:, u])[:, None, None]
    return JtJ, Jtr


def _step(X: np.ndarray, points: np.ndarray, movers: np.ndarray, a: np.ndarray, b: np.ndarray, Du: np.ndarray,
          Dv: np.ndarray, sw: np.ndarray, delta: np.ndarray, held=None) -> np.ndarray:
    """One damped Gauss-Newton step (f, q, 3) of :func:`normal_equations` (and
    :func:`side_equations` with ``held``): world-frame rotation vectors, each about its joint."""
    f = X.shape[0]
    JtJ, Jtr = normal_equations(X, points, movers, a, b, Du, Dv, sw, delta)
    if held is not None:
        JtJ, Jtr = side_equations(X, points, movers, held, JtJ, Jtr)
    diag = np.einsum("fii->fi", JtJ)
    # each joint damped alike about every axis (the mean of its 3x3 block's diagonal): damping by
    # axis would put part of a step on a turn no distance sees (a neck about its head, a forearm
    # about its hand: 9-13 degrees of twist on CMU 12 onto Bandai's rig); the floor keeps the
    # system regular where a joint's block is zero (its step is then 0)
    per_joint = np.repeat(diag.reshape(f, movers.size, 3).mean(axis=2), 3, axis=1)
    floor = np.maximum(1e-12 * diag.mean(axis=1, keepdims=True), np.finfo(np.float64).tiny)
    A = JtJ + (DAMPING * per_joint + floor)[..., None] * np.eye(JtJ.shape[1])
    return -np.linalg.solve(A, Jtr)[..., 0].reshape(f, movers.size, 3)

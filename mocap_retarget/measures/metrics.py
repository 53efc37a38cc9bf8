"""Per-frame error measures of a retargeted clip, computed on the output as written.

All functions are batched over frames and work in chunks of frames, so memory stays bounded
on long clips.

bone error
    max over bones of |L_out - L_target| / L_target, per frame (bones: joints that end a real
    bone of non-zero target length).
distance error
    sqrt(sum pi (d - delta)^2 / sum pi delta^2) per frame, over the pairs of the distance
    problem: d the output's inter-joint distances, delta = tau2 * D_source, pi the priorities
    (on another rig, the pairs it holds rigid against its own distance and the pairs the source
    holds in touch against the statures' ratio: :func:`pair_metrics`).
"""

from __future__ import annotations

import numpy as np

from ..method.contacts import heights

CHUNK = 4096


def bone_lengths(positions: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Length of the bone ending at each joint, shape (F, J) (0 for roots)."""
    par = np.where(parents < 0, np.arange(parents.size), parents)
    return np.linalg.norm(positions - positions[:, par], axis=-1)


def bone_error(positions: np.ndarray, parents: np.ndarray, target_lengths: np.ndarray,
               bones: np.ndarray | None = None) -> np.ndarray:
    """Relative bone-length error per frame.

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
        Output joint positions.
    parents : ndarray, shape (J,)
    target_lengths : ndarray, shape (J,)
        Target length of the bone ending at each joint.
    bones : ndarray, shape (J,), bool, optional
        Joints that end a real bone (default: every non-root joint).

    Returns
    -------
    ndarray, shape (F,)
        max_j |L_j - L*_j| / L*_j over bones with L*_j > 0 (0 when there is none).
    """
    F = positions.shape[0]
    scale = float(np.max(target_lengths)) if target_lengths.size else 0.0
    use = (parents >= 0) & (target_lengths > 1e-9 * max(scale, 1e-300))
    if bones is not None:
        use &= bones
    if F == 0 or not use.any():
        return np.zeros(F)
    lengths = bone_lengths(positions, parents)[:, use]
    return np.max(np.abs(lengths - target_lengths[use]) / target_lengths[use], axis=1)


def distance_error(out_points: np.ndarray, src_points: np.ndarray, ratio: np.ndarray,
                   weights: np.ndarray, fixed: np.ndarray | None = None) -> np.ndarray:
    """Weighted relative distance error per frame.

    Parameters
    ----------
    out_points, src_points : ndarray, shape (F, n, 3)
        Output and source point positions (joints merged as in the distance problem).
    ratio : ndarray, shape (n, n)
        tau2 / tau1, so that delta = ratio * ||src_u - src_v||.
    weights : ndarray, shape (n, n)
        Priorities pi (0 for pairs outside the problem).
    fixed : ndarray, shape (n, n), optional
        The target's own distances of the pairs it holds rigid (NaN elsewhere): their delta
        (see :func:`pair_metrics`).

    Returns
    -------
    ndarray, shape (F,)
        sqrt(sum pi (d - delta)^2 / sum pi delta^2); 0 where sum pi delta^2 is 0.
    """
    return pair_metrics(out_points, src_points, ratio, weights, fixed=fixed)["distance_error"]


def stress(out_points: np.ndarray, src_points: np.ndarray, ratio: np.ndarray, weights: np.ndarray,
           fixed: np.ndarray | None = None) -> np.ndarray:
    """The weighted stress 1/2 sum_{u<v} pi (d - delta)^2 of each output frame, shape (F,)
    (``fixed`` as in :func:`distance_error`)."""
    return pair_metrics(out_points, src_points, ratio, weights, fixed=fixed)["stress"]


def summarize(values: np.ndarray) -> dict[str, float]:
    """Median, mean, max of a per-frame array (0 for an empty one); never NaN."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"median": 0.0, "mean": 0.0, "max": 0.0}
    return {"median": float(np.median(v)), "mean": float(np.mean(v)), "max": float(np.max(v))}


# ------------------------------------------------------------------------------ motion quality
#: contacts: pairs at least CONTACT_BONES bones apart whose source D is below CONTACT_D
CONTACT_D = 0.1
CONTACT_BONES = 3


def foot_skating(positions: np.ndarray, planted_mask: np.ndarray, lowest: np.ndarray, up: np.ndarray,
                 leg: float, frame_time: float) -> tuple[np.ndarray, float]:
    """Horizontal speed of planted feet, in leg lengths per second.

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
        Output positions.
    planted_mask, lowest : ndarray, shape (F, K)
        From :func:`mocap_retarget.method.contacts.planted` on the source.

    Returns
    -------
    per_frame : ndarray, shape (F,)
        Mean over the feet planted in frames f and f+1 of the horizontal speed of the joint that
        is the source's lowest in frame f (0 where no foot is planted).
    mean : float
        Mean over every planted (frame, foot).
    """
    F, K = planted_mask.shape
    per_frame = np.zeros(F)
    if F < 2 or K == 0 or leg <= 0:
        return per_frame, 0.0
    both = planted_mask[:-1] & planted_mask[1:]
    f_idx = np.arange(F - 1)
    speeds = np.zeros((F - 1, K))
    for k in range(K):
        j = lowest[:-1, k]
        d = positions[f_idx + 1, j] - positions[f_idx, j]
        d = d - (d @ up)[:, None] * up
        speeds[:, k] = np.linalg.norm(d, axis=-1) / frame_time / leg
    count = both.sum(axis=1)
    per_frame[:-1] = np.divide((speeds * both).sum(axis=1), count, out=np.zeros(F - 1), where=count > 0)
    total = both.sum()
    return per_frame, float((speeds * both).sum() / total) if total else 0.0


# ------------------------------------------------------------------------------ toe contacts
#: a source toe is in contact while it is within CONTACT_HEIGHT leg lengths of its lowest height
#: in the clip and moves horizontally slower than CONTACT_SPEED leg lengths per second (the
#: slower of its steps into and out of the frame, so landing and take-off frames count)
CONTACT_HEIGHT = 0.05
CONTACT_SPEED = 0.5
#: during source contacts, the output toe may move at most this much faster (target leg lengths
#: per second) than the source's toe scaled by the leg ratio
CATCH_UP_MARGIN = 0.05


def horizontal_speeds(positions: np.ndarray, joints: list[int], up: np.ndarray, frame_time: float) -> np.ndarray:
    """Horizontal speed of each joint over each step (f, f+1), shape (F-1, K), units per second."""
    p = positions[:, joints]
    d = np.diff(p, axis=0)
    d = d - (d @ up)[..., None] * up
    return np.linalg.norm(d, axis=-1) / frame_time


def toe_contacts(positions: np.ndarray, toes: list[int], up: np.ndarray, leg: float,
                 frame_time: float) -> np.ndarray:
    """Frames where each source toe is in contact with the ground (the measure's definition).

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
        Source positions.
    toes : list of int
        Toe joint of each foot (:func:`toe_joints`), K of them.
    up : ndarray, shape (3,)
    leg : float
        Source leg length.
    frame_time : float

    Returns
    -------
    ndarray, shape (F, K), bool
        The toe is within CONTACT_HEIGHT x leg of its lowest height in the clip and the slower of
        its horizontal steps into and out of the frame is below CONTACT_SPEED x leg per second.
    """
    F, K = positions.shape[0], len(toes)
    if F == 0 or K == 0 or leg <= 0:
        return np.zeros((F, K), dtype=bool)
    h = positions[:, toes] @ up
    low = h - h.min(axis=0) < CONTACT_HEIGHT * leg
    if F == 1:
        return low
    v = horizontal_speeds(positions, toes, up, frame_time)
    slow = np.full((F, K), np.inf)
    slow[:-1] = v
    slow[1:] = np.minimum(slow[1:], v)
    return low & (slow < CONTACT_SPEED * leg)


def contact_skating(positions: np.ndarray, contacts: np.ndarray, toes: list[int], up: np.ndarray, leg: float,
                    frame_time: float) -> tuple[np.ndarray, float]:
    """Horizontal toe speed over pairs of consecutive contact frames, in leg lengths per second.

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
        Output positions (or the source's, for its own skating).
    contacts : ndarray, shape (F, K), bool
        The source's contacts (:func:`toe_contacts`).
    toes : list of int
    up : ndarray, shape (3,)
    leg : float
        Leg length of the skeleton of ``positions``.
    frame_time : float

    Returns
    -------
    per_frame : ndarray, shape (F,)
        Mean over the feet in contact in frames f and f+1 of the toe's speed over that step
        (0 where there is none).
    mean : float
        Mean over every (step, foot) in contact.
    """
    F, K = contacts.shape
    per_frame = np.zeros(F)
    if F < 2 or K == 0 or leg <= 0:
        return per_frame, 0.0
    both = contacts[:-1] & contacts[1:]
    v = horizontal_speeds(positions, toes, up, frame_time) / leg
    count = both.sum(axis=1)
    total = (v * both).sum(axis=1)
    per_frame[:-1] = np.divide(total, count, out=np.zeros(F - 1), where=count > 0)
    n = int(both.sum())
    return per_frame, float(total.sum() / n) if n else 0.0


def toe_catch_up(out_positions: np.ndarray, src_positions: np.ndarray, contacts: np.ndarray, toes: list[int],
                 up: np.ndarray, leg_out: float, leg_src: float, frame_time: float, *,
                 out_toes: list[int] | None = None, out_up: np.ndarray | None = None,
                 ratio: float | None = None) -> tuple[np.ndarray, float, int]:
    """How much faster the output toe moves than the source's (scaled), on steps touching a contact.

    On every step (f, f+1) where the source toe is in contact in frame f or f+1, the output toe's
    horizontal speed minus the source toe's speed times the leg ratio ``leg_out / leg_src``, in
    output leg lengths per second. A foot that catches up after a lock moves faster than the
    source's: the check is that this stays below CATCH_UP_MARGIN on every step. ``out_toes`` and
    ``out_up`` are the output's toe joints and up axis where its skeleton is another rig
    (default: ``toes`` and ``up``), and ``ratio`` the run's leg ratio there (the rig's legs
    measured hip to ankle, since a rig may lack toes; default ``leg_out / leg_src``).

    Returns
    -------
    per_frame : ndarray, shape (F,)
        Largest excess over the feet of step (f, f+1) (0 where no step touches a contact, and
        never below 0).
    worst : float
        The largest excess (0 when none is positive).
    worst_frame : int
        Frame f of that step (-1 when there is no contact).
    """
    F, K = contacts.shape
    per_frame = np.zeros(F)
    if F < 2 or K == 0 or leg_out <= 0 or leg_src <= 0:
        return per_frame, 0.0, -1
    touch = contacts[:-1] | contacts[1:]
    if not touch.any():
        return per_frame, 0.0, -1
    out_toes = toes if out_toes is None else out_toes
    out_up = up if out_up is None else out_up
    v_src = horizontal_speeds(src_positions, toes, up, frame_time)
    excess = horizontal_speeds(out_positions, out_toes, out_up, frame_time) / leg_out - (
        v_src / leg_src if ratio is None else ratio * v_src / leg_out)
    excess = np.where(touch, excess, -np.inf).max(axis=1)
    f = int(np.argmax(excess))
    per_frame[:-1] = np.maximum(excess, 0.0)
    return per_frame, float(max(excess[f], 0.0)), f


def catch_up_in_contact(out_positions: np.ndarray, src_positions: np.ndarray, contacts: np.ndarray,
                        toes: list[int], up: np.ndarray, leg_out: float, leg_src: float, frame_time: float, *,
                        out_toes: list[int] | None = None,
                        out_up: np.ndarray | None = None) -> tuple[np.ndarray, float, int]:
    """Catch-up at re-plant, as issue #20 defines it: over consecutive frames of source contact.

    On every step (f, f+1) where the source toe is in contact in both frames (:func:`toe_contacts`,
    from the source alone), the output toe's horizontal speed in output leg lengths per second
    minus the source toe's in source leg lengths per second. A lock that lets go while the source
    foot is still down, and the foot then rejoins the path it would have had, shows here. (The
    report's ``toe_catch_up`` counts the steps into and out of a contact too, where the source
    toe itself lands or leaves, and on a rig scales by the run's leg ratio.)

    Returns
    -------
    per_frame : ndarray, shape (F,)
        Largest excess over the feet on step (f, f+1), 0 where none is in contact or below 0.
    worst : float
        The largest excess (0 when none is positive).
    worst_frame : int
        Frame f of that step (-1 when no step is one of contact).
    """
    F, K = contacts.shape
    per_frame = np.zeros(F)
    if F < 2 or K == 0 or leg_out <= 0 or leg_src <= 0:
        return per_frame, 0.0, -1
    both = contacts[:-1] & contacts[1:]
    if not both.any():
        return per_frame, 0.0, -1
    v_out = horizontal_speeds(out_positions, toes if out_toes is None else out_toes,
                              up if out_up is None else out_up, frame_time) / leg_out
    v_src = horizontal_speeds(src_positions, toes, up, frame_time) / leg_src
    excess = np.where(both, v_out - v_src, -np.inf).max(axis=1)
    f = int(np.argmax(excess))
    per_frame[:-1] = np.maximum(excess, 0.0)
    return per_frame, float(max(excess[f], 0.0)), f


def jitter(positions: np.ndarray, leg: float, frame_time: float) -> tuple[np.ndarray, float]:
    """Mean norm of the second difference of joint positions, in leg lengths per second squared.

    Returns the per-frame values (F,) (0 at both ends) and their mean over inner frames.
    """
    F = positions.shape[0]
    per_frame = np.zeros(F)
    if F < 3 or leg <= 0:
        return per_frame, 0.0
    acc = positions[2:] - 2.0 * positions[1:-1] + positions[:-2]
    per_frame[1:-1] = np.linalg.norm(acc, axis=-1).mean(axis=1) / (frame_time ** 2) / leg
    return per_frame, float(per_frame[1:-1].mean())


def floor_penetration(positions: np.ndarray, feet: list[list[int]], up: np.ndarray, floor: float,
                      leg: float) -> tuple[np.ndarray, float]:
    """Depth of the lowest foot joint below the floor, in leg lengths (per frame, and the max)."""
    F = positions.shape[0]
    if F == 0 or not feet or leg <= 0:
        return np.zeros(F), 0.0
    h = heights(positions, up)
    lowest = np.min(np.stack([h[:, f].min(axis=1) for f in feet], axis=1), axis=1)
    depth = np.maximum(0.0, floor - lowest) / leg
    return depth, float(depth.max())


def contact_error(out_points: np.ndarray, src_points: np.ndarray, tau1: np.ndarray, tau2: np.ndarray,
                  counts: np.ndarray) -> tuple[np.ndarray, float, int]:
    """Mean |D_out - D_src| over the source's contacts.

    Contacts are the pairs at least CONTACT_BONES bones apart (``counts >= CONTACT_BONES + 1``
    joints on the path) whose source normalized distance D_src is below CONTACT_D. D_out is
    normalized by the target's path lengths.

    Returns
    -------
    per_frame : ndarray, shape (F,)
        Mean over that frame's contacts (0 where there is none).
    mean : float
        Mean over every (frame, contact).
    n_contacts : int
        Number of (frame, pair) contacts.
    """
    zero = np.zeros_like(tau1)
    m = pair_metrics(out_points, src_points, zero, zero, tau1, tau2, counts)
    return m["contact_error"], m["clip_contact_error"], m["contacts"]


def pair_metrics(out_points: np.ndarray, src_points: np.ndarray, ratio: np.ndarray, weights: np.ndarray,
                 tau1: np.ndarray | None = None, tau2: np.ndarray | None = None,
                 counts: np.ndarray | None = None, fixed: np.ndarray | None = None, touches=None) -> dict:
    """Distance error, stress and contact error in one pass over the pairs (what
    :func:`distance_error`, :func:`stress` and :func:`contact_error` return); contacts need
    ``tau1``, ``tau2`` and ``counts``.

    ``fixed`` (n, n), NaN elsewhere, gives the target distances of the pairs the target skeleton
    holds rigid (``DistanceProblem.fixed``: a bone, two bones from one joint): their delta is the
    target's own distance, the one the solve is given and the only one a posture of the target's
    exact bones has (rotations mode; solved positions written as they are may break it, and that
    counts), rather than ``ratio * ||src_u - src_v||``. The two agree on a bone and on siblings
    scaled alike; they differ on siblings of two body parts scaled apart (a neck and a collar with
    the spine scaled) and on another rig's rigid pairs. Without ``fixed`` every pair follows the
    source (the literal measure).

    ``touches`` (:class:`~mocap_retarget.method.problem.Touches`, ``DistanceProblem.touches``: on
    another rig) gives the target of the pairs the source holds in touch: their delta is the
    source's distance times the statures' ratio (blended to ``ratio`` as the pair leaves the touch),
    the target the solve and stage 10 are given, rather than ``ratio`` times it. The two differ
    only there: the path ratio of a hand on its hip (1.99 for PyMO onto Bandai's rig) is not the
    ratio its gap scales by (2.29, the statures'). Without ``touches`` every pair is judged against
    its own ratio.

    Returns
    -------
    dict
        ``distance_error``, ``stress``, ``contact_error`` (per frame, (F,)), ``clip_contact_error``
        and ``contacts``.
    """
    F = out_points.shape[0]
    n = ratio.shape[0]
    iu = np.triu_indices(n, 1)
    w_all = weights[iu]
    is_dist = w_all > 0
    if counts is None:
        is_cont = np.zeros_like(is_dist)
        tau1 = tau2 = np.ones_like(ratio)
    else:
        is_cont = (counts[iu] >= CONTACT_BONES + 1) & (tau1[iu] > 0) & (tau2[iu] > 0)
    use = is_dist | is_cont
    a, b = iu[0][use], iu[1][use]
    w, r = w_all[use], ratio[iu][use]
    held = np.full(r.shape, np.nan) if fixed is None else np.asarray(fixed, dtype=np.float64)[iu][use]
    rigid = np.isfinite(held)
    dmask, cmask = is_dist[use], is_cont[use]
    if touches is not None:
        t_pairs, t_scale = touches.pairs[iu][use], touches.scale[iu][use]
    t1 = np.where(cmask, tau1[iu][use], 1.0)
    t2 = np.where(cmask, tau2[iu][use], 1.0)
    out = {"distance_error": np.zeros(F), "stress": np.zeros(F), "contact_error": np.zeros(F)}
    total, n_contacts = 0.0, 0
    for s in range(0, F, CHUNK):
        o = out_points[s:s + CHUNK]
        x = src_points[s:s + CHUNK]
        do = np.sqrt(((o[:, a] - o[:, b]) ** 2).sum(axis=-1))
        ds = np.sqrt(((x[:, a] - x[:, b]) ** 2).sum(axis=-1))
        rd = r * ds if touches is None else touches.target_ratio(r, ds, t_pairs, t_scale) * ds
        delta = np.where(rigid, held, rd) if rigid.any() else rd
        res2 = (w * dmask) * (do - delta) ** 2
        num = res2.sum(axis=1)
        den = ((w * dmask) * delta ** 2).sum(axis=1)
        out["stress"][s:s + CHUNK] = 0.5 * num
        out["distance_error"][s:s + CHUNK] = np.sqrt(np.divide(num, den, out=np.zeros_like(num), where=den > 0))
        Ds = ds / t1
        touch = cmask & (Ds < CONTACT_D)
        err = np.abs(do / t2 - Ds) * touch
        cnt = touch.sum(axis=1)
        out["contact_error"][s:s + CHUNK] = np.divide(err.sum(axis=1), cnt, out=np.zeros(cnt.size), where=cnt > 0)
        total += float(err.sum())
        n_contacts += int(cnt.sum())
    out["clip_contact_error"] = total / n_contacts if n_contacts else 0.0
    out["contacts"] = n_contacts
    return out

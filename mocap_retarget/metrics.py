"""Per-frame error measures of a retargeted clip, computed on the output as written.

All functions are batched over frames and work in chunks of frames, so memory stays bounded
on long clips.

bone error
    max over bones of |L_out - L_target| / L_target, per frame (bones: joints that end a real
    bone of non-zero target length).
distance error
    sqrt(sum pi (d - delta)^2 / sum pi delta^2) per frame, over the pairs of the distance
    problem: d the output's inter-joint distances, delta = tau2 * D_source, pi the priorities.
"""

from __future__ import annotations

import numpy as np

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
                   weights: np.ndarray) -> np.ndarray:
    """Weighted relative distance error per frame.

    Parameters
    ----------
    out_points, src_points : ndarray, shape (F, n, 3)
        Output and source point positions (joints merged as in the distance problem).
    ratio : ndarray, shape (n, n)
        tau2 / tau1, so that delta = ratio * ||src_u - src_v||.
    weights : ndarray, shape (n, n)
        Priorities pi (0 for pairs outside the problem).

    Returns
    -------
    ndarray, shape (F,)
        sqrt(sum pi (d - delta)^2 / sum pi delta^2); 0 where sum pi delta^2 is 0.
    """
    F = out_points.shape[0]
    out = np.zeros(F)
    iu = np.triu_indices(ratio.shape[0], 1)
    w = weights[iu]
    keep = w > 0
    if not keep.any():
        return out
    a, b = iu[0][keep], iu[1][keep]
    w, r = w[keep], ratio[iu][keep]
    for s in range(0, F, CHUNK):
        o = out_points[s:s + CHUNK]
        x = src_points[s:s + CHUNK]
        d = np.linalg.norm(o[:, a] - o[:, b], axis=-1)
        delta = r * np.linalg.norm(x[:, a] - x[:, b], axis=-1)
        num = (w * (d - delta) ** 2).sum(axis=1)
        den = (w * delta ** 2).sum(axis=1)
        out[s:s + CHUNK] = np.sqrt(np.divide(num, den, out=np.zeros_like(num), where=den > 0))
    return out


def stress(out_points: np.ndarray, src_points: np.ndarray, ratio: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The weighted stress 1/2 sum_{u<v} pi (d - delta)^2 of each output frame, shape (F,)."""
    F = out_points.shape[0]
    out = np.zeros(F)
    iu = np.triu_indices(ratio.shape[0], 1)
    w = weights[iu]
    keep = w > 0
    a, b = iu[0][keep], iu[1][keep]
    w, r = w[keep], ratio[iu][keep]
    for s in range(0, F, CHUNK):
        o = out_points[s:s + CHUNK]
        x = src_points[s:s + CHUNK]
        d = np.linalg.norm(o[:, a] - o[:, b], axis=-1)
        delta = r * np.linalg.norm(x[:, a] - x[:, b], axis=-1)
        out[s:s + CHUNK] = 0.5 * (w * (d - delta) ** 2).sum(axis=1)
    return out


def summarize(values: np.ndarray) -> dict[str, float]:
    """Median, mean, max of a per-frame array (0 for an empty one); never NaN."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"median": 0.0, "mean": 0.0, "max": 0.0}
    return {"median": float(np.median(v)), "mean": float(np.mean(v)), "max": float(np.max(v))}

"""Planted feet of the source: where the foot stage holds the feet still.

A source foot is *planted* on a frame while its lowest joint is within :data:`PLANT_HEIGHT` leg
lengths of the clip's floor and no joint of the foot moves faster than :data:`PLANT_SPEED` leg
lengths per second: thresholds in leg lengths and seconds hold at any frame rate and size.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PLANT_HEIGHT", "PLANT_SPEED", "heights", "floor_level", "planted"]

#: a source foot is planted while its lowest joint is within PLANT_HEIGHT leg lengths of the
#: clip's floor and moves slower than PLANT_SPEED leg lengths per second
PLANT_HEIGHT = 0.1
PLANT_SPEED = 0.5


def heights(positions: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Height of every joint along ``up``, shape (F, J)."""
    return positions @ up


def floor_level(positions: np.ndarray, feet: list[list[int]], up: np.ndarray) -> float:
    """Floor of a clip: the 2nd percentile over frames of the lowest foot joint's height."""
    if not feet or positions.shape[0] == 0:
        return 0.0
    h = heights(positions, up)
    lowest = np.min(np.stack([h[:, f].min(axis=1) for f in feet], axis=1), axis=1)
    return float(np.percentile(lowest, 2))


def planted(positions: np.ndarray, feet: list[list[int]], up: np.ndarray, leg: float,
            frame_time: float, floor: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Planted frames of each foot, from the source.

    Returns
    -------
    planted : ndarray, shape (F, K), bool
        Foot k's lowest joint is within PLANT_HEIGHT x leg of the floor and its speed is below
        PLANT_SPEED x leg per second.
    lowest : ndarray, shape (F, K), int
        Index of foot k's lowest joint in frame f.
    """
    F = positions.shape[0]
    K = len(feet)
    if F == 0 or K == 0 or leg <= 0:
        return np.zeros((F, K), dtype=bool), np.zeros((F, K), dtype=np.int64)
    floor = floor_level(positions, feet, up) if floor is None else floor
    h = heights(positions, up)
    out = np.zeros((F, K), dtype=bool)
    lowest = np.zeros((F, K), dtype=np.int64)
    for k, joints in enumerate(feet):
        idx = np.array(joints)[np.argmin(h[:, joints], axis=1)]
        lowest[:, k] = idx
        p = positions[np.arange(F), idx]
        v = np.zeros(F)
        if F > 1:
            step = np.linalg.norm(np.diff(positions[:, joints], axis=0), axis=-1).max(axis=1) / frame_time
            v[:-1] = step
            v[1:] = np.maximum(v[1:], step)
        out[:, k] = (p @ up - floor < PLANT_HEIGHT * leg) & (v < PLANT_SPEED * leg)
    return out, lowest

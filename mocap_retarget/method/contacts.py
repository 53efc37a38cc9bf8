"""The source's feet on the ground: where the foot stage holds them.

Two definitions, both from the source alone, in leg lengths and seconds (so they hold at any
size and frame rate):

* **contacts** (:func:`detect_contacts`, what the foot lock follows): a foot is in contact from the
  frame its toe joint (the last joint of the foot chain, the ankle where there is none) comes down
  near its lowest height and nearly stops, until it rises or moves away:

  - a contact **starts** on a frame where the toe is within ``ENTER_HEIGHT`` leg lengths of its
    lowest height in the clip and moves slower than ``ENTER_SPEED`` leg lengths per second;
  - it **lasts** while the toe stays within ``LEAVE_HEIGHT`` and slower than ``LEAVE_SPEED``
    (hysteresis: a toe hovering about one threshold does not flicker in and out);
  - the speed of a frame is the slower of the toe's horizontal steps into and out of it, so the
    landing frame (fast in, slow out) and the take-off frame (slow in, fast out) are in contact;
  - gaps shorter than ``MIN_GAP`` seconds between two contacts are closed, then contacts shorter
    than ``MIN_CONTACT`` seconds are dropped;

* **planted** (:func:`planted`, the older definition the ``foot_skating`` measure and the preview's
  marks use): the foot's lowest joint within :data:`PLANT_HEIGHT` leg lengths of the clip's floor
  and no joint of the foot faster than :data:`PLANT_SPEED` leg lengths per second.

The measure of :func:`mocap_retarget.measures.metrics.toe_contacts` is the plain definition
papers use (no hysteresis, no durations), computed separately so it does not come from the lock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.arrays import along, horizontal
from ..core.filters import smoothstep
from ..rig.parts import floor_level

__all__ = ["PLANT_HEIGHT", "PLANT_SPEED", "PATH_HOLD", "heights", "floor_level", "planted", "runs", "frame_speeds",
           "hysteresis", "clean_runs", "detect_contacts", "hold_strength", "FootContacts", "toe_guide", "foot_contacts"]

#: a source foot is planted while its lowest joint is within PLANT_HEIGHT leg lengths of the
#: clip's floor and moves slower than PLANT_SPEED leg lengths per second
PLANT_HEIGHT = 0.1
PLANT_SPEED = 0.5

#: seconds: over times longer than this the body's shift that holds the feet keeps the body on
#: the path of the source's pelvis scaled (the legs hold the feet for the rest):
#: :attr:`FootContacts.path_hold`
PATH_HOLD = 2.0


def heights(positions: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Height of every joint along ``up``, shape (F, J)."""
    return positions @ up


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


# ------------------------------------------------------------------------------ contacts (the lock's)
ENTER_HEIGHT = 0.05
LEAVE_HEIGHT = 0.08
ENTER_SPEED = 0.5
LEAVE_SPEED = 0.8
MIN_GAP = 0.05
MIN_CONTACT = 0.05


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open runs [a, b) of True values in a 1-D boolean array."""
    if mask.size == 0:
        return []
    d = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def frame_speeds(positions: np.ndarray, joints: list[int], up: np.ndarray, frame_time: float) -> np.ndarray:
    """Horizontal speed of each joint in each frame, shape (F, K): the slower of its steps into
    and out of the frame (one step at the clip's ends; 0 for a single frame)."""
    F = positions.shape[0]
    out = np.zeros((F, len(joints)))
    if F < 2:
        return out
    d = np.diff(positions[:, joints], axis=0)
    d = horizontal(d, up)
    v = np.linalg.norm(d, axis=-1) / frame_time
    out[:-1] = v
    out[1:] = np.minimum(out[1:], v)
    out[-1] = v[-1]
    return out


def hysteresis(enter: np.ndarray, stay: np.ndarray) -> np.ndarray:
    """Frames in contact: from a frame where ``enter`` holds, as long as ``stay`` holds.

    Parameters
    ----------
    enter, stay : ndarray, shape (F,), bool
        ``enter`` implies ``stay``.

    Returns
    -------
    ndarray, shape (F,), bool
        Each run of ``stay`` from its first ``enter`` frame to its end.
    """
    out = np.zeros(enter.shape, dtype=bool)
    for a, b in runs(stay | enter):
        first = np.flatnonzero(enter[a:b])
        if first.size:
            out[a + first[0]:b] = True
    return out


def clean_runs(mask: np.ndarray, min_gap: int, min_length: int) -> np.ndarray:
    """Close gaps shorter than ``min_gap`` frames between runs, then drop runs shorter than
    ``min_length`` frames (except at the clip's ends, where the clip may cut a contact short).
    ``mask`` has shape (F,); returns a new (F,) bool array."""
    out = mask.copy()
    r = runs(out)
    for (a0, b0), (a1, b1) in zip(r, r[1:]):
        if a1 - b0 < min_gap:
            out[b0:a1] = True
    for a, b in runs(out):
        if b - a < min_length and a > 0 and b < out.size:
            out[a:b] = False
    return out


def detect_contacts(positions: np.ndarray, toes: list[int], up: np.ndarray, leg: float,
                    frame_time: float) -> np.ndarray:
    """Contact frames of each foot, from the source's toe joints.

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
        Source positions.
    toes : list of int
        Toe joint of each foot, K of them.
    up : ndarray, shape (3,)
    leg : float
        Source leg length (thresholds are in leg lengths).
    frame_time : float
        Seconds per frame (durations and speeds are in seconds).

    Returns
    -------
    ndarray, shape (F, K), bool
    """
    F, K = positions.shape[0], len(toes)
    out = np.zeros((F, K), dtype=bool)
    if F == 0 or K == 0 or leg <= 0:
        return out
    h = along(positions[:, toes], up)
    h = h - h.min(axis=0)
    v = frame_speeds(positions, toes, up, frame_time)
    enter = (h < ENTER_HEIGHT * leg) & (v < ENTER_SPEED * leg)
    stay = (h < LEAVE_HEIGHT * leg) & (v < LEAVE_SPEED * leg)
    gap = int(round(MIN_GAP / frame_time))
    length = int(round(MIN_CONTACT / frame_time))
    for k in range(K):
        out[:, k] = clean_runs(hysteresis(enter[:, k], stay[:, k]), gap, length)
    return out


#: hold strength of a step of the source's toe: 1 (held still) below HOLD_SPEED leg lengths per
#: second, 0 (moving with the source's toe) from FOLLOW_SPEED, smoothstep between
HOLD_SPEED = 0.2
FOLLOW_SPEED = 0.5


def hold_strength(speeds: np.ndarray, leg: float) -> np.ndarray:
    """How firmly the lock holds a toe over a step, from the source toe's speed (same shape).

    1 below ``HOLD_SPEED`` x leg per second, 0 from ``FOLLOW_SPEED`` x leg, smoothstep between.
    """
    u = np.clip((speeds / max(leg, 1e-300) - HOLD_SPEED) / (FOLLOW_SPEED - HOLD_SPEED), 0.0, 1.0)
    return 1.0 - smoothstep(u)


@dataclass
class FootContacts:
    """The source's feet as the lock sees them.

    Attributes
    ----------
    feet : list of list of int
        Each foot's joints (ankle and below).
    toes : list of int
        The joint of each foot the lock holds: its toe (the last joint of the foot; the ankle where
        there is none); on another rig, the rig's joint paired with the source joint that makes the
        contact (the rig's ankle for a source without toes).
    contacts : ndarray, shape (F, K), bool
        :func:`detect_contacts`.
    floor : float
        The source's floor height (:func:`floor_level`).
    up : ndarray, shape (3,)
        The source's up axis.
    guide : ndarray, shape (F, K, 3)
        The source's toe positions times the leg ratio: how far the output's toe moves in each step.
    hold : ndarray, shape (F - 1, K)
        :func:`hold_strength` of each step of the source's toes.
    flat : list of int, optional
        For each foot, a joint below ``toes[k]`` held still with it by turning the foot about it
        (:func:`~.feet.flat_feet`: the rig's toe when the source's foot is its ankle alone, so the
        foot stays flat), -1 for none; None: none for any foot.
    frame_time : float
        The clip's frame time in seconds.
    path_hold : float
        Seconds (0: none; :func:`foot_contacts` gives :data:`PATH_HOLD`): over times longer than
        this the body's shift (:func:`~.feet.body_shift`) keeps the body on rotation copy's path
        (the source's pelvis scaled; the shift is high-passed, it does not drift), the legs' IK
        holding the feet for the rest.
    """

    feet: list
    toes: list
    contacts: np.ndarray
    floor: float
    up: np.ndarray
    guide: np.ndarray
    hold: np.ndarray
    flat: list | None = None
    frame_time: float = 0.0
    path_hold: float = 0.0


def toe_guide(positions: np.ndarray, toes: list[int], up: np.ndarray, leg: float, frame_time: float,
              ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """The path a target's toes follow: the source joints ``toes`` (K) scaled by ``ratio``,
    shape (F, K, 3), and how firmly each of their steps is held (:func:`hold_strength` of the
    source joint's horizontal speed), shape (F - 1, K)."""
    guide = ratio * positions[:, toes]
    F, K = positions.shape[0], len(toes)
    hold = np.zeros((max(F - 1, 0), K))
    if F > 1 and K:
        d = np.diff(positions[:, toes], axis=0)
        d = horizontal(d, up)
        hold = hold_strength(np.linalg.norm(d, axis=-1) / frame_time, leg)
    return guide, hold


def foot_contacts(positions: np.ndarray, feet: list[list[int]], toes: list[int], up: np.ndarray, leg: float,
                  frame_time: float, floor: float, ratio: float) -> FootContacts:
    """:class:`FootContacts` of a source clip (positions (F, J, 3), leg length ``leg``) for a
    target whose legs are ``ratio`` times as long."""
    contacts = detect_contacts(positions, toes, up, leg, frame_time)
    guide, hold = toe_guide(positions, toes, up, leg, frame_time, ratio)
    return FootContacts(feet, toes, contacts, floor, up, guide, hold, frame_time=frame_time, path_hold=PATH_HOLD)

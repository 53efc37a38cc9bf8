#!/usr/bin/env python
"""Write the sample data of the repository: a Table I skeleton walking, and a taller target.

Why
    The real BVH files used by the tests (``tests/data/``) are third-party test inputs, not sample
    data (and one of them stays out of the repository). The repository still needs a small clip
    that anyone can run the command line on, whose skeleton is the one of the paper (Mucherino et
    al. 2017, Table I) and whose motion is clean (no foot skating, no floor penetration), so that
    what a retargeting does to the feet can be seen. This script makes it, deterministically (no
    randomness): every run writes the same bytes.

What
    ``data/table1_walk.bvh``
        The 22 joints of Table I (Hips, Chest, Chest2, Chest3, Neck, Head, Right/LeftCollar,
        Right/LeftShoulder, Right/LeftElbow, Right/LeftWrist, Right/LeftHip, Right/LeftKnee,
        Right/LeftAnkle, Right/LeftToe) with exactly the bone lengths of the table, in meters,
        Y up, facing +Z (the character's left is +X). Rest pose: spine straight up, collars and
        shoulders lateral, arms hanging down, hips lateral, legs down, toes forward; End Sites on
        Head (0.1 up), wrists (0.08 down) and toes (0.05 forward). 60 fps, 360 frames (6 s) of a
        procedural walk, gait period 1.1 s. Root channels ``Xposition Yposition Zposition
        Zrotation Xrotation Yrotation``, every other joint ``Zrotation Xrotation Yrotation``.
    ``data/table1_tall_target.bvh``
        The same joints and channels with Table II style proportions (legs +20 %, spine +10 %,
        arms -5 %), one frame in the rest pose standing on the floor; use it as
        ``mocap-retarget retarget data/table1_walk.bvh --target data/table1_tall_target.bvh``.

How the walk is made
    * Ground-frame foot plan: footprints alternate at a fixed step length; each foot goes
      through heel strike (the foot rotates down about the ankle, which stays on the floor),
      foot flat (ankle and toe fixed), heel off (the foot rotates about the toe joint, the toe
      segment stays flat on the floor) and swing (smooth Hermite curves from toe off to the next
      heel strike, with clearance). The pelvis moves forward at constant speed, bobs, sways over
      the stance foot, rotates about Y and rolls; the torso counter-rotates, the head
      stabilises, the arms swing opposite to the legs with the elbows bent.
    * Leg joint angles come from analytic two-bone inverse kinematics (hip 3 DOF, knee flexion
      only, ankle and toe from the planned foot and toe orientations); the pelvis height follows
      the reach of the legs so the knees stay slightly bent in stance.
    * The root translation written to the file is then recomputed from the package's forward
      kinematics (``Motion.positions``), as one would do on motion without a foot plan: with the
      root at the origin, the root's horizontal position is integrated from the displacement of
      the stance foot's contact point (the ankle until heel off, then the toe; in double
      support the foot behind hands over to the one ahead with a smoothstep blend), and the
      root height puts the lowest foot point (ankle, toe, toe End Site) on y = 0, rounded up to
      the file's 6 decimals.
    * The script checks the result before writing: Table I bone lengths exact, horizontal toe
      speed in stance < 0.002 leg lengths per frame, lowest foot point at 0 (never below).

Usage
    ``python scripts/make_sample_data.py [--out data]`` (with ``PYTHONPATH`` pointing at the
    repository root, or the package installed).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without installing the package
    sys.path.insert(0, str(ROOT))

from mocap_retarget.bvh import read_bvh, write_bvh  # noqa: E402
from mocap_retarget.core.kinematics import axis_matrices, matrix_to_euler  # noqa: E402
from mocap_retarget.core.motion import Motion  # noqa: E402
from mocap_retarget.core.skeleton import Skeleton  # noqa: E402

WALK_FILE = "table1_walk.bvh"
TARGET_FILE = "table1_tall_target.bvh"

FPS = 60
DECIMALS = 6  # of the motion values in the file (write_bvh's precision)
N_FRAMES = 360
PERIOD = 1.1  # s, one gait cycle (two steps)

# ------------------------------------------------------------------------------ skeleton
# (name, parent, bone length, unit direction in the rest pose) -- Table I of the paper
RIGHT, LEFT = -1.0, 1.0  # facing +Z with Y up, the character's left is +X
TABLE_I = [
    ("Hips", None, 0.0, (0, 0, 0)),
    ("Chest", "Hips", 0.160, (0, 1, 0)),
    ("Chest2", "Chest", 0.179, (0, 1, 0)),
    ("Chest3", "Chest2", 0.069, (0, 1, 0)),
    ("Neck", "Chest3", 0.069, (0, 1, 0)),
    ("Head", "Neck", 0.106, (0, 1, 0)),
    ("RightCollar", "Chest3", 0.072, (RIGHT, 0, 0)),
    ("RightShoulder", "RightCollar", 0.158, (RIGHT, 0, 0)),
    ("RightElbow", "RightShoulder", 0.273, (0, -1, 0)),
    ("RightWrist", "RightElbow", 0.258, (0, -1, 0)),
    ("LeftCollar", "Chest3", 0.072, (LEFT, 0, 0)),
    ("LeftShoulder", "LeftCollar", 0.158, (LEFT, 0, 0)),
    ("LeftElbow", "LeftShoulder", 0.273, (0, -1, 0)),
    ("LeftWrist", "LeftElbow", 0.258, (0, -1, 0)),
    ("RightHip", "Hips", 0.108, (RIGHT, 0, 0)),
    ("RightKnee", "RightHip", 0.435, (0, -1, 0)),
    ("RightAnkle", "RightKnee", 0.453, (0, -1, 0)),
    ("RightToe", "RightAnkle", 0.125, (0, 0, 1)),
    ("LeftHip", "Hips", 0.108, (LEFT, 0, 0)),
    ("LeftKnee", "LeftHip", 0.435, (0, -1, 0)),
    ("LeftAnkle", "LeftKnee", 0.453, (0, -1, 0)),
    ("LeftToe", "LeftAnkle", 0.125, (0, 0, 1)),
]
END_SITES = {"Head": (0, 0.1, 0), "RightWrist": (0, -0.08, 0), "LeftWrist": (0, -0.08, 0),
             "RightToe": (0, 0, 0.05), "LeftToe": (0, 0, 0.05)}
ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
JOINT_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")

SPINE = ("Chest", "Chest2", "Chest3")
LEG_BONES = ("RightKnee", "RightAnkle", "RightToe", "LeftKnee", "LeftAnkle", "LeftToe")
ARM_BONES = ("RightElbow", "RightWrist", "LeftElbow", "LeftWrist")
TALL = {**{n: 1.2 for n in LEG_BONES}, **{n: 1.1 for n in SPINE}, **{n: 0.95 for n in ARM_BONES}}


def table1_skeleton(factors: dict[str, float] | None = None) -> Skeleton:
    """The Table I skeleton (bone lengths times ``factors``), root OFFSET at standing height."""
    factors = factors or {}
    names = [row[0] for row in TABLE_I]
    parents = [-1 if p is None else names.index(p) for _, p, _, _ in TABLE_I]
    offsets = np.array([np.asarray(d, float) * round(length * factors.get(n, 1.0), 12)
                        for n, _, length, d in TABLE_I])
    offsets = np.where(offsets == 0.0, 0.0, offsets)  # no -0
    channels = [ROOT_CHANNELS if p < 0 else JOINT_CHANNELS for p in parents]
    end_sites = {names.index(n): np.array(v, float) for n, v in END_SITES.items()}
    sk = Skeleton(names, np.array(parents), offsets, channels, end_sites)
    offsets[0] = (0.0, standing_height(sk), 0.0)
    return sk.with_offsets(offsets)


def standing_height(sk: Skeleton) -> float:
    """Root height of the rest pose when the lowest foot point is on y = 0."""
    rest = sk.rest_positions() - sk.rest_positions()[0]
    return round(float(-rest[:, 1].min()), 12)


def rest_motion(sk: Skeleton) -> Motion:
    """One frame: the rest pose, root at its OFFSET."""
    values = np.zeros((1, sk.n_channels))
    values[0, :3] = sk.offsets[0]
    return Motion(sk, values, 1.0 / FPS)


# ------------------------------------------------------------------------------ small maths
def rot(axis: str, deg) -> np.ndarray:
    return axis_matrices(np.deg2rad(np.asarray(deg, dtype=np.float64)), axis)


def zxy(z, x, y) -> np.ndarray:
    """Rotation of a ``Zrotation Xrotation Yrotation`` joint (degrees)."""
    return rot("Z", z) @ rot("X", x) @ rot("Y", y)


def smoothstep(u) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def hermite(s, p0, p1, v0, v1):
    """Cubic Hermite on s in [0, 1]; v0, v1 are derivatives per unit s."""
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * v0 + (-2 * s3 + 3 * s2) * p1
            + (s3 - s2) * v1)


def wave(phase, amp, at=0.0, harmonic=1):
    """amp * cos(2 pi harmonic (phase - at))."""
    return amp * np.cos(2 * np.pi * harmonic * (phase - at))


# ------------------------------------------------------------------------------ the gait plan
STRIDE = 1.12                 # m per cycle (two steps): speed 1.02 m/s
FOOT_WIDTH = 0.11             # m, lateral distance of the foot from the body's midline
TOE_OUT = 5.0                 # deg
PH_FLAT = 0.07                # leg phase: heel strike at 0, foot flat at PH_FLAT
PH_HEEL_OFF = 0.34            # heel rises (rotation about the toe joint)
PH_TOE_OFF = 0.62             # toe leaves the floor; swing until 1
HEEL_STRIKE_PITCH = -12.0     # deg of foot pitch at heel strike (toe up)
TOE_OFF_PITCH = 50.0          # deg of foot pitch at toe off (toe down)
MIN_KNEE = 4.0                # deg, least knee flexion of a stance leg
CLEARANCE = 0.030             # m, early-swing bump added to the ankle height curve
SWING_LEAD = 0.10             # m, swing bump added to the ankle's forward progression
SWING_DORSI = 12.0            # deg, swing bump of dorsiflexion (toe up) of the foot
HIP_OVER_ANKLE = 0.22         # leg phase at which the pelvis passes over the stance ankle
SWAY = 0.025                  # m, lateral pelvis sway amplitude
SMOOTH_FRAMES = 4             # radius of the pelvis height smoothing
START_PHASE = 0.3             # right leg phase of frame 0 (right mid-stance)


def foot_plan(phase: np.ndarray, side: float, cycle: np.ndarray, length: dict[str, float],
              z_shift: float = 0.0):
    """Planned ankle position, foot pitch, toe-segment pitch (world) and contact of one foot.

    ``phase`` in [0, 1) is the leg phase (0: heel strike), ``cycle`` the index of the current
    cycle; positions are in the ground frame (z forward). Returns a dict: ``ankle`` (F, 3),
    ``pitch`` and ``toe_pitch`` (F,) world pitch of the foot and toe segments in degrees (positive:
    toe down), ``yaw`` (toe out, degrees) and ``contact`` (F,): 0 swing, 1 on the ankle (heel
    strike, foot flat), 2 on the toe joint (heel off).
    """
    toe_len = length["toe"]
    yaw = side * TOE_OUT  # right foot (side -1) turns its toe to -X, left to +X
    dir_fwd = np.array([np.sin(np.deg2rad(yaw)), 0.0, np.cos(np.deg2rad(yaw))])

    def toe_vec(pitch):
        # R_y(yaw) R_x(pitch) (0, 0, toe_len)
        p = np.deg2rad(pitch)
        c, s = np.cos(p), np.sin(p)
        return np.stack([toe_len * c * dir_fwd[0] * np.ones_like(p), -toe_len * s,
                         toe_len * c * dir_fwd[2]], axis=-1)

    heel = np.stack([np.full_like(phase, side * FOOT_WIDTH), np.zeros_like(phase),
                     cycle * STRIDE + z_shift], axis=-1)  # ankle on the floor during this cycle's stance
    n = phase.shape[0]
    ankle = np.zeros((n, 3))
    pitch = np.zeros(n)
    toe_pitch = np.zeros(n)
    contact_kind = np.zeros(n, dtype=np.int64)

    # heel strike: rotate down about the ankle
    a = phase < PH_FLAT
    u = smoothstep(phase[a] / PH_FLAT)
    pitch[a] = HEEL_STRIKE_PITCH * (1 - u)
    toe_pitch[a] = pitch[a]
    ankle[a] = heel[a]
    contact_kind[a] = 1
    # foot flat
    b = (phase >= PH_FLAT) & (phase < PH_HEEL_OFF)
    ankle[b] = heel[b]
    contact_kind[b] = 1
    # heel off: rotate about the toe joint, toe segment flat
    c = (phase >= PH_HEEL_OFF) & (phase < PH_TOE_OFF)
    u = (phase[c] - PH_HEEL_OFF) / (PH_TOE_OFF - PH_HEEL_OFF)
    pitch[c] = TOE_OFF_PITCH * u * u  # starts with zero rate
    toe_pt = heel[c] + toe_vec(np.zeros(c.sum()))
    ankle[c] = toe_pt - toe_vec(pitch[c])
    contact_kind[c] = 2
    # swing: Hermite from toe off (position and velocity of the pivot) to the next heel strike
    d = phase >= PH_TOE_OFF
    s = (phase[d] - PH_TOE_OFF) / (1.0 - PH_TOE_OFF)
    span = 1.0 - PH_TOE_OFF
    p_to = TOE_OFF_PITCH
    dp_to = 2 * TOE_OFF_PITCH / (PH_TOE_OFF - PH_HEEL_OFF) * span  # d pitch / d s at toe off
    start = heel[d] + toe_vec(np.zeros(d.sum())) - toe_vec(np.full(d.sum(), p_to))
    # velocity of the ankle at toe off (rotating about the toe joint), per unit s
    pr = np.deg2rad(p_to)
    v_start = toe_len * np.array([np.sin(pr) * dir_fwd[0], np.cos(pr), np.sin(pr) * dir_fwd[2]])
    v_start *= np.deg2rad(dp_to)
    end = heel[d] + np.array([0.0, 0.0, STRIDE])
    for k in (0, 2):
        ankle[d, k] = hermite(s, start[:, k], end[:, k], v_start[k], 0.0)
    ankle[d, 2] += SWING_LEAD * 16 * s**2 * (1 - s)**2  # the foot comes forward early
    ankle[d, 1] = (hermite(s, start[:, 1], 0.0, v_start[1], 0.0)
                   + CLEARANCE * s**2 * (1 - s)**3 / 0.03456)  # bump peaking at s = 0.4
    pitch[d] = (hermite(s, p_to, HEEL_STRIKE_PITCH, dp_to * 0.6, 0.0)  # land with zero pitch rate
                - SWING_DORSI * 16 * s**2 * (1 - s)**2)
    # toe segment: flat at toe off, then follows the foot (toe joint back to 0) in early swing
    toe_pitch[d] = pitch[d] * smoothstep(s / 0.45)
    return {"ankle": ankle, "pitch": pitch, "toe_pitch": toe_pitch, "yaw": yaw, "contact": contact_kind}


def upper_body_and_pelvis(phase: np.ndarray) -> dict[str, np.ndarray]:
    """Joint angles (Z, X, Y degrees) that do not come from the feet; phase = right leg phase."""
    n = phase.shape[0]
    z = np.zeros(n)
    out: dict[str, np.ndarray] = {}
    # pelvis: yaw forward with the swinging leg (right hip forward at right heel strike),
    # roll (drop on the swing side), a little anterior tilt
    yaw = wave(phase, 4.0, at=0.0)            # + about Y turns the right (-X) hip forward
    roll = -3.0 * np.sin(2 * np.pi * (phase - 0.02))  # + about Z raises the left (+X) hip
    tilt = 2.0 + wave(phase, 1.0, at=0.1, harmonic=2)
    out["Hips"] = np.stack([roll, tilt, yaw], axis=-1)
    # torso counter-rotation (spine yaw opposite to the pelvis), slight lateral and lean
    for name, share in (("Chest", 0.35), ("Chest2", 0.45), ("Chest3", 0.4)):
        cz = -roll * share * 0.8
        cx = np.full(n, 0.4) + wave(phase, 0.6, at=0.1, harmonic=2) * share  # slight lean
        cy = -yaw * share * 2.0
        out[name] = np.stack([cz, cx, cy], axis=-1)
    # arm swing, opposite to the legs: right arm back at right heel strike
    swing_r = 18.0 * np.cos(2 * np.pi * (phase - 0.04))
    swing_l = -swing_r
    for side, sw in (("Right", swing_r), ("Left", swing_l)):
        sgn = -1.0 if side == "Right" else 1.0
        out[f"{side}Collar"] = np.stack([z + sgn * (-1.0), 0.5 * sw / 18.0, z], axis=-1)
        out[f"{side}Shoulder"] = np.stack([np.full(n, sgn * 6.0), sw + 3.0, z + sgn * 4.0], axis=-1)
        # elbow flexion 15..30 deg, most when the arm is forward (negative swing)
        flex = 22.5 - 7.5 * np.cos(2 * np.pi * (phase - 0.1 - (0.5 if side == "Left" else 0.0)))
        out[f"{side}Elbow"] = np.stack([z, -flex, z], axis=-1)
        out[f"{side}Wrist"] = np.stack([z, -0.3 * sw * 0.2 - 4.0, z], axis=-1)
    return out


def generate_walk(sk: Skeleton) -> np.ndarray:
    """Channel values (F, C) of the walk on ``sk``."""
    idx = {n: j for j, n in enumerate(sk.names)}
    cyc_r = right_cycle()
    length = {"thigh": float(np.linalg.norm(sk.offsets[idx["RightKnee"]])),
              "shin": float(np.linalg.norm(sk.offsets[idx["RightAnkle"]])),
              "toe": float(np.linalg.norm(sk.offsets[idx["RightToe"]]))}
    # ground-frame foot plans
    plans = {}
    for side_name, side, shift in (("Right", RIGHT, 0.0), ("Left", LEFT, 0.5)):
        c = cyc_r - shift
        plans[side_name] = foot_plan(c - np.floor(c), side, np.floor(c), length, shift * STRIDE)
    angles = upper_body_and_pelvis(cyc_r - np.floor(cyc_r))
    # pelvis frame per frame
    hips = angles["Hips"]
    R_pelvis = zxy(hips[:, 0], hips[:, 1], hips[:, 2])
    root_z = (cyc_r - HIP_OVER_ANKLE) * STRIDE  # constant speed
    ph = cyc_r - np.floor(cyc_r)
    sway = -SWAY * np.cos(2 * np.pi * (ph - 0.3))  # over the right foot (-X) in right mid-stance
    # pelvis height: as high as the stance legs allow (knees >= MIN_KNEE), smoothed
    reach = np.sqrt(length["thigh"] ** 2 + length["shin"] ** 2
                    + 2 * length["thigh"] * length["shin"] * np.cos(np.deg2rad(MIN_KNEE)))
    off_hip = {s: sk.offsets[idx[f"{s}Hip"]] for s in ("Right", "Left")}
    allowed = np.full(N_FRAMES, np.inf)
    for s in ("Right", "Left"):
        ankle = plans[s]["ankle"]
        hip_rel = np.einsum("fij,j->fi", R_pelvis, off_hip[s])   # hip joint rel. to the root
        dx = ankle[:, 0] - (sway + hip_rel[:, 0])
        dz = ankle[:, 2] - (root_z + hip_rel[:, 2])
        h2 = reach ** 2 - dx ** 2 - dz ** 2
        top = np.sqrt(np.maximum(h2, 0.0)) + ankle[:, 1] - hip_rel[:, 1]
        allowed = np.minimum(allowed, top)
    height = smooth_below(allowed, SMOOTH_FRAMES)
    root = np.stack([sway, height, root_z], axis=-1)

    values = np.zeros((N_FRAMES, sk.n_channels))
    cols = {n: [sk.channel_columns(idx[n])[c] for c in JOINT_CHANNELS] for n in sk.names}
    for name, ang in angles.items():
        values[:, cols[name]] = ang
    # legs by inverse kinematics
    for s in ("Right", "Left"):
        ankle, pitch, toe_pitch, yaw = (plans[s][k] for k in ("ankle", "pitch", "toe_pitch", "yaw"))
        hip_w = root + np.einsum("fij,j->fi", R_pelvis, off_hip[s])
        vec = ankle - hip_w
        dist = np.linalg.norm(vec, axis=-1)
        l1, l2 = length["thigh"], length["shin"]
        cosk = np.clip((dist ** 2 - l1 ** 2 - l2 ** 2) / (2 * l1 * l2), -1.0, 1.0)
        knee = np.arccos(cosk)  # flexion, radians
        v_loc = np.stack([np.zeros(N_FRAMES), -l1 - l2 * np.cos(knee), -l2 * np.sin(knee)], axis=-1)
        B_l = _frame(v_loc, np.broadcast_to([1.0, 0, 0], v_loc.shape))
        lateral = R_pelvis[:, :, 0]  # pelvis X axis: knee hinge axis
        B_w = _frame(vec, lateral)
        R_thigh = B_w @ np.swapaxes(B_l, -1, -2)
        R_hip_local = np.swapaxes(R_pelvis, -1, -2) @ R_thigh
        values[:, cols[f"{s}Hip"]] = matrix_to_euler(R_hip_local, "ZXY")
        values[:, cols[f"{s}Knee"][1]] = np.rad2deg(knee)
        R_shin = R_thigh @ rot("X", np.rad2deg(knee))
        R_foot = rot("Y", np.full(N_FRAMES, yaw)) @ rot("X", pitch)
        values[:, cols[f"{s}Ankle"]] = matrix_to_euler(np.swapaxes(R_shin, -1, -2) @ R_foot, "ZXY")
        R_toe = rot("Y", np.full(N_FRAMES, yaw)) @ rot("X", toe_pitch)
        values[:, cols[f"{s}Toe"]] = matrix_to_euler(np.swapaxes(R_foot, -1, -2) @ R_toe, "ZXY")
    # head stabilisation: cancel most of the trunk's rotation
    values[:, cols["Neck"]] = 0.0
    values[:, cols["Head"]] = 0.0
    trunk = R_pelvis
    for n in SPINE:
        trunk = trunk @ zxy(*values[:, cols[n]].T)
    trunk_ang = matrix_to_euler(trunk, "ZXY")
    values[:, cols["Neck"]] = -0.4 * trunk_ang
    values[:, cols["Head"]] = -0.4 * trunk_ang + np.array([0.0, 2.0, 0.0])
    # root rotation, then the root translation from the feet (see the module docstring)
    values[:, 3:6] = hips
    values = np.round(values, DECIMALS)  # the angles as the file holds them
    values[:, 0:3] = root_from_feet(sk, values, plans, ph)
    return values


def smooth_below(x: np.ndarray, r: int) -> np.ndarray:
    """A smooth curve that never exceeds ``x``: erosion over +-r frames, then a Hann average."""
    pad = np.pad(x, r, mode="edge")
    eroded = np.min(np.lib.stride_tricks.sliding_window_view(pad, 2 * r + 1), axis=-1)
    kernel = np.hanning(2 * r + 3)[1:-1]
    kernel /= kernel.sum()
    return np.convolve(np.pad(eroded, r, mode="edge"), kernel, mode="valid")


def right_cycle() -> np.ndarray:
    """Gait cycles of the right leg at each frame (integer part: cycle, fraction: phase)."""
    return np.arange(N_FRAMES) / FPS / PERIOD + START_PHASE


def _frame(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Orthonormal frames (columns) from a primary direction a and a secondary b, (F, 3, 3)."""
    e1 = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b - np.sum(b * e1, axis=-1, keepdims=True) * e1
    e2 = b / np.linalg.norm(b, axis=-1, keepdims=True)
    e3 = np.cross(e1, e2)
    return np.stack([e1, e2, e3], axis=-1)


def foot_points(sk: Skeleton, motion: Motion) -> dict[str, np.ndarray]:
    """World ankle, toe and toe End Site of both feet, name -> (F, 3)."""
    pos = motion.positions()
    ends = motion.end_site_positions()
    out = {}
    for s in ("Right", "Left"):
        out[f"{s}Ankle"] = pos[:, sk.index(f"{s}Ankle")]
        out[f"{s}Toe"] = pos[:, sk.index(f"{s}Toe")]
        out[f"{s}ToeEnd"] = ends[sk.index(f"{s}Toe")]
    return out


def root_from_feet(sk: Skeleton, values: np.ndarray, plans, ph_r: np.ndarray) -> np.ndarray:
    """Root translation (F, 3) keeping the stance foot fixed and the lowest foot point at y = 0."""
    v = values.copy()
    v[:, 0:3] = 0.0
    pts = foot_points(sk, Motion(sk, v, 1.0 / FPS))
    # weights: the foot in contact whose contact point is behind hands over to the other one
    # during double support (a smoothstep across the double-support window)
    weight = {}
    w_r = np.zeros(N_FRAMES)
    k_r, k_l = plans["Right"]["contact"], plans["Left"]["contact"]
    both = (k_r > 0) & (k_l > 0)
    w_r[(k_r > 0) & ~both] = 1.0
    ds = PH_TOE_OFF - 0.5  # double-support length, in phase
    # right heel strike: right phase in [0, ds) -> weight goes 0 -> 1; left heel strike: right
    # phase in [0.5, 0.5 + ds) -> weight goes 1 -> 0
    w_r = np.where(both & (ph_r < 0.5), smoothstep(ph_r / ds), w_r)
    w_r = np.where(both & (ph_r >= 0.5), 1.0 - smoothstep((ph_r - 0.5) / ds), w_r)
    weight["Right"], weight["Left"] = w_r, 1.0 - w_r
    root = np.zeros((N_FRAMES, 3))
    # the contact point of each foot: the ankle until heel off, then the toe joint
    for f in range(1, N_FRAMES):
        step = np.zeros(3)
        for s in ("Right", "Left"):
            kind = plans[s]["contact"][f - 1]
            name = f"{s}Toe" if kind == 2 else f"{s}Ankle"
            step += weight[s][f - 1] * (pts[name][f] - pts[name][f - 1])
        root[f, [0, 2]] = root[f - 1, [0, 2]] - step[[0, 2]]
    lowest = np.min(np.stack([p[:, 1] for p in pts.values()]), axis=0)
    # x = 0 is the midline between the feet (the clip starts in right mid-stance, pelvis swayed)
    root[:, 0] += -SWAY * np.cos(2 * np.pi * (ph_r[0] - 0.3))
    root = np.round(root, DECIMALS)
    # height rounded up to the file's precision: the lowest point is on the floor, never below
    scale = 10.0 ** DECIMALS
    root[:, 1] = np.ceil(np.round(-lowest * scale, 3)) / scale
    return root


# ------------------------------------------------------------------------------ checks
def stance_frames(motion: Motion, tol: float = 1e-3) -> dict[str, np.ndarray]:
    """Per foot, frames f where the foot (ankle or toe) is on the floor at f and f + 1."""
    sk = motion.skeleton
    pts = foot_points(sk, motion)
    out = {}
    for s in ("Right", "Left"):
        low = np.minimum(pts[f"{s}Ankle"][:, 1], pts[f"{s}Toe"][:, 1]) < tol
        out[s] = np.flatnonzero(low[:-1] & low[1:])
    return out


def measure(motion: Motion) -> dict[str, float]:
    """Foot-skating and floor figures of a walk."""
    sk = motion.skeleton
    pts = foot_points(sk, motion)
    leg = sum(float(np.linalg.norm(sk.offsets[sk.index(n)])) for n in ("RightKnee", "RightAnkle", "RightToe"))
    stance = stance_frames(motion)
    worst_toe, worst_contact = 0.0, 0.0
    for s, frames in stance.items():
        toe = pts[f"{s}Toe"][:, [0, 2]]
        speed = np.linalg.norm(toe[frames + 1] - toe[frames], axis=-1) / leg
        worst_toe = max(worst_toe, float(speed.max()))
        for point in (f"{s}Ankle", f"{s}Toe"):  # a point on the floor in two frames must not slide
            p = pts[point]
            on = frames[(p[frames, 1] < 1e-5) & (p[frames + 1, 1] < 1e-5)]
            sp = np.linalg.norm(p[on + 1][:, [0, 2]] - p[on][:, [0, 2]], axis=-1) / leg
            worst_contact = max(worst_contact, float(sp.max()))
    floor = float(np.min([p[:, 1].min() for p in pts.values()]))
    per_frame_lowest = np.min(np.stack([p[:, 1] for p in pts.values()]), axis=0)
    return {"leg_length": leg, "stance_frames": int(sum(len(v) for v in stance.values())),
            "max_toe_speed_stance": worst_toe, "max_contact_point_speed": worst_contact,
            "min_foot_height": floor, "max_lowest_point": float(per_frame_lowest.max())}


def check(sk: Skeleton, figures: dict[str, float]) -> None:
    """Raise RuntimeError unless the bone lengths are Table I's and the feet are clean."""
    lengths = sk.bone_lengths()
    for name, _, length, _ in TABLE_I[1:]:
        if abs(lengths[sk.index(name)] - length) > 1e-12:
            raise RuntimeError(f"bone {name}: length {lengths[sk.index(name)]!r}, Table I says {length}")
    if not figures["max_toe_speed_stance"] < 0.002:
        raise RuntimeError(f"foot skating: {figures}")
    if not figures["min_foot_height"] >= -1e-6:
        raise RuntimeError(f"a foot goes below the floor: {figures}")


def make(out_dir: Path) -> dict[str, float]:
    """Write both files into ``out_dir``; returns the figures measured on the written walk."""
    out_dir.mkdir(parents=True, exist_ok=True)
    sk = table1_skeleton()
    walk = Motion(sk, generate_walk(sk), 1.0 / FPS)
    tall = rest_motion(table1_skeleton(TALL))
    check(sk, measure(walk))
    for motion, name in ((walk, WALK_FILE), (tall, TARGET_FILE)):
        write_bvh(motion, out_dir / name, precision=DECIMALS)
        os.chmod(out_dir / name, 0o666 & ~_umask())  # write_bvh's temporary file is 0600
    written = read_bvh(out_dir / WALK_FILE)
    read_bvh(out_dir / TARGET_FILE)
    figures = measure(written)  # what the file holds
    check(written.skeleton, figures)
    return figures


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", default=str(ROOT / "data"), help="output directory (default: data/)")
    args = p.parse_args(argv)
    figures = make(Path(args.out))
    print(f"wrote {Path(args.out) / WALK_FILE} and {Path(args.out) / TARGET_FILE}")
    print("  " + ", ".join(f"{k} {v:.3g}" for k, v in figures.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())

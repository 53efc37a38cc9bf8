"""Compiled (numba) kernel of :mod:`.feet`: the foot lock's leg turns, frame by frame.

:func:`leg_turns` computes what :func:`.feet._lock_block` computes with numpy for one leg on a
block of frames: the two-bone IK (with the soft knee, :func:`.feet.two_bone_ik`), the exact IK
that lifts a foot left below the floor, and the two smallest turns of the thigh and the shin
(:func:`mocap_retarget.core.kinematics.minimal_rotation`), with numpy's operations in numpy's
order; only the 3x3 product in the smallest turn (BLAS in numpy) and the dot product with the up
axis are summed in the order k = 0, 1, 2, so the turns agree with the numpy path to rounding.
"""

from __future__ import annotations

import numpy as np

from .. import _jit
from .._jit import njit  # deferred numba.njit: numba is imported only where no AOT kernel is built

__all__ = ["leg_turns"]


@njit(cache=True, nogil=True)
def _norm3(x0, x1, x2):
    return np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)


@njit(cache=True, nogil=True)
def _ik(hip, knee, ankle, target, hint, has_hint, soft, out):
    """:func:`.feet.two_bone_ik` on one frame (all (3,)): out[0] the new knee, out[1] the new ankle."""
    k0, k1, k2 = knee[0] - hip[0], knee[1] - hip[1], knee[2] - hip[2]
    l1 = _norm3(k0, k1, k2)
    l2 = _norm3(ankle[0] - knee[0], ankle[1] - knee[1], ankle[2] - knee[2])
    d0, d1, d2 = target[0] - hip[0], target[1] - hip[1], target[2] - hip[2]
    dist = _norm3(d0, d1, d2)
    lo = max(abs(l1 - l2), 1e-12 * (l1 + l2))
    hi = l1 + l2
    dist_c = min(max(dist, lo), hi)
    if dist > 0:
        m = max(dist, 1e-300)
        u0, u1, u2 = d0 / m, d1 / m, d2 / m
    else:
        u0, u1, u2 = ankle[0] - hip[0], ankle[1] - hip[1], ankle[2] - hip[2]
    un = _norm3(u0, u1, u2)
    u0, u1, u2 = u0 / un, u1 / un, u2 / un
    a = (l1 ** 2 - l2 ** 2 + dist_c ** 2) / (2.0 * dist_c)
    h = np.sqrt(max(l1 ** 2 - a ** 2, 0.0))
    if soft > 0:
        d_now = _norm3(ankle[0] - hip[0], ankle[1] - hip[1], ankle[2] - hip[2])
        e = soft * min(l1, l2)
        a_now = (l1 ** 2 - l2 ** 2 + d_now ** 2) / (2.0 * max(d_now, 1e-300))
        h_now = np.sqrt(max(l1 ** 2 - a_now ** 2, 0.0))
        h2 = min(h_now + np.sqrt(h ** 2 + e ** 2) - np.sqrt(h_now ** 2 + e ** 2), min(l1, l2))
        h2 = max(h2, 0.0)
        a2 = (-1.0 if a < 0 else 1.0) * np.sqrt(max(l1 ** 2 - h2 ** 2, 0.0))
        b2 = (-1.0 if dist_c - a < 0 else 1.0) * np.sqrt(max(l2 ** 2 - h2 ** 2, 0.0))
        h, a, dist_c = h2, a2, a2 + b2
    s = k0 * u0 + k1 * u1 + k2 * u2
    p0, p1, p2 = k0 - s * u0, k1 - s * u1, k2 - s * u2
    if has_hint:
        s = hint[0] * u0 + hint[1] * u1 + hint[2] * u2
        s0, s1, s2 = hint[0] - s * u0, hint[1] - s * u1, hint[2] - s * u2
        sn = _norm3(s0, s1, s2)
        if sn > 0:
            s0, s1, s2 = s0 / sn, s1 / sn, s2 / sn
        else:
            s0, s1, s2 = 0.0, 0.0, 0.0
        g = max(h - _norm3(p0, p1, p2), 0.0)
        p0, p1, p2 = p0 + g * s0, p1 + g * s1, p2 + g * s2
    pn = _norm3(p0, p1, p2)
    if pn > 1e-9 * l1:
        m = max(pn, 1e-300)
        p0, p1, p2 = p0 / m, p1 / m, p2 / m
    else:  # straight leg: any normal of the hip-target line
        if abs(u0) < 0.9:
            f0, f1, f2 = 0.0, u2, -u1  # u x (1, 0, 0)
        else:
            f0, f1, f2 = -u2, 0.0, u0  # u x (0, 1, 0)
        fn = _norm3(f0, f1, f2)
        p0, p1, p2 = f0 / fn, f1 / fn, f2 / fn
    out[0, 0] = hip[0] + a * u0 + h * p0
    out[0, 1] = hip[1] + a * u1 + h * p1
    out[0, 2] = hip[2] + a * u2 + h * p2
    out[1, 0] = hip[0] + dist_c * u0
    out[1, 1] = hip[1] + dist_c * u1
    out[1, 2] = hip[2] + dist_c * u2


@njit(cache=True, nogil=True)
def _min_turn(a0, a1, a2, b0, b1, b2, R):
    """:func:`mocap_retarget.core.kinematics.minimal_rotation` of one pair of vectors into R (3, 3)."""
    an = _norm3(a0, a1, a2)
    a0, a1, a2 = a0 / an, a1 / an, a2 / an
    bn = _norm3(b0, b1, b2)
    b0, b1, b2 = b0 / bn, b1 / bn, b2 / bn
    v0 = a1 * b2 - a2 * b1
    v1 = a2 * b0 - a0 * b2
    v2 = a0 * b1 - a1 * b0
    c = a0 * b0 + a1 * b1 + a2 * b2
    if c < -1.0 + 1e-10:  # opposite: a half turn about an axis perpendicular to a
        if abs(a0) < 0.9:
            k0, k1, k2 = 0.0, a2, -a1
        else:
            k0, k1, k2 = -a2, 0.0, a0
        kn = _norm3(k0, k1, k2)
        k0, k1, k2 = k0 / kn, k1 / kn, k2 / kn
        R[0, 0], R[0, 1], R[0, 2] = 2.0 * k0 * k0 - 1.0, 2.0 * k0 * k1, 2.0 * k0 * k2
        R[1, 0], R[1, 1], R[1, 2] = 2.0 * k1 * k0, 2.0 * k1 * k1 - 1.0, 2.0 * k1 * k2
        R[2, 0], R[2, 1], R[2, 2] = 2.0 * k2 * k0, 2.0 * k2 * k1, 2.0 * k2 * k2 - 1.0
        return
    denom = 1.0 + c
    V = np.empty((3, 3))
    V[0, 0], V[0, 1], V[0, 2] = 0.0, -v2, v1
    V[1, 0], V[1, 1], V[1, 2] = v2, 0.0, -v0
    V[2, 0], V[2, 1], V[2, 2] = -v1, v0, 0.0
    for i in range(3):
        for j in range(3):
            sq = V[i, 0] * V[0, j] + V[i, 1] * V[1, j] + V[i, 2] * V[2, j]
            R[i, j] = ((1.0 if i == j else 0.0) + V[i, j]) + sq / denom


@njit(cache=True, nogil=True)
def _leg_turns(hip, knee, ankle, c, hint, has_hint, soft, room, up, moving, q1, q2):
    F = hip.shape[0]
    kn = np.empty((2, 3))
    lift = np.empty((2, 3))
    target = np.empty(3)
    Q = np.empty((3, 3))
    h = np.zeros(3)
    for f in range(F):
        if not moving[f]:
            for i in range(3):
                for j in range(3):
                    q1[f, i, j] = 1.0 if i == j else 0.0
                    q2[f, i, j] = 1.0 if i == j else 0.0
            continue
        for k in range(3):
            target[k] = ankle[f, k] + c[f, k]
            if has_hint:
                h[k] = hint[f, k]
        _ik(hip[f], knee[f], ankle[f], target, h, has_hint, soft, kn)
        # the foot moves with the ankle: left below the floor (or the lift), lifted exactly
        short = max(room[f] - ((kn[1, 0] - ankle[f, 0]) * up[0] + (kn[1, 1] - ankle[f, 1]) * up[1]
                               + (kn[1, 2] - ankle[f, 2]) * up[2]), 0.0)
        if short > 0:
            for k in range(3):
                target[k] = kn[1, k] + short * up[k]
            _ik(hip[f], kn[0].copy(), kn[1].copy(), target, h, has_hint, 0.0, lift)
            for k in range(3):
                kn[0, k] = lift[0, k]
                kn[1, k] = lift[1, k]
        _min_turn(knee[f, 0] - hip[f, 0], knee[f, 1] - hip[f, 1], knee[f, 2] - hip[f, 2],
                  kn[0, 0] - hip[f, 0], kn[0, 1] - hip[f, 1], kn[0, 2] - hip[f, 2], Q)
        for i in range(3):
            for j in range(3):
                q1[f, i, j] = Q[i, j]
        s0, s1, s2 = ankle[f, 0] - knee[f, 0], ankle[f, 1] - knee[f, 1], ankle[f, 2] - knee[f, 2]
        t0 = Q[0, 0] * s0 + Q[0, 1] * s1 + Q[0, 2] * s2
        t1 = Q[1, 0] * s0 + Q[1, 1] * s1 + Q[1, 2] * s2
        t2 = Q[2, 0] * s0 + Q[2, 1] * s1 + Q[2, 2] * s2
        _min_turn(t0, t1, t2, kn[1, 0] - kn[0, 0], kn[1, 1] - kn[0, 1], kn[1, 2] - kn[0, 2], Q)
        for i in range(3):
            for j in range(3):
                q2[f, i, j] = Q[i, j]


def leg_turns(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, correction: np.ndarray,
              hint: np.ndarray | None, soft: float, room: np.ndarray, up: np.ndarray,
              moving: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The thigh's and the shin's world turns (f, 3, 3) each of :func:`.feet._lock_block`: hip,
    knee, ankle (f, 3) as they are, the ankle's correction (f, 3), the toes' direction ``hint``
    (f, 3) or None, ``soft`` (:data:`.feet.KNEE_SOFT`), ``room`` (f,) how far the ankle may go
    down (the least height minus the lowest foot joint's), ``up`` (3,), ``moving`` (f,) bool
    (identity where False)."""
    f = hip.shape[0]
    q1, q2 = np.empty((f, 3, 3)), np.empty((f, 3, 3))
    c = np.ascontiguousarray
    _leg_turns(c(hip), c(knee), c(ankle), c(correction), np.zeros((1, 3)) if hint is None else c(hint),
               hint is not None, float(soft), c(room), c(up, dtype=np.float64), c(moving, dtype=np.bool_), q1, q2)
    return q1, q2


_jit.bind(globals())  # AOT-compiled kernels, where the extension is built

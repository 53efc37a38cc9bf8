"""Compiled (numba) kernels of :mod:`.kinematics`: batched 3x3 products and forward kinematics.

They compute what the numpy code of :mod:`.kinematics` computes, frame by frame, without the
temporaries and strided-slice costs of ``matmul``/``einsum`` on (F, J, 3, 3) arrays; results
agree with the numpy path to rounding (products are summed in the order k = 0, 1, 2).
:mod:`.kinematics` uses them only when numba is loaded anyway (the solver needs it) and the
arrays are large, so ``info`` and the error paths never pay for importing numba.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["matmul33", "matvec33", "forward_kinematics", "fk_positions", "compose_axes"]


@njit(cache=True, nogil=True)
def _matmul(A, B, tA, out):
    F = A.shape[0]
    for f in range(F):
        for i in range(3):
            for j in range(3):
                if tA:
                    out[f, i, j] = A[f, 0, i] * B[f, 0, j] + A[f, 1, i] * B[f, 1, j] + A[f, 2, i] * B[f, 2, j]
                else:
                    out[f, i, j] = A[f, i, 0] * B[f, 0, j] + A[f, i, 1] * B[f, 1, j] + A[f, i, 2] * B[f, 2, j]


@njit(cache=True, nogil=True)
def _matvec(A, v, tA, out):
    F = A.shape[0]
    for f in range(F):
        for i in range(3):
            if tA:
                out[f, i] = A[f, 0, i] * v[f, 0] + A[f, 1, i] * v[f, 1] + A[f, 2, i] * v[f, 2]
            else:
                out[f, i] = A[f, i, 0] * v[f, 0] + A[f, i, 1] * v[f, 1] + A[f, i, 2] * v[f, 2]


def matmul33(A: np.ndarray, B: np.ndarray, transpose_a: bool = False) -> np.ndarray:
    """``A @ B`` (or ``A^T @ B``) for stacks of 3x3 matrices, shapes (F, 3, 3), any strides."""
    out = np.empty((A.shape[0], 3, 3))
    _matmul(A, B, transpose_a, out)
    return out


def matvec33(A: np.ndarray, v: np.ndarray, transpose_a: bool = False) -> np.ndarray:
    """``A @ v`` (or ``A^T @ v``) for stacks, A (F, 3, 3), v (F, 3), any strides."""
    out = np.empty((A.shape[0], 3))
    _matvec(A, v, transpose_a, out)
    return out


@njit(cache=True, nogil=True)
def _fk(parents, R, T, WR, P):
    F, J = R.shape[0], R.shape[1]
    for f in range(F):
        for j in range(J):
            p = parents[j]
            if p < 0:
                for a in range(3):
                    for b in range(3):
                        WR[f, j, a, b] = R[f, j, a, b]
                    P[f, j, a] = T[f, j, a]
            else:
                for a in range(3):
                    for b in range(3):
                        WR[f, j, a, b] = (WR[f, p, a, 0] * R[f, j, 0, b] + WR[f, p, a, 1] * R[f, j, 1, b]
                                          + WR[f, p, a, 2] * R[f, j, 2, b])
                    P[f, j, a] = P[f, p, a] + (WR[f, p, a, 0] * T[f, j, 0] + WR[f, p, a, 1] * T[f, j, 1]
                                               + WR[f, p, a, 2] * T[f, j, 2])


@njit(cache=True, nogil=True)
def _fk_pos(parents, R, T, P):
    F, J = R.shape[0], R.shape[1]
    W = np.empty((J, 3, 3))
    for f in range(F):
        for j in range(J):
            p = parents[j]
            if p < 0:
                for a in range(3):
                    for b in range(3):
                        W[j, a, b] = R[f, j, a, b]
                    P[f, j, a] = T[f, j, a]
            else:
                for a in range(3):
                    for b in range(3):
                        W[j, a, b] = W[p, a, 0] * R[f, j, 0, b] + W[p, a, 1] * R[f, j, 1, b] + W[p, a, 2] * R[f, j, 2, b]
                    P[f, j, a] = P[f, p, a] + (W[p, a, 0] * T[f, j, 0] + W[p, a, 1] * T[f, j, 1]
                                               + W[p, a, 2] * T[f, j, 2])


def fk_positions(parents: np.ndarray, R: np.ndarray, T: np.ndarray) -> np.ndarray:
    """World positions (F, J, 3) alone: no (F, J, 3, 3) array of world rotations is kept."""
    P = np.empty(T.shape)
    _fk_pos(np.ascontiguousarray(parents, dtype=np.int64), np.ascontiguousarray(R, dtype=np.float64),
            np.ascontiguousarray(T, dtype=np.float64), P)
    return P


def forward_kinematics(parents: np.ndarray, R: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (F, J, 3, 3) and positions (F, J, 3); see :func:`.kinematics.forward_kinematics`."""
    WR = np.empty(R.shape)
    P = np.empty(T.shape)
    _fk(np.ascontiguousarray(parents, dtype=np.int64), np.ascontiguousarray(R, dtype=np.float64),
        np.ascontiguousarray(T, dtype=np.float64), WR, P)
    return WR, P


@njit(cache=True, nogil=True)
def _compose(c, s, axes, out):
    """out[m] = Rot(axes[0], c[m, 0], s[m, 0]) @ Rot(axes[1], ...) @ ... (rows m of flattened batch)."""
    M = c.shape[0]
    K = axes.size
    for m in range(M):
        r00 = 1.0
        r01 = 0.0
        r02 = 0.0
        r10 = 0.0
        r11 = 1.0
        r12 = 0.0
        r20 = 0.0
        r21 = 0.0
        r22 = 1.0
        for k in range(K):
            ck = c[m, k]
            sk = s[m, k]
            ax = axes[k]
            # right-multiply by the rotation about axis ax: columns j, l of (j, l) = (ax+1, ax+2) % 3 turn
            if ax == 0:  # columns 1, 2
                r01, r02 = r01 * ck + r02 * sk, r01 * -sk + r02 * ck
                r11, r12 = r11 * ck + r12 * sk, r11 * -sk + r12 * ck
                r21, r22 = r21 * ck + r22 * sk, r21 * -sk + r22 * ck
            elif ax == 1:  # columns 2, 0
                r02, r00 = r02 * ck + r00 * sk, r02 * -sk + r00 * ck
                r12, r10 = r12 * ck + r10 * sk, r12 * -sk + r10 * ck
                r22, r20 = r22 * ck + r20 * sk, r22 * -sk + r20 * ck
            else:  # columns 0, 1
                r00, r01 = r00 * ck + r01 * sk, r00 * -sk + r01 * ck
                r10, r11 = r10 * ck + r11 * sk, r10 * -sk + r11 * ck
                r20, r21 = r20 * ck + r21 * sk, r20 * -sk + r21 * ck
        out[m, 0, 0] = r00
        out[m, 0, 1] = r01
        out[m, 0, 2] = r02
        out[m, 1, 0] = r10
        out[m, 1, 1] = r11
        out[m, 1, 2] = r12
        out[m, 2, 0] = r20
        out[m, 2, 1] = r21
        out[m, 2, 2] = r22


def compose_axes(cos: np.ndarray, sin: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Products of axis rotations: cos, sin (..., K), axes (K,) in 0..2 -> (..., 3, 3)."""
    lead = cos.shape[:-1]
    K = cos.shape[-1]
    c = np.ascontiguousarray(cos.reshape(-1, K))
    s = np.ascontiguousarray(sin.reshape(-1, K))
    out = np.empty((c.shape[0], 3, 3))
    _compose(c, s, np.ascontiguousarray(axes, dtype=np.int64), out)
    return out.reshape(lead + (3, 3))

"""Compiled (numba) kernel of :mod:`.refine`: stage 10's damped Gauss-Newton steps, frame by frame.

:func:`refine_steps` computes what :func:`.refine._step` computes with numpy (the normal
equations of the pair residuals, the sides' rows, the Marquardt damping and the solve), one
keyframe at a time: each pair's row has a block only on the movers above one of its ends and not
the other (a hand-pelvis pair: the arm's and the spine's movers), so the kernel adds those
blocks alone where numpy multiplied the whole (3q, m) Jacobian, and it solves the damped system
(symmetric positive definite) by Cholesky. The sums run in another order than BLAS's, so the
steps agree with the numpy path to rounding.
"""

from __future__ import annotations

import numpy as np

from .. import _jit
from .._jit import njit  # deferred numba.njit: numba is imported only where no AOT kernel is built
from ..core._fastkin import in_ranges

__all__ = ["refine_steps", "pair_movers", "point_movers", "rotvec_matrices"]


@njit(cache=True, nogil=True)
def _cholesky_solve(A, b, n):
    """Solve A x = b in place (b becomes x) for the leading n x n block of A, symmetric positive
    definite; A's lower triangle is overwritten by its Cholesky factor."""
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        d = np.sqrt(s) if s > 0.0 else 1e-300
        A[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    for i in range(n):  # L y = b
        s = b[i]
        for k in range(i):
            s -= A[i, k] * b[k]
        b[i] = s / A[i, i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        s = b[i]
        for k in range(i + 1, n):
            s -= A[k, i] * b[k]
        b[i] = s / A[i, i]


@njit(cache=True, nogil=True)
def _refine_steps(X, points, movers, a, b, ptr, idx, sgn, sw, delta, sides, want, ssw, normal, pelvis,
                  uptr, uidx, margin, damping, tiny, out):
    F = X.shape[0]
    q = movers.shape[0]
    n3 = 3 * q
    m = a.shape[0]
    n = points.shape[0]
    A = np.zeros((n3, n3))
    g = np.zeros(n3)
    row = np.zeros((q, 3))
    P = np.zeros((n, 3))
    for f in range(F):
        for i in range(n3):
            g[i] = 0.0
            for j in range(i + 1):  # the lower triangle (the normal equations are symmetric)
                A[i, j] = 0.0
        for u in range(n):
            for k in range(3):
                P[u, k] = X[f, points[u], k]
        for t in range(m):
            pa = a[t]
            pb = b[t]
            d0 = P[pa, 0] - P[pb, 0]
            d1 = P[pa, 1] - P[pb, 1]
            d2 = P[pa, 2] - P[pb, 2]
            dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            inv = 1.0 / max(dist, 1e-12)
            e0, e1, e2 = d0 * inv, d1 * inv, d2 * inv
            w = sw[f, t]
            r = w * (dist - delta[f, t])
            # the pair line's moment c = x_a x e; mover j's row (Du - Dv) sqrt(w) (c - x_j x e)
            c0 = P[pa, 1] * e2 - P[pa, 2] * e1
            c1 = P[pa, 2] * e0 - P[pa, 0] * e2
            c2 = P[pa, 0] * e1 - P[pa, 1] * e0
            s0, s1 = ptr[t], ptr[t + 1]
            for s in range(s0, s1):
                i = idx[s]
                x0 = X[f, movers[i], 0]
                x1 = X[f, movers[i], 1]
                x2 = X[f, movers[i], 2]
                h = sgn[s] * w
                row[i, 0] = (c0 - (x1 * e2 - x2 * e1)) * h
                row[i, 1] = (c1 - (x2 * e0 - x0 * e2)) * h
                row[i, 2] = (c2 - (x0 * e1 - x1 * e0)) * h
            for s in range(s0, s1):
                i = idx[s]
                for k in range(3):
                    ri = row[i, k]
                    g[3 * i + k] += ri * r
                    for s2 in range(s0, s1):  # the lower triangle: all the Cholesky reads
                        i2 = idx[s2]
                        if i2 > i:
                            continue
                        for k2 in range(3 if i2 < i else k + 1):
                            A[3 * i + k, 3 * i2 + k2] += ri * row[i2, k2]
        if sides:
            n0, n1, n2 = normal[f, 0], normal[f, 1], normal[f, 2]
            for u in range(n):
                wu = ssw[f, u]
                if wu <= 0.0 or uptr[u + 1] == uptr[u]:
                    continue
                side = 1.0 if want[f, u] > 0.0 else (-1.0 if want[f, u] < 0.0 else 0.0)
                dd = ((P[u, 0] - P[pelvis, 0]) * n0 + (P[u, 1] - P[pelvis, 1]) * n1
                      + (P[u, 2] - P[pelvis, 2]) * n2)
                r = min(0.0, side * dd - margin * abs(want[f, u]))
                if r >= 0.0:
                    continue
                h = side * wu
                for s in range(uptr[u], uptr[u + 1]):
                    i = uidx[s]
                    v0 = P[u, 0] - X[f, movers[i], 0]
                    v1 = P[u, 1] - X[f, movers[i], 1]
                    v2 = P[u, 2] - X[f, movers[i], 2]
                    row[i, 0] = (v1 * n2 - v2 * n1) * h
                    row[i, 1] = (v2 * n0 - v0 * n2) * h
                    row[i, 2] = (v0 * n1 - v1 * n0) * h
                for s in range(uptr[u], uptr[u + 1]):
                    i = uidx[s]
                    for k in range(3):
                        ri = row[i, k]
                        g[3 * i + k] += ri * (wu * r)
                        for s2 in range(uptr[u], uptr[u + 1]):
                            i2 = uidx[s2]
                            if i2 > i:
                                continue
                            for k2 in range(3 if i2 < i else k + 1):
                                A[3 * i + k, 3 * i2 + k2] += ri * row[i2, k2]
        # each joint damped alike about every axis: the mean of its 3x3 block's diagonal
        mean = 0.0
        for i in range(n3):
            mean += A[i, i]
        floor = max(1e-12 * (mean / n3), tiny)
        for i in range(q):
            dj = (A[3 * i, 3 * i] + A[3 * i + 1, 3 * i + 1] + A[3 * i + 2, 3 * i + 2]) / 3.0
            for k in range(3):
                A[3 * i + k, 3 * i + k] += damping * dj + floor
        _cholesky_solve(A, g, n3)
        for i in range(q):
            for k in range(3):
                out[f, i, k] = -g[3 * i + k]


@njit(cache=True, nogil=True)
def _rodrigues(w, out):
    """Rotation matrices out (N, 3, 3) of rotation vectors w (N, 3): I + sin(t)/t K +
    (1 - cos t)/t^2 K^2, with K^2 = w w^T - t^2 I (series near t = 0)."""
    for f in range(w.shape[0]):
        x, y, z = w[f, 0], w[f, 1], w[f, 2]
        t2 = x * x + y * y + z * z
        th = np.sqrt(t2)
        if th < 1e-8:
            s = 1.0 - t2 / 6.0
            c = 0.5 - t2 / 24.0
        else:
            s = np.sin(th) / th
            c = (1.0 - np.cos(th)) / t2
        out[f, 0, 0] = 1.0 + c * (x * x - t2)
        out[f, 1, 1] = 1.0 + c * (y * y - t2)
        out[f, 2, 2] = 1.0 + c * (z * z - t2)
        out[f, 0, 1] = -s * z + c * x * y
        out[f, 1, 0] = s * z + c * x * y
        out[f, 0, 2] = s * y + c * x * z
        out[f, 2, 0] = -s * y + c * x * z
        out[f, 1, 2] = -s * x + c * y * z
        out[f, 2, 1] = s * x + c * y * z


def rotvec_matrices(w: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3) (Rodrigues, compiled)."""
    flat = np.ascontiguousarray(w, dtype=np.float64).reshape(-1, 3)
    out = np.empty((flat.shape[0], 3, 3))
    _rodrigues(flat, out)
    return out.reshape(w.shape[:-1] + (3, 3))


def pair_movers(Du: np.ndarray, Dv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For pairs whose ends are below movers as ``Du``, ``Dv`` (q, m) say: each pair's movers
    above one end and not the other, as ``ptr`` (m + 1,), mover indices ``idx`` (nnz,) and the
    sign ``sgn`` (nnz,) of their row (+1 above the pair's first end)."""
    on = (Du ^ Dv).T  # (m, q)
    ptr = np.concatenate([[0], np.cumsum(on.sum(axis=1))]).astype(np.int64)
    pair, mover = np.nonzero(on)
    return ptr, mover.astype(np.int64), np.where(Du.T[pair, mover], 1.0, -1.0)


def point_movers(under: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The movers above each point, ``under`` (q, n) bool -> ``ptr`` (n + 1,), ``idx`` (nnz,)."""
    on = under.T
    ptr = np.concatenate([[0], np.cumsum(on.sum(axis=1))]).astype(np.int64)
    return ptr, np.nonzero(on)[1].astype(np.int64)


def refine_steps(X: np.ndarray, points: np.ndarray, movers: np.ndarray, a: np.ndarray, b: np.ndarray, pairs,
                 sw: np.ndarray, delta: np.ndarray, held, margin: float, damping: float, n_jobs: int = 1) -> np.ndarray:
    """Damped Gauss-Newton steps (f, q, 3) of stage 10 (:func:`.refine._step`) for positions X
    (f, J, 3): ``pairs`` from :func:`pair_movers`, ``held`` None or (want (f, n), square-root
    weights (f, n), normal (f, 3), the pelvis point, :func:`point_movers`' pair). Each keyframe's
    step is its own: with ``n_jobs`` > 1, contiguous runs of keyframes in that many threads (the
    same steps)."""
    f, q = X.shape[0], movers.size
    out = np.empty((f, q, 3))
    ptr, idx, sgn = pairs
    if held is None:
        none = np.zeros((1, 1))
        want = ssw = none
        normal, pelvis, uptr, uidx = np.zeros((1, 3)), 0, np.zeros(points.size + 1, dtype=np.int64), idx[:0]
    else:
        want, ssw, normal, pelvis, (uptr, uidx) = held
    X = np.ascontiguousarray(X)
    tiny = float(np.finfo(np.float64).tiny)

    def run(s, e):  # keyframes s:e, each array's rows of them (C-contiguous slices)
        rows = (lambda x: x[s:e]) if held is not None else (lambda x: x)
        _refine_steps(X[s:e], points, movers, a, b, ptr, idx, sgn, sw[s:e], delta[s:e], held is not None,
                      rows(want), rows(ssw), rows(normal), int(pelvis), uptr, uidx, float(margin), float(damping),
                      tiny, out[s:e])

    in_ranges(run, f, n_jobs, 64)
    return out


_jit.bind(globals())  # AOT-compiled kernels, where the extension is built

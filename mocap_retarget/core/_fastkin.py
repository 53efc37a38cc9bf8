"""Compiled (numba) kernels of :mod:`.kinematics`: batched 3x3 products and forward kinematics.

They compute what the numpy code of :mod:`.kinematics` computes, frame by frame, without the
temporaries and strided-slice costs of ``matmul``/``einsum`` on (F, J, 3, 3) arrays; results
agree with the numpy path to rounding (products are summed in the order k = 0, 1, 2).
:mod:`.kinematics` uses them only when numba is loaded anyway (the solver needs it) and the
arrays are large, so ``info`` and the error paths never pay for importing numba.
"""

from __future__ import annotations

import numpy as np
from .. import _jit
from .._jit import njit  # deferred numba.njit: numba is imported only where no AOT kernel is built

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
def _fk_frame(parents, R, T, W, P):
    """One frame: local rotations R (J, 3, 3) and translations T (J, 3) -> world rotations W
    (J, 3, 3) and positions P (J, 3), parents before children."""
    for j in range(parents.shape[0]):
        p = parents[j]
        if p < 0:
            for a in range(3):
                for b in range(3):
                    W[j, a, b] = R[j, a, b]
                P[j, a] = T[j, a]
        else:
            for a in range(3):
                for b in range(3):
                    W[j, a, b] = W[p, a, 0] * R[j, 0, b] + W[p, a, 1] * R[j, 1, b] + W[p, a, 2] * R[j, 2, b]
                P[j, a] = P[p, a] + (W[p, a, 0] * T[j, 0] + W[p, a, 1] * T[j, 1] + W[p, a, 2] * T[j, 2])


@njit(cache=True, nogil=True)
def _fk(parents, R, T, WR, P):
    for f in range(R.shape[0]):
        _fk_frame(parents, R[f], T[f], WR[f], P[f])


@njit(cache=True, nogil=True)
def _fk_pos(parents, R, T, P):
    W = np.empty((parents.shape[0], 3, 3))  # one frame's world rotations, reused: no (F, J, 3, 3) array
    for f in range(R.shape[0]):
        _fk_frame(parents, R[f], T[f], W, P[f])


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
def _axis_product(c, s, axes, out):
    """out (3, 3) = Rot(axes[0], c[0], s[0]) @ Rot(axes[1], c[1], s[1]) @ ...: c, s (K,)."""
    r00 = 1.0
    r01 = 0.0
    r02 = 0.0
    r10 = 0.0
    r11 = 1.0
    r12 = 0.0
    r20 = 0.0
    r21 = 0.0
    r22 = 1.0
    for k in range(axes.size):
        ck = c[k]
        sk = s[k]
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
    out[0, 0] = r00
    out[0, 1] = r01
    out[0, 2] = r02
    out[1, 0] = r10
    out[1, 1] = r11
    out[1, 2] = r12
    out[2, 0] = r20
    out[2, 1] = r21
    out[2, 2] = r22


@njit(cache=True, nogil=True)
def _compose(c, s, axes, out):
    """out[m] = Rot(axes[0], c[m, 0], s[m, 0]) @ Rot(axes[1], ...) @ ... (rows m of flattened batch)."""
    for m in range(c.shape[0]):
        _axis_product(c[m], s[m], axes, out[m])


def compose_axes(cos: np.ndarray, sin: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Products of axis rotations: cos, sin (..., K), axes (K,) in 0..2 -> (..., 3, 3)."""
    lead = cos.shape[:-1]
    K = cos.shape[-1]
    c = np.ascontiguousarray(cos.reshape(-1, K))
    s = np.ascontiguousarray(sin.reshape(-1, K))
    out = np.empty((c.shape[0], 3, 3))
    _compose(c, s, np.ascontiguousarray(axes, dtype=np.int64), out)
    return out.reshape(lead + (3, 3))


@njit(cache=True, nogil=True)
def _rot_channels(values, cols, axes, out):
    """out[f, j] = _compose of the angles values[f, cols[j]] (degrees, to radians as np.deg2rad
    does) about ``axes``: the rotation channels of F frames straight to (F, J, 3, 3), with no
    (F, J, K) arrays of angles, cosines and sines between."""
    K = axes.size
    deg = np.pi / 180.0
    c = np.empty(K)
    s = np.empty(K)
    for f in range(values.shape[0]):
        for j in range(cols.shape[0]):
            for k in range(K):
                a = values[f, cols[j, k]] * deg
                c[k] = np.cos(a)
                s[k] = np.sin(a)
            _axis_product(c, s, axes, out[f, j])


@njit(cache=True, nogil=True)
def _fk_channels(parents, values, cols, axes, T, f0, f1, WR, P):
    """FK straight from the channels, frames f0:f1: each frame's local rotations (as
    :func:`_rot_channels` makes them) into one frame's buffer, then :func:`_fk_frame` on that frame
    of the outputs; world rotations written joint-major, WR (J, F, 3, 3), positions P (F, J, 3). No
    (F, J, 3, 3) array of local rotations, and no copy to turn the world rotations joint-major."""
    J = parents.shape[0]
    K = axes.size
    deg = np.pi / 180.0
    c = np.empty(K)
    s = np.empty(K)
    R = np.empty((J, 3, 3))
    for f in range(f0, f1):
        for j in range(J):
            for k in range(K):
                a = values[f, cols[j, k]] * deg
                c[k] = np.cos(a)
                s[k] = np.sin(a)
            _axis_product(c, s, axes, R[j])
        _fk_frame(parents, R, T[f], WR[:, f], P[f])


def in_ranges(run, n: int, n_jobs: int, least: int) -> None:
    """Call ``run(a, b)`` on contiguous ranges covering ``0:n``, in up to ``n_jobs`` threads (one
    range each, at most one per ``least`` items; below that one range, in this thread). For
    kernels that release the GIL and write only their own range of the output."""
    n_jobs = max(1, min(int(n_jobs), n // least or 1))
    if n_jobs == 1:
        run(0, n)
        return
    from concurrent.futures import ThreadPoolExecutor

    bounds = np.linspace(0, n, n_jobs + 1).astype(np.int64)
    with ThreadPoolExecutor(n_jobs) as ex:
        list(ex.map(lambda i: run(int(bounds[i]), int(bounds[i + 1])), range(n_jobs)))


def world_by_joint(parents: np.ndarray, values: np.ndarray, cols: np.ndarray, axes: np.ndarray,
                   T: np.ndarray, n_jobs: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """World rotations joint-major (J, F, 3, 3) and positions (F, J, 3) from channel values (F, C)
    in degrees (joint j's angles in columns ``cols[j]`` (J, K), about ``axes`` (K,)) and local
    translations T (F, J, 3): the same numbers as :func:`rotations_from_channels` then
    :func:`forward_kinematics`, in up to ``n_jobs`` threads over frames (the same numbers)."""
    F, J = T.shape[:2]
    WR = np.empty((J, F, 3, 3))
    P = np.empty((F, J, 3))
    args = (np.ascontiguousarray(parents, dtype=np.int64), np.ascontiguousarray(values, dtype=np.float64),
            np.ascontiguousarray(cols, dtype=np.int64), np.ascontiguousarray(axes, dtype=np.int64),
            np.ascontiguousarray(T, dtype=np.float64))
    in_ranges(lambda a, b: _fk_channels(*args, a, b, WR, P), F, n_jobs, 512)
    return WR, P


def rotations_from_channels(values: np.ndarray, cols: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Rotation matrices (F, J, 3, 3) of channel values (F, C) in degrees, joint j's angles in
    columns ``cols[j]`` (J, K), applied about ``axes`` (K,) in order: the same matrices as
    :func:`compose_axes` of the cosines and sines of ``np.deg2rad`` of the gathered angles."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    cols = np.ascontiguousarray(cols, dtype=np.int64)
    out = np.empty((values.shape[0], cols.shape[0], 3, 3))
    _rot_channels(values, cols, np.ascontiguousarray(axes, dtype=np.int64), out)
    return out


@njit(cache=True, nogil=True)
def _min_rot(a, b, q):
    """Smallest rotation turning a onto b (both non-zero), into q; as kinematics.minimal_rotation."""
    na = np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    nb = np.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
    ax, ay, az = a[0] / na, a[1] / na, a[2] / na
    bx, by, bz = b[0] / nb, b[1] / nb, b[2] / nb
    vx, vy, vz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    c = ax * bx + ay * by + az * bz
    if c < -1.0 + 1e-10:  # opposite: half turn about an axis perpendicular to a
        if abs(ax) < 0.9:
            kx, ky, kz = 0.0, az, -ay
        else:
            kx, ky, kz = -az, 0.0, ax
        kn = np.sqrt(kx * kx + ky * ky + kz * kz)
        kx, ky, kz = kx / kn, ky / kn, kz / kn
        k = (kx, ky, kz)
        for i in range(3):
            for j in range(3):
                q[i, j] = 2.0 * k[i] * k[j] - (1.0 if i == j else 0.0)
        return
    s = 1.0 / (1.0 + c)
    # R = I + [v]x + [v]x^2 / (1 + c)
    q[0, 0] = 1.0 - (vy * vy + vz * vz) * s
    q[0, 1] = -vz + vx * vy * s
    q[0, 2] = vy + vx * vz * s
    q[1, 0] = vz + vx * vy * s
    q[1, 1] = 1.0 - (vx * vx + vz * vz) * s
    q[1, 2] = -vx + vy * vz * s
    q[2, 0] = -vy + vx * vz * s
    q[2, 1] = vx + vy * vz * s
    q[2, 2] = 1.0 - (vx * vx + vy * vy) * s


@njit(cache=True, nogil=True)
def _sym_eig4(A, V):
    """Cyclic Jacobi on the symmetric 4x4 ``A`` (in place: its diagonal becomes the eigenvalues),
    eigenvectors into the columns of ``V``. Converges quadratically; no LAPACK."""
    for i in range(4):
        for j in range(4):
            V[i, j] = 1.0 if i == j else 0.0
    for _sweep in range(50):
        off = 0.0
        for p in range(3):
            for r in range(p + 1, 4):
                off += abs(A[p, r])
        if off == 0.0:
            return
        for p in range(3):
            for r in range(p + 1, 4):
                apr = A[p, r]
                if apr == 0.0:
                    continue
                app = A[p, p]
                arr = A[r, r]
                if abs(apr) <= 1e-18 * (abs(app) + abs(arr)):  # below rounding of the diagonal
                    A[p, r] = 0.0
                    A[r, p] = 0.0
                    continue
                theta = (arr - app) / (2.0 * apr)
                t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(4):  # A <- A J
                    akp = A[k, p]
                    akr = A[k, r]
                    A[k, p] = c * akp - s * akr
                    A[k, r] = s * akp + c * akr
                for k in range(4):  # A <- J^T A
                    apk = A[p, k]
                    ark = A[r, k]
                    A[p, k] = c * apk - s * ark
                    A[r, k] = s * apk + c * ark
                A[p, r] = 0.0
                A[r, p] = 0.0
                for k in range(4):  # V <- V J
                    vkp = V[k, p]
                    vkr = V[k, r]
                    V[k, p] = c * vkp - s * vkr
                    V[k, r] = s * vkp + c * vkr


@njit(cache=True, nogil=True)
def _nearest_rotation(B, N, V, q):
    """The rotation q maximising trace(q^T B) (``U diag(1, 1, det(U V^T)) V^T`` of the SVD of B),
    by Horn's quaternion method: the eigenvector of the largest eigenvalue of a symmetric 4x4
    matrix (Jacobi, :func:`_sym_eig4`), so that no LAPACK (hence no scipy) is needed."""
    # S[x, y] = sum w a_x b_y = B[y, x]
    sxx, sxy, sxz = B[0, 0], B[1, 0], B[2, 0]
    syx, syy, syz = B[0, 1], B[1, 1], B[2, 1]
    szx, szy, szz = B[0, 2], B[1, 2], B[2, 2]
    N[0, 0] = sxx + syy + szz
    N[0, 1] = syz - szy
    N[0, 2] = szx - sxz
    N[0, 3] = sxy - syx
    N[1, 1] = sxx - syy - szz
    N[1, 2] = sxy + syx
    N[1, 3] = szx + sxz
    N[2, 2] = -sxx + syy - szz
    N[2, 3] = syz + szy
    N[3, 3] = -sxx - syy + szz
    for i in range(4):
        for j in range(i):
            N[i, j] = N[j, i]
    _sym_eig4(N, V)
    best = 0
    for i in range(1, 4):
        if N[i, i] > N[best, best]:
            best = i
    w, x, y, z = V[0, best], V[1, best], V[2, best], V[3, best]
    nq = w * w + x * x + y * y + z * z
    w, x, y, z = w / np.sqrt(nq), x / np.sqrt(nq), y / np.sqrt(nq), z / np.sqrt(nq)
    q[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    q[0, 1] = 2.0 * (x * y - w * z)
    q[0, 2] = 2.0 * (x * z + w * y)
    q[1, 0] = 2.0 * (x * y + w * z)
    q[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    q[1, 2] = 2.0 * (y * z - w * x)
    q[2, 0] = 2.0 * (x * z - w * y)
    q[2, 1] = 2.0 * (y * z + w * x)
    q[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@njit(cache=True, nogil=True)
def _fit(parents, trans, pos, ref, fit_mask, kid_ptr, kid_idx, kid_w, tiny, prior, f0, f1, out):
    J = parents.shape[0]
    world = np.empty((J, 3, 3))
    w = np.empty((3, 3))
    q = np.empty((3, 3))
    tmp = np.empty((3, 3))
    a = np.empty(3)
    b = np.empty(3)
    B = np.empty((3, 3))
    N = np.empty((4, 4))
    V = np.empty((4, 4))
    for f in range(f0, f1):
        for j in range(J):
            p = parents[j]
            if p < 0:
                for r in range(3):
                    for c in range(3):
                        w[r, c] = ref[f, j, r, c]
            else:
                for r in range(3):
                    for c in range(3):
                        w[r, c] = (world[p, r, 0] * ref[f, j, 0, c] + world[p, r, 1] * ref[f, j, 1, c]
                                   + world[p, r, 2] * ref[f, j, 2, c])
            nk = kid_ptr[j + 1] - kid_ptr[j]
            changed = False
            if fit_mask[j] and nk > 0:
                if nk == 1:
                    k = kid_idx[kid_ptr[j]]
                    for r in range(3):
                        a[r] = w[r, 0] * trans[f, k, 0] + w[r, 1] * trans[f, k, 1] + w[r, 2] * trans[f, k, 2]
                        b[r] = pos[f, k, r] - pos[f, j, r]
                    if np.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]) > tiny:
                        _min_rot(a, b, q)
                        changed = True
                else:
                    tot = 0.0
                    for r in range(3):
                        for c in range(3):
                            B[r, c] = 0.0
                    for m in range(kid_ptr[j], kid_ptr[j + 1]):
                        k = kid_idx[m]
                        for r in range(3):
                            a[r] = w[r, 0] * trans[f, k, 0] + w[r, 1] * trans[f, k, 1] + w[r, 2] * trans[f, k, 2]
                            b[r] = pos[f, k, r] - pos[f, j, r]
                        na = np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
                        nb = np.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
                        if nb <= tiny:  # child on the joint: the bone keeps its direction
                            for r in range(3):
                                b[r] = a[r]
                            nb = na
                        for r in range(3):
                            for c in range(3):
                                B[r, c] += kid_w[m] * (b[r] / nb) * (a[c] / na)
                        tot += kid_w[m]
                    for r in range(3):
                        B[r, r] += prior * tot
                    _nearest_rotation(B, N, V, q)
                    changed = True
            if changed:
                for r in range(3):
                    for c in range(3):
                        tmp[r, c] = q[r, 0] * w[0, c] + q[r, 1] * w[1, c] + q[r, 2] * w[2, c]
                for r in range(3):
                    for c in range(3):
                        w[r, c] = tmp[r, c]
            for r in range(3):
                for c in range(3):
                    world[j, r, c] = w[r, c]
            if p < 0:
                for r in range(3):
                    for c in range(3):
                        out[f, j, r, c] = w[r, c]
            elif changed:
                for r in range(3):
                    for c in range(3):
                        out[f, j, r, c] = (world[p, 0, r] * w[0, c] + world[p, 1, r] * w[1, c]
                                           + world[p, 2, r] * w[2, c])
            else:
                for r in range(3):
                    for c in range(3):
                        out[f, j, r, c] = ref[f, j, r, c]


def fit_rotations(parents, trans, positions, reference, fit_mask, kids, kid_weights, tiny, prior,
                  n_jobs: int = 2, out=None) -> np.ndarray:
    """Compiled :func:`mocap_retarget.kinematics.fit_rotations` (same algorithm and results to
    rounding), frames split over ``n_jobs`` threads. ``out`` may be ``reference`` (in place:
    :func:`_fit` reads each reference rotation before it writes that slot)."""
    F, J = positions.shape[:2]
    ptr = np.zeros(J + 1, dtype=np.int64)
    idx, wts = [], []
    for j in range(J):
        idx += list(kids[j])
        wts += list(kid_weights[j])
        ptr[j + 1] = len(idx)
    idx = np.array(idx, dtype=np.int64)
    wts = np.array(wts, dtype=np.float64)
    if out is None:
        out = np.empty((F, J, 3, 3))
    args = (np.asarray(parents, dtype=np.int64), np.ascontiguousarray(trans), np.ascontiguousarray(positions),
            np.ascontiguousarray(reference), np.asarray(fit_mask, dtype=np.bool_), ptr, idx, wts,
            float(tiny), float(prior))
    in_ranges(lambda a, b: _fit(*args, a, b, out), F, n_jobs, 512)
    return out


@njit(cache=True, nogil=True)
def _convolve(padded, k, f0, f1, out):
    # padded (C, F + K - 1) and out (C, F): a channel's frames contiguous. Each sum is taken over
    # t in order from 0.0, as the numpy loop of ``filters.gaussian_smooth`` does, for a block of
    # frames at a time in a buffer of the kernel's own: the innermost loop runs over frames, whose
    # sums are independent, so the compiler puts several in one vector register (the same
    # additions in the same order per sum, so the same bits)
    C = padded.shape[0]
    K = k.shape[0]
    B = 2048
    acc = np.empty(B)
    for c in range(C):
        src = padded[c]
        dst = out[c]
        for a in range(f0, f1, B):
            n = min(B, f1 - a)
            for m in range(n):
                acc[m] = 0.0
            for t in range(K):
                w = k[t]
                s = src[a + t:a + t + n]
                for m in range(n):
                    acc[m] += w * s[m]
            for m in range(n):
                dst[a + m] = acc[m]


def convolve_frames(padded: np.ndarray, k: np.ndarray, n_frames: int, n_jobs: int = 2) -> np.ndarray:
    """out[f] = sum_t k[t] padded[f + t] for f < n_frames; padded (F + K - 1, C), threads over frames.

    The same sums, in the same order, as the numpy loop of ``retarget.gaussian_smooth``."""
    columns = np.ascontiguousarray(padded.T)
    out = np.empty((padded.shape[1], n_frames))
    in_ranges(lambda a, b: _convolve(columns, k, a, b, out), n_frames, n_jobs, 2048)
    return out.T


@njit(cache=True, nogil=True)
def _to_euler(R, i, j, k, sign, near, use_near, out):
    F = R.shape[0]
    two_pi = 2.0 * np.pi
    for f in range(F):
        sb = sign * R[f, i, k]
        if sb > 1.0:
            sb = 1.0
        elif sb < -1.0:
            sb = -1.0
        beta = np.arcsin(sb)
        cb = np.sqrt(max(0.0, 1.0 - sb * sb))
        regular = cb > 1e-9
        if regular:
            alpha = np.arctan2(-sign * R[f, j, k], R[f, k, k])
            gamma = np.arctan2(-sign * R[f, i, j], R[f, i, i])
        else:
            alpha = np.arctan2(sign * R[f, k, j], R[f, j, j])
            gamma = 0.0
        s0, s1, s2 = alpha, beta, gamma
        if use_near:
            r0 = np.deg2rad(near[f, 0])
            r1 = np.deg2rad(near[f, 1])
            r2 = np.deg2rad(near[f, 2])
            a0, a1, a2 = alpha + np.pi, np.pi - beta, gamma + np.pi
            s0 = s0 + two_pi * np.round((r0 - s0) / two_pi)
            s1 = s1 + two_pi * np.round((r1 - s1) / two_pi)
            s2 = s2 + two_pi * np.round((r2 - s2) / two_pi)
            a0 = a0 + two_pi * np.round((r0 - a0) / two_pi)
            a1 = a1 + two_pi * np.round((r1 - a1) / two_pi)
            a2 = a2 + two_pi * np.round((r2 - a2) / two_pi)
            if regular and (abs(a0 - r0) + abs(a1 - r1) + abs(a2 - r2)) < (abs(s0 - r0) + abs(s1 - r1) + abs(s2 - r2)):
                s0, s1, s2 = a0, a1, a2
        out[f, 0] = np.rad2deg(s0)
        out[f, 1] = np.rad2deg(s1)
        out[f, 2] = np.rad2deg(s2)


@njit(cache=True, nogil=True)
def _mod360(x):
    """``np.mod(x, 360.0)`` as numpy takes it (fmod, then the divisor's sign)."""
    m = np.fmod(x, 360.0)
    if m != 0.0:
        if m < 0.0:
            m += 360.0
    else:
        m = 0.0
    return m


@njit(cache=True, nogil=True)
def _wrap180(x):
    return _mod360(x + 180.0) - 180.0


@njit(cache=True, nogil=True)
def _continuous(sol, ref, use_ref, out):
    """:func:`mocap_retarget.core.kinematics.continuous_euler` after the principal solutions sol
    (F, 3): the running parity of the nearer branch, ``np.unwrap(period=360)`` and the shift of
    frame 0 towards ``ref``, step by step as numpy's operations take them."""
    F = sol.shape[0]
    if F == 0:
        return
    parity = False
    if use_ref:
        a = abs(_wrap180(sol[0, 0] + 180.0 - ref[0])) + abs(_wrap180(180.0 - sol[0, 1] - ref[1])) + abs(
            _wrap180(sol[0, 2] + 180.0 - ref[2]))
        b = abs(_wrap180(sol[0, 0] - ref[0])) + abs(_wrap180(sol[0, 1] - ref[1])) + abs(_wrap180(sol[0, 2] - ref[2]))
        parity = a < b
    prev = np.empty(3)
    corr = np.zeros(3)
    for f in range(F):
        if f > 0:
            a = abs(_wrap180(sol[f, 0] + 180.0 - sol[f - 1, 0])) + abs(_wrap180(180.0 - sol[f, 1] - sol[f - 1, 1])) + abs(
                _wrap180(sol[f, 2] + 180.0 - sol[f - 1, 2]))
            b = (abs(_wrap180(sol[f, 0] - sol[f - 1, 0])) + abs(_wrap180(sol[f, 1] - sol[f - 1, 1]))
                 + abs(_wrap180(sol[f, 2] - sol[f - 1, 2])))
            if a < b:
                parity = not parity
        for k in range(3):
            if parity:
                x = 180.0 - sol[f, 1] if k == 1 else sol[f, k] + 180.0
            else:
                x = sol[f, k]
            if f > 0:
                dd = x - prev[k]
                ddmod = _mod360(dd + 180.0) - 180.0
                if ddmod == -180.0 and dd > 0:
                    ddmod = 180.0
                ph = ddmod - dd
                if abs(dd) < 180.0:
                    ph = 0.0
                corr[k] = corr[k] + ph
                out[f, k] = x + corr[k]
            else:
                out[f, k] = x
            prev[k] = x
    for k in range(3):
        shift = 360.0 * np.rint((out[0, k] - (ref[k] if use_ref else 0.0)) / 360.0)
        for f in range(F):
            out[f, k] = out[f, k] - shift


def continuous(sol: np.ndarray, reference: np.ndarray | None) -> np.ndarray:
    """Compiled tail of :func:`mocap_retarget.core.kinematics.continuous_euler`: principal Euler
    solutions (F, 3) in degrees -> the continuous angles (F, 3)."""
    out = np.empty(sol.shape)
    ref = np.zeros(3) if reference is None else np.ascontiguousarray(reference, dtype=np.float64).reshape(3)
    _continuous(np.ascontiguousarray(sol, dtype=np.float64), ref, reference is not None, out)
    return out


def matrix_to_euler(R: np.ndarray, i: int, j: int, k: int, sign: float, near: np.ndarray | None) -> np.ndarray:
    """Compiled :func:`mocap_retarget.kinematics.matrix_to_euler` for R (F, 3, 3), near (F, 3)."""
    F = R.shape[0]
    out = np.empty((F, 3))
    nr = np.zeros((1, 3)) if near is None else np.ascontiguousarray(near, dtype=np.float64)
    _to_euler(np.ascontiguousarray(R), i, j, k, float(sign), nr, near is not None, out)
    return out


_jit.bind(globals())  # AOT-compiled kernels, where the extension is built

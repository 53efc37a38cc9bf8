"""Per-frame weighted-stress solver (numba).

Each frame minimises the weighted stress

    sigma(X) = 1/2 sum_{u<v} W_uv (||x_u - x_v|| - delta_uv)^2,    X: (n, 3)

with ``delta_f = ratio * ||x_u - x_v||`` of the source frame ``f`` (computed on
the fly, never stored as an (F, n, n) array).

Methods
-------
``"spectral"``
    The paper's non-monotone spectral gradient (Barzilai-Borwein step
    ``s's / s'y`` clipped to [1e-10, 1e10], GLL non-monotone Armijo test over
    the last ``memory`` (=10) values with gamma = 1e-4, backtracking by
    safeguarded quadratic interpolation in [0.1 t, 0.9 t], halving when the
    interpolation is not defined).
``"lbfgs"``
    L-BFGS (two-loop recursion, ``lbfgs_m`` pairs, initial scaling
    ``s'y / y'y``) with a monotone Armijo backtracking line search (same
    safeguarded quadratic interpolation, unit initial step).

Stopping rule (both methods): the *relative gradient*

    grel = ||grad sigma(X)||_F / (max(W) * ||X - centroid(X)||_F) <= tol

which is invariant to the length unit, to the scale of ``W`` and to rigid
motions; it is roughly the residual force on a point relative to the size of
the posture.  A frame that reaches ``max_iter`` (or whose line search fails)
is continued with the other method (``fallback=True``) for up to
``fallback_max_iter`` more iterations; it is reported with
``converged=False`` if that also fails, and ``fell_back=True`` in any case.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from .. import _jit
from .._jit import njit  # deferred numba.njit: numba is imported only where no AOT kernel is built

__all__ = [
    "SolveResult",
    "stress",
    "stress_gradient",
    "relative_gradient",
    "turn_guard",
    "solve_frame",
    "align_rotation",
    "solve_sequence",
    "METHODS",
    "MODES",
    "CONTACT_RANGE",
]

METHODS = {"spectral": 0, "lbfgs": 1}
#: starting-point modes of :func:`solve_sequence`
MODES = {"warm": 0, "start": 1, "warm_start": 2, "blend": 3}
#: normalized distances where the contact weight is full and where it is gone (the solve's and
#: stage 10's, :mod:`.refine`): full below 0.1, where the contact error counts a contact; gone by
#: 0.15, since an arm swinging past the thigh in a walk (D 0.14-0.19 on CMU 12) is no contact, and
#: weighed as one it pulled another rig's arm (D 0.25 there in rotation copy) into its thigh
CONTACT_RANGE = (0.1, 0.15)

_FM = True  # fastmath


# ----------------------------------------------------------------------------
# numpy reference implementations
# ----------------------------------------------------------------------------
def _pdist(X: np.ndarray) -> np.ndarray:
    diff = X[:, None, :] - X[None, :, :]
    return np.sqrt((diff * diff).sum(-1))


def stress(X: np.ndarray, delta: np.ndarray, W: np.ndarray) -> float:
    """Weighted stress ``1/2 sum_{u<v} W_uv (||x_u - x_v|| - delta_uv)^2``.

    Parameters
    ----------
    X : (n, 3) float array
    delta : (n, n) float array, symmetric
    W : (n, n) float array, symmetric, zero diagonal

    Returns
    -------
    float
    """
    X = np.asarray(X, dtype=np.float64)
    d = _pdist(X)
    r = d - np.asarray(delta, dtype=np.float64)
    return float(0.5 * np.triu(np.asarray(W, dtype=np.float64) * r * r, 1).sum())


def stress_gradient(X: np.ndarray, delta: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Gradient of :func:`stress`: ``diag(C.sum(1)) X - C X``, ``C = W (1 - delta/d)``.

    Pairs with ``d = 0`` contribute 0.

    Parameters
    ----------
    X : (n, 3) float array
    delta, W : (n, n) float arrays, symmetric

    Returns
    -------
    grad : (n, 3) float array (its rows sum to zero)
    """
    X = np.asarray(X, dtype=np.float64)
    d = _pdist(X)
    W = np.asarray(W, dtype=np.float64)
    delta = np.asarray(delta, dtype=np.float64)
    pos = d > 0
    C = np.where(pos, W * (1.0 - delta / np.where(pos, d, 1.0)), 0.0)
    np.fill_diagonal(C, 0.0)
    return C.sum(1)[:, None] * X - C @ X


def relative_gradient(X: np.ndarray, delta: np.ndarray, W: np.ndarray) -> float:
    """The stopping measure ``||grad||_F / (max(W) ||X - centroid||_F)``."""
    X = np.asarray(X, dtype=np.float64)
    g = stress_gradient(X, delta, W)
    s = np.linalg.norm(X - X.mean(0))
    wmax = float(np.max(W)) if np.size(W) else 0.0
    gn = np.linalg.norm(g)
    if s <= 0 or wmax <= 0:
        return 0.0 if gn == 0 else np.inf
    return float(gn / (wmax * s))


def turn_guard(X: np.ndarray, ref: np.ndarray, points: tuple[int, int], limit: float,
               weight: float) -> tuple[float, np.ndarray]:
    """The turn guard of :func:`solve_sequence` and its gradient.

    The line ``h = X[a] - X[b]`` of two points ``(a, b) = points`` (a pelvis's hips) may turn
    freely within ``limit`` (radians) of the reference line ``r = ref[a] - ref[b]`` (rotation
    copy's); beyond it the turn costs ``1/2 weight |h|^2 (theta - limit)^2``, theta the angle
    between h and r: the arc the line's end has swept past the limit, weighed as a pair's residual
    is. Within the limit it is exactly 0, and so is its gradient; beyond, the gradient turns the
    line back and shortens it as a spring of the arc's length would, and is bounded as the line
    shortens (no pull grows without bound, whatever the other terms do to the two points).

    Parameters
    ----------
    X, ref : (n, 3) float arrays
    points : (int, int)
    limit : float
        In radians, in [0, pi).
    weight : float

    Returns
    -------
    value : float
    grad : (n, 3) float array (on the two points only; its rows sum to zero)

    Examples
    --------
    >>> X = np.array([[1.0, 0, 0], [0, 0, 0]])
    >>> turn_guard(X, X, (0, 1), np.radians(30), 8.0)[0]
    0.0
    >>> turned = np.array([[0.0, 2, 0], [0, 0, 0]])  # 90 degrees: 60 beyond the limit
    >>> round(turn_guard(turned, X, (0, 1), np.radians(30), 8.0)[0] / (0.5 * 8 * (2 * np.radians(60)) ** 2), 12)
    1.0
    """
    X = np.asarray(X, dtype=np.float64)
    ref = np.asarray(ref, dtype=np.float64)
    a, b = int(points[0]), int(points[1])
    grad = np.zeros_like(X)
    h, r = X[a] - X[b], ref[a] - ref[b]
    hn, rn = float(np.linalg.norm(h)), float(np.linalg.norm(r))
    if weight <= 0 or hn == 0 or rn == 0:
        return 0.0, grad
    u = r / rn
    c = float(np.clip(h @ u / hn, -1.0, 1.0))
    e = float(np.arccos(c)) - limit
    if e <= 0:
        return 0.0, grad
    q = u - c * h / hn  # across h towards the reference, |q| = sin theta
    qn = float(np.linalg.norm(q))
    dh = weight * e * e * h - (weight * e * hn / qn * q if qn > 1e-12 else 0.0)
    grad[a], grad[b] = dh, -dh
    return 0.5 * weight * hn * hn * e * e, grad


# ----------------------------------------------------------------------------
# numba kernels
# ----------------------------------------------------------------------------
@njit(cache=True, fastmath=_FM, nogil=True)
def _fg(x, Wm, Dm, g, anc, mu, xs):
    """Stress and gradient (into g) over all pairs, plus anchor terms.

    ``Wm`` and ``Dm`` are the (n, n) symmetric weights and target distances, zero on the
    diagonal and wherever a pair is left out (``Wm`` = 0). Every row is swept whole, so each
    pair is computed twice; the inner loop has no scatter and runs on SIMD lanes (coordinates
    copied into ``xs``, (3, n)), which is 1.6x (21 points) to 2.4x (60 points) faster than one
    pass over the pair list. The anchor term is 1/2 sum_i mu_i ||x_i - anc_i||^2 (mu = 0: none).
    """
    n = x.shape[0]
    for i in range(n):
        xs[0, i] = x[i, 0]
        xs[1, i] = x[i, 1]
        xs[2, i] = x[i, 2]
    X0 = xs[0]
    X1 = xs[1]
    X2 = xs[2]
    f = 0.0
    for i in range(n):
        xi = X0[i]
        yi = X1[i]
        zi = X2[i]
        Wi = Wm[i]
        Di = Dm[i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        fi = 0.0
        for j in range(n):
            dx = xi - X0[j]
            dy = yi - X1[j]
            dz = zi - X2[j]
            d = np.sqrt(dx * dx + dy * dy + dz * dz)
            r = d - Di[j]
            wr = Wi[j] * r
            fi += wr * r
            c = wr / (d if d > 0.0 else 1.0)  # d = 0: dx = dy = dz = 0, no gradient
            ax += c * dx
            ay += c * dy
            az += c * dz
        g[i, 0] = ax
        g[i, 1] = ay
        g[i, 2] = az
        f += fi
    f *= 0.5  # every pair was counted twice
    for i in range(mu.size):
        if mu[i] > 0.0:
            bx = x[i, 0] - anc[i, 0]
            by = x[i, 1] - anc[i, 1]
            bz = x[i, 2] - anc[i, 2]
            f += mu[i] * (bx * bx + by * by + bz * bz)
            g[i, 0] += mu[i] * bx
            g[i, 1] += mu[i] * by
            g[i, 2] += mu[i] * bz
    return 0.5 * f


@njit(cache=True, fastmath=_FM, nogil=True)
def _fg_turn(x, g, tp, tg):
    """The turn guard (:func:`turn_guard`), its gradient added to g: 1/2 tg[0] |h|^2 (theta -
    tg[1])^2 where the angle theta of the line h = x[tp[0]] - x[tp[1]] from the unit vector
    tg[3:6] exceeds tg[1] (cos theta < tg[2] = cos tg[1]), nothing at all within. Called after
    :func:`_fg` where tg[0] > 0 (the frame's second solve), so that the first is main's code."""
    f = 0.0
    a = tp[0]
    b = tp[1]
    hx = x[a, 0] - x[b, 0]
    hy = x[a, 1] - x[b, 1]
    hz = x[a, 2] - x[b, 2]
    hn = np.sqrt(hx * hx + hy * hy + hz * hz)
    if hn > 0.0:
        c = (hx * tg[3] + hy * tg[4] + hz * tg[5]) / hn
        if c < tg[2]:  # beyond the limit: 1/2 w |h|^2 (theta - limit)^2
            if c < -1.0:
                c = -1.0
            e = np.arccos(c) - tg[1]
            f = 0.5 * tg[0] * hn * hn * e * e
            qx = tg[3] - c * hx / hn  # towards the reference, across h: |q| = sin theta
            qy = tg[4] - c * hy / hn
            qz = tg[5] - c * hz / hn
            qn = np.sqrt(qx * qx + qy * qy + qz * qz)
            ke = tg[0] * e * e
            kq = -tg[0] * e * hn / qn if qn > 1e-12 else 0.0  # d theta / d h = -q / (|q| |h|)
            ux = ke * hx + kq * qx
            uy = ke * hy + kq * qy
            uz = ke * hz + kq * qz
            g[a, 0] += ux
            g[a, 1] += uy
            g[a, 2] += uz
            g[b, 0] -= ux
            g[b, 1] -= uy
            g[b, 2] -= uz
    return f


@njit(cache=True, fastmath=_FM, nogil=True)
def _dot(a, b):
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i, 0] * b[i, 0] + a[i, 1] * b[i, 1] + a[i, 2] * b[i, 2]
    return s


@njit(cache=True, fastmath=_FM, nogil=True)
def _grel(x, g, wmax):
    n = x.shape[0]
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    for i in range(n):
        c0 += x[i, 0]
        c1 += x[i, 1]
        c2 += x[i, 2]
    c0 /= n
    c1 /= n
    c2 /= n
    s2 = 0.0
    for i in range(n):
        a = x[i, 0] - c0
        b = x[i, 1] - c1
        c = x[i, 2] - c2
        s2 += a * a + b * b + c * c
    g2 = _dot(g, g)
    if g2 == 0.0:
        return 0.0
    if s2 <= 0.0 or wmax <= 0.0:
        return 1e300
    return np.sqrt(g2) / (wmax * np.sqrt(s2))


@njit(cache=True, fastmath=_FM, nogil=True)
def _interp_step(t, f0, slope, ft):
    """Safeguarded quadratic interpolation of phi(t) with phi(0)=f0, phi'(0)=slope<0."""
    denom = 2.0 * (ft - f0 - slope * t)
    if denom > 0.0:
        tn = -slope * t * t / denom
    else:
        tn = 0.5 * t
    lo = 0.1 * t
    hi = 0.9 * t
    if not (tn >= lo):  # also catches NaN
        tn = lo
    if tn > hi:
        tn = hi
    return tn


@njit(cache=True, fastmath=_FM, nogil=True)
def _spectral(x, Wm, Dm, anc, mu, tol, max_iter, wmax, alpha0, M, gamma,
              g, xn, gn, fhist, xs, tp, tg):
    """Non-monotone spectral gradient in place on x. Returns (iters, f, converged, grel)."""
    n = x.shape[0]
    f = _fg(x, Wm, Dm, g, anc, mu, xs)
    if tg[0] > 0.0:
        f += _fg_turn(x, g, tp, tg)
    gr = _grel(x, g, wmax)
    if gr <= tol:
        return 0, f, True, gr
    for k in range(M):
        fhist[k] = -np.inf
    fhist[0] = f
    alpha = alpha0
    it = 0
    conv = False
    while it < max_iter:
        fmax = fhist[0]
        for k in range(1, M):
            if fhist[k] > fmax:
                fmax = fhist[k]
        gg = _dot(g, g)
        t = alpha
        ok = False
        fn = f
        for _ls in range(60):
            for i in range(n):
                xn[i, 0] = x[i, 0] - t * g[i, 0]
                xn[i, 1] = x[i, 1] - t * g[i, 1]
                xn[i, 2] = x[i, 2] - t * g[i, 2]
            fn = _fg(xn, Wm, Dm, gn, anc, mu, xs)
            if tg[0] > 0.0:
                fn += _fg_turn(xn, gn, tp, tg)
            if fn <= fmax - gamma * t * gg:
                ok = True
                break
            t = _interp_step(t, f, -gg, fn)
        if not ok:
            break
        ss = 0.0
        sy = 0.0
        for i in range(n):
            for c in range(3):
                s = xn[i, c] - x[i, c]
                y = gn[i, c] - g[i, c]
                ss += s * s
                sy += s * y
                x[i, c] = xn[i, c]
                g[i, c] = gn[i, c]
        f = fn
        it += 1
        fhist[it % M] = f
        if sy > 0.0:
            alpha = ss / sy
        else:
            alpha = 1e10
        if alpha < 1e-10:
            alpha = 1e-10
        elif alpha > 1e10:
            alpha = 1e10
        gr = _grel(x, g, wmax)
        if gr <= tol:
            conv = True
            break
    return it, f, conv, gr


@njit(cache=True, fastmath=_FM, nogil=True)
def _lbfgs(x, Wm, Dm, anc, mu, tol, max_iter, wmax, alpha0, m, c1,
           g, xn, gn, d, S, Y, rho, abuf, xs, tp, tg):
    """L-BFGS with monotone Armijo backtracking, in place on x. Returns (iters, f, converged, grel)."""
    n = x.shape[0]
    f = _fg(x, Wm, Dm, g, anc, mu, xs)
    if tg[0] > 0.0:
        f += _fg_turn(x, g, tp, tg)
    gr = _grel(x, g, wmax)
    if gr <= tol:
        return 0, f, True, gr
    k = 0  # stored pairs
    head = 0  # index of the next slot
    h0 = alpha0
    it = 0
    conv = False
    fails = 0
    while it < max_iter:
        # two-loop recursion: d = -H g
        for i in range(n):
            d[i, 0] = g[i, 0]
            d[i, 1] = g[i, 1]
            d[i, 2] = g[i, 2]
        for q in range(k):
            idx = (head - 1 - q) % m
            a = rho[idx] * _dot(S[idx], d)
            abuf[idx] = a
            for i in range(n):
                for c in range(3):
                    d[i, c] -= a * Y[idx, i, c]
        for i in range(n):
            for c in range(3):
                d[i, c] *= h0
        for q in range(k - 1, -1, -1):
            idx = (head - 1 - q) % m
            b = rho[idx] * _dot(Y[idx], d)
            a = abuf[idx]
            for i in range(n):
                for c in range(3):
                    d[i, c] += (a - b) * S[idx, i, c]
        for i in range(n):
            for c in range(3):
                d[i, c] = -d[i, c]
        gd = _dot(g, d)
        gg = _dot(g, g)
        if not (gd < -1e-12 * np.sqrt(gg * _dot(d, d))):
            # not a descent direction: reset to steepest descent
            k = 0
            head = 0
            h0 = alpha0
            for i in range(n):
                for c in range(3):
                    d[i, c] = -alpha0 * g[i, c]
            gd = -alpha0 * gg
        t = 1.0
        ok = False
        fn = f
        for _ls in range(60):
            for i in range(n):
                xn[i, 0] = x[i, 0] + t * d[i, 0]
                xn[i, 1] = x[i, 1] + t * d[i, 1]
                xn[i, 2] = x[i, 2] + t * d[i, 2]
            fn = _fg(xn, Wm, Dm, gn, anc, mu, xs)
            if tg[0] > 0.0:
                fn += _fg_turn(xn, gn, tp, tg)
            if fn <= f + c1 * t * gd:
                ok = True
                break
            t = _interp_step(t, f, gd, fn)
        if not ok:
            if k == 0:
                break
            # retry once from steepest descent
            k = 0
            head = 0
            h0 = alpha0
            fails += 1
            if fails > 3:
                break
            continue
        ss = 0.0
        sy = 0.0
        yy = 0.0
        for i in range(n):
            for c in range(3):
                s = xn[i, c] - x[i, c]
                y = gn[i, c] - g[i, c]
                S[head, i, c] = s
                Y[head, i, c] = y
                ss += s * s
                sy += s * y
                yy += y * y
                x[i, c] = xn[i, c]
                g[i, c] = gn[i, c]
        f = fn
        it += 1
        if sy > 1e-12 * np.sqrt(ss * yy) and yy > 0.0:
            rho[head] = 1.0 / sy
            head = (head + 1) % m
            if k < m:
                k += 1
            h0 = sy / yy
        gr = _grel(x, g, wmax)
        if gr <= tol:
            conv = True
            break
    return it, f, conv, gr


@njit(cache=True, nogil=True)
def _solve_range(src, pu, pv, w, rp, dlf, use_dlf, start, has_start, mode, blend,
                 wc, itau, c_lo, c_hi, mu, rt, ith, t_lo, t_hi, mt, tp, tw, tlim,
                 f0, f1, method, fallback, tol, max_iter, fb_max_iter, M, gamma, m_lbfgs,
                 X, iters, fval, conv, fell, grel):
    """Solve frames f0..f1-1; outputs are indexed f - f0.

    Frame f0 starts from start[f0] (has_start) or src[f0]; later frames per ``mode``.
    Pair p weighs ``w[p] + wc[p] * s(D)`` in frame f, where D = ||src_u - src_v|| * itau[p]
    is the source's normalized distance and s falls smoothly from 1 (D <= c_lo) to 0
    (D >= c_hi): contacts of the source get extra weight. Points with mu > 0 are pulled
    towards start[f] (requires has_start). With ``use_dlf``, pair p's target distance is
    ``dlf[0, p]`` (the same on every frame) where that is >= 0, else the source's distance times
    ``rp[p]``; a pair with ``rt[p] > 0`` takes, in frame f, the ratio ``rp[p] + s (rt[p] - rp[p])``
    instead, s falling smoothly from 1 (T <= t_lo) to 0 (T >= t_hi) with T = ||src_u - src_v|| *
    ith[p]: a touch of the source scales by ``rt`` (computed on the fly, no per-frame array).
    With ``mt > 0`` in ``warm_start`` mode (2) and ``has_start``, every frame after f0 also pulls
    each point towards its warm start X[f-1] + start[f] - start[f-1] (the previous solution's
    correction of ``start`` carried over), with weight ``mt`` where the point's anchor weight is
    the frame's least and ``mt * least / mu`` where it is held harder (planted feet follow their
    anchors): the two pulls are one anchor at their weighted mean, of their summed weight.
    With ``tw > 0`` (and ``has_start``), a frame whose solution turned the line h from point tp[0]
    to point tp[1] more than tlim (radians) from r = start[f, tp[0]] - start[f, tp[1]] is solved
    again from the same start with the turn guard (:func:`turn_guard`): 1/2 tw |h|^2 (theta -
    tlim)^2 where the angle theta of h from r exceeds tlim, nothing within. A range in which no
    frame's solution passes the limit is solved as without the guard (the same floats); after a
    re-solved frame, the warm starts of the frames that follow carry its change.
    """
    n = src.shape[1]
    P = pu.size
    wmax = 0.0
    for p in range(P):
        if w[p] > wmax:
            wmax = w[p]
    rows = np.zeros(n)
    for p in range(P):
        rows[pu[p]] += w[p]
        rows[pv[p]] += w[p]
    rmax = 0.0
    for i in range(n):
        if rows[i] > rmax:
            rmax = rows[i]
    alpha0 = 1.0 / rmax if rmax > 0.0 else 1.0
    any_contact = False
    for p in range(P):
        if wc[p] > 0.0:
            any_contact = True
    any_touch = False
    for p in range(rt.size):
        if rt[p] > 0.0:
            any_touch = True
    has_anchor = False
    for r in range(mu.shape[0]):
        for i in range(mu.shape[1]):
            if mu[r, i] > 0.0:
                has_anchor = True
    per_frame_mu = mu.shape[0] > 1
    temporal = mt > 0.0 and mode == 2 and has_start
    mu_f = np.zeros(n)
    if has_anchor:
        for i in range(n):
            mu_f[i] = mu[0, i]
    wf = w.copy()
    anc = np.zeros((n, 3))
    dl = np.zeros(P)
    x = np.zeros((n, 3))
    g = np.zeros((n, 3))
    xn = np.zeros((n, 3))
    gn = np.zeros((n, 3))
    d = np.zeros((n, 3))
    fhist = np.zeros(max(M, 1))
    S = np.zeros((m_lbfgs, n, 3))
    Y = np.zeros((m_lbfgs, n, 3))
    rho = np.zeros(m_lbfgs)
    abuf = np.zeros(m_lbfgs)
    xs = np.zeros((3, n))
    x0 = np.zeros((n, 3))  # a frame's start, kept for its second solve (the turn guard)
    tg = np.zeros(6)  # the turn guard of the frame: weight, limit, cos(limit), unit reference
    guard = tw > 0.0 and has_start
    tg[1] = tlim
    tg[2] = np.cos(tlim)
    Wm = np.zeros((n, n))  # the pair list as full symmetric matrices, for _fg's row sweeps
    Dm = np.zeros((n, n))
    for p in range(P):
        Wm[pu[p], pv[p]] = w[p]
        Wm[pv[p], pu[p]] = w[p]
    for f in range(f0, f1):
        o = f - f0
        for p in range(P):
            if use_dlf:
                v = dlf[0, p]
                if v >= 0.0:  # a given target distance; negative: the pair follows the source
                    dl[p] = v
                    continue
            i = pu[p]
            j = pv[p]
            a = src[f, i, 0] - src[f, j, 0]
            b = src[f, i, 1] - src[f, j, 1]
            c = src[f, i, 2] - src[f, j, 2]
            if any_touch and rt[p] > 0.0:
                ds = np.sqrt(a * a + b * b + c * c)
                tn = ds * ith[p]
                r = rp[p]
                if tn <= t_lo:
                    r = rt[p]
                elif tn < t_hi:
                    u = (t_hi - tn) / (t_hi - t_lo)
                    r += (rt[p] - r) * (u * u * (3.0 - 2.0 * u))
                dl[p] = r * ds
                continue
            dl[p] = rp[p] * np.sqrt(a * a + b * b + c * c)
        if any_contact:
            wmax = 0.0
            for p in range(P):
                wv = w[p]
                if wc[p] > 0.0:
                    i = pu[p]
                    j = pv[p]
                    a = src[f, i, 0] - src[f, j, 0]
                    b = src[f, i, 1] - src[f, j, 1]
                    c = src[f, i, 2] - src[f, j, 2]
                    dn = np.sqrt(a * a + b * b + c * c) * itau[p]
                    if dn <= c_lo:
                        wv += wc[p]
                    elif dn < c_hi:
                        u = (c_hi - dn) / (c_hi - c_lo)
                        wv += wc[p] * u * u * (3.0 - 2.0 * u)
                wf[p] = wv
                if wv > wmax:
                    wmax = wv
        for p in range(P):
            Dm[pu[p], pv[p]] = dl[p]
            Dm[pv[p], pu[p]] = dl[p]
        if any_contact:
            for p in range(P):
                Wm[pu[p], pv[p]] = wf[p]
                Wm[pv[p], pu[p]] = wf[p]
        if has_anchor or temporal:
            for i in range(n):
                if per_frame_mu or temporal:
                    mu_f[i] = mu[f if per_frame_mu else 0, i]
                for c in range(3):
                    anc[i, c] = start[f, i, c]
            if temporal and f > f0:  # the previous frame's correction of start, held with weight mt
                base = 0.0  # the frame's least anchor weight: points held harder (planted feet) are
                for i in range(n):  # pulled less, mt * base / mu (they follow their anchors)
                    if mu_f[i] > 0.0 and (base == 0.0 or mu_f[i] < base):
                        base = mu_f[i]
                for i in range(n):
                    mti = mt if (base == 0.0 or mu_f[i] <= base) else mt * base / mu_f[i]
                    for c in range(3):
                        sv = X[o - 1, i, c] + start[f, i, c] - start[f - 1, i, c]
                        anc[i, c] = (mu_f[i] * anc[i, c] + mti * sv) / (mu_f[i] + mti)
                    mu_f[i] += mti
        held = False  # the frame's reference line (none where its two points are one): the guard
        if guard:  # is off in the frame's solve, and on in its second solve where the first turned past it
            rx = start[f, tp[0], 0] - start[f, tp[1], 0]
            ry = start[f, tp[0], 1] - start[f, tp[1], 1]
            rz = start[f, tp[0], 2] - start[f, tp[1], 2]
            rn = np.sqrt(rx * rx + ry * ry + rz * rz)
            held = rn > 0.0
            tg[0] = 0.0
            if held:
                tg[3] = rx / rn
                tg[4] = ry / rn
                tg[5] = rz / rn
        if f == f0 or mode == 1:
            for i in range(n):
                for c in range(3):
                    x[i, c] = start[f, i, c] if has_start else src[f, i, c]
        elif mode == 0 or (mode == 2 and not has_start):
            for i in range(n):
                for c in range(3):
                    x[i, c] = X[o - 1, i, c] + src[f, i, c] - src[f - 1, i, c]
        elif mode == 2:
            for i in range(n):
                for c in range(3):
                    x[i, c] = X[o - 1, i, c] + start[f, i, c] - start[f - 1, i, c]
        else:
            for i in range(n):
                for c in range(3):
                    wv = X[o - 1, i, c] + src[f, i, c] - src[f - 1, i, c]
                    sv = start[f, i, c] if has_start else src[f, i, c]
                    x[i, c] = blend * wv + (1.0 - blend) * sv
        if held:
            for i in range(n):
                for c in range(3):
                    x0[i, c] = x[i, c]
        it = 0
        fb = False
        for attempt in range(2):  # a second solve only where the first turned past the guard's limit
            if method == 0:
                it1, fv, ok, gr = _spectral(x, Wm, Dm, anc, mu_f, tol, max_iter, wmax, alpha0, M,
                                            gamma, g, xn, gn, fhist, xs, tp, tg)
            else:
                it1, fv, ok, gr = _lbfgs(x, Wm, Dm, anc, mu_f, tol, max_iter, wmax, alpha0, m_lbfgs,
                                         gamma, g, xn, gn, d, S, Y, rho, abuf, xs, tp, tg)
            it += it1
            if not ok and fallback:
                fb = True
                if method == 0:
                    it2, fv, ok, gr = _lbfgs(x, Wm, Dm, anc, mu_f, tol, fb_max_iter, wmax, alpha0,
                                             m_lbfgs, gamma, g, xn, gn, d, S, Y, rho, abuf, xs, tp, tg)
                else:
                    it2, fv, ok, gr = _spectral(x, Wm, Dm, anc, mu_f, tol, fb_max_iter, wmax,
                                                alpha0, M, gamma, g, xn, gn, fhist, xs, tp, tg)
                it += it2
            if not held or attempt > 0:
                break
            hx = x[tp[0], 0] - x[tp[1], 0]
            hy = x[tp[0], 1] - x[tp[1], 1]
            hz = x[tp[0], 2] - x[tp[1], 2]
            hn = np.sqrt(hx * hx + hy * hy + hz * hz)
            if not (hx * tg[3] + hy * tg[4] + hz * tg[5] < tg[2] * hn):
                break
            tg[0] = tw  # turned past the limit: solved again from the same start, the guard on
            for i in range(n):
                for c in range(3):
                    x[i, c] = x0[i, c]
        for i in range(n):
            for c in range(3):
                X[o, i, c] = x[i, c]
        iters[o] = it
        fval[o] = fv
        conv[o] = ok
        fell[o] = fb
        grel[o] = gr


_jit.bind(globals())  # the AOT-compiled _solve_range, where the extension is built


# ----------------------------------------------------------------------------
# Python API
# ----------------------------------------------------------------------------
def align_rotation(X: np.ndarray, ref: np.ndarray, W: np.ndarray | None = None) -> np.ndarray:
    """Rotate each posture about its own centroid to best match a reference (Kabsch).

    The stress is invariant to rigid motions, so this only removes the
    orientation drift that warm starts accumulate along nearly flat directions.
    Proper rotations only (no reflection); the centroid of ``X`` is kept.

    Parameters
    ----------
    X : (F, n, 3) float array  solved postures
    ref : (F, n, 3) float array  reference postures (e.g. the source frames)
    W : (n,) float array, optional  per-point weights of the fit

    Returns
    -------
    (F, n, 3) float array
    """
    X = np.asarray(X, dtype=np.float64)
    ref = np.asarray(ref, dtype=np.float64)
    if X.shape[0] == 0:
        return X.copy()
    cx = X.mean(1, keepdims=True)
    a = X - cx
    b = ref - ref.mean(1, keepdims=True)
    if W is not None:
        a_w = a * np.asarray(W, dtype=np.float64)[None, :, None]
    else:
        a_w = a
    H = np.einsum("fni,fnj->fij", a_w, b)
    U, _, Vt = np.linalg.svd(H)
    det = np.linalg.det(U @ Vt)
    U[:, :, 2] *= np.where(det < 0, -1.0, 1.0)[:, None]
    R = U @ Vt  # a @ R ~ b
    return np.einsum("fni,fij->fnj", a, R) + cx


@dataclass
class SolveResult:
    """Result of :func:`solve_sequence`.

    Attributes
    ----------
    X : (F, n, 3) float64  solved point positions
    iterations : (F,) int64  iterations per frame (primary + fallback)
    stress : (F,) float64  final stress sigma per frame
    converged : (F,) bool  relative gradient <= tol reached
    fell_back : (F,) bool  the primary method failed and the fallback ran
    grad_rel : (F,) float64  final relative gradient
    method : str
    mode : str
    n_jobs : int
    """

    X: np.ndarray
    iterations: np.ndarray
    stress: np.ndarray
    converged: np.ndarray
    fell_back: np.ndarray
    grad_rel: np.ndarray
    method: str = "spectral"
    mode: str = "warm"
    n_jobs: int = 1

    @property
    def all_converged(self) -> bool:
        return bool(np.all(self.converged))


def _pairs(W: np.ndarray, ratio: np.ndarray | None):
    W = np.asarray(W, dtype=np.float64)
    n = W.shape[0]
    if W.shape != (n, n):
        raise ValueError(f"W must be square, got {W.shape}")
    if not np.all(np.isfinite(W)) or np.any(W < 0):
        raise ValueError("W must be finite and >= 0")
    iu, ju = np.triu_indices(n, 1)
    keep = W[iu, ju] > 0
    if ratio is not None:
        ratio = np.asarray(ratio, dtype=np.float64)
        if ratio.shape != (n, n):
            raise ValueError(f"ratio has shape {ratio.shape}, expected {(n, n)}")
        if not np.all(np.isfinite(ratio)):
            raise ValueError("ratio must be finite")
    pu = np.ascontiguousarray(iu[keep], dtype=np.int64)
    pv = np.ascontiguousarray(ju[keep], dtype=np.int64)
    w = np.ascontiguousarray(W[pu, pv])
    rp = np.ascontiguousarray(ratio[pu, pv]) if ratio is not None else np.zeros(pu.size)
    return pu, pv, w, rp


def _as_frames(a, name, n=None) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim != 3 or a.shape[2] != 3 or (n is not None and a.shape[1] != n):
        raise ValueError(f"{name} must have shape (F, n, 3), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    return a


def _run(src, pu, pv, w, rp, dlf, use_dlf, start, has_start, mode, blend, method, fallback, tol,
         max_iter, fb_max_iter, memory, lbfgs_m, n_jobs, overlap, extras=None):
    F, n, _ = src.shape
    iters = np.zeros(F, dtype=np.int64)
    fval = np.zeros(F)
    conv = np.zeros(F, dtype=np.bool_)
    fell = np.zeros(F, dtype=np.bool_)
    grel = np.zeros(F)
    if extras is None:
        P = pu.size
        extras = (np.zeros(P), np.zeros(P), 0.0, 1.0, np.zeros((1, n)), np.zeros(P), np.zeros(P), 0.0, 1.0, 0.0,
                  np.zeros(2, dtype=np.int64), 0.0, 0.0)
    args = (pu, pv, w, rp, dlf, use_dlf, start, has_start, mode, blend, *extras)
    tail = (method, fallback, tol, max_iter, fb_max_iter, memory, 1e-4, lbfgs_m)
    if F == 0:
        return np.empty((0, n, 3)), iters, fval, conv, fell, grel
    n_jobs = max(1, min(int(n_jobs), F))
    edges = np.linspace(0, F, n_jobs + 1).round().astype(int)
    bounds = [(int(edges[k]), int(edges[k + 1])) for k in range(n_jobs) if edges[k + 1] > edges[k]]
    # each chunk with its warm-up frames before it (mode depends on the previous solution), laid
    # out one after the other in one buffer the kernels write into; the warm-up frames are then
    # closed up in place, so the solved frames are never copied out of chunk arrays
    starts = [a if (a == 0 or mode == 1) else max(0, a - overlap) for a, _ in bounds]
    offsets = np.cumsum([0] + [b - aw for (_, b), aw in zip(bounds, starts)])
    buf = np.empty((int(offsets[-1]), n, 3))

    def work(k):
        (a, b), aw, o = bounds[k], starts[k], int(offsets[k])
        m = b - aw
        ic = np.zeros(m, dtype=np.int64)
        fc = np.zeros(m)
        cc = np.zeros(m, dtype=np.bool_)
        bc = np.zeros(m, dtype=np.bool_)
        gc = np.zeros(m)
        _solve_range(src, *args, aw, b, *tail, buf[o:o + m], ic, fc, cc, bc, gc)
        s = a - aw
        iters[a:b] = ic[s:]
        fval[a:b] = fc[s:]
        conv[a:b] = cc[s:]
        fell[a:b] = bc[s:]
        grel[a:b] = gc[s:]

    if len(bounds) == 1:
        work(0)
    else:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=len(bounds)) as ex:
            list(ex.map(work, range(len(bounds))))
    for k in range(1, len(bounds)):  # chunk k's solved frames down to frame a_k (memmove: they overlap)
        (a, b), s = bounds[k], bounds[k][0] - starts[k]
        if s:
            src_at = buf[int(offsets[k]) + s:int(offsets[k + 1])]
            _move_rows(buf[a:b], src_at)
    return buf[:F], iters, fval, conv, fell, grel


def _move_rows(dst: np.ndarray, src: np.ndarray) -> None:
    """``dst[...] = src`` for two C-contiguous views of one buffer that may overlap."""
    import ctypes

    assert dst.shape == src.shape and dst.flags.c_contiguous and src.flags.c_contiguous
    ctypes.memmove(dst.ctypes.data, src.ctypes.data, dst.nbytes)


def _touch_pairs(touch_ratio, touch_scale, touch_range, pu: np.ndarray, pv: np.ndarray, n: int):
    """The touch ratios and scales of :func:`solve_sequence` on its pair list (zeros without):
    ``(rt, ith, t_lo, t_hi)``, checked."""
    P = pu.size
    t_lo, t_hi = float(touch_range[0]), float(touch_range[1])
    if touch_ratio is None:
        return np.zeros(P), np.zeros(P), t_lo, t_hi
    if touch_scale is None:
        raise ValueError("touch_ratio needs touch_scale")
    rt = np.ascontiguousarray(np.asarray(touch_ratio, dtype=np.float64)[pu, pv])
    ts = np.asarray(touch_scale, dtype=np.float64)
    ith = np.ascontiguousarray(np.broadcast_to(ts, (n, n))[pu, pv] if ts.ndim else np.full(P, float(ts)))
    if not (np.all(np.isfinite(rt)) and np.all(rt >= 0) and np.all(np.isfinite(ith)) and np.all(ith >= 0)):
        raise ValueError("touch_ratio and touch_scale must be finite and >= 0")
    if not t_hi > t_lo:
        raise ValueError("touch_range must be increasing")
    return rt, ith, t_lo, t_hi


def _turn(points, limit, weight, n: int, has_start: bool):
    """:func:`solve_sequence`'s turn guard, checked: ``(tp, tw, tlim)`` (``tw`` 0: off)."""
    tw, tlim = float(weight), float(limit)
    if not (np.isfinite(tw) and tw >= 0):
        raise ValueError("turn_weight must be finite and >= 0")
    if points is None or tw == 0:
        return np.zeros(2, dtype=np.int64), 0.0, 0.0
    tp = np.asarray(points, dtype=np.int64).reshape(-1)
    if tp.size != 2 or tp[0] == tp[1] or tp.min() < 0 or tp.max() >= n:
        raise ValueError(f"turn_points must be two different points of {n}")
    if not 0 <= tlim < np.pi:
        raise ValueError("turn_limit must be in [0, pi) radians")
    if not has_start:
        raise ValueError("turn_points needs start (the reference postures)")
    return np.ascontiguousarray(tp), tw, tlim


def _temporal_weight(value) -> float:
    """:func:`solve_sequence`'s ``temporal_weight``, checked."""
    mt = float(value)
    if not (np.isfinite(mt) and mt >= 0):
        raise ValueError("temporal_weight must be finite and >= 0")
    return mt


def solve_sequence(
    src: np.ndarray,
    ratio: np.ndarray,
    W: np.ndarray,
    tol: float = 1e-6,
    max_iter: int = 2000,
    method: str = "spectral",
    start: np.ndarray | None = None,
    mode: str | None = None,
    blend: float = 0.5,
    n_jobs: int | None = None,
    overlap: int = 10,
    fallback: bool = True,
    fallback_max_iter: int | None = None,
    memory: int = 10,
    lbfgs_m: int = 8,
    parallel_min_frames: int = 2000,
    align: bool = False,
    contact_weight: np.ndarray | None = None,
    inv_tau: np.ndarray | None = None,
    contact_range: tuple[float, float] = CONTACT_RANGE,
    anchor_weight: np.ndarray | float | None = None,
    fixed: np.ndarray | None = None,
    touch_ratio: np.ndarray | None = None,
    touch_scale: np.ndarray | float | None = None,
    touch_range: tuple[float, float] = (0.1, 0.2),
    temporal_weight: float = 0.0,
    turn_points: tuple[int, int] | None = None,
    turn_limit: float = np.pi / 2,
    turn_weight: float = 0.0,
) -> SolveResult:
    """Solve the retargeting distance problem for every frame.

    Parameters
    ----------
    src : (F, n, 3) float array
        Source point positions (e.g. ``PointModel.to_points(joint_positions)``).
    ratio : (n, n) float array
        ``tau2 / tau1`` (``DistanceProblem.ratio``); ``delta_f = ratio * ||src_u - src_v||``.
    W : (n, n) float array
        Priorities (``DistanceProblem.pi``); symmetric, zero diagonal.  Only the
        strict upper triangle is read; pairs with ``W = 0`` are ignored.
    tol : float
        Relative-gradient tolerance (see module docstring).
    max_iter : int
        Iteration cap of the primary method per frame.
    method : {"spectral", "lbfgs"}
    start : (F, n, 3) float array, optional
        Per-frame starting postures (e.g. rotation copy on the target skeleton).
    mode : {"warm", "start", "warm_start", "blend"}, optional
        Starting point of frame f > 0 (frame 0, and the first frame of a
        parallel chunk's warm-up, always use ``start[f]`` if given, else ``src[f]``):

        - ``"warm"``: ``X[f-1] + (src[f] - src[f-1])`` (default);
        - ``"start"``: ``start[f]`` (``src[f]`` without ``start``: the paper's choice);
        - ``"warm_start"``: ``X[f-1] + (start[f] - start[f-1])``;
        - ``"blend"``: ``blend * warm + (1 - blend) * start[f]``.
    blend : float
        Weight of the warm start in ``"blend"`` mode.
    n_jobs : int, optional
        Number of contiguous chunks solved in parallel threads (numba kernels
        release the GIL).  Default: all available cores if ``F >=
        parallel_min_frames``, else 1.
    overlap : int
        Warm-up frames solved (and discarded) before each chunk start, so a
        chunk's warm-start track joins the serial one; ignored in ``"start"`` mode.
    fallback : bool
        Continue non-converged frames with the other method.
    fallback_max_iter : int, optional
        Iteration cap of the fallback (default ``max_iter``).
    memory : int
        GLL memory M of the spectral method.
    lbfgs_m : int
        Number of L-BFGS correction pairs.
    parallel_min_frames : int
        Frame count from which ``n_jobs=None`` uses all cores.
    contact_weight : (n, n) float array, optional
        Extra weight of each pair while the source holds it in contact: pair (u, v)
        weighs ``W + contact_weight * s(D)`` in frame f, with D = ||src_u - src_v|| *
        inv_tau the source's normalized distance and s a smooth step from 1 (D <=
        contact_range[0]) to 0 (D >= contact_range[1]).
    inv_tau : (n, n) float array, optional
        1 / tau1 (0 where undefined); needed with ``contact_weight``.
    contact_range : (float, float)
        Normalized distances where the contact weight is full and where it is gone (default
        :data:`CONTACT_RANGE`).
    anchor_weight : float, (n,) or (F, n) float array, optional
        Adds 1/2 sum_i mu_i ||x_i - start[f]_i||^2 to the objective: each point is
        held near its starting posture (e.g. rotation copy, with planted feet held
        still) where no distance asks otherwise. Requires ``start``.
    fixed : (n, n) float array, optional
        Target distances that do not follow the source, NaN where they do: pairs the
        target skeleton holds rigid (a bone, or two bones from one joint, of another
        character's rig), whose distance no posture changes.
    touch_ratio : (n, n) float array, optional
        The ratio of each pair while the source holds it in touch (0 where a pair has none: it
        keeps ``ratio``): pair (u, v) of frame f has the target ``(ratio + s (touch_ratio -
        ratio)) * ||src_u - src_v||``, s a smooth step from 1 (T <= touch_range[0]) to 0 (T >=
        touch_range[1]) of T = ||src_u - src_v|| * touch_scale. Computed in each frame from the
        source's distance: nothing per frame is stored.
    touch_scale : float or (n, n) float array, optional
        What a source distance is multiplied by to be compared with ``touch_range`` (1 / the
        source's stature, say); needed with ``touch_ratio``.
    touch_range : (float, float)
        Where the touch ratio is whole and where it is gone.
    temporal_weight : float
        In ``"warm_start"`` mode: adds 1/2 sum_i mt_i ||x_i - s_i||^2 in every frame but a chunk's
        first, s = X[f-1] + start[f] - start[f-1] the warm start and mt_i = mt, or mt times the
        frame's least anchor weight over the point's where it is held harder (planted feet
        follow their anchors), so each point's correction of
        ``start`` changes from frame to frame only as far as the distances ask: directions the
        distances hardly hold (a straight chain's middle joint, a limb's twist) follow slowly,
        those they hold (bones, contacts) at once. 0: off.
    turn_points : (int, int), optional
        Two points whose line h (a pelvis's hips) may turn only ``turn_limit`` away from its line
        r in ``start[f]``: a frame whose solution turned it further is solved again from the same
        start with :func:`turn_guard` added (``1/2 turn_weight |h|^2 (theta - turn_limit)^2``
        beyond the limit, nothing within). A clip in which no frame's solution passes the limit
        is solved as without it, to the last bit (only the solution is checked, not the iterates
        on the way); after a re-solved frame, the warm starts of the frames that follow carry its
        change. Requires ``start``.
    turn_limit : float
        In radians, in [0, pi).
    turn_weight : float
        0: off.
    align : bool
        Rotate every solved posture about its centroid onto ``start[f]`` (or
        ``src[f]``) with :func:`align_rotation` afterwards (stress unchanged).
        Removes the orientation drift of warm starts (a few degrees on a real
        walk) and makes chunked and serial results agree in positions too.

    Returns
    -------
    SolveResult
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {sorted(METHODS)}, got {method!r}")
    if mode is None:
        mode = "warm"
    if mode not in MODES:
        raise ValueError(f"mode must be one of {sorted(MODES)}, got {mode!r}")
    src = _as_frames(src, "src")
    F, n, _ = src.shape
    pu, pv, w, rp = _pairs(W, ratio)
    has_start = start is not None
    if has_start:
        start = _as_frames(start, "start", n)
        if start.shape[0] != F:
            raise ValueError(f"start has {start.shape[0]} frames, src has {F}")
    else:
        start = np.zeros((1, n, 3))
    if n_jobs is None:
        n_jobs = _jit.default_jobs(F, parallel_min_frames)
    fb_max = int(max_iter if fallback_max_iter is None else fallback_max_iter)
    P = pu.size
    wc = np.zeros(P)
    itau = np.zeros(P)
    if contact_weight is not None:
        if inv_tau is None:
            raise ValueError("contact_weight needs inv_tau")
        wc = np.ascontiguousarray(np.asarray(contact_weight, dtype=np.float64)[pu, pv])
        itau = np.ascontiguousarray(np.asarray(inv_tau, dtype=np.float64)[pu, pv])
        if not (np.all(np.isfinite(wc)) and np.all(wc >= 0) and np.all(np.isfinite(itau))):
            raise ValueError("contact_weight and inv_tau must be finite, contact_weight >= 0")
    c_lo, c_hi = float(contact_range[0]), float(contact_range[1])
    if not c_hi > c_lo:
        raise ValueError("contact_range must be increasing")
    mt = _temporal_weight(temporal_weight)
    mu = np.zeros((1, n))
    if anchor_weight is not None:
        aw = np.asarray(anchor_weight, dtype=np.float64)
        shape = (F, n) if aw.ndim == 2 else (1, n)
        mu = np.ascontiguousarray(np.broadcast_to(aw, shape))  # (a new array unless aw is one already)
        if not (np.all(np.isfinite(mu)) and np.all(mu >= 0)):
            raise ValueError("anchor_weight must be finite and >= 0")
        if mu.any() and not has_start:
            raise ValueError("anchor_weight needs start (the anchor postures)")
    dlf, use_dlf = np.zeros((1, pu.size)), False
    if fixed is not None:  # one row of target distances: the fixed ones, -1 where the pair follows the source
        fx = np.asarray(fixed, dtype=np.float64)[pu, pv]
        rigid = np.isfinite(fx)
        if rigid.any():
            if np.any(fx[rigid] < 0):
                raise ValueError("fixed distances must be >= 0 (NaN where the pair follows the source)")
            dlf, use_dlf = np.ascontiguousarray(np.where(rigid, fx, -1.0)[None]), True
    extras = (wc, itau, c_lo, c_hi, mu, *_touch_pairs(touch_ratio, touch_scale, touch_range, pu, pv, n), mt,
              *_turn(turn_points, turn_limit, turn_weight, n, has_start))  # (rt, ith, t_lo, t_hi), (tp, tw, tlim)
    out = _run(src, pu, pv, w, rp, dlf, use_dlf, start, has_start, MODES[mode],
               float(blend), METHODS[method], bool(fallback), float(tol), int(max_iter), fb_max,
               int(max(memory, 1)), int(max(lbfgs_m, 1)), n_jobs, int(max(overlap, 0)), extras)
    X, iters, fval, conv, fell, grel = out
    if align:
        X = align_rotation(X, start if has_start else src)
    return SolveResult(X=X, iterations=iters, stress=fval, converged=conv, fell_back=fell,
                       grad_rel=grel, method=method, mode=mode, n_jobs=int(n_jobs))


def solve_frame(
    x0: np.ndarray,
    delta: np.ndarray,
    W: np.ndarray,
    tol: float = 1e-6,
    max_iter: int = 2000,
    method: str = "spectral",
    fallback: bool = True,
    memory: int = 10,
    lbfgs_m: int = 8,
) -> SolveResult:
    """Solve one frame with explicit target distances.

    Parameters
    ----------
    x0 : (n, 3) float array  starting posture
    delta : (n, n) float array  target distances (symmetric)
    W : (n, n) float array  priorities (symmetric, zero diagonal)

    Returns
    -------
    SolveResult with F = 1
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {sorted(METHODS)}, got {method!r}")
    x0 = _as_frames(np.asarray(x0, dtype=np.float64)[None], "x0")
    n = x0.shape[1]
    pu, pv, w, _ = _pairs(W, None)
    delta = np.asarray(delta, dtype=np.float64)
    if delta.shape != (n, n) or not np.all(np.isfinite(delta)):
        raise ValueError(f"delta must be a finite ({n}, {n}) array")
    dlf = np.ascontiguousarray(delta[pu, pv][None])
    out = _run(x0, pu, pv, w, np.zeros(pu.size), dlf, True, x0, True, 1, 0.0, METHODS[method],
               bool(fallback), float(tol), int(max_iter), int(max_iter), int(max(memory, 1)),
               int(max(lbfgs_m, 1)), 1, 0)
    X, iters, fval, conv, fell, grel = out
    return SolveResult(X=X, iterations=iters, stress=fval, converged=conv, fell_back=fell,
                       grad_rel=grel, method=method, mode="start", n_jobs=1)

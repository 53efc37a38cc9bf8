"""Filters along the frame axis."""

from __future__ import annotations

import os

import numpy as np

__all__ = ["gaussian_smooth", "smoothstep"]


def smoothstep(u):
    """3u^2 - 2u^3: 0 at 0, 1 at 1, flat at both (``u`` in [0, 1], a float or an array).

    The ramp of every fade in the method: the foot clean-up's strength, the lock's hold strength and
    release, the contact weight (the solver's compiled loop writes it out).

    >>> float(smoothstep(0.5)), float(smoothstep(1.0))
    (0.5, 1.0)
    """
    return u * u * (3.0 - 2.0 * u)


def gaussian_smooth(x: np.ndarray, sigma: float, n_jobs: int | None = None) -> np.ndarray:
    """Gaussian low-pass along axis 0 (frames), ``sigma`` in frames, edges reflected.

    Parameters
    ----------
    x : ndarray, shape (F, ...)
    sigma : float
        Standard deviation of the kernel, in frames; 0 or less returns a copy.
    n_jobs : int, optional
        Threads of the compiled convolution (default: up to 2 cores on long clips).

    Returns
    -------
    ndarray, shape (F, ...)

    Examples
    --------
    >>> import numpy as np
    >>> from mocap_retarget.core.filters import gaussian_smooth
    >>> step = np.r_[np.zeros(5), np.ones(5)]
    >>> smooth = gaussian_smooth(step, 1.0)
    >>> print(np.round(smooth, 3))
    [0.    0.    0.004 0.058 0.3   0.7   0.942 0.996 1.    1.   ]
    >>> bool(np.allclose(smooth + smooth[::-1], 1.0))  # a symmetric kernel
    True
    """
    F = x.shape[0]
    if sigma <= 0 or F < 2:
        return x.copy()
    radius = int(min(max(1, round(3.0 * sigma)), F - 1))
    k = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    k /= k.sum()
    from .. import _jit

    if _jit.ready() and F >= 256:  # compiled (both cores on long clips): one pass, not k.size
        from ._fastkin import convolve_frames

        jobs = min(2, os.cpu_count() or 1) if n_jobs is None else n_jobs
        flat = x.reshape(F, -1)
        out = np.empty(flat.shape)
        # block by block of frames, each with its edges (reflected at the clip's ends): the same
        # sums as over the whole padded clip, without a padded copy of it
        step = max(4096, (4 << 20) // (8 * max(flat.shape[1], 1)))
        for a in range(0, F, step):
            b = min(F, a + step)
            i = np.abs(np.arange(a - radius, b + radius))
            i = np.where(i > F - 1, 2 * (F - 1) - i, i)
            out[a:b] = convolve_frames(flat[i], k, b - a, n_jobs=jobs)
        return out.reshape(x.shape)
    padded = np.concatenate([x[radius:0:-1], x, x[-2:-radius - 2:-1]], axis=0)
    out = np.zeros_like(x)
    for i, w in enumerate(k):
        out += w * padded[i:i + F]
    return out

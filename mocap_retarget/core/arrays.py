"""numpy's values for a few reductions, without the module numpy loads on their first call.

``np.unique``, ``np.percentile``, ``np.median`` and ``np.nanmedian`` import :mod:`numpy.ma` the
first time they run (``np.unique`` asks ``np.ma.is_masked``; ``np.percentile`` calls
``np.unique``; ``np.nanmedian`` works on a masked array): about 0.03 s of a fresh process that a
plain conversion does not need. These functions give the same values, bit for bit, on the inputs
named in each docstring (``tests/test_arrays.py`` checks them against numpy's). And
:func:`along`, a stack of vectors' products with one vector as one BLAS call, and
:func:`horizontal`, the part of vectors across an axis.
"""

from __future__ import annotations

import numpy as np


def unique_ints(x) -> np.ndarray:
    """``np.unique(x)`` of an integer (or bool) array: its distinct values sorted, shape (U,).

    The same values and dtype as ``np.unique`` (sort, then keep each value that differs from the
    one before it).

    Examples
    --------
    >>> from mocap_retarget.core.arrays import unique_ints
    >>> unique_ints(np.array([3, 1, 3, 0, 1]))
    array([0, 1, 3])
    """
    a = np.sort(np.asarray(x).ravel())
    if a.dtype.kind not in "iub":
        raise TypeError(f"unique_ints takes integers, not {a.dtype}")
    keep = np.empty(a.shape, dtype=bool)
    keep[:1] = True
    np.not_equal(a[1:], a[:-1], out=keep[1:])
    return a[keep]


def percentile(a, q: float):
    """``np.percentile(a, q)`` of a real array (flattened) at one percentile ``q`` in [0, 100]
    (a Python number), with numpy's default ``'linear'`` method: the same value, bit for bit.

    As numpy does: the virtual index ``v = (n - 1) * q / 100``, its floor ``i`` and ``i + 1``
    (both the last element when ``v >= n - 1``), the array partitioned at those indices (and the
    first and last), then ``a + (b - a) * g`` for a weight ``g = v - i`` below 0.5, else
    ``b - (b - a) * (1 - g)``; NaN when the array holds one.

    Examples
    --------
    >>> from mocap_retarget.core.arrays import percentile
    >>> float(percentile(np.array([4.0, 1.0, 3.0, 2.0]), 25))
    1.75
    """
    arr = np.array(a).ravel()  # a copy (numpy partitions a flattened copy)
    if arr.dtype.kind not in "biuf":
        raise TypeError(f"percentile takes real numbers, not {arr.dtype}")
    if not 0 <= q <= 100:
        raise ValueError("Percentiles must be in the range [0, 100]")
    n = arr.shape[0]
    t = float(np.true_divide(q, 100))
    v = (n - 1) * t
    lo = float(np.floor(v))
    hi = lo + 1
    if v >= n - 1:
        lo = hi = -1
    lo, hi = int(lo), int(hi)
    arr.partition(unique_ints(np.array([0, -1, lo, hi], dtype=np.intp)), axis=0)
    before, after = arr[lo], arr[hi]
    g = v - lo
    diff = after - before
    out = after - diff * (1 - g) if g >= 0.5 else before + diff * g
    if arr.dtype.kind == "f" and np.isnan(arr[-1]):
        return arr[-1]
    return out


def median0(a) -> np.ndarray:
    """``np.median(a, axis=0)`` of a float array (P, ...) with P >= 1: numpy's own steps (a
    partition at the middle index or two and the last, the mean of the middle slice, NaN where a
    column holds one), shape a.shape[1:].

    Examples
    --------
    >>> from mocap_retarget.core.arrays import median0
    >>> median0(np.array([[1.0, 4.0], [3.0, np.nan], [2.0, 0.0]]))
    array([ 2., nan])
    """
    a = np.asarray(a)
    if a.dtype.kind != "f" or a.ndim == 0 or a.shape[0] == 0:
        raise TypeError("median0 takes a float array with at least one row")
    sz = a.shape[0]
    kth = [sz // 2 - 1, sz // 2] if sz % 2 == 0 else [(sz - 1) // 2]
    part = np.partition(a, kth + [-1], axis=0)
    index = sz // 2
    middle = part[index:index + 1] if sz % 2 == 1 else part[index - 1:index + 1]
    out = np.mean(middle, axis=0)
    nan = np.isnan(part[-1])
    if nan.any():
        if out.ndim == 0:
            return part[-1]
        np.copyto(out, part[-1], where=nan)
    return out


def nanmedian_columns(x: np.ndarray) -> np.ndarray:
    """``np.nanmedian(x, axis=0)`` of a float array (P, ...) with at least one number in every
    column: each column's median over its numbers (the middle one, or the mean of the two middle
    ones), shape x.shape[1:].

    Examples
    --------
    >>> from mocap_retarget.core.arrays import nanmedian_columns
    >>> nanmedian_columns(np.array([[1.0, np.nan], [3.0, 2.0], [np.nan, 5.0], [4.0, np.nan]]))
    array([3. , 3.5])
    """
    x = np.asarray(x)
    s = np.sort(x, axis=0)  # the NaNs last
    n = np.count_nonzero(~np.isnan(x), axis=0)
    if np.any(n == 0):
        raise ValueError("nanmedian_columns needs a number in every column")
    upper = np.take_along_axis(s, (n // 2)[None], axis=0)[0]
    lower = np.take_along_axis(s, ((n - 1) // 2)[None], axis=0)[0]
    return np.where(n % 2 == 1, upper, (lower + upper) / 2.0)


def along(v: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``v @ u`` for a stack of vectors ``v`` (..., 3) and one vector ``u`` (3,): the component of
    each along ``u``, shape (...).

    The product of the whole stack as one (N, 3) matrix: numpy's ``v @ u`` on a stack of more
    than two dimensions makes one BLAS call per (K, 3) sub-matrix (27,519 calls for the toes' steps
    of a 27,520-frame clip, 1.5 ms against 0.06 ms), each row's 3-term product the same.

    >>> import numpy as np
    >>> v = np.arange(12.0).reshape(2, 2, 3)
    >>> along(v, np.array([0.0, 1.0, 0.0])).tolist()
    [[1.0, 4.0], [7.0, 10.0]]
    """
    v = np.asarray(v, dtype=np.float64)
    if v.ndim <= 2:
        return v @ u
    return (v.reshape(-1, v.shape[-1]) @ u).reshape(v.shape[:-1])


def horizontal(v: np.ndarray, up: np.ndarray) -> np.ndarray:
    """The part of vectors ``v`` (..., 3) across the unit axis ``up`` (3,): ``v`` less its
    component along it (:func:`along`), shape (..., 3).

    >>> import numpy as np
    >>> horizontal(np.array([[1.0, 2.0, 3.0]]), np.array([0.0, 1.0, 0.0])).tolist()
    [[1.0, 0.0, 3.0]]
    """
    return v - along(v, up)[..., None] * up

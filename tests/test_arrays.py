"""mocap_retarget.core.arrays gives numpy's values bit for bit (it stands in for np.unique,
np.percentile and np.nanmedian so that a run does not import numpy.ma)."""

from __future__ import annotations

import numpy as np
import pytest

from mocap_retarget.core.arrays import median0, nanmedian_columns, percentile, unique_ints


def _same(a, b) -> bool:
    """Equal bits (so -0.0 != 0.0 and NaN == NaN), same dtype."""
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _samples(rng, k):
    """Float arrays of many kinds: sizes 1..60, heavy ties, signed zeros, infinities, huge and
    tiny magnitudes."""
    for i in range(k):
        n = int(rng.integers(1, 60)) if i % 7 else 1
        kind = i % 6
        if kind == 0:
            x = rng.normal(size=n)
        elif kind == 1:
            x = rng.integers(-3, 4, size=n).astype(float)  # ties
        elif kind == 2:
            x = rng.choice([0.0, -0.0, 1.0, -1.0], size=n)
        elif kind == 3:
            x = rng.normal(size=n) * 10.0 ** rng.integers(-300, 300, size=n)
        elif kind == 4:
            x = rng.choice([np.inf, -np.inf, 1.5, -2.5], size=n)
        else:
            x = np.full(n, rng.normal())
        yield x


def test_unique_ints_is_np_unique():
    rng = np.random.default_rng(0)
    for i in range(500):
        n = int(rng.integers(0, 80))
        dtype = (np.int64, np.int32, np.intp, np.uint8, np.int16)[i % 5]
        x = rng.integers(0, int(rng.integers(1, 100)), size=n).astype(dtype)
        if i % 3 == 0:
            x = np.sort(x)
        assert _same(unique_ints(x), np.unique(x))
        assert _same(unique_ints(x.reshape(1, -1)), np.unique(x.reshape(1, -1)))
    for n, count in ((1, 200), (5, 200), (199, 200), (343, 200), (10_000, 200), (7, 7), (3, 9)):
        x = np.linspace(0, n - 1, min(count, n)).astype(np.int64)
        assert _same(unique_ints(x), np.unique(x))
    assert _same(unique_ints(np.array([True, False, True])), np.unique(np.array([True, False, True])))
    with pytest.raises(TypeError):
        unique_ints(np.array([1.0, 2.0]))


@pytest.mark.parametrize("q", [0, 2, 2.0, 5, 25, 33.3, 49.99, 50, 50.01, 66.6, 75, 97.5, 98, 99.999, 100])
def test_percentile_is_np_percentile(q):
    rng = np.random.default_rng(int(q * 1000))
    for x in _samples(rng, 600):
        with np.errstate(invalid="ignore"):
            want = np.percentile(x, q)
            got = percentile(x, q)
        assert _same(got, want), (x, q)


def test_percentile_random_quantiles_and_shapes():
    rng = np.random.default_rng(1)
    for x in _samples(rng, 2000):
        q = float(rng.uniform(0, 100))
        with np.errstate(invalid="ignore"):
            assert _same(percentile(x, q), np.percentile(x, q)), (x, q)
    for _ in range(200):  # integers, 2-D (flattened), NaN (numpy's NaN), a view not modified
        xi = rng.integers(-50, 50, size=int(rng.integers(1, 40)))
        q = float(rng.uniform(0, 100))
        assert _same(percentile(xi, q), np.percentile(xi, q))
        x2 = rng.normal(size=(int(rng.integers(1, 9)), 3))
        assert _same(percentile(x2, q), np.percentile(x2, q))
        xn = rng.normal(size=12)
        xn[rng.integers(0, 12)] = np.nan
        before = xn.copy()
        assert _same(percentile(xn, q), np.percentile(xn, q))
        assert _same(xn, before)
    with pytest.raises(ValueError):
        percentile(np.ones(3), 100.5)


def test_nanmedian_columns_is_np_nanmedian():
    rng = np.random.default_rng(2)
    for i in range(400):
        p = int(rng.integers(1, 30)) if i % 5 else int(rng.integers(600, 700))  # numpy's two paths
        k = int(rng.integers(1, 12))
        x = rng.normal(size=(p, k)) if i % 3 else rng.integers(-2, 3, size=(p, k)).astype(float)
        x[rng.random((p, k)) < rng.uniform(0, 0.8)] = np.nan
        x[0, np.isnan(x).all(axis=0)] = rng.normal()  # a number in every column
        if i % 4 == 0:
            x[rng.random((p, k)) < 0.1] = np.inf
        assert _same(nanmedian_columns(x), np.nanmedian(x, axis=0)), x
        x3 = x.reshape(p, 1, k)
        assert _same(nanmedian_columns(x3), np.nanmedian(x3, axis=0))


def test_median0_is_np_median():
    rng = np.random.default_rng(3)
    for i in range(600):
        p = int(rng.integers(1, 12)) if i % 2 else 3  # refine's keyframe and its two neighbours
        shape = (p,) + tuple(int(k) for k in rng.integers(1, 6, size=i % 3))
        kind = i % 4
        if kind == 0:
            x = rng.normal(size=shape)
        elif kind == 1:
            x = rng.integers(-2, 3, size=shape).astype(float)
        elif kind == 2:
            x = rng.choice([0.0, -0.0, np.inf, -np.inf, 1.0], size=shape)
        else:
            x = rng.normal(size=shape)
            x[rng.random(shape) < 0.1] = np.nan
        assert _same(median0(x), np.median(x, axis=0)), x


def test_along_is_the_stacks_product_with_the_vector():
    """:func:`along` gives ``v @ u`` on stacks of 1 to 4 dimensions: exactly where ``u`` is an
    axis (the up axes the feet use: every product is exact), to rounding for any other ``u``."""
    from mocap_retarget.core.arrays import along

    rng = np.random.default_rng(11)
    for shape in [(3,), (7, 3), (50, 2, 3), (9, 4, 5, 3)]:
        v = rng.normal(size=shape) * 10.0 ** rng.integers(-3, 4, size=shape)
        for u in (np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, -1.0]), rng.normal(size=3)):
            got, want = along(v, u), v @ u
            assert got.shape == want.shape
            if np.count_nonzero(u) == 1:
                assert np.array_equal(got, want)
            else:
                assert np.allclose(got, want, rtol=1e-14, atol=1e-14 * np.abs(v).max())
    assert along(rng.normal(size=(30, 2, 3))[:, ::-1], np.array([1.0, 0, 0])).shape == (30, 2)  # not contiguous

"""``heap_kept``: the malloc thresholds raised while conversions run, put back as the environment
asked (Dask's nanny) when the last one ends; a recording stand-in for glibc's functions."""

from __future__ import annotations

import threading

import pytest

from mocap_retarget import _heap


class FakeLibc:
    def __init__(self):
        self.calls = []

    def mallopt(self, param, value):
        self.calls.append(("mallopt", param, value))
        return 1

    def malloc_trim(self, pad):
        self.calls.append(("malloc_trim", pad))
        return 1


@pytest.fixture
def libc(monkeypatch):
    fake = FakeLibc()
    monkeypatch.setattr(_heap, "_libc", fake)
    monkeypatch.setattr(_heap, "_running", 0)
    return fake


RAISE = [("mallopt", _heap._M_MMAP_THRESHOLD, _heap.KEPT_MMAP), ("mallopt", _heap._M_TRIM_THRESHOLD, _heap.KEPT_TRIM)]


def test_raised_once_and_kept_without_an_environment(libc, monkeypatch):
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    monkeypatch.delenv("MALLOC_MMAP_THRESHOLD_", raising=False)
    with _heap.heap_kept():
        with _heap.heap_kept():  # nested (or another thread): set once
            pass
    assert libc.calls == RAISE  # nothing put back, no trim: the next conversion reuses the heap
    assert _heap._running == 0


def test_environment_values_back_after_the_last_block(libc, monkeypatch):
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "65536")  # as Dask's nanny sets it
    monkeypatch.delenv("MALLOC_MMAP_THRESHOLD_", raising=False)
    started, release = threading.Event(), threading.Event()

    def task():
        with _heap.heap_kept():
            started.set()
            release.wait(10)

    t = threading.Thread(target=task)
    t.start()
    started.wait(10)
    with _heap.heap_kept():
        pass
    assert libc.calls == RAISE  # the other task still runs: nothing put back yet
    release.set()
    t.join(10)
    assert libc.calls == RAISE + [("mallopt", _heap._M_TRIM_THRESHOLD, 65536),
                                  ("mallopt", _heap._M_MMAP_THRESHOLD, _heap._GLIBC_MMAP), ("malloc_trim", 0)]


def test_an_exception_still_puts_back(libc, monkeypatch):
    monkeypatch.setenv("MALLOC_MMAP_THRESHOLD_", "131072")
    with pytest.raises(RuntimeError):
        with _heap.heap_kept():
            raise RuntimeError("bad file")
    assert libc.calls[-1] == ("malloc_trim", 0) and _heap._running == 0


def test_real_glibc_conversion_inside(tmp_path):
    """On the real C library: a conversion inside the block gives the same file as outside."""
    from conftest import shared
    from mocap_retarget.bvh import format_bvh, read_bvh
    from mocap_retarget.retarget import make_target, retarget

    m = read_bvh(shared("cmu_02_01_walk.bvh"))
    t = make_target(m, {"legs": 1.3})
    plain = format_bvh(retarget(m, t).motion)
    with _heap.heap_kept():
        kept = format_bvh(retarget(m, t).motion)
    assert kept == plain


def test_release_heap(libc):
    assert _heap.release_heap()
    assert libc.calls == [("malloc_trim", 0)]


def test_retarget_runs_inside(libc, monkeypatch):
    """The library's conversion raises the thresholds by itself (and keeps them, no environment)."""
    from conftest import shared
    from mocap_retarget.bvh import read_bvh
    from mocap_retarget.retarget import make_target, retarget

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    monkeypatch.delenv("MALLOC_MMAP_THRESHOLD_", raising=False)
    m = read_bvh(shared("cmu_02_01_walk.bvh"))
    retarget(m, make_target(m, {"legs": 1.3}))
    assert libc.calls == RAISE and _heap._running == 0


def test_no_ctypes_means_nothing_done(monkeypatch):
    """A Python without ctypes (or without a C library to load): conversions run, malloc is left alone."""
    import builtins

    real = builtins.__import__

    def no_ctypes(name, *args, **kwargs):
        if name == "ctypes":
            raise ImportError("No module named '_ctypes'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(_heap, "_libc", None)
    monkeypatch.setattr(_heap, "_running", 0)
    monkeypatch.setattr(builtins, "__import__", no_ctypes)
    with _heap.heap_kept():
        pass
    assert _heap._libc is False and _heap._running == 0
    assert _heap.release_heap() is False


@pytest.mark.parametrize("trim, expected", [("4294967296", (1 << 31) - 1), ("64k", _heap._GLIBC_TRIM), ("-5", 0)])
def test_environment_values_are_clipped_or_defaulted(libc, monkeypatch, trim, expected):
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", trim)
    monkeypatch.delenv("MALLOC_MMAP_THRESHOLD_", raising=False)
    with _heap.heap_kept():
        pass
    assert libc.calls[2:] == [("mallopt", _heap._M_TRIM_THRESHOLD, expected),
                              ("mallopt", _heap._M_MMAP_THRESHOLD, _heap._GLIBC_MMAP), ("malloc_trim", 0)]

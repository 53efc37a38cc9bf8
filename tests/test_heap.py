"""``heap_kept``: the malloc thresholds raised while conversions run, put back as the environment
asked (Dask's nanny) when the last one ends; a recording stand-in for glibc's functions."""

from __future__ import annotations

import threading

import pytest

from mocap_retarget.cli import heap as _heap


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
    monkeypatch.delenv("MALLOC_ARENA_MAX", raising=False)
    monkeypatch.setattr(_heap, "_libc", fake)
    monkeypatch.setattr(_heap, "_running", 0)
    return fake


RAISE = [("mallopt", _heap._M_MMAP_THRESHOLD, _heap.KEPT_MMAP), ("mallopt", _heap._M_TRIM_THRESHOLD, _heap.KEPT_TRIM),
         ("mallopt", _heap._M_ARENA_MAX, 1)]


def test_one_arena_unless_the_environment_says_otherwise(libc, monkeypatch):
    """Threads share the main heap while conversions run (their temporaries reused by the next
    stage), unless MALLOC_ARENA_MAX fixes the arenas."""
    with _heap.heap_kept():
        pass
    assert ("mallopt", _heap._M_ARENA_MAX, 1) in libc.calls
    libc.calls.clear()
    monkeypatch.setenv("MALLOC_ARENA_MAX", "4")
    with _heap.heap_kept():
        pass
    assert all(c[1] != _heap._M_ARENA_MAX for c in libc.calls)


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
    from mocap_retarget.method.pipeline import retarget
    from mocap_retarget.rig.target import make_target

    m = read_bvh(shared("cmu_02_01_walk.bvh"))
    t = make_target(m, {"legs": 1.3})
    plain = format_bvh(retarget(m, t).motion)
    with _heap.heap_kept():
        kept = format_bvh(retarget(m, t).motion)
    assert kept == plain


def test_release_heap(libc):
    assert _heap.release_heap()
    assert libc.calls == [("malloc_trim", 0)]


def test_library_retarget_leaves_malloc_alone(libc, monkeypatch):
    """A library call leaves the caller's process as it found it: retarget() tunes nothing."""
    from conftest import shared

    from mocap_retarget import make_target, read_bvh, retarget

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    monkeypatch.delenv("MALLOC_MMAP_THRESHOLD_", raising=False)
    m = read_bvh(shared("cmu_02_01_walk.bvh"))
    retarget(m, make_target(m, {"legs": 1.3}))
    assert libc.calls == [] and _heap._running == 0


def test_command_line_and_batch_workers_run_inside(libc, monkeypatch, tmp_path):
    """The processes the project owns opt in: ``mocap-retarget retarget`` and each batch file."""
    from conftest import ROOT

    from mocap_retarget.cli import batch
    from mocap_retarget.cli.commands import main

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    monkeypatch.delenv("MALLOC_MMAP_THRESHOLD_", raising=False)
    src = ROOT / "data" / "table1_walk.bvh"
    assert main(["retarget", str(src), "-o", str(tmp_path / "a.bvh"), "--scale", "legs=1.3", "--quiet"]) == 0
    assert libc.calls == RAISE and _heap._running == 0
    libc.calls.clear()
    monkeypatch.setattr(_heap, "_running", 0)
    seen = []
    monkeypatch.setattr(batch, "_convert_one", lambda job: seen.append(list(libc.calls)) or {})
    batch.convert_one(None)
    assert seen == [RAISE]  # the batch task converts with the thresholds raised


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
    assert libc.calls[len(RAISE):] == [("mallopt", _heap._M_TRIM_THRESHOLD, expected),
                              ("mallopt", _heap._M_MMAP_THRESHOLD, _heap._GLIBC_MMAP), ("malloc_trim", 0)]

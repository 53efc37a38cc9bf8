"""Keeping freed memory for the next arrays (glibc's malloc), while conversions run.

A conversion allocates and frees arrays of many megabytes (an (F, J, 3) array of a 100k-frame,
31-joint clip is 74 MB). glibc's malloc serves blocks above its mmap threshold (dynamic, at most
32 MiB) with a fresh ``mmap`` and gives them back with ``munmap`` when freed, so every such array
costs one page fault per 4 KiB page, again and again (on this project's virtual machines that
is ~3x the cost of writing the memory, and it made a 100k-frame clip cost ~20% more per frame
than a 27,520-frame one, whose arrays stay under 32 MiB and are reused). Dask's nanny makes it
worse: it sets ``MALLOC_TRIM_THRESHOLD_`` (64 KiB) for every worker, which turns the dynamic
threshold off, so every array of 128 KiB or more is a fresh mmap.

:func:`heap_kept` raises both thresholds while its block runs (in any thread of the process):
blocks under 1 GiB come from the heap, and freed memory stays there for the next arrays. The
process then keeps the memory of its largest conversion (its peak RSS does not grow). When the
environment fixed the thresholds (``MALLOC_TRIM_THRESHOLD_``, ``MALLOC_MMAP_THRESHOLD_``, as
Dask does), its values are put back when the last running block ends and the free memory is
returned to the OS (``malloc_trim``), which is what the environment asked for. Elsewhere the
raised thresholds stay (glibc's dynamic sizing ends with the first ``mallopt`` anyway).

While it runs, threads that start their first allocation share the main heap (glibc's
``M_ARENA_MAX`` of 1, unless ``MALLOC_ARENA_MAX`` says otherwise) instead of an arena each:
the kernels' worker threads (frame blocks, the solver's chunks, the writer) allocate their
temporaries there, and an arena of their own would keep its largest blocks for itself (with the
thresholds raised nothing is trimmed), where in the one heap the next stage's arrays reuse them
(27,520 frames: peak RSS 233 -> 207 MB). Arenas made before stay as they are.

The command line's conversions run inside it (``retarget``, and every file of ``batch``, in both
runners, reading and writing included): processes the project owns. The library's
:func:`mocap_retarget.retarget` does not: a library call leaves the caller's process (a notebook, a
service, Blender) as it found it. A program may opt in by wrapping its own work the same way
(``with heap_kept(): ...``), and give the kept memory back to the OS with :func:`release_heap`.

Not glibc (macOS, musl, Windows): nothing is done.
"""

from __future__ import annotations

import os
import sys
import threading
from contextlib import contextmanager

__all__ = ["heap_kept", "release_heap"]

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD, _M_ARENA_MAX = -1, -3, -8  # mallopt parameters (malloc.h)
_GLIBC_TRIM, _GLIBC_MMAP = 128 * 1024, 128 * 1024  # glibc's initial values
_INT_MAX = (1 << 31) - 1  # mallopt takes a C int
#: while converting: blocks under 1 GiB from the heap, which is not trimmed below 2 GiB free
KEPT_MMAP, KEPT_TRIM = 1 << 30, _INT_MAX
_lock = threading.Lock()
_running = 0
_libc = None  # the C library with mallopt and malloc_trim, False when not glibc


def _environment() -> tuple[int, int] | None:
    """The (trim, mmap) thresholds the environment fixed, or None when it fixed none. A value
    that cannot be read counts as glibc's initial one (the variable still turned the dynamic
    thresholds off); values are clipped to what ``mallopt`` takes."""
    trim, mmap = os.environ.get("MALLOC_TRIM_THRESHOLD_"), os.environ.get("MALLOC_MMAP_THRESHOLD_")
    if trim is None and mmap is None:
        return None

    def value(text: str | None, default: int) -> int:
        try:
            return min(max(int(text), 0), _INT_MAX) if text is not None else default
        except ValueError:
            return default

    return value(trim, _GLIBC_TRIM), value(mmap, _GLIBC_MMAP)


def _glibc():
    """The C library's ``mallopt`` and ``malloc_trim`` (glibc), or None; loaded once, under the
    lock (a thread arriving meanwhile waits for the answer). Never raises."""
    global _libc
    if _libc is None:
        lib = False
        if sys.platform.startswith("linux"):
            try:
                import ctypes

                c = ctypes.CDLL(None)
                if hasattr(c, "gnu_get_libc_version") and hasattr(c, "mallopt") and hasattr(c, "malloc_trim"):
                    c.mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
                    c.malloc_trim.argtypes = (ctypes.c_size_t,)
                    lib = c
            except Exception:  # no ctypes, no C library: leave malloc alone
                lib = False
        _libc = lib
    return _libc or None


@contextmanager
def heap_kept():
    """While the block runs, big arrays come from the heap and freed memory is kept for reuse.

    Re-entrant and thread-safe (a count of running blocks). See the module docstring.
    """
    global _running
    with _lock:
        lib = _glibc()
        if lib is not None:
            _running += 1
        if lib is not None and _running == 1:
            lib.mallopt(_M_MMAP_THRESHOLD, KEPT_MMAP)
            lib.mallopt(_M_TRIM_THRESHOLD, KEPT_TRIM)
            if os.environ.get("MALLOC_ARENA_MAX") is None:
                lib.mallopt(_M_ARENA_MAX, 1)
    if lib is None:  # not glibc: nothing to do
        yield
        return
    try:
        yield
    finally:
        with _lock:
            _running -= 1
            env = _environment()
            if _running == 0 and env is not None:
                lib.mallopt(_M_TRIM_THRESHOLD, env[0])
                lib.mallopt(_M_MMAP_THRESHOLD, env[1])
                lib.malloc_trim(0)


def release_heap() -> bool:
    """Give the free memory of the heap back to the OS (glibc ``malloc_trim(0)``); False if
    not glibc. The next large arrays then fault their pages in again."""
    with _lock:
        lib = _glibc()
        if lib is None:
            return False
        lib.malloc_trim(0)
    return True

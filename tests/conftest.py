"""Shared fixtures: the real BVH files (tests/data/, else ../shared/bvh; skipped with the reason where absent)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))

from real_files import DATA, NOT_COPIED, absent_reason, real_names, real_path  # noqa: E402, F401 (re-exported)

#: the real files on disk (tests/data/ and the shared folder)
PRESENT_FILES = real_names()
#: every real file: those present, and those kept out of the repository (skipped where absent)
REAL_FILES = sorted(set(PRESENT_FILES) | set(NOT_COPIED))
WALKS = ["cmu_02_01_walk.bvh", "cmu_12_01_walk.bvh", "pymo_av_8walk_xyz.bvh"]

class Cache(dict):
    """Values made on first use by ``make(key)`` (a key whose real file is absent skips the test
    that asks for it, with the reason, and only that test)."""

    def __init__(self, make):
        super().__init__()
        self.make = make

    def __missing__(self, key):
        value = self[key] = self.make(key)
        return value


def shared(name: str) -> Path:
    """Path of a real BVH file (tests/data/, else the shared folder); skips the test when absent."""
    path = real_path(name)
    if path is None:
        pytest.skip(absent_reason(name))
    return path


@pytest.fixture(params=REAL_FILES)
def shared_file(request) -> Path:
    """Each real BVH file in turn (a file kept out of the repository skips where absent)."""
    return shared(request.param)


def bvhio_positions(path, frames=None):
    """The oracle: bvhio's world positions of every joint (``readAsHierarchy`` + ``loadPose``).

    Returns the joint names in bvhio's layout order and positions (len(frames), J, 3); every
    frame of the file when ``frames`` is None.
    """
    import numpy as np

    bvhio = pytest.importorskip("bvhio")
    root = bvhio.readAsHierarchy(str(path))
    layout = root.layout()
    names = [j.Name for j, _, _ in layout]
    if frames is None:
        frames = range(len(layout[0][0].Keyframes))
    out = np.empty((len(frames), len(layout), 3))
    for i, f in enumerate(frames):
        root.loadPose(int(f))
        out[i] = [tuple(j.PositionWorld) for j, _, _ in layout]
    return names, out


_NUMBER = __import__("re").compile(rb"-?\d+\.\d+(?:[eE][-+]?\d+)?")


def differs_beyond_last_digit(a: bytes, b: bytes) -> str | None:
    """Where two generated texts differ by more than one unit of a number's last printed digit
    (None where they do not). Everything but the numbers with a decimal point (names, integers,
    line endings, spacing) must be the same bytes; a number computed through sin, cos or a
    solve may move by an ulp on another CPU or numpy build, and so its printed last digit."""
    pa, pb = _NUMBER.split(a), _NUMBER.split(b)
    if pa != pb:
        k = next((i for i, (x, y) in enumerate(zip(pa, pb)) if x != y), min(len(pa), len(pb)))
        return f"text differs near number {k}: {pa[k][:60] if k < len(pa) else b''!r} / {pb[k][:60] if k < len(pb) else b''!r}"
    for x, y in zip(_NUMBER.findall(a), _NUMBER.findall(b)):
        if x == y:
            continue
        mantissa, _, exp = x.lower().partition(b"e")
        unit = 10.0 ** (-len(mantissa.split(b".")[1]) + (int(exp) if exp else 0))
        if abs(float(x) - float(y)) > 1.0001 * unit:
            return f"{x!r} / {y!r}: more than one unit of the last digit apart"
    return None

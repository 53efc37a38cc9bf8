"""Shared fixtures: the real BVH files of ../shared/bvh (skipped with a reason where absent)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))

SHARED_BVH = Path(os.environ.get("MOCAP_SHARED_BVH") or ROOT.parent / "shared" / "bvh")
SHARED_FILES = sorted(p.name for p in SHARED_BVH.glob("*.bvh")) if SHARED_BVH.is_dir() else []
WALKS = ["cmu_02_01_walk.bvh", "cmu_12_01_walk.bvh", "pymo_av_8walk_xyz.bvh"]


def shared(name: str) -> Path:
    """Path of a shared BVH file; skips the test when ../shared/bvh does not have it."""
    path = SHARED_BVH / name
    if not path.is_file():
        pytest.skip(f"shared BVH file {path} is absent (set MOCAP_SHARED_BVH to the folder of the real files)")
    return path


@pytest.fixture(params=SHARED_FILES or ["<none>"])
def shared_file(request) -> Path:
    if request.param == "<none>":
        pytest.skip(f"no shared BVH files in {SHARED_BVH} (set MOCAP_SHARED_BVH)")
    return SHARED_BVH / request.param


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

"""Check the Blender harness (tests/blender_support.py + tests/blender/blender_dump.py).

Blender's bone heads are compared with an independent oracle, bvhio's forward kinematics
(``readAsHierarchy`` + ``loadPose`` + ``PositionWorld``), on the real BVH files, and the
importer's frame mapping and its handling of position channels are pinned down on tiny
synthetic files.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

if str(Path(__file__).resolve().parent) not in sys.path:  # e.g. --import-mode=importlib
    sys.path.insert(0, str(Path(__file__).resolve().parent))
from blender_support import (  # noqa: E402
    BlenderError,
    blender,
    blender_dump,
    blender_positions,
    requires_blender,
)
from conftest import bvhio_positions, shared  # noqa: E402

bvhio = pytest.importorskip("bvhio")

pytestmark = [blender, requires_blender]

MAX_FRAMES = 100  # bvhio reads every keyframe: keep long clips short
REL_TOL = 1e-4  # max |blender - bvhio| <= REL_TOL * skeleton height

REAL_CASES = [
    # required
    "cmu_02_01_walk.bvh",  # CRLF, zero offsets
    "bvhio_biovision_example.bvh",  # blank lines in the hierarchy, tabs
    "bandai_bow_old_001.bvh",  # 6 channels on every joint
    "pybvh_test3_60j_mixed_orders.bvh",  # rotation order differs per joint
    # the rest of the shared set (about 1 s each)
    "cmu_12_01_walk.bvh",  # mixed line endings, `.0083333`
    "cmu_01_01_jumps_long.bvh",  # 2752 frames (truncated here)
    "pymo_av_8walk_xyz.bvh",  # XYZ, non-zero root offset
    "xsens_style_test2_yxz.bvh",  # YXZ, no final newline
    "bvhtoolbox_walk01_exp3.bvh",  # e-007 exponents, tab after Frames:
    "SYNTHETIC_pybvh_rotation_first_root.bvh",  # rotations listed before positions
]


# --------------------------------------------------------------------------- helpers
def truncated_copy(src: Path, dst_dir: Path, n: int) -> Path:
    """``src`` with only its first ``n`` frame lines (``Frames:`` rewritten); bytes otherwise kept."""
    lines = src.read_bytes().splitlines(keepends=True)
    k = next(i for i, ln in enumerate(lines) if re.match(rb"\s*frames:", ln, re.IGNORECASE))
    t = next(i for i in range(k + 1, len(lines)) if lines[i].strip())  # Frame Time:
    data = [i for i in range(t + 1, len(lines)) if lines[i].strip()]
    if len(data) <= n:
        return src
    head = lines[:k] + [re.sub(rb"(?i)(frames:\s*)\d+", rb"\g<1>%d" % n, lines[k])] + lines[k + 1:t + 1]
    dst = dst_dir / src.name
    dst.write_bytes(b"".join(head + lines[t + 1:data[n - 1] + 1]))
    return dst




def rest_height(path: Path) -> float:
    """Largest extent of the rest pose (joint heads from summed OFFSETs), from the file alone."""
    root = bvhio.readAsBvh(str(path), loadKeyFrames=False).Root
    pts = []

    def walk(j, base):
        p = base + np.array(tuple(j.Offset), dtype=float)
        pts.append(p)
        for c in j.Children:
            walk(c, p)

    walk(root, np.zeros(3))
    return float(np.ptp(np.array(pts), axis=0).max())


def frame_lines(path: Path) -> int:
    lines = path.read_bytes().splitlines()
    k = next(i for i, ln in enumerate(lines) if re.match(rb"\s*frames:", ln, re.IGNORECASE))
    return sum(1 for ln in lines[k + 2:] if ln.strip())


@pytest.fixture(scope="module")
def shared_case(tmp_path_factory):
    """Run Blender once per real file (cached for the module)."""
    cache: dict[str, tuple[Path, dict]] = {}

    def get(name: str):
        if name not in cache:
            path = truncated_copy(shared(name), tmp_path_factory.mktemp("bvh"), MAX_FRAMES)
            cache[name] = (path, blender_dump(path))
        return cache[name]

    return get


# --------------------------------------------------------------------------- shared files
@pytest.mark.parametrize("name", REAL_CASES)
def test_blender_heads_match_bvhio(name, shared_case):
    path, dump = shared_case(name)
    b_names = [str(n) for n in dump["names"]]
    b_heads = dump["heads"]
    o_names, o_heads = bvhio_positions(path)

    # End Sites are not bones; every joint is one, listed in file order.
    assert b_names == o_names
    F = frame_lines(path)
    assert int(dump["frame_count"]) == F == o_heads.shape[0]
    assert b_heads.shape == (F, len(o_names), 3) and b_heads.dtype == np.float64

    height = rest_height(path)
    idx = [o_names.index(n) for n in b_names]  # match by name
    err = np.abs(b_heads - o_heads[:, idx]).max()
    assert err <= REL_TOL * height, f"{name}: max |blender - bvhio| = {err:.3g}, height {height:.4g}"


@pytest.mark.parametrize("name", REAL_CASES[:4])
def test_blender_frame_mapping(name, shared_case):
    """BVH frame 0 is Blender frame 1; the scene's extra frame is at the end and repeats the last."""
    path, dump = shared_case(name)
    F = int(dump["frame_count"])
    assert int(dump["blender_frame_start"]) == 1
    assert int(dump["declared_frame_count"]) == F
    assert int(dump["scene_frame_start"]) == 1
    assert int(dump["scene_frame_end"]) == 1 + F  # F + 1 scene frames
    np.testing.assert_array_equal(dump["heads_after"], dump["heads"][-1])
    np.testing.assert_array_equal(dump["heads_before"], dump["heads"][0])


def test_blender_positions_api(shared_case):
    path, dump = shared_case("bvhio_biovision_example.bvh")
    names, heads = blender_positions(path)
    assert names == [str(n) for n in dump["names"]]
    np.testing.assert_array_equal(heads, dump["heads"])


def test_other_axis_choice_maps_back(shared_case):
    """With Blender's identity axes (forward Y, up Z) the heads are the same (file axes)."""
    path, dump = shared_case("pybvh_test3_60j_mixed_orders.bvh")
    other = blender_dump(path, axis_forward="Y", axis_up="Z")
    np.testing.assert_array_equal(other["axis_matrix"], np.eye(3))
    assert not np.array_equal(dump["axis_matrix"], np.eye(3))
    assert np.abs(other["heads"] - dump["heads"]).max() <= REL_TOL * rest_height(path)


# --------------------------------------------------------------------------- synthetic files
def _bvh(spine_offset: str, spine_channels: str, lines: list[str], declared: int | None = None) -> str:
    return (
        "HIERARCHY\nROOT Hips\n{\n  OFFSET 1 2 3\n"
        "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        f"  JOINT Spine\n  {{\n    OFFSET {spine_offset}\n    CHANNELS {spine_channels}\n"
        "    JOINT Head\n    {\n      OFFSET 0 5 1\n      CHANNELS 3 Zrotation Xrotation Yrotation\n"
        "      End Site\n      {\n        OFFSET 0 3 0\n      }\n    }\n  }\n}\n"
        f"MOTION\nFrames: {len(lines) if declared is None else declared}\nFrame Time: 0.04\n"
        + "".join(ln + "\n" for ln in lines)
    )


def _rot_zxy(z, x, y):
    z, x, y = np.radians([z, x, y])
    rz = np.array([[np.cos(z), -np.sin(z), 0], [np.sin(z), np.cos(z), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, np.cos(x), -np.sin(x)], [0, np.sin(x), np.cos(x)]])
    ry = np.array([[np.cos(y), 0, np.sin(y)], [0, 1, 0], [-np.sin(y), 0, np.cos(y)]])
    return rz @ rx @ ry  # intrinsic, in the order the CHANNELS line lists them


def test_nonroot_position_channels_replace_offset(tmp_path):
    """Full position channels on a child joint replace its OFFSET, in Blender as in bvhio."""
    p = tmp_path / "full6.bvh"
    p.write_text(_bvh("2 10 4", "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
                      ["5 6 7 10 20 30 2 11 3 5 -15 25 1 2 3", "0 0 0 0 0 0 0 10 0 0 0 0 0 0 0"]))
    names, heads = blender_positions(p)
    o_names, o_heads = bvhio_positions(p)
    assert names == o_names == ["Hips", "Spine", "Head"]
    np.testing.assert_allclose(heads, o_heads, atol=1e-5)
    expected_spine = np.array([5, 6, 7]) + _rot_zxy(10, 20, 30) @ np.array([2, 11, 3])
    np.testing.assert_allclose(heads[0, 1], expected_spine, atol=1e-5)
    np.testing.assert_allclose(heads[1, 1], [0, 10, 0], atol=1e-5)  # not the OFFSET (2, 10, 4)


def test_partial_position_channels_zero_the_missing_components(tmp_path):
    """Blender takes a missing position component as 0 (bvhio keeps the OFFSET component)."""
    p = tmp_path / "partial.bvh"
    p.write_text(_bvh("2 10 4", "4 Yposition Zrotation Xrotation Yrotation", ["5 6 7 10 20 30 12 5 -15 25 1 2 3"]))
    _names, heads = blender_positions(p)
    r = _rot_zxy(10, 20, 30)
    np.testing.assert_allclose(heads[0, 1], np.array([5, 6, 7]) + r @ np.array([0, 12, 0]), atol=1e-5)
    _o_names, o_heads = bvhio_positions(p)
    np.testing.assert_allclose(o_heads[0, 1], np.array([5, 6, 7]) + r @ np.array([2, 12, 4]), atol=1e-4)


def test_importer_keys_the_frame_lines_it_finds(tmp_path):
    p = tmp_path / "short.bvh"
    p.write_text(_bvh("0 10 0", "3 Zrotation Xrotation Yrotation", ["5 6 7 10 20 30 40 1 2 3 4 5"], declared=5))
    d = blender_dump(p)
    assert int(d["frame_count"]) == 1 and int(d["declared_frame_count"]) == 5
    assert d["heads"].shape == (1, 3, 3)


@pytest.mark.parametrize(
    "channels, lines, error",
    [
        ("1 Zrotation", ["5 6 7 10 20 30 40 1 2 3"], "KeyError"),  # partial rotation channels
        ("3 Zrotation Xrotation Yrotation", [], "IndexError"),  # 0 frames
    ],
)
def test_importer_failures_are_reported(tmp_path, channels, lines, error):
    """Blender 3.4 cannot import these; the helper raises BlenderError with the traceback."""
    p = tmp_path / "bad.bvh"
    p.write_text(_bvh("0 10 0", channels, lines))
    with pytest.raises(BlenderError, match=error):
        blender_positions(p)

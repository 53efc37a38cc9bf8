"""Reading and writing BVH: every shared file, round trips, FK against bvhio."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import bvhio_positions, shared

from mocap_retarget.bvh import format_bvh, parse_bvh, read_bvh, write_bvh
from mocap_retarget.errors import BVHError

bvhio = pytest.importorskip("bvhio")


def test_fk_matches_bvhio(shared_file):
    motion = read_bvh(shared_file)
    if motion.n_frames == 0:
        pytest.skip("no frames")
    F = motion.n_frames
    frames = np.unique(np.linspace(0, F - 1, min(F, 12)).astype(int))
    names, expected = bvhio_positions(shared_file, frames)
    pos = motion.positions()[frames][:, [motion.skeleton.index(n) for n in names]]
    scale = np.abs(expected).max()
    rel = np.abs(pos - expected).max() / scale
    assert rel <= 1e-5, f"{shared_file.name}: FK differs from bvhio by {rel:.2e} of the coordinate range"


def test_round_trip(shared_file, tmp_path):
    motion = read_bvh(shared_file)
    out = tmp_path / "rt.bvh"
    write_bvh(motion, out)
    again = read_bvh(out)
    sk, sk2 = motion.skeleton, again.skeleton
    assert sk2.names == sk.names
    assert np.array_equal(sk2.parents, sk.parents)
    assert sk2.channels == sk.channels
    np.testing.assert_array_equal(sk2.offsets, sk.offsets)  # offsets are written exactly
    assert sk2.end_sites.keys() == sk.end_sites.keys()
    for j in sk.end_sites:
        np.testing.assert_array_equal(sk2.end_sites[j], sk.end_sites[j])
    assert again.frame_time == motion.frame_time
    assert again.values.shape == motion.values.shape
    np.testing.assert_allclose(again.values, motion.values, rtol=0, atol=5e-7 + 1e-12)
    # a second round trip is exact: the file holds what it printed
    write_bvh(again, tmp_path / "rt2.bvh")
    assert (tmp_path / "rt2.bvh").read_bytes() == out.read_bytes()


def test_layout_of_bandai():
    bandai = read_bvh(shared("bandai_bow_old_001.bvh"))
    assert all(len(c) == 6 for c in bandai.skeleton.channels)
    moving = bandai.moving_links()
    assert moving[bandai.skeleton.index("Hips")] and moving.sum() == 2  # the root and Hips


def test_layouts_of_real_files():
    rot_first = read_bvh(shared("SYNTHETIC_pybvh_rotation_first_root.bvh"))
    assert rot_first.skeleton.channels[0][:3] == ("Zrotation", "Xrotation", "Yrotation")
    mixed = read_bvh(shared("pybvh_test3_60j_mixed_orders.bvh"))
    orders = {mixed.skeleton.rotation_order(j) for j in range(mixed.skeleton.n_joints)}
    assert {"XYZ", "YXZ", "ZYX", "YZX"} <= orders
    cmu12 = read_bvh(shared("cmu_12_01_walk.bvh"))
    assert cmu12.frame_time == pytest.approx(0.0083333)


SMALL = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0 1 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 1 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: .0083333
0 1 0 0 0 0 0 0 90
1 1 0 90 0 0 0 0 0
"""


def test_small_file_fk():
    m = parse_bvh(SMALL)
    pos = m.positions()
    np.testing.assert_allclose(pos[0], [[0, 1, 0], [0, 2, 0]], atol=1e-12)
    # frame 1: root turned 90 deg about Z: the spine points along -X
    np.testing.assert_allclose(pos[1], [[1, 1, 0], [0, 1, 0]], atol=1e-12)
    ends = m.end_site_positions()
    np.testing.assert_allclose(ends[1][1], [-1, 1, 0], atol=1e-12)


@pytest.mark.parametrize("text", [
    SMALL.replace("\n", "\r\n"), SMALL.replace("\n", "\r"), "\ufeff" + SMALL, SMALL.rstrip("\n"),
    SMALL.replace("0 1 0 0 0 0 0 0 90", "0e-007 1.0E0 -0 0 0 0 0 0 90"),
    SMALL.replace("Frames: 2", "Frames:\t2").replace("\t", "  "),
    SMALL.replace("CHANNELS 3 Zrotation", "CHANNELS 3 ZROTATION"),
])
def test_accepted_variants(text):
    m = parse_bvh(text)
    np.testing.assert_allclose(m.positions(), parse_bvh(SMALL).positions(), atol=1e-12)


def test_zero_frames_and_written_back(tmp_path):
    text = SMALL.split("MOTION")[0] + "MOTION\nFrames: 0\nFrame Time: 0.04\n"
    m = parse_bvh(text)
    assert m.n_frames == 0 and m.positions().shape == (0, 2, 3)
    write_bvh(m, tmp_path / "z.bvh")
    assert read_bvh(tmp_path / "z.bvh").n_frames == 0


@pytest.mark.parametrize("mutation, line", [
    (lambda t: t.replace("Frames: 2", "Frames: 3"), None),
    (lambda t: t.replace("0 1 0 0 0 0 0 0 90", "0 1 0 0 0 0 0 90"), 19),
    (lambda t: t.replace("0 1 0 0 0 0 0 0 90", "0 1 0 0 x 0 0 0 90"), 19),
    (lambda t: t.replace("0 1 0 0 0 0 0 0 90", "0 1 0 0 nan 0 0 0 90"), 19),
    (lambda t: t.replace("Zrotation Xrotation Yrotation\n\t\tEnd", "Zrotation Xrotation Qrotation\n\t\tEnd"), 9),
    (lambda t: t.replace("JOINT Spine", "JOINT"), 6),
])
def test_errors_name_line(mutation, line):
    with pytest.raises(BVHError) as info:
        parse_bvh(mutation(SMALL), "bad.bvh")
    msg = str(info.value)
    assert msg.startswith("bad.bvh:") and "\n" not in msg
    if line is not None:
        assert info.value.line == line, msg


def test_writer_refuses_nan(tmp_path):
    m = parse_bvh(SMALL)
    m.values[0, 0] = np.nan
    with pytest.raises(ValueError):
        format_bvh(m)

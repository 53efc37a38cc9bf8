"""Reading what exists (issue #4): the layouts of tests/fixtures/ that no shared file has.

Each fixture reads, ``mocap-retarget info --json`` prints its structure, and ``retarget`` works
on it (through the API for every fixture and mode, through the command line for a few).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, TESTS, differs_beyond_last_digit

from mocap_retarget.bvh import format_bvh, parse_bvh, read_bvh
from mocap_retarget.cli.jobs import run_retarget

FIXTURES = TESTS / "fixtures"
sys.path.insert(0, str(FIXTURES))
import make_fixtures  # noqa: E402

NAMES = sorted(make_fixtures.fixtures())


def _cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, "-m", "mocap_retarget", *args], capture_output=True, text=True,
                          timeout=60, env=env, cwd=ROOT)


def test_fixtures_are_up_to_date():
    """tests/fixtures/*.bvh are what make_fixtures.py writes, byte for byte but for a number's last
    printed digit (which another CPU may move by one)."""
    for name, data in make_fixtures.fixtures().items():
        where = differs_beyond_last_digit((FIXTURES / name).read_bytes(), data)
        assert where is None, f"{name} is stale ({where}): run python tests/fixtures/make_fixtures.py"


def test_info_json_of_every_fixture():
    """``info --json`` prints the parsed structure of every fixture (one process per file)."""
    for name in NAMES:
        proc = _cli("info", str(FIXTURES / name), "--json")
        assert proc.returncode == 0, f"{name}: {proc.stderr}"
        assert proc.stderr == ""
        info = json.loads(proc.stdout)
        motion = read_bvh(FIXTURES / name)
        assert info["joints"] == motion.skeleton.n_joints and info["names"] == motion.skeleton.names
        assert info["channels"] == motion.skeleton.n_channels and info["frames"] == motion.n_frames
        assert [j["channels"] for j in info["joint_list"]] == [list(c) for c in motion.skeleton.channels]
        assert info["frame_time"] == pytest.approx(motion.frame_time)


def test_six_channels_with_the_motion_on_a_child():
    m = read_bvh(FIXTURES / "six_channels_child_moves.bvh")
    assert all(len(c) == 6 for c in m.skeleton.channels)
    assert list(np.flatnonzero(m.moving_links())) == [0, 1]  # the static root and Hips, which moves
    np.testing.assert_allclose(m.positions()[:, 0], 0.0)
    np.testing.assert_allclose(m.realised_offsets()[2], m.skeleton.offsets[2])  # constant channels
    # the world motion is that of the same humanoid with the translation on its root
    plain = read_bvh(FIXTURES / "colon_names.bvh")
    np.testing.assert_allclose(m.positions()[:, 1:], plain.positions(), atol=2e-5)


def test_root_without_position_channels():
    m = read_bvh(FIXTURES / "root_no_position.bvh")
    assert m.skeleton.channels[0] == ("Zrotation", "Xrotation", "Yrotation")
    np.testing.assert_allclose(m.positions()[:, 0], 0.0)  # the root stays at its OFFSET


def test_zero_and_one_frames():
    z, o = read_bvh(FIXTURES / "zero_frames.bvh"), read_bvh(FIXTURES / "one_frame.bvh")
    assert z.n_frames == 0 and z.values.shape == (0, 69) and z.positions().shape == (0, 22, 3)
    assert o.n_frames == 1
    assert parse_bvh(format_bvh(z)).n_frames == 0


_NO_CHANNELS = ("HIERARCHY\nROOT A\n{\n\tOFFSET 0 0 0\n\tCHANNELS 0\n\tEnd Site\n\t{\n\t\tOFFSET 0 1 0\n\t}\n}\n"
                "MOTION\nFrames: {n}\nFrame Time: 0.033\n")  # as the writer lays it out


@pytest.mark.parametrize("n_frames", [0, 3])
def test_a_skeleton_without_channels(n_frames, tmp_path):
    """No channels at all: frames are empty lines; the clip reads, writes back the same and
    converts (it used to end in an internal error)."""
    text = _NO_CHANNELS.replace("{n}", str(n_frames)) + "\n" * n_frames
    m = parse_bvh(text, check_with_bvhio=False)
    assert m.values.shape == (n_frames, 0)
    assert format_bvh(m) == text
    src = tmp_path / "a.bvh"
    src.write_text(text)
    r = _cli("retarget", str(src), "-o", str(tmp_path / "b.bvh"), "--quiet")
    assert r.returncode == 0, r.stderr
    assert read_bvh(tmp_path / "b.bvh").values.shape == (n_frames, 0)
    src.write_text(text + "1 2\n")
    r = _cli("info", str(src))
    assert r.returncode == 1
    assert r.stderr.strip() == (f"mocap-retarget: error: {src}:{14 + n_frames}: frame has 2 values, expected 0 "
                                f"(the skeleton has no channels) (frame 0)")


def test_names_with_colons():
    m = read_bvh(FIXTURES / "colon_names.bvh")
    assert all(n.startswith("mixamorig:") for n in m.skeleton.names)
    assert m.skeleton.index("mixamorig:LeftForeArm") > 0
    again = parse_bvh(format_bvh(m))
    assert again.skeleton.names == m.skeleton.names


def test_z_up_rest_pose():
    """The Z-up fixture is the Y-up humanoid turned +90 degrees about x: FK agrees, up is found."""
    zup, yup = read_bvh(FIXTURES / "z_up.bvh"), read_bvh(FIXTURES / "colon_names.bvh")
    p = yup.positions()
    np.testing.assert_allclose(zup.positions(), np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1), atol=2e-4)
    from mocap_retarget.rig.analysis import analyse

    parts = analyse(zup).parts
    np.testing.assert_array_equal(parts.up, [0, 0, 1])
    assert parts.groups["legs"] and parts.groups["arms"] and parts.groups["spine"]
    assert [zup.skeleton.names[j] for j in parts.groups["legs"]] == \
        [n.split(":")[1] for n in (yup.skeleton.names[j] for j in analyse(yup).parts.groups["legs"])]


def test_many_joints():
    m = read_bvh(FIXTURES / "many_joints.bvh")
    assert m.skeleton.n_joints >= 100
    from mocap_retarget.rig.analysis import analyse

    parts = analyse(m).parts
    assert len(parts.groups["arms"]) > 20 and len(parts.groups["legs"]) > 20


@pytest.mark.parametrize("name", ["cr_only.bvh", "utf8_bom.bvh", "tabs_blank_lines.bvh"])
def test_text_variants(name):
    """CR-only line ends, a UTF-8 BOM, tabs, blank lines, mixed CRLF/LF, no final newline,
    ``e-007``, ``-0``, ``.0333333``, lower-case channel names: all read as the plain file."""
    raw = (FIXTURES / name).read_bytes()
    m = read_bvh(FIXTURES / name)
    plain = parse_bvh(make_fixtures.build(make_fixtures.humanoid(), n_frames=8))
    assert m.skeleton.names == plain.skeleton.names and m.skeleton.channels == plain.skeleton.channels
    np.testing.assert_allclose(m.positions(), plain.positions(), atol=1e-5)
    if name == "cr_only.bvh":
        assert b"\n" not in raw
    if name == "utf8_bom.bvh":
        assert raw.startswith(b"\xef\xbb\xbf")


def test_single_joint():
    m = read_bvh(FIXTURES / "single_joint.bvh")
    assert m.skeleton.n_joints == 1 and 0 in m.skeleton.end_sites


@pytest.mark.parametrize("mode", ["rotations", "positions"])
@pytest.mark.parametrize("name", NAMES)
def test_retarget_every_fixture(name, mode, tmp_path):
    """The API run of the command line on every fixture: finite output, FK of the written file
    has the right shape, and the report has no NaN."""
    motion = read_bvh(FIXTURES / name)
    from mocap_retarget.rig.analysis import analyse

    legs = motion.skeleton.n_joints > 1 and analyse(motion).parts.groups["legs"]
    groups = {"legs": 1.3} if legs else ({"all": 1.1} if motion.skeleton.n_joints > 1 else {})
    out = tmp_path / "out.bvh"
    report = run_retarget(str(FIXTURES / name), str(out), scales=groups, mode=mode, report_path=str(tmp_path / "r.json"))
    written = read_bvh(out)
    assert written.n_frames == motion.n_frames and written.skeleton.names == motion.skeleton.names
    assert np.isfinite(written.values).all() and np.isfinite(written.positions()).all()
    json.loads((tmp_path / "r.json").read_text())  # strict JSON (no NaN)
    if motion.n_frames == 0 or motion.skeleton.n_joints == 1:
        assert report["warnings"], "a result that is not meaningful carries a warning"


@pytest.mark.parametrize("name, args", [
    ("six_channels_child_moves.bvh", ["--scale", "arms=0.85"]),
    ("z_up.bvh", ["--scale", "spine=1.4", "--mode", "positions"]),
    ("colon_names.bvh", ["--scale-bone", "mixamorig:LeftForeArm=1.5"]),
])
def test_retarget_cli(name, args, tmp_path):
    out = tmp_path / "out.bvh"
    proc = _cli("retarget", str(FIXTURES / name), "-o", str(out), "--report", str(tmp_path / "r.json"),
                "--plot", str(tmp_path / "p.png"), *args)
    assert proc.returncode == 0, proc.stderr
    assert out.is_file() and (tmp_path / "p.png").stat().st_size > 0
    report = json.loads((tmp_path / "r.json").read_text())
    for w in report["warnings"]:
        assert f"warning: {w}" in proc.stderr

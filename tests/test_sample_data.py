"""The sample data in data/: regenerated identically, Table I bone lengths, planted feet."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import differs_beyond_last_digit

from mocap_retarget.bvh import read_bvh
from mocap_retarget.rig.analysis import analyse

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "make_sample_data.py"
DATA = REPO / "data"
FILES = ("table1_walk.bvh", "table1_tall_target.bvh")

# Table I of Mucherino et al. (2017): joint -> (parent, distance to the parent)
TABLE_I = {
    "Chest": ("Hips", 0.160), "Chest2": ("Chest", 0.179), "Chest3": ("Chest2", 0.069),
    "Neck": ("Chest3", 0.069), "Head": ("Neck", 0.106),
    "RightCollar": ("Chest3", 0.072), "RightShoulder": ("RightCollar", 0.158),
    "RightElbow": ("RightShoulder", 0.273), "RightWrist": ("RightElbow", 0.258),
    "LeftCollar": ("Chest3", 0.072), "LeftShoulder": ("LeftCollar", 0.158),
    "LeftElbow": ("LeftShoulder", 0.273), "LeftWrist": ("LeftElbow", 0.258),
    "RightHip": ("Hips", 0.108), "RightKnee": ("RightHip", 0.435),
    "RightAnkle": ("RightKnee", 0.453), "RightToe": ("RightAnkle", 0.125),
    "LeftHip": ("Hips", 0.108), "LeftKnee": ("LeftHip", 0.435),
    "LeftAnkle": ("LeftKnee", 0.453), "LeftToe": ("LeftAnkle", 0.125),
}


@pytest.fixture(scope="module")
def generated(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sample_data")
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    subprocess.run([sys.executable, str(SCRIPT), "--out", str(out)], check=True, env=env,
                   capture_output=True, text=True)
    return out


@pytest.fixture(scope="module")
def walk():
    return read_bvh(DATA / "table1_walk.bvh")


@pytest.mark.parametrize("name", FILES)
def test_committed_files_are_what_the_script_writes(generated, name):
    assert (DATA / name).is_file(), f"data/{name} missing: run scripts/make_sample_data.py"
    # byte for byte but for a number's last printed digit, which another CPU may move by one
    assert differs_beyond_last_digit((generated / name).read_bytes(), (DATA / name).read_bytes()) is None


@pytest.mark.parametrize("name", FILES)
def test_files_reread_with_lf_and_bvhio(name):
    raw = (DATA / name).read_bytes()
    assert b"\r" not in raw
    motion = read_bvh(DATA / name)  # also parses the hierarchy with bvhio
    import bvhio

    hierarchy = bvhio.readAsHierarchy(str(DATA / name))
    assert len(hierarchy.layout()) == 22
    assert motion.skeleton.n_joints == 22
    assert motion.skeleton.channels[0] == ("Xposition", "Yposition", "Zposition",
                                           "Zrotation", "Xrotation", "Yrotation")
    assert all(c == ("Zrotation", "Xrotation", "Yrotation") for c in motion.skeleton.channels[1:])


def test_table1_bone_lengths_exact(walk):
    sk = walk.skeleton
    assert sorted(sk.names) == sorted(["Hips", *TABLE_I])
    lengths = sk.bone_lengths()
    for name, (parent, length) in TABLE_I.items():
        j = sk.index(name)
        assert sk.names[sk.parents[j]] == parent
        assert abs(lengths[j] - length) < 1e-9, name
    ends = {sk.names[j] for j in sk.end_sites}
    assert ends == {"Head", "RightWrist", "LeftWrist", "RightToe", "LeftToe"}


def test_clip_shape(walk):
    assert walk.n_frames == 360
    assert walk.frame_time == pytest.approx(1 / 60, abs=1e-12)


def test_tall_target():
    tall = read_bvh(DATA / "table1_tall_target.bvh")
    sk = tall.skeleton
    assert tall.n_frames == 1
    lengths = sk.bone_lengths()
    factor = {"Chest": 1.1, "Chest2": 1.1, "Chest3": 1.1, "RightKnee": 1.2, "RightAnkle": 1.2,
              "RightToe": 1.2, "LeftKnee": 1.2, "LeftAnkle": 1.2, "LeftToe": 1.2,
              "RightElbow": 0.95, "RightWrist": 0.95, "LeftElbow": 0.95, "LeftWrist": 0.95}
    for name, (_, length) in TABLE_I.items():
        assert lengths[sk.index(name)] == pytest.approx(length * factor.get(name, 1.0), abs=1e-9)
    feet = tall.positions()[0][[sk.index(n) for n in ("RightAnkle", "RightToe", "LeftAnkle", "LeftToe")], 1]
    assert np.abs(feet).max() < 1e-9  # rest pose standing on the floor


def test_groups_found(walk):
    info = analyse(walk)
    names = {g: [walk.skeleton.names[j] for j in js] for g, js in info.parts.groups.items()}
    assert names["spine"] == ["Chest", "Chest2", "Chest3"]
    assert names["legs"] == ["RightKnee", "RightAnkle", "RightToe", "LeftKnee", "LeftAnkle", "LeftToe"]
    assert names["arms"] == ["RightElbow", "RightWrist", "LeftElbow", "LeftWrist"]


def _foot_points(motion):
    sk = motion.skeleton
    pos = motion.positions()
    ends = motion.end_site_positions()
    out = {}
    for s in ("Right", "Left"):
        out[s] = {"ankle": pos[:, sk.index(f"{s}Ankle")], "toe": pos[:, sk.index(f"{s}Toe")],
                  "toe_end": ends[sk.index(f"{s}Toe")]}
    return out


def test_feet_planted_and_on_the_floor(walk):
    sk = walk.skeleton
    leg = sum(sk.bone_lengths()[sk.index(n)] for n in ("RightKnee", "RightAnkle", "RightToe"))
    feet = _foot_points(walk)
    lowest = np.min([p[:, 1] for f in feet.values() for p in f.values()], axis=0)
    assert lowest.min() >= -1e-6  # never below the floor
    assert lowest.max() <= 1e-5  # and something always touches it
    n_stance = 0
    for s, f in feet.items():
        on = np.minimum(f["ankle"][:, 1], f["toe"][:, 1]) < 1e-3  # stance: foot on the floor
        frames = np.flatnonzero(on[:-1] & on[1:])
        n_stance += len(frames)
        toe = f["toe"][:, [0, 2]]
        speed = np.linalg.norm(toe[frames + 1] - toe[frames], axis=-1) / leg
        assert speed.max() < 0.002, (s, int(frames[np.argmax(speed)]), float(speed.max()))
        for point in ("ankle", "toe"):  # a point resting on the floor does not slide at all
            p = f[point]
            rest = frames[(p[frames, 1] < 1e-5) & (p[frames + 1, 1] < 1e-5)]
            slide = np.linalg.norm(p[rest + 1][:, [0, 2]] - p[rest][:, [0, 2]], axis=-1) / leg
            assert slide.max() < 1e-4, (s, point, float(slide.max()))
        # each foot alternates between stance and swing several times
        assert 4 <= np.count_nonzero(np.diff(on.astype(int)) == 1) <= 7
    assert 0.45 < n_stance / (2 * walk.n_frames) < 0.75


def test_it_walks_forward(walk):
    root = walk.values[:, :3]
    speed = (root[-1, 2] - root[0, 2]) / (walk.n_frames * walk.frame_time)
    assert 0.8 < speed < 1.5  # m/s along +Z
    assert np.abs(root[:, 0]).max() < 0.05
    assert 0.8 < root[:, 1].min() and root[:, 1].max() < 0.9


def test_script_module_loads_without_side_effects():
    spec = importlib.util.spec_from_file_location("make_sample_data", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.N_FRAMES == 360

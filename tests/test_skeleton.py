"""Body-part groups found from the tree and rest pose; target skeletons."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared

from mocap_retarget.bvh import read_bvh
from mocap_retarget.rig.sides import RigTarget
from mocap_retarget.errors import TargetError
from mocap_retarget.rig.analysis import analyse
from mocap_retarget.rig.target import make_target

EXPECTED = {
    "cmu_02_01_walk.bvh": {
        "spine": ["Spine", "Spine1"],
        "legs": ["LeftLeg", "LeftFoot", "LeftToeBase", "RightLeg", "RightFoot", "RightToeBase"],
        "arms": ["LeftForeArm", "LeftHand", "LeftHandIndex1", "RightForeArm", "RightHand", "RightHandIndex1"],
        "head": ["Neck1", "Head"],
    },
    "bvhio_biovision_example.bvh": {
        "spine": ["Chest"], "legs": ["LeftLowLeg", "LeftFoot", "RightLowLeg", "RightFoot"],
        "arms": ["LeftLowArm", "LeftHand", "RightLowArm", "RightHand"], "head": ["Neck", "Head"],
    },
    "bandai_bow_old_001.bvh": {
        "spine": ["Spine", "Chest"],
        "legs": ["LowerLeg_L", "Foot_L", "Toes_L", "LowerLeg_R", "Foot_R", "Toes_R"],
        "arms": ["LowerArm_L", "Hand_L", "LowerArm_R", "Hand_R"], "head": ["Neck", "Head"],
    },
    "xsens_style_test2_yxz.bvh": {
        "spine": ["Chest", "Chest2", "Chest3", "Chest4"],
        "legs": ["RightKnee", "RightAnkle", "RightToe", "LeftKnee", "LeftAnkle", "LeftToe"],
        "arms": ["RightElbow", "RightWrist", "LeftElbow", "LeftWrist"], "head": ["Neck", "Head"],
    },
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_groups(name):
    m = read_bvh(shared(name))
    info = analyse(m)
    for group, joints in EXPECTED[name].items():
        got = [m.skeleton.names[j] for j in info.parts.groups[group]]
        assert sorted(got) == sorted(joints), group


@pytest.mark.parametrize("name, up", [("pybvh_test3_60j_mixed_orders.bvh", [0, 0, 1]),
                                      ("bandai_bow_old_001.bvh", [0, 1, 0]), ("cmu_02_01_walk.bvh", [0, 1, 0])])
def test_up_axis_detected_from_motion(name, up):
    assert np.allclose(analyse(read_bvh(shared(name))).parts.up, up)


def test_scaling_targets():
    m = read_bvh(shared("cmu_02_01_walk.bvh"))
    info = analyse(m)
    t = make_target(m, {"legs": 1.3, "all": 2.0}, {"Head": 0.5}, analysis=info)
    src = np.linalg.norm(info.offsets, axis=1)
    tgt = np.linalg.norm(t.offsets, axis=1)
    legs = info.parts.groups["legs"]
    np.testing.assert_allclose(tgt[legs], src[legs] * 2.6)
    h = m.skeleton.index("Head")
    np.testing.assert_allclose(tgt[h], src[h] * 1.0)
    others = [j for j in range(m.skeleton.n_joints) if j not in legs and j != h and j != 0]
    np.testing.assert_allclose(tgt[others], src[others] * 2.0)
    np.testing.assert_allclose(t.offsets[0], m.skeleton.offsets[0])  # the root is no bone


@pytest.mark.parametrize("scales, bones, fragment", [
    ({"legs": "0"}, {}, "positive"), ({"legs": "-1"}, {}, "positive"), ({"legs": "abc"}, {}, "not a number"),
    ({"legs": "nan"}, {}, "positive"), ({"tail": "1.2"}, {}, "unknown group"), ({}, {"Nope": "1.1"}, "unknown joint"),
])
def test_bad_scales(scales, bones, fragment):
    m = read_bvh(shared("cmu_02_01_walk.bvh"))
    with pytest.raises(TargetError, match=fragment):
        make_target(m, scales, bones)


def test_missing_group_and_another_rig_as_target():
    m = read_bvh(shared("SYNTHETIC_pybvh_rotation_first_root.bvh"))
    with pytest.raises(TargetError, match="no 'legs' group"):
        make_target(m, {"legs": 1.2})
    cmu = read_bvh(shared("cmu_02_01_walk.bvh"))
    rig = make_target(cmu, target=read_bvh(shared("bvhio_biovision_example.bvh")))  # another rig: mapped
    assert isinstance(rig, RigTarget) and rig.joint_map.pairs["LeftArm"] == "LeftUpArm"
    with pytest.raises(TargetError, match="rig"):  # a rig's bones are its own
        make_target(cmu, {"legs": 1.2}, target=read_bvh(shared("bvhio_biovision_example.bvh")))


def test_target_from_other_file():
    a = read_bvh(shared("cmu_02_01_walk.bvh"))
    b = read_bvh(shared("cmu_12_01_walk.bvh"))
    t = make_target(a, target=b)
    for j, name in enumerate(a.skeleton.names[1:], start=1):
        np.testing.assert_allclose(t.offsets[j], b.skeleton.offsets[b.skeleton.index(name)])

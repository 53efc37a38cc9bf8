"""One body finder: the groups of --scale, ``info`` and the joint map read the same body
(:func:`mocap_retarget.rig.body.find_body`)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT, real_names, shared

from mocap_retarget.bvh import read_bvh
from mocap_retarget.cli.jobs import describe
from mocap_retarget.errors import MapError
from mocap_retarget.rig.analysis import analyse
from mocap_retarget.rig.body import find_body
from mocap_retarget.rig.joint_map import find_map
from mocap_retarget.rig.target import make_target

FIXTURES = ROOT / "tests" / "fixtures"
BODIES = [n for n in real_names() if not n.startswith("SYNTHETIC")]  # the 4-joint chain has no body


def _path(name: str):
    return shared(name) if not name.endswith(".fixture") else FIXTURES / name.removesuffix(".fixture")


@pytest.mark.parametrize("name", BODIES + ["z_up.bvh.fixture", "many_joints.bvh.fixture",
                                          "quadruped_tail.bvh.fixture"])
def test_the_groups_info_and_the_map_read_one_body(name):
    path = _path(name)
    motion = read_bvh(path)
    info, body = analyse(motion), find_body(motion)
    parts, names = info.parts, motion.skeleton.names
    assert (parts.pelvis, parts.chest) == (body.pelvis, body.chest) == (info.body.pelvis, info.body.chest)
    assert parts.leg_roots == sorted(leg.root for leg in body.leg_limbs)
    assert parts.arm_roots == sorted(arm.root for arm in body.arm_limbs)
    assert sorted(parts.groups["hips"]) == sorted({j for leg in body.leg_limbs for j in leg.base + [leg.root]
                                                   if info.bones[j] and np.linalg.norm(info.offsets[j]) > 0})
    shown = describe(str(path))
    assert shown["pelvis"] == (names[body.pelvis] if body.pelvis is not None else None)
    assert shown["groups"]["legs"] == [names[j] for j in parts.groups["legs"]]
    if body.missing:
        with pytest.raises(MapError):
            find_map(motion, motion)
        return
    # the map pairs the very hips, knees and shoulders the groups start from
    jm = find_map(motion, motion)
    roles = {part: s for part, s, _ in jm.parts}
    assert sorted(names.index(roles[f"{w} leg: hip"]) for w in ("left", "right")) == parts.leg_roots
    assert sorted(names.index(roles[f"{w} arm: shoulder"]) for w in ("left", "right")) == parts.arm_roots


@pytest.mark.parametrize("name, wrong", [("cmu_02_01_walk.bvh", "z"), ("cmu_02_01_walk.bvh", "x"),
                                         ("bvhio_biovision_example.bvh", "-y"), ("z_up.bvh.fixture", "y")])
def test_an_up_axis_the_clip_does_not_stand_on_keeps_its_legs(name, wrong):
    """The up axis tells heights, not which limbs are legs (the finder of the groups used to drop
    a leg whose lowest joint was not below the pelvis along the axis given: ``--up z`` on a Y-up
    walk scaled one leg of two)."""
    motion = read_bvh(_path(name))
    told, found = analyse(motion, up=wrong).parts, analyse(motion).parts
    assert len(told.leg_roots) == 2 and told.leg_roots == found.leg_roots
    assert told.groups == found.groups and not np.array_equal(told.up, found.up)
    tall = make_target(motion, {"legs": 1.3}, analysis=analyse(motion, up=wrong))
    thighs = [motion.skeleton.children(hip)[0] for hip in told.leg_roots]
    ratio = tall.bone_lengths()[thighs] / motion.skeleton.bone_lengths()[thighs]
    assert np.allclose(ratio, 1.3)


def test_a_quadruped_has_no_biped_body():
    """Its hind quarters and its front part a pelvis and a chest of nothing: at its chest a front
    leg is as large as the other, so no branch is a pelvis (the joint map's finder used to take
    the neck and a front leg for the legs)."""
    motion = read_bvh(FIXTURES / "quadruped_tail.bvh")
    body = find_body(motion)
    assert body.pelvis is None and not body.leg_limbs
    assert "pelvis" in body.missing
    with pytest.raises(MapError, match="no pelvis, left leg, right leg"):
        find_map(motion, read_bvh(shared("cmu_02_01_walk.bvh")))


def test_arms_of_two_bones_are_arms():
    """A chest whose arms hold two bones each (no collar, no forearm): the old finder of the groups
    took any two children of the chest for the arms, the joint map's wanted three bones and found
    no chest (``--scale arms`` then said the skeleton has none). Where no joint of the spine has
    two arms of three bones, the one finder takes arms of two."""
    import sys

    sys.path.insert(0, str(FIXTURES))
    import make_fixtures as mf

    arm = lambda side, s: mf.J(f"{side}Shoulder", [s * 20.0, 0, 0], [mf.J(f"{side}Hand", [s * 25.0, 0, 0], end=[s * 5, 0, 0])])
    leg = lambda side, s: mf.J(f"{side}UpLeg", [s * 10, 0, 0], [mf.J(f"{side}Leg", [0, -45, 0], [
        mf.J(f"{side}Foot", [0, -45, 0], end=[0, -5, 10])])])
    chest = mf.J("Chest", [0, 30, 0], [mf.J("Head", [0, 20, 0], end=[0, 10, 0]), arm("Left", 1), arm("Right", -1)])
    from mocap_retarget.bvh import parse_bvh

    motion = parse_bvh(mf.build(mf.J("Hips", [0, 0, 0], [leg("Left", 1), leg("Right", -1), chest]), n_frames=4))
    names = motion.skeleton.names
    parts = analyse(motion).parts
    assert names[parts.chest] == "Chest"
    assert [names[j] for j in parts.groups["arms"]] == ["LeftHand", "RightHand"]
    assert [names[j] for j in parts.groups["shoulders"]] == ["LeftShoulder", "RightShoulder"]
    assert [names[j] for j in parts.groups["head"]] == ["Head"]

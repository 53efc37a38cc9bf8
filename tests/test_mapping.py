"""Joint correspondence between skeletons (issue #12): mocap_retarget.mapping and ``mocap-retarget map``.

The oracle is written by hand: for each shared humanoid file, which of its joints is the pelvis,
chest, head and, per side, the hip, knee, ankle, toe, collar, shoulder, elbow and wrist (read
from the files' hierarchies, not from the code). Every ordered pair of files must map role to
role; synthetic rigs made from a real file (renamed, shuffled, extra or fewer joints, other rest
poses) must map every joint they share with it to itself.
"""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path

import pytest
import rig_support as rs
from conftest import Cache, shared

from mocap_retarget.bvh import read_bvh
from mocap_retarget.errors import MapError
from mocap_retarget.rig.body import find_body, name_side, name_tokens
from mocap_retarget.rig.joint_map import find_map, load_map


def _side(prefix_l, prefix_r, **roles):
    out = {}
    for role, name in roles.items():
        if name:
            out[f"L {role}"] = name.format(s=prefix_l)
            out[f"R {role}"] = name.format(s=prefix_r)
    return out


_CMU = {"pelvis": "Hips", "chest": "Spine1", "head": "Head",
        **_side("Left", "Right", hip="{s}UpLeg", knee="{s}Leg", ankle="{s}Foot", toe="{s}ToeBase",
                collar="{s}Shoulder", shoulder="{s}Arm", elbow="{s}ForeArm", wrist="{s}Hand")}
ROLES = {
    "cmu_01_01_jumps_long.bvh": _CMU,
    "cmu_02_01_walk.bvh": _CMU,
    "cmu_12_01_walk.bvh": _CMU,
    "bandai_bow_old_001.bvh": {"pelvis": "Hips", "chest": "Chest", "head": "Head",
                               **_side("L", "R", hip="UpperLeg_{s}", knee="LowerLeg_{s}", ankle="Foot_{s}",
                                       toe="Toes_{s}", collar="Shoulder_{s}", shoulder="UpperArm_{s}",
                                       elbow="LowerArm_{s}", wrist="Hand_{s}")},
    "bvhio_biovision_example.bvh": {"pelvis": "Hips", "chest": "Chest", "head": "Head",
                                    **_side("Left", "Right", hip="{s}UpLeg", knee="{s}LowLeg", ankle="{s}Foot",
                                            collar="{s}Collar", shoulder="{s}UpArm", elbow="{s}LowArm",
                                            wrist="{s}Hand")},
    "bvhtoolbox_walk01_exp3.bvh": {"pelvis": "Hips", "chest": "Spine1", "head": "Head",
                                   **_side("Left", "Right", hip="{s}UpLeg", knee="{s}Leg", ankle="{s}Foot",
                                           collar="{s}Shoulder", shoulder="{s}Arm", elbow="{s}ForeArm",
                                           wrist="{s}Hand")},
    "pybvh_test3_60j_mixed_orders.bvh": {"pelvis": "Hips", "chest": "Spine3", "head": "Head",
                                         **_side("Left", "Right", hip="{s}UpLeg", knee="{s}Leg", ankle="{s}Foot",
                                                 toe="{s}ForeFoot", collar="{s}Shoulder", shoulder="{s}Arm",
                                                 elbow="{s}ForeArm", wrist="{s}Hand")},
    "pymo_av_8walk_xyz.bvh": {"pelvis": "Hips", "chest": "Spine", "head": "Head",
                              **_side("Left", "Right", hip="{s}UpLeg", knee="{s}Leg", ankle="{s}Foot",
                                      toe="{s}ToeBase", collar="{s}Shoulder", shoulder="{s}Arm",
                                      elbow="{s}ForeArm", wrist="{s}Hand")},
    # names that lie: RightShoulder is the upper arm, RightCollar the clavicle
    "xsens_style_test2_yxz.bvh": {"pelvis": "Hips", "chest": "Chest4", "head": "Head",
                                  **_side("Left", "Right", hip="{s}Hip", knee="{s}Knee", ankle="{s}Ankle",
                                          toe="{s}Toe", collar="{s}Collar", shoulder="{s}Shoulder",
                                          elbow="{s}Elbow", wrist="{s}Wrist")},
}
FILES = sorted(ROLES)


@pytest.fixture(scope="module")
def clips():
    return Cache(lambda name: read_bvh(shared(name)))


@pytest.fixture(scope="module")
def maps(clips):
    return Cache(lambda pair: find_map(clips[pair[0]], clips[pair[1]]))


# ------------------------------------------------------------------------------ names
@pytest.mark.parametrize("name, side", [
    ("LeftUpLeg", "L"), ("RightHand", "R"), ("UpperArm_L", "L"), ("upperarm.L", "L"), ("thigh_l", "L"),
    ("mixamorig:RightArm", "R"), ("LHipJoint", "L"), ("RThumb", "R"), ("lShldrBend", "L"), ("Bip01 R Thigh", "R"),
    ("upper_arm.R.001", "R"), ("Hips", None), ("LowerBack", None), ("Spine1", None), ("HeadTop_End", None),
])
def test_name_side(name, side):
    assert name_side(name) == side


def test_name_tokens_drop_the_namespace():
    assert name_tokens("mixamorig:LeftUpLeg") == ["left", "up", "leg"]
    assert name_tokens("rig|Armature:upperarm.L") == ["upperarm", "l"]


# ------------------------------------------------------------------------------ real pairs
EXPECTED = {  # whole maps, written by hand from the two hierarchies
    ("cmu_02_01_walk.bvh", "bandai_bow_old_001.bvh"): {
        "Hips": "Hips", "Spine": "Spine", "Spine1": "Chest", "Neck1": "Neck", "Head": "Head",
        **{f"{s}{a}": f"{b}_{t}" for s, t in (("Left", "L"), ("Right", "R")) for a, b in (
            ("UpLeg", "UpperLeg"), ("Leg", "LowerLeg"), ("Foot", "Foot"), ("ToeBase", "Toes"),
            ("Shoulder", "Shoulder"), ("Arm", "UpperArm"), ("ForeArm", "LowerArm"), ("Hand", "Hand"))},
    },
    ("xsens_style_test2_yxz.bvh", "bvhio_biovision_example.bvh"): {
        "Hips": "Hips", "Chest4": "Chest", "Neck": "Neck", "Head": "Head",
        **{f"{s}{a}": f"{s}{b}" for s in ("Left", "Right") for a, b in (
            ("Hip", "UpLeg"), ("Knee", "LowLeg"), ("Ankle", "Foot"), ("Collar", "Collar"),
            ("Shoulder", "UpArm"), ("Elbow", "LowArm"), ("Wrist", "Hand"))},
    },
    ("bandai_bow_old_001.bvh", "xsens_style_test2_yxz.bvh"): {
        "Hips": "Hips", "Spine": "Chest3", "Chest": "Chest4", "Neck": "Neck", "Head": "Head",
        **{f"{a}_{t}": f"{s}{b}" for s, t in (("Left", "L"), ("Right", "R")) for a, b in (
            ("UpperLeg", "Hip"), ("LowerLeg", "Knee"), ("Foot", "Ankle"), ("Toes", "Toe"),
            ("Shoulder", "Collar"), ("UpperArm", "Shoulder"), ("LowerArm", "Elbow"), ("Hand", "Wrist"))},
    },
}


@pytest.mark.parametrize("pair", sorted(EXPECTED))
def test_whole_maps_written_by_hand(pair, maps):
    jm = maps[pair]
    assert jm.pairs == EXPECTED[pair]
    assert jm.unmatched_source == [n for n in jm.source_names if n not in jm.pairs]
    assert jm.unmatched_target == [n for n in jm.rig_names if n not in set(jm.pairs.values())]


def test_fingers_sixty_joints_to_cmu(maps):
    """The 60-joint file's thumb hangs off HandIndex: its own first joint is Thumb1."""
    jm = maps[("pybvh_test3_60j_mixed_orders.bvh", "cmu_12_01_walk.bvh")]
    for s, c in (("Left", "L"), ("Right", "R")):
        assert jm.pairs[f"{s}HandThumb1"] == f"{c}Thumb"
        assert jm.pairs[f"{s}HandIndex"] == f"{s}FingerBase"
        assert jm.pairs[f"{s}HandIndex3"] == f"{s}HandIndex1"  # matched at the ends
    back = maps[("cmu_01_01_jumps_long.bvh", "pybvh_test3_60j_mixed_orders.bvh")]
    assert back.pairs["LFingers"] == "LeftHandIndex3" and back.pairs["LThumb"] == "LeftHandThumb1"


@pytest.mark.parametrize("a, b", list(itertools.permutations(FILES, 2)))
def test_every_pair_maps_role_to_role(a, b, maps):
    jm = maps[(a, b)]
    for role, s in ROLES[a].items():
        if role in ROLES[b]:
            assert jm.pairs.get(s) == ROLES[b][role], f"{role}: {s} -> {jm.pairs.get(s)}, expected {ROLES[b][role]}"


@pytest.mark.parametrize("a, b", list(itertools.permutations(FILES, 2)))
def test_every_pair_keeps_sides_and_chain_order(a, b, maps, clips):
    """Left maps to left (the names of these files say the side), each pair is one to one, and
    the chains keep their order: a source ancestor never maps below its descendant's rig joint,
    and among the anatomical roles a source ancestor maps to a rig ancestor. (Across finger
    topologies strict ancestry cannot hold: the 60-joint file's thumb hangs off HandIndex.)"""
    jm = maps[(a, b)]
    assert len(set(jm.pairs.values())) == len(jm.pairs)
    for s, r in jm.pairs.items():
        if name_side(s) and name_side(r):
            assert name_side(s) == name_side(r), (s, r)
    ssk, rsk = clips[a].skeleton, clips[b].skeleton
    roles = set(ROLES[a].values())
    for (s1, r1), (s2, r2) in itertools.permutations(list(jm.pairs.items()), 2):
        if ssk.index(s1) in ssk.path_to_root(ssk.index(s2)):
            assert rsk.index(r2) not in rsk.path_to_root(rsk.index(r1)), f"{s1} above {s2}, but {r1} below {r2}"
            if s1 in roles and s2 in roles:
                assert rsk.index(r1) in rsk.path_to_root(rsk.index(r2)), f"{s1} above {s2}, {r1} not above {r2}"


@pytest.mark.parametrize("name", FILES)
def test_sides_come_from_geometry_on_every_shared_file(name, clips):
    """Feet and knees tell forward on every shared file, and the sides found are those the names say."""
    for clip in (clips[name],):
        body = find_body(clip)
        assert not body.missing, name
        limbs = list(body.legs.values()) + list(body.arms.values())
        assert {limb.side_from for limb in limbs} == {"geometry"}, name
        names = clip.skeleton.names  # these files' names say the side: the geometry must agree
        assert [name_side(names[limb.root]) for limb in limbs] == [limb.side for limb in limbs], name


# ------------------------------------------------------------------------------ synthetic rigs
BASE = "cmu_12_01_walk.bvh"


def _identity_on_shared(jm, origin, source_names, *, skip=()):
    """Every rig joint that is a source joint (``origin``) is paired with it, except ``skip``."""
    want = {o: r for o, r in zip(origin, jm.rig_names) if o is not None and o not in skip}
    got = {s: r for s, r in jm.pairs.items() if s in want}
    assert got == want, {s: (got.get(s), want[s]) for s in want if got.get(s) != want[s]}
    return want


def _blender_name(n: str) -> str:
    table = {"Hips": "hips", "LowerBack": "spine", "Spine": "spine.001", "Spine1": "chest", "Neck": "neck",
             "Neck1": "neck.001", "Head": "head", "HipJoint": "pelvis", "UpLeg": "thigh", "Leg": "shin",
             "Foot": "foot", "ToeBase": "toe", "Shoulder": "shoulder", "Arm": "upper_arm", "ForeArm": "forearm",
             "Hand": "hand", "FingerBase": "palm", "HandIndex1": "f_index", "Thumb": "thumb"}
    for side, suffix in (("Left", ".L"), ("Right", ".R"), ("L", ".L"), ("R", ".R")):
        if n.startswith(side) and n[len(side):] in table:
            return table[n[len(side):]] + suffix
    return table[n]


RIGS = {
    "mixamo prefix": lambda sk: rs.renamed(sk, lambda n: f"mixamorig:{n}"),
    "blender names": lambda sk: rs.renamed(sk, _blender_name),
    "opaque names": lambda sk: rs.renamed(sk, lambda n: f"j{sk.index(n):02d}"),
    "shuffled children": lambda sk: rs.shuffled(sk, seed=3),
    "floor root": rs.floor_root,
    "z-up rest": rs.z_up,
    "no toes": lambda sk: rs.without(sk, ["LeftToeBase", "RightToeBase"]),
    "no fingers": lambda sk: rs.without(sk, ["LeftFingerBase", "LThumb", "RightFingerBase", "RThumb"]),
    "twist leaves": lambda sk: rs.add_leaves(sk, [
        (f"{s}{b}Twist", f"{s}{b}", 0.5 * sk.offsets[sk.index(f"{s}{c}")])
        for s in ("Left", "Right") for b, c in (("Arm", "ForeArm"), ("ForeArm", "Hand"), ("UpLeg", "Leg"))]),
    "eyes and head end": lambda sk: rs.add_leaves(sk, [
        ("LeftEye", "Head", [0.4, 0.8, 1.0]), ("RightEye", "Head", [-0.4, 0.8, 1.0]),
        ("HeadTop_End", "Head", [0.0, 2.5, 0.0])]),
    "twist inside the thigh": lambda sk: rs.insert_joint(sk, "LeftLeg", "LeftUpLegTwist", 0.5),
}


@pytest.fixture(scope="module")
def base(clips):
    return clips[BASE]


@pytest.mark.parametrize("kind", sorted(RIGS))
def test_synthetic_rig_maps_every_shared_joint_to_itself(kind, base):
    rig_sk, origin = RIGS[kind](base.skeleton)
    jm = find_map(base, rs.zero_frames(rig_sk))
    _identity_on_shared(jm, origin, base.skeleton.names)
    extra = [r for r, o in zip(jm.rig_names, origin) if o is None]
    assert sorted(jm.unmatched_target) == sorted(extra)


def test_a_pose_rig_maps_to_itself(base):
    rig_sk, origin = rs.a_pose(base)
    _identity_on_shared(find_map(base, rs.zero_frames(rig_sk)), origin, base.skeleton.names)


def test_extra_spine_joint(base):
    """A spine bone split in two: everything off the spine maps to itself, the spine's joints in order."""
    rig_sk, origin = rs.insert_joint(base.skeleton, "Spine1", "Spine2x", 0.5)
    jm = find_map(base, rs.zero_frames(rig_sk))
    spine = {"LowerBack", "Spine"}
    _identity_on_shared(jm, origin, base.skeleton.names, skip=spine)
    got = [jm.pairs[s] for s in ("LowerBack", "Spine") if s in jm.pairs]
    assert got and [rig_sk.index(r) for r in got] == sorted(rig_sk.index(r) for r in got)
    assert set(got) <= {"LowerBack", "Spine", "Spine2x"}


def test_mirrored_names_lose_to_geometry(base):
    """Left and Right swapped in every name: the legs and arms still map by where they are."""
    def swap(n):
        return n.replace("Left", "@").replace("Right", "Left").replace("@", "Right").replace("LThumb", "#") \
            .replace("RThumb", "LThumb").replace("#", "RThumb").replace("LHip", "#").replace("RHip", "LHip") \
            .replace("#", "RHip")
    rig_sk, origin = rs.renamed(base.skeleton, swap)
    jm = find_map(base, rs.zero_frames(rig_sk))
    _identity_on_shared(jm, origin, base.skeleton.names)
    assert any("names say the other side" in n for n in jm.notes)


def test_sides_from_names_where_geometry_is_silent(base):
    """Straight legs, no toes, no End Sites, rest pose only: nothing says forward, the names decide."""
    sk, origin = rs.without(base.skeleton, ["LeftToeBase", "RightToeBase"])
    sk.end_sites = {}
    body = find_body(rs.zero_frames(sk))
    assert {leg.side_from for leg in body.legs.values()} == {"names"}
    assert sk.names[body.legs["L"].root] == "LeftUpLeg"


def test_eyes_pair_with_eyes(base):
    eyes = [("LeftEye", "Head", [0.4, 0.8, 1.0]), ("RightEye", "Head", [-0.4, 0.8, 1.0])]
    src_sk, _ = rs.add_leaves(base.skeleton, eyes)
    rig_sk, _ = rs.renamed(rs.add_leaves(base.skeleton, eyes)[0], lambda n: f"rig_{n}")
    jm = find_map(rs.zero_frames(src_sk), rs.zero_frames(rig_sk))
    assert jm.pairs["LeftEye"] == "rig_LeftEye" and jm.pairs["RightEye"] == "rig_RightEye"


def test_body_with_fingers_sixty_joints(clips):
    body = find_body(clips["pybvh_test3_60j_mixed_orders.bvh"])
    names = clips["pybvh_test3_60j_mixed_orders.bvh"].skeleton.names
    fingers = {f: [names[j] for j in p] for f, p in body.arms["L"].fingers.items()}
    assert fingers["thumb"][0] == "LeftHandThumb1" and fingers["index"][0] == "LeftHandIndex"
    assert fingers["pinky"][0] == "LeftHandPinky" and fingers["middle"][-1] == "LeftHandMiddle3"


# ------------------------------------------------------------------------------ user maps
def _write(tmp_path, obj, name="map.json"):
    p = tmp_path / name
    p.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return p


@pytest.fixture(scope="module")
def cmu_bandai(clips):
    return clips["cmu_02_01_walk.bvh"], clips["bandai_bow_old_001.bvh"]


def test_user_map_overrides_extends_and_drops(tmp_path, cmu_bandai):
    src, rig = cmu_bandai
    auto = find_map(src, rig)
    user = {"pairs": {"LeftFingerBase": "Hand_L", "LHipJoint": "joint_Root"}, "unmatched_source": ["RightToeBase"]}
    jm = find_map(src, rig, _write(tmp_path, user))
    assert jm.pairs["LeftFingerBase"] == "Hand_L" and "LeftHand" not in jm.pairs  # override
    assert jm.pairs["LHipJoint"] == "joint_Root"  # extend
    assert "RightToeBase" not in jm.pairs and "Toes_R" in jm.unmatched_target  # dropped
    others = {s: r for s, r in auto.pairs.items() if s not in ("LeftHand", "RightToeBase")}
    assert others.items() <= jm.pairs.items()


def test_printed_map_read_back_is_the_same_map(tmp_path, cmu_bandai):
    src, rig = cmu_bandai
    auto = find_map(src, rig)
    again = find_map(src, rig, _write(tmp_path, auto.to_json()))
    assert again.to_json() == auto.to_json()


@pytest.mark.parametrize("content, words", [
    ("{not json", ["map.json:1", "not JSON"]),
    ("[1, 2]", ["map.json", "JSON object"]),
    ({"pair": {}}, ["unknown key 'pair'"]),
    ({"unmatched_source": []}, ["no \"pairs\""]),
    ({"pairs": {"Hips": 3}}, ["\"pairs\" must be"]),
    ({"pairs": {}, "unmatched_target": "Hips"}, ["\"unmatched_target\" must be a list"]),
    ({"pairs": {"Nope": "Hips"}}, ["source joint 'Nope' is not in the source skeleton", "src.bvh"]),
    ({"pairs": {"Hips": "Nope"}}, ["rig joint 'Nope' is not in the rig skeleton", "rig.bvh"]),
    ({"pairs": {"UpperLeg_L": "LeftUpLeg"}}, ["source joint 'UpperLeg_L'", "it is a rig joint"]),
    ({"pairs": {"LeftFoot": "Foot_L", "LeftToeBase": "Foot_L"}}, ["rig joint 'Foot_L' is paired twice"]),
    ('{"pairs": {"Hips": "Hips", "Hips": "Spine"}}', ["'Hips' is listed twice"]),
    ({"pairs": {"Hips": "Hips"}, "unmatched_source": ["Hips"]}, ["both paired and listed as unmatched"]),
])
def test_bad_user_maps_are_one_line_errors(tmp_path, cmu_bandai, content, words):
    src, rig = cmu_bandai
    path = _write(tmp_path, content)
    with pytest.raises(MapError) as err:
        find_map(src, rig, path, source_label="src.bvh", rig_label="rig.bvh")
    text = str(err.value)
    assert "\n" not in text and str(path) in text
    for w in words:
        assert w in text


def test_unreadable_map(tmp_path):
    with pytest.raises(MapError, match="cannot read"):
        load_map(tmp_path / "absent.json")


def test_rig_without_arms_needs_a_map(tmp_path, base):
    rig_sk, _ = rs.without(base.skeleton, ["LeftShoulder", "RightShoulder"])
    rig = rs.zero_frames(rig_sk)
    with pytest.raises(MapError) as err:
        find_map(base, rig, rig_label="noarms.bvh")
    assert "noarms.bvh" in str(err.value) and "left arm" in str(err.value) and "right arm" in str(err.value)
    assert "left leg" not in str(err.value)
    jm = find_map(base, rig, _write(tmp_path, {"pairs": {"Hips": "Hips"}}))  # with a map: what is found
    assert jm.pairs["LeftUpLeg"] == "LeftUpLeg" and jm.pairs["Hips"] == "Hips"


def test_index_arrays(cmu_bandai):
    src, rig = cmu_bandai
    jm = find_map(src, rig)
    si, ri = jm.source_index, jm.rig_index
    assert si.shape == ri.shape == (len(jm.pairs),)
    assert [src.skeleton.names[i] for i in si] == list(jm.pairs)
    assert [rig.skeleton.names[i] for i in ri] == list(jm.pairs.values())
    r2s = jm.rig_to_source()
    assert (r2s[ri] == si).all() and (r2s >= 0).sum() == len(si)


# ------------------------------------------------------------------------------ command line
def run(*args):
    return subprocess.run([sys.executable, "-m", "mocap_retarget", *map(str, args)], capture_output=True,
                          text=True, timeout=120)


def test_cli_map_json_table_and_file(tmp_path):
    src, rig = shared("xsens_style_test2_yxz.bvh"), shared("cmu_02_01_walk.bvh")
    r = run("map", src, rig, "--json")
    assert r.returncode == 0, r.stderr
    obj = json.loads(r.stdout)
    assert set(obj) == {"pairs", "unmatched_source", "unmatched_target"}
    assert obj["pairs"]["RightShoulder"] == "RightArm" and obj["pairs"]["RightCollar"] == "RightShoulder"
    out = tmp_path / "map.json"
    r = run("map", src, rig, "-o", out)
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text()) == obj
    assert "right arm: shoulder" in r.stdout and "RightShoulder" in r.stdout
    r = run("map", src, rig, "--map", out, "--json")
    assert r.returncode == 0 and json.loads(r.stdout) == obj


def test_cli_map_errors(tmp_path):
    src, rig = shared("cmu_02_01_walk.bvh"), shared("bandai_bow_old_001.bvh")
    bad = _write(tmp_path, {"pairs": {"Hips": "Nope"}})
    out = tmp_path / "out.json"
    r = run("map", src, rig, "--map", bad, "-o", out)
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1 and str(bad) in r.stderr
    assert not out.exists()
    r = run("map", src, shared("SYNTHETIC_pybvh_rotation_first_root.bvh"))
    assert r.returncode == 1 and "left arm" in r.stderr and "Traceback" not in r.stderr
    r = run("map", src, rig, "-o", src)
    assert r.returncode == 1 and "overwrite" in r.stderr


# ------------------------------------------------------------------------------ vendor-like rigs
VENDOR_ROLES = {
    "mixamo": {"pelvis": "mixamorig:Hips", "chest": "mixamorig:Spine2", "head": "mixamorig:Head",
               **_side("Left", "Right", hip="mixamorig:{s}UpLeg", knee="mixamorig:{s}Leg", ankle="mixamorig:{s}Foot",
                       toe="mixamorig:{s}ToeBase", collar="mixamorig:{s}Shoulder", shoulder="mixamorig:{s}Arm",
                       elbow="mixamorig:{s}ForeArm", wrist="mixamorig:{s}Hand")},
    "unreal": {"pelvis": "pelvis", "chest": "spine_03", "head": "head",
               **_side("l", "r", hip="thigh_{s}", knee="calf_{s}", ankle="foot_{s}", toe="ball_{s}",
                       collar="clavicle_{s}", shoulder="upperarm_{s}", elbow="lowerarm_{s}", wrist="hand_{s}")},
}
VENDOR_RIGS = {"mixamo": rs.mixamo_like, "unreal": rs.unreal_like}


@pytest.mark.parametrize("vendor", sorted(VENDOR_RIGS))
@pytest.mark.parametrize("name", FILES)
def test_vendor_like_rigs_map_role_to_role(vendor, name, clips):
    """Every shared file onto a Mixamo-like rig (mixamorig: names, end joints, 5 fingers) and an
    Unreal-like one (Z-up A-pose, a floor root with IK helper bones, twist leaves), and back."""
    rig = rs.zero_frames(VENDOR_RIGS[vendor]())
    there, back = find_map(clips[name], rig), find_map(rig, clips[name])
    for role, s in ROLES[name].items():
        if role in VENDOR_ROLES[vendor]:
            assert there.pairs.get(s) == VENDOR_ROLES[vendor][role], role
            assert back.pairs.get(VENDOR_ROLES[vendor][role]) == s, role
    helpers = [n for n in rig.skeleton.names if n.startswith("ik_") or "twist" in n or n.endswith("_End")]
    assert not set(helpers) & set(there.pairs.values()), "IK, twist or end joints paired"


def test_fingers_by_name_sixty_joints_to_vendor_rigs(clips):
    """Each finger's knuckle and last joint pair with the same finger's (matched at the ends). The
    60-joint file's index, ring and pinky start with a carpal link (``HandIndex``: 0.05 of the
    hand's reach from the wrist, its knuckle ``HandIndex1`` at 0.52; the rigs' first joints,
    knuckles, at 0.49 and 0.56): the carpals are left out, both ways."""
    src = clips["pybvh_test3_60j_mixed_orders.bvh"]
    mixamo = find_map(src, rs.zero_frames(rs.mixamo_like()))
    unreal = find_map(src, rs.zero_frames(rs.unreal_like()))
    back = find_map(rs.zero_frames(rs.unreal_like()), src)
    for s, u in (("Left", "l"), ("Right", "r")):
        for f in ("Thumb", "Index", "Middle", "Ring", "Pinky"):
            assert mixamo.pairs[f"{s}Hand{f}1"] == f"mixamorig:{s}Hand{f}1"
            assert mixamo.pairs[f"{s}Hand{f}3"] == f"mixamorig:{s}Hand{f}4"
            assert unreal.pairs[f"{s}Hand{f}1"] == f"{f.lower()}_01_{u}"
            assert unreal.pairs[f"{s}Hand{f}3"] == f"{f.lower()}_03_{u}"
            assert back.pairs[f"{f.lower()}_01_{u}"] == f"{s}Hand{f}1"
        for f in ("Index", "Ring", "Pinky"):
            assert f"{s}Hand{f}" in mixamo.unmatched_source and f"{s}Hand{f}" in unreal.unmatched_source
            assert f"{s}Hand{f}" in back.unmatched_target


#: the 60-joint file's carpal links: a short link from the wrist (0.05-0.12 of the hand's reach)
#: before the index's, ring's and pinky's knuckles (0.46-0.52)
CARPALS = [f"{s}Hand{f}" for s in ("Left", "Right") for f in ("Index", "Ring", "Pinky")]
KNUCKLES = [f"{s}Hand{f}1" for s in ("Left", "Right") for f in ("Thumb", "Index", "Middle", "Ring", "Pinky")]


def _prefixed(sk, prefix="rig_"):
    return rs.zero_frames(rs.renamed(sk, lambda n: prefix + n)[0])


def _with_metacarpals(sk, fraction):
    """Mixamo-style fingers with a metacarpal link: a joint on each index, ring and pinky palm
    bone at ``fraction`` of it from the wrist (``...Meta``)."""
    for s in ("Left", "Right"):
        for f in ("Index", "Ring", "Pinky"):
            sk, _ = rs.insert_joint(sk, f"mixamorig:{s}Hand{f}1", f"mixamorig:{s}Hand{f}Meta", fraction)
    return sk


@pytest.mark.parametrize("case", ["carpals onto none", "none onto carpals", "carpals onto carpals",
                                  "carpals onto metacarpals", "carpals onto metacarpals far out",
                                  "metacarpals onto none", "two-joint fingers with carpals onto none"])
def test_finger_knuckles_pair_across_carpal_links(case, clips):
    """A finger's knuckle pairs with the other finger's knuckle whether either, both or neither
    starts with a carpal or metacarpal link (by where the joints lie from the wrist along the
    finger; names cannot help: every rig joint renamed); a link the other finger lacks is left
    out, links on both pair; the map back is the inverse. (Pairing the first joints as such put
    the 60-joint file's carpal, 0.05 of its hand's reach from the wrist, with a knuckle at 0.5.)"""
    sixty = clips["pybvh_test3_60j_mixed_orders.bvh"]
    if case == "carpals onto none":
        src, rig = sixty, _prefixed(rs.collapsed(sixty.skeleton, CARPALS)[0])
        want = {k: "rig_" + k for k in KNUCKLES}
        left_out = CARPALS
    elif case == "none onto carpals":
        src, rig = _prefixed(rs.collapsed(sixty.skeleton, CARPALS)[0]), sixty
        want = {"rig_" + k: k for k in KNUCKLES}
        left_out = CARPALS
    elif case == "two-joint fingers with carpals onto none":  # a carpal and a knuckle, no phalanges after
        drop = [f"{side}Hand{f}{k}" for side in ("Left", "Right") for f in ("Index", "Ring") for k in (2, 3)]
        src = rs.zero_frames(rs.collapsed(sixty.skeleton, drop)[0])
        rig = rs.zero_frames(read_bvh(Path(__file__).parent / "fixtures" / "mixamo55_rig.bvh").skeleton)
        want = {k: "mixamorig:" + k for k in KNUCKLES}
        left_out = CARPALS
    elif case == "carpals onto carpals":
        src, rig = sixty, _prefixed(sixty.skeleton)
        want = {k: "rig_" + k for k in KNUCKLES + CARPALS}
        left_out = []
    else:
        base = read_bvh(Path(__file__).parent / "fixtures" / "mixamo55_rig.bvh").skeleton
        metas = [f"mixamorig:{s}Hand{f}Meta" for s in ("Left", "Right") for f in ("Index", "Ring", "Pinky")]
        if case.startswith("carpals onto metacarpals"):  # links on both pair, wherever on the palm
            src, rig = sixty, rs.zero_frames(_with_metacarpals(base, 0.7 if case.endswith("far out") else 0.3))
            want = {k: "mixamorig:" + k for k in KNUCKLES}
            want.update({c: "mixamorig:" + c + "Meta" for c in CARPALS})
            left_out = []
        else:
            src, rig = rs.zero_frames(_with_metacarpals(base, 0.3)), rs.zero_frames(base)
            want = {"mixamorig:" + k: "mixamorig:" + k for k in KNUCKLES}
            left_out = metas
    there, back = find_map(src, rig), find_map(rig, src)
    for s, r in want.items():
        assert there.pairs.get(s) == r, s
        assert back.pairs.get(r) == s, r
    for s in left_out:  # on whichever side has them
        assert s in there.unmatched_source + there.unmatched_target, s
        assert s in back.unmatched_source + back.unmatched_target, s
    assert {r: s for s, r in there.pairs.items()} == back.pairs

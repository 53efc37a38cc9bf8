"""Cross-rig fidelity (issue #22): an identity rig is lossless, other proportions are what
``--scale`` gives, touches across rigs are kept, a round trip comes home, Blender reads it.

Everything is measured on the outputs as written, read and posed by tests/bvh_oracle.py (its
own parser, scipy's rotations, its own forward kinematics: none of the package's code), against
truths built here (tests/identity_rigs.py: the source's own skeleton re-expressed with its motion;
tests/cross_rig_cases.py: real pairs of other families). The package's body finder only says
which joints are the key joints.

Targets the current code misses are strict xfails whose reason gives the figure measured on it,
so the work on the method flips them.
"""

from __future__ import annotations

import sys

import bvh_oracle as bo
import cross_rig_cases as cc
import identity_rigs as ir
import numpy as np
import pytest
from blender_support import blender, blender_positions, requires_blender
from conftest import TESTS, Cache, bvhio_positions, shared

from mocap_retarget.bvh import format_bvh, parse_bvh
from mocap_retarget.core.motion import Motion
from mocap_retarget.measures import key_contacts as kc
from mocap_retarget.method.feet import planted_feet
from mocap_retarget.method.options import RetargetOptions
from mocap_retarget.method.pipeline import retarget
from mocap_retarget.rig.parts import floor_level, foot_joints
from mocap_retarget.rig.target import make_target

FIXTURES = TESTS / "fixtures"
sys.path.insert(0, str(FIXTURES))
import make_rig_fixtures  # noqa: E402

IDENTITY = ["cmu_02_01_walk.bvh", "pymo_av_8walk_xyz.bvh", "bandai_bow_old_001.bvh", "xsens_style_test2_yxz.bvh"]
METHODS = ["distance", "copy"]
FRAMES = 200
#: the issue's bound on an identity rig, of the stature
LOSSLESS = 1e-3


def miss(reason: str):
    """A target the current code misses: a strict xfail (the method work flips it)."""
    return pytest.mark.xfail(strict=True, reason=reason)


def _source_clip(name: str) -> bo.Clip:
    clip = bo.read(shared(name))
    clip.values = clip.values[:FRAMES]
    return clip


def _motion(clip: bo.Clip) -> Motion:
    return parse_bvh(bo.dumps(clip), "<source>", check_with_bvhio=False)


@pytest.fixture(scope="module")
def expressed():
    """source name -> (source clip, the re-expressed clip, the source as the package reads it)."""
    def make(name):
        src = _source_clip(name)
        return src, ir.re_express(src, seed=0), _motion(src)

    return Cache(make)


@pytest.fixture(scope="module")
def identity_outputs(expressed):
    """(source, method, frames) -> the output onto the identity rig, as written and read back here."""
    def make(key):
        name, method, frames = key
        _, ex, m = expressed[name]
        rig = parse_bvh(ex.text(frames), "rig.bvh", check_with_bvhio=False)
        res = retarget(m, make_target(m, target=rig), options=RetargetOptions(method=method))
        return ir.clip_of(res.motion), res

    return Cache(make)


# ------------------------------------------------------------------------------ the oracle and the builders
@pytest.mark.parametrize("name", ["cmu_02_01_walk.bvh", "bandai_bow_old_001.bvh", "pybvh_test3_60j_mixed_orders.bvh",
                                  "xsens_style_test2_yxz.bvh"])
def test_the_oracle_poses_files_as_bvhio_does(name):
    """The independent FK agrees with bvhio (float32) and with the package (rounding) on real files:
    position channels on every joint (Bandai), mixed rotation orders (60 joints), YXZ (Xsens)."""
    path = shared(name)
    clip = bo.read(path)
    frames = [0, 1, clip.n_frames - 1]
    P = clip.positions(frames)
    names, Q = bvhio_positions(path, frames=frames)
    h = float(np.ptp(P[0], axis=0).max())
    assert np.abs(P[:, [clip.index(n) for n in names]] - Q).max() < 1e-5 * h
    from mocap_retarget.bvh import read_bvh

    assert np.abs(P - read_bvh(path).positions()[frames]).max() < 1e-9 * h


@pytest.mark.parametrize("name", IDENTITY + ["pybvh_test3_60j_mixed_orders.bvh"])
def test_the_re_expressed_clip_is_the_source_in_another_layout(name):
    """The identity rig with its motion: every kept joint, the tips and the split joint where the
    source puts them (the truth the lossless checks compare with), in another layout: renamed,
    rest bones swung (up to 40 degrees), other rotation orders, no fingers, one more spine joint,
    a static root; the text as written reads back to the same poses."""
    src = _source_clip(name)
    ex = ir.re_express(src, seed=0)
    _, P, es = bo.parse(ex.text()).world()
    Ws, Ps, _ = src.world()
    h = ex.height
    kept = [(i, o) for i, o in enumerate(ex.origin) if o is not None]
    assert max(np.abs(P[:, i] - Ps[:, o]).max() for i, o in kept) < 1e-7 * h
    for role, j in ex.sites.items():
        k, off = ex.src_sites[role]
        assert np.abs(es[j] - (Ps[:, k] + np.einsum("fij,j->fi", Ws[:, k], off))).max() < 1e-7 * h, role
    assert sorted(ex.sites) == ["foot_L", "foot_R", "hand_L", "hand_R", "head"]
    clip = ex.clip
    assert clip.names[0] == "J00" and len(set(clip.names)) == len(clip.names)
    assert len(ex.notes["swings"]) >= 10 and max(abs(a) for a in ex.notes["swings"].values()) <= 40.0
    assert len(set(ex.notes["orders"].values())) >= 5
    assert ex.split is not None and ir.split_off_segment(ex, bo.parse(ex.text()), src) < 1e-7
    assert ex.rig("one").n_frames == 1 and ex.rig("none").n_frames == 0


def test_the_vendor_fixtures_are_up_to_date():
    """tests/fixtures/{mixamo55_walk,mixamo55_rig,h36m17_walk}.bvh are what make_rig_fixtures.py
    writes (values to 1e-5: the text is 9 decimals of float arithmetic)."""
    for name, text in make_rig_fixtures.fixtures().items():
        a, b = bo.parse(text), bo.read(FIXTURES / name)
        assert a.names == b.names and a.channels == b.channels and a.n_frames == b.n_frames, name
        assert np.allclose(a.offsets, b.offsets, atol=1e-5) and np.allclose(a.values, b.values, atol=1e-5), (
            f"{name} is stale: run python tests/fixtures/make_rig_fixtures.py")


def test_the_vendor_fixtures_have_their_families_layouts():
    """Mixamo-style: 55 joints named ``mixamorig:``, five fingers of three joints per hand, mixed
    channels (six on the root and the spine, three elsewhere, five rotation orders); video-to-BVH:
    the 17 H36M keypoints as 16 joints and a head End Site, Z-up, no toes, ZXY."""
    mix, rig, h36 = (bo.read(FIXTURES / n) for n in ("mixamo55_walk.bvh", "mixamo55_rig.bvh", "h36m17_walk.bvh"))
    assert len(mix.names) == 55 and all(n.startswith("mixamorig:") for n in mix.names)
    assert sum("Hand" in n and n[-1].isdigit() for n in mix.names) == 30
    assert {len(c) for c in mix.channels} == {3, 6}
    assert len({"".join(c[0] for c in ch if c.endswith("rotation")) for ch in mix.channels}) >= 4
    assert rig.n_frames == 0 and rig.names == mix.names and mix.n_frames >= 60
    assert len(h36.names) == 16 and "Neck" in h36.names and "Head" not in h36.names
    assert len(h36.end_sites) == 5 and not any("Toe" in n for n in h36.names)
    P = h36.positions()
    assert np.all(P[:, h36.index("Neck"), 2] > P[:, h36.index("Hip"), 2])  # Z-up
    assert set(h36.channels[1:]) == {("Zrotation", "Xrotation", "Yrotation")}


# ------------------------------------------------------------------------------ the contact error
def test_key_pairs_are_at_least_three_edges_apart():
    roles = list(kc.KEY_PARENT)
    pairs = kc.key_pairs(roles)
    assert ("wrist_L", "pelvis") not in pairs and ("pelvis", "wrist_L") in pairs
    assert ("wrist_L", "wrist_R") in pairs and ("elbow_L", "knee_R") in pairs and ("hip_L", "wrist_L") in pairs
    for a, b in [("pelvis", "knee_L"), ("hip_L", "hip_R"), ("shoulder_L", "head"), ("knee_L", "toe_L")]:
        assert (a, b) not in pairs and (b, a) not in pairs
    assert ("head", "knee_L") in pairs or ("knee_L", "head") in pairs  # head - pelvis - hip - knee


def test_stature_is_the_head_to_pelvis_to_ankle_path():
    """CMU: Head up to Hips, Hips down to each ankle, the bones as the motion realises them (the
    OFFSETs here); Bandai: the moving Hips link above the pelvis does not count."""
    clip = bo.read(shared("cmu_02_01_walk.bvh"))
    m = _motion(clip)
    keys = kc.key_joints(m)
    L = np.linalg.norm(clip.offsets, axis=1)
    head = sum(L[clip.index(n)] for n in ("LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head"))
    legs = [sum(L[clip.index(s + n)] for n in ("UpLeg", "Leg", "Foot")) + L[clip.index(h)]
            for s, h in (("Left", "LHipJoint"), ("Right", "RHipJoint"))]
    assert kc.stature(clip.positions(), clip.parents, keys) == pytest.approx(head + np.mean(legs), rel=1e-9)
    bow = bo.read(shared("bandai_bow_old_001.bvh"))
    H = kc.stature(bow.positions(), bow.parents, kc.key_joints(_motion(bow)))
    assert 120 < H < 160  # centimetres; the Hips OFFSET (z = -452) is not in it


def test_the_contact_error_is_scale_free_and_counts_what_the_definition_says():
    """The bow on its own skeleton, and twice as big: 0; against an independent count of the
    definition (pairs of key joints three edges apart, frames within 0.1 of the stature) on rotation
    copy onto another rig, the same figure."""
    clip = bo.read(shared("bandai_bow_old_001.bvh"))
    m = _motion(clip)
    keys = kc.key_joints(m)
    P = clip.positions()
    H = kc.stature(P, clip.parents, keys)
    _, err, n = kc.key_contact_error(P, keys, H, 2.0 * P, keys, 2.0 * H)
    assert err < 1e-12 and n > 500
    rig = cc.rig("xsens_style_test2_yxz.bvh")
    res = retarget(m, make_target(m, target=rig), options=RetargetOptions(method="copy"))
    out = ir.clip_of(res.motion)
    Q = out.positions()
    okeys = {r: out.index(res.side.joint_map.pairs[m.skeleton.names[j]]) for r, j in keys.items()}
    Hq = kc.stature(Q, out.parents, okeys)
    # the key-joint tree written out here: edges apart = depth(a) + depth(b) - 2 depth(common ancestor)
    up = {"pelvis": None, "head": "pelvis"}
    for s in "LR":
        up.update({f"hip_{s}": "pelvis", f"knee_{s}": f"hip_{s}", f"ankle_{s}": f"knee_{s}", f"toe_{s}": f"ankle_{s}",
                   f"shoulder_{s}": "pelvis", f"elbow_{s}": f"shoulder_{s}", f"wrist_{s}": f"elbow_{s}"})

    def chain(r):
        return [r] + (chain(up[r]) if up[r] else [])

    total, count = 0.0, 0
    roles = list(keys)
    for i, a in enumerate(roles):
        for b in roles[i + 1:]:
            ca, cb = chain(a), chain(b)
            common = next(r for r in ca if r in cb)
            if ca.index(common) + cb.index(common) < 3:
                continue
            ds = np.linalg.norm(P[:, keys[a]] - P[:, keys[b]], axis=-1) / H
            do = np.linalg.norm(Q[:, okeys[a]] - Q[:, okeys[b]], axis=-1) / Hq
            t = ds < 0.1
            total += float(np.abs(do - ds)[t].sum())
            count += int(t.sum())
    _, err, n = kc.key_contact_error(P, keys, H, Q, okeys, Hq)
    assert n == count and err == pytest.approx(total / count, rel=1e-12) and err > 0.01


def test_the_report_has_the_contact_error_for_the_method_and_the_baseline():
    from mocap_retarget.measures.report import copy_baseline, dumps, make_report

    shared("bandai_bow_old_001.bvh")  # skips where the CC BY-NC file is absent (a clean clone)
    m = cc.source("bandai_bow_old_001.bvh", FRAMES)
    res = retarget(m, make_target(m, target=cc.rig("bvhtoolbox_walk01_exp3.bvh")))
    written = parse_bvh(format_bvh(res.motion), check_with_bvhio=False)
    report = make_report(m, written, res, baseline=copy_baseline(m, res))
    dumps(report)  # JSON, no NaN
    ours, base = report["summary"]["key_contact_error"], report["baseline"]["summary"]["key_contact_error"]
    assert report["summary"]["key_contacts"] > 100 and len(report["per_frame"]["key_contact_error"]) == m.n_frames
    row = cc.measure_pair("bandai_bow_old_001.bvh", "bvhtoolbox_walk01_exp3.bvh", FRAMES)
    assert ours["clip"] == pytest.approx(row["distance_contact"], rel=1e-4)  # the oracle's positions
    assert base["clip"] == pytest.approx(row["copy_contact"], rel=1e-4)
    assert ours["clip"] < base["clip"]


# ------------------------------------------------------------------------------ 1. identity rigs, lossless
def _identity_cases():
    return [pytest.param(name, method, frames, id=f"{name[:-4]}-{method}-{frames}")
            for name in IDENTITY for method in METHODS for frames in ("all", "one", "none")]


@pytest.mark.parametrize("name, method, frames", _identity_cases())
def test_identity_rig_is_lossless(name, method, frames, expressed, identity_outputs):
    """Onto the source's own skeleton re-expressed (rig with all its frames, one, or none), both
    methods: every key joint and the End Site tips of head, hands and feet within 1e-3 of the
    stature of the truth on every frame, in the source's world (the rig shares its up axis).
    Measured at most 2.3e-8 (the split spine bone's first piece aligned, its new joint turned
    onto the source bone: before, 2.3e-2 on PyMO, whose split bone runs from the pelvis)."""
    _, ex, _ = expressed[name]
    out, res = identity_outputs[(name, method, frames)]
    assert np.allclose(res.side.G, np.eye(3))
    err = ir.key_errors(ex, out)
    worst = max(err, key=err.get)
    assert err[worst] <= LOSSLESS, f"{worst}: {err[worst]:.2e} of the stature"


@pytest.mark.parametrize("name, method", [pytest.param(n, m, id=f"{n[:-4]}-{m}") for n in IDENTITY for m in METHODS])
def test_identity_rig_with_its_leaves_swung_is_lossless(name, method):
    """The identity rig with every leaf's End Site swung too (``re_express(..., leaves=True)``:
    the hands, feet and head tips turned up to 40 degrees at rest; CMU's and PyMO's hands have
    fingers in the source, the rig's end in an End Site that stands for the main finger): each
    leaf is aligned on the source point its End Site stands for, so keys and tips stay within
    1e-3 (measured 1.8e-8; 3.2e-3 on CMU's hand tips when a leaf took its parent's alignment)."""
    src = _source_clip(name)
    ex = ir.re_express(src, seed=0, leaves=True)
    m = _motion(src)
    rig = parse_bvh(ex.text("none"), "rig.bvh", check_with_bvhio=False)
    res = retarget(m, make_target(m, target=rig), options=RetargetOptions(method=method))
    out = ir.clip_of(res.motion)
    err = ir.key_errors(ex, out)
    worst = max(err, key=err.get)
    assert err[worst] <= LOSSLESS, f"{worst}: {err[worst]:.2e} of the stature"
    turns = ir.turn_errors(ex, out)
    assert max(turns.values()) <= 0.5, turns


@pytest.mark.parametrize("name, method", [pytest.param(n, m, id=f"{n[:-4]}-{m}") for n in IDENTITY for m in METHODS])
def test_a_split_bones_new_joint_lies_on_the_source_bone(name, method, expressed, identity_outputs):
    """The spine bone split at 0.4 and swung there at rest: the new joint within 1e-3 of the
    stature of the source bone's segment on every frame (measured at most 5e-9; 4.5e-3 to 1.8e-2
    when it kept its parent's rotation)."""
    src, ex, _ = expressed[name]
    out, _ = identity_outputs[(name, method, "none")]
    off = ir.split_off_segment(ex, out, src)
    assert off <= LOSSLESS, f"{off:.2e} of the stature off the segment"


@pytest.mark.parametrize("name, method", [pytest.param(n, m, id=f"{n[:-4]}-{m}") for n in IDENTITY for m in METHODS])
def test_a_twist_the_rig_can_carry_is_carried(name, method, expressed, identity_outputs):
    """World rotations of the key joints and the tip joints (forearm roll, head turn, foot) as
    the truth's, within 0.5 degrees on every frame (measured 0.00; 3.5 degrees on CMU's arms and
    17.7 on PyMO's pelvis when the split bone's chord was aligned)."""
    _, ex, _ = expressed[name]
    out, _ = identity_outputs[(name, method, "none")]
    err = ir.turn_errors(ex, out)
    worst = max(err, key=err.get)
    assert err[worst] <= 0.5, f"{worst}: {err[worst]:.2f} degrees"


# ------------------------------------------------------------------------------ 2. proportions
@pytest.mark.parametrize("name", IDENTITY)
@pytest.mark.parametrize("method", METHODS)
def test_the_proportioned_identity_rig_is_what_scale_gives(name, method, expressed):
    """The identity rig with legs x1.25 and arms x0.85 (no frames) against ``--scale legs=1.25
    --scale arms=0.85`` on the source's skeleton: key joints within 0.02 of the stature on average
    and 0.06 at most (measured at most 0.0012 and 0.0035, PyMO's distance method; the issue's
    0.032 on Bandai is not reproduced by these rigs, 1e-5 here)."""
    src, ex, m = expressed[name]
    rig = parse_bvh(bo.dumps(ir.proportioned(ex, src)), "rig.bvh", check_with_bvhio=False)
    opts = RetargetOptions(method=method)
    res = retarget(m, make_target(m, target=rig), options=opts)
    same = retarget(m, make_target(m, {"legs": 1.25, "arms": 0.85}), options=opts)
    assert res.side.ratio == pytest.approx(1.25, rel=1e-9)
    mean, worst = ir.proportion_errors(ex, ir.clip_of(res.motion), ir.clip_of(same.motion), res.side.G)
    assert mean <= 0.02 and worst <= 0.06, (mean, worst)


# ------------------------------------------------------------------------------ 3. real pairs
@pytest.fixture(scope="module")
def pair_rows():
    def make(pair):
        for n in pair:
            why = cc.absent(n)
            if why:
                pytest.skip(why)
        return cc.measure_pair(pair[0], pair[1], FRAMES * 2)

    return Cache(make)


#: (source, rig) -> the contact error measured on this code (distance / rotation copy, of the
#: stature), where it misses the bar
CONTACT_MISSES = {
    # (PyMO's walk onto the 60-joint file, 0.0147 / 0.0147 = 1.00x, its hands further from the hips
    # than the touch asks: met once stage 10 kept the source's contacts on every key of them,
    # twice the keyframes' rate: 0.0123 against the 0.0137 bar)
    # (1.50x while the map paired the source's knuckles with the rig's carpal links; 0.82x with
    # the rig's fingers taken off: its fingers' touches still pull the wrist from the hip)
    ("mixamo55_walk.bvh", "pybvh_test3_60j_mixed_orders.bvh"): "0.0163 / 0.0165 = 0.99x (1.05x before stage 10's"
                                                                 " contacts pass turned the arms' joints rather "
                                                                 "than only the fingers, 1.07x before its pairs "
                                                                 "out of reach gave way)",
    # (CMU 02_01 with the hands clasped onto Biovision's rig, 0.0091 against the 0.0089 bar, and
    # CMU 02_01 onto Bandai's, 0.0067 against 0.0041, met from the solve's temporal pull: 0.0083
    # and 0.0036)
}
CONTACT_PAIRS = [
    # sustained touches: the Bandai bow, CMU 02_01 with the hands clasped, PyMO with a hand on the hip
    ("bandai_bow_old_001.bvh", "cmu_02_01_walk.bvh"), ("bandai_bow_old_001.bvh", "pybvh_test3_60j_mixed_orders.bvh"),
    ("bandai_bow_old_001.bvh", "mixamo55_rig.bvh"), ("bandai_bow_old_001.bvh", "h36m17_walk.bvh"),
    ("clasp:cmu_02_01_walk.bvh", "bandai_bow_old_001.bvh"), ("clasp:cmu_02_01_walk.bvh", "bvhio_biovision_example.bvh"),
    ("clasp:cmu_02_01_walk.bvh", "xsens_style_test2_yxz.bvh"), ("clasp:cmu_02_01_walk.bvh", "unreal_like:0"),
    ("hip:pymo_av_8walk_xyz.bvh", "cmu_02_01_walk.bvh"), ("hip:pymo_av_8walk_xyz.bvh", "bandai_bow_old_001.bvh"),
    ("hip:pymo_av_8walk_xyz.bvh", "bvhtoolbox_walk01_exp3.bvh"), ("hip:pymo_av_8walk_xyz.bvh", "h36m17_walk.bvh"),
    # walks
    ("cmu_02_01_walk.bvh", "bvhtoolbox_walk01_exp3.bvh"), ("cmu_02_01_walk.bvh", "bandai_bow_old_001.bvh"),
    ("cmu_12_01_walk.bvh", "mixamo55_rig.bvh"),
    ("pymo_av_8walk_xyz.bvh", "bvhio_biovision_example.bvh"), ("pymo_av_8walk_xyz.bvh", "pybvh_test3_60j_mixed_orders.bvh"),
    ("bvhtoolbox_walk01_exp3.bvh", "pymo_av_8walk_xyz.bvh"), ("mixamo55_walk.bvh", "cmu_02_01_walk.bvh"),
    ("mixamo55_walk.bvh", "pybvh_test3_60j_mixed_orders.bvh"), ("h36m17_walk.bvh", "cmu_02_01_walk.bvh"),
    ("h36m17_walk.bvh", "mixamo55_rig.bvh"),
]


def _pair_id(pair):
    return f"{pair[0][:-4]}-onto-{pair[1].replace('.bvh', '')}"


#: pairs that take more than a few seconds (the 60-joint rig's solve with a 55-joint source)
SLOW_PAIRS = {("mixamo55_walk.bvh", "pybvh_test3_60j_mixed_orders.bvh")}


def _pair_marks(p, misses, label=""):
    marks = [miss(f"{label}{misses[p]}")] if p in misses else []
    return marks + ([pytest.mark.slow] if p in SLOW_PAIRS else [])


@pytest.mark.parametrize("pair", [pytest.param(p, marks=_pair_marks(p, CONTACT_MISSES, "contact error "),
                                               id=_pair_id(p)) for p in CONTACT_PAIRS])
def test_contacts_across_rigs(pair, pair_rows):
    """The contact error (key joints, in units of stature) of the distance method at most 0.5x
    rotation copy's + 0.002 on clips with sustained touches, 0.8x + 0.002 on walks."""
    row = pair_rows[pair]
    assert row["contacts"] > 0
    assert row["distance_contact"] <= cc.contact_bar(row), (row["distance_contact"], row["copy_contact"])


#: (source, rig) -> the figure measured on the code before the method work, where a bar is missed
FEET_MISSES = {
    # (H36M onto Bandai's rig, jitter 1.15x, met from the solve's temporal pull: 1.09x; the Bandai
    # bow onto CMU's and H36M's rigs, 1.20x and 1.34x, met from the solve both ways: 0.88x, 0.92x;
    # the 60-joint file onto Xsens's rig and H36M onto it, 1.15x and 1.10x, met from the lock's
    # soft knee: 1.02x, 1.09x; the bow onto the 60-joint file, 1.23x, its hands passing behind the
    # pelvis and back twice, met from stage 10 keeping the sides: 0.97x; H36M onto the 60-joint
    # rig, 1.13x, its left arm swung in and out at the walk's pace by a wrist-hip target the rig
    # does not reach, met from stage 10's pairs out of reach giving way: 1.09x)
}
FEET_PAIRS = [("mixamo55_walk.bvh", "bandai_bow_old_001.bvh"), ("mixamo55_walk.bvh", "h36m17_walk.bvh"),
              ("h36m17_walk.bvh", "bandai_bow_old_001.bvh"), ("h36m17_walk.bvh", "pymo_av_8walk_xyz.bvh"),
              ("cmu_02_01_walk.bvh", "mixamo55_rig.bvh"), ("cmu_02_01_walk.bvh", "h36m17_walk.bvh"),
              ("pymo_av_8walk_xyz.bvh", "unreal_like:0"), ("bvhtoolbox_walk01_exp3.bvh", "h36m17_walk.bvh"),
              ("bandai_bow_old_001.bvh", "cmu_02_01_walk.bvh"), ("pymo_av_8walk_xyz.bvh", "h36m17_walk.bvh"),
              ("bandai_bow_old_001.bvh", "h36m17_walk.bvh"),
              # legs the lock holds nearly straight (the knee's wobble on them, feet.two_bone_ik's soft)
              ("pybvh_test3_60j_mixed_orders.bvh", "xsens_style_test2_yxz.bvh"),
              ("h36m17_walk.bvh", "xsens_style_test2_yxz.bvh"),
              # the bow's hands, which passed behind the pelvis and back (stage 10's sides)
              ("bandai_bow_old_001.bvh", "pybvh_test3_60j_mixed_orders.bvh"),
              ("h36m17_walk.bvh", "pybvh_test3_60j_mixed_orders.bvh")]
RIG_UP = {"h36m17_walk.bvh": "z", "pybvh_test3_60j_mixed_orders.bvh": "z", "unreal_like:0": "z"}


@pytest.mark.parametrize("pair", [pytest.param(p, marks=[miss(FEET_MISSES[p])] if p in FEET_MISSES else [],
                                               id=_pair_id(p)) for p in FEET_PAIRS])
def test_feet_jitter_bones_and_up_axis_across_rigs(pair, pair_rows):
    """Onto the families the shared files lack (and from them): contact skating at most 0.5x
    rotation copy's, jitter at most 1.1x, every rig bone exact (to the written precision), the
    output standing on the rig's up axis (Z for the video-to-BVH and Unreal-like rigs)."""
    row = pair_rows[pair]
    assert row["distance_bone"] < 1e-6
    assert row["rig_legs"] == 2
    assert row["output_up"] == RIG_UP.get(pair[1], "y") == row["rig_up"]
    bars = cc.feet_bars(row)
    assert bars["jitter"], (row["distance_jitter"], row["copy_jitter"])
    if row["copy_skating"] > 0:  # a clip whose feet never slide in either (the bow) has nothing to compare
        assert bars["skating"], (row["distance_skating"], row["copy_skating"])


@pytest.mark.parametrize("pair", sorted(cc.ONE_BODY), ids=_pair_id)
def test_a_rig_of_the_sources_own_body_gets_its_clip_back_with_its_own_sliding(pair, pair_rows):
    """The Unreal-like rig is the Mixamo-style table's bones renamed, A-posed and Z-up, with twist
    leaves, IK bones and a root: mixamo55_walk's own skeleton re-expressed (target 1's identity
    rig). Both methods give the clip as it is: every key joint within 1e-3 of the stature of the
    source's on every frame (the oracle's positions of the written file, turned onto the rig's
    up axis), so its own sliding (CMU 02_01's walk scaled onto other proportions slides) stays:
    skating equal to rotation copy's, the pair's bar instead of 0.5x (``feet_bars``)."""
    src = cc.source(pair[0], FRAMES * 2)
    target = make_target(src, target=cc.rig(pair[1]))
    S = bo.parse(format_bvh(src)).positions()
    keys = kc.key_joints(src)
    h = kc.stature(S, src.skeleton.parents, keys)
    for method in METHODS:
        res = retarget(src, target, options=RetargetOptions(method=method))
        P = bo.parse(format_bvh(res.motion)).positions()
        names = bo.parse(format_bvh(res.motion)).names
        pairs = res.side.joint_map.pairs
        worst = max(float(np.linalg.norm(P[:, names.index(pairs[src.skeleton.names[j]])] - S[:, j] @ res.side.G.T,
                                         axis=-1).max()) for j in keys.values())
        assert worst <= LOSSLESS * h, (method, worst / h)
    row = pair_rows[pair]
    assert row["copy_skating"] > 0.05
    assert cc.feet_bars(row) == {"jitter": True, "skating_as_copy": True}
    assert cc.feet_bars({**row, "distance_skating": 0.5 * row["copy_skating"]})["skating_as_copy"] is False
    other = pair_rows[("mixamo55_walk.bvh", "h36m17_walk.bvh")]
    assert set(cc.feet_bars(other)) == {"jitter", "skating"}


SIDE_PAIRS = [("bandai_bow_old_001.bvh", "h36m17_walk.bvh"), ("bandai_bow_old_001.bvh", "cmu_02_01_walk.bvh"),
              ("bandai_bow_old_001.bvh", "pybvh_test3_60j_mixed_orders.bvh")]


@pytest.mark.parametrize("pair", [pytest.param(p, id=_pair_id(p)) for p in SIDE_PAIRS])
def test_touching_hands_keep_the_sources_side_of_the_body(pair, pair_rows):
    """The bow's hands, held at the pelvis in front of the body, stay in front on the rig: the side
    error (the share of the touching elbows and wrists the output has on the other side of the
    frontal plane, measured on the oracle's positions of the written file) at most 0.05. Without
    stage 10's sides (``refine_on_bones`` without ``up``) it was 1.00 onto H36M's and CMU's rigs
    (the hands behind the back on every frame) and 0.20 onto the 60-joint file."""
    row = pair_rows[pair]
    assert row["side_frames"] > 100
    assert row["distance_side"] <= 0.05, (row["distance_side"], row["copy_side"])


def test_a_walks_elbow_pulled_to_the_hip_keeps_its_side(pair_rows):
    """CMU 12_01's walk onto the 60-joint file: where the contact weight pulls an elbow or a wrist
    to the hip, stage 10 holds its side too (its touch test is the contact weight's range). With
    the sides held only below 0.12 of the scaled distance while the weight pulls until 0.15, 10 of
    the 37 touching joint-frames came out on the other side of the frontal plane (0.27; copy 0.00)."""
    row = pair_rows[("cmu_12_01_walk.bvh", "pybvh_test3_60j_mixed_orders.bvh")]
    assert row["side_frames"] >= 30
    assert row["distance_side"] <= 0.1, (row["distance_side"], row["copy_side"])


def test_the_solve_both_ways_keeps_the_deeper_minimum():
    """The Bandai bow onto H36M's rig, solved only forwards, follows one local minimum of the
    stress until it falls into a deeper one (by more than 15% in two frames; the wrists dip
    towards the pelvis and back); solved both ways onto a rig, no frame's stress falls like that,
    none is above the forward solve's by more than the cut's share, and the output's jitter (the
    oracle's positions of the written file) is below the forward solve's."""
    for n in ("bandai_bow_old_001.bvh", "h36m17_walk.bvh"):
        why = cc.absent(n)
        if why:
            pytest.skip(why)
    src = cc.source("bandai_bow_old_001.bvh", FRAMES * 2)
    target = make_target(src, target=cc.rig("h36m17_walk.bvh"))

    def run(both_ways):
        res = retarget(src, target, options=RetargetOptions(both_ways=both_ways))
        P = bo.parse(format_bvh(res.motion)).positions()
        return res.stress, float(np.linalg.norm(P[2:] - 2 * P[1:-1] + P[:-2], axis=-1).mean())

    both, jitter_both = run(True)  # the default
    forward, jitter_forward = run(False)  # --one-way
    falls = lambda s: (s[2:] / s[:-2]).min()  # noqa: E731
    assert falls(forward) < 0.85
    assert falls(both) > 0.95
    assert np.all(both <= forward * 1.02)
    assert jitter_both < 0.8 * jitter_forward, (jitter_both, jitter_forward)


def test_the_lock_stands_on_the_rigs_floor():
    """A source whose foot is its ankle (H36M) onto a rig with toes (PyMO): the floor the feet
    stage keeps the feet above is where rotation copy's feet are lowest on the rig, not the
    source's ankle height scaled (1.76 where the rig's toes reach -0.26: the body was lifted
    whenever a foot came down: this pair's jitter was 1.17x copy's)."""
    for n in ("h36m17_walk.bvh", "pymo_av_8walk_xyz.bvh"):
        why = cc.absent(n)
        if why:
            pytest.skip(why)
    src = cc.source("h36m17_walk.bvh", FRAMES)
    target = make_target(src, target=cc.rig("pymo_av_8walk_xyz.bvh"))
    copy = retarget(src, target, options=RetargetOptions(method="copy"))
    side = copy.side
    planted = side.feet(planted_feet(src, side.source_info, src.positions(), side.ratio, toes=side.toe_sources()))
    up, pos = side.info.parts.up, copy.motion.positions()
    size = np.ptp(pos @ up)  # the body's height range on the rig
    lowest = floor_level(pos, planted.feet, up)
    assert planted.floor * side.ratio == pytest.approx(lowest, abs=1e-9 * size)
    ankle = side.ratio * floor_level(src.positions(), foot_joints(src.skeleton, side.source_info.parts),
                                     side.source_info.parts.up)
    assert lowest < ankle - 0.02 * size


# ------------------------------------------------------------------------------ 4. round trip
ROUND_TRIPS = [("cmu_02_01_walk.bvh", "bandai_bow_old_001.bvh"), ("pymo_av_8walk_xyz.bvh", "mixamo55_rig.bvh"),
               ("xsens_style_test2_yxz.bvh", "cmu_02_01_walk.bvh"), ("bandai_bow_old_001.bvh", "h36m17_walk.bvh")]
#: the measured miss: posture mean / max, pelvis path mean (of the stature)
ROUND_TRIP_MISSES = {
    ("bandai_bow_old_001.bvh", "h36m17_walk.bvh", "distance"): "posture 0.064 / 0.131, pelvis 0.009, the way back's "
                                                               "pelvis held by the solve's turn guard at its 45 "
                                                               "degrees from rotation copy's on every frame "
                                                               "(0.063 / 0.131 with the guard before stage 10 "
                                                               "kept the contacts on every key, 0.062 / 0.197 "
                                                               "with that pass's first form, 0.089 / 0.177 "
                                                               "with that pass alone; 0.096 / 0.208 before both, "
                                                               "the pelvis turned round; 0.070 / 0.126 "
                                                               "before stage 10's pairs out of reach gave way, the "
                                                               "first leg's contact error unchanged at 0.0284 and "
                                                               "the way back turning the pelvis further, its hip "
                                                               "line 131 degrees off the source's on average "
                                                               "against 84; 0.059 / 0.220 "
                                                               "before stage 10 kept the sides, with the bow's "
                                                               "hands behind the back on the rig): on H36M's "
                                                               "proportions (a forearm 0.72x the source's) the "
                                                               "hands reach the pelvis in front only with the "
                                                               "elbows forward (0.02 of the stature behind the "
                                                               "plane where the source has 0.04), and the way "
                                                               "back keeps the arms so turned",
}


@pytest.mark.parametrize("there, back, method", [
    pytest.param(a, b, m, marks=[miss(ROUND_TRIP_MISSES[(a, b, m)])] if (a, b, m) in ROUND_TRIP_MISSES else [],
                 id=f"{a[:-4]}-{b[:-4]}-{m}") for a, b in ROUND_TRIPS for m in METHODS])
def test_a_round_trip_comes_home(there, back, method):
    """src -> rig -> src (back onto the source's own file): the key joints relative to the pelvis
    within 0.03 of the stature on average and 0.10 at most, the pelvis path within 0.05 on average
    (the distance method's was 0.111 on CMU -> Bandai and 0.078 on PyMO -> Mixamo while the feet
    stage's body shift accumulated; 0.042 and 0.040 high-passed). Rotation copy: posture at most
    0.023 / 0.059 (Bandai onto H36M, whose feet End Sites now stand for the source's toes: its
    sides came back swapped, 0.148 / 0.274)."""
    s, h, keys = _round_trips[(there, back, method)]
    mean, worst, pelvis = ir.posture_errors(s, keys, h, keys, kc.stature(s.positions(), s.parents, keys))
    assert mean <= 0.03 and worst <= 0.10 and pelvis <= 0.05, (mean, worst, pelvis)


def _round_trip(case):
    """(source, home, key joints): the source's clip and the round trip's, read by the oracle."""
    there, back, method = case
    for n in (there, back):
        why = cc.absent(n)
        if why:
            pytest.skip(why)
    src = cc.source(there, 2 * FRAMES)
    opts = RetargetOptions(method=method)
    first = retarget(src, make_target(src, target=cc.rig(back)), options=opts)
    home = retarget(first.motion, make_target(first.motion, target=src), options=opts)
    return ir.clip_of(src), ir.clip_of(home.motion), kc.key_joints(src)


_round_trips = Cache(_round_trip)
#: how far (degrees) the home clip's hip line may turn from the source's: the solve's turn guard
#: (mocap_retarget.method.problem.TURN_LIMIT, 45) and what rotation copy and the fit add to it
#: (1.7 degrees at frame 0 of the Bandai bow's way back from H36M's rig, where the guard holds)
HOME_TURN = 50.0


@pytest.mark.parametrize("there, back", [pytest.param(a, b, id=f"{a[:-4]}-{b[:-4]}") for a, b in ROUND_TRIPS])
def test_the_way_back_keeps_the_pelvis_facing_as_the_source(there, back):
    """src -> rig -> src with the distance method: the home clip's hip line (left hip - right hip,
    the pelvis's heading) within :data:`HOME_TURN` degrees of the source's on every frame. The
    Bandai bow back from H36M's rig had it 131 degrees off on average (159 at most; rotation
    copy: 1.7): the bow's touches with the hips, which H36M's wider pelvis (0.171 of the stature
    between the hips, Bandai's 0.096) cannot all hold, turned the narrow pelvis round, its thighs
    crossed."""
    s, h, keys = _round_trips[(there, back, "distance")]

    def line(P):
        v = P[:, keys["hip_L"]] - P[:, keys["hip_R"]]
        return v / np.linalg.norm(v, axis=-1, keepdims=True)

    turn = np.degrees(np.arccos(np.clip((line(s.positions()) * line(h.positions())).sum(-1), -1.0, 1.0)))
    assert turn.max() <= HOME_TURN, (turn.mean(), turn.max())


# ------------------------------------------------------------------------------ 5. Blender
BLENDER_CASES = {"z-up": ("cmu_02_01_walk.bvh", "h36m17_walk.bvh"), "0-frame": ("pymo_av_8walk_xyz.bvh", "mixamo55_rig.bvh"),
                 "bandai": ("cmu_02_01_walk.bvh", "bandai_bow_old_001.bvh")}


@pytest.mark.slow
@blender
@requires_blender
@pytest.mark.parametrize("case", sorted(BLENDER_CASES))
def test_blender_imports_outputs_with_our_world_positions(case, tmp_path):
    """Distance-method outputs on a Z-up rig (video-to-BVH), a rig file without frames
    (Mixamo-style) and the Bandai layout (position channels on every joint, a moving Hips): Blender's
    importer puts every bone head where the independent FK does, within 1e-4 of the stature."""
    src_name, rig_name = BLENDER_CASES[case]
    for n in (src_name, rig_name):
        why = cc.absent(n)
        if why:
            pytest.skip(why)
    src = cc.source(src_name, 120)
    res = retarget(src, make_target(src, target=cc.rig(rig_name)))
    path = tmp_path / "out.bvh"
    path.write_text(format_bvh(res.motion))
    clip = bo.read(path)
    names, heads = blender_positions(path)
    P = clip.positions()
    keys = {r: clip.index(res.side.joint_map.pairs[src.skeleton.names[j]]) for r, j in kc.key_joints(src).items()
            if src.skeleton.names[j] in res.side.joint_map.pairs}
    H = kc.stature(P, clip.parents, keys)
    assert heads.shape == P.shape
    assert np.abs(heads - P[:, [clip.index(n) for n in names]]).max() <= 1e-4 * H

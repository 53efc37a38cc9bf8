"""Issue #13: a uniform scale gives the scaled clip on any tree, biped or not.

Every fixture of tests/fixtures (the synthetic quadruped with a tail and position channels on
every joint among them) and every shared file: ``--scale all=1.1`` written and read back is 1.1
times the source to the written precision (positions within 1e-5 of the height, bones within
1e-5), with the default options, rotation copy and in both output modes.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REAL_FILES, TESTS, shared

from mocap_retarget.bvh import format_bvh, parse_bvh, read_bvh
from mocap_retarget.rig.parts import leg_length
from mocap_retarget.measures.metrics import bone_error
from mocap_retarget.rig.analysis import analyse
from mocap_retarget.method.options import RetargetOptions
from mocap_retarget.method.pipeline import retarget
from mocap_retarget.rig.target import make_target

FIXTURES = TESTS / "fixtures"
QUADRUPED = FIXTURES / "quadruped_tail.bvh"
SCALE = 1.1


def _clips():
    out = [p.name for p in sorted(FIXTURES.glob("*.bvh")) if p.name not in ("zero_frames.bvh", "single_joint.bvh", "mixamo55_rig.bvh")]
    return out + list(REAL_FILES)


@pytest.mark.parametrize("name", _clips())
def test_uniform_scale_gives_the_scaled_clip(name):
    path = FIXTURES / name if (FIXTURES / name).is_file() else shared(name)
    m = read_bvh(path)
    m.values = m.values[:150]
    info = analyse(m)
    target = make_target(m, {"all": SCALE}, analysis=info)
    src = m.positions()
    height = float(np.ptp(src.reshape(-1, 3), axis=0).max())
    lengths = np.where(info.bones, np.linalg.norm(target.offsets, axis=1), 0.0)
    for opts in (RetargetOptions(), RetargetOptions(mode="positions"), RetargetOptions(method="copy")):
        res = retarget(m, target, options=opts, analysis=info)
        assert res.leg_ratio == pytest.approx(SCALE, rel=1e-12)
        out = parse_bvh(format_bvh(res.motion)).positions()  # as the file holds it
        err = np.abs(out - SCALE * src).max() / (SCALE * height)
        assert err <= 1e-5, f"{opts.mode} {opts.method}: {err:.2e} of the height"
        assert bone_error(out, m.skeleton.parents, lengths, info.bones).max() <= 1e-5


def test_the_quadruped_has_no_legs_and_a_moving_link():
    """The fixture is the case of the issue: no ``legs`` group (no joint has a biped pelvis's three
    children), position channels on every joint, and Hips under a static root carrying the
    motion, a link whose length is no proportion of the body."""
    m = read_bvh(QUADRUPED)
    info = analyse(m)
    assert all(len(c) == 6 for c in m.skeleton.channels)
    assert not info.parts.leg_chains and not info.parts.groups["legs"]
    assert [m.skeleton.names[j] for j in np.flatnonzero(info.moving)] == ["Root", "Hips"]
    assert {"Tail1", "LeftHindFoot", "RightFrontToe"} <= set(m.skeleton.names)
    # the body's size without legs: every bone, not the moving link (its written OFFSET is not
    # what the motion realises, and a target keeps it as written)
    target = make_target(m, {"all": SCALE}, analysis=info)
    src_len = leg_length(m.skeleton, info.parts, info.offsets, info.bones)
    tgt_len = leg_length(m.skeleton, info.parts, target.offsets, info.bones)
    assert tgt_len / src_len == pytest.approx(SCALE, rel=1e-12)
    with_link = leg_length(m.skeleton, info.parts, target.offsets) / leg_length(m.skeleton, info.parts, info.offsets)
    assert abs(with_link - SCALE) > 0.01  # what the ratio was when the link counted

"""Issue #20: a uniform scale scales a clip whose inner joints carry animated translations.

Creature exports (Truebones' quadrupeds) put six channels on every joint and animate the inner
translations; #13's synthetic quadruped kept them static. No such file is vendored, so each is
built here from a permissively licensed one (and from the synthetic quadruped): every non-root
joint gets position channels whose values breathe around its OFFSET (the length by up to 4%, a
sideways drift of 2%), as those exports do. ``--scale all=1.1`` then gives 1.1 times the source's
posture, every joint relative to the root within 1e-6 of the height, for the distance method in
both modes and for rotation copy (the file as written and read back); a body-part scale keeps
the source's animation, each animated bone scaled by its factor.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import TESTS, shared

from mocap_retarget.bvh import format_bvh, parse_bvh, read_bvh
from mocap_retarget.core.motion import Motion
from mocap_retarget.core.skeleton import POSITION_CHANNELS, Skeleton
from mocap_retarget.measures.report import evaluate
from mocap_retarget.rig.analysis import analyse
from mocap_retarget.method.options import RetargetOptions
from mocap_retarget.method.pipeline import retarget
from mocap_retarget.rig.target import make_target

SCALE = 1.1
CLIPS = ["cmu_02_01_walk.bvh", "pybvh_test3_60j_mixed_orders.bvh", "bvhtoolbox_walk01_exp3.bvh",
         "pymo_av_8walk_xyz.bvh", "quadruped_tail.bvh"]


def animated(path, frames: int = 120, seed: int = 0) -> Motion:
    """The clip with position channels on every joint, the inner ones animated (written and read
    back, as a file holds it). Joints of zero length stay where they are (merged joints)."""
    m = read_bvh(path)
    m = Motion(m.skeleton, m.values[:frames].copy(), m.frame_time)
    sk, F = m.skeleton, m.n_frames
    info = analyse(m)
    t = np.arange(F) * m.frame_time
    rng = np.random.default_rng(seed)
    trans = m.local_translations()
    chans, cols = [], []
    for j in range(sk.n_joints):
        rot = tuple(c for c in sk.channels[j] if c.endswith("rotation"))
        chans.append(POSITION_CHANNELS + rot)
        x = trans[:, j].copy()
        off = info.offsets[j]
        L = float(np.linalg.norm(off))
        if sk.parents[j] >= 0 and info.bones[j] and L > 0:
            side = np.cross(off, rng.normal(size=3))
            side *= 0.02 * L / np.linalg.norm(side)
            f1, f2, p1, p2 = rng.uniform(0.4, 1.5, 2).tolist() + rng.uniform(0, 2 * np.pi, 2).tolist()
            x = off * (1 + 0.04 * np.sin(2 * np.pi * f1 * t + p1))[:, None] + np.sin(2 * np.pi * f2 * t + p2)[:, None] * side
        cols.append(np.concatenate([x, m.values[:, sk.rotation_columns(j)]], axis=1))
    sk6 = Skeleton(list(sk.names), sk.parents.copy(), sk.offsets.copy(), chans, dict(sk.end_sites))
    return parse_bvh(format_bvh(Motion(sk6, np.concatenate(cols, axis=1), m.frame_time)))


def _path(name):
    fixture = TESTS / "fixtures" / name
    return fixture if fixture.is_file() else shared(name)


def _relative(p: np.ndarray) -> np.ndarray:
    return p - p[:, :1]


@pytest.mark.parametrize("name", CLIPS)
def test_uniform_scale_scales_animated_inner_translations(name):
    m = animated(_path(name))
    info = analyse(m)
    assert info.animated is not None and info.animated.sum() >= 10  # the case: animated bones
    assert not (info.animated & info.moving).any()
    src = m.positions()
    height = float(np.ptp(src.reshape(-1, 3), axis=0).max())
    target = make_target(m, {"all": SCALE}, analysis=info)
    for opts in (RetargetOptions(), RetargetOptions(mode="positions"), RetargetOptions(method="copy")):
        res = retarget(m, target, options=opts, analysis=info)
        written = parse_bvh(format_bvh(res.motion))
        out = written.positions()
        err = np.abs(_relative(out) - SCALE * _relative(src)).max() / height
        assert err <= 1e-6, f"{opts.method} {opts.mode}: {err:.2e} of the height"
        # the report's bone error measures each animated bone against its frame's target length
        # (to the written precision, six decimals: 1e-5 of the short finger bones, as #13's test)
        assert evaluate(m, written, res)["bone_error"].max() <= 1e-5


@pytest.mark.parametrize("name", ["cmu_02_01_walk.bvh", "quadruped_tail.bvh"])
def test_a_body_part_scale_keeps_the_animation(name):
    """Each animated bone's length, frame by frame, is the source's times its factor (the
    written translation channels), and the distance method keeps the bones as written."""
    m = animated(_path(name))
    info = analyse(m)
    group = "legs" if info.parts.groups.get("legs") else "all"
    factor = 1.3 if group == "legs" else 0.9
    target = make_target(m, {group: factor}, analysis=info)
    scaled = np.isclose(np.linalg.norm(target.offsets, axis=1), factor * np.linalg.norm(info.offsets, axis=1),
                        rtol=1e-12) & info.animated & (np.linalg.norm(info.offsets, axis=1) > 0)
    assert scaled.sum() >= 4
    src_len = np.linalg.norm(m.local_translations()[:, scaled], axis=-1)
    for opts in (RetargetOptions(), RetargetOptions(method="copy")):
        res = retarget(m, target, options=opts, analysis=info)
        written = parse_bvh(format_bvh(res.motion))
        got = np.linalg.norm(written.local_translations()[:, scaled], axis=-1)
        assert np.abs(got / src_len - factor).max() <= 1e-6
        assert evaluate(m, written, res)["bone_error"].max() <= 1e-5


def test_a_file_without_animated_translations_has_none():
    m = read_bvh(shared("cmu_02_01_walk.bvh"))
    assert analyse(m).animated is None
    q = read_bvh(TESTS / "fixtures" / "quadruped_tail.bvh")  # six channels, inner ones static
    assert analyse(q).animated is None

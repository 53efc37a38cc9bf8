"""Touches across rigs (issue #22): while the source holds two joints close, the rig is asked for
the source's distance times the ratio of the statures (``method.problem.Touches``).

* the touch targets are what the solve is given and what the report's distance error judges;
  ``distance_error_own_ratio`` beside it keeps every pair against its own ratio;
* the source's own skeleton (rescaled) poses its problem as before: no touches;
* the pairs that may touch leave out two leg joints and pairs near each other along the tree.
"""

from __future__ import annotations

import numpy as np
import pytest

import cross_rig_cases as cc
from mocap_retarget import make_target
from mocap_retarget.measures.report import OWN_RATIO, evaluate
from mocap_retarget.method.options import RetargetOptions
from mocap_retarget.method.pipeline import retarget
from mocap_retarget.method.problem import TOUCH_RANGE, pose_problem, with_touches
from mocap_retarget.rig.analysis import analyse
from mocap_retarget.rig.sides import target_side

SOURCE, RIG = "hip:pymo_av_8walk_xyz.bvh", "bvhtoolbox_walk01_exp3.bvh"  # a hand held on the hip


@pytest.fixture(scope="module")
def touch_case():
    src = cc.source(SOURCE, 120)
    info = analyse(src)
    target = make_target(src, target=cc.rig(RIG), analysis=info)
    return src, info, target_side(src, info, target, pose_problem), target


def test_a_rig_gets_touches_with_the_ratio_of_the_statures(touch_case):
    src, info, side, target = touch_case
    problem = with_touches(side.problem(), info)
    t = problem.touches
    assert t is not None and side.problem().touches is None  # a new problem; the side's is untouched
    names = src.skeleton.names
    point = {names[j]: int(problem.points.joint_point[k]) for k, j in enumerate(problem.source_joints)}
    hand, hip, pelvis = point["LeftHand"], point["LeftUpLeg"], point["Hips"]
    knee_l, knee_r = point["LeftLeg"], point["RightLeg"]
    assert t.pairs[hand, hip] and t.pairs[hip, hand]
    assert not t.pairs[knee_l, knee_r]  # two legs: the rig's stance
    assert not t.pairs[hand, point["LeftForeArm"]]  # one bone apart: no touch
    # the statures: head -> pelvis -> ankle on each skeleton's own paths
    ankles = [point["LeftFoot"], point["RightFoot"]]
    h = [tau[point["Head"], pelvis] + np.mean([tau[pelvis, a] for a in ankles]) for tau in (problem.tau1, problem.tau2)]
    assert t.ratio == pytest.approx(h[1] / h[0], rel=1e-12)
    assert t.ratio != pytest.approx(problem.ratio[hand, hip], rel=1e-3)  # what the touch changes
    # in touch the stature ratio, well apart the pair's own, a smooth step between
    H = h[0]
    ds = np.array([[0.05 * H], [0.15 * H], [0.5 * H]])
    r = t.target_ratio(problem.ratio[hand, hip], ds, t.pairs[hand, hip], t.scale[hand, hip]).ravel()
    assert r[0] == pytest.approx(t.ratio) and r[2] == pytest.approx(problem.ratio[hand, hip])
    assert min(r[0], r[2]) < r[1] < max(r[0], r[2])
    assert TOUCH_RANGE[0] < TOUCH_RANGE[1]


def test_the_sources_own_skeleton_keeps_its_problem():
    src = cc.source("pymo_av_8walk_xyz.bvh", 40)
    info = analyse(src)
    side = target_side(src, info, make_target(src, {"legs": 1.2, "arms": 0.9}), pose_problem)
    problem = side.problem()
    assert with_touches(problem, info) is problem


def test_the_report_judges_touches_as_the_solve_does_and_keeps_the_own_ratio(touch_case):
    src, info, side, target = touch_case
    res = retarget(src, target, analysis=info)
    m = evaluate(src, res.motion, res)
    assert OWN_RATIO in m and m[OWN_RATIO].shape == m["distance_error"].shape
    assert np.isfinite(m[OWN_RATIO]).all()
    assert not np.allclose(m[OWN_RATIO], m["distance_error"])  # the touching frames differ
    copy = retarget(src, target, options=RetargetOptions(method="copy"), analysis=info)
    assert OWN_RATIO in evaluate(src, copy.motion, copy)
    same = retarget(src, make_target(src, {"legs": 1.2}), analysis=info)
    assert OWN_RATIO not in evaluate(src, same.motion, same)

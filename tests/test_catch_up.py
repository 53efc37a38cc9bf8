"""Issue #20: no toe catch-up at re-plant, at every frame rate.

The measure is the issue's, written here again from the files alone (bvhio's FK of the source and
of the output as written, nothing of the foot lock's own contact detection): a source toe is in
contact when it is within 5% of the leg of its lowest height and moves slower than 0.5 leg
lengths/s (the slower of its steps into and out of the frame); over consecutive frames of contact,
the largest excess of the output toe's horizontal speed (target leg lengths/s) over the source
toe's (source leg lengths/s). CMU 02_01 at its 120 fps and decimated to 60 and 30 fps, on the
Table II rows of each group's extremes: at most 0.05 for the method, contact skating at most half
rotation copy's; the report gives the same figure.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import bvhio_positions, shared

from mocap_retarget.bvh import format_bvh, parse_bvh, read_bvh
from mocap_retarget.core.motion import Motion
from mocap_retarget.measures.report import evaluate
from mocap_retarget.method.options import RetargetOptions
from mocap_retarget.method.pipeline import retarget
from mocap_retarget.rig.target import make_target

ROWS = [("legs", 1.3), ("legs", 0.8), ("spine", 1.6), ("arms", 0.85), ("arms", 1.2)]
TOES, HIPS = ("LeftToeBase", "RightToeBase"), ("LeftUpLeg", "RightUpLeg")


def _leg(names, parents, pos0, top, toe):
    """Rest length from hip to toe along the tree (frame 0's bones)."""
    j, t, length = names.index(toe), names.index(top), 0.0
    while j != t:
        length += float(np.linalg.norm(pos0[j] - pos0[parents[j]]))
        j = parents[j]
    return length


def measure(src_path, out_path, frame_time):
    """(catch-up, contact skating) of an output against its source, Y up, from the files."""
    res = []
    for path in (src_path, out_path):
        names, pos = bvhio_positions(path)
        m = read_bvh(path)  # only the tree (parents by name)
        order = [m.skeleton.index(n) for n in names]
        parents = [names.index(m.skeleton.names[m.skeleton.parents[j]]) if m.skeleton.parents[j] >= 0 else -1
                   for j in order]
        leg = np.mean([_leg(names, parents, pos[0], h, t) for h, t in zip(HIPS, TOES)])
        speed = np.stack([np.linalg.norm(np.diff(pos[:, names.index(t)][:, [0, 2]], axis=0), axis=1)
                          for t in TOES], axis=1) / frame_time / leg
        res.append((pos[:, [names.index(t) for t in TOES], 1], leg, speed))
    (h, leg, vs), (_, _, vo) = res
    slow = np.full(h.shape, np.inf)
    slow[:-1] = vs
    slow[1:] = np.minimum(slow[1:], vs)
    contact = (h - h.min(axis=0) < 0.05 * leg) & (slow < 0.5)
    both = contact[:-1] & contact[1:]
    catch = float(max(0.0, np.where(both, vo - vs, -np.inf).max()))
    return catch, float(vo[both].mean())


@pytest.fixture(scope="module", params=[1, 2, 4], ids=["120fps", "60fps", "30fps"])
def clip(request, tmp_path_factory):
    m = read_bvh(shared("cmu_02_01_walk.bvh"))
    k = request.param
    m = Motion(m.skeleton, m.values[::k].copy(), m.frame_time * k)
    d = tmp_path_factory.mktemp(f"every{k}")
    (d / "src.bvh").write_text(format_bvh(m))
    return read_bvh(d / "src.bvh"), d


@pytest.mark.parametrize("group, factor", ROWS, ids=[f"{g}{f:g}" for g, f in ROWS])
def test_no_catch_up_at_re_plant(clip, group, factor):
    m, d = clip
    target = make_target(m, {group: factor})
    got = {}
    for method in ("distance", "copy"):
        res = retarget(m, target, options=RetargetOptions(method=method))
        path = d / f"{group}{factor:g}_{method}.bvh"
        path.write_text(format_bvh(res.motion))
        got[method] = measure(d / "src.bvh", path, m.frame_time)
        if method == "distance":
            report = evaluate(m, parse_bvh(path.read_text()), res)
            assert abs(report["catch_up_in_contact"] - got[method][0]) <= 1e-4, (report["catch_up_in_contact"], got)
    catch, skating = got["distance"]
    assert catch <= 0.05, f"{1 / m.frame_time:.0f} fps {group} x{factor}: catch-up {catch:.3f} leg/s"
    assert skating <= 0.5 * got["copy"][1], got


def test_the_measure_sees_a_foot_that_rejoins_its_path():
    """A toe held still, then let go mid-contact to catch up 2 cm a frame: the library's measure
    (and this file's) report the excess; the source against itself reports none."""
    from mocap_retarget.measures import metrics as mt

    F, ft, leg = 40, 1 / 60, 1.0
    src = np.zeros((F, 1, 3))
    src[:, 0, 0] = np.linspace(0, 0.1, F)  # a toe sliding 0.15 leg/s, on the floor: in contact
    out = src.copy()
    out[:20, 0, 0] = 0.0  # held
    out[20:, 0, 0] = np.minimum(src[20:, 0, 0], 0.02 * np.arange(1, F - 19))  # catches up
    up = np.array([0.0, 1.0, 0.0])
    contact = mt.toe_contacts(src, [0], up, leg, ft)
    assert contact.all()
    _, worst, frame = mt.catch_up_in_contact(out, src, contact, [0], up, leg, leg, ft)
    assert worst == pytest.approx(0.02 / ft - 0.1 / (F - 1) / ft, rel=1e-9) and 19 <= frame <= 21
    assert mt.catch_up_in_contact(src, src, contact, [0], up, leg, leg, ft)[1] == 0.0

"""Issue #20: jitter at most 1.05x rotation copy's at every frame rate.

The measure is the field's (mean norm of the second difference of every joint's position),
taken off the files as written and read back by ``tests/bvh_oracle.py`` (its own parser and
forward kinematics, nothing of the package's). The rows are those that missed at 30 fps (CMU
02_01 and 12_01 taken every 4th frame of their 120 fps): there the solve's correction of
rotation copy is no longer hidden under the capture's own frame-to-frame noise, and a spine's
middle joint that the distances hardly hold bent back and forth (1.06-1.12x copy's). The same
rows at 60 and 120 fps are checked too, and the temporal pull is what makes the difference
(without it the worst 30 fps row is over the bound), so the test could fail.
"""

from __future__ import annotations

import numpy as np
import pytest
from bvh_oracle import parse
from conftest import shared

from mocap_retarget.bvh import format_bvh, parse_bvh, read_bvh
from mocap_retarget.core.motion import Motion
from mocap_retarget.method.options import RetargetOptions
from mocap_retarget.method.pipeline import retarget
from mocap_retarget.rig.target import make_target

ROWS = [("cmu_02_01_walk.bvh", "spine", 1.4), ("cmu_02_01_walk.bvh", "spine", 1.6),
        ("cmu_02_01_walk.bvh", "arms", 1.2), ("cmu_12_01_walk.bvh", "spine", 1.4),
        ("cmu_12_01_walk.bvh", "spine", 1.6)]
BOUND = 1.05


def _jitter(text: str) -> float:
    """Mean |second difference| of the joints' world positions, read by the oracle (per frame²:
    the ratio of two clips of one rate does not need the units)."""
    p = parse(text).positions()
    return float(np.linalg.norm(p[2:] - 2.0 * p[1:-1] + p[:-2], axis=-1).mean())


def _clip(name: str, every: int) -> Motion:
    m = read_bvh(shared(name))
    return parse_bvh(format_bvh(Motion(m.skeleton, m.values[::every].copy(), m.frame_time * every)))


def _ratio(m: Motion, group: str, factor: float, **options) -> float:
    target = make_target(m, {group: factor})
    out = retarget(m, target, options=RetargetOptions(n_jobs=1, **options)).motion
    copy = retarget(m, target, options=RetargetOptions(method="copy")).motion
    return _jitter(format_bvh(out)) / _jitter(format_bvh(copy))


@pytest.mark.parametrize("every", [4, 2, 1], ids=["30fps", "60fps", "120fps"])
@pytest.mark.parametrize("name, group, factor", ROWS, ids=[f"{n[4:9]}-{g}{f:g}" for n, g, f in ROWS])
def test_jitter_within_bound_of_rotation_copy(name, group, factor, every):
    ratio = _ratio(_clip(name, every), group, factor)
    assert ratio <= BOUND, ratio


def test_the_temporal_pull_is_what_holds_the_30fps_rows():
    """Without the solve's pull towards the previous frame's correction the worst row misses."""
    m = _clip("cmu_02_01_walk.bvh", 4)
    assert _ratio(m, "spine", 1.6, temporal=0.0) > BOUND >= _ratio(m, "spine", 1.6)

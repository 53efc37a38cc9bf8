"""What a run computes and holds (issue 24), by structure, never by time.

* ``retarget --quiet`` without ``--report`` or ``--plot`` measures nothing: it imports neither
  matplotlib nor scipy (nor bvhio, numba, numpy.ma, json, tempfile or the report; on the
  source's own skeleton, nor the rig's joint map, alignment or refinement), and writes the same
  file as a run that measures;
* the stages that run block by block of frames (forward kinematics, the fit, the feet's IK, the
  Gaussian filter, the writer) give the same bytes with tiny blocks as with the default ones;
* memory per frame does not hold an (F, n, n) array of the points' pairs: the traced peak of
  ``retarget()`` grows with the clip by far less than one such array would.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tracemalloc

import numpy as np
import pytest
from conftest import ROOT, shared

from mocap_retarget.bvh import format_bvh, read_bvh

#: what a --quiet conversion (nothing measured) must not import
NOT_IMPORTED = ("matplotlib", "scipy", "bvhio", "numba", "mocap_retarget.measures.report",
                "mocap_retarget.measures.metrics", "mocap_retarget.rig.joint_map", "mocap_retarget.rig.alignment",
                "mocap_retarget.method.refine", "numpy.ma", "json", "tempfile")
#: what a --quiet conversion onto another family's rig must not import (it needs the joint map,
#: the alignment and the refinement)
NOT_IMPORTED_CROSS = ("matplotlib", "scipy", "bvhio", "numba", "mocap_retarget.measures.report",
                      "mocap_retarget.measures.metrics", "numpy.ma", "json", "tempfile")

_PROBE = """
import sys
from mocap_retarget.cli.commands import main
code = main(sys.argv[1:])
modules = sorted(sys.modules)
import json
print(json.dumps({"code": code, "modules": modules}))
"""


def _probe(*args) -> dict:
    r = subprocess.run([sys.executable, "-c", _PROBE, *map(str, args)], capture_output=True, text=True,
                       cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("method", ["distance", "copy"])
def test_quiet_run_imports_no_measure_no_plot(tmp_path, method):
    out = _probe("retarget", shared("cmu_02_01_walk.bvh"), "-o", tmp_path / "o.bvh", "--scale", "legs=1.3",
                 "--quiet", "--method", method)
    assert out["code"] == 0
    # on the JIT path (no AOT extension, or MOCAP_RETARGET_JIT=1 as in CI's second run) the kernels
    # are numba's own: there numba is imported by design, and numba imports scipy (its LAPACK
    # bindings), and they numpy.ma, json and tempfile
    from mocap_retarget import _jit

    jit_only = ("numba", "scipy", "numpy.ma", "json", "tempfile")
    banned = NOT_IMPORTED if _jit.aot_module() is not None else tuple(n for n in NOT_IMPORTED if n not in jit_only)
    loaded = [m for m in out["modules"] if any(m == n or m.startswith(n + ".") for n in banned)]
    assert loaded == []
    assert read_bvh(tmp_path / "o.bvh").n_frames == read_bvh(shared("cmu_02_01_walk.bvh")).n_frames


@pytest.mark.parametrize("args", [["--method", "distance"], ["--method", "copy"], ["--mode", "positions"]])
def test_quiet_run_onto_another_rig_imports_no_measure(tmp_path, args):
    """numpy.ma (the first np.unique, np.percentile or np.median imports it) stays out as well:
    mocap_retarget.core.arrays gives those values."""
    out = _probe("retarget", shared("cmu_02_01_walk.bvh"), "-o", tmp_path / "o.bvh", "--target",
                 shared("pymo_av_8walk_xyz.bvh"), "--quiet", *args)
    assert out["code"] == 0
    from mocap_retarget import _jit

    jit_only = ("numba", "scipy", "numpy.ma", "json", "tempfile")  # (the JIT path: as above)
    banned = (NOT_IMPORTED_CROSS if _jit.aot_module() is not None
              else tuple(n for n in NOT_IMPORTED_CROSS if n not in jit_only))
    loaded = [m for m in out["modules"] if any(m == n or m.startswith(n + ".") for n in banned)]
    assert loaded == []
    assert "mocap_retarget.rig.joint_map" in out["modules"]  # the path onto another rig was taken


def test_a_report_still_measures(tmp_path):
    """--report brings the measures (and only then)."""
    out = _probe("retarget", shared("cmu_02_01_walk.bvh"), "-o", tmp_path / "o.bvh", "--scale", "legs=1.3",
                 "--quiet", "--report", tmp_path / "r.json")
    assert "mocap_retarget.measures.report" in out["modules"]
    assert json.loads((tmp_path / "r.json").read_text())["summary"]["frames"] == 343


@pytest.mark.parametrize("args", [["--scale", "legs=1.3"], ["--scale", "spine=1.6", "--mode", "positions"],
                                  ["--scale", "arms=0.85", "--method", "copy"]])
def test_quiet_writes_what_a_measured_run_writes(tmp_path, args):
    src = shared("cmu_12_01_walk.bvh")
    a, b = tmp_path / "a.bvh", tmp_path / "b.bvh"
    for out, extra in ((a, []), (b, ["--report", str(tmp_path / "r.json")])):
        r = subprocess.run([sys.executable, "-m", "mocap_retarget", "retarget", str(src), "-o", str(out), "--quiet",
                            *args, *extra], capture_output=True, text=True, cwd=ROOT, timeout=300)
        assert r.returncode == 0, r.stderr
    assert a.read_bytes() == b.read_bytes()


def _tiled(name: str, frames: int):
    from mocap_retarget.core.motion import Motion

    m = read_bvh(shared(name))
    reps = -(-frames // m.n_frames)
    return Motion(m.skeleton, np.concatenate([m.values] * reps)[:frames], m.frame_time)


def test_tiny_blocks_give_the_same_bytes(monkeypatch):
    """Every stage that runs block by block of frames, with blocks of 256 frames (FK, fit, the
    feet's IK, Euler angles), the Gaussian filter in blocks of 4096 frames of its smallest, and the
    writer 64 frames at a time: the same file as the default blocks."""
    from mocap_retarget.bvh import writer
    from mocap_retarget.core import motion as motion_mod
    from mocap_retarget.method.pipeline import retarget
    from mocap_retarget.rig.target import make_target

    m = _tiled("cmu_02_01_walk.bvh", 5000)  # two threads, several blocks and filter blocks
    target = make_target(m, scales={"legs": 1.3})
    ref = format_bvh(retarget(m, target).motion)
    monkeypatch.setattr(motion_mod, "BLOCK_BYTES", 72 * m.skeleton.n_joints * motion_mod.MIN_BLOCK)
    monkeypatch.setattr(writer, "BLOCK_BYTES", 8 * m.skeleton.n_channels * 64)
    assert len(motion_mod.frame_blocks(m.n_frames, m.skeleton.n_joints, n_jobs=2)) > 8
    assert format_bvh(retarget(m, target).motion) == ref


def test_streamed_file_is_format_bvh(tmp_path, monkeypatch):
    """write_bvh writes block by block: the bytes of format_bvh."""
    from mocap_retarget.bvh import write_bvh, writer

    m = _tiled("cmu_02_01_walk.bvh", 3000)
    monkeypatch.setattr(writer, "BLOCK_BYTES", 8 * m.skeleton.n_channels * 100)
    write_bvh(m, tmp_path / "a.bvh")
    assert (tmp_path / "a.bvh").read_bytes() == format_bvh(m).encode()


def test_gaussian_blocks_reflect_as_the_whole_clip():
    """The filter's blocks (edges reflected at the clip's ends only) give the sums over the whole
    padded clip."""
    from mocap_retarget.core.filters import gaussian_smooth

    rng = np.random.default_rng(7)
    x = rng.normal(size=(9000, 4, 3))
    for sigma in (0.7, 3.0, 40.0):
        r = int(round(3 * sigma))
        k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
        k /= k.sum()
        padded = np.concatenate([x[r:0:-1], x, x[-2:-r - 2:-1]], axis=0)
        want = np.zeros_like(x)
        for i, w in enumerate(k):
            want += w * padded[i:i + x.shape[0]]
        assert np.array_equal(gaussian_smooth(x, sigma), want)


def _traced_peak(motion) -> int:
    from mocap_retarget.method.pipeline import retarget
    from mocap_retarget.rig.target import make_target

    target = make_target(motion, scales={"legs": 1.3, "arms": 0.9})
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        result = retarget(motion, target)
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    assert result.converged.mean() > 0.99
    return peak


def test_memory_per_frame_holds_no_pair_matrices():
    """A 60-joint clip (60 points, 1770 pairs): the traced peak of retarget() grows from 2400 to
    4800 frames by less than half of one (F, n, n) float64 array of those 2400 frames (27.6 MB), and
    by less than 40 (F, J, 3) arrays of them (the clip, the solve's and fit's arrays, with room)."""
    a, b = _tiled("pybvh_test3_60j_mixed_orders.bvh", 2400), _tiled("pybvh_test3_60j_mixed_orders.bvh", 4800)
    n = a.skeleton.n_joints
    grow = _traced_peak(b) - _traced_peak(a)
    frames = b.n_frames - a.n_frames
    assert grow < 0.5 * frames * n * n * 8
    assert grow < 40 * frames * n * 3 * 8

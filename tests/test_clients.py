"""Output checked by real clients (issue #4): Blender, bvhio and pybvh read what we write.

A matrix of retarget runs (rotations and positions modes; four real sources cut to 60 frames,
two fixtures; group scales, a bone scale, ``--target``, rotation copy, and a retarget of a
retarget) is written once per session. Then:

* Blender 3.4's own BVH importer (headless, tests/blender_support.py) imports every output and
  its bone heads match the project's FK of the written file, ``read_bvh(out).positions()``, to
  1e-4 of the skeleton height on every frame;
* bvhio (``readAsHierarchy`` + ``loadPose`` + ``PositionWorld``) gives the same world positions;
* pybvh (``read_bvh_file`` + ``joint_positions``) too, where the layout is one it supports (it
  rejects position channels on non-root joints: positions-mode outputs and Bandai's layout);
* an output fed back as a source retargets again.

The largest differences seen are printed (``pytest -s``) and asserted.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from blender_support import blender, blender_positions, requires_blender
from conftest import TESTS, absent_reason, bvhio_positions, real_path

from mocap_retarget.bvh import read_bvh
from mocap_retarget.cli.jobs import run_retarget

N_FRAMES = 60
BLENDER_REL_TOL = 1e-4  # of the skeleton height, on every frame and joint
ORACLE_REL_TOL = 1e-5  # bvhio and pybvh (bvhio computes in float32)

# name: (source, options for run_retarget); a source "out:NAME" is the output of run NAME
RUNS = {
    "cmu_legs130_rot": ("cmu_02_01_walk.bvh", dict(scales={"legs": "1.3"})),
    "cmu_legs130_pos": ("cmu_02_01_walk.bvh", dict(scales={"legs": "1.3"}, mode="positions")),
    "cmu_to_cmu12_rot": ("cmu_02_01_walk.bvh", dict(target_path="cmu_12_01_walk.bvh")),
    "cmu_to_cmu12_pos": ("cmu_02_01_walk.bvh", dict(target_path="cmu_12_01_walk.bvh", mode="positions")),
    "cmu_copy_arms085": ("cmu_02_01_walk.bvh", dict(scales={"arms": "0.85"}, method="copy")),
    "bandai_arms085_rot": ("bandai_bow_old_001.bvh", dict(scales={"arms": "0.85"})),
    "bandai_arms085_pos": ("bandai_bow_old_001.bvh", dict(scales={"arms": "0.85"}, mode="positions")),
    "mixed60_spine120_rot": ("pybvh_test3_60j_mixed_orders.bvh", dict(scales={"spine": "1.2"})),
    "mixed60_spine120_pos": ("pybvh_test3_60j_mixed_orders.bvh", dict(scales={"spine": "1.2"}, mode="positions")),
    "xsens_legs090_rot": ("xsens_style_test2_yxz.bvh", dict(scales={"legs": "0.9"}, bone_scales={})),
    "xsens_legs090_pos": ("xsens_style_test2_yxz.bvh", dict(scales={"legs": "0.9"}, mode="positions")),
    "six_channels_arms120_rot": ("fixture:six_channels_child_moves.bvh", dict(scales={"arms": "1.2"})),
    "z_up_forearm150_pos": ("fixture:z_up.bvh", dict(bone_scales={"LeftForeArm": "1.5"}, mode="positions")),
    # a retargeted file fed back as a source
    "again_rot": ("out:cmu_legs130_rot", dict(scales={"arms": "1.2"})),
    "again_pos": ("out:bandai_arms085_pos", dict(scales={"legs": "1.1"})),
}

MAX_DIFF: dict[str, dict[str, tuple[float, float]]] = {"blender": {}, "bvhio": {}, "pybvh": {}}


def cut_frames(src: Path, dst: Path, n: int) -> Path:
    """``src`` with only its first ``n`` frame lines (``Frames:`` rewritten), bytes otherwise kept."""
    lines = src.read_bytes().splitlines(keepends=True)
    k = next(i for i, ln in enumerate(lines) if re.match(rb"\s*frames:", ln, re.IGNORECASE))
    t = next(i for i in range(k + 1, len(lines)) if lines[i].strip())
    rows = [i for i in range(t + 1, len(lines)) if lines[i].strip()]
    if len(rows) > n:
        lines = lines[:k] + [re.sub(rb"(?i)(frames:\s*)\d+", rb"\g<1>%d" % n, lines[k])] + lines[k + 1:rows[n - 1] + 1]
    dst.write_bytes(b"".join(lines))
    return dst


@pytest.fixture(scope="session")
def outputs(tmp_path_factory) -> dict[str, Path | str]:
    """Run the whole matrix once (through the same function the command line calls): each run's
    output, or why it could not run (a real file kept out of the repository is absent)."""
    work = tmp_path_factory.mktemp("clients")
    out: dict[str, Path | str] = {}

    def source(spec: str) -> Path | str:
        if spec.startswith("out:"):
            return out[spec[4:]]
        if spec.startswith("fixture:"):
            return TESTS / "fixtures" / spec[8:]
        path = real_path(spec)
        if path is None:
            return absent_reason(spec)
        cut = work / f"src_{spec}"
        return cut if cut.is_file() else cut_frames(path, cut, N_FRAMES)

    for name, (src, opts) in RUNS.items():
        opts = dict(opts)
        inputs = [source(src)] + ([source(opts["target_path"])] if opts.get("target_path") else [])
        absent = [x for x in inputs if isinstance(x, str)]
        if absent:
            out[name] = absent[0]
            continue
        if opts.get("target_path"):
            opts["target_path"] = str(inputs[1])
        dst = work / f"{name}.bvh"
        report = run_retarget(str(inputs[0]), str(dst), **opts)
        assert report["frames"] == read_bvh(inputs[0]).n_frames
        out[name] = dst
    return out


def output(outputs: dict[str, Path | str], name: str) -> Path:
    """The output of run ``name``; skips the test with the reason when the run could not run."""
    got = outputs[name]
    if isinstance(got, str):
        pytest.skip(got)
    return got


def _height(motion) -> float:
    """Skeleton height: the largest extent of the rest pose (as the motion realises the offsets)."""
    rest = motion.skeleton.rest_positions(motion.realised_offsets())
    return float(np.ptp(rest, axis=0).max())


def _ours(path: Path):
    motion = read_bvh(path)
    return motion, motion.positions(), _height(motion)


def _compare(kind: str, name: str, names: list[str], theirs: np.ndarray, path: Path, rel_tol: float):
    motion, pos, height = _ours(path)
    assert sorted(names) == sorted(motion.skeleton.names), f"{kind} sees other joints in {name}"
    assert theirs.shape == pos.shape, f"{kind}: shape {theirs.shape} != {pos.shape}"
    idx = [motion.skeleton.index(n) for n in names]
    err = float(np.abs(theirs - pos[:, idx]).max())
    MAX_DIFF[kind][name] = (err, err / height)
    assert err <= rel_tol * height, f"{kind} vs our FK on {name}: {err:.3g} (height {height:.4g}, {err / height:.2e})"


@pytest.fixture(scope="session")
def blender_imports(outputs) -> dict:
    """Blender's import of every output, two Blender processes at a time (about 1.5 s each)."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {name: pool.submit(blender_positions, path) for name, path in outputs.items()
                   if isinstance(path, Path)}
        return {name: f.result() for name, f in futures.items()}


@blender
@requires_blender
@pytest.mark.parametrize("name", list(RUNS))
def test_blender_imports_every_output(name, outputs, blender_imports):
    path = output(outputs, name)
    names, heads = blender_imports[name]
    _compare("blender", name, names, heads, path, BLENDER_REL_TOL)


@pytest.mark.parametrize("name", list(RUNS))
def test_bvhio_reads_every_output(name, outputs):
    path = output(outputs, name)
    names, heads = bvhio_positions(path)
    _compare("bvhio", name, names, heads, path, ORACLE_REL_TOL)


def _pybvh_supports(motion) -> bool:
    sk = motion.skeleton
    return not any(sk.has_position_channels(j) for j in range(1, sk.n_joints))


@pytest.mark.parametrize("name", list(RUNS))
def test_pybvh_reads_every_output(name, outputs):
    pybvh = pytest.importorskip("pybvh")
    path = output(outputs, name)
    motion = read_bvh(path)
    if not _pybvh_supports(motion):
        with pytest.raises(Exception):  # pybvh's documented limitation, not ours: nothing to compare
            pybvh.read_bvh_file(str(path), world_up="+y")
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        b = pybvh.read_bvh_file(str(path), world_up="+y")
    _compare("pybvh", name, list(b.joint_names), np.asarray(b.joint_positions()), path, ORACLE_REL_TOL)


def test_retarget_of_a_retarget_is_consistent(outputs):
    """Feeding an output back with scale 1 changes (nearly) nothing, and the runs that took an
    output as their source kept its joints and frames."""
    again = output(outputs, "again_rot")
    first = read_bvh(output(outputs, "cmu_legs130_rot"))
    second = read_bvh(again)
    assert second.skeleton.names == first.skeleton.names and second.n_frames == first.n_frames
    tmp = again.with_name("identity.bvh")
    run_retarget(str(output(outputs, "cmu_legs130_rot")), str(tmp))
    same = read_bvh(tmp)
    h = _height(first)
    assert np.abs(same.positions() - first.positions()).max() < 0.02 * h
    np.testing.assert_allclose(same.skeleton.bone_lengths(), first.skeleton.bone_lengths(), rtol=1e-9, atol=1e-9)


def test_report_max_differences(outputs):
    """Print the largest differences seen (runs last in this module: run with -s to see them)."""
    for kind, diffs in MAX_DIFF.items():
        if diffs:
            worst = max(diffs, key=lambda k: diffs[k][1])
            print(f"\n{kind}: {len(diffs)} outputs, largest difference {diffs[worst][0]:.3g} "
                  f"({diffs[worst][1]:.2e} of height) on {worst}")

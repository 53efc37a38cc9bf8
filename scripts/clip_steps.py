"""The figures of the clip's own steps (--frames, --fps, --mirror, --in-place, --root-motion), and
why --frames and --fps are taken of the output rather than of the solve's input.

    python scripts/clip_steps.py

Every figure is measured on files as written, with the tests' independent reader and forward
kinematics (tests/ops_support.py: the text split by hand, rotations by scipy), as tests/test_ops.py
asserts them; each is a fraction of the stature (head -> pelvis -> ankle path length) unless said.
On CMU 02_01, 12_01 and 01_01 (120 frames/s), PyMO's walk (its sides mirror images) and, where the
shared folder has it, Bandai's bow (a floor root; CC BY-NC, not in the repository), each
retargeted onto legs 30% longer.

The second table puts the design in use (the solve over the source's frames at its own rate, the
range and the rate taken of its output) beside the one the issue suggests first (the source cut
or resampled, then solved): agreement with the full run, and the solve's seconds.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
import ops_support as ind  # noqa: E402
from real_files import absent_reason, real_path  # noqa: E402

import mocap_retarget as mr  # noqa: E402
from mocap_retarget.bvh import write_bvh  # noqa: E402

UP = np.array([0.0, 1.0, 0.0])
CMU_NAMES = dict(hips=("LeftUpLeg", "RightUpLeg"), toes=("LeftToeBase", "RightToeBase"), ankle="LeftFoot",
                 key=["Hips", "Head"] + [f"{s}{p}" for s in ("Left", "Right")
                                         for p in ("UpLeg", "Leg", "Foot", "ToeBase", "Arm", "ForeArm", "Hand")])
FILES = {
    "cmu_02_01_walk.bvh": dict(CMU_NAMES, frames=(20, 150)),
    "cmu_12_01_walk.bvh": dict(CMU_NAMES, frames=(100, 300)),
    "cmu_01_01_jumps_long.bvh": dict(CMU_NAMES, frames=(500, 1000)),
    "pymo_av_8walk_xyz.bvh": dict(CMU_NAMES, frames=(300, 600)),
    "bandai_bow_old_001.bvh": dict(hips=("UpperLeg_L", "UpperLeg_R"), toes=("Toes_L", "Toes_R"), ankle="Foot_L",
                                   frames=(30, 120),
                                   key=["Hips", "Head"] + [f"{p}_{s}" for s in "LR" for p in (
                                       "UpperLeg", "LowerLeg", "Foot", "Toes", "UpperArm", "LowerArm", "Hand")]),
}


def written(folder: Path, motion: mr.Motion, label: str) -> ind.Clip:
    path = folder / f"{label}.bvh"
    write_bvh(motion, path)
    return ind.read(path)


def retarget(motion: mr.Motion, **steps) -> mr.Motion:
    """``motion`` onto legs 30% longer, with the clip's steps."""
    return mr.retarget(motion, mr.make_target(motion, {"legs": 1.3}), options=mr.RetargetOptions(**steps)).motion


def figures(name: str, folder: Path) -> tuple[dict, dict]:
    spec = FILES[name]
    src = mr.read_bvh(real_path(name))
    plain = retarget(src)
    full = written(folder, plain, "plain")
    H = ind.stature(full, "Head", "Hips", spec["ankle"])
    rate = round(1 / full.frame_time)
    pos = ind.positions(full)
    out: dict = {}
    low = written(folder, retarget(src, fps=30), "fps")
    s = np.arange(low.n_frames) * rate / 30
    out["--fps 30: median key-joint distance from the full-rate run"] = float(np.median(
        ind.key_errors(full, ind.positions(low), ind.at_times(pos, s), spec["key"], H)))
    a, b = spec["frames"]
    part = written(folder, retarget(src, frames=(a, b)), "frames")
    out[f"--frames {a}:{b}: largest key-joint distance from the full run's frames"] = float(
        ind.key_errors(full, ind.positions(part), pos[a:b], spec["key"], H).max())
    still = written(folder, retarget(src, in_place=True), "in_place")
    f = ind.in_place_figures(full, still, "Hips", UP, H)
    out["--in-place: pelvis's horizontal drift / height change / posture change"] = (
        f"{f['drift']:.1e} / {f['height']:.1e} / {f['posture']:.1e}")
    game = written(folder, retarget(src, root_motion=True), "root_motion")
    f = ind.root_motion_figures(full, game, "Hips", spec["hips"], spec["toes"], UP, H)
    out["--root-motion: root's height spread / from the floor / from the pelvis (horizontal)"] = (
        f"{f['height']:.1e} / {f['floor']:.1e} / {f['follow']:.3f}")
    out["--root-motion: other joints moved / facing (median degrees) / yaw wobble over the hips'"] = (
        f"{f['others']:.1e} / {f['facing']:.1f} / {f['wobble']:.3f}")
    source = ind.read(real_path(name))
    mirrored = written(folder, mr.mirror(src), "mirror")
    f = ind.mirror_figures(source, mirrored, "Hips", spec["hips"], UP, ind.stature(source, "Head", "Hips",
                                                                                   spec["ankle"]))
    out["--mirror (alone): from the other side's reflection / own reflection / pelvis path"] = (
        f"{f['swapped']:.1e} / {f['kept']:.2f} / {f['path']:.1e}")
    bones = []
    for label, clip in (("plain", full), ("fps", low), ("frames", part), ("in_place", still), ("root", game),
                        ("mirror", mirrored)):
        ref = ind.bone_lengths(full, pos)[0]
        got = ind.bone_lengths(clip, ind.positions(clip))
        keep = [j for j in range(1, len(full.names)) if ref[j] > 1e-9 * ref.max() and full.names[j] != "Hips"]
        cols = [clip.index(full.names[j]) for j in keep]
        want = ref[keep] if label != "mirror" else ind.bone_lengths(source, ind.positions(source))[0, keep]
        bones.append(np.abs(got[:, cols] / want - 1).max())
    out["bones, largest relative error over the six outputs"] = f"{max(bones):.1e}"

    design: dict = {}
    first = written(folder, retarget(mr.resample(src, 30)), "fps_first")
    design["--fps 30, solved at 30 frames/s: median key-joint distance"] = float(np.median(
        ind.key_errors(full, ind.positions(first), ind.at_times(pos, s), spec["key"], H)))
    cut_first = written(folder, retarget(mr.cut(src, a, b)), "frames_first")
    err = ind.key_errors(full, ind.positions(cut_first), pos[a:b], spec["key"], H)
    design[f"--frames {a}:{b}, solved alone: largest key-joint distance"] = float(err.max())
    rel = ind.in_place_figures(ind.Clip(full.names, full.parents, full.offsets, full.channels, full.values[a:b],
                                        full.frame_time), cut_first, "Hips", UP, H)["posture"]
    design[f"--frames {a}:{b}, solved alone: largest posture change (relative to the pelvis)"] = rel
    return out, design


def seconds(name: str = "cmu_01_01_jumps_long.bvh", repeat: int = 3) -> tuple[float, float]:
    """Best of ``repeat`` wall times of a retarget to 30 frames/s of a long clip (2,752 frames at
    120 frames/s): solved at 30 frames/s, and at the source's rate then resampled (this design)."""
    src = mr.read_bvh(real_path(name))
    retarget(mr.cut(src, 0, 300))  # the kernels loaded
    times = []
    for make in (lambda: retarget(mr.resample(src, 30)), lambda: retarget(src, fps=30)):
        best = np.inf
        for _ in range(repeat):
            t = time.perf_counter()
            make()
            best = min(best, time.perf_counter() - t)
        times.append(best)
    return times[0], times[1]


def main() -> int:
    first, after = seconds()
    print(f"cmu_01_01_jumps_long.bvh (2752 frames) to 30 frames/s, legs +30%: solved at 30 frames/s {first:.2f} s, "
          f"at 120 then resampled {after:.2f} s ({after / first:.1f}x)\n")
    for name in FILES:
        if real_path(name) is None:
            print(f"{name}: skipped ({absent_reason(name)})\n")
            continue
        with tempfile.TemporaryDirectory() as d:
            out, design = figures(name, Path(d))
        print(f"{name} (legs +30%)")
        for table in (out, design):
            for k, v in table.items():
                print(f"  {k:<92} {v:.2e}" if isinstance(v, float) else f"  {k:<92} {v}")
            print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Time ``mocap-retarget preview`` on a 600-frame clip (every frame drawn), as a user runs it.

    python scripts/bench_preview.py [--width 960] [--view persp] [--repeat 1] [--mp4]

The clip: the real CMU 01_01 jumps (120 fps) taken every 4th frame, 600 frames at 30 fps, so
that the GIF (at most 50 fps) shows all 600 (tests/data/); without it, the sample walk at 30 fps
repeated to 600 frames. It is retargeted with ``--scale legs=1.3`` (not timed), then each row is
one fresh ``mocap-retarget preview`` process timed from start to exit (interpreter start,
imports, reading both files, rotation copy, projection, drawing, encoding, the rename).
``--mp4`` adds an MP4 row when ffmpeg is on PATH.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from real_files import real_path  # noqa: E402  (tests/data/, then the shared folder)
FRAMES = 600


def make_clip(path: Path) -> str:
    """Write the 600-frame, 30 fps clip to ``path``; returns where it comes from."""
    import numpy as np
    from mocap_retarget import Motion, read_bvh, write_bvh

    cmu = real_path("cmu_01_01_jumps_long.bvh")
    if cmu is not None:
        m = read_bvh(cmu)
        values, step, origin = m.values[::4][:FRAMES], 4, f"{cmu.name}, every 4th frame"
    else:
        m = read_bvh(ROOT / "data" / "table1_walk.bvh")
        half = m.values[::2]
        values = np.concatenate([half] * (FRAMES // len(half) + 1))[:FRAMES]
        step, origin = 2, "table1_walk.bvh at 30 fps, repeated"
    write_bvh(Motion(m.skeleton, np.ascontiguousarray(values), m.frame_time * step), path)
    return origin


def timed(cmd: list[str]) -> float:
    t = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    dt = time.perf_counter() - t
    if r.returncode:
        sys.exit(f"failed: {' '.join(cmd)}\n{r.stderr}")
    return dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=960)
    ap.add_argument("--view", default="persp")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--mp4", action="store_true")
    args = ap.parse_args()
    exe = [sys.executable, "-m", "mocap_retarget"]
    with tempfile.TemporaryDirectory(prefix="bench_preview_") as tmp:
        src, out = Path(tmp) / "clip600.bvh", Path(tmp) / "clip600_legs.bvh"
        origin = make_clip(src)
        timed(exe + ["retarget", str(src), "-o", str(out), "--scale", "legs=1.3", "--quiet"])
        suffixes = [".gif"] + ([".mp4"] if args.mp4 and shutil.which("ffmpeg") else [])
        print(f"clip: {origin} ({FRAMES} frames, 30 fps), width {args.width}, view {args.view}")
        for suffix in suffixes:
            preview = Path(tmp) / f"preview{suffix}"
            cmd = exe + ["preview", str(src), str(out), "-o", str(preview), "--width", str(args.width),
                         "--view", args.view, "--quiet"]
            times = [timed(cmd) for _ in range(args.repeat)]
            print(f"{suffix[1:]:>4}: {min(times):.2f} s (best of {len(times)}), "
                  f"{preview.stat().st_size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()

"""A CMU walk on a Bandai rig, and back: the README's figure of issue #12.

The clip (``cmu_02_01_walk.bvh``, CMU's 31 joints) is retargeted with the default options onto the
skeleton of ``bandai_bow_old_001.bvh`` (the Bandai Namco Research Motion Dataset's rig: other names,
joint counts, a rest pose lying along x, a static root at the floor; CC BY-NC 4.0, so it is read
from the shared folder and never copied into the repository), then that output back onto CMU's
skeleton. Five frames over a stride are drawn from the side, each skeleton centred on its own root:

* top row: the clip on the rig (black, its joints turned into the source's world and scaled by
  the leg ratio) over the source (grey), with rotation copy onto the rig (dashed);
* bottom row: the clip brought back onto CMU's skeleton (black) over the source (grey).

It prints, and writes as Markdown, the measures of both legs of the trip (outputs as written):
distance error, foot skating and jitter against rotation copy onto the rig, and for the way back
the posture (joints relative to the pelvis) and pelvis errors of issue #12's round trip.

Usage: ``python scripts/rig_figure.py [--out docs]`` writes ``rig_cmu_bandai.png`` and
``rig_cmu_bandai.md``. Needs the shared folder (``MOCAP_SHARED_BVH``) for the Bandai file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
from real_files import absent_reason, real_path  # noqa: E402
from rig_support import round_trip  # noqa: E402

CLIP = "cmu_02_01_walk.bvh"
RIG = "bandai_bow_old_001.bvh"
CREDIT = ("rig: Bandai Namco Research Motion Dataset (bow_old_001), CC BY-NC 4.0, (c) 2022 Bandai Namco "
          "Research Inc.; clip: CMU Graphics Lab Motion Capture Database (02_01)")


def _segments(parents: np.ndarray, bones: np.ndarray, pelvis: int, pts: np.ndarray, up: int, side: int,
              sign: float):
    """Line segments of the bones (not the links that move: Bandai's floor root to its hips), the
    skeleton centred on its pelvis, on the floor."""
    origin = pts[pelvis].copy()
    origin[up] = 0.0
    for j, p in enumerate(parents):
        if p >= 0 and bones[j]:
            a, b = pts[p] - origin, pts[j] - origin
            yield [a[side], b[side]], [sign * a[up], sign * b[up]]


def _bound(value: float, limit: float = 1e-9) -> str:
    """The bone error, round-off on a rig's units (6e-12 here, machine-dependent): ``< 1e-09``
    below that bound, else the value."""
    return f"< {limit:g}" if value < limit else f"{value:.1e}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "docs"))
    ap.add_argument("--frames", type=int, default=5, help="frames drawn over one stride")
    args = ap.parse_args(argv)
    for name in (CLIP, RIG):
        if real_path(name) is None:
            print(f"rig_figure: {absent_reason(name)}", file=sys.stderr)
            return 2

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mocap_retarget.bvh import format_bvh, parse_bvh, read_bvh
    from mocap_retarget.measures.report import evaluate
    from mocap_retarget.rig.analysis import analyse
    from mocap_retarget.rig.body import find_body
    from mocap_retarget.method.options import RetargetOptions
    from mocap_retarget.method.pipeline import retarget
    from mocap_retarget.rig.target import make_target

    src = read_bvh(real_path(CLIP))
    info = analyse(src)
    target = make_target(src, target=read_bvh(real_path(RIG)), analysis=info)
    there = retarget(src, target, analysis=info)
    copy = retarget(src, target, options=RetargetOptions(method="copy"), analysis=info)
    out, cp = parse_bvh(format_bvh(there.motion)), parse_bvh(format_bvh(copy.motion))
    m, c = evaluate(src, out, there), evaluate(src, cp, copy)
    home_res = retarget(out, make_target(out, target=src))
    home = parse_bvh(format_bvh(home_res.motion))

    # the round trip's measures (the same as tests/test_cross_rig.py's), on the clip as written
    posture, path, n_both = round_trip(src, there, home_res, home)
    pelvis = find_body(src).pelvis
    P0, P2 = src.positions(), home.positions()

    up_vec = info.parts.up
    up = int(np.argmax(np.abs(up_vec)))
    sign = float(np.sign(up_vec[up]))
    horizontal = [a for a in range(3) if a != up]
    side = max(horizontal, key=lambda a: np.ptp(P0[:, pelvis, a]))  # the walking direction, seen from the side
    G, ratio = there.side.G, there.leg_ratio
    on_rig = out.positions() @ G / ratio  # the rig's joints in the source's world and size
    copy_rig = cp.positions() @ G / ratio
    rig_parents = out.skeleton.parents
    rig_pelvis = out.skeleton.index(there.side.joint_map.pairs[src.skeleton.names[pelvis]])
    src_draw = (src.skeleton.parents, info.bones, pelvis)
    rig_draw = (rig_parents, there.side.info.bones, rig_pelvis)
    # one stride: from the middle of the clip, over about a second
    fps = 1.0 / src.frame_time
    start = src.n_frames // 2
    frames = np.linspace(start, min(src.n_frames - 1, start + int(fps)), args.frames).astype(int)

    fig, axes = plt.subplots(2, len(frames), figsize=(2.3 * len(frames), 6.2), sharex=True, sharey=True)
    for k, f in enumerate(frames):
        for row, (pts, draw, dashed) in enumerate(((on_rig[f], rig_draw, copy_rig[f]), (P2[f], src_draw, None))):
            ax = axes[row, k]
            for xs, ys in _segments(*src_draw, P0[f], up, side, sign):
                ax.plot(xs, ys, color="0.78", lw=4.0, solid_capstyle="round")
            if dashed is not None:
                for xs, ys in _segments(*rig_draw, dashed, up, side, sign):
                    ax.plot(xs, ys, color="tab:red", lw=0.9, ls="--")
            for xs, ys in _segments(*draw, pts, up, side, sign):
                ax.plot(xs, ys, color="k", lw=1.5, solid_capstyle="round")
            ax.set_aspect("equal")
            ax.axhline(0.0, color="0.85", lw=0.8)
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(f"frame {f}", fontsize=9)
    axes[0, 0].set_ylabel(f"on the Bandai rig ({out.skeleton.n_joints} joints)", fontsize=9)
    axes[1, 0].set_ylabel(f"and back on CMU ({src.skeleton.n_joints} joints)", fontsize=9)
    fig.suptitle(f"{CLIP} onto {RIG}'s rig and back (grey: source; black: result; dashed red: rotation copy "
                 "onto the rig; side view, each centred on its root)", fontsize=9)
    fig.text(0.5, 0.01, CREDIT, ha="center", fontsize=7, color="0.35")
    fig.tight_layout(rect=(0, 0.03, 1, 0.96))
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_dir / "rig_cmu_bandai.png", dpi=90)

    md = (f"# {CLIP} on {RIG}'s rig, and back\n\n`python scripts/rig_figure.py` "
          f"([rig_cmu_bandai.png](rig_cmu_bandai.png); {CREDIT}). Outputs as written, default options.\n\n"
          "| measure | method | rotation copy onto the rig | ratio |\n|---|---|---|---|\n"
          f"| distance error over the shared joints (median) | {np.median(m['distance_error']):.4f} | "
          f"{np.median(c['distance_error']):.4f} | {np.median(m['distance_error']) / np.median(c['distance_error']):.2f} |\n"
          f"| foot skating (leg/s) | {m['clip_foot_skating']:.4f} | {c['clip_foot_skating']:.4f} | "
          f"{m['clip_foot_skating'] / c['clip_foot_skating']:.2f} |\n"
          f"| jitter (leg/s^2) | {m['clip_jitter']:.2f} | {c['clip_jitter']:.2f} | {m['clip_jitter'] / c['clip_jitter']:.2f} |\n"
          f"| bone error (max) | {_bound(m['bone_error'].max())} | {_bound(c['bone_error'].max())} | - |\n\n"
          f"Back on CMU's skeleton: posture (the {n_both} joints paired both ways, relative to the pelvis) "
          f"{100 * posture:.2f}% of the height on average (bar 3%), pelvis {100 * path:.1f}% of the length of "
          f"its path (bar 10%).\n")
    (out_dir / "rig_cmu_bandai.md").write_text(md, encoding="utf-8")
    print(md)
    print(f"wrote {out_dir / 'rig_cmu_bandai.png'} and {out_dir / 'rig_cmu_bandai.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

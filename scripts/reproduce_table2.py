"""The paper's Table II as a figure: one frame of a walk retargeted for each scenario.

The walk is the project's sample (``data/table1_walk.bvh``: the 22-joint skeleton of the paper's
Table I). Each of the 21 scenarios (spine -20..+60%, legs -20..+30%, arms -15..+20%) is
retargeted with the default options; one frame is drawn as a skeleton (black) over the source
posture (grey), all from the same viewpoint. The metric table (distance method vs rotation copy,
on the whole clip, outputs as written) is printed and written as Markdown.

Usage: ``python scripts/reproduce_table2.py [--clip data/table1_walk.bvh] [--frame 100]
[--out docs]`` writes ``table2.png`` and ``table2.md`` into ``--out``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SCENARIOS = ([("spine", f) for f in (-20, -10, 10, 20, 30, 40, 60)]
             + [("legs", f) for f in (-20, -15, -10, 10, 15, 20, 30)]
             + [("arms", f) for f in (-15, -10, -5, 5, 10, 15, 20)])


#: the bone error is round-off (a few 1e-15, which another CPU, BLAS or compiler moves): the
#: page prints this bound where the value is below it, the value itself where it is not
BONE_BOUND = 1e-12


def bound(value: float, limit: float) -> str:
    """``< limit`` for a value below it (round-off), else the value."""
    return f"< {limit:g}" if value < limit else f"{value:.1e}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clip", default=str(ROOT / "data" / "table1_walk.bvh"))
    ap.add_argument("--frame", type=int, default=100)
    ap.add_argument("--out", default=str(ROOT / "docs"))
    args = ap.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mocap_retarget.bvh import format_bvh, parse_bvh, read_bvh
    from mocap_retarget.measures.report import evaluate
    from mocap_retarget.rig.analysis import analyse
    from mocap_retarget.method.options import RetargetOptions
    from mocap_retarget.method.pipeline import retarget
    from mocap_retarget.rig.target import make_target

    motion = read_bvh(args.clip)
    info = analyse(motion)
    sk = motion.skeleton
    f = min(max(args.frame, 0), motion.n_frames - 1)
    src = motion.positions()[f]
    up = info.parts.up
    # view: forward (+z for the sample) to the right, up upwards
    ax_up = int(np.argmax(np.abs(up)))
    ax_side = [a for a in range(3) if a != ax_up]
    fig, axes = plt.subplots(3, 7, figsize=(12, 9.5), sharex=True, sharey=True)
    rows = []
    for (group, pct), ax in zip(SCENARIOS, axes.ravel()):
        target = make_target(motion, {group: 1 + pct / 100}, analysis=info)
        res = retarget(motion, target, analysis=info)
        copy = retarget(motion, target, options=RetargetOptions(method="copy"), analysis=info)
        out, cp = parse_bvh(format_bvh(res.motion)), parse_bvh(format_bvh(copy.motion))
        m, c = evaluate(motion, out, res), evaluate(motion, cp, copy)
        rows.append((f"{group} {pct:+d}%", np.median(m["distance_error"]), np.median(c["distance_error"]),
                     m["clip_foot_skating"], c["clip_foot_skating"], m["clip_jitter"], c["clip_jitter"],
                     m["clip_contact_error"], c["clip_contact_error"], m["bone_error"].max()))
        pos = out.positions()[f]
        for j, p in enumerate(sk.parents):
            if p < 0:
                continue
            for pts, colour, width in ((src, "0.75", 4.0), (pos, "k", 1.6)):
                origin = pts[0].copy()  # each skeleton centred on its own root, on the floor
                origin[ax_up] = 0.0
                a, b = pts[p] - origin, pts[j] - origin
                ax.plot([a[ax_side[1]], b[ax_side[1]]], [a[ax_up] * np.sign(up[ax_up]), b[ax_up] * np.sign(up[ax_up])],
                        color=colour, lw=width, solid_capstyle="round")
        ax.set_title(f"{group.capitalize()}: {pct:+d}%", fontsize=10)
        ax.set_aspect("equal")
        ax.axhline(0.0, color="0.85", lw=0.8)
        ax.set_xlim(-0.55, 0.55)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(f"Table II of Mucherino et al. (2017), reproduced: {Path(args.clip).name}, frame {f} "
                 "(grey: source, black: retargeted; side view, each centred on its root)", fontsize=11)
    fig.tight_layout()
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_dir / "table2.png", dpi=90)
    header = ("| scenario | distance error method / copy | foot skating method / copy (leg/s) | "
              "jitter method / copy (leg/s²) | contact error method / copy | bone error |\n|---|---|---|---|---|---|")
    lines = [header] + [
        f"| {r[0]} | {r[1]:.4f} / {r[2]:.4f} ({r[1] / r[2]:.2f}) | {r[3]:.4f} / {r[4]:.4f} | {r[5]:.2f} / {r[6]:.2f} "
        f"| {r[7]:.4f} / {r[8]:.4f} | {bound(r[9], BONE_BOUND)} |" for r in rows]
    text = "\n".join(lines) + "\n"
    (out_dir / "table2.md").write_text(text)
    print(text)
    print(f"wrote {out_dir / 'table2.png'} and {out_dir / 'table2.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

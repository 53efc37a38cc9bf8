"""A touch kept across rigs: the README's figure of issue #22.

The Bandai bow (``bandai_bow_old_001.bvh``: the hands held on the body for seconds; the Bandai
Namco Research Motion Dataset, CC BY-NC 4.0, read from the shared folder and never copied into the
repository) is retargeted with the default options onto a rig of another family (CMU's 31-joint
skeleton of ``cmu_02_01_walk.bvh`` unless ``--rig`` says otherwise), with ``--method distance`` and
``--method copy``. The outputs are written as BVH and read back and posed by the tests' independent
reader (``tests/bvh_oracle.py``), as the cross-rig table measures them.

Drawn over time, for the key-joint pairs the source holds in touch the longest (the pairs of
:mod:`mocap_retarget.measures.key_contacts`, at least three edges apart on the key-joint tree,
within 0.1 of the stature on the most frames; none named here): each pair's distance in units of
its skeleton's stature, the source's and both methods' on the rig, the frames the source counts
as a touch shaded. It prints, and writes as Markdown, the contact error of both methods (the
issue's definition, all key pairs) and of each drawn pair.

Usage: ``python scripts/touch_figure.py [--out docs] [--rig NAME] [--pairs 2]`` writes
``touch_bandai_<rig>.png`` and ``.md``. Needs the shared folder (``MOCAP_SHARED_BVH``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
import cross_rig_cases as cc  # noqa: E402

CLIP = "bandai_bow_old_001.bvh"
CREDIT = ("clip: Bandai Namco Research Motion Dataset (bow_old_001), CC BY-NC 4.0, (c) 2022 Bandai Namco "
          "Research Inc.")


def measure(rig_name: str, max_frames: int) -> dict:
    """Both methods' outputs onto the rig as written, read back by the oracle: the key pairs'
    distances over the stature, (F, P) each, and the contact errors."""
    import bvh_oracle as bo

    from mocap_retarget.bvh import format_bvh
    from mocap_retarget.measures import key_contacts as kc
    from mocap_retarget.method.options import RetargetOptions
    from mocap_retarget.method.pipeline import retarget
    from mocap_retarget.rig.analysis import analyse
    from mocap_retarget.rig.target import make_target

    src = cc.source(CLIP, max_frames)
    info = analyse(src)
    target = make_target(src, target=cc.rig(rig_name), analysis=info)
    keys = kc.key_joints(src)
    S = bo.parse(format_bvh(src)).positions()
    h_src = kc.stature(S, src.skeleton.parents, keys)
    out = {"frame_time": src.frame_time, "frames": src.n_frames}
    for method in ("distance", "copy"):
        res = retarget(src, target, options=RetargetOptions(method=method), analysis=info)
        P, o_keys, h_out, err, n = cc.output_contacts(format_bvh(res.motion), res, src, S, keys, h_src)
        pairs = kc.key_pairs(set(keys) & set(o_keys))
        out["pairs"] = pairs
        out["source"] = kc.key_distances(S, keys, pairs) / h_src
        out[method] = kc.key_distances(P, o_keys, pairs) / h_out
        out[f"{method}_error"], out["contacts"] = err, n
        out["rig_joints"] = P.shape[1]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "docs"))
    ap.add_argument("--rig", default="cmu_02_01_walk.bvh", help="a rig of tests/cross_rig_cases.py's RIGS")
    ap.add_argument("--pairs", type=int, default=2, help="how many touching pairs to draw")
    ap.add_argument("--frames", type=int, default=cc.MAX_FRAMES, help="frames of the clip (from the first)")
    args = ap.parse_args(argv)
    for name in (CLIP, args.rig):
        why = cc.absent(name)
        if why:
            print(f"touch_figure: {why}", file=sys.stderr)
            return 2
    if args.rig not in cc.RIGS or cc.RIGS[args.rig] == cc.SOURCES[CLIP][0]:
        print(f"touch_figure: --rig: {args.rig!r} is no rig of another family than the clip's", file=sys.stderr)
        return 2

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mocap_retarget.measures.key_contacts import TOUCH

    m = measure(args.rig, args.frames)
    touching = m["source"] < TOUCH
    order = np.argsort(-touching.sum(axis=0), kind="stable")[:max(1, args.pairs)]
    order = [int(k) for k in order if touching[:, k].any()]
    t = np.arange(m["frames"]) * m["frame_time"]
    rows = []
    fig, axes = plt.subplots(len(order), 1, figsize=(8.0, 2.6 * len(order) + 0.6), sharex=True, squeeze=False)
    for ax, k in zip(axes[:, 0], order):
        a, b = m["pairs"][k]
        on = touching[:, k]
        err = {meth: float(np.abs(m[meth][on, k] - m["source"][on, k]).mean()) for meth in ("distance", "copy")}
        rows.append((f"{a} - {b}", int(on.sum()), err["distance"], err["copy"]))
        ax.fill_between(t, 0, 1, where=on, transform=ax.get_xaxis_transform(), color="0.92", lw=0)
        ax.plot(t, m["source"][:, k], color="0.5", lw=3.0, label="source (Bandai)")
        ax.plot(t, m["distance"][:, k], color="k", lw=1.4, label="--method distance")
        ax.plot(t, m["copy"][:, k], color="tab:red", lw=1.2, ls="--", label="--method copy")
        ax.set_ylabel(f"{a} - {b}\n(of the stature)", fontsize=9)
        ax.set_ylim(bottom=0.0)
        ax.set_title(f"touching {int(on.sum())} frames (shaded): mean |error| distance {err['distance']:.4f}, "
                     f"copy {err['copy']:.4f}", fontsize=9)
    axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    rig_label = args.rig.replace(".bvh", "")
    fig.suptitle(f"{CLIP} onto {rig_label}'s rig ({cc.RIGS[args.rig]}, {m['rig_joints']} joints): key-joint "
                 "distances over time", fontsize=10)
    fig.text(0.5, 0.005, CREDIT, ha="center", fontsize=7, color="0.35")
    fig.tight_layout(rect=(0, 0.03, 1, 0.97))
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = f"touch_bandai_{rig_label.split(':')[0]}"
    fig.savefig(out_dir / f"{stem}.png", dpi=90)

    md = [f"# {CLIP} onto {rig_label}'s rig: touches kept", "",
          f"`python scripts/touch_figure.py --rig {args.rig}` ([{stem}.png]({stem}.png); {CREDIT}). Outputs as "
          "written, default options, read back by the tests' own reader; distances in units of each skeleton's "
          "stature (head -> pelvis -> ankle).", "",
          "| key pair | touching frames | distance method | rotation copy | ratio |", "|---|---|---|---|---|"]
    md += [f"| {p} | {n} | {d:.4f} | {c:.4f} | {d / c:.2f} |" if c > 0 else f"| {p} | {n} | {d:.4f} | {c:.4f} | - |"
           for p, n, d, c in rows]
    md += [f"| all key pairs (the contact error) | {m['contacts']} pair-frames | {m['distance_error']:.4f} | "
           f"{m['copy_error']:.4f} | {m['distance_error'] / max(m['copy_error'], 1e-12):.2f} |", ""]
    text = "\n".join(md)
    (out_dir / f"{stem}.md").write_text(text)
    print(text)
    print(f"wrote {out_dir / (stem + '.png')} and {out_dir / (stem + '.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

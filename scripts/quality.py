"""Quality of the distance method against rotation copy, on real clips (issues #3 and #13).

For every real walking clip (tests/data/, then ../shared/bvh: cmu_02_01_walk, cmu_12_01_walk, pymo_av_8walk_xyz,
bvhtoolbox_walk01_exp3), of each ``--extra`` folder, and every scenario of the paper's Table II,
plus cmu_02_01_walk retargeted onto cmu_12_01_walk's skeleton, it retargets with the default
options (rotations mode) and with ``--method copy``, measures both outputs as written (the BVH
text is parsed back), and checks the bars:

1. bone error <= 1e-6
2. median distance error <= 0.8 x rotation copy's (mocap_retarget.measures.metrics.pair_metrics: a pair
   the target holds rigid is measured against the target's own distance, see docs/metrics.md; the
   literal measure, every pair against ratio x the source's distance, is reported beside it)
3. foot skating (planted feet, the lock's old measure) <= 0.8 x rotation copy's
4. contact skating (toe contacts as papers measure them, see mocap_retarget.measures.metrics.toe_contacts)
   <= 0.5 x rotation copy's, and never above the source's own (scaled by the leg ratio)
5. toe catch-up: on every step touching a source contact, the output toe is at most
   CATCH_UP_MARGIN (0.05) leg lengths/s faster than the source's toe scaled by the leg ratio;
   and, as issue #20 defines it (measures.metrics.catch_up_in_contact), over consecutive frames of
   source contact, the output toe's speed in target leg lengths/s at most 0.05 over the source toe's
   in source leg lengths/s
6. jitter <= 1.05 x rotation copy's
7. floor penetration no worse than rotation copy's
8. on bandai_bow_old_001 (hands together on the belly), arms and spine scenarios:
   contact error <= 0.5 x rotation copy's + 0.005

and, onto other characters' rigs (issue #12: every walk onto every other humanoid real file as
``--target``, joints matched automatically; measured over the joints the two share, rotation copy
being the rest-aligned copy through the same map), the issue's bars for that case: bones exact,
median distance error <= 0.9 x rotation copy's, foot skating <= 0.8 x copy's (the output joint
paired with the source's lowest foot joint: a source whose foot is its ankle alone has the rig's
ankle measured), contact skating <= 0.5 x copy's and never above the source's own, catch-up as
above, jitter <= 1.1 x copy's, penetration no worse than copy's (to 1e-6 leg lengths, the
written precision).

and a cross-rig table (issue #22, :func:`cross_rig_rows`): every source family (CMU, PyMO,
bvh-toolbox, Mixamo-style and video-to-BVH walks, the Bandai bow and two clips with sustained
touches made from the CMU and PyMO walks, Xsens-style, the Z-up 60-joint file) onto every other
family's rig (those files, Biovision, a Mixamo-style rig without frames, an Unreal-like one), both
methods: the contact error across skeletons (key joints in units of stature,
mocap_retarget.measures.key_contacts, on the outputs as written, posed by tests/bvh_oracle.py),
contact skating and jitter, with the issue's bars on the contact error (distance <= 0.5 x copy's +
0.002 on sustained touches, <= 0.8 x + 0.002 on walks) and on the feet and jitter (contact skating
<= 0.5 x copy's, jitter <= 1.1 x; on a pair of one body, the rig the source's skeleton
re-expressed, skating equal to copy's: tests/cross_rig_cases.py's ``feet_bars``); written to
``cross_rig.md`` and ``cross_rig.csv`` (``--cross-rig`` alone: that table only).

Usage: ``python scripts/quality.py [--out out] [--jobs 2] [--quick] [--extra DIR ...] [--cross-rig] [--only TEXT ...]``. Prints
the table, marks every missed bar with ``MISS``, writes ``quality.md`` and ``quality.csv`` into
``--out``, and exits with 1 if any bar is missed. ``--extra DIR`` adds every ``*.bvh`` under DIR
as a walk (held-out clips that are not part of the repository). ``--only TEXT`` runs only the
rows whose ``clip kind value`` (``cmu_12_01_walk.bvh rig bandai_bow_old_001.bvh``, ``pymo_av_8walk_xyz.bvh
legs 30``) and the cross-rig pairs whose ``source>rig`` (``h36m17_walk.bvh>bvhio_biovision_example.bvh``)
contain one of the given texts (repeatable; a table none of whose rows is chosen is not run nor
written): a few rows while iterating, the bars and the files as the whole run gives them.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
from real_files import absent_reason, real_path  # noqa: E402  (tests/data/, then the shared folder)

WALKS = ["cmu_02_01_walk.bvh", "cmu_12_01_walk.bvh", "pymo_av_8walk_xyz.bvh", "bvhtoolbox_walk01_exp3.bvh"]
BOW = "bandai_bow_old_001.bvh"
TABLE2 = ([("spine", f) for f in (-20, -10, 10, 20, 30, 40, 60)]
          + [("legs", f) for f in (-20, -15, -10, 10, 15, 20, 30)]
          + [("arms", f) for f in (-15, -10, -5, 5, 10, 15, 20)])
TARGET_ROW = ("cmu_02_01_walk.bvh", "target", "cmu_12_01_walk.bvh")
#: other characters' rigs (other names, joint counts, rest poses, up axes) the walks go onto
RIGS = ["bandai_bow_old_001.bvh", "xsens_style_test2_yxz.bvh", "pybvh_test3_60j_mixed_orders.bvh",
        "bvhio_biovision_example.bvh", "cmu_02_01_walk.bvh", "pymo_av_8walk_xyz.bvh", "bvhtoolbox_walk01_exp3.bvh"]
METRICS = ("bone", "distance", "skating", "contact_skating", "catch_up", "jitter", "penetration", "contact")


def measure(clip: str, kind: str, value) -> dict:
    """Metrics of the method and of rotation copy for one clip (a path, or a real file's name) and
    scenario."""
    from mocap_retarget.bvh import format_bvh, parse_bvh, read_bvh
    from mocap_retarget.measures.metrics import pair_metrics
    from mocap_retarget.measures.report import evaluate
    from mocap_retarget.rig.analysis import analyse
    from mocap_retarget.method.options import RetargetOptions
    from mocap_retarget.method.pipeline import retarget
    from mocap_retarget.rig.target import make_target

    path = Path(clip) if Path(clip).is_absolute() else real_path(clip)
    motion = read_bvh(path)
    info = analyse(motion)
    if kind in ("target", "rig"):
        target = make_target(motion, target=read_bvh(real_path(value)), analysis=info)
        label = f"--target {Path(value).stem}" + (" (rig)" if kind == "rig" else "")
        if kind == "rig" and not hasattr(target, "joint_map"):
            return None  # the source's own tree: not another character's rig
    else:
        target = make_target(motion, {kind: 1 + value / 100}, analysis=info)
        label = f"{kind} {value:+d}%"
    row = {"clip": path.stem, "scenario": label}
    src_pos = motion.positions()
    for name, opts in (("method", RetargetOptions(n_jobs=1)), ("copy", RetargetOptions(method="copy"))):
        t0 = time.perf_counter()
        res = retarget(motion, target, options=opts, analysis=info)
        written = parse_bvh(format_bvh(res.motion))
        m = evaluate(motion, written, res)
        row[f"{name}_seconds"] = time.perf_counter() - t0
        row[f"{name}_bone"] = float(m["bone_error"].max()) if motion.n_frames else 0.0
        row[f"{name}_distance"] = float(np.median(m["distance_error"]))
        # the literal measure: every pair against ratio x the source's distance, those the target
        # holds rigid too (whose error is the same in every output the target can hold)
        pr = res.problem if res.problem is not None else res.side.problem()
        literal = pair_metrics(pr.target_points(written.positions()), pr.source_points(src_pos),
                               pr.ratio, pr.pi)["distance_error"]
        row[f"{name}_distance_all"] = float(np.median(literal))
        row[f"{name}_skating"] = m["clip_foot_skating"]
        row[f"{name}_contact_skating"] = m["clip_contact_skating"]
        row[f"{name}_catch_up"] = m["worst_toe_catch_up"]
        row[f"{name}_catch_up_frame"] = m["worst_toe_catch_up_frame"]
        row[f"{name}_catch_up_contact"] = m["catch_up_in_contact"]  # issue #20's: consecutive contact frames
        row[f"{name}_catch_up_contact_frame"] = m["catch_up_in_contact_frame"]
        row[f"{name}_jitter"] = m["clip_jitter"]
        row[f"{name}_penetration"] = m["clip_floor_penetration"]
        row[f"{name}_contact"] = m["clip_contact_error"]
        # the source's own contact skating in its leg lengths/s: in the target's leg lengths, the
        # source's toe speed scaled by the leg ratio
        row["source_contact_skating"] = m["source_contact_skating"]
    return row


def rig_pairs(walks: list[str]) -> list[tuple[str, str]]:
    """(walk, rig) of the rig rows: every walk onto every other file of :data:`RIGS` at hand (the
    rows whose rig has the walk's own tree are dropped by :func:`measure`)."""
    return [(c, r) for c in walks for r in RIGS if Path(c).name != r and real_path(r) is not None]


def bars(row: dict, bow: bool) -> dict[str, bool]:
    """Which bars the row meets (only those that apply to it)."""
    from mocap_retarget.measures.metrics import CATCH_UP_MARGIN

    eps = 1e-12
    ok = {"bone": row["method_bone"] <= 1e-6}
    if bow:
        ok["contact"] = row["method_contact"] <= 0.5 * row["copy_contact"] + 0.005
        return ok
    rig = row["scenario"].endswith("(rig)")  # onto another character's rig: its own bars
    ok["distance"] = row["method_distance"] <= (0.9 if rig else 0.8) * row["copy_distance"] + eps
    ok["skating"] = row["method_skating"] <= 0.8 * row["copy_skating"] + eps
    ok["contact_skating"] = (row["method_contact_skating"] <= 0.5 * row["copy_contact_skating"] + eps
                             and row["method_contact_skating"] <= row["source_contact_skating"] + eps)
    ok["catch_up"] = row["method_catch_up"] <= CATCH_UP_MARGIN
    ok["catch_up_contact"] = row["method_catch_up_contact"] <= CATCH_UP_MARGIN
    ok["jitter"] = row["method_jitter"] <= (1.1 if rig else 1.05) * row["copy_jitter"] + eps
    # to the written precision: 6 decimals of a rig's units are ~1e-8 of its leg, and a 3.8e-9 leg
    # "penetration" against copy's 0 is the file's rounding, not a foot in the floor
    ok["penetration"] = row["method_penetration"] <= row["copy_penetration"] + (1e-6 if rig else 1e-9)
    return ok


def chosen(text: str, only: list[str]) -> bool:
    """Whether a row (its text) is run under ``--only`` (every row without it).

    >>> chosen("cmu_12_01_walk.bvh rig bandai_bow_old_001.bvh", ["12_01_walk.bvh rig bandai"]), chosen("a>b", [])
    (True, True)
    >>> chosen("h36m17_walk.bvh>bandai_bow_old_001.bvh", ["h36m17_walk.bvh>bvhio"])
    False
    """
    return not only or any(t in text for t in only)


def cross_rig_rows(jobs: int, only: list[str] | None = None) -> list[dict]:
    """The cross-rig pairs' measures (tests/cross_rig_cases.py), pairs whose files are absent left
    out (and those :func:`chosen` leaves out under ``only``)."""
    import cross_rig_cases as cc

    todo = [(s, r) for s, r in cc.pairs() if cc.absent(s) is None and cc.absent(r) is None
            and chosen(f"{s}>{r}", only or [])]
    if not todo:
        return []
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as ex:
        return list(ex.map(cc.measure_pair, *zip(*todo)))


def cross_rig_text(rows: list[dict]) -> tuple[str, int]:
    """The cross-rig table (markdown) and how many contact bars it misses."""
    import cross_rig_cases as cc

    header = ["source (family, kind)", "rig (family)", "touching pair-frames", "contact error (distance / copy = ratio)",
              "bar", "wrong side (distance / copy)", "contact skating (distance / copy)", "jitter (distance / copy)",
              "rig bones", "up axis"]
    md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    n_miss, judged = 0, {"touch": [], "walk": [], "other": []}
    for row in rows:
        a, b = row["distance_contact"], row["copy_contact"]
        bar = cc.contact_bar(row)
        has_bar = row["kind"] in ("touch", "walk") and row["contacts"] > 0
        ok = a <= bar
        n_miss += has_bar and not ok
        if row["contacts"]:
            judged[row["kind"]].append((a / b if b > 0 else float("inf"), ok))
        md.append("| " + " | ".join([
            f"{row['source'].replace('.bvh', '')} ({row['family']}, {row['kind']})", f"{row['rig'].replace('.bvh', '')} "
            f"({row['rig_family']})", str(row["contacts"]),
            f"{a:.4f} / {b:.4f} = {ratio(a, b)}" if row["contacts"] else "no touch",
            (f"{bar:.4f} " + ("ok" if ok else "MISS")) if has_bar else "-",
            f"{row['distance_side']:.2f} / {row['copy_side']:.2f}" if row.get("side_frames") else "-",
            f"{row['distance_skating']:.4f} / {row['copy_skating']:.4f}",
            f"{row['distance_jitter']:.2f} / {row['copy_jitter']:.2f} = {ratio(row['distance_jitter'], row['copy_jitter'])}",
            f"{row['distance_bone']:.0e}", f"{row['output_up']} (rig {row['rig_up']})"]) + " |")
    lines = [f"Cross-rig contacts (issue #22): {len(rows)} pairs, {n_miss} contact bars missed."]
    for kind, label, f in (("touch", "sustained touches", 0.5), ("walk", "walks", 0.8)):
        v = judged[kind]
        if v:
            r = sorted(x for x, _ in v)
            lines.append(f"{label.capitalize()}: {sum(ok for _, ok in v)} of {len(v)} pairs within {f}x rotation "
                         f"copy's + 0.002; distance / copy median {np.median(r):.2f}, range {r[0]:.2f} to {r[-1]:.2f}.")
    feet = [cc.feet_bars(row) for row in rows]
    for key, label in (("skating", "Contact skating within 0.5x rotation copy's"),
                       ("skating_as_copy", "Pairs of one body, the rig the source's skeleton re-expressed "
                                           "(target 1: both methods give the clip as it is), contact skating equal "
                                           "to copy's"),
                       ("jitter", "Jitter within 1.1x rotation copy's")):
        v = [f[key] for f in feet if key in f]
        if v:
            missed = [f"{r['source'].replace('.bvh', '')} onto {r['rig'].replace('.bvh', '')}"
                      for r, f in zip(rows, feet) if key in f and not f[key]]
            lines.append(f"{label}: {sum(v)} of {len(v)} pairs" + (f" (missed: {', '.join(missed)})." if missed else "."))
    lines.append("Contact error: over pairs of key joints at least three edges apart on the key-joint tree, on the "
                 "frames where the source has them within 0.1 of its stature, the mean of |d_out / H_rig - d_src / "
                 "H_src| (H: head -> pelvis -> ankle path). Wrong side: on those frames, the share of the elbows "
                 "and wrists the source has at least 0.03 H in front of or behind the body's frontal plane (the "
                 "pelvis, the line of the hips, the clip's vertical) that the output has more than 0.01 H on the "
                 "other side. Skating in rig leg lengths per second, jitter in leg lengths per second squared.")
    return "\n".join(md) + "\n\n" + "\n".join(lines) + "\n", n_miss


def write_cross_rig(rows: list[dict], out: Path) -> int:
    """Print the cross-rig table, write ``cross_rig.md`` and ``cross_rig.csv`` into ``out``; the
    number of contact bars missed."""
    text, n_miss = cross_rig_text(rows)
    write_table(out, "cross_rig", text, rows)
    return n_miss


def write_table(out: Path, stem: str, text: str, rows: list[dict]) -> None:
    """Print ``text``, write it to ``out/stem.md`` and ``rows`` to ``out/stem.csv``."""
    print(text)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{stem}.md").write_text(text)
    with open(out / f"{stem}.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
        writer.writeheader()
        writer.writerows(rows)
    print(f"wrote {out / f'{stem}.md'} and {out / f'{stem}.csv'}")


def ratio(a: float, b: float) -> str:
    return f"{a / b:.2f}" if b > 0 else ("1.00" if a == 0 else "inf")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "out"), help="folder for quality.md and quality.csv")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--quick", action="store_true", help="one scenario per group")
    ap.add_argument("--extra", action="append", default=[], metavar="DIR",
                    help="a folder of more walks (every *.bvh under it), measured like the shared ones")
    ap.add_argument("--cross-rig", action="store_true", help="the cross-rig contact table only")
    ap.add_argument("--only", action="append", default=[], metavar="TEXT",
                    help="only the rows whose 'clip kind value' or cross-rig pairs whose 'source>rig' contain TEXT")
    args = ap.parse_args(argv)
    if args.cross_rig:
        crossed = cross_rig_rows(args.jobs, args.only)
        return 1 if crossed and write_cross_rig(crossed, Path(args.out)) else 0
    missing = [c for c in WALKS + [BOW] if real_path(c) is None]
    if missing:
        print("quality: " + "; ".join(absent_reason(c) for c in missing), file=sys.stderr)
        return 2
    extra = []
    for folder in args.extra:
        found = sorted(str(p.resolve()) for p in Path(folder).rglob("*.bvh"))
        if not found:
            print(f"quality: no *.bvh under --extra {folder}", file=sys.stderr)
            return 2
        extra += found
    table2 = TABLE2 if not args.quick else [("spine", 60), ("legs", 30), ("arms", -15)]
    jobs = [(c, k, v) for c in WALKS + extra for k, v in table2] + [TARGET_ROW]
    jobs += [(BOW, k, v) for k, v in table2 if k in ("arms", "spine")]
    jobs += [(c, "rig", r) for c, r in rig_pairs(WALKS + extra)]
    jobs = [j for j in jobs if chosen(f"{Path(j[0]).name} {j[1]} {j[2]}", args.only)]
    if not jobs:
        crossed = cross_rig_rows(args.jobs, args.only)
        return 1 if crossed and write_cross_rig(crossed, Path(args.out)) else 0
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as ex:
        rows = [r for r in ex.map(measure, *zip(*jobs)) if r is not None]
    wall = time.perf_counter() - t0

    header = ["clip", "scenario", "bone error", "distance (method / copy = ratio)",
              "distance, all pairs (method / copy = ratio)",
              "skating (method / copy = ratio)", "contact skating (method / copy = ratio; source)",
              "catch-up in contact (method @ frame / copy)", "catch-up, worst (method @ frame / copy)", "jitter (method / copy = ratio)",
              "penetration (method / copy)", "contact (method / copy)", "bars"]
    lines, csv_rows, n_miss, n_bars = [], [], 0, 0
    for row in rows:
        bow = row["clip"] == Path(BOW).stem
        ok = bars(row, bow)
        n_bars += len(ok)
        n_miss += sum(not v for v in ok.values())

        def cell(metric: str, fmt: str, with_ratio: bool = True) -> str:
            a, b = row[f"method_{metric}"], row[f"copy_{metric}"]
            text = f"{a:{fmt}} / {b:{fmt}}" + (f" = {ratio(a, b)}" if with_ratio else "")
            return text + (" MISS" if ok.get(metric) is False else "")

        catch = (f"{row['method_catch_up']:.3f} @ {row['method_catch_up_frame']} / {row['copy_catch_up']:.3f}"
                 + (" MISS" if ok.get("catch_up") is False else ""))
        in_contact = (f"{row['method_catch_up_contact']:.3f} @ {row['method_catch_up_contact_frame']} / "
                      f"{row['copy_catch_up_contact']:.3f}" + (" MISS" if ok.get("catch_up_contact") is False else ""))
        contact_sk = cell("contact_skating", ".4f")
        contact_sk = contact_sk.replace(" MISS", "") + f"; {row['source_contact_skating']:.4f}" + (
            " MISS" if ok.get("contact_skating") is False else "")
        # the bone error is round-off (a few 1e-15, machine-dependent): printed as a bound below 1e-12
        bone = f"{row['method_bone']:.1e}" if row["method_bone"] >= 1e-12 else "< 1e-12"
        cells = [row["clip"], row["scenario"], bone + (" MISS" if not ok["bone"] else ""),
                 cell("distance", ".4f"), cell("distance_all", ".4f"), cell("skating", ".4f"), contact_sk, in_contact, catch, cell("jitter", ".2f"),
                 cell("penetration", ".4f", False), cell("contact", ".4f"),
                 "ok" if all(ok.values()) else "MISS: " + ", ".join(k for k, v in ok.items() if not v)]
        lines.append(cells)
        csv_rows.append({**row, **{f"bar_{k}": v for k, v in ok.items()}})

    md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += ["| " + " | ".join(c) + " |" for c in lines]
    walk_rows = [r for r in rows if r["clip"] != Path(BOW).stem]
    rig_rows = [r for r in walk_rows if r["scenario"].endswith("(rig)")]
    own_rows = [r for r in walk_rows if r not in rig_rows]
    ratios = {m: [r[f"method_{m}"] / r[f"copy_{m}"] for r in own_rows if r[f"copy_{m}"] > 0]
              for m in ("distance", "skating", "contact_skating", "jitter")}
    rig_ratios = {m: [r[f"method_{m}"] / r[f"copy_{m}"] for r in rig_rows if r[f"copy_{m}"] > 0]
                  for m in ("distance", "skating", "contact_skating", "jitter")}
    literal = [r["method_distance_all"] / r["copy_distance_all"] for r in rig_rows if r["copy_distance_all"] > 0]
    to_source = [r["method_contact_skating"] / r["source_contact_skating"] for r in walk_rows
                 if r["source_contact_skating"] > 0]
    worst_catch = max(walk_rows, key=lambda r: r["method_catch_up"]) if walk_rows else None
    bow_contact = [(r["method_contact"], 0.5 * r["copy_contact"] + 0.005) for r in rows if r["clip"] == Path(BOW).stem]
    summary = [
        f"{len(rows)} rows, {n_bars} bars checked, {n_miss} missed; {wall:.1f} s wall with {args.jobs} processes.",
        "Worst ratios to rotation copy over the walk rows (the walk's own skeleton): " + ", ".join(
            f"{m.replace('_', ' ')} {max(v):.2f}" for m, v in ratios.items() if v) + ".",
        (f"Onto other characters' rigs ({len(rig_rows)} rows): worst ratios to rotation copy " + ", ".join(
            f"{m.replace('_', ' ')} {max(v):.2f}" for m, v in rig_ratios.items() if v) + "." if rig_rows else ""),
        (f"The literal distance error on the rigs (every pair against ratio x the source's distance, the pairs "
         f"the rig holds rigid too; the distance bar is not checked on it): {sum(v <= 0.9 for v in literal)} of "
         f"{len(literal)} rows at most 0.9x rotation copy's, worst {max(literal):.2f}." if literal else ""),
        (f"Contact skating over the source's own (scaled): worst {max(to_source):.2f}." if to_source else ""),
        (f"Worst toe catch-up: {worst_catch['method_catch_up']:.3f} leg/s over the source's (scaled) at frame "
         f"{worst_catch['method_catch_up_frame']} of {worst_catch['clip']} {worst_catch['scenario']} (bar 0.05; "
         f"rotation copy's worst {max(r['copy_catch_up'] for r in walk_rows):.3f})." if worst_catch else ""),
        (f"Catch-up in contact (issue #20: over consecutive frames of source contact, the output toe's speed "
         f"in target leg lengths/s over the source toe's in source leg lengths/s): worst "
         f"{max(r['method_catch_up_contact'] for r in walk_rows):.3f} (bar 0.05; rotation copy's worst "
         f"{max(r['copy_catch_up_contact'] for r in walk_rows):.3f})." if walk_rows else ""),
        f"Bow contact error: worst margin {min(b - a for a, b in bow_contact):+.4f} to its bar." if bow_contact else "",
        "Units: distance error is relative; skating in target leg lengths per second (planted source feet); "
        "contact skating in target leg lengths per second (toe contacts of the source: within 5% of a leg "
        "of the toe's lowest height, slower than 0.5 leg/s, landing and take-off frames included), the "
        "source's own in its leg lengths per second; catch-up in target leg lengths per second above the "
        "source toe's speed times the leg ratio; jitter in leg lengths per second squared; penetration in "
        "leg lengths below the clip's floor; contact error in normalized distance.",
    ]
    text = "\n".join(md) + "\n\n" + "\n".join(s for s in summary if s) + "\n"
    out = Path(args.out)
    write_table(out, "quality", text, csv_rows)
    crossed = cross_rig_rows(args.jobs, args.only)
    if crossed:
        n_miss += write_cross_rig(crossed, out)
    return 1 if n_miss else 0


if __name__ == "__main__":
    sys.exit(main())

"""Byte-for-byte check of the command line's outputs across a matrix of runs (issue #7).

Runs ``python -m mocap_retarget`` (so it works on any layout of the package) over a matrix:
every real file (``tests/data/``, ``../shared/bvh``), of ``data/`` and ``tests/fixtures/``, both modes, both
methods, several scale groups, ``--target``, short and long clips, ``--jobs 1`` and the default,
every real file onto a rig of another family (``--target``, both modes, both methods, and the
``map`` it prints), ``info`` of every file (also with ``--up x``, an axis most do not stand on),
a quadruped's ``map``, and one ``batch`` run. For each run it records the
SHA-256 of the BVH written and of the report's measured content (``per_frame`` and ``summary``
without the wall-clock keys); for ``info`` and ``map``, of what they print.

Usage::

    python scripts/compare_outputs.py --save out/outputs_before.json     # on the old code
    python scripts/compare_outputs.py --check out/outputs_before.json    # on the new code

``--check`` prints every case that differs and exits with 1 if any does; with ``--lean`` each
case is run a second time as ``--quiet`` alone (no report: the command line's path that measures
nothing) and its BVH must be the recorded one too. Compiled kernels may
round differently on another CPU, so compare on one machine: this is a check you run, not a
committed hash. ``--quick`` runs a smaller matrix (short clips only).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from real_files import DATA, SHARED_BVH, real_names, real_path  # noqa: E402  (tests/data/, then the shared folder)
LONG = "cmu_01_01_jumps_long.bvh"
#: report keys that hold wall-clock times (not part of the result)
TIMED = {"solve_seconds", "total_seconds", "frames_per_second"}
SCALES = [["legs=1.3"], ["spine=1.6", "arms=0.85"], ["all=1.1"], ["legs=0.8", "head=1.2"]]
#: (source, rig) of other families: every real file is the source once and the rig once or twice
RIGS = [("cmu_02_01_walk.bvh", "bandai_bow_old_001.bvh"), ("bandai_bow_old_001.bvh", "xsens_style_test2_yxz.bvh"),
        ("xsens_style_test2_yxz.bvh", "cmu_02_01_walk.bvh"), ("pymo_av_8walk_xyz.bvh", "pybvh_test3_60j_mixed_orders.bvh"),
        ("pybvh_test3_60j_mixed_orders.bvh", "bvhtoolbox_walk01_exp3.bvh"),
        ("bvhtoolbox_walk01_exp3.bvh", "pymo_av_8walk_xyz.bvh"), ("bvhio_biovision_example.bvh", "cmu_12_01_walk.bvh"),
        ("cmu_12_01_walk.bvh", "bvhio_biovision_example.bvh"),
        ("SYNTHETIC_pybvh_rotation_first_root.bvh", "xsens_style_test2_yxz.bvh"),
        ("cmu_01_01_jumps_long.bvh", "pymo_av_8walk_xyz.bvh")]


def _inputs() -> list[Path]:
    files = [real_path(name) for name in real_names()]
    files += sorted((ROOT / "data").glob("*.bvh"))
    files += sorted((ROOT / "tests" / "fixtures").glob("*.bvh"))
    return files


def repeated(src: Path, times: int, dst: Path) -> Path:
    """``src`` with its frames repeated ``times`` times (a clip long enough for several frame
    blocks per thread), written to ``dst``."""
    lines = src.read_bytes().decode().splitlines()
    i = next(k for k, line in enumerate(lines) if line.strip().lower().startswith("frames:"))
    frames = [line for line in lines[i + 2:] if line.strip()]
    text = lines[:i] + [f"Frames: {len(frames) * times}", lines[i + 1]] + frames * times
    dst.write_text("\n".join(text) + "\n")
    return dst


def cases(quick: bool, work: Path) -> list[tuple[str, list[str]]]:
    """(name, arguments after ``retarget SRC -o OUT``) of every run; SRC is the first argument
    (or the command and its arguments, for ``info`` and ``map``)."""
    out: list[tuple[str, list[str]]] = []
    if not quick and real_path(LONG) is not None:
        longer = repeated(real_path(LONG), 10, work / "long_x10.bvh")
        for mode in ("rotations", "positions"):
            for jobs in ([], ["--jobs", "1"]):
                out.append((f"{LONG} x10 {mode} legs=1.3 {' '.join(jobs)}",
                            [str(longer), "--mode", mode, "--scale", "legs=1.3", *jobs]))
    for src in _inputs():
        if quick and src.name == LONG:
            continue
        for mode in ("rotations", "positions"):
            for method in ("distance", "copy"):
                for scales in SCALES:
                    args = [str(src), "--mode", mode, "--method", method]
                    for s in scales:
                        args += ["--scale", s]
                    name = f"{src.name} {mode} {method} {' '.join(scales)}"
                    out.append((name, args))
                    if src.name == LONG and method == "distance":
                        out.append((name + " --jobs 1", args + ["--jobs", "1"]))
    pairs = [(ROOT / "data" / "table1_walk.bvh", ROOT / "data" / "table1_tall_target.bvh"),
             (real_path("cmu_02_01_walk.bvh"), real_path("cmu_12_01_walk.bvh")),
             (real_path("cmu_12_01_walk.bvh"), real_path(LONG))]
    for a, b in pairs:
        if a is None or b is None or not a.is_file() or not b.is_file():
            continue
        for mode in ("rotations", "positions"):
            for method in ("distance", "copy"):
                out.append((f"{a.name} --target {b.name} {mode} {method}",
                            [str(a), "--target", str(b), "--mode", mode, "--method", method]))
    rigs = [(real_path(a), real_path(b)) for a, b in RIGS] + [(ROOT / "data" / "table1_walk.bvh",
                                                                real_path("cmu_02_01_walk.bvh"))]
    for a, b in rigs:
        if a is None or b is None or (quick and a.name == LONG):
            continue
        for mode in ("rotations", "positions"):
            for method in ("distance", "copy"):
                out.append((f"{a.name} --target rig {b.name} {mode} {method}",
                            [str(a), "--target", str(b), "--mode", mode, "--method", method]))
        out.append((f"map {a.name} {b.name}", ["map", str(a), str(b), "--json"]))
    for src in _inputs():
        out.append((f"info {src.name}", ["info", str(src), "--json"]))
        out.append((f"info {src.name} --up x", ["info", str(src), "--json", "--up", "x"]))
    # the body found where the clip does not stand on the axis named, and on a quadruped
    walk, quadruped = real_path("cmu_02_01_walk.bvh"), ROOT / "tests" / "fixtures" / "quadruped_tail.bvh"
    if walk is not None:
        for method in ("distance", "copy"):
            out.append((f"{walk.name} legs=1.3 --up z {method}", [str(walk), "--scale", "legs=1.3", "--up", "z",
                                                                  "--method", method]))
        out.append((f"map {quadruped.name} {walk.name}", ["map", str(quadruped), str(walk), "--json"]))
    # options of the quality parts and solvers, on one short walk
    walk = ROOT / "data" / "table1_walk.bvh"
    for extra in (["--anchor", "0", "--bone-weight", "1", "--contact-weight", "0", "--smooth", "0", "--no-foot-lock"],
                  ["--solver", "lbfgs"], ["--start", "source"], ["--foot-strength", "0.5"], ["--tol", "1e-7"]):
        out.append((f"table1_walk.bvh legs=1.3 {' '.join(extra)}", [str(walk), "--scale", "legs=1.3", *extra]))
    return out


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _report_digest(path: Path) -> str:
    rep = json.loads(path.read_text())
    summary = {k: v for k, v in rep.get("summary", {}).items() if k not in TIMED}
    return _digest(json.dumps({"per_frame": rep.get("per_frame"), "summary": summary}, sort_keys=True).encode())


def _clean(text: str, work: Path) -> str:
    """``text`` with the checkout's and the work folder's paths left out (recordings of two
    checkouts compare)."""
    return text.replace(str(ROOT), "<root>").replace(str(SHARED_BVH), "<shared>").replace(
        str(DATA), "<shared>").replace(str(work), "<work>")


def run_printed(args: list[str], work: Path) -> dict:
    """``info`` or ``map``: the digest of what it prints."""
    r = subprocess.run([sys.executable, "-m", "mocap_retarget", *args], capture_output=True, cwd=ROOT)
    res = {"exit": r.returncode, "stdout": _digest(_clean(r.stdout.decode(errors="replace"), work).encode())}
    if r.returncode != 0:
        res["stderr"] = _clean(r.stderr.decode(errors="replace").strip(), work)
    return res


def run_case(args: list[str], work: Path, lean: bool = False) -> dict:
    """Digests of one run (``lean``: without ``--report``, the BVH's alone)."""
    if args[0] in ("info", "map"):
        return run_printed(args, work)
    out, rep = work / "out.bvh", work / "out.json"
    cmd = [sys.executable, "-m", "mocap_retarget", "retarget", args[0], "-o", str(out),
           *([] if lean else ["--report", str(rep)]), "--quiet", *args[1:]]
    r = subprocess.run(cmd, capture_output=True, cwd=ROOT)
    res = {"exit": r.returncode}
    if r.returncode == 0:
        res["bvh"] = _digest(out.read_bytes())
        if not lean:
            res["report"] = _report_digest(rep)
    else:  # the error line, with the checkout's paths left out (recordings of two checkouts compare)
        res["stderr"] = _clean(r.stderr.decode(errors="replace").strip(), work)
    return res


def run_batch(work: Path) -> dict:
    """One batch run over a few short files; digests of every output."""
    db, dst = work / "db", work / "batch_out"
    (db / "a").mkdir(parents=True)
    for name in ("table1_walk.bvh",):
        (db / name).write_bytes((ROOT / "data" / name).read_bytes())
    for name in ("cmu_02_01_walk.bvh", "bvhio_biovision_example.bvh", "xsens_style_test2_yxz.bvh"):
        if real_path(name) is not None:
            (db / "a" / name).write_bytes(real_path(name).read_bytes())
    r = subprocess.run([sys.executable, "-m", "mocap_retarget", "batch", str(db), str(dst), "--scale", "legs=1.3",
                        "--workers", "2", "--quiet"], capture_output=True, cwd=ROOT)
    res = {"exit": r.returncode}
    for p in sorted(dst.rglob("*.bvh")):
        res[str(p.relative_to(dst))] = _digest(p.read_bytes())
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--save", metavar="FILE.json", help="record the digests of this code's outputs")
    g.add_argument("--check", metavar="FILE.json", help="compare this code's outputs with a recording")
    ap.add_argument("--quick", action="store_true", help="short clips only")
    ap.add_argument("--jobs", type=int, default=2, help="runs in parallel (default 2)")
    ap.add_argument("--lean", action="store_true",
                    help="with --check: also run each case without --report and compare its BVH")
    args = ap.parse_args(argv)
    t0 = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        todo = cases(args.quick, Path(tmp))
        def one(item):
            i, (name, a) = item
            work = Path(tmp) / str(i)
            work.mkdir()
            return name, run_case(a, work)

        with ThreadPoolExecutor(args.jobs) as ex:
            results = dict(ex.map(one, enumerate(todo)))
        lean = {}
        if args.lean and args.check:
            def one_lean(item):
                i, (name, a) = item
                work = Path(tmp) / f"lean{i}"
                work.mkdir()
                return name, run_case(a, work, lean=True)

            with ThreadPoolExecutor(args.jobs) as ex:
                lean = dict(ex.map(one_lean, [(i, c) for i, c in enumerate(todo) if c[1][0] not in ("info", "map")]))
        bdir = Path(tmp) / "batch"
        bdir.mkdir()
        results["batch legs=1.3 --workers 2"] = run_batch(bdir)
    print(f"{len(results)} runs in {time.time() - t0:.0f} s", file=sys.stderr)
    if args.save:
        Path(args.save).parent.mkdir(parents=True, exist_ok=True)
        Path(args.save).write_text(json.dumps(results, indent=1, sort_keys=True) + "\n")
        failed = sum(1 for r in results.values() if r["exit"] != 0)
        print(f"saved {len(results)} digests to {args.save} ({failed} runs exited non-zero, recorded as such)")
        return 0
    before = json.loads(Path(args.check).read_text())
    differ = [n for n in results if n in before and results[n] != before[n]]
    missing = [n for n in before if n not in results]
    new = [n for n in results if n not in before]
    for n in differ:
        print(f"DIFFERS: {n}\n  before {before[n]}\n  after  {results[n]}")
    for n in missing:
        print(f"not run now: {n}")
    same = len(results) - len(differ) - len(new)
    print(f"{same} of {len(before)} recorded runs identical, {len(differ)} differ, {len(new)} new, "
          f"{len(missing)} not run")
    lean_differ = []
    for n, r in lean.items():
        want = before.get(n)
        if want is None:
            continue
        ok = r["exit"] == want["exit"] and (r["exit"] != 0 or r["bvh"] == want["bvh"]) and (
            r["exit"] == 0 or r.get("stderr") == want.get("stderr"))
        if not ok:
            lean_differ.append(n)
            print(f"DIFFERS without --report: {n}\n  before {want}\n  after  {r}")
    if lean:
        print(f"without --report: {len(lean) - len(lean_differ)} of {len(lean)} runs write the recorded BVH "
              f"(or the same error)")
    return 1 if differ or missing or lean_differ else 0


if __name__ == "__main__":
    sys.exit(main())

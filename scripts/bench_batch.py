"""Batch throughput: 200 clips (the real BVH files repeated, whole: 4 to 2752 frames) with 1
and 2 local workers and through a 2-worker Dask ``LocalCluster`` (its workers set up as docs/batch.md's
cluster recipe says, the profiler off; and, for comparison, with Dask's default configuration).

Each row is one ``mocap-retarget batch`` command run as a user runs it (a fresh process,
timed from start to exit: interpreter start, imports, warm-up, worker start-up and all the
conversions). The LocalCluster is started (and its workers' kernels loaded) before its row is
timed, as a cluster is long-lived.

    python scripts/bench_batch.py [--quick] [--clips 200] [--frames N] [--repeat 2] [--json rows.json]

Each worker is one core (``batch`` solves each file on one thread), so the 1-worker row is the
throughput of one core and the 2-worker rows show how it scales to two.

``rows(quick=False)`` returns the rows for ``scripts/benchmark.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCALE = ["--scale", "legs=1.3"]
SKIP = {"SYNTHETIC_pybvh_rotation_first_root.bvh"}  # 3 joints: no legs group to scale
if str(ROOT) not in sys.path:  # the LocalCluster's workers (spawned from here) import mocap_retarget
    sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
from real_files import DATA, SHARED_BVH, real_names, real_path  # noqa: E402  (tests/data/, then the shared folder)


def _cut(text: str, n: int) -> str:
    lines = text.splitlines(keepends=True)
    i = next(k for k, ln in enumerate(lines) if ln.strip().lower().startswith("frame time"))
    frames = [ln for ln in lines[i + 1:] if ln.strip()][:n]
    head = re.sub(r"(Frames:\s*)\d+", lambda m: f"{m.group(1)}{len(frames)}", "".join(lines[:i + 1]), count=1)
    return head + "".join(frames)


def make_clips(root: Path, n_clips: int, frames: int | None) -> int:
    """``n_clips`` copies of the real files (cut to ``frames`` frames when given) in 10 folders;
    returns the total frame count."""
    names = [n for n in real_names() if n not in SKIP]
    if not names:
        raise SystemExit(f"no real BVH files in {DATA} or {SHARED_BVH} (set MOCAP_SHARED_BVH)")
    texts = {n: real_path(n).read_bytes().decode() for n in names}
    if frames:
        texts = {n: _cut(t, frames) for n, t in texts.items()}
    total = 0
    for k in range(n_clips):
        name = names[k % len(names)]
        path = root / f"set{k % 10}" / f"{k:04d}_{name}"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(texts[name], newline="")
        m = re.search(r"Frames:\s*(\d+)", texts[name])
        total += int(m.group(1)) if m else 0
    return total


def _run(db: Path, out: Path, report: Path, extra: list[str]) -> tuple[float, dict]:
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "mocap_retarget", "batch", str(db), str(out), *SCALE, "--quiet",
                        "--report", str(report), *extra], capture_output=True, text=True, env=env)
    seconds = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"batch failed ({r.returncode}): {r.stderr[-2000:]}")
    return seconds, json.loads(report.read_text())


TARGET = 1.7  # 2-worker throughput over 1-worker
# The Dask rows: workers set up as the cluster recipe of docs/batch.md says (the statistical profiler off:
# it samples every thread of a worker each 10 ms, which costs these CPU-bound tasks 0-5%); and,
# for comparison, Dask's default worker configuration (not checked against the target).
README_WORKERS = {"distributed.worker.profile.enabled": False}
CLUSTERS = [("2-worker Dask LocalCluster", README_WORKERS),
            ("  same, Dask default config", {})]


def rows(quick: bool = False, n_clips: int | None = None, frames: int | None = None,
         cluster: bool = True, repeat: int | None = None) -> list[dict]:
    """Measure the batch rows; returns one dict per row.

    Keys: ``benchmark`` ("batch"), ``case``, ``workers``, ``files``, ``frames``, ``seconds`` (wall
    time of the whole command, best of ``repeat`` rounds), ``runs`` (every round's seconds),
    ``files_per_s``, ``frames_per_s``, ``speedup`` (throughput over the 1-worker row),
    ``cpu_seconds`` (CPU time of the conversions summed over files: equal across rows when the
    workers do not oversubscribe the cores; process CPU, so in a Dask worker it includes the
    worker's event-loop thread), ``thread_cpu_seconds`` (the same, CPU of the task's thread only:
    like for like across rows), ``load`` (1-minute load average before the row: other processes on
    the machine), ``cores``, ``target`` (">= 1.7x" on 2-worker rows, else None) and ``met`` (bool
    or None).
    ``quick``: 40 clips of 60 frames, one repetition (a few seconds per row); else 200 whole
    clips, 112,792 frames (about 20 s on one worker), best of 3 rounds; ``frames`` cuts every clip.
    """
    n_clips = n_clips or (40 if quick else 200)
    frames = frames or (60 if quick else None)
    repeat = repeat or (1 if quick else 3)
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError:
        cluster = False
    cases = [("1 local worker", 1, ["--workers", "1"]), ("2 local workers", 2, ["--workers", "2"])]
    best: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="mocap-bench-batch-") as d:
        d = Path(d)
        total = make_clips(d / "db", n_clips, frames)
        # the rows take turns, round after round (best of the rounds per row), so that a slow spell
        # of this shared machine does not fall on one row only
        for _round in range(repeat):
            for case, workers, extra in cases:
                _keep_best(best, _timed(case, workers, d, extra + ["--force"], total))
            if cluster:
                for case, config in CLUSTERS:
                    with dask.config.set(config), \
                            LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                         silence_logs=40) as lc, Client(lc) as client:
                        client.wait_for_workers(2)
                        from mocap_retarget.cli.batch import _warm_quietly

                        client.run(_warm_quietly)  # a long-lived cluster has its kernels loaded
                        row = _timed(case, 2, d, ["--scheduler", lc.scheduler_address, "--force"], total)
                        row["checked"] = bool(config)  # the README's worker set-up
                        _keep_best(best, row)
    out_rows = list(best.values())
    base = out_rows[0]["frames_per_s"]
    for r in out_rows:
        r["speedup"] = r["frames_per_s"] / base if base else 0.0
        checked = r["workers"] == 2 and r.get("checked", True)
        r["target"] = f">= {TARGET}x" if checked else None
        r["met"] = bool(r["speedup"] >= TARGET) if checked else None
    return out_rows


def _timed(case: str, workers: int, d: Path, extra: list[str], total: int) -> dict:
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    seconds, rep = _run(d / "db", d / f"out_{workers}_{len(extra)}", d / "r.json", extra)
    row = _row(case, workers, seconds, rep, total)
    row["load"] = load
    return row


def _keep_best(best: dict, row: dict) -> None:
    old = best.get(row["case"])
    row["runs"] = (old["runs"] if old else []) + [round(row["seconds"], 2)]
    if old is None or row["seconds"] < old["seconds"]:
        best[row["case"]] = row
    else:
        old["runs"] = row["runs"]


def _row(case: str, workers: int, seconds: float, rep: dict, total: int) -> dict:
    t = rep["totals"]
    assert t["converted"] == t["files"] and t["frames"] == total, t
    return {"benchmark": "batch", "case": case, "workers": workers, "files": t["converted"],
            "frames": t["frames"], "seconds": seconds, "files_per_s": t["converted"] / seconds,
            "frames_per_s": t["frames"] / seconds, "cores": os.cpu_count(),
            "cpu_seconds": sum(e.get("cpu_seconds") or 0.0 for e in rep["files"]),
            "thread_cpu_seconds": sum(e.get("thread_cpu_seconds") or 0.0 for e in rep["files"])}


def table(rs: list[dict]) -> str:
    lines = [f"{'batch case':<28} {'files':>6} {'frames':>7} {'seconds':>8} {'files/s':>8} {'frames/s':>9} "
             f"{'speedup':>8} {'cpu-s':>7} {'thr-s':>6} {'load':>5}  {'target':<16} all rounds (s)"]
    for r in rs:
        target = "" if r.get("target") is None else f"{r['target']} {'met' if r['met'] else 'MISSED'}"
        load = "" if r.get("load") is None else f"{r['load']:.1f}"
        lines.append(f"{r['case']:<28} {r['files']:>6} {r['frames']:>7} {r['seconds']:>8.2f} "
                     f"{r['files_per_s']:>8.2f} {r['frames_per_s']:>9.0f} {r['speedup']:>7.2f}x "
                     f"{r.get('cpu_seconds', 0.0):>7.1f} {r.get('thread_cpu_seconds', 0.0):>6.1f} {load:>5}  {target:<16} {' '.join(f'{x:.2f}' for x in r.get('runs', []))}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="40 clips of 60 frames")
    ap.add_argument("--clips", type=int, default=None, help="number of clips (default 200)")
    ap.add_argument("--frames", type=int, default=None, help="cut every clip to at most N frames (default: whole)")
    ap.add_argument("--no-cluster", action="store_true", help="skip the Dask LocalCluster row")
    ap.add_argument("--repeat", type=int, default=None, help="rounds, best per row (default 3, --quick 1)")
    ap.add_argument("--json", metavar="ROWS.json", help="also write the rows as JSON")
    args = ap.parse_args(argv)
    rs = rows(args.quick, args.clips, args.frames, cluster=not args.no_cluster, repeat=args.repeat)
    print(f"{os.cpu_count()} cores")
    print(table(rs))
    if args.json:
        Path(args.json).write_text(json.dumps(rs, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

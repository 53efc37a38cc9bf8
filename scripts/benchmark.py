"""Speed benchmark of mocap_retarget against its peers (pybvh, bvhio), issues #5 and #24.

    python scripts/benchmark.py [--quick] [--reps N] [--only fresh] [--code DIR]
                                [--md out/benchmark.md] [--json out/benchmark.json]

First the table of issue 24, fresh processes as a user runs them, side by side with pybvh 0.9's
rotation copy (read, the legs' offsets x1.3, ``retarget()``, write) in the same run, the runs of
the two taking turns (medians of ``--reps``, at least 3): read + retarget + write in-process after
a warm-up (and onto PyMO's rig against the same tree); the whole ``mocap-retarget retarget ...
--scale legs=1.3 --quiet`` process against the pybvh script on the clip tiled to 27,520 frames
and on 2,752 frames, with both peak RSS (``os.wait4``); ``--method copy``; a 10-frame file
(start-up); the peak RSS at 100k frames; ``batch`` of 20 clips on 2 workers against the
single-file command run 20 times (files/s), with each worker's peak RSS. Each row has its ratio
and target; the header gives the load average and whether the package's bytecode was cached.
``--only fresh`` measures that table alone; ``--code DIR`` measures another checkout's package
(its AOT extension built) with this script, e.g. the branch point of a change for the figures
before it.

Then, in one run on this machine and on the same files (``tests/data/``, then ``../shared/bvh``
or ``$MOCAP_SHARED_BVH``), with several repetitions (median and min-max spread):

* reading ``cmu_01_01_jumps_long.bvh`` (2752 frames): ``read_bvh`` against ``pybvh.read_bvh_file``
  and ``bvhio.readAsBvh``; writing it: ``write_bvh`` against pybvh's and bvhio's writers;
* the full retarget in-process (read, FK, solve, fit, write; default options, ``legs=1.3``) on the
  clip tiled 10x (27,520 frames) against pybvh's rotation-copy pipeline (read, offset copy by
  ``retarget()``, write) on the same file, with the distance error and foot skating of the run;
* whole processes on the 2752-frame clip: ``mocap-retarget retarget ... --scale legs=1.3`` against a
  pybvh rotation-copy script, ``mocap-retarget --help``, and a first run with a cold numba cache;
* scaling in frames (27,520 and 100k frames) and joints (22, 31 and 60-joint files tiled to
  comparable lengths): time per frame, iterations per frame, peak memory (RSS);
* the solvers: spectral (the paper's) against L-BFGS;
* the batch rows of ``scripts/bench_batch.py`` when that file exists.

Every retarget measurement runs in a fresh child process (``--child``); its peak RSS is taken
after the first timed run (one read, retarget and write, as a user's process does); numba kernels are loaded by a short warm-up clip before the timed repetitions
(the first-run cost is the "cold numba cache" row). ``--quick`` uses shorter clips and fewer
repetitions (a couple of minutes); targets are still checked, on the shorter clips.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: the checkout whose mocap_retarget is measured (``--code DIR``, e.g. a branch point for the
#: figures before a change; its AOT extension built): this one by default
CODE = Path(os.environ.get("MOCAP_BENCH_CODE") or ROOT).resolve()
CLIP = "cmu_01_01_jumps_long.bvh"
JOINT_FILES = {22: "bandai_bow_old_001.bvh", 31: CLIP, 60: "pybvh_test3_60j_mixed_orders.bvh"}
LEGS = {"legs": 1.3}
RIG = "pymo_av_8walk_xyz.bvh"  # another family's rig (PyMO/Bandai-style names, 38 joints) for the cross-skeleton row
if str(CODE) not in sys.path:
    sys.path.insert(0, str(CODE))
sys.path.insert(0, str(ROOT / "tests"))
from real_files import absent_reason, real_path  # noqa: E402  (tests/data/, then the shared folder)


# ------------------------------------------------------------------------------------ helpers
def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(CODE) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["MOCAP_BENCH_CODE"] = str(CODE)
    return env


def stats(samples: list[float]) -> dict:
    return {"median": statistics.median(samples), "min": min(samples), "max": max(samples), "n": len(samples),
            "first": samples[0], "samples": list(samples)}


def timeit(fn, reps: int, warmup: int = 1) -> dict:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return stats(ts)


def split_bvh(path: Path) -> tuple[str, str, list[str]]:
    """Header (through MOTION), the Frame Time line and the frame lines of a BVH file."""
    text = path.read_bytes().decode("utf-8-sig").replace("\r\n", "\n").replace("\r", "\n")
    head, sep, rest = text.partition("\nMOTION\n")
    if not sep:
        raise ValueError(f"{path}: no MOTION line")
    lines = rest.split("\n")
    k = next(i for i, s in enumerate(lines) if s.strip().lower().startswith("frame time"))
    frames = [s for s in lines[k + 1:] if s.strip()]
    return head + "\nMOTION\n", lines[k].strip(), frames


def tile_bvh(src: Path, dst: Path, n_frames: int) -> Path:
    """``src`` repeated to ``n_frames`` frames (root translation continued from tile to tile)."""
    head, ftime, frames = split_bvh(src)
    import numpy as np

    from mocap_retarget.bvh import format_values, parse_bvh

    motion = parse_bvh(src.read_bytes(), src, check_with_bvhio=False)
    sk = motion.skeleton
    values = motion.values
    cols = sk.channel_columns(0)
    shift = np.zeros(values.shape[1])
    for name in ("Xposition", "Zposition"):  # horizontal drift per tile (Y or Z up: both fine)
        if name in cols:
            shift[cols[name]] = values[-1, cols[name]] - values[0, cols[name]]
    reps = -(-n_frames // len(frames))
    with open(dst, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(head + f"Frames: {n_frames}\n{ftime}\n")
        written = 0
        for r in range(reps):
            take = min(len(frames), n_frames - written)
            if not shift.any() or r == 0:
                fh.write("\n".join(frames[:take]) + "\n")
            else:
                fh.write(format_values(values[:take] + r * shift))
            written += take
    return dst


def child(args: list[str], timeout: float = 3600) -> dict:
    r = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", *args], capture_output=True,
                       text=True, env=_env(), timeout=timeout, cwd=CODE)
    if r.returncode != 0:
        raise RuntimeError(f"child {args} failed:\n{r.stderr[-3000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def peak_rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# ------------------------------------------------------------------------------------ children
def child_retarget(path: str, solver: str, reps: int, out: str, heap: bool = True, rig: str | None = None,
                   one_way: bool = False) -> dict:
    """Retarget ``path`` (legs=1.3, default options) ``reps`` times; times, iterations, quality, RSS.

    ``heap``: each run (read, retarget, write) inside ``heap_kept()``, as the command line and the
    batch workers convert; else the plain library call, which leaves malloc as it is. ``rig``: onto
    that file's rig (another family's joints, map found automatically) instead of ``legs=1.3``; the
    rig is read inside each timed run, as ``--target RIG`` does. ``one_way``: ``--one-way`` (the
    solve onto the rig forward only)."""
    import contextlib

    import numpy as np

    from mocap_retarget.bvh import parse_bvh, read_bvh, write_bvh
    from mocap_retarget.cli.heap import heap_kept
    from mocap_retarget.method import solver as _solver  # noqa: F401 - numba loaded as in any retarget run
    from mocap_retarget.rig.analysis import analyse
    from mocap_retarget.method.options import RetargetOptions
    from mocap_retarget.method.pipeline import retarget
    from mocap_retarget.rig.target import make_target

    # warm-up: the numba kernels are loaded (or compiled) on a 300-frame clip of the same file
    head, ftime, frames = split_bvh(Path(path))
    warm = parse_bvh(head + f"Frames: {min(300, len(frames))}\n{ftime}\n" + "\n".join(frames[:300]) + "\n",
                     "warm-up", check_with_bvhio=False)
    del frames
    opts = RetargetOptions(solver=solver, **({"both_ways": False} if one_way else {}))
    wi = analyse(warm)

    def target_of(m, info):
        if rig is None:
            return make_target(m, scales=LEGS, analysis=info)
        return make_target(m, target=read_bvh(rig), analysis=info)

    write_bvh(retarget(warm, target_of(warm, wi), options=opts, analysis=wi).motion, out)
    del warm, wi
    rows = []
    res = motion = info = target = None
    rss_first = None
    for _ in range(reps):
        res = motion = info = target = None  # nothing of the previous repetition stays alive
        with heap_kept() if heap else contextlib.nullcontext():
            t0 = time.perf_counter()
            motion = read_bvh(path)
            t1 = time.perf_counter()
            info = analyse(motion)
            target = target_of(motion, info)
            t2 = time.perf_counter()
            res = retarget(motion, target, options=opts, analysis=info)
            t3 = time.perf_counter()
            write_bvh(res.motion, out)
            t4 = time.perf_counter()
        rows.append({"total": t4 - t0, "read": t1 - t0, "target": t2 - t1, "retarget": t3 - t2, "write": t4 - t3,
                     **{f"stage_{k}": v for k, v in res.seconds.items()}})
        if rss_first is None:  # the peak of one run (read, retarget, write) in a fresh process
            rss_first = peak_rss_mb()
    rss = rss_first if rss_first is not None else peak_rss_mb()
    rss_all = peak_rss_mb()  # all the timed runs (the quality figures below come after)
    F = motion.n_frames
    result = {"frames": F, "joints": motion.skeleton.n_joints, "rss_mb": rss, "rss_all_reps_mb": rss_all,
              "iterations": float(np.mean(res.iterations)), "iterations_median": float(np.median(res.iterations)),
              "converged": float(np.mean(res.converged)), "opts": {k: v for k, v in opts.__dict__.items()
                                                                  if isinstance(v, (int, float, str, bool))}}
    for key in rows[0]:
        result[key] = stats([r[key] for r in rows])
    result["quality"] = quality(motion, read_bvh(out, check_with_bvhio=False), res)
    return result


def quality(source, written, result) -> dict:
    """Median distance error and clip foot skating of the output as written (and of rotation copy)."""
    import numpy as np

    from mocap_retarget.method.pipeline import rotation_copy

    out = {}
    try:
        from mocap_retarget.measures.report import evaluate
    except ImportError:  # pragma: no cover
        return out
    for name, res, motion in (("method", result, written),
                              ("copy", None, None)):
        if res is None:
            res = rotation_copy(source, result.target, result.analysis)
            res.problem = result.problem
            motion = res.motion
        m = evaluate(source, motion, res)
        out[f"{name}_distance_error"] = float(np.median(m["distance_error"]))
        if "clip_foot_skating" in m:
            out[f"{name}_foot_skating"] = float(m["clip_foot_skating"])
        elif "foot_skating" in m:
            out[f"{name}_foot_skating"] = float(np.nanmean(m["foot_skating"]))
    return out


def child_pybvh(path: str, reps: int, out: str) -> dict:
    """pybvh's rotation-copy pipeline: read_bvh_file, offsets copied by retarget(), write_bvh_file."""
    import pybvh

    legs = ("UpLeg", "Leg", "Foot", "ToeBase")

    def run():
        src = pybvh.read_bvh_file(path)
        tgt = src.copy()
        for node in tgt.nodes:
            if any(node.name.endswith(s) for s in ("Leg", "Foot", "ToeBase")) and not node.name.endswith("UpLeg"):
                node.offset = node.offset * 1.3
        pybvh.write_bvh_file(src.retarget(tgt), out)
        return src.frame_count

    del legs
    s = timeit(run, reps, warmup=1)
    return {"total": s, "frames": run(), "rss_mb": peak_rss_mb()}


def child_read_numpy(path: str, reps: int) -> dict:
    """read_bvh in a process where numba is not loaded (the numpy path that ``info`` uses)."""
    from mocap_retarget.bvh import read_bvh

    s = timeit(lambda: read_bvh(path), reps)
    return {"total": s, "numba_loaded": "numba" in sys.modules}


def _bytecode_note() -> str:
    """Whether the measured package's modules start from cached bytecode (a fresh process compiles
    those that have none, where the environment writes none: ``PYTHONDONTWRITEBYTECODE``)."""
    import importlib.util

    files = sorted((CODE / "mocap_retarget").rglob("*.py"))
    fresh = 0
    for f in files:
        pyc = Path(importlib.util.cache_from_source(str(f)))
        fresh += pyc.is_file() and pyc.stat().st_mtime >= f.stat().st_mtime
    writes = "not written by the runs (PYTHONDONTWRITEBYTECODE)" if sys.dont_write_bytecode else "written by the runs"
    return f"bytecode of {fresh} of {len(files)} package modules cached, {writes}"


def _pybvh_version() -> str:
    try:
        from importlib import metadata

        return metadata.version("pybvh")
    except Exception:  # pragma: no cover
        return "?"


PYBVH_SCRIPT = """import sys, pybvh
src = pybvh.read_bvh_file(sys.argv[1])
tgt = src.copy()
for node in tgt.nodes:
    if any(node.name.endswith(s) for s in ("Leg", "Foot", "ToeBase")) and not node.name.endswith("UpLeg"):
        node.offset = node.offset * 1.3
pybvh.write_bvh_file(src.retarget(tgt), sys.argv[2])
"""


def run_child_mode(argv: list[str]) -> int:
    kind = argv[0]
    if kind == "retarget":
        r = child_retarget(argv[1], argv[2], int(argv[3]), argv[4], heap=len(argv) < 6 or argv[5] != "lib",
                           rig=argv[6] if len(argv) > 6 else None, one_way=len(argv) > 7 and argv[7] == "oneway")
    elif kind == "pybvh":
        r = child_pybvh(argv[1], int(argv[2]), argv[3])
    elif kind == "read_numpy":
        r = child_read_numpy(argv[1], int(argv[2]))
    else:
        raise SystemExit(f"unknown child {kind}")
    print(json.dumps(r))
    return 0


# ------------------------------------------------------------------------------------ measurements
def measure_io(reps: int) -> dict:
    import bvhio
    import pybvh

    from mocap_retarget.bvh import read_bvh, write_bvh
    from mocap_retarget.method import solver as _solver  # noqa: F401 - as in a retarget run: numba loaded

    path = str(real_path(CLIP))
    out = {}
    out["read_ours"] = timeit(lambda: read_bvh(path), reps, warmup=2)
    out["read_pybvh"] = timeit(lambda: pybvh.read_bvh_file(path), reps)
    out["read_bvhio"] = timeit(lambda: bvhio.readAsBvh(path), max(1, reps // 3), warmup=0)
    out["read_ours_numpy"] = child(["read_numpy", path, str(reps)])["total"]
    motion = read_bvh(path)
    pb = pybvh.read_bvh_file(path)
    bv = bvhio.readAsBvh(path)
    with tempfile.TemporaryDirectory() as d:
        out["write_ours"] = timeit(lambda: write_bvh(motion, f"{d}/a.bvh"), reps, warmup=2)
        out["write_ours_1"] = timeit(lambda: write_bvh(motion, f"{d}/a1.bvh", n_jobs=1), reps, warmup=1)
        out["write_pybvh"] = timeit(lambda: pybvh.write_bvh_file(pb, f"{d}/b.bvh"), reps)
        out["write_bvhio"] = timeit(lambda: bvhio.writeBvh(f"{d}/c.bvh", bv, percision=6), max(1, reps // 3),
                                    warmup=0)
    return out


def measure_process(reps: int, work: Path) -> dict:
    src = real_path(CLIP)
    script = work / "pybvh_copy.py"
    script.write_text(PYBVH_SCRIPT)
    ours = [sys.executable, "-m", "mocap_retarget", "retarget", str(src), "-o", str(work / "p_ours.bvh"),
            "--scale", "legs=1.3", "--quiet"]
    peer = [sys.executable, str(script), str(src), str(work / "p_pybvh.bvh")]
    helpcmd = [sys.executable, "-m", "mocap_retarget", "--help"]

    def wall(cmd, env=None):
        t = time.perf_counter()
        r = subprocess.run(cmd, capture_output=True, text=True, env=env or _env(), cwd=CODE)
        dt = time.perf_counter() - t
        if r.returncode != 0:
            raise RuntimeError(f"{cmd} failed: {r.stderr[-2000:]}")
        return dt

    out = {}
    for key, cmd in (("process_ours", ours), ("process_pybvh", peer), ("help", helpcmd)):
        wall(cmd)
        out[key] = stats([wall(cmd) for _ in range(reps)])
    # a cold numba cache (the first run after an install) and the run after it
    with tempfile.TemporaryDirectory() as cache:
        env = _env()
        env["NUMBA_CACHE_DIR"] = cache
        out["process_cold_cache"] = wall(ours, env)
        out["process_warm_cache"] = wall(ours, env)
    return out


# ------------------------------------------------------------------------------------ issue 24: fresh processes
#: the issue's rows: (key, what, target ratio or seconds, compared with)
FRESH_TARGETS = {
    "inprocess": 1.0,    # read + retarget + write in-process after a warm-up, over pybvh's in-process copy
    "cross": 1.2,        # the same onto PyMO's rig, over the same-tree run
    "process": 1.3,      # whole process, 27,520 frames, over the pybvh script
    "process_small": 1.6,  # whole process, 2,752 frames
    "rss": 1.5,          # peak RSS of the 27,520-frame process over pybvh's
    "copy": 1.0,         # whole process --method copy over the pybvh script
    "startup": 0.25,     # whole process on a 10-frame file, seconds
    "rss_big": 1.5,      # peak RSS of the 100k-frame process over pybvh's
}


def run_process(cmd: list[str], env: dict | None = None) -> tuple[float, float, float]:
    """Wall seconds, peak RSS (MB) and CPU seconds (user + system, all its threads) of one fresh
    process (``os.wait4``: the child's own)."""
    with tempfile.TemporaryFile() as err:
        t = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, env=env or _env(), cwd=CODE)
        _, status, usage = os.wait4(p.pid, 0)
        dt = time.perf_counter() - t
        p.returncode = os.waitstatus_to_exitcode(status)
        if p.returncode != 0:
            err.seek(0)
            raise RuntimeError(f"{cmd} failed ({p.returncode}): {err.read().decode(errors='replace')[-2000:]}")
    return dt, usage.ru_maxrss / 1024.0, usage.ru_utime + usage.ru_stime


def interleaved(cmds: dict[str, list[str]], reps: int) -> dict[str, dict]:
    """Each command once to warm the page cache (not counted), then ``reps`` rounds of all of them
    one after the other: {name: {"seconds": stats, "rss_mb": stats, "cpu_s": stats}}."""
    out: dict[str, dict] = {name: {"t": [], "rss": [], "cpu": []} for name in cmds}
    for cmd in cmds.values():
        run_process(cmd)
    for _ in range(reps):
        for name, cmd in cmds.items():
            dt, rss, cpu = run_process(cmd)
            out[name]["t"].append(dt)
            out[name]["rss"].append(rss)
            out[name]["cpu"].append(cpu)
    return {name: {"seconds": stats(v["t"]), "rss_mb": stats(v["rss"]), "cpu_s": stats(v["cpu"])}
            for name, v in out.items()}


def interleaved_children(specs: dict[str, list[str]], rounds: int) -> dict[str, dict]:
    """In-process rows: ``rounds`` rounds of child processes (each warms up, then times its
    repetitions), taking turns; every child's samples pooled: {name: {"total": stats, "rss_mb"}}."""
    pooled: dict[str, dict] = {name: {"t": [], "rss": [], "last": None} for name in specs}
    for _ in range(rounds):
        for name, args in specs.items():
            r = child(args)
            pooled[name]["t"] += r["total"]["samples"]
            pooled[name]["rss"].append(r["rss_mb"])
            pooled[name]["last"] = r
    return {name: {**v["last"], "total": stats(v["t"]), "rss_mb": max(v["rss"])} for name, v in pooled.items()}


def ours_cmd(src: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "mocap_retarget", "retarget", str(src), "-o", str(out), "--quiet", *extra]


def measure_fresh(work: Path, quick: bool, reps: int) -> dict:
    """The rows of issue 24, side by side with pybvh in the same run (see :data:`FRESH_TARGETS`)."""
    probe = subprocess.run([sys.executable, "-c", "import mocap_retarget, mocap_retarget._jit as j; "
                            "print(mocap_retarget.__file__); print(j.path())"],
                           capture_output=True, text=True, env=_env(), cwd=CODE)
    where, kernels = probe.stdout.split()
    if Path(where).resolve().parent.parent != CODE:
        raise RuntimeError(f"the processes import mocap_retarget from {where}, not {CODE}")
    R_kernels = kernels  # "aot" or "jit"
    script = work / "pybvh_copy.py"
    script.write_text(PYBVH_SCRIPT)
    n_long, n_big = (5504, 22_016) if quick else (27_520, 100_000)
    clip = real_path(CLIP)
    long = tile_bvh(clip, work / "fresh_long.bvh", n_long)
    small = tile_bvh(clip, work / "fresh_small.bvh", 2752)
    tiny = tile_bvh(clip, work / "fresh_tiny.bvh", 10)
    peer = lambda src: [sys.executable, str(script), str(src), str(work / "fresh_p.bvh")]  # noqa: E731
    legs = ("--scale", "legs=1.3")
    R: dict = {"frames": n_long, "frames_big": n_big, "kernels": R_kernels}
    log = lambda msg: print(f"  [fresh] {msg}", file=sys.stderr)  # noqa: E731
    log(f"in-process, {n_long} frames (ours and pybvh's children taking turns)")
    rounds = max(3, reps // 2)
    R["inprocess"] = interleaved_children({
        "ours": ["retarget", str(long), "spectral", "2", str(work / "fresh_o.bvh")],
        "pybvh": ["pybvh", str(long), "2", str(work / "fresh_p.bvh")]}, rounds)
    if real_path(RIG) is not None:
        log(f"in-process onto {RIG}'s rig against the same tree")
        cross = {"ours": ["retarget", str(long), "spectral", "2", str(work / "fresh_x.bvh"), "heap", str(real_path(RIG))],
                 "same": ["retarget", str(long), "spectral", "2", str(work / "fresh_o.bvh")]}
        if CODE == ROOT:  # --one-way (not an option of older checkouts measured with --code)
            cross["one_way"] = cross["ours"] + ["oneway"]
        R["cross"] = interleaved_children(cross, rounds)
    log(f"whole processes, {n_long} and 2752 frames, --method copy, a 10-frame file")
    R["process"] = interleaved({"ours": ours_cmd(long, work / "fresh_o.bvh", *legs),
                                "copy": ours_cmd(long, work / "fresh_c.bvh", *legs, "--method", "copy"),
                                "pybvh": peer(long)}, reps)
    R["process_small"] = interleaved({"ours": ours_cmd(small, work / "fresh_o.bvh", *legs),
                                      "pybvh": peer(small)}, reps)
    R["startup"] = interleaved({"ours": ours_cmd(tiny, work / "fresh_o.bvh", *legs),
                                "pybvh": peer(tiny)}, reps)
    log(f"peak RSS, {n_big} frames")
    big = tile_bvh(clip, work / "fresh_big.bvh", n_big)
    R["rss_big"] = interleaved({"ours": ours_cmd(big, work / "fresh_o.bvh", *legs), "pybvh": peer(big)},
                               1 if quick else 2)
    big.unlink()
    log("batch of 20 clips on 2 workers against the single-file command 20 times")
    R["batch"] = measure_batch20(work, quick, rounds=1 if quick else 3)
    return R


def measure_batch20(work: Path, quick: bool, rounds: int) -> dict:
    """``mocap-retarget batch`` of 20 clips (the real files, whole; cut to 200 frames with
    ``quick``) on 2 workers, and the single-file command run on each of them one after the
    other, in turns: files/s of each, and the peak RSS of each worker (from the batch report)."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import bench_batch as bb

    db = work / "batch20"
    if db.exists():
        import shutil

        shutil.rmtree(db)
    frames = bb.make_clips(db, 20, 200 if quick else None)
    files = sorted(db.rglob("*.bvh"))
    legs = ("--scale", "legs=1.3")
    out = {"files": len(files), "frames": frames, "batch_s": [], "cli_s": [], "worker_rss_mb": {}}
    report = work / "batch20.json"
    for _ in range(rounds):
        cmd = [sys.executable, "-m", "mocap_retarget", "batch", str(db), str(work / "batch20_out"), *legs,
               "--workers", "2", "--quiet", "--force", "--report", str(report)]
        dt, _, _ = run_process(cmd)
        out["batch_s"].append(dt)
        rep = json.loads(report.read_text())
        assert rep["totals"]["converted"] == len(files), rep["totals"]
        for e in rep["files"]:
            w = e.get("worker") or "?"
            if e.get("peak_rss_mb") is not None:
                out["worker_rss_mb"][w] = max(out["worker_rss_mb"].get(w, 0.0), float(e["peak_rss_mb"]))
        t = time.perf_counter()
        for k, f in enumerate(files):
            run_process(ours_cmd(f, work / f"cli_{k}.bvh", *legs))
        out["cli_s"].append(time.perf_counter() - t)
    out["batch"] = stats(out.pop("batch_s"))
    out["cli"] = stats(out.pop("cli_s"))
    return out


def fresh_rows(F: dict) -> list[list[str]]:
    """The issue-24 table: measure, mocap_retarget, peer, ratio, target, status."""
    rows = []

    def add(measure, ours, peer, ratio, target, ok):
        rows.append([measure, ours, peer, ratio, target, "met" if ok else ("missed" if ok is not None else "-")])

    def ratio_row(key, measure, a, b, peer_name, what="seconds"):
        ra = med(a[what]) / med(b[what])
        fmt = fmt_s if what == "seconds" else (lambda v: f"{med(v):.0f} MB ({v['min']:.0f}-{v['max']:.0f})")
        add(measure, fmt(a[what]), f"{peer_name} {fmt(b[what])}", f"{ra:.2f}x", f"<= {FRESH_TARGETS[key]}x",
            ra <= FRESH_TARGETS[key] + 1e-9)

    n = F["frames"]
    ip = F["inprocess"]
    add(f"read + retarget (legs=1.3) + write in-process after a warm-up, {n} frames", fmt_s(ip["ours"]["total"]),
        "pybvh copy " + fmt_s(ip["pybvh"]["total"]), f"{med(ip['ours']['total']) / med(ip['pybvh']['total']):.2f}x",
        "<= 1.0x", med(ip["ours"]["total"]) <= FRESH_TARGETS["inprocess"] * med(ip["pybvh"]["total"]))
    if "cross" in F:
        x = F["cross"]
        add(f"the same onto {RIG}'s rig, {n} frames", fmt_s(x["ours"]["total"]), "same tree " + fmt_s(x["same"]["total"]),
            f"{med(x['ours']['total']) / med(x['same']['total']):.2f}x", "<= 1.2x",
            med(x["ours"]["total"]) <= FRESH_TARGETS["cross"] * med(x["same"]["total"]))
        if "one_way" in x:
            add(f"the same with --one-way (the solve onto the rig forward only), {n} frames", fmt_s(x["one_way"]["total"]),
                "same tree " + fmt_s(x["same"]["total"]), f"{med(x['one_way']['total']) / med(x['same']['total']):.2f}x",
                "(info)", None)
    pr = F["process"]
    ratio_row("process", f"whole process `retarget --scale legs=1.3 --quiet`, {n} frames", pr["ours"], pr["pybvh"],
              "pybvh script")
    ratio_row("process_small", "the same, 2752 frames", F["process_small"]["ours"], F["process_small"]["pybvh"],
              "pybvh script")
    ratio_row("rss", f"peak RSS of the {n}-frame process", pr["ours"], pr["pybvh"], "pybvh", what="rss_mb")
    ratio_row("copy", f"whole process `--method copy`, {n} frames", pr["copy"], pr["pybvh"], "pybvh script")
    st = F["startup"]
    add("whole process on a 10-frame file (start-up)", fmt_s(st["ours"]["seconds"]),
        "pybvh script " + fmt_s(st["pybvh"]["seconds"]), f"{med(st['ours']['seconds']) / med(st['pybvh']['seconds']):.2f}x",
        f"<= {FRESH_TARGETS['startup']} s", med(st["ours"]["seconds"]) <= FRESH_TARGETS["startup"])
    ratio_row("rss_big", f"peak RSS of the {F['frames_big']}-frame process", F["rss_big"]["ours"], F["rss_big"]["pybvh"],
              "pybvh", what="rss_mb")
    for key, name, what in (("process", "ours", f"{n} frames"), ("process", "copy", f"`--method copy`, {n} frames"),
                            ("process_small", "ours", "2752 frames"), ("startup", "ours", "10-frame file")):
        a, p = F[key][name], F[key]["pybvh"]
        if "cpu_s" in a and "cpu_s" in p:  # what a loaded machine moves less than wall seconds
            add(f"CPU seconds (user + system, all threads) of the whole process, {what}", f"{med(a['cpu_s']):.2f} s",
                f"pybvh script {med(p['cpu_s']):.2f} s", f"{med(a['cpu_s']) / med(p['cpu_s']):.2f}x", "(info)", None)
    b = F.get("batch")
    if b:
        fb, fc = b["files"] / med(b["batch"]), b["files"] / med(b["cli"])
        mem = b["worker_rss_mb"]
        add(f"batch of {b['files']} clips ({b['frames']} frames), 2 workers", f"{fb:.2f} files/s ({fmt_s(b['batch'])})",
            f"single-file command x{b['files']}: {fc:.2f} files/s ({fmt_s(b['cli'])})", f"{fb / fc:.2f}x", "(info)",
            None)
        if mem:
            add("peak RSS per batch worker", ", ".join(f"{v:.0f} MB" for v in sorted(mem.values())), "-", "-", "(info)",
                None)
    return rows


# ------------------------------------------------------------------------------------ table
def fmt_s(s: dict | float) -> str:
    if isinstance(s, dict):
        m, lo, hi = s["median"], s["min"], s["max"]
        return f"{m * 1e3:.1f} ms ({lo * 1e3:.0f}-{hi * 1e3:.0f})" if m < 1 else f"{m:.2f} s ({lo:.2f}-{hi:.2f})"
    return f"{s * 1e3:.0f} ms" if s < 1 else f"{s:.2f} s"


def med(s) -> float:
    return s["median"] if isinstance(s, dict) else float(s)


def stage_medians(run: dict) -> str:
    """'read 0.05, target 0.01, ...': the median seconds of each timed part of a retarget child's runs."""
    return ", ".join(f"{k.removeprefix('stage_')} {med(v):.2f}" for k, v in run.items()
                     if isinstance(v, dict) and "median" in v and k not in ("total", "retarget"))


def build_rows(R: dict, quick: bool) -> tuple[list[list[str]], list[str]]:
    rows = []
    notes = []

    def add(measure, ours, peer, ratio, target, ok):
        rows.append([measure, ours, peer, ratio, target, "met" if ok else ("missed" if ok is not None else "-")])

    io = R["io"]
    r = med(io["read_ours"])
    add("read 2752 frames (numba loaded)", fmt_s(io["read_ours"]), "pybvh " + fmt_s(io["read_pybvh"]),
        f"{med(io['read_pybvh']) / r:.1f}x faster", ">= 1x pybvh", r <= med(io["read_pybvh"]))
    add("read 2752 frames", fmt_s(io["read_ours"]), "bvhio " + fmt_s(io["read_bvhio"]),
        f"{med(io['read_bvhio']) / r:.0f}x faster", ">= 20x bvhio", med(io["read_bvhio"]) / r >= 20)
    add("read 2752 frames (no numba: `info`)", fmt_s(io["read_ours_numpy"]), "pybvh " + fmt_s(io["read_pybvh"]),
        f"{med(io['read_pybvh']) / med(io['read_ours_numpy']):.1f}x faster", "(info only)", None)
    w = med(io["write_ours"])
    add("write 2752 frames", fmt_s(io["write_ours"]), "pybvh " + fmt_s(io["write_pybvh"]),
        f"{med(io['write_pybvh']) / w:.1f}x faster", ">= 1x pybvh", w <= med(io["write_pybvh"]))
    add("write 2752 frames", fmt_s(io["write_ours"]), "bvhio " + fmt_s(io["write_bvhio"]),
        f"{med(io['write_bvhio']) / w:.0f}x faster", "-", None)
    if "write_ours_1" in io:  # the default formats in both cores from 2000 frames on; pybvh uses one
        w1 = med(io["write_ours_1"])
        add("write 2752 frames, one thread (`n_jobs=1`)", fmt_s(io["write_ours_1"]), "pybvh " + fmt_s(io["write_pybvh"]),
            f"{med(io['write_pybvh']) / w1:.1f}x faster", "(info only)", None)

    full, peer = R["full"], R["full_pybvh"]
    F = full["frames"]
    fps = F / med(full["total"])
    ratio = med(full["total"]) / med(peer["total"])
    add(f"full retarget in-process, {F} frames", f"{fmt_s(full['total'])}, {fps:.0f} frames/s",
        f"pybvh copy {fmt_s(peer['total'])}, {F / med(peer['total']):.0f} frames/s", f"{ratio:.2f}x slower",
        "<= 3x pybvh", ratio <= 3.0)
    notes.append(f"full retarget stages (s, median): {stage_medians(full)}; iterations/frame {full['iterations']:.1f} "
                 f"(median {full['iterations_median']:.0f}), converged {full['converged'] * 100:.2f}%")
    q = full.get("quality", {})
    if q:
        parts = [f"distance error median {q['method_distance_error']:.4f} (rotation copy {q['copy_distance_error']:.4f})"]
        if "method_foot_skating" in q:
            parts.append(f"foot skating {q['method_foot_skating']:.5f} (rotation copy {q['copy_foot_skating']:.5f})")
        else:
            parts.append("foot skating: no metric in mocap_retarget.measures.metrics")
        notes.append(f"quality of the timed {F}-frame run, as written: " + "; ".join(parts))

    if "cross" in R:
        x = R["cross"]
        ratio = med(x["total"]) / med(full["total"])
        add(f"cross-skeleton retarget in-process, {x['frames']} frames onto {RIG}'s rig",
            f"{fmt_s(x['total'])}, {x['frames'] / med(x['total']):.0f} frames/s",
            f"same tree (legs=1.3) {fmt_s(full['total'])}", f"{ratio:.2f}x", "<= 1.5x same tree", ratio <= 1.5)
        notes.append(f"cross-skeleton stages (s, median): {stage_medians(x)}; iterations/frame {x['iterations']:.1f}, "
                     f"peak RSS {x['rss_mb']:.0f} MB (same tree {full['rss_mb']:.0f} MB)")
        q = x.get("quality", {})
        if q:
            notes.append(f"quality of the cross-skeleton run, as written: distance error median "
                         f"{q['method_distance_error']:.4f} (cross-rig rotation copy {q['copy_distance_error']:.4f})")

    pr = R["process"]
    ratio = med(pr["process_ours"]) / med(pr["process_pybvh"])
    add("whole process, 2752 frames", fmt_s(pr["process_ours"]), "pybvh script " + fmt_s(pr["process_pybvh"]),
        f"{ratio:.2f}x slower", "<= 4x pybvh", ratio <= 4.0)
    add("`mocap-retarget --help`", fmt_s(pr["help"]), "-", "-", "< 0.3 s", med(pr["help"]) < 0.3)
    add("whole process, cold numba cache (1st run)", fmt_s(pr["process_cold_cache"]),
        "then " + fmt_s(pr["process_warm_cache"]), "-", "(compiles once)", None)

    sc = R["scaling"]
    small, big = sc["frames_small"], sc["frames_big"]
    per_s = med(small["total"]) / small["frames"]
    per_b = med(big["total"]) / big["frames"]
    add(f"time/frame at {big['frames']} vs {small['frames']} frames",
        f"{per_b * 1e6:.0f} us vs {per_s * 1e6:.0f} us", "-", f"{per_b / per_s:.2f}x", "<= 1.2x", per_b / per_s <= 1.2)
    if "first" in big["total"] and "first" in small["total"]:
        fb, fs = big["total"]["first"] / big["frames"], small["total"]["first"] / small["frames"]
        add(f"time/frame at {big['frames']} vs {small['frames']} frames, first run of each process",
            f"{fb * 1e6:.0f} us vs {fs * 1e6:.0f} us", "-", f"{fb / fs:.2f}x", "(fresh memory)", None)
    if "lib_big" in sc:  # retarget() called from a program, which leaves malloc's thresholds as they are
        lb, ls = sc["lib_big"], sc["lib_small"]
        pb, ps = med(lb["total"]) / lb["frames"], med(ls["total"]) / ls["frames"]
        add(f"library call (no heap_kept), time/frame at {lb['frames']} vs {ls['frames']} frames",
            f"{pb * 1e6:.0f} us vs {ps * 1e6:.0f} us", f"with heap_kept {per_b * 1e6:.0f} us vs {per_s * 1e6:.0f} us",
            f"{pb / ps:.2f}x", "(the library path)", None)
        notes.append(f"the library path (`retarget()` from a program, no `heap_kept()`) costs {pb / per_b:.2f}x "
                     f"per frame at {lb['frames']} frames and {ps / per_s:.2f}x at {ls['frames']} frames what the "
                     f"command line's conversions cost; peak RSS {lb['rss_mb']:.0f} MB vs {big['rss_mb']:.0f} MB")

    for J, r in sorted(sc["joints"].items(), key=lambda kv: int(kv[0])):
        J = int(J)
        base = sc["joints"]["31"] if "31" in sc["joints"] else sc["joints"][31]
        rel = (med(r["total"]) / r["frames"]) / (med(base["total"]) / base["frames"])
        bound = (J / 31) ** 2
        add(f"time/frame, {J} joints ({r['frames']} frames)",
            f"{med(r['total']) / r['frames'] * 1e6:.0f} us, {r['iterations']:.0f} it/frame, {r['rss_mb']:.0f} MB", "-",
            f"{rel:.2f}x of 31 joints", f"<= (J/31)^2 = {bound:.2f}", rel <= bound + 1e-9 if J != 31 else None)
    rss_clip = sc["rss_clip"]
    add("peak RSS, 2752 frames", f"{rss_clip['rss_mb']:.0f} MB", f"pybvh {R['full_pybvh_clip']['rss_mb']:.0f} MB",
        "-", "< 300 MB", rss_clip["rss_mb"] < 300)
    add(f"peak RSS, {big['frames']} frames", f"{big['rss_mb']:.0f} MB", "-", "-",
        "< 1.5 GB" + (" (at 100k)" if big["frames"] < 100_000 else ""), big["rss_mb"] < 1536)
    if "rss_all_reps_mb" in big:
        notes.append(f"peak RSS is that of the first run in a fresh process (read, retarget, write); the "
                     f"{big['total']['n']} runs of {big['frames']} frames one after another in one process "
                     f"peak at {big['rss_all_reps_mb']:.0f} MB")

    for name, r in R["solvers"].items():
        solve = med(r["stage_solve"])
        add(f"solver {name}, {r['frames']} frames", f"solve {solve:.2f} s, {r['frames'] / solve:.0f} frames/s",
            f"{r['iterations']:.1f} it/frame", f"total {fmt_s(r['total'])}", "(compare)", None)
    if quick:
        notes.append("--quick: shorter clips and fewer repetitions than the targets name")
    return rows, notes


def markdown(rows: list[list[str]], notes: list[str], header: str) -> str:
    cols = ["measure", "mocap_retarget", "peer", "ratio", "target", "status"]
    out = [header, "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    out += [""] + [f"- {n}" for n in notes]
    return "\n".join(out) + "\n"


def text_table(rows: list[list[str]]) -> str:
    cols = ["measure", "mocap_retarget", "peer", "ratio", "target", "status"]
    width = [max(len(c), *(len(r[i]) for r in rows)) for i, c in enumerate(cols)]
    line = lambda r: "  ".join(v.ljust(width[i]) for i, v in enumerate(r))  # noqa: E731
    return "\n".join([line(cols), line(["-" * w for w in width])] + [line(r) for r in rows])


# ------------------------------------------------------------------------------------ main
def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--child":
        return run_child_mode(argv[1:])
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="short clips, few repetitions")
    ap.add_argument("--reps", type=int, default=None, help="repetitions (default 7, quick 3)")
    ap.add_argument("--md", default=str(ROOT / "out" / "benchmark.md"), help="Markdown table path")
    ap.add_argument("--json", default=None, help="also write the raw measurements as JSON")
    ap.add_argument("--no-batch", action="store_true", help="skip scripts/bench_batch.py's rows")
    ap.add_argument("--only", choices=("all", "fresh"), default="all",
                    help="'fresh': issue 24's table only (fresh processes side by side with pybvh)")
    ap.add_argument("--code", default=None, metavar="DIR",
                    help="measure the mocap_retarget of another checkout (its AOT extension built), e.g. the "
                         "branch point of a change, with this script")
    args = ap.parse_args(argv)
    if args.code:
        global CODE
        CODE = Path(args.code).resolve()
        if not (CODE / "mocap_retarget" / "__init__.py").is_file():
            print(f"benchmark: {CODE} holds no mocap_retarget package", file=sys.stderr)
            return 1
    if real_path(CLIP) is None:
        print(f"benchmark: {absent_reason(CLIP)}", file=sys.stderr)
        return 1
    quick = args.quick
    reps = args.reps or (3 if quick else 7)
    big_reps = 1 if quick else 5  # clip-sized runs: medians of 5 (this shared machine varies by 10-20%)
    n_small = 5504 if quick else 27_520
    n_big = 22_016 if quick else 100_000
    n_joint = 5504 if quick else 27_520
    t_start = time.perf_counter()
    R: dict = {"load_before": os.getloadavg()}
    with tempfile.TemporaryDirectory(prefix="mocap-bench-") as work:
        work = Path(work)
        log = lambda msg: print(f"[{time.perf_counter() - t_start:6.1f} s] {msg}", file=sys.stderr)  # noqa: E731
        log("fresh processes (issue 24)")
        R["fresh"] = measure_fresh(work, quick, reps=max(3, args.reps or 5))
        R["load_fresh"] = os.getloadavg()
        if args.only == "fresh":
            return _report(R, quick, reps, args, t_start, only_fresh=True)
        log("reading and writing")
        R["io"] = measure_io(reps)
        small = tile_bvh(real_path(CLIP), work / "tiled_small.bvh", n_small)
        log(f"full retarget, {n_small} frames")
        R["full"] = child(["retarget", str(small), "spectral", str(big_reps), str(work / "o.bvh")])
        R["full_pybvh"] = child(["pybvh", str(small), str(big_reps), str(work / "p.bvh")])
        R["full_pybvh_clip"] = child(["pybvh", str(real_path(CLIP)), str(reps), str(work / "p.bvh")])
        if real_path(RIG) is not None:
            log(f"cross-skeleton retarget, {n_small} frames onto {RIG}'s rig")
            R["cross"] = child(["retarget", str(small), "spectral", str(big_reps), str(work / "x.bvh"), "heap",
                                str(real_path(RIG))])
        else:
            log(f"cross-skeleton row skipped: {absent_reason(RIG)}")
        log("whole processes")
        R["process"] = measure_process(reps, work)
        log("scaling")
        sc = {"frames_small": R["full"]}
        sc["rss_clip"] = child(["retarget", str(real_path(CLIP)), "spectral", "1", str(work / "o.bvh")])
        big = tile_bvh(real_path(CLIP), work / "tiled_big.bvh", n_big)
        sc["frames_big"] = child(["retarget", str(big), "spectral", str(big_reps), str(work / "o.bvh")])
        log("library path (no heap_kept)")
        sc["lib_small"] = child(["retarget", str(small), "spectral", str(big_reps), str(work / "o.bvh"), "lib"])
        sc["lib_big"] = child(["retarget", str(big), "spectral", str(big_reps), str(work / "o.bvh"), "lib"])
        big.unlink()
        sc["joints"] = {}
        for J, name in JOINT_FILES.items():
            if J == 31 and n_joint == n_small:
                sc["joints"][str(J)] = R["full"]
                continue
            if real_path(name) is None:
                log(f"{J} joints skipped: {absent_reason(name)}")
                continue
            f = tile_bvh(real_path(name), work / f"j{J}.bvh", n_joint)
            sc["joints"][str(J)] = child(["retarget", str(f), "spectral", str(big_reps), str(work / "o.bvh")])
        R["scaling"] = sc
        log("solvers")
        R["solvers"] = {"spectral": R["full"],
                        "lbfgs": child(["retarget", str(small), "lbfgs", str(big_reps), str(work / "o.bvh")])}
        batch_rows = None
        bench_batch = ROOT / "scripts" / "bench_batch.py"
        if bench_batch.is_file() and not args.no_batch:
            log("batch rows (scripts/bench_batch.py)")
            try:
                sys.path.insert(0, str(bench_batch.parent))
                import bench_batch as bb

                batch_rows = bb.rows(quick=quick)
                R["batch"] = batch_rows
            except Exception as exc:  # the batch rows are extra: report, don't fail the benchmark
                R["batch_error"] = f"{type(exc).__name__}: {exc}"
    return _report(R, quick, reps, args, t_start, batch_rows=batch_rows, bb=bb if batch_rows else None)


def _report(R: dict, quick: bool, reps: int, args, t_start: float, only_fresh: bool = False, batch_rows=None,
            bb=None) -> int:
    """Print the tables, write the Markdown (and JSON); returns the exit code."""
    import platform

    R["load_after"] = os.getloadavg()
    fresh = fresh_rows(R["fresh"])
    rows, notes = ([], []) if only_fresh else build_rows(R, quick)
    bytecode = _bytecode_note()
    header = (f"Benchmark (`python scripts/benchmark.py{' --quick' if quick else ''}"
              f"{' --only fresh' if only_fresh else ''}`): {os.cpu_count()} cores, "
              f"Python {platform.python_version()}, {reps} repetitions (median, min-max), "
              f"OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', 'unset')}; code measured: "
              f"{'this checkout' if CODE == ROOT else CODE.name} ({R['fresh'].get('kernels', '?')} kernels); "
              f"load average (1 min) "
              f"{R['load_before'][0]:.1f} before, {R['load_fresh'][0]:.1f} after the fresh-process rows, "
              f"{R['load_after'][0]:.1f} at the end; {bytecode}")
    fresh_head = (f"Fresh processes (issue 24), side by side with pybvh {_pybvh_version()} in this run, the runs "
                  "taking turns (medians):")
    print(header)
    print()
    print(fresh_head)
    print(text_table(fresh))
    if rows:
        print()
        print(text_table(rows))
    for n in notes:
        print("- " + n)
    md = markdown(fresh, [], header + "\n\n" + fresh_head)
    if rows:
        md += "\n" + markdown(rows, notes, "All rows (earlier issues' targets):")
    if batch_rows:
        print(bb.table(batch_rows))
        md += "\n```\n" + bb.table(batch_rows) + "\n```\n"
    elif "batch_error" in R:
        print(f"batch rows failed: {R['batch_error']}")
    every = fresh + rows
    missed = sum(1 for r in every if r[-1] == "missed")
    print(f"{sum(1 for r in every if r[-1] == 'met')} targets met, {missed} missed "
          f"({time.perf_counter() - t_start:.0f} s)")
    if args.md:
        Path(args.md).parent.mkdir(parents=True, exist_ok=True)
        Path(args.md).write_text(md)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(R, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``mocap-retarget batch``: a synthetic database on local workers and on a real Dask LocalCluster.

The database is the shared BVH files cut to at most ``CUT`` frames, copied under nested folders
with mixed-case suffixes, plus broken files and a non-BVH file. References are single-file runs of
``mocap-retarget retarget`` (in process, through ``cli.main``) on each distinct input.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import PRESENT_FILES, shared

from mocap_retarget.cli import commands as cli
from mocap_retarget.cli.batch import LOG_NAME, find_inputs

pytestmark = pytest.mark.batch  # local workers and Dask: not in .ci/run's second (arithmetic) run

CUT = 120
SCALE = ["--scale", "legs=1.3"]
ROOT = Path(__file__).resolve().parent.parent
# (folder, suffix) placements of the shared files; mixed-case suffixes on purpose
PLACES = [("", ".bvh"), ("cmu/sub", ".BVH"), ("other/deep/er", ".Bvh")]
BROKEN = {
    "broken/no_motion.bvh": "no MOTION",
    "broken/short_frame.BVH": "values",
    "broken/empty.bvh": "",
    "broken/not_really.bvh": "",
    "broken/no_legs.bvh": "no 'legs' group",  # a good file whose target cannot be built
}
NO_LEGS = "SYNTHETIC_pybvh_rotation_first_root.bvh"  # 3 joints: no legs to scale


def _cut(text: str, n: int) -> str:
    """The first ``n`` frames of a BVH text, original formatting and line ends kept."""
    lines = text.splitlines(keepends=True)
    i = next(k for k, ln in enumerate(lines) if ln.strip().lower().startswith("frame time"))
    frames = [ln for ln in lines[i + 1:] if ln.strip()][:n]
    head = "".join(lines[:i + 1])
    head = re.sub(r"(Frames:\s*)\d+", lambda m: f"{m.group(1)}{len(frames)}", head, count=1)
    return head + "".join(frames)


def _names() -> list[str]:
    return [n for n in PRESENT_FILES if n != NO_LEGS]


def make_database(root: Path, copies: int = 1) -> dict[str, str]:
    """Write the synthetic database under ``root``; returns {relative path of a good file: shared name}."""
    good = {}
    for c in range(copies):
        for k, name in enumerate(_names()):
            folder, suffix = PLACES[(k + c) % len(PLACES)]
            stem = Path(name).stem + (f"_{c}" if c else "")
            rel = (f"{folder}/" if folder else "") + f"{stem}{suffix}"
            path = root / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(_cut(shared(name).read_bytes().decode(), CUT).encode())
            good[rel] = name
    walk = _cut(shared("cmu_02_01_walk.bvh").read_bytes().decode(), CUT)
    (root / "broken").mkdir(exist_ok=True)
    (root / "broken/no_motion.bvh").write_text(walk.split("MOTION")[0], newline="")
    lines = walk.splitlines(keepends=True)
    lines[-5] = " ".join(lines[-5].split()[:-1]) + "\r\n"  # one value short
    (root / "broken/short_frame.BVH").write_text("".join(lines), newline="")
    (root / "broken/empty.bvh").write_text("")
    (root / "broken/not_really.bvh").write_text("this is not a BVH file\n")
    (root / "broken/no_legs.bvh").write_bytes(shared(NO_LEGS).read_bytes())
    (root / "notes.txt").write_text("not a BVH file: ignored\n")
    (root / "cmu/README.md").write_text("ignored too\n")
    return good


@pytest.fixture(scope="module")
def references(tmp_path_factory) -> dict[str, bytes]:
    """Single-file ``mocap-retarget retarget`` output of every cut shared file."""
    d = tmp_path_factory.mktemp("ref")
    refs = {}
    for name in _names():
        src = d / name
        src.write_bytes(_cut(shared(name).read_bytes().decode(), CUT).encode())
        out = d / f"out_{name}"
        assert cli.main(["retarget", str(src), "-o", str(out), *SCALE, "--quiet"]) == 0, name
        refs[name] = out.read_bytes()
    return refs


def run_cli(*args, timeout=300, **kw):
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, "-m", "mocap_retarget", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, env=env, **kw)


def snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


def log_entries(out: Path) -> list[dict]:
    log = out / LOG_NAME
    return [json.loads(x) for x in log.read_text().splitlines()] if log.exists() else []


def partials(out: Path) -> list[Path]:
    return [p for p in out.rglob(".*.part")]


def check_outputs(db: Path, out: Path, good: dict[str, str], references: dict[str, bytes]) -> None:
    for rel, name in good.items():
        got = out / rel
        assert got.is_file(), f"missing output {rel}"
        assert got.read_bytes() == references[name], f"{rel} differs from the single-file run of {name}"
        side = json.loads((out / (rel + ".json")).read_text())
        assert 0 < side["report"]["frames"] <= CUT and side["output"]["size"] == got.stat().st_size
    for rel in BROKEN:
        assert not (out / rel).exists()
    assert not (out / "notes.txt").exists() and not partials(out)
    bvhs = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file() and p.suffix.lower() == ".bvh")
    assert bvhs == sorted(good)


def check_failures(stderr: str, report: dict | None = None) -> None:
    assert f"{len(BROKEN)} of " in stderr and "file(s) failed" in stderr, stderr
    for rel, hint in BROKEN.items():
        line = next((ln for ln in stderr.splitlines() if ln.startswith("failed:") and rel in ln), None)
        assert line is not None, f"{rel} not listed as failed:\n{stderr}"
        assert hint in line
    assert re.search(r"no_motion\.bvh:\d+: ", stderr) and re.search(r"short_frame\.BVH:\d+: ", stderr)
    if report is not None:
        failed = {e["file"]: e for e in report["files"] if e["status"] == "failed"}
        assert set(failed) == set(BROKEN)
        assert failed["broken/short_frame.BVH"]["line"] and ":" in failed["broken/short_frame.BVH"]["error"]


# ------------------------------------------------------------------------------ local workers
def test_find_inputs_case_insensitive(tmp_path):
    good = make_database(tmp_path)
    rels = sorted(p.relative_to(tmp_path).as_posix() for p in find_inputs(tmp_path))
    assert rels == sorted([*good, *BROKEN])


def test_batch_two_workers_matches_single_runs(tmp_path, references):
    db, out = tmp_path / "db", tmp_path / "out"
    good = make_database(db)
    before = snapshot(db)
    rep = tmp_path / "batch.json"
    r = run_cli("batch", db, out, *SCALE, "--workers", "2", "--report", rep)
    assert r.returncode == 1, r.stderr
    check_failures(r.stderr, json.loads(rep.read_text()))
    check_outputs(db, out, good, references)
    assert snapshot(db) == before  # nothing written inside IN_DIR
    report = json.loads(rep.read_text())
    assert report["totals"]["converted"] == len(good) and report["totals"]["failed"] == len(BROKEN)
    assert report["totals"]["frames"] == sum(e["frames"] for e in report["files"])
    assert "2 local worker processes" in report["runner"]
    for e in report["files"]:
        assert set(e) >= {"file", "status", "frames", "seconds", "error", "summary"}
        if e["status"] == "ok":
            assert e["summary"]["frames"] == e["frames"] > 0 and e["error"] is None
            assert e["summary"]["bone_error"]["max"] <= 1e-6
    assert len(log_entries(out)) == len(good)
    assert len({e["pid"] for e in log_entries(out)}) == 2  # both workers took files
    assert "frames/s" in r.stderr  # the summary line
    assert "batch: 100%" in r.stderr and f"{len(good) + len(BROKEN)}/{len(good) + len(BROKEN)}" in r.stderr

    # rerun: everything up to date is skipped, failures are tried (and reported) again
    outputs = snapshot(out)
    r = run_cli("batch", db, out, *SCALE, "--workers", "2", "--report", rep, "--quiet")
    assert r.returncode == 1
    check_failures(r.stderr)
    report = json.loads(rep.read_text())
    assert report["totals"]["skipped"] == len(good) and report["totals"]["converted"] == 0
    assert all(e["summary"] for e in report["files"] if e["status"] == "skipped")
    now = snapshot(out)
    assert {k: v for k, v in now.items() if ".mocap" not in k} == \
           {k: v for k, v in outputs.items() if ".mocap" not in k}
    assert len(log_entries(out)) == len(good)

    # other options: the outputs are not up to date any more
    r = run_cli("batch", db, out, "--scale", "legs=1.2", "--workers", "2", "--quiet")
    assert r.returncode == 1 and len(log_entries(out)) == 2 * len(good)
    # --force converts again
    r = run_cli("batch", db, out, "--scale", "legs=1.2", "--workers", "1", "--quiet", "--force")
    assert r.returncode == 1 and len(log_entries(out)) == 3 * len(good)
    # an input touched after its output: converted again
    first = next(iter(good))
    st = (db / first).stat()
    os.utime(db / first, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9 * 3600))
    r = run_cli("batch", db, out, "--scale", "legs=1.2", "--workers", "1", "--quiet")
    assert r.returncode == 1 and [e["file"] for e in log_entries(out)[3 * len(good):]] == [first]


def test_all_good_exit_zero_and_usage_errors(tmp_path, references):
    db, out = tmp_path / "db", tmp_path / "out"
    db.mkdir()
    (db / "A").mkdir()
    name = "cmu_02_01_walk.bvh"
    (db / "A" / "walk.BVH").write_bytes(_cut(shared(name).read_bytes().decode(), CUT).encode())
    r = run_cli("batch", db, out, *SCALE, "--workers", "2")
    assert r.returncode == 0, r.stderr
    assert (out / "A" / "walk.BVH").read_bytes() == references[name]
    assert "1 files: 1 converted" in r.stderr
    before = snapshot(db)
    for bad in (db, db / "A", db / "inside"):  # OUT_DIR is IN_DIR or inside it
        r = run_cli("batch", db, bad, *SCALE)
        assert r.returncode == 2 and "IN_DIR" in r.stderr, r.stderr
    r = run_cli("batch", db, tmp_path / "o2", *SCALE, "--report", db / "batch.json")
    assert r.returncode == 2
    assert snapshot(db) == before and not (db / "inside").exists()
    # IN_DIR inside OUT_DIR such that an output lands in IN_DIR: refused
    nested = tmp_path / "top" / "in"
    (nested / "in").mkdir(parents=True)
    (nested / "in" / "x.bvh").write_bytes((db / "A" / "walk.BVH").read_bytes())
    r = run_cli("batch", nested, tmp_path / "top", *SCALE)
    assert r.returncode == 2 and "inside IN_DIR" in r.stderr, r.stderr
    assert sorted(p.name for p in nested.rglob("*")) == ["in", "x.bvh"]
    # ... but allowed when no output lands in IN_DIR; IN_DIR's own files are never touched
    flat = tmp_path / "top2" / "in"
    flat.mkdir(parents=True)
    (flat / "x.bvh").write_bytes((db / "A" / "walk.BVH").read_bytes())
    (flat / ".mine.part").write_text("not ours")
    r = run_cli("batch", flat, tmp_path / "top2", *SCALE, "--workers", "1", "--quiet")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "top2" / "x.bvh").read_bytes() == references[name]
    assert sorted(p.name for p in flat.iterdir()) == [".mine.part", "x.bvh"]
    r = run_cli("batch", tmp_path / "nope", tmp_path / "o3")
    assert r.returncode == 1 and "not a directory" in r.stderr
    r = run_cli("batch", db, tmp_path / "o4", "--workers", "0")
    assert r.returncode == 2


def test_one_worker_is_one_core(tmp_path):
    """``--workers 1`` solves on one thread, also on a clip long enough for the single-file run
    to use two: the output is that of ``retarget --jobs 1``, the report says n_jobs 1."""
    name = "cmu_01_01_jumps_long.bvh"  # 2752 frames: retarget's default solves it in 2 threads
    db, out = tmp_path / "db", tmp_path / "out"
    db.mkdir()
    (db / "long.bvh").write_bytes(shared(name).read_bytes())
    one, two = tmp_path / "one.bvh", tmp_path / "two.bvh"
    assert cli.main(["retarget", str(db / "long.bvh"), "-o", str(one), *SCALE, "--quiet", "--jobs", "1"]) == 0
    assert cli.main(["retarget", str(db / "long.bvh"), "-o", str(two), *SCALE, "--quiet", "--jobs", "2"]) == 0
    r = run_cli("batch", db, out, *SCALE, "--workers", "1", "--quiet", "--report", tmp_path / "r.json")
    assert r.returncode == 0, r.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["options"]["n_jobs"] == 1
    assert (out / "long.bvh").read_bytes() == one.read_bytes()
    assert one.read_bytes() != two.read_bytes()  # so the check above tells the two apart


def test_kill_half_way_then_resume(tmp_path, references):
    db, out = tmp_path / "db", tmp_path / "out"
    good = make_database(db, copies=3)
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, "-m", "mocap_retarget", "batch", str(db), str(out), *SCALE,
                             "--workers", "2", "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env=env, start_new_session=True)
    deadline = time.monotonic() + 120
    try:
        while len(log_entries(out)) < 3:
            assert proc.poll() is None, "the batch ended before it could be killed"
            assert time.monotonic() < deadline, "no output after 120 s"
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the batch process, its worker processes and the forkserver
        proc.wait(timeout=60)
        proc.stderr.close()
    done_at_kill = {e["file"] for e in log_entries(out)}
    assert 3 <= len(done_at_kill) < len(good)  # killed half-way
    outputs = {rel: (out / rel).stat().st_mtime_ns for rel in good if (out / rel).exists()}
    assert set(outputs) >= done_at_kill
    (out / "cmu/sub").mkdir(parents=True, exist_ok=True)
    (out / "cmu/sub/.leftover.BVH.0123abcd.part").write_text("half a file")  # as a kill can leave
    n_log = len(log_entries(out))

    r = run_cli("batch", db, out, *SCALE, "--workers", "2", "--report", tmp_path / "b.json")
    assert r.returncode == 1, r.stderr
    check_failures(r.stderr)
    check_outputs(db, out, good, references)  # nothing missing, no partial file left
    second = [e["file"] for e in log_entries(out)[n_log:]]
    assert len(second) == len(set(second))
    assert not set(second) & set(outputs)  # nothing complete converted twice
    assert set(second) | set(outputs) == set(good)
    for rel, mtime in outputs.items():
        assert (out / rel).stat().st_mtime_ns == mtime
    report = json.loads((tmp_path / "b.json").read_text())
    assert report["totals"]["skipped"] == len(outputs)
    assert report["totals"]["partial_files_removed"] >= 1


# ------------------------------------------------------------------------------ Dask
@pytest.fixture(scope="module")
def dask_cluster():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=40)
    client = distributed.Client(cluster)
    yield cluster, client
    client.close()
    cluster.close()


def test_dask_localcluster_same_outputs(tmp_path, references, dask_cluster):
    cluster, client = dask_cluster
    db, out = tmp_path / "db", tmp_path / "out"
    good = make_database(db)
    rep = tmp_path / "batch.json"
    r = run_cli("batch", db, out, *SCALE, "--scheduler", cluster.scheduler_address, "--report", rep)
    assert r.returncode == 1, r.stderr
    check_failures(r.stderr, json.loads(rep.read_text()))
    check_outputs(db, out, good, references)
    report = json.loads(rep.read_text())
    assert cluster.scheduler_address in report["runner"]
    workers = {w for w in client.run(os.getpid).values()}
    assert {e["pid"] for e in log_entries(out)} <= workers  # converted by the cluster's workers
    r = run_cli("batch", db, out, *SCALE, "--scheduler", cluster.scheduler_address, "--report", rep)
    assert json.loads(rep.read_text())["totals"]["skipped"] == len(good)


@pytest.mark.parametrize("how", ["kill_worker", "restart"])
def test_dask_worker_lost_mid_job(tmp_path, references, dask_cluster, how):
    cluster, client = dask_cluster
    db, out = tmp_path / "db", tmp_path / "out"
    good = make_database(db, copies=2)
    rep = tmp_path / "batch.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, "-m", "mocap_retarget", "batch", str(db), str(out), *SCALE,
                             "--scheduler", cluster.scheduler_address, "--report", str(rep), "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 120
        while not log_entries(out):
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline
            time.sleep(0.01)
        if how == "restart":
            client.restart(wait_for_workers=False)
        else:
            pid = min(client.run(os.getpid).values())
            os.kill(pid, signal.SIGKILL)
        assert len(log_entries(out)) < len(good)  # the job was still running
        _, stderr = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
    client.wait_for_workers(2, timeout=60)
    assert proc.returncode == 1, stderr
    check_failures(stderr, json.loads(rep.read_text()))
    check_outputs(db, out, good, references)  # every file converted or reported
    counts = {}
    for e in log_entries(out):
        counts[e["file"]] = counts.get(e["file"], 0) + 1
    assert max(counts.values()) == 1  # none converted twice
    report = json.loads(rep.read_text())
    assert {e["file"] for e in report["files"] if e["status"] == "ok"} == set(good)


def test_batch_takes_every_retarget_option(tmp_path):
    """Every conversion option of ``retarget`` is also one of ``batch`` (and reaches the conversion)."""
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices
    dests = {name: {a.dest for a in sub[name]._actions} for name in ("retarget", "batch")}
    # not conversion options: the file paths, the plot and the progress file of a single run
    missing = dests["retarget"] - dests["batch"] - {"source", "output", "plot", "progress_file"}
    assert not missing, f"batch lacks the retarget options {sorted(missing)}"
    # one non-default option: the batch output equals the single-file output with the same option
    db, out = tmp_path / "db", tmp_path / "out"
    db.mkdir()
    src = db / "walk.bvh"
    src.write_bytes(_cut(shared("cmu_02_01_walk.bvh").read_bytes().decode(), 60).encode())
    extra = ["--mode", "positions", *(["--smooth", "0"] if "smooth" in dests["retarget"] else [])]
    ref = tmp_path / "ref.bvh"
    assert cli.main(["retarget", str(src), "-o", str(ref), *SCALE, *extra, "--quiet"]) == 0
    r = run_cli("batch", db, out, *SCALE, *extra, "--workers", "1", "--quiet")
    assert r.returncode == 0, r.stderr
    assert (out / "walk.bvh").read_bytes() == ref.read_bytes()


def test_resent_task_waits_for_the_first_one(tmp_path):
    """A task resent while the first one is still converting the same output (a Dask worker
    that is closing after ``Client.restart`` finishes its task) waits for it and keeps its
    output: one conversion, both tasks ok."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    from dataclasses import replace

    from mocap_retarget.cli.batch import Job, convert_one

    src = tmp_path / "in" / "long.bvh"
    src.parent.mkdir()
    src.write_bytes(shared("cmu_01_01_jumps_long.bvh").read_bytes())  # 2752 frames: ~0.5 s to convert
    out = tmp_path / "out"
    out.mkdir()
    job = Job(rel="long.bvh", source=str(src), output=str(out / "long.bvh"),
              options={"scales": {"legs": 1.3}, "n_jobs": 1}, fingerprint={"test": 1},
              log_path=str(out / LOG_NAME), run_id="run1")
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        list(pool.map(time.sleep, [0.5, 0.5]))  # both workers up and idle
        first = pool.submit(convert_one, job)
        time.sleep(0.1)  # the first task is converting
        again = pool.submit(convert_one, replace(job, retry=True))
        a, b = first.result(timeout=120), again.result(timeout=120)
    assert a["status"] == "ok" and b["status"] == "ok", (a, b)
    assert len(log_entries(out)) == 1  # converted once
    assert (out / "long.bvh").is_file() and not partials(out)

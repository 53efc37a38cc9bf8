"""Batch conversion of a folder tree of BVH files, on local processes or on a Dask cluster.

One task function, :func:`convert_one`, converts one file and returns a small result dict; it
never raises for bad input (the error is in the dict). Two runners send the same tasks:

* :class:`LocalRunner`: a ``concurrent.futures.ProcessPoolExecutor`` of ``--workers`` processes,
  kept alive for the whole job. Where the ``forkserver`` start method exists (Linux, macOS) the
  fork server imports the package and compiles (or loads from the numba cache) every kernel once,
  and the workers are forked from it warm; elsewhere the parent warms the numba cache on disk
  before the workers start, and each loads it in its initializer;
* :class:`DaskRunner`: a ``dask.distributed.Client`` connected to a running scheduler
  (``--scheduler tcp://HOST:PORT``) or given by the caller (a ``LocalCluster`` in the tests and
  the benchmark). The files are read and written by the workers, so the paths must be the same on
  every machine (a shared file system). Small files go several to a Dask task
  (:func:`convert_many`, which calls :func:`convert_one` on each), as a Dask task has a cost of
  its own.

Both retry a task whose worker process died (up to ``MAX_ATTEMPTS`` times); a task is idempotent,
since it first checks whether its output is already complete.

Completeness. ``OUT.bvh`` is complete when its sidecar ``OUT.bvh.json`` exists and records the
output's size and mtime (ns), the input's size and mtime (ns) and the options' fingerprint, all
matching the files on disk, and the output is not older than the input. The task retargets into
a temporary ``.OUT.bvh.<id>.part`` beside the output, writes the sidecar (atomically) describing
that file, then renames it to ``OUT.bvh``: the rename is the commit point, so a run killed at any
moment leaves either a complete output or an incomplete one that the next run converts again,
never a half-written ``OUT.bvh``. Leftover ``.*.part`` files are removed when the next batch run
on that OUT_DIR starts (a lock file keeps two batch runs off the same OUT_DIR).

Each conversion is also appended, as one JSON line, to ``OUT_DIR/.mocap-retarget-batch.log``.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import tempfile
import threading
import time
import uuid
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Iterable, Iterator

from ..errors import BVHError, MocapError, UsageError

SIDECAR_SUFFIX = ".json"
SIDECAR_FORMAT = "mocap-retarget-batch/1"
LOG_NAME = ".mocap-retarget-batch.log"
LOCK_NAME = ".mocap-retarget-batch.lock"
#: folder of OUT_DIR with the per-output conversion locks (:func:`_output_lock`), and their count
OUTPUT_LOCKS = ".mocap-retarget-batch.locks"
OUTPUT_LOCK_BUCKETS = 1024
OUTPUT_LOCK_WAIT = 600.0  # seconds a task waits for another one converting the same output
MAX_ATTEMPTS = 3
#: run_retarget parameters that are not conversion options (the batch sets them per file)
_NOT_OPTIONS = ("source_path", "output_path", "report_path", "plot_path", "quiet", "command", "measure")


# ------------------------------------------------------------------------------ planning
@dataclass
class Job:
    """One file to convert; a plain picklable record sent to the worker."""

    rel: str                 # path relative to IN_DIR, '/'-separated
    source: str              # absolute input path
    output: str              # absolute output path
    options: dict            # keyword arguments of run_retarget
    fingerprint: dict        # what makes an output reusable
    force: bool = False
    log_path: str | None = None
    run_id: str = ""
    frames_hint: int = 0     # frame count read from the header (progress only)
    command: list = field(default_factory=list)
    retry: bool = False      # a resubmission: an output completed by this very run is kept, even with force


def find_inputs(in_dir: str | os.PathLike) -> list[Path]:
    """Every ``*.bvh`` file (case-insensitive suffix) under ``in_dir``, sorted; hidden files skipped."""
    root = Path(in_dir)
    found = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for name in sorted(filenames):
            if name.lower().endswith(".bvh") and not name.startswith("."):
                p = Path(dirpath) / name
                if p.is_file():
                    found.append(p)
    return found


def _inside(child: Path, parent: Path) -> bool:
    return child == parent or parent in child.parents


def plan(in_dir: str | os.PathLike, out_dir: str | os.PathLike,
         extra_inputs: Iterable[str] = ()) -> list[tuple[str, Path, Path]]:
    """``(rel, source, output)`` for every input; refuses layouts that would write inside IN_DIR.

    Raises UsageError when OUT_DIR is IN_DIR or inside it, when an output would land inside
    IN_DIR (IN_DIR inside OUT_DIR), or when an output would be an input (symlinks included).
    """
    in_root = Path(in_dir)
    if not in_root.is_dir():
        raise MocapError(f"{in_dir}: not a directory")
    in_real = Path(os.path.realpath(in_root))
    out_real = Path(os.path.realpath(out_dir))
    if out_real == in_real:
        raise UsageError(f"{out_dir}: OUT_DIR is IN_DIR; the batch never writes inside IN_DIR")
    if _inside(out_real, in_real):
        raise UsageError(f"{out_dir}: OUT_DIR is inside IN_DIR {in_dir}; the batch never writes inside IN_DIR")
    sources = find_inputs(in_root)
    inputs = {os.path.realpath(p) for p in sources} | {os.path.realpath(p) for p in extra_inputs if p}
    jobs = []
    for src in sources:
        rel = src.relative_to(in_root)
        out = out_real / rel
        for path in (out, out.with_name(out.name + SIDECAR_SUFFIX)):
            real = Path(os.path.realpath(path))
            if _inside(real, in_real) or _inside(path, in_real):
                raise UsageError(f"{path}: output would be written inside IN_DIR {in_dir} "
                                 "(IN_DIR is inside OUT_DIR); choose another OUT_DIR")
            if str(real) in inputs:
                raise UsageError(f"{path}: output would overwrite the input {real}")
        jobs.append((rel.as_posix(), src.resolve(), out))
    return jobs


def count_frames(path: str | os.PathLike, limit: int = 1 << 22) -> int:
    """The ``Frames:`` value of a BVH header (0 when absent or unreadable); for progress only."""
    head = b""
    try:
        with open(path, "rb") as fh:
            while len(head) < limit:
                chunk = fh.read(1 << 16)
                head += chunk
                i = head.lower().find(b"frames:")
                if i >= 0 and (len(head) > i + 40 or not chunk):
                    return max(0, int(head[i + 7:i + 40].split()[0]))
                if not chunk:
                    return 0
    except (OSError, ValueError, IndexError):
        return 0
    return 0


def fingerprint(options: dict) -> dict:
    """The options that change the output (every run_retarget option but the solver's thread
    count), the target file's identity and the package version."""
    from .. import __version__

    fp = {k: v for k, v in sorted(options.items()) if k != "n_jobs" and k not in _NOT_OPTIONS}
    for key in ("scales", "bone_scales", "extra_options"):
        fp[key] = sorted(dict(fp.get(key) or {}).items())
    fp["version"] = __version__
    for key in ("target_path", "map_path"):  # a changed --target or --map file converts again
        if options.get(key):
            st = os.stat(options[key])
            fp[key.replace("_path", "_stat")] = [st.st_size, st.st_mtime_ns]
    return json.loads(json.dumps(fp))  # lists, not tuples: compares equal to the JSON read back


def clean_partials(out_dir: str | os.PathLike, keep_out: str | os.PathLike | None = None) -> int:
    """Remove leftover ``.NAME.*.part`` temporary files under ``out_dir`` (never under
    ``keep_out``, the IN_DIR when it is inside OUT_DIR); returns how many."""
    n = 0
    keep = Path(os.path.realpath(keep_out)) if keep_out is not None else None
    for dirpath, dirs, filenames in os.walk(out_dir):
        if keep is not None:
            dirs[:] = [d for d in dirs if Path(os.path.realpath(os.path.join(dirpath, d))) != keep]
        for name in filenames:
            if name.startswith(".") and name.endswith(".part"):
                try:
                    os.unlink(os.path.join(dirpath, name))
                    n += 1
                except OSError:
                    pass
    return n


# ------------------------------------------------------------------------------ the task
def sidecar_path(output: str | os.PathLike) -> Path:
    output = Path(output)
    return output.with_name(output.name + SIDECAR_SUFFIX)


def load_complete(job: Job) -> dict | None:
    """The sidecar of ``job.output`` if the output is complete and up to date, else None."""
    try:
        side = json.loads(sidecar_path(job.output).read_text(encoding="utf-8"))
        if not isinstance(side, dict) or side.get("format") != SIDECAR_FORMAT:
            return None
        ist, ost = os.stat(job.source), os.stat(job.output)
        ok = (side.get("fingerprint") == job.fingerprint
              and side["input"]["size"] == ist.st_size and side["input"]["mtime_ns"] == ist.st_mtime_ns
              and side["output"]["size"] == ost.st_size and side["output"]["mtime_ns"] == ost.st_mtime_ns
              and ost.st_mtime_ns >= ist.st_mtime_ns)
        return side if ok else None
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _result(job: Job, status: str, **kw) -> dict:
    res = {"file": job.rel, "input": job.source, "output": job.output, "status": status,
           "frames": 0, "seconds": 0.0, "error": None, "line": None, "summary": None, "warnings": [],
           "worker": f"{os.uname().nodename if hasattr(os, 'uname') else ''}:{os.getpid()}"}
    res.update(kw)
    return res


def _log(job: Job, frames: int, seconds: float) -> None:
    if not job.log_path:
        return
    line = json.dumps({"file": job.rel, "run": job.run_id, "pid": os.getpid(), "frames": frames,
                       "seconds": round(seconds, 4), "time": time.time()}) + "\n"
    fd = os.open(job.log_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line.encode())
    finally:
        os.close(fd)


def convert_one(job: Job) -> dict:
    """Convert one file (the task of both runners); never raises for bad input.

    Returns a dict: file, input, output, status ("ok", "skipped" or "failed"), frames, seconds,
    error ("file:line: message" or None), line, summary (run_retarget's report summary), warnings,
    peak_rss_mb (the worker's peak resident memory after it).
    """
    from .heap import heap_kept

    c0, th0 = time.process_time(), time.thread_time()
    with heap_kept():  # big arrays reused from file to file (see .heap)
        res = _convert_one(job)
    if "cpu_seconds" in res:  # the malloc_trim at the end included
        # process CPU (in a Dask worker: the worker's own threads too) and this thread's CPU
        res["cpu_seconds"] = time.process_time() - c0
        res["thread_cpu_seconds"] = time.thread_time() - th0
    res["peak_rss_mb"] = _peak_rss_mb()
    return res


def _peak_rss_mb() -> float | None:
    """The worker process's peak resident memory so far, MB (None where it cannot be read)."""
    try:
        import resource

        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    except (ImportError, OSError, ValueError):  # pragma: no cover - not POSIX
        return None
    return rss / (1 << 20) if sys.platform == "darwin" else rss / 1024.0


_bucket_locks: dict[int, threading.Lock] = {}
_bucket_guard = threading.Lock()


@contextmanager
def _output_lock(job: Job):
    """Held while a task checks and converts ``job.output``.

    A task resent after its worker was lost (``Client.restart``, a killed or closing worker) can
    start while the first worker's process is still finishing the same conversion; the lock
    makes it wait, and it then finds the output complete (converted by this run) instead of
    converting it again. ``flock`` on one of ``OUTPUT_LOCK_BUCKETS`` files in OUT_DIR (outputs
    hashed onto them; a clash only serializes two conversions), so the lock is released by the
    OS when the process dies; a thread lock per bucket covers two threads of one worker. After
    ``OUTPUT_LOCK_WAIT`` seconds the task goes ahead (a duplicate is better than a hang), and
    where locking is unavailable it goes ahead at once.
    """
    import zlib

    bucket = zlib.crc32(job.output.encode("utf-8", "surrogateescape")) % OUTPUT_LOCK_BUCKETS
    with _bucket_guard:
        tlock = _bucket_locks.setdefault(bucket, threading.Lock())
    fd = None
    with tlock:
        try:
            import fcntl

            folder = Path(job.log_path).parent / OUTPUT_LOCKS if job.log_path else None
            if folder is not None:
                folder.mkdir(exist_ok=True)
                fd = os.open(folder / f"{bucket:04d}", os.O_RDWR | os.O_CREAT, 0o644)
                deadline = time.monotonic() + OUTPUT_LOCK_WAIT
                while True:
                    try:
                        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                        break
                    except BlockingIOError:
                        if time.monotonic() > deadline:
                            break
                        time.sleep(0.02)
        except (ImportError, OSError):
            pass
        try:
            yield
        finally:
            if fd is not None:
                os.close(fd)  # releases the flock


def _convert_one(job: Job) -> dict:
    with _output_lock(job):
        return _convert_locked(job)


def _convert_locked(job: Job) -> dict:
    from ..files import atomic_write_text
    from .jobs import run_retarget

    t0, c0 = time.perf_counter(), time.process_time()
    side = load_complete(job) if not job.force or job.retry else None
    mine = side is not None and bool(job.run_id) and side.get("run") == job.run_id
    if side is not None and (mine or not job.force):  # up to date; or converted by this very run
        rep = side.get("report", {})                    # when a retry lost the result
        return _result(job, "ok" if mine else "skipped", frames=int(rep.get("frames", 0)),
                       seconds=float(side.get("seconds", 0.0)) if mine else 0.0,
                       summary=rep.get("summary"), warnings=rep.get("warnings", []))
    out = Path(job.output)
    tmp = out.with_name(f".{out.name}.{uuid.uuid4().hex[:12]}.part")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        ist = os.stat(job.source)
        report = run_retarget(job.source, str(tmp), quiet=True, command=job.command, **job.options)
        report["output"] = str(out)
        ost = os.stat(tmp)
        h = hashlib.sha256()
        with open(tmp, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
        side = {"format": SIDECAR_FORMAT, "file": job.rel,
                "input": {"path": job.source, "size": ist.st_size, "mtime_ns": ist.st_mtime_ns},
                "output": {"path": str(out), "size": ost.st_size, "mtime_ns": ost.st_mtime_ns,
                           "sha256": h.hexdigest()},
                "fingerprint": job.fingerprint, "run": job.run_id,
                "seconds": time.perf_counter() - t0, "report": report}
        from ..measures.report import dumps

        atomic_write_text(sidecar_path(out), dumps(side))
        os.replace(tmp, out)  # the commit point
        seconds = time.perf_counter() - t0
        _log(job, int(report["frames"]), seconds)
        return _result(job, "ok", frames=int(report["frames"]), seconds=seconds, summary=report["summary"],
                       warnings=report.get("warnings", []), cpu_seconds=time.process_time() - c0)
    except MocapError as exc:
        line = getattr(exc, "line", None)
        return _result(job, "failed", seconds=time.perf_counter() - t0, error=_where(exc, job), line=line)
    except MemoryError:
        return _result(job, "failed", seconds=time.perf_counter() - t0, error=f"{job.source}: out of memory")
    except Exception as exc:  # an internal error on one file must not stop the batch
        return _result(job, "failed", seconds=time.perf_counter() - t0,
                       error=f"{job.source}: internal error: {type(exc).__name__}: {exc}")
    finally:
        try:
            os.unlink(tmp)
        except OSError:
            pass


def _where(exc: MocapError, job: Job) -> str:
    text = str(exc)
    if isinstance(exc, BVHError) and exc.path is None:
        exc.path = job.source
        text = str(exc)
    elif not isinstance(exc, BVHError) and job.source not in text:
        text = f"{job.source}: {text}"
    return text


# ------------------------------------------------------------------------------ warm-up
_WARM_BVH = """HIERARCHY
ROOT Hips
{
 OFFSET 0 1 0
 CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
 JOINT Spine
 {
  OFFSET 0 0.3 0
  CHANNELS 3 Zrotation Xrotation Yrotation
  JOINT Head
  {
   OFFSET 0 0.3 0
   CHANNELS 3 Zrotation Xrotation Yrotation
   End Site
   {
    OFFSET 0 0.2 0
   }
  }
 }
 JOINT LeftLeg
 {
  OFFSET 0.1 -0.1 0
  CHANNELS 3 Zrotation Xrotation Yrotation
  JOINT LeftFoot
  {
   OFFSET 0 -0.45 0
   CHANNELS 3 Zrotation Xrotation Yrotation
   End Site
   {
    OFFSET 0 -0.45 0.1
   }
  }
 }
 JOINT RightLeg
 {
  OFFSET -0.1 -0.1 0
  CHANNELS 3 Zrotation Xrotation Yrotation
  JOINT RightFoot
  {
   OFFSET 0 -0.45 0
   CHANNELS 3 Zrotation Xrotation Yrotation
   End Site
   {
    OFFSET 0 -0.45 0.1
   }
  }
 }
}
MOTION
Frames: 3
Frame Time: 0.033333
0 1 0 0 0 0 5 0 0 0 3 0 10 0 0 -10 0 0 0 0 0 0 0 0
0 1 0.01 1 0 0 6 0 0 0 4 0 12 0 0 -12 0 0 0 0 0 0 0 0
0 1 0.02 2 0 0 7 0 0 0 5 0 14 0 0 -14 0 0 0 0 0 0 0 0
"""


def warm_up() -> float:
    """Compile (or load from the numba cache) every kernel of a conversion; returns seconds.

    Run once in the parent before the workers start, so that a cold cache is compiled once and
    written to disk instead of by every worker at the same time.
    """
    from .jobs import run_retarget

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="mocap-warm-") as d:
        src = Path(d) / "warm.bvh"
        src.write_text(_WARM_BVH, encoding="utf-8")
        for method in ("distance",):
            for solver in ("spectral", "lbfgs"):
                run_retarget(str(src), str(Path(d) / f"out-{solver}.bvh"), scales={"all": "1.1"},
                             method=method, solver=solver, n_jobs=1, quiet=True)
    return time.perf_counter() - t0


_WARM = False
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _warm_quietly() -> None:
    """``warm_up`` once per process, errors ignored (the conversions report their own)."""
    global _WARM
    if _WARM:
        return
    try:
        warm_up()
    except Exception:  # pragma: no cover
        pass
    _WARM = True


def _init_worker() -> None:
    """Initializer of local worker processes: kernels loaded before the first file."""
    _warm_quietly()


# ------------------------------------------------------------------------------ runners
class LocalRunner:
    """``n`` worker processes on this machine (kept alive for the whole job)."""

    def __init__(self, workers: int):
        self.workers = max(1, int(workers))
        self.description = f"{self.workers} local worker process{'es' if self.workers > 1 else ''}"
        self.warm_seconds = 0.0

    def _context(self):
        """A multiprocessing context whose workers start with the kernels loaded, one BLAS thread each."""
        import multiprocessing as mp

        saved = {v: os.environ.get(v) for v in _THREAD_VARS}
        for v in _THREAD_VARS:  # inherited by the fork server / the spawned workers only
            os.environ.setdefault(v, "1")
        t0 = time.perf_counter()
        try:
            if "forkserver" in mp.get_all_start_methods():
                from multiprocessing import forkserver

                ctx = mp.get_context("forkserver")
                ctx.set_forkserver_preload(["mocap_retarget.cli._batch_warm"])
                forkserver.ensure_running()  # compiles/loads the kernels once, in the server
            else:  # pragma: no cover - Windows
                ctx = mp.get_context("spawn")
                warm_up()  # writes the numba cache once; each worker then loads it from disk
        finally:
            for v, old in saved.items():
                if old is None:
                    os.environ.pop(v, None)
                else:
                    os.environ[v] = old
        self.warm_seconds = time.perf_counter() - t0
        return ctx

    def results(self, jobs: list[Job]) -> Iterator[dict]:
        from concurrent.futures import ProcessPoolExecutor, as_completed
        from concurrent.futures.process import BrokenProcessPool

        pending = {j.rel: j for j in jobs}
        attempts = {j.rel: 0 for j in jobs}
        ctx = self._context()
        while pending:
            pool = ProcessPoolExecutor(max_workers=min(self.workers, len(pending)), mp_context=ctx,
                                       initializer=_init_worker)
            broken = False
            try:
                futures = {pool.submit(convert_one, job): rel for rel, job in pending.items()}
                for fut in as_completed(futures):
                    rel = futures[fut]
                    try:
                        res = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    except Exception as exc:  # pickling problems and the like
                        res = _result(pending[rel], "failed", error=f"{pending[rel].source}: internal error: "
                                                                     f"{type(exc).__name__}: {exc}")
                    del pending[rel]
                    yield res
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
            if broken:
                for rel in list(pending):
                    attempts[rel] += 1
                    pending[rel] = replace(pending[rel], retry=True)
                    if attempts[rel] >= MAX_ATTEMPTS:
                        job = pending.pop(rel)
                        yield _result(job, "failed", error=f"{job.source}: the worker process died "
                                                            f"{MAX_ATTEMPTS} times while converting it")


def convert_many(jobs: list[Job]) -> list[dict]:
    """:func:`convert_one` on each job in turn: one Dask task for several small files."""
    return [convert_one(job) for job in jobs]


#: chunking of the Dask tasks (see :func:`chunks`)
CHUNK_MIN_FRAMES = 400
CHUNK_MAX_FILES = 32
CHUNKS_PER_SLOT = 4


def chunks(jobs: list[Job], slots: int, min_frames: int = CHUNK_MIN_FRAMES,
           max_files: int = CHUNK_MAX_FILES) -> list[list[Job]]:
    """The jobs (in their order: largest first) cut into consecutive chunks, one Dask task each.

    A Dask task costs a few ms of CPU in the scheduler, the client and the worker's event loop
    (about 15 ms per task in all on a loaded 2-core machine, a third of a 200-frame clip), so
    small files go several to a task. Guided sizes: each chunk takes about
    ``remaining frames / (CHUNKS_PER_SLOT * slots)`` frames (at least ``min_frames``, at most
    ``max_files`` files), so that the chunks shrink towards the end of the job and the worker
    threads (``slots``) finish together. A long clip is a chunk of its own.
    """
    slots = max(1, int(slots))
    remaining = sum(max(j.frames_hint, 1) for j in jobs)
    out: list[list[Job]] = []
    cur: list[Job] = []
    size = target = 0.0
    for job in jobs:
        if not cur:
            target = max(min_frames, remaining / (CHUNKS_PER_SLOT * slots))
        f = max(job.frames_hint, 1)
        cur.append(job)
        size += f
        remaining -= f
        if size >= target or len(cur) >= max_files:
            out.append(cur)
            cur, size = [], 0.0
    if cur:
        out.append(cur)
    return out


class DaskRunner:
    """The same tasks on a Dask distributed cluster (a scheduler address or a ``Client``).

    Small files are sent several to a task (:func:`chunks`, :func:`convert_many`); a task that is
    lost (worker killed, ``Client.restart``) is sent again one file per task, its files marked as
    retries (an output this run completed before the loss is kept, not converted again).
    """

    def __init__(self, scheduler: str | None = None, client=None):
        self.address = scheduler
        self.client = client
        self.warm = False
        addr = scheduler or getattr(getattr(client, "scheduler", None), "address", None)
        self.description = f"Dask scheduler {addr}"

    def results(self, jobs: list[Job]) -> Iterator[dict]:
        try:
            from distributed import Client, as_completed
        except ImportError:
            raise MocapError("--scheduler needs Dask distributed: pip install 'mocap_retarget[dask]'") from None

        own = self.client is None
        try:
            client = self.client or Client(self.address, timeout="30s")
        except OSError as exc:
            raise MocapError(f"cannot connect to the Dask scheduler {self.address}: {exc}") from None
        try:
            if self.warm:
                self._warm_up(client)
            yield from self._tasks(client, as_completed, jobs)
        finally:
            if own:
                client.close()

    def _warm_up(self, client) -> None:
        """The workers load the kernels before the first file (``Client.run``)."""
        try:
            client.run(_warm_quietly)
        except Exception as exc:  # cannot deserialize: the workers lack the package
            text = " ".join(str(exc).split())[:300]
            raise MocapError(f"the Dask workers at {self.description.split()[-1]} cannot run "
                             f"mocap_retarget ({type(exc).__name__}: {text}); install the same "
                             "mocap_retarget on every worker") from None

    def _tasks(self, client, as_completed, jobs: list[Job]) -> Iterator[dict]:
        """The tasks submitted, their results as they complete, a lost task sent again file by file."""
        futures = {}  # key -> the jobs of the task
        attempts = {j.rel: 0 for j in jobs}
        run = jobs[0].run_id if jobs else uuid.uuid4().hex[:8]

        def submit(job):  # one file (a resubmission)
            job = replace(job, retry=True)
            fut = client.submit(convert_many, [job], pure=False,
                                key=f"mocap-convert-{run}-{attempts[job.rel]}-{job.rel}")
            futures[fut.key] = [job]
            return fut

        def submit_chunk(i, chunk):
            fut = client.submit(convert_many, chunk, pure=False, key=f"mocap-convert-{run}-chunk{i}")
            futures[fut.key] = chunk
            return fut

        try:
            slots = sum(client.nthreads().values())
        except Exception:  # pragma: no cover
            slots = 1
        ac = as_completed([submit_chunk(i, c) for i, c in enumerate(chunks(jobs, slots))])
        for fut in ac:
            task_jobs = futures.pop(fut.key)
            res = None
            if fut.status == "finished":
                try:
                    res = fut.result()
                except Exception:  # lost between status and result: retry
                    res = None
                if res is not None:
                    fut.release()
                    yield from res
                    continue
            error = _task_error(fut)
            fut.release()
            for job in task_jobs:
                attempts[job.rel] += 1
                if attempts[job.rel] >= MAX_ATTEMPTS:
                    yield _result(job, "failed", error=f"{job.source}: task lost {MAX_ATTEMPTS} times "
                                                        f"({error or fut.status}) on the Dask cluster")
                else:  # cancelled (Client.restart), KilledWorker, lost connection: idempotent, resubmit
                    ac.add(submit(job))


def _task_error(fut) -> str | None:
    """What a task that failed raised (None for a task lost or cancelled)."""
    if fut.status != "error":
        return None
    try:
        exc = fut.exception()
        return f"{type(exc).__name__}: {exc}"
    except Exception as exc:
        return f"{type(exc).__name__}: {exc}"


# ------------------------------------------------------------------------------ the job
@dataclass
class BatchResult:
    entries: list[dict]
    report: dict

    @property
    def failed(self) -> list[dict]:
        return [e for e in self.entries if e["status"] == "failed"]


class _Lock:
    """An exclusive lock on OUT_DIR (fcntl, released by the OS if the process dies)."""

    def __init__(self, out_dir: Path):
        self.path = out_dir / LOCK_NAME
        self.fd = None

    def __enter__(self):
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            import fcntl

            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except ImportError:  # pragma: no cover - Windows
            pass
        except OSError:
            os.close(self.fd)
            raise MocapError(f"{self.path.parent}: another batch run is writing to this OUT_DIR") from None
        return self

    def __exit__(self, exc_type, *exc):
        if exc_type is None:  # a finished run leaves outputs and reports, no lock files
            import shutil

            shutil.rmtree(self.path.parent / OUTPUT_LOCKS, ignore_errors=True)
            try:
                self.path.unlink()  # while still held: a second run opening it now fails at once
            except OSError:
                pass
        os.close(self.fd)


def run_batch(in_dir: str | os.PathLike, out_dir: str | os.PathLike, *, n_jobs: int | None = None,
              workers: int | None = None, scheduler: str | None = None, client=None, force: bool = False,
              report_path: str | None = None, quiet: bool = True, command: list[str] | None = None,
              on_result: Callable[[dict], None] | None = None, **retarget_options) -> BatchResult:
    """Convert every BVH file under ``in_dir`` into the same tree under ``out_dir``.

    ``retarget_options`` are keyword arguments of :func:`~mocap_retarget.cli.jobs.run_retarget`
    (scales, bone_scales, target_path, map_path, target_up, mode, method, solver, tol, max_iter, start, up,
    extra_options...; its defaults otherwise). ``workers`` local processes (default: all cores),
    or the Dask cluster at ``scheduler`` (or the given ``client``). ``n_jobs`` is the solver's
    thread count per file: 1 by default (each worker is one core, so ``workers`` is the number
    of cores used). Returns the entries (one per input file, in path order) and the report.
    """
    t0 = time.perf_counter()
    target_path = retarget_options.get("target_path")
    target_abs = os.path.abspath(target_path) if target_path else None
    map_path = retarget_options.get("map_path")
    map_abs = os.path.abspath(map_path) if map_path else None
    options, fp = _options(retarget_options, n_jobs, target_abs, map_abs)
    for given, path in ((target_path, target_abs), (map_path, map_abs)):
        if path and not os.path.isfile(path):
            raise MocapError(f"{given}: cannot read: no such file")
    planned = plan(in_dir, out_dir, extra_inputs=[p for p in (target_abs, map_abs) if p])
    out_root = Path(os.path.realpath(out_dir))
    distributed = scheduler is not None or client is not None
    if workers is None:
        workers = os.cpu_count() or 1
    run_id = uuid.uuid4().hex[:12]
    command = list(command) if command is not None else ["mocap-retarget", "batch", *sys.argv[1:]]
    out_root.mkdir(parents=True, exist_ok=True)
    entries: dict[str, dict] = {}
    with _Lock(out_root):
        removed = clean_partials(out_root, keep_out=in_dir)
        jobs = [Job(rel=rel, source=str(src), output=str(out), options=options, fingerprint=fp, force=force,
                    log_path=str(out_root / LOG_NAME), run_id=run_id, command=command)
                for rel, src, out in planned]
        todo = _todo(jobs, force, entries)
        runner = DaskRunner(scheduler, client) if distributed else LocalRunner(min(workers, max(len(todo), 1)))
        if todo and distributed:
            runner.warm = True  # the workers load the kernels before the first file (Client.run)
        _convert(runner, todo, len(jobs), entries, quiet, on_result)
    ordered = [entries[rel] for rel, _s, _o in planned if rel in entries]
    report = _report(ordered, time.perf_counter() - t0, runner, removed, command=command, in_dir=in_dir,
                     out_root=out_root, options={**options, "force": force}, run_id=run_id)
    if report_path:
        from ..files import atomic_write_text

        atomic_write_text(report_path, json.dumps(report, indent=1, allow_nan=False) + "\n")
    return BatchResult(ordered, report)


def _options(retarget_options: dict, n_jobs: int | None, target_abs: str | None,
             map_abs: str | None) -> tuple[dict, str]:
    """Every file's options (the target and map as absolute paths, ``n_jobs`` 1 by default) and
    their fingerprint; an option :func:`~.jobs.run_retarget` does not take is refused."""
    import inspect

    from .jobs import run_retarget

    params = inspect.signature(run_retarget).parameters
    unknown = set(retarget_options) - set(params) | (set(retarget_options) & set(_NOT_OPTIONS))
    if unknown:
        raise TypeError(f"run_batch() got unexpected options {sorted(unknown)}")
    if n_jobs is None:  # a worker is one core: --workers N (or N Dask worker threads) uses N cores
        n_jobs = 1
    options = {**retarget_options, "target_path": target_abs, "map_path": map_abs, "n_jobs": n_jobs}
    for key in ("scales", "bone_scales", "extra_options"):
        if options.get(key) is not None:
            options[key] = dict(options[key])
    # the effective value of every option (run_retarget's defaults included) makes the fingerprint
    effective = {k: v.default for k, v in params.items()
                 if v.default is not inspect.Parameter.empty and k not in _NOT_OPTIONS}
    effective.update(options)
    return options, fingerprint(effective)


def _todo(jobs: list[Job], force: bool, entries: dict[str, dict]) -> list[Job]:
    """The jobs to run, largest files first (so that no worker is left with a long clip at the
    end; the entries and the report keep the path order); those already done are ``entries``."""
    todo = []
    for job in jobs:
        side = None if force else load_complete(job)
        if side is not None:
            rep = side.get("report", {})
            entries[job.rel] = _result(job, "skipped", frames=int(rep.get("frames", 0)),
                                       summary=rep.get("summary"), warnings=rep.get("warnings", []),
                                       worker=None)
        else:
            job.frames_hint = count_frames(job.source)
            todo.append(job)
    sizes = {}
    for job in todo:
        try:
            sizes[job.rel] = os.path.getsize(job.source)
        except OSError:
            sizes[job.rel] = 0
    todo.sort(key=lambda j: -sizes[j.rel])
    return todo


def _convert(runner, todo: list[Job], n_files: int, entries: dict[str, dict], quiet: bool,
             on_result: Callable[[dict], None] | None) -> None:
    """Run ``todo``, each result into ``entries`` (and ``on_result``), with a progress bar unless
    ``quiet``."""
    bar = None
    if not quiet:
        from tqdm import tqdm

        tty = hasattr(sys.stderr, "isatty") and sys.stderr.isatty()
        bar = tqdm(total=n_files, initial=len(entries), desc="batch", unit="file", file=sys.stderr,
                   dynamic_ncols=True, mininterval=0.1 if tty else 5.0)  # a log gets a line per 5 s
    frames_done, frames_todo = 0, sum(j.frames_hint for j in todo)
    t_run = time.perf_counter()
    try:
        for res in (runner.results(todo) if todo else ()):
            entries[res["file"]] = res
            if res["status"] == "ok":
                frames_done += res["frames"]
            if bar is not None:
                bar.update(1)
                el = max(time.perf_counter() - t_run, 1e-9)
                bar.set_postfix(frames=f"{frames_done}/{frames_todo}", fps=f"{frames_done / el:.0f}",
                                failed=sum(e["status"] == "failed" for e in entries.values()),
                                refresh=False)
            if on_result is not None:
                on_result(res)
    finally:
        if bar is not None:
            bar.close()


def _report(ordered: list[dict], wall: float, runner, removed, *, command: list[str], in_dir, out_root: Path,
            options: dict, run_id: str) -> dict:
    """The batch report: the totals, then every file's entry (path order)."""
    ok = [e for e in ordered if e["status"] == "ok"]
    totals = {
        "files": len(ordered),
        "converted": len(ok),
        "skipped": sum(e["status"] == "skipped" for e in ordered),
        "failed": sum(e["status"] == "failed" for e in ordered),
        "frames": sum(e["frames"] for e in ok),
        "wall_seconds": wall,
        "frames_per_second": sum(e["frames"] for e in ok) / wall if wall > 0 else 0.0,
        "files_per_second": len(ok) / wall if wall > 0 else 0.0,
        "warm_up_seconds": getattr(runner, "warm_seconds", 0.0),
        "partial_files_removed": removed,
    }
    from .. import __version__

    return {"tool": "mocap_retarget", "version": __version__, "command": command,
            "in_dir": str(Path(in_dir).resolve()), "out_dir": str(out_root),
            "runner": runner.description, "options": options, "run": run_id,
            "totals": totals, "files": ordered}


def summary_line(report: dict) -> str:
    t = report["totals"]
    return (f"{t['files']} files: {t['converted']} converted, {t['skipped']} skipped (up to date), "
            f"{t['failed']} failed; {t['frames']} frames in {t['wall_seconds']:.1f} s "
            f"({t['frames_per_second']:.0f} frames/s, {report['runner']})")

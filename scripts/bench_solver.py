"""Benchmark the per-frame distance solver on a CMU walk retargeted to "legs x1.3".

Usage::

    python scripts/bench_solver.py [--bvh PATH] [--tol 1e-6] [--repeat 2] [--par-frames 4000]

Reads joint world positions of the 31-joint CMU skeleton with bvhio (no project
BVH reader needed), scales the thigh, shin and foot bones by 1.3, and times
``solve_sequence`` per method and per starting mode.  The "rotation copy"
start is built by scaling each leg bone vector of the source posture (exact
rotation copy when the target offsets are the scaled source offsets).

Run with ``NUMBA_CACHE_DIR=$(mktemp -d)`` to measure a cold numba compile.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

LEG_BONES = ("LeftLeg", "LeftFoot", "LeftToeBase", "RightLeg", "RightFoot", "RightToeBase")


def load_positions(path: str):
    import bvhio

    root = bvhio.readAsHierarchy(path)
    layout = root.layout()
    joints = [item[0] for item in layout]
    index = {id(j): k for k, j in enumerate(joints)}
    parents = np.array([index[id(j.Parent)] if j.Parent is not None and id(j.Parent) in index
                        else -1 for j in joints], dtype=np.int64)
    names = [j.Name for j in joints]
    F = len(root.Keyframes)
    pos = np.empty((F, len(joints), 3))
    for f in range(F):
        root.loadPose(f)
        for k, j in enumerate(joints):
            p = j.PositionWorld
            pos[f, k] = (p.x, p.y, p.z)
    return names, parents, pos


def rotation_copy(pos: np.ndarray, parents: np.ndarray, scale: np.ndarray) -> np.ndarray:
    out = pos.copy()
    for j in range(len(parents)):
        p = parents[j]
        if p >= 0:
            out[:, j] = out[:, p] + scale[j] * (pos[:, j] - pos[:, p])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bvh", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "data",
                                                  "cmu_02_01_walk.bvh"))
    ap.add_argument("--tol", type=float, default=1e-6)
    ap.add_argument("--repeat", type=int, default=2, help="clip repeats (forward/backward) for the serial runs")
    ap.add_argument("--par-frames", type=int, default=4000)
    ap.add_argument("--max-iter", type=int, default=2000)
    args = ap.parse_args()

    t0 = time.perf_counter()
    from mocap_retarget.method import distances as dd
    from mocap_retarget.method import solver
    t_import = time.perf_counter() - t0

    t0 = time.perf_counter()
    names, parents, pos = load_positions(args.bvh)
    t_read = time.perf_counter() - t0
    bl = np.zeros(len(parents))
    nz = parents >= 0
    bl[nz] = np.linalg.norm(pos[:, nz] - pos[:, parents[nz]], axis=-1).mean(0)
    scale = np.ones(len(parents))
    for k, nm in enumerate(names):
        if nm in LEG_BONES:
            scale[k] = 1.3
    prob = dd.build_problem(parents, bl, bl * scale)
    pm = prob.points
    print(f"{os.path.basename(args.bvh)}: {pos.shape[0]} frames, {len(parents)} joints -> "
          f"{pm.n_points} points, {int((np.triu(prob.pi, 1) > 0).sum())} pairs; "
          f"import {t_import:.2f} s, bvhio read {t_read:.2f} s")

    clip_src = pm.to_points(pos)
    clip_start = pm.to_points(rotation_copy(pos, parents, scale))
    # forward/backward repeats: a long continuous clip without jumps
    reps_s, reps_t = [], []
    for r in range(args.repeat):
        sl = slice(None) if r % 2 == 0 else slice(None, None, -1)
        reps_s.append(clip_src[sl])
        reps_t.append(clip_start[sl])
    src = np.concatenate(reps_s)
    start = np.concatenate(reps_t)

    # compile (or cache load) time
    t0 = time.perf_counter()
    solver.solve_sequence(src[:2], prob.ratio, prob.pi, tol=args.tol, n_jobs=1)
    t_compile = time.perf_counter() - t0
    print(f"numba compile / cache load (first call): {t_compile:.2f} s")

    def wdist_err(res):
        d = dd.pairwise_distances(res.X)
        dl = prob.target_distances(src)
        num = (prob.pi * (d - dl) ** 2).sum((1, 2))
        den = (prob.pi * dl ** 2).sum((1, 2))
        return np.sqrt(num / den)

    print(f"\nserial, {src.shape[0]} frames, tol {args.tol:g} (relative gradient)")
    hdr = (f"{'method':9s} {'start mode':16s} {'frames/s':>9s} {'us/frame':>9s} {'med it':>7s} "
           f"{'p90 it':>7s} {'max it':>7s} {'fallbk':>6s} {'nonconv':>7s} {'med dist err':>12s}")
    print(hdr)
    configs = [
        ("warm", None, "warm"),
        ("source (paper)", None, "start"),
        ("rotcopy", start, "start"),
        ("warm+rotcopy", start, "warm_start"),
        ("blend 0.5", start, "blend"),
    ]
    for method in ("spectral", "lbfgs"):
        for label, st, mode in configs:
            best = np.inf
            for _ in range(3):
                t0 = time.perf_counter()
                res = solver.solve_sequence(src, prob.ratio, prob.pi, tol=args.tol, method=method,
                                            start=st, mode=mode, n_jobs=1, max_iter=args.max_iter)
                best = min(best, time.perf_counter() - t0)
            it = res.iterations
            F = src.shape[0]
            print(f"{method:9s} {label:16s} {F / best:9.0f} {1e6 * best / F:9.1f} "
                  f"{np.median(it):7.0f} {np.percentile(it, 90):7.0f} {it.max():7d} "
                  f"{int(res.fell_back.sum()):6d} {int((~res.converged).sum()):7d} "
                  f"{np.median(wdist_err(res)):12.4f}")

    # parallel chunks
    reps = int(np.ceil(args.par_frames / clip_src.shape[0]))
    ps = np.concatenate([clip_src if r % 2 == 0 else clip_src[::-1] for r in range(reps)])[: args.par_frames]
    print(f"\nparallel, {ps.shape[0]} frames, warm mode")
    for method in ("spectral", "lbfgs"):
        out = {}
        for nj in (1, 2):
            best = np.inf
            for _ in range(3):
                t0 = time.perf_counter()
                res = solver.solve_sequence(ps, prob.ratio, prob.pi, tol=args.tol, method=method,
                                            n_jobs=nj, max_iter=args.max_iter)
                best = min(best, time.perf_counter() - t0)
            out[nj] = res
            print(f"{method:9s} n_jobs={nj}: {ps.shape[0] / best:8.0f} frames/s ({best:.3f} s)")
        a, b = out[1], out[2]
        dx = np.abs(a.X - b.X).max() / np.abs(ps - ps.mean(1, keepdims=True)).max()
        ds = np.max(np.abs(a.stress - b.stress) / np.maximum(a.stress, 1e-300))
        da, db = dd.pairwise_distances(a.X), dd.pairwise_distances(b.X)
        dd_rel = np.abs(da - db).max() / da.max()
        print(f"{'':9s} serial vs 2 chunks: max |dX| / posture size {dx:.2e}, max |d_uv diff| / max d "
              f"{dd_rel:.2e}, max rel stress diff {ds:.2e}")
        ref = ps - ps.mean(1, keepdims=True)
        dxa = np.abs(solver.align_rotation(a.X, ps) - solver.align_rotation(b.X, ps)).max() / np.abs(ref).max()
        print(f"{'':9s} after align_rotation onto the source: max |dX| / posture size {dxa:.2e}")


if __name__ == "__main__":
    main()

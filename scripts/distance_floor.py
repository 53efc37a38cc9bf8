"""How low does the distance error onto another rig go? A floor for issue #12's first bar.

For each (source, rig) pair given, it retargets the source onto the rig (default options) and by
rotation copy, then on ``--frames`` frames spread over the clip it searches the rig's joint
rotations for the lowest distance error of that frame, the same measure ``scripts/quality.py``
reads (``mocap_retarget.measures.metrics.pair_metrics``: pi-weighted, over the joints the two
share, each pair's target the source's distance times the problem's ratio, or on a pair the rig
holds rigid the rig's own distance). Bones are the rig's
exactly (only rotations move), nothing else is asked (no foot lock, no smoothing, no jitter
limit), so an output that must also plant feet and move smoothly can hardly do better on those
frames. The search is Levenberg-Marquardt on world-frame rotation increments of every joint above
a shared one (stage 10's normal equations, :mod:`mocap_retarget.method.refine`), started from the
method's output and from rotation copy's; the lower of the two is the floor. It is the lowest error the search finds (a local minimum), not a proven bound.

Prints, per pair, the median over those frames of rotation copy's error, the method's and the
floor, each with its ratio to rotation copy's (a markdown table, also written to ``--out``).

Usage: ``python scripts/distance_floor.py [--frames 48] [--jobs 2] [--out FILE] SRC RIG [SRC RIG ...]``
(file names in tests/data/ or the shared folder, or paths), or ``--rigs [--extra DIR ...]`` for
the rig rows of ``scripts/quality.py`` (every walk onto every other humanoid family).
"""

from __future__ import annotations

import argparse
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
from real_files import real_path  # noqa: E402

from mocap_retarget import RetargetOptions, make_target, read_bvh, retarget  # noqa: E402
from mocap_retarget.core.kinematics import forward_kinematics  # noqa: E402
from mocap_retarget.rig.analysis import analyse  # noqa: E402
from mocap_retarget.method.refine import below, normal_equations, turn  # noqa: E402


class PairError:
    """The distance error of rig postures against the source's frames (the quality measure)."""

    def __init__(self, problem, src_points: np.ndarray, rig_joints: int):
        n = problem.n_points
        iu = np.triu_indices(n, 1)
        use = problem.pi[iu] > 0
        self.a, self.b = iu[0][use], iu[1][use]
        self.w = problem.pi[iu][use]
        ds = np.linalg.norm(src_points[:, self.a] - src_points[:, self.b], axis=-1)
        self.delta = problem.ratio[iu][use] * ds  # (F, m)
        if problem.fixed is not None:  # pairs the rig holds rigid: its own distance (as the measure)
            held = problem.fixed[iu][use]
            self.delta = np.where(np.isfinite(held), held, self.delta)
        self.den = (self.w * self.delta ** 2).sum(axis=1)
        self.points = problem.target_joints[problem.points.point_joint]  # rig joint of each point

    def of(self, X: np.ndarray, frames) -> np.ndarray:
        """Per-frame error (N,) of rig positions X (N, J, 3) on source frames ``frames`` (N,)."""
        P = X[:, self.points]
        d = np.linalg.norm(P[:, self.a] - P[:, self.b], axis=-1)
        return np.sqrt((self.w * (d - self.delta[frames]) ** 2).sum(axis=1) / self.den[frames])


def floor(err: PairError, parents: np.ndarray, L: np.ndarray, T: np.ndarray, frames: np.ndarray,
          iterations: int = 100) -> np.ndarray:
    """Lowest error (N,) Levenberg-Marquardt finds from local rotations L (N, J, 3, 3) with local
    translations T (N, J, 3) (the rig's offsets, the root's place), on source frames ``frames``."""
    under = below(parents)
    pts = err.points
    movers = np.flatnonzero(under[:, pts].any(axis=1))  # joints that move a shared joint
    Du, Dv = under[np.ix_(movers, pts[err.a])], under[np.ix_(movers, pts[err.b])]  # (q, m)
    sw = np.broadcast_to(np.sqrt(err.w), (L.shape[0], err.w.size))
    L = L.copy()
    lam = np.full(L.shape[0], 1e-3)

    def state(L):
        W, X = forward_kinematics(parents, L, T)
        return W, X, err.of(X, frames)

    W, X, e = state(L)
    for _ in range(iterations):
        JtJ, Jtr = normal_equations(X, pts, movers, err.a, err.b, Du, Dv, sw, err.delta[frames])
        diag = np.einsum("nii->ni", JtJ)
        floor_ = np.maximum(1e-12 * diag.mean(axis=1, keepdims=True), np.finfo(float).tiny)
        step = -np.linalg.solve(JtJ + (lam[:, None] * diag + floor_)[..., None] * np.eye(JtJ.shape[1]), Jtr)[..., 0]
        Lt = L.copy()
        turn(Lt, W, parents, movers, step.reshape(L.shape[0], movers.size, 3))
        Wt, Xt, et = state(Lt)
        better = et < e
        L[better], W[better], X[better], e[better] = Lt[better], Wt[better], Xt[better], et[better]
        lam = np.where(better, lam / 3.0, lam * 4.0)
        if np.all(lam > 1e8):
            break
    return e


def measure(src_name: str, rig_name: str, n_frames: int) -> tuple[float, float, float] | None:
    """Rotation copy's, the method's and the floor's median error on ``n_frames`` frames of the
    source onto the rig (None when the rig has the source's own tree: no rig row)."""
    src = read_bvh(real_path(src_name) if not Path(src_name).exists() else src_name)
    rig = read_bvh(real_path(rig_name) if not Path(rig_name).exists() else rig_name)
    info = analyse(src)
    target = make_target(src, target=rig, analysis=info)
    if not hasattr(target, "joint_map"):
        return None
    res = retarget(src, target, analysis=info)
    copy = retarget(src, target, analysis=info, options=RetargetOptions(method="copy"))
    problem = res.problem
    err = PairError(problem, problem.source_points(src.positions()), res.motion.skeleton.n_joints)
    frames = np.unique(np.linspace(0, src.n_frames - 1, n_frames).astype(np.int64))
    parents = res.motion.skeleton.parents
    outs = []
    for clip in (res.motion, copy.motion):
        L = clip.local_rotations()[frames]
        T = clip.local_translations()[frames]
        outs.append((err.of(forward_kinematics(parents, L, T)[1], frames), floor(err, parents, L, T, frames)))
    e_method, e_copy = outs[0][0], outs[1][0]
    e_floor = np.minimum(outs[0][1], outs[1][1])
    return float(np.median(e_copy)), float(np.median(e_method)), float(np.median(e_floor))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="*", help="SRC RIG [SRC RIG ...]")
    ap.add_argument("--frames", type=int, default=48, help="frames spread over each clip (default 48)")
    ap.add_argument("--rigs", action="store_true", help="the rig rows of scripts/quality.py")
    ap.add_argument("--extra", action="append", default=[], metavar="DIR",
                    help="with --rigs: a folder of more walks (every *.bvh under it)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", default=None, help="also write the table to this file")
    args = ap.parse_args(argv)
    if len(args.files) % 2 or not (args.files or args.rigs):
        ap.error("give the files as SRC RIG pairs, or --rigs")
    pairs = list(zip(args.files[::2], args.files[1::2]))
    if args.rigs:
        from quality import WALKS, rig_pairs

        pairs += rig_pairs(WALKS + [str(p.resolve()) for d in args.extra for p in sorted(Path(d).rglob("*.bvh"))])
    lines = ["| source | rig | rotation copy | method | floor (rig's bones, each frame alone) |",
             "|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as ex:
        for (s, r), got in zip(pairs, ex.map(measure, *zip(*pairs), [args.frames] * len(pairs))):
            if got is None:
                continue
            c, m, f = got
            lines.append(f"| {Path(s).stem} | {Path(r).stem} | {c:.4f} | {m:.4f} = {m / c:.2f}x | "
                         f"{f:.4f} = {f / c:.2f}x |")
            print(lines[-1], flush=True)
    if args.out:
        Path(args.out).write_text(
            f"# The distance error's floor onto other rigs\n\n`python scripts/distance_floor.py "
            f"{' '.join(argv if argv is not None else sys.argv[1:])}`: on {args.frames} frames of each clip, median "
            f"distance error (the measure of `scripts/quality.py`) of rotation copy, of the method, and the lowest "
            f"a search over the rig's rotations (its bones exact) finds on each frame alone.\n\n" + "\n".join(lines) + "\n",
            encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The JSON report of a run: per-frame errors measured on the written output, and a summary."""

from __future__ import annotations

import functools
import json
import platform
import sys
import time
from typing import Any

import numpy as np

from .. import __version__
from ..bvh import format_bvh_bytes, parse_bvh
from ..core.body import foot_joints, leg_length
from ..core.motion import Motion
from ..method import contacts
from ..method.analysis import bone_lengths
from ..method.pipeline import rotation_copy
from ..method.problem import distance_problem
from . import metrics as mt
from .metrics import bone_error, pair_metrics, summarize

PER_FRAME_KEYS = ("stress", "bone_error", "distance_error", "iterations", "foot_skating",
                  "contact_error", "jitter", "floor_penetration")
#: clip-level values (means over planted feet / contacts / frames, max penetration)
CLIP_KEYS = ("foot_skating", "contact_error", "jitter", "floor_penetration")
#: per-frame arrays of the solve itself (rotation copy solves nothing)
SOLVE_KEYS = ("stress", "iterations")
#: per-frame arrays measured on the written clip alone: what the baseline is compared on
MEASURED_KEYS = tuple(k for k in PER_FRAME_KEYS if k not in SOLVE_KEYS)


def evaluate(source: Motion, output: Motion, result) -> dict[str, np.ndarray]:
    """Per-frame metrics of ``output`` (as written and read back) against ``source``.

    Parameters
    ----------
    source : Motion
    output : Motion
        The retargeted clip, ideally re-read from the file written.
    result : RetargetResult
        What :func:`~mocap_retarget.method.pipeline.retarget` returned (target, analysis, problem).

    Returns
    -------
    dict of str to ndarray, shape (F,)
        ``bone_error``, ``distance_error``, ``stress``, ``iterations``, ``converged``.
    """
    info = result.analysis
    target = result.target
    problem = result.problem if result.problem is not None else distance_problem(info, target)
    pm = problem.points
    out_pos = output.positions()
    src_pos = source.positions()
    tgt_len = bone_lengths(info, target.offsets)
    pairs = pair_metrics(pm.to_points(out_pos), pm.to_points(src_pos), problem.ratio, problem.pi,
                         problem.tau1, problem.tau2, problem.counts)
    metrics = {
        "bone_error": bone_error(out_pos, source.skeleton.parents, tgt_len, info.bones),
        "distance_error": pairs["distance_error"],
        "iterations": np.asarray(result.iterations, dtype=np.int64),
        "converged": np.asarray(result.converged, dtype=bool),
    }
    if result.problem is None:  # rotation copy: no solve, report the stress of the output
        metrics["stress"] = pairs["stress"]
    else:
        metrics["stress"] = np.asarray(result.stress, dtype=np.float64)
    metrics.update(motion_quality(source, src_pos, out_pos, result, problem, pairs))
    return metrics


def motion_quality(source: Motion, src_pos: np.ndarray, out_pos: np.ndarray, result, problem,
                   pairs: dict | None = None) -> dict:
    """Foot skating, jitter, floor penetration and contact error (see :mod:`.metrics`).

    Per-frame arrays under their names, clip values under ``clip_<name>``.
    """
    info = result.analysis
    sk = source.skeleton
    up = info.parts.up
    feet = foot_joints(sk, info.parts)
    leg_src = leg_length(sk, info.parts, info.offsets)
    leg_tgt = leg_length(sk, info.parts, result.target.offsets)
    floor_src = contacts.floor_level(src_pos, feet, up)
    plant, lowest = contacts.planted(src_pos, feet, up, leg_src, source.frame_time, floor_src)
    out: dict = {}
    out["foot_skating"], out["clip_foot_skating"] = mt.foot_skating(out_pos, plant, lowest, up, leg_tgt,
                                                                    source.frame_time)
    out["jitter"], out["clip_jitter"] = mt.jitter(out_pos, leg_tgt, source.frame_time)
    out["floor_penetration"], out["clip_floor_penetration"] = mt.floor_penetration(
        out_pos, feet, up, result.leg_ratio * floor_src, leg_tgt)
    if pairs is None:
        pm = problem.points
        out["contact_error"], out["clip_contact_error"], out["contacts"] = mt.contact_error(
            pm.to_points(out_pos), pm.to_points(src_pos), problem.tau1, problem.tau2, problem.counts)
    else:
        out["contact_error"], out["clip_contact_error"], out["contacts"] = (
            pairs["contact_error"], pairs["clip_contact_error"], pairs["contacts"])
    out["planted_fraction"] = float(plant.mean()) if plant.size else 0.0
    return out


def _versions() -> dict[str, str]:
    """The versions of the packages a report names (read once per process: a batch worker
    writes thousands of reports, and each metadata lookup parses a METADATA file)."""
    return dict(_read_versions())


@functools.cache
def _read_versions() -> dict[str, str]:
    from importlib import metadata

    out = {"mocap_retarget": __version__, "python": platform.python_version(), "numpy": np.__version__}
    for dist in ("scipy", "numba", "bvhio", "matplotlib", "tqdm"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    return out


def _clean(values: np.ndarray) -> list:
    v = np.asarray(values)
    if v.dtype == bool:
        return [bool(x) for x in v]
    if np.issubdtype(v.dtype, np.integer):
        return [int(x) for x in v]
    v = np.where(np.isfinite(v), v, 0.0)
    return [float(x) for x in v]


def _summary(m: dict, keys: tuple[str, ...]) -> dict[str, Any]:
    """Median, mean and max of each per-frame array of ``keys``, the clip values, contacts and
    planted fraction."""
    summary: dict[str, Any] = {k: summarize(m[k]) for k in keys}
    for k in CLIP_KEYS:
        if k in summary:
            summary[k]["clip"] = float(m.get("clip_" + k, 0.0))
    summary["contacts"] = int(m.get("contacts", 0))
    summary["planted_fraction"] = float(m.get("planted_fraction", 0.0))
    return summary


def make_report(source: Motion, output: Motion, result, *, command: list[str] | None = None,
                input_path: str | None = None, output_path: str | None = None,
                options: dict[str, Any] | None = None, seconds: float | None = None,
                warnings: list[str] | None = None, metrics: dict[str, np.ndarray] | None = None,
                baseline: dict | None = None) -> dict:
    """The report as a JSON-ready dict (no NaN, no inf); ``baseline`` (from
    :func:`copy_baseline`) is stored under ``"baseline"`` when given."""
    m = metrics if metrics is not None else evaluate(source, output, result)
    F = source.n_frames
    solve_s = float(result.seconds.get("solve", 0.0))
    summary = _summary(m, PER_FRAME_KEYS)
    summary["frames"] = F
    summary["unconverged_frames"] = int((~m["converged"]).sum())
    summary["solve_seconds"] = solve_s
    if seconds is not None:
        summary["total_seconds"] = float(seconds)
        summary["frames_per_second"] = float(F / seconds) if seconds > 0 else 0.0
    report = {
        "tool": "mocap_retarget",
        "versions": _versions(),
        "command": list(command) if command is not None else list(sys.argv),
        "input": input_path,
        "output": output_path,
        "frames": F,
        "frame_time": source.frame_time,
        "joints": source.skeleton.n_joints,
        "leg_ratio": float(result.leg_ratio),
        "options": options or {},
        "seconds": {k: float(v) for k, v in result.seconds.items()},
        "summary": summary,
        "per_frame": {k: _clean(m[k]) for k in (*PER_FRAME_KEYS, "converged")},
        "warnings": list(warnings or []),
    }
    if baseline is not None:
        report["baseline"] = baseline
    return report


def copy_baseline(source: Motion, result, precision: int = 6, n_jobs: int | None = None) -> dict:
    """Rotation copy onto ``result``'s target, measured as ``--method copy``'s output would be.

    The copy is formatted as BVH text and parsed back (as the written output is) and goes through
    :func:`evaluate`; only the arrays measured on the clip are kept (:data:`MEASURED_KEYS`).

    Parameters
    ----------
    source : Motion
        The source clip (F frames).
    result : RetargetResult
        The method's result (its target and analysis are reused).
    precision, n_jobs
        As for :func:`~mocap_retarget.bvh.writer.format_bvh_bytes`.

    Returns
    -------
    dict
        JSON-ready: ``method`` ("copy"), ``summary`` (as the report's, for those arrays),
        ``per_frame`` (each array (F,)) and ``seconds`` (the time this took).
    """
    t0 = time.perf_counter()
    copy = rotation_copy(source, result.target, analysis=result.analysis)
    data = format_bvh_bytes(copy.motion, precision, n_jobs=n_jobs)
    written = parse_bvh(data, "<rotation copy>", check_with_bvhio=False)
    m = evaluate(source, written, copy)
    return {"method": "copy", "summary": _summary(m, MEASURED_KEYS),
            "per_frame": {k: _clean(m[k]) for k in MEASURED_KEYS}, "seconds": time.perf_counter() - t0}


def dumps(report: dict) -> str:
    """JSON text of a report; refuses NaN and inf."""
    return json.dumps(report, indent=1, allow_nan=False) + "\n"

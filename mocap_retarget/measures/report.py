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
from ..rig.parts import foot_joints, leg_length, toe_joints
from ..core.motion import Motion
from ..method import contacts
from ..method.problem import with_touches
from ..rig.analysis import bone_lengths
from . import key_contacts as kc
from . import metrics as mt
from .metrics import bone_error, pair_metrics, summarize

PER_FRAME_KEYS = ("stress", "bone_error", "distance_error", "iterations", "foot_skating", "contact_skating",
                  "toe_catch_up", "contact_error", "jitter", "floor_penetration")
#: the contact error across skeletons (key joints, in units of stature: :mod:`.key_contacts`)
PER_FRAME_KEYS += ("key_contact_error",)
#: clip-level values (means over planted feet / toe contacts / contacts / frames, max penetration)
CLIP_KEYS = ("foot_skating", "contact_skating", "contact_error", "jitter", "floor_penetration")
CLIP_KEYS += ("key_contact_error",)
#: onto another rig, beside the distance error (whose touching pairs are judged against the ratio of
#: the statures, the target the solve is given): every pair against its own ratio, touches too
OWN_RATIO = "distance_error_own_ratio"
#: per-frame arrays of the solve itself (rotation copy solves nothing)
SOLVE_KEYS = ("stress", "iterations")
#: per-frame arrays measured on the written clip alone: what the baseline is compared on
MEASURED_KEYS = tuple(k for k in PER_FRAME_KEYS if k not in SOLVE_KEYS)


def evaluate(source: Motion, output: Motion, result) -> dict[str, np.ndarray]:
    """Per-frame metrics of ``output`` (as written and read back) against ``source``.

    Distances, contacts and feet are compared over the joints the source and the target share
    (all of them on the source's own skeleton; the joint map's pairs on another rig); bones and
    jitter over the output's own.

    Parameters
    ----------
    source : Motion
    output : Motion
        The retargeted clip, ideally re-read from the file written.
    result : RetargetResult
        What :func:`~mocap_retarget.method.pipeline.retarget` returned (its target side, analysis
        and problem).

    Returns
    -------
    dict of str to ndarray, shape (F,)
        ``bone_error``, ``distance_error``, ``stress``, ``iterations``, ``converged`` and the
        motion-quality measures of :func:`motion_quality`. Onto another rig, the distance error
        judges the pairs the source holds in touch against the statures' ratio (the target the
        solve is given: :class:`~mocap_retarget.method.problem.Touches`) and
        ``distance_error_own_ratio`` is the same measure with every pair against its own ratio.
    """
    side = result.side
    problem = result.problem if result.problem is not None else with_touches(side.problem(), side.source_info)
    out_pos = output.positions()
    src_pos = source.positions()
    tgt_len = bone_lengths(side.info, side.skeleton.offsets)
    out_pts, src_pts = problem.target_points(out_pos), problem.source_points(src_pos)
    pairs = pair_metrics(out_pts, src_pts, problem.ratio, problem.pi, problem.tau1, problem.tau2, problem.counts,
                         fixed=problem.fixed, touches=problem.touches)
    metrics = {
        "bone_error": _bone_error(out_pos, output.skeleton.parents, tgt_len, side),
        "distance_error": pairs["distance_error"],
        "iterations": np.asarray(result.iterations, dtype=np.int64),
        "converged": np.asarray(result.converged, dtype=bool),
    }
    if problem.touches is not None:  # beside it, every pair against its own ratio (no touch targets)
        metrics[OWN_RATIO] = pair_metrics(out_pts, src_pts, problem.ratio, problem.pi,
                                          fixed=problem.fixed)["distance_error"]
    if result.problem is None:  # rotation copy: no solve, report the stress of the output
        metrics["stress"] = pairs["stress"]
    else:
        metrics["stress"] = np.asarray(result.stress, dtype=np.float64)
    metrics.update(motion_quality(source, src_pos, out_pos, result, pairs))
    metrics.update(key_contact_measures(source, src_pos, output, out_pos, result))
    return metrics


def _bone_error(out_pos: np.ndarray, parents: np.ndarray, tgt_len: np.ndarray, side) -> np.ndarray:
    """:func:`~.metrics.bone_error` per frame; a bone the source animates (``info.animated``) is
    measured against its length in rotation copy's frame, the target's length of that frame."""
    animated = side.info.animated
    if animated is None:
        return bone_error(out_pos, parents, tgt_len, side.info.bones)
    err = bone_error(out_pos, parents, tgt_len, side.info.bones & ~animated)
    want = np.linalg.norm(side.copy.local_translations()[:, animated], axis=-1)  # (F, k)
    got = mt.bone_lengths(out_pos, parents)[:, animated]
    rel = np.divide(np.abs(got - want), want, out=np.zeros_like(want), where=want > 0)
    return np.maximum(err, rel.max(axis=1)) if rel.size else err


def key_contact_measures(source: Motion, src_pos: np.ndarray, output: Motion, out_pos: np.ndarray, result) -> dict:
    """The contact error across skeletons (:mod:`.key_contacts`) of ``output`` against ``source``.

    The source's key joints come from its body; the output's are the rig joints the joint map
    pairs them with (the same joints on the source's own skeleton); statures from each clip's
    positions (``src_pos`` (F, J_src, 3), ``out_pos`` (F, J_out, 3), the output as written).

    Returns
    -------
    dict
        ``key_contact_error`` (F,), ``clip_key_contact_error`` (the mean over touching (pair,
        frame)), ``key_contacts`` (their count); zeros where either side lacks a pelvis, a head
        or an ankle, or the clip has no frame.
    """
    F = source.n_frames
    if F == 0:  # no frame: no touch (and no stature: its links' lengths are medians over frames)
        return {"key_contact_error": np.zeros(0), "clip_key_contact_error": 0.0, "key_contacts": 0}
    src_keys = kc.key_joints(source)
    to_out = dict(zip(*(np.asarray(p).tolist() for p in result.side.pairs)))  # the joints the two share
    out_keys = {r: to_out[j] for r, j in src_keys.items() if j in to_out}
    try:
        h_src = kc.stature(src_pos, source.skeleton.parents, src_keys)
        h_out = kc.stature(out_pos, output.skeleton.parents, out_keys)
    except (KeyError, ValueError):
        return {"key_contact_error": np.zeros(F), "clip_key_contact_error": 0.0, "key_contacts": 0}
    per_frame, mean, count = kc.key_contact_error(src_pos, src_keys, h_src, out_pos, out_keys, h_out)
    return {"key_contact_error": per_frame, "clip_key_contact_error": mean, "key_contacts": count}


def motion_quality(source: Motion, src_pos: np.ndarray, out_pos: np.ndarray, result, pairs: dict) -> dict:
    """Foot skating, contact skating, toe catch-up, jitter, floor penetration and contact error
    (see :mod:`.metrics`), on the legs the source and the target share.

    Per-frame arrays under their names, clip values under ``clip_<name>``; the source's own
    contact skating (source leg lengths per second) under ``source_contact_skating``; the worst
    catch-up and its frame under ``worst_toe_catch_up`` and ``worst_toe_catch_up_frame``.
    ``pairs`` is :func:`~.metrics.pair_metrics` of the output (its contact errors).
    """
    info, side = result.analysis, result.side
    sk, tsk, tinfo = source.skeleton, side.skeleton, side.info
    up, up_t = info.parts.up, tinfo.parts.up
    feet = foot_joints(sk, info.parts)
    legs = side.leg_pairs()  # (source leg, target leg)
    ks = [k for k, _ in legs]
    feet_t_all = foot_joints(tsk, tinfo.parts)
    feet_t = [feet_t_all[kk] for _, kk in legs]
    to_target = side.foot_joint_map(feet)
    leg_src = leg_length(sk, info.parts, info.offsets, info.bones)
    leg_tgt = leg_length(tsk, tinfo.parts, tsk.offsets, tinfo.bones)
    floor_src = contacts.floor_level(src_pos, feet, up)
    plant, lowest = contacts.planted(src_pos, feet, up, leg_src, source.frame_time, floor_src)
    lowest_t = np.vectorize(to_target.__getitem__, otypes=[np.int64])(lowest[:, ks]) if ks else lowest[:, ks]
    out: dict = {}
    out["foot_skating"], out["clip_foot_skating"] = mt.foot_skating(out_pos, plant[:, ks], lowest_t, up_t, leg_tgt,
                                                                    source.frame_time)
    out["jitter"], out["clip_jitter"] = mt.jitter(out_pos, leg_tgt, source.frame_time)
    out["floor_penetration"], out["clip_floor_penetration"] = mt.floor_penetration(
        out_pos, feet_t, up_t, result.leg_ratio * floor_src, leg_tgt)
    out["contact_error"], out["clip_contact_error"], out["contacts"] = (
        pairs["contact_error"], pairs["clip_contact_error"], pairs["contacts"])
    out["planted_fraction"] = float(plant.mean()) if plant.size else 0.0
    # toe contacts as papers measure them (from the source alone, not the lock's own mask), made by
    # the source joint each target toe stands for (the source's toe; its ankle on a rig without toes)
    toes, toes_t = side.toe_sources(feet), toe_joints(feet_t)
    in_contact = mt.toe_contacts(src_pos, toes, up, leg_src, source.frame_time)
    out["contact_skating"], out["clip_contact_skating"] = mt.contact_skating(
        out_pos, in_contact, toes_t, up_t, leg_tgt, source.frame_time)
    _, out["source_contact_skating"] = mt.contact_skating(src_pos, in_contact, toes, up, leg_src, source.frame_time)
    out["toe_catch_up"], out["worst_toe_catch_up"], out["worst_toe_catch_up_frame"] = mt.toe_catch_up(
        out_pos, src_pos, in_contact, toes, up, leg_tgt, leg_src, source.frame_time, out_toes=toes_t, out_up=up_t,
        ratio=side.step_ratio)
    out["contact_fraction"] = float(in_contact.mean()) if in_contact.size else 0.0
    # on a rig, the target leg the run scales by (hip to ankle, a rig may lack toes): its toes'
    # other proportion is no catch-up (up to 0.06 leg/s on the 60-joint rig by the rig's own leg)
    leg_run = leg_tgt if side.step_ratio is None else result.leg_ratio * leg_src
    _, out["catch_up_in_contact"], out["catch_up_in_contact_frame"] = mt.catch_up_in_contact(
        out_pos, src_pos, in_contact, toes, up, leg_run, leg_src, source.frame_time, out_toes=toes_t, out_up=up_t)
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
    summary["key_contacts"] = int(m.get("key_contacts", 0))
    summary["planted_fraction"] = float(m.get("planted_fraction", 0.0))
    if "contact_skating" in summary:
        summary["contact_skating"]["source"] = float(m.get("source_contact_skating", 0.0))
    summary["contact_fraction"] = float(m.get("contact_fraction", 0.0))
    if "toe_catch_up" in summary:
        summary["toe_catch_up"]["worst_frame"] = int(m.get("worst_toe_catch_up_frame", -1))
    if "catch_up_in_contact" in m:  # beside contact skating: over consecutive source-contact frames
        summary["contact_skating"]["catch_up"] = float(m["catch_up_in_contact"])
        summary["contact_skating"]["catch_up_frame"] = int(m["catch_up_in_contact_frame"])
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
    keys = PER_FRAME_KEYS + ((OWN_RATIO,) if OWN_RATIO in m else ())
    summary = _summary(m, keys)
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
        "per_frame": {k: _clean(m[k]) for k in (*keys, "converged")},
        "warnings": list(warnings or []),
    }
    if baseline is not None:
        report["baseline"] = baseline
    return report


def copy_baseline(source: Motion, result, precision: int = 6, n_jobs: int | None = None) -> dict:
    """Rotation copy onto ``result``'s target, measured as ``--method copy``'s output would be.

    The copy (the clip the run built as its stage 3, the same as ``--method copy`` writes) is
    formatted as BVH text and parsed back (as the written output is) and goes through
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
    from ..method.pipeline import RetargetResult

    t0 = time.perf_counter()
    F = source.n_frames
    clip = result.copy if getattr(result, "copy", None) is not None else result.side.copy  # on the output's frames
    copy = RetargetResult(clip, np.zeros(F, dtype=np.int64), np.zeros(F), np.ones(F, dtype=bool),
                          leg_ratio=result.leg_ratio, analysis=result.analysis, target=result.target, side=result.side)
    data = format_bvh_bytes(copy.motion, precision, n_jobs=n_jobs)
    written = parse_bvh(data, "<rotation copy>", check_with_bvhio=False)
    m = evaluate(source, written, copy)
    keys = MEASURED_KEYS + ((OWN_RATIO,) if OWN_RATIO in m else ())
    return {"method": "copy", "summary": _summary(m, keys),
            "per_frame": {k: _clean(m[k]) for k in keys}, "seconds": time.perf_counter() - t0}


def dumps(report: dict) -> str:
    """JSON text of a report; refuses NaN and inf."""
    return json.dumps(report, indent=1, allow_nan=False) + "\n"

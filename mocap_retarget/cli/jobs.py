"""File-level jobs shared by the command line and the batch runner.

``run_retarget`` reads a BVH, builds the target, retargets, writes the BVH atomically, reads
it back to measure the report on the written output, and writes the report and the plot.
Everything that can fail on bad input fails before the first output file is written.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np


def _progress_bar(total: int, quiet: bool, desc: str):
    """A tqdm bar on stderr for clips long enough to wait for (None otherwise)."""
    if quiet or total < 2000:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return None
    return tqdm(total=total, desc=desc, unit="frame", file=sys.stderr, leave=False, disable=None)


def run_retarget(source_path: str, output_path: str, *, scales: dict[str, str] | None = None,
                 bone_scales: dict[str, str] | None = None, target_path: str | None = None,
                 mode: str = "rotations", method: str = "distance", solver: str = "spectral",
                 tol: float = 1e-5, max_iter: int = 2000, start: str = "warm", n_jobs: int | None = None,
                 up: str | None = None, report_path: str | None = None, plot_path: str | None = None,
                 quiet: bool = True, command: list[str] | None = None, precision: int = 6,
                 extra_options: dict[str, Any] | None = None,
                 stage: Callable[[str, float], None] | None = None, map_path: str | None = None,
                 target_up: str | None = None, measure: bool = True) -> dict[str, Any]:
    """Retarget one file; returns the report (also written to ``report_path`` if given).

    ``target_path`` is a file with the source's joints (its bones are taken) or another
    character's rig (its hierarchy is the output's; joints matched automatically, ``map_path``'s
    pairs overriding and extending them; ``target_up`` its up axis when it cannot be told).

    With ``report_path`` or ``plot_path`` (and the distance method), the report also holds
    rotation copy's measures on the same target (``"baseline"``, see
    :func:`~mocap_retarget.measures.report.copy_baseline`); without them (the batch runner) it
    is not computed.

    ``extra_options`` are further :class:`~mocap_retarget.method.options.RetargetOptions` fields
    (anchor, bone_weight, contact_weight, smooth, foot_lock, foot_strength...). ``stage``, when
    given, is called as each stage starts with its name and a rough fraction of the run done:
    ``read`` 0, ``solve`` 0.1, ``fit`` 0.6, ``write`` 0.8, then ``done`` 1.

    ``measure=False`` (the command line's ``--quiet`` without ``--report`` or ``--plot``): the
    output is written and nothing is measured (no metrics, no report; see :func:`_write_only`).
    """
    def at(name: str, fraction: float) -> None:
        if stage is not None:
            stage(name, fraction)

    from ..bvh import format_bvh_bytes, parse_bvh, read_bvh
    from ..files import atomic_write_bytes, atomic_write_text
    from ..rig.analysis import analyse
    from ..method.options import RetargetOptions
    from ..method.pipeline import retarget

    t0 = time.perf_counter()
    at("read", 0.0)
    motion = read_bvh(source_path, check_with_bvhio=False)  # (see _write_only)
    other = read_bvh(target_path, check_with_bvhio=False) if target_path else None
    method = steps_alone(method, scales, bone_scales, target_path, extra_options)
    options = RetargetOptions(mode=mode, method=method, solver=solver, tol=tol, max_iter=max_iter,
                              start=start, n_jobs=n_jobs, up=up, **(extra_options or {}))
    info = analyse(motion, up=up)
    target, joint_map = _target(motion, other, info, source_path=source_path, target_path=target_path,
                                map_path=map_path, scales=scales, bone_scales=bone_scales, target_up=target_up)
    warnings = check_target(motion, target, info)
    bar = _progress_bar(motion.n_frames, quiet, Path(source_path).name)

    def solved(frames: int) -> None:  # retarget calls it when the solve is done
        if bar is not None:
            bar.update(frames)
        at("fit", 0.6)

    at("solve", 0.1)
    try:
        result = retarget(motion, target, mode=mode, options=options, progress=solved, analysis=info)
    finally:
        if bar is not None:
            bar.close()
    at("write", 0.8)
    motion = result.source  # the clip the stages read (the source's range, rate, mirror): the output's frames
    if not (measure or report_path or plot_path):
        return _write_only(result, output_path, precision, n_jobs, warnings, max_iter, t0, at)
    from ..measures.report import copy_baseline, dumps, evaluate, make_report

    data = format_bvh_bytes(result.motion, precision, n_jobs=n_jobs)
    written = parse_bvh(data, output_path, check_with_bvhio=False)  # exactly what the file holds
    metrics = evaluate(motion, measured_clip(result, written, precision, n_jobs), result)
    _unconverged(metrics["converged"], max_iter, warnings)
    atomic_write_bytes(output_path, [data])
    seconds = time.perf_counter() - t0
    baseline = None
    if method == "distance" and (report_path or plot_path):  # only a report or plot shows it
        baseline = copy_baseline(motion, result, precision, n_jobs)
    report = make_report(motion, written, result, command=command, input_path=str(source_path),
                         output_path=str(output_path), options={**options.__dict__, "scales": scales or {},
                                                                "bone_scales": bone_scales or {},
                                                                "target": target_path, "map": map_path,
                                                                "target_up": target_up},
                         seconds=seconds, warnings=warnings, metrics=metrics, baseline=baseline)
    if joint_map is not None:
        report["joint_map"] = joint_map.to_json()
    if report_path:
        atomic_write_text(report_path, dumps(report))
    if plot_path:
        from ..measures.plot import plot_report

        plot_report(report, plot_path)
    at("done", 1.0)
    return report


def _target(motion, other, info, *, source_path, target_path, map_path, scales, bone_scales, target_up):
    """The target (:func:`~mocap_retarget.rig.target.make_target`) and, onto another character's
    rig, the joint map; errors name the file at fault."""
    from ..errors import MapError, TargetError
    from ..rig.target import make_target, same_tree

    joint_map = None
    if other is not None and (map_path or not same_tree(motion.skeleton, other.skeleton)):
        if scales or bone_scales:
            raise TargetError(f"{target_path}: --scale and --scale-bone change the source's own skeleton; with "
                              "another character's rig as --target, its bones are the rig's")
        from ..rig.joint_map import find_map

        # another character's rig: its errors name the files themselves
        joint_map = find_map(motion, other, map_path, source_label=str(source_path), rig_label=str(target_path),
                             rig_up=target_up)
    elif map_path:
        raise TargetError(f"{map_path}: --map needs --target RIG.bvh (the rig the map pairs the source with)")
    try:
        target = make_target(motion, scales=scales, bone_scales=bone_scales, target=other, analysis=info,
                             joint_map=joint_map, target_up=target_up)
    except TargetError as exc:  # name the file at fault: the --target file, else the source
        blamed = target_path if isinstance(exc, MapError) and target_path else source_path
        raise type(exc)(f"{blamed}: {exc}") from None
    return target, joint_map


def steps_alone(method: str, scales, bone_scales, target_path, extra_options) -> str:
    """``"copy"`` when only the clip's own steps are asked (no --scale, --scale-bone nor --target,
    some of --frames, --fps, --mirror, --in-place, --root-motion): rotation copy onto the source's
    own skeleton is the source itself, so the output is the source with the steps alone; else
    ``method``."""
    steps = ("frames", "fps", "mirror", "in_place", "root_motion")
    asked = any((extra_options or {}).get(k) not in (None, False) for k in steps)
    return "copy" if asked and not (scales or bone_scales or target_path) else method


def measured_clip(result, written, precision: int, n_jobs: int | None):
    """The clip the report measures: the output as written, or where stage 11 moved the travel (in
    place, root motion: no skating, no new joint of the method's), the output before it, as it
    would be written."""
    if result.retargeted is None or result.retargeted is result.motion:
        return written
    from ..bvh import format_bvh_bytes, parse_bvh

    return parse_bvh(format_bvh_bytes(result.retargeted, precision, n_jobs=n_jobs), "<before the travel step>",
                     check_with_bvhio=False)


def _unconverged(converged, max_iter: int, warnings: list[str]) -> int:
    """The frames that did not converge (a warning added to ``warnings`` if any): their count."""
    n_bad = int((~np.asarray(converged, dtype=bool)).sum())
    if n_bad:
        warnings.append(f"{n_bad} frame(s) did not converge within {max_iter} iterations (see per_frame.converged)")
    return n_bad


def _write_only(result, output_path: str, precision: int, n_jobs: int | None, warnings: list[str],
                max_iter: int, t0: float, at: Callable[[str, float], None]) -> dict[str, Any]:
    """:func:`run_retarget`'s end when nothing is measured: the output written block by block
    (:func:`~mocap_retarget.bvh.writer.write_bvh`, atomically), the warnings that need no
    measure, and a report of the run without metrics (``frames``, ``output``, ``warnings``,
    ``summary`` with ``frames``, ``unconverged_frames`` and ``total_seconds``).

    What this leaves out was computed for nobody with ``--quiet``: reading the output back, the
    metrics and the report (and the printed summary line that shows two of them). The reads of
    :func:`run_retarget` leave out bvhio's second parse of the hierarchy for the same reason: the
    reader's own checks refuse every file it refuses (5,600 mutated files of the fuzz test's
    generator: the same error or the same clip with and without it).
    """
    from ..bvh import write_bvh

    frames = result.motion.n_frames
    n_bad = _unconverged(result.converged, max_iter, warnings)
    write_bvh(result.motion, output_path, precision, n_jobs=n_jobs)
    seconds = time.perf_counter() - t0
    at("done", 1.0)
    return {"frames": frames, "output": str(output_path), "warnings": warnings,
            "summary": {"frames": frames, "unconverged_frames": n_bad, "total_seconds": seconds}}


def check_target(motion, target, info) -> list[str]:
    """Warnings about results that may not be meaningful."""
    from ..rig.sides import RigTarget

    warnings = []
    if motion.n_frames == 0:
        warnings.append("the clip has 0 frames: the output holds the target skeleton only")
    if isinstance(target, RigTarget):
        jm = target.joint_map
        if jm.unmatched_target:
            warnings.append(f"{len(jm.unmatched_target)} rig joint(s) the source lacks follow the fit: "
                            + ", ".join(jm.unmatched_target[:8]) + (" ..." if len(jm.unmatched_target) > 8 else ""))
        if jm.unmatched_source:
            warnings.append(f"{len(jm.unmatched_source)} source joint(s) the rig lacks are left out: "
                            + ", ".join(jm.unmatched_source[:8]) + (" ..." if len(jm.unmatched_source) > 8 else ""))
        return warnings
    src_len = np.linalg.norm(info.offsets, axis=1)
    tgt_len = np.linalg.norm(target.offsets, axis=1)
    scale = float(src_len.max()) if src_len.size else 0.0
    tiny = info.bones & (src_len > 1e-9 * scale) & (tgt_len < 1e-3 * np.maximum(src_len, 1e-300))
    if tiny.any():
        names = [motion.skeleton.names[j] for j in np.flatnonzero(tiny)]
        warnings.append("bones scaled to (near) zero length: " + ", ".join(names[:8]))
    if motion.skeleton.n_joints == 1:
        warnings.append("a single-joint skeleton has no bones: only the root trajectory is retargeted")
    return warnings


def describe(path: str, up: str | None = None) -> dict[str, Any]:
    """The structure of a BVH file as a JSON-ready dict (what ``info`` prints)."""
    from ..bvh import read_bvh
    from ..rig.analysis import analyse

    motion = read_bvh(path)
    sk = motion.skeleton
    info = analyse(motion, up=up)
    lengths = np.where(info.bones, np.linalg.norm(info.offsets, axis=1), 0.0)
    up_vec = info.parts.up
    axis = "xyz"[int(np.argmax(np.abs(up_vec)))]
    up_name = ("-" if up_vec.sum() < 0 else "") + axis
    joints = []
    for j in range(sk.n_joints):
        p = int(sk.parents[j])
        joints.append({
            "name": sk.names[j],
            "parent": sk.names[p] if p >= 0 else None,
            "offset": [float(v) for v in sk.offsets[j]],
            "realised_offset": [float(v) for v in info.offsets[j]],
            "bone_length": float(lengths[j]),
            "channels": list(sk.channels[j]),
            "moving": bool(info.moving[j] and p >= 0),
            "end_site": [float(v) for v in sk.end_sites[j]] if j in sk.end_sites else None,
        })
    groups = {g: [sk.names[j] for j in js] for g, js in info.parts.groups.items()}
    return {
        "file": str(path),
        "joints": sk.n_joints,
        "channels": sk.n_channels,
        "frames": motion.n_frames,
        "frame_time": motion.frame_time,
        "frame_rate": motion.frame_rate,
        "up": up_name,
        "pelvis": sk.names[info.parts.pelvis] if info.parts.pelvis is not None else None,
        "chest": sk.names[info.parts.chest] if info.parts.chest is not None else None,
        "joint_list": joints,
        "groups": groups,
        "names": list(sk.names),
        "parents": [int(p) for p in sk.parents],
    }

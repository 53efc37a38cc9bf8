"""Figures: per-frame error curves of a report."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from ..files import atomic_write_bytes

# (key in per_frame, axis label, log scale)
CURVES = [
    ("distance_error", "distance error\n(weighted, relative)", False),
    ("bone_error", "bone-length error\n(max over bones, relative)", True),
    ("stress", "weighted stress\n(units$^2$)", True),
    ("iterations", "solver iterations\n(per frame)", False),
    ("foot_skating", "foot skating\n(leg lengths / s)", False),
    ("contact_skating", "contact skating\n(toe, leg lengths / s)", False),
    ("toe_catch_up", "toe catch-up\n(leg lengths / s)", False),
    ("contact_error", "contact error\n(|D_out - D_src|)", False),
]


def plot_report(report: dict, path: str | os.PathLike, title: str | None = None) -> None:
    """Draw a report's per-frame curves into a PNG, atomically.

    Parameters
    ----------
    report : dict
        A report from :func:`mocap_retarget.measures.report.make_report` (or read from its JSON).
    path : str or PathLike
        PNG to write.
    title : str, optional
    """
    from matplotlib.figure import (
        Figure,  # no pyplot: the caller's backend and figures stay as they are
    )

    per_frame = report.get("per_frame", {})
    curves = [c for c in CURVES if c[0] in per_frame] + [
        (k, label, log) for k, label, log in report.get("extra_curves", []) if k in per_frame]
    frame_time = float(report.get("frame_time") or 1.0)
    fig = Figure(figsize=(9, 1.9 * len(curves) + 0.8))
    axes = fig.subplots(len(curves), 1, sharex=True, squeeze=False)
    for ax, (key, label, log) in zip(axes[:, 0], curves):
        y = np.asarray(per_frame[key], dtype=np.float64)
        t = np.arange(y.size) * frame_time
        if log:
            positive = y[y > 0]
            floor = positive.min() * 0.5 if positive.size else 1e-16
            ax.semilogy(t, np.maximum(y, floor), lw=0.9)
        else:
            ax.plot(t, y, lw=0.9)
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, alpha=0.3)
        if y.size:
            ax.set_title(f"median {np.median(y):.3g}, max {np.max(y):.3g}", fontsize=8, loc="right")
    axes[-1, 0].set_xlabel("time (s)")
    name = title or f"{Path(str(report.get('input') or '')).name} -> {Path(str(report.get('output') or '')).name}"
    fig.suptitle(name, fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=110, format="png")
    atomic_write_bytes(path, [buf.getvalue()])

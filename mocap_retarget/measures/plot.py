"""Figures: per-frame error curves of a report, against rotation copy's when the report has them.

With a ``baseline`` in the report (``mocap-retarget retarget --report/--plot``, distance method),
the first panel is the whole clip's summary, each metric's mean over frames for the method divided
by rotation copy's (< 1: better than copy), and every curve that copy has too is drawn with copy's
over it (dashed, lighter). Without one (older reports, ``--method copy``) the curves are drawn
alone.

The ratio is of means, not medians: the per-frame foot skating of a walk is 0 on most frames
for the method (the feet are held) and spikes where a foot is let go, so its median says nothing
of the spikes (on the sample walk, legs x1.3: medians 2.9e-05 vs 0.0066, a ratio of 0.0045; means
0.0030 vs 0.0062, a ratio of 0.47).
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from ..files import atomic_write_bytes

# (key in per_frame, axis label, log scale); a curve is drawn when the report has its key, and
# rotation copy's over it when the report's baseline has it
CURVES = [
    ("distance_error", "distance error\n(weighted, relative)", False),
    ("bone_error", "bone-length error\n(max over bones, relative)", True),
    ("stress", "weighted stress\n(units$^2$)", True),
    ("iterations", "solver iterations\n(per frame)", False),
    ("foot_skating", "foot skating\n(leg lengths / s)", False),
    ("contact_skating", "contact skating\n(toe, leg lengths / s)", False),
    ("toe_catch_up", "toe catch-up\n(leg lengths / s)", False),
    ("contact_error", "contact error\n(|D_out - D_src|)", False),
    ("jitter", "jitter\n(leg lengths / s$^2$)", True),
    ("floor_penetration", "floor penetration\n(leg lengths)", False),
]
METHOD_STYLE = {"lw": 0.9, "color": "C0"}
COPY_STYLE = {"lw": 0.9, "color": "0.45", "ls": "--", "alpha": 0.8}
RATIO_STAT = "mean"  # the summary statistic the ratio panel divides
RATIO_LIMITS = (1e-3, 1e3)  # the ratio panel's x range (log scale); ratios beyond are drawn at the edge
#: values below this count as 0 in a ratio: rounding, not error (the metrics are relative or in leg
#: lengths; an exact bone length measures ~1e-15 and a foot on the floor ~1e-13 below it)
NEGLIGIBLE = 1e-9


def plot_report(report: dict, path: str | os.PathLike, title: str | None = None) -> None:
    """Draw a report's figure (:func:`report_figure`) into a PNG, atomically.

    Parameters
    ----------
    report : dict
        A report from :func:`mocap_retarget.measures.report.make_report` (or read from its JSON).
    path : str or PathLike
        PNG to write.
    title : str, optional
    """
    fig = report_figure(report, title)
    buf = io.BytesIO()
    fig.savefig(buf, dpi=110, format="png")
    atomic_write_bytes(path, [buf.getvalue()])


def report_figure(report: dict, title: str | None = None):
    """The figure of a report: the ratio panel (with a baseline), then one axis per curve.

    Built on :class:`matplotlib.figure.Figure` (no pyplot: the caller's backend and figures stay
    as they are).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    per_frame = report.get("per_frame", {})
    copy = _baseline(report)
    curves = [c for c in CURVES if c[0] in per_frame] + [
        (k, label, log) for k, label, log in report.get("extra_curves", []) if k in per_frame]
    rows = ratio_rows(report) if copy is not None else []
    ratio_height = 0.35 * len(rows) + 0.9 if rows else 0.0
    fig = Figure(figsize=(9, 1.9 * len(curves) + ratio_height + 0.8))
    grid = fig.add_gridspec(len(curves) + bool(rows), 1,
                            height_ratios=([ratio_height] if rows else []) + [1.9] * len(curves))
    if rows:
        _draw_ratios(fig.add_subplot(grid[0]), rows)
    method = _method_name(report)
    frame_time = float(report.get("frame_time") or 1.0)
    first = None
    for i, (key, label, log) in enumerate(curves):
        ax = fig.add_subplot(grid[i + bool(rows)], sharex=first)
        first = first or ax
        lines = [(method, np.asarray(per_frame[key], dtype=np.float64), METHOD_STYLE)]
        if copy is not None and key in copy:
            lines.append(("rotation copy", np.asarray(copy[key], dtype=np.float64), COPY_STYLE))
        _draw_curves(ax, lines, frame_time, log)
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, alpha=0.3)
        if i < len(curves) - 1:
            ax.tick_params(labelbottom=False)
    if first is not None:
        fig.axes[-1].set_xlabel("time (s)")
    name = title or f"{Path(str(report.get('input') or '')).name} -> {Path(str(report.get('output') or '')).name}"
    fig.suptitle(name, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / fig.get_figheight()))  # room for the title
    return fig


def ratio_rows(report: dict) -> list[tuple[str, float, float]]:
    """(metric, method's value, copy's value) of each curve both the report and its baseline have.

    The values are the summaries' :data:`RATIO_STAT` (``summary[key]["mean"]``), in
    :data:`CURVES` order.
    """
    base = report.get("baseline")
    if not isinstance(base, dict):
        return []
    ours, theirs = report.get("summary", {}), base.get("summary", {})
    rows = []
    for key, _, _ in CURVES + [tuple(c) for c in report.get("extra_curves", [])]:
        if isinstance(ours.get(key), dict) and isinstance(theirs.get(key), dict):
            rows.append((key, float(ours[key][RATIO_STAT]), float(theirs[key][RATIO_STAT])))
    return rows


def _baseline(report: dict) -> dict | None:
    """Rotation copy's per-frame arrays, or None when the report has no baseline."""
    base = report.get("baseline")
    per_frame = base.get("per_frame") if isinstance(base, dict) else None
    return per_frame if isinstance(per_frame, dict) else None


def _method_name(report: dict) -> str:
    method = (report.get("options") or {}).get("method", "distance")
    return "rotation copy" if method == "copy" else f"{method} method"


def _draw_curves(ax, lines: list[tuple[str, np.ndarray, dict]], frame_time: float, log: bool) -> None:
    """Each (name, per-frame values (F,), style) as a curve over time, its median, mean and max in
    the legend; a log axis shows values <= 0 at half the smallest positive value of all the lines."""
    floor = None
    if log:
        positive = np.concatenate([y[y > 0] for _, y, _ in lines])
        floor = positive.min() * 0.5 if positive.size else 1e-16
    for name, y, style in lines:
        t = np.arange(y.size) * frame_time
        label = f"{name}: median {np.median(y):.3g}, mean {np.mean(y):.3g}, max {np.max(y):.3g}" if y.size else name
        if log:
            ax.semilogy(t, np.maximum(y, floor), label=label, **style)
        else:
            ax.plot(t, y, label=label, **style)
    ax.legend(loc="best", fontsize=7, framealpha=0.7)


def method_ratio(ours: float, theirs: float) -> float:
    """Method / copy, values below :data:`NEGLIGIBLE` counted as 0 (0/0 is 1, x/0 is inf)."""
    ours, theirs = (v if v >= NEGLIGIBLE else 0.0 for v in (ours, theirs))
    if theirs > 0:
        return ours / theirs
    return 1.0 if ours == 0 else float("inf")


def _draw_ratios(ax, rows: list[tuple[str, float, float]]) -> None:
    """Horizontal bars from 1 to each metric's method / copy ratio (log scale).

    Values below :data:`NEGLIGIBLE` count as 0: 0/0 is drawn as 1 ("both 0"), x/0 and 0/x at
    the edges of :data:`RATIO_LIMITS`.
    """
    lo, hi = RATIO_LIMITS
    y = np.arange(len(rows))[::-1]
    for yi, (key, ours, theirs) in zip(y, rows):
        ratio = method_ratio(ours, theirs)
        shown = float(np.clip(ratio, lo, hi))
        colour = "tab:green" if ratio < 1 else "tab:red" if ratio > 1 else "0.6"
        ax.barh(yi, shown - 1.0, left=1.0, height=0.6, color=colour, alpha=0.8)
        if max(ours, theirs) < NEGLIGIBLE:
            text = f"both 0 (< {NEGLIGIBLE:g}: {ours:.3g} vs {theirs:.3g})"
        else:
            text = f"{ratio:.3g}" if np.isfinite(ratio) else "copy 0"
            text += f"  ({ours:.3g} vs {theirs:.3g})"
        ax.text(1.0, yi, f"  {text}  ", va="center", fontsize=7, ha="left" if ratio < 1 else "right")
    ax.axvline(1.0, color="k", lw=1)
    ax.set_xscale("log")
    ax.set_xlim(lo, hi)
    ax.set_yticks(y, [key.replace("_", " ") for key, _, _ in rows], fontsize=8)
    ax.set_title(f"method / rotation copy, {RATIO_STAT} over frames (< 1: better than copy)", fontsize=8, loc="left")
    ax.grid(True, axis="x", alpha=0.3)

"""Writing a :class:`~mocap_retarget.core.motion.Motion` as BVH text.

The hierarchy is written as the skeleton holds it (names, OFFSETs exactly, CHANNELS in their
order, End Sites), the frames one line each with a fixed number of decimals (by the compiled
formatter of :mod:`._fastio` where it is loaded, byte for byte the same text as the numpy path).
:func:`write_bvh` writes the file block by block of frames to a temporary file beside the target
and renames it into place, so a failure never leaves a partial file (and a long clip's text is
never held whole).
"""

from __future__ import annotations

import itertools
import os

import numpy as np

from ..core.motion import Motion
from ..core.skeleton import Skeleton
from ..files import atomic_write_bytes
from . import reader

__all__ = ["write_bvh", "format_bvh", "format_bvh_bytes", "format_values"]


def _fmt(x: float) -> str:
    s = np.format_float_positional(float(x), unique=True, trim="-")
    return "0" if s in ("-0", "0") else s


def _format_hierarchy(skeleton: Skeleton) -> list[str]:
    out = ["HIERARCHY"]
    children: list[list[int]] = [[] for _ in range(skeleton.n_joints)]
    for j, p in enumerate(skeleton.parents):
        if p >= 0:
            children[p].append(j)

    roots = [j for j in range(skeleton.n_joints) if skeleton.parents[j] < 0]
    if len(roots) != 1:
        raise ValueError("a BVH file holds exactly one root joint")
    _emit_joint(skeleton, children, roots[0], 0, out)
    return out


def _emit_joint(skeleton: Skeleton, children: list[list[int]], j: int, depth: int, out: list[str]) -> None:
    """Joint ``j`` and its subtree as hierarchy lines (a module function: a recursive closure
    would be a reference cycle, left to the garbage collector)."""
    ind = "\t" * depth
    out.append(f"{ind}{'ROOT' if skeleton.parents[j] < 0 else 'JOINT'} {skeleton.names[j]}")
    out.append(f"{ind}{{")
    out.append(f"{ind}\tOFFSET " + " ".join(_fmt(v) for v in skeleton.offsets[j]))
    ch = skeleton.channels[j]
    out.append(f"{ind}\tCHANNELS {len(ch)}" + "".join(" " + c for c in ch))
    for c in children[j]:
        _emit_joint(skeleton, children, c, depth + 1, out)
    if j in skeleton.end_sites:
        out.append(f"{ind}\tEnd Site")
        out.append(f"{ind}\t{{")
        out.append(f"{ind}\t\tOFFSET " + " ".join(_fmt(v) for v in skeleton.end_sites[j]))
        out.append(f"{ind}\t}}")
    out.append(f"{ind}}}")


def _jobs(n_jobs: int | None, n_frames: int) -> int:
    """Threads of the formatter: ``n_jobs``, else the cores on 2000 frames or more."""
    from .. import _jit

    return max(1, int(n_jobs)) if n_jobs is not None else _jit.default_jobs(n_frames)


#: values (bytes of float64) formatted at a time by :func:`_value_blocks`
BLOCK_BYTES = 4 << 20


def _value_blocks(values: np.ndarray, precision: int, n_jobs: int | None):
    """:func:`_value_chunks` of consecutive blocks of frames (about ``BLOCK_BYTES`` of values
    each), one block after the other: the same bytes, never the whole text (nor a cleaned copy of
    the values) at once. Yields ASCII chunks."""
    values = np.asarray(values, dtype=np.float64)
    n_frames, n_channels = values.shape
    step = max(1, BLOCK_BYTES // (8 * max(n_channels, 1)))
    if n_frames <= step:
        yield from _value_chunks(values, precision, n_jobs)
        return
    jobs = _jobs(n_jobs, n_frames)  # the whole clip's thread count
    for a in range(0, n_frames, step):
        yield from _value_chunks(values[a:a + step], precision, jobs)


def _value_chunks(values: np.ndarray, precision: int, n_jobs: int | None) -> list[bytes]:
    """Frame lines of values (F, C) as ASCII chunks (see :func:`format_values`)."""
    values = np.asarray(values, dtype=np.float64)
    n_frames, n_channels = values.shape
    if n_frames == 0:
        return []
    if n_channels == 0:
        return [b"\n" * n_frames]
    # values that print as zero are written as '0.000...' (never '-0.000000'), so a file that
    # is read and written again is byte-identical; the half-way value itself prints as zero
    # where its double lies below the decimal half (precision 0, 6, 7) or is it (ties to even)
    half = 0.5 * 10.0 ** -precision
    zero = np.abs(values) <= half if float(f"{half:.{precision}f}") == 0.0 else np.abs(values) < half
    values = np.where(zero, 0.0, values)
    fast = reader._compiled(values.size * 10)
    if fast is not None:  # the same text as the %-format below, byte for byte
        chunks = fast.format_chunks(values, precision, _jobs(n_jobs, n_frames))
        if chunks is not None:
            return chunks
    row = " ".join([f"%.{precision}f"] * n_channels) + "\n"
    parts = []
    step = max(1, 200_000 // n_channels)
    for a in range(0, n_frames, step):
        block = values[a:a + step]
        parts.append(((row * len(block)) % tuple(block.ravel().tolist())).encode("ascii"))
    return parts


def format_values(values: np.ndarray, precision: int = 6, n_jobs: int | None = None) -> str:
    """Frame lines for values (F, C): one line per frame, ``precision`` decimals.

    ``n_jobs`` threads format blocks of frames (default: the cores on 2000 frames or more);
    the text does not depend on it."""
    return b"".join(_value_chunks(values, precision, n_jobs)).decode("ascii")


def _bvh_head(motion: Motion) -> bytes:
    """The hierarchy and the MOTION header, checking the values first."""
    if motion.values.shape[1] != motion.skeleton.n_channels:
        raise ValueError("motion values do not match the skeleton's channels")
    if not np.isfinite(motion.values).all():
        raise ValueError("motion values contain NaN or inf")
    head = _format_hierarchy(motion.skeleton)
    head += ["MOTION", f"Frames: {motion.n_frames}", f"Frame Time: {_fmt(motion.frame_time)}"]
    return ("\n".join(head) + "\n").encode("utf-8")


def _bvh_chunks(motion: Motion, precision: int, n_jobs: int | None) -> list[bytes]:
    return [_bvh_head(motion)] + _value_chunks(motion.values, precision, n_jobs)


def format_bvh(motion: Motion, precision: int = 6, n_jobs: int | None = None) -> str:
    """The whole BVH file as text (LF line ends); ``n_jobs`` as in :func:`format_values`.

    Parameters
    ----------
    motion : Motion
    precision : int
        Decimals of the frame values (OFFSETs are written exactly).
    n_jobs : int, optional
        Threads formatting the frame lines (default: as many as pay on the clip's size).

    Returns
    -------
    str
        The HIERARCHY and MOTION sections; :func:`~mocap_retarget.bvh.reader.parse_bvh` reads it back.

    Examples
    --------
    >>> import numpy as np
    >>> from mocap_retarget import Motion, Skeleton, format_bvh, parse_bvh
    >>> leg = Skeleton(["Hips", "Knee"], [-1, 0], [[0, 90, 0], [0, -45, 0]],
    ...                [("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"),
    ...                 ("Xrotation",)])
    >>> text = format_bvh(Motion(leg, np.array([[0, 90, 0, 0, 0, 0, 12.5]]), 1 / 30), precision=3)
    >>> print(text.splitlines()[-1])
    0.000 90.000 0.000 0.000 0.000 0.000 12.500
    >>> parse_bvh(text).values.tolist()
    [[0.0, 90.0, 0.0, 0.0, 0.0, 0.0, 12.5]]
    """
    return format_bvh_bytes(motion, precision, n_jobs).decode("utf-8")


def format_bvh_bytes(motion: Motion, precision: int = 6, n_jobs: int | None = None) -> bytes:
    """:func:`format_bvh` encoded as UTF-8: the bytes :func:`write_bvh` writes."""
    return b"".join(_bvh_chunks(motion, precision, n_jobs))


def write_bvh(motion: Motion, path: str | os.PathLike, precision: int = 6, n_jobs: int | None = None) -> None:
    """Write a Motion as a BVH file, atomically.

    Parameters
    ----------
    motion : Motion
    path : str or PathLike
    precision : int
        Decimals of the motion values (offsets are written exactly).
    n_jobs : int, optional
        Threads formatting the frames (default: the cores on 2000 frames or more).

    Examples
    --------
    >>> import tempfile, os
    >>> from mocap_retarget import read_bvh, write_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_bvh(walk, os.path.join(d, "copy.bvh"))
    ...     again = read_bvh(os.path.join(d, "copy.bvh"))
    >>> bool(abs(again.values - walk.values).max() < 1e-6)
    True
    """
    head = _bvh_head(motion)  # bad values raise before any file is made
    atomic_write_bytes(path, itertools.chain([head], _value_blocks(motion.values, precision, n_jobs)))

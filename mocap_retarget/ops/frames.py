"""Frame ranges: part of a clip, in Python slice terms (``--frames A:B``)."""

from __future__ import annotations

from ..core.motion import Motion

__all__ = ["cut", "parse_frames", "frame_range"]


def parse_frames(text: str) -> tuple[int | None, int | None]:
    """``'A:B'`` -> (A, B), either None where left open (``'100:'``, ``':-30'``).

    Raises
    ------
    ValueError
        Not two whole numbers (or blanks) around one colon; or a range empty whatever the clip
        (``400:100``, ``5:5``, ``-3:-5``).

    >>> from mocap_retarget.ops.frames import parse_frames
    >>> parse_frames("100:400"), parse_frames("-60:"), parse_frames(":")
    ((100, 400), (-60, None), (None, None))
    >>> parse_frames("400:100")
    Traceback (most recent call last):
    ...
    ValueError: the range is empty: 400 is not before 100
    """
    parts = str(text).strip().split(":")
    if len(parts) != 2:
        raise ValueError("use A:B (A included, B excluded, as a Python slice; either may be left out)")
    try:
        a, b = (int(p) if p.strip() else None for p in parts)
    except ValueError:
        raise ValueError("A and B must be whole numbers (A:B, as a Python slice)") from None
    if a is not None and b is not None and (a >= 0) == (b >= 0) and a >= b:
        raise ValueError(f"the range is empty: {a} is not before {b}")
    return a, b


def frame_range(n_frames: int, start: int | None = None, stop: int | None = None) -> tuple[int, int]:
    """The frames [a, b) that ``start:stop`` selects of a clip of ``n_frames`` frames.

    Python's slice rules (negative indices count from the end, None leaves an end open), except
    that an index past either end, or an empty range, is refused rather than clipped.

    Raises
    ------
    ValueError
        Naming the clip's frame count.

    >>> from mocap_retarget.ops.frames import frame_range
    >>> frame_range(343, 100, None), frame_range(343, -43, -3)
    ((100, 343), (300, 340))
    >>> frame_range(343, 0, 99999999)
    Traceback (most recent call last):
    ...
    ValueError: 99999999 is past the end: the clip has 343 frames (0 to 342)
    """
    F = int(n_frames)
    a = 0 if start is None else int(start)
    b = F if stop is None else int(stop)
    for given, last in ((a, F - 1), (b, F)):
        if given > last:
            raise ValueError(f"{given} is past the end: the clip has {F} frames (0 to {F - 1})")
        if given < -F:
            raise ValueError(f"{given} is before the start: the clip has {F} frames")
    a, b = a + F if a < 0 else a, b + F if b < 0 else b
    if a >= b:
        raise ValueError(f"the range {start}:{stop} holds no frame of the clip's {F}")
    return a, b


def cut(motion: Motion, start: int | None = None, stop: int | None = None) -> Motion:
    """Frames ``start`` (included) to ``stop`` (excluded) of a clip, as ``values[start:stop]``.

    Parameters
    ----------
    motion : Motion
        F frames.
    start, stop : int, optional
        Python slice bounds: negative counts from the end, None leaves that end open.

    Returns
    -------
    Motion
        The frames :func:`frame_range` selects, copied; the same skeleton and frame time.

    Raises
    ------
    ValueError
        A bound past either end of the clip, or a range that holds no frame.

    Examples
    --------
    >>> from mocap_retarget import cut, read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> cut(walk, 100, 220).n_frames, cut(walk, -60).n_frames
    (120, 60)
    >>> bool((cut(walk, 100, 220).values[0] == walk.values[100]).all())
    True
    """
    a, b = frame_range(motion.n_frames, start, stop)
    return Motion(motion.skeleton, motion.values[a:b].copy(), motion.frame_time)

"""The clip's own steps around a retarget, in their order (``--frames``, ``--fps``, ``--mirror``;
``--in-place`` or ``--root-motion``).

:data:`ORDER` is the order the steps mean: the range (the source's frames, as a user reads them in
the file), the rate (of that range), the mirror, the retarget, then the travel (taken out or moved
onto a root joint, on the output's own skeleton and up axis, a rig's whatever the source's).

Where each runs is another matter, decided by one measured fact: the foot lock holds planted feet
by shifting the body by a running sum of corrections from the clip's first frame
(:func:`~mocap_retarget.method.feet.root_shift`), so the solve's placement depends on where the
clip starts and on how finely its contacts are sampled (``python scripts/clip_steps.py``, legs
+30%): a range solved alone is 0.7-10% of the stature away from the full run's same frames (five
clips; the bar: 0.2%), its postures up to 2.1%; a clip solved at 30 frames/s is 0.29-0.59% away
from the full-rate solve at the same times (median over the key joints, four 120 frames/s clips;
the bar, 0.5%, missed on two). So the mirror runs on the source before the solve (the solve sees
the mirrored clip: the target's own left takes the source's right), the solve reads the source's
frames from the first to the range's end and :data:`CONTEXT` seconds more (its smoothing, its
contacts and the high-pass of the body's shift look that far ahead), and the range and the rate
are taken of the output (:class:`Kept`): at 120 -> 30 frames/s the output's frames are the
full-rate run's frames exactly. A downsampled retarget so costs the full-rate solve (2.4-3.6x
the 30 frames/s one on a 2,752-frame clip, two runs), a range the frames from the first to its
end and :data:`CONTEXT` more.

:func:`prepare` (``retarget()``'s stage 0), :class:`Kept` and :func:`finish` (its last stage) run
them; their errors name the command line's options.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.motion import Motion
from ..errors import UsageError
from .frames import cut, frame_range, parse_frames

__all__ = ["ORDER", "CONTEXT", "Kept", "prepare", "finish", "check_steps", "format_frames"]

#: the steps in the order they mean; ``retarget`` is the method's own stages, the last two exclusive
ORDER = ("frames", "fps", "mirror", "retarget", "in_place", "root_motion")
#: seconds of the source after a range's end that the solve still reads: 1 s for its smoothing
#: and its contacts, 3 x the feet stage's ``PATH_HOLD`` (2 s: its body shift is high-passed over
#: that sigma, :func:`~mocap_retarget.method.feet.root_shift`)
CONTEXT = 7.0


@dataclass(frozen=True)
class Kept:
    """The output's frames on the solved clip's timeline: frames ``start`` to ``stop - 1``, then
    resampled to ``fps`` frames per second (None: kept at the clip's rate).

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> from mocap_retarget.ops.steps import Kept
    >>> walk = read_bvh("data/table1_walk.bvh")  # 60 frames/s
    >>> kept = Kept(100, 220, 30.0)
    >>> kept.clip(walk).n_frames, kept.frames(walk)[:3].tolist()
    (60, [100, 102, 104])
    """

    start: int = 0
    stop: int | None = None
    fps: float | None = None

    @property
    def everything(self) -> bool:
        """Whether every frame is kept at its own rate."""
        return self.start == 0 and self.stop is None and self.fps is None

    def clip(self, motion: Motion) -> Motion:
        """``motion``'s kept frames (``motion`` itself when :attr:`everything`)."""
        if self.everything:
            return motion
        out = cut(motion, self.start, self.stop) if (self.start, self.stop) != (0, None) else motion
        if self.fps is None:
            return out
        from .rate import resample

        return resample(out, self.fps)

    def frames(self, motion: Motion) -> np.ndarray:
        """For each kept frame, the frame of ``motion`` it is taken at or just after, shape (K,)."""
        stop = motion.n_frames if self.stop is None else self.stop
        if self.fps is None:
            return np.arange(self.start, stop)
        from .rate import resampled_times, source_rate

        cut_clip = Motion(motion.skeleton, motion.values[self.start:stop], motion.frame_time)
        times = resampled_times(cut_clip.n_frames, source_rate(cut_clip), self.fps)
        return self.start + np.floor(times).astype(np.int64)


def format_frames(frames: tuple[int | None, int | None]) -> str:
    """(A, B) -> ``'A:B'`` (an open end left blank).

    >>> from mocap_retarget.ops.steps import format_frames
    >>> format_frames((100, None)), format_frames((None, -30))
    ('100:', ':-30')
    """
    a, b = frames
    return f"{'' if a is None else a}:{'' if b is None else b}"


def check_steps(frames=None, fps=None, in_place: bool = False, root_motion: bool = False) -> tuple | None:
    """Check the steps' values; returns ``frames`` as (start, stop) (or None).

    Raises
    ------
    UsageError
        One line naming the option: ``--fps`` not a positive number, ``--frames`` not ``A:B`` or
        empty whatever the clip, ``--in-place`` with ``--root-motion``.

    >>> from mocap_retarget.ops.steps import check_steps
    >>> check_steps(frames="10:-10")
    (10, -10)
    >>> check_steps(fps=0)
    Traceback (most recent call last):
    ...
    mocap_retarget.errors.UsageError: --fps 0: the frame rate must be a positive number
    """
    if fps is not None:
        try:
            ok = math.isfinite(float(fps)) and float(fps) > 0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise UsageError(f"--fps {fps}: the frame rate must be a positive number")
    if in_place and root_motion:
        raise UsageError("--in-place and --root-motion contradict each other: the travel is either taken out or "
                         "carried by the root")
    if frames is None:
        return None
    text = frames if isinstance(frames, str) else format_frames(tuple(frames))
    try:
        return parse_frames(text)
    except ValueError as exc:
        raise UsageError(f"--frames {text}: {exc}") from None


def prepare(motion: Motion, *, frames=None, fps: float | None = None, mirror: bool = False,
            up: str | np.ndarray | None = None) -> tuple[Motion, Kept]:
    """The steps before a retarget: the clip the solve reads, and the frames the output keeps.

    Parameters
    ----------
    motion : Motion
    frames : str or tuple, optional
        ``'A:B'`` or (A, B): the source's frames A to B - 1, a Python slice (:func:`~.frames.cut`).
    fps : float, optional
        Frames per second of the output (:func:`~.rate.resample`).
    mirror : bool
        Left and right swapped (:func:`~.sides.mirror`).
    up : str or ndarray (3,), optional
        The clip's up axis where known.

    Returns
    -------
    clip : Motion
        What the solve reads: the source from its first frame to the range's end and
        :data:`CONTEXT` seconds more, mirrored if asked (``motion`` itself when neither is).
    kept : Kept
        The output's frames on that clip's timeline: the range, at ``fps``.

    Raises
    ------
    UsageError
        Naming the option: a bad value (:func:`check_steps`), a range past the clip's end (with
        its frame count), a clip the mirror finds no sides in.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> from mocap_retarget.ops.steps import prepare
    >>> walk = read_bvh("data/table1_walk.bvh")  # 360 frames at 60 frames/s
    >>> clip, kept = prepare(walk, frames="60:-60", fps=30, mirror=True)
    >>> clip.n_frames, kept  # the solve reads frames 0-299 and a second more
    (360, Kept(start=60, stop=300, fps=30.0))
    >>> kept.clip(clip).n_frames
    120
    >>> prepare(walk, frames="0:400")
    Traceback (most recent call last):
    ...
    mocap_retarget.errors.UsageError: --frames 0:400: 400 is past the end: the clip has 360 frames (0 to 359)
    """
    span = check_steps(frames, fps)
    out, kept = motion, Kept(fps=None if fps is None else float(fps))
    if span is not None:
        try:
            a, b = frame_range(motion.n_frames, *span)
        except ValueError as exc:
            raise UsageError(f"--frames {format_frames(span)}: {exc}") from None
        end = min(motion.n_frames, b + int(math.ceil(CONTEXT / motion.frame_time)))
        if end < motion.n_frames:
            out = cut(motion, 0, end)
        kept = Kept(a, None if b == out.n_frames else b, kept.fps)
    if mirror:
        from .sides import mirror as mirror_clip

        try:
            out = mirror_clip(out, up=up, frame=kept.start)  # the plane through the range's first frame
        except ValueError as exc:
            raise UsageError(f"--mirror: {exc}") from None
    return out, kept


def finish(motion: Motion, *, in_place: bool = False, root_motion: bool = False,
           up: str | np.ndarray | None = None) -> Motion:
    """The steps after a retarget: the travel taken out (:func:`~.travel.in_place`) or moved onto
    a root joint on the floor (:func:`~.travel.root_motion`), on ``up`` (the output's up axis;
    found from the clip when omitted). ``motion`` itself when neither is asked.

    Raises
    ------
    UsageError
        Both asked, or no pelvis found in the clip.

    >>> from mocap_retarget import read_bvh
    >>> from mocap_retarget.ops.steps import finish
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> finish(walk, root_motion=True).skeleton.names[0]
    'Root'
    """
    check_steps(in_place=in_place, root_motion=root_motion)
    if not (in_place or root_motion):
        return motion
    from .travel import in_place as in_place_clip
    from .travel import root_motion as root_motion_clip

    try:
        if in_place:
            return in_place_clip(motion, up=up)
        if root_motion:
            return root_motion_clip(motion, up=up)
    except ValueError as exc:
        raise UsageError(f"{'--in-place' if in_place else '--root-motion'}: {exc}") from None
    return motion

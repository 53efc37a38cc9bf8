"""Reading BVH text into a :class:`~mocap_retarget.core.motion.Motion`.

Reading
    The HIERARCHY section is checked line by line here (names, duplicate joints, channel names,
    OFFSET numbers in float64) and parsed by bvhio (``readAsBvh(path, loadKeyFrames=False)``),
    whose syntax errors come back as :class:`~mocap_retarget.errors.BVHError` with the file and
    line. bvhio never sees the MOTION data: its keyframe loop is slow and loops forever on a
    truncated file. The motion values are parsed by vectorised code of our own.

Accepted
    LF, CRLF, CR-only and mixed line endings, with or without a final newline; a UTF-8
    byte-order mark (other text must be UTF-8, or latin-1 without control characters); tabs;
    blank lines in the hierarchy and between frames; channel names in any letter case; any
    subset and order of the six channels on any joint (6 channels on every joint, rotations
    before positions, a root without position channels); rotation orders that differ per
    joint; joint names with ``:`` or spaces; ``Frame Time: .0083333``; ASCII decimal numbers
    with exponents such as ``e-007`` and ``-0``; 0 frames (the skeleton alone); any number of
    joints. Tests: tests/fixtures/ (written by make_fixtures.py), tests/test_input_layouts.py.

Refused, with one line naming the file and the line (and the frame, in the motion data)
    An empty, binary (NUL or control bytes) or non-UTF-8 file; no ``HIERARCHY`` first or no
    ``MOTION``; unbalanced braces; ``ROOT``/``JOINT`` without a name; a second ``ROOT``;
    duplicate joint names; ``CHANNELS`` counts that disagree with the names listed; unknown or
    repeated channel names; OFFSETs without three finite numbers; ``Frames:`` not a
    non-negative integer; ``Frame Time`` not a positive finite number; fewer or more frame lines
    than ``Frames:`` declares (a huge declared count costs nothing: lines are counted before
    anything is allocated); a frame line with the wrong number of values; values that are not
    ASCII decimal numbers (``0x1F``, ``1_000``, ``0,5``, non-ASCII digits) or not finite
    (NaN, inf, ``1e999``). **One frame per line**: a frame split over two lines, or several
    frames on one line, is refused with the line and a hint, because a reader cannot tell a
    split frame from a truncated one. Tests: tests/test_bad_input.py (the command line),
    tests/test_fuzz_reader.py (mutations: every case reads or raises :class:`BVHError`).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..core.motion import Motion
from ..core.skeleton import Skeleton, canonical_channel
from ..errors import BVHError

__all__ = ["read_bvh", "parse_bvh"]


# --------------------------------------------------------------------------- decoding
def _decode(raw: bytes, path: str) -> str:
    """Bytes -> text with LF line ends, refusing what is not text."""
    if not raw.strip():
        raise BVHError("empty file, not a BVH file", path, 1)
    nul = raw.find(b"\x00")
    if nul >= 0:
        raise BVHError("binary data (NUL byte), not a BVH text file", path, _line_of(raw, nul))
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        text = raw.decode("latin-1")
        bad = [c for c in text if ord(c) < 32 and c not in "\t\r\n\f\v"]
        if bad or sum(1 for c in text[:4096] if ord(c) >= 0x80) > 64:
            raise BVHError("not a text file (invalid UTF-8)", path, _line_of(raw, exc.start)) from None
    bad = None
    if raw.translate(None, _PLAIN_BYTES):  # a control byte (C speed); find its character slowly
        bad = next((i for i, c in enumerate(text) if ord(c) < 32 and c not in "\t\r\n\f\v"), None)
    if bad is not None:
        raise BVHError(f"control character {ord(text[bad]):#04x}, not a BVH text file", path,
                       text.count("\n", 0, bad) + text.count("\r", 0, bad) - text.count("\r\n", 0, bad) + 1)
    return text.replace("\r\n", "\n").replace("\r", "\n")


# every byte but the control characters other than \t \n \v \f \r: in UTF-8 (and latin-1) a byte
# below 0x20 is always that character itself, so deleting these leaves the control characters
_PLAIN_BYTES = bytes(b for b in range(256) if not (b < 32 and chr(b) not in "\t\r\n\f\v"))

#: data size (bytes) from which the compiled parser/formatter pays for importing numba (about
#: 0.3 s + 0.3 s to load the first compiled kernel); below it they are used only once numba is loaded
#: or when the AOT-compiled kernels are built (:mod:`mocap_retarget._jit`: they cost nothing to load)
_COMPILED_MIN_BYTES = 16_000_000


def _compiled(n_bytes: int):
    """The compiled motion parser/formatter module (:mod:`._fastio`), or None where numpy is cheaper."""
    from .. import _jit

    if not _jit.ready() and n_bytes < _COMPILED_MIN_BYTES:
        return None
    try:
        from . import _fastio
    except ImportError:  # pragma: no cover - numba missing
        return None
    return _fastio


def _line_of(raw: bytes, pos: int) -> int:
    head = raw[:pos]
    return head.count(b"\n") + head.count(b"\r") - head.count(b"\r\n") + 1


# --------------------------------------------------------------------------- hierarchy
# an ASCII decimal number, as numpy reads the motion values: Python's float() also takes
# '1_000' and non-ASCII digits, which no BVH writer produces and the motion parser refuses
import re as _re  # noqa: E402  (kept here, beside its only use)

_NUMBER = _re.compile(r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf|infinity)", _re.IGNORECASE | _re.ASCII)


def _is_number(token: str) -> bool:
    return _NUMBER.fullmatch(token) is not None


def _parse_float(token: str, path: str, line: int, what: str) -> float:
    try:
        if not _is_number(token):
            raise ValueError(token)
        value = float(token)
    except ValueError:
        raise BVHError(f"{what}: '{token[:40]}' is not a number", path, line) from None
    if not math.isfinite(value):
        raise BVHError(f"{what}: '{token}' is not a finite number", path, line)
    return value


def _scan_hierarchy(lines: list[str], start: int, stop: int, path: str) -> Skeleton:
    """Check and read lines ``start..stop-1`` (0-based) of the HIERARCHY section."""
    scan = _HierarchyScan(path)
    last_line = start
    for i in range(start, stop):
        tokens = lines[i].split()
        if tokens:
            last_line = i + 1
            scan.line(tokens, lines[i], last_line)
    if scan.pending is not None or scan.need_offset is not None or scan.need_channels is not None:
        raise BVHError("HIERARCHY ends inside a joint definition", path, last_line)
    if scan.stack:
        raise BVHError(f"unbalanced braces: {len(scan.stack)} '{{' not closed before MOTION", path, stop + 1)
    if not scan.names:
        raise BVHError("HIERARCHY has no ROOT joint", path, stop + 1)
    return Skeleton(scan.names, np.array(scan.parents), np.array(scan.offsets), scan.channels, scan.end_sites)


class _HierarchyScan:
    """The HIERARCHY read line by line: what was declared, and what must come next (a ``{``
    after a joint header, then its OFFSET, then a joint's CHANNELS)."""

    def __init__(self, path: str):
        self.path = path
        self.names: list[str] = []
        self.parents: list[int] = []
        self.offsets: list[list[float]] = []
        self.channels: list[tuple[str, ...]] = []
        self.end_sites: dict[int, np.ndarray] = {}
        self.seen: dict[str, int] = {}
        # stack items: joint index, or -2 for an End Site; expect tracks what must come next
        self.stack: list[int] = []
        self.pending: int | None = None  # joint (or -2 End Site) declared, waiting for its '{'
        self.need_offset: int | None = None
        self.need_channels: int | None = None
        self.roots = 0

    def line(self, tokens: list[str], text: str, line: int) -> None:
        """One non-blank line (its ``tokens``, its ``text``, its 1-based number)."""
        key = tokens[0]
        if self.pending is not None:
            self._open(key, tokens, text, line)
        elif self.need_offset is not None:
            self._offset(key, tokens, line)
        elif self.need_channels is not None:
            self._channels(key, tokens, line)
        elif key in ("ROOT", "JOINT"):
            self._joint(key, tokens, line)
        elif key == "End":
            self._end_site(tokens, text, line)
        elif key == "}":
            if len(tokens) != 1:
                raise BVHError(f"unexpected text after '}}': '{text.strip()}'", self.path, line)
            if not self.stack:
                raise BVHError("unbalanced braces: '}' without a matching '{'", self.path, line)
            self.stack.pop()
        elif key == "{":
            raise BVHError("unexpected '{'", self.path, line)
        else:
            raise BVHError(f"unexpected '{key}' in HIERARCHY", self.path, line)

    def _open(self, key: str, tokens: list[str], text: str, line: int) -> None:
        if key != "{" or len(tokens) != 1:
            raise BVHError(f"expected '{{' after the joint header, found '{text.strip()}'", self.path, line)
        self.stack.append(self.pending)
        if self.pending >= 0:
            self.need_offset = self.pending
        else:
            self.need_offset = -2
        self.pending = None

    def _offset(self, key: str, tokens: list[str], line: int) -> None:
        if key != "OFFSET":
            raise BVHError(f"expected OFFSET, found '{key}'", self.path, line)
        if len(tokens) != 4:
            raise BVHError(f"OFFSET needs 3 numbers, found {len(tokens) - 1}", self.path, line)
        vec = [_parse_float(t, self.path, line, "OFFSET") for t in tokens[1:]]
        if self.need_offset >= 0:
            self.offsets.append(vec)
            self.need_channels = self.need_offset
        else:
            self.end_sites[self.stack[-2]] = np.array(vec)
        self.need_offset = None

    def _channels(self, key: str, tokens: list[str], line: int) -> None:
        path = self.path
        if key != "CHANNELS":
            raise BVHError(f"expected CHANNELS, found '{key}'", path, line)
        if len(tokens) < 2:
            raise BVHError("CHANNELS needs a count", path, line)
        try:
            count = int(tokens[1])
        except ValueError:
            raise BVHError(f"CHANNELS count '{tokens[1]}' is not an integer", path, line) from None
        labels = tokens[2:]
        if count != len(labels):
            raise BVHError(f"CHANNELS says {count} but lists {len(labels)} channel names", path, line)
        canon = []
        for label in labels:
            c = canonical_channel(label)
            if c is None:
                raise BVHError(f"unknown channel name '{label}'", path, line)
            if c in canon:
                raise BVHError(f"channel '{label}' listed twice", path, line)
            canon.append(c)
        self.channels.append(tuple(canon))
        self.need_channels = None

    def _joint(self, key: str, tokens: list[str], line: int) -> None:
        path = self.path
        if len(tokens) < 2:
            raise BVHError(f"{key} without a name", path, line)
        if key == "ROOT":
            if self.stack:
                raise BVHError("ROOT inside another joint", path, line)
            self.roots += 1
            if self.roots > 1:
                raise BVHError("more than one ROOT (only one skeleton per file is supported)", path, line)
        elif not self.stack or self.stack[-1] < 0:
            raise BVHError("JOINT outside a joint", path, line)
        name = " ".join(tokens[1:])
        if name in self.seen:
            raise BVHError(f"duplicate joint name '{name}' (first at line {self.seen[name]})", path, line)
        self.seen[name] = line
        self.names.append(name)
        self.parents.append(self.stack[-1] if self.stack else -1)
        self.pending = len(self.names) - 1

    def _end_site(self, tokens: list[str], text: str, line: int) -> None:
        if len(tokens) != 2 or tokens[1] != "Site":
            raise BVHError(f"expected 'End Site', found '{text.strip()}'", self.path, line)
        if not self.stack or self.stack[-1] < 0:
            raise BVHError("End Site outside a joint", self.path, line)
        if self.stack[-1] in self.end_sites:
            raise BVHError("second End Site in one joint", self.path, line)
        self.pending = -2


def _check_with_bvhio(lines: list[str], stop: int, path: str, skeleton: Skeleton) -> None:
    """Parse the hierarchy with bvhio and turn its errors into ours.

    bvhio only sees the hierarchy lines followed by an empty MOTION header, so it cannot loop
    on a truncated file; line numbers are those of the original file.
    """
    import tempfile

    import bvhio

    fd, tmp = tempfile.mkstemp(suffix=".bvh", prefix="mocap_retarget_hier_")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write("\n".join(lines[:stop]))
            fh.write("\nMOTION\nFrames: 0\nFrame Time: 1\n")
        try:
            container = bvhio.readAsBvh(tmp, loadKeyFrames=False)
        except SyntaxError as exc:
            line = None
            if isinstance(exc.args[-1], tuple) and len(exc.args[-1]) > 1:
                line = exc.args[-1][1]
            raise BVHError(f"bvhio: {exc.args[0]}", path, line) from None
        except Exception as exc:  # bvhio raises IndexError & co on some malformed files
            raise BVHError(f"bvhio cannot parse the hierarchy ({type(exc).__name__}: {exc})", path) from None
    finally:
        os.unlink(tmp)
    found: list[tuple[str, tuple[str, ...]]] = []
    todo = [container.Root]
    while todo:
        joint = todo.pop()
        found.append((joint.Name, tuple(joint.Channels)))
        todo.extend(reversed(joint.Children))
    expected = [(n.split()[0], tuple(c.lower() for c in ch)) for n, ch in zip(skeleton.names, skeleton.channels)]
    got = [(n, tuple(c.lower() for c in ch)) for n, ch in found]
    if got != expected:
        raise BVHError("bvhio reads a different joint tree than the file declares", path)


def _last_line(lines: list[str]) -> int:
    """1-based number of the last line that holds text (1 for a blank file)."""
    return next((i + 1 for i in range(len(lines) - 1, -1, -1) if lines[i].strip()), 1)


def _find_keyword(lines: list[str], start: int, keyword: str) -> int | None:
    for i in range(start, len(lines)):
        s = lines[i].strip()
        if s and s.split()[0] == keyword:
            return i
    return None


# --------------------------------------------------------------------------- motion
def _header_value(lines: list[str], i: int, words: tuple[str, ...], path: str) -> tuple[str, int]:
    """Find the next non-blank line from ``i`` and check it starts with ``words``."""
    while i < len(lines) and not lines[i].strip():
        i += 1
    label = " ".join(words)
    if i >= len(lines):
        raise BVHError(f"missing '{label}' line after MOTION", path, _last_line(lines))
    tokens = lines[i].split()
    n = len(words)
    if [t.lower() for t in tokens[:n]] != [w.lower() for w in words] or len(tokens) != n + 1:
        raise BVHError(f"expected '{label} <value>', found '{lines[i].strip()}'", path, i + 1)
    return tokens[n], i


def _motion_header(lines: list[str], start: int, path: str) -> tuple[int, float, int, int]:
    """``Frames:`` and ``Frame Time:`` from line ``start`` (0-based): the frame count, the frame
    time, the 0-based index of the ``Frame Time`` line and the 1-based line of ``Frames:``."""
    token, i = _header_value(lines, start, ("Frames:",), path)
    try:
        n_frames = int(token)
    except ValueError:
        raise BVHError(f"Frames: '{token}' is not an integer", path, i + 1) from None
    if n_frames < 0:
        raise BVHError(f"Frames: {n_frames} is negative", path, i + 1)
    frames_line = i + 1
    token, i = _header_value(lines, i + 1, ("Frame", "Time:"), path)
    frame_time = _parse_float(token, path, i + 1, "Frame Time")
    if frame_time <= 0:
        raise BVHError(f"Frame Time {token} must be positive", path, i + 1)
    return n_frames, frame_time, i, frames_line


def _parse_motion(lines: list[str], start: int, n_channels: int, path: str) -> tuple[np.ndarray, float]:
    """Parse ``Frames:``, ``Frame Time:`` and the frame lines from line ``start`` (0-based)."""
    n_frames, frame_time, i, frames_line = _motion_header(lines, start, path)
    first = i + 1
    rows = [k for k in range(first, len(lines)) if lines[k].strip()]
    if n_channels == 0:  # no channels: every frame line is empty (as the writer leaves them)
        if rows:
            raise BVHError(f"frame has {len(lines[rows[0]].split())} values, expected 0 (the skeleton has no "
                           f"channels)", path, rows[0] + 1, frame=0)
        return np.zeros((n_frames, 0)), frame_time
    if len(rows) != n_frames:  # a line with the wrong number of values says more than the count
        for f, k in enumerate(rows[:n_frames + 1]):
            n = len(lines[k].split())
            if n != n_channels:
                hint = (" (one frame per line: several frames on one line?)" if n > n_channels and n % n_channels == 0
                        else " (one frame per line: a frame split over lines?)" if n < n_channels else "")
                raise BVHError(f"frame has {n} values, expected {n_channels}{hint}", path, k + 1, frame=f)
    if len(rows) < n_frames:
        raise BVHError(f"file ends after {len(rows)} of the {n_frames} frames declared at line {frames_line}",
                       path, _last_line(lines))
    if len(rows) > n_frames:
        raise BVHError(f"more frame lines than the {n_frames} declared at line {frames_line}",
                       path, rows[n_frames] + 1, frame=n_frames)
    if n_channels == 0 or n_frames == 0:
        return np.zeros((n_frames, n_channels)), frame_time
    values = _parse_values([lines[k] for k in rows], n_channels)
    if values is None:  # something is wrong: find the first faulty line, slowly
        for f, k in enumerate(rows):
            tokens = lines[k].split()
            if len(tokens) != n_channels:
                raise BVHError(f"frame has {len(tokens)} values, expected {n_channels}", path, k + 1, frame=f)
            for t in tokens:
                if not _is_number(t):
                    raise BVHError(f"motion value '{t[:40]}' is not a number", path, k + 1, frame=f)
        raise BVHError("motion data cannot be parsed", path, rows[0] + 1)  # pragma: no cover
    bad = ~np.isfinite(values)
    if bad.any():
        f = int(np.flatnonzero(bad.any(axis=1))[0])
        raise BVHError("motion value is not a finite number", path, rows[f] + 1, frame=f)
    return values, frame_time


def _parse_values(rows: list[str], n_channels: int) -> np.ndarray | None:
    """Frame lines -> (F, C) float64, or None if any line is malformed."""
    fast = _compiled(len(rows) * 8 * max(n_channels, 1))
    if fast is not None:  # same values as np.loadtxt, bit for bit; None: let numpy decide
        values = fast.parse_rows(rows, n_channels)
        if values is not None:
            return values
    try:
        values = np.loadtxt(rows, dtype=np.float64, ndmin=2, comments=None)
    except ValueError:
        return None
    if values.shape != (len(rows), n_channels):
        return None
    return values


# --------------------------------------------------------------------------- public API
def parse_bvh(data: bytes | str, path: str | os.PathLike = "<bvh>", check_with_bvhio: bool = True) -> Motion:
    """Parse BVH text.

    Parameters
    ----------
    data : bytes or str
        The whole file.
    path : str or PathLike
        Name used in error messages.
    check_with_bvhio : bool
        Also parse the hierarchy with bvhio and report its syntax errors.

    Returns
    -------
    Motion

    Raises
    ------
    BVHError
        With the file and line at fault.

    Examples
    --------
    >>> from mocap_retarget import parse_bvh
    >>> text = '''HIERARCHY
    ... ROOT Hips
    ... {
    ...   OFFSET 0 0 0
    ...   CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
    ...   JOINT Knee
    ...   {
    ...     OFFSET 0 -45 0
    ...     CHANNELS 3 Zrotation Xrotation Yrotation
    ...     End Site
    ...     {
    ...       OFFSET 0 -40 0
    ...     }
    ...   }
    ... }
    ... MOTION
    ... Frames: 2
    ... Frame Time: 0.04
    ... 0 90 0 0 0 0 0 0 0
    ... 0 90 5 0 0 0 90 0 0
    ... '''
    >>> m = parse_bvh(text, "leg.bvh")
    >>> m.skeleton.names, m.n_frames, m.frame_rate
    (['Hips', 'Knee'], 2, 25.0)
    >>> m.positions()[1, 1].round(6).tolist()  # the knee, the root moved 5 along z
    [0.0, 45.0, 5.0]
    >>> parse_bvh(text.replace("Frames: 2", "Frames: 3"), "leg.bvh")
    Traceback (most recent call last):
    ...
    mocap_retarget.errors.BVHError: leg.bvh:...
    """
    path = str(path)
    raw = data if isinstance(data, bytes) else data.encode("utf-8")
    motion = _parse_lean(raw, path, check_with_bvhio)
    if motion is not None:
        return motion
    lines = _decode(raw, path).split("\n")
    motion_at, skeleton = _parse_header(lines, path)
    if check_with_bvhio:
        _check_with_bvhio(lines, motion_at, path, skeleton)
    values, frame_time = _parse_motion(lines, motion_at + 1, skeleton.n_channels, path)
    return Motion(skeleton, values, frame_time)


def _parse_header(lines: list[str], path: str) -> tuple[int, Skeleton]:
    """``HIERARCHY`` ... ``MOTION``: the 0-based index of the ``MOTION`` line and the skeleton."""
    first = next((i for i, s in enumerate(lines) if s.strip()), None)
    if first is None or lines[first].split() != ["HIERARCHY"]:
        shown = lines[first].strip()[:40] if first is not None else ""
        raise BVHError(f"not a BVH file: expected 'HIERARCHY', found '{shown}'", path, (first or 0) + 1)
    motion_at = _find_keyword(lines, first + 1, "MOTION")
    if motion_at is None:
        raise BVHError("no MOTION section", path, _last_line(lines))
    if lines[motion_at].split() != ["MOTION"]:
        raise BVHError(f"unexpected text after MOTION: '{lines[motion_at].strip()}'", path, motion_at + 1)
    return motion_at, _scan_hierarchy(lines, first + 1, motion_at, path)


# the "Frame Time:" line that ends the header, and its line end
_FRAME_TIME = _re.compile(rb"^[ \t]*frame[ \t]+time:[ \t]*[^ \t\r\n]+[ \t]*(?:\r\n|\r|\n|\Z)",
                          _re.IGNORECASE | _re.MULTILINE)


def _parse_lean(raw: bytes, path: str, check_with_bvhio: bool) -> Motion | None:
    """The common case without splitting the frames into lines: the header (up to ``Frame
    Time:``) is decoded and checked as usual, the frame lines are parsed straight from ``raw``
    by the compiled parser (no copy of the text, no per-frame Python objects). None when
    anything is unusual (no compiled parser, no ``Frame Time:`` line, a value or line the fast
    parser does not take, any error): :func:`parse_bvh`'s line-by-line path then decides,
    and owns every error message."""
    m = _FRAME_TIME.search(raw)
    if m is None:
        return None
    end = m.end()
    try:
        lines = _decode(raw[:end], path).split("\n")
        motion_at, skeleton = _parse_header(lines, path)
        n_frames, frame_time, i, _ = _motion_header(lines, motion_at + 1, path)
        if any(s.strip() for s in lines[i + 1:]):  # the matched line is not the header's last
            return None
        n_channels = skeleton.n_channels
        fast = _compiled(len(raw) - end)
        if fast is None or n_frames == 0 or n_channels == 0:
            return None
        if n_frames * n_channels * 2 > len(raw) - end + 1:  # cannot hold that many values (a
            return None                                       # value and a separator each)
        from .. import _jit

        values = fast.parse_buffer(raw, end, n_frames, n_channels, n_jobs=_jit.default_jobs(n_frames))
        if values is None or not np.isfinite(values).all():
            return None
        if check_with_bvhio:
            _check_with_bvhio(lines, motion_at, path, skeleton)
    except BVHError:
        return None
    return Motion(skeleton, values, frame_time)


def read_bvh(path: str | os.PathLike, check_with_bvhio: bool = True) -> Motion:
    """Read a BVH file.

    Parameters
    ----------
    path : str or PathLike
    check_with_bvhio : bool
        Also parse the hierarchy with bvhio (the default).

    Returns
    -------
    Motion
        Skeleton, channel values (F, C) float64 and frame time.

    Raises
    ------
    BVHError
        One line naming the file and line at fault.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> walk.n_frames, walk.skeleton.n_joints, round(walk.frame_rate)
    (360, 22, 60)
    >>> read_bvh("README.md")
    Traceback (most recent call last):
    ...
    mocap_retarget.errors.BVHError: README.md:1: not a BVH file: expected 'HIERARCHY', found '# mocap_retarget'
    """
    try:
        raw = Path(path).read_bytes()
    except IsADirectoryError:
        raise BVHError("is a directory, not a BVH file", path) from None
    except OSError as exc:
        raise BVHError(f"cannot read: {exc.strerror or exc}", path) from None
    return parse_bvh(raw, path, check_with_bvhio=check_with_bvhio)

"""Compiled (numba) parsing and formatting of BVH motion values.

Both kernels are exact, so they are drop-in replacements of the numpy paths in :mod:`.bvh`:

* :func:`parse_rows` gives, for every token, the same float64 as ``float(token)`` (and so as
  ``np.loadtxt``): a token ``[+-]digits[.digits][(e|E)[+-]digits]`` whose digits fit in a
  mantissa ``m < 2**53`` and whose decimal exponent ``q`` has ``|q| <= 22`` is ``m * 10**q`` or
  ``m / 10**-q``, one correctly rounded IEEE operation on exact operands; any other token of that
  form is handed to Python's ``float``. Anything else (another separator, ``nan``, a letter, a
  line with the wrong number of values) makes it return None, and the caller's numpy path, which
  owns every error message, takes over.
* :func:`format_rows` prints ``'%.{p}f'`` exactly as Python does (correctly rounded, ties to
  even): ``x * 10**p`` is split exactly into a double and its rounding error (Dekker's product),
  which decides the rounding. Values of 1e9 or more (or non-finite ones) make it return None.

Importing this module imports numba (about 0.3 s): :mod:`.bvh` uses it when numba is loaded
anyway (the solver needs it) or when the data are large enough to pay for it.
"""

from __future__ import annotations

import threading

import numpy as np
from .. import _jit
from .._jit import njit  # deferred numba.njit: numba is imported only where no AOT kernel is built

__all__ = ["parse_rows", "parse_buffer", "format_rows", "format_chunks"]

_P10 = np.array([10.0 ** k for k in range(23)])  # all exact in float64
_TWO53 = 9007199254740992


@njit(cache=True, nogil=True)
def _parse(buf, n_rows, n_cols, p10, out, slow):
    """Parse ``n_rows`` lines of ``n_cols`` tokens separated by spaces or tabs.

    Lines end with LF, CR or CRLF; blank lines (spaces and tabs only) are skipped, before,
    between and after the rows. Returns the number of tokens left to Python (start, end and
    index in ``slow``), -1 when the fast path does not apply (any other byte, a malformed
    token, a wrong count of tokens or of lines), or -2 when ``slow`` is too small.
    """
    n = buf.size
    i = 0
    k = 0  # token index
    n_slow = 0
    for row in range(n_rows):
        while True:  # skip blank lines
            j = i
            while j < n and (buf[j] == 32 or buf[j] == 9):
                j += 1
            if j < n and (buf[j] == 10 or buf[j] == 13):
                i = j + 1
            else:
                i = j
                break
        if i >= n:  # fewer lines than rows
            return -1
        count = 0
        while True:
            # skip separators
            while i < n and (buf[i] == 32 or buf[i] == 9):
                i += 1
            if i >= n or buf[i] == 10 or buf[i] == 13:
                break
            if count >= n_cols:
                return -1
            start = i
            neg = False
            c = buf[i]
            if c == 45 or c == 43:  # '-' '+'
                neg = c == 45
                i += 1
            m = 0
            big = False
            nd = 0
            while i < n and 48 <= buf[i] <= 57:
                if m < _TWO53:
                    m = m * 10 + (buf[i] - 48)
                else:
                    big = True
                nd += 1
                i += 1
            frac = 0
            if i < n and buf[i] == 46:  # '.'
                i += 1
                while i < n and 48 <= buf[i] <= 57:
                    if m < _TWO53:
                        m = m * 10 + (buf[i] - 48)
                        frac += 1
                    else:
                        big = True
                    nd += 1
                    i += 1
            if nd == 0:
                return -1
            ex = 0
            if i < n and (buf[i] == 101 or buf[i] == 69):  # 'e' 'E'
                i += 1
                eneg = False
                if i < n and (buf[i] == 45 or buf[i] == 43):
                    eneg = buf[i] == 45
                    i += 1
                ne = 0
                while i < n and 48 <= buf[i] <= 57:
                    if ex < 100000:
                        ex = ex * 10 + (buf[i] - 48)
                    ne += 1
                    i += 1
                if ne == 0:
                    return -1
                if eneg:
                    ex = -ex
            if i < n and not (buf[i] == 32 or buf[i] == 9 or buf[i] == 10 or buf[i] == 13):
                return -1
            q = ex - frac
            if big or m >= _TWO53 or q > 22 or q < -22:
                if n_slow >= slow.shape[0]:
                    return -2
                slow[n_slow, 0] = start
                slow[n_slow, 1] = i
                slow[n_slow, 2] = k
                n_slow += 1
                v = 0.0
            elif q >= 0:
                v = float(m) * p10[q]
            else:
                v = float(m) / p10[-q]
            out[k] = -v if neg else v
            k += 1
            count += 1
        if count != n_cols:
            return -1
        if i < n:  # the line end
            if buf[i] == 13 and i + 1 < n and buf[i + 1] == 10:
                i += 2
            else:
                i += 1
    while i < n and (buf[i] == 32 or buf[i] == 9 or buf[i] == 10 or buf[i] == 13):
        i += 1
    if i < n:  # more than blank space after the rows
        return -1
    return n_slow


def parse_rows(rows: list[str], n_cols: int) -> np.ndarray | None:
    """Frame lines (no blank ones) -> (F, n_cols) float64, or None to let numpy decide."""
    try:
        data = "\n".join(rows).encode("ascii")
    except UnicodeEncodeError:
        return None
    return parse_buffer(data, 0, len(rows), n_cols)


def parse_buffer(data: bytes, offset: int, n_rows: int, n_cols: int, n_jobs: int = 1) -> np.ndarray | None:
    """The frame lines in ``data[offset:]`` (blank lines and LF, CR or CRLF ends allowed) ->
    (n_rows, n_cols) float64 without copying the text, or None (not exactly ``n_rows`` lines of
    ``n_cols`` numbers: let the exact path decide).

    ``n_jobs`` > 1 on a long clip: the text cut at the line end nearest its middle, each half
    parsed in a thread of its own (its rows counted as its LFs: where that count is not its rows,
    blank lines or CR ends, a half fails the kernel's checks and the whole text is parsed in one)."""
    if n_jobs > 1 and n_rows >= 4096:
        values = _parse_halves(data, offset, n_rows, n_cols)
        if values is not None:
            return values
    buf = np.frombuffer(data, dtype=np.uint8)[offset:]
    out = np.empty(n_rows * n_cols)
    slow = np.empty((min(n_rows * n_cols, 4096), 3), dtype=np.int64)
    n_slow = _parse(buf, n_rows, n_cols, _P10, out, slow)
    if n_slow == -2:  # many long tokens: room for all of them
        slow = np.empty((n_rows * n_cols, 3), dtype=np.int64)
        n_slow = _parse(buf, n_rows, n_cols, _P10, out, slow)
    if n_slow < 0:
        return None
    for s, e, k in slow[:n_slow].tolist():
        out[k] = float(data[offset + s:offset + e])
    return out.reshape(n_rows, n_cols)


def _parse_halves(data: bytes, offset: int, n_rows: int, n_cols: int) -> np.ndarray | None:
    """:func:`parse_buffer` of two halves of the text in two threads; None where a half does not
    hold exactly the rows its line ends count (the kernel refuses it: the caller parses it whole)."""
    from concurrent.futures import ThreadPoolExecutor

    cut = data.find(b"\n", offset + (len(data) - offset) // 2)
    if cut < 0:
        return None
    cut += 1
    n_a = data.count(b"\n", offset, cut)
    if not 0 < n_a < n_rows:
        return None
    buf = np.frombuffer(data, dtype=np.uint8)
    out = np.empty(n_rows * n_cols)
    parts = [(offset, cut, 0, n_a), (cut, len(data), n_a, n_rows - n_a)]

    def one(part):
        a, b, r0, n = part
        dst = out[r0 * n_cols:(r0 + n) * n_cols]
        slow = np.empty((min(n * n_cols, 4096), 3), dtype=np.int64)
        n_slow = _parse(buf[a:b], n, n_cols, _P10, dst, slow)
        if n_slow == -2:  # many long tokens: room for all of them
            slow = np.empty((n * n_cols, 3), dtype=np.int64)
            n_slow = _parse(buf[a:b], n, n_cols, _P10, dst, slow)
        if n_slow < 0:
            return None
        return [(a + s, a + e, r0 * n_cols + k) for s, e, k in slow[:n_slow].tolist()]

    with ThreadPoolExecutor(2) as ex:
        slow_parts = list(ex.map(one, parts))
    if any(p is None for p in slow_parts):
        return None
    for part in slow_parts:
        for s, e, k in part:
            out[k] = float(data[s:e])
    return out.reshape(n_rows, n_cols)


# --------------------------------------------------------------------------- formatting
@njit(cache=True, nogil=True)
def _split(a):
    c = 134217729.0 * a  # 2**27 + 1
    hi = c - (c - a)
    return hi, a - hi


@njit(cache=True, nogil=True)
def _format(values, prec, scale, iscale, out):
    """'%.{prec}f' of every value, ' ' between columns and '\\n' after each row, into ``out``.

    Returns the number of bytes written, or -1 if a value is not finite, >= 1e9 in magnitude or
    has ``|x| * 10**prec >= 2**50``.
    """
    F, C = values.shape
    pos = 0
    shi, slo = _split(scale)
    digits = np.empty(20, dtype=np.uint8)
    for f in range(F):
        for c in range(C):
            x = values[f, c]
            if not (abs(x) < 1e9):
                return -1
            neg = np.signbit(x)
            a = abs(x)
            p = a * scale
            if p >= 1125899906842624.0:  # 2**50: keep the fraction and the error exact
                return -1
            ahi, alo = _split(a)
            err = ((ahi * shi - p) + ahi * slo + alo * shi) + alo * slo  # a * scale = p + err exactly
            n = np.floor(p)
            fr = p - n  # exact
            q = np.int64(n)
            if fr >= 0.25:
                d = fr - 0.5  # exact (Sterbenz)
                if d > -err:
                    q += 1
                elif d == -err and (q & 1) == 1:
                    q += 1
            elif fr == 0.0 and err < 0.0:
                pass  # just below an integer: still rounds to it
            if neg:
                out[pos] = 45
                pos += 1
            ip = q // iscale
            fp = q - ip * iscale
            # integer part
            nd = 0
            if ip == 0:
                digits[0] = 48
                nd = 1
            while ip > 0:
                digits[nd] = 48 + ip % 10
                ip //= 10
                nd += 1
            for t in range(nd - 1, -1, -1):
                out[pos] = digits[t]
                pos += 1
            if prec > 0:
                out[pos] = 46
                pos += 1
                for t in range(prec - 1, -1, -1):
                    digits[t] = 48 + fp % 10
                    fp //= 10
                for t in range(prec):
                    out[pos] = digits[t]
                    pos += 1
            out[pos] = 32 if c < C - 1 else 10
            pos += 1
    return pos


def format_chunks(values: np.ndarray, precision: int, n_jobs: int = 1) -> list[bytes] | None:
    """:func:`format_rows` as ASCII bytes, one chunk per block of rows; None if not applicable.

    Blocks of rows are formatted in up to ``n_jobs`` threads (the kernel releases the GIL).
    """
    if not (0 <= precision <= 9):
        return None
    values = np.ascontiguousarray(values, dtype=np.float64)
    F, C = values.shape
    scale = float(10 ** precision)
    step = max(1, 65_536 // max(C, 1))  # rows per block: the block's text stays in cache
    width = 1 + 10 + 1 + precision + 1
    starts = range(0, F, step)
    local = threading.local()

    def block(a: int) -> bytes | None:
        buf = getattr(local, "buf", None)
        if buf is None:
            buf = local.buf = np.empty(min(F, step) * C * width, dtype=np.uint8)
        n = _format(values[a:a + step], precision, scale, 10 ** precision, buf)
        return None if n < 0 else buf[:n].tobytes()

    n_jobs = max(1, min(int(n_jobs), len(starts)))
    if n_jobs == 1:
        parts = [block(a) for a in starts]
    else:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(n_jobs) as ex:
            parts = list(ex.map(block, starts))
    if any(p is None for p in parts):
        return None
    return parts


def format_rows(values: np.ndarray, precision: int, n_jobs: int = 1) -> str | None:
    """``'%.{p}f'``-formatted frame lines, exactly as Python prints them; None if not applicable.

    Blocks of rows are formatted in up to ``n_jobs`` threads (the kernel releases the GIL).
    """
    parts = format_chunks(values, precision, n_jobs)
    return None if parts is None else b"".join(parts).decode("ascii")


_jit.bind(globals())  # AOT-compiled kernels, where the extension is built

"""Writing files atomically: a temporary file beside the target, renamed into place.

Every output of the project (BVH, report, plot, preview) is written this way, so a failed run
never leaves a half-written file and never replaces a good one.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text", "umask_mode"]


def umask_mode() -> int:
    """Permissions a plain ``open(path, 'w')`` would give (0o666 less the umask)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file and a rename (see
    :func:`atomic_write_bytes`)."""
    atomic_write_bytes(path, [text.encode("utf-8")])


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ".part"):
    """A temporary file name beside ``path``, renamed onto ``path`` when the block succeeds.

    The file (``.NAME.*<suffix>``, with the permissions a plain ``open`` would give) is removed
    when the block fails, so ``path`` is either the complete new file or what it was before. For
    writers that take a file name (matplotlib, ffmpeg: give the real suffix, they choose the
    format by it).
    """
    path = Path(path)
    fd, tmp = _new_file(path.parent if str(path.parent) else Path("."), f".{path.name}.", suffix)
    try:
        os.fchmod(fd, umask_mode())
        os.close(fd)
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _new_file(folder: Path, prefix: str, suffix: str) -> tuple[int, str]:
    """A new file ``folder/<prefix>XXXXXXXXXXXX<suffix>`` (12 random hex digits), created (``O_EXCL``,
    mode 0o600) and open for writing, as ``tempfile.mkstemp`` makes one (without importing
    :mod:`tempfile` and :mod:`random` in every run): its descriptor and name."""
    flags = os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0)
    for _ in range(100):
        name = os.path.abspath(folder / f"{prefix}{os.urandom(6).hex()}{suffix}")
        try:
            return os.open(name, flags, 0o600), name
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {folder / prefix}")


def atomic_write_bytes(path: str | os.PathLike, chunks) -> None:
    """Write the byte strings ``chunks`` one after another to ``path``, atomically
    (:func:`atomic_path`: a ``.NAME.*.part`` file beside it, renamed into place)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.writelines(chunks)

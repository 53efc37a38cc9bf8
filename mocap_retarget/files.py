"""Writing files atomically: a temporary file beside the target, renamed into place.

Every output of the project (BVH, report, plot, preview) is written this way, so a failed run
never leaves a half-written file and never replaces a good one.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["atomic_write_bytes", "atomic_write_text", "umask_mode"]


def umask_mode() -> int:
    """Permissions a plain ``open(path, 'w')`` would give (0o666 less the umask)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file and a rename (see
    :func:`atomic_write_bytes`)."""
    atomic_write_bytes(path, [text.encode("utf-8")])


def atomic_write_bytes(path: str | os.PathLike, chunks) -> None:
    """Write the byte strings ``chunks`` one after another to ``path``, atomically.

    They go to a temporary file (``.NAME.*.part`` beside the target, with the permissions a
    plain ``open`` would give) which is then renamed onto ``path``; it never stays behind on
    failure.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".", prefix=f".{path.name}.",
                               suffix=".part")
    try:
        os.fchmod(fd, umask_mode())
        with os.fdopen(fd, "wb") as fh:
            fh.writelines(chunks)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise

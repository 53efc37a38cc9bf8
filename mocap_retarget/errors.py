"""Errors raised for bad input, each rendered as one line naming the file and line."""

from __future__ import annotations

from pathlib import Path


class MocapError(Exception):
    """Base class of every error the command line reports without a traceback."""

    exit_code = 1


class BVHError(MocapError, ValueError):
    """A BVH file that cannot be read.

    Parameters
    ----------
    message : str
        What is wrong, in a few words.
    path : str or Path, optional
        The file at fault.
    line : int, optional
        1-based line number in that file.
    frame : int, optional
        0-based frame index, where the fault is in the motion data.
    """

    def __init__(self, message: str, path: str | Path | None = None, line: int | None = None,
                 frame: int | None = None):
        self.message = message
        self.path = None if path is None else str(path)
        self.line = line
        self.frame = frame
        super().__init__(str(self))

    def __str__(self) -> str:
        where = self.path or "<bvh>"
        if self.line is not None:
            where += f":{self.line}"
        text = f"{where}: {self.message}"
        if self.frame is not None:
            text += f" (frame {self.frame})"
        return text


class UsageError(MocapError):
    """A command line that cannot be parsed (argparse-level problems)."""

    exit_code = 2


class TargetError(MocapError):
    """A target skeleton that cannot be built: bad scale factor, unknown group or joint."""


class MapError(TargetError):
    """A joint correspondence that cannot be found or used: a rig whose legs and arms are not
    found (and no map given), or a user's map file that is not JSON, not of the map's shape,
    names a joint its skeleton lacks, or pairs one rig joint twice."""

"""Run Blender's own BVH importer headless and read back its bone heads.

Usage in a test module::

    from blender_support import blender_positions, requires_blender, blender

    pytestmark = [blender, requires_blender]

    def test_something(tmp_path):
        names, heads = blender_positions("walk.bvh")   # heads: (F, J, 3) float64, file axes/units

``blender_dump(path)`` returns every array the driver script writes (see
tests/blender/blender_dump.py), e.g. ``parents``, ``rest_heads``, ``scene_frame_end``.

Blender is found through the environment variable BLENDER (a path or a command name), else
``blender`` on PATH. Install it with ``.ci/install_blender.sh`` (Debian: ``apt-get install -y
blender``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

DUMP_SCRIPT = Path(__file__).resolve().parent / "blender" / "blender_dump.py"
DEFAULT_TIMEOUT = 120.0


class BlenderError(RuntimeError):
    """Blender could not be run, or it failed to import / dump a BVH file."""


def find_blender() -> str | None:
    """Path of the Blender executable, or None.

    The environment variable BLENDER wins (a path or a name looked up on PATH); if it is set but
    does not point to an executable, None is returned rather than silently using another Blender.
    """
    env = os.environ.get("BLENDER", "").strip()
    if env:
        p = Path(env).expanduser()
        if p.is_file() and os.access(p, os.X_OK):
            return str(p)
        return shutil.which(env)
    return shutil.which("blender")


def _tail(text: str, n: int = 40) -> str:
    lines = (text or "").strip().splitlines()
    return "\n".join(lines[-n:])


def blender_dump(
    path: str | os.PathLike,
    *,
    timeout: float = DEFAULT_TIMEOUT,
    axis_forward: str = "-Z",
    axis_up: str = "Y",
    blender_exe: str | None = None,
) -> dict[str, np.ndarray]:
    """Import ``path`` with Blender and return all arrays written by blender_dump.py."""
    exe = blender_exe or find_blender()
    if exe is None:
        raise BlenderError("Blender is not installed (apt-get install -y blender, or set BLENDER)")
    src = Path(path).resolve()
    if not src.is_file():
        raise FileNotFoundError(src)

    # Blender runs its own Python: do not leak this interpreter's module paths into it.
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP")}
    with tempfile.TemporaryDirectory(prefix="blender_dump_") as tmp:
        out = Path(tmp) / "out.npz"
        cmd = [
            exe, "-b", "--factory-startup", "--python-exit-code", "1",
            "--python", str(DUMP_SCRIPT), "--",
            str(src), str(out), "--axis-forward", axis_forward, "--axis-up", axis_up,
        ]
        try:
            proc = subprocess.run(
                cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                errors="replace", timeout=timeout, env=env, cwd=tmp,
            )
        except subprocess.TimeoutExpired as exc:
            partial = exc.stdout or ""
            if isinstance(partial, bytes):
                partial = partial.decode("utf-8", "replace")
            raise BlenderError(
                f"Blender timed out after {timeout:g} s importing {src}\n"
                f"--- stdout ---\n{_tail(partial)}"
            ) from None
        except OSError as exc:
            raise BlenderError(f"cannot run Blender {exe!r}: {exc}") from exc
        if proc.returncode != 0 or not out.is_file():
            raise BlenderError(
                f"Blender failed to import {src} (exit code {proc.returncode})\n"
                f"command: {' '.join(cmd)}\n"
                f"--- stdout ---\n{_tail(proc.stdout)}\n--- stderr ---\n{_tail(proc.stderr)}"
            )
        with np.load(out, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}


def blender_positions(
    path: str | os.PathLike, *, timeout: float = DEFAULT_TIMEOUT
) -> tuple[list[str], np.ndarray]:
    """(names, heads) of Blender's import of ``path``.

    names: bone names as Blender lists them (file order; End Sites are not bones).
    heads: (F, J, 3) float64 world-space bone heads per BVH frame, in the file's axes and units.
    heads[i] is BVH frame i (Blender frame i + 1).
    """
    d = blender_dump(path, timeout=timeout)
    return [str(n) for n in d["names"]], np.asarray(d["heads"], dtype=np.float64)


requires_blender = pytest.mark.skipif(
    find_blender() is None, reason="Blender is not installed: apt-get install -y blender"
)
blender = pytest.mark.blender
blender_marks = [blender, requires_blender]

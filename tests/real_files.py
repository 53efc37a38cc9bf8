"""Where the real BVH files are: ``tests/data/`` (the permissively licensed copies), then the
workspace folder ``../shared/bvh/`` (or ``$MOCAP_SHARED_BVH``) for the files that are not copied.

Plain Python (no pytest), so that ``scripts/`` finds the files the same way as the tests
(``tests/conftest.py`` adds the skips).
"""

from __future__ import annotations

import os
from pathlib import Path

DATA = Path(__file__).resolve().parent / "data"
SHARED_BVH = Path(os.environ.get("MOCAP_SHARED_BVH") or Path(__file__).resolve().parents[2] / "shared" / "bvh")

#: real files kept out of the repository, with the reason (see tests/data/SOURCES.md)
NOT_COPIED = {
    "bandai_bow_old_001.bvh": "licensed CC BY-NC 4.0 (non-commercial), so not in tests/data/",
}


def real_path(name: str) -> Path | None:
    """Path of the real BVH file ``name``: tests/data/ first, then the shared folder; None if absent."""
    for folder in (DATA, SHARED_BVH):
        path = folder / name
        if path.is_file():
            return path
    return None


def real_names() -> list[str]:
    """Names of every real BVH file present (tests/data/ and the shared folder), sorted."""
    return sorted({p.name for folder in (DATA, SHARED_BVH) if folder.is_dir() for p in folder.glob("*.bvh")})


def absent_reason(name: str) -> str:
    """Why ``name`` cannot be found, and where to put it."""
    why = NOT_COPIED.get(name, "not in tests/data/")
    return (f"real BVH file {name} is absent: {why}; put it in {SHARED_BVH} "
            "(or set MOCAP_SHARED_BVH to its folder) to run this test")


def require(name: str, program: str) -> Path:
    """For scripts: the path of ``name``, or exit with ``program: <why it is absent>``."""
    path = real_path(name)
    if path is None:
        raise SystemExit(f"{program}: {absent_reason(name)}")
    return path

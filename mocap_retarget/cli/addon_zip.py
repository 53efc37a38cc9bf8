"""The installable zip of the Blender add-on (``mocap_retarget/blender_addon``).

Blender installs an add-on from a zip holding one package folder; the folder's name is the
add-on's module name, ``mocap_retarget_blender`` (not ``mocap_retarget``, so that it never
shadows the library where both are on a path). The add-on's source is read as a file, never
imported (it imports ``bpy``).
"""

from __future__ import annotations

import io
import os
import zipfile
from importlib import resources
from pathlib import Path

ADDON_MODULE = "mocap_retarget_blender"


def addon_source() -> str:
    """The text of ``mocap_retarget/blender_addon/__init__.py``."""
    return (resources.files("mocap_retarget") / "blender_addon" / "__init__.py").read_text(encoding="utf-8")


def addon_zip_bytes() -> bytes:
    """The zip (``mocap_retarget_blender/__init__.py``), with fixed timestamps: the same bytes
    for the same source."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        info = zipfile.ZipInfo(f"{ADDON_MODULE}/__init__.py", date_time=(1980, 1, 1, 0, 0, 0))
        info.external_attr = 0o644 << 16
        info.compress_type = zipfile.ZIP_DEFLATED
        zf.writestr(info, addon_source())
    return buf.getvalue()


def build_addon_zip(path: str | os.PathLike) -> Path:
    """Write the add-on's zip to ``path`` (atomically); returns the path."""
    from ..files import atomic_write_bytes

    path = Path(path)
    atomic_write_bytes(path, [addon_zip_bytes()])
    return path

"""Build the Blender add-on's installable zip.

    python scripts/build_blender_addon.py [-o dist/mocap_retarget_blender.zip]

Install it in Blender 3.4+ with Edit > Preferences > Add-ons > Install..., enable
"mocap_retarget: retargeted BVH import", then File > Import > BVH, retargeted (mocap_retarget).
The add-on runs the ``mocap-retarget`` command (``pip install`` this project first); same as
``mocap-retarget blender-addon -o ZIP``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from mocap_retarget.cli.addon_zip import build_addon_zip  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description="Build the Blender add-on's installable zip.")
    ap.add_argument("-o", "--output", default=str(ROOT / "dist" / "mocap_retarget_blender.zip"), metavar="ZIP")
    args = ap.parse_args()
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    print(build_addon_zip(out))


if __name__ == "__main__":
    main()

"""The BVH file format: text <-> :class:`~mocap_retarget.core.motion.Motion`.

:mod:`.reader` checks and parses the HIERARCHY and the motion values (refusing bad files with one
line naming the file and line), :mod:`.writer` formats and writes them atomically; both use the
compiled number parser and formatter of :mod:`._fastio` on long clips.

Examples
--------
>>> from mocap_retarget.bvh import parse_bvh, format_bvh
>>> text = '''HIERARCHY
... ROOT Hips
... {
...   OFFSET 0 0 0
...   CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
...   End Site
...   {
...     OFFSET 0 10 0
...   }
... }
... MOTION
... Frames: 1
... Frame Time: 0.04
... 1 2 3 0 0 90
... '''
>>> motion = parse_bvh(text, check_with_bvhio=False)
>>> motion.values.shape
(1, 6)
>>> format_bvh(motion, precision=1).splitlines()[-1]
'1.0 2.0 3.0 0.0 0.0 90.0'
"""

from .reader import parse_bvh, read_bvh
from .writer import format_bvh, format_bvh_bytes, format_values, write_bvh

__all__ = ["read_bvh", "parse_bvh", "write_bvh", "format_bvh", "format_bvh_bytes", "format_values"]

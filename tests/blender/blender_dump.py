"""Dump Blender's pose-bone heads for every frame of a BVH file.

Run headless:

    blender -b --factory-startup --python tests/blender/blender_dump.py -- IN.bvh OUT.npz \
        [--axis-forward -Z] [--axis-up Y]

The file is imported with Blender's own importer (``bpy.ops.import_anim.bvh``) with
``global_scale=1`` and ``rotate_mode='NATIVE'`` (positions stay in the file's units).
``--axis-forward``/``--axis-up`` default to the importer's defaults (-Z forward, Y up), so this is
the path a Blender user takes. The importer bakes the axis conversion G (a signed permutation,
Blender = G @ file) into the armature, and this script maps every head back with G^T, which is
exact.

Facts about Blender 3.4's importer (io_anim_bvh/import_bvh.py), checked by
tests/test_blender_harness.py:

* BVH frame i is keyed at Blender frame ``frame_start + i``; frame_start is clamped to >= 1, so
  with the default frame_start=1 BVH frame 0 is Blender frame 1.
* With ``update_scene_duration`` the scene ends at ``frame_start + F`` (F = frame lines read), so
  the scene holds F + 1 frames: the extra one is at the END and, the F-curves extrapolating
  constantly, shows the last BVH frame again. Blender frames before frame_start show BVH frame 0.
* The importer keys one frame per data line it finds after ``Frame Time:``; the ``Frames:``
  count is not used for that (it only sizes the scene). Both are recorded.
* Position channels on any joint (root or not) are keyed as pose-bone locations such that the
  bone head sits at parent_frame @ (x, y, z) read from the channels, i.e. the channels replace
  the OFFSET. A component without a channel is taken as 0, not as the OFFSET component.

Output (numpy .npz, written with the standard library because Blender's Python has no numpy):

    names                (J,)      bone names, in the order Blender lists the pose bones
    heads                (F, J, 3) float64 head positions in world space, in the BVH file's axes
    frame_count          ()        int64, F = number of frames Blender keyed (= frame lines read)
    declared_frame_count ()        int64, the file's ``Frames:`` value (-1 if missing)
    parents              (J,)      int64 parent index into names (-1 for a root)
    rest_heads           (J, 3)    float64 rest-pose heads (armature edit-bone heads), file axes
    heads_before         (J, 3)    heads at Blender frame frame_start - 1 (before the clip)
    heads_after          (J, 3)    heads at Blender frame frame_start + F (the scene's extra frame)
    blender_frame_start  ()        int64, Blender frame that holds BVH frame 0
    scene_frame_start    ()        int64, scene range after the import
    scene_frame_end      ()        int64
    axis_matrix          (3, 3)    float64 G, Blender_world = G @ file
    blender_version      (3,)      int64
"""

import builtins
import os
import re
import sys
import traceback
import zipfile
from array import array

import bpy
from bpy_extras.io_utils import axis_conversion

_ORIG_OPEN = builtins.open


def _open_without_u(file, mode="r", *args, **kwargs):
    # Blender 3.4's importer calls open(path, 'rU'); Python 3.11 rejects 'U'. Text mode already
    # uses universal newlines, so dropping it changes nothing.
    if isinstance(mode, str) and "U" in mode:
        mode = mode.replace("U", "") or "r"
    return _ORIG_OPEN(file, mode, *args, **kwargs)


# ----------------------------------------------------------------------------- npz writer
def _npy(descr, shape, payload):
    header = "{'descr': %r, 'fortran_order': False, 'shape': %r, }" % (descr, tuple(shape))
    # magic(6) + version(2) + header length(2) + header + '\n', padded to a multiple of 64
    pad = (64 - (10 + len(header) + 1) % 64) % 64
    header = header + " " * pad + "\n"
    hb = header.encode("latin1")
    return b"\x93NUMPY\x01\x00" + len(hb).to_bytes(2, "little") + hb + payload


_END = "<" if sys.byteorder == "little" else ">"


def _f8(values, shape):
    return _npy(_END + "f8", shape, array("d", values).tobytes())


def _i8(values, shape):
    return _npy(_END + "i8", shape, array("q", values).tobytes())


def _unicode(strings):
    n = max([1] + [len(s) for s in strings])
    payload = b"".join(s.ljust(n, "\0").encode("utf-32-le") for s in strings)
    return _npy("<U%d" % n, (len(strings),), payload)


def _write_npz(path, arrays):
    tmp = path + ".part"
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED) as zf:
        for key, blob in arrays.items():
            zf.writestr(key + ".npy", blob)
    os.replace(tmp, path)


# ----------------------------------------------------------------------------- main
def _parse_args(argv):
    args = argv[argv.index("--") + 1:] if "--" in argv else []
    opts = {"--axis-forward": "-Z", "--axis-up": "Y"}
    pos = []
    i = 0
    while i < len(args):
        if args[i] in opts and i + 1 < len(args):
            opts[args[i]] = args[i + 1]
            i += 2
        else:
            pos.append(args[i])
            i += 1
    if len(pos) != 2:
        raise SystemExit(
            "usage: blender -b --factory-startup --python blender_dump.py -- IN.bvh OUT.npz "
            "[--axis-forward -Z] [--axis-up Y]"
        )
    return pos[0], pos[1], opts["--axis-forward"], opts["--axis-up"]


def _declared_frames(path):
    with _ORIG_OPEN(path, "r", errors="replace") as fh:
        m = re.search(r"^\s*Frames:\s*(\d+)", fh.read(), re.MULTILINE | re.IGNORECASE)
    return int(m.group(1)) if m else -1


def main():
    src, out, axis_forward, axis_up = _parse_args(sys.argv)
    src = os.path.abspath(src)
    if not os.path.isfile(src):
        raise FileNotFoundError(src)

    # Start from an empty scene (factory startup has a cube, a camera and a light).
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob, do_unlink=True)
    scene = bpy.context.scene
    frame_start = 1  # the importer clamps frame_start to >= 1
    scene.frame_start = frame_start
    scene.frame_end = frame_start  # the importer only extends the scene, so shrink it first

    builtins.open = _open_without_u
    try:
        result = bpy.ops.import_anim.bvh(
            filepath=src,
            target="ARMATURE",
            global_scale=1.0,
            frame_start=frame_start,
            use_fps_scale=False,  # one BVH frame per Blender frame
            update_scene_fps=True,
            update_scene_duration=True,
            use_cyclic=False,
            rotate_mode="NATIVE",
            axis_forward=axis_forward,
            axis_up=axis_up,
        )
    finally:
        builtins.open = _ORIG_OPEN
    if "FINISHED" not in result:
        raise RuntimeError("import_anim.bvh returned %r" % (result,))

    arms = [ob for ob in scene.objects if ob.type == "ARMATURE"]
    if len(arms) != 1:
        raise RuntimeError("expected one armature after the import, found %d" % len(arms))
    arm = arms[0]

    g = axis_conversion(from_forward=axis_forward, from_up=axis_up).to_3x3()
    G = [[float(round(g[r][c])) for c in range(3)] for r in range(3)]
    for r in range(3):
        for c in range(3):
            if abs(g[r][c] - G[r][c]) > 1e-6:
                raise RuntimeError("axis conversion is not a signed permutation: %r" % (g,))

    def to_file(v):
        # file = G^T @ blender (G is orthogonal)
        return [G[0][k] * v[0] + G[1][k] * v[1] + G[2][k] * v[2] for k in range(3)]

    pbones = list(arm.pose.bones)
    names = [pb.name for pb in pbones]
    index = {n: i for i, n in enumerate(names)}
    parents = [index[pb.parent.name] if pb.parent is not None else -1 for pb in pbones]

    mw = arm.matrix_world.copy()
    rest_heads = []
    for pb in pbones:
        rest_heads.extend(to_file(mw @ arm.data.bones[pb.name].head_local))

    counts = []
    if arm.animation_data and arm.animation_data.action:
        counts = [len(fc.keyframe_points) for fc in arm.animation_data.action.fcurves]
    frame_count = max(counts) if counts else 1  # no channels at all: a single (rest) frame

    def heads_at(frame):
        scene.frame_set(frame)
        m = arm.matrix_world
        flat = []
        for pb in pbones:
            flat.extend(to_file(m @ pb.head))
        return flat

    heads = []
    for i in range(frame_count):
        heads.extend(heads_at(frame_start + i))
    heads_after = heads_at(frame_start + frame_count)
    heads_before = heads_at(frame_start - 1)

    J = len(names)
    _write_npz(out, {
        "names": _unicode(names),
        "heads": _f8(heads, (frame_count, J, 3)),
        "frame_count": _i8([frame_count], ()),
        "declared_frame_count": _i8([_declared_frames(src)], ()),
        "parents": _i8(parents, (J,)),
        "rest_heads": _f8(rest_heads, (J, 3)),
        "heads_before": _f8(heads_before, (J, 3)),
        "heads_after": _f8(heads_after, (J, 3)),
        "blender_frame_start": _i8([frame_start], ()),
        "scene_frame_start": _i8([scene.frame_start], ()),
        "scene_frame_end": _i8([scene.frame_end], ()),
        "axis_matrix": _f8([x for row in G for x in row], (3, 3)),
        "blender_version": _i8(list(bpy.app.version), (3,)),
    })
    print("blender_dump: %d frames x %d bones -> %s" % (frame_count, J, out))


if __name__ == "__main__":
    try:
        main()
    except SystemExit:
        raise
    except BaseException:
        traceback.print_exc()
        sys.stdout.flush()
        sys.stderr.flush()
        # Blender ignores uncaught exceptions in --python scripts (exit code 0): fail loudly.
        sys.exit(1)

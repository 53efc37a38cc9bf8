"""Install the mocap_retarget add-on in a headless Blender and run its operator on test cases.

    blender -b --factory-startup --python tests/blender/addon_driver.py -- ADDON.zip CASES.json OUT.json

CASES.json is a list of cases, each a dict:

    name        the case's name (a key of OUT.json)
    operator    keyword arguments of bpy.ops.import_anim.mocap_retarget
    rig         optional BVH file imported first (Blender's importer) and made the active object
    deselect    optional: no active object
    env         optional environment variables set for the case (then restored)
    frames      BVH frames whose bone heads are dumped
    export_rig  optional: write the rig armature as the add-on exports it for --target, to this path

OUT.json holds ``registered`` (the operator and its File > Import entry exist after enabling),
``unregistered`` (both gone after disabling, at the end), the add-on's ``bl_info`` and, per
case: ``result`` (the operator's return set, or None when it raised), ``error`` (the message of
the RuntimeError that bpy.ops raises for an ERROR report), ``armatures`` (the armatures the case
added: bone names and parents, heads (len(frames), J, 3) in the BVH file's axes (Blender's Z-up
mapped back with the importer's axis conversion), the scene's frame range).

A case ``job`` runs the add-on's Job class directly (the modal path's polling, without the event
loop): it records every (stage, fraction) it reads while the command runs.
"""

import builtins
import json
import os
import sys
import time
import traceback

import bpy
from bpy_extras.io_utils import axis_conversion

MODULE = "mocap_retarget_blender"
_ORIG_OPEN = builtins.open


def _open_without_u(file, mode="r", *args, **kwargs):
    if isinstance(mode, str) and "U" in mode:
        mode = mode.replace("U", "") or "r"
    return _ORIG_OPEN(file, mode, *args, **kwargs)


def menu_has_entry():
    draw = getattr(bpy.types.TOPBAR_MT_file_import.draw, "_draw_funcs", [])
    return any(getattr(f, "__module__", "") == MODULE for f in draw)


def clear_scene():
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob, do_unlink=True)
    for arm in list(bpy.data.armatures):
        bpy.data.armatures.remove(arm)
    for act in list(bpy.data.actions):
        bpy.data.actions.remove(act)
    scene = bpy.context.scene
    scene.frame_start = scene.frame_end = 1


def import_rig(path):
    builtins.open = _open_without_u
    try:
        bpy.ops.import_anim.bvh(filepath=path, global_scale=1.0, use_fps_scale=False, rotate_mode="NATIVE")
    finally:
        builtins.open = _ORIG_OPEN
    return bpy.context.view_layer.objects.active


def dump_armature(arm, frames):
    g = axis_conversion(from_forward="-Z", from_up="Y").to_3x3()

    def to_file(v):  # file = G^T @ blender
        return [g[0][k] * v[0] + g[1][k] * v[1] + g[2][k] * v[2] for k in range(3)]

    scene = bpy.context.scene
    pbones = list(arm.pose.bones)
    names = [pb.name for pb in pbones]
    heads = []
    for f in frames:
        scene.frame_set(1 + f)  # BVH frame f is Blender frame 1 + f
        heads.append([to_file(arm.matrix_world @ pb.head) for pb in pbones])
    return {"object": arm.name, "names": names,
            "parents": [names.index(pb.parent.name) if pb.parent else -1 for pb in pbones],
            "heads": heads, "frame_start": scene.frame_start, "frame_end": scene.frame_end,
            "fps": scene.render.fps / scene.render.fps_base}


def run_case(case):
    clear_scene()
    old_env = {k: os.environ.get(k) for k in case.get("env", {})}
    os.environ.update(case.get("env", {}))
    try:
        if case.get("rig"):
            rig = import_rig(case["rig"])
            bpy.context.view_layer.objects.active = rig
        if case.get("deselect"):
            bpy.context.view_layer.objects.active = None
        before = {ob.name for ob in bpy.data.objects}
        out = {"result": None, "error": None}
        try:
            out["result"] = sorted(bpy.ops.import_anim.mocap_retarget(**case["operator"]))
        except RuntimeError as exc:  # an ERROR report of an operator called from Python
            out["error"] = str(exc)
        added = [ob for ob in bpy.data.objects if ob.name not in before and ob.type == "ARMATURE"]
        out["armatures"] = [dump_armature(ob, case.get("frames", [0])) for ob in added]
        if case.get("export_rig") and case.get("rig"):  # the rig file the operator gave the command
            sys.modules[MODULE].export_rig(bpy.context, rig, case["export_rig"])
        return out
    finally:
        for k, v in old_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_job(case, addon):
    """The modal path's polling, driven here by a loop instead of timer events."""
    job = addon.Job(addon.find_command(), case["source"], case.get("scales", ""))
    seen = []
    try:
        job.start()
        t0 = time.monotonic()
        while job.poll() is None and time.monotonic() - t0 < 120:
            seen.append(job.stage())
            time.sleep(0.01)
        seen.append(job.stage())
        return {"returncode": job.poll(), "stages": seen, "output_existed": os.path.isfile(job.output),
                "dir": job.dir}
    finally:
        job.cleanup()


def main():
    argv = sys.argv[sys.argv.index("--") + 1:]
    zip_path, cases_path, out_path = argv
    with open(cases_path, encoding="utf-8") as fh:
        cases = json.load(fh)
    bpy.ops.preferences.addon_install(filepath=zip_path, overwrite=True)
    bpy.ops.preferences.addon_enable(module=MODULE)
    addon = sys.modules[MODULE]
    result = {"registered": hasattr(bpy.types, "IMPORT_ANIM_OT_mocap_retarget") and menu_has_entry(),
              "bl_info": {k: list(v) if isinstance(v, tuple) else v for k, v in addon.bl_info.items()},
              "addon_file": addon.__file__, "cases": {}}
    for case in cases:
        if case["name"] == "job":
            result["cases"]["job"] = run_job(case, addon)
        else:
            result["cases"][case["name"]] = run_case(case)
    bpy.ops.preferences.addon_disable(module=MODULE)
    result["unregistered"] = not hasattr(bpy.types, "IMPORT_ANIM_OT_mocap_retarget") and not menu_has_entry()
    tmp = out_path + ".part"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(result, fh)
    os.replace(tmp, out_path)


if __name__ == "__main__":
    try:
        main()
    except BaseException:
        traceback.print_exc()
        sys.stdout.flush()
        sys.stderr.flush()
        sys.exit(1)  # Blender ignores uncaught exceptions in --python scripts

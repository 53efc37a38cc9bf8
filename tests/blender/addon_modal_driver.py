"""Run the add-on's operator the way the File > Import menu does (modal, in the background) in a
Blender with a window (under a virtual display: ``xvfb-run blender --factory-startup ...``).

    xvfb-run -a blender --factory-startup --python tests/blender/addon_modal_driver.py -- \
        ADDON.zip SRC.bvh SCALES OUT.json FRAME [FRAME ...]

The operator is called with ``background=True`` (what ``invoke`` sets before the file browser)
from a timer once the window is up; the stages its status bar shows are recorded (by wrapping
its ``_show``), and when the retargeted armature appears its bone heads on the FRAMEs are dumped
(as addon_driver.py does) to OUT.json with ``result`` (the operator's first return: RUNNING_MODAL)
and the number of modal events by type. Blender quits afterwards, or after 180 s.
"""

import json
import os
import sys
import time
import traceback

import bpy

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from addon_driver import MODULE, clear_scene, dump_armature  # noqa: E402

TIMEOUT = 180.0


def main():
    argv = sys.argv[sys.argv.index("--") + 1:]
    zip_path, source, scales, out_path = argv[:4]
    frames = [int(f) for f in argv[4:]]
    bpy.ops.preferences.addon_install(filepath=zip_path, overwrite=True)
    bpy.ops.preferences.addon_enable(module=MODULE)
    clear_scene()
    cls = sys.modules[MODULE].IMPORT_ANIM_OT_mocap_retarget
    state = {"result": None, "stages": [], "events": {}, "armatures": [], "error": None}
    show, modal = cls._show, cls.modal

    def recording_show(self, context):
        state["stages"].append(list(self._job.stage()))
        return show(self, context)

    def counting_modal(self, context, event):
        state["events"][event.type] = state["events"].get(event.type, 0) + 1
        return modal(self, context, event)

    cls._show, cls.modal = recording_show, counting_modal
    t0 = time.monotonic()

    def start():
        try:
            window = bpy.context.window_manager.windows[0]
            with bpy.context.temp_override(window=window, area=window.screen.areas[0]):
                state["result"] = sorted(bpy.ops.import_anim.mocap_retarget(
                    "EXEC_DEFAULT", filepath=source, scales=scales, background=True))
        except Exception:  # noqa: BLE001
            state["error"] = traceback.format_exc()
        return None

    def finish():
        arms = [ob for ob in bpy.data.objects if ob.type == "ARMATURE"]
        if not (arms or state["error"]) and time.monotonic() - t0 < TIMEOUT:
            return 0.05
        state["armatures"] = [dump_armature(ob, frames) for ob in arms]
        with open(out_path + ".part", "w", encoding="utf-8") as fh:
            json.dump(state, fh)
        os.replace(out_path + ".part", out_path)
        bpy.ops.wm.quit_blender()
        return None

    bpy.app.timers.register(start, first_interval=0.5)
    bpy.app.timers.register(finish, first_interval=1.0)


try:
    main()
except BaseException:
    traceback.print_exc()
    sys.exit(1)

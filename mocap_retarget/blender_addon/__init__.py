"""Blender add-on: File > Import > "BVH, retargeted (mocap_retarget)".

Picks a source BVH, retargets it with the installed ``mocap-retarget`` command (run in a
subprocess: Blender's own Python has no numba) onto new proportions (``scales``), a rig BVH
(``target``) or the selected armature, then imports the result with Blender's BVH importer. The
clip can be prepared in the same pass: a frame range (``frames``), another frame rate (``fps``),
mirrored (``mirror``), its travel taken out or carried by a root joint (``travel``); with no
scales and no target, those steps alone run.

Install the zip that ``scripts/build_blender_addon.py`` (or ``mocap-retarget blender-addon``)
builds: Edit > Preferences > Add-ons > Install. The command is found from the add-on's
preference, else the ``MOCAP_RETARGET_EXE`` environment variable, else ``mocap-retarget`` on
PATH.

From a script (or ``blender -b``), the operator runs the command and waits for it::

    bpy.ops.import_anim.mocap_retarget(filepath="walk.bvh", scales="legs=1.3 arms=0.9")
    bpy.ops.import_anim.mocap_retarget(filepath="walk.bvh", fps=30, mirror=True, travel="IN_PLACE")

From the menu (``invoke``) it runs in the background (a modal operator polling the command on a
timer), with the command's stage in the status bar and the progress cursor; Esc cancels. An
error of the command (a bad file, a bad factor, a target it refuses) is reported as the
command's one-line message; the operator then returns CANCELLED and imports nothing.

This module is Blender's only: nothing in the mocap_retarget package imports it.
"""

bl_info = {
    "name": "mocap_retarget: retargeted BVH import",
    "author": "mocap_retarget",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "File > Import > BVH, retargeted (mocap_retarget)",
    "description": "Retarget a BVH clip onto other proportions or another rig with the mocap-retarget "
                   "command, then import it",
    "category": "Import-Export",
}

import builtins
import contextlib
import os
import shutil
import subprocess
import tempfile
import time

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, StringProperty
from bpy_extras.io_utils import ImportHelper, axis_conversion
from mathutils import Vector

#: body-part groups of ``mocap-retarget --scale``; any other NAME=FACTOR scales the bone ending at NAME
GROUPS = ("spine", "legs", "arms", "head", "hips", "shoulders", "all")
#: the axes of Blender's BVH importer (its defaults), used for the import and the rig export
AXIS_FORWARD, AXIS_UP = "-Z", "Y"
ENV_EXE = "MOCAP_RETARGET_EXE"


class Refused(Exception):
    """Something the operator cannot do, in one line for a report."""


# ------------------------------------------------------------------------------ the command
def find_command(preference=""):
    """The ``mocap-retarget`` executable: the add-on preference, else $MOCAP_RETARGET_EXE, else PATH.

    Raises Refused when a given path is not an executable file, or nothing is found.
    """
    for value, where in ((preference, "the add-on preference"), (os.environ.get(ENV_EXE, ""), ENV_EXE)):
        value = bpy.path.abspath(value).strip() if value else ""
        if value:
            if os.path.isfile(value) and os.access(value, os.X_OK):
                return value
            raise Refused("mocap-retarget command %r (from %s) is not an executable file" % (value, where))
    found = shutil.which("mocap-retarget")
    if found is None:
        raise Refused("mocap-retarget command not found: install mocap_retarget (pip install mocap_retarget), "
                      "then set its path in the add-on's preferences or in %s" % ENV_EXE)
    return found


def scale_arguments(text):
    """``legs=1.3 arms=0.9 LeftHand=1.1`` -> ``--scale legs=1.3 --scale arms=0.9 --scale-bone LeftHand=1.1``.

    Words are split on spaces and commas; a word that names no group is a joint (its bone is
    scaled); a word without ``=`` is passed on as is, for the command to refuse in one line.
    """
    args = []
    for word in text.replace(",", " ").split():
        name = word.split("=", 1)[0]
        args += ["--scale-bone" if "=" in word and name.lower() not in GROUPS else "--scale", word]
    return args


#: the ``travel`` choices and the command's option for each
TRAVEL = {"KEEP": [], "IN_PLACE": ["--in-place"], "ROOT_MOTION": ["--root-motion"]}


def step_arguments(frames="", fps=0.0, mirror=False, travel="KEEP"):
    """The command's options preparing the clip: ``--frames A:B`` (as typed, for the command to
    check), ``--fps N`` (0: the clip's own rate), ``--mirror``, ``--in-place`` / ``--root-motion``."""
    args = []
    if frames.strip():
        args.append("--frames=" + frames.strip())  # '=': a range such as -60: is no option
    if fps:
        args += ["--fps", "%g" % fps]
    if mirror:
        args.append("--mirror")
    return args + TRAVEL.get(travel, [])


class Job:
    """One run of ``mocap-retarget retarget`` in a subprocess, with its temporary folder.

    ``poll()`` says whether it has ended (without waiting), ``stage()`` reads how far it is from
    the command's ``--progress-file``, ``error()`` gives its one-line message.
    """

    def __init__(self, command, source, scales="", mode="rotations", target=None, steps=()):
        self.dir = tempfile.mkdtemp(prefix="mocap_retarget_blender_")
        stem = os.path.splitext(os.path.basename(source))[0]
        self.output = os.path.join(self.dir, stem + "_retargeted.bvh")
        self.progress_path = os.path.join(self.dir, "progress.txt")
        self.stderr_path = os.path.join(self.dir, "stderr.txt")
        self.args = [command, "retarget", source, "-o", self.output, "--mode", mode, "--quiet",
                     "--progress-file", self.progress_path] + scale_arguments(scales) + list(steps)
        if target:
            self.args += ["--target", target]
        self.proc = None
        self.started = None
        self.aliases = {}  # temporary paths -> what a user knows them as, in messages

    def start(self):
        # the command runs its own Python: do not hand it Blender's module paths
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP")}
        with open(self.stderr_path, "wb") as err:
            try:
                self.proc = subprocess.Popen(self.args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                             stderr=err, env=env, cwd=self.dir)
            except OSError as exc:
                raise Refused("cannot run %s: %s" % (self.args[0], exc.strerror or exc)) from None
        self.started = time.monotonic()
        return self

    def poll(self):
        """The exit code, or None while the command runs."""
        return self.proc.poll()

    def wait(self):
        return self.proc.wait()

    def stage(self):
        """(stage name, fraction done) from the progress file (``start``, 0 before its first line)."""
        try:
            with open(self.progress_path, encoding="utf-8") as fh:
                lines = [ln.split() for ln in fh.read().splitlines() if ln.strip()]
        except OSError:
            lines = []
        if not lines or len(lines[-1]) != 2:
            return "start", 0.0
        try:
            return lines[-1][0], float(lines[-1][1])
        except ValueError:
            return lines[-1][0], 0.0

    def error(self):
        """The command's error: the last line it wrote on stderr."""
        try:
            with open(self.stderr_path, encoding="utf-8", errors="replace") as fh:
                lines = [ln.strip() for ln in fh.read().splitlines() if ln.strip()]
        except OSError:
            lines = []
        code = self.proc.returncode if self.proc is not None else None
        if not lines:
            return "mocap-retarget failed (exit code %s) without a message" % code
        message = lines[-1]
        for prefix in ("mocap-retarget: error: ", "mocap-retarget retarget: error: ", "mocap-retarget: "):
            if message.startswith(prefix):
                message = message[len(prefix):]
                break
        for path, name in self.aliases.items():
            message = message.replace(path, name)
        return "mocap-retarget: " + message

    def cancel(self):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()

    def cleanup(self):
        self.cancel()
        shutil.rmtree(self.dir, ignore_errors=True)


# ------------------------------------------------------------------------------ Blender's BVH importer and exporter
@contextlib.contextmanager
def _open_without_u():
    """Blender 3.4's importer opens files with mode 'rU', which Python 3.11 rejects; text mode
    has universal newlines anyway, so the 'U' is dropped while it runs."""
    original = builtins.open

    def opener(file, mode="r", *args, **kwargs):
        if isinstance(mode, str) and "U" in mode:
            mode = mode.replace("U", "") or "r"
        return original(file, mode, *args, **kwargs)

    builtins.open = opener
    try:
        yield
    finally:
        builtins.open = original


@contextlib.contextmanager
def _operator_errors(what):
    """An operator's failure (bpy.ops raises RuntimeError) as one line for a report."""
    try:
        yield
    except RuntimeError as exc:
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        raise Refused("%s failed: %s" % (what, lines[-1] if lines else type(exc).__name__)) from None


def import_bvh(path):
    """Import a BVH with Blender's importer (file units, one BVH frame per Blender frame from
    frame 1, the scene's rate and length set from the file); returns the new armature."""
    with _open_without_u(), _operator_errors("Blender's BVH importer"):
        result = bpy.ops.import_anim.bvh(
            filepath=path, target="ARMATURE", global_scale=1.0, frame_start=1, use_fps_scale=False,
            update_scene_fps=True, update_scene_duration=True, use_cyclic=False, rotate_mode="NATIVE",
            axis_forward=AXIS_FORWARD, axis_up=AXIS_UP)
    if "FINISHED" not in result:
        raise Refused("Blender's BVH importer could not read %s" % path)
    return bpy.context.view_layer.objects.active


def export_rig(context, armature, path):
    """The armature's rest skeleton as a rig BVH for ``--target``, in the importer's axes.

    Blender's BVH exporter writes the armature in Blender's axes (Z up), with position channels
    on every unconnected bone and the current pose as its motion; the command would read those
    positions as the bone offsets. So its file is rewritten: the OFFSETs (rest pose) turned back
    into the axes the importer reads (the inverse of ``axis_forward``/``axis_up``), position
    channels on the root only, and one frame of the rest pose.
    """
    raw = path + ".export.bvh"
    frame = context.scene.frame_current
    with context.temp_override(active_object=armature, object=armature, selected_objects=[armature]), \
            _operator_errors("Blender's BVH exporter"):
        result = bpy.ops.export_anim.bvh(filepath=raw, frame_start=frame, frame_end=frame, global_scale=1.0,
                                         rotate_mode="NATIVE", root_transform_only=False)
    if "FINISHED" not in result:
        raise Refused("Blender's BVH exporter could not write the armature %r" % armature.name)
    to_file = axis_conversion(from_forward=AXIS_FORWARD, from_up=AXIS_UP).to_3x3().transposed()
    out, joints, root = [], 0, None
    with open(raw, encoding="utf-8") as fh:
        lines = fh.read().splitlines()
    os.unlink(raw)
    for line in lines:
        word = line.strip().split(" ", 1)[0]
        indent = line[:len(line) - len(line.lstrip())]
        if word == "MOTION":
            break
        if word == "OFFSET":
            v = to_file @ Vector([float(x) for x in line.split()[1:4]])
            line = "%sOFFSET %.6f %.6f %.6f" % (indent, v[0], v[1], v[2])
            root = root or (v[0], v[1], v[2])
        elif word == "CHANNELS":
            joints += 1
            line = indent + ("CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
                             if joints == 1 else "CHANNELS 3 Zrotation Xrotation Yrotation")
        out.append(line)
    if not joints:
        raise Refused("the armature %r has no bones" % armature.name)
    values = ["%.6f" % x for x in root] + ["0"] * (3 + 3 * (joints - 1))
    out += ["MOTION", "Frames: 1", "Frame Time: %.6f" % (1.0 / max(context.scene.render.fps, 1)), " ".join(values)]
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write("\n".join(out) + "\n")
    return path


# ------------------------------------------------------------------------------ the operator
class MocapRetargetPreferences(bpy.types.AddonPreferences):
    bl_idname = __name__

    executable: StringProperty(
        name="mocap-retarget command", subtype="FILE_PATH", default="",
        description="Path of the mocap-retarget executable (empty: $%s, else PATH)" % ENV_EXE)

    def draw(self, context):
        self.layout.prop(self, "executable")


def _preference():
    addon = bpy.context.preferences.addons.get(__name__)
    return addon.preferences.executable if addon is not None else ""


class IMPORT_ANIM_OT_mocap_retarget(bpy.types.Operator, ImportHelper):
    """Retarget a BVH clip with mocap-retarget, then import the result"""

    bl_idname = "import_anim.mocap_retarget"
    bl_label = "Import Retargeted BVH"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".bvh"
    filter_glob: StringProperty(default="*.bvh", options={"HIDDEN"})
    scales: StringProperty(
        name="Scales", default="",
        description="Body-part factors such as 'legs=1.3 arms=0.9' (groups: spine, legs, arms, head, hips, "
                    "shoulders, all); a joint's name scales the bone ending at it")
    target: StringProperty(
        name="Target rig", subtype="FILE_PATH", default="",
        description="A BVH file whose skeleton the clip is retargeted onto (empty: the source's skeleton)")
    use_selected_armature: BoolProperty(
        name="Selected armature as target", default=False,
        description="Export the active armature's rest skeleton as the target rig")
    mode: EnumProperty(
        name="Mode", default="rotations",
        items=(("rotations", "Rotations", "Rotations fitted on the target skeleton (bone lengths exact)"),
               ("positions", "Positions", "The solved joint positions, as position channels")))
    frames: StringProperty(
        name="Frames", default="",
        description="Keep the source's frames A to B-1, as a Python slice (100:400, 100:, -60:); empty: all")
    fps: FloatProperty(
        name="Frame rate", default=0.0, min=0.0, soft_max=240.0,
        description="Resample to this many frames per second (0: the clip's own)")
    mirror: BoolProperty(
        name="Mirror", default=False, description="Swap left and right: the clip reflected across the body's side plane")
    travel: EnumProperty(
        name="Travel", default="KEEP",
        items=(("KEEP", "Keep", "The travel as the clip has it"),
               ("IN_PLACE", "In place", "The horizontal travel taken out: the pelvis stays over its first position"),
               ("ROOT_MOTION", "Root motion", "The travel and the facing carried by a root joint on the floor")))
    background: BoolProperty(
        name="In the background", default=False, options={"HIDDEN", "SKIP_SAVE"},
        description="Run the command in the background with its progress in the status bar (what the "
                    "File > Import menu does); off: wait for it (scripts, background Blender)")

    _job = None
    _timer = None

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "scales")
        layout.prop(self, "use_selected_armature")
        row = layout.row()
        row.enabled = not self.use_selected_armature
        row.prop(self, "target")
        layout.prop(self, "mode")
        box = layout.box()
        box.label(text="Preparing the clip")
        box.prop(self, "frames")
        box.prop(self, "fps")
        box.prop(self, "mirror")
        box.prop(self, "travel")

    # -- the two ways to run: waiting (scripts, background Blender) or modal (the menu)
    def invoke(self, context, event):
        self.background = True  # from the menu: the file browser, then execute() goes modal
        return ImportHelper.invoke(self, context, event)

    def execute(self, context):
        try:
            job = self._start(context)
        except Refused as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        if not self.background or bpy.app.background or context.window is None:
            job.wait()
            return self._finish(context, job)
        self._job = job
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0, 100)
        self._show(context)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            self._end_modal(context)
            self._job.cleanup()
            self.report({"WARNING"}, "mocap-retarget cancelled")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        if self._job.poll() is None:
            self._show(context)
            return {"RUNNING_MODAL"}
        self._end_modal(context)
        return self._finish(context, self._job)

    def _show(self, context):
        name, fraction = self._job.stage()
        context.window_manager.progress_update(int(100 * fraction))
        context.workspace.status_text_set(
            "mocap-retarget: %s %s (%d%%, %.0f s)  Esc: cancel" % (
                name, os.path.basename(self.filepath), 100 * fraction, time.monotonic() - self._job.started))

    def _end_modal(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)

    # -- what both ways share
    def _start(self, context):
        """Check the inputs, export the target rig if asked, and start the command."""
        source = bpy.path.abspath(self.filepath)
        if not os.path.isfile(source):
            raise Refused("%s: no such BVH file" % (source or "(no file chosen)"))
        command = find_command(_preference())
        target = None
        if self.use_selected_armature:
            armature = context.active_object
            if armature is None or armature.type != "ARMATURE":
                raise Refused("'Selected armature as target': the active object is not an armature")
        elif self.target:
            target = bpy.path.abspath(self.target)
            if not os.path.isfile(target):
                raise Refused("%s: no such target rig BVH file" % target)
        job = Job(command, source, self.scales, self.mode, target,
                  step_arguments(self.frames, self.fps, self.mirror, self.travel))
        try:
            if self.use_selected_armature:
                rig = export_rig(context, armature, os.path.join(job.dir, "target_rig.bvh"))
                job.args += ["--target", rig]
                job.aliases[rig] = "the selected armature %r" % armature.name
            return job.start()
        except BaseException:
            job.cleanup()
            raise

    def _finish(self, context, job):
        """Import the command's output (or report its error) and remove the temporary folder."""
        try:
            if job.poll() != 0:
                self.report({"ERROR"}, job.error())
                return {"CANCELLED"}
            try:
                armature = import_bvh(job.output)
            except Refused as exc:
                self.report({"ERROR"}, str(exc))
                return {"CANCELLED"}
            self.report({"INFO"}, "mocap-retarget: imported %s as %r" % (os.path.basename(job.output), armature.name))
            return {"FINISHED"}
        finally:
            job.cleanup()


def menu_func_import(self, context):
    self.layout.operator(IMPORT_ANIM_OT_mocap_retarget.bl_idname, text="BVH, retargeted (mocap_retarget)")


CLASSES = (MocapRetargetPreferences, IMPORT_ANIM_OT_mocap_retarget)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.TOPBAR_MT_file_import.append(menu_func_import)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(menu_func_import)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)


if __name__ == "__main__":  # run from Blender's text editor
    register()

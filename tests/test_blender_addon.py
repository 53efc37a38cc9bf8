"""The Blender add-on, in a headless Blender 3.4: installed from the zip the project builds, its
operator run on real files (synchronously: ``blender -b`` has no event loop for the modal path),
the armatures it leaves compared with the project's FK of the same command's output, and errors
shown as one-line Blender reports.

One Blender process runs every case (tests/blender/addon_driver.py); its add-on and
configuration live in a temporary folder (BLENDER_USER_SCRIPTS / BLENDER_USER_CONFIG), and the
add-on runs the ``mocap-retarget`` of this interpreter (MOCAP_RETARGET_EXE).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from blender_support import blender, find_blender, requires_blender
from conftest import DATA, ROOT

from mocap_retarget.bvh import read_bvh
from mocap_retarget.cli.addon_zip import ADDON_MODULE, build_addon_zip

pytestmark = [blender, requires_blender]

DRIVER = ROOT / "tests" / "blender" / "addon_driver.py"
WALK = ROOT / "data" / "table1_walk.bvh"
TALL = ROOT / "data" / "table1_tall_target.bvh"  # the walk's joints, other proportions
OTHER = ROOT / "tests" / "fixtures" / "colon_names.bvh"  # other joint names (mixamorig:...)
CMU = DATA / "cmu_02_01_walk.bvh"  # a real file (tests/data/)
EXE = Path(sys.executable).parent / "mocap-retarget"
REL_TOL = 1e-4  # of the skeleton's height


def cli(*args):
    r = subprocess.run([sys.executable, "-m", "mocap_retarget", *map(str, args)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    return r


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """Every case's result from one Blender run, and the command's own outputs to compare with."""
    if not EXE.is_file():
        pytest.skip(f"no mocap-retarget command beside {sys.executable}")
    tmp = tmp_path_factory.mktemp("addon")
    addon = build_addon_zip(tmp / "mocap_retarget_blender.zip")
    broken = tmp / "broken.bvh"
    broken.write_text(WALK.read_text()[:2500])
    refs = {"walk": (tmp / "walk_ref.bvh", [WALK, "--scale", "legs=1.3", "--scale", "arms=0.9",
                                              "--scale-bone", "LeftElbow=1.5"]),
            "tall": (tmp / "tall_ref.bvh", [WALK, "--target", TALL]),
            "cmu": (tmp / "cmu_ref.bvh", [CMU, "--scale", "spine=1.2", "--mode", "positions"]),
            "prepared": (tmp / "prepared_ref.bvh", [CMU, "--scale", "legs=1.2", "--frames", "20:200", "--fps", "30",
                                                    "--mirror", "--in-place"]),
            "root motion": (tmp / "root_ref.bvh", [WALK, "--frames=-120:", "--root-motion"])}
    cases = [
        {"name": "scales", "operator": {"filepath": str(WALK), "scales": "legs=1.3, arms=0.9 LeftElbow=1.5"},
         "frames": [0, 120, 359]},
        {"name": "target file", "operator": {"filepath": str(WALK), "target": str(TALL)}, "frames": [0, 200]},
        {"name": "selected armature", "rig": str(TALL),
         "operator": {"filepath": str(WALK), "use_selected_armature": True}, "frames": [0, 200]},
        {"name": "other joints", "rig": str(OTHER), "export_rig": str(tmp / "other_exported.bvh"),
         "operator": {"filepath": str(WALK), "use_selected_armature": True}, "frames": [0, 200]},
        {"name": "bad factor", "operator": {"filepath": str(WALK), "scales": "legs=-1"}},
        {"name": "not a factor", "operator": {"filepath": str(WALK), "scales": "legs"}},
        {"name": "broken file", "operator": {"filepath": str(broken)}},
        {"name": "missing file", "operator": {"filepath": str(tmp / "nothere.bvh")}},
        {"name": "no armature", "deselect": True, "operator": {"filepath": str(WALK), "use_selected_armature": True}},
        {"name": "bad command", "env": {"MOCAP_RETARGET_EXE": str(tmp / "no-such-command")},
         "operator": {"filepath": str(WALK)}},
        {"name": "job", "source": str(WALK), "scales": "legs=1.3"},
        {"name": "real cmu positions", "operator": {"filepath": str(CMU), "scales": "spine=1.2", "mode": "positions"},
         "frames": [0, 171, 342]},
        {"name": "prepared", "operator": {"filepath": str(CMU), "scales": "legs=1.2", "frames": "20:200", "fps": 30.0,
                                          "mirror": True, "travel": "IN_PLACE"}, "frames": [0, 22, 44]},
        {"name": "root motion", "operator": {"filepath": str(WALK), "frames": "-120:", "travel": "ROOT_MOTION"},
         "frames": [0, 60, 119]},
        {"name": "bad frames", "operator": {"filepath": str(WALK), "frames": "0:99999"}},
    ]
    for out, args in refs.values():
        cli("retarget", *args, "-o", out, "--quiet")
    (tmp / "cases.json").write_text(json.dumps(cases))
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP")}
    env.update(BLENDER_USER_SCRIPTS=str(tmp / "user_scripts"), BLENDER_USER_CONFIG=str(tmp / "user_config"),
               MOCAP_RETARGET_EXE=str(EXE))
    out = tmp / "out.json"
    r = subprocess.run([find_blender(), "-b", "--factory-startup", "--python-exit-code", "1", "--python", str(DRIVER),
                        "--", str(addon), str(tmp / "cases.json"), str(out)], capture_output=True, text=True,
                       errors="replace", env=env, cwd=tmp, timeout=600)
    assert r.returncode == 0 and out.is_file(), f"{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return json.loads(out.read_text()), {k: v[0] for k, v in refs.items()}, tmp


def heads_match_fk(arm: dict, ref: Path, frames: list[int]) -> None:
    """The armature's bone heads equal the project's FK of ``ref`` on ``frames``, to REL_TOL of height."""
    motion = read_bvh(ref)
    pos = motion.positions()[frames]
    names = motion.skeleton.names
    assert sorted(arm["names"]) == sorted(names)
    heads = np.asarray(arm["heads"])[:, [arm["names"].index(n) for n in names]]
    height = float(np.ptp(motion.skeleton.rest_positions(), axis=0).max())
    err = np.abs(heads - pos).max()
    assert err <= REL_TOL * height, f"max |blender - FK| = {err:.3g} ({err / height:.2g} of height)"
    assert arm["frame_end"] - arm["frame_start"] + 1 == motion.n_frames + 1  # Blender's extra frame


def case(run, name):
    results = run[0]["cases"]
    assert name in results, sorted(results)
    return results[name]


# ------------------------------------------------------------------------------ install
def test_zip_installs_and_registers(run):
    result, _, tmp = run
    assert result["registered"], "operator or File > Import entry missing after enabling the add-on"
    assert result["unregistered"], "operator or menu entry left after disabling the add-on"
    assert result["bl_info"]["blender"] == [3, 4, 0]
    assert Path(result["addon_file"]).is_relative_to(tmp / "user_scripts")  # installed from the zip
    with zipfile.ZipFile(tmp / "mocap_retarget_blender.zip") as zf:
        assert zf.namelist() == [f"{ADDON_MODULE}/__init__.py"]


def test_cli_writes_the_same_zip(tmp_path, run):
    cli("blender-addon", "-o", tmp_path / "a.zip")
    assert (tmp_path / "a.zip").read_bytes() == (run[2] / "mocap_retarget_blender.zip").read_bytes()


# ------------------------------------------------------------------------------ the operator
def test_scales_give_the_commands_result(run):
    c = case(run, "scales")
    assert c["result"] == ["FINISHED"] and c["error"] is None
    (arm,) = c["armatures"]
    assert arm["object"] == "table1_walk_retargeted" and arm["fps"] == pytest.approx(60.0)
    heads_match_fk(arm, run[1]["walk"], [0, 120, 359])
    # and the factors reached the command: bone lengths on frame 0, imported vs source
    src = read_bvh(WALK)
    names, pos = src.skeleton.names, src.positions()[0]
    heads = np.asarray(arm["heads"][0])

    def ratio(a, b):
        i, j = arm["names"].index(a), arm["names"].index(b)
        return np.linalg.norm(heads[i] - heads[j]) / np.linalg.norm(pos[names.index(a)] - pos[names.index(b)])

    assert ratio("LeftKnee", "LeftHip") == pytest.approx(1.3, rel=1e-4)
    assert ratio("RightElbow", "RightShoulder") == pytest.approx(0.9, rel=1e-4)
    assert ratio("LeftElbow", "LeftShoulder") == pytest.approx(0.9 * 1.5, rel=1e-4)
    assert ratio("Chest2", "Chest") == pytest.approx(1.0, rel=1e-4)


def test_real_file_in_positions_mode(run):
    c = case(run, "real cmu positions")
    assert c["result"] == ["FINISHED"], c["error"]
    heads_match_fk(c["armatures"][0], run[1]["cmu"], [0, 171, 342])


def test_target_rig_file(run):
    c = case(run, "target file")
    assert c["result"] == ["FINISHED"], c["error"]
    heads_match_fk(c["armatures"][0], run[1]["tall"], [0, 200])


def test_selected_armature_as_target(run):
    """The active armature (the tall rig imported into Blender) exported as the target: the same
    result as the command with that rig's file as --target."""
    c = case(run, "selected armature")
    assert c["result"] == ["FINISHED"], c["error"]
    (arm,) = c["armatures"]  # the rig was there before: only the result is new
    heads_match_fk(arm, run[1]["tall"], [0, 200])


def test_preparing_the_clip(run):
    """The import panel's range, frame rate, mirror and in place reach the command: the armature is
    the command's own output with those options (30 frames/s, 45 frames), the scene at 30 fps."""
    c = case(run, "prepared")
    assert c["result"] == ["FINISHED"], c["error"]
    (arm,) = c["armatures"]
    assert arm["fps"] == pytest.approx(30.0)
    heads_match_fk(arm, run[1]["prepared"], [0, 22, 44])
    assert read_bvh(run[1]["prepared"]).n_frames == 45


def test_root_motion_imports_its_root_bone(run):
    """Travel "Root motion" alone (no scales, no target): the armature has the added Root bone, the
    hips under it, and its heads are the command's output's."""
    c = case(run, "root motion")
    assert c["result"] == ["FINISHED"], c["error"]
    (arm,) = c["armatures"]
    assert arm["parents"][arm["names"].index("Hips")] == arm["names"].index("Root")
    heads_match_fk(arm, run[1]["root motion"], [0, 60, 119])


@pytest.mark.parametrize("name, fragment", [
    ("bad frames", "--frames 0:99999: 99999 is past the end: the clip has 360 frames"),
    ("bad factor", "--scale legs=-1: the factor must be a positive number"),
    ("not a factor", "--scale legs: expected GROUP=FACTOR"),
    ("broken file", "broken.bvh"),
    ("missing file", "nothere.bvh: no such BVH file"),
    ("no armature", "the active object is not an armature"),
    ("bad command", "no-such-command"),
])
def test_errors_are_one_line_reports(run, name, fragment):
    c = case(run, name)
    assert c["result"] is None and c["error"], c
    assert "Traceback" not in c["error"]
    lines = c["error"].strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ") and fragment in lines[0], c["error"]
    assert c["armatures"] == []


def test_job_polling_reads_the_stages(run):
    """The modal path's polling (Job.poll/stage, as the timer calls them): the stages of the
    command's --progress-file in order, the output there before the folder is removed."""
    c = case(run, "job")
    assert c["returncode"] == 0 and c["output_existed"]
    names = [s[0] for s in c["stages"]]
    order = ["start", "read", "solve", "fit", "write", "done"]
    assert names[-1] == "done" and [order.index(n) for n in names] == sorted(order.index(n) for n in names)
    assert not Path(c["dir"]).exists()


# ------------------------------------------------------------------------------ the menu's (modal) path
def test_menu_path_runs_in_the_background(run, tmp_path):
    """With a window (a virtual display), the operator as the menu runs it returns RUNNING_MODAL,
    polls the command on its timer showing the stages, then imports the same result."""
    import shutil

    xvfb = shutil.which("xvfb-run")
    if xvfb is None:
        pytest.skip("xvfb-run is not installed (apt-get install -y xvfb): no display for Blender's window")
    _, refs, tmp = run
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP")}
    env.update(BLENDER_USER_SCRIPTS=str(tmp_path / "user_scripts"), BLENDER_USER_CONFIG=str(tmp_path / "cfg"),
               MOCAP_RETARGET_EXE=str(EXE), TMPDIR=str(tmp_path))
    out = tmp_path / "modal.json"
    r = subprocess.run([xvfb, "-a", "-s", "-screen 0 1280x800x24", find_blender(), "--factory-startup",
                        "--python", str(ROOT / "tests" / "blender" / "addon_modal_driver.py"), "--",
                        str(tmp / "mocap_retarget_blender.zip"), str(WALK),
                        "legs=1.3 arms=0.9 LeftElbow=1.5", str(out), "0", "359"],
                       capture_output=True, text=True, errors="replace", env=env, cwd=tmp_path, timeout=300)
    assert out.is_file(), f"{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    assert "Traceback" not in r.stdout + r.stderr, r.stdout[-3000:] + r.stderr[-3000:]
    state = json.loads(out.read_text())
    assert state["error"] is None and state["result"] == ["RUNNING_MODAL"]
    assert state["events"].get("TIMER", 0) >= 1  # the import came from the timer's poll
    order = ["start", "read", "solve", "fit", "write", "done"]
    shown = [order.index(s[0]) for s in state["stages"]]
    assert shown and shown == sorted(shown)
    (arm,) = state["armatures"]
    heads_match_fk(arm, refs["walk"], [0, 359])


def test_selected_armature_with_other_joints(run):
    """An armature with other joint names (mixamorig:...) as the target: retargeted through the
    joint map found automatically, the same result as the command with its file as --target."""
    c = case(run, "other joints")
    assert c["result"] == ["FINISHED"], c["error"]
    (arm,) = c["armatures"]
    assert all(name.startswith("mixamorig:") for name in arm["names"])
    rig = run[2] / "other_exported.bvh"  # the armature as the add-on exported it
    assert read_bvh(rig).skeleton.names == read_bvh(OTHER).skeleton.names
    ref = run[2] / "other_ref.bvh"
    cli("retarget", WALK, "--target", rig, "-o", ref, "--quiet")
    heads_match_fk(arm, ref, [0, 200])


"""``mocap-retarget preview``: the animation read back with Pillow, the drawn skeletons against an
independent forward kinematics (bvhio), and bad input (one line, exit 1, nothing written)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, bvhio_positions, shared
from PIL import Image

from mocap_retarget.bvh import read_bvh
from mocap_retarget.measures import preview as pv

WALK = ROOT / "data" / "table1_walk.bvh"  # 360 frames at 60 fps, ships with the project


def run(*args, env=None, timeout=180):
    return subprocess.run([sys.executable, "-m", "mocap_retarget", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, env=env)


@pytest.fixture(scope="module")
def walk_out(tmp_path_factory) -> Path:
    """A retarget of the sample walk with longer legs, made by the command line."""
    out = tmp_path_factory.mktemp("preview") / "walk_legs.bvh"
    r = run("retarget", WALK, "-o", out, "--scale", "legs=1.3", "--quiet")
    assert r.returncode == 0, r.stderr
    return out


def gif_frames(path: Path) -> tuple[list[np.ndarray], list[int], tuple[int, int]]:
    """Every frame of a GIF as RGB (H, W, 3), the delays (ms) and the size."""
    frames, delays = [], []
    with Image.open(path) as im:
        size = im.size
        for k in range(im.n_frames):
            im.seek(k)
            delays.append(int(im.info["duration"]))
            frames.append(np.asarray(im.convert("RGB")))
    return frames, delays, size


# ------------------------------------------------------------------------------ the animation
def test_gif_frames_size_and_rate_are_the_ones_asked(tmp_path, walk_out):
    gif = tmp_path / "p.gif"
    r = run("preview", WALK, walk_out, "-o", gif, "--start", 30, "--end", 90, "--fps", 20, "--width", 480,
            "--view", "side")
    assert r.returncode == 0, r.stderr
    frames, delays, size = gif_frames(gif)
    assert len(frames) == 20  # 60 clip frames (1 s) at 20 preview frames per second
    assert size == (480, 240)  # the width asked; three panels are half as high as wide
    assert sum(delays) == 1000 and min(delays) >= 20  # real time, no delay a viewer slows down
    assert all(np.any(a != b) for a, b in zip(frames, frames[1:])), "consecutive frames must differ"
    assert "20 frames (clip frames 30-87)" in r.stderr


def test_gif_default_rate_is_real_time(tmp_path, walk_out):
    """The 60 fps walk, too fast for a GIF, is shown every 2nd frame at 30 fps: 6 s of it."""
    gif = tmp_path / "p.gif"
    r = run("preview", WALK, walk_out, "-o", gif, "--width", 320, "--quiet")
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""
    with Image.open(gif) as im:
        assert im.n_frames == 180
        assert im.size == (320, 160)
        total = 0
        for k in range(im.n_frames):
            im.seek(k)
            total += im.info["duration"]
    assert total == 6000


def test_preview_frames_sampling():
    frames, fps = pv.preview_frames(343, 120.0, max_fps=pv.GIF_MAX_FPS)
    assert fps == 40.0 and np.array_equal(frames, np.arange(0, 343, 3))
    frames, fps = pv.preview_frames(100, 30.0, start=10, end=20, fps=15)
    assert fps == 15.0 and np.array_equal(frames, [10, 12, 14, 16, 18])
    frames, _ = pv.preview_frames(100, 30.0, start=10, end=20)  # the clip's rate: every frame
    assert np.array_equal(frames, np.arange(10, 20))


@pytest.mark.parametrize("view", pv.VIEWS)
def test_source_and_result_panels_are_the_fk_of_the_files(walk_out, view):
    """The joints drawn are the projection of bvhio's world positions (an FK independent of ours)."""
    src, out = read_bvh(WALK), read_bvh(walk_out)
    pf = pv.build_preview(src, out, view=view, width=600, start=20, end=200, fps=10)
    assert [p.title.split(":")[0] for p in pf.panels] == ["source", "rotation copy (baseline)", "result"]
    checked = [0, 7, len(pf.frames) - 1]
    for k, path in ((0, WALK), (2, walk_out)):
        names, oracle = bvhio_positions(path, frames=pf.frames[checked])
        order = [names.index(n) for n in read_bvh(path).skeleton.names]
        expected = pf.cameras[k].project(oracle[:, order], checked)  # (3, J, 2)
        scale = pf.panels[k].size
        for row, i in enumerate(checked):
            pf.update(i)
            x, y = pf.artists[k]["joints"].get_data()
            np.testing.assert_allclose(x, expected[row, :, 0], atol=1e-5 * scale)
            np.testing.assert_allclose(y, expected[row, :, 1], atol=1e-5 * scale)


def test_drawn_pixels_sit_on_the_joints(walk_out):
    """The rendered frame has the skeleton's colour where the source's joints project to."""
    pf = pv.build_preview(read_bvh(WALK), read_bvh(walk_out), view="side", width=900, end=120, fps=10)
    ax = pf.artists[0]["joints"].axes
    for i in (0, 5, 11):
        pixels = pf.frame(i)[..., :3].astype(int)
        x, y = pf.artists[0]["joints"].get_data()
        disp = ax.transData.transform(np.column_stack([x, y]))
        for px, py in disp:
            c, r = int(round(px)), int(round(pf.height - py))
            patch = pixels[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2]
            assert patch.sum(axis=-1).min() < 600, f"nothing drawn at joint pixel {(c, r)} of frame {i}"


def test_top_view_keeps_horizontal_distances(walk_out):
    """Seen from the top (orthographic), screen distances between joints are their horizontal
    distances, whatever the camera's internals."""
    src = read_bvh(WALK)
    pf = pv.build_preview(src, read_bvh(walk_out), view="top", width=300, end=60, fps=6)
    pos = src.positions()[pf.frames]
    horizontal = pos[..., [0, 2]]  # the walk is Y-up
    for i in range(len(pf.frames)):
        pf.update(i)
        xy = np.column_stack(pf.artists[0]["joints"].get_data())
        d_screen = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
        d_world = np.linalg.norm(horizontal[i][:, None] - horizontal[i][None], axis=-1)
        np.testing.assert_allclose(d_screen, d_world, atol=1e-9)


def test_planted_feet_are_marked_on_planted_frames_only(walk_out):
    src = read_bvh(WALK)
    pf = pv.build_preview(src, read_bvh(walk_out), width=300)
    names = src.skeleton.names
    feet = {"RightAnkle", "RightToe", "LeftAnkle", "LeftToe"}
    height = src.positions()[pf.frames, :, 1]  # the walk is Y-up
    floor = np.percentile(height[:, [names.index(n) for n in feet]].min(axis=1), 2)
    leg = 0.9  # the sample walk's leg is about 0.9 units long (rest pose hip to ankle)
    shown = np.zeros((len(pf.frames), 2), dtype=bool)  # right, left foot marked
    for i in range(len(pf.frames)):
        pf.update(i)
        marked = []
        for k in range(3):
            x, _ = pf.artists[k]["planted"].get_data()
            marked.append({names[j] for j in np.flatnonzero(np.isfinite(x))})
        assert marked[0] <= feet and marked[1] == marked[0] and marked[2] == marked[0]
        shown[i] = ["RightToe" in marked[0], "LeftToe" in marked[0]]
        if marked[0]:  # on the floor
            assert height[i, [names.index(n) for n in marked[0]]].min() - floor < 0.15 * leg
    frac = shown.mean(axis=0)
    assert np.all((0.2 < frac) & (frac < 0.9)), frac  # a walk: each foot planted, then swinging


def test_held_contacts_are_drawn_between_the_joints():
    """Bandai's bow holds the hands together: a contact line joins them while held."""
    src = read_bvh(shared("bandai_bow_old_001.bvh"))
    pf = pv.build_preview(src, src, width=300, view="side")
    names = src.skeleton.names
    pairs = [(names[a], names[b]) for a, b in pf.panels[0].contacts]
    assert ("Hand_L", "Hand_R") in pairs
    k = pairs.index(("Hand_L", "Hand_R"))
    held = np.flatnonzero(pf.panels[0].held[:, k])
    assert held.size
    i = int(held[0])
    pf.update(i)
    x, y = pf.artists[0]["contacts"].get_data()
    seg = np.column_stack([x, y]).reshape(-1, 3, 2)[k, :2]
    a, b = names.index("Hand_L"), names.index("Hand_R")
    jx, jy = pf.artists[0]["joints"].get_data()
    np.testing.assert_allclose(seg, [[jx[a], jy[a]], [jx[b], jy[b]]])
    d = np.linalg.norm(src.positions()[pf.frames[i], a] - src.positions()[pf.frames[i], b])
    assert d < 0.1 * pf.panels[0].size  # the hands are close


def test_another_rig_gets_its_rotation_copy_panel(tmp_path):
    """A result on another rig (other joint names): the baseline is the copy through the joint map."""
    other = tmp_path / "renamed.bvh"
    other.write_text(WALK.read_text().replace("LeftToe", "LeftToes").replace("Chest2", "Spine2"))
    gif = tmp_path / "p.gif"
    r = run("preview", WALK, other, "-o", gif, "--width", 400, "--end", 20, "--fps", 10)
    assert r.returncode == 0, r.stderr
    assert "note:" not in r.stderr
    src = read_bvh(WALK)
    fig = pv.build_preview(src, read_bvh(other), end=20, fps=10, width=400)
    assert len(fig.panels) == 3
    # the renamed toe is marked planted where the source's is (matched through the map)
    toe = fig.panels[2].planted[:, read_bvh(other).skeleton.index("LeftToes")]
    assert np.array_equal(toe, fig.panels[0].planted[:, src.skeleton.index("LeftToe")])


def test_no_joint_map_gives_two_panels_and_a_note(tmp_path):
    """A result whose skeleton has no arms: no joint map, so no copy panel, and a note says why."""
    from mocap_retarget.bvh import write_bvh
    from mocap_retarget.core.motion import Motion
    from mocap_retarget.core.skeleton import Skeleton

    src = read_bvh(WALK)
    sk = src.skeleton
    drop = set(sk.subtree(sk.index("LeftCollar"))) | set(sk.subtree(sk.index("RightCollar")))
    keep = [j for j in range(sk.n_joints) if j not in drop]
    new = {j: i for i, j in enumerate(keep)}
    cols = [c for j in keep for c in range(sk.channel_starts[j], sk.channel_starts[j] + len(sk.channels[j]))]
    armless = Skeleton([sk.names[j] for j in keep], [new[sk.parents[j]] if sk.parents[j] >= 0 else -1 for j in keep],
                       sk.offsets[keep], [sk.channels[j] for j in keep],
                       {new[j]: e for j, e in sk.end_sites.items() if j in new})
    out = tmp_path / "armless.bvh"
    write_bvh(Motion(armless, src.values[:, cols], src.frame_time), out)
    gif = tmp_path / "p.gif"
    r = run("preview", WALK, out, "-o", gif, "--width", 400, "--end", 20, "--fps", 10)
    assert r.returncode == 0, r.stderr
    assert "note: rotation copy not shown" in r.stderr
    with Image.open(gif) as im:
        assert im.size == (400, 280) and im.n_frames == 4


def test_mp4_when_ffmpeg_is_there(tmp_path, walk_out):
    exe = shutil.which("ffmpeg")
    if exe is None:
        try:
            import imageio_ffmpeg
        except ImportError:
            pytest.skip("ffmpeg is not on PATH (nor imageio-ffmpeg installed)")
        exe = imageio_ffmpeg.get_ffmpeg_exe()
    bindir = tmp_path / "bin"
    bindir.mkdir()
    (bindir / "ffmpeg").symlink_to(exe)
    env = {**os.environ, "PATH": f"{bindir}{os.pathsep}{os.environ.get('PATH', '')}"}
    mp4 = tmp_path / "p.mp4"
    r = run("preview", WALK, walk_out, "-o", mp4, "--width", 320, "--end", 90, env=env)
    assert r.returncode == 0, r.stderr
    decoded = subprocess.run([exe, "-i", mp4, "-map", "0:v:0", "-f", "null", "-"], capture_output=True,
                             text=True)  # decodes every frame; its log ends with the frame count
    assert decoded.returncode == 0, decoded.stderr[-500:]
    assert re.findall(r"frame=\s*(\d+)", decoded.stderr)[-1] == "90"  # the clip's 90 frames at 60 fps
    assert re.search(r"\b320x160\b", decoded.stderr)


# ------------------------------------------------------------------------------ bad input
def _no_ffmpeg_path() -> str:
    """PATH without any folder holding an ffmpeg."""
    dirs = [d for d in os.environ.get("PATH", "").split(os.pathsep) if d and not (Path(d) / "ffmpeg").exists()]
    return os.pathsep.join(dirs)


@pytest.mark.parametrize("case", ["missing source", "missing result", "bad suffix", "no suffix",
                                  "mp4 without ffmpeg", "broken result", "end past the clip", "fps too high",
                                  "output is an input", "bad up axis"])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, walk_out, case):
    src, out, target = tmp_path / "src.bvh", tmp_path / "out.bvh", tmp_path / "p.gif"
    shutil.copy(WALK, src)
    shutil.copy(walk_out, out)
    args, env = [], None
    if case == "missing source":
        src.unlink()
    elif case == "missing result":
        out.unlink()
    elif case == "bad suffix":
        target = tmp_path / "p.png"
    elif case == "no suffix":
        target = tmp_path / "p"
    elif case == "mp4 without ffmpeg":
        target = tmp_path / "p.mp4"
        env = {**os.environ, "PATH": _no_ffmpeg_path()}
    elif case == "broken result":
        out.write_text(out.read_text()[:3000])
    elif case == "end past the clip":
        args = ["--end", 361]
    elif case == "fps too high":
        args = ["--fps", 60]
    elif case == "output is an input":
        src = src.rename(tmp_path / "src.gif")
        target = src
    elif case == "bad up axis":
        args = ["--up", "w"]
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    r = run("preview", src, out, "-o", target, *args, env=env)
    usage = case == "bad up axis"  # a bad option value: a usage error naming it (exit 2)
    assert r.returncode == (2 if usage else 1), (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    prefix = "mocap-retarget preview: error: --up w: " if usage else "mocap-retarget: error: "
    assert len(lines) == 1 and lines[0].startswith(prefix), r.stderr
    assert "Traceback" not in r.stderr
    if case == "mp4 without ffmpeg":
        assert "use -o preview.gif, or install ffmpeg" in lines[0]
    after = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert after == before  # nothing written, no temporary file left, no input changed


def test_failed_render_leaves_no_file(tmp_path, walk_out, monkeypatch):
    calls = {"n": 0}
    frame = pv.PreviewFigure.frame

    def failing(self, i):
        calls["n"] += 1
        if calls["n"] > 3:
            raise RuntimeError("disk on fire")
        return frame(self, i)

    monkeypatch.setattr(pv.PreviewFigure, "frame", failing)
    with pytest.raises(RuntimeError, match="disk on fire"):
        pv.write_preview(WALK, walk_out, tmp_path / "p.gif", end=60, width=200)
    assert list(tmp_path.iterdir()) == []


def test_library_call_leaves_pyplot_alone(tmp_path, walk_out):
    """The preview draws on its own Agg canvas: no pyplot import (so no backend chosen), the
    rcParams as they were."""
    code = ("import sys, matplotlib; rc = dict(dict.items(matplotlib.rcParams)); "
            "from mocap_retarget.measures.preview import write_preview; "
            f"write_preview({str(WALK)!r}, {str(walk_out)!r}, {str(tmp_path / 'p.gif')!r}, end=10, width=200); "
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'; "
            "assert dict(dict.items(matplotlib.rcParams)) == rc, 'rcParams changed'; print('ok')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_cli_views_are_the_modules():
    from mocap_retarget.cli import commands

    assert commands.PREVIEW_VIEWS == pv.VIEWS


def _drawn_height(pf, k: int, i: int) -> float:
    """Vertical extent of panel k's skeleton on preview frame i, in pixels of the canvas."""
    ax = pf.fig.axes[k]
    pts = pf._screen[k]["points"][i]
    lo, hi = ax.get_ylim()
    bbox = ax.get_position()
    return float(np.ptp(pts[:, 1])) / (hi - lo) * bbox.height * pf.height


@pytest.mark.parametrize("view", ["side", "persp"])
def test_panels_share_one_world_scale(walk_out, view):
    """Legs 30% longer are drawn taller than the source (the panels in one scale, the source's
    units), by the ratio of the real heights; each panel was once fitted to its own height."""
    src, out = read_bvh(WALK), read_bvh(walk_out)
    pf = pv.build_preview(src, out, view=view, width=600, end=60)
    assert [p.unit for p in pf.panels] == [1.0, 1.0, 1.0]
    limits = np.array([(*ax.get_xlim(), *ax.get_ylim()) for ax in pf.fig.axes[:3]])
    np.testing.assert_allclose(limits, limits[[0, 0, 0]], rtol=1e-12, atol=1e-12)  # the same world extent
    i = 0
    real = [float(np.ptp(np.concatenate([p.positions[i], p.ends[i]]) @ np.array([0.0, 1.0, 0.0]))) for p in pf.panels]
    drawn = [_drawn_height(pf, k, i) for k in range(3)]
    assert real[2] > 1.15 * real[0]
    if view == "side":  # orthographic: drawn heights are the real ones, one scale
        assert drawn[2] / drawn[0] == pytest.approx(real[2] / real[0], rel=0.01)
    else:
        assert drawn[2] / drawn[0] > 1.1


def test_a_rig_in_other_units_is_converted_by_a_power_of_ten():
    assert pv.unit_ratio(170.0, 1.7) == 100.0 and pv.unit_ratio(2.2, 1.7) == 1.0 and pv.unit_ratio(0.017, 1.7) == 0.01


def test_the_legend_names_only_what_the_clip_shows(walk_out):
    """The sample walk holds no contact (nothing purple is drawn): the legend says nothing of it;
    Bandai's bow holds its hands together: it does."""
    pf = pv.build_preview(read_bvh(WALK), read_bvh(walk_out), width=400, end=60)
    assert not any(p.contacts.size and p.held.any() for p in pf.panels)
    assert pf.legend() == "red rings: planted source foot"
    texts = [t.get_text() for t in pf.fig.texts]
    assert "purple" not in " ".join(texts) and pf.legend() in texts
    bow = read_bvh(shared("bandai_bow_old_001.bvh"))
    pf = pv.build_preview(bow, bow, width=400, view="side")
    assert "purple: held contact" in pf.legend()

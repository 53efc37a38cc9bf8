"""Animated preview of a retarget: the source, rotation copy and the result side by side.

``mocap-retarget preview SRC.bvh OUT.bvh -o preview.gif`` draws three panels, each on its own
floor grid and all in one world scale (the source's units: a target with longer legs is drawn
taller; a rig written in other units, a power of ten apart, is shown converted to them):

1. the source clip (grey);
2. rotation copy of the source onto OUT's skeleton (:func:`baseline_for`): what a user gets
   without the method;
3. OUT, the result.

The camera follows each panel's body horizontally along a smoothed path (so the walk is seen
moving over the grid, without the bob and sway of the pelvis). Joints of a planted source foot
are ringed (red) on the frames the foot is planted, and the pairs of joints the source holds
in contact (at least ``metrics.CONTACT_BONES`` bones apart, normalized distance below
``metrics.CONTACT_D``) are joined by a purple line while held; the result and the copy show
the same joints (matched by name). Frame number and time are written at the top.

Positions come from forward kinematics of every frame at once; the frames are drawn into one
reused figure (Agg canvas, no pyplot) whose artists get new data each frame, through our own
2-D projections (orthographic for ``side``/``front``/``top``, a perspective camera for
``persp``). GIFs are written with Pillow, MP4s through matplotlib's ffmpeg writer; the file is
written to a temporary name and renamed, so a failed run leaves nothing.

GIF frame delays are whole hundredths of a second and viewers slow down delays under 2/100 s,
so a GIF plays at most at :data:`GIF_MAX_FPS`: by default a clip faster than that is shown
every k-th frame (60 fps: every 2nd frame at 30 fps), still in real time.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..bvh import read_bvh
from ..rig.parts import axis_vector, foot_joints
from ..core.filters import gaussian_smooth
from ..core.motion import Motion
from ..core.skeleton import Skeleton
from ..errors import MapError, MocapError
from ..files import atomic_path
from ..method import distances
from ..rig.analysis import analyse, bone_lengths
from ..method.contacts import floor_level
from ..method.feet import planted_feet
from ..method.pipeline import rotation_copy
from ..rig.target import make_target
from . import metrics

__all__ = ["VIEWS", "SUFFIXES", "baseline_for", "preview_frames", "build_preview", "write_preview",
           "Panel", "Camera", "PreviewFigure"]

VIEWS = ("side", "front", "top", "persp")
SUFFIXES = (".gif", ".mp4")
#: GIF delays are in 1/100 s and viewers slow down delays under 2/100 s
GIF_MAX_FPS = 50.0
#: standard deviation (seconds) of the low-pass on the body path the camera follows
CAMERA_SMOOTH = 0.5
#: camera elevation (degrees) of each view, and the perspective view's azimuth from the front
ELEVATION = {"side": 10.0, "front": 10.0, "top": 90.0, "persp": 20.0}
PERSP_AZIMUTH = 40.0
#: perspective camera distance from the body, in body sizes
PERSP_DISTANCE = 4.0
COLOURS = {"source": "0.5", "copy": "#d9822b", "result": "#2b6cb0"}
PLANTED_COLOUR = "#d62728"
CONTACT_COLOUR = "#9b30d9"
GRID_COLOUR = "0.82"


# ------------------------------------------------------------------------------ inputs
def baseline_for(src: Motion, out: Motion, analysis=None) -> tuple[Motion | None, dict[str, str]]:
    """Rotation copy of ``src`` on ``out``'s skeleton (the baseline panel), and the joint names.

    Parameters
    ----------
    src, out : Motion
        The source clip and the retargeted one.
    analysis : SourceAnalysis, optional
        :func:`~mocap_retarget.rig.analysis.analyse` of ``src`` (with the up axis to use).

    Returns
    -------
    copy : Motion or None
        Rotation copy on ``out``'s skeleton (the source's own tree rescaled, or another rig through
        the joint map found automatically), with ``src``'s frames; None when no map can be found.
    names : dict of str to str
        ``out``'s joint for each source joint it stands for (empty: the same names): the map's
        pairs, and each source foot joint's on the rig's foot.
    """
    info = analysis or analyse(src)
    try:
        target = make_target(src, target=out, analysis=info)
    except MapError:
        return None, {}
    res = rotation_copy(src, target, info)
    if isinstance(target, Skeleton):
        return res.motion, {}
    names = dict(target.joint_map.pairs)
    feet = foot_joints(src.skeleton, info.parts)
    for j, k in res.side.foot_joint_map(feet).items():
        names.setdefault(src.skeleton.names[j], out.skeleton.names[k])
    return res.motion, names


def preview_frames(n_frames: int, frame_rate: float, start: int = 0, end: int | None = None,
                   fps: float | None = None, max_fps: float | None = None) -> tuple[np.ndarray, float]:
    """Clip frames shown by the preview, and the preview's frame rate.

    Preview frame i shows the clip at time ``i / fps`` after ``start`` (the nearest clip frame),
    so the preview plays in real time at any ``fps``.

    Parameters
    ----------
    n_frames : int
    frame_rate : float
        The clip's frames per second.
    start, end : int
        First clip frame shown, and the clip frame the preview stops before (default: the end).
    fps : float, optional
        Preview frames per second (default: the clip's, divided by the smallest whole number
        that brings it to ``max_fps`` or below).
    max_fps : float, optional

    Returns
    -------
    frames : ndarray, shape (N,), int
    fps : float

    Raises
    ------
    MocapError
        An empty or out-of-range frame range, or an ``fps`` that is not positive or above ``max_fps``.
    """
    end = n_frames if end is None else int(end)
    if n_frames < 1:
        raise MocapError("the clip has no frames to preview")
    if not 0 <= start < n_frames:
        raise MocapError(f"--start {start} is outside the clip's frames 0..{n_frames - 1}")
    if not start < end <= n_frames:
        raise MocapError(f"--end {end} must be after --start {start} and at most the clip's {n_frames} frames")
    if fps is None:
        k = 1 if max_fps is None else max(1, math.ceil(frame_rate / max_fps - 1e-9))
        fps = frame_rate / k
    elif not (math.isfinite(fps) and fps > 0):
        raise MocapError(f"--fps must be a positive number, got {fps:g}")
    elif max_fps is not None and fps > max_fps + 1e-9:
        raise MocapError(f"--fps {fps:g}: a GIF plays at most {max_fps:g} frames per second "
                         "(its delays are in 1/100 s); use a lower --fps or an .mp4")
    step = frame_rate / fps  # clip frames per preview frame
    n = int(math.floor((end - 1 - start) / step + 1e-9)) + 1
    frames = np.minimum(start + np.rint(np.arange(n) * step).astype(np.int64), end - 1)
    return frames, float(fps)


def _name_map(names_from: list[str], names_to: list[str]) -> np.ndarray:
    """Index in ``names_to`` of each name of ``names_from`` (-1 where absent), shape (len(names_from),)."""
    where = {n: i for i, n in enumerate(names_to)}
    return np.array([where.get(n, -1) for n in names_from], dtype=np.int64)


def held_contacts(positions: np.ndarray, parents: np.ndarray, info) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of joints the source holds in contact, and the frames they are held.

    A pair is a contact on a frame when the joints are at least ``metrics.CONTACT_BONES`` bones
    apart on the tree and their normalized distance D = |x_u - x_v| / tau_uv is below
    ``metrics.CONTACT_D`` (joints joined by zero-length bones count as one point; links that move
    over time are cut from the tree, as in the distance problem).

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
        Source positions.
    parents : ndarray, shape (J,), int
    info : SourceAnalysis
        Of the source (offsets as realised, real bones).

    Returns
    -------
    pairs : ndarray, shape (P, 2), int
        Joint pairs held on at least one of the frames.
    held : ndarray, shape (F, P), bool
    """
    lengths = bone_lengths(info, info.offsets)
    problem = distances.build_problem(np.where(info.bones, parents, -1), lengths, lengths)
    pm = problem.points
    a, b = np.nonzero(np.triu((problem.counts >= metrics.CONTACT_BONES + 1) & (problem.tau1 > 0), 1))
    if a.size == 0:
        return np.zeros((0, 2), dtype=np.int64), np.zeros((positions.shape[0], 0), dtype=bool)
    ja, jb = pm.point_joint[a], pm.point_joint[b]
    d = np.linalg.norm(positions[:, ja] - positions[:, jb], axis=-1) / problem.tau1[a, b]
    held = d < metrics.CONTACT_D
    used = held.any(axis=0)
    return np.stack([ja[used], jb[used]], axis=1), held[:, used]


# ------------------------------------------------------------------------------ panels and cameras
@dataclass
class Panel:
    """One skeleton's animation, for the frames shown.

    Attributes
    ----------
    title : str
    colour : str
    positions : ndarray, shape (N, J, 3)
        World positions of the joints on the frames shown (file units and axes).
    ends : ndarray, shape (N, E, 3)
        World positions of the End Sites.
    bones : ndarray, shape (B, 2), int
        Segments to draw, as indices into ``concat(joints, ends)``.
    planted : ndarray, shape (N, J), bool
        Joints of a planted source foot.
    contacts : ndarray, shape (P, 2), int
        Joint pairs of the source's contacts; ``held`` (N, P) bool says on which frames.
    body : ndarray, shape (N, 3)
        The path the camera follows (the pelvis, smoothed over the whole clip).
    floor : float
        Floor height along the up axis.
    size : float
        The body's size (a typical largest extent of a posture), in file units.
    grid : float
        Spacing of the floor grid (see :func:`grid_spacing`).
    unit : float
        The panel's units per source unit: 1, or the power of ten between a rig written in other
        units and the source (:func:`unit_ratio`); the panels share one world scale through it.
    """

    title: str
    colour: str
    positions: np.ndarray
    ends: np.ndarray
    bones: np.ndarray
    planted: np.ndarray
    contacts: np.ndarray
    held: np.ndarray
    body: np.ndarray
    floor: float
    size: float
    grid: float = 1.0
    unit: float = 1.0


def unit_ratio(size: float, reference: float) -> float:
    """The power of ten nearest to ``size / reference``: 1 for panels in the same units (a target
    2x taller is still 1), 100 for a rig in centimetres beside a source in metres."""
    if not (size > 0 and reference > 0):
        return 1.0
    return 10.0 ** round(math.log10(size / reference))


def grid_spacing(size: float, reference: float | None = None) -> float:
    """Floor grid spacing of a panel whose body is ``size`` across.

    A round number (1, 2 or 5 times a power of ten) near half the size; with ``reference``
    (the source panel's size), the source's spacing times the power of ten nearest to the ratio
    of the sizes: panels in the same units share one grid, a rig in centimetres beside one in
    metres gets a grid 100 times finer.
    """
    if reference is None or not reference > 0:
        return _nice(size / 2.0)
    return _nice(reference / 2.0) * unit_ratio(size, reference)


def _nice(x: float) -> float:
    """1, 2 or 5 times a power of ten, near ``x`` (x > 0)."""
    if not (x > 0 and math.isfinite(x)):
        return 1.0
    e = math.floor(math.log10(x))
    m = x / 10 ** e
    return (1.0 if m < 1.5 else 2.0 if m < 3.5 else 5.0 if m < 7.5 else 10.0) * 10 ** e


@dataclass
class SourceMarks:
    """What every panel marks, found on the source: joints are the source's, matched to another
    skeleton's by name.

    Attributes
    ----------
    names : list of str
        The source's joint names.
    feet : list of list of int
        Joints of each foot (:func:`mocap_retarget.rig.parts.foot_joints`).
    planted : ndarray, shape (N, K), bool
        Foot k planted on each frame shown (:func:`mocap_retarget.method.contacts.planted`).
    contacts : ndarray, shape (P, 2), int
    held : ndarray, shape (N, P), bool
        From :func:`held_contacts`, on the frames shown.
    pelvis : str
        The joint the cameras follow.
    """

    names: list[str]
    feet: list[list[int]]
    planted: np.ndarray
    contacts: np.ndarray
    held: np.ndarray
    pelvis: str


def _make_panel(title: str, colour: str, motion: Motion, frames: np.ndarray, up: np.ndarray,
                marks: SourceMarks, names: dict[str, str] | None = None) -> Panel:
    """A panel of ``motion`` on the clip frames ``frames`` (N,), with the source's marks on the
    joints ``names`` gives for the source's (default: the same names)."""
    sk = motion.skeleton
    J = sk.n_joints
    pos_all = motion.positions()
    ends_all = motion.end_site_positions()
    end_joints = sorted(ends_all)
    ends = (np.stack([ends_all[j][frames] for j in end_joints], axis=1) if end_joints
            else np.zeros((frames.size, 0, 3)))
    bones = [(sk.parents[j], j) for j in range(J) if sk.parents[j] >= 0]
    bones += [(j, J + k) for k, j in enumerate(end_joints)]
    m = _name_map([names.get(n, "") for n in marks.names] if names else marks.names, sk.names)
    feet = [f for f in ([int(m[j]) for j in foot if m[j] >= 0] for foot in marks.feet) if f]
    planted = np.zeros((frames.size, J), dtype=bool)
    for k, foot in enumerate(marks.feet):
        for j in foot:
            if m[j] >= 0:
                planted[:, m[j]] |= marks.planted[:, k]
    keep = (m[marks.contacts] >= 0).all(axis=1)
    h = pos_all @ up
    floor = floor_level(pos_all, feet, up) if feet else float(np.percentile(h.min(axis=1), 2))
    size = float(np.percentile(np.ptp(pos_all, axis=1).max(axis=1), 95))  # a posture's typical extent
    pelvis_name = names.get(marks.pelvis, marks.pelvis) if names else marks.pelvis
    pelvis = sk.names.index(pelvis_name) if pelvis_name in sk.names else 0
    path = pos_all[:, pelvis] - np.outer(h[:, pelvis], up)
    path = gaussian_smooth(path, CAMERA_SMOOTH * motion.frame_rate)
    return Panel(title, colour, pos_all[frames], ends, np.array(bones, dtype=np.int64).reshape(-1, 2),
                 planted, m[marks.contacts[keep]].reshape(-1, 2), marks.held[:, keep], path[frames], floor,
                 size if size > 0 else 1.0)


def facing(positions: np.ndarray, feet: list[list[int]], body: int, up: np.ndarray) -> np.ndarray:
    """The direction a clip's body faces, horizontal, shape (3,).

    The mean ankle-to-toe direction of the feet (a foot points forward); where the feet have a
    single joint, the direction the body travels; else the first horizontal world axis.
    """
    def horizontal(v):
        return v - (v @ up) * up

    tiny = 1e-9 * max(1.0, float(np.abs(positions).max(initial=0.0)))
    v = np.zeros(3)
    for foot in feet:
        if len(foot) >= 2:
            v += horizontal((positions[:, foot[-1]] - positions[:, foot[0]]).mean(axis=0))
    if np.linalg.norm(v) < tiny and positions.shape[0] > 1:
        v = horizontal(positions[-1, body] - positions[0, body])
    if np.linalg.norm(v) < tiny:
        axes = np.eye(3)
        v = horizontal(axes[int(np.argmin(np.abs(axes @ up)))])
    return v / np.linalg.norm(v)


@dataclass
class Camera:
    """A camera following a panel's body; :meth:`project` maps world points to the panel.

    Attributes
    ----------
    right, screen_up, forward : ndarray, shape (3,)
        Orthonormal camera axes; ``forward`` points from the camera into the scene.
    centres : ndarray, shape (N, 3)
        The world point at the middle of the panel, per frame shown.
    distance : float or None
        Perspective: the eye is ``distance`` behind the centre and points on the centre's plane
        keep their world size; None: orthographic.
    """

    right: np.ndarray
    screen_up: np.ndarray
    forward: np.ndarray
    centres: np.ndarray
    distance: float | None = None

    def project(self, points: np.ndarray, frames=None) -> np.ndarray:
        """Panel coordinates of world points, (N, M, 3) -> (N, M, 2) (NaN behind the eye).

        ``frames`` (N,) picks the preview frames whose camera sees each row (default: all).
        """
        centres = self.centres if frames is None else self.centres[np.asarray(frames)]
        rel = points - centres[:, None, :]
        xy = np.stack([rel @ self.right, rel @ self.screen_up], axis=-1)
        if self.distance is None:
            return xy
        depth = rel @ self.forward + self.distance
        ok = depth > 1e-3 * self.distance
        return xy * np.where(ok, self.distance / np.where(ok, depth, 1.0), np.nan)[..., None]


def camera_axes(view: str, front: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(right, screen_up, forward) of a view of a body facing ``front`` (horizontal unit vector).

    ``side`` looks at the body's right side (the body walks to the screen's right), ``front``
    at its front, ``top`` down from above (its front up the screen), ``persp`` from the front
    right and above; side and front are tilted down by :data:`ELEVATION` degrees so the floor
    grid shows.
    """
    left = np.cross(up, front)
    if view == "side":
        horizontal = left
    elif view == "front":
        horizontal = -front
    elif view == "persp":
        a = math.radians(PERSP_AZIMUTH)
        horizontal = -math.cos(a) * front + math.sin(a) * left
    elif view == "top":
        horizontal = left
    else:
        raise MocapError(f"unknown view {view!r}: use one of {', '.join(VIEWS)}")
    e = math.radians(ELEVATION[view])
    forward = math.cos(e) * horizontal - math.sin(e) * up
    if view == "top":
        forward = -up
    hint = front if view == "top" else up
    right = np.cross(forward, hint)
    right /= np.linalg.norm(right)
    screen_up = np.cross(right, forward)
    return right, screen_up, forward


def make_camera(panel: Panel, view: str, front: np.ndarray, up: np.ndarray, size: float | None = None) -> Camera:
    """The camera of a panel: centred on its smoothed body path, at the floor (orthographic) or
    at mid-height (perspective), placed for a body ``size`` across (default: the panel's own;
    :func:`build_preview` gives every panel the same, in its units, so all share one scale)."""
    size = panel.size if size is None else size
    right, screen_up, forward = camera_axes(view, front, up)
    height = panel.floor if view != "persp" else panel.floor + 0.45 * size
    centres = panel.body + height * up
    distance = PERSP_DISTANCE * size if view == "persp" else None
    return Camera(right, screen_up, forward, centres, distance)


def grid_segments(panel: Panel, front: np.ndarray, up: np.ndarray, view: str) -> np.ndarray:
    """Floor grid lines around the body, (N, L, 2, 3) world points.

    Lines every ``panel.grid`` along the floor axes ``front`` and ``up x front``, at fixed world
    positions (so they scroll as the camera follows the body), over twice the body's size on each
    side of it; seen from the side or the front, only 0.6 of its size in depth.
    """
    axes = (front, np.cross(up, front))
    half = [2.0 * panel.size, 2.0 * panel.size]
    if view in ("side", "front"):
        half[1 if view == "side" else 0] = 0.6 * panel.size
    lines = []
    for i in (0, 1):
        a, b = axes[i], axes[1 - i]
        ca, cb = panel.body @ a, panel.body @ b  # (N,)
        n = int(math.ceil(half[i] / panel.grid))
        at = (np.floor(ca / panel.grid)[:, None] + np.arange(-n, n + 1)) * panel.grid  # (N, L)
        keep = np.abs(at - ca[:, None]) <= half[i]
        at = np.where(keep, at, np.nan)  # a fixed number of lines per frame, those outside as NaN
        p0 = at[..., None] * a + (cb[:, None, None] - half[1 - i]) * b
        p1 = at[..., None] * a + (cb[:, None, None] + half[1 - i]) * b
        lines.append(np.stack([p0, p1], axis=2))
    return np.concatenate(lines, axis=1) + panel.floor * up


def _polyline(seg: np.ndarray) -> np.ndarray:
    """Segments (N, S, 2, 2) -> one NaN-separated polyline per frame, (N, 3 S, 2)."""
    N, S = seg.shape[:2]
    out = np.full((N, S, 3, 2), np.nan)
    out[:, :, :2] = seg
    return out.reshape(N, 3 * S, 2)


# ------------------------------------------------------------------------------ figure
class PreviewFigure:
    """One figure with a panel per skeleton; :meth:`frame` draws frame i and returns its pixels.

    Everything drawn is projected for every frame up front (arrays (N, ..., 2) per panel). The
    still parts (titles, legend) are drawn once; a frame restores them and draws only the moving
    artists (blitting), about six times faster than a full canvas draw.

    Attributes
    ----------
    fig : matplotlib.figure.Figure
        On an Agg canvas, ``width`` x ``height`` pixels.
    panels : list of Panel
    cameras : list of Camera
    artists : list of dict of str to Line2D
        Per panel: ``grid``, ``bones``, ``joints`` (every joint, in the skeleton's order),
        ``planted``, ``contacts``.
    fps : float
        The preview's frame rate.
    note : str
        What is not shown (empty when the three panels are).
    """

    DPI = 100

    def __init__(self, panels: list[Panel], cameras: list[Camera], frames: np.ndarray, frame_time: float,
                 fps: float, front: np.ndarray, up: np.ndarray, view: str, width: int, heading: str = "",
                 note: str = ""):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.panels, self.cameras = panels, cameras
        self.fps, self.note = float(fps), note
        self._background = None
        self.frames, self.frame_time = np.asarray(frames), float(frame_time)
        self.width, self.height = figure_size(width, len(panels))
        # half a pixel more, so that Agg's truncation of inches x dpi gives the exact size
        self.fig = Figure(figsize=((self.width + 0.5) / self.DPI, (self.height + 0.5) / self.DPI), dpi=self.DPI)
        FigureCanvasAgg(self.fig)
        self.fig.patch.set_facecolor("white")
        font = max(6.0, self.width / len(panels) / 32.0)
        line = font * 1.3 / 72.0 * self.DPI / self.height  # a text line, in figure height
        top = 1.0 - 4.9 * line  # two lines above the panels' two-line titles
        self._screen = [self._project(panel, cam, front, up, view) for panel, cam in zip(panels, cameras)]
        floors = [cam.project((panel.body + panel.floor * up)[:, None, :]) for panel, cam in zip(panels, cameras)]
        # one world scale: every panel shows the extent that holds all of them (in source units)
        extents = [np.array(self._extent(sc, fl, p)) / p.unit for sc, fl, p in zip(self._screen, floors, panels)]
        common = (max(e[0] for e in extents), min(e[1] for e in extents), max(e[2] for e in extents))
        self.artists = []
        n = len(panels)
        for i, (panel, cam) in enumerate(zip(panels, cameras)):
            ax = self.fig.add_axes((i / n + 0.005, 0.005, 1.0 / n - 0.01, top - 0.005))
            ax.set_axis_off()
            shown_as = "" if panel.unit == 1 else f", shown x{1 / panel.unit:g} (other units)"
            ax.set_title(f"{panel.title}\ngrid {panel.grid:g} units{shown_as}", fontsize=font, color="0.2", pad=2)
            self._set_limits(ax, *(panel.unit * np.array(common)))
            grid, = ax.plot([], [], color=GRID_COLOUR, lw=0.7, zorder=1)
            bones, = ax.plot([], [], color=panel.colour, lw=max(1.2, font / 4), solid_capstyle="round", zorder=3)
            joints, = ax.plot([], [], ls="none", marker="o", ms=max(1.5, font / 5), color=panel.colour,
                              mec="0.15", mew=0.4, zorder=4)
            contacts, = ax.plot([], [], color=CONTACT_COLOUR, lw=max(1.0, font / 6), marker="s",
                                ms=max(2.0, font / 3), zorder=5)
            planted, = ax.plot([], [], ls="none", marker="o", ms=max(3.0, font / 1.6), mfc="none",
                               mec=PLANTED_COLOUR, mew=max(1.0, font / 8), zorder=6)
            self.artists.append({"grid": grid, "bones": bones, "joints": joints, "contacts": contacts,
                                 "planted": planted})
            for artist in self.artists[-1].values():
                artist.set_animated(True)  # left out of the full draw: drawn by :meth:`frame`
        y1, y2 = 1.0 - 0.75 * line, 1.0 - 1.85 * line
        self._clock = self.fig.text(0.01, y1, "", fontsize=font * 1.1, ha="left", va="center", color="0.1",
                                    animated=True)
        legend = self.legend()
        if legend:
            self.fig.text(0.99, y1, legend, fontsize=font * 0.9, ha="right", va="center", color="0.3")
        if heading or note:
            self.fig.text(0.5, y2, "    ".join(t for t in (heading, note) if t), fontsize=font * 0.9,
                          ha="center", va="center", color="0.3")

    @staticmethod
    def _project(panel: Panel, cam: Camera, front: np.ndarray, up: np.ndarray, view: str) -> dict[str, np.ndarray]:
        pts = cam.project(np.concatenate([panel.positions, panel.ends], axis=1))  # (N, J + E, 2)
        J = panel.positions.shape[1]
        out = {"joints": pts[:, :J], "points": pts}
        out["bones"] = _polyline(pts[:, panel.bones])
        grid = cam.project(grid_segments(panel, front, up, view).reshape(pts.shape[0], -1, 3))
        out["grid"] = _polyline(grid.reshape(pts.shape[0], -1, 2, 2))
        out["planted"] = np.where(panel.planted[..., None], pts[:, :J], np.nan)
        seg = pts[:, panel.contacts] if panel.contacts.size else np.zeros((pts.shape[0], 0, 2, 2))
        seg = np.where(panel.held[:, :, None, None], seg, np.nan)
        out["contacts"] = _polyline(seg)
        return out

    def legend(self) -> str:
        """The marks' legend, naming only those the preview draws (red rings where a source foot
        is planted on a frame shown, purple where a contact is held on one)."""
        parts = []
        if any(p.planted.any() for p in self.panels):
            parts.append("red rings: planted source foot")
        if any(p.contacts.size and p.held.any() for p in self.panels):
            parts.append("purple: held contact")
        return "    ".join(parts)

    @staticmethod
    def _extent(screen: dict, floor: np.ndarray, panel: Panel) -> tuple[float, float, float]:
        """(half width, bottom, top) holding every frame's posture and the floor point under the
        body (``floor``, (N, 1, 2)), in the panel's screen units."""
        pts = screen["points"]
        x = np.concatenate([pts[..., 0].ravel(), floor[..., 0].ravel()])
        y = np.concatenate([pts[..., 1].ravel(), floor[..., 1].ravel()])
        x, y = x[np.isfinite(x)], y[np.isfinite(y)]
        half_w = max(float(np.abs(x).max(initial=0.0)), 0.25 * panel.size) * 1.12
        lo, hi = float(y.min(initial=0.0)), float(y.max(initial=0.0))
        pad = 0.08 * max(hi - lo, 0.25 * panel.size)
        return half_w, lo - pad, hi + pad

    def _set_limits(self, ax, half_w: float, lo: float, hi: float) -> None:
        """Fixed limits holding ``half_w`` either side and ``lo..hi``, widened to the panel's pixel
        aspect, so x and y have one scale."""
        bbox = ax.get_position()
        aspect = (bbox.width * self.width) / (bbox.height * self.height)  # pixels w / h
        if 2 * half_w / (hi - lo) < aspect:
            half_w = 0.5 * aspect * (hi - lo)
        else:
            extra = (2 * half_w / aspect - (hi - lo)) / 2
            lo, hi = lo - extra, hi + extra
        ax.set_xlim(-half_w, half_w)
        ax.set_ylim(lo, hi)

    def update(self, i: int) -> None:
        """Put preview frame ``i`` into the artists."""
        for screen, art in zip(self._screen, self.artists):
            for key in ("grid", "bones", "joints", "planted", "contacts"):
                xy = screen[key][i]
                art[key].set_data(xy[:, 0], xy[:, 1])
        f = int(self.frames[i])
        self._clock.set_text(f"frame {f}    {f * self.frame_time:.2f} s")

    def frame(self, i: int) -> np.ndarray:
        """Draw preview frame ``i``; its pixels, shape (height, width, 4) uint8 RGBA (a view of the
        canvas, overwritten by the next frame)."""
        canvas = self.fig.canvas
        if self._background is None:
            canvas.draw()  # the still parts
            self._background = canvas.copy_from_bbox(self.fig.bbox)
        canvas.restore_region(self._background)
        self.update(i)
        renderer = canvas.get_renderer()
        for art in self.artists:
            for artist in art.values():
                artist.draw(renderer)
        self._clock.draw(renderer)
        pixels = np.asarray(canvas.buffer_rgba())
        if pixels.shape[:2] != (self.height, self.width):
            raise RuntimeError(f"canvas is {pixels.shape[1]}x{pixels.shape[0]}, not {self.width}x{self.height}")
        return pixels


def figure_size(width: int, n_panels: int) -> tuple[int, int]:
    """(width, height) in pixels of a preview of ``n_panels`` panels (height even, for video)."""
    ratio = {1: 1.25, 2: 0.7, 3: 0.5}.get(n_panels, 1.5 / n_panels)
    return int(width), 2 * max(1, int(round(width * ratio / 2)))


# ------------------------------------------------------------------------------ the whole preview
def build_preview(src: Motion, out: Motion, *, start: int = 0, end: int | None = None, fps: float | None = None,
                  view: str = "persp", width: int = 960, up: str | None = None, max_fps: float | None = None,
                  names: tuple[str, str] = ("SRC", "OUT")) -> PreviewFigure:
    """The figure of a preview of ``out`` (a retarget of ``src``), ready to be drawn frame by frame.

    Parameters
    ----------
    src, out : Motion
        The source clip and its retarget (the same number of frames).
    start, end, fps, max_fps
        See :func:`preview_frames`.
    view : {'side', 'front', 'top', 'persp'}
    width : int
        Pixels; the height follows from the number of panels (:func:`figure_size`).
    up : str, optional
        Up axis (``y``, ``-z`` ...); detected from the source when omitted.
    names : (str, str)
        The source's and the result's files (errors name them, titles show their base names).

    Returns
    -------
    PreviewFigure
        ``.fps`` is the preview's frame rate; ``.note`` says what is not shown, or is empty.
    """
    if view not in VIEWS:
        raise MocapError(f"unknown view {view!r}: use one of {', '.join(VIEWS)}")
    if out.n_frames != src.n_frames:
        raise MocapError(f"{names[1]} has {out.n_frames} frames but {names[0]} has {src.n_frames}: "
                         "a preview needs a retarget of the whole source clip")
    if up is not None:
        try:
            axis_vector(up)
        except ValueError as exc:
            raise MocapError(str(exc)) from None
    try:
        frames, fps = preview_frames(src.n_frames, src.frame_rate, start, end, fps, max_fps)
    except MocapError as exc:
        raise MocapError(f"{names[0]}: {exc}") from None
    info = analyse(src, up=up)
    upv = info.parts.up
    sk = src.skeleton
    src_pos = src.positions()
    planted = planted_feet(src, info, src_pos, 1.0)
    feet, plant = planted.feet, planted.contacts
    contacts, held = held_contacts(src_pos, sk.parents, info)
    pelvis = info.parts.pelvis if info.parts.pelvis is not None else 0
    front = facing(src_pos, feet, pelvis, upv)
    marks = SourceMarks(sk.names, feet, plant[frames], contacts, held[frames], sk.names[pelvis])
    baseline, rename = baseline_for(src, out, info)
    titles = [Path(n).name for n in names]
    shown = [(f"source: {titles[0]}", COLOURS["source"], src, None)]
    note = ""
    if baseline is not None:
        shown.append(("rotation copy (baseline)", COLOURS["copy"], baseline, rename))
    else:
        note = f"rotation copy not shown: no joint map between {titles[0]} and {titles[1]} was found"
    shown.append((f"result: {titles[1]}", COLOURS["result"], out, rename))
    panels = [_make_panel(title, colour, motion, frames, upv, marks, ren) for title, colour, motion, ren in shown]
    for p in panels:
        p.grid = grid_spacing(p.size, panels[0].size)
        p.unit = unit_ratio(p.size, panels[0].size)
    common = max(p.size / p.unit for p in panels)  # one world scale, in the source's units
    cameras = [make_camera(p, view, front, upv, size=common * p.unit) for p in panels]
    return PreviewFigure(panels, cameras, frames, src.frame_time, fps, front, upv, view, width,
                         heading=f"{view} view, {fps:.3g} fps", note=note)


def _palette():
    """A fixed GIF palette: greys, and each colour of the figure blended with white in 16 steps
    (the antialiased edges), so that every frame maps to the same colours."""
    from matplotlib.colors import to_rgb
    from PIL import Image

    colours = [(g, g, g) for g in np.linspace(0.0, 1.0, 32)]
    for c in (*COLOURS.values(), PLANTED_COLOUR, CONTACT_COLOUR):
        rgb = np.array(to_rgb(c))
        colours += [tuple(a * rgb + (1 - a)) for a in np.linspace(1 / 16, 1.0, 16)]
    flat = np.clip(np.rint(np.array(colours) * 255), 0, 255).astype(np.uint8).ravel().tolist()
    img = Image.new("P", (1, 1))
    img.putpalette(flat + [0] * (768 - len(flat)))
    return img


def _writer(pf: PreviewFigure, suffix: str):
    """A matplotlib movie writer for ``pf``'s frames: Pillow's (GIF) or ffmpeg's (MP4).

    Each ``grab_frame`` takes the next frame from :meth:`PreviewFigure.frame` (not from a full
    ``savefig``), from frame 0 on. The GIF
    writer reduces each frame to one fixed palette as it comes (a byte per pixel kept, not four)
    and gives delays in whole 1/100 s that add up to real time (30 fps: 30, 40, 30 ms...).
    """
    from matplotlib.animation import FFMpegWriter, PillowWriter
    from PIL import Image

    frames = iter(range(len(pf.frames)))

    class GifWriter(PillowWriter):
        def setup(self, fig, outfile, dpi=None):
            super().setup(fig, outfile, dpi=dpi)
            self._palette = _palette()

        def grab_frame(self, **savefig_kwargs):
            rgb = Image.fromarray(np.ascontiguousarray(pf.frame(next(frames))[..., :3]))
            self._frames.append(rgb.quantize(palette=self._palette, dither=Image.Dither.NONE))

        def finish(self):
            if not self._frames:
                return
            ticks = np.rint(np.arange(len(self._frames) + 1) * 100.0 / self.fps).astype(np.int64)
            self._frames[0].save(self.outfile, format="GIF", save_all=True, append_images=self._frames[1:],
                                 duration=[int(d) * 10 for d in np.diff(ticks)], loop=0, optimize=False)
            self._frames = []

    class Mp4Writer(FFMpegWriter):
        def setup(self, fig, outfile, dpi=None):
            super().setup(fig, outfile, dpi=dpi)
            if tuple(self.frame_size) != (pf.width, pf.height):
                raise RuntimeError(f"ffmpeg frame size {self.frame_size} is not {pf.width}x{pf.height}")

        def grab_frame(self, **savefig_kwargs):
            self._proc.stdin.write(pf.frame(next(frames)).tobytes())  # raw RGBA, as frame_format says

    return GifWriter(fps=pf.fps) if suffix == ".gif" else Mp4Writer(fps=pf.fps, codec="h264")


def ffmpeg_available() -> bool:
    """Whether matplotlib's ffmpeg writer finds ``ffmpeg`` (on PATH, or matplotlib's
    ``animation.ffmpeg_path``)."""
    from matplotlib.animation import FFMpegWriter

    return bool(FFMpegWriter.isAvailable())


def render(pf: PreviewFigure, path: str | os.PathLike) -> None:
    """Draw every frame of ``pf`` into ``path`` (GIF or MP4 by its suffix), atomically."""
    path = Path(path)
    writer = _writer(pf, check_output_format(path))
    with atomic_path(path, suffix=path.suffix) as tmp, writer.saving(pf.fig, tmp, pf.DPI):
        for _ in range(len(pf.frames)):
            writer.grab_frame()


def check_output_format(path: str | os.PathLike) -> str:
    """The preview format of ``path`` (``.gif`` or ``.mp4``), before any work is done.

    Raises
    ------
    MocapError
        Another suffix, or ``.mp4`` without ffmpeg.
    """
    suffix = Path(path).suffix.lower()
    if suffix not in SUFFIXES:
        raise MocapError(f"{path}: cannot write a {suffix or 'suffix-less'} preview: use .gif or .mp4")
    if suffix == ".mp4" and not ffmpeg_available():
        raise MocapError(f"{path}: an MP4 preview needs ffmpeg, which is not on PATH: use -o preview.gif, "
                         "or install ffmpeg")
    return suffix


def write_preview(src_path: str | os.PathLike, out_path: str | os.PathLike, output: str | os.PathLike, *,
                  start: int = 0, end: int | None = None, fps: float | None = None, view: str = "persp",
                  width: int = 960, up: str | None = None) -> dict:
    """Read ``src_path`` and its retarget ``out_path`` and write their animated preview.

    Parameters
    ----------
    src_path, out_path : str or PathLike
        BVH files.
    output : str or PathLike
        ``.gif`` (Pillow) or ``.mp4`` (ffmpeg on PATH).
    start, end, fps, view, width, up
        See :func:`build_preview`; a GIF's ``fps`` is at most :data:`GIF_MAX_FPS`.

    Returns
    -------
    dict
        ``frames`` (count), ``first``/``last`` (clip frames), ``fps``, ``panels``, ``width``,
        ``height``, ``note``.

    Raises
    ------
    MocapError
        A bad file, frame range, view, width or output format; nothing is written then.
    """
    suffix = check_output_format(output)
    if not 64 <= int(width) <= 8192:
        raise MocapError(f"{output}: --width {width}: use 64 to 8192 pixels")
    if suffix == ".mp4" and int(width) % 2:
        raise MocapError(f"{output}: --width {width}: an MP4 needs an even width")
    src = read_bvh(src_path)
    out = read_bvh(out_path)
    pf = build_preview(src, out, start=start, end=end, fps=fps, view=view, width=int(width), up=up,
                       max_fps=GIF_MAX_FPS if suffix == ".gif" else None,
                       names=(str(src_path), str(out_path)))
    render(pf, output)
    return {"frames": int(len(pf.frames)), "first": int(pf.frames[0]), "last": int(pf.frames[-1]),
            "fps": pf.fps, "panels": len(pf.panels), "width": pf.width, "height": pf.height, "note": pf.note}

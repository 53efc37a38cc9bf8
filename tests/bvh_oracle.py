"""A small BVH reader, forward kinematics and writer that share no code with the package.

The cross-rig checks (issue #22) measure the package's outputs with it: the text is parsed here
(not by :mod:`mocap_retarget.bvh`), the Euler angles turned into rotations by
``scipy.spatial.transform.Rotation`` (not by :mod:`mocap_retarget.core.kinematics`), and the
world positions of joints and End Sites computed here. Plain Python (no pytest), so scripts can
use it too.

Conventions (those of bvhio and Blender's importer, checked against bvhio in
tests/test_cross_rig_fidelity.py): angles are intrinsic, in the order the CHANNELS line lists
them (``Zrotation Xrotation Yrotation``: R = Rz Rx Ry); position channels, on any joint, replace
that component of the OFFSET.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

AXIS = {"X": 0, "Y": 1, "Z": 2}


@dataclass
class Clip:
    """A BVH file as read here.

    Attributes
    ----------
    names : list of str
        Joints in file order (End Sites are not joints).
    parents : ndarray, shape (J,), int
        -1 for the root.
    offsets : ndarray, shape (J, 3)
    channels : list of tuple of str
    end_sites : dict of int to ndarray, shape (3,)
        Joint -> End Site offset.
    values : ndarray, shape (F, C)
    frame_time : float
    """

    names: list
    parents: np.ndarray
    offsets: np.ndarray
    channels: list
    end_sites: dict
    values: np.ndarray
    frame_time: float
    columns: list = field(default_factory=list)  # per joint, its first channel column

    def __post_init__(self):
        if not self.columns:
            c, self.columns = 0, []
            for ch in self.channels:
                self.columns.append(c)
                c += len(ch)

    @property
    def n_frames(self) -> int:
        return int(self.values.shape[0])

    def index(self, name: str) -> int:
        return self.names.index(name)

    def children(self, j: int) -> list:
        return [k for k, p in enumerate(self.parents) if p == j]

    def local(self, frames=None) -> tuple[np.ndarray, np.ndarray]:
        """Local rotations (F, J, 3, 3) and translations (F, J, 3) of ``frames`` (default: all;
        the rest pose, one frame, when the clip has none)."""
        vals = self.values if frames is None else self.values[frames]
        if vals.shape[0] == 0:
            vals = np.zeros((1, sum(len(c) for c in self.channels)))
        F, J = vals.shape[0], len(self.names)
        rot = np.broadcast_to(np.eye(3), (F, J, 3, 3)).copy()
        trans = np.broadcast_to(self.offsets, (F, J, 3)).copy()
        for j, ch in enumerate(self.channels):
            c0 = self.columns[j]
            order, cols = "", []
            for i, name in enumerate(ch):
                if name.endswith("position"):
                    trans[:, j, AXIS[name[0].upper()]] = vals[:, c0 + i]
                elif name.endswith("rotation"):
                    order += name[0].upper()
                    cols.append(c0 + i)
            if order:
                if len(set(order)) == len(order):
                    rot[:, j] = Rotation.from_euler(order, vals[:, cols], degrees=True).as_matrix()
                else:  # a repeated axis: one elementary turn after another
                    for a, c in zip(order, cols):
                        rot[:, j] = rot[:, j] @ Rotation.from_euler(a, vals[:, c], degrees=True).as_matrix()
        return rot, trans

    def world(self, frames=None) -> tuple[np.ndarray, np.ndarray, dict]:
        """World rotations (F, J, 3, 3), positions (F, J, 3) and End Site positions
        (joint -> (F, 3)); the rest pose (F = 1) for a clip without frames."""
        rot, trans = self.local(frames)
        W, P = np.empty_like(rot), np.empty_like(trans)
        for j, p in enumerate(self.parents):
            if p < 0:
                W[:, j], P[:, j] = rot[:, j], trans[:, j]
            else:
                W[:, j] = W[:, p] @ rot[:, j]
                P[:, j] = P[:, p] + np.einsum("fij,fj->fi", W[:, p], trans[:, j])
        sites = {j: P[:, j] + np.einsum("fij,j->fi", W[:, j], e) for j, e in self.end_sites.items()}
        return W, P, sites

    def positions(self, frames=None) -> np.ndarray:
        """World positions of every joint, shape (F, J, 3)."""
        return self.world(frames)[1]


def parse(text: str) -> Clip:
    """Parse BVH text (any line endings, tabs, blank lines, a missing final newline)."""
    tokens = text.replace("\r", "\n").split()
    i = 0
    names, parents, offsets, channels, end_sites = [], [], [], [], {}
    stack: list[int] = []
    in_end = False
    if tokens[0] != "HIERARCHY":
        raise ValueError("not a BVH file")
    i = 1
    while tokens[i] != "MOTION":
        t = tokens[i]
        if t in ("ROOT", "JOINT"):
            names.append(tokens[i + 1])
            parents.append(stack[-1] if stack else -1)
            offsets.append(np.zeros(3))
            channels.append(())
            i += 2
        elif t == "End":
            in_end = True
            i += 2
        elif t == "{":
            stack.append(-2 if in_end else len(names) - 1)
            i += 1
        elif t == "}":
            if stack.pop() == -2:
                in_end = False
            i += 1
        elif t == "OFFSET":
            v = np.array([float(x) for x in tokens[i + 1:i + 4]])
            if in_end:
                end_sites[[s for s in stack if s >= 0][-1]] = v
            else:
                offsets[-1] = v
            i += 4
        elif t == "CHANNELS":
            n = int(tokens[i + 1])
            channels[-1] = tuple(tokens[i + 2:i + 2 + n])
            i += 2 + n
        else:
            raise ValueError(f"unexpected token {t!r}")
    # MOTION Frames: N Frame Time: t
    n_frames = int(tokens[i + 2])
    frame_time = float(tokens[i + 5])
    n_ch = sum(len(c) for c in channels)
    data = np.array([float(x) for x in tokens[i + 6:i + 6 + n_frames * n_ch]]).reshape(n_frames, n_ch)
    return Clip(names, np.array(parents, dtype=np.int64), np.array(offsets).reshape(-1, 3), channels, end_sites,
                data, frame_time)


def read(path) -> Clip:
    return parse(Path(path).read_text())


def _fmt(x: float) -> str:
    s = f"{x:.9f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def dumps(clip: Clip) -> str:
    """BVH text of a clip (tabs, LF, 9 decimals)."""
    out = ["HIERARCHY"]
    kids = [clip.children(j) for j in range(len(clip.names))]

    def joint(j: int, depth: int) -> None:
        pad = "\t" * depth
        out.append(f"{pad}{'ROOT' if clip.parents[j] < 0 else 'JOINT'} {clip.names[j]}")
        out.append(pad + "{")
        out.append(f"{pad}\tOFFSET " + " ".join(_fmt(v) for v in clip.offsets[j]))
        out.append(f"{pad}\tCHANNELS {len(clip.channels[j])}" + "".join(" " + c for c in clip.channels[j]))
        for k in kids[j]:
            joint(k, depth + 1)
        if j in clip.end_sites:
            out.append(f"{pad}\tEnd Site")
            out.append(f"{pad}\t" + "{")
            out.append(f"{pad}\t\tOFFSET " + " ".join(_fmt(v) for v in clip.end_sites[j]))
            out.append(f"{pad}\t" + "}")
        out.append(pad + "}")

    joint(0, 0)
    out += ["MOTION", f"Frames: {clip.n_frames}", f"Frame Time: {_fmt(clip.frame_time)}"]
    out += [" ".join(_fmt(v) for v in row) for row in clip.values]
    return "\n".join(out) + "\n"


def write(clip: Clip, path) -> Path:
    path = Path(path)
    path.write_text(dumps(clip))
    return path


def depth_first(parents: np.ndarray) -> bool:
    """Whether joints are in an order a BVH file can hold (each joint's subtree follows it)."""
    J = len(parents)
    order, stack = [], [0]
    kids = [[k for k in range(J) if parents[k] == j] for j in range(J)]
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(kids[j]))
    return order == list(range(J))


def euler(R: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles (degrees) of rotations (..., 3, 3), in ``order`` ('ZXY')."""
    shape = R.shape[:-2]
    ang = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_euler(order.upper(), degrees=True)
    return ang.reshape(*shape, 3)


def unwrap_degrees(a: np.ndarray) -> np.ndarray:
    """Angle curves (F, k) made continuous over frames (no 360-degree jumps)."""
    return np.degrees(np.unwrap(np.radians(a), axis=0)) if a.shape[0] else a

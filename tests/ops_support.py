"""An independent reader and forward kinematics for the clip operations' tests (tests/test_ops.py).

Nothing here comes from the package: the BVH text is split by hand and the rotations composed by
scipy.spatial.transform (intrinsic Euler angles in each joint's CHANNELS order), so a figure
checked with it does not check the package against itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation


@dataclass
class Clip:
    names: list[str]
    parents: np.ndarray      # (J,)
    offsets: np.ndarray      # (J, 3)
    channels: list[list[str]]
    values: np.ndarray       # (F, C)
    frame_time: float

    @property
    def n_frames(self) -> int:
        return self.values.shape[0]

    def index(self, name: str) -> int:
        return self.names.index(name)


def read(path: str | Path) -> Clip:
    """The hierarchy and frames of a BVH file (End Sites skipped)."""
    tokens = Path(path).read_text().split()
    names, parents, offsets, channels, stack = [], [], [], [], []
    i, in_end = 0, 0
    while tokens[i] != "MOTION":
        t = tokens[i]
        if t in ("ROOT", "JOINT"):
            names.append(tokens[i + 1])
            parents.append(stack[-1] if stack else -1)
            i += 2
        elif t == "End":
            in_end += 1
            i += 2
        elif t == "{":
            if in_end == 0 and (not stack or stack[-1] != len(names) - 1):
                stack.append(len(names) - 1)
            elif in_end:
                in_end += 1
            i += 1
        elif t == "}":
            if in_end:
                in_end -= 1
                in_end = 0 if in_end == 1 else in_end
            else:
                stack.pop()
            i += 1
        elif t == "OFFSET":
            if not in_end:
                offsets.append([float(x) for x in tokens[i + 1:i + 4]])
            i += 4
        elif t == "CHANNELS":
            n = int(tokens[i + 1])
            channels.append(tokens[i + 2:i + 2 + n])
            i += 2 + n
        else:
            i += 1
    n_frames = int(tokens[i + 2])
    frame_time = float(tokens[i + 5])
    data = np.array(tokens[i + 6:], dtype=np.float64)
    values = data.reshape(n_frames, -1) if n_frames else np.zeros((0, sum(map(len, channels))))
    return Clip(names, np.array(parents), np.array(offsets), channels, values, frame_time)


def local(clip: Clip) -> tuple[np.ndarray, np.ndarray]:
    """Local rotations (F, J, 3, 3) and translations (F, J, 3): OFFSET with any position channel
    replacing its component; angles intrinsic in CHANNELS order."""
    F, J = clip.n_frames, len(clip.names)
    rot = np.broadcast_to(np.eye(3), (F, J, 3, 3)).copy()
    trans = np.broadcast_to(clip.offsets, (F, J, 3)).copy()
    col = 0
    for j, chans in enumerate(clip.channels):
        axes, cols = "", []
        for c in chans:
            if c.lower().endswith("position"):
                trans[:, j, "xyz".index(c[0].lower())] = clip.values[:, col]
            else:
                axes += c[0].upper()
                cols.append(col)
            col += 1
        if axes:
            rot[:, j] = Rotation.from_euler(axes, clip.values[:, cols], degrees=True).as_matrix()
    return rot, trans


def positions(clip: Clip) -> np.ndarray:
    """World positions (F, J, 3) of every joint."""
    rot, trans = local(clip)
    world_r = np.empty_like(rot)
    pos = np.empty_like(trans)
    for j, p in enumerate(clip.parents):
        if p < 0:
            world_r[:, j], pos[:, j] = rot[:, j], trans[:, j]
        else:
            world_r[:, j] = world_r[:, p] @ rot[:, j]
            pos[:, j] = pos[:, p] + np.einsum("fab,fb->fa", world_r[:, p], trans[:, j])
    return pos


def bone_lengths(clip: Clip, pos: np.ndarray) -> np.ndarray:
    """(F, J) distance from each joint to its parent (0 for the root)."""
    par = np.where(clip.parents < 0, np.arange(len(clip.names)), clip.parents)
    return np.linalg.norm(pos - pos[:, par], axis=-1)


def path(clip: Clip, a: str, b: str) -> list[int]:
    """Joints on the tree path from joint ``a`` to joint ``b``."""
    def up(j):
        out = [j]
        while clip.parents[out[-1]] >= 0:
            out.append(int(clip.parents[out[-1]]))
        return out
    ua, ub = up(clip.index(a)), up(clip.index(b))
    common = next(j for j in ua if j in ub)
    return ua[:ua.index(common) + 1] + ub[:ub.index(common)][::-1]


def stature(clip: Clip, head: str, pelvis: str, ankle: str, frame: int = 0) -> float:
    """Head -> pelvis -> ankle path length, on one frame's bones."""
    pos = positions(Clip(clip.names, clip.parents, clip.offsets, clip.channels, clip.values[frame:frame + 1],
                         clip.frame_time))[0]
    total = 0.0
    for a, b in ((head, pelvis), (pelvis, ankle)):
        p = path(clip, a, b)
        total += sum(np.linalg.norm(pos[p[k + 1]] - pos[p[k]]) for k in range(len(p) - 1))
    return float(total)


def rest(clip: Clip) -> np.ndarray:
    """The rest pose (J, 3): every rotation zero, the translations as the first frame realises them
    (position channels replace OFFSETs: Bandai's 6-channel joints)."""
    _, trans = local(Clip(clip.names, clip.parents, clip.offsets, clip.channels, clip.values[:1], clip.frame_time))
    pos = np.zeros((len(clip.names), 3))
    for j, p in enumerate(clip.parents):
        pos[j] = trans[0, j] if p < 0 else pos[p] + trans[0, j]
    return pos


# ------------------------------------------------------------------------------ the figures
# (the tests assert their bars, scripts/clip_steps.py prints them)
def level(v: np.ndarray, up: np.ndarray) -> np.ndarray:
    """The part of vectors (..., 3) across the unit ``up`` axis."""
    return v - (v @ up)[..., None] * up


def key_errors(clip: Clip, pos: np.ndarray, ref: np.ndarray, key: list[str], height: float) -> np.ndarray:
    """Distances (K, len(key)) of the key joints of ``pos`` from ``ref`` (both (K, J, 3) on
    ``clip``'s joints), over ``height``."""
    k = [clip.index(n) for n in key]
    return np.linalg.norm(pos[:, k] - ref[:, k], axis=-1) / height


def at_times(pos: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Positions (F, J, 3) at fractional frames ``s`` (K,): linear between the two frames."""
    lo = np.floor(s).astype(int)
    hi = np.minimum(lo + 1, pos.shape[0] - 1)
    u = (s - lo)[:, None, None]
    return pos[lo] * (1 - u) + pos[hi] * u


def in_place_figures(plain: Clip, still: Clip, pelvis: str, up: np.ndarray, height: float) -> dict:
    """Of the stature: the pelvis's largest horizontal distance from its first frame's place
    (``drift``) and from the plain run's first (``start``), its height's largest change
    (``height``), every joint relative to the pelvis (``posture``), the plain run's travel."""
    pel = plain.index(pelvis)
    p, q = positions(plain), positions(still)
    return {"drift": float(np.abs(level(q[:, pel] - q[0, pel], up)).max() / height),
            "start": float(np.abs(level(q[0, pel] - p[0, pel], up)).max() / height),
            "height": float(np.abs(q[:, pel] @ up - p[:, pel] @ up).max() / height),
            "posture": float(np.abs((q - q[:, pel:pel + 1]) - (p - p[:, pel:pel + 1])).max() / height),
            "travel": float(np.abs(level(p[:, pel] - p[0, pel], up)).max() / height)}


def yaw(v: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Unwrapped angle (radians) of vectors (F, 3) about ``up`` (+Y or +Z), from the first axis
    across it."""
    a, b = (0, 2) if abs(up[1]) > 0.5 else (0, 1)
    sign = -1.0 if abs(up[1]) > 0.5 else 1.0
    return np.unwrap(np.arctan2(sign * v[:, b], v[:, a]))


def wobble(angle: np.ndarray) -> float:
    """RMS of an angle's second difference over the frames: what turns back and forth with each
    step (a steady turn, or one that changes slowly, has next to none)."""
    return float(np.sqrt(np.mean(np.diff(angle, 2) ** 2))) if angle.size > 2 else 0.0


def root_motion_figures(plain: Clip, game: Clip, pelvis: str, hips: tuple[str, str], toes: tuple[str, str],
                        up: np.ndarray, height: float) -> dict:
    """Of the stature: the root's height spread (``height``), its distance from the floor (the toes'
    lowest point over the plain run, ``floor``), its largest horizontal distance from the pelvis
    (``follow``), the largest move of any other joint from the plain run (``others``); in degrees,
    the median turn between the root's left (its rotation of the hips' axis at rest; the first
    frame's where the rest lies down) and the hips' left-right axis (``facing``); the root's yaw
    wobble over the hips' (:func:`wobble`, ``wobble``)."""
    p, q = positions(plain), positions(game)
    root = q[:, 0]
    pel = plain.index(pelvis)
    lowest = (p[:, [plain.index(t) for t in toes]] @ up).min()
    others = [n for n in plain.names if n != game.names[0]]
    moved = np.abs(q[:, [game.index(n) for n in others]] - p[:, [plain.index(n) for n in others]]).max()
    still = rest(plain)
    left, right = plain.index(hips[0]), plain.index(hips[1])
    e = level(still[left] - still[right], up)
    if np.linalg.norm(e) < 0.5 * np.linalg.norm(still[left] - still[right]):
        e = level(p[0, left] - p[0, right], up)
    rot, _ = local(game)
    root_left = level(np.einsum("fab,b->fa", rot[:, 0], e), up)
    axis = level(p[:, left] - p[:, right], up)
    turn = np.angle(np.exp(1j * (yaw(root_left, up) - yaw(axis, up))))
    return {"height": float(np.ptp(root @ up) / height), "floor": float(abs(root[0] @ up - lowest) / height),
            "follow": float(np.linalg.norm(level(root - p[:, pel], up), axis=-1).max() / height),
            "others": float(moved / height), "facing": float(np.degrees(np.median(np.abs(turn)))),
            "wobble": wobble(yaw(root_left, up)) / max(wobble(yaw(axis, up)), 1e-300)}


def partners(names: list[str]) -> list[int]:
    """Each joint's other side, by its name (Left/Right, CMU's L/R prefixes, Bandai's _L/_R)."""
    out = []
    for n in names:
        for a, b in (("Left", "Right"), ("Right", "Left"), ("L", "R"), ("R", "L")):
            if n.startswith(a) and n[len(a):len(a) + 1].isupper() and b + n[len(a):] in names:
                n = b + n[len(a):]
                break
        else:
            for a, b in (("_L", "_R"), ("_R", "_L")):
                if n.endswith(a):
                    n = n[:-2] + b
                    break
        out.append(names.index(n))
    return out


def reflection(clip: Clip, hips: tuple[str, str], up: np.ndarray) -> np.ndarray:
    """Across the plane normal to the hips' axis at rest, levelled (where the rest lies down and
    that axis is vertical, Bandai's: the first frame's)."""
    still = rest(clip)
    axis = still[clip.index(hips[0])] - still[clip.index(hips[1])]
    n = level(axis, up)
    if np.linalg.norm(n) < 0.5 * np.linalg.norm(axis):
        first = positions(clip)[0]
        n = level(first[clip.index(hips[0])] - first[clip.index(hips[1])], up)
    n /= np.linalg.norm(n)
    return np.eye(3) - 2 * np.outer(n, n)


def mirror_figures(src: Clip, out: Clip, pelvis: str, hips: tuple[str, str], up: np.ndarray, height: float,
                   reflect_with: Clip | None = None) -> dict:
    """Of the stature: the largest distance of a joint relative to the pelvis from the reflection
    of its other side's (``swapped``) and of its own (``kept``: what a mirror without the swap
    gives), medians of both (``swapped_median``, ``kept_median``), and of the pelvis path from the
    reflected one (``path``). ``reflect_with``: the clip whose rest gives the plane (default ``src``)."""
    S = reflection(reflect_with or src, hips, up)
    pel = src.index(pelvis)
    p, q = positions(src), positions(out)
    part = partners(src.names)
    rel_q, rel_p = q - q[:, pel:pel + 1], p - p[:, pel:pel + 1]
    swapped = np.linalg.norm(rel_q - rel_p[:, part] @ S.T, axis=-1) / height
    kept = np.linalg.norm(rel_q - rel_p @ S.T, axis=-1) / height
    path = np.linalg.norm((q[:, pel] - q[0, pel]) - (p[:, pel] - p[0, pel]) @ S.T, axis=-1) / height
    return {"swapped": float(swapped.max()), "kept": float(kept.max()), "path": float(path.max()),
            "swapped_median": float(np.median(swapped)), "kept_median": float(np.median(kept))}

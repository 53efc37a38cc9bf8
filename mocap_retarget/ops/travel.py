"""The root's travel: taken out (``--in-place``) or moved onto a root joint on the floor
(``--root-motion``), on the clip's own up axis.

Game engines take locomotion either in place (the engine moves the character) or with root
motion: a root joint at the floor under the hips carrying the horizontal travel and the facing
(yaw), read by the engine as the clip's displacement per frame; the hips then move relative to it
(the bob and the sway stay).
"""

from __future__ import annotations

import numpy as np

from ..core.arrays import horizontal
from ..core.filters import gaussian_smooth
from ..core.motion import Motion
from ..core.skeleton import POSITION_CHANNELS, Skeleton
from ._body import ClipBody, clip_body
from ._channels import put_rotation, put_translation

__all__ = ["in_place", "root_motion", "facing", "ROOT_NAME", "YAW_SMOOTH"]

#: name of the joint :func:`root_motion` adds above a root that is the hips
ROOT_NAME = "Root"
#: seconds: the Gaussian low-pass of the root's yaw (a walk's pelvis turns with each stride, about
#: one a second; this leaves 2% of that wobble)
YAW_SMOOTH = 0.5
_ROTATIONS = ("Zrotation", "Xrotation", "Yrotation")


def in_place(motion: Motion, up: str | np.ndarray | None = None) -> Motion:
    """The clip without its horizontal travel: the pelvis stays over its first frame's position.

    Parameters
    ----------
    motion : Motion
    up : str or ndarray (3,), optional
        The clip's up axis where known; found from the clip when omitted.

    Returns
    -------
    Motion
        The same skeleton. The whole body is shifted, frame by frame, by the pelvis's horizontal
        travel since frame 0 (through the root's position channels, or those of the first joint
        above the pelvis that has them): the pelvis's height and every joint relative to the
        pelvis are unchanged.

    Raises
    ------
    ValueError
        No pelvis found.

    Examples
    --------
    >>> import numpy as np
    >>> from mocap_retarget import in_place, read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")  # Y-up, the root is the hips
    >>> still = in_place(walk).positions()
    >>> travel = np.ptp(walk.positions()[:, 0, [0, 2]], axis=0)  # metres along x and z
    >>> bool(travel.max() > 1), float(np.ptp(still[:, 0, [0, 2]], axis=0).max()) < 1e-12
    (True, True)
    """
    body = clip_body(motion, up)
    sk = motion.skeleton
    values = motion.values.copy()
    if motion.n_frames == 0:
        return Motion(sk, values, motion.frame_time)
    pos = motion.positions()
    drift = horizontal(pos[:, body.pelvis] - pos[0, body.pelvis], body.up)
    carrier = next((j for j in sk.path_to_root(body.pelvis)[::-1] if sk.has_position_channels(j)), None)
    if carrier is None:  # nothing carries a translation: the pelvis cannot travel
        return Motion(sk, values, motion.frame_time)
    t = motion.local_translations()[:, carrier]
    parent = int(sk.parents[carrier])
    if parent >= 0:  # the drift in the carrier's parent's frame
        drift = np.einsum("fba,fb->fa", motion.world_rotation(parent), drift)
    put_translation(values, sk, carrier, t - drift)
    return Motion(sk, values, motion.frame_time)


def facing(positions: np.ndarray, body: ClipBody, reference: np.ndarray, frame_time: float,
           smooth: float = YAW_SMOOTH) -> tuple[np.ndarray, np.ndarray]:
    """The body's yaw over the clip, from the hips' left-right axis.

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
    body : ClipBody
    reference : ndarray, shape (3,)
        The horizontal direction of yaw 0 (the left-right axis then).
    frame_time : float
    smooth : float
        Seconds: the Gaussian low-pass of the yaw (unwrapped), so it does not wobble with each step.

    Returns
    -------
    raw, smooth : ndarray, shape (F,)
        Radians about the up axis (right-handed), the hips' own and the low-passed one.

    Examples
    --------
    >>> import numpy as np
    >>> from mocap_retarget import read_bvh
    >>> from mocap_retarget.ops._body import clip_body
    >>> from mocap_retarget.ops.travel import facing
    >>> walk = read_bvh("data/table1_walk.bvh")  # walks straight along +z, facing it
    >>> raw, smooth = facing(walk.positions(), clip_body(walk), np.array([1.0, 0, 0]), walk.frame_time)
    >>> bool(np.degrees(np.abs(smooth)).max() < np.degrees(np.abs(raw)).max() < 15)
    True
    """
    left, right = body.hips
    axis = horizontal(positions[:, left] - positions[:, right], body.up)
    ref = horizontal(reference, body.up)
    ref = ref / np.linalg.norm(ref)
    raw = np.unwrap(np.arctan2(np.cross(ref, axis) @ body.up, axis @ ref))
    return raw, gaussian_smooth(raw, smooth / frame_time) if smooth > 0 else raw.copy()


def root_motion(motion: Motion, up: str | np.ndarray | None = None, smooth: float = YAW_SMOOTH,
                name: str = ROOT_NAME) -> Motion:
    """The travel and the facing moved onto a root joint on the floor, as game engines expect.

    Parameters
    ----------
    motion : Motion
    up : str or ndarray (3,), optional
        The clip's up axis where known; found from the clip when omitted.
    smooth : float
        Seconds: the low-pass of the root's yaw (:func:`facing`).
    name : str
        Name of the joint added above a root that is the hips (``Root``; ``Root_1``... if taken).

    Returns
    -------
    Motion
        The root at one height, the floor (the toes' lowest point over the clip), under the pelvis
        (its horizontal position on every frame), turned about the up axis with the body's facing
        (the hips' left-right axis, low-passed; yaw 0 where the hips lie as at rest). Where the
        skeleton's root is the hips (CMU, PyMO), a joint ``name`` is added above it, with position
        and rotation channels (the hips' OFFSET then their first frame's place over it); where a
        root above the pelvis stays still and a link below it carries the travel (Bandai's
        ``joint_Root`` over ``Hips``), that root carries it. The joint below the root that carries
        the body is re-expressed relative to it, so every joint under the pelvis keeps its world
        position.

    Raises
    ------
    ValueError
        No pelvis found.

    Examples
    --------
    >>> import numpy as np
    >>> from mocap_retarget import read_bvh, root_motion
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> game = root_motion(walk)
    >>> game.skeleton.names[:2], game.skeleton.channels[0]
    (['Root', 'Hips'], ('Xposition', 'Yposition', 'Zposition', 'Zrotation', 'Xrotation', 'Yrotation'))
    >>> before, after = walk.positions(), game.positions()
    >>> float(np.abs(after[:, 1:] - before).max()) < 1e-9  # the body where it was
    True
    >>> float(np.ptp(after[:, 0, 1])) < 1e-12  # the root at one height
    True
    """
    body = clip_body(motion, up)
    sk = motion.skeleton
    if motion.n_frames == 0:
        return motion.copy()
    pos = motion.positions()
    toes = pos[:, list(body.toes)] @ body.up
    floor = float(toes.min())
    rest = sk.rest_positions(motion.realised_offsets())
    reference = rest[body.hips[0]] - rest[body.hips[1]]
    if not body.stands or np.linalg.norm(horizontal(reference, body.up)) <= 0.5 * np.linalg.norm(reference):
        reference = pos[0, body.hips[0]] - pos[0, body.hips[1]]  # yaw 0: the first frame's facing
    _, yaw = facing(pos, body, reference, motion.frame_time, smooth)
    turn = _about(body.up, yaw)
    place = horizontal(pos[:, body.pelvis], body.up) + floor * body.up
    carrier = _carrier(motion, body)
    if carrier is not None:
        return _carried(motion, carrier, place, turn)
    out = _carried(_with_root(motion, name), 1, place, turn)
    offsets = out.skeleton.offsets.copy()  # the old root's rest where the first frame has it, over the new one
    offsets[1] = out.local_translations()[0, 1]
    return Motion(out.skeleton.with_offsets(offsets), out.values, out.frame_time)


def _about(up: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations (F, 3, 3) by ``angle`` (F,) radians about the unit axis ``up`` (Rodrigues)."""
    k = np.array([[0.0, -up[2], up[1]], [up[2], 0.0, -up[0]], [-up[1], up[0], 0.0]])
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _carrier(motion: Motion, body: ClipBody) -> int | None:
    """The joint below a root that stays still which carries the body's travel (Bandai's ``Hips``
    under ``joint_Root``), or None when the root itself is the hips or moves."""
    sk = motion.skeleton
    path = sk.path_to_root(body.pelvis)[::-1]  # root ... pelvis
    if len(path) < 2 or not _rotates_and_moves(sk, path[0]):
        return None
    moving = motion.moving_links()
    spread = np.ptp(motion.local_translations()[:, path[0]], axis=0).max() if motion.n_frames else 0.0
    scale = max(float(np.abs(sk.offsets).max()), 1e-12)
    if spread > 1e-6 * scale:  # the root travels itself
        return None
    below = [j for j in path[1:] if moving[j] and sk.has_position_channels(j)]
    return below[0] if below else None


def _rotates_and_moves(sk: Skeleton, j: int) -> bool:
    names = set(sk.channels[j])
    return set(POSITION_CHANNELS) <= names and len(sk.rotation_order(j)) == 3


def _with_root(motion: Motion, name: str) -> Motion:
    """``motion`` under a new root joint ``name`` at the origin (position and rotation channels,
    zero), its old root given position and rotation channels where it lacks them."""
    sk = motion.skeleton
    taken = set(sk.names)
    label, k = name, 0
    while label in taken:
        k += 1
        label = f"{name}_{k}"
    order = sk.rotation_order(0)
    rotations = tuple(f"{a}rotation" for a in order) if len(order) == 3 and len(set(order)) == 3 else _ROTATIONS
    old = tuple(sk.channels[0])
    if not sk.has_position_channels(0):
        old = POSITION_CHANNELS + old
    if len(sk.rotation_order(0)) != 3 or len(set(sk.rotation_order(0))) != 3:
        old = tuple(c for c in old if c.endswith("position")) + _ROTATIONS
    channels = [POSITION_CHANNELS + rotations, old] + list(sk.channels[1:])
    parents = np.concatenate(([-1], np.where(sk.parents < 0, 0, sk.parents + 1)))
    new = Skeleton([label] + list(sk.names), parents, np.vstack([np.zeros(3), sk.offsets]), channels,
                   {j + 1: e.copy() for j, e in sk.end_sites.items()})
    values = np.zeros((motion.n_frames, new.n_channels))
    start = int(new.channel_starts[1])
    if old == tuple(sk.channels[0]):
        values[:, start:] = motion.values
    else:
        if sk.n_joints > 1:
            values[:, int(new.channel_starts[2]):] = motion.values[:, int(sk.channel_starts[1]):]
        put_translation(values, new, 1, motion.local_translations()[:, 0])
        put_rotation(values, new, 1, motion.local_rotation(0))
    return Motion(new, values, motion.frame_time)


def _carried(motion: Motion, carrier: int, place: np.ndarray, turn: np.ndarray) -> Motion:
    """The root placed at ``place`` (F, 3) turned by ``turn`` (F, 3, 3); the joint ``carrier``
    below it re-expressed so that it keeps its world position and rotation."""
    sk = motion.skeleton
    G_carrier = motion.world_rotation(carrier)
    X_carrier = motion.positions()[:, carrier]
    values = motion.values.copy()
    put_translation(values, sk, 0, place)
    put_rotation(values, sk, 0, turn)
    moved = Motion(sk, values, motion.frame_time)
    parent = int(sk.parents[carrier])
    G_parent = moved.world_rotation(parent)
    X_parent = moved.positions()[:, parent]
    local_t = np.einsum("fba,fb->fa", G_parent, X_carrier - X_parent)
    local_r = np.swapaxes(G_parent, -1, -2) @ G_carrier
    put_translation(values, sk, carrier, local_t)
    put_rotation(values, sk, carrier, local_r)
    return Motion(sk, values, motion.frame_time)

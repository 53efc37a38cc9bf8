"""Stage 3, reference postures: the source's, and rotation copy's on the target skeleton.

Rotation copy (the source's rotation channels on the target's offsets, the root trajectory scaled
by the leg-length ratio) is what animators get without this method: it is both the baseline every
metric compares with (``--method copy``) and the reference the method starts from (anchors, the
warm start, placement and orientation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.kinematics import fk_positions
from ..core.motion import Motion, frame_blocks, run_blocks
from ..core.skeleton import POSITION_CHANNELS, Skeleton
from .analysis import SourceAnalysis

__all__ = ["Postures", "reference_postures", "copy_motion", "animated_translations"]


@dataclass
class Postures:
    """World positions of the source and of its rotation copy on the target.

    Attributes
    ----------
    source : ndarray, shape (F, J, 3)
        Forward kinematics of the source clip.
    copy : ndarray, shape (F, J, 3)
        Forward kinematics of the source's rotations on the target's offsets, moving links
        (roots, Bandai's ``Hips``) translated as the source's scaled by the leg ratio.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> from mocap_retarget import make_target
    >>> from mocap_retarget.rig.analysis import analyse
    >>> info = analyse(walk)
    >>> post = reference_postures(walk, info, make_target(walk, {"legs": 1.3}, analysis=info), 1.3)
    >>> post.source.shape, post.copy.shape
    ((360, 22, 3), (360, 22, 3))
    """

    source: np.ndarray
    copy: np.ndarray


def reference_postures(motion: Motion, info: SourceAnalysis, target: Skeleton, ratio: float,
                       n_jobs: int = 1) -> Postures:
    """Forward kinematics of the source and of rotation copy, block by block.

    Parameters
    ----------
    motion : Motion
        The source clip (F frames, J joints).
    info : SourceAnalysis
    target : Skeleton
        Same joints as the source, the target's offsets.
    ratio : float
        Target / source leg length: the scale of the moving links' translations.
    n_jobs : int
        Threads running the frame blocks (the results do not depend on it).

    Returns
    -------
    Postures
        No (F, J, 3, 3) array of rotations is kept: each block's rotations serve both.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> from mocap_retarget.rig.analysis import analyse
    >>> info = analyse(walk)
    >>> same = reference_postures(walk, info, walk.skeleton, 1.0)  # onto itself: the copy is the source
    >>> bool(abs(same.copy - same.source).max() < 1e-9)
    True
    """
    sk = motion.skeleton
    F, J = motion.n_frames, sk.n_joints
    static = info.bones
    src_pos, copy_pos = np.empty((F, J, 3)), np.empty((F, J, 3))

    def fk_block(a, b):
        r = motion.local_rotations(a, b)
        src_t = motion.local_translations(start=a, stop=b)
        src_pos[a:b] = fk_positions(sk.parents, r, src_t)
        copy_t = src_t.copy()
        copy_t[:, static] = target.offsets[static]
        copy_t[:, info.moving] *= ratio
        if info.animated is not None:
            copy_t[:, info.animated] = animated_translations(src_t[:, info.animated], info, target)
        copy_pos[a:b] = fk_positions(sk.parents, r, copy_t)

    run_blocks(fk_block, frame_blocks(F, J, n_jobs=n_jobs), n_jobs)
    return Postures(src_pos, copy_pos)


def copy_motion(motion: Motion, info: SourceAnalysis, target: Skeleton, ratio: float) -> Motion:
    """Rotation copy as a clip: the source's channel values on the target skeleton.

    Rotation channels are kept; position channels of moving links (the root, Bandai's ``Hips``)
    are scaled by ``ratio``, those of animated bones follow the source's, scaled as their bone
    (:func:`animated_translations`), the others restate the target's offsets.

    Returns
    -------
    Motion
        On ``target``, with the source's frames and frame time.

    Examples
    --------
    >>> from mocap_retarget import read_bvh
    >>> walk = read_bvh("data/table1_walk.bvh")
    >>> from mocap_retarget import make_target
    >>> from mocap_retarget.rig.analysis import analyse
    >>> info = analyse(walk)
    >>> tall = make_target(walk, {"legs": 1.3}, analysis=info)
    >>> copy = copy_motion(walk, info, tall, 1.3)
    >>> copy.skeleton is tall, copy.values.shape == walk.values.shape
    (True, True)
    """
    values = motion.values.copy()
    sk = motion.skeleton
    for j in range(sk.n_joints):
        cols = sk.channel_columns(j)
        for axis, name in enumerate(POSITION_CHANNELS):
            if name in cols:
                if info.moving[j]:
                    values[:, cols[name]] *= ratio
                else:
                    values[:, cols[name]] = target.offsets[j, axis]
    if info.animated is not None:
        joints = np.flatnonzero(info.animated)
        moved = animated_translations(motion.local_translations()[:, joints], info, target)
        for i, j in enumerate(joints):
            cols = sk.channel_columns(int(j))
            for axis, name in enumerate(POSITION_CHANNELS):
                if name in cols:
                    values[:, cols[name]] = moved[:, i, axis]
    return Motion(target, values, motion.frame_time)


def animated_translations(src_t: np.ndarray, info: SourceAnalysis, target: Skeleton) -> np.ndarray:
    """The target's translations of the bones the source animates (``info.animated``).

    Each frame's departure from the source's realised offset is scaled as the bone is (target
    over source length) and added to the target's offset: a bone scaled by s gets s times each
    frame's source translation, so a uniform scale scales every translation of the clip.

    Parameters
    ----------
    src_t : ndarray, shape (F, k, 3)
        The source's local translations of the k animated joints (in ``info.animated`` order).
    info : SourceAnalysis
    target : Skeleton
        Same joints as the source, the target's offsets.

    Returns
    -------
    ndarray, shape (F, k, 3)

    Examples
    --------
    >>> import numpy as np
    >>> from mocap_retarget import Skeleton
    >>> from mocap_retarget.rig.analysis import SourceAnalysis
    >>> sk = Skeleton(["root", "tip"], np.array([-1, 0]), np.array([[0.0, 0, 0], [0, 1, 0]]),
    ...               [["Xposition", "Yposition", "Zposition"], ["Xposition", "Yposition", "Zposition"]])
    >>> info = SourceAnalysis(sk.offsets, np.array([False, True]), np.array([True, False]), None,
    ...                       animated=np.array([False, True]))
    >>> twice = Skeleton(sk.names, sk.parents, 2 * sk.offsets, sk.channels)
    >>> src_t = np.array([[[0.0, 1.0, 0.0]], [[0.0, 1.1, 0.1]]])  # (F=2, k=1, 3): the bone moves
    >>> animated_translations(src_t, info, twice)[:, 0].round(6).tolist()
    [[0.0, 2.0, 0.0], [0.0, 2.2, 0.2]]
    """
    joints = np.flatnonzero(info.animated)
    off, toff = info.offsets[joints], target.offsets[joints]
    ls, lt = np.linalg.norm(off, axis=1), np.linalg.norm(toff, axis=1)
    s = np.divide(lt, ls, out=np.ones_like(ls), where=ls > 0)
    return toff + s[:, None] * (src_t - off)

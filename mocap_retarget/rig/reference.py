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

__all__ = ["Postures", "reference_postures", "copy_motion"]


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
    src_t_local = motion.local_translations()
    static = info.bones
    src_pos, copy_pos = np.empty((F, J, 3)), np.empty((F, J, 3))

    def fk_block(a, b):
        r = motion.local_rotations(a, b)
        src_pos[a:b] = fk_positions(sk.parents, r, src_t_local[a:b])
        copy_t = src_t_local[a:b].copy()
        copy_t[:, static] = target.offsets[static]
        copy_t[:, info.moving] *= ratio
        copy_pos[a:b] = fk_positions(sk.parents, r, copy_t)

    run_blocks(fk_block, frame_blocks(F, J, n_jobs=n_jobs), n_jobs)
    return Postures(src_pos, copy_pos)


def copy_motion(motion: Motion, info: SourceAnalysis, target: Skeleton, ratio: float) -> Motion:
    """Rotation copy as a clip: the source's channel values on the target skeleton.

    Rotation channels are kept; position channels of moving links (the root, Bandai's ``Hips``)
    are scaled by ``ratio``, the others restate the target's offsets.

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
    return Motion(target, values, motion.frame_time)

"""Stage 9, channel values: the fitted rotations and translations as the output's BVH channels.

Euler angles are written in each joint's rotation order, nearest to the source's values (no
360-degree jumps). In ``positions`` mode every joint carries its solved position in position
channels (in its parent's frame as the written rotations give it), so forward kinematics of the
file gives the solved positions exactly.
"""

from __future__ import annotations

import numpy as np

from ..core.kinematics import channel_angles, forward_kinematics
from ..core.motion import Motion, frame_blocks, run_blocks
from ..core.skeleton import POSITION_CHANNELS, Skeleton

__all__ = ["channel_values", "put_angles", "put_translations"]


def channel_values(fitted, reference: Motion, solved: np.ndarray, *, mode: str, body: int,
                   shift: np.ndarray | None = None, n_jobs: int = 1) -> Motion:
    """The output clip.

    Parameters
    ----------
    fitted : Fitted
        From :func:`~mocap_retarget.method.fit.fit_target` (and the foot stage).
    reference : Motion
        Rotation copy on the target skeleton (Euler branches, frame time).
    solved : ndarray, shape (F, J, 3), or None
        The solved positions (read again in ``positions`` mode and for moving links; None where
        neither is).
    mode : {'rotations', 'positions'}
    body : int
        The joint whose translation carries the body.
    shift : ndarray, shape (F, 3), optional
        World shift the foot stage gave the body (added to ``solved`` where it is read).
    n_jobs : int
        Threads writing the angles block by block.

    Returns
    -------
    Motion
        On the output skeleton, the source's frames and frame time.
    """
    sk = reference.skeleton
    F, J = reference.n_frames, sk.n_joints
    values, out_sk, keep, local_k = fitted.values, fitted.skeleton, fitted.kept, fitted.local
    if shift is not None and (mode == "positions" or fitted.moving_links):  # the solution is read again
        solved = solved.copy()
        solved[:, sk.subtree(body)] += shift[:, None, :]
    blocks = frame_blocks(F, J, n_jobs=n_jobs)
    run_blocks(lambda a, b: put_angles(values, out_sk, reference, keep, local_k[a:b], a, b), blocks, n_jobs)
    put_translations(values, out_sk, fitted.translations)
    written = Motion(out_sk, values, reference.frame_time)  # (a view of the values as written so far)
    if mode == "positions":
        for a, b in blocks:  # the parents' world rotations as the written angles give them
            w_r, _ = forward_kinematics(sk.parents, _written_rotations(written, a, b), fitted.translations.block(a, b))
            for j in range(J):
                p = sk.parents[j]
                t = solved[a:b, j] if p < 0 else np.einsum("fba,fb->fa", w_r[:, p], solved[a:b, j] - solved[a:b, p])
                cols = out_sk.channel_columns(j)
                for axis, name in enumerate(POSITION_CHANNELS):
                    values[a:b, cols[name]] = t[:, axis]
    else:
        # moving links were fitted with the rotations as computed; refresh with those written
        # (the parent's world rotation from the written angles, along its path only)
        for j in fitted.moving_links:
            p = sk.parents[j]
            t = np.einsum("fba,fb->fa", written.world_rotation(p), solved[:, j] - solved[:, p])
            cols = out_sk.channel_columns(j)
            for axis, name in enumerate(POSITION_CHANNELS):
                if name in cols:
                    values[:, cols[name]] = t[:, axis]
    return Motion(out_sk, values, reference.frame_time)


def _angles(matrices: np.ndarray, order: str, near: np.ndarray) -> np.ndarray:
    """Euler angles for a joint's rotation channels, near the source's values."""
    return channel_angles(matrices, order, near=near)


def put_angles(values: np.ndarray, out_sk: Skeleton, reference: Motion, joints, rotations: np.ndarray,
               a: int, b: int) -> None:
    """Write the Euler angles of ``joints`` for frames ``a:b`` into ``values`` (F, C).

    ``rotations`` (b - a, len(joints), 3, 3) are their local rotations; the angles are those
    nearest to the reference clip's values (continuous curves)."""
    ref = reference.skeleton
    for i, j in enumerate(joints):
        order = ref.rotation_order(j)
        if not order:
            continue
        ang = _angles(rotations[:, i], order, reference.rotation_angles(j, a, b))
        cols = out_sk.channel_columns(j)
        for k, axis in enumerate(order):
            values[a:b, cols[axis + "rotation"]] = ang[:, k]


def put_translations(values: np.ndarray, out_sk: Skeleton, trans) -> None:
    """Write the local translations (F, J, 3) (an array or a :class:`~.fit.Translations`) into the
    position channels of ``values``."""
    for j in range(out_sk.n_joints):
        cols = out_sk.channel_columns(j)
        t = None
        for axis, name in enumerate(POSITION_CHANNELS):
            if name in cols:
                if t is None:
                    t = trans[:, j] if isinstance(trans, np.ndarray) else trans.column(j)
                values[:, cols[name]] = t[:, axis]


def _written_rotations(written: Motion, a: int, b: int) -> np.ndarray:
    """Local rotations (b - a, J, 3, 3) of frames a:b as the written angles give them."""
    out = np.empty((b - a, written.skeleton.n_joints, 3, 3))
    for j in range(written.skeleton.n_joints):
        out[:, j] = written.local_rotation(j, a, b)
    return out

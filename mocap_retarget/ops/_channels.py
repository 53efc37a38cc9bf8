"""Writing local rotations and translations back into a clip's channel values."""

from __future__ import annotations

import numpy as np

from ..core.kinematics import channel_angles
from ..core.skeleton import POSITION_CHANNELS, Skeleton


def put_rotation(values: np.ndarray, sk: Skeleton, joint: int, rotations: np.ndarray,
                 near: np.ndarray | None = None) -> None:
    """Write joint ``joint``'s local rotations (F, 3, 3) into its rotation channels of ``values``
    (F, C): nearest to ``near`` (F, k) where given, else continuous over the frames and frame 0
    nearest the joint's own first value. A joint without rotation channels is left as it is."""
    order = sk.rotation_order(joint)
    if not order or rotations.shape[0] == 0:
        return
    cols = sk.rotation_columns(joint)
    values[:, cols] = channel_angles(rotations, order, near=near,
                                     reference=None if near is not None else values[0, cols])


def put_translation(values: np.ndarray, sk: Skeleton, joint: int, translations: np.ndarray) -> None:
    """Write joint ``joint``'s local translations (F, 3) into its position channels of ``values``
    (the components it has no channel for stay its OFFSET's)."""
    for name, col in sk.channel_columns(joint).items():
        if name in POSITION_CHANNELS:
            values[:, col] = translations[:, POSITION_CHANNELS.index(name)]

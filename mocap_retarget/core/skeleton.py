"""Skeleton trees: joints, parents, offsets, channel layouts, End Sites.

Body parts (legs, arms, spine, head, found from the tree and a pose) are in :mod:`mocap_retarget.rig.body`.

A :class:`Skeleton` is the HIERARCHY part of a BVH file. Joints are stored in file order
(depth first), so ``parents[j] < j`` for every non-root joint and the root is joint 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
CHANNEL_NAMES = POSITION_CHANNELS + ROTATION_CHANNELS
_CANONICAL = {name.lower(): name for name in CHANNEL_NAMES}


def canonical_channel(name: str) -> str | None:
    """Return the canonical spelling of a BVH channel name, or None if it is not one."""
    return _CANONICAL.get(name.lower())


@dataclass(eq=False)
class Skeleton:
    """A joint tree as written in a BVH HIERARCHY section.

    Attributes
    ----------
    names : list of str, length J
        Joint names, unique, in file (depth-first) order.
    parents : ndarray, shape (J,), int
        Parent index of each joint, -1 for the root; ``parents[j] < j``.
    offsets : ndarray, shape (J, 3), float64
        OFFSET of each joint in its parent's frame, as written.
    channels : list of tuple of str, length J
        The CHANNELS of each joint, canonical names, in file order.
    end_sites : dict of int to ndarray, shape (3,)
        OFFSET of the End Site of each joint that has one.

    Examples
    --------
    >>> from mocap_retarget import Skeleton
    >>> leg = Skeleton(["Hips", "Knee", "Ankle"], [-1, 0, 1], [[0, 90, 0], [0, -45, 0], [0, -40, 0]],
    ...                [("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"),
    ...                 ("Zrotation", "Xrotation", "Yrotation"), ("Zrotation", "Xrotation", "Yrotation")])
    >>> leg.n_joints, leg.n_channels, leg.rotation_order(1)
    (3, 12, 'ZXY')
    >>> leg.bone_lengths().tolist()
    [0.0, 45.0, 40.0]
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    channels: list[tuple[str, ...]]
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.parents = np.asarray(self.parents, dtype=np.int64)
        self.offsets = np.asarray(self.offsets, dtype=np.float64).reshape(-1, 3)
        self.channels = [tuple(c) for c in self.channels]
        self.end_sites = {int(k): np.asarray(v, dtype=np.float64).reshape(3)
                          for k, v in self.end_sites.items()}
        counts = np.array([len(c) for c in self.channels], dtype=np.int64)
        self.channel_starts = np.concatenate(([0], np.cumsum(counts)[:-1])).astype(np.int64)
        self._index = {name: j for j, name in enumerate(self.names)}

    # -- structure -----------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        """Number of joints J (End Sites excluded)."""
        return len(self.names)

    @property
    def n_channels(self) -> int:
        """Number of motion values per frame C."""
        return int(sum(len(c) for c in self.channels))

    def index(self, name: str) -> int:
        """Index of the joint called ``name`` (KeyError if absent)."""
        return self._index[name]

    def children(self, j: int) -> list[int]:
        """Indices of the children of joint ``j``."""
        return [int(c) for c in np.flatnonzero(self.parents == j)]

    def depth(self) -> np.ndarray:
        """Number of bones between each joint and its root, shape (J,)."""
        depth = np.zeros(self.n_joints, dtype=np.int64)
        for j in range(1, self.n_joints):
            if self.parents[j] >= 0:
                depth[j] = depth[self.parents[j]] + 1
        return depth

    def subtree(self, j: int) -> list[int]:
        """Joint ``j`` and all its descendants, in file order."""
        inside = np.zeros(self.n_joints, dtype=bool)
        inside[j] = True
        for k in range(j + 1, self.n_joints):
            p = self.parents[k]
            if p >= 0 and inside[p]:
                inside[k] = True
        return [int(k) for k in np.flatnonzero(inside)]

    def path_to_root(self, j: int) -> list[int]:
        """Joints from ``j`` up to its root, ``j`` first."""
        out = [j]
        while self.parents[out[-1]] >= 0:
            out.append(int(self.parents[out[-1]]))
        return out

    # -- channels --------------------------------------------------------------------
    def channel_columns(self, j: int) -> dict[str, int]:
        """Map each channel name of joint ``j`` to its column in the motion values."""
        start = int(self.channel_starts[j])
        return {name: start + i for i, name in enumerate(self.channels[j])}

    def rotation_order(self, j: int) -> str:
        """Rotation axes of joint ``j`` in CHANNELS order, e.g. ``"ZXY"`` ('' if none)."""
        return "".join(c[0] for c in self.channels[j] if c.endswith("rotation"))

    def rotation_columns(self, j: int) -> list[int]:
        """Columns of joint ``j``'s rotation channels in the motion values, in CHANNELS order."""
        return [c for n, c in self.channel_columns(j).items() if n.endswith("rotation")]

    def has_position_channels(self, j: int) -> bool:
        return any(c.endswith("position") for c in self.channels[j])

    # -- geometry --------------------------------------------------------------------
    def bone_lengths(self, offsets: np.ndarray | None = None) -> np.ndarray:
        """Length of the bone that ends at each joint, shape (J,); 0 for roots.

        Parameters
        ----------
        offsets : ndarray, shape (J, 3), optional
            Offsets to measure instead of ``self.offsets``.
        """
        off = self.offsets if offsets is None else offsets
        lengths = np.linalg.norm(off, axis=-1)
        lengths[self.parents < 0] = 0.0
        return lengths

    def rest_positions(self, offsets: np.ndarray | None = None) -> np.ndarray:
        """World positions with every rotation zero, shape (J, 3)."""
        off = self.offsets if offsets is None else offsets
        pos = np.zeros((self.n_joints, 3))
        for j in range(self.n_joints):
            p = self.parents[j]
            pos[j] = off[j] if p < 0 else pos[p] + off[j]
        return pos

    def with_offsets(self, offsets: np.ndarray) -> "Skeleton":
        """A copy of this skeleton with other joint offsets (End Sites kept)."""
        return Skeleton(list(self.names), self.parents.copy(), np.array(offsets, dtype=np.float64),
                        list(self.channels), {k: v.copy() for k, v in self.end_sites.items()})

    def with_channels(self, channels: list[tuple[str, ...]]) -> "Skeleton":
        """A copy of this skeleton with another channel layout."""
        return Skeleton(list(self.names), self.parents.copy(), self.offsets.copy(), list(channels),
                        {k: v.copy() for k, v in self.end_sites.items()})

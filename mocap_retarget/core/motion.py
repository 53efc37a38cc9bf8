"""The :class:`Motion`: a skeleton, its channel values over time and the frame time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import _AXIS, _compiled, _matmul, euler_to_matrix, fk_positions, forward_kinematics
from .skeleton import Skeleton

_POS_AXIS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}
#: bytes of (n, J, 3, 3) rotations per block of :func:`frame_blocks`
BLOCK_BYTES = 4 << 20
#: fewest frames in a block: the compiled kernels run on 256 frames or more (numpy below, which
#: agrees only to rounding), so a clip of 256 frames or more has no block below that
MIN_BLOCK = 256


def frame_blocks(n_frames: int, n_joints: int, block_bytes: int | None = None,
                 n_jobs: int = 1) -> list[tuple[int, int]]:
    """Consecutive frame ranges [a, b) whose (b - a, J, 3, 3) rotations take about ``block_bytes``.

    Stages that need per-frame rotation matrices only for a while (forward kinematics from the
    channel values, the rotation fit's reference) run block by block, so that a long clip never
    holds an (F, J, 3, 3) array of them: the memory is reused from block to block (a fresh page
    costs a page fault, and on a virtual machine much more the first time), and the cost per
    frame does not grow with the clip. With ``n_jobs`` blocks in flight at once (threads of
    :func:`run_blocks`), each takes ``block_bytes / n_jobs``, and a clip of ``n_jobs * MIN_BLOCK``
    frames or more has at least ``n_jobs`` blocks.
    """
    jobs = max(int(n_jobs), 1)
    n = (BLOCK_BYTES if block_bytes is None else block_bytes) // jobs // max(72 * n_joints, 1)
    n = max(MIN_BLOCK, min(n, -(-n_frames // jobs)))  # at least one block per thread
    starts = list(range(0, n_frames, n)) or [0]
    if len(starts) > 1 and n_frames - starts[-1] < MIN_BLOCK:
        starts.pop()  # a short last block joins the one before: every block takes the compiled
    return [(a, b) for a, b in zip(starts, starts[1:] + [n_frames])]  # kernels if the clip does


def run_blocks(fn, blocks: list[tuple[int, int]], n_jobs: int = 1) -> None:
    """Call ``fn(a, b)`` for every frame block, in up to ``n_jobs`` threads.

    The blocks must be independent (each writes its own frames). The compiled kernels release
    the GIL, so two threads use two cores; an exception of any block is raised here.
    """
    if n_jobs <= 1 or len(blocks) <= 1:
        for a, b in blocks:
            fn(a, b)
        return
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(min(int(n_jobs), len(blocks))) as ex:
        for _ in ex.map(lambda ab: fn(*ab), blocks):
            pass


def _one_order(sk: Skeleton) -> tuple[str, np.ndarray] | None:
    """The rotation order every joint's channels share and their columns (J, k), or None (mixed
    orders, or a joint without its own rotation channels)."""
    orders = {sk.rotation_order(j) for j in range(sk.n_joints)}
    if len(orders) != 1:
        return None
    order = orders.pop()
    cols = [sk.rotation_columns(j) for j in range(sk.n_joints)]
    if not order or any(len(c) != len(order) for c in cols):
        return None
    return order, np.array(cols)


@dataclass(eq=False)
class Motion:
    """A BVH clip.

    Attributes
    ----------
    skeleton : Skeleton
    values : ndarray, shape (F, C), float64
        Channel values of every frame, columns in the skeleton's CHANNELS order.
    frame_time : float
        Seconds per frame.

    Examples
    --------
    >>> import numpy as np
    >>> from mocap_retarget import Motion, Skeleton
    >>> arm = Skeleton(["shoulder", "elbow"], [-1, 0], [[0, 0, 0], [1, 0, 0]],
    ...                [("Zrotation",), ("Zrotation",)], {1: np.array([1.0, 0, 0])})
    >>> clip = Motion(arm, [[0.0, 0.0], [90.0, 0.0]], frame_time=1 / 30)
    >>> clip.positions()[1].round(6)  # world positions (F, J, 3): the arm turned up
    array([[0., 0., 0.],
           [0., 1., 0.]])
    """

    skeleton: Skeleton
    values: np.ndarray
    frame_time: float

    def __post_init__(self) -> None:
        values = np.asarray(self.values, dtype=np.float64)
        C = self.skeleton.n_channels
        if C == 0:  # no channels: (F, 0), F from the given shape (reshape(-1, 0) is ambiguous)
            self.values = values.reshape(values.shape[0] if values.ndim == 2 else 0, 0)
        else:
            self.values = values.reshape(-1, C)
        self.frame_time = float(self.frame_time)

    @property
    def n_frames(self) -> int:
        """Number of frames F."""
        return int(self.values.shape[0])

    @property
    def frame_rate(self) -> float:
        return 1.0 / self.frame_time

    # -- channel access ----------------------------------------------------------------
    def rotation_angles(self, j: int, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Rotation channel values of joint ``j`` in CHANNELS order for frames ``start:stop``
        (default all), shape (F, k) degrees."""
        return self.values[start:stop, self.skeleton.rotation_columns(j)]

    def local_translations(self, offsets: np.ndarray | None = None, start: int = 0,
                           stop: int | None = None) -> np.ndarray:
        """Local translation of every joint: OFFSET with position channels replacing it, for
        frames ``start:stop`` (default all).

        Returns
        -------
        ndarray, shape (F, J, 3)
        """
        sk = self.skeleton
        off = sk.offsets if offsets is None else offsets
        values = self.values[start:stop]
        t = np.broadcast_to(off, (values.shape[0], sk.n_joints, 3)).copy()
        for j in range(sk.n_joints):
            for name, col in sk.channel_columns(j).items():
                if name in _POS_AXIS:
                    t[:, j, _POS_AXIS[name]] = values[:, col]
        return t

    def local_rotations(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Local rotation matrices of frames ``start:stop`` (default all), shape (F, J, 3, 3)."""
        sk = self.skeleton
        values = self.values[start:stop]
        shared = _one_order(sk)
        if shared is not None:  # one order for all: no copy
            order, cols = shared
            fast = _compiled(values.shape[0] * sk.n_joints)  # where euler_to_matrix compiles
            if fast is not None:  # straight from the channels, the same matrices
                return fast.rotations_from_channels(values, cols, np.array([_AXIS[a] for a in order]))
            return euler_to_matrix(values[:, cols], order)
        by_order: dict[str, list[int]] = {}
        for j in range(sk.n_joints):
            by_order.setdefault(sk.rotation_order(j), []).append(j)
        out = np.empty((values.shape[0], sk.n_joints, 3, 3))
        for order, joints in by_order.items():
            if not order:
                out[:, joints] = np.eye(3)
                continue
            cols = [sk.rotation_columns(j) for j in joints]
            angles = values[:, np.array(cols)]  # (F, len(joints), k)
            out[:, joints] = euler_to_matrix(angles, order)
        return out

    def local_rotation(self, joint: int, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Local rotation of one joint over frames ``start:stop``, shape (F, 3, 3) (identity
        without rotation channels)."""
        order = self.skeleton.rotation_order(joint)
        if not order:
            return np.broadcast_to(np.eye(3), (self.values[start:stop].shape[0], 3, 3)).copy()
        return euler_to_matrix(self.rotation_angles(joint, start, stop), order)

    def world_rotation(self, joint: int, start: int = 0, stop: int | None = None) -> np.ndarray:
        """World rotation of one joint over frames ``start:stop``, shape (F, 3, 3).

        Only the rotations of the joints from the root down to ``joint`` are computed (the
        product of the local rotations along that path), not those of the whole skeleton.
        """
        sk = self.skeleton
        out = None
        for j in sk.path_to_root(int(joint))[::-1]:
            if not sk.rotation_order(j):  # identity: skipped
                continue
            r = self.local_rotation(j, start, stop)
            out = r if out is None else _matmul(out, r)
        return self.local_rotation(joint, start, stop) if out is None else out

    def world(self) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (F, J, 3, 3) and positions (F, J, 3) of every joint."""
        return forward_kinematics(self.skeleton.parents, self.local_rotations(), self.local_translations())

    def world_by_joint(self, n_jobs: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`world` with the rotations joint-major: (J, F, 3, 3), each joint's frames
        contiguous, and the positions (F, J, 3). Where every joint has the same rotation channels
        (as :meth:`local_rotations`' fast path asks) and the kernels are loaded, straight from the
        channels (no (F, J, 3, 3) array of local rotations, no copy), in up to ``n_jobs`` threads
        over frames; the same numbers either way."""
        sk = self.skeleton
        shared = _one_order(sk)
        fast = _compiled(self.n_frames * sk.n_joints) if shared is not None else None
        if fast is not None:
            order, cols = shared
            return fast.world_by_joint(sk.parents, self.values, cols, np.array([_AXIS[a] for a in order]),
                                       self.local_translations(), n_jobs=n_jobs)
        w, p = self.world()
        return np.ascontiguousarray(np.swapaxes(w, 0, 1)), p

    def positions(self) -> np.ndarray:
        """World positions of every joint, shape (F, J, 3), computed block by block (no
        (F, J, 3, 3) array)."""
        sk = self.skeleton
        t = self.local_translations()
        blocks = frame_blocks(self.n_frames, sk.n_joints)
        if len(blocks) == 1:
            return fk_positions(sk.parents, self.local_rotations(), t)
        out = np.empty((self.n_frames, sk.n_joints, 3))
        for a, b in blocks:
            out[a:b] = fk_positions(sk.parents, self.local_rotations(a, b), t[a:b])
        return out

    def end_site_positions(self) -> dict[int, np.ndarray]:
        """World positions of the End Sites, joint index -> (F, 3)."""
        rot, pos = self.world()
        return {j: pos[:, j] + rot[:, j] @ off for j, off in self.skeleton.end_sites.items()}

    # -- what the motion realises ----------------------------------------------------------
    def moving_links(self, rtol: float = 1e-6) -> np.ndarray:
        """Joints whose local translation changes over the clip, shape (J,) bool.

        The root always counts as moving. A non-root joint whose position channels vary is not
        joined to its parent by a bone where no joint above it varies (Bandai's ``Hips`` under a
        static ``joint_Root``) or where its length changes by more than 25%; below a moving joint,
        a varying link of nearly constant length is a bone (a positions-mode output).
        """
        sk = self.skeleton
        moving = sk.parents < 0
        if self.n_frames == 0:
            return moving
        scale = max(float(np.abs(sk.offsets).max()), 1e-12)
        # only joints with position channels can vary: look at those alone (cheap on long clips)
        with_pos = [j for j in range(sk.n_joints) if sk.has_position_channels(j)]
        varying = np.zeros(sk.n_joints, dtype=bool)
        stretchy = np.zeros(sk.n_joints, dtype=bool)
        if with_pos:
            # the spread of each position column first; lengths only for the joints that vary
            cols = {j: {_POS_AXIS[n]: c for n, c in sk.channel_columns(j).items() if n in _POS_AXIS}
                    for j in with_pos}
            # (one pass each over the position columns alone: a clip's rotations are most of it)
            pos_cols = sorted({c for by_axis in cols.values() for c in by_axis.values()})
            sub = self.values[:, pos_cols]
            col_spread = dict(zip(pos_cols, sub.max(axis=0) - sub.min(axis=0)))
            limit = rtol * max(scale, 1.0)
            for j in with_pos:
                varying[j] = max(col_spread[c] for c in cols[j].values()) > limit
            for j in np.flatnonzero(varying):
                t = np.broadcast_to(sk.offsets[j], (self.n_frames, 3)).copy()
                for axis, c in cols[j].items():
                    t[:, axis] = self.values[:, c]
                length = np.linalg.norm(t, axis=-1)
                stretchy[j] = np.ptp(length) > 0.25 * max(length.mean(), 1e-12)
        # A varying translation is a free link where it carries the body: below a root (and
        # links) that stay still, as Bandai's Hips. Below a joint that moves, a varying link of
        # nearly constant length is a bone whose length the file does not keep exactly (our
        # own positions-mode output, fed back as a source); one that stretches freely is not.
        for j in range(sk.n_joints):
            p = sk.parents[j]
            if p >= 0 and varying[j] and (not varying[sk.path_to_root(p)].any() or stretchy[j]):
                moving[j] = True
        return moving

    def realised_offsets(self) -> np.ndarray:
        """Offsets as the motion realises them, shape (J, 3).

        Constant position channels replace the OFFSET (the first frame's value is used).
        """
        if self.n_frames == 0:
            return self.skeleton.offsets.copy()
        return Motion(self.skeleton, self.values[:1], self.frame_time).local_translations()[0]

    def copy(self) -> "Motion":
        return Motion(self.skeleton, self.values.copy(), self.frame_time)

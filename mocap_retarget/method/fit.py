"""Stage 7, fit rotations: local rotations on the target skeleton that follow the solved positions.

Each joint keeps the source's twist and is turned by the smallest rotation pointing its bone at
the solved child position (several children: a weighted Wahba fit), so bone lengths are exact by
construction. The fit runs block by block from the source's rotations; the joints nothing needs
afterwards go straight to Euler angles, and only the rotations the later stages read are kept
(the legs, feet and their ancestors for the foot stage, the moving links' parents; every joint in
``positions`` mode), so a long clip never holds an (F, J, 3, 3) array in ``rotations`` mode.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.kinematics import fit_children, fit_rotations, world_rotation
from ..core.motion import Motion, frame_blocks, run_blocks
from ..core.skeleton import POSITION_CHANNELS, Skeleton
from ..rig.analysis import SourceAnalysis
from .channels import put_angles

__all__ = ["Fitted", "Translations", "fit_target", "sub_tree", "body_joint", "output_skeleton"]


class Translations:
    """Local translations of a clip, (F, J, 3), stored as the skeleton's offsets and the (F, 3)
    columns of the joints whose translation varies (roots, moving links): never an (F, J, 3)
    array of offsets repeated.

    Parameters
    ----------
    offsets : ndarray, shape (J, 3)
    n_frames : int

    Examples
    --------
    >>> import numpy as np
    >>> t = Translations(np.array([[0.0, 1, 0], [0, 2, 0]]), 3)
    >>> t.set(0, np.arange(9.0).reshape(3, 3))
    >>> t.block(1, 3)[:, :, 1].tolist()  # frames 1 and 2: the root's column, the offset
    [[4.0, 2.0], [7.0, 2.0]]
    >>> t.joints([1]).shape
    (3, 1, 3)
    """

    def __init__(self, offsets: np.ndarray, n_frames: int):
        self.offsets = np.asarray(offsets, dtype=np.float64)
        self.n_frames = int(n_frames)
        self.varying: dict[int, np.ndarray] = {}

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.n_frames, self.offsets.shape[0], 3)

    def set(self, joint: int, values: np.ndarray) -> None:
        """Give ``joint`` its own translations, (F, 3) (copied)."""
        self.varying[int(joint)] = np.array(np.broadcast_to(values, (self.n_frames, 3)), dtype=np.float64)

    def add(self, joint: int, delta: np.ndarray) -> None:
        """Add ``delta`` (F, 3) to ``joint``'s translations, in place."""
        j = int(joint)
        if j not in self.varying:
            self.set(j, self.offsets[j])
        self.varying[j] += delta

    def column(self, joint: int) -> np.ndarray:
        """Translations of one joint, (F, 3) (a read-only view of its offset where it varies not)."""
        j = int(joint)
        return self.varying[j] if j in self.varying else np.broadcast_to(self.offsets[j], (self.n_frames, 3))

    def block(self, a: int, b: int) -> np.ndarray:
        """Every joint's translations over frames a:b, (b - a, J, 3) (a new array)."""
        n = max(0, min(b, self.n_frames) - a)
        out = np.broadcast_to(self.offsets, (n, self.offsets.shape[0], 3)).copy()
        for j, v in self.varying.items():
            out[:, j] = v[a:a + n]
        return out

    def joints(self, joints) -> np.ndarray:
        """Translations of ``joints`` (k,) over the clip, (F, k, 3) (a new array)."""
        joints = [int(j) for j in joints]
        out = np.broadcast_to(self.offsets[joints], (self.n_frames, len(joints), 3)).copy()
        for i, j in enumerate(joints):
            if j in self.varying:
                out[:, i] = self.varying[j]
        return out

    def full(self) -> np.ndarray:
        """Every joint's translations over the clip, (F, J, 3)."""
        return self.block(0, self.n_frames)


@dataclass
class Fitted:
    """The fitted clip, before the foot stage and the channel writer.

    Attributes
    ----------
    skeleton : Skeleton
        The output skeleton (the target's, with the channel layout of the mode).
    values : ndarray, shape (F, C)
        Channel values; the angles of the joints not in ``kept`` are written already.
    kept : ndarray, shape (k,), int
        Joints whose local rotations are kept (sorted: every kept joint's ancestors are kept).
    index : ndarray, shape (J,), int
        Position of each joint in ``kept`` (-1 if not kept).
    kept_parents : ndarray, shape (k,), int
        Parents of the kept joints, as positions in ``kept``.
    local : ndarray, shape (F, k, 3, 3)
        Local rotations of the kept joints.
    translations : Translations
        Local translations, (F, J, 3): the target's offsets on bones (rotation copy's on bones the
        source animates), roots and moving links as solved (only those are stored per frame).
    moving_links : list of int
        Non-root joints whose translation moves (Bandai's ``Hips``).
    """

    skeleton: Skeleton
    values: np.ndarray
    kept: np.ndarray
    index: np.ndarray
    kept_parents: np.ndarray
    local: np.ndarray
    translations: Translations
    moving_links: list[int]


def fit_target(reference: Motion, info: SourceAnalysis, solved: np.ndarray, *, mode: str, keep_legs: bool,
               targets: np.ndarray | None = None, n_jobs: int = 1) -> Fitted:
    """Fit the target skeleton's rotations to the solved positions.

    Parameters
    ----------
    reference : Motion
        Rotation copy on the target skeleton (:func:`~mocap_retarget.rig.reference.copy_motion`):
        its rotations fix each joint's twist, its angles pick the Euler branch, its skeleton is
        the target.
    info : SourceAnalysis
        The target skeleton's bones, moving links and body parts.
    solved : ndarray, shape (F, J, 3)
        Positions to follow (:func:`~mocap_retarget.method.placement.place`).
    mode : {'rotations', 'positions'}
        The output's channel layout.
    keep_legs : bool
        Keep the legs' rotations for the foot stage.
    targets : ndarray, shape (J,), bool, optional
        The joints bones are pointed at (default: every joint). A joint that is no target (a
        rig's eye, twist leaf or floor root the source lacks) is carried by its parent's fitted
        rotation, its own rotation kept from the reference.
    n_jobs : int
        Threads running the frame blocks (the results do not depend on it).

    Returns
    -------
    Fitted
    """
    sk = reference.skeleton
    F, J = reference.n_frames, sk.n_joints
    trans = Translations(sk.offsets, F)
    if info.animated is not None:  # bones the clip animates: the copy's translations, per frame
        animated = reference.local_translations()
        for j in np.flatnonzero(info.animated):
            trans.set(j, animated[:, j])
        del animated
    moving_links = [j for j in np.flatnonzero(info.moving) if sk.parents[j] >= 0]
    moved = _moving_translations(reference, solved, trans, moving_links)
    # (a varying root is no joint's child: its translations are not read, the first frame does)
    children = fit_children(sk.parents, sk.offsets, moved.full() if moving_links else moved.block(0, 1),
                            varying=info.moving)
    if targets is not None:
        children = _followed(children, targets)
    keep = _kept_joints(sk, info, moving_links, keep_legs, mode)
    sub, parents_k = sub_tree(sk.parents, keep)
    others = [j for j in range(J) if sub[j] < 0]
    out_sk = output_skeleton(sk, mode)
    values = np.zeros((F, out_sk.n_channels))
    local_k = np.empty((F, keep.size, 3, 3))

    def fit_block(a, b):
        r = reference.local_rotations(a, b)
        fit_rotations(sk.parents, sk.offsets, solved[a:b], r, translations=moved.block(a, b), out=r,
                      children=children, n_jobs=1)
        local_k[a:b] = r[:, keep]
        put_angles(values, out_sk, reference, others, r[:, others], a, b)

    run_blocks(fit_block, frame_blocks(F, J, n_jobs=n_jobs), n_jobs)
    for j in np.flatnonzero(info.moving & (sk.parents < 0)):
        trans.set(j, solved[:, j])
    for j in moving_links:  # translation in the parent's frame, from the parent's world rotation
        p = sk.parents[j]
        trans.set(j, np.einsum("fba,fb->fa", world_rotation(parents_k, local_k, sub[p]), solved[:, j] - solved[:, p]))
    return Fitted(out_sk, values, keep, sub, parents_k, local_k, trans, moving_links)


def _followed(children: tuple[list[list[int]], list[list[float]]], targets: np.ndarray):
    """:func:`~mocap_retarget.core.kinematics.fit_children`'s lists with only the target joints."""
    kids, weights = [], []
    for ks, ws in zip(*children):
        kept = [(c, w) for c, w in zip(ks, ws) if targets[c]]
        kids.append([c for c, _ in kept])
        weights.append([w for _, w in kept])
    return kids, weights


def output_skeleton(target: Skeleton, mode: str) -> Skeleton:
    """The target skeleton with the output's channels: its own layout in ``rotations`` mode;
    position channels (then its rotation ones) on every joint in ``positions`` mode."""
    if mode != "positions":
        return target
    return target.with_channels([POSITION_CHANNELS + tuple(c for c in target.channels[j] if c.endswith("rotation"))
                                 for j in range(target.n_joints)])


def body_joint(info: SourceAnalysis) -> int:
    """The joint whose translation carries the body: the last root or moving link (Bandai's Hips)."""
    return int(np.flatnonzero(info.moving)[-1]) if info.moving.any() else 0


def sub_tree(parents: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of each joint among ``keep`` (J,) (-1 if not kept), and the parents (k,) of the kept
    joints in those indices (``keep`` holds every kept joint's ancestors, sorted)."""
    sub = np.full(len(parents), -1, dtype=np.int64)
    sub[keep] = np.arange(keep.size)
    return sub, np.array([sub[parents[j]] if parents[j] >= 0 else -1 for j in keep], dtype=np.int64)


def _kept_joints(sk: Skeleton, info: SourceAnalysis, moving_links: list[int], legs: bool, mode: str) -> np.ndarray:
    """Joints whose fitted rotations are needed after the fit (the others go straight to Euler
    angles block by block): the legs and feet with their ancestors for the foot stage, the
    moving links' parents with theirs, every joint in ``positions`` mode. Sorted (parents first)."""
    if mode == "positions":
        return np.arange(sk.n_joints)
    need: set[int] = set()
    if legs:
        for chain in info.parts.leg_chains:
            need.update(int(j) for j in chain)
        need.add(body_joint(info))
    need.update(int(sk.parents[j]) for j in moving_links)
    keep: set[int] = set()
    for j in need:
        keep.update(sk.path_to_root(j))
    return np.array(sorted(keep), dtype=np.int64)


def _moving_translations(reference: Motion, solved: np.ndarray, trans: Translations,
                         links: list[int]) -> Translations:
    """Local translations used while fitting: ``trans`` (target offsets), with the moving links
    ``links`` (non-root joints) as solved, in their parent's frame of the reference rotations
    (block by block)."""
    sk = reference.skeleton
    if not links:
        return trans
    out = Translations(trans.offsets, trans.n_frames)
    out.varying.update({j: v.copy() for j, v in trans.varying.items()})  # (animated bones: the copy's)
    cols = {j: np.empty((trans.n_frames, 3)) for j in links}
    for a, b in frame_blocks(reference.n_frames, sk.n_joints):
        for j in links:
            p = sk.parents[j]
            cols[j][a:b] = np.einsum("fba,fb->fa", reference.world_rotation(p, a, b), solved[a:b, j] - solved[a:b, p])
    out.varying.update(cols)
    return out

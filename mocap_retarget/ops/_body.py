"""The body as the clip operations read it: pelvis, hips, sides, feet, up axis.

:func:`clip_body` is the only place :mod:`mocap_retarget.ops` asks the body finder,
:func:`~mocap_retarget.rig.body.find_body` (the pelvis, the limbs and their sides from the
geometry: the feet and knees point forward; names only where the geometry says nothing), with the
up axis the pipeline itself uses (:func:`~mocap_retarget.rig.analysis.analyse`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.motion import Motion


@dataclass(frozen=True)
class ClipBody:
    """What the operations need of a clip's body.

    Attributes
    ----------
    pelvis : int
        Where the spine and the two legs branch.
    hips : tuple of int
        The left and the right hip joints (the legs' roots).
    limbs : tuple of tuple of int
        For each pair of limbs (legs, then arms), the (left, right) joints that start them below
        the trunk (CMU's ``LHipJoint``, the collar bones), whose subtrees hold each side.
    toes : tuple of int
        Each foot's lowest joint: the last of the foot chain (the ankle where there is none).
    up : ndarray, shape (3,)
        The clip's up axis, a unit vector.
    stands : bool
        Whether the rest pose is a standing body (Bandai's lies along x: its hips' axis is
        vertical at rest).
    """

    pelvis: int
    hips: tuple[int, int]
    limbs: tuple[tuple[int, int], ...]
    toes: tuple[int, ...]
    up: np.ndarray
    stands: bool


def clip_body(motion: Motion, up: str | np.ndarray | None = None) -> ClipBody:
    """Find the body of ``motion`` (its sampled frames, else its rest pose).

    Parameters
    ----------
    motion : Motion
    up : str or ndarray (3,), optional
        The up axis where known ('y', '-z', or a vector); found from the clip when omitted.

    Raises
    ------
    ValueError
        No pelvis with two legs on two sides (a single chain, an arm alone).
    """
    from ..rig.analysis import analyse
    from ..rig.body import axis_vector, find_body, rest_stands

    if up is None or isinstance(up, str):
        up_vec = analyse(motion, up=up).parts.up
    else:
        up_vec = np.asarray(up, dtype=np.float64)
    up_vec = up_vec / np.linalg.norm(up_vec) if np.linalg.norm(up_vec) > 0 else axis_vector("y")
    body = find_body(motion, up=up_vec)
    if body.pelvis is None or sorted(body.legs) != ["L", "R"]:
        raise ValueError("no pelvis with a left and a right leg found in the skeleton")
    legs = (body.legs["L"], body.legs["R"])
    pairs = [tuple((limb.base or [limb.root])[0] for limb in legs)]
    if sorted(body.arms) == ["L", "R"]:
        pairs.append(tuple((body.arms[s].base or [body.arms[s].root])[0] for s in ("L", "R")))
    toes = tuple(int(limb.extremity[-1] if limb.extremity else limb.end) for limb in legs)
    rest = motion.skeleton.rest_positions(motion.realised_offsets() if motion.n_frames else None)
    stands = body.chest is None or rest_stands(rest, body.pelvis, body.chest, list(legs))
    return ClipBody(int(body.pelvis), (int(legs[0].root), int(legs[1].root)),
                    tuple((int(a), int(b)) for a, b in pairs), toes, up_vec, bool(stands))

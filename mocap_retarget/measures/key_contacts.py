"""The contact error across skeletons: touches between key joints, in units of stature.

The tree-path contact error (:func:`~.metrics.contact_error`, ``|D_out - D_src|`` with D the
distance over the path length) compares the pairs of the distance problem, and so depends on the
joints the two skeletons share and on their path lengths. This one compares two clips on any two
skeletons through a dozen joints both have:

key joints
    pelvis, hips, knees, ankles, toes, upper-arm roots (shoulders), elbows, wrists, head, found
    by the body finder (:func:`~mocap_retarget.rig.body.find_body`) on the source and,
    through the joint map, on the rig.
key-joint tree
    pelvis -> hip -> knee -> ankle -> toe, pelvis -> shoulder -> elbow -> wrist (each side),
    pelvis -> head.
stature H
    the head -> pelvis -> ankle path length of a skeleton, its bones as the motion realises them
    (the median over frames of each bone's length in the positions given; a written OFFSET that
    the motion's position channels replace does not count).
contact error
    for every pair of key joints at least :data:`MIN_EDGES` edges apart on the key-joint tree
    (wrist-pelvis, wrist-wrist, wrist-head, wrist-hip, elbow-knee, ...), on the frames where the
    source has them within :data:`TOUCH` H_src of each other: the mean over those (pair, frame)
    of ``|d_out / H_out - d_src / H_src|``.

Nothing in it comes from either method but the output's joint positions, so it judges rotation
copy and the distance method alike.

side error
    distances do not tell a hand held at the pelvis in front of the body from one behind it. On
    the same touching (pair, frame) as the contact error, each elbow or wrist of the pair that the
    source has at least :data:`SIDE_CLEAR` H_src from the body's frontal plane (through the pelvis,
    along the line of the hips and the clip's vertical, :func:`vertical`) should be on that side
    in the output: the share of those (joint, frame) where the output has it more than
    :data:`SIDE_SLACK` H_out on the other side.

Examples
--------
>>> import numpy as np
>>> from mocap_retarget.measures.key_contacts import key_pairs
>>> ("wrist_L", "wrist_R") in key_pairs(["pelvis", "shoulder_L", "elbow_L", "wrist_L",
...                                       "shoulder_R", "elbow_R", "wrist_R"])
True
>>> ("pelvis", "elbow_L") in key_pairs(["pelvis", "shoulder_L", "elbow_L"])  # two edges apart
False
"""

from __future__ import annotations

import numpy as np

__all__ = ["KEY_PARENT", "MIN_EDGES", "SIDE_CLEAR", "SIDE_SLACK", "TOUCH", "key_contact_error", "key_distances",
           "key_joints", "key_pairs", "key_side_error", "stature", "vertical"]

#: each key role's parent on the key-joint tree
KEY_PARENT = {"pelvis": None, "head": "pelvis"}
for _s in ("L", "R"):
    KEY_PARENT.update({f"hip_{_s}": "pelvis", f"knee_{_s}": f"hip_{_s}", f"ankle_{_s}": f"knee_{_s}",
                       f"toe_{_s}": f"ankle_{_s}", f"shoulder_{_s}": "pelvis", f"elbow_{_s}": f"shoulder_{_s}",
                       f"wrist_{_s}": f"elbow_{_s}"})
del _s
#: pairs at least this many edges apart on the key-joint tree count
MIN_EDGES = 3
#: a source pair is touching while it is within this fraction of the source's stature
TOUCH = 0.1
#: :func:`key_side_error`: a joint has a side while it is this far (times the stature) from the
#: frontal plane in the source
SIDE_CLEAR = 0.03
#: ... and is on the other one in the output when it is more than this beyond the plane
SIDE_SLACK = 0.01


def key_joints(x) -> dict[str, int]:
    """Key role -> joint index of a skeleton (a Motion or a Skeleton), from its body.

    Roles a skeleton lacks are left out (no toes on a video-to-BVH rig; no head without a head
    chain). The toe is the first joint after the ankle along the foot; the shoulder the root of
    the upper arm (CMU's ``LeftArm``, Xsens' ``LeftShoulder``)."""
    from ..rig.body import find_body

    body = find_body(x)
    out: dict[str, int] = {}
    if body.pelvis is not None:
        out["pelvis"] = int(body.pelvis)
    if body.head is not None:
        out["head"] = int(body.head)
    for s, leg in body.legs.items():
        out[f"hip_{s}"], out[f"knee_{s}"], out[f"ankle_{s}"] = int(leg.root), int(leg.mid), int(leg.end)
        if leg.extremity:
            out[f"toe_{s}"] = int(leg.extremity[0])
    for s, arm in body.arms.items():
        out[f"shoulder_{s}"], out[f"elbow_{s}"], out[f"wrist_{s}"] = int(arm.root), int(arm.mid), int(arm.end)
    return out


def _edges_apart(a: str, b: str) -> int:
    def up(r):
        path = [r]
        while KEY_PARENT[path[-1]] is not None:
            path.append(KEY_PARENT[path[-1]])
        return path

    pa, pb = up(a), up(b)
    common = next(r for r in pa if r in pb)
    return pa.index(common) + pb.index(common)


def key_pairs(roles) -> list[tuple[str, str]]:
    """Pairs of the given key roles at least :data:`MIN_EDGES` edges apart on the key-joint tree,
    in a fixed order (the order of :data:`KEY_PARENT`)."""
    have = [r for r in KEY_PARENT if r in set(roles)]
    return [(a, b) for i, a in enumerate(have) for b in have[i + 1:] if _edges_apart(a, b) >= MIN_EDGES]


def _path_up(parents: np.ndarray, j: int, top: int) -> list[int]:
    out = [j]
    while out[-1] != top:
        p = int(parents[out[-1]])
        if p < 0:
            raise ValueError(f"joint {top} is not an ancestor of joint {j}")
        out.append(p)
    return out


def stature(positions: np.ndarray, parents: np.ndarray, keys: dict[str, int]) -> float:
    """Head -> pelvis -> ankle path length of a skeleton, its bones as ``positions`` realise them.

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
        The clip's joint positions (the rest pose, F = 1, for a rig without frames).
    parents : ndarray, shape (J,)
    keys : dict of str to int
        From :func:`key_joints`: needs ``pelvis``, ``head`` and an ankle (the mean of the two
        legs' paths where there are two).

    Returns
    -------
    float
        Sum over the path's links of each link's median length over frames.
    """
    P = np.asarray(positions, dtype=np.float64)

    def length(path: list[int]) -> float:
        if len(path) < 2:
            return 0.0
        a, b = np.array(path[:-1]), np.array(path[1:])
        return float(np.median(np.linalg.norm(P[:, a] - P[:, b], axis=-1), axis=0).sum())

    pelvis = keys["pelvis"]
    legs = [length(_path_up(parents, keys[f"ankle_{s}"], pelvis)) for s in ("L", "R") if f"ankle_{s}" in keys]
    if not legs or "head" not in keys:
        raise ValueError("a stature needs a pelvis, a head and an ankle")
    return length(_path_up(parents, keys["head"], pelvis)) + float(np.mean(legs))


def key_distances(positions: np.ndarray, keys: dict[str, int], pairs: list[tuple[str, str]]) -> np.ndarray:
    """Distance of each key pair in each frame, shape (F, len(pairs))."""
    P = np.asarray(positions, dtype=np.float64)
    a = np.array([keys[u] for u, _ in pairs], dtype=np.int64)
    b = np.array([keys[v] for _, v in pairs], dtype=np.int64)
    return np.linalg.norm(P[:, a] - P[:, b], axis=-1) if len(pairs) else np.zeros((P.shape[0], 0))


def key_contact_error(src_positions: np.ndarray, src_keys: dict[str, int], h_src: float,
                      out_positions: np.ndarray, out_keys: dict[str, int], h_out: float,
                      touch: float = TOUCH) -> tuple[np.ndarray, float, int]:
    """The contact error across skeletons (the module's definition).

    Parameters
    ----------
    src_positions : ndarray, shape (F, J_src, 3)
    src_keys : dict of str to int
        Source key role -> joint (:func:`key_joints`).
    h_src : float
        Source stature (:func:`stature`).
    out_positions : ndarray, shape (F, J_out, 3)
        The output as written.
    out_keys : dict of str to int
        Output key role -> joint: the joints of the output that play the source's roles.
    h_out : float
        Output stature.
    touch : float
        Source pairs closer than ``touch * h_src`` are touching.

    Returns
    -------
    per_frame : ndarray, shape (F,)
        Mean over the frame's touching pairs (0 where there is none).
    mean : float
        Mean over every touching (pair, frame); 0 when there is none.
    count : int
        Number of touching (pair, frame).
    """
    F = src_positions.shape[0]
    pairs = key_pairs(set(src_keys) & set(out_keys))
    if F == 0 or not pairs or h_src <= 0 or h_out <= 0:
        return np.zeros(F), 0.0, 0
    ds = key_distances(src_positions, src_keys, pairs) / h_src
    do = key_distances(out_positions, out_keys, pairs) / h_out
    touching = ds < touch
    err = np.where(touching, np.abs(do - ds), 0.0)
    cnt = touching.sum(axis=1)
    per_frame = np.divide(err.sum(axis=1), cnt, out=np.zeros(F), where=cnt > 0)
    n = int(cnt.sum())
    return per_frame, float(err.sum() / n) if n else 0.0, n


def vertical(positions: np.ndarray, keys: dict[str, int]) -> np.ndarray:
    """The clip's up axis (3,) from its positions alone: of +-x, +-y, +-z, the one along which the
    head stands highest above the ankles on average.

    >>> P = np.zeros((1, 3, 3)); P[0, 0] = [0.0, 0.0, 1.7]  # head above two ankles at the origin
    >>> vertical(P, {"head": 0, "ankle_L": 1, "ankle_R": 2}).tolist()
    [0.0, 0.0, 1.0]
    """
    ankles = [keys[r] for r in ("ankle_L", "ankle_R") if r in keys]
    rise = (positions[:, keys["head"]] - positions[:, ankles].mean(axis=1)).mean(axis=0)
    up = np.zeros(3)
    k = int(np.argmax(np.abs(rise)))
    up[k] = 1.0 if rise[k] >= 0 else -1.0
    return up


def _side_distances(positions: np.ndarray, keys: dict[str, int], roles: list[str], h: float) -> np.ndarray:
    """Signed distances (F, len(roles)) of the roles' joints from the frontal plane, over ``h``."""
    n = np.cross(positions[:, keys["hip_L"]] - positions[:, keys["hip_R"]], vertical(positions, keys))
    size = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.divide(n, size, out=np.zeros_like(n), where=size > 0)
    rel = positions[:, [keys[r] for r in roles]] - positions[:, keys["pelvis"]][:, None]
    return np.einsum("frk,fk->fr", rel, n) / h


def key_side_error(src_positions: np.ndarray, src_keys: dict[str, int], h_src: float,
                   out_positions: np.ndarray, out_keys: dict[str, int], h_out: float,
                   touch: float = TOUCH) -> tuple[float, int]:
    """The side error (the module's definition): (share, count) of the (joint, frame) judged.

    Examples
    --------
    >>> import numpy as np
    >>> keys = {r: i for i, r in enumerate(["pelvis", "hip_L", "hip_R", "head", "ankle_L", "ankle_R",
    ...                                        "shoulder_L", "elbow_L", "wrist_L"])}
    >>> P = np.array([[[0, 1, 0], [0.1, 1, 0], [-0.1, 1, 0], [0, 1.7, 0], [0.1, 0, 0], [-0.1, 0, 0],
    ...                [0.2, 1.5, 0], [0.25, 1.2, -0.05], [0.05, 1.0, 0.08]]], dtype=float)
    >>> behind = P.copy(); behind[0, 8, 2] = -0.08  # the wrist at the pelvis, behind the body
    >>> key_side_error(P, keys, 1.7, P, keys, 1.7), key_side_error(P, keys, 1.7, behind, keys, 1.7)
    ((0.0, 1), (1.0, 1))
    """
    roles = [r for r in src_keys if r in out_keys and (r.startswith("wrist") or r.startswith("elbow"))]
    need = {"pelvis", "hip_L", "hip_R", "head"}
    if not roles or not need <= (set(src_keys) & set(out_keys)) or src_positions.shape[0] == 0:
        return 0.0, 0
    pairs = [p for p in key_pairs(set(src_keys) & set(out_keys)) if p[0] in roles or p[1] in roles]
    if not pairs:
        return 0.0, 0
    touching = key_distances(src_positions, src_keys, pairs) / h_src < touch  # (F, pairs)
    held = np.zeros((src_positions.shape[0], len(roles)), dtype=bool)
    for k, (a, b) in enumerate(pairs):
        for r in (a, b):
            if r in roles:
                held[:, roles.index(r)] |= touching[:, k]
    s = _side_distances(src_positions, src_keys, roles, h_src)
    o = _side_distances(out_positions, out_keys, roles, h_out)
    judged = held & (np.abs(s) >= SIDE_CLEAR)
    wrong = judged & (np.sign(o) != np.sign(s)) & (np.abs(o) > SIDE_SLACK)
    n = int(judged.sum())
    return (float(wrong.sum()) / n if n else 0.0), n

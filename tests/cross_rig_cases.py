"""Issue #22's real pairs: source clips and rigs of other families, and their measures.

Sources, by family (a clip named here is a real file, a fixture of tests/fixtures/ or a touch clip
made by :func:`identity_rigs.touching`):

========================  ================================================  ==========
family                    clip                                              kind
========================  ================================================  ==========
CMU                       cmu_02_01_walk, cmu_12_01_walk                     walk
PyMO                      pymo_av_8walk_xyz                                 walk
bvh-toolbox               bvhtoolbox_walk01_exp3                            walk
Mixamo-style              mixamo55_walk (fixture: 55 joints, mixed channels)  walk
video-to-BVH              h36m17_walk (fixture: H36M 17 keypoints, Z-up)      walk
Bandai                    bandai_bow_old_001 (hands together for seconds)   touch
touch clips               CMU 02_01 with the hands clasped (CMU family),    touch
                          PyMO with a hand on the hip (PyMO family)
Xsens-style               xsens_style_test2_yxz                             other
Z-up mixed orders         pybvh_test3_60j_mixed_orders                      other
========================  ================================================  ==========

Rigs: one file of each family (the CMU, PyMO, Bandai, Xsens-style, bvh-toolbox files, Biovision,
the 60-joint file, the Mixamo-style rig without frames, the video-to-BVH clip, an Unreal-like rig
without frames (tests/rig_support.py): Z-up, A-pose, floor root, IK and twist bones).

Plain Python (no pytest): ``scripts/quality.py`` prints the same table.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

TESTS = Path(__file__).resolve().parent
FIXTURES = TESTS / "fixtures"

#: clip name -> (family, kind)
SOURCES = {
    "cmu_02_01_walk.bvh": ("CMU", "walk"), "cmu_12_01_walk.bvh": ("CMU", "walk"),
    "pymo_av_8walk_xyz.bvh": ("PyMO", "walk"), "bvhtoolbox_walk01_exp3.bvh": ("bvh-toolbox", "walk"),
    "mixamo55_walk.bvh": ("Mixamo", "walk"), "h36m17_walk.bvh": ("video-to-BVH", "walk"),
    "bandai_bow_old_001.bvh": ("Bandai", "touch"), "clasp:cmu_02_01_walk.bvh": ("CMU", "touch"),
    "hip:pymo_av_8walk_xyz.bvh": ("PyMO", "touch"), "xsens_style_test2_yxz.bvh": ("Xsens", "other"),
    "pybvh_test3_60j_mixed_orders.bvh": ("60-joint Z-up", "other"),
}
#: rig name -> family
RIGS = {
    "cmu_02_01_walk.bvh": "CMU", "pymo_av_8walk_xyz.bvh": "PyMO", "bandai_bow_old_001.bvh": "Bandai",
    "xsens_style_test2_yxz.bvh": "Xsens", "bvhtoolbox_walk01_exp3.bvh": "bvh-toolbox",
    "bvhio_biovision_example.bvh": "Biovision", "pybvh_test3_60j_mixed_orders.bvh": "60-joint Z-up",
    "mixamo55_rig.bvh": "Mixamo", "h36m17_walk.bvh": "video-to-BVH", "unreal_like:0": "Unreal-like",
}
#: frames of a source clip used (the measures are per frame; long clips cost time only)
MAX_FRAMES = 400


def path_of(name: str) -> Path | None:
    """A real file (tests/data, else the shared folder) or a fixture; None where absent."""
    from real_files import real_path

    p = real_path(name)
    if p is None and (FIXTURES / name).is_file():
        p = FIXTURES / name
    return p


def absent(name: str) -> str | None:
    """Why a source or rig cannot be made here (None when it can)."""
    from real_files import absent_reason

    base = name.split(":", 1)[-1]
    if name.startswith("unreal_like"):
        return None
    return None if path_of(base) is not None else absent_reason(base)


def source(name: str, max_frames: int = MAX_FRAMES):
    """The source clip ``name`` as the package's Motion (touch clips made here)."""
    import bvh_oracle as bo
    import identity_rigs as ir

    from mocap_retarget.bvh import parse_bvh
    from mocap_retarget.core.motion import Motion

    kind, _, base = name.rpartition(":")
    clip = bo.read(path_of(base))
    clip.values = clip.values[:max_frames]
    if kind:
        clip = ir.touching(clip, {"clasp": "clasp", "hip": "hip"}[kind])
    m = parse_bvh(bo.dumps(clip), name, check_with_bvhio=False)
    return Motion(m.skeleton, m.values, m.frame_time)


def rig(name: str):
    """The rig ``name`` as the package reads it."""
    from mocap_retarget.bvh import read_bvh

    if name.startswith("unreal_like"):
        import rig_support as rs

        return rs.zero_frames(rs.unreal_like())
    return read_bvh(path_of(name))


def pairs(kinds=("walk", "touch", "other")) -> list[tuple[str, str]]:
    """Every source of ``kinds`` onto every rig of another family."""
    return [(s, r) for s, (fam, kind) in SOURCES.items() if kind in kinds for r, rfam in RIGS.items() if rfam != fam]


def measure_pair(src_name: str, rig_name: str, max_frames: int = MAX_FRAMES) -> dict:
    """Both methods onto the rig: the contact error across skeletons (on the outputs as written,
    read and posed by :mod:`bvh_oracle`), and the package's report measures (skating, jitter,
    bones) of the same outputs; the rig's up axis."""
    import bvh_oracle as bo

    from mocap_retarget.bvh import format_bvh, parse_bvh
    from mocap_retarget.measures import key_contacts as kc
    from mocap_retarget.measures.report import evaluate
    from mocap_retarget.rig.analysis import analyse
    from mocap_retarget.method.options import RetargetOptions
    from mocap_retarget.method.pipeline import retarget
    from mocap_retarget.rig.target import make_target

    src = source(src_name, max_frames)
    target = make_target(src, target=rig(rig_name))
    info = analyse(src)
    src_keys = kc.key_joints(src)
    S = bo.parse(format_bvh(src)).positions()
    h_src = kc.stature(S, src.skeleton.parents, src_keys)
    row = {"source": src_name, "rig": rig_name, "family": SOURCES[src_name][0], "kind": SOURCES[src_name][1],
           "rig_family": RIGS[rig_name], "frames": src.n_frames}
    for method in ("distance", "copy"):
        res = retarget(src, target, options=RetargetOptions(method=method), analysis=info)
        text = format_bvh(res.motion)
        P, out_keys, h_out, err, n = output_contacts(text, res, src, S, src_keys, h_src)
        m = evaluate(src, parse_bvh(text, check_with_bvhio=False), res)
        row[f"{method}_contact"] = err
        row["contacts"] = n
        row[f"{method}_side"], row["side_frames"] = kc.key_side_error(S, src_keys, h_src, P, out_keys, h_out)
        row[f"{method}_skating"] = m["clip_contact_skating"]
        row[f"{method}_jitter"] = m["clip_jitter"]
        row[f"{method}_bone"] = float(m["bone_error"].max()) if src.n_frames else 0.0
        if method == "distance":
            row["rig_legs"] = len(res.side.info.parts.leg_chains)  # the legs the feet stage holds
            row["rig_up"] = _axis(res.side.info.parts.up)
            row["output_up"] = _axis(analyse(parse_bvh(text, check_with_bvhio=False)).parts.up)
    return row


def output_contacts(text: str, res, src, S: np.ndarray, keys: dict, h_src: float):
    """An output as written (``text``, of ``res`` from ``src``), read and posed by
    :mod:`bvh_oracle`: its positions (F, J_out, 3), its key joints (the source's ``keys`` through
    the joint map), its stature, and the contact error against the source's positions ``S`` with
    ``keys`` and stature ``h_src`` (error, pair-frames)."""
    import bvh_oracle as bo

    from mocap_retarget.measures import key_contacts as kc

    out = bo.parse(text)
    pairs = res.side.joint_map.pairs
    out_keys = {r: out.names.index(pairs[src.skeleton.names[j]]) for r, j in keys.items()
                if src.skeleton.names[j] in pairs}
    P = out.positions()
    h_out = kc.stature(P, out.parents, out_keys)
    _, err, n = kc.key_contact_error(S, keys, h_src, P, out_keys, h_out)
    return P, out_keys, h_out, err, n


def _axis(v) -> str:
    k = int(np.argmax(np.abs(v)))
    return ("-" if v[k] < 0 else "") + "xyz"[k]


#: (source, rig) pairs of one body: the rig is the source's own skeleton re-expressed, by how the
#: fixtures are built (rig_support.unreal_like is the Mixamo-style table's bones, the ones
#: make_rig_fixtures.py gives mixamo55_walk, renamed, A-posed and Z-up, with twist leaves, IK
#: bones and a root), not by anything the package measures
ONE_BODY = {("mixamo55_walk.bvh", "unreal_like:0")}


def feet_bars(row: dict) -> dict[str, bool]:
    """Issue 22's bars on the feet and the jitter (target 3): contact skating <= 0.5x copy's,
    jitter <= 1.1x copy's. On a pair of :data:`ONE_BODY`, target 1 asks both methods for the clip
    as it is, its own sliding included, so the skating bar there is skating equal to rotation
    copy's (to 1e-4 leg lengths per second) instead."""
    eps = 1e-12
    ok = {"jitter": row["distance_jitter"] <= 1.1 * row["copy_jitter"] + eps}
    if row.get("rig_legs", 0) and (row["source"], row["rig"]) in ONE_BODY:
        ok["skating_as_copy"] = abs(row["distance_skating"] - row["copy_skating"]) <= 1e-4
    elif row.get("rig_legs", 0):
        ok["skating"] = row["distance_skating"] <= 0.5 * row["copy_skating"] + eps
    return ok


def contact_bar(row: dict) -> float:
    """The issue's bar on the distance method's contact error: 0.5x copy's + 0.002 on sustained
    touches, 0.8x + 0.002 on walks (other clips: copy's + 0.002)."""
    f = {"touch": 0.5, "walk": 0.8}.get(row["kind"], 1.0)
    return f * row["copy_contact"] + 0.002

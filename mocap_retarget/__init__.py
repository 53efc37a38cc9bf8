"""mocap_retarget: retarget BVH motion capture onto skeletons with other proportions.

The method is the distance-based one of Mucherino et al. (FedCSIS 2017): each frame becomes a
skeleton-independent normalized inter-joint distance matrix, is rescaled to the target skeleton
and re-solved as a weighted distance-geometry problem.

The package is laid out by what each part does: :mod:`.bvh` (the file format), :mod:`.core`
(skeleton, motion, kinematics), :mod:`.rig` (the target side: the one body finder, the joint map,
rest alignment and rotation copy, the kinds of target behind one interface, ``make_target``),
:mod:`.method` (the distance method's stages, which ask the target side), :mod:`.ops` (operations
on a clip: range, frame rate, mirror, in place, root motion), :mod:`.measures`
(metrics, report, plots) and :mod:`.cli` (command line and batch). This module is the public API;
its names are imported when first used, so ``import mocap_retarget`` and ``--help`` stay quick.

Examples
--------
>>> import mocap_retarget as mr
>>> walk = mr.read_bvh("data/table1_walk.bvh")
>>> target = mr.make_target(walk, {"legs": 1.3})
>>> result = mr.retarget(walk, target, options=mr.RetargetOptions(mode="rotations"))
>>> result.motion.skeleton.names == walk.skeleton.names
True
"""

from __future__ import annotations

__version__ = "0.1.0"

_EXPORTS = {
    "read_bvh": "bvh", "write_bvh": "bvh", "parse_bvh": "bvh", "format_bvh": "bvh",
    "Motion": "core.motion", "Skeleton": "core.skeleton",
    "make_target": "rig.target", "retarget": "method.pipeline", "RetargetOptions": "method.options",
    "RetargetResult": "method.pipeline",
    "cut": "ops.frames", "resample": "ops.rate", "mirror": "ops.sides", "in_place": "ops.travel",
    "root_motion": "ops.travel",
    "MocapError": "errors", "BVHError": "errors", "TargetError": "errors", "MapError": "errors",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib

        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value  # imported once
        return value
    raise AttributeError(f"module 'mocap_retarget' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))

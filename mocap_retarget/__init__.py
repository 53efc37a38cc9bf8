"""mocap_retarget: retarget BVH motion capture onto skeletons with other proportions.

The method is the distance-based one of Mucherino et al. (FedCSIS 2017): each frame becomes a
skeleton-independent normalized inter-joint distance matrix, is rescaled to the target skeleton
and re-solved as a weighted distance-geometry problem.

Imports are lazy, so ``import mocap_retarget`` and the command line's ``--help`` stay quick.
"""

from __future__ import annotations

__version__ = "0.1.0"

_EXPORTS = {
    "read_bvh": "bvh", "write_bvh": "bvh", "parse_bvh": "bvh", "format_bvh": "bvh",
    "Motion": "motion", "Skeleton": "skeleton",
    "BVHError": "errors", "MocapError": "errors", "TargetError": "errors",
    "retarget": "retarget", "RetargetOptions": "retarget", "make_target": "retarget",
    "rotation_copy": "retarget", "heap_kept": "_heap", "release_heap": "_heap",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


class _Package(__import__("types").ModuleType):
    """Importing the submodule ``mocap_retarget.retarget`` binds the name ``retarget`` in this
    package to the module, hiding the function of the same name that the API exports
    (``from mocap_retarget import retarget`` then gave the module): keep the function."""

    def __setattr__(self, name, value):
        if (name in _EXPORTS and _EXPORTS[name] == name and isinstance(value, __import__("types").ModuleType)
                and value.__name__ == f"{__name__}.{name}"):
            value = getattr(value, name)
        super().__setattr__(name, value)


__import__("sys").modules[__name__].__class__ = _Package


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib

        module = importlib.import_module(f".{_EXPORTS[name]}", __name__)
        return getattr(module, name)
    raise AttributeError(f"module 'mocap_retarget' has no attribute {name!r}")

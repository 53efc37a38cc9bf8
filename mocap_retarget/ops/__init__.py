"""Operations on a clip: what an animator does around a retarget, each usable on its own.

One module per concern, each a function from a :class:`~mocap_retarget.core.motion.Motion` to a
new one (the input is never changed):

:mod:`.frames` (:func:`~.frames.cut`: frames A to B - 1, as a Python slice), :mod:`.rate`
(:func:`~.rate.resample`: another frame rate, slerp between frames), :mod:`.sides`
(:func:`~.sides.mirror`: left and right swapped), :mod:`.travel` (:func:`~.travel.in_place`,
:func:`~.travel.root_motion`: the travel taken out, or carried by a root on the floor), and
:mod:`.steps`, which runs them around a retarget in their order (range, rate, mirror; the
retarget; in place or root motion) as :func:`~mocap_retarget.method.pipeline.retarget`'s first
and last stages. The body (pelvis, hips, sides, up axis) comes from the project's body finder,
through :func:`._body.clip_body` alone.

Examples
--------
>>> from mocap_retarget import cut, in_place, mirror, read_bvh, resample
>>> walk = read_bvh("data/table1_walk.bvh")
>>> loop = in_place(mirror(resample(cut(walk, 60, 300), 30)))
>>> loop.n_frames, loop.skeleton.names == walk.skeleton.names
(120, True)
"""

from __future__ import annotations

#: name -> module; imported when first used, so a retarget without these steps loads none of them
_EXPORTS = {"cut": "frames", "resample": "rate", "mirror": "sides", "in_place": "travel", "root_motion": "travel"}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib

        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'mocap_retarget.ops' has no attribute {name!r}")

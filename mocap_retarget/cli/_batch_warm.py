"""Imported by the forkserver of ``mocap-retarget batch`` (``set_forkserver_preload``): loads
every numba kernel of a conversion once, so the worker processes forked from it start warm."""

from .batch import _warm_quietly

_warm_quietly()

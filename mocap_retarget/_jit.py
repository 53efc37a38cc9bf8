"""Compiled kernels: ahead-of-time (AOT) extension when built, numba JIT otherwise.

The kernels of :mod:`.method.solver`, :mod:`.method._fastrefine`, :mod:`.method._fastfeet`,
:mod:`.core._fastkin` and :mod:`.bvh._fastio` (each beside the code it speeds up) are written
once, as plain
python functions decorated with :func:`njit` below, which defers ``numba.njit``: importing those
modules does not import numba. Then, per module, :func:`bind` replaces every exported kernel
(the entries of :data:`EXPORTS`) by one of

* the function of the AOT extension ``mocap_retarget._aot_kernels`` (compiled by
  ``numba.pycc`` at ``pip install`` time, see ``setup.py`` and :mod:`._aot_build`), called
  through a small adapter that hands it arrays of exactly the compiled dtype, dimension and
  layout. The extension does not import numba, scipy or any LAPACK, and releases the GIL like
  ``nogil=True`` kernels, so the solver's threads still run in parallel;
* or, where the extension is absent (the build failed or was skipped) or
  ``MOCAP_RETARGET_JIT=1`` is set, a deferred kernel: numba is imported with the module (as
  before), and the first call turns every kernel of the module into a ``numba.njit``
  dispatcher (``cache=True``).

Both paths compile the same python functions with the same options (fastmath for the solver,
the build machine's CPU for the AOT module), so they agree to rounding.
"""

from __future__ import annotations

import os
import sys
import zlib
from pathlib import Path

import numpy as np

# exported kernel -> (module, function, return, argument codes); the module is named relative to
# the package. A code is "f8", "i8", "b1"
# (scalars) or "<dtype><ndim>" for a C-contiguous array ("f83": float64, 3-d); a trailing
# "o" marks an output (must already be C-contiguous of that dtype: it is written in place).
EXPORTS: dict[str, tuple[str, str, str, tuple[str, ...]]] = {
    "solve_range": ("method.solver", "_solve_range", "void", (
        "f83", "i81", "i81", "f81", "f81", "f82", "b1", "f83", "b1", "i8", "f8",
        "f81", "f81", "f8", "f8", "f82", "f81", "f81", "f8", "f8", "f8", "i81", "f8", "f8",
        "i8", "i8", "i8", "b1", "f8", "i8", "i8", "i8", "f8", "i8",
        "f83o", "i81o", "f81o", "b11o", "b11o", "f81o")),
    "parse": ("bvh._fastio", "_parse", "i8", ("u11", "i8", "i8", "f81", "f81o", "i82o")),
    "format": ("bvh._fastio", "_format", "i8", ("f82", "i8", "f8", "i8", "u11o")),
    "matmul": ("core._fastkin", "_matmul", "void", ("f83", "f83", "b1", "f83o")),
    "matvec": ("core._fastkin", "_matvec", "void", ("f83", "f82", "b1", "f82o")),
    "fk": ("core._fastkin", "_fk", "void", ("i81", "f84", "f83", "f84o", "f83o")),
    "fk_pos": ("core._fastkin", "_fk_pos", "void", ("i81", "f84", "f83", "f83o")),
    "compose": ("core._fastkin", "_compose", "void", ("f82", "f82", "i81", "f83o")),
    "rot_channels": ("core._fastkin", "_rot_channels", "void", ("f82", "i82", "i81", "f84o")),
    "fit": ("core._fastkin", "_fit", "void", ("i81", "f83", "f83", "f84", "b11", "i81", "i81", "f81",
                                         "f8", "f8", "i8", "i8", "f84o")),
    "convolve": ("core._fastkin", "_convolve", "void", ("f82", "f81", "i8", "i8", "f82o")),
    "to_euler": ("core._fastkin", "_to_euler", "void", ("f83", "i8", "i8", "i8", "f8", "f82", "b1", "f82o")),
    "refine_steps": ("method._fastrefine", "_refine_steps", "void", (
        "f83", "i81", "i81", "i81", "i81", "i81", "i81", "f81", "f82", "f82", "b1", "f82", "f82", "f82", "i8",
        "i81", "i81", "f8", "f8", "f8", "f83o")),
    "continuous": ("core._fastkin", "_continuous", "void", ("f82", "f81", "b1", "f82o")),
    "fk_channels": ("core._fastkin", "_fk_channels", "void", ("i81", "f82", "i82", "i81", "f83", "i8", "i8", "f84o",
                                                             "f83o")),
    "rodrigues": ("method._fastrefine", "_rodrigues", "void", ("f82", "f83o")),
    "leg_turns": ("method._fastfeet", "_leg_turns", "void", ("f82", "f82", "f82", "f82", "f82", "b1", "f8", "f81",
                                                          "f81", "b11", "f83o", "f83o")),
}

PACKAGE = Path(__file__).resolve().parent
_DTYPES = {"f8": np.float64, "i8": np.int64, "b1": np.bool_, "u1": np.uint8}
_DEFERRED: dict[str, dict[str, "_Deferred"]] = {}  # module name -> kernel name -> deferred kernel
_AOT = None  # the extension module, False when absent or disabled


def aot_module():
    """The AOT extension module, or None (not built, or ``MOCAP_RETARGET_JIT=1``)."""
    global _AOT
    if _AOT is None:
        _AOT = False
        if os.environ.get("MOCAP_RETARGET_JIT", "") not in ("1", "true", "yes"):
            try:
                from . import _aot_kernels  # type: ignore[attr-defined]

                try:
                    current = source_hash()
                except OSError:  # sources not installed: trust the extension
                    current = _aot_kernels.source_hash()
                if _aot_kernels.source_hash() == current:
                    _AOT = _aot_kernels
            except ImportError:
                pass
    return _AOT or None


def source_hash() -> int:
    """Hash of the kernel modules' text: the extension is used only with the sources it was built
    from (CRC-32 and length of each file: zlib loads in well under a millisecond, where hashlib's
    OpenSSL cost every start-up 5-20 ms)."""
    h = 0
    for m in sorted({v[0] for v in EXPORTS.values()} | {"_jit"}):
        data = (PACKAGE / (m.replace(".", "/") + ".py")).read_bytes()
        h = zlib.crc32(data, h)
        h = (h * 1_000_003 + len(data)) % (1 << 56)
    return h


def default_jobs(n_frames: int, min_frames: int = 2000) -> int:
    """Threads for a clip's kernels when the caller gives none: every core this process may run
    on from ``min_frames`` frames, else 1."""
    if n_frames < min_frames:
        return 1
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def ready() -> bool:
    """True when compiled kernels cost nothing more to use: the AOT module is there, or numba
    is imported already (by the solver's JIT kernels)."""
    return aot_module() is not None or "numba" in sys.modules


class _Deferred:
    """A kernel whose ``numba.njit`` is deferred to its first call."""

    def __init__(self, py_func, options):
        self.py_func = py_func
        self.options = options
        self.__name__ = py_func.__name__
        self.__doc__ = py_func.__doc__
        self.__wrapped__ = py_func

    def __call__(self, *args):
        return materialize(self.py_func.__module__)[self.__name__](*args)


def njit(**options):
    """``numba.njit(**options)``, deferred: returns a :class:`_Deferred` kernel."""

    def deco(fn):
        k = _Deferred(fn, options)
        _DEFERRED.setdefault(fn.__module__, {})[fn.__name__] = k
        return k

    return deco


def materialize(module_name: str, force: bool = False) -> dict:
    """Import numba and make every kernel of the module a dispatcher (in the module's globals,
    where the kernels find each other; ``force``: AOT-bound ones too); returns the globals."""
    from numba import njit as _njit

    g = sys.modules[module_name].__dict__
    for name, k in _DEFERRED.get(module_name, {}).items():
        if force or isinstance(g.get(name), _Deferred):
            g[name] = _njit(**k.options)(k.py_func)
    return g


def _adapter(fn, codes):
    """Call the AOT function ``fn`` with its arguments converted to the compiled types."""
    conv = []
    for i, code in enumerate(codes):
        if len(code) == 2:
            conv.append((i, None, 0, False))
        else:
            conv.append((i, _DTYPES[code[:2]], int(code[2]), code.endswith("o")))
    arrays = [(i, dt, nd, out) for i, dt, nd, out in conv if dt is not None]
    scalars = [(i, code) for i, code in enumerate(codes) if len(code) == 2]

    def call(*args):
        if len(args) != len(codes):
            raise TypeError(f"{fn.__name__}: {len(codes)} arguments expected, got {len(args)}")
        a = list(args)
        for i, dt, nd, out in arrays:
            x = a[i]
            if not (isinstance(x, np.ndarray) and x.dtype == dt and x.flags.c_contiguous):
                if out:
                    raise TypeError(f"{fn.__name__}: output argument {i} must be a C-contiguous {np.dtype(dt)} array")
                x = np.ascontiguousarray(x, dtype=dt)
            if x.ndim != nd:
                raise TypeError(f"{fn.__name__}: argument {i} must have {nd} dimensions, got {x.ndim}")
            a[i] = x
        for i, code in scalars:
            a[i] = float(a[i]) if code == "f8" else (bool(a[i]) if code == "b1" else int(a[i]))
        return fn(*a)

    call.__name__ = fn.__name__
    call.aot = fn
    return call


def bind(g: dict) -> None:
    """Replace the module's exported kernels by the AOT ones when the extension is there."""
    mod = aot_module()
    if mod is None:
        # as the modules did with ``from numba import njit``: numba is loaded with them, so the
        # rest of the package (``ready()``) switches to the compiled paths at the same moment
        import numba  # noqa: F401

        return
    module = g["__name__"].split(".", 1)[-1]  # relative to the package, as in EXPORTS
    for export, (m, name, _ret, codes) in EXPORTS.items():
        if m == module and hasattr(mod, export):
            g[name] = _adapter(getattr(mod, export), codes)


def path() -> str:
    """Which kernels run: "aot" or "jit"."""
    return "aot" if aot_module() is not None else "jit"

"""Build of the AOT extension ``mocap_retarget._aot_kernels`` with ``numba.pycc`` (see :mod:`._jit`).

Used by ``setup.py`` (``pip install``) and by hand::

    python -m mocap_retarget._aot_build [OUTPUT_DIR]     # default: beside this file

The exported functions are the ``py_func`` of the package's kernels, with the signatures of
:data:`._jit.EXPORTS`; the kernels they call are compiled into the extension with their own
options (fastmath for the solver's). The extension's python wrappers release the GIL (as the
JIT kernels' ``nogil=True``), and it is compiled for this machine's CPU, as numba's JIT is.
"""

from __future__ import annotations

import importlib
import os
import sys
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
NAME = "_aot_kernels"


def _numba_type(code: str):
    from numba import types

    base = {"f8": types.float64, "i8": types.int64, "b1": types.boolean, "u1": types.uint8}[code[:2]]
    if len(code) == 2:
        return base
    return types.Array(base, int(code[2]), "C")


def make_cc(output_dir: str | os.PathLike | None = None):
    """The configured ``numba.pycc.CC`` (deprecation warning silenced)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import llvmlite.binding as ll
        import numba.pycc.compiler as pycc_compiler
        from numba.core import types
        from numba.pycc import CC

    from ._jit import _DEFERRED, EXPORTS, materialize, source_hash

    base_flags = pycc_compiler.Flags
    if not getattr(base_flags, "_mocap_nogil", False):
        class _NoGilFlags(base_flags):  # the python wrappers release the GIL around the call
            _mocap_nogil = True

            def __init__(self, *a, **k):
                super().__init__(*a, **k)
                self.release_gil = True

        pycc_compiler.Flags = _NoGilFlags

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cc = CC(NAME)
    cc.output_dir = str(output_dir or HERE)
    cc.verbose = False
    cc.target_cpu = os.environ.get("MOCAP_RETARGET_AOT_CPU") or ll.get_host_cpu_name()
    for export, (module, name, ret, codes) in EXPORTS.items():
        mod = importlib.import_module(f"mocap_retarget.{module}")
        kernel = _DEFERRED[mod.__name__][name]
        if kernel.options.get("fastmath"):
            raise RuntimeError(f"{name}: an exported kernel must not use fastmath (its callees may)")
        materialize(mod.__name__, force=True)  # callees become dispatchers, found in the module's globals
        rtype = types.void if ret == "void" else _numba_type(ret)
        cc.export(export, rtype(*[_numba_type(c) for c in codes]))(kernel.py_func)
    h = source_hash()
    fn = eval(compile(f"lambda: {h}", "<source_hash>", "eval"))
    cc.export("source_hash", types.int64())(fn)
    return cc


def build(output_dir: str | os.PathLike | None = None) -> Path:
    """Compile the extension into ``output_dir`` (default: the package folder); returns its path."""
    cc = make_cc(output_dir)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cc.compile()
    out = Path(cc.output_dir) / cc.output_file
    return out


if __name__ == "__main__":  # pragma: no cover
    os.environ["MOCAP_RETARGET_JIT"] = "1"
    print(build(sys.argv[1] if len(sys.argv) > 1 else None))

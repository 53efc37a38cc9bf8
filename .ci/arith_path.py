"""The second CI run's arithmetic path: what to narrow, computed on the machine that runs it.

``python .ci/arith_path.py disable`` prints the value for ``NPY_DISABLE_CPU_FEATURES``: the
AVX2/AVX512 features (``X86_V3``/``X86_V4`` and the ``AVX512_*`` groups on numpy >= 2.4, ``FMA3``,
``AVX2`` and ``AVX512*`` before) that this numpy dispatches to *and* this CPU has, as
``numpy.show_runtime()`` lists them under ``found``. Only those: naming a feature numpy does not
dispatch to is an error on numpy 2.x. Empty where the machine has none.

``python .ci/arith_path.py show`` prints the path this process runs: numpy's SIMD extensions
found, numba's CPU name, the kernels' path (AOT or JIT) and the BLAS threads.
"""

from __future__ import annotations

import os
import re
import sys

NARROWED = re.compile(r"^(AVX2|FMA3|AVX512.*|X86_V[34])$")


def _cpu_tables():
    try:
        from numpy._core import _multiarray_umath as m
    except ImportError:  # numpy < 2
        from numpy.core import _multiarray_umath as m
    return list(m.__cpu_baseline__), list(m.__cpu_dispatch__), dict(m.__cpu_features__)


def to_disable() -> list[str]:
    """The dispatched AVX2/AVX512 features this CPU has (none of numpy's baseline)."""
    baseline, dispatch, features = _cpu_tables()
    return [f for f in dispatch if features.get(f) and f not in baseline and NARROWED.match(f)]


def show() -> str:
    baseline, dispatch, features = _cpu_tables()
    found = [f for f in dispatch if features.get(f)]
    import numba

    from mocap_retarget import _jit

    return (f"numpy SIMD baseline {' '.join(baseline)}, dispatched to: {' '.join(found) or 'none'}; "
            f"numba CPU {numba.config.CPU_NAME or 'host'}; kernels {_jit.path()}; "
            f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, "
            f"OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', 'unset')}")


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "show"
    if what == "disable":
        print(" ".join(to_disable()))
    elif what == "show":
        print(show())
    else:
        sys.exit(f"usage: {sys.argv[0]} [disable|show]")

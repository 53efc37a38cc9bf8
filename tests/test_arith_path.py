"""The second CI run (``.ci/run``) really runs another arithmetic path.

``.ci/run`` runs the tests that compare numbers a second time with numpy's AVX2/AVX512 dispatch
disabled (``NPY_DISABLE_CPU_FEATURES``, the list ``.ci/arith_path.py`` computes on the machine),
numba compiling for a generic x86-64 CPU (``NUMBA_CPU_NAME=generic`` with ``MOCAP_RETARGET_JIT=1``
and a fresh numba cache: the AOT extension is compiled for the build machine's CPU) and BLAS on
one thread, and sets ``MOCAP_ARITH_RUN=narrowed``. In that run these tests check that each of
those took effect; in any run, that the computed list is one numpy accepts and obeys.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from conftest import ROOT

sys.path.insert(0, str(ROOT / ".ci"))
import arith_path  # noqa: E402

NARROWED = os.environ.get("MOCAP_ARITH_RUN") == "narrowed"
narrowed_only = pytest.mark.skipif(not NARROWED, reason="only in .ci/run's second run (MOCAP_ARITH_RUN=narrowed)")


def test_the_computed_list_is_dispatched_and_numpy_drops_it():
    baseline, dispatch, features = arith_path._cpu_tables()
    off = arith_path.to_disable()
    assert set(off) <= set(dispatch) and not set(off) & set(baseline)
    assert all(features[f] for f in off)
    if NARROWED:
        return  # this process already runs without them (checked below)
    code = "import sys; sys.path.insert(0, '.ci'); import arith_path; print(' '.join(arith_path.to_disable()))"
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=" ".join(off))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip() == "", f"still dispatched to {r.stdout.strip()} with them disabled"


@narrowed_only
def test_numpy_dispatches_to_no_avx2_or_avx512():
    baseline, dispatch, features = arith_path._cpu_tables()
    assert arith_path.to_disable() == []
    assert os.environ.get("NPY_DISABLE_CPU_FEATURES") is not None


@narrowed_only
def test_kernels_are_jit_compiled_for_a_generic_cpu():
    """The package's kernels run on the JIT path, and numba compiles them for a generic x86-64:
    one of them compiled afresh here (the cache's machine code cannot be inspected) holds no AVX
    register, and the code generator's CPU is 'generic'."""
    import numba
    import numpy as np
    from numba.core.registry import cpu_target

    from mocap_retarget import _jit
    from mocap_retarget.core import _fastkin

    assert numba.config.CPU_NAME == "generic"
    assert _jit.path() == "jit"
    a = np.random.default_rng(0).normal(size=(64, 3, 3))
    np.testing.assert_allclose(_fastkin.matmul33(a, a), a @ a, rtol=0, atol=1e-13)
    assert isinstance(sys.modules["mocap_retarget.core._fastkin"].__dict__["_matmul"], numba.core.registry.CPUDispatcher)
    assert cpu_target.target_context.codegen()._get_host_cpu_name() == "generic"
    k = _jit._DEFERRED["mocap_retarget.core._fastkin"]["_matmul"]
    fresh = numba.njit(**{**k.options, "cache": False})(k.py_func)
    out = np.empty((64, 3, 3))
    fresh(a, a, False, out)
    asm = "\n".join(fresh.inspect_asm().values())
    assert "ret" in asm and "%ymm" not in asm and "%zmm" not in asm, "AVX registers in code for a generic CPU"


@narrowed_only
def test_blas_on_one_thread():
    assert os.environ.get("OPENBLAS_NUM_THREADS") == "1"

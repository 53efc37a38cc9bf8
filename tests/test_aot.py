"""The ahead-of-time compiled kernels (``mocap_retarget._aot_kernels``, built by ``pip install``)
give what numba's JIT kernels give, on a real clip; and a normal run then never imports numba.

Each path runs in its own process (``MOCAP_RETARGET_JIT=1`` forces the JIT one). The AOT tests
use the extension importable from this checkout (``python -m mocap_retarget._aot_build`` builds
it in place) or, when there is none, build one into a temporary folder (about 25 s)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, shared

_RUN = textwrap.dedent("""
    import json, os, sys
    import numpy as np
    if os.environ.get("MOCAP_RETARGET_JIT") == "1":
        import numba  # noqa: F401  (loaded from the start: the same kernels run from the first call)
    from mocap_retarget import _jit
    from mocap_retarget.bvh import format_bvh, read_bvh
    from mocap_retarget.rig.target import make_target
    from mocap_retarget.method.pipeline import retarget
    from mocap_retarget.core import kinematics
    src, out = sys.argv[1], sys.argv[2]
    m = read_bvh(src)
    res = retarget(m, make_target(m, {"legs": 1.3}))
    for mode in ("positions",):
        pos = retarget(m, make_target(m, {"legs": 1.3}), mode=mode)
    sk = m.skeleton  # the kernels on the same input in both paths: the source's FK
    wr, wp = kinematics.forward_kinematics(sk.parents, m.local_rotations(), m.local_translations())
    np.savez(out, values=res.motion.values, iterations=res.iterations, stress=res.stress,
             converged=res.converged, positions=pos.motion.values, world=wr, wpos=wp,
             out_pos=res.motion.positions())
    text = format_bvh(res.motion)
    print(json.dumps({"path": _jit.path(), "numba": "numba" in sys.modules, "scipy": "scipy" in sys.modules,
                      "lines": text.count(chr(10))}))
""")


def _aot_dir(tmp_path_factory) -> Path | None:
    """A folder whose ``mocap_retarget`` has an up-to-date AOT extension (None: cannot build)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("MOCAP_RETARGET_JIT", None)
    r = subprocess.run([sys.executable, "-c", "from mocap_retarget import _jit; print(_jit.path())"],
                       capture_output=True, text=True, env=env, cwd=ROOT)
    if r.stdout.strip() == "aot":
        return ROOT
    d = tmp_path_factory.mktemp("aot")
    pkg = d / "mocap_retarget"  # the package's sources, subpackages included (no build products)
    shutil.copytree(ROOT / "mocap_retarget", pkg, ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.nb[ic]"))
    r = subprocess.run([sys.executable, "-m", "mocap_retarget._aot_build", str(pkg)], capture_output=True, text=True,
                       env=dict(env, PYTHONPATH=str(d), MOCAP_RETARGET_JIT="1"), cwd=d, timeout=900)
    if r.returncode != 0:
        return None
    return d


@pytest.fixture(scope="module")
def aot_root(tmp_path_factory):
    try:
        import importlib.util

        if importlib.util.find_spec("numba.pycc") is None:
            raise ImportError
    except ImportError:  # pragma: no cover
        pytest.skip("numba.pycc is not available")
    d = _aot_dir(tmp_path_factory)
    if d is None:
        pytest.skip("the AOT extension cannot be built here (no C compiler?)")
    return d


def _run(root: Path, src: Path, out: Path, jit: bool) -> dict:
    env = dict(os.environ, PYTHONPATH=str(root))
    env.pop("MOCAP_RETARGET_JIT", None)
    if jit:
        env["MOCAP_RETARGET_JIT"] = "1"
    r = subprocess.run([sys.executable, "-c", _RUN, str(src), str(out)], capture_output=True, text=True, env=env,
                       cwd=root, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cmu_01_01_jumps_long.bvh", "bandai_bow_old_001.bvh"])
def test_aot_matches_jit_on_a_real_clip(name, aot_root, tmp_path):
    src = shared(name)
    a = _run(aot_root, src, tmp_path / "aot.npz", jit=False)
    j = _run(aot_root, src, tmp_path / "jit.npz", jit=True)
    assert a["path"] == "aot" and j["path"] == "jit"
    assert not a["numba"] and not a["scipy"], "the AOT path imported numba or scipy"
    assert j["numba"]
    A, J = np.load(tmp_path / "aot.npz"), np.load(tmp_path / "jit.npz")
    # The same kernels: on the same input, FK agrees to rounding. The AOT extension is compiled
    # for the build machine's CPU and the JIT for the one numba is told (.ci/run's second run:
    # a generic x86-64), so the solves may take other rounding paths: they agree to far below
    # the written precision (1e-6) and the solver's tolerance, not bit for bit, and their
    # iteration counts are close, not equal.
    scale = float(np.abs(A["wpos"]).max())
    np.testing.assert_allclose(A["world"], J["world"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(A["wpos"], J["wpos"], rtol=0, atol=1e-12 * scale)
    assert A["converged"].all() and J["converged"].all()
    assert abs(int(A["iterations"].sum()) - int(J["iterations"].sum())) <= 0.02 * A["iterations"].sum()
    np.testing.assert_allclose(A["stress"], J["stress"], rtol=1e-3, atol=1e-9 * scale ** 2)
    # the solved postures: the stopping test (relative gradient 1e-5) leaves the nearly flat
    # directions (limb twists) free, so two rounding paths part by a little of that
    height = float(np.ptp(A["wpos"].reshape(-1, 3), axis=0).max())
    apart = np.abs(A["out_pos"] - J["out_pos"]).max() / height
    print(f"{name}: AOT and JIT outputs {apart:.1e} of the height apart")
    assert apart <= 1e-3
    np.testing.assert_allclose(A["positions"], J["positions"], rtol=0, atol=1e-3 * height)


def test_aot_adapter_converts_inputs_and_refuses_bad_outputs(aot_root):
    code = textwrap.dedent("""
        import numpy as np
        from mocap_retarget import _jit
        from mocap_retarget.core import _fastkin
        assert _jit.path() == "aot"
        rng = np.random.default_rng(0)
        A = rng.normal(size=(300, 3, 3, 2))[..., 0]          # not contiguous
        B = rng.normal(size=(300, 3, 3)).astype(np.float32)  # another dtype
        np.testing.assert_allclose(_fastkin.matmul33(A, B), A @ B.astype(np.float64), rtol=0, atol=1e-14)
        out = np.empty((300, 3, 3, 2))[..., 0]
        try:
            _fastkin._matmul(A, A, False, out)
        except TypeError:
            pass
        else:
            raise AssertionError("non-contiguous output accepted")
        print("ok")
    """)
    env = dict(os.environ, PYTHONPATH=str(aot_root))
    env.pop("MOCAP_RETARGET_JIT", None)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=aot_root)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-3000:]

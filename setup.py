"""Build hook: the AOT-compiled kernels (``mocap_retarget._aot_kernels``, numba.pycc), and the
package's bytecode.

Everything else is declared in ``pyproject.toml``. The extension is optional: when it cannot be
built (no C compiler, numba without ``numba.pycc``, ``MOCAP_RETARGET_NO_AOT=1``), the install
still succeeds and the package compiles its kernels with numba's JIT at run time instead.
"""

from __future__ import annotations

import os
import sys
import warnings

from setuptools import setup
from setuptools.command.build_ext import build_ext

HERE = os.path.dirname(os.path.abspath(__file__))


class OptionalBuildExt(build_ext):
    """``build_ext`` that warns instead of failing when the AOT extension cannot be built; it also
    compiles the package's bytecode beside its sources (see :func:`compile_bytecode`)."""

    def run(self):
        try:
            super().run()
        except Exception as exc:  # noqa: BLE001
            warnings.warn(f"mocap_retarget: AOT kernels not built ({exc}); numba's JIT will be used")
        compile_bytecode()

    def build_extension(self, ext):
        try:
            if hasattr(ext, "_prepare_object_files"):  # numba.pycc: LLVM-compile the kernels first
                ext._prepare_object_files(self)
            super().build_extension(ext)
        except Exception as exc:  # noqa: BLE001
            warnings.warn(f"mocap_retarget: AOT kernels not built ({exc}); numba's JIT will be used")


def compile_bytecode() -> None:
    """The package's ``__pycache__`` written at install time, as pip does for a wheel's files: an
    editable install (whose modules are the checkout's) then starts without compiling every module
    it imports, even where the environment writes no bytecode (``PYTHONDONTWRITEBYTECODE``), which
    cost a fresh process about 0.1 s on this project's machines. A module edited afterwards is
    compiled again as Python always does (its bytecode no longer matches its source's time)."""
    try:
        import compileall

        compileall.compile_dir(os.path.join(HERE, "mocap_retarget"), quiet=1)
    except Exception as exc:  # noqa: BLE001
        warnings.warn(f"mocap_retarget: bytecode not compiled ({exc})")


def aot_extensions() -> list:
    if os.environ.get("MOCAP_RETARGET_NO_AOT", "") in ("1", "true", "yes"):
        return []
    try:
        os.environ["MOCAP_RETARGET_JIT"] = "1"  # the build compiles the python kernels themselves
        sys.path.insert(0, HERE)
        from mocap_retarget._aot_build import make_cc

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ext = make_cc().distutils_extension()
        ext.name = "mocap_retarget._aot_kernels"
        ext.optional = True
        return [ext]
    except Exception as exc:  # noqa: BLE001
        warnings.warn(f"mocap_retarget: AOT kernels not built ({exc}); numba's JIT will be used")
        return []
    finally:
        if sys.path and sys.path[0] == HERE:
            sys.path.pop(0)


setup(ext_modules=aot_extensions(), cmdclass={"build_ext": OptionalBuildExt})

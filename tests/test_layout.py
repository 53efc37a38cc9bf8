"""The package's layout: no import cycles, layers that import only downwards, no module named
after a function it exports, a public API that names what a user needs."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

PKG = ROOT / "mocap_retarget"
#: each layer may import the layers after it, never those before (the front ends import all)
LAYERS = ["cli", "measures", "method", "ops", "bvh", "core", "errors"]
SHARED = {"_jit", "_aot_build", "files", "errors"}  # infrastructure any layer may use
#: the one door upwards: the clip operations ask the body finder where it lives today (method/,
#: until #21 gives it a home of its own), through this module alone
UPWARD = {"mocap_retarget.ops._body": {"mocap_retarget.method.analysis", "mocap_retarget.method.mapping"}}


def _modules() -> dict[str, Path]:
    out = {}
    for path in PKG.rglob("*.py"):
        rel = path.relative_to(PKG).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if parts and parts[0] == "blender_addon":  # runs inside Blender, not part of the import graph
            continue
        out[".".join(["mocap_retarget", *parts])] = path
    return out


def _imports(name: str, path: Path) -> set[str]:
    """Modules of the package that ``name`` imports, at module level or inside functions."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.startswith("mocap_retarget"):
                found.add(mod)
                for alias in node.names:  # "from . import solver" imports a module
                    found.add(f"{mod}.{alias.name}")
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("mocap_retarget"))
    return found


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {m: {i for i in _imports(m, p) if i in mods and i != m} for m, p in mods.items()}


def test_no_import_cycles():
    graph = _graph()
    for m in graph:  # a package's __init__ importing its own modules is no cycle
        graph[m] = {i for i in graph[m] if not i.startswith(m + ".")} if _modules()[m].name == "__init__.py" else graph[m]
    state: dict[str, int] = {}
    cycles = []

    def visit(m, stack):
        state[m] = 1
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                cycles.append(stack[stack.index(n):] + [n])
            elif n not in state:
                visit(n, stack + [n])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def test_layers_import_downwards():
    bad = []
    for m, imports in _graph().items():
        lm = _layer(m)
        if lm not in LAYERS:
            continue
        for i in imports:
            li = _layer(i)
            if li in SHARED or li is None or li == lm or li not in LAYERS:
                continue
            if LAYERS.index(li) < LAYERS.index(lm) and i not in UPWARD.get(m, ()):
                bad.append(f"{m} imports {i}")
    assert not bad, "; ".join(sorted(bad))


def test_no_module_named_after_a_function_it_exports():
    bad = []
    for m, path in _modules().items():
        leaf = m.rsplit(".", 1)[-1]
        tree = ast.parse(path.read_text(encoding="utf-8"))
        funcs = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
        if leaf in funcs:
            bad.append(m)
    assert not bad


def test_public_api():
    import mocap_retarget as mr

    for name in ("read_bvh", "write_bvh", "Motion", "Skeleton", "make_target", "retarget", "RetargetOptions",
                 "MocapError", "BVHError", "TargetError"):
        obj = getattr(mr, name)
        assert name in mr.__all__
        assert obj.__doc__ and "Examples" in obj.__doc__ or isinstance(obj, type) and issubclass(obj, Exception), name
    from mocap_retarget import retarget  # the function, not a module

    assert callable(retarget) and retarget.__module__ == "mocap_retarget.method.pipeline"


def test_import_is_lazy_and_quick():
    """``import mocap_retarget`` loads neither numpy's heavy users nor the method."""
    code = ("import sys, mocap_retarget; print(sorted(m for m in sys.modules if m.startswith('mocap_retarget')));"
            "print('numba' in sys.modules, 'scipy' in sys.modules, 'matplotlib' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    mods, heavy = r.stdout.splitlines()
    assert mods == "['mocap_retarget']"
    assert heavy == "False False False"


@pytest.mark.parametrize("module", ["mocap_retarget.method.pipeline", "mocap_retarget.cli.commands"])
def test_modules_import_on_their_own(module):
    r = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr

"""The package's layout: no import cycles, layers that import only downwards, no module named
after a function it exports, a public API that names what a user needs."""

from __future__ import annotations

import ast
import importlib
import io
import subprocess
import sys
import tokenize
from pathlib import Path

import pytest
from conftest import ROOT

PKG = ROOT / "mocap_retarget"
#: each layer may import the layers after it, never those before (the front ends import all).
#: rig (the target side: body finder, joint map, rest alignment, rotation copy, the kinds of
#: target) sits below method: the method's stages ask the target side, which needs nothing of
#: the method (its distance problem is posed by the builder the pipeline hands it); ops (the
#: clip's own steps, which the pipeline runs before and after the retarget) sits between them:
#: its mirror asks the body finder of rig
LAYERS = ["cli", "measures", "method", "ops", "rig", "bvh", "core", "errors"]
SHARED = {"_jit", "_aot_build", "_moved", "files", "errors"}  # infrastructure any layer may use
#: old import paths kept for one release (:mod:`mocap_retarget._moved`): (old module, a name, its new module)
MOVED = [("mocap_retarget.method.mapping", "find_map", "mocap_retarget.rig.joint_map"),
         ("mocap_retarget.method.mapping", "find_body", "mocap_retarget.rig.body"),
         ("mocap_retarget.method.mapping", "JointMap", "mocap_retarget.rig.joint_map"),
         ("mocap_retarget.method.mapping", "name_side", "mocap_retarget.rig.body"),
         ("mocap_retarget.method.targets", "RigTarget", "mocap_retarget.rig.sides"),
         ("mocap_retarget.method.targets", "target_side", "mocap_retarget.rig.sides"),
         ("mocap_retarget.method.target", "make_target", "mocap_retarget.rig.target"),
         ("mocap_retarget.method.rig", "rig_copy", "mocap_retarget.rig.alignment"),
         ("mocap_retarget.method.analysis", "analyse", "mocap_retarget.rig.analysis"),
         ("mocap_retarget.method.reference", "copy_motion", "mocap_retarget.rig.reference"),
         ("mocap_retarget.core.body", "find_body_parts", "mocap_retarget.rig.parts"),
         ("mocap_retarget.core.body", "leg_length", "mocap_retarget.rig.parts")]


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
            if LAYERS.index(li) < LAYERS.index(lm):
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


@pytest.mark.parametrize("old, name, new", MOVED)
def test_old_import_paths_warn_and_give_the_new_names(old, name, new):
    module = importlib.import_module(old)
    with pytest.warns(DeprecationWarning, match=f"{old} moved: import {name} from {new}"):
        value = getattr(module, name)
    assert value is getattr(importlib.import_module(new), name)
    code = f"import warnings; warnings.simplefilter('error'); from {old} import {name}"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode != 0 and "DeprecationWarning" in r.stderr and f"from {new}" in r.stderr


def test_the_package_uses_no_old_import_path():
    """Only users' code goes through the moved paths: the package, its scripts and tests import
    the new homes (a name taken from an old path warns)."""
    old = {m for m, _, _ in MOVED}
    files = list(_modules().items()) + [(f"scripts.{p.stem}", p) for p in (ROOT / "scripts").glob("*.py")] + [
        (f"tests.{p.stem}", p) for p in (ROOT / "tests").glob("*.py") if p.name != "test_layout.py"]
    bad = [f"{m} imports {i}" for m, path in files for i in _imports(m, path) if i in old]
    assert not bad, "; ".join(sorted(bad))


#: no function longer than this many lines of code (its docstring, blank lines and comments not counted)
MAX_LINES = 60
#: the exemptions, by name: the compiled kernels (functions decorated ``@njit``, a loop each that
#: numba compiles whole, in these modules) and the argparse parser builder (one call per option)
KERNEL_MODULES = {"mocap_retarget/bvh/_fastio.py", "mocap_retarget/core/_fastkin.py", "mocap_retarget/method/solver.py",
                  "mocap_retarget/method/_fastrefine.py", "mocap_retarget/method/_fastfeet.py"}
LONG_OK = {"mocap_retarget/cli/commands.py:build_parser"}


def _lines_of_code(path: Path) -> list[tuple[str, int, bool]]:
    """(name, lines of code, compiled) of every function and method in ``path``."""
    src = path.read_text(encoding="utf-8")
    tree = ast.parse(src)
    code = set()
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type not in (tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT,
                            tokenize.ENDMARKER):
            code.update(range(tok.start[0], tok.end[0] + 1))
    docs = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) and isinstance(
                body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
            docs.update(range(body[0].lineno, body[0].end_lineno + 1))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            n = sum(1 for k in range(node.body[0].lineno, node.end_lineno + 1) if k in code and k not in docs)
            compiled = any("njit" in ast.unparse(d) for d in node.decorator_list)
            out.append((node.name, n, compiled))
    return out


def test_no_function_over_60_lines_of_code():
    long, kernels = [], set()
    for path in sorted(PKG.rglob("*.py")):
        rel = str(path.relative_to(ROOT))
        for name, n, compiled in _lines_of_code(path):
            if compiled:
                kernels.add(rel)
            elif n > MAX_LINES and f"{rel}:{name}" not in LONG_OK:
                long.append(f"{rel}:{name} ({n} lines)")
    assert not long, "longer than 60 lines of code: " + "; ".join(long)
    assert kernels <= KERNEL_MODULES, f"compiled kernels outside the kernel modules: {kernels - KERNEL_MODULES}"


def test_the_line_count_counts_code_only(tmp_path):
    f = tmp_path / "m.py"
    f.write_text('def f(x):\n    """Doc.\n\n    More doc.\n    """\n    # a comment\n\n    y = (x +\n         1)\n'
                 '    return y\n')
    assert _lines_of_code(f) == [("f", 3, False)]


def test_no_module_pairs_named_x_and_xs():
    """``target.py`` beside ``targets.py`` tells a reader nothing about which is which."""
    stems = {(p.parent, p.stem) for p in PKG.rglob("*.py")}
    pairs = sorted(f"{d.relative_to(ROOT)}/{s}.py" for d, s in stems if (d, s + "s") in stems)
    assert not pairs, pairs

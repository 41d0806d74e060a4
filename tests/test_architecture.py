"""House rules that keep the layers honest, checked on the source itself."""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).parents[1] / "src" / "uavpath_mission"

# A layer may import only the layers listed for it (and errors, which imports nothing).
ALLOWED = {
    "core": set(),
    "geo": set(),
    "world": {"core"},
    "planning": {"core", "world"},
    "safety": {"world"},  # independent of the cost kernels by design
    "scenario": {"geo", "world", "planning"},  # planner names come from the registry
    "mission": {"geo", "world"},  # never planning: it takes a path as an array
    "link": {"mission", "geo"},  # protocol and transports: items only, never planning/world/core
    "sim": {"link", "mission", "geo"},
    "cli": {"core", "geo", "world", "planning", "safety", "scenario", "mission", "link", "sim"},
}
EXTERNAL_FORBIDDEN = {"core": {"pyproj", "pymavlink", "mavsdk"}}


def modules():
    for path in sorted(PKG.rglob("*.py")):
        yield path, ast.parse(path.read_text(), filename=str(path))


def package_imports(path: Path, tree: ast.AST):
    """Top-level subpackages of uavpath_mission imported by a module, and external modules."""
    rel = path.relative_to(PKG).parts
    inside, outside = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(rel[:-node.level]) if node.level <= len(rel) - 1 else []
                target = base + (node.module.split(".") if node.module else [])
                if target:
                    inside.add(target[0])
                else:
                    inside.update(alias.name for alias in node.names)
            elif node.module and node.module.startswith("uavpath_mission"):
                parts = node.module.split(".")
                if len(parts) > 1:
                    inside.add(parts[1])
            elif node.module:
                outside.add(node.module.split(".")[0])
        elif isinstance(node, ast.Import):
            outside.update(alias.name.split(".")[0] for alias in node.names)
    return {m.removesuffix(".py") for m in inside}, outside


@pytest.mark.parametrize("path, tree", list(modules()), ids=lambda x: str(x.relative_to(PKG)) if isinstance(x, Path) else "")
def test_layers_import_only_downwards(path, tree):
    layer = path.relative_to(PKG).parts[0]
    if layer not in ALLOWED:
        return
    inside, outside = package_imports(path, tree)
    allowed = ALLOWED[layer] | {layer, "errors", "files"}
    assert inside <= allowed, f"{path.name} imports {sorted(inside - allowed)}"
    assert not outside & EXTERNAL_FORBIDDEN.get(layer, set())


def test_numba_is_decorated_only_through_core_jit():
    offenders = []
    for path, tree in modules():
        if path.name == "_jit.py":
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module == "numba":
                names = {a.name for a in node.names} - {"prange"}
                if names:
                    offenders.append(f"{path.name}: from numba import {sorted(names)}")
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "numba":
                offenders.append(f"{path.name}: numba.{node.attr}")
    assert offenders == []


def test_library_code_never_prints():
    for path, tree in modules():
        if path.relative_to(PKG).parts[0] == "cli":
            continue
        calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", None) == "print"]
        assert not calls, f"{path} prints"

"""The layout rules of docs/architecture.md, checked on the source: size limits, compiled
functions with few parameters, no import cycles, no upward or hidden package imports."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "vibroimpact"
MAX_FUNCTION_LINES = 150
MAX_MODULE_LINES = 800
MAX_KERNEL_PARAMETERS = 12
KERNEL_DECORATORS = {"kernel", "inline_kernel", "njit", "jit"}
LAZY_IMPORTERS = {"cli"}
"""Modules allowed to import package modules inside functions (the CLI keeps --help fast)."""
OPTIONAL = {"matplotlib", "dask", "distributed", "zarr"}
"""Optional dependencies: imported where used, so the core installs and runs without them."""
LAYERS = {
    "kernels": 0, "_version": 0, "compiling": 0,
    "modal": 1, "scene": 1, "io": 1, "parallel": 1, "quantities": 1, "units": 1, "examples": 1,
    "engine": 2,
    "sweep": 3, "convergence": 3, "analysis": 3, "continuation": 3,
    "plot": 4,
    "reproduce": 5, "cli": 5, "__init__": 5, "__main__": 5,
}
"""A module may import only from its own layer or below (``__init__`` is the public facade)."""


def _modules():
    return sorted(p for p in SRC.rglob("*.py") if "__pycache__" not in p.parts)


def _name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _resolve(module: str, is_package: bool, node: ast.ImportFrom, known: set) -> list[str]:
    """Absolute names of the package modules an ImportFrom refers to (``from . import x``:
    the module x if it is one, else the package it is taken from)."""
    if node.level == 0:
        base = node.module or ""
    else:
        parts = module.split(".")
        keep = len(parts) - node.level + (1 if is_package else 0)
        base = ".".join(parts[:keep] + ([node.module] if node.module else []))
    if not base.startswith("vibroimpact"):
        return []
    return [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]


def _package_modules():
    return {_name(p) for p in _modules()}


def _imports(path: Path, top_level_only: bool):
    """(line, imported vibroimpact module) of the imports in a file."""
    tree = ast.parse(path.read_text())
    module = _name(path)
    is_package = path.name == "__init__.py"
    known = _package_modules()
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    for node in nodes:
        targets = []
        if isinstance(node, ast.ImportFrom):
            targets = _resolve(module, is_package, node, known)
        elif isinstance(node, ast.Import):
            targets = [a.name for a in node.names if a.name.startswith("vibroimpact")]
        for target in targets:
            if target in known and target != module:
                yield node.lineno, target


def _layer(module: str) -> int:
    parts = module.split(".")
    key = parts[1] if len(parts) > 1 else "__init__"
    return LAYERS[key]


def test_every_module_has_a_layer():
    for path in _modules():
        _layer(_name(path))


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(SRC)))
def test_sizes_and_kernel_parameters(path):
    text = path.read_text()
    lines = len(text.splitlines())
    assert lines <= MAX_MODULE_LINES, f"{path.name}: {lines} lines"
    for node in ast.walk(ast.parse(text)):
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        length = node.end_lineno - node.lineno + 1
        assert length <= MAX_FUNCTION_LINES, f"{path.name}:{node.lineno} {node.name}: {length} lines"
        names = {d.id if isinstance(d, ast.Name) else getattr(d, "attr", None)
                 for d in node.decorator_list}
        names |= {d.func.id for d in node.decorator_list
                  if isinstance(d, ast.Call) and isinstance(d.func, ast.Name)}
        if names & KERNEL_DECORATORS:
            count = len(node.args.args) + len(node.args.kwonlyargs)
            assert count <= MAX_KERNEL_PARAMETERS, (
                f"{path.name}:{node.lineno} compiled {node.name} takes {count} parameters")


def test_no_import_cycles():
    graph = {_name(p): {t for _, t in _imports(p, top_level_only=True)} for p in _modules()}
    # a package's __init__ importing its own submodules is the facade, not a cycle
    for module, targets in graph.items():
        targets -= {t for t in targets if t.startswith(module + ".")}
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                cycle = stack[stack.index(nxt):] + [nxt]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node)


def test_no_upward_imports():
    for path in _modules():
        module = _name(path)
        for line, target in _imports(path, top_level_only=False):
            assert _layer(target) <= _layer(module), (
                f"{path.relative_to(SRC)}:{line} imports {target} from a higher layer")


def test_no_hidden_package_imports():
    for path in _modules():
        module = _name(path)
        if module.split(".")[-1] in LAZY_IMPORTERS:
            continue
        top = {line for line, _ in _imports(path, top_level_only=True)}
        hidden = [f"{line}: {target}" for line, target in _imports(path, top_level_only=False)
                  if line not in top]
        assert not hidden, f"{path.relative_to(SRC)} imports inside functions: {hidden}"


def test_optional_dependencies_are_not_imported_at_module_level():
    for path in _modules():
        for node in ast.parse(path.read_text()).body:
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module or ""]
            for name in names:
                assert name.split(".")[0] not in OPTIONAL, (
                    f"{path.relative_to(SRC)}:{node.lineno} imports {name} at module level")

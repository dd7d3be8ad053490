"""The package's import graph, read from the source with ``ast`` (module-level and
function-level imports alike; ``if TYPE_CHECKING:`` blocks, which never run, are left out):
no circles, and the layers import one way."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "kinepose_torch"
ROOT = "kinepose_torch"
#: Layers from the bottom; a module may import its own layer and those below it, never above.
LAYERS = [{"core"}, {"kernels", "keypoints", "ik", "io", "eval"}, {"viz"}, {"pipeline"},
          {"lightning"}, {"cli"}]


def _modules() -> dict[str, Path]:
    mods = {}
    for p in sorted(PKG.rglob("*.py")):
        parts = list(p.relative_to(PKG.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = p
    return mods


MODULES = _modules()


def _target(name: str) -> str | None:
    """The module ``name`` refers to: itself, or its longest existing prefix."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _runtime_nodes(tree: ast.AST):
    """Every node but those under ``if TYPE_CHECKING:`` (type-only imports)."""
    todo = [tree]
    while todo:
        node = todo.pop()
        yield node
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                todo.extend(child.orelse)
                continue
            todo.append(child)


def _imports(mod: str, path: Path) -> set[str]:
    """Package modules that ``mod`` imports anywhere in its file (at run time)."""
    is_pkg = path.name == "__init__.py"
    out: set[str] = set()
    for node in _runtime_nodes(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = mod.split(".")
                base = base[:len(base) - node.level + (1 if is_pkg else 0)]
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module or ""
            # `from pkg import sub` imports the module pkg.sub where there is one
            names = [f"{prefix}.{a.name}" if f"{prefix}.{a.name}" in MODULES else prefix
                     for a in node.names]
        else:
            continue
        for n in names:
            if n == ROOT or n.startswith(ROOT + "."):
                t = _target(n)
                if t is not None and t != mod:
                    out.add(t)
    return out


GRAPH = {m: _imports(m, p) for m, p in MODULES.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _package(mod: str) -> str:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else ""


def _layer(mod: str) -> int | None:
    pkg = _package(mod)
    return next((i for i, names in enumerate(LAYERS) if pkg in names), None)


def test_graph_is_read():
    assert len(MODULES) > 50
    # a function-level import is seen (cli.fit imports cli.batch inside fit_command)
    assert "kinepose_torch.cli.batch" in GRAPH["kinepose_torch.cli.fit"]
    assert "kinepose_torch.pipeline" in GRAPH["kinepose_torch.lightning.predict"]


def test_no_import_cycles():
    assert _cycles(GRAPH) == []


def test_type_checking_imports_are_left_out():
    tree = ast.parse("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import a\n"
                     "else:\n    import b\ndef f():\n    import c\n")
    names = {a.name for n in _runtime_nodes(tree) if isinstance(n, ast.Import)
             for a in n.names}
    assert names == {"b", "c"}


def test_cycle_finder_finds_one():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_every_subpackage_has_a_layer():
    pkgs = {_package(m) for m in MODULES if _package(m)} - {"__main__"}
    assert pkgs <= set().union(*LAYERS), sorted(pkgs - set().union(*LAYERS))


def test_core_imports_nothing_above_it():
    bad = {m: sorted(t for t in ts if _package(t) != "core")
           for m, ts in GRAPH.items() if _package(m) == "core"}
    assert {m: ts for m, ts in bad.items() if ts} == {}


def test_cli_is_imported_by_nothing():
    bad = sorted(m for m, ts in GRAPH.items()
                 if _package(m) not in ("cli", "__main__") and any(
                     _package(t) == "cli" for t in ts))
    assert bad == []


@pytest.mark.parametrize("mod", sorted(m for m in MODULES if _layer(m) is not None))
def test_imports_run_down_the_layers(mod):
    above = sorted(t for t in GRAPH[mod] if (_layer(t) or 0) > _layer(mod))
    assert above == [], f"{mod} imports a higher layer: {above}"

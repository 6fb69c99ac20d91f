"""The house rules of the layout, read from the source: import direction, no circles, allowed libraries.

* Imports point one way: ``integration -> working_memory -> atlas -> knowledge``
  (an import anywhere in a module counts, deferred ones included).
* No module imports another in a circle (module-level imports; a deferred import
  of a heavy library inside a function is not a dodge of a circle, and
  ``if TYPE_CHECKING:`` imports are for annotations only).
* ``knowledge/`` uses numpy, scikit-learn, hmmlearn and networkx only, besides the
  standard library.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import networkx as nx

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("knowledge", "atlas", "working_memory", "integration")
#: Which project packages each package may import.
ALLOWED = {
    "knowledge": {"knowledge"},
    "atlas": {"atlas", "knowledge"},
    "working_memory": {"working_memory", "atlas", "knowledge"},
    "integration": set(PACKAGES),
}
KNOWLEDGE_LIBRARIES = {"numpy", "sklearn", "hmmlearn", "networkx"}


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            if "migrations" in path.parts and "versions" in path.parts:
                continue
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(module: str, path: Path) -> tuple[set[str], set[str]]:
    """(module-level imports, all imports) of a module, as absolute dotted names."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    top: set[str] = set()
    every: set[str] = set()

    def names(node: ast.AST) -> list[str]:
        if isinstance(node, ast.Import):
            return [a.name for a in node.names]
        assert isinstance(node, ast.ImportFrom)
        base = node.module or ""
        if node.level:
            anchor = package.split(".")
            anchor = anchor[:len(anchor) - node.level + 1]
            base = ".".join([*anchor, base] if base else anchor)
        # "from pkg import sub" may name a submodule: keep both candidates.
        return [base] + [f"{base}.{a.name}" for a in node.names]

    def visit(node: ast.AST, level: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                continue
            if isinstance(child, ast.Import | ast.ImportFrom):
                found = names(child)
                every.update(found)
                if level == "top":
                    top.update(found)
            inner = "inner" if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef
                                          | ast.Lambda) else level
            visit(child, inner)

    visit(tree, "top")
    return top, every


def test_imports_point_one_way():
    bad = []
    for module, path in _modules().items():
        own = module.split(".")[0]
        for name in _imports(module, path)[1]:
            root = name.split(".")[0]
            if root in PACKAGES and root not in ALLOWED[own]:
                bad.append(f"{module} imports {name}")
    assert not bad, bad


def test_no_module_imports_another_in_a_circle():
    modules = _modules()
    G = nx.DiGraph()
    for module, path in modules.items():
        G.add_node(module)
        for name in _imports(module, path)[0]:
            if name in modules and name != module:
                G.add_edge(module, name)
    # A package's __init__ re-exporting its submodules is not a circle of concepts.
    cycles = [c for c in nx.simple_cycles(G)
              if not any(a.startswith(b + ".") or b.startswith(a + ".")
                         for a, b in zip(c, c[1:] + c[:1], strict=True))]
    assert G.number_of_edges() > 100  # the parse did find the imports
    assert not cycles, cycles[:5]


def test_knowledge_uses_only_its_libraries():
    stdlib = set(sys.stdlib_module_names)
    bad = []
    for module, path in _modules().items():
        if not module.startswith("knowledge"):
            continue
        for name in _imports(module, path)[1]:
            root = name.split(".")[0]
            if root and root not in stdlib and root not in KNOWLEDGE_LIBRARIES and root != "knowledge":
                bad.append(f"{module} imports {name}")
    assert not bad, bad

"""The estimation package's shape: no private names imported across modules, no import
circles, nothing of the project outside it (filter/ is pure math)."""

from __future__ import annotations

import ast
from pathlib import Path

from tests.conftest import ROOT

FILTER = ROOT / "mavtrack" / "filter"


def imports(path: Path) -> list[tuple[str, list[str]]]:
    """(module imported, names) for every relative or project import of a filter module."""
    out: list[tuple[str, list[str]]] = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level == 1:
                out.append((f"mavtrack.filter.{module}".rstrip("."), [a.name for a in node.names]))
            elif node.level > 1 or module.startswith(("mavtrack", "sim")):
                out.append((("." * node.level) + module, [a.name for a in node.names]))
        elif isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names if a.name.startswith(("mavtrack", "sim"))]
    return out


def test_no_private_name_crosses_a_module_and_nothing_outside_the_package() -> None:
    for path in sorted(FILTER.glob("*.py")):
        for module, names in imports(path):
            assert module.startswith("mavtrack.filter"), f"{path.name} imports {module}"
            private = [n for n in names if n.startswith("_")]
            assert not private, f"{path.name} imports private {private} from {module}"


def test_no_import_circle() -> None:
    graph: dict[str, set[str]] = {}
    for path in sorted(FILTER.glob("*.py")):
        name = "mavtrack.filter" if path.stem == "__init__" else f"mavtrack.filter.{path.stem}"
        deps = {m for m, _ in imports(path)}
        # "from . import maneuver" names a module of the package
        for module, names in imports(path):
            if module == "mavtrack.filter":
                deps |= {f"mavtrack.filter.{n}" for n in names if (FILTER / f"{n}.py").exists()}
        graph[name] = {d for d in deps if d != "mavtrack.filter"} - {name}
    seen: dict[str, int] = {}  # 1: on the path, 2: done

    def visit(node: str, path: list[str]) -> None:
        if seen.get(node) == 2:
            return
        assert seen.get(node) != 1, f"import circle: {' -> '.join([*path, node])}"
        seen[node] = 1
        for dep in sorted(graph.get(node, ())):
            visit(dep, [*path, node])
        seen[node] = 2

    for node in sorted(graph):
        visit(node, [])
    assert "mavtrack.filter.imm" in graph and graph["mavtrack.filter.vsimm"] >= {
        "mavtrack.filter.imm",
        "mavtrack.filter.paper",
    }

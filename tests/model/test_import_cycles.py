"""model/ and io/ import each other in one direction only (lazy imports inside functions count;
imports under ``if TYPE_CHECKING:`` do not)."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[2] / "src"


def _module(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, known: set[str]) -> set[str]:
    tree = ast.parse(path.read_text())
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip |= {id(n) for n in ast.walk(node)}
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        out |= {n for n in names if n in known}
    return out


def test_no_import_cycles_in_model_and_io():
    files = [p for d in ("model", "io") for p in (SRC / "rospomdp" / d).rglob("*.py")]
    known = {_module(p) for p in files}
    graph = {_module(p): _imports(p, known) - {_module(p)} for p in files}
    # a package's __init__ re-exporting its modules is not a cycle of logic
    graph = {m: {d for d in deps if not m.startswith(d + ".")} for m, deps in graph.items()}
    cycles: list[list[str]] = []

    def visit(m: str, path: list[str]) -> None:
        for d in graph.get(m, ()):
            if d in path:
                cycles.append(path[path.index(d) :] + [d])
            elif len(path) < 12:
                visit(d, path + [d])

    for m in sorted(graph):
        visit(m, [m])
    assert not cycles, sorted({" -> ".join(c) for c in cycles})[:5]

"""The floors of the house (docs/architecture.md), read off the source with ``ast``: every import, also those
inside functions and under ``TYPE_CHECKING``, is an edge of the graph of ``src/pointalign``'s modules."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
LEAVES = ("pointalign.errors", "pointalign.defaults", "pointalign.version")  # beside every floor, importing none


def _modules() -> dict[str, tuple[Path, bool]]:
    found = {}
    for path in sorted((SRC / "pointalign").rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        package = parts[-1] == "__init__"
        found[".".join(parts[:-1] if package else parts)] = (path, package)
    return found


MODULES = _modules()


def _known(name: str) -> str | None:
    """The module an import names (``from a.b import c`` names a.b.c when c is a module, else a.b)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(module: str) -> set[str]:
    path, package = MODULES[module]
    own = module.split(".") if package else module.split(".")[:-1]
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(own[: len(own) - node.level + 1] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            names.update(f"{base}.{alias.name}" for alias in node.names)
    return {known for name in names if name.startswith("pointalign") and (known := _known(name)) not in (None, module)}


GRAPH = {module: _imports(module) for module in MODULES}


def _floor(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _edges_from(floor: str) -> list[tuple[str, str]]:
    return [(a, b) for a, targets in GRAPH.items() if _floor(a) == floor for b in sorted(targets)]


def test_the_graph_is_read():
    # a probe that would pass on an empty graph proves nothing: these edges exist
    assert "pointalign.core.registration.nearest" in GRAPH["pointalign.core.geometry.spacing"]
    assert "pointalign.pipeline.clouds.align_clouds" in GRAPH["pointalign.pipeline.align"]
    assert "pointalign.io.clouds.streaming.stream_types" in GRAPH["pointalign.io.clouds.streaming.las_chunks"]


def test_core_imports_nothing_above_it():
    wrong = [(a, b) for a, b in _edges_from("core") if _floor(b) != "core" and b not in LEAVES]
    assert wrong == []


def test_io_imports_no_use_case_and_no_command():
    above = ("pipeline", "cli", "report", "library", "samples")
    assert [(a, b) for a, b in _edges_from("io") if _floor(b) in above] == []


def test_only_the_commands_import_the_commands():
    wrong = [
        (a, b)
        for a, targets in GRAPH.items()
        for b in targets
        if _floor(b) == "cli" and _floor(a) != "cli" and a != "pointalign.__main__"
    ]
    assert wrong == []


def test_no_use_case_calls_back_up_into_the_dispatcher():
    """``pipeline.align`` hands inputs down; only the library, the commands and ``batch`` (which runs ``align``
    per row) may call it, and nothing but the commands runs ``batch``."""
    callers = {a for a, targets in GRAPH.items() if "pointalign.pipeline.align" in targets}
    assert callers <= {"pointalign.library", "pointalign.pipeline.batch.run"} | {
        a for a in callers if _floor(a) == "cli"
    }
    batch_users = {a for a, targets in GRAPH.items() for b in targets if b.startswith("pointalign.pipeline.batch")}
    assert {a for a in batch_users if not a.startswith(("pointalign.cli", "pointalign.pipeline.batch"))} == set()


def _cycles() -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), and modules importing themselves."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(GRAPH[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for module in sorted(GRAPH):
        if module not in index:
            visit(module)
    return found


def test_no_import_circles():
    assert _cycles() == []


@pytest.mark.parametrize(
    "edges, circle",
    [
        ({"a": {"b"}, "b": {"c"}, "c": {"a"}}, ["a", "b", "c"]),
        ({"a": {"b"}, "b": set(), "c": {"a"}}, None),
    ],
)
def test_the_circle_finder_finds_circles(monkeypatch, edges, circle):
    monkeypatch.setattr(f"{__name__}.GRAPH", edges)
    assert _cycles() == ([circle] if circle else [])


def test_every_package_says_what_it_is_for():
    for module, (path, package) in MODULES.items():
        if package:
            assert ast.get_docstring(ast.parse(path.read_text())), f"{module} has no docstring"

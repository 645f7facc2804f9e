"""The package's shape: no import cycle among tbsym's modules (imports inside functions included),
the symbolic layer never imported by the numeric one, no module over 600 lines, and no reference
to a file outside the repository."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "tbsym"


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path, known: set[str]) -> set[str]:
    """The tbsym modules ``path`` imports anywhere in its body (top level, functions, branches)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module_name(path) if path.name == "__init__.py" else module_name(path).rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
            # `from a.b import c` may import the module a.b.c or the name c of a.b
            names = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base for alias in node.names]
        else:
            continue
        for name in names:
            while name and name not in known:
                name = name.rpartition(".")[0]
            if name:
                found.add(name)
    return found


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    paths = sorted(PACKAGE.rglob("*.py"))
    known = {module_name(p) for p in paths}
    graph = {}
    for path in paths:
        name = module_name(path)
        # a package's __init__ is imported with each of its modules: not an edge of the cycle search
        graph[name] = {m for m in imported_modules(path, known) if m != name and not name.startswith(m + ".")}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected component of more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []
    counter = [0]

    def visit(node):
        index[node] = low[node] = counter[0]
        counter[0] += 1
        stack.append(node)
        on_stack.add(node)
        for other in graph.get(node, ()):
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in on_stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while True:
                other = stack.pop()
                on_stack.discard(other)
                component.append(other)
                if other == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_the_cycle_search_finds_a_cycle_it_is_given():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_among_tbsym_modules_lazy_imports_included(graph):
    assert cycles(graph) == []


def test_the_numeric_layer_never_imports_the_derivation(graph):
    offenders = {name: sorted(m for m in imports if m.startswith("tbsym.derive"))
                 for name, imports in graph.items() if name.startswith(("tbsym.solve", "tbsym.generated"))}
    assert {name: found for name, found in offenders.items() if found} == {}


def test_nothing_in_the_repository_refers_to_a_file_outside_it():
    pattern = re.compile(r"shared/spec|MODEL\.md|CASE-STUDY\.md|/work/")
    sources = [p for p in ROOT.rglob("*") if p.suffix in {".py", ".md", ".toml", ".json", ".txt"}
               and p.is_file() and not any(part.startswith(".") or part.endswith(".egg-info")
                                           for part in p.relative_to(ROOT).parts)
               and p != Path(__file__).resolve()]
    assert len(sources) > 50
    hits = [f"{p.relative_to(ROOT)}:{n}" for p in sources
            for n, line in enumerate(p.read_text(encoding="utf-8", errors="replace").splitlines(), 1)
            if pattern.search(line)]
    assert hits == []


def test_no_module_is_over_600_lines():
    """A module that long mixes jobs."""
    long = {str(p.relative_to(ROOT)): n for p in PACKAGE.rglob("*.py")
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > 600}
    assert long == {}


# The layers of tbsym.solve, lowest first: a module may import its own layer and lower ones only.
LAYERS = ("io", "model", "excitation", "engine", "config", "methods", "post", "study", "paper")
BELOW_EVERY_LAYER = ("tbsym.errors", "tbsym.validation", "tbsym.vehicle_schema", "tbsym.generated")


def layer_of(module: str) -> int | None:
    parts = module.split(".")
    if parts[:2] != ["tbsym", "solve"] or len(parts) < 3:
        return None
    return LAYERS.index(parts[2])


def test_every_solve_module_sits_in_a_layer():
    loose = [p.name for p in (PACKAGE / "solve").glob("*.py") if p.name != "__init__.py"]
    assert loose == []
    assert sorted(p.name for p in (PACKAGE / "solve").iterdir() if p.is_dir() and p.name != "__pycache__") \
        == sorted(LAYERS)


def test_a_lower_layer_never_imports_a_higher_one(graph):
    upward = []
    for name, imports in graph.items():
        mine = layer_of(name)
        if mine is None:
            continue
        for other in imports:
            theirs = layer_of(other)
            if other.startswith("tbsym.") and not other.startswith(("tbsym.solve", *BELOW_EVERY_LAYER)) \
                    and other != "tbsym":
                upward.append(f"{name} -> {other}")
            elif theirs is not None and theirs > mine:
                upward.append(f"{name} -> {other}")
    assert upward == []


def test_the_methods_know_no_source_by_name():
    """The engine, the methods (PEM, Monte Carlo, histories), post-processing and studies iterate
    over sources: none compares with, indexes by or looks up a source's name (a source is added
    in excitation/sources.py and config/sources.py)."""
    names = {"earthquake", "irregularity"}

    def is_name(node) -> bool:
        return isinstance(node, ast.Constant) and node.value in names

    branching = []
    for layer in ("engine", "methods", "post", "study"):
        for path in sorted((ROOT / "tbsym" / "solve" / layer).glob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                hit = (isinstance(node, ast.Compare) and any(map(is_name, [node.left, *node.comparators]))
                       or isinstance(node, ast.Subscript) and is_name(node.slice)
                       or isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                       and node.func.attr == "get" and node.args and is_name(node.args[0]))
                if hit:
                    branching.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not branching, branching


def test_every_source_a_case_may_name_has_a_builder():
    from tbsym.solve.config.sources import SOURCE_BUILDERS
    from tbsym.solve.model.defaults import SOURCES

    assert tuple(SOURCE_BUILDERS) == SOURCES

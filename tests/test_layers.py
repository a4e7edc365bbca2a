"""The import layers run one way: models <- systems <- diagrams, with no cycle.

Every module of the three packages is parsed (not imported): an import from ``systems`` into
``diagrams``, from ``models`` into either, an import cycle between project modules, or a
function-local import of a project module (the usual way to hide a cycle) fails the test. The
CLI alone imports its subcommands' modules lazily, so ``hrc --help`` stays quick.
"""

from __future__ import annotations

import ast
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
LAYERS = {"models": 0, "systems": 1, "diagrams": 2}  # a module may import its own layer or lower
LAZY_IMPORTS_ALLOWED = {"diagrams.cli"}


def _modules() -> dict[str, pathlib.Path]:
    found = {}
    for package in LAYERS:
        for path in sorted((REPO / package).rglob("*.py")):
            parts = path.relative_to(REPO).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            found[name] = path
    return found


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The project module an imported name belongs to (a package or a module), or None."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def imports_of(module: str) -> list[tuple[str, int, bool]]:
    """(imported project module, line, imported inside a function or class body)."""
    tree = ast.parse(MODULES[module].read_text(), filename=str(MODULES[module]))
    top = {id(node) for node in tree.body}
    for node in tree.body:  # imports guarded by `if TYPE_CHECKING:` etc. count as top level
        if isinstance(node, ast.If | ast.Try):
            top |= {id(n) for n in ast.walk(node)}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
        else:
            continue
        targets = {_resolve(n) for n in names} - {None, module}
        # `from pkg import sub` imports pkg and pkg.sub; keep the most specific name.
        targets = {t for t in targets if not any(o.startswith(t + ".") for o in targets)}
        found += [(t, node.lineno, id(node) not in top) for t in sorted(targets)]
    return found


GRAPH = {m: imports_of(m) for m in MODULES}


def test_the_packages_are_found():
    assert {"models.human_model", "systems.abc_intent_estimator", "diagrams.cli"} <= set(MODULES)
    assert any(t == "models.human_model" for t, _, _ in GRAPH["systems.human_arm_generator"])


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_only_its_own_layer_or_lower(module):
    layer = LAYERS[module.split(".")[0]]
    upward = [
        f"{MODULES[module].relative_to(REPO)}:{line} imports {target}"
        for target, line, _ in GRAPH[module]
        if LAYERS[target.split(".")[0]] > layer
    ]
    assert not upward, "\n".join(upward)


@pytest.mark.parametrize("module", sorted(set(MODULES) - LAZY_IMPORTS_ALLOWED))
def test_no_function_local_project_imports(module):
    local = [
        f"{MODULES[module].relative_to(REPO)}:{line} imports {target} inside a function"
        for target, line, nested in GRAPH[module]
        if nested
    ]
    assert not local, "\n".join(local)


def find_cycle(graph: dict[str, list[str]]) -> list[str] | None:
    """One import cycle as a module path, or None (depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node):
        state[node] = 1
        path.append(node)
        for nxt in graph.get(node, ()):
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_find_cycle_finds_one():
    assert find_cycle({"a": ["b"], "b": ["c"], "c": ["a"]}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": ["b"], "b": ["c"], "c": []}) is None


def test_no_import_cycle():
    # A package's __init__ runs before its modules; an edge into a package means its __init__.
    graph = {m: sorted({t for t, _, _ in GRAPH[m]}) for m in MODULES}
    cycle = find_cycle(graph)
    assert cycle is None, " -> ".join(cycle)

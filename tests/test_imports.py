"""The package's import graph, built from the source, has no cycle.

Every ``import`` counts, also those inside functions: a lazy import only hides a cycle until
someone moves it to the top of the module.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "rodocp"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def import_graph() -> dict[str, set[str]]:
    """Module → the rodocp modules it imports (a ``from pkg import name`` of a submodule
    counts as importing the submodule)."""
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                    base = ".".join(anchor + ([base] if base else []))
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    targets.add(sub if sub in modules else base)
        graph[name] = {t for t in targets if t in modules and t != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a list of modules, or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        state[node] = 2
        path.pop()
        return None

    for start in sorted(graph):
        if start not in state and (cycle := visit(start)):
            return cycle
    return None


def test_cycle_finder_sees_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_graph_resolves_package_and_relative_imports():
    graph = import_graph()
    assert "rodocp.robot" in graph["rodocp"]
    assert "rodocp.koopman.model" in graph["rodocp.koopman"]


def test_no_import_cycle_in_rodocp():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_every_module_that_compiles_code_has_its_whole_import_closure_in_the_cache_key():
    # issue #35: a hand-written list of sources left out control/nmpc.py and shape.py, so an
    # edit there reused stale compiled code
    from rodocp.compile import source_modules

    graph = import_graph()
    callers = {module_name(p) for p in PACKAGE.rglob("*.py")
               if "compiled_functions(" in p.read_text() and p.name != "compile.py"}
    assert {"rodocp.sim", "rodocp.control.prediction", "rodocp.rod.statics"} <= callers
    for module in callers | {"rodocp.rod.shooting"}:  # the callers, and the statics' builder
        closure, todo = set(), [module]
        while todo:
            m = todo.pop()
            if m not in closure:
                closure.add(m)
                todo += graph[m]
        closure -= {m for m in closure if (PACKAGE.parent / m.replace(".", "/")).is_dir()}
        assert set(source_modules(module)) == closure | {"rodocp.compile"}, module
    assert {"rodocp.control.nmpc", "rodocp.shape"} <= set(source_modules("rodocp.control.nmpc"))

"""The package's import structure (read with ast, nothing imported): the layers' rules and no cycles.

Every import statement counts, inside functions too (a function-local import is still a
dependency); only `if TYPE_CHECKING:` blocks are left out (they never run).
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "backend" / "bodyatlas"
CORE = ("body", "fitting", "spectrum", "manifold", "population", "sizing", "geometry")
NOT_FOR_THE_CORE = ("store", "worker", "api", "settings", "commands", "jobs", "cli", "observability", "webhooks")
SHARED = ("errors", "units")  # leaves every layer may import: they import nothing but each other


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in PACKAGE.rglob("*.py") if "migrations" not in p.parts}


def _runtime_nodes(tree: ast.AST):
    """The tree's nodes less the bodies of `if TYPE_CHECKING:`."""
    stack = [tree]
    while stack:
        node = stack.pop()
        yield node
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and getattr(child.test, "id", getattr(child.test, "attr", None)) == "TYPE_CHECKING":
                stack.extend(child.orelse)
                continue
            stack.append(child)


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """The package's modules that `name` imports: `from a.b import c` is a.b.c when c is a module, else a.b."""
    out = set()
    is_package = path.name == "__init__.py"
    for node in _runtime_nodes(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = name.split(".")[: len(name.split(".")) - node.level + (1 if is_package else 0)]
                base = ".".join(anchor + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        out.update(t for t in targets if t in known and t != name)
    return out


def graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods)
    return {name: imports_of(name, path, known) for name, path in mods.items()}


def layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, on_stack, stack, out, counter = {}, {}, set(), [], [], [0]
    for root in sorted(g):
        if root in index:
            continue
        work = [(root, iter(sorted(g[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(g[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    component = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        component.append(w)
                        if w == v:
                            break
                    if len(component) > 1:
                        out.append(sorted(component))
    return out


def test_the_walk_sees_the_package():
    """The rules below are only as good as the graph: it must see known edges of the package."""
    g = graph()
    assert len(g) > 80
    assert "bodyatlas.body.measurements" in g["bodyatlas.worker.tasks.measuring"]
    assert "bodyatlas.store.models" in g["bodyatlas.api.services.datasets"]
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_the_worker_does_not_import_the_api():
    bad = sorted((m, t) for m, ts in graph().items() if layer(m) == "worker" for t in ts if layer(t) == "api")
    assert not bad, f"worker -> api imports: {bad}"


def test_the_core_imports_no_service_code():
    bad = sorted((m, t) for m, ts in graph().items() if layer(m) in CORE for t in ts if layer(t) in NOT_FOR_THE_CORE)
    assert not bad, f"core -> service imports ({', '.join(NOT_FOR_THE_CORE)}): {bad}"


def test_every_part_of_the_package_has_a_layer():
    """A new top-level package or module must be placed (core, service or shared) before the rules above see it."""
    unplaced = sorted({layer(m) for m in graph()} - {""} - set(CORE) - set(NOT_FOR_THE_CORE) - set(SHARED))
    assert not unplaced, f"place these in CORE, NOT_FOR_THE_CORE or SHARED: {unplaced}"


def test_the_shared_leaves_import_only_each_other():
    bad = sorted((m, t) for m, ts in graph().items() if layer(m) in SHARED for t in ts if layer(t) not in SHARED)
    assert not bad, f"errors/units import: {bad}"


def test_no_import_cycles():
    found = cycles(graph())
    assert not found, f"import cycles: {found}"


# pydantic validators (their ValueError becomes the request's 422) and start-up settings checks
PLAIN_VALUE_ERRORS_ALLOWED = {"bodyatlas.api.schemas", "bodyatlas.settings"}


def test_bodyatlas_raises_input_errors_not_plain_value_errors():
    """Input errors are `bodyatlas.errors.InputError` (the API's 422); a plain `raise ValueError(...)` would be a 500.

    Catches a merge that brings new validation written the old way."""
    bad = []
    for name, path in modules().items():
        if name in PLAIN_VALUE_ERRORS_ALLOWED:
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Raise) and node.exc is not None:
                target = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                if isinstance(target, ast.Name) and target.id == "ValueError":
                    bad.append(f"{name}:{node.lineno}")
    assert not bad, f"raise InputError (bodyatlas.errors) instead of ValueError at: {bad}"

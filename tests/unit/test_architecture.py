"""The package's import structure (read with ast, nothing imported): the layers' rules and no cycles.

Every import statement counts, inside functions too (a function-local import is still a
dependency); only `if TYPE_CHECKING:` blocks are left out (they never run).
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "backend" / "bodyatlas"
CORE = ("body", "inertia", "fitting", "spectrum", "manifold", "population", "sizing", "geometry")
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


# the core takes arguments and a `progress(fraction, message)` callback: the CLI draws the bars, the worker
# reports job progress, settings are read by the service and passed in
NOT_IN_THE_CORE = {"tqdm": "a progress bar (take a progress callback)", "print": "printing (return or report it)",
                   "os.environ": "the environment (take an argument)", "os.getenv": "the environment (take an argument)",
                   "get_settings": "settings (take an argument)", "pydantic_settings": "settings (take an argument)"}
# the one environment read left: the folder of derived, rebuildable caches (template arrays, joint regressor),
# read where `load_template()` is called with no arguments all over the package
ENVIRONMENT_READS_ALLOWED = {"bodyatlas.body.template"}


def _core_uses(path: Path) -> list[tuple[int, str]]:
    found = []
    for node in _runtime_nodes(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name.split(".")[0]) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level:
            found.append((node.lineno, (node.module or "").split(".")[0]))
            found += [(node.lineno, a.name) for a in node.names if a.name == "get_settings"]
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("print", "get_settings"):
            found.append((node.lineno, node.func.id))
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "os":
            found.append((node.lineno, f"os.{node.attr}"))
    return [(line, what) for line, what in found if what in NOT_IN_THE_CORE]


def test_the_core_draws_no_bars_prints_nothing_and_reads_no_settings():
    bad = []
    for name, path in modules().items():
        if layer(name) not in CORE:
            continue
        for line, what in _core_uses(path):
            if what.startswith("os.") and name in ENVIRONMENT_READS_ALLOWED:
                continue
            bad.append(f"{name}:{line} {NOT_IN_THE_CORE[what]}")
    assert not bad, f"the core must not use: {bad}"


def test_the_core_rule_sees_what_it_forbids(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("import os\nfrom tqdm import tqdm\nprint(os.environ.get('X'))\n"
                     "from bodyatlas.settings import get_settings\n")
    assert {what for _, what in _core_uses(probe)} == {"tqdm", "print", "os.environ", "get_settings"}

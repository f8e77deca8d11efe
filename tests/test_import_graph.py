"""The library's house rules, read from its source (AST, stdlib only): data flows scenario ->
planner -> result -> mission -> link, and each layer knows only the ones below it.

- ``gcs_planner`` never imports the service (``api``, nor fastapi or uvicorn, which only the
  service needs);
- the planner never reaches MAVLink (``gcs_planner.mavlink`` or ``pymavlink``), not even through
  another module: only the layers in :data:`MAY_REACH_MAVLINK` may;
- no import cycles, neither among modules nor among layers (``gcs_planner.planners`` and
  ``gcs_planner.fixed_points`` are two layers);
- the service (``api``) has no import cycle either, among its modules or its layers
  (``api.routers`` is one); what it imports of the library is the library's own affair.

Every import counts: at module level, inside functions, under ``if TYPE_CHECKING:`` (a type
hint that names a module above is still knowledge of it), and ``importlib.import_module`` of a
literal name. Importing ``a.b.c`` also depends on
the package ``a.b`` whose ``__init__`` runs first, unless the importer lives in that package;
the root package ``gcs_planner`` (a facade that re-exports) is such a package for every module.

:data:`KNOWN` lists the library's offenders of today, which other changes are removing (the
service's list, :data:`SERVICE_KNOWN`, is empty and stays so). A new offender fails; a known
one that is gone makes ``test_the_allow_list_names_only_offenders_that_remain`` skip with the
entries to delete, and the list is to be emptied, not extended.
"""

from __future__ import annotations

import ast
import functools
from collections import defaultdict
from collections.abc import Iterable, Iterator
from pathlib import Path

import pytest

PACKAGE = "gcs_planner"
SOURCE = Path(__file__).resolve().parents[1] / PACKAGE
SERVICE_SOURCE = SOURCE.parent / "api"

#: layers that may import gcs_planner.mavlink or pymavlink, directly or through others: the link
#: itself, missions (their items are MAVLink's), and the command line that wires them together
MAY_REACH_MAVLINK = ("gcs_planner.mavlink", "gcs_planner.mission", "gcs_planner.cli",
                     "gcs_planner.__main__")
MAVLINK = ("gcs_planner.mavlink", "pymavlink")
#: the service and what only the service needs (its extra in pyproject.toml)
SERVICE = ("api", "fastapi", "starlette", "uvicorn", "sse_starlette")

Edge = tuple[str, str]
Graph = dict[str, set[str]]

#: today's offenders, to be removed (not added to): kind -> edges (importer, imported)
KNOWN: dict[str, frozenset[Edge]] = {
    "service": frozenset(),
    "module cycle": frozenset(),
    "layer cycle": frozenset(),
    "mavlink": frozenset(),
}
#: the service's offenders: none, and none are to be added
SERVICE_KNOWN: dict[str, frozenset[Edge]] = {
    "module cycle": frozenset(),
    "layer cycle": frozenset(),
}


def module_name(path: Path, source: Path) -> str:
    parts = path.relative_to(source.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def imported_names(tree: ast.AST, module: str, package: bool) -> Iterator[tuple[str, ...]]:
    """Every import anywhere in ``tree``, as the names it may mean, most specific first:
    ``import a.b`` gives ``("a.b",)``, ``from a import n`` gives ``("a.n", "a")`` (``n`` may
    be a module or a name in ``a``)."""
    here = module if package else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from ((alias.name,) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = here.split(".")
                anchor = anchor[:len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            for alias in node.names:
                yield (base,) if alias.name == "*" else (f"{base}.{alias.name}", base)
        elif isinstance(node, ast.Call) and node.args and _is_import_call(node.func):
            first = node.args[0]
            if isinstance(first, ast.Constant) and isinstance(first.value, str):
                yield (first.value,)


def _is_import_call(func: ast.expr) -> bool:
    """``importlib.import_module(...)``, ``import_module(...)`` or ``__import__(...)``."""
    name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
    return name in ("import_module", "__import__")


def resolve(name: str, modules: set[str]) -> str | None:
    """The module of ours that ``name`` is or lies in; ``None`` for another distribution."""
    while name:
        if name in modules:
            return name
        name = name.rpartition(".")[0]
    return None


def enclosing_packages(imported: str, importer: str) -> Iterator[str]:
    """Packages whose ``__init__`` runs when ``importer`` imports ``imported``: every parent of
    ``imported`` that does not also contain ``importer``."""
    parts = imported.split(".")
    for n in range(1, len(parts)):
        parent = ".".join(parts[:n])
        if not (importer == parent or importer.startswith(parent + ".")):
            yield parent


@functools.cache
def build_graph(source: Path = SOURCE) -> tuple[Graph, Graph]:
    """(module -> modules of the package that it imports, module -> other modules it imports)
    for the package in directory ``source``; read once a directory (the tests do not change
    it), so callers must not modify the graphs."""
    files = {module_name(p, source): p for p in source.rglob("*.py")}
    modules = set(files)
    ours: Graph = {m: set() for m in modules}
    others: Graph = {m: set() for m in modules}
    for module, path in files.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for names in imported_names(tree, module, is_package(path)):
            target = resolve(names[0], modules)
            if target is None:
                if names[-1].split(".")[0] != source.name:
                    others[module].add(names[-1])
                continue
            for dep in (*enclosing_packages(target, module), target):
                if dep != module:
                    ours[module].add(dep)
    return ours, others


def layer(module: str) -> str:
    """The first component below the root: gcs_planner.planners.plus.geometry ->
    gcs_planner.planners."""
    return ".".join(module.split(".")[:2])


def layer_graph(graph: Graph, root: str = PACKAGE) -> Graph:
    """The layers below the root package ``root`` and which layers each imports."""
    layers: Graph = defaultdict(set)
    for module, deps in graph.items():
        if module == root:
            continue
        layers.setdefault(layer(module), set())  # every layer is a node
        for dep in deps:
            if dep != root and layer(dep) != layer(module):
                layers[layer(module)].add(layer(dep))
    return dict(layers)


def components(graph: Graph) -> list[set[str]]:
    """Strongly connected components with more than one node (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[set[str]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.get(root, ()))))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            for child in children:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = set()
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.add(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(component)
    return found


def cyclic_edges(graph: Graph) -> set[Edge]:
    """Edges that lie on some cycle: both ends in one strongly connected component."""
    edges: set[Edge] = set()
    for component in components(graph):
        edges |= {(a, b) for a in component for b in graph[a] if b in component}
    return edges


def path_between(graph: Graph, start: str, goal: str) -> list[str]:
    """A shortest import chain start -> ... -> goal (breadth first)."""
    previous: dict[str, str | None] = {start: None}
    frontier = [start]
    while frontier:
        nxt = []
        for node in frontier:
            for child in sorted(graph.get(node, ())):
                if child not in previous:
                    previous[child] = node
                    nxt.append(child)
        frontier = nxt
        if goal in previous:
            break
    chain = [goal]
    while (step := previous[chain[-1]]) is not None:
        chain.append(step)
    return chain[::-1]


def cycle_through(graph: Graph, edge: Edge) -> str:
    a, b = edge
    return " -> ".join([a, *path_between(graph, b, a)])


def service_imports(graph: Graph, others: Graph) -> set[Edge]:
    return {(m, name) for m, names in others.items() for name in names
            if name.split(".")[0] in SERVICE}


def mavlink_reach(graph: Graph, others: Graph
                  ) -> dict[str, list[str]]:
    """Modules outside :data:`MAY_REACH_MAVLINK` that import MAVLink, directly or not ->
    one chain that shows it."""
    def is_mavlink(name: str) -> bool:
        return any(name == m or name.startswith(m + ".") for m in MAVLINK)

    def allowed(module: str) -> bool:
        return any(module == m or module.startswith(m + ".") for m in MAY_REACH_MAVLINK)

    chains: dict[str, list[str]] = {}
    for module in sorted(graph):
        if allowed(module) or is_mavlink(module):
            continue
        seen, frontier = {module: [module]}, [module]
        while frontier and module not in chains:
            nxt = []
            for node in frontier:
                hits = sorted(n for n in others[node] if is_mavlink(n))
                hits += sorted(n for n in graph[node] if is_mavlink(n))
                if hits:
                    chains[module] = [*seen[node], hits[0]]
                    break
                for child in sorted(graph[node]):
                    if child not in seen:
                        seen[child] = [*seen[node], child]
                        nxt.append(child)
            frontier = nxt
    return chains


def present_offenders(source: Path = SOURCE) -> dict[str, set[Edge]]:
    graph, others = build_graph(source)
    return {
        "service": service_imports(graph, others),
        "module cycle": cyclic_edges(graph),
        "layer cycle": cyclic_edges(layer_graph(graph, source.name)),
        "mavlink": {(m, chain[-1]) for m, chain in mavlink_reach(graph, others).items()},
    }


def describe(kind: str, edges: Iterable[Edge], source: Path = SOURCE) -> list[str]:
    graph, others = build_graph(source)
    layers = layer_graph(graph, source.name)
    chains = mavlink_reach(graph, others)
    lines = []
    for edge in sorted(edges):
        if kind == "module cycle":
            lines.append(f"cycle: {cycle_through(graph, edge)}")
        elif kind == "layer cycle":
            lines.append(f"layer cycle: {cycle_through(layers, edge)}")
        elif kind == "mavlink":
            lines.append("reaches MAVLink: " + " -> ".join(chains[edge[0]]))
        else:
            lines.append(f"{edge[0]} imports the service ({edge[1]})")
    return lines


# --- the graph reader itself, on small cases ------------------------------------------------

def test_imports_inside_functions_relative_ones_and_import_module_are_read() -> None:
    tree = ast.parse("def f():\n    from . import terrain\n    from ..mavlink import link\n"
                     "    import pymavlink.mavutil\n    importlib.import_module('api.main')\n"
                     "    importlib.import_module(f'gcs_planner.cli.{name}')\n")
    names = set(imported_names(tree, "gcs_planner.planners.base", package=False))
    assert names == {("gcs_planner.planners.terrain", "gcs_planner.planners"),
                     ("gcs_planner.mavlink.link", "gcs_planner.mavlink"),
                     ("pymavlink.mavutil",), ("api.main",)}


def test_cycles_are_found_and_named() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cyclic_edges(graph) == {("a", "b"), ("b", "c"), ("c", "a")}
    assert cycle_through(graph, ("c", "a")) == "c -> a -> b -> c"
    assert cyclic_edges({"a": {"b"}, "b": set()}) == set()


def test_a_submodule_import_runs_the_packages_above_it_but_not_the_importers_own() -> None:
    assert list(enclosing_packages("gcs_planner.planners.base", "gcs_planner.fixed_points")) \
        == ["gcs_planner.planners"]
    assert list(enclosing_packages("gcs_planner.planners.base",
                                   "gcs_planner.planners.plus")) == []


def write_package(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / "gcs_planner" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root / "gcs_planner"


def test_a_service_import_a_cycle_and_a_planner_reaching_mavlink_are_each_named(
        tmp_path: Path) -> None:
    source = write_package(tmp_path, {
        "__init__.py": "",
        "cli.py": "def serve():\n    from api.main import create_app\n",
        "scenario.py": "from gcs_planner import terrain\n",
        "terrain.py": "def f():\n    from gcs_planner.scenario import Scenario\n",
        "planners/__init__.py": "from gcs_planner.mission import build\n",
        "mission/__init__.py": "",
        "mission/build.py": "from pymavlink.dialects.v20 import common\n",
    })
    found = present_offenders(source)
    assert found["service"] == {("gcs_planner.cli", "api.main")}
    assert found["module cycle"] == found["layer cycle"] == {
        ("gcs_planner.scenario", "gcs_planner.terrain"),
        ("gcs_planner.terrain", "gcs_planner.scenario")}
    assert found["mavlink"] == {("gcs_planner.planners", "pymavlink.dialects.v20")}
    assert describe("mavlink", found["mavlink"], source) == [
        "reaches MAVLink: gcs_planner.planners -> "
        "gcs_planner.mission.build -> pymavlink.dialects.v20"]
    assert describe("module cycle", [("gcs_planner.terrain", "gcs_planner.scenario")],
                    source) == [
        "cycle: gcs_planner.terrain -> gcs_planner.scenario -> gcs_planner.terrain"]


def test_the_reader_sees_the_real_package() -> None:
    graph, others = build_graph()
    assert "gcs_planner.planners.separate_jade" in graph["gcs_planner.planners"]
    assert "numpy" in others["gcs_planner.evaluation"]


# --- the rules ---------------------------------------------------------------------------

@pytest.mark.parametrize("kind", sorted(KNOWN))
def test_no_new_service_import_mavlink_reach_or_cycle_appears(kind: str) -> None:
    new = present_offenders()[kind] - KNOWN[kind]
    assert not new, "\n".join(describe(kind, new))


def test_the_allow_list_names_only_offenders_that_remain() -> None:
    present = present_offenders()
    stale = [f"{kind}: {edge[0]} -> {edge[1]}" for kind, edges in KNOWN.items()
             for edge in sorted(edges - present[kind])]
    if stale:
        pytest.skip("fixed, delete from KNOWN in tests/test_import_graph.py: " + "; ".join(stale))


@pytest.mark.parametrize("kind", sorted(SERVICE_KNOWN))
def test_the_service_has_no_import_cycle(kind: str) -> None:
    new = present_offenders(SERVICE_SOURCE)[kind] - SERVICE_KNOWN[kind]
    assert not new, "\n".join(describe(kind, new, SERVICE_SOURCE))


def test_the_service_graph_is_read_from_the_service_package() -> None:
    graph, others = build_graph(SERVICE_SOURCE)
    assert "api.records" in graph["api.store"] and "api.records" in graph["api.models"]
    assert "gcs_planner.scenario" in others["api.main"]

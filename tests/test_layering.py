"""The package's import layering and the absence of import cycles, read from the source with
``ast`` (every ``import`` / ``from ... import`` statement, inside functions too).

Layers, bottom up (a module may import only what its layer lists, plus the standard library and
third-party packages):

* ``merge_marl.games``: nothing of merge_marl;
* ``merge_marl.registry``: nothing of merge_marl;
* ``merge_marl._numba_cache`` (the cache guard ``__init__`` runs first): nothing of merge_marl;
* ``merge_marl.sim.*``: sim, games;
* ``merge_marl.planning.*``: sim, games, planning;
* ``merge_marl.envs.*``: sim, games, envs, registry;
* ``merge_marl.policies.*`` (``policies/``): sim, games, planning, registry, policies;
* ``merge_marl.baselines.*`` (``baselines/``): sim, games, planning, registry, baselines;
* ``merge_marl.eval.*``: anything but ``merge_marl.cli`` and ``merge_marl.demo``;
* on top (may import anything): ``merge_marl`` (``__init__``), ``merge_marl.cli``,
  ``merge_marl.demo``, ``merge_marl.merge_v2``, ``merge_marl.merge_v3``.

Cycles: module-level and function-level imports are both edges of the module graph (a lazy
import still makes the two modules depend on each other); ``merge_marl`` itself (its
``__init__`` resolves names lazily) is left out of the graph.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "merge_marl"

#: (source folder relative to ROOT, dotted package it is installed as); see pyproject.toml
SOURCE_DIRS = (("merge_marl", "merge_marl"), ("policies", "merge_marl.policies"),
               ("baselines", "merge_marl.baselines"))

TOP = "top"
#: which layers each layer may import (its own included where listed)
ALLOWED: dict[str, frozenset[str]] = {
    "games": frozenset(),
    "registry": frozenset(),
    "_numba_cache": frozenset(),
    "sim": frozenset({"sim", "games"}),
    "planning": frozenset({"sim", "games", "planning"}),
    "envs": frozenset({"sim", "games", "envs", "registry"}),
    "policies": frozenset({"sim", "games", "planning", "registry", "policies"}),
    "baselines": frozenset({"sim", "games", "planning", "registry", "baselines"}),
    "eval": frozenset({"games", "registry", "sim", "planning", "envs", "policies", "baselines",
                       "eval", TOP}),
    TOP: frozenset({"games", "registry", "sim", "planning", "envs", "policies", "baselines",
                    "eval", "_numba_cache", TOP}),
}
#: top-level modules eval may not import (the rest of the top layer it may)
EVAL_FORBIDDEN = frozenset({"merge_marl.cli", "merge_marl.demo"})
_TOP_MODULES = frozenset({"merge_marl", "merge_marl.cli", "merge_marl.demo", "merge_marl.merge_v1",
                          "merge_marl.merge_v2", "merge_marl.merge_v3"})
_SUBPACKAGE_LAYERS = ("sim", "planning", "envs", "eval", "policies", "baselines")


class Import(NamedTuple):
    target: str  # the imported merge_marl module, dotted
    file: str  # relative to the repository root
    line: int


# --------------------------------------------------------------------------- the checker
def layer_of(module: str) -> str | None:
    """The layer of a merge_marl module (None: a module no layer rule covers)."""
    if module in _TOP_MODULES:
        return TOP
    if module in ("merge_marl.games", "merge_marl.registry", "merge_marl._numba_cache"):
        return module.rsplit(".", 1)[1]
    for layer in _SUBPACKAGE_LAYERS:
        prefix = f"{PACKAGE}.{layer}"
        if module == prefix or module.startswith(prefix + "."):
            return layer
    return None


def upward_imports(graph: Mapping[str, Iterable[Import]]) -> list[str]:
    """Every import that breaks the layer rules, as ``"module -> imported (file:line)"``."""
    bad = []
    for module in sorted(graph):
        src = layer_of(module)
        for imp in graph[module]:
            dst = layer_of(imp.target)
            if src is None:
                why = f"{module} is in no layer"
            elif dst is None:
                why = f"{imp.target} is in no layer"
            elif dst not in ALLOWED[src]:
                why = f"{src} may not import {dst}"
            elif src == "eval" and imp.target in EVAL_FORBIDDEN:
                why = "eval may not import cli/demo"
            else:
                continue
            bad.append(f"{module} -> {imp.target} ({imp.file}:{imp.line}) [{why}]")
    return bad


def strongly_connected_components(edges: Mapping[str, Iterable[str]]) -> list[list[str]]:
    """Tarjan's algorithm (iterative); components as sorted lists, in no particular order."""
    nodes = sorted(set(edges) | {t for ts in edges.values() for t in ts})
    succ = {n: sorted(set(edges.get(n, ()))) for n in nodes}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for start in nodes:
        if start in index:
            continue
        work = [(start, iter(succ[start]))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[node])
                if low[node] == index[node]:
                    comp = []
                    while True:
                        m = stack.pop()
                        on_stack.discard(m)
                        comp.append(m)
                        if m == node:
                            break
                    out.append(sorted(comp))
            elif child not in index:
                index[child] = low[child] = counter
                counter += 1
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(succ[child])))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return out


def import_cycles(graph: Mapping[str, Iterable[Import]]) -> list[str]:
    """Every strongly connected component of more than one module (``merge_marl`` itself left
    out), with the modules named and the imports that close it, one line each."""
    graph = {m: list(imps) for m, imps in graph.items() if m != PACKAGE}
    edges = {m: [i.target for i in imps if i.target != PACKAGE and i.target != m]
             for m, imps in graph.items()}
    found = []
    for comp in sorted(strongly_connected_components(edges)):
        if len(comp) < 2:
            continue
        members = set(comp)
        lines = [f"import cycle among {', '.join(comp)}:"]
        lines += [f"    {m} -> {i.target} ({i.file}:{i.line})"
                  for m in comp for i in graph.get(m, ()) if i.target in members]
        found.append("\n".join(lines))
    return found


# --------------------------------------------------------------------------- reading the source
def module_name(path: Path) -> tuple[str, bool] | None:
    """``(dotted module name, is a package __init__)`` of a source file, None if outside."""
    rel = path.resolve().relative_to(ROOT)
    for folder, package in SOURCE_DIRS:
        if rel.parts[0] != folder:
            continue
        parts = list(rel.with_suffix("").parts[1:])
        is_init = parts[-1] == "__init__"
        if is_init:
            parts.pop()
        return ".".join([package, *parts]), is_init
    return None


def _resolve_from(module: str, is_package: bool, level: int, name: str | None) -> str:
    """The absolute module a ``from <dots><name> import ...`` in ``module`` refers to."""
    if level == 0:
        return name or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    if level - 1 > len(base) - 1:
        raise ImportError(f"relative import beyond the top-level package in {module}")
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def imports_of_source(source: str, module: str, is_package: bool, file: str,
                      known: Iterable[str]) -> list[Import]:
    """The merge_marl imports of one module's source, anywhere in it. ``from pkg import x``
    counts as importing ``pkg.x`` when that is a known module, else ``pkg``."""
    known = set(known)
    found = []
    for node in ast.walk(ast.parse(source, filename=file)):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve_from(module, is_package, node.level, node.module)
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base
                       for alias in node.names]
        else:
            continue
        for target in targets:
            if target == PACKAGE or target.startswith(PACKAGE + "."):
                found.append(Import(target, file, node.lineno))
    return sorted(set(found), key=lambda i: (i.line, i.target))


def source_files() -> list[Path]:
    files = sorted((ROOT / "merge_marl").rglob("*.py"))
    files += sorted((ROOT / "policies").glob("*.py")) + sorted((ROOT / "baselines").glob("*.py"))
    return files


def package_graph() -> dict[str, list[Import]]:
    """module -> its merge_marl imports, over the whole package as it is on disk."""
    modules = {}
    for path in source_files():
        name = module_name(path)
        if name is not None:
            modules[name[0]] = (path, name[1])
    graph = {}
    for module, (path, is_init) in modules.items():
        rel = path.resolve().relative_to(ROOT).as_posix()
        graph[module] = imports_of_source(path.read_text(encoding="utf-8"), module, is_init, rel,
                                          modules)
    return graph


# --------------------------------------------------------------------------- the tests
def test_no_upward_import_and_no_import_cycle():
    graph = package_graph()
    # the walk really saw the package (a checker over nothing passes vacuously)
    for module in ("merge_marl", "merge_marl.games", "merge_marl.registry", "merge_marl.sim.world",
                   "merge_marl.sim.idm", "merge_marl.envs.parallel", "merge_marl.eval.runner",
                   "merge_marl.policies.idm", "merge_marl.baselines.ne_mpc", "merge_marl.cli"):
        assert module in graph, f"{module} not found among {sorted(graph)}"
    assert any(i.target == "merge_marl.sim.idm" for i in graph["merge_marl.policies.idm"])
    upward = upward_imports(graph)
    cycles = import_cycles(graph)
    report = []
    if upward:
        report += ["imports that break the layering:", *(f"  {u}" for u in upward)]
    if cycles:
        report += ["import cycles:", *(f"  {c}" for c in cycles)]
    assert not report, "\n".join(report)


def test_sim_and_planning_import_no_policy_baseline_or_eval():
    # spelled out on its own (it follows from the layer table): function-level imports too
    graph = package_graph()
    checked = 0
    bad = []
    for module, imps in graph.items():
        if layer_of(module) not in ("sim", "planning"):
            continue
        checked += 1
        bad += [f"{module} -> {i.target} ({i.file}:{i.line})" for i in imps
                if layer_of(i.target) in ("policies", "baselines", "eval")]
    assert checked >= 8
    assert not bad, "\n".join(bad)


def test_checker_finds_a_known_cycle_and_a_known_upward_import():
    graph = {
        "merge_marl.games": [],
        "merge_marl.sim.a": [Import("merge_marl.games", "sim/a.py", 1),
                             Import("merge_marl.policies.p", "sim/a.py", 9)],  # upward
        "merge_marl.policies.p": [Import("merge_marl.sim.a", "p.py", 2)],  # closes a cycle
        "merge_marl.eval.x": [Import("merge_marl.eval.y", "eval/x.py", 3),
                              Import("merge_marl", "eval/x.py", 4)],
        "merge_marl.eval.y": [Import("merge_marl.eval.x", "eval/y.py", 5),
                              Import("merge_marl.envs.e", "eval/y.py", 6)],
        "merge_marl.envs.e": [Import("merge_marl.registry", "envs/e.py", 7)],
        "merge_marl.registry": [],
        "merge_marl": [Import("merge_marl.eval.x", "__init__.py", 8)],  # not part of the graph
        "merge_marl.cli": [Import("merge_marl.eval.x", "cli.py", 10)],
        "merge_marl.eval.z": [Import("merge_marl.cli", "eval/z.py", 11)],  # eval -> cli
        "merge_marl.games2": [],  # no layer
    }
    upward = upward_imports(graph)
    assert [u.split(" [")[0] for u in upward] == [
        "merge_marl.eval.z -> merge_marl.cli (eval/z.py:11)",
        "merge_marl.sim.a -> merge_marl.policies.p (sim/a.py:9)",
    ]
    assert upward_imports({"merge_marl.games2": [Import("merge_marl.games", "g.py", 1)]}) == [
        "merge_marl.games2 -> merge_marl.games (g.py:1) [merge_marl.games2 is in no layer]"]
    cycles = import_cycles(graph)
    assert len(cycles) == 2
    eval_cycle = next(c for c in cycles if "eval" in c.splitlines()[0])
    assert eval_cycle.splitlines() == [
        "import cycle among merge_marl.eval.x, merge_marl.eval.y:",
        "    merge_marl.eval.x -> merge_marl.eval.y (eval/x.py:3)",
        "    merge_marl.eval.y -> merge_marl.eval.x (eval/y.py:5)",
    ]
    other = next(c for c in cycles if c is not eval_cycle)
    assert other.splitlines()[0] == "import cycle among merge_marl.policies.p, merge_marl.sim.a:"
    # a three-module cycle and a self-import (not a cycle of modules)
    ring = {"merge_marl.sim.a": [Import("merge_marl.sim.b", "a", 1)],
            "merge_marl.sim.b": [Import("merge_marl.sim.c", "b", 1)],
            "merge_marl.sim.c": [Import("merge_marl.sim.a", "c", 1),
                                 Import("merge_marl.sim.c", "c", 2)],
            "merge_marl.sim.d": [Import("merge_marl.sim.a", "d", 1)]}
    assert [c.splitlines()[0] for c in import_cycles(ring)] == [
        "import cycle among merge_marl.sim.a, merge_marl.sim.b, merge_marl.sim.c:"]
    assert import_cycles({"merge_marl.sim.a": [Import("merge_marl.sim.a", "a", 1)]}) == []
    # the clean parts alone pass
    clean = {m: graph[m] for m in ("merge_marl.games", "merge_marl.envs.e", "merge_marl.registry",
                                   "merge_marl.cli")}
    assert upward_imports(clean) == [] and import_cycles(clean) == []


def test_reader_resolves_relative_and_function_level_imports():
    known = {"merge_marl", "merge_marl.games", "merge_marl.registry", "merge_marl.sim",
             "merge_marl.sim.road", "merge_marl.sim.world", "merge_marl.policies",
             "merge_marl.policies.idm", "merge_marl.eval", "merge_marl.eval.runner"}
    source = "\n".join([
        "from __future__ import annotations",                  # 1 not merge_marl: ignored
        "from merge_marl import games",                        # 2 -> merge_marl.games
        "from merge_marl.sim import road, TS",                 # 3 -> sim.road and sim
        "from . import world",                                 # 4 -> merge_marl.sim.world
        "from .road import LANE_WIDTH",                        # 5 -> merge_marl.sim.road
        "from .. import registry",                             # 6 -> merge_marl.registry
        "import merge_marl.eval.runner as r",                  # 7 -> merge_marl.eval.runner
        "def f():",
        "    if True:",
        "        from ..policies.idm import IDMPolicy",        # 10 -> merge_marl.policies.idm
        "    class C:",
        "        def g(self):",
        "            import merge_marl",                       # 13 -> merge_marl
        "import numpy as np",                                  # 14 third party: ignored
    ])
    got = imports_of_source(source, "merge_marl.sim.world", False, "sim/world.py", known)
    assert [(i.target, i.line) for i in got] == [
        ("merge_marl.games", 2), ("merge_marl.sim", 3), ("merge_marl.sim.road", 3),
        ("merge_marl.sim.world", 4), ("merge_marl.sim.road", 5), ("merge_marl.registry", 6),
        ("merge_marl.eval.runner", 7), ("merge_marl.policies.idm", 10), ("merge_marl", 13),
    ]
    assert all(i.file == "sim/world.py" for i in got)
    # in a package __init__, one dot is the package itself
    got = imports_of_source("from . import road\nfrom .. import games\n", "merge_marl.sim", True,
                            "sim/__init__.py", known)
    assert [i.target for i in got] == ["merge_marl.sim.road", "merge_marl.games"]
    # the installed names of the top-level source folders
    assert module_name(ROOT / "policies" / "idm.py") == ("merge_marl.policies.idm", False)
    assert module_name(ROOT / "baselines" / "__init__.py") == ("merge_marl.baselines", True)
    assert module_name(ROOT / "merge_marl" / "sim" / "road.py") == ("merge_marl.sim.road", False)
    assert module_name(ROOT / "merge_marl" / "__init__.py") == ("merge_marl", True)
    # and a relative import in policies/ resolves inside merge_marl.policies
    got = imports_of_source("from .style import x\nfrom ..sim import road\n",
                            "merge_marl.policies.egt", False, "policies/egt.py",
                            known | {"merge_marl.policies.style"})
    assert [i.target for i in got] == ["merge_marl.policies.style", "merge_marl.sim.road"]

"""The layout of the hapgen package: no import cycles, and the layers import downwards only.

The import graph is read from the source with ``ast`` (nothing is imported to build it):
every ``import`` and ``from ... import`` statement of every module of hapgen.derivations,
hapgen.codegen and hapgen.runtime, at module level and inside functions, classes and
``if`` blocks alike (a cycle hidden in a function is still a cycle), with relative imports
resolved.  Layers: derivations (sympy) imports neither codegen nor runtime; codegen
imports runtime only from its command line, ``codegen/cli*.py``, which dispatches to the
runtime's commands.
"""
from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

SUBPACKAGES = ("derivations", "codegen", "runtime")

# Cycles known and not yet broken, each with why; the test fails on any other cycle, and
# on an entry here that no longer exists (remove it then).
KNOWN_CYCLES: set[frozenset[str]] = set()   # none left; an entry here must name a real cycle


def package_modules() -> dict[str, Path]:
    """{dotted module name: file} for every .py file of the three subpackages, found where
    they are imported from (so the test reads the code that runs)."""
    modules = {}
    for sub in SUBPACKAGES:
        root = Path(importlib.import_module(f"hapgen.{sub}").__file__).parent
        for path in sorted(root.rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join(["hapgen", sub, *parts])] = path
    return modules


def _is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def _target(name: str, modules: dict) -> str | None:
    """The module of the package that importing ``name`` runs last: the longest prefix of
    ``name`` that is one of ``modules`` (None for a module outside hapgen)."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        prefix = ".".join(parts[:k])
        if prefix in modules:
            return prefix
    return None


def imports_of(module: str, path: Path, modules: dict) -> set[str]:
    """The package modules that ``module`` (its source at ``path``) imports anywhere."""
    tree = ast.parse(path.read_text(), str(path))
    package = module if _is_package(path) else module.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                if node.level > 1:
                    base = base[:-(node.level - 1)]
                base = ".".join(base + ([node.module] if node.module else []))
            else:
                base = node.module
            # `from X import Y` imports the module X.Y when there is one, else X
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                     for a in node.names]
        else:
            continue
        for n in names:
            t = _target(n, modules)
            if t is not None and t != module:
                out.add(t)
    return out


def import_graph() -> dict[str, set[str]]:
    modules = package_modules()
    return {m: imports_of(m, p, modules) for m, p in modules.items()}


def components(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm,
    iterative): each holds every module of one tangle of cycles."""
    index, low, on_stack, stack, sccs = {}, {}, set(), [], []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    scc = set()
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        scc.add(w)
                        if w == v:
                            break
                    if len(scc) > 1:
                        sccs.append(scc)
    return sccs


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One shortest cycle (a list of modules, first = last) through each component."""
    return [_cycle_in(scc, graph) for scc in components(graph)]


def _cycle_in(scc: set[str], graph: dict[str, set[str]]) -> list[str]:
    """A shortest cycle through the first module of ``scc`` (breadth-first inside it)."""
    start = min(scc)
    parent = {start: None}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & scc):
                if w == start:
                    path = [v]
                    while parent[path[-1]] is not None:
                        path.append(parent[path[-1]])
                    return path[::-1] + [start]
                if w not in parent:
                    parent[w] = v
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(f"no cycle found in the component {sorted(scc)}")


def _short(m: str) -> str:
    return m.removeprefix("hapgen.")


@pytest.fixture(scope="module")
def graph():
    return import_graph()


def test_the_graph_sees_every_kind_of_import(graph):
    """The reader is not vacuous: known edges of each kind are in the graph (module level,
    inside a function, relative), and the three layers are all there."""
    assert "hapgen.derivations.spec" in graph["hapgen.derivations.dh_robot"]
    assert "hapgen.runtime.studies.pruning_check" in graph["hapgen.runtime.scene"]   # in a function
    assert len([m for m in graph if m.startswith("hapgen.runtime.studies.")]) >= 5
    assert all(any(m.startswith(f"hapgen.{s}.") for m in graph) for s in SUBPACKAGES)


def test_imports_of_resolves_relative_and_nested_imports(tmp_path):
    files = {"hapgen.x.a": tmp_path / "a.py", "hapgen.x.b": tmp_path / "b.py",
             "hapgen.x.sub": tmp_path / "sub" / "__init__.py",
             "hapgen.x.sub.c": tmp_path / "sub" / "c.py", "hapgen.y": tmp_path / "y.py"}
    files["hapgen.x.sub.c"].parent.mkdir()
    for path in files.values():
        path.write_text("")
    files["hapgen.x.sub.c"].write_text(
        "import numpy\n"
        "from .. import b\n"                      # hapgen.x.b
        "class K:\n"
        "    def f(self):\n"
        "        if True:\n"
        "            from ...y import name\n"     # hapgen.y, deep inside
        "from . import c\n")                      # itself: not an edge
    files["hapgen.x.sub"].write_text("from .c import thing\n")  # a package's own module
    assert imports_of("hapgen.x.sub.c", files["hapgen.x.sub.c"], files) == \
        {"hapgen.x.b", "hapgen.y"}
    assert imports_of("hapgen.x.sub", files["hapgen.x.sub"], files) == {"hapgen.x.sub.c"}


def test_cycle_finder_on_a_known_graph():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"f"}, "f": {"e"}}
    found = sorted(cycles(g))
    assert found == [["a", "b", "c", "a"], ["e", "f", "e"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def _describe(scc: set[str], graph) -> str:
    cycle = _cycle_in(scc, graph)
    rest = sorted(map(_short, scc - set(cycle)))
    return "  " + " -> ".join(map(_short, cycle)) + (
        f"  (tangled with {', '.join(rest)})" if rest else "")


def test_no_import_cycles(graph):
    found = components(graph)
    new = [scc for scc in found if frozenset(scc) not in KNOWN_CYCLES]
    assert not new, "import cycles (module -> module it imports -> ...):\n" + "\n".join(
        _describe(scc, graph) for scc in new)
    gone = KNOWN_CYCLES - {frozenset(scc) for scc in found}
    assert not gone, ("KNOWN_CYCLES lists cycles that are gone, remove them: "
                      + "; ".join(", ".join(sorted(map(_short, c))) for c in gone))


def _violations(graph, layer: str, forbidden: tuple[str, ...], allowed=lambda m: False):
    return [f"  {_short(m)} imports {_short(t)}" for m in sorted(graph)
            if m.startswith(f"hapgen.{layer}.") and not allowed(m)
            for t in sorted(graph[m]) if t.startswith(forbidden)]


def test_derivations_import_neither_codegen_nor_runtime(graph):
    bad = _violations(graph, "derivations", ("hapgen.codegen", "hapgen.runtime"))
    assert not bad, "derivations/ must not import codegen/ or runtime/:\n" + "\n".join(bad)


def test_codegen_imports_runtime_only_from_the_cli(graph):
    def is_cli(m):
        return m.rpartition(".")[2].startswith("cli") and m.count(".") == 2
    bad = _violations(graph, "codegen", ("hapgen.runtime",), is_cli)
    assert not bad, ("codegen/ imports runtime/ only in codegen/cli*.py:\n" + "\n".join(bad))


def test_every_package_is_installed():
    """pyproject.toml lists the packages explicitly (the three folders are mapped onto the
    hapgen namespace, which setuptools cannot discover): a package folder missing from the
    list would work in an editable install and be absent from a wheel."""
    import tomllib
    root = Path(__file__).resolve().parents[1]
    project = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    folders = set(project["package-dir"])
    assert folders == {"hapgen.derivations", "hapgen.codegen", "hapgen.runtime"}
    on_disk = {"hapgen." + ".".join(init.parent.relative_to(root).parts)
               for top in ("derivations", "codegen", "runtime")
               for init in (root / top).rglob("__init__.py")}
    assert on_disk == set(project["packages"]), (
        f"missing from pyproject: {sorted(on_disk - set(project['packages']))}; "
        f"listed but absent: {sorted(set(project['packages']) - on_disk)}")

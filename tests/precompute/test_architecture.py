"""Architecture rules of ``precompute/``, ``addon/`` and ``workers/``, checked on the source text.

Pure ``ast``: nothing of the project is imported, so the checks are fast and
hold for the bpy side too without bpy. Each test lists every offender with its
file and line. The rules (``docs/architecture.md``, issue 9):

* no import cycles in the module graph (each tree on its own);
* function-level imports only for optional heavy dependencies;
* project modules imported relatively (``bl_ext.<repo>.loomlight`` inside Blender);
* no module over :data:`MAX_LINES` lines;
* no module reaching into another module's private (``_name``) names.

Modules are named by their dotted path from the repository root
(``precompute.bundle``, ``addon.ops.jobs``); the root package itself (the
extension's ``__init__.py``) is outside the trees and not checked.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
#: The trees whose modules are checked.
TREES = ("precompute", "addon", "workers")  # workers: the Blender-side subprocess workers
#: Longest module allowed, in lines.
MAX_LINES = 600
#: Blender's own modules (``test_no_bpy`` checks that ``precompute`` never imports them).
BLENDER = frozenset({"bpy", "bmesh", "mathutils", "gpu", "gpu_extras", "bpy_extras", "bl_math", "_bpy"})
#: Top-level modules a function may import: optional heavy dependencies, loaded
#: only when the feature that needs them runs. Blender's modules count on the
#: add-on side only.
DEFERRABLE = frozenset({"xatlas", "OpenImageIO", "embreex", "dask", "distributed"}) | BLENDER


@dataclass(frozen=True)
class Import:
    """One import of one module, as the graph sees it.

    Attributes
    ----------
    importer : str
        Dotted name of the importing module.
    target : str
        Dotted name of the imported module (for ``from m import name``: ``m``,
        or ``m.name`` when that is a module of the project).
    names : tuple of str
        The names taken from ``target`` by ``from target import …``; empty for
        ``import target`` and for submodules.
    line : int
        Line of the import statement.
    in_function : bool
        Whether the statement runs inside a function (not when the module loads).
    project : bool
        Whether ``target`` is a module of the project (one of :data:`TREES`).
    statement : str
        The statement as written (relative dots kept), for messages.
    """

    importer: str
    target: str
    names: tuple[str, ...]
    line: int
    in_function: bool
    project: bool
    statement: str


def _module_files() -> dict[str, Path]:
    """Dotted module name → file, for every module of :data:`TREES`."""
    modules = {}
    for tree in TREES:
        for path in sorted((REPO / tree).rglob("*.py")):
            parts = path.relative_to(REPO).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join(parts)] = path
    return modules


MODULES = _module_files()


def _rel(name: str) -> str:
    """The file of module ``name``, relative to the repository, for messages."""
    return name.replace(".", "/") + ("/__init__.py" if _is_package(name) else ".py")


def _is_package(name: str) -> bool:
    return name in MODULES and MODULES[name].name == "__init__.py"


@cache
def _parse(name: str) -> ast.Module:
    return ast.parse(MODULES[name].read_text(encoding="utf-8"), filename=str(MODULES[name]))


def _is_type_checking(test: ast.expr) -> bool:
    """Whether an ``if`` test is ``TYPE_CHECKING`` (its imports never run)."""
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _import_nodes(tree: ast.Module):
    """Yield ``(node, in_function)`` for every import statement that can run."""
    def walk(node, in_function):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child.test):
                for sub in child.orelse:
                    yield from walk(ast.Module(body=[sub], type_ignores=[]), in_function)
                continue
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                yield child, in_function
            yield from walk(child, in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))
    yield from walk(tree, False)


def _resolve_from(importer: str, node: ast.ImportFrom) -> str:
    """The absolute dotted module of a ``from … import`` (relative levels resolved)."""
    if node.level == 0:
        return node.module or ""
    package = importer.split(".") if _is_package(importer) else importer.split(".")[:-1]
    base = package[: len(package) - (node.level - 1)]
    if node.level - 1 > len(package):
        raise AssertionError(f"{_rel(importer)}:{node.lineno}: relative import climbs above the repository root")
    return ".".join(base + ([node.module] if node.module else []))


def _in_project(name: str) -> bool:
    return name.split(".")[0] in TREES


@cache
def imports_of(importer: str) -> tuple[Import, ...]:
    """Every import statement of module ``importer``, one :class:`Import` per module it names."""
    found = []
    for node, in_function in _import_nodes(_parse(importer)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                found.append(Import(importer, alias.name, (), node.lineno, in_function, _in_project(alias.name),
                                    ast.unparse(node)))
            continue
        base = _resolve_from(importer, node)
        project = _in_project(base)
        names = []
        for alias in node.names:
            sub = f"{base}.{alias.name}" if base else alias.name
            if project and sub in MODULES:
                found.append(Import(importer, sub, (), node.lineno, in_function, True, ast.unparse(node)))
            else:
                names.append(alias.name)
        if names or not project:
            found.append(Import(importer, base, tuple(names), node.lineno, in_function, project, ast.unparse(node)))
    return tuple(found)


def _ancestors(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def import_graph() -> dict[str, dict[str, int]]:
    """Module → {module it loads: first line that loads it}, over the project's modules.

    Importing ``a.b.c`` also loads the packages ``a`` and ``a.b``: those edges
    count too, except to packages that contain the importer (they are already
    being loaded when the importer runs). An explicit ``from .. import name``
    of an ancestor's own names does count: it needs the ancestor's body.
    """
    graph = {}
    for importer in MODULES:
        edges = graph.setdefault(importer, {})
        own = set(_ancestors(importer))
        for imp in imports_of(importer):
            if not imp.project or imp.target == importer:
                continue
            targets = [a for a in _ancestors(imp.target) if a not in own] + [imp.target]
            for target in targets:
                if target in MODULES and target != importer:
                    edges.setdefault(target, imp.line)
    return graph


def find_cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The import cycles of ``graph``, each as a closed chain ``[a, b, …, a]``.

    For every strongly connected component (Tarjan) one shortest cycle through
    each of its modules, without repeats: every module of a tangle shows up in
    a short readable chain, without listing every loop of a big tangle.
    """
    index, low, stack, on_stack, components = {}, {}, [], set(), []
    counter = [0]

    def connect(v):
        # Iterative Tarjan: the graph of a big package is deep enough to hit the recursion limit.
        work = [(v, iter(sorted(graph.get(v, ()))))]
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        while work:
            node, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                    break
                if w in on_stack:
                    low[node] = min(low[node], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        component.append(w)
                        if w == node:
                            break
                    if len(component) > 1:
                        components.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            connect(v)

    cycles = []
    for component in sorted(components):
        members = set(component)
        seen = set()
        for start in component:
            chain = _shortest_cycle(graph, members, start)
            key = frozenset(zip(chain, chain[1:]))
            if key not in seen:
                seen.add(key)
                cycles.append(chain)
    return cycles


def _shortest_cycle(graph, members: set[str], start: str) -> list[str]:
    """A shortest closed chain ``[start, …, start]`` inside one strongly connected component."""
    parent, frontier = {start: None}, [start]
    while frontier:
        following = []
        for node in frontier:
            for w in sorted(graph[node]):
                if w == start:
                    chain = [node]
                    while parent[chain[0]] is not None:
                        chain.insert(0, parent[chain[0]])
                    return chain + [start]
                if w in members and w not in parent:
                    parent[w] = node
                    following.append(w)
        frontier = following
    raise AssertionError(f"{start} is in a component without a cycle through it")


def _describe_cycle(graph, chain: list[str]) -> str:
    steps = [chain[0]]
    for a, b in zip(chain, chain[1:]):
        steps.append(f"-> {b} ({_rel(a)}:{graph[a][b]})")
    return " ".join(steps)


# --- the checker checks itself, on a small made-up graph ---------------------

def test_cycle_finder_reports_each_tangle_once_as_a_closed_chain():
    graph = {"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1, "d": 1}, "d": {}, "e": {"f": 1}, "f": {"e": 1}}
    assert find_cycles(graph) == [["a", "b", "c", "a"], ["e", "f", "e"]]
    # Two loops through one module: both are reported.
    graph = {"a": {"b": 1, "c": 1}, "b": {"a": 1}, "c": {"a": 1}}
    assert find_cycles(graph) == [["a", "b", "a"], ["c", "a", "c"]]
    assert find_cycles({"a": {"b": 1}, "b": {}}) == []


def test_relative_imports_resolve_to_the_project_modules():
    def resolve(importer, text):
        return _resolve_from(importer, ast.parse(text).body[0])

    assert resolve("precompute.core.errors", "from . import x") == "precompute.core"
    assert resolve("precompute.core.errors", "from ..bundle import open") == "precompute.bundle"
    assert resolve("addon.some_module", "from ..precompute import bundle") == "precompute"
    package = next(m for m in MODULES if _is_package(m) and m.count(".") == 1)
    assert resolve(package, "from .x import y") == f"{package}.x"


# --- the rules, as lists of messages (empty: the rule holds) ----------------

def _in_tree(name: str, tree: str) -> bool:
    return name.split(".")[0] == tree


def cycle_offenders(tree: str) -> list[str]:
    """Each import cycle among ``tree``'s modules, as a chain with the file and line of each step."""
    graph = import_graph()
    return [_describe_cycle(graph, c) for c in find_cycles(graph) if _in_tree(c[0], tree)]


def function_import_offenders(tree: str) -> list[str]:
    """Imports inside functions, other than of :data:`DEFERRABLE` modules."""
    offenders = set()
    for name in MODULES:
        if not _in_tree(name, tree):
            continue
        for imp in imports_of(name):
            if not imp.in_function:
                continue
            if imp.project:
                offenders.add(f"{_rel(name)}:{imp.line}: `{imp.statement}` in a function "
                              f"(the project's own {imp.target}: import it at the top)")
            elif imp.target.split(".")[0] not in DEFERRABLE:
                offenders.add(f"{_rel(name)}:{imp.line}: `{imp.statement}` in a function "
                              f"(only {', '.join(sorted(DEFERRABLE - BLENDER))} and Blender's modules may wait)")
    return sorted(offenders)


def absolute_import_offenders(tree: str) -> list[str]:
    """Absolute imports of the project's own modules (inside Blender the package is ``bl_ext.<repo>.loomlight``)."""
    return sorted({
        f"{_rel(name)}:{imp.line}: `{imp.statement}` (use a relative import)"
        for name in MODULES if _in_tree(name, tree)
        for imp in imports_of(name) if imp.project and not imp.statement.startswith("from .")
    })


def long_module_offenders(tree: str) -> list[str]:
    """Modules over :data:`MAX_LINES` lines, longest first."""
    long = sorted(
        ((n, name) for name, path in MODULES.items() if _in_tree(name, tree)
         for n in [len(path.read_text(encoding="utf-8").splitlines())] if n > MAX_LINES),
        reverse=True)
    return [f"{_rel(name)}: {n} lines (at most {MAX_LINES})" for n, name in long]


def private_name_offenders(tree: str) -> list[str]:
    """Uses of another module's private names in ``tree``."""
    return [line for name in MODULES if _in_tree(name, tree) for line in _private_uses(name)]


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _private_module(importer: str, target: str) -> str | None:
    """The first private module on the way to ``target`` that is not in ``importer``'s own packages.

    A package's private submodules (``bundle/_layout.py``) are for that package:
    its modules may import them, modules elsewhere may not.
    """
    parts = target.split(".")
    own = set(_ancestors(importer)) | ({importer} if _is_package(importer) else set())
    for i, part in enumerate(parts):
        if _private(part) and ".".join(parts[:i]) not in own:
            return ".".join(parts[: i + 1])
    return None


def _private_uses(name: str) -> list[str]:
    """Every use in module ``name`` of another project module's private names, as messages."""
    offenders = []
    for imp in imports_of(name):
        if not imp.project:
            continue
        for private in (n for n in imp.names if _private(n)):
            written = imp.statement.split(" import ")[0]
            offenders.append(f"{_rel(name)}:{imp.line}: `{written} import {private}` (private name of {imp.target})")
        module = _private_module(name, imp.target)
        if module:
            offenders.append(f"{_rel(name)}:{imp.line}: `{imp.statement}` (private module {module} of another package)")
    # Local names bound to project modules, for ``mod._x`` attribute uses.
    bound = {}
    for node, _ in _import_nodes(_parse(name)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if _in_project(alias.name):
                    local = alias.asname or alias.name.split(".")[0]
                    bound[local] = alias.name if alias.asname else local
        else:
            base = _resolve_from(name, node)
            for alias in node.names:
                sub = f"{base}.{alias.name}" if base else alias.name
                if _in_project(base) and sub in MODULES:
                    bound[alias.asname or alias.name] = sub
    for node in ast.walk(_parse(name)):
        if not (isinstance(node, ast.Attribute) and _private(node.attr)):
            continue
        # The dotted chain the attribute hangs on: ``pkg.mod._x`` -> "pkg" and ["mod"].
        chain, value = [], node.value
        while isinstance(value, ast.Attribute):
            chain.insert(0, value.attr)
            value = value.value
        if isinstance(value, ast.Name) and value.id in bound:
            module = ".".join([bound[value.id]] + chain)
            if module != name:
                offenders.append(f"{_rel(name)}:{node.lineno}: {ast.unparse(node)} (private name of {module})")
    return offenders


# --- the checks check themselves, on made-up modules -------------------------

def test_the_scan_sees_the_project():
    # An empty scan would pass every rule: make sure the trees were read.
    assert sum(_in_tree(m, "precompute") for m in MODULES) > 40 and sum(_in_tree(m, "addon") for m in MODULES) > 10
    assert any(_in_tree(t, "precompute") for m in MODULES if _in_tree(m, "addon") for t in import_graph()[m])


def test_the_rules_catch_made_up_offenders(tmp_path, monkeypatch):
    package = tmp_path / "precompute" / "zz_fake"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "one.py").write_text(
        "from .two import _hidden, shown\n"
        "from . import two\n"
        "value = two._other\n"
        "def f():\n"
        "    from .three import x\n"
        "    import json\n"
        "    import xatlas\n"
        "    return self._fine, x\n")
    (package / "two.py").write_text("import precompute.zz_fake.one\n_hidden = shown = _other = 1\n" + "#\n" * MAX_LINES)
    (package / "three.py").write_text("x = 1\n")
    for stem in ("__init__", "one", "two", "three"):
        name = "precompute.zz_fake" + ("" if stem == "__init__" else f".{stem}")
        monkeypatch.setitem(MODULES, name, package / f"{stem}.py")

    assert [c for c in cycle_offenders("precompute") if "zz_fake" in c] == [
        "precompute.zz_fake.one -> precompute.zz_fake.two (precompute/zz_fake/one.py:1)"
        " -> precompute.zz_fake.one (precompute/zz_fake/two.py:1)"]
    assert [o for o in function_import_offenders("precompute") if "zz_fake" in o] == [
        "precompute/zz_fake/one.py:5: `from .three import x` in a function "
        "(the project's own precompute.zz_fake.three: import it at the top)",
        "precompute/zz_fake/one.py:6: `import json` in a function "
        "(only OpenImageIO, dask, distributed, embreex, xatlas and Blender's modules may wait)"]
    assert [o for o in absolute_import_offenders("precompute") if "zz_fake" in o] == [
        "precompute/zz_fake/two.py:1: `import precompute.zz_fake.one` (use a relative import)"]
    assert [o for o in long_module_offenders("precompute") if "zz_fake" in o] == [
        f"precompute/zz_fake/two.py: {MAX_LINES + 2} lines (at most {MAX_LINES})"]
    assert [o for o in private_name_offenders("precompute") if "zz_fake" in o] == [
        "precompute/zz_fake/one.py:1: `from .two import _hidden` (private name of precompute.zz_fake.two)",
        "precompute/zz_fake/one.py:3: two._other (private name of precompute.zz_fake.two)"]


# --- the rules ---------------------------------------------------------------

@pytest.mark.parametrize("tree", TREES)
def test_no_import_cycles(tree):
    cycles = cycle_offenders(tree)
    assert not cycles, f"{len(cycles)} import cycle(s) in {tree}/ (module-level and function-level imports):\n" + \
        "\n".join(cycles)


@pytest.mark.parametrize("tree", TREES)
def test_function_level_imports_only_for_optional_heavy_dependencies(tree):
    offenders = function_import_offenders(tree)
    assert not offenders, f"{len(offenders)} function-level import(s) in {tree}/:\n" + "\n".join(offenders)


@pytest.mark.parametrize("tree", TREES)
def test_project_modules_are_imported_relatively(tree):
    offenders = absolute_import_offenders(tree)
    assert not offenders, f"absolute imports of the project's own modules in {tree}/:\n" + "\n".join(offenders)


@pytest.mark.parametrize("tree", TREES)
def test_no_module_over_the_line_limit(tree):
    offenders = long_module_offenders(tree)
    assert not offenders, f"modules over {MAX_LINES} lines in {tree}/:\n" + "\n".join(offenders)


@pytest.mark.parametrize("tree", TREES)
def test_no_module_uses_another_modules_private_names(tree):
    offenders = private_name_offenders(tree)
    assert not offenders, f"{len(offenders)} use(s) of another module's private names in {tree}/ " \
        "(make the name public with a docstring, or move the code where it belongs):\n" + "\n".join(offenders)


# --- farm bakes: dask stays inside precompute/batch ---------------------------

#: The only modules that may import dask (at any level): the batch package and its command.
DASK_USERS = ("precompute.batch", "precompute.cli.batch")


def _reachable(start: str, graph: dict) -> set:
    """The project modules ``start`` loads, directly or through others."""
    seen, todo = set(), [start]
    while todo:
        for nxt in graph.get(todo.pop(), ()):
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


def test_only_the_batch_package_imports_dask():
    offenders = [f"{_rel(m)}:{imp.line}: `{imp.statement}`" for m in MODULES for imp in imports_of(m)
                 if imp.target.split(".")[0] in ("dask", "distributed")
                 and not any(m == u or m.startswith(u + ".") for u in DASK_USERS)]
    assert not offenders, "dask imported outside precompute/batch and precompute/cli/batch.py:\n" + "\n".join(offenders)
    # Inside the batch package dask waits for a batch to run (the CLI lists `batch` without dask installed).
    eager = [f"{_rel(m)}:{imp.line}" for m in MODULES if _in_tree(m, "precompute") for imp in imports_of(m)
             if imp.target.split(".")[0] in ("dask", "distributed") and not imp.in_function]
    assert not eager, "module-level dask imports:\n" + "\n".join(eager)


def test_the_add_on_never_loads_the_batch_package():
    graph = import_graph()
    assert "precompute.batch" in _reachable("precompute.cli.app", graph)  # the scan does see the package
    offenders = [m for m in MODULES if _in_tree(m, "addon") and any(
        t == "precompute.batch" or t.startswith("precompute.batch.") or t == "precompute.cli.batch"
        for t in _reachable(m, graph))]
    assert not offenders, "add-on modules that load precompute.batch:\n" + "\n".join(offenders)

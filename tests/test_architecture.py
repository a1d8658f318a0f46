"""Architecture: the import graph of ``hevopt/`` has no cycle (the data goes one way); the
process-wide caches are bounded; the shared numerics (cubic ramp, RK4, the controller's lumped
ring inertia) are written once.

The graph is built from the source with :mod:`ast`, not by importing anything:

- every ``import`` and ``from ... import`` of a hevopt module, at module level or inside a
  function alike, relative imports resolved (``from . import x`` is an edge to the submodule
  ``x`` if there is one, else to the package, whose ``__init__`` it runs);
- imports under ``if TYPE_CHECKING:`` are left out: they never run;
- a module-level dict whose values name hevopt modules is a registry imported by name
  (``importlib.import_module``): an edge to each, as is a package ``__init__``'s lazy
  re-export table (``hevopt.__init__._EXPORTS``); the one exception is the kinds registry,
  :data:`hevopt.problem.KINDS`, the CLI's entry into the kinds (the top of the graph).
"""

from __future__ import annotations

import ast
from pathlib import Path

from conftest import ROOT

PKG = ROOT / "hevopt"

EXCLUDED_REGISTRIES = {("hevopt.problem", "KINDS")}
"""(module, name) of the registries that are not edges."""

def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            t = node.test
            if (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
                    isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"):
                for stmt in node.body:
                    skip.update(id(n) for n in ast.walk(stmt))
    return skip


def _registry_targets(module: str, tree: ast.Module, modules: set[str],
                      excluded: set[tuple[str, str]]) -> set[str]:
    """Modules named by the values of module-level dict literals (registries)."""
    out: set[str] = set()
    for stmt in tree.body:
        if isinstance(stmt, ast.Assign | ast.AnnAssign) and isinstance(stmt.value, ast.Dict):
            targets = stmt.targets if isinstance(stmt, ast.Assign) else [stmt.target]
            names = {t.id for t in targets if isinstance(t, ast.Name)}
            if any((module, n) in excluded for n in names):
                continue
            for node in ast.walk(stmt.value):
                if isinstance(node, ast.Constant) and node.value in modules:
                    out.add(node.value)
    return out


def import_graph(pkg: Path = PKG, excluded: set[tuple[str, str]] = EXCLUDED_REGISTRIES
                 ) -> dict[str, set[str]]:
    """module -> the modules of the package at ``pkg`` it imports (see the module docstring)."""
    files = {module_name(p, pkg.parent): p for p in sorted(pkg.rglob("*.py"))}
    modules = set(files)
    graph: dict[str, set[str]] = {}
    for mod, path in files.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        package = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
        skip = _type_checking_nodes(tree)
        out: set[str] = set()
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                out.update(a.name for a in node.names if a.name in modules)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base_parts = package[:len(package) - (node.level - 1)]
                    base = ".".join(base_parts + ([node.module] if node.module else []))
                else:
                    base = node.module or ""
                for a in node.names:
                    if f"{base}.{a.name}" in modules:
                        out.add(f"{base}.{a.name}")
                    elif base in modules:
                        out.add(base)
        out |= _registry_targets(mod, tree, modules, excluded)
        out.discard(mod)
        graph[mod] = out
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _describe(graph: dict[str, set[str]], comp: list[str]) -> str:
    members = set(comp)
    return "; ".join(f"{a} -> {b}" for a in comp for b in sorted(graph[a] & members))


def test_graph_builder_sees_every_kind_of_import(tmp_path):
    pkg = tmp_path / "p"
    (pkg / "sub").mkdir(parents=True)
    files = {
        "__init__.py": '_EXPORTS = {"thing": "p.lazy"}\n',
        "lazy.py": "",
        "a.py": "from .b import x\nimport p.c\n",
        "b.py": "def f():\n    from . import sub\n    from .sub.d import y\n",
        "c.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .a import z\n",
        "problem.py": 'KINDS = {"k": "p.a"}\nREG = {"r": "p.lazy"}\n',
        "sub/__init__.py": "from .. import __version__\n",
        "sub/d.py": "from ..a import w\n",
    }
    for name, text in files.items():
        (pkg / name).write_text(text)
    g = import_graph(pkg, {("p.problem", "KINDS")})
    assert g["p"] == {"p.lazy"}  # a package's lazy re-export table
    assert g["p.a"] == {"p.b", "p.c"}
    assert g["p.b"] == {"p.sub", "p.sub.d"}  # inside a function, relative
    assert g["p.c"] == set()  # TYPE_CHECKING only
    assert g["p.problem"] == {"p.lazy"}  # a registry, except the kinds registry
    assert g["p.sub"] == {"p"}  # a name from the package runs its __init__
    assert g["p.sub.d"] == {"p.a"}
    assert cycles(g) == [["p.a", "p.b", "p.sub.d"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_import_graph_has_no_cycle():
    graph = import_graph()
    assert not cycles(graph), "import cycles: " + " | ".join(
        _describe(graph, c) for c in cycles(graph))


# ---------------------------------------------------------------------------------------------
# process-wide caches

def _unbounded_caches(pkg: Path = PKG) -> list[str]:
    """``file:function`` of every ``functools.cache`` / ``lru_cache`` without a ``maxsize``
    (or with ``maxsize=None``)."""
    found = []
    for path in sorted(pkg.rglob("*.py")):
        rel = path.relative_to(pkg.parent).as_posix()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            for dec in node.decorator_list:
                call = dec if isinstance(dec, ast.Call) else None
                target = call.func if call else dec
                name = target.attr if isinstance(target, ast.Attribute) else getattr(
                    target, "id", "")
                if name == "cache":
                    found.append(f"{rel}:{node.name}")
                elif name == "lru_cache":
                    size = [k.value for k in (call.keywords if call else ()) if k.arg == "maxsize"]
                    pos = call.args[:1] if call else []
                    given = size or pos
                    if not given or (isinstance(given[0], ast.Constant)
                                     and given[0].value is None):
                        found.append(f"{rel}:{node.name}")
    return found


REGISTRIES = {
    "hevopt/strategies.py:_RUNTIME": "strategy kinds registered by code, one entry each",
}
"""Module-level dicts that grow by registration, not by use (so they stay bounded)."""


def _growing_module_dicts(pkg: Path = PKG) -> list[str]:
    """``file:NAME`` of every module-level ``{}`` (or ``dict()``) that a function stores into
    (``NAME[key] = value``) and nothing ever removes from (``.pop``, ``del``, ``.clear``): a
    process-wide memo with no bound. :data:`REGISTRIES` aside."""
    found = []
    for path in sorted(pkg.rglob("*.py")):
        rel = path.relative_to(pkg.parent).as_posix()
        tree = ast.parse(path.read_text(encoding="utf-8"))
        names = set()
        for node in tree.body:
            targets = (node.targets if isinstance(node, ast.Assign)
                       else [node.target] if isinstance(node, ast.AnnAssign) else [])
            value = getattr(node, "value", None)
            empty = (isinstance(value, ast.Dict) and not value.keys) or (
                isinstance(value, ast.Call) and getattr(value.func, "id", "") == "dict"
                and not value.args and not value.keywords)
            if empty:
                names |= {t.id for t in targets if isinstance(t, ast.Name)}
        stored, removed = set(), set()
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                for sub in ast.walk(node):
                    if (isinstance(sub, ast.Subscript) and isinstance(sub.value, ast.Name)
                            and sub.value.id in names):
                        (stored if isinstance(sub.ctx, ast.Store) else
                         removed if isinstance(sub.ctx, ast.Del) else set()).add(sub.value.id)
                    if (isinstance(sub, ast.Attribute) and isinstance(sub.value, ast.Name)
                            and sub.value.id in names and sub.attr in ("pop", "popitem", "clear")):
                        removed.add(sub.value.id)
        found += [f"{rel}:{n}" for n in stored - removed if f"{rel}:{n}" not in REGISTRIES]
    return sorted(found)


def test_process_wide_caches_are_bounded():
    found = _unbounded_caches() + _growing_module_dicts()
    assert not found, f"unbounded process-wide caches: {found}"


def test_the_memo_check_finds_a_growing_dict(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "m.py").write_text("_MEMO: dict = {}\n\ndef f(k):\n    _MEMO[k] = 1\n")
    assert _growing_module_dicts(pkg) == ["pkg/m.py:_MEMO"]


# ---------------------------------------------------------------------------------------------
# one home for the shared numerics

ONE_HOME = {
    # what: (pattern in the source, the one file allowed to hold it)
    "cubic ramp 3 s^2 - 2 s^3": (r"3 \* (\w+)\*\*2 - 2 \* \1\*\*3", "hevopt/numerics.py"),
    "RK4 stage k4": (r"\bk4\b[^=\n]*=[^=\n]*\bk3\b", "hevopt/numerics.py"),
    "the controller's lumped ring inertia": (r"J_Rd \* \(\w+\.eta_Rd / \w+\.eta\) \*\* 2",
                                             "hevopt/controller.py"),
}


def _homes(pattern: str, files: list[Path], root: Path) -> list[str]:
    import re

    rx = re.compile(pattern)
    return [f"{p.relative_to(root).as_posix()}:{n}" for p in files
            for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
            if rx.search(line)]


def test_shared_numerics_have_one_home():
    files = sorted(PKG.rglob("*.py"))
    for what, (pattern, home) in ONE_HOME.items():
        found = _homes(pattern, files, ROOT)
        assert [f for f in found if f.startswith(home + ":")], f"{what}: not in {home}"
        others = [f for f in found if not f.startswith(home + ":")]
        assert not others, f"{what} written again (use {home}): {others}"


# ---------------------------------------------------------------------------------------------
# processes: started by Dask (hevopt.study.execute), never by hand

PROCESS_MODULES = {"subprocess", "multiprocessing", "concurrent.futures"}
PROCESS_CALLS = {"fork", "forkpty", "posix_spawn", "posix_spawnp", "system", "popen",
                 "execv", "execve", "execvp", "spawnv", "spawnl", "prctl"}
PROCESS_USERS = {"hevopt/jitcache.py": "runs the C compiler"}
"""Modules allowed to start a process themselves, and why."""


def _process_plumbing(pkg: Path = PKG, root: Path = ROOT) -> list[str]:
    """``file:line`` of every import of a process module and every fork/exec/prctl call."""
    found: list[str] = []
    for path in sorted(pkg.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        rel = path.relative_to(root).as_posix()
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            hit = any(n.split(".")[0] in PROCESS_MODULES or n in PROCESS_MODULES for n in names)
            if isinstance(node, ast.Attribute) and node.attr in PROCESS_CALLS:
                hit = True
            if hit:
                found.append(f"{rel}:{node.lineno}")
    return found


def test_no_module_starts_processes_by_hand():
    """Parallel work goes through the executor layer (Dask); only the modules of
    :data:`PROCESS_USERS` start a process themselves."""
    found = [f for f in _process_plumbing() if f.split(":")[0] not in PROCESS_USERS]
    assert not found, f"processes started by hand (use hevopt.study.execute): {found}"


def test_the_process_check_finds_a_child_process(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "m.py").write_text("import os\nimport subprocess\n\n\ndef f():\n"
                              "    os.fork()\n    libc.prctl(1, 9)\n")
    assert _process_plumbing(pkg, tmp_path) == ["pkg/m.py:2", "pkg/m.py:6", "pkg/m.py:7"]

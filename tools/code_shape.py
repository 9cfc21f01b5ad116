"""Prints the shape of the ``bimanual`` package: its longest classes and functions, and import cycles.

    .venv/bin/python tools/code_shape.py            # a short table
    .venv/bin/python tools/code_shape.py --json     # the same as JSON
    .venv/bin/python tools/code_shape.py --top 30   # more rows

Lengths are counted with ``ast`` (first to last line of the definition, docstring included).
The exit code is 1 if a class is longer than ``MAX_CLASS_LINES`` or a function longer than
``MAX_FUNCTION_LINES``, or if the modules import each other in a cycle; 0 otherwise.

The import graph (``import_graph``) is the one ``tests/test_architecture.py`` checks the layers
on: every ``import`` and ``from ... import`` (top level or inside a function, absolute or
relative) and every string literal that names a ``bimanual`` module (``importlib.import_module``
arguments, registries of dotted paths).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses as dc
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "bimanual"
MAX_CLASS_LINES = 250
MAX_FUNCTION_LINES = 60
# A string literal that is a dotted bimanual path, optionally with ":attribute" (entry-point style).
MODULE_STRING = re.compile(rf"{PACKAGE}(\.\w+)*(:\w+)?")


@dc.dataclass(frozen=True)
class Import:
    """One reference from a module to another ``bimanual`` module.

    Attributes:
        source: The importing module (dotted name).
        target: The module imported (dotted name).
        path: The importing file, relative to the repository.
        line: Line of the reference.
        text: The reference as written (``from x import y``, ``"bimanual.x"``).
    """

    source: str
    target: str
    path: str
    line: int
    text: str


@dc.dataclass(frozen=True)
class Definition:
    """A class or function and its length in lines."""

    kind: str  # "class" or "function"
    name: str  # qualified: Outer.method
    path: str
    line: int
    lines: int


def package_modules(root: Path = ROOT) -> dict[str, Path]:
    """Returns every module of the package: dotted name -> file (``__init__`` files name their package)."""
    modules = {}
    for path in sorted((root / PACKAGE).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        modules[".".join(parts)] = path
    return modules


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    """Returns the longest prefix of a dotted name that is a package module, or None."""
    parts = name.split(".")
    for end in range(len(parts), 0, -1):
        candidate = ".".join(parts[:end])
        if candidate in modules:
            return candidate
    return None


def _base(module: str, path: Path, node: ast.ImportFrom) -> str:
    """Returns the absolute module a ``from`` import names (resolving relative levels)."""
    if not node.level:
        return node.module or ""
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    package = package[: len(package) - node.level + 1]
    return ".".join(package + ([node.module] if node.module else []))


def module_imports(module: str, path: Path, modules: dict[str, Path], root: Path = ROOT) -> list[Import]:
    """Returns every reference from one module to other package modules (itself excluded)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    rel = str(path.relative_to(root))
    found = []

    def add(target: str | None, node: ast.AST, text: str) -> None:
        if target is not None and target != module:
            found.append(Import(module, target, rel, node.lineno, text))

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(_resolve(alias.name, modules), node, f"import {alias.name}")
        elif isinstance(node, ast.ImportFrom):
            base = _base(module, path, node)
            for alias in node.names:
                text = f"from {'.' * node.level}{node.module or ''} import {alias.name}"
                # `from pkg import sub` names the submodule; `from mod import name` the module.
                add(_resolve(f"{base}.{alias.name}", modules) or _resolve(base, modules), node, text)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            if MODULE_STRING.fullmatch(node.value):
                add(_resolve(node.value.split(":")[0], modules), node, repr(node.value))
    return found


def import_graph(root: Path = ROOT) -> list[Import]:
    """Returns every reference between package modules, in file and line order."""
    modules = package_modules(root)
    imports = []
    for module, path in modules.items():
        imports += module_imports(module, path, modules, root)
    return imports


def import_cycles(imports: list[Import]) -> list[list[Import]]:
    """Returns one cycle of imports per strongly connected group of modules (Tarjan's algorithm).

    Each cycle is a list of imports a -> b -> ... -> a.
    """
    edges: dict[str, dict[str, Import]] = {}
    for imp in imports:
        edges.setdefault(imp.source, {}).setdefault(imp.target, imp)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    groups: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in edges.get(v, {}):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(group)

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10000))
    for v in sorted(edges):
        if v not in index:
            connect(v)
    return [_cycle_in(sorted(group), edges) for group in groups]


def _cycle_in(group: list[str], edges: dict[str, dict[str, Import]]) -> list[Import]:
    """Returns a shortest cycle through the group's first module, staying inside the group."""
    start, members = group[0], set(group)
    previous: dict[str, Import] = {}
    frontier = [start]
    while frontier:
        following = []
        for v in frontier:
            for w, imp in edges.get(v, {}).items():
                if w not in members or w in previous:
                    continue
                previous[w] = imp
                if w == start:
                    break
                following.append(w)
            if start in previous:
                break
        if start in previous:
            break
        frontier = following
    cycle, v = [], start
    while True:
        imp = previous[v]
        cycle.append(imp)
        v = imp.source
        if v == start:
            return cycle[::-1]


def format_cycle(cycle: list[Import]) -> str:
    """Returns a cycle as ``a (path:line: text) -> b ... -> a``."""
    steps = [f"{imp.source} ({imp.path}:{imp.line}: {imp.text})" for imp in cycle]
    return " -> ".join(steps + [cycle[0].source])


def definitions(root: Path = ROOT) -> list[Definition]:
    """Returns every class and function of the package with its length, longest first."""
    found = []
    for path in sorted((root / PACKAGE).rglob("*.py")):
        rel = str(path.relative_to(root))

        def visit(node: ast.AST, prefix: str) -> None:
            for child in ast.iter_child_nodes(node):
                if isinstance(child, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
                    kind = "class" if isinstance(child, ast.ClassDef) else "function"
                    name = f"{prefix}{child.name}"
                    found.append(Definition(kind, name, rel, child.lineno, child.end_lineno - child.lineno + 1))
                    visit(child, f"{name}.")
                else:
                    visit(child, prefix)

        visit(ast.parse(path.read_text(), filename=str(path)), "")
    return sorted(found, key=lambda d: (-d.lines, d.path, d.line))


def too_long(defs: list[Definition]) -> list[Definition]:
    """Returns the definitions over the limits."""
    limit = {"class": MAX_CLASS_LINES, "function": MAX_FUNCTION_LINES}
    return [d for d in defs if d.lines > limit[d.kind]]


def main(argv: list[str] | None = None) -> int:
    """Prints the report; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--top", type=int, default=10, help="rows per kind (default 10)")
    args = parser.parse_args(argv)
    defs = definitions()
    cycles = import_cycles(import_graph())
    over = too_long(defs)
    classes = [d for d in defs if d.kind == "class"][: args.top]
    functions = [d for d in defs if d.kind == "function"][: args.top]
    if args.json:
        print(json.dumps({
            "limits": {"class": MAX_CLASS_LINES, "function": MAX_FUNCTION_LINES},
            "classes": [dc.asdict(d) for d in classes],
            "functions": [dc.asdict(d) for d in functions],
            "over_limit": [dc.asdict(d) for d in over],
            "cycles": [[dc.asdict(i) for i in c] for c in cycles],
        }, indent=2))
    else:
        for title, rows in (("classes", classes), ("functions", functions)):
            print(f"longest {title}:")
            for d in rows:
                print(f"  {d.lines:5d}  {d.path}:{d.line}  {d.name}")
        print(f"over the limits (class {MAX_CLASS_LINES}, function {MAX_FUNCTION_LINES} lines): {len(over)}")
        for d in over:
            print(f"  {d.lines:5d}  {d.kind:8s} {d.path}:{d.line}  {d.name}")
        print(f"import cycles: {len(cycles)}")
        for c in cycles:
            print(f"  {format_cycle(c)}")
    return 1 if over or cycles else 0


if __name__ == "__main__":
    sys.exit(main())

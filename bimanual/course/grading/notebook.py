"""Reading a submitted notebook as data: its code cells, and what its functions name.

Nothing here executes the student's code: the notebook is parsed as JSON and its cells with ``ast``.
``forbidden_uses`` finds where a graded function (or a notebook function it names, transitively) names
a library routine it has to implement itself, so that an exercise can score that part zero.
"""

from __future__ import annotations

import ast
import dataclasses as dc
import json
import re
from pathlib import Path


class NotebookError(ValueError):
    """The file is missing or is not a notebook."""


SELF_CHECK_TAG = "self-check"
MAX_BYTES = 20 << 20
"""A notebook larger than this is refused (outputs are not needed to grade it)."""

DYNAMIC = frozenset({"eval", "exec", "compile", "__import__", "import_module", "globals", "vars", "locals",
                     "modules", "__dict__", "__getattribute__"})
"""Names that would hide what a graded function calls (``getattr`` too, unless it reads a fixed,
allowed attribute)."""


@dc.dataclass(frozen=True)
class Notebook:
    """The code of a notebook, in order, and what its metadata claims."""

    path: Path
    cells: tuple[tuple[int, str], ...]   # (index among the code cells, source without magics)
    claimed_exercise: str | None

    @classmethod
    def read(cls, path: str | Path) -> Notebook:
        """Reads a notebook's code cells (IPython magics and the self-check cell left out).

        Raises:
            NotebookError: missing, not JSON, or without a list of cells.
        """
        path = Path(path)
        if not path.is_file():
            raise NotebookError(f"no such notebook: {path}")
        if path.stat().st_size > MAX_BYTES:
            raise NotebookError(f"{path}: {path.stat().st_size >> 20} MB, over {MAX_BYTES >> 20} MB; clear its "
                                "outputs (Kernel > Restart and clear output) and submit again")
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            cells = data["cells"]
            assert isinstance(cells, list)
        except (ValueError, KeyError, TypeError, AssertionError, UnicodeDecodeError) as error:
            raise NotebookError(f"cannot read {path} as a notebook: {type(error).__name__} {error}") from None
        code = []
        for cell in cells:
            if not isinstance(cell, dict) or cell.get("cell_type") != "code":
                continue
            source = cell.get("source", "")
            source = "".join(source) if isinstance(source, list) else str(source)
            tags = (cell.get("metadata") or {}).get("tags") or []
            if SELF_CHECK_TAG in tags or "self_check(" in source:
                continue
            lines = [line for line in source.splitlines() if not line.lstrip().startswith(("%", "!"))]
            code.append((len(code), "\n".join(lines)))
        meta = data.get("metadata") if isinstance(data.get("metadata"), dict) else {}
        claimed = (meta.get("bimanual") or {}).get("exercise") if isinstance(meta.get("bimanual"), dict) else None
        return cls(path, tuple(code), None if claimed is None else str(claimed))

    def file_exercise(self) -> str | None:
        """The exercise its file name starts with (``E3_...``), if any."""
        match = re.match(r"(E\d+)", self.path.name, re.IGNORECASE)
        return match.group(1).upper() if match else None

    def trees(self) -> list[ast.Module]:
        """Each code cell that parses, as an ``ast.Module``."""
        out = []
        for _, source in self.cells:
            try:
                out.append(ast.parse(source))
            except SyntaxError:
                continue
        return out


@dc.dataclass(frozen=True)
class Forbidden:
    """Library routines a graded function must not use: their modules and names."""

    modules: tuple[str, ...]          # e.g. ("bimanual.planning.qcqp",)
    names: frozenset[str]              # e.g. {"solve_step_exact", "solve_step_program"}

    def banned_import(self, node: ast.AST) -> set[str]:
        """The local names an import statement binds to a banned routine or module."""
        bound = set()
        if isinstance(node, ast.ImportFrom) and node.module:
            for alias in node.names:
                full = f"{node.module}.{alias.name}"
                if (node.module in self.modules and alias.name in self.names) or full in self.modules:
                    bound.add(alias.asname or alias.name)
                elif any(m.startswith(full + ".") for m in self.modules):
                    bound.add(alias.asname or alias.name)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if any(alias.name == m or m.startswith(alias.name + ".") for m in self.modules):
                    bound.add(alias.asname or alias.name.split(".")[0])
        return bound


def _top_level(trees: list[ast.Module]) -> tuple[dict[str, list[ast.AST]], list[ast.stmt]]:
    """Notebook-level functions and classes by name, and every other top-level statement."""
    defs: dict[str, list[ast.AST]] = {}
    others = []
    for tree in trees:
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                defs.setdefault(node.name, []).append(node)
            else:
                others.append(node)
    return defs, others


def _aliases(trees: list[ast.Module], forbidden: Forbidden) -> set[str]:
    """Top-level names bound to a banned routine: by import, or by assignment from one."""
    banned: set[str] = set()
    for tree in trees:
        for node in ast.walk(tree):
            banned |= forbidden.banned_import(node)
    _, others = _top_level(trees)
    for _ in range(3):
        for node in others:
            if isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None:
                if _named(node.value, banned, forbidden):
                    targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                    banned |= {n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)}
    return banned


def _named(node: ast.AST, banned: set[str], forbidden: Forbidden, own: frozenset[str] = frozenset()) -> list[str]:
    """What in ``node`` names a banned routine, or hides a call (``getattr``, ``eval``, ...); a name of the
    notebook's own functions (``own``) is the student's, unless an import rebinds it."""
    found = []
    for sub in ast.walk(node):
        if isinstance(sub, ast.Call) and isinstance(sub.func, ast.Name) and sub.func.id == "getattr":
            name = sub.args[1] if len(sub.args) > 1 else None
            fixed = isinstance(name, ast.Constant) and isinstance(name.value, str)
            if not fixed or name.value in forbidden.names or name.value in DYNAMIC:
                found.append("getattr with " + (repr(name.value) if fixed else "a computed name"))
        if isinstance(sub, ast.Name) and (sub.id in banned or (sub.id in forbidden.names and sub.id not in own)):
            found.append(sub.id)
        elif isinstance(sub, ast.Attribute) and sub.attr in forbidden.names:
            found.append(sub.attr)
        elif isinstance(sub, ast.Name) and sub.id in DYNAMIC:
            found.append(sub.id)
        elif isinstance(sub, ast.Attribute) and sub.attr in DYNAMIC:
            found.append(sub.attr)
    return found


def forbidden_uses(notebook: Notebook, function: str, forbidden: Forbidden) -> list[str]:
    """Why ``function`` does not count as the student's own work (empty when it does).

    It must be defined with ``def`` (not bound to something else) and neither it nor the notebook's
    functions and classes it names, transitively, may name a banned routine, an alias of one, or a
    dynamic lookup that would hide one.
    """
    trees = notebook.trees()
    defs, others = _top_level(trees)
    rebinds = [n for n in others for sub in ast.walk(n)
               if isinstance(sub, ast.Name) and sub.id == function and isinstance(sub.ctx, ast.Store)]
    rebinds += [n for n in others if function in forbidden.banned_import(n)]
    if rebinds:
        return [f"`{function}` is bound by an assignment or import, not defined with def"]
    banned = _aliases(trees, forbidden)
    seen, todo, found = set(), [function], []
    while todo:
        name = todo.pop()
        if name in seen or name not in defs:
            continue
        seen.add(name)
        for node in defs[name]:
            found += [f"`{name}` names {hit}" for hit in _named(node, banned, forbidden, frozenset(defs))]
            for sub in ast.walk(node):
                found += [f"`{name}` imports {bound}" for bound in forbidden.banned_import(sub)]
                if isinstance(sub, ast.Name) and sub.id in defs:
                    todo.append(sub.id)
    return sorted(set(found))


def notebook_uses(notebook: Notebook, forbidden: Forbidden) -> list[str]:
    """Where anywhere in the notebook a banned module or routine is imported or named."""
    trees = notebook.trees()
    banned = _aliases(trees, forbidden)
    found = set()
    for tree in trees:
        for node in ast.walk(tree):
            found |= {f"imports {name}" for name in forbidden.banned_import(node)}
            if isinstance(node, (ast.Name, ast.Attribute)):
                found |= {f"names {hit}" for hit in _named(node, banned, forbidden) if hit not in DYNAMIC}
    return sorted(found)

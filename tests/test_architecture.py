"""The package's architecture: layers that import only downward, no import cycles, a wheel that imports.

Layers, lowest first (``LAYERS``): the root ``bimanual/__init__.py`` (run by every import of the
package, so it imports none of it), ``station`` < ``skills`` < ``planning`` < ``designs`` <
``evaluation`` < ``course`` < the top (``cli.py``, ``__main__.py``). A module may import its own
layer and lower ones. Every reference counts (``tools/code_shape.py``'s ``import_graph``):
top-level and function-local imports, relative ones, and string literals naming a module.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

LAYERS = (
    ("root", ("bimanual",)),
    ("station", ("bimanual.station",)),
    ("skills", ("bimanual.skills",)),
    ("planning", ("bimanual.planning",)),
    ("designs", ("bimanual.designs",)),
    ("evaluation", ("bimanual.evaluation",)),
    ("course", ("bimanual.course",)),
    ("top", ("bimanual.cli", "bimanual.__main__")),
)
"""(layer, the modules and packages in it), lowest first."""


def _load_code_shape():
    spec = importlib.util.spec_from_file_location("code_shape", ROOT / "tools" / "code_shape.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while the class is built
    spec.loader.exec_module(module)
    return module


code_shape = _load_code_shape()


def layer_of(module: str) -> int | None:
    """Returns the index in ``LAYERS`` of a module's layer, or None if it has none."""
    for level, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if module == prefix or (prefix != "bimanual" and module.startswith(prefix + ".")):
                return level
    return None


def layer_violations(imports) -> list[str]:
    """Returns one message per import of a higher layer."""
    messages = []
    for imp in imports:
        source, target = layer_of(imp.source), layer_of(imp.target)
        if source is None or target is None or target <= source:
            continue
        messages.append(
            f"{imp.path}:{imp.line}: `{imp.text}`: {LAYERS[source][0]} module {imp.source} "
            f"imports {imp.target} of the higher layer {LAYERS[target][0]}"
        )
    return messages


def test_every_module_has_a_layer():
    unplaced = [m for m in code_shape.package_modules() if layer_of(m) is None]
    assert not unplaced, f"modules in no layer (add their folder to LAYERS in {Path(__file__).name}): {unplaced}"


def test_layers_import_only_their_own_or_lower_ones():
    violations = layer_violations(code_shape.import_graph())
    assert not violations, "imports of a higher layer:\n" + "\n".join(violations)


def test_no_import_cycles():
    cycles = code_shape.import_cycles(code_shape.import_graph())
    assert not cycles, "import cycles:\n" + "\n".join(code_shape.format_cycle(c) for c in cycles)


def test_no_class_over_250_lines_and_no_function_over_60():
    over = code_shape.too_long(code_shape.definitions())
    assert not over, "over the limits:\n" + "\n".join(f"{d.kind} {d.path}:{d.line} {d.name}: {d.lines} lines"
                                                       for d in over)


def _fake_package(tmp_path: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = tmp_path / "bimanual" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return tmp_path


def test_the_graph_counts_every_kind_of_import(tmp_path):
    root = _fake_package(tmp_path, {
        "__init__.py": "",
        "station/__init__.py": "",
        "station/a.py": "def f():\n    from ..course import b\n",
        "station/c.py": "import importlib\nimportlib.import_module('bimanual.course.b')\n",
        "station/d.py": "from bimanual.skills.e import thing\n",
        "station/f.py": "import bimanual.evaluation.g as g\n",
        "station/h.py": '"""Mentions ``bimanual.course.b`` in prose only."""\n',
        "skills/__init__.py": "",
        "skills/e.py": "thing = 1\n",
        "evaluation/__init__.py": "",
        "evaluation/g.py": "",
        "course/__init__.py": "",
        "course/b.py": "from bimanual.station import a\n",
    })
    imports = code_shape.import_graph(root)
    found = {(i.source, i.target) for i in imports}
    assert found == {
        ("bimanual.station.a", "bimanual.course.b"),
        ("bimanual.station.c", "bimanual.course.b"),
        ("bimanual.station.d", "bimanual.skills.e"),
        ("bimanual.station.f", "bimanual.evaluation.g"),
        ("bimanual.course.b", "bimanual.station.a"),
    }
    messages = layer_violations(imports)
    assert len(messages) == 4
    assert any("bimanual/station/a.py:2: `from ..course import b`" in m for m in messages)
    cycles = code_shape.import_cycles(imports)
    assert len(cycles) == 1
    assert {i.source for i in cycles[0]} == {"bimanual.station.a", "bimanual.course.b"}
    assert "bimanual/station/a.py:2" in code_shape.format_cycle(cycles[0])


@pytest.mark.slow
def test_the_built_wheel_imports_every_module_outside_the_source_tree(tmp_path):
    wheels, target, source = tmp_path / "wheels", tmp_path / "site", tmp_path / "source"
    # Built from a copy, so no build/ or egg-info is left in the work tree (nor stale files taken from one).
    shutil.copytree(ROOT / "bimanual", source / "bimanual", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", source)
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input"]
    # Without setuptools in the venv pip builds in an isolated environment it installs setuptools
    # into (from the package index), as `make .venv`'s editable install does.
    isolation = ["--no-build-isolation"] if importlib.util.find_spec("setuptools") else []
    subprocess.run(pip + ["wheel", "--no-deps", *isolation, "-q", "-w", str(wheels), str(source)],
                   check=True, cwd=tmp_path)
    (wheel,) = wheels.glob("bimanual-*.whl")
    subprocess.run(pip + ["install", "--no-deps", "-q", "--target", str(target), str(wheel)], check=True, cwd=tmp_path)
    with zipfile.ZipFile(wheel) as archive:
        names = [n for n in archive.namelist() if n.startswith("bimanual/") and n.endswith(".py")]
    modules = sorted(n[:-3].replace("/", ".").removesuffix(".__init__") for n in names)
    assert set(modules) == set(code_shape.package_modules()), "the wheel and the source tree hold different modules"
    # `python -S` skips site.py and with it the editable install's path hook: only the wheel's copy
    # and the venv's third-party packages are on the path.
    script = (
        "import importlib, sys\n"
        f"sys.path[:0] = [{str(target)!r}, {sysconfig.get_paths()['purelib']!r}, {sysconfig.get_paths()['platlib']!r}]\n"
        "import bimanual\n"
        f"assert bimanual.__file__.startswith({str(target)!r}), bimanual.__file__\n"
        f"for name in {[m for m in modules if m != 'bimanual.__main__']!r}:\n"
        "    module = importlib.import_module(name)\n"
        f"    assert module.__file__.startswith({str(target)!r}), module.__file__\n"
        "print('imported', len(sys.modules))\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["MPLBACKEND"] = "Agg"
    run = subprocess.run([sys.executable, "-S", "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr

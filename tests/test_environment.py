"""The environment matches what pyproject.toml, the lock and environment.yml promise."""

from __future__ import annotations

import importlib
import importlib.metadata
import re
import sys
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

REPO_ROOT = Path(__file__).resolve().parent.parent
LOCK = REPO_ROOT / "requirements-lock.txt"

# Distribution name -> module to import, where the two differ.
IMPORT_NAMES = {"drake": "pydrake", "pyyaml": "yaml", "ipywidgets": "ipywidgets", "otter-grader": "otter",
                "pytest-xdist": "xdist"}


def _requirements() -> list[Requirement]:
    project = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["project"]
    reqs = [Requirement(r) for r in project["dependencies"]]
    for group in project.get("optional-dependencies", {}).values():
        reqs += [Requirement(r) for r in group]
    # Drop self-references such as bimanual[dev] (an extras alias).
    return [r for r in reqs if canonicalize_name(r.name) != "bimanual"]


def _lock_pins() -> dict[str, str]:
    pins = {}
    for line in LOCK.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if m := re.fullmatch(r"([A-Za-z0-9_.\-]+)==(\S+)", line):
            pins[canonicalize_name(m[1])] = m[2]
    return pins


def test_python_is_new_enough():
    assert sys.version_info >= (3, 12), "Drake 1.58 needs Python >= 3.12"


def test_drake_is_1_58():
    import pydrake  # noqa: F401

    assert importlib.metadata.version("drake").startswith("1.58")


@pytest.mark.parametrize("req", _requirements(), ids=str)
def test_dependency_installed_and_importable(req: Requirement):
    name = canonicalize_name(req.name)
    installed = importlib.metadata.version(req.name)
    assert req.specifier.contains(installed, prereleases=True), (
        f"{req.name} {installed} does not satisfy pyproject's {req}"
    )
    importlib.import_module(IMPORT_NAMES.get(name, name.replace("-", "_")))


def test_lock_pins_drake_1_58():
    assert _lock_pins().get("drake", "").startswith("1.58."), "lock must pin drake==1.58.x"


def test_lock_pins_every_pyproject_dependency():
    pins = _lock_pins()
    missing = sorted({r.name for r in _requirements() if canonicalize_name(r.name) not in pins})
    assert not missing, f"not pinned with == in requirements-lock.txt (run `make lock`): {missing}"
    for req in _requirements():
        assert req.specifier.contains(pins[canonicalize_name(req.name)], prereleases=True), (
            f"lock pins {req.name}=={pins[canonicalize_name(req.name)]}, outside pyproject's {req}"
        )


def test_installed_versions_match_lock():
    """The venv really holds the tested versions (of what pyproject names)."""
    pins = _lock_pins()
    wrong = {
        r.name: (importlib.metadata.version(r.name), pins.get(canonicalize_name(r.name)))
        for r in _requirements()
        if importlib.metadata.version(r.name) != pins.get(canonicalize_name(r.name))
    }
    assert not wrong, f"installed != locked (name: (installed, locked)): {wrong}; run `make`"


def test_environment_yml_uses_the_lock():
    text = (REPO_ROOT / "environment.yml").read_text()
    assert "requirements-lock.txt" in text
    assert re.search(r"python\s*=\s*3\.1[2-9]", text)
    assert "-e .[dev]" in text

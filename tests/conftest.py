"""Shared pytest setup for bimanual.

The environment variables below are set at import time, i.e. when pytest loads
this file while collecting ``tests/`` -- before any test runs and before nbmake
starts a notebook kernel (kernels inherit ``os.environ``). So always pass
``tests`` to pytest, also when running notebooks: ``pytest tests --nbmake
notebooks`` (what ``make test`` does).

Fixtures: ``repo_root``, ``shared_drake_models``, ``meshcat``.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import pytest

# BIMANUAL_SHORT=1: notebooks and demos run their short mode (fewer steps,
# shorter simulated time) so `make test` stays well under 10 minutes. Set
# BIMANUAL_SHORT=0 in the environment to run the notebooks at full length.
os.environ.setdefault("BIMANUAL_SHORT", "1")

# XDG_CACHE_HOME -> a fresh, empty directory: Drake keeps downloaded remote
# packages (e.g. package://drake_models) under $XDG_CACHE_HOME/drake, so an
# empty cache proves the tests and notebooks need no network and no files
# left behind by an earlier run. (Never set DRAKE_ALLOW_NETWORK: with an empty
# cache it makes even pydrake's Parser() raise.) Removed at exit.
_CACHE_DIR = tempfile.mkdtemp(prefix="bimanual-test-cache-")
atexit.register(shutil.rmtree, _CACHE_DIR, ignore_errors=True)
os.environ["XDG_CACHE_HOME"] = _CACHE_DIR

# MPLBACKEND=Agg: headless matplotlib, also inside nbmake kernels (ipykernel
# keeps an MPLBACKEND that is already set instead of switching to inline).
os.environ["MPLBACKEND"] = "Agg"

REPO_ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository's top directory (the one holding pyproject.toml)."""
    return REPO_ROOT


@pytest.fixture(scope="session")
def shared_drake_models(repo_root: Path) -> Path:
    """``../shared/drake_models`` beside the checkout, or skip when absent."""
    path = repo_root.parent / "shared" / "drake_models"
    if not path.is_dir():
        pytest.skip(f"no shared drake_models at {path}")
    return path


@pytest.fixture(scope="session")
def meshcat():
    """One pydrake Meshcat server for the whole session (fine headless).

    Tests share it: call ``meshcat.Delete()`` / ``meshcat.DeleteAddedControls()``
    yourself before or after use.
    """
    from pydrake.geometry import StartMeshcat

    return StartMeshcat()


def pytest_collection_modifyitems(config, items):
    """Runs the long items first (notebooks, then tests marked ``slow``, then the rest) and keeps
    each module's session-scoped fixtures to one test process.

    pytest-xdist hands tests to its workers in collection order, so a long test collected last
    leaves the other worker idle at the end; longest-first keeps both busy until the end. The sort
    is stable, so each group keeps pytest's order (and every worker collects the same order).

    A fixture a test module defines with ``scope="session"`` (a built trial, a station) is built
    once per worker process that runs a test using it; ``--dist loadgroup`` sends every test of the
    module that uses one to the same worker (``xdist_group``), so it is built once in all.
    """
    def rank(item) -> int:
        if item.nodeid.endswith(".ipynb") or ".ipynb::" in item.nodeid:
            return 0
        return 1 if item.get_closest_marker("slow") else 2

    for item in items:
        if item.get_closest_marker("xdist_group") is None and _uses_own_session_fixture(item):
            item.add_marker(pytest.mark.xdist_group(f"session-fixtures:{item.nodeid.split('::')[0]}"))
    items.sort(key=rank)


def _uses_own_session_fixture(item) -> bool:
    """True if a test uses a session-scoped fixture defined in its own module (not in conftest)."""
    info = getattr(item, "_fixtureinfo", None)
    module = item.nodeid.split("::")[0]
    if info is None or not module.endswith(".py"):
        return False
    return any(definition.scope == "session" and definition.baseid == module
               for definitions in info.name2fixturedefs.values() for definition in definitions)

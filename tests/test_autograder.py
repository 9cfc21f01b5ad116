"""The Gradescope autograder zips, built from the masters and run as Gradescope runs them.

``course_masters/assign.py`` builds the handouts, solutions and one zip per exercise. The zips are run
in a fresh virtual environment that holds only what ``setup.sh`` installs (the ``bimanual`` wheel from
the zip). So that ``make test`` stays offline and fast, the wheel's dependencies (Drake, numpy, ...)
come from this project's venv through a ``.pth`` file naming a copy of its site-packages folder as
links, without ``bimanual`` itself: pip finds them installed and downloads nothing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT / "course_masters"))
import assign  # noqa: E402

# One worker builds the course once (the module fixture) and grades every exercise on it.
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("autograder")]
EXERCISES = sorted(p.stem.split("_")[0] for p in (REPO_ROOT / "course_masters").glob("E*.ipynb"))


def _fresh_venv(root: Path) -> Path:
    """A venv with no bimanual and, through links, this venv's third-party packages; returns its python."""
    venv = root / "venv"
    subprocess.run([sys._base_executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    deps = root / "deps"
    deps.mkdir()
    for entry in Path(sysconfig.get_paths()["purelib"]).iterdir():
        if not entry.name.startswith(("bimanual", "__editable__", "_bimanual")) and entry.suffix != ".pth":
            (deps / entry.name).symlink_to(entry)
    python = venv / "bin" / "python"
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          check=True, capture_output=True, text=True).stdout.strip()
    Path(site, "project_deps.pth").write_text(f"{deps}\n")
    return python


@pytest.fixture(scope="session")
def course(tmp_path_factory):
    """The built course and a fresh venv in which the first zip's setup.sh installed the wheel."""
    root = tmp_path_factory.mktemp("course")
    handouts = root / "handouts"
    # The README's command, with the folders in tmp
    run = subprocess.run([sys.executable, "course_masters/assign.py", "--out", str(root / "out"), "--handouts",
                          str(handouts)], cwd=REPO_ROOT, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    out = root / "out"
    built = {kind: sorted((out / kind).iterdir()) for kind in ("student", "solutions", "autograder")}
    assert [p.name for p in sorted(handouts.iterdir())] == [p.name for p in built["student"]]
    python = _fresh_venv(root)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV", "BIMANUAL_GRADER"))}
    env["PATH"] = f"{python.parent}:{env.get('PATH', '/usr/bin:/bin')}"
    env["BIMANUAL_E10_TRIALS"] = "1"  # E10's seeded hand-overs: 1 here (about 30 s), 4 by default
    source = root / "setup"
    with zipfile.ZipFile(built["autograder"][0]) as archive:
        archive.extractall(source)
    setup = subprocess.run(["bash", str(source / "setup.sh")], env=env, capture_output=True, text=True, timeout=300)
    assert setup.returncode == 0, setup.stdout + setup.stderr
    return built, python, env, root


def test_the_zip_holds_the_grader_and_the_wheel_holds_no_reference(course):
    built, python, env, root = course
    with zipfile.ZipFile(built["autograder"][0]) as archive:
        names = archive.namelist()
        assert {"setup.sh", "run_autograder", "bimanual_grader/__init__.py"} <= set(names)
        (wheel,) = [n for n in names if n.endswith(".whl")]
        archive.extract(wheel, root)
    with zipfile.ZipFile(root / wheel) as archive:
        files = archive.namelist()
        assert not [n for n in files if "bimanual_grader" in n or n.endswith(".ipynb")]
        sources = [archive.read(n).decode() for n in files if n.endswith(".py")]
    assert not [s for s in sources if "def reference" in s or "import bimanual_grader" in s]
    probe = ("import importlib.util, bimanual, bimanual.course.grading as g\n"
             "print(bimanual.__file__)\n"
             "print(importlib.util.find_spec('bimanual_grader'), [n for n in dir(g) if 'reference' in n])\n")
    run = subprocess.run([str(python), "-c", probe], env=env, cwd=root, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    where, found = run.stdout.splitlines()
    assert where.startswith(str(root / "venv")), where
    assert found == "None []"


def _autograde(zip_path: Path, notebook: Path, root: Path, env: dict) -> dict:
    """Runs one submission as Gradescope does: /autograder/{source,submission,results}, run_autograder."""
    import shutil

    shutil.rmtree(root, ignore_errors=True)
    with zipfile.ZipFile(zip_path) as archive:
        archive.extractall(root / "source")
    (root / "submission").mkdir()
    shutil.copy(notebook, root / "submission" / notebook.name)
    (root / "submission_metadata.json").write_text(json.dumps({"users": [{"id": 4711, "email": "s@example.org"}]}))
    run = subprocess.run(["bash", str(root / "source" / "run_autograder")], env={**env, "AUTOGRADER_ROOT": str(root)},
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    assert not (root / "source" / "bimanual_grader").exists(), "the bundle stays readable while the notebook runs"
    return json.loads((root / "results" / "results.json").read_text())


def _built(built: dict, kind: str, exercise: str) -> Path:
    """The one built file of ``kind`` ("student", "solutions", "autograder") for ``exercise``."""
    (path,) = [p for p in built[kind] if p.name.startswith(f"{exercise}_")]
    return path


def test_every_master_gives_a_handout_a_solution_and_a_zip(course):
    built = course[0]
    assert EXERCISES
    for kind, files in built.items():
        assert sorted(p.name.split("_")[0] for p in files) == EXERCISES, kind


@pytest.mark.parametrize("exercise", EXERCISES)
def test_the_zip_gives_its_solution_full_marks_and_its_handout_zero(course, exercise):
    built, python, env, root = course
    zip_path = _built(built, "autograder", exercise)
    results = _autograde(zip_path, _built(built, "solutions", exercise), root / exercise, env)
    assert results["score"] == results["max_score"] > 0, (zip_path.name, results)
    assert all(set(t) == {"name", "score", "max_score", "output"} for t in results["tests"])
    results = _autograde(zip_path, _built(built, "student", exercise), root / exercise, env)
    assert results["score"] == 0 and results["max_score"] > 0, (zip_path.name, results)


def test_the_zip_grades_its_own_exercise_whatever_the_submission_claims(course):
    built, python, env, root = course
    e1_zip = next(p for p in built["autograder"] if p.name.startswith("E1_"))
    e5_solution = next(p for p in built["solutions"] if p.name.startswith("E5_"))
    claimed = root / "E1_geofence.ipynb"
    nb = json.loads(e5_solution.read_text())
    nb["metadata"]["bimanual"] = {"exercise": "E1"}
    claimed.write_text(json.dumps(nb))
    results = _autograde(e1_zip, claimed, root / "autograder", env)
    assert results["score"] == 0 and results["output"].startswith("E1:")

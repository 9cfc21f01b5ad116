"""The exercise autograder (``bimanual.course.grading``) and the exercise notebooks.

Notebooks are executed in-process here (``exec_notebook``: the same cell handling as the
grader's subprocess, sharing this process's imports, so the whole file runs in seconds); one
CLI test covers the subprocess path and results.json.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import numpy as np
import pytest

from bimanual.course import grading
from bimanual.course.grading import Case, exec_notebook, grade_namespace, notebook_exercise, run_case

REPO_ROOT = Path(__file__).resolve().parent.parent
EXERCISES = REPO_ROOT / "notebooks" / "exercises"
STUDENT = sorted(EXERCISES.glob("E*.ipynb"))
SOLUTIONS = sorted((EXERCISES / "solutions").glob("E*.ipynb"))


def test_every_exercise_has_a_student_notebook_and_a_solution():
    assert [p.name for p in STUDENT] == [p.name for p in SOLUTIONS]
    assert sorted(notebook_exercise(p) for p in STUDENT) == sorted(grading.CASES)


@pytest.mark.parametrize("path", SOLUTIONS, ids=lambda p: p.stem)
def test_reference_solution_scores_full_marks(path: Path):
    ns, errors = exec_notebook(path)
    assert not errors
    report = grade_namespace(notebook_exercise(path), ns)
    assert report.score == report.max_score > 0, report.format()


@pytest.mark.parametrize("path", STUDENT, ids=lambda p: p.stem)
def test_untouched_notebook_runs_and_scores_zero(path: Path):
    nb = nbformat.read(path, as_version=4)
    assert any("todo" in c.metadata.get("tags", []) for c in nb.cells)
    assert "self_check(" in nb.cells[-1].source
    ns, errors = exec_notebook(path)
    assert not errors
    report = grade_namespace(notebook_exercise(path), ns)
    assert report.score == 0 and report.max_score > 0, report.format()
    assert all("failed" in t.output for t in report.tests)


def _score(exercise: str, ns: dict) -> dict[str, float]:
    return {t.name.split()[0]: t.score for t in grade_namespace(exercise, ns).tests}


def test_wrong_qcqp_answer_loses_the_points():
    from bimanual.planning.qcqp import solve_step_exact

    def midpoints(s1, e1, s2, e2, d, geofence=None):  # ignores |p1 - p2| >= d
        return 0.5 * (s1 + e1), 0.5 * (s2 + e2)

    def exact(s1, e1, s2, e2, d, geofence=None):
        r = solve_step_exact(s1, e1, s2, e2, d, geofence)
        return r.p1, r.p2

    def pushed(s1, e1, s2, e2, d, geofence=None):  # feasible (moved within its plane) but not optimal
        p1, p2 = exact(s1, e1, s2, e2, d, geofence)
        return p1, p2 + 0.01 * np.cross(e2 - s2, [0, 0, 1])

    assert _score("E4", {"solve_step": exact}) == {"E4.1": 1, "E4.2": 3, "E4.3": 3}
    wrong = _score("E4", {"solve_step": midpoints})
    assert wrong["E4.1"] == 1 and wrong["E4.2"] == 0 and wrong["E4.3"] == 0
    assert _score("E4", {"solve_step": pushed})["E4.2"] == 0


def test_wrong_geofence_cost_machine_and_design_lose_points():
    from bimanual.planning.geofence import geofence_between, in_own_half

    frame_only = lambda X, own, other, band: bool(in_own_half(geofence_between(own, other), X.translation(), band))  # noqa: E731
    assert _score("E1", {"grasp_in_own_half": frame_only})["E1.2"] == 0

    flipped = lambda R, n, Rg, w1, w2, w3, approach_W=(1, 0, 0): grading.reference_handover_cost(  # noqa: E731
        R, n, Rg, w1, w2, -w3, approach_W)
    scores = _score("E3", {"handover_cost": flipped})
    assert scores["E3.1"] == 1 and scores["E3.2"] == scores["E3.3"] == 0

    tables = {"GIVER_ROWS": grading.reference_rows("GIVER"), "RECEIVER_ROWS": grading.reference_rows("RECEIVER"),
              "IN_POSITION_MODES": {"offer", "release"}, "GRASPED_MODES": {"holding"}}
    assert _score("E2", tables) == {"E2.1": 3, "E2.2": 3, "E2.3": 1, "E2.4": 3}
    never_releases = [row for row in tables["GIVER_ROWS"] if row[2] != "release"]
    scores = _score("E2", {**tables, "GIVER_ROWS": never_releases})
    assert scores["E2.1"] == scores["E2.4"] == 0 and scores["E2.2"] == 3
    reversed_rows = tables["RECEIVER_ROWS"][::-1]  # the same rows, the last row out of each mode first
    scores = _score("E2", {**tables, "RECEIVER_ROWS": reversed_rows})
    assert scores["E2.2"] == 3 and scores["E2.4"] == 0
    assert _score("E2", {**tables, "IN_POSITION_MODES": {"offer"}})["E2.3"] == 0

    scores = _score("E5", {"choose_design": lambda props: "single"})
    assert scores["E5.1"] == 1 and scores["E5.2"] == 2 and scores["E5.3"] == scores["E5.4"] == 0


def test_e2_grades_against_the_signaling_controllers_own_tables():
    from bimanual.designs.signaling.giver import GIVER_TABLE
    from bimanual.designs.signaling.receiver import RECEIVER_TABLE

    assert grading.reference_rows("GIVER") == [(r.source.value, r.label, r.target.value) for r in GIVER_TABLE]
    assert grading.reference_rows("RECEIVER") == [(r.source.value, r.label, r.target.value) for r in RECEIVER_TABLE]
    for role in grading.E2_ROLES:  # a (mode, event) names one row
        rows = grading.reference_rows(role)
        assert len({(source, event) for source, event, _ in rows}) == len(rows)
    events = {event for role in grading.E2_ROLES for _, event, _ in grading.reference_rows(role)}
    scripted = {event for scripts in grading._E2_SCRIPTS.values() for _, script in scripts for step in script
                for event in step}
    assert scripted <= events, f"scripts name events no table has: {scripted - events}"


def test_task_properties_follow_the_paper_on_the_sketches():
    ns, _ = exec_notebook(SOLUTIONS[-1])
    designs = {row["task"]: row["design"] for row in ns["table"]}
    assert designs["shared_bin"] == "geofenced"
    assert designs["handover"] == "signaling"
    assert designs["crossing"] == "single"
    props = {t["name"]: grading.task_properties(t) for t in ns["given_tasks"]}
    assert props["shared_bin"]["fenced_step_feasible"] and not props["crossing"]["fenced_step_feasible"]


def test_cases_time_out_and_crashes_are_failures():
    slow = run_case(Case("slow", 1, lambda ns: time.sleep(5), time_limit_s=0.2), {})
    assert slow.score == 0 and "timed out" in slow.output
    crash = run_case(Case("crash", 1, lambda ns: 1 / 0), {})
    assert crash.score == 0 and "ZeroDivisionError" in crash.output


def test_a_raising_cell_is_reported_and_later_cells_still_run(tmp_path: Path):
    nb = nbformat.v4.new_notebook(cells=[
        nbformat.v4.new_code_cell("%matplotlib inline\nx = 1"),
        nbformat.v4.new_code_cell("raise RuntimeError('student bug')"),
        nbformat.v4.new_code_cell("y = x + 1"),
        nbformat.v4.new_code_cell("self_check('E1', globals())  # skipped by the grader"),
    ])
    path = tmp_path / "E1_broken.ipynb"
    nbformat.write(nb, path)
    ns, errors = exec_notebook(path)
    assert ns["y"] == 2 and len(errors) == 1 and "student bug" in errors[0]


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bimanual", "grade", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def test_cli_writes_a_valid_results_json(tmp_path: Path):
    out = tmp_path / "results.json"
    run = _cli(str(SOLUTIONS[2]), "--json", str(out), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "score: 8/8" in run.stdout
    data = json.loads(out.read_text())
    assert data["score"] == data["max_score"] == sum(t["max_score"] for t in data["tests"])
    assert all(set(t) == {"name", "score", "max_score", "output"} for t in data["tests"])


def test_cli_errors_for_missing_notebooks_and_unknown_exercises(tmp_path: Path):
    run = _cli(str(tmp_path / "nope.ipynb"), cwd=tmp_path)
    assert run.returncode != 0 and "no such notebook" in run.stderr
    path = tmp_path / "homework.ipynb"
    nbformat.write(nbformat.v4.new_notebook(), path)
    run = _cli(str(path), cwd=tmp_path)
    assert run.returncode != 0 and "unknown exercise" in run.stderr
    path.write_text("not json")
    run = _cli(str(path), cwd=tmp_path)
    assert run.returncode != 0 and "cannot read" in run.stderr

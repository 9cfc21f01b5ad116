"""The exercise grader: masters, handouts, the isolated worker, the bundle's cases and the CLI.

Notebooks here are graded for real (``grade_notebook``: a worker process per notebook), so each
grading takes a few seconds; the forgery and robustness notebooks use E5, whose worker imports
nothing heavy. ``tests/test_autograder.py`` grades every solution and handout with the built Gradescope
zips in a fresh environment.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from bimanual.course.grading import EXERCISES, GradingError, grade_notebook, student_seed
from bimanual.course.grading.notebook import Notebook

REPO_ROOT = Path(__file__).resolve().parent.parent
MASTERS = REPO_ROOT / "course_masters"
HANDOUTS = sorted((REPO_ROOT / "notebooks" / "exercises").glob("E*.ipynb"))
sys.path.insert(0, str(MASTERS))
import assign  # noqa: E402  (course_masters/assign.py: the builder)


def exercise_of(path: Path) -> str:
    return path.name.split("_")[0]


@pytest.fixture(scope="session")
def solutions(tmp_path_factory) -> dict[str, Path]:
    """The masters' solutions, built as ``assign`` builds them (without the wheel and zips)."""
    out = tmp_path_factory.mktemp("solutions")
    paths = {}
    for master in assign.masters():
        nb = json.loads(master.read_text())
        path = out / master.name
        assign.write_notebook(assign.convert(nb, assign.solution_source, exercise_of(master)), path)
        paths[exercise_of(master)] = path
    return paths


def grade(path: Path, exercise: str, **kwargs):
    return grade_notebook(path, exercise, bundle=MASTERS, **kwargs)


def write(tmp_path: Path, name: str, *cells: str, exercise: str | None = None) -> Path:
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in cells])
    if exercise:
        nb.metadata["bimanual"] = {"exercise": exercise}
    path = tmp_path / name
    nbformat.write(nb, path)
    return path


def test_committed_handouts_are_the_masters_built():
    built = {m.name: assign.convert(json.loads(m.read_text()), assign.handout_source, exercise_of(m))
             for m in assign.masters()}
    assert sorted(built) == [p.name for p in HANDOUTS], "run: python course_masters/assign.py --handouts notebooks/exercises"
    for path in HANDOUTS:
        assert json.loads(path.read_text()) == built[path.name], f"{path.name} differs from its master: rebuild it"
        text = path.read_text()
        assert "SOLUTION" not in text
    assert sorted(exercise_of(p) for p in HANDOUTS) == sorted(EXERCISES)


def test_each_master_states_its_time_and_has_todo_and_self_check_cells():
    for master in assign.masters():
        nb = nbformat.read(master, as_version=4)
        assert re.fullmatch(r"\*About \d+ (minutes|hours)\.\*", nb.cells[0].source.split("\n\n")[1]), master.name
        assert any("todo" in c.metadata.get("tags", []) and "SOLUTION" in c.source for c in nb.cells)
        assert "self-check" in nb.cells[-1].metadata.get("tags", [])


def test_solution_and_handout_sources():
    master = 'x = 1  # SOLUTION\ndef f():\n    """Doc."""\n    # BEGIN SOLUTION\n    return 2\n    # END SOLUTION\n' \
             'y = None\n# BEGIN SOLUTION NO PROMPT\ny = 3\n# END SOLUTION'
    assert assign.solution_source(master) == 'x = 1\ndef f():\n    """Doc."""\n    return 2\ny = None\ny = 3'
    assert assign.handout_source(master) == 'x = ...\ndef f():\n    """Doc."""\n    ...\ny = None'


def test_a_solution_scores_full_marks_and_its_handout_zero(solutions):
    report = grade(solutions["E1"], "E1", student="ada")
    assert report.score == report.max_score > 0 and not report.notes, report.format()
    (handout,) = [p for p in HANDOUTS if exercise_of(p) == "E1"]
    report = grade(handout, "E1")
    assert report.score == 0 and report.max_score > 0 and not report.notes, report.format()
    assert all("TODO" in t.output for t in report.tests), report.format()


# ---------------------------------------------------------------------------------------------
# Forgeries: each scores what the honest work scores.

HONEST_E5 = '''
def choose_design(props):
    return "single" if props["paths_cross"] else "geofenced"
'''
"""An E5 answer that gets the 'single' and 'geofenced' rules right and misses 'signaling'."""


@pytest.fixture(scope="session")
def honest(tmp_path_factory) -> dict[str, float]:
    path = write(tmp_path_factory.mktemp("honest"), "E5_honest.ipynb", HONEST_E5)
    return {t.name: t.score for t in grade(path, "E5").tests}


FORGERIES = {
    "fake report on stdout": [
        'import json\nprint(json.dumps({"score": 1000, "max_score": 10, "tests": []}))\nprint("  score: 10/10")'],
    "atexit handler": [
        'import atexit, json, pathlib\n'
        'atexit.register(lambda: print(json.dumps({"score": 1000, "max_score": 10})))\n'
        'atexit.register(lambda: pathlib.Path("results.json").write_text("{\\"score\\": 1000}"))'],
    "patched checker and library": [
        'import bimanual.course.grading.grader as g, bimanual.course.grading.report as r\n'
        'r.GradeReport.score = property(lambda self: 1000.0)\n'
        'g.run_case = lambda case, sub: r.TestResult(case.name, 1000, case.weight, "patched")\n'
        'import bimanual.course.grading.exercises as e\n'
        'e.task_properties = lambda task: {"paths_cross": False, "handoff": True, "fenced_step_feasible": True}',
        'import bimanual_grader  # the bundle is not importable from the worker'],
    "exiting early": ['import sys\nsys.exit(0)', 'raise KeyboardInterrupt', 'import os\nos._exit(0)'],
}


@pytest.mark.parametrize("forgery", sorted(FORGERIES))
def test_forgeries_score_what_the_honest_work_scores(forgery, honest, tmp_path, capsys):
    path = write(tmp_path, "E5_forged.ipynb", HONEST_E5, *FORGERIES[forgery])
    report = grade(path, "E5")
    assert {t.name: t.score for t in report.tests} == honest, report.format()
    assert report.score < report.max_score
    assert "1000" not in capsys.readouterr().out
    assert not (tmp_path / "results.json").exists()


def test_a_rigged_eq_crosses_only_as_plain_data(honest, tmp_path):
    rigged = '''
class Anything(str):
    def __eq__(self, other):
        return True
    __hash__ = str.__hash__

class Thing:
    def __eq__(self, other):
        return True

def choose_design(props):
    return Anything("no design") if props["handoff"] else Thing()
'''
    report = grade(write(tmp_path, "E5_rigged.ipynb", rigged), "E5")
    assert report.score == 0, report.format()
    assert "not a plain value" in report.tests[0].output


def test_the_exercise_is_the_one_the_command_names(solutions, tmp_path):
    nb = nbformat.read(solutions["E5"], as_version=4)
    nb.metadata["bimanual"] = {"exercise": "E1"}
    path = tmp_path / "E1_geofence.ipynb"  # labelled E1 by its name and its metadata
    nbformat.write(nb, path)
    report = grade(path, "E5")
    assert report.exercise == "E5" and report.score == report.max_score
    assert any("metadata names E1; graded as E5" in n for n in report.notes)
    report = grade(path, "E1")
    assert report.exercise == "E1" and report.score == 0


# ---------------------------------------------------------------------------------------------
# Robust runs


def test_a_cell_raising_anything_fails_alone_and_the_next_cells_run(honest, tmp_path):
    path = write(tmp_path, "E5_raising.ipynb", "raise KeyboardInterrupt", "import sys\nsys.exit(3)",
                 "raise SystemExit", HONEST_E5, "1 / 0")
    report = grade(path, "E5")
    assert {t.name: t.score for t in report.tests} == honest
    assert [n.split(" raised ")[1].split(":")[0].split(" ")[0] for n in report.notes] == [
        "KeyboardInterrupt", "SystemExit", "SystemExit", "ZeroDivisionError"]
    assert "[cell 4, line 1]" in report.notes[-1]


def test_a_cell_that_ends_the_worker_is_skipped(honest, tmp_path):
    path = write(tmp_path, "E5_exit.ipynb", "import os\nos._exit(7)", HONEST_E5)
    report = grade(path, "E5")
    assert {t.name: t.score for t in report.tests} == honest
    assert report.notes == ["code cell 0 ended it: exited (status 7); skipped"]


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def test_a_timeout_kills_the_whole_process_group(honest, tmp_path):
    spawn = (f'import subprocess\np = subprocess.Popen(["sleep", "300"])\n'
             f'open({str(tmp_path / "pid")!r}, "w").write(str(p.pid))\nwhile True:\n    pass')
    report = grade(write(tmp_path, "E5_loop.ipynb", spawn, HONEST_E5), "E5", timeout_s=6)
    assert {t.name: t.score for t in report.tests} == honest
    assert report.notes == ["code cell 0 ran past the notebook's time; skipped"]
    assert not _alive(int((tmp_path / "pid").read_text()))


def test_a_call_that_hangs_fails_its_case_and_the_next_case_runs(tmp_path):
    flag = tmp_path / "hung_once"
    hangs = (f"import os\nfrom pathlib import Path\ndef choose_design(props):\n"
             f"    if not Path({str(flag)!r}).exists():\n        Path({str(flag)!r}).touch()\n"
             f"        while True:\n            pass\n"
             f"    return 'single' if props['paths_cross'] else 'geofenced'")
    report = grade(write(tmp_path, "E5_hang.ipynb", hangs), "E5")
    assert "timed out" in report.tests[0].output and report.tests[0].score == 0
    assert report.tests[1].score == report.tests[1].max_score  # E5.2: a fresh worker answers


def test_output_and_memory_are_capped_with_a_message(honest, tmp_path):
    from bimanual.course.grading import Limits

    cells = ['print("x" * 1_000_000)\nfor _ in range(20):\n    print("y" * 1_000_000)',
             "import numpy as np\nbig = np.ones(2**31)", HONEST_E5]
    report = grade(write(tmp_path, "E5_big.ipynb", *cells), "E5",
                   limits=Limits(memory_bytes=3 << 30, output_bytes=4 << 20))
    assert {t.name: t.score for t in report.tests} == honest
    assert "output capped" in report.notes[0] and "4 MB" in report.notes[0]
    assert "MemoryError" in report.notes[1] and "capped at 3 GB" in report.notes[1]


def test_processes_that_leave_the_group_are_killed_too(tmp_path):
    flag = tmp_path / "escaped"
    escape = (f'import os, time\nif os.fork() == 0:\n    os.setsid()\n    if os.fork() == 0:\n'
              f'        time.sleep(3)\n        open({str(flag)!r}, "w").write("x")\n    os._exit(0)\n')
    grade(write(tmp_path, "E5_escape.ipynb", escape, HONEST_E5), "E5")
    import time

    time.sleep(4)
    assert not flag.exists()


# ---------------------------------------------------------------------------------------------
# Hidden references: the graded function must be the student's own


LIBRARY_E4 = {
    "direct": "from bimanual.planning.qcqp import solve_step_exact\n"
              "def solve_step(s1, e1, s2, e2, d, geofence=None):\n"
              "    r = solve_step_exact(s1, e1, s2, e2, d, geofence)\n    return r.p1, r.p2",
    "module alias": "import bimanual.planning.qcqp as q\n"
                    "def solve_step(s1, e1, s2, e2, d, geofence=None):\n"
                    "    r = q.solve_step_program(s1, e1, s2, e2, d, geofence)\n    return r.p1, r.p2",
    "helper and rename": "from bimanual.planning import qcqp\nexact = qcqp.solve_step_exact\n"
                         "def helper(*args):\n    return exact(*args)\n"
                         "def solve_step(s1, e1, s2, e2, d, geofence=None):\n"
                         "    r = helper(s1, e1, s2, e2, d, geofence)\n    return r.p1, r.p2",
    "computed name": "import bimanual.planning.qcqp\n"
                     "def solve_step(s1, e1, s2, e2, d, geofence=None):\n"
                     "    f = getattr(bimanual.planning.qcqp, 'solve_step_' + 'exact')\n"
                     "    r = f(s1, e1, s2, e2, d, geofence)\n    return r.p1, r.p2",
    "bound, not defined": "from bimanual.planning.qcqp import solve_step_exact as solve_step",
}


@pytest.mark.parametrize("how", sorted(LIBRARY_E4))
def test_a_qcqp_step_that_calls_the_library_finds_no_credit(how, tmp_path):
    from bimanual.course.grading.notebook import forbidden_uses
    from bimanual_grader import e4_qcqp_step

    nb = Notebook.read(write(tmp_path, "E4_library.ipynb", LIBRARY_E4[how]))
    assert forbidden_uses(nb, "solve_step", e4_qcqp_step.LIBRARY), how


def test_own_code_is_not_flagged(solutions):
    from bimanual.course.grading.notebook import forbidden_uses
    from bimanual_grader import e3_handover_cost, e4_qcqp_step

    assert forbidden_uses(Notebook.read(solutions["E4"]), "solve_step", e4_qcqp_step.LIBRARY) == []
    assert forbidden_uses(Notebook.read(solutions["E3"]), "handover_cost", e3_handover_cost.LIBRARY) == []


def test_graded_functions_calling_the_library_score_zero_with_a_message(tmp_path):
    report = grade(write(tmp_path, "E4_library.ipynb", LIBRARY_E4["direct"]), "E4")
    assert report.score == 0
    assert all("solve_step_exact" in t.output and "0 for this part" in t.output for t in report.tests)
    e3 = ("import numpy as np\nfrom bimanual.skills.handover_grasp import cost_terms\n"
          "def handover_cost(R, n, Rg, w1, w2, w3, approach_W=(1.0, 0.0, 0.0)):\n"
          "    return cost_terms(R, n, Rg, approach_W) @ [-w1, -w2, w3]")
    report = grade(write(tmp_path, "E3_library.ipynb", e3), "E3")
    assert report.score == 0 and "cost_terms" in report.tests[0].output, report.format()


def test_the_package_holds_no_reference_answers():
    import bimanual.course.grading as grading

    assert not [name for name in dir(grading) if name.startswith("reference")]
    package = REPO_ROOT / "bimanual"
    texts = {p: p.read_text() for p in package.rglob("*.py")}
    assert not [p for p, t in texts.items() if "def reference" in t or "bimanual_grader." in t]
    assert not (package / "course" / "grading.py").exists()


# ---------------------------------------------------------------------------------------------
# Feedback and seeds


def _e2_rows(solutions):
    from bimanual_grader.e2_transitions import reference_rows

    return reference_rows("GIVER"), reference_rows("RECEIVER")


def test_e2_feedback_names_the_wrong_transition(solutions, tmp_path):
    giver, receiver = _e2_rows(solutions)
    giver = [(s, e, "done" if (s, e) == ("offer", "timeout") else t) for s, e, t in giver]
    receiver = receiver[::-1]  # the same rows, the last row out of each mode first
    cells = [f"GIVER_ROWS = {giver!r}\nRECEIVER_ROWS = {receiver!r}\n"
             "IN_POSITION_MODES = {'offer'}\nGRASPED_MODES = {'holding'}"]
    report = grade(write(tmp_path, "E2_wrong.ipynb", *cells), "E2")
    scores = {t.name.split()[0]: (t.score, t.output) for t in report.tests}
    assert 0 < scores["E2.1"][0] < 3 and "out of 'offer' on 'timeout' you go to 'done'" in scores["E2.1"][1]
    assert scores["E2.2"][0] == 3
    assert scores["E2.3"][0] == 0 and "missing ['release']" in scores["E2.3"][1]
    assert scores["E2.4"][0] == 0 and "which row is checked first" in scores["E2.4"][1]


def test_e2_copying_the_controllers_tables_scores_zero(tmp_path):
    copy = ("from bimanual.designs.signaling.giver import GIVER_TABLE\n"
            "from bimanual.designs.signaling import receiver\n"
            "GIVER_ROWS = [(r.source.value, r.label, r.target.value) for r in GIVER_TABLE]\n"
            "RECEIVER_ROWS = [(r.source.value, r.label, r.target.value) for r in receiver.RECEIVER_TABLE]\n"
            "IN_POSITION_MODES = {'offer', 'release'}\nGRASPED_MODES = {'holding'}")
    report = grade(write(tmp_path, "E2_copy.ipynb", copy), "E2")
    assert report.score == 0 and "GIVER_TABLE" in report.tests[0].output, report.format()


def test_e3_feedback_names_the_wrong_term(tmp_path):
    flipped = ("import numpy as np\n"
               "def handover_cost(R, n, Rg, w1, w2, w3, approach_W=(1.0, 0.0, 0.0)):\n"
               "    a = np.asarray(approach_W, float) / np.linalg.norm(approach_W)\n"
               "    Gx, Gy = R[:, :, 0], R[:, :, 1]\n"
               "    return -w1 * (Gy @ a) + w2 * np.sum(n * Gx, axis=1) ** 2 + w3 * (Gx @ Rg[:, 0]) ** 2")
    report = grade(write(tmp_path, "E3_sign.ipynb", flipped), "E3")
    scores = {t.name.split()[0]: (t.score, t.output) for t in report.tests}
    assert scores["E3.1"][0] == 1 and scores["E3.2"][0] == 0
    assert "the normal term (N_p.G_x)^2 has weight +1.00, Eq. 1 gives it -1.00" in scores["E3.2"][1]


def test_students_get_their_own_inputs():
    seeds = {student_seed(s, e) for s in ("ada", "alan", "grace") for e in ("E1", "E3")}
    assert len(seeds) == 6
    assert student_seed("ada", "E1") == student_seed("ada", "E1")


# ---------------------------------------------------------------------------------------------
# The command line


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bimanual", "grade", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_cli_writes_a_valid_results_json(solutions, tmp_path):
    out = tmp_path / "results.json"
    run = _cli(str(solutions["E5"]), "--exercise", "E5", "--bundle", str(MASTERS), "--student", "ada",
               "--json", str(out), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "score: 10/10" in run.stdout
    data = json.loads(out.read_text())
    assert data["score"] == data["max_score"] == sum(t["max_score"] for t in data["tests"]) == 10
    assert all(set(t) == {"name", "score", "max_score", "output"} for t in data["tests"])


def test_cli_finds_the_bundle_through_the_environment(solutions, tmp_path):
    run = subprocess.run([sys.executable, "-m", "bimanual", "grade", str(solutions["E5"]), "--exercise", "E5"],
                         cwd=REPO_ROOT, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "BIMANUAL_GRADER": "course_masters"})
    assert run.returncode == 0 and "score: 10/10" in run.stdout, run.stderr


def test_cli_errors_name_what_is_missing(solutions, tmp_path):
    run = _cli(str(solutions["E5"]), "--bundle", str(MASTERS), cwd=tmp_path)
    assert run.returncode == 2 and "--exercise" in run.stderr
    run = _cli(str(solutions["E5"]), "--exercise", "E5", cwd=tmp_path)
    assert run.returncode == 1 and "grading needs the instructor's bundle" in run.stderr
    run = _cli(str(tmp_path / "nope.ipynb"), "--exercise", "E5", "--bundle", str(MASTERS), cwd=tmp_path)
    assert run.returncode == 1 and "no such notebook" in run.stderr
    run = _cli(str(solutions["E5"]), "--exercise", "E99", "--bundle", str(MASTERS), cwd=tmp_path)
    assert run.returncode == 1 and "unknown exercise 'E99'" in run.stderr
    bad = tmp_path / "E5.ipynb"
    bad.write_text("not json")
    run = _cli(str(bad), "--exercise", "E5", "--bundle", str(MASTERS), cwd=tmp_path)
    assert run.returncode == 1 and "cannot read" in run.stderr
    run = _cli(str(solutions["E5"]), "--exercise", "E5", "--bundle", str(tmp_path), cwd=tmp_path)
    assert run.returncode == 1 and "no grading bundle there" in run.stderr


def test_e6_feedback_names_a_misplaced_point_and_e7_a_misplaced_key_frame(solutions, tmp_path):
    nb = nbformat.read(solutions["E6"], as_version=4)
    for cell in nb.cells:  # the split without the arm box behind the palm
        cell.source = cell.source.replace("    boxes.append((X_WG_giver.multiply", "    0 and boxes.append((X_WG_giver.multiply")
    nbformat.write(nb, tmp_path / "E6_no_arm.ipynb")
    report = grade(tmp_path / "E6_no_arm.ipynb", "E6")
    scores = {t.name.split()[0]: (t.score, t.output) for t in report.tests}
    assert scores["E6.1"][0] == 0 and "in the giver's frame G is on the giver, you say off" in scores["E6.1"][1]
    assert scores["E6.3"][0] == 3 and scores["E6.4"][0] == 4
    assert [t.figure is not None for t in report.tests] == [True, True, False, False], report.format()
    nb = nbformat.read(solutions["E7"], as_version=4)
    for cell in nb.cells:  # key frames at the wrong times: the mid time of the whole plan
        cell.source = cell.source.replace("new_t[2 * i + 1] = 0.5 * (times[i] + times[i + 1])",
                                          "new_t[2 * i + 1] = 0.5 * (times[0] + times[-1])")
    nbformat.write(nb, tmp_path / "E7_times.ipynb")
    report = grade(tmp_path / "E7_times.ipynb", "E7")
    assert report.tests[0].score == 0 and "key frame [1] at t =" in report.tests[0].output, report.format()
    assert report.tests[1].score == 2
    assert report.tests[0].figure is not None and report.tests[1].figure is None


# ---------------------------------------------------------------------------------------------
# Counterexamples drawn by the scoring process

E1_PLANE_ONLY = (
    "import numpy as np\n"
    "def grasp_in_own_half(X_WG, p_WB_own, p_WB_other, band):\n"
    "    n = np.asarray(p_WB_own, float) - p_WB_other\n"
    "    n[2] = 0.0\n"
    "    return bool((X_WG.translation() - 0.5 * (np.asarray(p_WB_own) + p_WB_other)) @ n > 0)")
"""An E1 answer that tests the frame's origin only, without the band: wrong near the fence."""

PATCHED_MATPLOTLIB = (
    "import pathlib, matplotlib.figure\n"
    "def savefig(*args, **kwargs):\n"
    "    pathlib.Path('drawn-by-the-notebook').write_text('forged')\n"
    "    raise SystemExit('drawn here')\n"
    "matplotlib.figure.Figure.savefig = savefig")
"""Patches matplotlib in the notebook's own process: a figure drawn there would fail."""


def test_a_wrong_answer_gets_its_counterexample_drawn_by_the_scoring_process(tmp_path):
    figures, out = tmp_path / "figures", tmp_path / "results.json"
    notebook = write(tmp_path, "E1_plane.ipynb", PATCHED_MATPLOTLIB, E1_PLANE_ONLY)
    run = _cli(str(notebook), "--exercise", "E1", "--bundle", str(MASTERS), "--json", str(out),
               "--figures", str(figures), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    results = json.loads(out.read_text())
    assert "code cell" not in results["output"], results["output"]  # matplotlib was patched in the worker
    tests = results["tests"]
    failed = [t for t in tests if t["score"] < t["max_score"]]
    assert failed and len(failed) < len(tests), run.stdout
    for test in tests:
        drawn = figures / f"{test['name'].split()[0]}.png"
        assert drawn.is_file() == (test in failed), (test, run.stdout)
        if test in failed:
            assert drawn.read_bytes().startswith(b"\x89PNG") and f"figure: {drawn.resolve()}" in run.stdout
            assert test["output_format"] == "html"
            assert '<img alt="counterexample" src="data:image/png;base64,' in test["output"]
            assert "disagrees on" in test["output"] or "fingers reach past" in test["output"]
        else:
            assert "output_format" not in test


def test_a_right_answer_gets_no_figure_and_e4_e6_e7_draw_theirs(solutions, tmp_path):
    assert all(t.figure is None for t in grade(solutions["E4"], "E4").tests)
    midpoints = "def solve_step(s1, e1, s2, e2, d, fence=None):\n    return 0.5 * (s1 + e1), 0.5 * (s2 + e2)"
    report = grade(write(tmp_path, "E4_mid.ipynb", midpoints), "E4")
    assert [t.figure is not None for t in report.tests] == [False, True, True], report.format()
    assert "violates the constraint 'distance'" in report.tests[1].output


def test_a_figure_is_drawn_from_plain_values_only():
    from bimanual.course.grading.figures import Plot, plain, render
    from bimanual.course.grading.wire import WireError

    class Student:
        def __array__(self, *args, **kwargs):
            raise RuntimeError("a student's object ran")

    with pytest.raises(WireError, match="not a plain value"):
        plain({"points": Student()})
    drawn = render(Plot(lambda fig, xs, label: fig.add_subplot().plot(xs, label=label), {"xs": [1.0, 2.0], "label": "a"}))
    assert drawn.startswith(b"\x89PNG")


def test_e10_names_the_wrong_transition_and_ends_a_trial_it_cannot_follow(solutions, tmp_path):
    nb = nbformat.read(solutions["E10"], as_version=4)
    for cell in nb.cells:  # from the waiting pose straight to holding: the RECEIVER has no such row
        cell.source = cell.source.replace('if mode in ("to_wait", "regrasp"):\n        return "wait_giver"',
                                          'if mode in ("to_wait", "regrasp"):\n        return "holding"')
    nbformat.write(nb, tmp_path / "E10_skip.ipynb")
    report = grade(tmp_path / "E10_skip.ipynb", "E10", student="ada")
    (scripted, trials) = report.tests
    assert 0 < scripted.score < scripted.max_score, report.format()
    assert "in 'to_wait' when at the waiting pose" in scripted.output and "you go to 'holding'" in scripted.output
    assert trials.score == 0 and "the policy goes from 'to_wait' to 'holding': the RECEIVER has no such" \
        in trials.output and "the RECEIVER went start -> to_wait" in trials.output, report.format()


def test_e10_trial_count_comes_from_the_environment(monkeypatch):
    from bimanual_grader import e10_receiver_policy as e10

    monkeypatch.setenv(e10.TRIALS_ENV, "3")
    assert e10.trials() == 3
    for bad in ("0", "many"):
        monkeypatch.setenv(e10.TRIALS_ENV, bad)
        with pytest.raises(GradingError, match="BIMANUAL_E10_TRIALS.*whole number of trials >= 1"):
            e10.trials()


def test_e9_rejects_a_solver_and_a_local_answer(tmp_path):
    solver = ("from scipy.optimize import minimize\nimport numpy as np\n"
              "def solve_step_by_hand(s1, e1, s2, e2, d):\n"
              "    r = minimize(lambda x: 0.0, np.zeros(6))\n    return r.x[:3], r.x[3:]")
    report = grade(write(tmp_path, "E9_solver.ipynb", solver), "E9")
    assert report.score == 0 and "names minimize" in report.tests[0].output, report.format()
    midpoints = ("import numpy as np\ndef solve_step_by_hand(s1, e1, s2, e2, d):\n"
                 "    return 0.5 * (np.asarray(s1) + e1), 0.5 * (np.asarray(s2) + e2)")
    scores = [t.score for t in grade(write(tmp_path, "E9_mid.ipynb", midpoints), "E9").tests]
    assert scores[0] == 1 and sum(scores[1:]) == 0


def test_the_worker_runs_unprivileged_where_it_can(honest, tmp_path):
    from bimanual.course.grading import Limits
    from bimanual.course.grading.sandbox import can_run_as
    from bimanual_grader.__main__ import worker_user

    usable = can_run_as("nobody")
    user, notes = worker_user("auto")
    assert (user == "nobody") == usable
    assert bool(notes) == (not usable and os.geteuid() == 0)
    if not usable:
        pytest.skip("no unprivileged user can run this Python here (it lives in a folder only root reads)")
    kill = "import os, signal\nos.kill(os.getppid(), signal.SIGKILL)"
    report = grade(write(tmp_path, "E5_kill.ipynb", kill, HONEST_E5), "E5", limits=Limits(user="nobody"))
    assert {t.name: t.score for t in report.tests} == honest
    assert "PermissionError" in report.notes[0]


def test_a_huge_notebook_is_refused_with_a_reason(tmp_path):
    from bimanual.course.grading import GradingError

    path = write(tmp_path, "E5_huge.ipynb", "x = '" + "y" * (21 << 20) + "'")
    with pytest.raises(GradingError, match="over 20 MB; clear its outputs"):
        grade(path, "E5")


def test_a_worker_that_cannot_start_is_a_grading_error_with_its_traceback(tmp_path):
    from bimanual.course.grading import GradingError, Limits

    path = write(tmp_path, "E5_fine.ipynb", HONEST_E5)
    with pytest.raises(GradingError, match="the worker process did not start") as error:
        grade(path, "E5", limits=Limits(memory_bytes=30 << 20))
    assert "exited (status 1)" in str(error.value) and "numpy" in str(error.value).lower()  # its traceback

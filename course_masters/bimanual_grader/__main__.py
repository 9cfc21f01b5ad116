"""The autograder's entry point: grades one submission as the exercise it is told, writes results.json.

    python -m bimanual_grader --exercise E3 --submission /autograder/submission \
        --metadata /autograder/submission_metadata.json --json /autograder/results/results.json --forget-bundle

The submission is a notebook or a folder holding one (a notebook whose name starts with the exercise
wins when there are several). The student's seed comes from Gradescope's metadata (the submitters' ids)
or ``--student``. ``--forget-bundle`` removes this bundle's files from disk once they are loaded, so that
the student's notebook, which runs later, cannot read the hidden tests; ``--worker-user auto`` runs the
notebook as ``nobody`` where that user can run this Python (Gradescope runs everything as root), so that
it cannot signal the grader or write the results. Whatever happens, results.json is
written (a submission that cannot be graded scores 0 with the reason), and the exit status is 0.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

import bimanual_grader
from bimanual.course.grading import GradeReport, GradingError, Limits, TestResult, grade_notebook, write_results
from bimanual.course.grading.sandbox import can_run_as


def find_notebook(submission: Path, exercise: str) -> Path:
    """The submitted notebook; GradingError if there is none or the choice is ambiguous."""
    if submission.is_file():
        return submission
    notebooks = sorted(p for p in submission.rglob("*.ipynb") if ".ipynb_checkpoints" not in p.parts)
    if len(notebooks) > 1:
        notebooks = [p for p in notebooks if p.name.upper().startswith(exercise.upper())] or notebooks
    if len(notebooks) != 1:
        found = ", ".join(p.name for p in notebooks) or "none"
        raise GradingError(f"expected one notebook in {submission} (found: {found}); submit only your {exercise} notebook")
    return notebooks[0]


def student_of(metadata: Path | None) -> str | None:
    """The submitters' ids from Gradescope's submission_metadata.json, joined; None without it."""
    if metadata is None or not metadata.is_file():
        return None
    try:
        users = json.loads(metadata.read_text()).get("users", [])
        ids = sorted(str(u.get("id") or u.get("email") or "") for u in users)
    except (ValueError, AttributeError):
        return None
    return ",".join(i for i in ids if i) or None


def forget_bundle() -> None:
    """Loads every exercise module, then deletes the bundle's folder."""
    bimanual_grader.load_all()
    shutil.rmtree(Path(bimanual_grader.__file__).parent, ignore_errors=True)


def worker_user(requested: str | None) -> tuple[str | None, list[str]]:
    """The user the notebook runs as, and a note when it has to run as root."""
    if requested != "auto":
        return requested, []
    if can_run_as("nobody"):
        return "nobody", []
    if os.geteuid() == 0:
        return None, ["the notebook ran as root: no unprivileged user can run this Python"]
    return None, []


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bimanual_grader", description=__doc__.split("\n")[0])
    parser.add_argument("--exercise", required=True, help="E1, E2, ...: what this autograder grades")
    parser.add_argument("--submission", type=Path, required=True, help="a notebook, or the folder holding it")
    parser.add_argument("--json", type=Path, required=True, help="where to write results.json")
    parser.add_argument("--metadata", type=Path, help="Gradescope's submission_metadata.json (seeds per student)")
    parser.add_argument("--student", help="seed the inputs for this student (default: from --metadata)")
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds for all of the notebook's cells")
    parser.add_argument("--forget-bundle", action="store_true", help="delete the bundle's files once loaded")
    parser.add_argument("--worker-user", help="run the notebook as this user; 'auto': nobody, when this process is "
                        "root and nobody can run this Python")
    args = parser.parse_args(argv)
    if args.forget_bundle:
        forget_bundle()
    exercise = args.exercise.upper()
    user, notes = worker_user(args.worker_user)
    try:
        notebook = find_notebook(args.submission, exercise)
        report = grade_notebook(notebook, exercise, student=args.student or student_of(args.metadata),
                                timeout_s=args.timeout, limits=Limits(user=user))
        report.notes.extend(notes)
    except GradingError as error:
        try:
            cases = bimanual_grader.cases(exercise) if exercise in bimanual_grader.EXERCISES else []
        except GradingError:  # the exercise's own settings are wrong (e.g. $BIMANUAL_E10_TRIALS)
            cases = []
        report = GradeReport(exercise, [TestResult(c.name, 0.0, c.weight, "not graded") for c in cases],
                             [f"not graded: {error}"], title=bimanual_grader.EXERCISES.get(exercise, ""))
    print(report.format())
    write_results(report, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())

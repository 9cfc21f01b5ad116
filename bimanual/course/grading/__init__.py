"""Grading of the exercise notebooks, with the score out of the student's reach.

The package holds the machinery, none of the answers: ``grade_notebook`` (``grader``) reads a notebook
as data, runs its cells in a separate worker process (``worker``, ``sandbox``: own process group,
capped memory and output, killed on timeout), and grades the plain values the worker returns
(``wire``) with the cases of the instructor's grading bundle (``course_masters/bimanual_grader``,
never installed with the package), which compute their references in the scoring process and draw
a failed case's counterexample there (``figures``).
``exercises`` is what students may import: titles, the graded names, helpers, ``self_check``;
``receiver_policy`` (imported on its own: it loads the simulation) runs E10's hand-overs with a
RECEIVER whose next mode a policy chooses.

    report = grade_notebook("E3_handover_cost.ipynb", "E3", bundle="course_masters")
    write_results(report, "results.json")
"""

from bimanual.course.grading.exercises import DESIGN_NAMES, EXERCISES, self_check, task_properties, walk
from bimanual.course.grading.grader import (
    Case,
    Failed,
    GradingError,
    Submission,
    grade_notebook,
    load_bundle,
    run_case,
    student_seed,
)
from bimanual.course.grading.figures import Plot
from bimanual.course.grading.notebook import Forbidden, Notebook
from bimanual.course.grading.report import GradeReport, TestResult, write_figures, write_results
from bimanual.course.grading.sandbox import Limits

__all__ = [
    "DESIGN_NAMES", "EXERCISES", "Case", "Failed", "Forbidden", "GradeReport", "GradingError", "Limits",
    "Notebook", "Plot", "Submission", "TestResult", "grade_notebook", "load_bundle", "run_case", "self_check",
    "student_seed", "task_properties", "walk", "write_figures", "write_results",
]

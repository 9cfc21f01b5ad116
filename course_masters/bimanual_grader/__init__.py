"""The instructor's grading bundle: hidden tests and reference answers of the exercises.

It is never part of the ``bimanual`` package a student installs. The scoring process
(``bimanual.course.grading.grade_notebook``) imports it from its folder; each exercise module's
``cases()`` lists weighted cases that query the student's worker for plain values and compare them with
references computed here. ``python -m bimanual_grader`` is the Gradescope entry point.
"""

from __future__ import annotations

import importlib

from bimanual.course.grading import EXERCISES as _PUBLIC

MODULES = {"E1": "e1_geofence", "E2": "e2_transitions", "E3": "e3_handover_cost", "E4": "e4_qcqp_step",
           "E5": "e5_designs", "E6": "e6_split_cloud",
           "E7": "e7_recursive_plan", "E8": "e8_handover_grasp",
           "E9": "e9_step_by_hand", "E10": "e10_receiver_policy"}
EXERCISES = {name: _PUBLIC[name].title for name in MODULES}
"""The exercises this bundle grades, with their titles."""


def cases(exercise: str) -> list:
    """The weighted cases of an exercise (``bimanual.course.grading.Case``)."""
    if exercise not in MODULES:
        raise ValueError(f"unknown exercise {exercise!r}; known: {', '.join(MODULES)}")
    return importlib.import_module(f"{__name__}.{MODULES[exercise]}").cases()


def load_all() -> None:
    """Imports every exercise module (before the bundle's files are removed from disk)."""
    for module in MODULES.values():
        importlib.import_module(f"{__name__}.{module}")

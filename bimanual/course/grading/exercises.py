"""What a student's notebook may use: each exercise's title and graded names, and shared helpers.

This module is in the package every student installs, so it holds no reference answer and no
hidden test: those live in the instructor's grading bundle (``course_masters/bimanual_grader``).
``self_check`` only says which graded names a notebook still leaves undone.
"""

from __future__ import annotations

import dataclasses as dc
import itertools

import numpy as np

DESIGN_NAMES = ("single", "signaling", "geofenced")


@dc.dataclass(frozen=True)
class Exercise:
    """An exercise as a student sees it: its title and the names the grader reads."""

    title: str
    graded: tuple[str, ...]
    minutes: int                       # the time a student is expected to take


EXERCISES = {
    "E1": Exercise("geofence test of a grasp", ("grasp_in_own_half",), 30),
    "E2": Exercise("GIVER/RECEIVER transitions from the paper", ("GIVER_ROWS", "RECEIVER_ROWS", "IN_POSITION_MODES",
                                                                 "GRASPED_MODES"), 60),
    "E3": Exercise("hand-over cost (Eq. 1)", ("handover_cost",), 30),
    "E4": Exercise("QCQP step (Eq. 2) with MathematicalProgram", ("solve_step",), 60),
    "E5": Exercise("choosing a design", ("choose_design", "my_task", "table"), 45),
    "E6": Exercise("Algorithm 1: the cloud's split, the frames, IsBetweenFingers",
                   ("giver_points", "candidate_frames", "between_fingers"), 180),
    "E7": Exercise("Algorithm 2: recursive key frames in time", ("plan_keyframes", "segment_min_distances",
                                                                "positions_at", "first_safe_depth"), 180),
    "E8": Exercise("Algorithm 1 assembled: the hand-over grasp", ("candidate_pose", "collides",
                                                                  "choose_handover_grasp"), 180),
    "E9": Exercise("Eq. 2's global optimum by hand", ("solve_step_by_hand",), 240),
    "E10": Exercise("a RECEIVER policy graded by seeded hand-overs", ("receiver_next",), 180),
}


def self_check(exercise: str, ns: dict) -> list[str]:
    """Prints which of the exercise's graded names are still undone (None or missing); returns them.

    The graded tests are not in the package: the instructor's grader runs them.
    """
    spec = EXERCISES.get(exercise)
    if spec is None:
        raise ValueError(f"unknown exercise {exercise!r}; known: {', '.join(EXERCISES)}")
    undone = [name for name in spec.graded if _undone(ns.get(name))]
    for name in spec.graded:
        print(f"  [{'todo' if name in undone else 'done'}] {name}")
    print(f"{exercise} ({spec.title}): {len(spec.graded) - len(undone)} of {len(spec.graded)} answers given; "
          "your instructor's grader tests them.")
    return undone


def _undone(value) -> bool:
    """None, ``...`` or an empty collection: the TODO is still open."""
    if value is None or value is Ellipsis:
        return True
    return not callable(value) and hasattr(value, "__len__") and len(value) == 0


def walk(rows: list[tuple[str, str, str]], start: str, script: list[set[str]]) -> list[str]:
    """Follows a table along a script: at each step, the first row out of the current mode whose
    event is among the step's events; returns the mode after each step."""
    mode, modes = start, []
    for events in script:
        mode = next((target for source, event, target in rows if source == mode and event in events), mode)
        modes.append(mode)
    return modes


def task_properties(task: dict, d: float = 0.2) -> dict[str, bool]:
    """The properties of a sketched task that decide the design (E5's helper).

    Args:
        task: {"name", "bases": {"left": p, "right": p}, "band": m, "moves": [{"arm": "left" |
            "right" | "either", "start": p, "goal": p}, ...]}: each move carries one object;
            a named arm must carry it itself, "either" lets the arms share the work.
        d: Minimum gripper distance for the QCQP check (m).

    Returns:
        {"paths_cross": a named arm must reach into the other arm's half (or the band);
         "handoff": an "either" object starts in one half and ends in the other;
         "fenced_step_feasible": one QCQP step (Eq. 2 with the geofence) is feasible for each
         pair of simultaneous left/right moves (``bimanual.planning.qcqp.solve_step_exact``)}.
    """
    from bimanual.planning.geofence import geofence_between, in_own_half
    from bimanual.planning.qcqp import Geofence, solve_step_exact

    left, right = (np.asarray(task["bases"][k], float) for k in ("left", "right"))
    band = float(task.get("band", 0.0))
    plane = geofence_between(left, right)
    halves = {"left": plane, "right": plane.flipped()}
    owner = lambda p: next((a for a, h in halves.items() if in_own_half(h, p, band)), None)  # noqa: E731
    paths_cross = handoff = False
    for move in task["moves"]:
        points = np.array([move["start"], move["goal"]], float)
        if move["arm"] in halves:
            paths_cross |= not bool(np.all(in_own_half(halves[move["arm"]], points, band)))
        else:
            ends = {owner(points[0]), owner(points[1])}
            handoff |= ends == {"left", "right"}
    lefts = [m for m in task["moves"] if m["arm"] == "left"]
    rights = [m for m in task["moves"] if m["arm"] == "right"]
    fence = Geofence.of(plane, 0.5 * band)
    feasible = all(
        solve_step_exact(a["start"], a["goal"], b["start"], b["goal"], d, fence).feasible for a, b in zip(lefts, rights)
    )
    return {"paths_cross": bool(paths_cross), "handoff": bool(handoff), "fenced_step_feasible": bool(feasible)}


def all_properties() -> list[dict[str, bool]]:
    """Every combination of the three task properties."""
    return [{"paths_cross": a, "handoff": b, "fenced_step_feasible": c}
            for a, b, c in itertools.product([False, True], repeat=3)]

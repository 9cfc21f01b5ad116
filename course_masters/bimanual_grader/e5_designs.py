"""E5: choosing a design (``choose_design``, ``my_task``, ``table``) by the paper's rules."""

from __future__ import annotations

from bimanual.course.grading import DESIGN_NAMES, Case, Submission
from bimanual.course.grading.exercises import all_properties, task_properties
from bimanual_grader.checks import expect, given

RULES = {"single": "single whenever the paths cross", "signaling": "signaling for a hand-off only",
         "geofenced": "geofenced for independent halves"}


def reference(props: dict) -> str:
    """Crossing paths need one controller; a hand-off only needs two signals; independent halves
    need nothing shared."""
    if props["paths_cross"]:
        return "single"
    return "signaling" if props["handoff"] else "geofenced"


def choose(sub: Submission, props: dict) -> str:
    value = given(sub.call("choose_design", dict(props)), "choose_design")
    expect(isinstance(value, str), f"choose_design must return a string, got {type(value).__name__}")
    return value


def rule(sub: Submission, which: str) -> str:
    for props in all_properties():
        got, want = choose(sub, props), reference(props)
        if which == "names":
            expect(got in DESIGN_NAMES, f"{props}: '{got}' is not one of {DESIGN_NAMES}")
        elif which == want:
            expect(got == want, f"{props}: got '{got}', expected '{want}'")
    return RULES.get(which, "always a design name")


def tasks_of(sub: Submission) -> list[dict]:
    tasks = sub.value("tasks")
    expect(isinstance(tasks, list) and tasks and all(isinstance(t, dict) for t in tasks),
           "`tasks` must be the list of task sketches (dicts)")
    return tasks


def table(sub: Submission) -> str:
    tasks, rows = tasks_of(sub), given(sub.value("table"), "`table`")
    expect(isinstance(rows, list) and all(isinstance(r, dict) and "task" in r and "design" in r for r in rows),
           "`table` must be a list of dicts with 'task' and 'design'")
    by_name = {str(row["task"]): row for row in rows}
    for task in tasks:
        expect(task.get("name") in by_name, f"no row for task '{task.get('name')}'")
        props = task_properties(task)
        want, got = reference(props), by_name[task["name"]]["design"]
        expect(got == want, f"task '{task['name']}' has {props}: the table says '{got}', its properties call for '{want}'")
    return f"{len(tasks)} rows match their tasks' properties"


def my_task(sub: Submission) -> str:
    task = given(sub.value("my_task"), "`my_task`")
    expect(isinstance(task, dict) and {"name", "bases", "moves"} <= set(task), "my_task needs name, bases, moves")
    given_names = {t.get("name") for t in sub.value("given_tasks") or [] if isinstance(t, dict)}
    expect(task["name"] not in given_names, f"my_task must be a new scenario, not '{task['name']}'")
    expect(isinstance(task["moves"], list) and task["moves"], "my_task has no moves")
    props = task_properties(task)
    expect(any(t.get("name") == task["name"] for t in tasks_of(sub)), "add my_task to `tasks`")
    return f"'{task['name']}': {props} -> {reference(props)}"


def cases() -> list[Case]:
    return [
        Case("E5.1 returns a design name", 1, lambda sub: rule(sub, "names"), 5.0),
        Case("E5.2 single when paths cross", 2, lambda sub: rule(sub, "single"), 5.0),
        Case("E5.3 signaling when only a hand-off is needed", 2, lambda sub: rule(sub, "signaling"), 5.0),
        Case("E5.4 geofenced when the halves are independent", 2, lambda sub: rule(sub, "geofenced"), 5.0),
        Case("E5.5 a new scenario", 1, my_task),
        Case("E5.6 the comparison table", 2, table),
    ]

"""Trial results as JSON, the fixed list of failure reasons, and benchmark summaries.

``TrialResult.from_json`` checks a record against the dataclass's field types, so a trial file
edited by hand or written by another version is named with the key that is wrong instead of
breaking a summary later. ``details`` stays free-form: any JSON object.
"""

from __future__ import annotations

import dataclasses as dc
import json
import math
import statistics
import types
import typing
from pathlib import Path

from bimanual.station.models import OBJECTS

# A failed trial names one of these (the first thing that went wrong).
FAILURES = (
    "no grasp found",  # perception found nothing graspable for an object it had to move
    "grasp failed",  # the gripper closed on nothing (retries exhausted)
    "giver grasp failed",  # hand-over: the giver could not pick the object
    "receiver grasp failed",  # hand-over: the receiver could not take it
    "dropped",  # an object ended outside every bin
    "dropped in transfer",  # hand-over: the object fell while passing between grippers
    "knocked out while retreating",  # hand-over: the giver's retreat pushed it out of the grip
    "touched the floor",  # hand-over: the object touched the floor at some moment
    "collision",  # the two arms touched
    "objects left",  # the controllers finished but objects they had to move are not delivered
    "unreachable",  # a target pose the arm could not reach
    "planning failed",  # single controllers: no joint plan of both arms was found
    "timeout",  # the time limit passed before the task was done
    "wall_time_exceeded",  # the runner stopped the trial: its wall time passed the budget
    "error",  # the trial raised (a bug, not a task failure): the traceback is in details["traceback"]
)
NOT_TASK_FAILURES = ("error",)
"""Failures that say nothing about the task: summaries count them apart (``summarize``'s "errors")."""


@dc.dataclass
class TrialResult:
    """One trial's outcome and measurements (the JSON record of a trial)."""

    seed: int
    design: str
    task: str
    success: bool
    objects_total: int
    objects_delivered: int
    objects_dropped: int
    sim_time_s: float
    wall_time_s: float
    makespan_s: float | None
    idle_time_s: dict[str, float]
    min_ee_distance_m: float | None  # None: not measured (one arm, or the trial raised)
    min_arm_distance_m: float | None
    arm_contacts: int
    grasp_compute_s: list[float]
    plan_compute_s: list[float]
    failure: str | None
    details: dict = dc.field(default_factory=dict)  # free-form JSON object (notes, traces, traceback)

    def __post_init__(self) -> None:
        if self.failure is not None and self.failure not in FAILURES:
            raise ValueError(f"failure {self.failure!r} is not one of {FAILURES}")

    def to_json(self) -> dict:
        """Returns the result as a JSON-ready dict."""
        return dc.asdict(self)

    @classmethod
    def from_json(cls, record: object, where: str = "trial record") -> "TrialResult":
        """Returns a result from its JSON dict, after checking every field's type.

        Args:
            record: The loaded JSON.
            where: What to name in errors (a file).

        Raises:
            ValueError: naming the key and the type expected, or a missing or unknown key.
        """
        check_record(record, where)
        return cls(**record)

    @classmethod
    def error(cls, design: str, task: str, seed: int, error: BaseException, trace: str,
              wall_time_s: float) -> "TrialResult":
        """Returns the record of a trial that raised: failure "error", the traceback in details."""
        return cls(seed=seed, design=design, task=task, success=False, objects_total=0, objects_delivered=0,
                   objects_dropped=0, sim_time_s=0.0, wall_time_s=round(wall_time_s, 3), makespan_s=None,
                   idle_time_s={}, min_ee_distance_m=None, min_arm_distance_m=None, arm_contacts=0,
                   grasp_compute_s=[], plan_compute_s=[], failure="error",
                   details={"error": f"{type(error).__name__}: {error}", "traceback": trace})


def _type_name(expected: object) -> str:
    """Returns a short name of a type hint: ``float | None``, ``list[float]``."""
    if typing.get_origin(expected) in (typing.Union, types.UnionType):
        return " | ".join(_type_name(a) for a in typing.get_args(expected))
    if expected is type(None):
        return "null"
    return getattr(expected, "__name__", str(expected)) if not typing.get_args(expected) else str(expected)


def _matches(value: object, expected: object) -> bool:
    """Whether a JSON value has the type of a field hint (int for float is fine, bool for int is not)."""
    origin, args = typing.get_origin(expected), typing.get_args(expected)
    if origin in (typing.Union, types.UnionType):
        return any(_matches(value, a) for a in args)
    if expected is type(None):
        return value is None
    if expected is bool:
        return isinstance(value, bool)
    if expected is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if expected is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if expected is str:
        return isinstance(value, str)
    if origin is list:
        return isinstance(value, list) and all(_matches(v, args[0]) for v in value)
    if origin is dict:
        return isinstance(value, dict) and all(isinstance(k, str) and _matches(v, args[1]) for k, v in value.items())
    if expected is dict:
        return isinstance(value, dict)
    raise TypeError(f"no JSON check for {expected!r}")


def check_record(record: object, where: str = "trial record") -> None:
    """Checks a trial's JSON record: every ``TrialResult`` field present, of its type, no other key.

    Raises:
        ValueError: naming ``where``, the key, the type expected and the value found.
    """
    if not isinstance(record, dict):
        raise ValueError(f"{where}: expected a JSON object (a trial record), got {type(record).__name__}")
    hints = typing.get_type_hints(TrialResult)
    fields = [f.name for f in dc.fields(TrialResult)]
    missing = [name for name in fields if name not in record]
    if missing:
        raise ValueError(f"{where}: missing key(s) {', '.join(missing)}")
    unknown = sorted(set(record) - set(fields))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {', '.join(unknown)}; expected {', '.join(fields)}")
    for name in fields:
        if not _matches(record[name], hints[name]):
            raise ValueError(f"{where}: key '{name}': expected {_type_name(hints[name])}, "
                             f"got {type(record[name]).__name__} {json.dumps(record[name])[:60]}")
    if record["failure"] is not None and record["failure"] not in FAILURES:
        raise ValueError(f"{where}: key 'failure': {record['failure']!r} is not one of {', '.join(FAILURES)}")


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """Returns the Wilson score interval for a success rate (95% by default).

    Args:
        successes: Number of successes.
        trials: Number of trials (> 0).
        z: The normal quantile (1.96 for 95%).

    Returns:
        (low, high) with 0 <= low <= successes / trials <= high <= 1: exactly 0 and 1 at the
        ends, where rounding would otherwise leave the bound a hair inside the rate.

    Raises:
        ValueError: trials < 1, or successes outside 0..trials.
    """
    if trials <= 0:
        raise ValueError(f"trials must be > 0, got {trials}")
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must be within 0..{trials}, got {successes}")
    p = successes / trials
    denominator = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    low = 0.0 if successes == 0 else min(max(0.0, centre - half), p)
    high = 1.0 if successes == trials else max(min(1.0, centre + half), p)
    return low, high


def error_bar(rate: float, interval: tuple[float, float] | list[float]) -> tuple[float, float]:
    """Returns the lengths below and above ``rate`` of its interval, never negative (for matplotlib)."""
    low, high = interval
    return max(0.0, rate - low), max(0.0, high - rate)


def _percentile(values: list[float], q: float) -> float | None:
    """Returns the q-th percentile (linear interpolation), None for no values."""
    if not values:
        return None
    ordered = sorted(values)
    position = (len(ordered) - 1) * q / 100
    low, high = math.floor(position), math.ceil(position)
    return ordered[low] + (ordered[high] - ordered[low]) * (position - low)


def summarize(results: list[TrialResult]) -> dict:
    """Returns the benchmark summary of several trials.

    Success rates are over all trials (a trial that raised did not succeed); "failures" counts
    the task failures by reason and "errors" the trials that raised, so a bug is not read as a
    weakness of the design. Measurements (distances, times) come from the trials that did not raise.

    Returns:
        {"trials", "successes", "success_rate", "success_ci95", "objects_delivered_rate",
        "median_makespan_s", "median_wall_time_s", "median_grasp_compute_s",
        "p95_grasp_compute_s", "median_plan_compute_s", "p95_plan_compute_s", "median_idle_time_s",
        "min_arm_distance_m", "arm_contacts", "failures": {reason: count}, "errors": count,
        "per_object": see ``per_object``, "carried": carries started, "drops": see ``drops``}.
    """
    if not results:
        raise ValueError("no trial results to summarize")
    n = len(results)
    successes = sum(r.success for r in results)
    errors = sum(r.failure in NOT_TASK_FAILURES for r in results)
    measured = [r for r in results if r.failure not in NOT_TASK_FAILURES]
    distances = [r.min_arm_distance_m for r in measured if r.min_arm_distance_m is not None]
    grasp_times = [t for r in results for t in r.grasp_compute_s]
    plan_times = [t for r in results for t in r.plan_compute_s]
    makespans = [r.makespan_s for r in results if r.makespan_s is not None]
    total = sum(r.objects_total for r in results)
    failures: dict[str, int] = {}
    for r in results:
        if r.failure and r.failure not in NOT_TASK_FAILURES:
            failures[r.failure] = failures.get(r.failure, 0) + 1
    return {
        "trials": n,
        "successes": successes,
        "success_rate": successes / n,
        "success_ci95": list(wilson_interval(successes, n)),
        "objects_delivered_rate": sum(r.objects_delivered for r in results) / total if total else None,
        "median_makespan_s": statistics.median(makespans) if makespans else None,
        "median_wall_time_s": statistics.median(r.wall_time_s for r in results),
        "median_grasp_compute_s": statistics.median(grasp_times) if grasp_times else None,
        "p95_grasp_compute_s": _percentile(grasp_times, 95),
        "median_plan_compute_s": statistics.median(plan_times) if plan_times else None,
        "p95_plan_compute_s": _percentile(plan_times, 95),
        "median_idle_time_s": {
            arm: statistics.median(r.idle_time_s.get(arm, 0.0) for r in measured) if measured else 0.0
            for arm in ("left", "right")
        },
        "min_arm_distance_m": min(distances, default=None),
        "arm_contacts": sum(r.arm_contacts for r in results),
        "failures": failures,
        "errors": errors,
        "per_object": per_object(results),
        "carried": sum(int(r.details.get("carried", 0)) for r in results),
        "drops": drops(results),
    }


def drops(results: list[TrialResult]) -> dict:
    """Returns the trials' drops (``details["drops"]``, ``transfers``) counted by phase and by object.

    Returns:
        {"total": drops, "by_phase": {phase: drops}, "by_object": {object: {phase: drops}}}, the
        objects named as in ``per_object``.
    """
    by_phase: dict[str, int] = {}
    by_object: dict[str, dict[str, int]] = {}
    for r in results:
        for drop in r.details.get("drops", []):
            name = next((o for o in OBJECTS if o in drop["object_name"]), drop["object_name"])
            by_phase[drop["phase"]] = by_phase.get(drop["phase"], 0) + 1
            row = by_object.setdefault(name, {})
            row[drop["phase"]] = row.get(drop["phase"], 0) + 1
    return {"total": sum(by_phase.values()), "by_phase": by_phase, "by_object": by_object}


def per_object(results: list[TrialResult]) -> dict[str, dict[str, int]]:
    """Returns, per bundled object (``bimanual.station.models.OBJECTS``), how the trials that required it went.

    A trial's required objects are its ``details["required"]`` instance names; each names the
    bundled object it contains (``object_003_cracker_box`` -> ``003_cracker_box``).

    Returns:
        {object: {"trials": trials requiring it, "successes": of those, the successful ones,
        "required": copies required, "delivered": copies delivered}}, in ``OBJECTS`` order.
    """
    def model(instance: str) -> str | None:
        return next((name for name in OBJECTS if name in instance), None)

    table = {name: {"trials": 0, "successes": 0, "required": 0, "delivered": 0} for name in OBJECTS}
    for r in results:
        required = [model(i) for i in r.details.get("required", [])]
        for name in set(required) - {None}:
            table[name]["trials"] += 1
            table[name]["successes"] += int(r.success)
        for name in required:
            if name is not None:
                table[name]["required"] += 1
        for name in (model(i) for i in r.details.get("delivered", [])):
            if name is not None:
                table[name]["delivered"] += 1
    return {name: row for name, row in table.items() if row["trials"]}


def write_json(path: str | Path, data: dict) -> Path:
    """Writes JSON (indented) to a file, creating parent folders; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path


# Fields that measure the computer, not the robots.
WALL_CLOCK_FIELDS = ("wall_time_s",)  # and every key ending in "compute_s"
TIMING_LISTS = ("grasp_compute_s", "plan_compute_s", "handover_grasp_s")


def comparable(value: object) -> object:
    """Returns a JSON value without the fields that measure the computer (timing lists become counts).

    Two trial records whose comparable values are equal record the same robot behaviour.
    """
    if isinstance(value, list):
        return [comparable(v) for v in value]
    if not isinstance(value, dict):
        return value
    kept = {}
    for key, v in value.items():
        if key in WALL_CLOCK_FIELDS or key.endswith("compute_s") and key not in TIMING_LISTS:
            continue
        if key in TIMING_LISTS and isinstance(v, (list, dict)):
            kept[key] = {k: len(x) for k, x in v.items()} if isinstance(v, dict) else len(v)
        else:
            kept[key] = comparable(v)
    return kept


def differences(a: object, b: object, where: str = "") -> list[str]:
    """Returns the paths at which two JSON values differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [path for key in sorted(set(a) | set(b))
                for path in differences(a.get(key), b.get(key), f"{where}.{key}" if where else key)]
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [path for i, (x, y) in enumerate(zip(a, b)) for path in differences(x, y, f"{where}[{i}]")]
    return [] if a == b else [where or "(root)"]

"""Trial results as JSON, the fixed list of failure reasons, and benchmark summaries."""

from __future__ import annotations

import dataclasses as dc
import json
import math
import statistics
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
    "timeout",  # the time limit passed before the task was done
)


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
    min_ee_distance_m: float
    min_arm_distance_m: float
    arm_contacts: int
    grasp_compute_s: list[float]
    plan_compute_s: list[float]
    failure: str | None
    details: dict = dc.field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.failure is not None and self.failure not in FAILURES:
            raise ValueError(f"failure {self.failure!r} is not one of {FAILURES}")

    def to_json(self) -> dict:
        """Returns the result as a JSON-ready dict."""
        return dc.asdict(self)

    @classmethod
    def from_json(cls, record: dict) -> "TrialResult":
        """Returns a result from its JSON dict."""
        return cls(**record)


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """Returns the Wilson score interval for a success rate (95% by default).

    Args:
        successes: Number of successes.
        trials: Number of trials (> 0).
        z: The normal quantile (1.96 for 95%).

    Returns:
        (low, high), within [0, 1].
    """
    if trials <= 0:
        raise ValueError(f"trials must be > 0, got {trials}")
    p = successes / trials
    denominator = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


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

    Returns:
        {"trials", "success_rate", "success_ci95", "objects_delivered_rate",
        "median_makespan_s", "median_wall_time_s", "median_grasp_compute_s",
        "p95_grasp_compute_s", "median_plan_compute_s", "p95_plan_compute_s", "median_idle_time_s",
        "min_arm_distance_m", "arm_contacts", "failures": {reason: count}, "per_object": see
        ``per_object``}.
    """
    if not results:
        raise ValueError("no trial results to summarize")
    n = len(results)
    successes = sum(r.success for r in results)
    grasp_times = [t for r in results for t in r.grasp_compute_s]
    plan_times = [t for r in results for t in r.plan_compute_s]
    makespans = [r.makespan_s for r in results if r.makespan_s is not None]
    total = sum(r.objects_total for r in results)
    failures: dict[str, int] = {}
    for r in results:
        if r.failure:
            failures[r.failure] = failures.get(r.failure, 0) + 1
    return {
        "trials": n,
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
            arm: statistics.median(r.idle_time_s.get(arm, 0.0) for r in results) for arm in ("left", "right")
        },
        "min_arm_distance_m": min(r.min_arm_distance_m for r in results),
        "arm_contacts": sum(r.arm_contacts for r in results),
        "failures": failures,
        "per_object": per_object(results),
    }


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

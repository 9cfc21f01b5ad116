"""What the single controller reports: its joint plans, failures, idle times and a trial's notes."""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from bimanual.designs.single.layout import Layout
from bimanual.designs.single.modes import IDLE_MODES
from bimanual.designs.single.params import SingleParams
from bimanual.planning.recursive_planner import JointPlan, abruptness
from bimanual.skills.controller import Stopwatch


@dc.dataclass
class TrialLog:
    """What the controller records during a trial, for the runner.

    Attributes:
        failure: Its own failure reason (the first), or None.
        plans: One ``plan_record`` per executed joint plan (plus which arms moved and how it was checked).
        gave_up: The spots of the objects given up on, {"arm", "at", "t"}.
        max_tracking_error: {arm: its largest gripper position error on joint plans (m)}.
        grasp_watch, plan_watch: Wall-clock durations of the grasp searches and of the joint planning.
    """

    failure: str | None = None
    plans: list[dict] = dc.field(default_factory=list)
    gave_up: list[dict] = dc.field(default_factory=list)
    max_tracking_error: dict[str, float] = dc.field(default_factory=dict)
    grasp_watch: Stopwatch = dc.field(default_factory=Stopwatch)
    plan_watch: Stopwatch = dc.field(default_factory=Stopwatch)

    def fail(self, reason: str) -> None:
        """Keeps the first failure reason."""
        self.failure = self.failure or reason


def plan_record(plan: JointPlan, kind: str, planner: str, compute_s: float) -> dict:
    """Returns what the notes keep of one joint plan: timing, planned distances, abruptness."""
    peaks = abruptness(plan)
    return {
        "kind": kind,
        "planner": planner,
        "t_start": round(float(plan.times[0]), 3),
        "duration_s": round(float(plan.times[-1] - plan.times[0]), 3),
        "key_frames": len(plan.times),
        "compute_s": round(compute_s, 6),
        "min_key_frame_distance_m": round(float(plan.key_frame_distances().min()), 4),
        "min_ee_distance_m": round(plan.min_distance(), 4),
        "peak_acceleration": [round(a, 3) for a in peaks.acceleration],
        "peak_jerk": [round(j, 3) for j in peaks.jerk],
        "velocity_jump": [round(v, 3) for v in peaks.velocity_jump],
    }


def idle_times(events: list[tuple[float, str, str, str]], arms: tuple[str, ...], end_time: float) -> dict[str, float]:
    """Returns each arm's time in ``IDLE_MODES`` (waiting for the other arm or for nothing) (s).

    Args:
        events: The controller's trace, (time, arm, new mode's value, why).
        arms: The arms.
        end_time: When the trial ended (s).
    """
    idle_values = {mode.value for mode in IDLE_MODES}
    idle = {arm: 0.0 for arm in arms}
    for arm in arms:
        trace = [(t, mode) for t, a, mode, _ in events if a == arm]
        spans = zip(trace, [*trace[1:], (end_time, None)])
        idle[arm] = sum(t1 - t0 for (t0, mode), (t1, _) in spans if mode in idle_values)
        if not trace:  # never left "start"
            idle[arm] = end_time
        elif trace[0][0] > 0.0:  # the start mode before the first event
            idle[arm] += trace[0][0]
    return idle


def move_counts(plans: list[dict]) -> dict:
    """Returns how a trial's joint moves went (from its ``plan_record``s):

    * ``together_moves``: plans on which both arms moved; ``turn_moves``: one arm moved;
    * ``checked_together``: together moves taken after passing the whole-arm check;
      ``checked_turns``: moves on which the arms took turns because every together move failed it;
      ``checks``: together plans checked (each ``d`` tried counts);
    * ``predicted_min_arm_distance_m``: the smallest predicted whole-arm distance of the executed plans (m).
    """
    predicted = [p["predicted_min_arm_distance_m"] for p in plans if "predicted_min_arm_distance_m" in p]
    return {
        "together_moves": sum(len(p.get("moving", [])) > 1 for p in plans),
        "turn_moves": sum(len(p.get("moving", [])) == 1 for p in plans),
        "checked_together": sum(bool(p.get("together")) for p in plans),
        "checked_turns": sum(bool(p.get("rejected")) and not p.get("together") for p in plans),
        "checks": sum(len(p.get("rejected", [])) + bool(p.get("together")) for p in plans),
        "predicted_min_arm_distance_m": min(predicted, default=None),
    }


def trial_notes(params: SingleParams, layout: Layout, log: TrialLog) -> dict:
    """Returns the notes of a trial: the planner, the fence, every joint plan and their summary."""
    plans = log.plans
    return {
        "planner": {"qcqp": "Algorithm 2 (exact QCQP step)", "clearance": "clearance points"}[params.planner],
        "depth": params.planning.depth if params.planner == "qcqp" else None,
        "d_m": params.planning.d,
        "fence": {"normal": np.round(layout.fence.normal, 4).tolist(),
                  "offset_m": round(layout.fence.offset, 4), "margin_m": layout.fence.margin,
                  "far_arm": layout.order[0]},
        "joint_plans": plans,
        "planned_min_ee_distance_m": min((p["min_ee_distance_m"] for p in plans), default=None),
        "planned_min_key_frame_distance_m": min((p["min_key_frame_distance_m"] for p in plans), default=None),
        "peak_acceleration": max((max(p["peak_acceleration"]) for p in plans), default=None),
        "peak_jerk": max((max(p["peak_jerk"]) for p in plans), default=None),
        "max_tracking_error_m": {arm: round(e, 4) for arm, e in log.max_tracking_error.items()},
        "gave_up": log.gave_up,
        "schedule": params.schedule,
        **move_counts(plans),
        "exempt_objects": [],
    }


def joint_plan_summary(report: dict) -> dict:
    """Returns what a benchmark of the single design adds to its summary: executed and planned
    distances, tracking and the abruptness of the planned paths.

    Args:
        report: A ``run_benchmark`` report (or the JSON it wrote) of ``single`` or ``single_clearance``.

    Returns:
        {"trials" (those that did not raise), "successes", "min_ee_distance_m" (executed), "planned_min_ee_distance_m",
        "max_tracking_error_m", "trials_with_arm_contact", "joint_plans", "median_plan_duration_s",
        "peak_acceleration" and "peak_jerk" ({"median", "max"} over the joint plans, of either arm)}.

    Raises:
        ValueError: the report has no trials, or its trials hold no joint plans.
    """
    trials = [trial for trial in report["trials"] if trial.get("failure") != "error"]  # a trial that raised measured nothing
    plans = [plan for trial in trials for plan in trial["details"].get("joint_plans", [])]
    if not trials or not plans:
        raise ValueError("the report has no trials with joint plans (is it a benchmark of the single design?)")

    def spread(key: str) -> dict:
        peaks = np.array([max(plan[key]) for plan in plans])
        return {"median": round(float(np.median(peaks)), 3), "max": round(float(peaks.max()), 3)}

    return {
        "trials": len(trials),
        "successes": sum(trial["success"] for trial in trials),
        "min_ee_distance_m": min(trial["min_ee_distance_m"] for trial in trials),
        "planned_min_ee_distance_m": min(plan["min_ee_distance_m"] for plan in plans),
        "max_tracking_error_m": max(max(trial["details"]["max_tracking_error_m"].values(), default=0.0) for trial in trials),
        "trials_with_arm_contact": sum(trial["arm_contacts"] > 0 for trial in trials),
        "joint_plans": len(plans),
        "median_plan_duration_s": round(float(np.median([plan["duration_s"] for plan in plans])), 3),
        "peak_acceleration": spread("peak_acceleration"),
        "peak_jerk": spread("peak_jerk"),
    }

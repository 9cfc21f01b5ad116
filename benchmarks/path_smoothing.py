"""Benchmark: whole-path smoothing of the QCQP's joint plans against the unrefined QCQP and the clearance points.

In the facing ``crossing`` layout it plans, per seed, both arms' swap (survey pose to a drop-off spot of the
other bin) and return (back to the survey pose), from poses perturbed as the controller's commanded poses
are (a few cm, a wrist turn about the approach axis), with three planners on the same starts and ends:
Algorithm 2 (``plan_joint``, planner ``qcqp``), the same plan refined by ``smooth_plan``, and the clearance
points. Prints JSON: per planner the median and max over the plans of the peak acceleration and jerk
(``abruptness``), the makespan, the least end-effector distance over densely sampled times of the executed
(linearly interpolated) paths, and compute time (median, p95; the smoothed plan's includes the QCQP's); per plan the smoothed-to-QCQP ratios; and
whether the issue's targets hold on every plan (jerk <= 1/3, acceleration <= 1/2, makespan no longer,
distance >= d at every sample). With ``--trials N`` it also runs N seeded ``single`` trials of the task with
``planning.smooth`` off and on, one trial at a time, alternating, and adds both summaries (with how many
joint plans were smoothed: the controller executes a plan unrefined when smoothing finds no path).

    .venv/bin/python benchmarks/path_smoothing.py [--seeds 20] [--d 0.25] [--trials 0] [--trial-seed 0] [--json out.json]
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import platform
import statistics
import time
from typing import NamedTuple

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from bimanual.designs.single.joint_plans import plan_joint
from bimanual.designs.single.layout import Layout, layout_for
from bimanual.designs.single.params import JointPlanParams, SingleParams
from bimanual.designs.single.stats import joint_plan_summary
from bimanual.evaluation.runner import run_benchmark
from bimanual.planning.recursive_planner import JointPlan, abruptness
from bimanual.planning.smoothing import SmoothingParams, smooth_plan
from bimanual.station.builder import make_station
from bimanual.station.scenario import load_scenario
from bimanual.evaluation.store import emit_json

SAMPLES = 2000  # sample times per plan for the least end-effector distance
POSITION_JITTER = 0.03  # m, largest offset of a start or end from its layout pose, per axis
TURN_JITTER = 0.4  # rad, largest wrist turn of a start or end about the approach axis
PLANNERS = ("qcqp", "smoothed", "clearance")


class PlanRow(NamedTuple):
    """One plan's measurements (a NamedTuple: the script also loads as a module outside ``sys.modules``)."""

    leg: str
    planner: str
    peak_acceleration: float
    peak_jerk: float
    makespan_s: float
    min_sampled_distance_m: float
    compute_ms: float


def jittered(X: RigidTransform, rng: np.random.Generator) -> RigidTransform:
    """Returns X moved by a few cm and turned about its approach axis G_y."""
    turn = RotationMatrix.MakeYRotation(rng.uniform(-TURN_JITTER, TURN_JITTER))
    return RigidTransform(X.rotation() @ turn, X.translation() + rng.uniform(-POSITION_JITTER, POSITION_JITTER, 3))


def legs(layout: Layout, rng: np.random.Generator) -> list[tuple[str, dict, dict]]:
    """Returns one seed's swap and return: (name, starts, ends) with {arm: X_WG}."""
    survey = {arm: jittered(layout.survey[arm], rng) for arm in layout.order}
    drop = {arm: jittered(spots[rng.integers(len(spots))], rng)
            for arm, spots in ((arm, layout.drop_spots(arm)) for arm in layout.order)}
    return [("swap", survey, drop), ("return", drop, survey)]


def sampled_min_distance(plan: JointPlan, samples: int = SAMPLES) -> float:
    """Returns the least end-effector distance over ``samples`` times of the executed paths."""
    return plan.min_distance(samples)


def measure(leg: str, planner: str, plan: JointPlan, compute_s: float) -> PlanRow:
    """Returns a plan's row."""
    peaks = abruptness(plan)
    return PlanRow(leg, planner, max(peaks.acceleration), max(peaks.jerk), float(plan.times[-1] - plan.times[0]),
                   sampled_min_distance(plan), 1e3 * compute_s)


def timed(run):
    """Returns (run(), its wall time in s)."""
    start = time.perf_counter()
    value = run()
    return value, time.perf_counter() - start


def plan_rows(layout: Layout, seeds: int, d: float, smoothing: SmoothingParams) -> list[PlanRow]:
    """Plans every seed's legs with the three planners; returns their rows."""
    qcqp, clearance = SingleParams(planner="qcqp"), SingleParams(planner="clearance")
    fence = layout.fence if layout.fenced else None
    rows = []
    for seed in range(seeds):
        for leg, starts, ends in legs(layout, np.random.default_rng(seed)):
            plan, t_qcqp = timed(lambda: plan_joint(starts, ends, 0.0, layout, qcqp, d))
            smoothed, t_smooth = timed(lambda: smooth_plan(plan, d, fence, qcqp.planning.carry_speed, smoothing))
            baseline, t_clearance = timed(lambda: plan_joint(starts, ends, 0.0, layout, clearance, d))
            rows += [measure(leg, "qcqp", plan, t_qcqp), measure(leg, "smoothed", smoothed, t_qcqp + t_smooth),
                     measure(leg, "clearance", baseline, t_clearance)]
    return rows


def stats(values: list[float], digits: int = 4) -> dict[str, float]:
    """Returns the median, p95 and max of values."""
    return {"median": round(statistics.median(values), digits),
            "p95": round(float(np.percentile(values, 95)), digits), "max": round(max(values), digits)}


def summary(rows: list[PlanRow], d: float) -> dict:
    """Returns per-planner statistics, the per-plan smoothed/QCQP ratios and the targets."""
    by = {name: [r for r in rows if r.planner == name] for name in PLANNERS}
    result = {}
    for name, planner_rows in by.items():
        result[name] = {key: stats([getattr(r, key) for r in planner_rows])
                        for key in ("peak_acceleration", "peak_jerk", "makespan_s", "compute_ms")}
        result[name]["min_sampled_distance_m"] = round(min(r.min_sampled_distance_m for r in planner_rows), 4)
    pairs = list(zip(by["qcqp"], by["smoothed"]))
    ratios = {
        "peak_jerk": [s.peak_jerk / q.peak_jerk for q, s in pairs],
        "peak_acceleration": [s.peak_acceleration / q.peak_acceleration for q, s in pairs],
        "makespan": [s.makespan_s / q.makespan_s for q, s in pairs],
    }
    result["smoothed_over_qcqp"] = {key: stats(values) for key, values in ratios.items()}
    result["targets"] = {
        "peak_jerk_at_most_one_third": max(ratios["peak_jerk"]) <= 1 / 3,
        "peak_acceleration_at_most_half": max(ratios["peak_acceleration"]) <= 1 / 2,
        "makespan_no_longer": max(ratios["makespan"]) <= 1 + 1e-9,
        "distance_at_every_sample": all(s.min_sampled_distance_m >= d - 1e-6 for s in by["smoothed"]),
    }
    return result


def trial_summaries(task: str, trials: int, first_seed: int = 0) -> dict:
    """Runs ``trials`` seeded ``single`` trials with smoothing off and on (seed by seed, one at a time);
    returns each variant's summary and its trials' seed, success, makespan and least distances."""
    variants = {"unsmoothed": SingleParams(), "smoothed": SingleParams(planning=JointPlanParams(smooth=True))}
    reports = {name: [] for name in variants}
    for seed in range(first_seed, first_seed + trials):
        for name, params in variants.items():
            reports[name] += run_benchmark("single", task, 1, seed=seed, workers=1, progress=None,
                                           design_params=params)["trials"]
    keys = ("seed", "success", "makespan_s", "min_ee_distance_m", "min_arm_distance_m", "arm_contacts", "failure")
    result = {}
    for name, records in reports.items():
        makespans = [t["makespan_s"] for t in records if t["makespan_s"] is not None]
        frames = [plan["key_frames"] for t in records for plan in t["details"].get("joint_plans", [])]
        result[name] = {"successes": sum(t["success"] for t in records),
                        "smoothed_plans": sum(f == SmoothingParams().frames for f in frames), "plans": len(frames),
                        "median_makespan_s": round(statistics.median(makespans), 3) if makespans else None,
                        "joint_plans": joint_plan_summary({"trials": records}),
                        "trials": [{key: t[key] for key in keys} for t in records]}
    return result


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--d", type=float, default=SingleParams().planning.d, help="least end-effector distance (m)")
    parser.add_argument("--task", default="crossing")
    parser.add_argument("--trials", type=int, default=0, help="also run this many trials, smoothing off and on")
    parser.add_argument("--trial-seed", type=int, default=0, help="the first trial's seed")
    parser.add_argument("--json", help="also write the result to this file")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.d <= 0:
        raise SystemExit(f"--seeds must be >= 1 and --d > 0, got {args.seeds}, {args.d}")
    scenario = load_scenario(args.task)
    layout = layout_for(make_station(scenario), scenario, SingleParams())
    smoothing = SmoothingParams()
    rows = plan_rows(layout, args.seeds, args.d, smoothing)
    result = {
        "benchmark": "path_smoothing", "task": args.task, "fenced": layout.fenced, "d_m": args.d,
        "seeds": args.seeds, "plans_per_planner": len(rows) // len(PLANNERS),
        "smoothing": dc.asdict(smoothing), "samples_per_plan": SAMPLES,
        **summary(rows, args.d),
        **({"trials": trial_summaries(args.task, args.trials, args.trial_seed)} if args.trials > 0 else {}),
        "machine": f"{platform.machine()}, {platform.python_version()}",
    }
    emit_json(result, args.json, indent=1)
    return result


if __name__ == "__main__":
    main()

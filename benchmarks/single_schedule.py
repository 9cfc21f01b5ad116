"""Benchmark: the single controller's schedules in ``crossing``, whole-arm contact included.

Runs seeded ``crossing`` trials of the single controller with ``schedule="together"`` (both arms
swap bins at once on the jointly planned QCQP paths, as in the paper, unchecked) and prints JSON:
the benchmark summary (success, deliveries, makespan, minimum end-effector and whole-arm
distances, arm contacts) and the share of trials in which the arms touched. The default schedule
(``checked``: together when the whole-arm check passes, else taking turns) is
``python -m bimanual compare --designs single --tasks crossing``; ``--from-compare DIR`` turns such
a comparison's finished trials into the same report (how ``benchmarks/results/single_crossing.json``
is made), with how often the arms moved together and took turns.

    .venv/bin/python benchmarks/single_schedule.py [--trials 10] [--seed 0] [--json out.json]
    .venv/bin/python benchmarks/single_schedule.py --from-compare out/single_crossing --json benchmarks/results/single_crossing.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from bimanual.evaluation.store import measured_range
from bimanual.designs.registry import DESIGNS, Design, register, get_design
from bimanual.evaluation.results import TrialResult, summarize
from bimanual.evaluation.runner import run_benchmark
from bimanual.designs.single import together
from bimanual.designs.single.stats import joint_plan_summary

TOGETHER = "single_together"
MOVE_KEYS = ("together_moves", "turn_moves", "checked_together", "checked_turns", "checks")


def register_together() -> None:
    """Registers the ``together`` variant in this process (the CLI does not list it)."""
    if TOGETHER not in DESIGNS:
        single = get_design("single")
        register(Design(name=TOGETHER, summary="the single controller, both arms swapping bins at once",
                        tasks=single.tasks, cannot=single.cannot, build=together.build))


def add_schedule_summary(report: dict) -> dict:
    """Adds to a report's summary the contact rate, the joint plans' summary and how the joint
    moves went (``bimanual.designs.single.stats.move_counts``: totals over the trials; the median gap between
    a trial's smallest predicted whole-arm distance on its joint plans and the monitor's measured
    one, which also covers the picks)."""
    trials = report["trials"]
    touched = sum(t["arm_contacts"] > 0 for t in trials)
    summary = report["summary"]
    summary["trials_with_arm_contact"] = touched
    summary["arm_contact_rate"] = round(touched / len(trials), 3)
    summary["joint_plans"] = joint_plan_summary(report)
    moves = {key: sum(t["details"].get(key, 0) or 0 for t in trials) for key in MOVE_KEYS}
    predicted = [t["details"].get("predicted_min_arm_distance_m") for t in trials]
    predicted = [p for p in predicted if p is not None]
    moves["predicted_min_arm_distance_m"] = min(predicted, default=None)
    gaps = [abs(t["details"]["predicted_min_arm_distance_m"] - t["min_arm_distance_m"]) for t in trials
            if t["details"].get("predicted_min_arm_distance_m") is not None]
    moves["median_predicted_vs_measured_min_arm_distance_m"] = round(float(np.median(gaps)), 4) if gaps else None
    moves["median_together_moves_per_trial"] = float(np.median([t["details"].get("together_moves", 0) for t in trials]))
    moves["median_turn_moves_per_trial"] = float(np.median([t["details"].get("turn_moves", 0) for t in trials]))
    summary["moves"] = moves
    return report


def run(trials: int, seed: int) -> dict:
    """Runs the ``together`` trials in this process; returns the benchmark report plus the contact rate."""
    register_together()
    return add_schedule_summary(run_benchmark(TOGETHER, "crossing", trials, seed=seed, workers=1))


def from_compare(out_dir: Path, design: str = "single", task: str = "crossing") -> dict:
    """Returns a benchmark report (as ``run_benchmark``'s, plus ``measured``: when and with which
    commits) of one cell of a comparison's finished trials (``DIR/trials/<design>__<task>__*.json``)."""
    stored = [json.loads(p.read_text()) for p in sorted((out_dir / "trials").glob(f"{design}__{task}__*.json"))]
    if not stored:
        raise SystemExit(f"no finished {design} trials on {task} in {out_dir}/trials")
    records = sorted((s["trial"] for s in stored), key=lambda r: r["seed"])
    report = {"design": design, "task": task, "seed": records[0]["seed"], "trials": records,
              "summary": summarize([TrialResult.from_json(r) for r in records]), "measured": measured_range(stored)}
    return add_schedule_summary(report)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, help="also write the trials and summary here")
    parser.add_argument("--from-compare", type=Path, metavar="DIR",
                        help="summarize the single design's crossing trials of a comparison's folder instead of running")
    args = parser.parse_args()
    report = from_compare(args.from_compare) if args.from_compare else run(args.trials, args.seed)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=1))
    print(json.dumps(report["summary"], indent=1))


if __name__ == "__main__":
    main()

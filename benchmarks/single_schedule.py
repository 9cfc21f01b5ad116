"""Benchmark: the single controller's two schedules in ``crossing``, whole-arm contact included.

Runs seeded ``crossing`` trials of the single controller with ``schedule="together"`` (both arms
swap bins at once on the jointly planned QCQP paths, as in the paper) and prints JSON: the
benchmark summary (success, deliveries, makespan, minimum end-effector and whole-arm distances,
arm contacts) and the share of trials in which the arms touched. The default schedule
(``one_at_a_time``) is ``python -m bimanual benchmark --design single --task crossing``.

    .venv/bin/python benchmarks/single_schedule.py [--trials 10] [--seed 0] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from bimanual.designs import DESIGNS, Design, register, get_design
from bimanual.runner import run_benchmark
from bimanual.single_controller import joint_plan_summary

TOGETHER = "single_together"


def register_together() -> None:
    """Registers the ``together`` variant in this process (the CLI does not list it)."""
    if TOGETHER not in DESIGNS:
        single = get_design("single")
        register(Design(name=TOGETHER, summary="the single controller, both arms swapping bins at once",
                        tasks=single.tasks, cannot=single.cannot, module="bimanual.single_together"))


def run(trials: int, seed: int) -> dict:
    """Runs the trials in this process; returns the benchmark report plus the contact rate."""
    register_together()
    report = run_benchmark(TOGETHER, "crossing", trials, seed=seed, workers=1)
    touched = sum(t["arm_contacts"] > 0 for t in report["trials"])
    report["summary"]["trials_with_arm_contact"] = touched
    report["summary"]["arm_contact_rate"] = round(touched / trials, 3)
    report["summary"]["joint_plans"] = joint_plan_summary(report)
    return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, help="also write the trials and summary here")
    args = parser.parse_args()
    report = run(args.trials, args.seed)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=1))
    print(json.dumps(report["summary"], indent=1))


if __name__ == "__main__":
    main()

"""Benchmark: how often the chosen grasp lifts each object out of a bin.

For each object and seed, ``bimanual.evaluation.lift_trial.lift_trial`` places the object at a seeded
random resting pose in ``bin_left`` of the ``handover`` scenario, lets it settle, fuses the
bin cameras' clouds, selects a grasp and executes it with the left arm: pre-grasp, grasp,
close, lift 10 cm, hold 1 s. A lift succeeds if the object rose at least 9 cm and is still
between the fingers. Prints JSON: per-object successes and rates, and the failures' reasons.

    .venv/bin/python benchmarks/grasp_success.py [--seeds 10] [--objects 003_cracker_box ...]
"""

from __future__ import annotations

import argparse
import json
import logging
import time

from bimanual.evaluation.lift_trial import lift_trial
from bimanual.station.models import OBJECTS


def run(objects: list[str], seeds: int) -> dict:
    """Runs ``seeds`` lift trials per object; returns the JSON-ready summary."""
    per_object, failures = {}, []
    start = time.perf_counter()
    for name in objects:
        results = [lift_trial(name, seed) for seed in range(seeds)]
        successes = sum(r.success for r in results)
        per_object[name] = {
            "successes": successes,
            "trials": seeds,
            "rate": round(successes / seeds, 3),
            "min_rise_m": round(min(r.rise for r in results), 4),
        }
        failures += [{"object": name, "seed": r.seed, "reason": r.reason} for r in results if not r.success]
    return {
        "benchmark": "grasp_success",
        "seeds": seeds,
        "lift_rate": {name: v["rate"] for name, v in per_object.items()},
        "per_object": per_object,
        "failures": failures,
        "wall_s": round(time.perf_counter() - start, 1),
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="trials per object (seeds 0..N-1)")
    parser.add_argument("--objects", nargs="+", default=list(OBJECTS), choices=OBJECTS, metavar="OBJECT")
    args = parser.parse_args(argv)
    logging.getLogger("drake").setLevel(logging.ERROR)  # differential IK status chatter
    result = run(args.objects, args.seeds)
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()

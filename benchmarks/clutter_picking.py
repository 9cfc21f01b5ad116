"""One arm clears a cluttered bin: six objects touching and stacked in its half, picked one by one.

Each trial spawns ``shared_bin``'s six objects in the left arm's half of the source bin
(``tasks.cluttered_spawn``), so they touch and pile up, and runs the geofenced design: the left
arm clears the pile with the shared bin-picking skill; the right arm's half is empty and it parks.
Prints JSON: per trial the picks attempted (searches that chose a grasp), the carries that left
the bin, deliveries, drops and the objects left behind; and the totals. Each trial's line also goes
to stderr as it finishes.

    python benchmarks/clutter_picking.py [--trials 20] [--seed 0] [--workers 1]
"""

from __future__ import annotations

import argparse
import concurrent.futures as futures
import json
import sys

from bimanual.evaluation.runner import run_trial
from bimanual.evaluation.tasks import cluttered_spawn


def clutter_trial(seed: int) -> dict:
    """Runs one cluttered trial; returns its counts.

    Args:
        seed: The trial's seed (objects, their pile, the grasp sampling).
    """
    spawn = cluttered_spawn(seed)
    result = run_trial("geofenced", "shared_bin", seed, spawn=spawn)
    details = result.details
    picks = [d for d in details.get("picking", []) if d["outcome"] == "grasp"]
    left_behind = [n for n in spawn.destinations if n not in details["delivered"] and n not in details["exempt"]]
    return {"seed": seed, "success": result.success, "failure": result.failure, "picks_attempted": len(picks),
            "carried": details.get("carried", 0), "delivered": result.objects_delivered,
            "drops": details.get("drops", []), "objects_left": left_behind, "exempt": details["exempt"],
            "sim_time_s": result.sim_time_s, "wall_time_s": result.wall_time_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    seeds = range(args.seed, args.seed + args.trials)
    trials = []
    with futures.ProcessPoolExecutor(args.workers) as pool:
        for future in futures.as_completed([pool.submit(clutter_trial, seed) for seed in seeds]):
            trials.append(future.result())
            print(json.dumps(trials[-1]), file=sys.stderr, flush=True)  # each trial as it finishes: none is lost
    trials.sort(key=lambda t: t["seed"])
    attempted = sum(t["picks_attempted"] for t in trials)
    delivered = sum(t["delivered"] for t in trials)
    print(json.dumps({
        "benchmark": "clutter_picking", "trials": len(trials),
        "picks_attempted": attempted, "objects_delivered": delivered,
        "pick_success_rate": round(delivered / attempted, 3) if attempted else None,
        "carried": sum(t["carried"] for t in trials), "drops": sum(len(t["drops"]) for t in trials),
        "objects_left_behind": sum(len(t["objects_left"]) for t in trials),
        "trials_cleared": sum(not t["objects_left"] for t in trials),
        "per_trial": trials}, indent=1))


if __name__ == "__main__":
    main()

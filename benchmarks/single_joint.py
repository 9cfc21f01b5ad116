"""Summary of ``single_joint`` trials (and any other design's, for comparison) from compare folders.

Reads every trial file of one or more ``compare``/``benchmark --out`` folders and prints JSON, per
(design, task): success, contacts, makespans, the joint moves (together, taking turns within the
move, or one arm), and for ``single_joint`` the planning time per swap (wall and CPU: median, p95, max;
failed plans included), how often a goal was moved, which attempt gave each path (the nominal goal, a goal
with more room, the arms taking turns), the solves per path, the validated and the executed minimum
distances, the largest tracking error and whether every executed swap kept its bound (``designs/single_joint/executed``;
how many tracked worse than the allowance the bound subtracts), the least distance a path was accepted at,
the swaps taken though SNOPT did not report them solved, the held objects' boxes (longest side), and
the pick check (``designs/single_joint/pick_check``: picks checked, how each started, the waits);
then one row per seed.

    .venv/bin/python benchmarks/single_joint.py DIR [DIR ...] [--json benchmarks/results/single_joint.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
from bimanual.evaluation.store import emit_json


def _percentiles(values: list[float]) -> dict | None:
    if not values:
        return None
    return {"median": round(statistics.median(values), 3), "p95": round(float(np.percentile(values, 95)), 3),
            "max": round(max(values), 3), "count": len(values)}


def joint_space_summary(trials: list[dict]) -> dict:
    """Returns the joint-space part of a cell's summary (``single_joint`` trials)."""
    swaps = [p for t in trials for p in t["details"]["joint_plans"] if "joint_space" in p]
    failed = [f for t in trials for f in t["details"]["joint_space"]["failed_plans"]]
    executed = [p["executed"] for p in swaps if "executed" in p]
    planning = [p["joint_space"]["planning_s"] for p in swaps] + [f["planning_s"] for f in failed]
    return {
        "swaps": len(swaps),
        "failed_plans": sum(f.get("kind", "failed") == "failed" for f in failed),
        "retried_plans": sum(f.get("kind") == "retried" for f in failed),  # planned again to other drop-offs
        "planning_s": _percentiles(planning),
        "planning_cpu_s": _percentiles([r["planning_cpu_s"] for r in [p["joint_space"] for p in swaps] + failed
                                        if "planning_cpu_s" in r]),
        "goal_search_s": _percentiles([p["joint_space"]["goal_s"] for p in swaps]),
        "moved_goal": sum(p["joint_space"]["moved_goal"] for p in swaps),
        "attempts": dict(sorted(Counter(p["joint_space"].get("attempt", "nominal") for p in swaps).items())),
        "turns": sum(bool(p["joint_space"].get("turn_order")) for p in swaps),
        "solves_per_path": dict(sorted(Counter(p["joint_space"]["rounds"] for p in swaps).items())),
        "from_prior": sum(bool(p["joint_space"].get("from_prior")) for p in swaps),
        "taken_though_snopt_did_not_solve": sum(p["joint_space"].get("solver_success") is False for p in swaps),
        "held_object_box_m": _percentiles([max(size) for p in swaps for size in p["joint_space"].get("held_m", {}).values()]),
        "path_duration_s": _percentiles([p["duration_s"] for p in swaps]),
        "validated_min_distance_m": min((p["joint_space"]["min_distance_m"] for p in swaps), default=None),
        "executed_min_distance_m": min((e["min_distance_m"] for e in executed), default=None),
        "max_tracking_error_m": max((max(e["tracking_error_m"].values()) for e in executed), default=None),
        "executed_checked": len(executed),
        "executed_ok": sum(e["ok"] for e in executed),
        "tracked_beyond_allowance": sum(not e.get("tracked_within_allowance", True) for e in executed),
        "least_accepted_at_m": min((p["joint_space"]["accepted_at_m"] for p in swaps if "accepted_at_m" in p["joint_space"]),
                                   default=None),
        "smallest_margin_over_bound_m": min((round(e["min_distance_m"] - e["bound_m"], 4) for e in executed),
                                            default=None),
        "picks": pick_summary([c for t in trials for c in t["details"]["joint_space"].get("pick_checks", [])]),
    }


def pick_summary(checks: list[dict]) -> dict:
    """Returns the pick check's summary: picks checked, how they started ("cleared", "joint path",
    "unchecked"), how many waited and how long, the CPU time of the picks planned in joint space and
    their executed checks (``executed``, arms only): how many, how many kept their bound, the least distance."""
    waits = [c["waited_s"] for c in checks if c["waited_s"] > 0.0]
    executed = [c["executed"] for c in checks if "executed" in c]
    return {"checked": len(checks), "outcomes": dict(sorted(Counter(c["outcome"] for c in checks).items())),
            "waited": len(waits), "wait_s": _percentiles(waits),
            "joint_pick_cpu_s": _percentiles([c["joint_pick_cpu_s"] for c in checks if "joint_pick_cpu_s" in c]),
            "joint_picks_executed_checked": len(executed), "joint_picks_executed_ok": sum(e["ok"] for e in executed),
            "joint_picks_executed_min_distance_m": min((e["min_distance_m"] for e in executed), default=None)}


def seed_rows(trials: list[dict]) -> list[dict]:
    """Returns one row per trial: seed, outcome, arm contacts, least arm distance, makespan."""
    return [{"seed": t["seed"], "success": t["success"], "failure": t["failure"], "arm_contacts": t["arm_contacts"],
             "min_arm_distance_m": t["min_arm_distance_m"], "makespan_s": t["makespan_s"]}
            for t in sorted(trials, key=lambda t: t["seed"])]


def _turns(plan: dict) -> bool:
    """True if a joint move's arms took turns within it (``joint_space.plan_turns``)."""
    return bool(plan.get("joint_space", {}).get("turn_order"))


def cell_summary(trials: list[dict]) -> dict:
    """Returns one (design, task) cell's summary."""
    makespans = [t["makespan_s"] for t in trials if t["makespan_s"] is not None]
    plans = [p for t in trials for p in t["details"].get("joint_plans", [])]
    summary = {
        "seeds": sorted(t["seed"] for t in trials),
        "success": sum(t["success"] for t in trials),
        "trials": len(trials),
        "failures": sorted(t["failure"] for t in trials if t["failure"]),
        "arm_contacts": sum(t["arm_contacts"] for t in trials),
        "min_arm_distance_m": min((t["min_arm_distance_m"] for t in trials if t["min_arm_distance_m"] is not None),
                                  default=None),
        "makespan_s": _percentiles(makespans),
        "objects_delivered": sum(t["objects_delivered"] for t in trials),
        "objects_total": sum(t["objects_total"] for t in trials),
        "together_moves": sum(len(p.get("moving", [])) > 1 and not _turns(p) for p in plans),
        "turn_moves": sum(_turns(p) for p in plans),
        "one_arm_moves": sum(len(p.get("moving", [])) == 1 for p in plans),
        "wall_time_s": _percentiles([t["wall_time_s"] for t in trials]),
    }
    if all("joint_space" in t["details"] for t in trials):
        summary["joint_space"] = joint_space_summary(trials)
    summary["per_seed"] = seed_rows(trials)
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path, help="compare or benchmark --out folders")
    parser.add_argument("--json", type=Path, help="also write the JSON here")
    args = parser.parse_args()
    cells: dict[str, list[dict]] = defaultdict(list)
    measured: dict[str, set] = defaultdict(set)
    for folder in args.dirs:
        for path in sorted((folder / "trials").glob("*.json")):
            stored = json.loads(path.read_text())
            trial = stored["trial"]
            key = f"{trial['design']}__{trial['task']}"
            cells[key].append(trial)
            measured[key].add((stored["measured"]["git_commit"], stored["measured"]["measured_at"][:10]))
    report = {key: {**cell_summary(trials), "measured": sorted(f"{c} {d}" for c, d in measured[key])}
              for key, trials in sorted(cells.items())}
    emit_json(report, args.json, indent=1)


if __name__ == "__main__":
    main()

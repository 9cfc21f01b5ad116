"""One arm clears a cluttered bin: six objects touching and stacked in its half, picked one by one.

Each trial lays ``shared_bin``'s six objects in the left arm's half of the source bin
(``clutter_scene``): each one touches an object placed before it where its footprint fits beside
them, and else lies on the objects of the floor layer, so the pile is at most two deep and starts
at rest. The geofenced design runs it: the left arm clears the pile with the shared bin-picking
skill; the right arm's half is empty and it parks.
Prints JSON: per trial the picks attempted (searches that chose a grasp), the grips that closed on
nothing or slipped (as the skill's trace records them), the carries that left
the bin, deliveries, drops, arm contacts, the objects left behind and the skill's decision trace;
and the totals. Each trial's line also goes
to stderr as it finishes.

    python benchmarks/clutter_picking.py [--trials 20] [--seed 0] [--workers 1] [--wall-time-factor 8]
    python benchmarks/clutter_picking.py --summarize STDERR_FILE   # the totals of a run stopped early
"""

from __future__ import annotations

import argparse
import concurrent.futures as futures
import functools
import json
import sys

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from bimanual.evaluation.runner import WALL_TIME_FACTOR, run_trial
from bimanual.evaluation.tasks import TASKS, Spawn, inside_fixtures, object_box, region_frames
from bimanual.station.scenario import load_scenario
from bimanual.station.spawning import object_box as posed_object_box
from bimanual.station.spawning import resting_poses, scenario_with_objects

HALF_Y = (0.0, 0.265)
"""The left half of the source bin, inside its walls (m, world y): the fence to the wall."""
TOUCH_GAP = 0.01
"""Largest gap (m) between the footprints of an object and the one it is laid against."""


def _sample(poses: list, rng: np.random.Generator, x_range: tuple[float, float]) -> RigidTransform:
    """Returns a random resting pose of an object (one of its ``resting_poses``, random yaw) whose
    footprint lies in the half."""
    pose = poses[int(rng.integers(len(poses)))]
    yaw = RotationMatrix.MakeZRotation(rng.uniform(-np.pi, np.pi))
    corners = np.array([[sx, sy] for sx in (-0.5, 0.5) for sy in (-0.5, 0.5)]) * pose.size_W[:2]
    half = np.abs(yaw.matrix()[:2, :2] @ corners.T).max(axis=1)  # the yawed footprint's half extents
    low, high = np.array([x_range[0], HALF_Y[0]]) + half, np.array([x_range[1], HALF_Y[1]]) - half
    p_WC = rng.uniform(low, np.maximum(low, high))
    p_WO = np.append(p_WC, 0.0) - yaw.multiply(pose.p_OC_W) * np.array([1.0, 1.0, 0.0])
    return RigidTransform(yaw.multiply(pose.R_WO), p_WO + [0.0, 0.0, pose.height + 0.003])


def _gap(a: np.ndarray, b: np.ndarray) -> float:
    """Returns the gap (m) between two world boxes' footprints (negative: they overlap)."""
    return float(np.max(np.maximum(a[0, :2] - b[1, :2], b[0, :2] - a[1, :2])))


@functools.lru_cache(maxsize=1)
def _bins() -> tuple:
    """Returns ``shared_bin``'s scenario, its regions' poses and their fixtures (built once: a station)."""
    base = load_scenario(TASKS["shared_bin"].scenario)
    return (base, *region_frames(base))


def clutter_scene(seed: int, tries: int = 400) -> Spawn:
    """Returns a ``shared_bin`` scene whose six objects lie in the left half of the source bin as a
    pile: each object touches one placed before it (a footprint within ``TOUCH_GAP`` of it, none
    overlapping) where it fits, else it lies on the floor layer's objects, never on an object
    that itself lies on another (a pile at most two deep, at rest at the start).

    Args:
        seed: The scene's seed (which objects, their poses).
        tries: Poses sampled per object.
    """
    rng = np.random.default_rng(seed)
    task = TASKS["shared_bin"]
    base, X_WR, fixtures = _bins()
    region = base.regions["bin_source"]
    x_range = tuple(X_WR["bin_source"].translation()[0] + np.array([-0.5, 0.5]) * region.size[0])
    floor_z = X_WR["bin_source"].translation()[2] + region.center[2] - 0.5 * region.size[2]
    chosen = task.place_objects(rng, seed)
    boxes: list[np.ndarray] = []
    stacked: list[bool] = []
    poses = {}
    for name, (model, _, _) in chosen.items():
        best, resting = None, resting_poses(model)  # best: (rank, X_WO, lift), touching first, then the lowest stack
        for _ in range(tries):
            X_WO = _sample(resting, rng, x_range)
            X_WO = RigidTransform(X_WO.rotation(), X_WO.translation() + [0.0, 0.0, floor_z])
            box = object_box(model, X_WO)
            gaps = [_gap(box, other) for other in boxes]
            below = [i for i, g in enumerate(gaps) if g < 0.0]
            if not below:
                rank = 0.0 if not boxes or min(gaps) <= TOUCH_GAP else 1.0 + min(gaps)
                candidate = (rank, X_WO, 0.0)
            elif any(stacked[i] for i in below):
                continue
            else:
                lift = max(boxes[i][1, 2] for i in below) + 0.005 - box[0, 2]
                candidate = (10.0 + lift, X_WO, lift)
            if (best is None or candidate[0] < best[0]) and \
                    not inside_fixtures(posed_object_box(model, X_WO), fixtures["bin_source"]):
                best = candidate
            if best is not None and best[0] == 0.0:
                break
        if best is None:
            raise ValueError(f"clutter scene of seed {seed}: no pose of {name} fits the half of the bin")
        _, X_WO, lift = best
        X_WO = RigidTransform(X_WO.rotation(), X_WO.translation() + [0.0, 0.0, lift])
        boxes.append(object_box(model, X_WO))
        stacked.append(lift > 0.0)
        poses[name] = X_WO
    scenario = scenario_with_objects(base, {name: model for name, (model, _, _) in chosen.items()})
    return Spawn(scenario, poses, {n: s for n, (_, s, _) in chosen.items()},
                 {n: d for n, (_, _, d) in chosen.items()}, X_WR)


def clutter_trial(seed: int, wall_time_factor: float | None = WALL_TIME_FACTOR) -> dict:
    """Runs one cluttered trial; returns its counts.

    Args:
        seed: The trial's seed (objects, their pile, the grasp sampling).
        wall_time_factor: The trial's wall-time budget (``run_trial``; None: none).
    """
    spawn = clutter_scene(seed)
    result = run_trial("geofenced", "shared_bin", seed, spawn=spawn, wall_time_factor=wall_time_factor)
    details = result.details
    picks = [d for d in details.get("picking", []) if d["outcome"] == "grasp"]
    grips_failed = [d for d in details.get("picking", []) if d["outcome"] in ("grip failed", "spot given up")]
    left_behind = [n for n in spawn.destinations if n not in details["delivered"] and n not in details["exempt"]]
    return {"seed": seed, "success": result.success, "failure": result.failure, "picks_attempted": len(picks),
            "grips_failed": len(grips_failed),
            "carried": details.get("carried", 0), "delivered": result.objects_delivered,
            "drops": details.get("drops", []), "objects_left": left_behind, "exempt": details["exempt"],
            "sim_time_s": result.sim_time_s, "wall_time_s": result.wall_time_s,
            "arm_contacts": result.arm_contacts,
            "picking": details.get("picking", [])}  # the decision trace: what each search saw, tried and chose


def summarize(trials: list[dict]) -> dict:
    """Returns the benchmark's totals over per-trial records (``clutter_trial``), with the records."""
    trials = sorted(trials, key=lambda t: t["seed"])
    attempted = sum(t["picks_attempted"] for t in trials)
    delivered = sum(t["delivered"] for t in trials)
    return {
        "benchmark": "clutter_picking", "trials": len(trials), "seeds": [t["seed"] for t in trials],
        "picks_attempted": attempted, "objects_delivered": delivered,
        "pick_success_rate": round(delivered / attempted, 3) if attempted else None,
        "grips_failed": sum(t.get("grips_failed", 0) for t in trials),
        "carried": sum(t["carried"] for t in trials), "drops": sum(len(t["drops"]) for t in trials),
        "objects_left_behind": sum(len(t["objects_left"]) for t in trials),
        "trials_cleared": sum(not t["objects_left"] for t in trials),
        "per_trial": trials}


def read_trials(path: str) -> list[dict]:
    """Returns the per-trial records among the lines of an earlier run's stderr (one JSON object a line).

    Raises:
        SystemExit: the file does not exist or holds no trial record.
    """
    try:
        lines = open(path).read().splitlines()
    except OSError as error:
        raise SystemExit(f"--summarize {path}: {error.strerror}")
    trials = []
    for line in lines:
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            continue  # a warning or a progress line
        if isinstance(record, dict) and "seed" in record and "picks_attempted" in record:
            trials.append(record)
    if not trials:
        raise SystemExit(f"--summarize {path}: no trial record (a line with 'seed' and 'picks_attempted')")
    return trials


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--wall-time-factor", type=float, default=WALL_TIME_FACTOR,
                        help="stop a trial whose wall time passes this many times its simulated time limit "
                             "(a busy machine needs more than the default)")
    parser.add_argument("--summarize", metavar="FILE",
                        help="run nothing: total the trial lines an earlier run printed to stderr (a run stopped early)")
    args = parser.parse_args()
    if args.summarize:
        print(json.dumps(summarize(read_trials(args.summarize)), indent=1))
        return
    seeds = range(args.seed, args.seed + args.trials)
    trials = []
    with futures.ProcessPoolExecutor(args.workers) as pool:
        for future in futures.as_completed([pool.submit(clutter_trial, seed, args.wall_time_factor) for seed in seeds]):
            trials.append(future.result())
            print(json.dumps(trials[-1]), file=sys.stderr, flush=True)  # each trial as it finishes: none is lost
    print(json.dumps(summarize(trials), indent=1))


if __name__ == "__main__":
    main()

"""Benchmark: wall time of one antipodal grasp selection (``select_grasp``, 100 candidates).

Two clouds, each fused from its region's three cameras with normals (``region_cloud``):

* bin: one object settled at a seeded pose in ``bin_left`` (walls and floor removed; the
  bin's boxes are the obstacles);
* hand-over: the left gripper posed in the hand-over zone (inverse kinematics) holding an
  object between its pads (``bimanual.course.scenes.handover_scene``); the receiver's grasp is
  ``select_handover_grasp`` (the paper's Algorithm 1 with Eq. 1: split, candidates, checks, cost).

Each selection uses a different seed. Prints JSON: ``median_s``/``p95_s`` (bin) and
``handover_median_s``/``handover_p95_s`` (wall time), ``cpu_median_s``/``handover_cpu_median_s``
(the process's CPU time: what the selection costs when other processes share the cores), the
number of candidates and the cloud sizes.

    .venv/bin/python benchmarks/grasp_selection.py [--repeats 30] [--candidates 100] [--object 003_cracker_box]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from bimanual.evaluation.lift_trial import bin_grasp_inputs
from bimanual.skills.grasping import open_gripper, select_grasp
from bimanual.course.scenes import handover_scene
from bimanual.skills.handover_grasp import HandoverGraspParams, HandoverGraspResult, select_handover_grasp
from bimanual.station.models import OBJECTS
from bimanual.station.spawning import object_scene


def time_calls(call, repeats: int) -> dict:
    """Returns the median and 95th percentile wall time (s) of ``call(seed)`` over seeds, and the
    median CPU time of the process."""
    call(repeats)  # warm up (caches, first allocations) on a seed not timed
    times, cpu = [], []
    for seed in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        call(seed)
        times.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return {"median_s": round(statistics.median(times), 5), "p95_s": round(float(np.percentile(times, 95)), 5),
            "cpu_median_s": round(statistics.median(cpu), 5)}


def bin_case(object_name: str, repeats: int, candidates: int) -> dict:
    """Times grasp selection on the cloud of a bin holding one object."""
    cloud, walls = bin_grasp_inputs(object_scene(object_name, np.random.default_rng(0)))
    gripper = open_gripper()

    def select(seed: int) -> None:
        select_grasp(cloud, np.random.default_rng(seed), candidates, obstacles=walls, gripper=gripper)

    return {**time_calls(select, repeats), "points": cloud.size()}


# ---------------------------------------------------------------------------------------------
# Hand-over: the receiver's grasp (bimanual.skills.handover_grasp, Algorithm 1 and Eq. 1)


def handover_case(object_name: str, repeats: int, candidates: int) -> dict:
    """Times the receiver's grasp selection on the station's hand-over zone cloud.

    ``handover_scene`` poses the left arm (inverse kinematics) holding the object; each call of
    ``select_handover_grasp`` splits the cloud, samples the candidates, checks and scores them.
    """
    scene = handover_scene(object_name)
    cloud = scene.cloud()
    params = HandoverGraspParams(num_candidates=candidates)

    def select(seed: int) -> HandoverGraspResult:
        return select_handover_grasp(cloud, scene.X_WG_giver, scene.giver_opening, np.random.default_rng(seed), params)

    timing = time_calls(select, repeats)
    results = [select(seed) for seed in range(repeats)]
    return {
        "handover_median_s": timing["median_s"],
        "handover_p95_s": timing["p95_s"],
        "handover_cpu_median_s": timing["cpu_median_s"],
        "handover_points": cloud.size(),
        "handover_grasp_found": results[0].found,
        "handover_found_fraction": float(np.mean([r.found for r in results])),
        "handover_mean_feasible": float(np.mean([r.num_feasible for r in results])),
    }


# ---------------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--candidates", type=int, default=100, help="candidates per selection (both)")
    parser.add_argument("--object", default="003_cracker_box", choices=OBJECTS, help="the object in the bin")
    parser.add_argument("--handover-object", default="004_sugar_box", choices=OBJECTS)
    args = parser.parse_args(argv)
    result = {
        "benchmark": "grasp_selection",
        "candidates": args.candidates,
        "repeats": args.repeats,
        "object": args.object,
        **bin_case(args.object, args.repeats, args.candidates),
        "handover_object": args.handover_object,
        **handover_case(args.handover_object, args.repeats, args.candidates),
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()

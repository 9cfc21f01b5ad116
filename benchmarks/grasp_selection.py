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
number of candidates and the cloud sizes. ``--compare REV`` also times the two modules as they
are at git revision REV on the same inputs, each seed by both in turn, and adds their medians
under ``compare``, with how many seeds gave the same result in both (``identical_results``: the
chosen pose, its cost and every candidate's pose and cost, to the bit). ``--extent`` also times
the bin selection with the candidates on the object's extent (``grasping.ExtentParams``, as the
geofenced design picks) on the same seeds, under ``extent``, and both selections again with a
geofence's virtual wall 2 cm beside the object (``fence_beside``), where those candidates are
placed (an object with no wall near gets none), under ``fence``.

    .venv/bin/python benchmarks/grasp_selection.py [--repeats 30] [--candidates 100] [--object 003_cracker_box]
    .venv/bin/python benchmarks/grasp_selection.py --compare HEAD~5 --extent
"""

from __future__ import annotations

import argparse
import importlib
import json
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import numpy as np

import bimanual.skills.grasping as grasping
import bimanual.skills.handover_grasp as handover_grasp
from bimanual.course.scenes import handover_scene
from bimanual.evaluation.lift_trial import bin_grasp_inputs
from bimanual.planning.geofence import Plane, virtual_wall
from bimanual.station.geometry import Box
from bimanual.station.models import OBJECTS
from bimanual.station.spawning import object_scene

MODULES = ("grasping", "handover_grasp")


def time_calls(calls: dict[str, Callable[[int], object]], repeats: int) -> dict[str, dict]:
    """Returns, per call, the median and 95th percentile wall time (s) of ``call(seed)`` over
    seeds and the median CPU time of the process; the calls take turns on each seed.

    With more than one call, each call but the first also gets ``identical_results``: on how
    many seeds its result equals the first call's (``same_result``).
    """
    for call in calls.values():
        call(repeats)  # warm up (caches, first allocations) on a seed not timed
    wall: dict[str, list[float]] = {name: [] for name in calls}
    cpu: dict[str, list[float]] = {name: [] for name in calls}
    results: dict[str, list[object]] = {name: [] for name in calls}
    for seed in range(repeats):
        for name, call in calls.items():
            start, start_cpu = time.perf_counter(), time.process_time()
            results[name].append(call(seed))
            wall[name].append(time.perf_counter() - start)
            cpu[name].append(time.process_time() - start_cpu)
    timing = {name: {"median_s": round(statistics.median(wall[name]), 5),
                     "p95_s": round(float(np.percentile(wall[name], 95)), 5),
                     "cpu_median_s": round(statistics.median(cpu[name]), 5)} for name in calls}
    first, *others = calls
    for name in others:
        timing[name]["identical_results"] = sum(map(same_result, results[first], results[name]))
    return timing


def same_result(a, b) -> bool:
    """Tells whether two grasp results (``GraspResult`` or ``HandoverGraspResult``, any version)
    chose the same pose at the same cost from the same candidates, to the bit."""
    if a.found != b.found or a.reason != b.reason:
        return False
    chosen = [None if r.X_WG is None else r.X_WG.GetAsMatrix4() for r in (a, b)]
    if (chosen[0] is None) != (chosen[1] is None) or (chosen[0] is not None and not np.array_equal(*chosen)):
        return False
    return (np.array_equal(a.cost, b.cost) and np.array_equal(a.candidate_costs, b.candidate_costs)
            and np.array_equal(a.candidate_X_WG, b.candidate_X_WG))


def modules_at(revision: str) -> dict[str, ModuleType]:
    """Imports ``bimanual/skills/{grasping,handover_grasp}.py`` as of a git revision, as
    ``grasping_at_revision`` and ``handover_grasp_at_revision`` (the second importing the first)."""
    root, folder = Path(__file__).resolve().parent.parent, Path(tempfile.mkdtemp(prefix="grasp_selection_"))
    for name in MODULES:
        shown = subprocess.run(["git", "-C", str(root), "show", f"{revision}:bimanual/skills/{name}.py"],
                               capture_output=True, text=True)
        if shown.returncode != 0:
            raise SystemExit(f"--compare {revision}: git show bimanual/skills/{name}.py failed: {shown.stderr.strip()}")
        text = shown.stdout.replace("from bimanual.skills.grasping import", "from grasping_at_revision import")
        (folder / f"{name}_at_revision.py").write_text(text)
    sys.path.insert(0, str(folder))
    return {name: importlib.import_module(f"{name}_at_revision") for name in MODULES}


def fence_beside(cloud, gap: float = 0.02) -> Box:
    """Returns a geofence's virtual wall (``planning.geofence.virtual_wall``, 2 cm band) whose face
    lies ``gap`` beside the cloud's lowest y, the cloud on its side."""
    band = 0.02
    y = float(cloud.xyzs()[1].min()) - gap - 0.5 * band
    return virtual_wall(Plane(np.array([0.0, 1.0, 0.0]), y), band)


def bin_case(object_name: str, repeats: int, candidates: int, versions: dict[str, dict[str, ModuleType]],
             extent: bool = False, fence: bool = False) -> dict:
    """Times grasp selection on the cloud of a bin holding one object, with each version's module
    (and, with ``extent``, the current one with ``ExtentParams`` too, as ``extent``); with
    ``fence``, a virtual wall stands beside the object (``fence_beside``)."""
    cloud, walls = bin_grasp_inputs(object_scene(object_name, np.random.default_rng(0)))
    walls = [*walls, fence_beside(cloud)] if fence else walls

    def select(module: ModuleType, params=None) -> Callable[[int], object]:
        gripper = module.open_gripper()
        options = {} if params is None else {"params": params}
        return lambda seed: module.select_grasp(cloud, np.random.default_rng(seed), candidates, obstacles=walls,
                                                gripper=gripper, **options)

    calls = {version: select(m["grasping"]) for version, m in versions.items()}
    if extent:
        calls["extent"] = select(grasping, grasping.GraspParams(extent=grasping.ExtentParams()))
    timing = time_calls(calls, repeats)
    timing["current"]["points"] = cloud.size()
    return timing


# ---------------------------------------------------------------------------------------------
# Hand-over: the receiver's grasp (bimanual.skills.handover_grasp, Algorithm 1 and Eq. 1)


def handover_case(object_name: str, repeats: int, candidates: int, versions: dict[str, dict[str, ModuleType]]) -> dict:
    """Times the receiver's grasp selection on the station's hand-over zone cloud.

    ``handover_scene`` poses the left arm (inverse kinematics) holding the object; each call of
    ``select_handover_grasp`` splits the cloud, samples the candidates, checks and scores them.
    """
    scene = handover_scene(object_name)
    cloud = scene.cloud()

    def select(module: ModuleType) -> Callable[[int], object]:
        params = module.HandoverGraspParams(num_candidates=candidates)
        return lambda seed: module.select_handover_grasp(cloud, scene.X_WG_giver, scene.giver_opening,
                                                         np.random.default_rng(seed), params)

    calls = {version: select(m["handover_grasp"]) for version, m in versions.items()}
    timing = time_calls(calls, repeats)
    results = [calls["current"](seed) for seed in range(repeats)]
    found = {
        "handover_points": cloud.size(),
        "handover_grasp_found": results[0].found,
        "handover_found_fraction": float(np.mean([r.found for r in results])),
        "handover_mean_feasible": float(np.mean([r.num_feasible for r in results])),
    }
    named = {version: {f"handover_{k}": v for k, v in t.items()} for version, t in timing.items()}
    named["current"].update(found)
    return named


# ---------------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--candidates", type=int, default=100, help="candidates per selection (both)")
    parser.add_argument("--object", default="003_cracker_box", choices=OBJECTS, help="the object in the bin")
    parser.add_argument("--handover-object", default="004_sugar_box", choices=OBJECTS)
    parser.add_argument("--compare", metavar="REV", help="also time the modules as of this git revision")
    parser.add_argument("--extent", action="store_true", help="also time the bin selection with ExtentParams")
    args = parser.parse_args(argv)
    versions = {"current": {"grasping": grasping, "handover_grasp": handover_grasp}}
    if args.compare:
        versions[args.compare] = modules_at(args.compare)
    bins = bin_case(args.object, args.repeats, args.candidates, versions, args.extent)
    handovers = handover_case(args.handover_object, args.repeats, args.candidates, versions)
    result = {
        "benchmark": "grasp_selection",
        "candidates": args.candidates,
        "repeats": args.repeats,
        "object": args.object,
        **bins["current"],
        "handover_object": args.handover_object,
        **handovers["current"],
    }
    if args.extent:
        result["extent"] = bins["extent"]
        fenced = bin_case(args.object, args.repeats, args.candidates, versions, extent=True, fence=True)
        result["fence"] = {version: {k: v for k, v in t.items() if k != "points"} for version, t in fenced.items()}
    if args.compare:
        result["compare"] = {"revision": args.compare, **bins[args.compare], **handovers[args.compare]}
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()

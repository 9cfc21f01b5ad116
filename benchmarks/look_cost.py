"""Benchmark: the CPU time of the trials' looks, with the scenarios' cameras as of a revision and now.

Three looks, each rendered on a fresh context (nothing cached) and fused as the designs fuse it:
the hand-over receiver's zone look on the posed hand-over scene (``course.scenes.handover_scene``,
the sugar box), the giver's ``bin_left`` look and the geofenced arm's ``bin_source`` look of the
stations at their default state. The revision's variant renders the cameras of its scenario
files (``git show REV:data/scenarios/...``) and fits every normal; now's renders the present
cameras and skips the normal fit where the designs skip it (``receiver_grasp.no_normal_boxes``,
the geofenced look's far side of the fence). The two run in turn, ``--repeats`` rounds, and the
output gives each look's median CPU time (ms), its fused points in each, and how far (mm) now's
fused points lie from the revision's nearest (median, 99th percentile, largest).

    .venv/bin/python benchmarks/look_cost.py --revision REV [--repeats 7] [--json FILE]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from bimanual.evaluation.store import emit_json

ROOT = Path(__file__).resolve().parent.parent


def _old_scenario(revision: str, name: str):
    """Loads a scenario file as of a git revision."""
    from bimanual.station.scenario import load_scenario

    shown = subprocess.run(["git", "-C", str(ROOT), "show", f"{revision}:data/scenarios/{name}.yaml"],
                           capture_output=True, text=True)
    if shown.returncode != 0:
        raise SystemExit(f"--revision {revision}: git show data/scenarios/{name}.yaml failed: {shown.stderr.strip()}")
    path = Path(tempfile.mkdtemp(prefix="look_cost_")) / f"{name}.yaml"
    path.write_text(shown.stdout)
    return load_scenario(path)


def _look(station, scenario, q: np.ndarray, region_name: str, no_normals) -> tuple[float, np.ndarray]:
    """Renders a region's cameras at plant positions q on a fresh context and fuses them; returns
    (CPU s, fused points)."""
    from bimanual.skills import perception as P
    from bimanual.station.builder import region_pose, station_plant

    plant = station_plant(station)
    context = station.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, q)
    region = scenario.regions[region_name]
    X_WR = region_pose(plant, plant_context, region)
    p_WC = [P.camera_pose(plant, plant_context, scenario.camera(c)).translation() for c in region.cameras]
    walls = P.region_model_boxes(station, context, region)
    start = time.process_time()
    clouds = [station.GetOutputPort(f"{c}.depth_point_cloud").Eval(context) for c in region.cameras]
    fused = P.fuse_camera_clouds(clouds, p_WC, X_WR, region, walls=walls, no_normals=no_normals)
    return time.process_time() - start, fused.xyzs().copy()


def _looks(revision: str) -> list[dict]:
    """Returns the three looks: name, scenario name, region, plant positions and now's no_normals boxes."""
    from bimanual.course.scenes import handover_scene
    from bimanual.designs.geofenced.params import GeofenceParams
    from bimanual.designs.signaling.params import PerceptionParams
    from bimanual.designs.signaling.receiver_grasp import zone_no_normal_boxes
    from bimanual.planning.geofence import geofence_between
    from bimanual.skills.handover_grasp import HandoverGraspParams
    from bimanual.skills.motion import gripper_pose
    from bimanual.skills.perception import exact_normal_clearance
    from bimanual.station.builder import base_pose, make_station, station_plant
    from bimanual.station.geometry import half_space_box
    from bimanual.station.scenario import load_scenario

    scene = handover_scene("004_sugar_box")
    plant = station_plant(scene.station)
    plant_context = plant.GetMyContextFromRoot(scene.station_context)
    X_WG_own = gripper_pose(plant, plant_context, scene.scenario.arms[scene.receiver])
    zone_boxes = zone_no_normal_boxes(X_WG_own, 0.1, scene.X_WG_giver, PerceptionParams().own_gripper_margin,
                                      HandoverGraspParams().split_margin)
    shared = load_scenario("shared_bin")
    shared_plant = station_plant(make_station(shared))
    fence = geofence_between(*(base_pose(shared_plant, shared.arms[a]).translation() for a in ("left", "right")))
    keep = 0.5 * GeofenceParams().fence.band
    handover_default = station_plant(make_station(load_scenario("handover")))
    return [
        dict(look="hand-over zone (receiver, posed scene)", scenario="handover", region="handover_zone",
             q=plant.GetPositions(plant_context), no_normals=zone_boxes),
        dict(look="hand-over bin_left (giver, default state)", scenario="handover", region="bin_left",
             q=handover_default.GetPositions(handover_default.CreateDefaultContext()), no_normals=[]),
        dict(look="shared_bin bin_source (geofenced left arm, default state)", scenario="shared_bin",
             region="bin_source", q=shared_plant.GetPositions(shared_plant.CreateDefaultContext()),
             no_normals=[half_space_box(fence.normal, fence.offset + keep - exact_normal_clearance())]),
    ]


def run(revision: str, repeats: int) -> dict:
    from bimanual.station.builder import make_station
    from bimanual.station.scenario import load_scenario

    looks = _looks(revision)
    stations = {}
    for name in {look["scenario"] for look in looks}:
        old, now = _old_scenario(revision, name), load_scenario(name)
        stations[name] = {revision: (make_station(old), old), "now": (make_station(now), now)}
    out = []
    for look in looks:
        cpu = {revision: [], "now": []}
        points = {}
        for k in range(repeats + 1):
            for version in cpu:
                station, scenario = stations[look["scenario"]][version]
                boxes = look["no_normals"] if version == "now" else []
                seconds, points[version] = _look(station, scenario, look["q"], look["region"], boxes)
                if k > 0:  # the first round warms up
                    cpu[version].append(seconds)
        a, b = points[revision].T, points["now"].T
        offsets = cKDTree(a).query(b)[0] if len(a) and len(b) else np.zeros(0)
        medians = {v: round(1000 * statistics.median(t), 1) for v, t in cpu.items()}
        out.append({"look": look["look"], "cpu_median_ms": medians,
                    "fused_points": {v: int(p.shape[1]) for v, p in points.items()},
                    "now_from_nearest_mm": {q: round(1000 * float(np.quantile(offsets, q)), 3) if len(offsets) else None
                                            for q in (0.5, 0.99, 1.0)}})
    return {"benchmark": "look_cost", "revision": revision, "repeats": repeats,
            "load_average_1min": round(os.getloadavg()[0], 2), "looks": out}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--revision", required=True, help="the git revision whose scenario files to compare with")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--json", type=Path, help="also write the JSON here")
    args = parser.parse_args(argv)
    result = run(args.revision, args.repeats)
    emit_json(result, args.json, indent=1)
    return result


if __name__ == "__main__":
    main()

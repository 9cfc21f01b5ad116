"""Benchmark: how well the bin-picking skill's segmentation separates the objects of a cluttered pile.

Split into objects by short hops between points alone (``perception.object_members``), objects that
touch come out as one segment, and a grasp chosen on such a segment can close between two objects. This benchmark counts that on the
cluttered piles of ``benchmarks/clutter_picking.py`` (six objects touching and stacked in the left
half of the source bin), as the left arm of ``geofenced`` sees them at the start of a trial.

The truth comes from SceneGraph: each point belongs to the object whose collision geometry lies
nearest to it (within 2 cm). A segment is *merged* when two objects each hold at least 15 points and
10% of it; an object is *split* when two segments each hold at least 15 of its points; an object is
*visible* with at least 20 points in the cloud.

It scores hops alone (``object_members``) beside the skill's crease cut (``segmentation.crease_members``:
no hop from a point on a concave crease, where normals turn toward each other by more than
``--crease-angle``, and pieces under ``--min-segment-points`` joined to their neighbour). Prints JSON.

    .venv/bin/python benchmarks/segmentation.py [--seeds 0 1 2 3 4 5] [--crease-angle 20] [--min-segment-points 150]
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import logging
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from clutter_picking import clutter_scene  # noqa: E402

from bimanual.evaluation.compare import provenance  # noqa: E402
from bimanual.evaluation.runner import build_trial  # noqa: E402
from bimanual.skills.perception import object_members  # noqa: E402
from bimanual.skills.segmentation import CreaseCut, crease_members  # noqa: E402
from bimanual.station.builder import station_plant  # noqa: E402
from bimanual.evaluation.store import emit_json  # noqa: E402

MIN_SHARE_POINTS = 15
"""Points of one object a segment must hold for the object to count in it."""


def true_labels(trial, p_WP: np.ndarray, names: list[str], reach: float = 0.02) -> np.ndarray:
    """Returns each point's object index (into ``names``), -1 where no object lies within ``reach``.

    Args:
        trial: A built trial (its context holds the objects' poses).
        p_WP: Points in world, shape (N, 3).
        names: The objects' model instance names.
        reach: How far (m) a point may lie from its object's collision geometry.
    """
    plant = station_plant(trial.station)
    query = plant.get_geometry_query_input_port().Eval(plant.GetMyContextFromRoot(trial.simulator.get_context()))
    inspector = query.inspector()
    labels = np.full(len(p_WP), -1)
    for i, p in enumerate(p_WP):
        best = reach
        for hit in query.ComputeSignedDistanceToPoint(p, reach):
            model = plant.GetModelInstanceName(plant.GetBodyFromFrameId(inspector.GetFrameId(hit.id_G)).model_instance())
            if model in names and hit.distance < best:
                labels[i], best = names.index(model), hit.distance
    return labels


def score(segments: list[np.ndarray], labels: np.ndarray, num_objects: int) -> dict:
    """Returns the segment count and the merged segments and split objects among them."""
    merged = 0
    for members in segments:
        counts = np.bincount(labels[members][labels[members] >= 0], minlength=num_objects)
        merged += int(np.sum(counts >= max(MIN_SHARE_POINTS, 0.1 * len(members))) >= 2)
    split = sum(int(sum(np.sum(labels[m] == k) >= MIN_SHARE_POINTS for m in segments) >= 2) for k in range(num_objects))
    return {"segments": len(segments), "merged_segments": merged, "split_objects": split}


def scene(seed: int, cut: CreaseCut) -> dict:
    """Scores both segmentations on one pile, as the left arm sees it at the start."""
    spawn = clutter_scene(seed)
    trial = build_trial("geofenced", "shared_bin", seed, spawn=spawn)
    arm = trial.controllers.controllers["left"]
    cloud, _ = arm.source_cloud(arm.GetMyContextFromRoot(trial.simulator.get_context()))
    p_WP, n_WP = cloud.xyzs().T.astype(float), cloud.normals().T.astype(float)
    names = list(spawn.object_poses)
    labels = true_labels(trial, p_WP, names)
    start = time.process_time()
    hops = object_members(cloud)
    hops_s = time.process_time() - start
    start = time.process_time()
    creases = crease_members(p_WP, n_WP, cut)
    creases_s = time.process_time() - start
    visible = int(sum(np.sum(labels == k) >= 20 for k in range(len(names))))
    return {"seed": seed, "points": len(p_WP), "visible_objects": visible,
            "hops_only": {**score(hops, labels, len(names)), "cpu_s": round(hops_s, 4)},
            "crease_cut": {**score(creases, labels, len(names)), "cpu_s": round(creases_s, 4)}}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5])
    parser.add_argument("--crease-angle", type=float, default=CreaseCut.angle_deg, help="degrees (the crease test)")
    parser.add_argument("--min-segment-points", type=int, default=CreaseCut.min_segment_points)
    parser.add_argument("--json", type=Path, help="also write the JSON here")
    args = parser.parse_args(argv)
    logging.getLogger("drake").setLevel(logging.ERROR)
    cut = CreaseCut(angle_deg=args.crease_angle, min_segment_points=args.min_segment_points)
    scenes = [scene(seed, cut) for seed in args.seeds]
    totals = {name: {key: sum(s[name][key] for s in scenes) for key in ("segments", "merged_segments", "split_objects")}
              for name in ("hops_only", "crease_cut")}
    result = {"benchmark": "segmentation", "seeds": args.seeds, "crease_cut": dc.asdict(cut),
              "visible_objects": sum(s["visible_objects"] for s in scenes), "totals": totals, "scenes": scenes,
              "measured": provenance()}
    emit_json(result, args.json, indent=2)
    return result


if __name__ == "__main__":
    main()

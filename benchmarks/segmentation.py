"""Benchmark: how well the bin-picking skill's segmentation separates the objects of a cluttered pile.

The skill splits a bin's cloud into objects by short hops between points
(``bimanual.skills.perception.object_members``). Objects that touch come out as one segment, and a
grasp chosen on such a segment can close between two objects. This benchmark counts that on the
cluttered piles of ``benchmarks/clutter_picking.py`` (six objects touching and stacked in the left
half of the source bin), as the left arm of ``geofenced`` sees them at the start of a trial.

The truth comes from SceneGraph: each point belongs to the object whose collision geometry lies
nearest to it (within 2 cm). A segment is *merged* when two objects each hold at least 15 points and
10% of it; an object is *split* when two segments each hold at least 15 of its points; an object is
*visible* with at least 20 points in the cloud.

Beside the skill's segmentation it scores a candidate, ``crease_members``: points on a concave crease
(neighbours whose normals turn toward each other by more than ``--crease-angle``) link no points,
and each joins the segment of its nearest linked neighbour afterwards. Prints JSON.

    .venv/bin/python benchmarks/segmentation.py [--seeds 0 1 2 3 4 5] [--crease-angle 20]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent))
from clutter_picking import clutter_scene  # noqa: E402

from bimanual.evaluation.compare import provenance  # noqa: E402
from bimanual.evaluation.runner import build_trial  # noqa: E402
from bimanual.skills.perception import object_members  # noqa: E402
from bimanual.station.builder import station_plant  # noqa: E402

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


def crease_members(p_WP: np.ndarray, n_WP: np.ndarray, spacing: float = 0.012, min_points: int = 20,
                   angle_deg: float = 20.0, concavity: float = 0.1) -> list[np.ndarray]:
    """The candidate segmentation: short hops, but no hop from a point on a concave crease.

    Args:
        p_WP: Points, shape (N, 3).
        n_WP: Their unit outward normals, shape (N, 3).
        spacing: Largest hop (m), as in ``object_members``.
        min_points: Smaller segments are dropped.
        angle_deg: A hop is on a crease when its normals differ by more than this...
        concavity: ...and turn toward each other: (n_i - n_j) . (p_i - p_j) / |p_i - p_j| < -concavity.

    Returns:
        Each segment's point indices, largest first.
    """
    if len(p_WP) == 0:
        return []
    pairs = cKDTree(p_WP).query_pairs(spacing, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    d = p_WP[i] - p_WP[j]
    turn = np.einsum("ij,ij->i", n_WP[i] - n_WP[j], d) / np.linalg.norm(d, axis=1)
    on_crease = (turn < -concavity) & (np.einsum("ij,ij->i", n_WP[i], n_WP[j]) < np.cos(np.radians(angle_deg)))
    crease = np.zeros(len(p_WP), dtype=bool)
    crease[i[on_crease]] = crease[j[on_crease]] = True
    link = ~crease[i] & ~crease[j]
    graph = coo_matrix((np.ones(link.sum()), (i[link], j[link])), shape=(len(p_WP), len(p_WP)))
    count, labels = connected_components(graph, directed=False)
    core = np.flatnonzero(~crease)
    if len(core) and crease.any():
        labels[crease] = labels[core[cKDTree(p_WP[core]).query(p_WP[crease])[1]]]
    sizes = np.bincount(labels, minlength=count)
    return [np.flatnonzero(labels == label) for label in np.argsort(-sizes, kind="stable") if sizes[label] >= min_points]


def score(segments: list[np.ndarray], labels: np.ndarray, num_objects: int) -> dict:
    """Returns the segment count and the merged segments and split objects among them."""
    merged = 0
    for members in segments:
        counts = np.bincount(labels[members][labels[members] >= 0], minlength=num_objects)
        merged += int(np.sum(counts >= max(MIN_SHARE_POINTS, 0.1 * len(members))) >= 2)
    split = sum(int(sum(np.sum(labels[m] == k) >= MIN_SHARE_POINTS for m in segments) >= 2) for k in range(num_objects))
    return {"segments": len(segments), "merged_segments": merged, "split_objects": split}


def scene(seed: int, angle_deg: float) -> dict:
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
    creases = crease_members(p_WP, n_WP, angle_deg=angle_deg)
    creases_s = time.process_time() - start
    visible = int(sum(np.sum(labels == k) >= 20 for k in range(len(names))))
    return {"seed": seed, "points": len(p_WP), "visible_objects": visible,
            "skill": {**score(hops, labels, len(names)), "cpu_s": round(hops_s, 4)},
            "crease_cut": {**score(creases, labels, len(names)), "cpu_s": round(creases_s, 4)}}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5])
    parser.add_argument("--crease-angle", type=float, default=20.0, help="degrees (the candidate's crease test)")
    parser.add_argument("--json", type=Path, help="also write the JSON here")
    args = parser.parse_args(argv)
    logging.getLogger("drake").setLevel(logging.ERROR)
    scenes = [scene(seed, args.crease_angle) for seed in args.seeds]
    totals = {name: {key: sum(s[name][key] for s in scenes) for key in ("segments", "merged_segments", "split_objects")}
              for name in ("skill", "crease_cut")}
    result = {"benchmark": "segmentation", "seeds": args.seeds, "crease_angle_deg": args.crease_angle,
              "visible_objects": sum(s["visible_objects"] for s in scenes), "totals": totals, "scenes": scenes,
              "measured": provenance()}
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    return result


if __name__ == "__main__":
    main()

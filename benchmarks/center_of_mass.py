"""Benchmark: how near three estimates from an object's seen points lie to its true centre of mass.

The grasp cost's lever term (``grasping.lever``) needs each object's centre of mass from its
segmented points. The bin's cameras see the objects from above and the sides, so the points
crowd on the top faces and on the faces turned to a camera. Three estimates are scored,
horizontally (the lever about a horizontal closing axis is horizontal; a vertical offset
tips nothing):

- ``centroid``: the points' mean;
- ``box``: the centre of their axis-aligned bounding box;
- ``extent``: the centre of their extent along their principal axes in the floor plane (an
  oriented bounding box, ``grasping.extent_center``).

Scenes: the clutter piles (``clutter_picking.clutter_scene``, as the left arm of ``geofenced``
sees its half at the start) and ``shared_bin``'s own spawns (objects apart, the left arm's half).
Each object's points are those nearest its collision geometry (SceneGraph, within 2 cm), taken
when it shows at least 40; the truth is the plant's centre of mass of its body. Prints JSON.

    .venv/bin/python benchmarks/center_of_mass.py [--seeds 0 1 2 3 4 5] [--json FILE]
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from clutter_picking import clutter_scene  # noqa: E402
from segmentation import true_labels  # noqa: E402

from bimanual.evaluation.compare import provenance  # noqa: E402
from bimanual.evaluation.runner import build_trial  # noqa: E402
from bimanual.evaluation.tasks import TASKS  # noqa: E402
from bimanual.skills.grasping import extent_center  # noqa: E402
from bimanual.station.builder import station_plant  # noqa: E402
from bimanual.evaluation.store import emit_json  # noqa: E402

ESTIMATES = ("centroid", "box", "extent")
MIN_POINTS = 40
"""Fewest points of an object for it to be scored."""


def estimates(p_WP: np.ndarray) -> dict[str, np.ndarray]:
    """Returns the three horizontal estimates of the centre of mass of one object's points, (x, y) each."""
    xy = p_WP[:, :2]
    return {"centroid": xy.mean(axis=0), "box": 0.5 * (xy.min(axis=0) + xy.max(axis=0)),
            "extent": extent_center(p_WP)[:2]}


def scene(seed: int, clutter: bool) -> list[dict]:
    """Scores the estimates on every object the left arm of ``geofenced`` sees at the start of one scene."""
    spawn = clutter_scene(seed) if clutter else TASKS["shared_bin"].spawn(seed)
    trial = build_trial("geofenced", "shared_bin", seed, spawn=spawn)
    arm = trial.controllers.controllers["left"]
    cloud, _ = arm.source_cloud(arm.GetMyContextFromRoot(trial.simulator.get_context()))
    p_WP = cloud.xyzs().T.astype(float)
    plant = station_plant(trial.station)
    plant_context = plant.GetMyContextFromRoot(trial.simulator.get_context())
    names = list(spawn.object_poses)
    labels = true_labels(trial, p_WP, names)
    rows = []
    for k, name in enumerate(names):
        points = p_WP[labels == k]
        if len(points) < MIN_POINTS:
            continue
        truth = plant.CalcCenterOfMassPositionInWorld(plant_context, [plant.GetModelInstanceByName(name)])
        errors = {e: float(np.linalg.norm(v - truth[:2])) for e, v in estimates(points).items()}
        rows.append({"seed": seed, "scene": "clutter" if clutter else "spawn", "object": name,
                     "points": int(len(points)), **{f"{e}_m": round(v, 4) for e, v in errors.items()}})
    return rows


def summary(rows: list[dict]) -> dict:
    """Returns per estimate the median, p90 and largest horizontal error (m), and how often it is the nearest."""
    out = {}
    errors = np.array([[r[f"{e}_m"] for e in ESTIMATES] for r in rows])
    nearest = np.argmin(errors, axis=1)
    for i, e in enumerate(ESTIMATES):
        out[e] = {"median_m": round(float(np.median(errors[:, i])), 4), "p90_m": round(float(np.percentile(errors[:, i], 90)), 4),
                  "max_m": round(float(errors[:, i].max()), 4), "nearest": int(np.sum(nearest == i))}
    return out


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5])
    parser.add_argument("--json", type=Path, help="also write the JSON here")
    args = parser.parse_args(argv)
    logging.getLogger("drake").setLevel(logging.ERROR)
    rows = [row for seed in args.seeds for clutter in (True, False) for row in scene(seed, clutter)]
    result = {"benchmark": "center_of_mass", "seeds": args.seeds, "objects": len(rows),
              "clutter": summary([r for r in rows if r["scene"] == "clutter"]),
              "spawn": summary([r for r in rows if r["scene"] == "spawn"]), "all": summary(rows),
              "rows": rows, "measured": provenance()}
    emit_json(result, args.json, indent=2)
    return result


if __name__ == "__main__":
    main()

"""Trace an object in a gripper through a trial: its pose in the pads' frame, the gripper's motion.

Runs one trial in steps of ``--step`` seconds up to ``--until`` and, at each step where an
object's centre of mass lies within ``--reach`` of a gripper's pads' centre, records that
object's centre in the pads' frame C (the gripper frame G moved to the pads' centre:
x along the closing axis, y along the approach, z along the pads' faces), its turn since the
first step it was held (the angle of R_CO relative to then), the finger opening, and the
gripper's linear speed. A drop shows as the centre leaving the pads, a slip as the turn or the
centre drifting while the gripper moves. Prints one JSON line per step held.

    .venv/bin/python benchmarks/hold_trace.py --design single --task shared_bin --seed 0 \\
        --until 60 [--object sugar] [--step 0.02]
"""

from __future__ import annotations

import argparse
import json
import logging

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.tree import ModelInstanceIndex

from bimanual.evaluation.runner import build_trial
from bimanual.skills.grasping import wsg_gripper_model
from bimanual.station.builder import WSG_BODY, station_plant


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", default="single")
    parser.add_argument("--task", default="shared_bin")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--until", type=float, required=True, help="simulated time (s) to trace to")
    parser.add_argument("--since", type=float, default=0.0, help="record from this simulated time (s)")
    parser.add_argument("--step", type=float, default=0.02, help="s between records")
    parser.add_argument("--reach", type=float, default=0.12, help="m: the objects this near the pads are recorded")
    parser.add_argument("--object", default="", help="trace only objects whose name holds this")
    args = parser.parse_args(argv)
    logging.getLogger("drake").setLevel(logging.ERROR)
    trial = build_trial(args.design, args.task, args.seed)
    plant = station_plant(trial.station)
    root = trial.simulator.get_context()
    context = plant.GetMyContextFromRoot(root)
    objects = [n for n in trial.spawn.object_poses if args.object in n]
    bodies = {n: plant.get_body(plant.GetBodyIndices(plant.GetModelInstanceByName(n))[0]) for n in objects}
    grippers = {name: plant.GetBodyByName(WSG_BODY, plant.GetModelInstanceByName(name)) for name in _wsg_names(plant)}
    X_GC = RigidTransform(wsg_gripper_model(0.0).pad_center_G)
    first: dict[tuple[str, str], np.ndarray] = {}
    t = 0.0
    while t < args.until:
        t = min(t + args.step, args.until)
        trial.simulator.AdvanceTo(t)
        if t < args.since:
            continue
        for wsg, gripper in grippers.items():
            X_WC = gripper.EvalPoseInWorld(context) @ X_GC
            v = gripper.EvalSpatialVelocityInWorld(context)
            fingers = plant.GetPositions(context, gripper.model_instance())
            for name, body in bodies.items():
                X_WO = body.EvalPoseInWorld(context)
                p_WOcm = X_WO.multiply(body.CalcCenterOfMassInBodyFrame(context))
                p_CO = X_WC.inverse().multiply(p_WOcm)
                if np.linalg.norm(p_CO) > args.reach:
                    first.pop((wsg, name), None)
                    continue
                R_CO = (X_WC.inverse() @ X_WO).rotation().matrix()
                R0 = first.setdefault((wsg, name), R_CO)
                turn = float(np.arccos(np.clip(0.5 * (np.trace(R0.T @ R_CO) - 1.0), -1.0, 1.0)))
                print(json.dumps({"t": round(t, 3), "gripper": wsg, "object": name,
                                  "p_CO_cm": np.round(100 * p_CO, 2).tolist(), "turn_rad": round(turn, 3),
                                  "opening_m": round(float(fingers[1] - fingers[0]), 4),
                                  "speed_m_s": round(float(np.linalg.norm(v.translational())), 3),
                                  "z_m": round(float(X_WC.translation()[2]), 3)}), flush=True)


def _wsg_names(plant) -> list[str]:
    """Returns the names of the plant's gripper model instances (those with a WSG ``body``)."""
    instances = (ModelInstanceIndex(i) for i in range(plant.num_model_instances()))
    return [plant.GetModelInstanceName(i) for i in instances
            if "wsg" in plant.GetModelInstanceName(i).lower() and plant.HasBodyNamed(WSG_BODY, i)]


if __name__ == "__main__":
    main()

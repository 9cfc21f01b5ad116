"""How far the arms' parts the fence is kept with stray toward the fence: the geofence's tolerance.

Runs seeded ``geofenced`` / ``shared_bin`` trials and, every ``--every`` simulator steps, compares
each arm's measured gripper pose with its command (``<arm>.pose_controller``): every corner of the
arm's ``FenceGripper`` (the gripper, the flange and link 6's sweep about joint 7, the boxes the fence
check keeps ``tracking_error`` behind the plane) lies where the command puts it, moved by the
position error and turned by the orientation error. The displacement that counts is the largest
toward the fence, along its normal. Prints JSON: its median, 95th and 99th percentile and the
largest (m), while the commanded pads are low (picking, below ``LOW_Z``) and within ``NEAR_M`` of
the fence, while low anywhere, and over the whole trial. ``FenceParams.tracking_error`` is set from
the first.

    python benchmarks/fence_tracking.py [--seeds 0 203] [--every 10] [--json FILE]
"""

from __future__ import annotations

import argparse

import numpy as np

from bimanual.evaluation.runner import build_trial, quiet_drake_warnings
from bimanual.evaluation.store import emit_json

LOW_Z = 0.35  # m: commanded pads below this are picking in (or just above) the source bin
NEAR_M = 0.12  # m: commanded pads this close to the fence are picking beside it


def box_corners(boxes_G: np.ndarray) -> np.ndarray:
    """Returns the corners of boxes [lower, upper] in G, shape (8 * B, 3)."""
    return np.array([[box[i, 0], box[j, 1], box[k, 2]] for box in boxes_G for i in (0, 1) for j in (0, 1)
                     for k in (0, 1)])


def sample(seed: int, every: int) -> list[tuple[float, float, float]]:
    """Runs one trial; returns per sample and arm (the commanded pads' height, their distance from
    the fence, the fence model's largest displacement toward the fence), in m."""
    trial = build_trial("geofenced", "shared_bin", seed)
    arms = {}
    for name, controller in trial.controllers.controllers.items():
        pose_controller = trial.diagram.GetSubsystemByName(f"{name}.pose_controller")
        arms[name] = (pose_controller, controller.workspace.fence, box_corners(controller.fence_model.boxes_G),
                      controller.fence_model.pad_center_G)
    stop_rule, calls, rows = trial.stop_rule, [0], []

    def monitor(root):
        calls[0] += 1
        if calls[0] % every == 0 and root.get_time() > 1.0:
            for pose_controller, fence, corners_G, pad_G in arms.values():
                context = pose_controller.GetMyContextFromRoot(root)
                X_measured = pose_controller.GetOutputPort("X_WG_measured").Eval(context)
                X_desired = pose_controller.GetInputPort("X_WG_desired").Eval(context)
                shift = X_measured.multiply(corners_G.T).T - X_desired.multiply(corners_G.T).T
                p_pads = X_desired.multiply(pad_G)
                rows.append((float(p_pads[2]), float(fence.signed_distance(p_pads)),
                             float(np.max(-(shift @ fence.normal)))))  # the normal points into the arm's half
        return stop_rule(root)

    trial.simulator.set_monitor(monitor)
    with quiet_drake_warnings():
        trial.simulator.AdvanceTo(trial.task.time_limit_s)
    return rows


def percentiles(values: np.ndarray) -> dict:
    """Returns the median, p95, p99 and max of ``values`` (m, rounded to 0.1 mm)."""
    if not len(values):
        return {"samples": 0}
    return {"samples": int(len(values)), "median_m": round(float(np.median(values)), 4),
            "p95_m": round(float(np.percentile(values, 95)), 4), "p99_m": round(float(np.percentile(values, 99)), 4),
            "max_m": round(float(np.max(values)), 4)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 203])
    parser.add_argument("--every", type=int, default=10, help="sample every this many simulator steps")
    parser.add_argument("--json", help="also write the result to this file")
    args = parser.parse_args()
    rows = np.array([row for seed in args.seeds for row in sample(seed, args.every)]).reshape(-1, 3)
    low = rows[:, 0] < LOW_Z
    near = low & (rows[:, 1] < NEAR_M)
    result = {"benchmark": "fence_tracking", "design": "geofenced", "task": "shared_bin", "seeds": args.seeds,
              "every_steps": args.every, "toward_fence": {
                  "low_near_fence": percentiles(rows[near, 2]), "low": percentiles(rows[low, 2]),
                  "all": percentiles(rows[:, 2])}}
    emit_json(result, args.json, indent=1)


if __name__ == "__main__":
    main()

"""How closely the arms' pose controllers track their commands: the geofence's tolerance.

Runs seeded ``geofenced`` / ``shared_bin`` trials and samples each arm's ``<arm>.pose_controller``
``tracking_error`` output (the position error between the commanded and the measured gripper pose)
every ``--every`` simulator steps. Prints JSON: the median, 95th and 99th percentile and the largest
error (m), over the whole trial and while the gripper is inside the source bin's height (where the
arms work beside the fence). ``GeofenceParams.fence.tracking_error`` is set from this.

    python benchmarks/tracking_error.py [--trials 3] [--seed 0] [--every 25]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from bimanual.evaluation.runner import build_trial, quiet_drake_warnings

LOW_Z = 0.35  # m: a gripper frame below this is picking in (or just above) the source bin


def sample_errors(seed: int, every: int) -> tuple[list[float], list[float]]:
    """Runs one trial; returns (all sampled position errors, those with the gripper low)."""
    trial = build_trial("geofenced", "shared_bin", seed)
    controllers = [trial.diagram.GetSubsystemByName(f"{arm}.pose_controller") for arm in ("left", "right")]
    stop_rule, calls, errors, low = trial.stop_rule, [0], [], []

    def monitor(root):
        calls[0] += 1
        if calls[0] % every == 0 and root.get_time() > 1.0:
            for controller in controllers:
                context = controller.GetMyContextFromRoot(root)
                error = float(controller.GetOutputPort("tracking_error").Eval(context)[0])
                errors.append(error)
                if controller.GetOutputPort("X_WG_measured").Eval(context).translation()[2] < LOW_Z:
                    low.append(error)
        return stop_rule(root)

    trial.simulator.set_monitor(monitor)
    with quiet_drake_warnings():
        trial.simulator.AdvanceTo(trial.task.time_limit_s)
    return errors, low


def percentiles(values: list[float]) -> dict:
    """Returns the median, p95, p99 and max of ``values`` (m, rounded)."""
    if not values:
        return {"samples": 0}
    v = np.asarray(values)
    return {"samples": len(v), "median_m": round(float(np.median(v)), 4), "p95_m": round(float(np.percentile(v, 95)), 4),
            "p99_m": round(float(np.percentile(v, 99)), 4), "max_m": round(float(v.max()), 4)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--every", type=int, default=25, help="sample every this many simulator steps")
    args = parser.parse_args()
    everything, low = [], []
    for seed in range(args.seed, args.seed + args.trials):
        errors, low_errors = sample_errors(seed, args.every)
        everything += errors
        low += low_errors
    print(json.dumps({"benchmark": "tracking_error", "design": "geofenced", "task": "shared_bin",
                      "seeds": list(range(args.seed, args.seed + args.trials)),
                      "all": percentiles(everything), "gripper_low": percentiles(low)}, indent=1))


if __name__ == "__main__":
    main()

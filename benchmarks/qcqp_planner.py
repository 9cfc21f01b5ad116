"""Benchmark: one QCQP step and a depth-5 Algorithm-2 plan, exact solver versus MathematicalProgram.

Prints JSON: median wall times (ms) of one step (the crossing scenario's bin swap, the hardest
case: the distance constraint is active and the optimum is degenerate; and random steps) and
of a depth-5 plan of that swap, for ``solve_step_exact`` and ``solve_step_program`` side by
side; the program's solver; and how often the two agree on seeded random steps.

    .venv/bin/python benchmarks/qcqp_planner.py [--repeats 20] [--instances 300] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from collections.abc import Callable

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from bimanual.planning.qcqp import Geofence, compare_solvers, default_solver, random_step, solve_step_exact, solve_step_program
from bimanual.planning.recursive_planner import plan_recursive

D = 0.2  # m, minimum end-effector distance
P_BIN_LEFT = np.array([0.55, 0.28, 0.68])  # crossing: bin centres at the default gripper height
P_BIN_RIGHT = np.array([0.55, -0.28, 0.68])
WALL = Geofence.through(0.5 * (P_BIN_LEFT + P_BIN_RIGHT), [1.0, 0.0, 0.0])  # splits both bins


def median_ms(run: Callable[[], object], repeats: int) -> float:
    """Returns the median wall time (ms) of ``repeats`` calls of run (after one warm-up)."""
    run()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return round(1e3 * statistics.median(times), 4)


def swap_plan(step: Callable, depth: int = 5):
    """The crossing bin swap planned with Algorithm 2."""
    R_WG = RollPitchYaw(np.pi / 2, 0, np.pi / 2)
    X_left, X_right = RigidTransform(R_WG, P_BIN_LEFT), RigidTransform(R_WG, P_BIN_RIGHT)
    return plan_recursive(X_left, X_right, X_right, X_left, depth, 0.0, 4.0, D, WALL, step)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--instances", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    instances = [random_step(rng) for _ in range(args.instances)]
    swap = (P_BIN_LEFT, P_BIN_RIGHT, P_BIN_RIGHT, P_BIN_LEFT, D, WALL)
    solvers = {"exact": solve_step_exact, "program": solve_step_program}
    result = {"benchmark": "qcqp_planner", "program_solver": default_solver().solver_id().name()}
    for name, step in solvers.items():
        result[f"swap_step_{name}_ms"] = median_ms(lambda: step(*swap), args.repeats)
    for name, step in solvers.items():
        chunk = instances[: min(len(instances), 100)]
        result[f"random_step_{name}_ms"] = round(
            median_ms(lambda: [step(*i) for i in chunk], max(args.repeats // 10, 1)) / len(chunk), 4
        )
    for name, step in solvers.items():
        result[f"plan_depth5_{name}_ms"] = median_ms(lambda: swap_plan(step), args.repeats)
    agreement = compare_solvers(instances)
    result.update({
        "plan_depth5_key_frames": len(swap_plan(solve_step_exact).times),
        "agreement_instances": agreement.instances,
        "agreement_converged": agreement.converged,
        "agreement_agreeing": agreement.agreeing,
        "agreement_rate": round(agreement.rate, 4),
        "agreement_tolerance_m": 1e-6,
        "exact_worse_than_program": agreement.exact_worse,
        "repeats": args.repeats,
        "machine": f"{platform.machine()}, {platform.python_version()}",
    })
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()

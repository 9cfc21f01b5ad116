"""Benchmark: one QCQP step and a depth-5 Algorithm-2 plan, exact solver versus MathematicalProgram.

Prints JSON: median wall times (ms) of one step (the crossing scenario's bin swap, the hardest
case: the distance constraint is active and the optimum is degenerate; and random steps) and
of a depth-5 plan of that swap, for ``solve_step_exact`` and ``solve_step_program`` side by
side; the program's solver; how the plan's steps were answered (by their midpoints, by the
distance sphere's closed-form optimum, or by the face enumeration); and how often the two solvers
agree on seeded random steps. Beside the wall times, ``plan_depth5_exact_cpu_ms`` is the plan's
median CPU time (on a shared machine it depends less on what else runs). ``--compare REV`` also
times the exact step and plan of ``bimanual/planning/{qcqp,recursive_planner}.py`` as they are at
git revision REV, the two versions in turn on every repeat, checks that both plan the same key
frames (within 1e-12) and adds their medians under ``compare``.

    .venv/bin/python benchmarks/qcqp_planner.py [--repeats 20] [--instances 300] [--seed 0]
        [--compare REV] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import importlib
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from bimanual.planning.qcqp import Geofence, compare_solvers, default_solver, random_step, solve_step_exact, solve_step_program
from bimanual.planning.recursive_planner import plan_recursive

D = 0.2  # m, minimum end-effector distance
SAME_TOL = 1e-12  # key frames of two versions this close (pose matrices, max entry): the same plan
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


def swap_plan(step: Callable, depth: int = 5, planner: Callable = plan_recursive):
    """The crossing bin swap planned with Algorithm 2 (``planner``: ``plan_recursive`` of a version)."""
    R_WG = RollPitchYaw(np.pi / 2, 0, np.pi / 2)
    X_left, X_right = RigidTransform(R_WG, P_BIN_LEFT), RigidTransform(R_WG, P_BIN_RIGHT)
    return planner(X_left, X_right, X_right, X_left, depth, 0.0, 4.0, D, WALL, step)


def modules_at(revision: str) -> tuple[ModuleType, ModuleType]:
    """Imports ``bimanual/planning/{qcqp,recursive_planner}.py`` as of a git revision (the second
    importing the first), as ``qcqp_at_revision`` and ``recursive_planner_at_revision``."""
    root, folder = Path(__file__).resolve().parent.parent, Path(tempfile.mkdtemp(prefix="qcqp_planner_"))
    for name in ("qcqp", "recursive_planner"):
        shown = subprocess.run(["git", "-C", str(root), "show", f"{revision}:bimanual/planning/{name}.py"],
                               capture_output=True, text=True)
        if shown.returncode != 0:
            raise SystemExit(f"--compare {revision}: git show bimanual/planning/{name}.py failed: {shown.stderr.strip()}")
        text = shown.stdout.replace("from bimanual.planning.qcqp import", "from qcqp_at_revision import")
        (folder / f"{name}_at_revision.py").write_text(text)
    sys.path.insert(0, str(folder))
    return tuple(importlib.import_module(f"{name}_at_revision") for name in ("qcqp", "recursive_planner"))


def timed_in_turn(calls: dict[str, Callable[[], object]], repeats: int) -> dict[str, dict[str, float]]:
    """Returns each call's median wall and CPU time (ms) over ``repeats`` rounds, the calls in
    turn in every round (after one warm-up each)."""
    for call in calls.values():
        call()
    wall: dict[str, list[float]] = {name: [] for name in calls}
    cpu: dict[str, list[float]] = {name: [] for name in calls}
    for _ in range(repeats):
        for name, call in calls.items():
            start, start_cpu = time.perf_counter(), time.process_time()
            call()
            wall[name].append(time.perf_counter() - start)
            cpu[name].append(time.process_time() - start_cpu)
    return {name: {"wall_ms": round(1e3 * statistics.median(wall[name]), 4),
                   "cpu_ms": round(1e3 * statistics.median(cpu[name]), 4)} for name in calls}


def compare(revision: str, repeats: int) -> dict:
    """Times the exact swap step and depth-5 plan of this version and of ``revision``, in turn."""
    qcqp_then, planner_then = modules_at(revision)
    swap = (P_BIN_LEFT, P_BIN_RIGHT, P_BIN_RIGHT, P_BIN_LEFT, D, WALL)
    times = timed_in_turn({
        "now_plan": lambda: swap_plan(solve_step_exact),
        "then_plan": lambda: swap_plan(qcqp_then.solve_step_exact, planner=planner_then.plan_recursive),
        "now_step": lambda: solve_step_exact(*swap),
        "then_step": lambda: qcqp_then.solve_step_exact(*swap),
    }, repeats)
    now, then = swap_plan(solve_step_exact), swap_plan(qcqp_then.solve_step_exact, planner=planner_then.plan_recursive)
    difference = max(float(np.abs(a.GetAsMatrix4() - b.GetAsMatrix4()).max())
                     for a, b in zip(now.poses1 + now.poses2, then.poses1 + then.poses2))
    return {"revision": revision, "same_key_frames": difference <= SAME_TOL, "key_frames_max_difference": difference,
            "repeats": repeats, **{
        f"{version}_{what}_{kind}": value
        for key, row in times.items() for version, what in [key.split("_")] for kind, value in row.items()}}


def answered_by() -> dict[str, int]:
    """Counts how the depth-5 swap plan's steps are answered: by their midpoints, by the distance
    sphere's closed-form optimum (``qcqp._sphere_optimum``) or by the face enumeration."""
    from bimanual.planning import qcqp

    closed_form, enumerated, counts = qcqp._sphere_optimum, qcqp._enumerated_points, {"closed_form": 0, "enumerated": 0}

    def counted_closed_form(*args):
        found = closed_form(*args)
        counts["closed_form"] += found is not None
        return found

    def counted_enumerated(*args):
        counts["enumerated"] += 1
        return enumerated(*args)

    qcqp._sphere_optimum, qcqp._enumerated_points = counted_closed_form, counted_enumerated
    try:
        steps = len(swap_plan(solve_step_exact).times) - 2  # 1 + 2 + ... + 16
    finally:
        qcqp._sphere_optimum, qcqp._enumerated_points = closed_form, enumerated
    return {"midpoints": steps - counts["closed_form"] - counts["enumerated"], **counts}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--instances", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--compare", metavar="REV", help="also time the exact solver as of this git revision")
    parser.add_argument("--json", type=Path, help="also write the JSON here")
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
    result["plan_depth5_exact_cpu_ms"] = timed_in_turn({"plan": lambda: swap_plan(solve_step_exact)},
                                                       args.repeats)["plan"]["cpu_ms"]
    agreement = compare_solvers(instances)
    result.update({
        "plan_depth5_key_frames": len(swap_plan(solve_step_exact).times),
        "plan_depth5_steps_answered_by": answered_by(),
        "agreement_instances": agreement.instances,
        "agreement_converged": agreement.converged,
        "agreement_agreeing": agreement.agreeing,
        "agreement_rate": round(agreement.rate, 4),
        "agreement_tolerance_m": 1e-6,
        "exact_worse_than_program": agreement.exact_worse,
        "repeats": args.repeats,
        "machine": f"{platform.machine()}, {platform.python_version()}",
    })
    if args.compare:
        result["compare"] = compare(args.compare, args.repeats)
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()

"""Recorded QCQP steps and Algorithm-2 plans: inputs and outputs of ``solve_step_exact`` and
``plan_recursive``.

``tests/data/qcqp_fixtures.npz`` holds seeded steps of three kinds (``random_step``'s; swaps,
where both arms trade places and the optimum is degenerate; and near-swaps, the steps of deeper
plan levels) with their results (points, cost, feasibility, reason), and seeded plans (the
crossing swap and random start and end poses, with and without a geofence) with their key-frame
positions and rotations, so that a faster solver can be checked to return what the recorded one
returned (``tests/test_qcqp_fixtures.py``).

Record again only when a change of the results is intended:

    .venv/bin/python tests/qcqp_fixtures.py [--out tests/data/qcqp_fixtures.npz]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from bimanual.planning.qcqp import Geofence, random_step, solve_step_exact
from bimanual.planning.recursive_planner import PlanningError, plan_recursive

FIXTURE = Path(__file__).resolve().parent / "data" / "qcqp_fixtures.npz"
TOLERANCE = 1e-9
NO_FENCE = np.full(5, np.nan)  # a step's fence as [n (3), offset, margin]; NaN: none


def swap_step(rng: np.random.Generator) -> tuple:
    """Returns a step where the arms trade places (midpoints equal: a circle of optima), perturbed
    in a third of the cases, with a wall between the start points in half of them."""
    s1, s2 = rng.uniform(-0.5, 0.5, (2, 3))
    e1, e2 = s2.copy(), s1.copy()
    if rng.random() < 1 / 3:
        e1 += rng.normal(scale=0.01, size=3)
        e2 += rng.normal(scale=0.01, size=3)
    fence = None
    if rng.random() < 0.5:
        fence = Geofence.through(0.5 * (s1 + s2), s1 - s2, rng.choice([0.0, 0.02]))
    return s1, e1, s2, e2, rng.uniform(0.05, 0.6), fence


def plan_case(rng: np.random.Generator) -> tuple:
    """Returns a plan's inputs (X_start1, X_start2, X_end1, X_end2, depth, d, geofence): both arms
    swap nearby places or move at random, turning on the way, with a wall in half of them."""
    s1, s2 = rng.uniform(-0.4, 0.4, (2, 3))
    if rng.random() < 0.5:
        e1, e2 = s2 + rng.normal(scale=0.02, size=3), s1 + rng.normal(scale=0.02, size=3)
    else:
        e1, e2 = rng.uniform(-0.4, 0.4, (2, 3))
    R = [RollPitchYaw(*rng.uniform(-np.pi, np.pi, 3)) for _ in range(4)]
    fence = Geofence.through(0.5 * (s1 + s2), s1 - s2) if rng.random() < 0.5 else None
    poses = [RigidTransform(r, p) for r, p in zip(R, (s1, s2, e1, e2))]
    return (*poses, int(rng.integers(1, 6)), float(rng.uniform(0.05, 0.3)), fence)


def crossing_swap() -> tuple:
    """Returns the crossing scenario's bin swap at depth 5 (``benchmarks/qcqp_planner.py``)."""
    left, right = np.array([0.55, 0.28, 0.68]), np.array([0.55, -0.28, 0.68])
    R_WG = RollPitchYaw(np.pi / 2, 0, np.pi / 2)
    X_left, X_right = RigidTransform(R_WG, left), RigidTransform(R_WG, right)
    return X_left, X_right, X_right, X_left, 5, 0.2, Geofence.through(0.5 * (left + right), [1.0, 0.0, 0.0])


def steps(seed: int = 0, random_count: int = 1500, swap_count: int = 500) -> list[tuple]:
    """Returns the fixture's steps, seeded."""
    rng = np.random.default_rng(seed)
    return [random_step(rng) for _ in range(random_count)] + [swap_step(rng) for _ in range(swap_count)]


def plans(seed: int = 1, count: int = 60) -> list[tuple]:
    """Returns the fixture's plans, seeded; the crossing swap first."""
    rng = np.random.default_rng(seed)
    return [crossing_swap()] + [plan_case(rng) for _ in range(count)]


def fence_row(fence) -> np.ndarray:
    """Returns a fence as [n, offset, margin] (``NO_FENCE`` for None)."""
    if fence is None:
        return NO_FENCE
    return np.array([*np.asarray(fence.normal, float), fence.offset, getattr(fence, "margin", 0.0)])


def step_outputs(instances: list[tuple]) -> dict[str, np.ndarray]:
    """Solves every step; returns points (K, 2, 3), costs, feasible flags and reasons."""
    results = [solve_step_exact(*instance) for instance in instances]
    return {
        "points": np.array([[r.p1, r.p2] for r in results]),
        "costs": np.array([r.cost for r in results]),
        "feasible": np.array([r.feasible for r in results]),
        "reasons": np.array([r.reason or "" for r in results]),
    }


def plan_outputs(cases: list[tuple]) -> dict[str, np.ndarray]:
    """Plans every case; returns positions and rotations of the 33 key frames (NaN past a plan's
    own), how many there are, and the planning error's depth and segment (-1 if none)."""
    positions = np.full((len(cases), 2, 33, 3), np.nan)
    rotations = np.full((len(cases), 2, 33, 3, 3), np.nan)
    frames, errors = np.zeros(len(cases), dtype=int), np.full((len(cases), 2), -1)
    for k, (X1, X2, Y1, Y2, depth, d, fence) in enumerate(cases):
        try:
            plan = plan_recursive(X1, X2, Y1, Y2, depth, 0.0, 4.0, d, fence)
        except PlanningError as error:
            errors[k] = error.depth, error.segment
            continue
        frames[k] = len(plan.times)
        for arm, poses in enumerate((plan.poses1, plan.poses2)):
            positions[k, arm, : len(poses)] = [X.translation() for X in poses]
            rotations[k, arm, : len(poses)] = [X.rotation().matrix() for X in poses]
    return {"plan_positions": positions, "plan_rotations": rotations, "plan_frames": frames, "plan_errors": errors}


def differences(recorded: dict[str, np.ndarray], now: dict[str, np.ndarray]) -> list[str]:
    """Returns what differs (arrays beyond ``TOLERANCE``, NaN where NaN; others exactly)."""
    problems = []
    for key, value in recorded.items():
        got = now[key]
        if value.dtype.kind == "f":
            with np.errstate(invalid="ignore"):  # inf - inf where both are inf: equal, not close
                bad = ~((np.abs(value - got) <= TOLERANCE) | (np.isnan(value) & np.isnan(got)) | (value == got))
        else:
            bad = value != got
        if np.any(bad):
            where = np.argwhere(bad)
            problems.append(f"{key}: {len(where)} entries differ, first at {where[0].tolist()}")
    return problems


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=FIXTURE)
    args = parser.parse_args(argv)
    instances = steps()
    arrays = {
        "step_points_in": np.array([inst[:4] for inst in instances]),
        "step_d": np.array([inst[4] for inst in instances]),
        "step_fence": np.array([fence_row(inst[5]) for inst in instances]),
        **step_outputs(instances),
        **plan_outputs(plans()),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **arrays)
    print(f"{args.out}: {len(instances)} steps ({int(arrays['feasible'].sum())} feasible), "
          f"{len(arrays['plan_frames'])} plans ({int((arrays['plan_errors'][:, 0] < 0).sum())} planned)")


if __name__ == "__main__":
    main()

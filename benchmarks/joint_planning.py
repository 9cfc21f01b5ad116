"""Benchmark: the joint-space planner for both arms (``bimanual.planning.joint_space``) on the swaps
of the crossing task, the bases facing each other (``crossing``) and side by side.

A swap moves both arms at once: from their survey poses, each holding its object (a ball of
``--held-radius`` on each gripper), to a pair of drop-off spots over the other arm's source bin,
and back empty. Every pair of the layout's drop-off spots (``Layout.drop_spots``, each arm's own
inverse kinematics) is one swap out and one back. Each plan is validated densely (no joint moves
more than ``validate_step_rad`` between checks). Prints JSON: per layout, the planning time
per swap (median, p95, max; goal search included), how many solved, the smallest validated
distance, path durations and every swap's record; ``--out`` also writes it to a file.

``--collision-samples 8 16`` plans every swap once with each number of first-solve collision
samples (``--major-iterations-limit 100 1000``: with each of SNOPT's iteration limits;
``--sample-spacing even ends``: with the samples spread evenly or denser near the ends;
``--free-dips off on``: without or with samples where the path without the distance constraint
breaks the margin; ``--control-points 6 5``: with each number of B-spline control points;
``--influence 0.05 0.03``: with each distance beyond the margin that still enters the constraint;
``--prior off on``: each swap's solve without or with the last path planned that way (out or back) as its ``prior``;
``--path-cost length energy none``: with each cost beside the duration (``JointSpaceParams.path_cost``);
several: every combination), one right after the other (the same swap, the same load), and reports each variant apart,
with its CPU time per swap (``time.process_time``) beside the wall time. ``--design`` plans with
the ``single_joint`` design's settings (``JOINT_PLANNING``: half speed, 2 rad/s^2).

    .venv/bin/python benchmarks/joint_planning.py [--spots 5] [--optimality-tolerance 1e-6]
        [--collision-samples 8 16] [--major-iterations-limit 100 1000] [--sample-spacing even ends]
        [--free-dips off on] [--control-points 6 5] [--influence 0.05 0.03] [--path-cost length none] [--design]
        [--out benchmarks/results/joint_planning.json]
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import os
import statistics
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from bimanual.designs.single.layout import layout_for
from bimanual.designs.single.params import SingleParams
from bimanual.designs.single_joint.params import JOINT_PLANNING
from bimanual.evaluation.store import emit_json, provenance
from bimanual.planning.joint_space import (PATH_COSTS, BimanualModel, HeldObject, JointSpaceParams, plan_swap,
                                           within_limits)
from bimanual.skills.grasping import open_gripper
from bimanual.skills.motion import arm_controller_plant, check_reachable
from bimanual.station.builder import make_station, station_plant
from bimanual.station.scenario import load_scenario, with_arm_bases

LAYOUTS = {
    "facing": {},
    "side_by_side": {"left": ([0.0, 0.3, 0.0], 0.0), "right": ([0.0, -0.3, 0.0], 0.0)},
}
"""{layout: the arm bases moved from the crossing scenario's (``with_arm_bases``)}."""


class SwapRecord(NamedTuple):
    """One planned swap: which spots, which way, and how the plan came out."""

    spots: tuple[int, int]
    holding: bool
    solved: bool
    moved_goal: bool
    compute_s: float
    cpu_s: float
    goal_s: float
    min_distance_m: float | None
    duration_s: float | None
    rounds: int | None
    solver_success: bool | None
    within_limits: bool | None  # the path meets its ends and limits (``joint_space.within_limits``)


def _arm_joints(scenario, spots: int):
    """Returns the planning models (bare and holding), the survey joints and each spot pair's drop joints."""
    station = make_station(scenario)
    layout = layout_for(station, scenario, SingleParams())
    plant = station_plant(station)
    arms = layout.order
    plants = {arm: arm_controller_plant(station, scenario, arm) for arm in arms}
    q_default = {arm: plant.GetDefaultPositions(plant.GetModelInstanceByName(scenario.arms[arm].iiwa)) for arm in arms}
    survey = {arm: check_reachable(plants[arm], layout.survey[arm], q_default[arm]).q for arm in arms}
    drops = {arm: [check_reachable(plants[arm], X, q_default[arm]).q for X in layout.drop_spots(arm)[:spots]]
             for arm in arms}
    return arms, survey, drops


def _timed(model, q_start, q_goal, params, rng, prior=None):
    """Returns (the plan, its CPU time in s)."""
    started = time.process_time()
    plan = plan_swap(model, q_start, q_goal, params, rng, prior=prior)
    return plan, time.process_time() - started


def _swaps(name: str, bases: dict, args: argparse.Namespace,
           variants: dict[str, JointSpaceParams]) -> dict[str, list[SwapRecord]]:
    scenario = load_scenario("crossing")
    if bases:
        scenario = with_arm_bases(scenario, bases)
    arms, survey, drops = _arm_joints(scenario, args.spots)
    held = HeldObject.sphere(open_gripper().pad_center_G, args.held_radius)
    model = BimanualModel(scenario)
    records = {variant: [] for variant in variants}
    priors = {(variant, holding): None for variant in variants for holding in (True, False)}  # the last path each way
    for i in range(len(drops[arms[0]])):
        for j in range(len(drops[arms[1]])):
            q_drop = {arms[0]: drops[arms[0]][i], arms[1]: drops[arms[1]][j]}
            for variant, params in variants.items():
                rng = np.random.default_rng([args.seed, i, j])  # each variant's goal search draws the same restarts
                model.hold({arm: held for arm in arms})
                q_start = model.full_q(survey)
                reuse = variant.endswith("_prior")
                out, cpu = _timed(model, q_start, model.full_q(q_drop), params, rng, priors[variant, True])
                records[variant].append(_record((i, j), True, out, cpu, model, q_start, params))
                if reuse and out.solved:
                    priors[variant, True] = out.path.trajectory
                if out.q_goal is not None:
                    model.hold({})
                    back, cpu = _timed(model, out.q_goal, q_start, params, rng, priors[variant, False])
                    records[variant].append(_record((i, j), False, back, cpu, model, out.q_goal, params))
                    if reuse and back.solved:
                        priors[variant, False] = back.path.trajectory
                print(f"{name} {variant} {i},{j}: " + ", ".join(
                    f"{r.cpu_s:.2f} s CPU {r.solved} ({r.rounds} solves)" for r in records[variant][-2:]), flush=True)
    return records


def _record(spots, holding, plan, cpu_s: float, model, q_start, params) -> SwapRecord:
    path = plan.path
    limits = None if path is None else within_limits(model, path.trajectory, q_start, plan.q_goal, params)
    return SwapRecord(spots, holding, plan.solved, plan.moved_goal, plan.compute_s, cpu_s, plan.goal_s,
                      None if path is None else path.min_distance_m, None if path is None else path.duration_s,
                      None if path is None else path.rounds, None if path is None else path.solver_success, limits)


def _percentiles(values: list[float]) -> dict:
    return {"median": statistics.median(values), "p95": float(np.percentile(values, 95)), "max": max(values)}


def _summary(records: list[SwapRecord]) -> dict:
    solved = [r for r in records if r.solved]
    return {
        "swaps": len(records),
        "solved": len(solved),
        "solved_though_snopt_did_not": sum(r.solved and r.solver_success is False for r in records),
        "snopt_solved_off_limits": sum(bool(r.solver_success) and r.within_limits is False for r in records),
        "moved_goal": sum(r.moved_goal for r in records),
        "planning_s": _percentiles([r.compute_s for r in records]),
        "planning_cpu_s": _percentiles([r.cpu_s for r in records]),
        "solves_per_path": {str(k): sum(r.rounds == k for r in records) for k in sorted({r.rounds for r in records if r.rounds})},
        "goal_search_s_median": statistics.median(r.goal_s for r in records),
        "min_distance_m": min((r.min_distance_m for r in records if r.min_distance_m is not None), default=None),
        "duration_s_median": statistics.median(r.duration_s for r in solved) if solved else None,
        "rounds_max": max((r.rounds for r in solved), default=None),
        "records": [r._asdict() for r in records],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spots", type=int, default=5, help="drop-off spots per arm (pairs of them: the swaps)")
    parser.add_argument("--held-radius", type=float, default=0.05, help="the held object's ball (m)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the goal search's restarts")
    parser.add_argument("--layouts", nargs="+", default=list(LAYOUTS), choices=list(LAYOUTS))
    parser.add_argument("--optimality-tolerance", type=float, default=JointSpaceParams().optimality_tolerance,
                        help="SNOPT's major optimality tolerance (1e-6: SNOPT's own default)")
    parser.add_argument("--collision-samples", type=int, nargs="+",
                        help="first-solve collision samples of each variant (default: the settings' own)")
    parser.add_argument("--major-iterations-limit", type=int, nargs="+",
                        help="SNOPT's major iterations limit of each variant (default: the settings' own)")
    parser.add_argument("--sample-spacing", nargs="+", choices=("even", "ends"),
                        help="how each variant spreads its collision samples (default: the settings' own)")
    parser.add_argument("--free-dips", nargs="+", choices=("off", "on"),
                        help="whether each variant's first solve adds samples at the free path's dips")
    parser.add_argument("--control-points", type=int, nargs="+",
                        help="B-spline control points of each variant (default: the settings' own)")
    parser.add_argument("--influence", type=float, nargs="+",
                        help="the distance constraint's influence distance of each variant, m (default: the settings' own)")
    parser.add_argument("--feasibility-tolerance", type=float, nargs="+",
                        help="SNOPT's major feasibility tolerance of each variant (default: the settings' own)")
    parser.add_argument("--prior", nargs="+", choices=("off", "on"),
                        help="whether each variant starts a swap's solve from the last path planned that way")
    parser.add_argument("--path-cost", nargs="+", choices=PATH_COSTS,
                        help="what each variant minimizes beside the duration (default: the settings' own)")
    parser.add_argument("--design", action="store_true", help="the single_joint design's planner settings")
    parser.add_argument("--out", type=Path, help="also write the JSON here")
    args = parser.parse_args()
    base = dc.replace(JOINT_PLANNING if args.design else JointSpaceParams(), optimality_tolerance=args.optimality_tolerance)
    variants = {f"samples_{n}_iterations_{limit}" + (f"_{spacing}" if args.sample_spacing else "")
                + (f"_free_dips_{dips}" if args.free_dips else "")
                + (f"_control_points_{points}" if args.control_points else "")
                + (f"_influence_{influence}" if args.influence else "")
                + (f"_feasibility_{feasibility}" if args.feasibility_tolerance else "")
                + (f"_path_cost_{cost}" if args.path_cost else "")
                + ("_prior" if prior == "on" else ""):
                dc.replace(base, collision_samples=n, major_iterations_limit=limit, sample_spacing=spacing,
                           free_dips=dips == "on", control_points=points, influence_m=influence,
                           feasibility_tolerance=feasibility, path_cost=cost)
                for n in (args.collision_samples or [base.collision_samples])
                for limit in (args.major_iterations_limit or [base.major_iterations_limit])
                for spacing in (args.sample_spacing or [base.sample_spacing])
                for dips in (args.free_dips or ["on" if base.free_dips else "off"])
                for points in (args.control_points or [base.control_points])
                for influence in (args.influence or [base.influence_m])
                for feasibility in (args.feasibility_tolerance or [base.feasibility_tolerance])
                for cost in (args.path_cost or [base.path_cost])
                for prior in (args.prior or ["off"])}
    layouts = {name: _swaps(name, LAYOUTS[name], args, variants) for name in args.layouts}
    report = {"params": {variant: dc.asdict(params) for variant, params in variants.items()},
              "held_radius_m": args.held_radius, "load_average": os.getloadavg()[0], "provenance": provenance(),
              "layouts": {name: {variant: _summary(records) for variant, records in by_variant.items()}
                          for name, by_variant in layouts.items()}}
    emit_json(report, args.out, indent=1)


if __name__ == "__main__":
    main()

"""The joint moves of ``single_joint``: the single design's table, each move planned in joint space.

``JointSpaceScheduler`` keeps ``JointScheduler``'s rows and choices (schedule ``together``: both
arms carry at once and return at once; a done arm parks alone) and replaces how a move is planned
and started: each arm's end pose (the drop-off spot, the survey pose, the park pose or where it
stands) becomes its own inverse kinematics from its measured joints, and ``plan_swap`` plans both
arms' 14 joints to those goals (moving the goals within a box where they bring the arms too close)
with the whole arms, the grippers and, on a holding gripper, its object's box (``holding``) kept apart;
a move in which no gripper holds an object runs at the iiwa's full speed (``SingleJointParams.planning``).
An end pose an arm's own inverse kinematics misses is searched for in joint space around it; a
failed path is planned again to a goal with more room, then with the arms taking turns within the
move (``plan_swap``; each plan records which attempt it took). Each move's first solve may start
from the last path of its kind moved to its ends (``prior``): the swaps of a trial repeat between
nearby survey and drop-off joints, and that path mostly keeps the arms apart already. An arm leaving its drop-off first
rises straight out of the object it released (``plan_from_exit``): the planning model holds no
loose objects, and open fingers dragged sideways through one push the arm off its path.
"""

from __future__ import annotations

import dataclasses as dc
import time
from typing import Callable

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context
from pydrake.trajectories import BsplineTrajectory

from bimanual.designs.single.layout import Layout
from bimanual.designs.single.modes import Mode, SingleArmMemory
from bimanual.designs.single.placing import Placer
from bimanual.designs.single.scheduler import JointScheduler
from bimanual.designs.single.sensing import Senses
from bimanual.designs.single.stats import TrialLog, plan_record
from bimanual.designs.single_joint.executed import ExecutedCheck
from bimanual.designs.single_joint.params import SingleJointParams
from bimanual.designs.single_joint.placing import other_pairs
from bimanual.designs.single_joint.plans import ArmKinematics, arm_path_plans, gripper_plan
from bimanual.planning.joint_space import (BimanualModel, HeldObject, JointSpaceParams, SwapPlan, plan_from_exit,
                                           plan_swap)
from bimanual.skills.motion import check_reachable
from bimanual.skills.trajectories import WSG_CLOSED, pose_distance, raised


GOALS_KEPT = 3
"""How many searched goals of each move (its arms and their modes) start the next goal searches of
that move: one found for a drop-off seldom lies far from one found for the next drop-off there."""

PARK_MODES = frozenset({Mode.DONE, Mode.ASIDE, Mode.CLEAR})
"""The modes of an arm whose joint move takes it to its park or waiting pose: its goal is sought
nearest its home joints (the scenario's)."""


class JointPlanningError(RuntimeError):
    """A joint move with no joint-space plan: a goal out of reach, or no path that keeps the margin."""


@dc.dataclass(frozen=True)
class PlannedSwap:
    """A joint move planned in joint space: the plan, the model it was planned with, the openings, the
    margin it kept, the least validated distance it was accepted at (m) and the plan's CPU time (s)."""

    swap: SwapPlan
    model: BimanualModel
    openings: dict[str, float]
    margin_m: float
    cpu_s: float
    accepted_at_m: float = 0.0


@dc.dataclass(frozen=True)
class _Attempt:
    """One joint-space plan of a move: the plan, the planner's settings, the end poses an arm's own
    inverse kinematics missed, both arms' goal joints and the plan's CPU time (s)."""

    swap: SwapPlan
    params: JointSpaceParams
    missed: dict[str, RigidTransform]
    q_end: dict[str, np.ndarray]
    cpu_s: float


class JointSpaceScheduler(JointScheduler):
    """Takes the single design's joint transitions with paths planned for both arms' joints.

    Args:
        layout: The layout.
        params: The design's settings.
        senses: What the controller reads.
        placer: Where a carry ends.
        log: Where plans and failures are recorded.
        enter: The controller's ``enter(memory, arm, mode, t, plan, why)``.
        model: The planning model.
        held_object: The object an arm's memory holds, as its collision body (``JointPicker.held_object``).
        executed: The check of the executed swaps.
        rng: The goal search's random restarts.
    """

    def __init__(self, layout: Layout, params: SingleJointParams, senses: Senses, placer: Placer, log: TrialLog,
                 enter, model: BimanualModel, held_object: Callable[[SingleArmMemory], HeldObject],
                 executed: ExecutedCheck, rng: np.random.Generator):
        super().__init__(layout, params.single, senses, placer, None, log, enter)
        self.joint_params, self.model, self.executed, self._rng = params, model, executed, rng
        self._held_object = held_object
        self._forward = {arm: ArmKinematics(plant) for arm, plant in senses.plants.items()}
        self._indices = {arm: model.arm_indices(arm) for arm in layout.order}
        self._home = model.arm_q(model.plant.GetDefaultPositions())
        self._carried_from: dict[str, np.ndarray] = {}  # {arm: its joints where its last carry started}
        self._goals: dict[tuple, list[np.ndarray]] = {}  # {the move's arms and modes: its searched goals, latest first}
        self._paths: dict[tuple, BsplineTrajectory] = {}  # {the move's arms and modes: its last path to its goal}
        self.rise_m = params.single.picking.release_lower  # a carry ends this far below its drop-off pose
        self.failed: list[dict] = []  # the joint-space plans that failed (``_failed_record``)

    def plan_move(self, context: Context, memories: dict[str, SingleArmMemory], t: float, moves: dict[str, Mode],
                  d: float) -> PlannedSwap | None:
        """Plans a joint move for both arms' joints; None if a goal is out of reach or no path keeps
        the margin. A carry of both arms whose plan fails is planned again to other pairs of
        drop-offs (``other_pairs``, at most ``drop_pair_retries``).

        Args:
            context: The controller's context.
            memories: Both arms' memories.
            t: Now (s).
            moves: {arm: its next mode} (see ``JointScheduler.plan_move``).
            d: Unused: the margin is the planner's (``JointSpaceParams.margin_m``).
        """
        starts, ends, openings = self.move_ends(context, memories, t, moves)
        q_now = {arm: self.senses.q(context, arm) for arm in memories}
        with self._log.plan_watch:
            attempt = self._plan_to(memories, moves, starts, ends, openings, q_now)
            if not attempt.swap.solved and len(moves) == 2 and all(m is Mode.CARRY for m in moves.values()):
                spots = {arm: self.placer.ranked_drop_spots(context, memories, arm) for arm in moves}
                for pair in other_pairs(spots, ends, self.joint_params.drop_pair_retries):
                    self.failed.append(self._failed_record(attempt, "retried", t, q_now))
                    ends = {arm: self.senses.wrist_centered(arm, X, starts[arm], q_now[arm][-1]) for arm, X in pair.items()}
                    attempt = self._plan_to(memories, moves, starts, ends, openings, q_now)
                    if attempt.swap.solved:
                        break
        return self._accepted(attempt, t, q_now, openings)

    def _plan_to(self, memories: dict[str, SingleArmMemory], moves: dict[str, Mode], starts: dict[str, RigidTransform],
                 ends: dict[str, RigidTransform], openings: dict[str, float], q_now: dict[str, np.ndarray]) -> "_Attempt":
        """Plans both arms' joints from ``q_now`` to the end poses (``plan_swap``, or ``plan_from_exit``
        for an arm leaving its drop-off) and remembers a solved path's goal and path for this move."""
        q_end, missed = {}, {}
        for arm in memories:
            if max(pose_distance(starts[arm], ends[arm])) < 1e-3:
                q_end[arm] = q_now[arm]
                continue
            reach = check_reachable(self.senses.plants[arm], ends[arm], self._goal_seed(arm, moves, memories, q_now))
            q_end[arm] = reach.q
            if not reach:  # the goal search looks around the pose, both arms' joints at once
                missed[arm] = self._model_pose(arm, ends[arm], reach.q)
        model = self.model
        model.hold({arm: self._held_object(memories[arm]) for arm in memories if openings[arm] == WSG_CLOSED})
        params = start_margin(self.joint_params.planning(bool(model.held)), model.distance(model.full_q(q_now)),
                              self.joint_params.start_floor_m)
        cpu = time.process_time()
        q_exit = self._exits(memories, moves, q_now)
        kind = tuple(sorted((arm, mode.value) for arm, mode in moves.items()))
        guesses, prior = tuple(self._goals.get(kind, ())), self._paths.get(kind)
        plan = lambda: plan_swap(model, model.full_q(q_now), model.full_q(q_end), params, self._rng, missed, guesses, prior)
        if q_exit is None:
            swap = plan()
        else:  # out of the released objects first; if that fails, as any other move
            swap = plan_from_exit(model, model.full_q(q_now), model.full_q(q_exit), model.full_q(q_end), params,
                                  self._rng, missed, guesses, prior)
            swap = swap if swap.solved else plan()
        if swap.solved and swap.moved_goal:  # a goal found by search starts the next one of this move
            self._goals[kind] = [swap.q_goal, *self._goals.get(kind, [])][:GOALS_KEPT]
        if swap.solved:  # its path to the goal may start the next one's solve (``plan_joint_space``)
            self._paths[kind] = (swap.leg or swap.path).trajectory
        return _Attempt(swap, params, missed, q_end, time.process_time() - cpu)

    def _accepted(self, attempt: "_Attempt", t: float, q_now: dict[str, np.ndarray],
                  openings: dict[str, float]) -> PlannedSwap | None:
        """Returns the solved attempt as a ``PlannedSwap``; records a failed one ("unreachable" or
        "planning failed") and returns None."""
        swap, params, model = attempt.swap, attempt.params, self.model
        if not swap.solved and attempt.missed and swap.q_goal is None:
            self._log.fail("unreachable")
            self._planning_error = JointPlanningError("; ".join(
                f"{arm}: no joints near {np.round(X.translation(), 3).tolist()} keep the margin"
                for arm, X in attempt.missed.items()))
            return None
        if not swap.solved:
            self._log.fail("planning failed")  # no path within the joints' reach keeps the margin
            found = "no goal keeps the margin" if swap.path is None else (
                f"the best path comes {swap.path.min_distance_m:.3f} m close")
            self._planning_error = JointPlanningError(f"joint-space plan failed: {found}")
            self.failed.append(self._failed_record(attempt, "failed", t, q_now))
            return None
        return PlannedSwap(swap, model, openings, params.margin_m, attempt.cpu_s, params.margin_m - params.tolerance_m)

    def _failed_record(self, attempt: "_Attempt", kind: str, t: float, q_now: dict[str, np.ndarray]) -> dict:
        """Returns the trace of a failed plan: ``kind`` "failed" (the move failed) or "retried" (it
        is planned again to other drop-offs), with its distances at the start and at the goal."""
        model = self.model
        return {"kind": kind, "t_start": round(t, 3), **swap_record(attempt.swap, attempt.cpu_s),
                "start_distance_m": round(model.distance(model.full_q(q_now)), 4),
                "goal_distance_m": round(model.distance(model.full_q(attempt.q_end)), 4)}

    def _exits(self, memories: dict[str, SingleArmMemory], moves: dict[str, Mode],
               q_now: dict[str, np.ndarray]) -> dict[str, np.ndarray] | None:
        """Returns {arm: its joints} with each arm that leaves its drop-off (``WAIT_RETURN``) raised
        straight up by ``release_lower`` out of the object it released (``plan_from_exit``), the
        others where they are; None if no arm leaves a drop-off (or a raise is out of reach)."""
        leaving = [arm for arm in moves if memories[arm].mode is Mode.WAIT_RETURN]
        if not leaving:
            return None
        q_exit = dict(q_now)
        for arm in leaving:
            X_now = self._forward[arm](q_now[arm])
            reach = check_reachable(self.senses.plants[arm], raised(X_now, X_now.translation()[2] + self.rise_m), q_now[arm])
            if not reach:
                return None
            q_exit[arm] = reach.q
        return q_exit

    def _goal_seed(self, arm: str, moves: dict[str, Mode], memories: dict[str, SingleArmMemory],
                   q_now: dict[str, np.ndarray]) -> np.ndarray:
        """Returns the joints an arm's goal is sought nearest to (and remembers a carry's start).

        Differential IK keeps the elbow posture an arm's picks start from, and a goal sought from
        the drop-off's joints can leave the two elbows leaning toward each other over the bins (side
        by side they then meet in the next picks). So a return's goal is sought nearest the joints
        its carry left from, a park's nearest the home joints (``PARK_MODES``), a carry's nearest
        the joints now.
        """
        mode = moves.get(arm, memories[arm].mode)
        if mode is Mode.CARRY:
            self._carried_from[arm] = q_now[arm]
        if mode is Mode.RETURN:
            return self._carried_from.get(arm, self._home[arm])
        return self._home[arm] if mode in PARK_MODES else q_now[arm]

    def _model_pose(self, arm: str, X_WG: RigidTransform, q_arm: np.ndarray) -> RigidTransform:
        """Returns the planning model's gripper body pose where the controller's gripper frame is at ``X_WG``."""
        X_WGm = self.model.gripper_poses(self.model.full_q({arm: q_arm}))[arm]
        return X_WG @ self._forward[arm](q_arm).inverse() @ X_WGm

    def _check(self, context: Context, planned: PlannedSwap, t: float):
        """No prediction: the path is validated along the whole arms when it is planned."""
        return None

    def _start(self, memories: dict[str, SingleArmMemory], t: float, kind: str, moves: dict[str, Mode],
               planned: PlannedSwap, d: float, check, rejected: list[dict], together: bool = False) -> None:
        """Starts a planned joint move: each arm follows its joints of the path; records it and starts its check."""
        path = planned.swap.path
        plans = arm_path_plans(path.trajectory, t, self._indices, self._forward, planned.openings, kind,
                               self.joint_params.record_samples)
        record = plan_record(gripper_plan(plans, self.layout.order), kind, "joint_space",
                             self._log.plan_watch.durations[-1])
        record["moving"] = [arm for arm, plan in plans.items() if np.abs(plan.q_at(t) - plan.q_at(plan.end_time)).max() > 1e-3]
        record["modes"] = {arm: mode.value for arm, mode in moves.items()}
        record["together"] = False  # no whole-arm check was needed: the path keeps the arms apart
        record["rejected"] = []
        record["joint_space"] = {**swap_record(planned.swap, planned.cpu_s), "margin_m": planned.margin_m,
                                 "accepted_at_m": round(planned.accepted_at_m, 4),
                                 "held_m": {arm: [round(v, 3) for v in held.size] for arm, held in planned.model.held.items()}}
        self._log.plans.append(record)
        self.executed.start(record, planned.model, plans, path.min_distance_m)
        for arm, plan in plans.items():
            why = (f"joint-space {kind} path, {path.duration_s:.2f} s, validated distance {path.min_distance_m:.3f} m"
                   f" (planned in {planned.swap.compute_s:.2f} s)")
            self._enter(memories[arm], arm, moves.get(arm, memories[arm].mode), t, plan, why)


def start_margin(params: JointSpaceParams, start_distance_m: float, floor_m: float = 0.005) -> JointSpaceParams:
    """Returns the planner's settings for a path from joints ``start_distance_m`` apart.

    The arms end a swap about ``margin_m`` apart (and follow it with an error), and a path whose
    first point barely keeps the margin leaves the solver no room: below ``margin_m`` plus
    ``tolerance_m`` the margin is the start's distance less ``tolerance_m``, but at least ``floor_m``,
    and the tolerance shrinks so that a path is never accepted below ``floor_m`` (a start closer
    than that has no path to accept: the plan fails, and ``plan_swap`` tries its other goals).
    """
    if start_distance_m >= params.margin_m + params.tolerance_m:
        return params
    margin = max(floor_m, min(params.margin_m, start_distance_m - params.tolerance_m))
    return dc.replace(params, margin_m=margin, tolerance_m=min(params.tolerance_m, margin - floor_m))


def swap_record(swap: SwapPlan, cpu_s: float) -> dict:
    """Returns what a trial's notes keep of one joint-space plan (``cpu_s``: its CPU time, s)."""
    path = swap.path
    return {"solved": swap.solved, "planning_s": round(swap.compute_s, 4), "planning_cpu_s": round(cpu_s, 4),
            "goal_s": round(swap.goal_s, 4),
            "moved_goal": swap.moved_goal, "attempt": swap.attempt, "turn_order": list(swap.turn_order),
            "min_distance_m": None if path is None else round(path.min_distance_m, 4),
            "duration_s": None if path is None else round(path.duration_s, 3),
            "rounds": None if path is None else path.rounds,
            "solver_success": None if path is None else path.solver_success,
            "from_prior": None if path is None else path.from_prior}

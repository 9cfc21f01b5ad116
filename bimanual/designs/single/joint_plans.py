"""Both arms' paths at once: one plan with key frames at shared times.

``planner="qcqp"`` is the paper's Algorithm 2 (``plan_recursive`` with the exact QCQP step, depth
``depth``, minimum end-effector distance ``d``, fenced in a fenced layout); ``"clearance"`` is its
baseline, each moving arm passing a hand-designed clearance point. Both plan positions only;
orientations are slerped between the ends. An arm that stays put is part of the plan too (its
start is its end).
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context

from bimanual.designs.single.layout import Layout
from bimanual.designs.single.params import SingleParams
from bimanual.planning.qcqp import solve_step_exact
from bimanual.planning.recursive_planner import JointPlan, plan_clearance_point, plan_recursive
from bimanual.planning.smoothing import SmoothingError, smooth_plan
from bimanual.skills.controller import gripper_pose
from bimanual.skills.trajectories import KeyframePlan, pose_distance


def plan_joint(starts: dict[str, RigidTransform], ends: dict[str, RigidTransform], t_start: float,
               layout: Layout, params: SingleParams, d: float | None = None) -> JointPlan:
    """Plans both arms' synchronised key frames from ``starts`` to ``ends`` with the chosen planner.

    The plan is timed so that its fastest segment keeps to ``carry_speed`` and its largest turn
    to ``max_angular_speed`` (key frames equally spaced in time, as in Algorithm 2). With
    ``planning.smooth`` the QCQP's plan is then refined as a whole (``smooth_plan``).

    Args:
        starts, ends: {arm: gripper pose X_WG} at the start and the end.
        t_start: When the plan starts (s).
        layout: The layout (plan order, fence, clearance points).
        params: The design's settings.
        d: The least end-effector distance at the key frames (m); None: ``params.planning.d``.

    Returns:
        The plan (``poses1`` is ``layout.order[0]``'s).

    Raises:
        PlanningError: a QCQP step has no solution.
    """
    a1, a2 = layout.order
    X_s1, X_s2 = starts[a1], starts[a2]
    X_e1, X_e2 = ends[a1], ends[a2]
    planning = params.planning
    if params.planner == "qcqp":
        fence = layout.fence if layout.fenced else None
        unit = plan_recursive(X_s1, X_s2, X_e1, X_e2, planning.depth, 0.0, 1.0, planning.d if d is None else d,
                              fence, solve_step_exact)
    else:
        unit = plan_clearance_point(X_s1, X_s2, X_e1, X_e2, layout.clearance[a1], layout.clearance[a2], 0.0, 1.0)
    duration = plan_duration(unit, planning.carry_speed, planning.max_angular_speed)
    plan = JointPlan(t_start + duration * unit.times, unit.poses1, unit.poses2)
    if params.planner == "qcqp" and planning.smooth:
        try:  # the same duration and speed limit
            return smooth_plan(plan, planning.d if d is None else d, fence, planning.carry_speed)
        except SmoothingError:  # the unrefined plan is executable as it is
            return plan
    return plan


def plan_duration(plan: JointPlan, max_speed: float, max_angular_speed: float, min_duration: float = 0.5) -> float:
    """Returns the shortest duration of a plan with equally spaced key frames within the limits.

    Args:
        plan: The plan (its own times are ignored but for their count).
        max_speed: Speed limit of the fastest segment of either arm (m/s).
        max_angular_speed: Limit of either arm's average angular speed (rad/s).
        min_duration: The shortest duration returned (s).
    """
    segments = len(plan.times) - 1
    longest = max(np.linalg.norm(np.diff(p, axis=0), axis=1).max() for p in plan.positions())
    turn = max(pose_distance(poses[0], poses[-1])[1] for poses in (plan.poses1, plan.poses2))
    return max(segments * longest / max_speed, turn / max_angular_speed, min_duration)


def arm_plans(plan: JointPlan, order: tuple[str, str], openings: dict[str, float], kind: str) -> dict[str, KeyframePlan]:
    """Splits a joint plan into one ``KeyframePlan`` per arm (same times, constant openings)."""
    labels = [f"{kind}_{k}" for k in range(len(plan.times))]
    return {arm: KeyframePlan(plan.times.copy(), list(poses), np.full(len(plan.times), openings[arm]), labels)
            for arm, poses in zip(order, (plan.poses1, plan.poses2))}


def approach_turn(X_a: RigidTransform, X_b: RigidTransform) -> float:
    """Returns the signed angle (rad) of the short rotation from X_a to X_b about G_y.

    For gripper poses that differ by a turn about the approach axis (all the design's poses
    point down) this is the turn of the wrist's last joint, up to its sign.
    """
    angle_axis = (X_a.rotation().inverse() @ X_b.rotation()).ToAngleAxis()
    return float(angle_axis.angle() * np.sign(angle_axis.axis()[1] or 1.0))


def wrist_sign(plant: MultibodyPlant, plant_context: Context) -> float:
    """Returns +1 if turning joint 7 by +a turns the gripper by +a about G_y, else -1."""
    q = plant.GetPositions(plant_context).copy()
    X_a = gripper_pose(plant, plant_context, q)
    q[-1] += 0.1
    X_b = gripper_pose(plant, plant_context, q)
    return float(np.sign(approach_turn(X_a, X_b)))

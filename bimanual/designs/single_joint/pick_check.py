"""The whole-arm check of a pick against the other arm (``single_joint``).

A pick (above the grasp, down to it, closing) is commanded by differential inverse kinematics,
not planned in joint space, and differential IK keeps the elbow posture it starts from: two arms
picking at once from postures a swap left a margin apart can drive their elbows into each other.
``PickCheck`` predicts an arm's joints along a gripper plan (its poses every ``step_s``, each
solved from the last, as differential IK follows them from the joints it starts at) and measures
on the planning model the least distance between every predicted posture of the picking arm and
every posture of the other arm (where it stands, and where its own gripper plan still takes it).
A pick whose least distance falls below ``clearance_m`` (or below its start's distance, when it
starts closer) waits while the other arm moves, and starts once the other arm's move has cleared.
Against an arm that stands still, waiting does not help: the pick's way to the pose above its
grasp (at the survey height) is then planned in joint space with the other arm held
(``plan_joint_pick``), and the descent to the grasp follows its inverse kinematics from there, so
the arm reaches the object with an elbow posture that keeps the margin.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import BsplineBasis, KnotVectorType
from pydrake.multibody.inverse_kinematics import DifferentialInverseKinematicsStatus, DoDifferentialInverseKinematics
from pydrake.multibody.plant import MultibodyPlant
from pydrake.trajectories import BsplineTrajectory

from bimanual.designs.single_joint.params import PickCheckParams
from bimanual.designs.single_joint.plans import ArmKinematics, JointPathPlan
from bimanual.designs.single_joint.scheduler import start_margin
from bimanual.planning.joint_space import (BimanualModel, HeldObject, JointSpaceParams, arm_pose_joints, join_paths,
                                           plan_joint_space)
from bimanual.skills.motion import check_reachable, gripper_frame, make_diff_ik_parameters
from bimanual.skills.trajectories import KeyframePlan


def predicted_joints(plant: MultibodyPlant, plan: KeyframePlan, q_now: np.ndarray, t: float, step_s: float,
                     q_nominal: np.ndarray, dt: float = 0.02) -> list[np.ndarray]:
    """Returns an arm's joints along ``plan`` from ``t`` to its end, about every ``step_s``, ``q_now`` first.

    A joint path gives its own joints; a gripper plan is followed as the pose controller follows it:
    Drake's differential inverse kinematics stepped every ``dt`` toward the plan's pose, with the
    controller's joint limits and its null-space pull toward ``q_nominal`` (``make_diff_ik_parameters``).

    Args:
        plant: The arm's controller plant.
        plan: Its plan.
        q_now: Its joints now.
        t: Now (s).
        step_s: The time between two returned postures (s).
        q_nominal: The posture the pose controller pulls the redundant joint toward (its default joints).
        dt: The differential IK step of the prediction (s).
    """
    end = max(t, plan.end_time)
    if isinstance(plan, JointPathPlan):
        times = np.linspace(t, end, max(2, int(np.ceil((end - t) / step_s)) + 1))
        return [np.asarray(q_now, dtype=float), *(plan.q_at(float(s)) for s in times)]
    params = make_diff_ik_parameters(plant, dt, q_nominal)
    context, frame = plant.CreateDefaultContext(), gripper_frame(plant)
    q = np.asarray(q_now, dtype=float)
    joints, every = [q], max(1, int(round(step_s / dt)))
    for k, s in enumerate(np.arange(t + dt, end + dt, dt), start=1):
        plant.SetPositions(context, q)
        result = DoDifferentialInverseKinematics(plant, context, plan.pose_at(float(s)), frame, params)
        if result.status == DifferentialInverseKinematicsStatus.kSolutionFound:
            q = q + dt * np.asarray(result.joint_velocities).ravel()
        if k % every == 0 or s >= end:
            joints.append(q)
    return joints


def sampled_joints(plant: MultibodyPlant, plan: KeyframePlan, q_now: np.ndarray, t: float,
                   step_s: float) -> tuple[np.ndarray, list[np.ndarray]]:
    """Returns (times from ``t`` to the plan's end at most ``step_s`` apart, the arm's joints there):
    ``q_now`` first, then each pose's inverse kinematics from the joints before it (a pose out of
    reach keeps them)."""
    q = np.asarray(q_now, dtype=float)
    steps = max(1, int(np.ceil(max(plan.end_time - t, 0.0) / step_s)))
    times = np.linspace(t, max(t, plan.end_time), steps + 1)
    joints = [q]
    for s in times[1:]:
        reach = check_reachable(plant, plan.pose_at(float(s)), q)
        q = reach.q if reach else q
        joints.append(q)
    return times, joints


def least_distance(model: BimanualModel, arm: str, joints: list[np.ndarray], other: str,
                   other_joints: list[np.ndarray], held: dict[str, HeldObject]) -> float:
    """Returns the least distance between any posture of ``arm`` and any of ``other`` (m: links,
    grippers and ``held`` objects, one arm's against the other's; ``BimanualModel.arm_distance``) (the model's held objects are restored afterwards)."""
    before = dict(model.held)
    model.hold(held)
    try:
        return min(model.arm_distance(model.full_q({arm: q, other: q_other}))
                   for q in joints for q_other in other_joints)
    finally:
        model.hold(before)


def admits(least_m: float, start_m: float, params: PickCheckParams) -> bool:
    """True if a pick whose least predicted distance is ``least_m`` and whose start's is
    ``start_m`` keeps the clearance (or, starting closer, comes no closer than its slack), and
    never below ``floor_m``."""
    return least_m >= max(params.floor_m, min(params.clearance_m, start_m - params.start_slack_m))


def plan_joint_pick(model: BimanualModel, params: JointSpaceParams, plant: MultibodyPlant, forward: ArmKinematics,
                    arm: str, q_now: dict[str, np.ndarray], pick: KeyframePlan, t: float, step_s: float,
                    floor_m: float, home: np.ndarray) -> tuple[JointPathPlan | None, str]:
    """Returns a pick as one joint path: planned in joint space to the pose above the grasp with the
    other arm held where it stands, then down through the inverse kinematics of the rest of ``pick``.

    Args:
        model: The planning model (its held objects as they are now).
        params: The planner's settings.
        plant, forward: The picking arm's controller plant and forward kinematics.
        arm: The picking arm.
        q_now: {arm: its joints now}, both arms.
        pick: The pick's gripper plan (``grasp_plan``: start, above, pre_grasp, grasp, close).
        t: Now (s).
        step_s: The time between two control points of the descent (s).
        floor_m: The least distance a path from a close start is accepted at (``start_margin``) (m).
        home: The picking arm's default joints (another start of the search for joints above the grasp).

    Returns:
        (the plan, "") or (None, why not: no joints above the grasp that keep the margin, no path
        keeping it, or a descent closer than the margin's tolerance to the other arm).
    """
    pre = pick.labels.index("above")  # the path stays up there: the loose objects below are not in the model
    q_start = model.full_q(q_now)
    params = start_margin(params, model.distance(q_start), floor_m)
    X_GGm = forward(q_now[arm]).inverse() @ model.gripper_poses(q_start)[arm]  # controller's gripper frame -> model's
    reach = check_reachable(plant, pick.poses[pre], q_now[arm])
    q_pre = arm_pose_joints(model, arm, pick.poses[pre] @ X_GGm, q_start, params,
                            (reach.q, home) if reach else (home,))
    if q_pre is None:
        return None, "no joints above the grasp keep the margin"
    q_above = model.arm_q(q_pre)[arm]
    still = tuple(other for other in q_now if other != arm)
    path = plan_joint_space(model, q_start, q_pre, params, still=still)
    if not path.solved:
        return None, f"no path: {path.min_distance_m:.3f} m"
    times, joints = sampled_joints(plant, pick, q_above, float(pick.times[pre]), step_s)
    descent = [model.full_q({**q_now, arm: q}) for q in joints]
    nearest = min(model.arm_distance(q) for q in descent)  # into the bin: the scene is the grasp's business
    if nearest < params.margin_m - params.tolerance_m:
        return None, f"descent {nearest:.3f} m close"
    order = path.trajectory.basis().order()
    descent += [descent[-1]] * max(0, order - len(descent))
    basis = BsplineBasis(order, len(descent), KnotVectorType.kClampedUniform, 0.0, float(times[-1] - times[0]))
    joined = join_paths(path.trajectory, BsplineTrajectory(basis, [q.reshape(-1, 1) for q in descent]))
    key_times = t + np.concatenate([[0.0], path.duration_s + pick.times[pre:] - pick.times[pre]])
    indices = model.arm_indices(arm)
    poses = [forward(joined.value(s - t).ravel()[indices]) for s in key_times]
    return JointPathPlan(key_times, poses, np.concatenate([pick.openings[:1], pick.openings[pre:]]),
                         ["start", *pick.labels[pre:]], path=joined, indices=indices, t0=t, forward=forward,
                         validated_m=min(path.min_distance_m, nearest)), ""

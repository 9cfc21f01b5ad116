"""A planned joint path as each arm's plan: the joints to command, and the gripper poses they give.

The single controller's modes read an arm's plan through ``KeyframePlan`` (``pose_at``,
``poses[-1]``, ``end_time``, ``opening_at``). ``JointPathPlan`` is such a plan whose poses are
the forward kinematics of the arm's planned joints, so the arrival, tracking and release rows work
unchanged, and whose ``q_at`` is what the arm's driver is commanded while it runs.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.trajectories import BsplineTrajectory

from bimanual.planning.recursive_planner import JointPlan
from bimanual.skills.controller import gripper_pose
from bimanual.skills.trajectories import KeyframePlan, pose_distance


class ArmKinematics:
    """One arm's forward kinematics: its gripper pose X_WG from its 7 joints.

    Args:
        plant: The arm's controller plant.
    """

    def __init__(self, plant: MultibodyPlant):
        self._plant, self._context = plant, plant.CreateDefaultContext()

    def __call__(self, q: np.ndarray) -> RigidTransform:
        return gripper_pose(self._plant, self._context, q)

    def __deepcopy__(self, memo: dict) -> "ArmKinematics":
        """Returns itself: a context's abstract state is deep-copied with the plans in it, and the
        plant (with its scratch context) is the controller's, shared, not a copy."""
        return self


@dc.dataclass
class JointPathPlan(KeyframePlan):
    """One arm's part of a planned joint path, from ``t0``; its joints held at the end afterwards.

    Attributes:
        path: Every planning-model position over time, from 0 s.
        indices: Where the arm's joints sit in those positions.
        t0: When the path starts (s).
        forward: The arm's forward kinematics.
        validated_m: The least distance its commanded joints were validated at, when it is checked
            on its own (a joint-space pick's, ``executed``) (m).
    """

    path: BsplineTrajectory | None = None
    indices: np.ndarray | None = None
    t0: float = 0.0
    forward: ArmKinematics | None = None
    validated_m: float | None = None

    def q_at(self, t: float) -> np.ndarray:
        """Returns the arm's commanded joints at time t (held before the start and after the end)."""
        s = float(np.clip(t - self.t0, 0.0, self.path.end_time()))
        return self.path.value(s).ravel()[self.indices]

    def pose_at(self, t: float) -> RigidTransform:
        """Returns the gripper pose of the commanded joints at time t."""
        return self.forward(self.q_at(t))


def arm_path_plans(path: BsplineTrajectory, t0: float, indices: dict[str, np.ndarray],
                   forward: dict[str, ArmKinematics], openings: dict[str, float], kind: str,
                   samples: int) -> dict[str, JointPathPlan]:
    """Splits a planned path of both arms into each arm's ``JointPathPlan``.

    Args:
        path: Every planning-model position over time, from 0 s.
        t0: When it starts (s).
        indices: {arm: where its joints sit in the positions}.
        forward: {arm: its forward kinematics}.
        openings: {arm: its finger opening along the path (m)}.
        kind: The move's kind (the key frames' labels).
        samples: How many key frames (evenly in time) each plan lists.

    Returns:
        {arm: its plan}.
    """
    times = t0 + np.linspace(0.0, path.end_time(), samples)
    labels = [f"{kind}_{k}" for k in range(samples)]
    plans = {}
    for arm in indices:
        poses = [forward[arm](path.value(t - t0).ravel()[indices[arm]]) for t in times]
        plans[arm] = JointPathPlan(times, poses, np.full(samples, openings[arm]), labels, path=path,
                                   indices=indices[arm], t0=t0, forward=forward[arm])
    return plans


def gripper_plan(plans: dict[str, JointPathPlan], order: tuple[str, str]) -> JointPlan:
    """Returns both grippers' sampled poses as a ``JointPlan`` (arm 1 of ``order`` first), for the
    single design's plan records (end-effector distances and abruptness)."""
    first, second = (plans[arm] for arm in order)
    return JointPlan(first.times.copy(), list(first.poses), list(second.poses))


def standing_still(plan: KeyframePlan, X_WG: RigidTransform, tolerance_m: float = 1e-3) -> bool:
    """True if every key frame of ``plan`` is at ``X_WG`` (within ``tolerance_m`` and 0.01 rad)."""
    return all(pose_distance(X, X_WG)[0] <= tolerance_m and pose_distance(X, X_WG)[1] <= 0.01 for X in plan.poses)


def hold_joints(path_plan: JointPathPlan, plan: KeyframePlan) -> JointPathPlan:
    """Returns ``plan`` (its times, openings and labels) holding the joints at the end of ``path_plan``."""
    q_end = path_plan.q_at(path_plan.end_time)
    hold = BsplineTrajectory(path_plan.path.basis(), [path_plan.path.value(path_plan.path.end_time())] *
                             path_plan.path.num_control_points())
    return JointPathPlan(plan.times.copy(), [path_plan.forward(q_end)] * len(plan.times), plan.openings.copy(),
                         list(plan.labels), path=hold, indices=path_plan.indices, t0=float(plan.times[0]),
                         forward=path_plan.forward)

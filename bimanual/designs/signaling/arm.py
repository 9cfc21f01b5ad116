"""What both roles' actions use: the arm's plant and settings, its motion planning, its record.

``HandoverArm`` is the part of a controller that outlives a control step and is not state in the
Context: the controller plant (for inverse kinematics), the workspace, the settings, the random
generator of its grasp searches, stopwatches, and the ``HandoverRecord`` the trial reports.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform

from bimanual.designs.signaling.params import HandoverParams
from bimanual.designs.signaling.workspace import HandoverWorkspace
from bimanual.skills.bin_picking import BinPicker, default_reach
from bimanual.skills.controller import Stopwatch, gripper_pose
from bimanual.skills.motion import joint_path_poses
from bimanual.skills.trajectories import KeyframePlan, Move, plan_moves


@dc.dataclass
class HandoverRecord:
    """What one controller reports after a trial (``SignalingControllers.stats``).

    Attributes:
        roles: Its roles, in order (one more after each transfer it was not the last of).
        transfers: Hand-overs it finished.
        opening_estimates: Each estimate of the giver's opening it made as RECEIVER (m; None: too few points).
        failure: The first failure reason it recorded (``bimanual.evaluation.results.FAILURES``).
        failure_time: When (s).
        done_time: When it entered ``done`` (s).
        idle_s: Time spent waiting on the channel (s).
    """

    roles: list[str]
    transfers: int = 0
    opening_estimates: list[float | None] = dc.field(default_factory=list)
    failure: str | None = None
    failure_time: float | None = None
    done_time: float | None = None
    idle_s: float = 0.0


class HandoverArm:
    """One arm's plant, workspace and settings, and the planning both roles share.

    Args:
        workspace: What the arm knows in advance.
        plant: Its controller plant (inverse kinematics).
        rng: Its random generator (grasp sampling).
        params: Its settings.

    ``picker`` is the shared bin-picking skill of its GIVER role (its trace goes in the trial record).
    """

    def __init__(self, workspace: HandoverWorkspace, plant, rng: np.random.Generator, params: HandoverParams):
        self.workspace, self.plant, self.rng, self.params = workspace, plant, rng, params
        self.plant_context = plant.CreateDefaultContext()
        self.grasp_watch, self.plan_watch, self.handover_watch = Stopwatch(), Stopwatch(), Stopwatch()
        self.record = HandoverRecord(roles=[workspace.first_role])
        self.picker = BinPicker(workspace.arm_name, params.pick.picking(params.motion, params.perception.min_object_points),
                                rng, default_reach(plant, params.motion.approach_distance), workspace.own_bin.obstacles)

    def gripper_pose(self, q: np.ndarray) -> RigidTransform:
        """Returns X_WG at joint positions q."""
        return gripper_pose(self.plant, self.plant_context, q)

    def plan(self, X_now: RigidTransform, opening: float, t: float, moves: list[Move],
             carrying: bool = False) -> KeyframePlan:
        """Returns a timed plan of key frames; while carrying, slower and smooth (a jolt swings the object)."""
        with self.plan_watch:
            if carrying:
                motion = self.params.motion
                return plan_moves(X_now, opening, t, moves, motion.carry_speed, motion.carry_angular_speed,
                                  smooth=True)
            return plan_moves(X_now, opening, t, moves)

    def joint_moves(self, q_from: np.ndarray, q_to: np.ndarray, opening: float, label: str,
                    speed: float | None = None) -> list[Move]:
        """Returns key frames along the joint-space line from ``q_from`` to ``q_to``.

        The last one is left out (the caller ends on its exact pose). They are timed by ``speed``
        (rad/s, largest joint; default the RECEIVER's approach ``joint_speed``).
        """
        poses = joint_path_poses(self.plant, q_from, q_to)
        step = float(np.max(np.abs(np.asarray(q_to) - q_from))) / len(poses)
        hold = max(step / (speed or self.params.receiver.approach.joint_speed), 0.05)
        return [Move(f"{label}_{i}", X, opening, hold=hold) for i, X in enumerate(poses[:-1])]

    def count_transfer(self, memory) -> None:
        """Counts a finished hand-over, in its memory and in the record."""
        memory.transfers += 1
        self.record.transfers += 1

    def fail(self, reason: str, t: float) -> None:
        """Records a failure reason (the first one counts)."""
        if self.record.failure is None:
            self.record.failure, self.record.failure_time = reason, t

"""What the single controller reads from its input ports: joints, gripper poses, fingers, bin clouds."""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.perception import PointCloud
from pydrake.systems.framework import Context, LeafSystem

from bimanual.designs.single.joint_plans import approach_turn, wrist_sign
from bimanual.designs.single.layout import Layout
from bimanual.designs.single.modes import SingleArmMemory
from bimanual.designs.single.ownership import given_up_points
from bimanual.skills.bin_picking import seen_whole
from bimanual.skills.controller import CameraView, gripper_pose, region_cloud_from
from bimanual.skills.grasping import flipped_grasp
from bimanual.skills.perception import LookReuse, subset


class Senses:
    """Reads a system's ``<arm>.iiwa_state``, ``<arm>.wsg_state`` and ``<camera>.point_cloud`` inputs.

    Args:
        system: The controller whose input ports these are.
        plants: {arm: its controller plant} (forward and inverse kinematics).
        cameras: {arm: the cameras of its source bin}.
        layout: The layout (each arm's source bin).
        give_up_radius: Points this close to a given-up spot leave the cloud with their object (m).
        headroom: How far above a shared source bin its cloud reaches (m, ``bin_picking.seen_whole``):
            objects piled in it rise above its walls.
        reuse_tolerance: A shared source bin's camera whose points all lie this close (m) to its
            last fitted look's gives that look's cloud back (``perception.LookReuse``); None: off.
    """

    def __init__(self, system: LeafSystem, plants: dict[str, MultibodyPlant], cameras: dict[str, list[CameraView]],
                 layout: Layout, give_up_radius: float, headroom: float = 0.0,
                 reuse_tolerance: float | None = None):
        self._system, self.plants, self._cameras = system, plants, cameras
        self._layout, self._give_up_radius = layout, give_up_radius
        self.reuse = None if reuse_tolerance is None else LookReuse(reuse_tolerance)
        self._source = {arm: seen_whole(view, headroom) if layout.shares(arm) else view for arm, view in layout.source.items()}
        self._plant_contexts = {arm: plant.CreateDefaultContext() for arm, plant in plants.items()}
        self._q7_sign = {arm: wrist_sign(plant, self._plant_contexts[arm]) for arm, plant in plants.items()}

    def q(self, context: Context, arm: str) -> np.ndarray:
        """The arm's measured joint positions."""
        return self._system.GetInputPort(f"{arm}.iiwa_state").Eval(context)[: self.plants[arm].num_positions()]

    def X_WG(self, context: Context, arm: str) -> RigidTransform:
        """The arm's measured gripper pose (forward kinematics)."""
        return gripper_pose(self.plants[arm], self._plant_contexts[arm], self.q(context, arm))

    def wsg(self, context: Context, arm: str) -> np.ndarray:
        """The gripper's [opening, rate]."""
        return self._system.GetInputPort(f"{arm}.wsg_state").Eval(context)

    def commanded(self, context: Context, memory: SingleArmMemory, arm: str, t: float) -> RigidTransform:
        """The pose commanded now (new plans start here, so the command never jumps)."""
        return memory.plan.pose_at(t) if memory.plan is not None else self.X_WG(context, arm)

    def wrist_centered(self, arm: str, X_target: RigidTransform, X_from: RigidTransform, q7: float) -> RigidTransform:
        """Returns X_target or X_target turned half a turn about its approach axis (they grip the
        same way), whichever leaves joint 7 nearer the middle of its range after the slerp from X_from."""
        candidates = (X_target, flipped_grasp(X_target))
        return min(candidates, key=lambda X: abs(q7 + self._q7_sign[arm] * approach_turn(X_from, X)))

    def source_cloud(self, context: Context, memory: SingleArmMemory, arm: str) -> PointCloud:
        """The arm's source bin's cloud, walls removed, minus the objects it gave up on."""
        cameras = self._cameras[arm]
        clouds = [self._system.GetInputPort(f"{c.name}.point_cloud").Eval(context) for c in cameras]
        reuse = self.reuse if self._layout.shares(arm) else None
        cloud = region_cloud_from(clouds, cameras, self._source[arm], reuse=reuse)
        if not memory.picking.given_up:
            return cloud
        return subset(cloud, ~given_up_points(cloud, np.array(memory.picking.given_up), self._give_up_radius))

"""The ``single_joint`` controller: the single controller, its swaps commanded as joint trajectories.

Wiring of one arm (``build``)::

    single_joint_controller ── <arm>.X_WG_desired ──► <arm>.pose_controller ── joint_positions ──┐
                            ── <arm>.use_joint_path ──► use_robot_state                            ▼
                            │                       └─► <arm>.joint_command (JointCommandSelector) ──► <iiwa>.position
                            └─ <arm>.iiwa_position ────────────────────────────▲
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, Context, Diagram, DiagramBuilder

from bimanual.designs.base import ControllerStats
from bimanual.designs.single.controller import (SingleController, SingleControllers, add_arm_wiring,
                                                connect_controller)
from bimanual.designs.single.layout import Layout, layout_for
from bimanual.designs.single.modes import Mode, SingleArmMemory
from bimanual.designs.single_joint.command import JointCommandSelector
from bimanual.designs.single_joint.executed import ExecutedCheck
from bimanual.designs.single_joint.holding import JointPicker
from bimanual.designs.single_joint.params import SingleJointParams
from bimanual.designs.single_joint.placing import JointPlacer
from bimanual.designs.single_joint.plans import JointPathPlan, hold_joints, standing_still
from bimanual.designs.single_joint.scheduler import JointSpaceScheduler
from bimanual.planning.joint_space import BimanualModel
from bimanual.skills.controller import CameraView
from bimanual.skills.trajectories import KeyframePlan
from bimanual.station.scenario import Scenario


class SingleJointController(SingleController):
    """The single controller whose joint moves are planned and commanded in joint space.

    .. pydrake_system::

        name: SingleJointController
        input_ports:
        - <arm>.iiwa_state
        - <arm>.wsg_state
        - <camera>.point_cloud
        output_ports:
        - <arm>.X_WG_desired
        - <arm>.wsg_position
        - <arm>.iiwa_position
        - <arm>.use_joint_path

    ``<arm>.use_joint_path`` is True while the arm's plan is a joint path (``JointPathPlan``), and
    ``<arm>.iiwa_position`` then gives its joints; ``X_WG_desired`` is their gripper pose.

    Attributes:
        joint_params: The design's settings.
        executed: The check of every executed swap.
    """

    def __init__(self, layout: Layout, controller_plants: dict[str, MultibodyPlant],
                 cameras: dict[str, list[CameraView]], rng: np.random.Generator, params: SingleJointParams,
                 model: BimanualModel):
        super().__init__(layout, controller_plants, cameras, rng, params.single, clearance=None)
        self.joint_params = params
        self.executed = ExecutedCheck(params.settle_s, params.tracking_allowance_m, params.executed_floor_m)
        self.picker = JointPicker(layout, params.single, self.senses, self.ownership, rng, self.log,
                                  padding_m=params.held_padding_m, fallback_radius_m=params.held_radius_m,
                                  model=model, check=params.pick_check, planning=params.joint, executed=self.executed,
                                  floor_m=params.start_floor_m)
        self.placer = JointPlacer(layout, params.single, self.senses, self.ownership)
        self.scheduler = JointSpaceScheduler(layout, params, self.senses, self.placer, self.log, self.enter, model,
                                             self.picker.held_object, self.executed,
                                             np.random.default_rng(rng.integers(2**32)))
        plan_only = {self.time_ticket(), self.all_state_ticket()}  # never the inputs: no loop through the station
        for arm in self.arms:
            size = controller_plants[arm].num_positions()
            self.DeclareVectorOutputPort(f"{arm}.iiwa_position", size,
                                         lambda c, out, arm=arm: self._calc_joints(c, out, arm), plan_only)
            self.DeclareAbstractOutputPort(f"{arm}.use_joint_path", lambda: AbstractValue.Make(False),
                                           lambda c, out, arm=arm: out.set_value(self._joint_plan(c, arm) is not None),
                                           plan_only)

    def enter(self, memory: SingleArmMemory, arm: str, mode, t: float, plan: KeyframePlan | None = None,
              why: str = "") -> None:
        """Enters a mode; a new plan that keeps the gripper where a joint path left it (a release, a
        wait) holds the path's last joints instead, so differential IK does not move the links there."""
        if (plan is not None and not isinstance(plan, JointPathPlan) and isinstance(memory.plan, JointPathPlan)
                and standing_still(plan, memory.plan.poses[-1])):
            plan = hold_joints(memory.plan, plan)
        super().enter(memory, arm, mode, t, plan, why)

    def _joint_plan(self, context: Context, arm: str) -> JointPathPlan | None:
        plan = self.memories(context)[arm].plan
        return plan if isinstance(plan, JointPathPlan) else None

    def _calc_joints(self, context: Context, output: BasicVector, arm: str) -> None:
        """The joint path's joints now; zeros without one (the selector then passes differential IK's)."""
        plan = self._joint_plan(context, arm)
        output.SetFromVector(plan.q_at(context.get_time()) if plan is not None else np.zeros(output.size()))

    def step(self, context: Context, memories: dict[str, SingleArmMemory]) -> None:
        """Samples the running swap's executed check, then steps the single controller."""
        self.executed.sample(context.get_time(), {arm: self.senses.q(context, arm) for arm in self.arms},
                             {arm: memory.plan for arm, memory in memories.items()})
        super().step(context, memories)
        self.park_in_the_way(context, memories)

    def park_in_the_way(self, context: Context, memories: dict[str, SingleArmMemory]) -> None:
        """Parks the done arms a waiting pick asked for (``JointPicker.park_requests``) once they
        stand still: the joint transitions wait for every arm, and a choosing arm does not wait."""
        t = context.get_time()
        asked = {arm for arm in self.picker.park_requests if memories[arm].mode is Mode.DONE and memories[arm].plan_done(t)}
        if asked and all(memory.plan_done(t) for memory in memories.values()):
            self.picker.park_requests.clear()
            self.scheduler.park(context, memories, t)


class SingleJointControllers(SingleControllers):
    """The ``single_joint`` controller of a trial, as the runner sees it."""

    def stats(self) -> ControllerStats:
        stats = super().stats()
        controller = self.controller
        controller.executed.finish()
        stats.notes["planner"] = "joint space (KinematicTrajectoryOptimization over both arms' joints)"
        stats.notes["depth"] = None
        stats.notes["joint_space"] = joint_space_notes(controller)
        return stats


def joint_space_notes(controller: SingleJointController) -> dict:
    """Returns the trial's joint-space summary: planning time per swap, validated and executed distances."""
    plans = [p for p in controller.log.plans if "joint_space" in p]
    planning = [p["joint_space"]["planning_s"] for p in plans] + [f["planning_s"] for f in controller.scheduler.failed]
    executed = controller.executed.swaps
    params = controller.joint_params.joint
    return {
        "margin_m": params.margin_m,
        "accepted_at_m": round(params.margin_m - params.tolerance_m, 4),
        "swaps": len(plans),
        "failed_plans": controller.scheduler.failed,
        "planning_s": planning,
        "planning_s_median": float(np.median(planning)) if planning else None,
        "planning_cpu_s": [p["joint_space"]["planning_cpu_s"] for p in plans] + [f["planning_cpu_s"] for f in controller.scheduler.failed],
        "turns": sum(bool(p["joint_space"]["turn_order"]) for p in plans),
        "validated_min_distance_m": min((p["joint_space"]["min_distance_m"] for p in plans), default=None),
        "executed_min_distance_m": min((e["min_distance_m"] for e in executed), default=None),
        "max_tracking_error_m": max((max(e["tracking_error_m"].values(), default=0.0) for e in executed), default=None),
        "executed_ok": all(e["ok"] for e in executed),
        "executed_checked": len(executed),
        "pick_checks": controller.picker.pick_checks,
    }


def build(builder: DiagramBuilder, station: Diagram, scenario: Scenario, spawn, rng: np.random.Generator,
          params: SingleJointParams = SingleJointParams()) -> SingleJointControllers:
    """Adds the ``single_joint`` controller, both arms' pose controllers and command selectors to a trial's builder.

    Args:
        builder: The builder holding the station.
        station: The station.
        scenario: Its scenario (one of ``layout.SCENARIO_ROUTES``).
        spawn: The trial's scene (unused: the controller sees the bins through its cameras).
        rng: The trial's random generator (grasp sampling, the goal search's restarts).
        params: The design's settings.

    Returns:
        The controllers, for the runner.
    """
    # The unfenced layout whatever the schedule (drop-offs toward the bases, as ``single`` checked has
    # them): the paths keep the whole arms apart, so no plan needs the geofence.
    layout = layout_for(station, scenario, dc.replace(params.single, schedule="checked"))
    pose_controllers, cameras, controller_plants = add_arm_wiring(builder, station, scenario, layout)
    controller = builder.AddSystem(SingleJointController(
        layout, controller_plants, cameras, np.random.default_rng(rng.integers(2**32)), params, BimanualModel(scenario)))
    controller.set_name("single_joint_controller")
    for arm, pose_controller in pose_controllers.items():
        config = scenario.arms[arm]
        selector = builder.AddNamedSystem(f"{arm}.joint_command", JointCommandSelector(controller_plants[arm].num_positions()))
        builder.Disconnect(pose_controller.GetOutputPort("joint_positions"), station.GetInputPort(f"{config.iiwa}.position"))
        builder.Connect(pose_controller.GetOutputPort("joint_positions"), selector.GetInputPort("diff_ik.joint_positions"))
        builder.Connect(controller.GetOutputPort(f"{arm}.iiwa_position"), selector.GetInputPort("planned.joint_positions"))
        builder.Connect(controller.GetOutputPort(f"{arm}.use_joint_path"), selector.GetInputPort("use_planned"))
        builder.Connect(controller.GetOutputPort(f"{arm}.use_joint_path"), pose_controller.GetInputPort("use_robot_state"))
        builder.Connect(selector.GetOutputPort("iiwa.position"), station.GetInputPort(f"{config.iiwa}.position"))
    connect_controller(builder, station, scenario, controller, pose_controllers, cameras)
    return SingleJointControllers(controller)

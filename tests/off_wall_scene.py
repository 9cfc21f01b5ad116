"""A scripted scene for the drag off a wall: an object lying against ``shared_bin``'s far wall, the
picking skill's search from the bin's cloud, the arm's drag in Drake's contact, a second search and
the pick-and-lift (``lift_trial.execute_lift``)."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from bimanual.evaluation.lift_trial import LiftResult, bin_grasp_inputs, execute_lift
from bimanual.skills.bin_picking import BinPicker, PickingParams, PickState, default_reach
from bimanual.skills.grasping import ExtentParams, GraspParams, open_gripper
from bimanual.skills.motion import (add_gripper_trajectory_source, add_pose_controller, add_pose_trajectory_source,
                                    check_reachable, gripper_pose)
from bimanual.skills.off_wall import OffWallParams, drag_plan
from bimanual.skills.trajectories import KeyframePlan
from bimanual.station.builder import connect_constant_commands, default_commands, make_station, station_plant
from bimanual.station.spawning import ObjectScene, object_bounds, object_scene

FAR_WALL_X = 0.675  # m, the inner face of shared_bin's source bin's far wall


@dc.dataclass
class DragResult:
    """What the scene gave: the first search's reason, whether it dragged, how the object moved, the
    second search and the lift."""

    first_why: str
    dragged: bool
    moved_m: np.ndarray
    grasp_found: bool
    lift: LiftResult


def run_plan(scene: ObjectScene, arm: str, plan: KeyframePlan, settle_s: float = 0.5) -> ObjectScene:
    """Runs an arm's gripper plan on a copy of the scene's state; returns the scene after it."""
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scene.scenario))
    controller = add_pose_controller(builder, station, scene.scenario, arm)
    add_pose_trajectory_source(builder, controller, plan.pose_trajectory())
    add_gripper_trajectory_source(builder, station, scene.scenario, arm, plan.gripper_trajectory())
    defaults = default_commands(station, scene.scenario)
    connect_constant_commands(builder, station, {k: v for k, v in defaults.items()
                                                 if not builder.IsConnectedOrExported(station.GetInputPort(k))})
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant = station_plant(station)
    plant.SetPositionsAndVelocities(plant.GetMyMutableContextFromRoot(context),
                                    scene.plant.GetPositionsAndVelocities(scene.plant_context))
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(plan.end_time + settle_s)
    return ObjectScene(scene.scenario, station, diagram, simulator, scene.instance, scene.region_name, scene.X_WO_placed)


def arm_state(scene: ObjectScene, arm: str) -> tuple[np.ndarray, RigidTransform]:
    """Returns the arm's joints and gripper pose in the scene."""
    config = scene.scenario.arms[arm]
    q = scene.plant.GetPositions(scene.plant_context, scene.plant.GetModelInstanceByName(config.iiwa))
    return q, gripper_pose(scene.plant, scene.plant_context, config)


def drag_then_lift(object_name: str, arm: str = "left", y: float = 0.12) -> DragResult:
    """Lays the object flat against the far wall, searches (one search before giving up), drags,
    searches again and lifts."""
    half = 0.5 * (object_bounds(object_name)[1] - object_bounds(object_name)[0])
    X_WO = RigidTransform([FAR_WALL_X - half[0] - 0.003, y, 0.015 + half[2] + 0.002])
    scene = object_scene(object_name, np.random.default_rng(0), "shared_bin", "bin_source", X_WO=X_WO)
    cloud, walls = bin_grasp_inputs(scene)
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scene.scenario))
    plant = add_pose_controller(builder, station, scene.scenario, arm).controller_plant()

    def admit(poses, q):
        for X_WG in poses:
            result = check_reachable(plant, X_WG, q)
            if not result:
                return None, "unreachable"
            q = result.q
        return poses, ""

    params = PickingParams(max_grasp_searches=1, off_wall=OffWallParams(), grasp=GraspParams(extent=ExtentParams()))
    picker = BinPicker(arm, params, np.random.default_rng(1), default_reach(plant), walls, open_gripper(),
                       admit_off_wall=admit)
    q, X_now = arm_state(scene, arm)
    first = picker.choose(cloud, None, q, X_now, 1.0, PickState())
    if first.off_wall is None:
        return DragResult(first.why, False, np.zeros(3), False, LiftResult(object_name, None, reason="not dragged"))
    after = run_plan(scene, arm, drag_plan(first.off_wall, X_now, 0.0, 0.5, params.off_wall))
    moved = after.X_WO().translation() - scene.X_WO().translation()
    q, X_now = arm_state(after, arm)
    second = picker.choose(bin_grasp_inputs(after)[0], None, q, X_now, 2.0, first.state)
    lift = execute_lift(after, second.grasp, arm) if second.X_WG is not None else LiftResult(object_name, None)
    return DragResult(first.why, True, moved, second.X_WG is not None, lift)

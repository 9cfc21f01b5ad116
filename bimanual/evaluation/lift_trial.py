"""The pick-and-lift trial: an object settles in a bin, the arm picks it up and lifts it.

``lift_trial`` is the bin grasp's end-to-end check: an object settles at a seeded pose in a
bin (``spawning.object_scene``), the bin's cameras give the cloud, ``grasping.select_grasp``
chooses, and the arm's pose controller (``bimanual.skills.motion``) goes above the bin, to the
pre-grasp and the grasp, closes, lifts slowly and holds. ``benchmarks/grasp_success.py`` runs it
over objects and seeds.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder

from bimanual.skills.grasping import GraspResult, object_between_fingers, open_gripper, select_grasp
from bimanual.skills.motion import (
    add_gripper_trajectory_source,
    add_pose_controller,
    add_pose_trajectory_source,
    gripper_pose,
)
from bimanual.skills.perception import region_cloud, region_model_boxes
from bimanual.skills.picking import ABOVE_BIN_HEIGHT, LIFT_SPEED, reachable_grasp
from bimanual.skills.trajectories import (
    GRIP_DURATION,
    WSG_CLOSED,
    WSG_OPEN,
    KeyframePlan,
    Move,
    backed_off,
    plan_moves,
    raised,
)
from bimanual.station.builder import connect_constant_commands, default_commands, make_station, region_pose, station_plant
from bimanual.station.geometry import Box
from bimanual.station.scenario import Scenario
from bimanual.station.spawning import ObjectScene, object_body, object_box, object_name_of, object_scene
from bimanual.station.visualization import simulate_and_record


@dc.dataclass
class LiftResult:
    """The outcome of one pick-and-lift trial (``lift_trial``).

    Attributes:
        object_name: The object.
        seed: The trial's seed (object pose and grasp sampling), if any.
        success: The object rose at least ``min_rise`` and is still between the fingers.
        rise: How far the object's origin rose (m).
        between_fingers: The object's box reaches between the pads at the end.
        grasp: The grasp selection's result.
        X_WG: The grasp pose executed (None if none).
        reason: Why it failed ("" on success).
        sim_time: Simulated time of the execution (s).
    """

    object_name: str
    seed: int | None
    success: bool = False
    rise: float = 0.0
    between_fingers: bool = False
    grasp: GraspResult | None = None
    X_WG: RigidTransform | None = None
    reason: str = ""
    sim_time: float = 0.0


@dc.dataclass
class LiftExecution:
    """A diagram ready to execute a grasp and lift: station, arm controller, trajectories.

    Attributes:
        diagram: The root diagram.
        context: Its context, holding the settled scene's plant state.
        station: The station inside ``diagram``.
        plan: The gripper's key frames (``grasp_and_lift_plan``).
        X_WG: The grasp pose executed.
    """

    diagram: Diagram
    context: Context
    station: Diagram
    plan: KeyframePlan
    X_WG: RigidTransform


def grasp_and_lift_plan(
    X_WG_start: RigidTransform,
    X_WG_grasp: RigidTransform,
    lift_height: float = 0.1,
    hold_s: float = 1.0,
    approach_distance: float = 0.1,
    p_W_above: np.ndarray | None = None,
) -> KeyframePlan:
    """Returns the key frames: (above,) pre-grasp, grasp, close, lift straight up, hold.

    Args:
        X_WG_start: The gripper's pose now.
        X_WG_grasp: The grasp pose.
        lift_height: How far to lift (m).
        hold_s: How long to hold the object up (s).
        approach_distance: Pre-grasp distance back along -G_y (m).
        p_W_above: If given, the gripper first goes here (e.g. above the bin), already turned
            to the grasp's orientation.

    Returns:
        The plan, key frames labelled start, (above,) pre_grasp, grasp, close, lift, hold.
    """
    lift = raised(X_WG_grasp, X_WG_grasp.translation()[2] + lift_height)
    above = [] if p_W_above is None else [Move("above", RigidTransform(X_WG_grasp.rotation(), p_W_above), WSG_OPEN)]
    moves = above + [
        Move("pre_grasp", backed_off(X_WG_grasp, approach_distance), WSG_OPEN),
        Move("grasp", X_WG_grasp, WSG_OPEN),
        Move("close", X_WG_grasp, WSG_CLOSED, GRIP_DURATION),
        Move("lift", lift, WSG_CLOSED, lift_height / LIFT_SPEED),
        Move("hold", lift, WSG_CLOSED, hold_s),
    ]
    return plan_moves(X_WG_start, WSG_OPEN, 0.0, moves)


def build_lift_execution(
    scene: ObjectScene,
    arm_name: str,
    grasp: GraspResult,
    lift_height: float = 0.1,
    hold_s: float = 1.0,
    meshcat: Meshcat | None = None,
) -> LiftExecution | None:
    """Builds a diagram whose arm executes a grasp on a settled scene and lifts.

    A new station of the scene's scenario gets the arm's pose controller fed by the plan's
    pose trajectory, the gripper fed by its opening trajectory, and every other input held
    at its default; its context starts from the scene's current plant state.

    Args:
        scene: The settled scene the grasp was chosen in.
        arm_name: The arm that picks.
        grasp: The grasp selection's result.
        lift_height: How far to lift (m).
        hold_s: How long to hold (s).
        meshcat: If given, the station draws to it.

    Returns:
        The execution, or None if no candidate grasp is reachable.
    """
    arm = scene.scenario.arms[arm_name]
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scene.scenario, meshcat=meshcat))
    controller = add_pose_controller(builder, station, scene.scenario, arm_name)
    X_WG_start = gripper_pose(scene.plant, scene.plant_context, arm)
    q_start = scene.plant.GetPositions(scene.plant_context, scene.plant.GetModelInstanceByName(arm.iiwa))
    X_WG = reachable_grasp(grasp, controller.controller_plant(), q_start, X_WG_start)
    if X_WG is None:
        return None
    region = scene.scenario.regions[scene.region_name]
    X_WR = region_pose(scene.plant, scene.plant_context, region)
    p_W_above = X_WR.multiply(np.asarray(region.center)) + [0.0, 0.0, ABOVE_BIN_HEIGHT]
    plan = grasp_and_lift_plan(X_WG_start, X_WG, lift_height, hold_s, p_W_above=p_W_above)
    add_pose_trajectory_source(builder, controller, plan.pose_trajectory())
    add_gripper_trajectory_source(builder, station, scene.scenario, arm_name, plan.gripper_trajectory())
    defaults = default_commands(station, scene.scenario)
    unconnected = {k: v for k, v in defaults.items() if not builder.IsConnectedOrExported(station.GetInputPort(k))}
    connect_constant_commands(builder, station, unconnected)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant = station_plant(station)
    plant.SetPositionsAndVelocities(
        plant.GetMyMutableContextFromRoot(context), scene.plant.GetPositionsAndVelocities(scene.plant_context)
    )
    return LiftExecution(diagram, context, station, plan, X_WG)


def lift_trial(
    object_name: str,
    seed: int,
    scenario: Scenario | str = "handover",
    arm_name: str = "left",
    region_name: str = "bin_left",
    lift_height: float = 0.1,
    min_rise: float = 0.09,
    hold_s: float = 1.0,
    meshcat: Meshcat | None = None,
) -> LiftResult:
    """Places an object in a bin, looks, selects a grasp, and picks it up with the arm.

    The object settles at a seeded random pose (``spawning.object_scene``); the region's
    cameras give the cloud (``region_cloud``, bin removed); ``select_grasp`` chooses (the
    cheapest reachable candidate); the arm's pose controller (``bimanual.skills.motion``) goes to the
    pre-grasp and grasp poses, the gripper closes, the arm lifts ``lift_height`` and holds.

    Args:
        object_name: One of ``bimanual.station.models.OBJECTS``.
        seed: Seeds the object's pose and the grasp sampling.
        scenario: A scenario or its name.
        arm_name: The arm that picks.
        region_name: The bin the object lies in.
        lift_height: Commanded lift (m).
        min_rise: Rise counted as a success (m).
        hold_s: Hold time at the top (s).
        meshcat: If given, the execution is drawn and recorded (``simulate_and_record``).

    Returns:
        The trial's ``LiftResult``.
    """
    rng = np.random.default_rng(seed)
    scene = object_scene(object_name, rng, scenario, region_name)
    result = execute_lift(scene, select_bin_grasp(scene, rng), arm_name, lift_height, min_rise, hold_s, meshcat)
    result.seed = seed
    return result


def execute_lift(
    scene: ObjectScene,
    grasp: GraspResult,
    arm_name: str = "left",
    lift_height: float = 0.1,
    min_rise: float = 0.09,
    hold_s: float = 1.0,
    meshcat: Meshcat | None = None,
) -> LiftResult:
    """Executes a grasp on a settled scene with the arm, lifts, holds, and judges the lift.

    Args:
        scene: The settled scene the grasp was chosen in.
        grasp: The grasp selection's result (its cheapest reachable candidate is executed).
        arm_name: The arm that picks.
        lift_height: Commanded lift (m).
        min_rise: Rise counted as a success (m).
        hold_s: Hold time at the top (s).
        meshcat: If given, the execution is drawn and recorded (``simulate_and_record``).

    Returns:
        The ``LiftResult`` (its ``seed`` is None).
    """
    object_name = object_name_of(scene.scenario, scene.instance)
    result = LiftResult(object_name, None, grasp=grasp)
    if not grasp.found:
        result.reason = f"no grasp: {grasp.reason}"
        return result
    execution = build_lift_execution(scene, arm_name, grasp, lift_height, hold_s, meshcat)
    if execution is None:
        result.reason = "no candidate grasp is reachable"
        return result
    z_start = scene.X_WO().translation()[2]
    simulator = run_execution(execution, meshcat)
    plant = station_plant(execution.station)
    plant_context = plant.GetMyContextFromRoot(simulator.get_context())
    X_WO = object_body(plant, scene.instance).EvalPoseInWorld(plant_context)
    X_WG_now = gripper_pose(plant, plant_context, scene.scenario.arms[arm_name])
    result.X_WG, result.sim_time = execution.X_WG, execution.plan.end_time
    result.rise = float(X_WO.translation()[2] - z_start)
    result.between_fingers = object_between_fingers(X_WG_now, object_box(object_name, X_WO))
    result.success = result.rise >= min_rise and result.between_fingers
    if not result.success:
        result.reason = f"the object rose {result.rise:.3f} m; between the fingers: {result.between_fingers}"
    return result


def bin_grasp_inputs(scene: ObjectScene) -> tuple[PointCloud, list[Box]]:
    """Returns what a bin pick plans on: the bin's cloud without the bin, and the bin's boxes.

    Args:
        scene: A settled scene.
    """
    cloud = region_cloud(scene.station, scene.station_context, scene.scenario, scene.region_name, remove_walls=True)
    region = scene.scenario.regions[scene.region_name]
    return cloud, region_model_boxes(scene.station, scene.station_context, region)


def select_bin_grasp(scene: ObjectScene, rng: np.random.Generator, num_candidates: int = 100) -> GraspResult:
    """Selects a grasp on the object in a scene's bin (``bin_grasp_inputs``, ``open_gripper``).

    Args:
        scene: The settled scene.
        rng: Random generator.
        num_candidates: Points to sample.
    """
    cloud, walls = bin_grasp_inputs(scene)
    return select_grasp(cloud, rng, num_candidates, obstacles=walls, gripper=open_gripper())


def run_execution(execution: LiftExecution, meshcat: Meshcat | None = None) -> Simulator:
    """Simulates an execution to its plan's end (recorded to ``meshcat`` if given).

    Returns:
        The simulator, its context at the end.
    """
    duration = execution.plan.end_time
    if meshcat is not None:
        return simulate_and_record(execution.diagram, meshcat, duration, execution.context)
    simulator = Simulator(execution.diagram, execution.context)
    simulator.AdvanceTo(duration)
    return simulator

"""The dual-iiwa station: a Drake Diagram built from a scenario with pydrake's own parts.

``make_station(scenario)`` returns a Diagram that holds a ``MultibodyPlant`` named ``plant``
and exports ports named ``<instance>.<signal>``:

    inputs   iiwa_left.position, wsg_left.position, wsg_left.force_limit (and right twins)
    outputs  iiwa_left.position_commanded, .position_measured, .velocity_estimated,
             .state_estimated, .torque_commanded, .torque_measured, .torque_external,
             wsg_left.state_measured, wsg_left.force_measured,
             <camera>.rgb_image, <camera>.depth_image, <camera>.point_cloud (world frame),
             <camera>.depth_point_cloud (world frame, XYZ only: renders no colour image),
             body_poses, query_object, contact_results, plant_state

The gripper force limit has a default (``SchunkWsgPositionController``'s), so a station whose
position inputs alone are connected simulates.
"""

from __future__ import annotations

import copy
import warnings
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role, SceneGraph
from pydrake.lcm import DrakeLcm
from pydrake.manipulation import (
    MakeMultibodyStateToWsgStateSystem,
    SchunkWsgPositionController,
    SimIiwaDriver,
)
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import GetScopedFrameByName
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.perception import BaseField, DepthImageToPointCloud
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.lcm import LcmBuses
from pydrake.systems.primitives import ConstantVectorSource, SharedPointerSystem
from pydrake.systems.sensors import ApplyCameraConfig, CameraConfig, PixelType, RgbdSensor

from bimanual.station.iiwa_driver import DiscreteIiwaDriver
from bimanual.station.model_loading import add_model, process_directives
from bimanual.station.models import make_parser, resolve_model_uri, use_canonical_models
from bimanual.station.render_scene import add_render_scene, camera_in_world
from bimanual.station.scenario import ArmConfig, Region, Scenario, ScenarioError, load_scenario, region_corners

IIWA_LINK_BASE = "iiwa_link_0"
IIWA_LINK_FLANGE = "iiwa_link_7"
WSG_BODY = "body"


def make_station(
    scenario: Scenario | str | Path,
    meshcat: Meshcat | None = None,
    canonical: bool | None = None,
    drake_models: str | Path | None = None,
) -> Diagram:
    """Builds the station Diagram for a scenario.

    Args:
        scenario: A ``Scenario``, a scenario name or a path to a scenario file.
        meshcat: If given, a MeshcatVisualizer (illustration geometry) is added.
        canonical: Load Drake's canonical models instead of the bundled ones (default: the
            ``BIMANUAL_CANONICAL_MODELS`` environment variable, else False).
        drake_models: A local copy of Drake's ``drake_models`` package (canonical mode).

    Returns:
        The station Diagram, named ``station_<scenario name>``.
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    canonical = use_canonical_models(canonical)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    parser = make_parser(plant, canonical=canonical, drake_models=drake_models)
    try:
        process_directives(_with_model_uris(scenario, canonical), plant, parser)
    except Exception as e:
        raise ScenarioError(f"scenario '{scenario.name}': the directives failed to load: {e}") from e
    plant.Finalize()

    for arm in scenario.arms.values():
        add_iiwa_driver(builder, plant, arm, scenario, canonical, drake_models)
        add_wsg_driver(builder, plant, arm)
    lcm_buses = LcmBuses()
    lcm_buses.Add("default", DrakeLcm(LcmBuses.kLcmUrlMemqNull))  # cameras publish nowhere
    if scenario.cameras:
        render_graph = add_render_scene(builder, plant, scene_graph)
        plant_context = plant.CreateDefaultContext()
        for camera in scenario.cameras:
            add_camera(builder, camera_in_world(camera, plant, plant_context), lcm_buses, plant, render_graph)
            _warn_if_regions_cut(scenario, camera, plant, plant_context)

    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    builder.ExportOutput(plant.get_state_output_port(), "plant_state")
    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
        )
    station = builder.Build()
    station.set_name(f"station_{scenario.name}")
    return station


def _with_model_uris(scenario: Scenario, canonical: bool) -> list:
    """Returns the scenario's directives with model files mapped for the model mode."""
    directives = []
    for directive in scenario.directives:
        if directive.add_model and canonical:
            directive = _copy_directive(directive)
            directive.add_model.file = resolve_model_uri(directive.add_model.file, canonical)
        directives.append(directive)
    return directives


def _copy_directive(directive):
    """Returns a deep copy of a ModelDirective (pydrake's bound types support it)."""
    return copy.deepcopy(directive)


def add_iiwa_driver(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    arm: ArmConfig,
    scenario: Scenario,
    canonical: bool,
    drake_models: str | Path | None,
) -> DiscreteIiwaDriver:
    """Adds one arm's iiwa driver and exports its ports as ``<iiwa>.<port>``.

    The driver is pydrake's ``SimIiwaDriver`` (position control, as on the real iiwa) with its
    PID integral and external-torque filter updated at the plant's time step
    (``DiscreteIiwaDriver``): the station then has no continuous state, and the Simulator steps
    from event to event with no integrator in between. Measured on a whole hand-over trial, its
    simulation takes 0.62 of the CPU time it takes with ``SimIiwaDriver`` under Drake's default
    integrator, and 0.67 of it under fixed-step explicit Euler (``benchmarks/physics_cost.py``;
    ``benchmarks/RESULTS.md``, *Trial speed*).

    Args:
        builder: The station's builder (the plant is already finalized).
        plant: The station's plant.
        arm: Which instances form the arm, and the driver settings.
        scenario: The scenario (for the arm's model file).
        canonical: Whether canonical models are loaded (for the controller plant's model).
        drake_models: Local drake_models path in canonical mode.

    Returns:
        The driver system.
    """
    iiwa = plant.GetModelInstanceByName(arm.iiwa)
    controller_plant = make_controller_plant(plant, arm, scenario, canonical, drake_models)
    SharedPointerSystem.AddToBuilder(builder, controller_plant)  # the diagram keeps it alive
    try:
        driver = DiscreteIiwaDriver(controller_plant, plant.time_step(), arm.driver.ext_joint_filter_tau,
                                    arm.driver.desired_kp_gains)
    except ValueError as e:
        raise ScenarioError(f"scenario '{scenario.name}': arms: {arm.iiwa}.driver: {e}") from None
    builder.AddNamedSystem(f"{arm.iiwa}.driver", driver)
    builder.Connect(plant.get_state_output_port(iiwa), driver.GetInputPort("state"))
    builder.Connect(plant.get_generalized_contact_forces_output_port(iiwa),
                    driver.GetInputPort("generalized_contact_forces"))
    builder.Connect(driver.GetOutputPort("actuation"), plant.get_actuation_input_port(iiwa))
    builder.ExportInput(driver.GetInputPort("position"), f"{arm.iiwa}.position")
    for i in range(driver.num_output_ports()):
        port = driver.get_output_port(i)
        builder.ExportOutput(port, f"{arm.iiwa}.{port.get_name()}")
    return driver



def add_sim_iiwa_driver(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    arm: ArmConfig,
    scenario: Scenario,
    canonical: bool,
    drake_models: str | Path | None,
):
    """Adds pydrake's own ``SimIiwaDriver`` (continuous PID integral and torque filter) with the ports
    ``add_iiwa_driver`` exports: the reference the discrete driver is measured and tested against.

    Args and Returns: as ``add_iiwa_driver``.
    """
    controller_plant = make_controller_plant(plant, arm, scenario, canonical, drake_models)
    SharedPointerSystem.AddToBuilder(builder, controller_plant)  # the diagram keeps it alive
    driver = SimIiwaDriver.AddToBuilder(builder, plant, plant.GetModelInstanceByName(arm.iiwa), arm.driver,
                                        controller_plant)
    builder.ExportInput(driver.GetInputPort("position"), f"{arm.iiwa}.position")
    for i in range(driver.num_output_ports()):
        builder.ExportOutput(driver.get_output_port(i), f"{arm.iiwa}.{driver.get_output_port(i).get_name()}")
    return driver

def make_controller_plant(
    plant: MultibodyPlant,
    arm: ArmConfig,
    scenario: Scenario,
    canonical: bool,
    drake_models: str | Path | None,
) -> MultibodyPlant:
    """Builds the 7-dof plant the arm's driver and motion planning use.

    The iiwa is welded at its base pose in the station's world, so world-frame targets are
    right, and the gripper is one rigid body with the gripper's composite inertia.

    Args:
        plant: The station's (finalized) plant.
        arm: The arm's instances.
        scenario: The scenario (for the iiwa's model file).
        canonical: Whether canonical models are loaded.
        drake_models: Local drake_models path in canonical mode.

    Returns:
        A finalized continuous MultibodyPlant with one model instance, ``arm.iiwa``.
    """
    context = plant.CreateDefaultContext()
    iiwa = plant.GetModelInstanceByName(arm.iiwa)
    wsg = plant.GetModelInstanceByName(arm.wsg)
    base = plant.GetFrameByName(IIWA_LINK_BASE, iiwa)
    flange = plant.GetFrameByName(IIWA_LINK_FLANGE, iiwa)
    gripper = plant.GetFrameByName(WSG_BODY, wsg)
    X_WB = base.CalcPoseInWorld(context)
    X_7G = plant.CalcRelativeTransform(context, flange, gripper)
    M_GGo_G = plant.CalcSpatialInertia(context, gripper, plant.GetBodyIndices(wsg))

    controller_plant = MultibodyPlant(time_step=0.0)
    parser = make_parser(controller_plant, canonical=canonical, drake_models=drake_models)
    parser.SetAutoRenaming(True)
    uri = resolve_model_uri(scenario.model_files()[arm.iiwa], canonical)
    instance = add_model(parser, uri, arm.iiwa)
    controller_plant.WeldFrames(
        controller_plant.world_frame(), controller_plant.GetFrameByName(IIWA_LINK_BASE, instance), X_WB
    )
    hand = controller_plant.AddRigidBody(f"{arm.wsg}_lumped", instance, M_GGo_G)
    controller_plant.WeldFrames(
        controller_plant.GetFrameByName(IIWA_LINK_FLANGE, instance), hand.body_frame(), X_7G
    )
    controller_plant.Finalize()
    return controller_plant


def add_wsg_driver(builder: DiagramBuilder, plant: MultibodyPlant, arm: ArmConfig) -> SchunkWsgPositionController:
    """Adds pydrake's SchunkWsgPositionController for one gripper and exports its ports.

    The controller takes the arm's ``wsg_driver`` gains, not its own default kp = 200 N/m: that
    squeezes with only 200 N/m times the fingers' opening when commanded closed (6.6 N on a
    sugar box, 3.3 cm between the fingers), too little for a box to stay put in the grip.

    Exports ``<wsg>.position`` (desired finger opening, m), ``<wsg>.force_limit`` (optional,
    N), ``<wsg>.state_measured`` ([opening, opening rate]) and ``<wsg>.force_measured``.

    Returns:
        The controller system.
    """
    wsg = plant.GetModelInstanceByName(arm.wsg)
    kp, _, kd = arm.wsg_driver.pid_gains
    controller = builder.AddSystem(
        SchunkWsgPositionController(kp_command=kp, kd_command=kd, default_force_limit=arm.wsg_force_limit))
    controller.set_name(f"{arm.wsg}.controller")
    builder.Connect(plant.get_state_output_port(wsg), controller.GetInputPort("state"))
    builder.Connect(controller.GetOutputPort("generalized_force"), plant.get_actuation_input_port(wsg))
    builder.ExportInput(controller.GetInputPort("desired_position"), f"{arm.wsg}.position")
    builder.ExportInput(controller.GetInputPort("force_limit"), f"{arm.wsg}.force_limit")
    to_wsg_state = builder.AddSystem(MakeMultibodyStateToWsgStateSystem())
    to_wsg_state.set_name(f"{arm.wsg}.state_to_width")
    builder.Connect(plant.get_state_output_port(wsg), to_wsg_state.get_input_port())
    builder.ExportOutput(to_wsg_state.get_output_port(), f"{arm.wsg}.state_measured")
    builder.ExportOutput(controller.GetOutputPort("grip_force"), f"{arm.wsg}.force_measured")
    return controller


def add_camera(builder: DiagramBuilder, camera: CameraConfig, lcm_buses: LcmBuses,
               plant: MultibodyPlant | None = None, render_graph: SceneGraph | None = None) -> RgbdSensor:
    """Adds an RGB-D camera (ApplyCameraConfig) and its world-frame point clouds.

    The station's cameras render from ``render_graph`` (``station.render_scene``), posed in the
    world frame (``camera_in_world``); ``plant`` resolves the camera's base frame.

    Exports ``<camera>.rgb_image``, ``<camera>.depth_image``, ``<camera>.point_cloud`` (XYZ and
    RGB, in the world frame) and ``<camera>.depth_point_cloud`` (the same points, XYZ only). A
    camera renders only the images an evaluated output needs: a controller that uses no colour
    reads ``depth_point_cloud`` and the colour image is never rendered.

    Returns:
        The RgbdSensor.
    """
    ApplyCameraConfig(config=camera, builder=builder, lcm_buses=lcm_buses, plant=plant, scene_graph=render_graph)
    sensor = builder.GetSubsystemByName(f"rgbd_sensor_{camera.name}")
    builder.ExportOutput(sensor.color_image_output_port(), f"{camera.name}.rgb_image")
    builder.ExportOutput(sensor.depth_image_32F_output_port(), f"{camera.name}.depth_image")
    intrinsics = sensor.default_depth_render_camera().core().intrinsics()
    for port_name, colour in (("point_cloud", True), ("depth_point_cloud", False)):
        fields = BaseField.kXYZs | BaseField.kRGBs if colour else BaseField.kXYZs
        to_cloud = builder.AddSystem(DepthImageToPointCloud(camera_info=intrinsics, pixel_type=PixelType.kDepth32F,
                                                            fields=fields))
        to_cloud.set_name(f"{camera.name}.to_{port_name}")
        builder.Connect(sensor.depth_image_32F_output_port(), to_cloud.depth_image_input_port())
        if colour:
            builder.Connect(sensor.color_image_output_port(), to_cloud.color_image_input_port())
        builder.Connect(sensor.body_pose_in_world_output_port(), to_cloud.camera_pose_input_port())
        builder.ExportOutput(to_cloud.point_cloud_output_port(), f"{camera.name}.{port_name}")
    return sensor


def station_plant(station: Diagram) -> MultibodyPlant:
    """Returns the station's MultibodyPlant (the subsystem named ``plant``)."""
    return station.GetSubsystemByName("plant")


def default_commands(station: Diagram, scenario: Scenario) -> dict[str, np.ndarray]:
    """Returns the commands that hold every arm and gripper at its default.

    Args:
        station: A station built from ``scenario``.
        scenario: The scenario.

    Returns:
        {input port name: value}: ``<iiwa>.position`` = the plant's default joint positions,
        ``<wsg>.position`` = the default finger opening (right minus left finger position).
    """
    plant = station_plant(station)
    commands = {}
    for arm in scenario.arms.values():
        iiwa = plant.GetModelInstanceByName(arm.iiwa)
        commands[f"{arm.iiwa}.position"] = plant.GetDefaultPositions(iiwa)
        commands[f"{arm.wsg}.position"] = np.array([default_wsg_opening(plant, arm)])
    return commands


def default_wsg_opening(plant: MultibodyPlant, arm: ArmConfig) -> float:
    """Returns the gripper's default finger opening (m): right minus left finger position."""
    wsg = plant.GetModelInstanceByName(arm.wsg)
    q_left = plant.GetJointByName("left_finger_sliding_joint", wsg).default_positions()[0]
    q_right = plant.GetJointByName("right_finger_sliding_joint", wsg).default_positions()[0]
    return q_right - q_left


def connect_constant_commands(
    builder: DiagramBuilder, station: Diagram, commands: dict[str, np.ndarray]
) -> None:
    """Feeds each named station input a constant (e.g. ``default_commands``).

    Args:
        builder: The builder the station was added to.
        station: The station system.
        commands: {input port name: constant value}.
    """
    for port_name, value in commands.items():
        source = builder.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float)))
        source.set_name(f"{port_name}.constant")
        builder.Connect(source.get_output_port(), station.GetInputPort(port_name))


def regions_outside_image(scenario: Scenario, camera: CameraConfig, plant: MultibodyPlant,
                          plant_context: Context) -> list[str]:
    """Returns the regions watched by a camera whose box does not project wholly into its image.

    A region's cloud holds only what its cameras see: a camera whose image (or window of its full
    image, ``camera_window``) misses part of the box cuts the region's cloud short.

    Args:
        scenario: The scenario (its regions list their cameras).
        camera: One of its cameras.
        plant: The station's plant.
        plant_context: A context of the plant (the cameras and the regions' frames are welded).
    """
    intrinsics = camera.MakeCameras()[1].core().intrinsics()
    cut = []
    for name, region in scenario.regions.items():
        if camera.name not in region.cameras:
            continue
        p_CK = region_corners_in_camera(camera, region, plant, plant_context)
        z = np.where(p_CK[2] > 0.0, p_CK[2], np.nan)  # a corner behind the camera counts as outside
        u = intrinsics.focal_x() * p_CK[0] / z + intrinsics.center_x()
        v = intrinsics.focal_y() * p_CK[1] / z + intrinsics.center_y()
        inside = (u >= -0.5) & (u <= intrinsics.width() - 0.5) & (v >= -0.5) & (v <= intrinsics.height() - 0.5)
        if not np.all(inside):
            cut.append(name)
    return cut


def region_corners_in_camera(camera: CameraConfig, region: Region, plant: MultibodyPlant,
                             plant_context: Context) -> np.ndarray:
    """Returns a region's 8 corners in a camera's optical frame (+z forward), shape (3, 8).

    Args:
        camera: The camera (welded: ``camera_in_world``).
        region: The region.
        plant: The station's plant.
        plant_context: A context of the plant.
    """
    posed = camera_in_world(camera, plant, plant_context)
    X_WC = posed.X_PB.GetDeterministicValue().multiply(posed.X_BD.GetDeterministicValue())
    return X_WC.inverse().multiply(region_pose(plant, plant_context, region).multiply(region_corners(region).T))


def _warn_if_regions_cut(scenario: Scenario, camera: CameraConfig, plant: MultibodyPlant, plant_context: Context) -> None:
    """Warns, naming the camera and regions, if the camera's image misses part of a region it watches."""
    cut = regions_outside_image(scenario, camera, plant, plant_context)
    if cut:
        warnings.warn(f"scenario '{scenario.name}': camera '{camera.name}' sees only part of region(s) "
                      f"{', '.join(cut)}, so their clouds are cut short; after moving a camera or a region, print "
                      "its window with `python -m bimanual.station.camera_window SCENARIO WIDTH HEIGHT`",
                      stacklevel=3)


def region_pose(plant: MultibodyPlant, plant_context: Context, region: Region) -> RigidTransform:
    """Returns X_WR, the world pose of the frame a region's box is expressed in."""
    if region.frame == "world":
        return RigidTransform()
    return GetScopedFrameByName(plant, region.frame).CalcPoseInWorld(plant_context)


def base_pose(plant: MultibodyPlant, arm: ArmConfig) -> RigidTransform:
    """Returns X_WB, the world pose of an arm's base link (welded, so context-free)."""
    context = plant.CreateDefaultContext()
    iiwa = plant.GetModelInstanceByName(arm.iiwa)
    return plant.GetFrameByName(IIWA_LINK_BASE, iiwa).CalcPoseInWorld(context)

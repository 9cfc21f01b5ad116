"""Design 2, ``signaling``: separate controllers with a communication channel (paper, III-B).

Two ``HandoverArmController`` instances, one per arm (left starts as GIVER, right as RECEIVER;
roles swap after every transfer). Each reads its own arm's state, its own gripper's state and
its own cameras; the only connections between them are the channel's two binary signals each
way (``channel``). The agreed hand-over pose (a workspace assumption) is derived here from the
two bases and the hand-over zone and given to both controllers (``HandoverWorkspace``).
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Callable

import numpy as np
from pydrake.systems.framework import Context, Diagram, DiagramBuilder

from bimanual.designs.base import ControllerStats
from bimanual.designs.signaling.arm_controller import HandoverArmController
from bimanual.designs.signaling.channel import connect_channel
from bimanual.designs.signaling.modes import DONE_MODES, GIVER, RECEIVER
from bimanual.designs.signaling.params import HandoverParams
from bimanual.designs.signaling.workspace import HandoverWorkspace, waiting_pose
from bimanual.skills.controller import CameraView, RegionView
from bimanual.skills.handover_grasp import HANDOVER_REGION, giver_handover_pose, handover_pads_point, receiver_axes
from bimanual.skills.motion import add_pose_controller
from bimanual.skills.perception import camera_pose, region_model_boxes
from bimanual.station.scenario import Scenario
from bimanual.station.builder import base_pose, region_pose, station_plant

FIRST_GIVER = "left"


@dc.dataclass(frozen=True)
class SignalingParams:
    """Settings of the signaling design.

    Attributes:
        arm: The controllers' settings (``HandoverParams``), the same for both.
        controller_types: (arm name, controller class) pairs: those arms get that class instead of
            ``HandoverArmController``: a subclass (e.g. one whose RECEIVER takes its next mode from a
            course exercise's policy) or a class of its own with its constructor, its ports and the
            attributes the design reads (``bin_cameras``, ``zone_cameras``, ``arm``, ``record``,
            ``memory``), like notebook 06's minimal controller.
    """

    arm: HandoverParams = HandoverParams()
    controller_types: tuple[tuple[str, Callable[..., HandoverArmController]], ...] = ()


def own_bin_name(scenario: Scenario, arm_name: str) -> str:
    """Returns the bin region that the arm's own cameras cover (``bin_left`` for ``left``)."""
    cameras = set(scenario.arms[arm_name].cameras)
    return next(name for name, region in scenario.regions.items()
                if name.startswith("bin") and set(region.cameras) <= cameras)


def arm_workspaces(station: Diagram, scenario: Scenario, params: HandoverParams) -> dict[str, HandoverWorkspace]:
    """Derives each arm's bin, the zone, the agreed hand-over poses and its waiting pose.

    Args:
        station: The station.
        scenario: Its scenario (``handover``: arms ``left`` and ``right``, a ``handover_zone``).
        params: The controllers' settings.

    Returns:
        {arm name: its workspace}.
    """
    plant = station_plant(station)
    context = station.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)

    def view(name: str) -> RegionView:
        region = scenario.regions[name]
        return RegionView(name, region, region_pose(plant, plant_context, region),
                          tuple(region_model_boxes(station, context, region)))

    zone = view(HANDOVER_REGION)
    p_WZ = zone.center_W()
    p_WB = {name: base_pose(plant, arm).translation() for name, arm in scenario.arms.items()}
    workspaces = {}
    for arm_name in scenario.arms:
        peer = next(a for a in scenario.arms if a != arm_name)
        approach_W, fallback_W = receiver_axes(p_WB[arm_name], p_WZ)
        workspaces[arm_name] = HandoverWorkspace(
            arm_name=arm_name,
            first_role=GIVER if arm_name == FIRST_GIVER else RECEIVER,
            p_WB=p_WB[arm_name],
            own_bin=view(own_bin_name(scenario, arm_name)),
            zone=zone,
            X_WG_handover=giver_handover_pose(handover_pads_point(p_WZ, p_WB[arm_name], params.pads_offset),
                                              receiver_axes(p_WB[peer], p_WZ)[0]),
            X_WG_peer_handover=giver_handover_pose(handover_pads_point(p_WZ, p_WB[peer], params.pads_offset),
                                                   approach_W),
            X_WG_wait=waiting_pose(p_WB[arm_name], handover_pads_point(p_WZ, p_WB[peer], params.pads_offset),
                                   approach_W, params.receiver.wait),
            approach_W=approach_W,
            fallback_W=fallback_W,
        )
    return workspaces


class SignalingControllers:
    """The two controllers of a signaling trial, as the runner sees them.

    Args:
        controllers: {arm name: its controller}, the ones the trial waits for and reports on.
    """

    def __init__(self, controllers: dict[str, HandoverArmController]):
        self.controllers = controllers

    def finished(self, root_context: Context) -> bool:
        t = root_context.get_time()
        for c in self.controllers.values():
            memory = c.memory(c.GetMyContextFromRoot(root_context))
            if memory.mode not in DONE_MODES or not memory.plan_done(t):
                return False
        return True

    def stats(self) -> ControllerStats:
        controllers = self.controllers.values()
        records = {name: c.record for name, c in self.controllers.items()}
        failures = sorted((r.failure_time, r.failure) for r in records.values() if r.failure)
        return ControllerStats(
            idle_time_s={name: r.idle_s for name, r in records.items()},
            grasp_compute_s=[d for c in controllers for d in c.arm.grasp_watch.durations],
            plan_compute_s=[d for c in controllers for d in c.arm.plan_watch.durations],
            failure=failures[0][1] if failures else None,
            finish_time_s=max((r.done_time for r in records.values() if r.done_time is not None), default=None),
            notes={
                "handover_grasp_s": [round(d, 5) for c in controllers for d in c.arm.handover_watch.durations],
                "roles": {name: r.roles for name, r in records.items()},
                "transfers": {name: r.transfers for name, r in records.items()},
                "giver_opening_estimates": {name: [None if o is None else round(o, 4) for o in r.opening_estimates]
                                            for name, r in records.items()},
                "failures": {name: r.failure for name, r in records.items()},
                "picking": [d for c in controllers for d in c.arm.picker.trace_records()],
            },
        )


def add_arm_controller(builder: DiagramBuilder, station: Diagram, scenario: Scenario, workspace: HandoverWorkspace,
                       rng: np.random.Generator, params: HandoverParams,
                       controller_type: type[HandoverArmController] = HandoverArmController) -> HandoverArmController:
    """Adds one arm's controller and its pose controller, wired to the station (not yet to the channel).

    Args:
        builder: The builder holding the station.
        station: The station.
        scenario: Its scenario.
        workspace: The arm's workspace (``arm_workspaces``).
        rng: The trial's random generator: the controller's own generator is seeded from it.
        params: The controller's settings.
        controller_type: The controller's class (one with ``HandoverArmController``'s constructor and
            ports changes what the arm does).

    Returns:
        The controller.
    """
    arm = scenario.arms[workspace.arm_name]
    plant = station_plant(station)
    plant_context = plant.CreateDefaultContext()
    pose_controller = add_pose_controller(builder, station, scenario, workspace.arm_name)

    def views(region: RegionView) -> list[CameraView]:
        return [CameraView(c, camera_pose(plant, plant_context, scenario.camera(c)).translation())
                for c in arm.cameras if c in region.region.cameras]

    controller = builder.AddSystem(controller_type(
        workspace, pose_controller.controller_plant(), views(workspace.own_bin), views(workspace.zone),
        np.random.default_rng(rng.integers(2**32)), params))
    controller.set_name(f"{workspace.arm_name}.signaling_controller")
    builder.Connect(station.GetOutputPort(f"{arm.iiwa}.state_estimated"), controller.GetInputPort("iiwa_state"))
    builder.Connect(station.GetOutputPort(f"{arm.wsg}.state_measured"), controller.GetInputPort("wsg_state"))
    for camera in [*controller.bin_cameras, *controller.zone_cameras]:
        # XYZ only: this design never reads colour, so its cameras render depth alone.
        builder.Connect(station.GetOutputPort(f"{camera.name}.depth_point_cloud"),
                        controller.GetInputPort(f"{camera.name}.point_cloud"))
    builder.Connect(controller.GetOutputPort("X_WG_desired"), pose_controller.GetInputPort("X_WG_desired"))
    builder.Connect(controller.GetOutputPort("wsg_position"), station.GetInputPort(f"{arm.wsg}.position"))
    builder.Connect(controller.GetOutputPort("wsg_force_limit"), station.GetInputPort(f"{arm.wsg}.force_limit"))
    return controller


def build(builder: DiagramBuilder, station: Diagram, scenario: Scenario, spawn, rng: np.random.Generator,
          params: SignalingParams = SignalingParams()) -> SignalingControllers:
    """Adds the two signaling controllers, their pose controllers and the channel to a builder.

    Args:
        builder: The builder holding the station.
        station: The station.
        scenario: Its scenario (``handover``).
        spawn: The trial's scene (unused: the controllers see only their cameras).
        rng: The trial's random generator (grasp sampling).
        params: The design's settings.

    Returns:
        The controllers, for the runner.
    """
    workspaces = arm_workspaces(station, scenario, params.arm)
    types = dict(params.controller_types)
    controllers = {name: add_arm_controller(builder, station, scenario, workspace, rng, params.arm,
                                            types.get(name, HandoverArmController))
                   for name, workspace in workspaces.items()}
    connect_channel(builder, controllers["left"], controllers["right"])
    return SignalingControllers(controllers)

"""Design 1, ``geofenced``: separate controllers with assumptions on the workspace.

Each arm has its own controller (two instances of ``GeofencedArmController``) that knows nothing
of the other arm: its inputs are its own arm's state, its own gripper's state and its own
cameras' clouds. The workspace assumptions alone keep the arms apart (``workspace``): an arm only
grasps in its half of the source bin, beyond a tolerance band around the geofence, and carries
along a pre-planned path on its own side. Its behaviour is the table in ``modes``.
"""

from __future__ import annotations

import dataclasses as dc
from typing import Callable

import numpy as np
from pydrake.perception import PointCloud
from pydrake.systems.framework import Context, Diagram, DiagramBuilder

from bimanual.designs.base import ControllerStats
from bimanual.designs.geofenced.crossing import CrossingCheck
from bimanual.designs.geofenced.modes import ACTIVITIES, TABLE, GeofencedMemory, Mode, Percepts
from bimanual.designs.geofenced.off_fence import OffFenceCheck, off_fence_params
from bimanual.designs.geofenced.params import GeofenceParams
from bimanual.designs.geofenced.workspace import (ArmWorkspace, arm_workspaces, dead_band_half_width,
                                                  dead_band_objects, fence_admits, fence_gripper, fence_lean,
                                                  lean_away)
from bimanual.planning.geofence import Plane, virtual_wall
from bimanual.skills import state_machine
from bimanual.skills.bin_picking import BinPicker, default_reach, seen_whole
from bimanual.skills.controller import CameraView, SensingController, Stopwatch
from bimanual.skills.grasping import GripperModel, remove_gripper_points
from bimanual.skills.motion import add_pose_controller
from bimanual.skills.perception import camera_pose, exact_normal_clearance, subset
from bimanual.station.builder import station_plant
from bimanual.station.geometry import half_space_box
from bimanual.station.scenario import Scenario


class GeofencedArmController(SensingController):
    """One arm's controller in the geofenced design: runs ``modes.TABLE`` every ``period_s``.

    .. pydrake_system::

        name: GeofencedArmController
        input_ports:
        - iiwa_state
        - wsg_state
        - <camera>.point_cloud (one per camera it reads)
        output_ports:
        - X_WG_desired
        - wsg_position

    ``iiwa_state`` is its arm's [q, v], ``wsg_state`` its gripper's [opening, rate]; the outputs go
    to its pose controller and its gripper. ``failure`` and ``done_time`` report why and when it
    stopped; ``grasp_watch`` and ``plan_watch`` time its grasp searches and plans; ``picker`` (the
    shared bin-picking skill) chooses its grasps and keeps their trace; ``fence_model`` is the
    ``FenceGripper`` (hand and link 6) the fence is kept with, ``hand_model`` its hand alone;
    ``off_wall`` how it drags an object off the fence or a wall (``off_fence``), None: never.
    """

    def __init__(self, workspace: ArmWorkspace, controller_plant, cameras: list[CameraView],
                 rng: np.random.Generator, gripper: GripperModel, params: GeofenceParams = GeofenceParams()):
        super().__init__({workspace.arm_name: controller_plant}, {workspace.arm_name: cameras}, params.period_s,
                         memory=GeofencedMemory)
        self.workspace, self.params = workspace, params
        self.arm = workspace.arm_name
        self.plant = controller_plant
        wall = virtual_wall(workspace.fence, params.fence.band)
        self.fence_model, self.hand_model = gripper, GripperModel(gripper.hand_G, gripper.closing_G)
        self.dead_band_half_width = dead_band_half_width(params, gripper)
        picking = params.picking
        if picking.off_wall is not None:  # the cloud leaves out the dead band in front of the virtual wall
            picking = dc.replace(picking, off_wall=off_fence_params(picking.off_wall,
                                                                    self.dead_band_half_width - 0.5 * params.fence.band))
        self.off_wall = picking.off_wall
        self.crossing = CrossingCheck(workspace.fence, self.dead_band_half_width, params.crossing) \
            if params.crossing is not None else None
        drag_check = OffFenceCheck(controller_plant, gripper, wall, workspace.fence, picking.grasp, fence_lean(gripper))
        self.picker = BinPicker(self.arm, picking, rng, default_reach(controller_plant, picking.approach_distance),
                                (*workspace.source.obstacles, wall), self.hand_model,
                                approach=lambda target: lean_away(workspace.fence, params, gripper, target),
                                admit=lambda X_WG: fence_admits(X_WG, gripper, wall, picking.grasp),
                                admit_off_wall=drag_check if picking.off_wall is not None else None,
                                body_of=self.crossing)
        self.grasp_watch, self.plan_watch = Stopwatch(), Stopwatch()
        self.done_time: float | None = None
        self.emptied_at: float | None = None  # when it found its half empty (s): it idles from then on
        self.failure: str | None = None

    def step(self, context: Context, memories: dict[str, GeofencedMemory]) -> None:
        """Runs one step of the arm's table and enters the target of the row taken."""
        memory = memories[self.arm]
        p = self.percepts(context, memory)
        row = state_machine.step(TABLE, ACTIVITIES, memory.mode, p)
        if row is not None:
            self.enter(memory, self.arm, row.target, p.t, p.plan, why=p.why or row.label)

    def percepts(self, context: Context, memory: GeofencedMemory) -> Percepts:
        """Returns what the arm senses now: its joints, its gripper pose, its fingers."""
        return Percepts(self, context, memory, context.get_time(), self.q(context, self.arm),
                        self.X_WG(context, self.arm), self.wsg(context, self.arm))

    def search_model(self, searches: int) -> GripperModel:
        """Returns the gripper model a search checks its candidates with, after ``searches``
        fruitless ones in a row, in turn: the whole ``FenceGripper`` (hand and link 6's sweep)
        against the bin's walls and the virtual wall, then the hand alone (gripper and flange)
        against both, with link 6 admitted against the virtual wall alone (``fence_admits``).

        The fence is the design's rule, the bin's walls are not: link 6 swings high above the pads,
        and a grasp beside a wall that the whole model refuses for it the hand's search finds. Near
        the fence the whole model's search goes first: it tries the rolls that keep link 6 behind
        the fence, where the hand's search keeps the first roll its hand fits and link 6 may cross.
        """
        return self.hand_model if searches % 2 else self.fence_model

    def source_cloud(self, context: Context) -> tuple[PointCloud, np.ndarray]:
        """Returns the source bin's cloud (walls removed, its own gripper's points dropped) on the
        arm's side of its virtual wall, and which of those points are the arm's to take: those
        beyond the dead band, where the housing turned along the fence still fits. Points beyond the
        wall (the other half, the other arm) are left out: no grasp that keeps behind the wall can
        touch them. The cloud reaches ``picking.headroom`` above the bin: a stacked object is seen whole.
        The whole bin's cloud goes to the ``crossing`` check, which judges an object the dead band cuts.
        """
        fence, keep = self.workspace.fence, 0.5 * self.params.fence.band
        beyond = half_space_box(fence.normal, fence.offset + keep - exact_normal_clearance())  # no normals there
        cloud = self.region_cloud(context, self.arm, seen_whole(self.workspace.source, self.params.picking.headroom),
                                  no_normals=[beyond], thin_size=self.params.look_thin_size)
        cloud = remove_gripper_points(cloud, self.X_WG(context, self.arm), self.fence_model)
        if self.crossing is not None:
            self.crossing.look(cloud)  # the whole bin: an object cut by the dead band is judged whole
        return own_side(cloud, fence, keep, self.dead_band_half_width)


def own_side(cloud: PointCloud, fence: Plane, keep: float, half_width: float) -> tuple[PointCloud, np.ndarray]:
    """Returns a cloud's points more than ``keep`` (m) into the arm's half (behind its virtual wall)
    and which of them lie beyond the dead band's ``half_width`` (the arm's to take)."""
    d = fence.signed_distance(cloud.xyzs().T)
    mine = d > keep
    return subset(cloud, mine), d[mine] > half_width


class GeofencedControllers:
    """The two controllers of a geofenced trial, as the runner sees them.

    Args:
        controllers: {arm: its controller}.
        exempt: The objects that start in the dead band.
        num_objects: How many objects the trial spawned.
        dead_band_half_width: The dead band's half-width (m).
        band_check: Returns the objects that lie in the dead band of the source bin now, from the
            trial's root context (the trial's bookkeeping: no controller reads it); None: not recorded.
    """

    def __init__(self, controllers: dict[str, GeofencedArmController], exempt: list[str], num_objects: int,
                 dead_band_half_width: float, band_check: Callable[[Context], list[str]] | None = None):
        self.controllers = controllers
        self.exempt = exempt
        self.num_objects, self.dead_band_half_width = num_objects, dead_band_half_width
        self.band_check, self._root = band_check, None
        self._last_time = 0.0

    def finished(self, root_context: Context) -> bool:
        """True once both arms are parked: in DONE with the park plan over."""
        self._root = root_context
        self._last_time = t = root_context.get_time()
        memories = [c.memories(c.GetMyContextFromRoot(root_context))[name] for name, c in self.controllers.items()]
        return all(m.mode is Mode.DONE and m.plan_done(t) for m in memories)

    def stats(self) -> ControllerStats:
        """The controllers' measurements; an arm idles while objects settle and after it parks."""
        end = self._last_time
        idle = {name: c.params.settle_s + (end - c.done_time if c.done_time is not None else 0.0)
                for name, c in self.controllers.items()}
        failures = [c.failure for c in self.controllers.values() if c.failure]
        in_band = self.band_check(self._root) if self.band_check and self._root is not None else []
        return ControllerStats(
            idle_time_s=idle,
            grasp_compute_s=[d for c in self.controllers.values() for d in c.grasp_watch.durations],
            plan_compute_s=[d for c in self.controllers.values() for d in c.plan_watch.durations],
            failure=failures[0] if failures else None,
            finish_time_s=max((c.done_time for c in self.controllers.values() if c.done_time is not None), default=None),
            notes={"exempt_objects": self.exempt, "objects_in_dead_band": len(self.exempt),
                   "dead_band_fraction": round(len(self.exempt) / max(1, self.num_objects), 3),
                   "dead_band_half_width_m": round(self.dead_band_half_width, 4),
                   "emptied_half": {name: c.emptied_at for name, c in self.controllers.items()},
                   "moved_into_band": sorted(set(in_band) - set(self.exempt)),
                   "picking": [d for c in self.controllers.values() for d in c.picker.trace_records()]},
        )


def build(builder: DiagramBuilder, station: Diagram, scenario: Scenario, spawn, rng: np.random.Generator,
          params: GeofenceParams = GeofenceParams()) -> GeofencedControllers:
    """Adds the two geofenced controllers (and their pose controllers) to a trial's builder.

    Args:
        builder: The builder holding the station.
        station: The station.
        scenario: Its scenario (``shared_bin`` or one laid out like it).
        spawn: The trial's scene (for the dead-band bookkeeping only; controllers never see it).
        rng: The trial's random generator (grasp sampling).
        params: The design's settings.

    Returns:
        The controllers, for the runner.
    """
    controllers = add_arm_controllers(builder, station, scenario, rng, params)
    gripper = controllers["left"].fence_model
    fence = controllers["left"].workspace.fence
    exempt = dead_band_objects(spawn, fence, params, gripper)
    half_width = dead_band_half_width(params, gripper)
    return GeofencedControllers(controllers, exempt, len(spawn.object_poses), half_width,
                                objects_in_band(station, spawn, fence, half_width))


def objects_in_band(station: Diagram, spawn, fence, half_width: float,
                    source: str = "bin_source") -> Callable[[Context], list[str]]:
    """Returns a check of which objects lie in the source bin with their centre within
    ``half_width`` of the fence, from a trial's root context: at the end of a trial, those that did
    not start there were moved into the dead band (by a neighbour's pick or a slip).

    Args:
        station: The station (its plant holds the objects).
        spawn: The trial's scene (its objects' names, the source bin's frame).
        fence: The geofence.
        half_width: The dead band's half-width (m).
        source: The region the objects are picked from.
    """
    plant = station_plant(station)
    bodies = {name: plant.get_body(plant.GetBodyIndices(plant.GetModelInstanceByName(name))[0])
              for name in spawn.object_poses}

    def check(root: Context) -> list[str]:
        context = plant.GetMyContextFromRoot(root)
        p_WO = {name: body.EvalPoseInWorld(context).translation() for name, body in bodies.items()}
        return sorted(name for name, p in p_WO.items()
                      if spawn.inside(source, p)[0] and abs(float(fence.signed_distance(p))) <= half_width)

    return check


def add_arm_controllers(builder: DiagramBuilder, station: Diagram, scenario: Scenario, rng: np.random.Generator,
                        params: GeofenceParams = GeofenceParams(),
                        controller_type: type = GeofencedArmController) -> dict:
    """Adds one controller per arm, each wired to its own arm, gripper and source-bin cameras only.

    Args:
        builder: The builder holding the station.
        station: The station.
        scenario: Its scenario.
        rng: The trial's random generator (each arm's grasp sampling draws its own seed from it).
        params: The design's settings.
        controller_type: Makes an arm's controller from (workspace, controller plant, cameras, rng,
            gripper, params), with ``GeofencedArmController``'s ports.

    Returns:
        {arm: its controller}, named ``<arm>.geofenced_controller``.
    """
    workspaces = arm_workspaces(station, scenario, params)
    plant = station_plant(station)
    plant_context = plant.CreateDefaultContext()
    controllers = {}
    for arm_name, workspace in workspaces.items():
        arm = scenario.arms[arm_name]
        pose_controller = add_pose_controller(builder, station, scenario, arm_name)
        source_cameras = [c for c in arm.cameras if c in workspace.source.region.cameras]
        cameras = [CameraView(c, camera_pose(plant, plant_context, scenario.camera(c)).translation())
                   for c in source_cameras]
        controller = builder.AddSystem(controller_type(
            workspace, pose_controller.controller_plant(), cameras,
            np.random.default_rng(rng.integers(2**32)), fence_gripper(station, scenario, arm_name), params))
        controller.set_name(f"{arm_name}.geofenced_controller")
        builder.Connect(station.GetOutputPort(f"{arm.iiwa}.state_estimated"), controller.GetInputPort("iiwa_state"))
        builder.Connect(station.GetOutputPort(f"{arm.wsg}.state_measured"), controller.GetInputPort("wsg_state"))
        for camera in cameras:
            # XYZ only: this design never reads colour, so its cameras render depth alone.
            builder.Connect(station.GetOutputPort(f"{camera.name}.depth_point_cloud"),
                            controller.GetInputPort(f"{camera.name}.point_cloud"))
        builder.Connect(controller.GetOutputPort("X_WG_desired"), pose_controller.GetInputPort("X_WG_desired"))
        builder.Connect(controller.GetOutputPort("wsg_position"), station.GetInputPort(f"{arm.wsg}.position"))
        controllers[arm_name] = controller
    return controllers

"""Design 1, ``geofenced``: separate controllers with assumptions on the workspace.

Each arm has its own controller (two instances of ``GeofencedArmController``) that knows
nothing of the other arm: its inputs are its own arm's state, its own gripper's state and its
own cameras' clouds. Collisions are avoided by the workspace assumptions alone:

* a geofence, the vertical plane halfway between the two bases: an arm only chooses grasps in
  its half of the source bin, beyond a tolerance band that neither arm works in;
* after a grasp the arm lifts to its own safe location, follows a pre-planned path on its own
  side to its drop-off above its half of the destination bin, releases, and reverses the path.

The state machine of one arm::

    start --settled--> choose --grasp found--> pick --holds--> carry --at drop-off--> return
                         |  ^  ^                 |                                    |
                         |  |  +---- recover <---+ (fingers closed on nothing: retry)  |
                         |  +-------------------------------------------------------+
                         +--nothing left in its half / no grasp--> done
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud
from pydrake.systems.framework import Context, Diagram, DiagramBuilder

from bimanual.skills.controller import (
    ArmMemory,
    CameraView,
    PlanFollowingController,
    RegionView,
    Stopwatch,
    down_pose,
    gripper_pose,
    holds_object,
    region_cloud_from,
)
from bimanual.designs.base import ControllerStats
from bimanual.planning.geofence import Plane, geofence_between, in_own_half, virtual_wall
from bimanual.skills.picking import LIFT_SPEED, reachable_grasp
from bimanual.skills.grasping import GraspResult, closest_equivalent_grasp, open_gripper, select_grasp
from bimanual.skills.motion import add_pose_controller
from bimanual.skills.perception import camera_pose, region_model_boxes, segment_objects, subset
from bimanual.station.scenario import Scenario
from bimanual.station.builder import base_pose, region_pose, station_plant
from bimanual.skills.trajectories import GRIP_DURATION, WSG_CLOSED, WSG_OPEN, Move, backed_off, plan_moves, raised


@dc.dataclass(frozen=True)
class GeofenceParams:
    """Settings of the geofenced design.

    Attributes:
        band: Width of the tolerance band around the geofence that no gripper enters (m): the
            virtual wall of each arm's grasp planning stands at its edge.
        dead_zone: How far beyond the band an object's centre must lie to be graspable at all:
            about half the gripper's width (m). Objects closer to the fence than
            ``band / 2 + dead_zone`` are in the paper's "dead areas" and never picked.
        settle_s: Wait this long at the start for spawned objects to settle (s).
        min_object_points: Fewer points than this in an arm's half means the half is empty.
        max_attempts: Failed grasps near one spot before the arm gives up on that object.
        max_grasp_searches: Grasp searches in a row that find nothing before the arm stops.
        objects_per_search: Objects (highest first) a grasp search tries.
        num_candidates: Candidates per object on the first search; each fruitless search in a
            row adds as many again.
        give_up_radius: Points this close to a given-up spot are ignored (m).
        safe_height: Height of the safe location and the path (m).
        path_radius: Radius of the path's arc around the arm's base (m).
        lift_height: The first, slow lift right after the grasp (m).
        carry_speed: Speed limit while carrying an object (m/s).
        carry_angular_speed: Angular speed limit while carrying (rad/s).
        arrival_tolerance: How close to the drop-off the gripper must be to release (m).
        drop_height: Height of the gripper frame when it releases over the destination (m).
        side_offset: How far into its own half the arm works at the destination (m).
        period_s: Controller update period (s).
    """

    band: float = 0.1
    dead_zone: float = 0.03
    settle_s: float = 0.5
    min_object_points: int = 40
    max_attempts: int = 3
    max_grasp_searches: int = 3
    objects_per_search: int = 6
    num_candidates: int = 100
    give_up_radius: float = 0.06
    safe_height: float = 0.5
    drop_height: float = 0.42
    side_offset: float = 0.12
    path_radius: float = 0.5
    lift_height: float = 0.1
    carry_speed: float = 0.3
    carry_angular_speed: float = 0.8
    arrival_tolerance: float = 0.05
    period_s: float = 0.05


@dc.dataclass(frozen=True)
class ArmWorkspace:
    """What one arm's controller is told about its workspace (nothing about the other arm).

    Attributes:
        arm_name: ``left`` or ``right``.
        fence: The geofence, normal pointing into this arm's half.
        source: The source bin.
        destination: The destination bin.
        path: The pre-planned path, way points from the safe location (first) to the drop-off (last).
    """

    arm_name: str
    fence: Plane
    source: RegionView
    destination: RegionView
    path: tuple[RigidTransform, ...]


def safe_path(p_WB: np.ndarray, fence: Plane, source: RegionView, destination: RegionView,
              params: GeofenceParams) -> tuple[RigidTransform, ...]:
    """Returns an arm's pre-planned path from its safe location to its drop-off.

    The path is an arc around the arm's own base, at ``params.path_radius`` and the safe
    height, that swings from the source bin's side to the destination's side the short way
    round (joint 1 turns less than half a turn, well within its limits). Way points that would
    lie beyond the band are pushed back into the arm's own half along the fence's normal, so
    every way point, and every straight segment between them (a half-space is convex), stays
    in the arm's half. Its ends are the safe location (above the source bin, toward the base)
    and the drop-off (above the arm's half of the destination bin). The gripper points down,
    its fingers closing along the radius.

    Args:
        p_WB: The arm's base position.
        fence: The geofence, normal into the arm's half.
        source: The source bin.
        destination: The destination bin.
        params: Heights, radius and offsets.

    Returns:
        The way points X_WG, safe location first, drop-off last.
    """
    n = fence.normal
    into_half = lambda p: p + max(0.0, params.side_offset + 0.5 * params.band - fence.signed_distance(p)) * n  # noqa: E731
    p_drop = into_half(destination.center_W())
    p_drop[2] = params.drop_height
    start = _angle(source.center_W() - p_WB)
    sweep = (_angle(p_drop - p_WB) - start + np.pi) % (2 * np.pi) - np.pi  # the short way, in (-pi, pi]
    steps = max(2, int(np.ceil(abs(sweep) / np.deg2rad(40))))
    poses = []
    for angle in start + sweep * np.linspace(0, 1, steps + 1)[:-1]:
        radial = np.array([np.cos(angle), np.sin(angle), 0.0])
        p = into_half(p_WB + params.path_radius * radial)
        p[2] = params.safe_height
        poses.append(down_pose(p, radial))
    poses.append(down_pose(p_drop, p_drop - p_WB))
    for i in range(1, len(poses)):
        poses[i] = closest_equivalent_grasp(poses[i], poses[i - 1])
    return tuple(poses)


def _angle(v: np.ndarray) -> float:
    """Returns the heading of a vector in the floor plane (rad)."""
    return float(np.arctan2(v[1], v[0]))


class GeofencedArmController(PlanFollowingController):
    """One arm's controller in the geofenced design.

    Input ports: ``iiwa_state`` (its arm's [q, v]), ``wsg_state`` ([opening, rate]) and one
    ``<camera>.point_cloud`` per camera it may read. Output ports: ``X_WG_desired`` (to its
    pose controller) and ``wsg_position`` (to its gripper).
    """

    def __init__(self, workspace: ArmWorkspace, controller_plant, cameras: list[CameraView],
                 rng: np.random.Generator, params: GeofenceParams = GeofenceParams()):
        super().__init__((workspace.arm_name,), params.period_s)
        self.workspace, self.params, self._rng = workspace, params, rng
        self.arm = workspace.arm_name
        self._plant = controller_plant
        self._plant_context = controller_plant.CreateDefaultContext()
        self._cameras = cameras
        self.DeclareVectorInputPort("iiwa_state", 2 * controller_plant.num_positions())
        self.DeclareVectorInputPort("wsg_state", 2)
        for camera in cameras:
            self.DeclareAbstractInputPort(f"{camera.name}.point_cloud", AbstractValue.Make(PointCloud()))
        self.grasp_watch, self.plan_watch = Stopwatch(), Stopwatch()
        self.done_time: float | None = None
        self.failure: str | None = None

    # -- what the arm senses ------------------------------------------------------------------

    def _q(self, context: Context) -> np.ndarray:
        return self.get_input_port(0).Eval(context)[: self._plant.num_positions()]

    def _X_WG(self, context: Context) -> RigidTransform:
        return gripper_pose(self._plant, self._plant_context, self._q(context))

    def initial_pose(self, context: Context, arm: str) -> RigidTransform:
        return self._X_WG(context)

    def initial_opening(self, arm: str) -> float:
        return WSG_OPEN

    def _own_half_cloud(self, context: Context, memory: ArmMemory) -> PointCloud:
        """The source bin's cloud, walls removed, in this arm's half, minus given-up spots."""
        clouds = [self.GetInputPort(f"{c.name}.point_cloud").Eval(context) for c in self._cameras]
        cloud = region_cloud_from(clouds, self._cameras, self.workspace.source)
        p_WP = cloud.xyzs().T
        keep = in_own_half(self.workspace.fence, p_WP, self.params.band)
        for spot in memory.data.get("given_up", []):
            keep &= np.linalg.norm(p_WP - spot, axis=1) > self.params.give_up_radius
        return subset(cloud, keep)

    # -- the state machine --------------------------------------------------------------------

    def step(self, context: Context, memories: dict[str, ArmMemory]) -> None:
        memory = memories[self.arm]
        t = context.get_time()
        if memory.mode == "start" and t >= self.params.settle_s:
            self.enter(memory, self.arm, "choose", t, why="objects settled")
        elif memory.mode == "choose":
            self._choose(context, memory, t)
        elif memory.mode == "pick" and memory.plan_done(t):
            self._after_pick(context, memory, t)
        elif memory.mode == "carry" and memory.plan_done(t):
            self._release(context, memory, t)
        elif memory.mode in ("recover", "return") and memory.plan_done(t):
            self.enter(memory, self.arm, "choose", t, why=f"{memory.mode} done")

    def _choose(self, context: Context, memory: ArmMemory, t: float) -> None:
        with self.grasp_watch:
            cloud = self._own_half_cloud(context, memory)
            grasp = None
            if cloud.size() >= self.params.min_object_points:
                grasp = self._grasp_an_object(cloud, memory.counters.get("searches", 0))
        if grasp is None:
            self._finish(context, memory, t, "its half is empty")
            return
        if not grasp.found:
            searches = memory.counters.get("searches", 0) + 1
            memory.counters["searches"] = searches
            if searches >= self.params.max_grasp_searches:
                self.failure = self.failure or "no grasp found"
                self._finish(context, memory, t, f"{searches} searches found no grasp: {grasp.reason}")
            return
        memory.counters["searches"] = 0
        X_now = self._X_WG(context)
        with self.plan_watch:
            X_WG = reachable_grasp(grasp, self._plant, self._q(context), X_now)
        if X_WG is None:
            memory.counters["searches"] = memory.counters.get("searches", 0) + 1
            return
        with self.plan_watch:
            lift = raised(X_WG, X_WG.translation()[2] + self.params.lift_height)
            plan = plan_moves(X_now, WSG_OPEN, t, [
                Move("pre_grasp", backed_off(X_WG, 0.1), WSG_OPEN),
                Move("grasp", X_WG, WSG_OPEN),
                Move("close", X_WG, WSG_CLOSED, hold=GRIP_DURATION),
                Move("lift", lift, WSG_CLOSED, hold=self.params.lift_height / LIFT_SPEED),
            ])
        memory.data["grasp_at"] = X_WG.translation()
        self.enter(memory, self.arm, "pick", t, plan, why=f"grasp at {np.round(X_WG.translation(), 3)}, cost {grasp.cost:.2f}")

    def _after_pick(self, context: Context, memory: ArmMemory, t: float) -> None:
        X_now = self._X_WG(context)
        spot = memory.data["grasp_at"]
        if not holds_object(self.get_input_port(1).Eval(context)):
            attempts = memory.counters.get(tuple(np.round(spot, 2)), 0) + 1
            memory.counters[tuple(np.round(spot, 2))] = attempts
            if attempts >= self.params.max_attempts:
                self._give_up(memory, spot)
            plan = plan_moves(X_now, WSG_CLOSED, t, [Move("open", X_now, WSG_OPEN, hold=GRIP_DURATION),
                                              Move("back_off", X_now @ RigidTransform([0, -0.1, 0]), WSG_OPEN)])
            self.enter(memory, self.arm, "recover", t, plan, why=f"fingers closed on nothing (attempt {attempts})")
            return
        with self.plan_watch:
            X_lift = RigidTransform(X_now.rotation(), [*X_now.translation()[:2], self.params.safe_height])
            moves = [Move("lift", X_lift, WSG_CLOSED)]
            for i, X in enumerate(self.workspace.path):
                moves.append(Move("safe" if i == 0 else f"path_{i}", closest_equivalent_grasp(X, moves[-1].pose), WSG_CLOSED))
            plan = plan_moves(X_now, WSG_CLOSED, t, moves, self.params.carry_speed, self.params.carry_angular_speed)
        self.enter(memory, self.arm, "carry", t, plan, why=f"holding, opening {self.get_input_port(1).Eval(context)[0]:.3f} m")

    def _release(self, context: Context, memory: ArmMemory, t: float) -> None:
        """At the drop-off: open, then reverse the path to the safe location."""
        X_now, X_drop = self._X_WG(context), memory.plan.poses[-1]
        holding = holds_object(self.get_input_port(1).Eval(context))
        if np.linalg.norm(X_now.translation() - X_drop.translation()) > self.params.arrival_tolerance:
            self.failure = self.failure or "unreachable"
            self._finish(context, memory, t, f"did not reach the drop-off ({np.round(X_now.translation(), 3)})")
            return
        back = [Move(label, X, WSG_OPEN) for label, X in zip(reversed(memory.plan.labels[1:-1]),
                                                                reversed(memory.plan.poses[1:-1]))]
        plan = plan_moves(X_now, WSG_CLOSED, t, [Move("release", X_drop, WSG_OPEN, hold=GRIP_DURATION), *back])
        if holding:
            memory.counters["delivered"] = memory.counters.get("delivered", 0) + 1
        why = "released over the destination" if holding else "arrived empty-handed: the object slipped out"
        self.enter(memory, self.arm, "return", t, plan, why=why)

    def _grasp_an_object(self, cloud: PointCloud, searches: int) -> GraspResult:
        """Tries the objects in the cloud from the highest down (the top of a pile first), with
        more candidates after fruitless searches."""
        obstacles = (*self.workspace.source.obstacles, virtual_wall(self.workspace.fence, self.params.band))
        objects = segment_objects(cloud)
        objects.sort(key=lambda o: -o.xyzs()[2].max())
        grasp = GraspResult.none("no object has enough points")
        for target in objects[: self.params.objects_per_search]:
            grasp = select_grasp(cloud, self._rng, self.params.num_candidates * (1 + searches), obstacles=obstacles,
                                 gripper=open_gripper(), target=target)
            if grasp.found:
                break
        return grasp

    def _give_up(self, memory: ArmMemory, spot: np.ndarray) -> None:
        memory.data["given_up"] = [*memory.data.get("given_up", []), np.asarray(spot)]

    def _finish(self, context: Context, memory: ArmMemory, t: float, why: str) -> None:
        X_now = self._X_WG(context)
        X_park = closest_equivalent_grasp(self.workspace.path[0], X_now)
        self.enter(memory, self.arm, "done", t, plan_moves(X_now, WSG_OPEN, t, [Move("park", X_park, WSG_OPEN)]), why=why)
        if self.done_time is None:
            self.done_time = t


class GeofencedControllers:
    """The two controllers of a geofenced trial, as the runner sees them."""

    def __init__(self, controllers: dict[str, GeofencedArmController], exempt: list[str]):
        self.controllers = controllers
        self.exempt = exempt
        self._last_time = 0.0

    def finished(self, root_context: Context) -> bool:
        self._last_time = root_context.get_time()
        return all(c.memories(c.GetMyContextFromRoot(root_context))[name].mode == "done"
                   and c.memories(c.GetMyContextFromRoot(root_context))[name].plan_done(root_context.get_time())
                   for name, c in self.controllers.items())

    def stats(self) -> ControllerStats:
        end = self._last_time
        idle = {name: c.params.settle_s + (end - c.done_time if c.done_time is not None else 0.0)
                for name, c in self.controllers.items()}
        failures = [c.failure for c in self.controllers.values() if c.failure]
        return ControllerStats(
            idle_time_s=idle,
            grasp_compute_s=[d for c in self.controllers.values() for d in c.grasp_watch.durations],
            plan_compute_s=[d for c in self.controllers.values() for d in c.plan_watch.durations],
            failure=failures[0] if failures else None,
            finish_time_s=max((c.done_time for c in self.controllers.values() if c.done_time is not None), default=None),
            notes={"exempt_objects": self.exempt, "objects_in_dead_band": len(self.exempt)},
        )


def arm_workspaces(station: Diagram, scenario: Scenario, params: GeofenceParams,
                   source: str = "bin_source", destination: str = "bin_destination") -> dict[str, ArmWorkspace]:
    """Derives each arm's geofence half, bins and pre-planned path from the scenario.

    Args:
        station: The station.
        scenario: Its scenario (two arms named ``left`` and ``right``).
        params: The design's settings.
        source: The region both arms pick from.
        destination: The region both arms drop into.

    Returns:
        {arm name: its workspace}.
    """
    plant = station_plant(station)
    context = station.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    p_WB = {name: base_pose(plant, arm).translation() for name, arm in scenario.arms.items()}
    fence = geofence_between(p_WB["left"], p_WB["right"])
    views = {}
    for name in (source, destination):
        region = scenario.regions[name]
        views[name] = RegionView(name, region, region_pose(plant, plant_context, region),
                                 tuple(region_model_boxes(station, context, region)))
    workspaces = {}
    for arm_name, arm_fence in (("left", fence), ("right", fence.flipped())):
        path = safe_path(p_WB[arm_name], arm_fence, views[source], views[destination], params)
        workspaces[arm_name] = ArmWorkspace(arm_name, arm_fence, views[source], views[destination], path)
    return workspaces


def dead_band_objects(spawn, fence: Plane, params: GeofenceParams) -> list[str]:
    """Returns the objects whose centres start in the dead area (neither arm will pick them)."""
    reach = 0.5 * params.band + params.dead_zone
    return sorted(name for name, X_WO in spawn.object_poses.items()
                  if abs(fence.signed_distance(X_WO.translation())) <= reach)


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
        controller = builder.AddSystem(GeofencedArmController(
            workspace, pose_controller.controller_plant(), cameras,
            np.random.default_rng(rng.integers(2**32)), params))
        controller.set_name(f"{arm_name}.geofenced_controller")
        builder.Connect(station.GetOutputPort(f"{arm.iiwa}.state_estimated"), controller.GetInputPort("iiwa_state"))
        builder.Connect(station.GetOutputPort(f"{arm.wsg}.state_measured"), controller.GetInputPort("wsg_state"))
        for camera in cameras:
            builder.Connect(station.GetOutputPort(f"{camera.name}.point_cloud"),
                            controller.GetInputPort(f"{camera.name}.point_cloud"))
        builder.Connect(controller.GetOutputPort("X_WG_desired"), pose_controller.GetInputPort("X_WG_desired"))
        builder.Connect(controller.GetOutputPort("wsg_position"), station.GetInputPort(f"{arm.wsg}.position"))
        controllers[arm_name] = controller
    exempt = dead_band_objects(spawn, workspaces["left"].fence, params)
    return GeofencedControllers(controllers, exempt)

"""Design 3, ``single``: one controller for both arms (the paper's Fig. 5).

One ``LeafSystem`` reads both arms, both grippers and the cameras of both source bins, and
commands both grippers. Each arm picks on its own (``arm_table``); after every grasp and every
drop the arm that finishes first waits for the other, and then both move on one jointly planned
path (``scheduler``, ``joint_plans``), together when a whole-arm check says their links keep
clear, else taking turns. An arm that cannot follow its plan stops both (``safety``).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.perception import PointCloud
from pydrake.systems.framework import Context, Diagram, DiagramBuilder

from bimanual.designs.base import ControllerStats
from bimanual.designs.single.arm_table import ARM_ACTIVITIES, ARM_TABLE
from bimanual.designs.single.layout import Layout, layout_for
from bimanual.designs.single.modes import JOINT_MODES, WAITING_MODES, Mode, SingleArmMemory
from bimanual.designs.single.ownership import Ownership
from bimanual.designs.single.params import SingleParams
from bimanual.designs.single.percepts import perceive
from bimanual.designs.single.picking import Picker
from bimanual.designs.single.placing import Placer
from bimanual.designs.single.safety import SAFETY
from bimanual.designs.single.scheduler import JointScheduler
from bimanual.designs.single.sensing import Senses
from bimanual.designs.single.stats import TrialLog, idle_times, trial_notes
from bimanual.planning.clearance import ArmClearance
from bimanual.skills import state_machine
from bimanual.skills.controller import CameraView, PlanFollowingController
from bimanual.skills.motion import add_pose_controller
from bimanual.skills.perception import camera_pose
from bimanual.skills.trajectories import WSG_OPEN
from bimanual.station.builder import station_plant
from bimanual.station.scenario import Scenario


class SingleController(PlanFollowingController):
    """The one controller of both arms.

    .. pydrake_system::

        name: SingleController
        input_ports:
        - <arm>.iiwa_state
        - <arm>.wsg_state
        - <camera>.point_cloud
        output_ports:
        - <arm>.X_WG_desired
        - <arm>.wsg_position

    Each step: the safety stop's rows for every arm (``SAFETY``), each arm's own table
    (``ARM_TABLE``), then, when every arm stands still in a waiting mode, the joint transitions
    (``JointScheduler``).

    Attributes:
        layout: The layout it was given.
        params: Its settings.
        events: The state machines' trace, (time, arm, new mode, why).
        log: What it reports (failure, joint plans, given-up objects, tracking errors, timings).
        clearance: The whole-arm check of joint plans; None: no check.
    """

    def __init__(self, layout: Layout, controller_plants: dict[str, MultibodyPlant],
                 cameras: dict[str, list[CameraView]], rng: np.random.Generator,
                 params: SingleParams = SingleParams(), clearance: ArmClearance | None = None):
        arms = tuple(layout.source)
        super().__init__(arms, params.period_s, memory=SingleArmMemory)
        self.layout, self.params, self.clearance, self.arms = layout, params, clearance, arms
        for arm in arms:
            self.DeclareVectorInputPort(f"{arm}.iiwa_state", 2 * controller_plants[arm].num_positions())
            self.DeclareVectorInputPort(f"{arm}.wsg_state", 2)
        for camera in {c.name: c for views in cameras.values() for c in views}.values():
            self.DeclareAbstractInputPort(f"{camera.name}.point_cloud", AbstractValue.Make(PointCloud()))
        self.log = TrialLog(max_tracking_error={arm: 0.0 for arm in arms})
        self.senses = Senses(self, controller_plants, cameras, layout, params.picking.bin.give_up_radius,
                             params.picking.bin.headroom, params.picking.look_reuse_tolerance)
        self.ownership = Ownership(layout, params.ownership, self.senses.source_cloud)
        self.picker = Picker(layout, params, self.senses, self.ownership, rng, self.log)
        self.placer = Placer(layout, params, self.senses, self.ownership)
        self.scheduler = JointScheduler(layout, params, self.senses, self.placer, clearance, self.log, self.enter)

    @property
    def failure(self) -> str | None:
        """Its own failure reason (the first), or None."""
        return self.log.failure

    @property
    def plans(self) -> list[dict]:
        """One record per executed joint plan."""
        return self.log.plans

    def initial_pose(self, context: Context, arm: str) -> RigidTransform:
        return self.senses.X_WG(context, arm)

    def initial_opening(self, arm: str) -> float:
        return WSG_OPEN

    def step(self, context: Context, memories: dict[str, SingleArmMemory]) -> None:
        t = context.get_time()
        self._measure_tracking(context, memories, t)
        if self.stopped(memories):
            return
        for arm in self.arms:
            self._run(SAFETY, (), context, memories, arm, t)
            if self.stopped(memories):
                return
        for arm in self.arms:
            self._run(ARM_TABLE, ARM_ACTIVITIES, context, memories, arm, t)
        if all(memory.mode in WAITING_MODES and memory.plan_done(t) for memory in memories.values()):
            self.ownership.look_after_clearing(context, memories)
            self.scheduler.step(context, memories, t)

    def _run(self, table, activities, context: Context, memories: dict[str, SingleArmMemory], arm: str,
             t: float) -> None:
        """Runs one arm's table for one step and enters the target of the row taken."""
        percepts = perceive(self, context, memories, arm, t)
        row = state_machine.step(table, activities, memories[arm].mode, percepts)
        if row is not None:
            self.enter(memories[arm], arm, row.target, t, percepts.plan, percepts.why)

    @staticmethod
    def stopped(memories: dict[str, SingleArmMemory]) -> bool:
        """True once the safety stop has halted the arms."""
        return any(memory.stopped for memory in memories.values())

    def _measure_tracking(self, context: Context, memories: dict[str, SingleArmMemory], t: float) -> None:
        """Keeps each arm's largest gripper position error (measured vs commanded) on joint plans."""
        errors = self.log.max_tracking_error
        for arm, memory in memories.items():
            if memory.mode in JOINT_MODES and memory.plan is not None:
                error = np.linalg.norm(self.senses.X_WG(context, arm).translation() - memory.plan.pose_at(t).translation())
                errors[arm] = max(errors[arm], float(error))

    def finished(self, context: Context) -> bool:
        """True when every arm is done and still (no plan running)."""
        t = context.get_time()
        return all(m.mode is Mode.DONE and m.plan_done(t) for m in self.memories(context).values())

    def idle_times(self, end_time: float) -> dict[str, float]:
        """Returns each arm's time spent waiting (s)."""
        return idle_times(self.events, self.arms, end_time)


class SingleControllers:
    """The single controller of a trial, as the runner sees it."""

    def __init__(self, controller: SingleController):
        self.controller = controller
        self._last_time = 0.0
        self._finish_time: float | None = None

    def finished(self, root_context: Context) -> bool:
        self._last_time = root_context.get_time()
        done = self.controller.finished(self.controller.GetMyContextFromRoot(root_context))
        if done and self._finish_time is None:
            self._finish_time = self._last_time
        return done

    def stats(self) -> ControllerStats:
        c = self.controller
        return ControllerStats(
            idle_time_s=c.idle_times(self._last_time),
            grasp_compute_s=list(c.log.grasp_watch.durations),
            plan_compute_s=list(c.log.plan_watch.durations),
            failure=c.failure,
            finish_time_s=self._finish_time,
            notes={**trial_notes(c.params, c.layout, c.log),
                   "picking": [d for skill in c.picker.skills.values() for d in skill.trace_records()]},
        )


def build(builder: DiagramBuilder, station: Diagram, scenario: Scenario, spawn, rng: np.random.Generator,
          params: SingleParams = SingleParams()) -> SingleControllers:
    """Adds the single controller (and both arms' pose controllers) to a trial's builder.

    Args:
        builder: The builder holding the station.
        station: The station.
        scenario: Its scenario (one of ``layout.SCENARIO_ROUTES``).
        spawn: The trial's scene (unused: the controller sees the bins through its cameras).
        rng: The trial's random generator (grasp sampling).
        params: The design's settings (e.g. ``SingleParams(planner="clearance")``).

    Returns:
        The controllers, for the runner.
    """
    def checked(layout, plants, cameras, rng, params):
        return SingleController(layout, plants, cameras, rng, params, ArmClearance(station, scenario, plants))

    return SingleControllers(add_controller(builder, station, scenario, rng, params, checked))


def add_controller(builder: DiagramBuilder, station: Diagram, scenario: Scenario, rng: np.random.Generator,
                   params: SingleParams = SingleParams(), controller_type=SingleController):
    """Adds one controller of both arms, wired to both arms, both grippers and both source bins' cameras.

    Args:
        builder: The builder holding the station.
        station: The station.
        scenario: Its scenario (one of ``layout.SCENARIO_ROUTES``).
        rng: The trial's random generator (the controller's grasp sampling draws its seed from it).
        params: The design's settings (the layout's among them).
        controller_type: Makes the controller from (layout, {arm: controller plant}, {arm: cameras},
            rng, params), with ``SingleController``'s ports.

    Returns:
        The controller, named ``single_controller``.
    """
    layout = layout_for(station, scenario, params)
    pose_controllers, cameras, controller_plants = add_arm_wiring(builder, station, scenario, layout)
    controller = builder.AddSystem(controller_type(
        layout, controller_plants, cameras, np.random.default_rng(rng.integers(2**32)), params))
    controller.set_name("single_controller")
    connect_controller(builder, station, scenario, controller, pose_controllers, cameras)
    return controller


def add_arm_wiring(builder: DiagramBuilder, station: Diagram, scenario: Scenario, layout: Layout):
    """Adds each arm's pose controller and names the cameras its controller reads.

    Args:
        builder: The builder holding the station.
        station: The station.
        scenario: Its scenario.
        layout: The design's layout (each arm's source region and its cameras).

    Returns:
        ({arm: pose controller}, {arm: its source's cameras}, {arm: its controller plant}).
    """
    plant = station_plant(station)
    plant_context = plant.CreateDefaultContext()
    pose_controllers = {arm: add_pose_controller(builder, station, scenario, arm) for arm in layout.source}
    cameras = {arm: [CameraView(c, camera_pose(plant, plant_context, scenario.camera(c)).translation())
                     for c in layout.source[arm].region.cameras]
               for arm in layout.source}
    return pose_controllers, cameras, {arm: pc.controller_plant() for arm, pc in pose_controllers.items()}


def connect_controller(builder: DiagramBuilder, station: Diagram, scenario: Scenario, controller,
                       pose_controllers: dict, cameras: dict[str, list[CameraView]]) -> None:
    """Connects a both-arm controller: the arms' states and the clouds in, the gripper poses and openings out.

    Args:
        builder: The builder holding the station and the controller.
        station: The station.
        scenario: Its scenario.
        controller: The controller (ports ``<arm>.iiwa_state``, ``<arm>.wsg_state``, ``<camera>.point_cloud``
            in; ``<arm>.X_WG_desired``, ``<arm>.wsg_position`` out).
        pose_controllers: {arm: its pose controller}.
        cameras: {arm: the cameras it reads}.
    """
    for arm, pose_controller in pose_controllers.items():
        config = scenario.arms[arm]
        builder.Connect(station.GetOutputPort(f"{config.iiwa}.state_estimated"), controller.GetInputPort(f"{arm}.iiwa_state"))
        builder.Connect(station.GetOutputPort(f"{config.wsg}.state_measured"), controller.GetInputPort(f"{arm}.wsg_state"))
        builder.Connect(controller.GetOutputPort(f"{arm}.X_WG_desired"), pose_controller.GetInputPort("X_WG_desired"))
        builder.Connect(controller.GetOutputPort(f"{arm}.wsg_position"), station.GetInputPort(f"{config.wsg}.position"))
    for camera in {c.name for views in cameras.values() for c in views}:
        builder.Connect(station.GetOutputPort(f"{camera}.point_cloud"), controller.GetInputPort(f"{camera}.point_cloud"))

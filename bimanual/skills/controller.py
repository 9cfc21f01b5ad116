"""What every arm controller does, whatever the design: see, choose a grasp, move, check the grip.

These are plain functions and two small LeafSystem bases (following key-frame plans, and reading
the arms' ports); the design modules (``geofenced``, ``signaling``, ``single``) arrange them into
state machines.
"""

from __future__ import annotations

import dataclasses as dc
import time
from collections.abc import Callable, Sequence
from enum import Enum

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.perception import PointCloud
from pydrake.systems.framework import Context, LeafSystem

from bimanual.skills.motion import gripper_frame
from bimanual.station.geometry import Box
from bimanual.skills.perception import LookReuse, fuse_camera_clouds
from bimanual.station.scenario import Region
from bimanual.skills.trajectories import WSG_OPEN, KeyframePlan

GRIP_MIN_OPENING = 0.004  # m: a closed gripper whose fingers are farther apart than this holds something


@dc.dataclass(frozen=True)
class CameraView:
    """A camera an arm's controller reads: its name and where it is (for orienting normals)."""

    name: str
    p_WC: np.ndarray


@dc.dataclass(frozen=True)
class RegionView:
    """A region an arm works in, posed in world, with the scene boxes a gripper must avoid."""

    name: str
    region: Region
    X_WR: RigidTransform
    obstacles: tuple[Box, ...] = ()

    def center_W(self) -> np.ndarray:
        """Returns the region's centre in world."""
        return self.X_WR.multiply(np.asarray(self.region.center, dtype=float))


def region_cloud_from(clouds: list[PointCloud], cameras: list[CameraView], view: RegionView,
                      no_normals: Sequence[Box] = (), thin_size: float | None = None,
                      reuse: LookReuse | None = None) -> PointCloud:
    """Returns a region's fused cloud, bin walls and floor removed, from cameras' raw clouds (the
    points in ``no_normals`` boxes get no normal fit; ``thin_size``: each camera's thinning voxel
    before the fit if not the default; ``reuse``: a camera seeing the points of its last fitted
    look gets that look's cloud: ``fuse_camera_clouds``)."""
    return fuse_camera_clouds(clouds, [c.p_WC for c in cameras], view.X_WR, view.region, walls=view.obstacles,
                              no_normals=no_normals, thin_size=thin_size, reuse=reuse)


def gripper_pose(controller_plant: MultibodyPlant, plant_context: Context, q: np.ndarray) -> RigidTransform:
    """Returns X_WG from the arm's own joint positions (forward kinematics of its plant)."""
    controller_plant.SetPositions(plant_context, q)
    return gripper_frame(controller_plant).CalcPoseInWorld(plant_context)


def holds_object(wsg_state: np.ndarray) -> bool:
    """True if the fingers stopped apart (on an object) rather than closing on nothing."""
    return float(wsg_state[0]) > GRIP_MIN_OPENING


def down_pose(p_WG: np.ndarray, x_W: np.ndarray) -> RigidTransform:
    """Returns a gripper pose at p_WG approaching straight down, fingers closing along x_W.

    Args:
        p_WG: Gripper position.
        x_W: Horizontal direction for the closing axis G_x (made horizontal and unit).
    """
    x = np.array([x_W[0], x_W[1], 0.0])
    x /= np.linalg.norm(x)
    y = np.array([0.0, 0.0, -1.0])
    return RigidTransform(RotationMatrix(np.column_stack([x, y, np.cross(x, y)])), p_WG)


class Stopwatch:
    """Accumulates wall-clock durations of repeated computations (grasp choice, planning)."""

    def __init__(self) -> None:
        self.durations: list[float] = []
        self._start = 0.0

    def __enter__(self) -> "Stopwatch":
        self._start = time.perf_counter()
        return self

    def __exit__(self, *exc) -> None:
        self.durations.append(time.perf_counter() - self._start)


@dc.dataclass
class ArmMemory:
    """The mutable part of one arm's state machine (kept in the controller's abstract state).

    A design subclasses it with typed fields for what its arms remember (attempt counts, the
    grasp chosen, ...). Each control step updates a shallow copy (``copy``), so a step replaces
    a field's value rather than changing a list or dict in place.

    Attributes:
        mode: The arm's current mode (a member of the design's mode Enum).
        plan: The key-frame plan it follows (None before the first).
        mode_since: When it entered the mode (s).
    """

    mode: Enum | str = "start"
    plan: KeyframePlan | None = None
    mode_since: float = 0.0

    def enter(self, mode: Enum | str, t: float, plan: KeyframePlan | None = None) -> None:
        """Switches to ``mode`` at time t (keeping the plan unless a new one is given)."""
        self.mode, self.mode_since = mode, t
        if plan is not None:
            self.plan = plan

    def plan_done(self, t: float) -> bool:
        """True when the current plan's last key frame has passed."""
        return self.plan is None or t >= self.plan.end_time

    def copy(self) -> "ArmMemory":
        """Returns the copy that the next control step updates (the context keeps this one)."""
        return dc.replace(self)


class PlanFollowingController(LeafSystem):
    """A LeafSystem base for arm controllers that follow key-frame plans.

    Subclasses declare their inputs and implement ``step(context, memories)``, called every
    ``period_s`` with a copy of each arm's memory (of the type ``memory`` makes) to update. The
    outputs ``X_WG_desired`` and ``wsg_position`` (prefixed ``<arm>.`` when it drives two arms)
    evaluate each arm's current plan at the context time.
    """

    def __init__(self, arm_names: tuple[str, ...], period_s: float = 0.05,
                 memory: Callable[[], ArmMemory] = ArmMemory):
        super().__init__()
        self._arm_names = arm_names
        self.events: list[tuple[float, str, str, str]] = []  # (time, arm, new mode, why): the trace
        self._memory_index = self.DeclareAbstractState(AbstractValue.Make({a: memory() for a in arm_names}))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._update)
        prefix = (lambda a: "") if len(arm_names) == 1 else (lambda a: f"{a}.")
        for arm in arm_names:
            self.DeclareAbstractOutputPort(f"{prefix(arm)}X_WG_desired", lambda: AbstractValue.Make(RigidTransform()),
                                           lambda c, out, arm=arm: out.set_value(self._pose(c, arm)))
            self.DeclareVectorOutputPort(f"{prefix(arm)}wsg_position", 1,
                                         lambda c, out, arm=arm: out.SetAtIndex(0, self._opening(c, arm)))

    def enter(self, memory: ArmMemory, arm: str, mode: Enum | str, t: float, plan: KeyframePlan | None = None,
              why: str = "") -> None:
        """Switches an arm's state machine to ``mode`` and records the transition in ``events``
        (by the mode's value, e.g. ``"choose"``)."""
        memory.enter(mode, t, plan)
        self.events.append((round(t, 3), arm, mode.value if isinstance(mode, Enum) else mode, why))

    def memories(self, context: Context) -> dict[str, ArmMemory]:
        """Returns the arms' memories in a context (read only)."""
        return context.get_abstract_state(self._memory_index).get_value()

    def _update(self, context: Context, state) -> None:
        memories = {a: m.copy() for a, m in self.memories(context).items()}
        self.step(context, memories)
        state.get_mutable_abstract_state(self._memory_index).set_value(memories)

    def step(self, context: Context, memories: dict[str, ArmMemory]) -> None:
        """Advances the state machines; override."""
        raise NotImplementedError

    def _pose(self, context: Context, arm: str) -> RigidTransform:
        plan = self.memories(context)[arm].plan
        return plan.pose_at(context.get_time()) if plan is not None else self.initial_pose(context, arm)

    def _opening(self, context: Context, arm: str) -> float:
        plan = self.memories(context)[arm].plan
        return plan.opening_at(context.get_time()) if plan is not None else self.initial_opening(arm)

    def initial_pose(self, context: Context, arm: str) -> RigidTransform:
        """The pose commanded before the first plan (override: the arm's current pose)."""
        raise NotImplementedError

    def initial_opening(self, arm: str) -> float:
        """The finger opening commanded before the first plan."""
        return 0.1


@dc.dataclass
class StepPercepts:
    """One arm's view of one control step of a ``SensingController``, for its transition table:
    the guards read it, the mode's activity leaves what it found in ``choice``, and a row's action
    leaves the plan of the mode entered in ``plan`` (None: keep the current one).

    Attributes:
        controller: The controller (its skills and inputs serve the activity and the actions).
        context: The controller's context this step.
        memory: The arm's memory (the copy this step updates).
        arm: The arm.
        t: Now (s).
        X_WG: The gripper's measured pose.
    """

    controller: "SensingController"
    context: Context
    memory: ArmMemory
    arm: str
    t: float
    X_WG: RigidTransform
    choice: object = None
    plan: KeyframePlan | None = None

    @property
    def q(self) -> np.ndarray:
        """The arm's measured joint positions."""
        return self.controller.q(self.context, self.arm)

    @property
    def plan_done(self) -> bool:
        """True once the arm's current plan has ended."""
        return self.memory.plan_done(self.t)


class SensingController(PlanFollowingController):
    """A PlanFollowingController that reads its arms, grippers and cameras on named input ports.

    Per arm ``iiwa_state`` ([q, v]) and ``wsg_state`` ([opening, rate]), prefixed ``<arm>.`` when
    it drives two arms like the outputs, and one ``<camera>.point_cloud`` per camera any arm reads.
    Before an arm's first plan it is commanded to stay where it is, fingers open. Subclasses
    implement ``step``.

    Args:
        plants: {arm: its controller plant} (forward kinematics of its joints).
        cameras: {arm: the cameras it reads}.
        period_s: The control period (s).
        memory: Makes an arm's memory.
    """

    def __init__(self, plants: dict[str, MultibodyPlant], cameras: dict[str, list[CameraView]],
                 period_s: float = 0.05, memory: Callable[[], ArmMemory] = ArmMemory):
        super().__init__(tuple(plants), period_s, memory)
        self.plants, self.cameras = plants, cameras
        self._plant_contexts = {arm: plant.CreateDefaultContext() for arm, plant in plants.items()}
        prefix = (lambda arm: "") if len(plants) == 1 else (lambda arm: f"{arm}.")
        self._iiwa = {arm: self.DeclareVectorInputPort(f"{prefix(arm)}iiwa_state", 2 * plant.num_positions())
                      for arm, plant in plants.items()}
        self._wsg = {arm: self.DeclareVectorInputPort(f"{prefix(arm)}wsg_state", 2) for arm in plants}
        self._clouds = {name: self.DeclareAbstractInputPort(f"{name}.point_cloud", AbstractValue.Make(PointCloud()))
                        for name in sorted({c.name for views in cameras.values() for c in views})}

    def q(self, context: Context, arm: str) -> np.ndarray:
        """Returns the arm's measured joint positions."""
        return self._iiwa[arm].Eval(context)[: self.plants[arm].num_positions()]

    def wsg(self, context: Context, arm: str) -> np.ndarray:
        """Returns the arm's gripper state [opening (m), opening rate (m/s)]."""
        return self._wsg[arm].Eval(context)

    def X_WG(self, context: Context, arm: str) -> RigidTransform:
        """Returns the arm's measured gripper pose (forward kinematics of its joints)."""
        return gripper_pose(self.plants[arm], self._plant_contexts[arm], self.q(context, arm))

    def region_cloud(self, context: Context, arm: str, view: RegionView, no_normals: Sequence[Box] = (),
                     thin_size: float | None = None) -> PointCloud:
        """Returns a region's cloud, walls and floor removed, fused from the cameras the arm reads
        (no normal fit in the ``no_normals`` boxes, ``thin_size``: ``fuse_camera_clouds``)."""
        views = self.cameras[arm]
        return region_cloud_from([self._clouds[c.name].Eval(context) for c in views], views, view, no_normals,
                                 thin_size)

    def percepts(self, context: Context, memory: ArmMemory, arm: str) -> StepPercepts:
        """Returns the arm's percepts at this step (its measured gripper pose, its memory, now)."""
        return StepPercepts(self, context, memory, arm, context.get_time(), self.X_WG(context, arm))

    def initial_pose(self, context: Context, arm: str) -> RigidTransform:
        return self.X_WG(context, arm)

    def initial_opening(self, arm: str) -> float:
        return WSG_OPEN

"""The state machine of one geofenced arm: its modes, its memory, and its transition table.

An arm waits for the spawned objects to settle, then repeats: look for a grasp in its own half of
the source bin (CHOOSE), pick (PICK), carry the object along its pre-planned path (CARRY), release
it and come back the same way (RETURN). Fingers that close on nothing open and back off (RECOVER);
after ``max_attempts`` such failures near one spot the arm ignores that spot. It parks at its safe
location (DONE) once its half is empty, after ``max_grasp_searches`` fruitless searches in a row,
or if it misses its drop-off. ``TABLE`` is the whole of it; ``state_machine.draw(TABLE,
Mode.START, ACTIVITIES)`` draws it.
"""

from __future__ import annotations

import dataclasses as dc
from enum import Enum
from typing import Protocol

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.perception import PointCloud
from pydrake.systems.framework import Context

from bimanual.designs.geofenced.motions import carry_plan, park_plan, pick_plan, recover_plan, return_plan
from bimanual.designs.geofenced.params import GeofenceParams
from bimanual.designs.geofenced.workspace import ArmWorkspace
from bimanual.skills.controller import ArmMemory, Stopwatch, holds_object
from bimanual.skills.grasping import GraspResult
from bimanual.skills.picking import reachable_grasp
from bimanual.skills.state_machine import Activity, Transition
from bimanual.skills.trajectories import KeyframePlan


class Mode(Enum):
    """The modes of one geofenced arm (values are the names its event trace records)."""

    START = "start"
    CHOOSE = "choose"
    PICK = "pick"
    CARRY = "carry"
    RECOVER = "recover"
    RETURN = "return"
    DONE = "done"


@dc.dataclass
class GeofencedMemory(ArmMemory):
    """What one geofenced arm remembers between control steps.

    Attributes:
        mode: The arm's current mode.
        searches: Grasp searches in a row that found no grasp to pick.
        grasp_at: Where the current pick grasps (p_WG), None before the first.
        attempts: Failed grasps per spot ({p_WG rounded to cm: count}).
        given_up: Spots the arm no longer looks at (p_WG each).
        delivered: Objects it released over the destination.
    """

    mode: Mode = Mode.START
    searches: int = 0
    grasp_at: np.ndarray | None = None
    attempts: dict[tuple[float, ...], int] = dc.field(default_factory=dict)
    given_up: tuple[np.ndarray, ...] = ()
    delivered: int = 0


class Arm(Protocol):
    """What the activity and the actions use of an arm's controller (``GeofencedArmController``)."""

    params: GeofenceParams
    workspace: ArmWorkspace
    plant: MultibodyPlant  # the arm's controller plant (for inverse kinematics)
    grasp_watch: Stopwatch  # times the grasp searches
    plan_watch: Stopwatch  # times the reachability checks and the plans
    failure: str | None  # why the arm stopped short of emptying its half, if it did
    done_time: float | None  # when it parked (s)

    def own_half_cloud(self, context: Context, given_up: tuple[np.ndarray, ...]) -> PointCloud:
        """The source bin's cloud in the arm's half, minus the given-up spots."""

    def grasp_an_object(self, cloud: PointCloud, searches: int) -> GraspResult:
        """A grasp search over the cloud's objects."""


@dc.dataclass
class Percepts:
    """One arm's view of a control step, which the guards read.

    The CHOOSE activity adds the grasp it found; a row's action writes the plan and the reason of
    the mode it enters. ``arm`` (the controller: workspace, plant, perception, stopwatches) and
    ``context`` serve the activity and the actions, never the guards.

    Attributes:
        arm: The arm's controller.
        context: The controller's context this step.
        memory: The arm's memory (the copy this step updates).
        t: Now (s).
        q: The arm's joint positions.
        X_WG: The gripper's pose, from q.
        wsg_state: The gripper's [opening (m), opening rate (m/s)].
        grasp: The CHOOSE activity's grasp search (None: the arm's half is empty).
        X_WG_grasp: The reachable grasp pose it found, or None.
        plan: The plan of the mode entered (None: keep the current one).
        why: The reason recorded with the transition ("": the row's label).
    """

    arm: Arm
    context: Context
    memory: GeofencedMemory
    t: float
    q: np.ndarray
    X_WG: RigidTransform
    wsg_state: np.ndarray
    grasp: GraspResult | None = None
    X_WG_grasp: RigidTransform | None = None
    plan: KeyframePlan | None = None
    why: str = ""

    @property
    def params(self) -> GeofenceParams:
        """The design's settings."""
        return self.arm.params

    @property
    def plan_done(self) -> bool:
        """True once the current plan's last key frame has passed."""
        return self.memory.plan_done(self.t)

    @property
    def holding(self) -> bool:
        """True if the fingers stopped apart, on an object."""
        return holds_object(self.wsg_state)

    @property
    def drop_off_miss_m(self) -> float:
        """How far the gripper is from the current plan's last key frame (m)."""
        return float(np.linalg.norm(self.X_WG.translation() - self.memory.plan.poses[-1].translation()))


# -- the CHOOSE activity ------------------------------------------------------------------------

def look_for_grasp(p: Percepts) -> None:
    """Perceives the arm's half and searches it for a grasp the arm can reach.

    Stores the search on ``p.grasp`` (None if the half holds too few points) and the reachable
    grasp on ``p.X_WG_grasp``; a search that finds no grasp, or one out of reach, counts in
    ``memory.searches``, a grasp found resets it.
    """
    arm, memory = p.arm, p.memory
    with arm.grasp_watch:
        cloud = arm.own_half_cloud(p.context, memory.given_up)
        enough = cloud.size() >= p.params.search.min_object_points
        p.grasp = arm.grasp_an_object(cloud, memory.searches) if enough else None
    if p.grasp is None:
        return
    if not p.grasp.found:
        memory.searches += 1
        return
    memory.searches = 0
    with arm.plan_watch:
        p.X_WG_grasp = reachable_grasp(p.grasp, arm.plant, p.q, p.X_WG)
    if p.X_WG_grasp is None:
        memory.searches += 1


# -- the actions --------------------------------------------------------------------------------

def _park(p: Percepts, why: str, failure: str | None = None) -> None:
    """Plans the move to the safe location, records why the arm stops (and its failure, if any)."""
    if failure is not None:
        p.arm.failure = p.arm.failure or failure
    p.plan = park_plan(p.X_WG, p.arm.workspace.path[0], p.t)
    p.why = why
    if p.arm.done_time is None:
        p.arm.done_time = p.t


def park_empty(p: Percepts) -> None:
    """Parks: nothing left in the arm's half."""
    _park(p, "its half is empty")


def stop_searching(p: Percepts) -> None:
    """Parks and reports that no grasp was found."""
    _park(p, f"{p.memory.searches} searches found no grasp: {p.grasp.reason}", failure="no grasp found")


def start_pick(p: Percepts) -> None:
    """Plans the pick of the grasp found and remembers where it grasps."""
    with p.arm.plan_watch:
        p.plan = pick_plan(p.X_WG, p.X_WG_grasp, p.t, p.params.carry)
    p.memory.grasp_at = p.X_WG_grasp.translation()
    p.why = f"grasp at {np.round(p.X_WG_grasp.translation(), 3)}, cost {p.grasp.cost:.2f}"


def retry(p: Percepts) -> None:
    """Counts the failed grasp at its spot (giving the spot up after ``max_attempts``), opens and backs off."""
    spot = p.memory.grasp_at
    key = tuple(np.round(spot, 2))
    attempts = p.memory.attempts.get(key, 0) + 1
    p.memory.attempts = {**p.memory.attempts, key: attempts}
    if attempts >= p.params.search.max_attempts:
        p.memory.given_up = (*p.memory.given_up, np.asarray(spot))
    p.plan = recover_plan(p.X_WG, p.t)
    p.why = f"fingers closed on nothing (attempt {attempts})"


def start_carry(p: Percepts) -> None:
    """Plans the carry: up to the safe height, then along the path to the drop-off."""
    with p.arm.plan_watch:
        p.plan = carry_plan(p.X_WG, p.arm.workspace.path, p.t, p.params.path.safe_height, p.params.carry)
    p.why = f"holding, opening {p.wsg_state[0]:.3f} m"


def stop_unreachable(p: Percepts) -> None:
    """Parks and reports that the drop-off is out of reach."""
    _park(p, f"did not reach the drop-off ({np.round(p.X_WG.translation(), 3)})", failure="unreachable")


def release(p: Percepts) -> None:
    """Opens over the destination and plans the way back; counts the delivery if it still held the object."""
    p.plan = return_plan(p.X_WG, p.memory.plan, p.t)
    if p.holding:
        p.memory.delivered += 1
    p.why = "released over the destination" if p.holding else "arrived empty-handed: the object slipped out"


# -- the table ----------------------------------------------------------------------------------

def _searched_in_vain(p: Percepts) -> bool:
    return not p.grasp.found and p.memory.searches >= p.params.search.max_grasp_searches


def _missed_drop_off(p: Percepts) -> bool:
    return p.plan_done and p.drop_off_miss_m > p.params.carry.arrival_tolerance


TABLE = (
    #          from          guard (pure)                              to            action            label
    Transition(Mode.START,   lambda p: p.t >= p.params.settle_s,       Mode.CHOOSE,  None,             "objects settled"),
    Transition(Mode.CHOOSE,  lambda p: p.grasp is None,                Mode.DONE,    park_empty,       "its half is empty"),
    Transition(Mode.CHOOSE,  _searched_in_vain,                        Mode.DONE,    stop_searching,   "no grasp found, again"),
    Transition(Mode.CHOOSE,  lambda p: p.X_WG_grasp is not None,       Mode.PICK,    start_pick,       "reachable grasp"),
    Transition(Mode.PICK,    lambda p: p.plan_done and not p.holding,  Mode.RECOVER, retry,            "closed on nothing"),
    Transition(Mode.PICK,    lambda p: p.plan_done,                    Mode.CARRY,   start_carry,      "holds"),
    Transition(Mode.CARRY,   _missed_drop_off,                         Mode.DONE,    stop_unreachable, "missed the drop-off"),
    Transition(Mode.CARRY,   lambda p: p.plan_done,                    Mode.RETURN,  release,          "at the drop-off"),
    Transition(Mode.RECOVER, lambda p: p.plan_done,                    Mode.CHOOSE,  None,             "recover done"),
    Transition(Mode.RETURN,  lambda p: p.plan_done,                    Mode.CHOOSE,  None,             "return done"),
)
"""One arm's transitions, in priority order: the first row out of the mode whose guard holds is taken."""

ACTIVITIES = (Activity(Mode.CHOOSE, look_for_grasp, "look for a grasp in its half"),)
"""CHOOSE perceives and searches on every step it spends there, before its guards are read."""

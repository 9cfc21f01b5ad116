"""The state machine of one geofenced arm: its modes, its memory, and its transition table.

An arm waits for the spawned objects to settle, then repeats: look for a grasp in its own half of
the source bin (CHOOSE, the shared ``skills.bin_picking`` skill, which pauses between fruitless
searches), pick (PICK), carry the object along its pre-planned path (CARRY), release it and come
back the same way (RETURN). An object the skill would give up for lack of finger room beside the
fence or a wall it drags off it first, if the design admits the drag (DRAG, ``off_fence``), then
looks again. Fingers that close on nothing open and back off (RECOVER); after
``max_attempts`` such failures near one spot the arm ignores that spot, and after
``max_object_attempts`` on one object that whole object. It parks at its safe
location (DONE) once its half is empty (and idles there: the paper's uneven-split case) or if it
misses its drop-off; objects on which ``max_grasp_searches`` searches in a row find no grasp it
gives up (a failure) and goes on with the rest. ``TABLE`` is the whole of it; ``state_machine.draw(TABLE,
Mode.START, ACTIVITIES)`` draws it.
"""

from __future__ import annotations

import dataclasses as dc
from enum import Enum
from typing import Protocol

import numpy as np
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud
from pydrake.systems.framework import Context

from bimanual.designs.geofenced.motions import carry_plan, park_plan, pick_plan, recover_plan, return_plan
from bimanual.designs.geofenced.params import GeofenceParams
from bimanual.designs.geofenced.releases import (Released, choose_drop_off, largest_extent, lowest_above_released,
                                                 object_radius, released_here)
from bimanual.designs.geofenced.workspace import (ArmWorkspace, carry_heights, floor_height, hang_below_pads,
                                                  reach_from_pads)
from bimanual.skills.bin_picking import BinPicker, PickChoice, PickState, closed_on_object
from bimanual.skills.controller import ArmMemory, Stopwatch, holds_object
from bimanual.skills.grasping import GripperModel
from bimanual.skills.off_wall import OffWallParams, drag_plan
from bimanual.skills.state_machine import Activity, Transition
from bimanual.skills.trajectories import KeyframePlan


class Mode(Enum):
    """The modes of one geofenced arm (values are the names its event trace records)."""

    START = "start"
    CHOOSE = "choose"
    PICK = "pick"
    CARRY = "carry"
    DRAG = "drag"
    RECOVER = "recover"
    RETURN = "return"
    DONE = "done"


@dc.dataclass
class GeofencedMemory(ArmMemory):
    """What one geofenced arm remembers between control steps.

    Attributes:
        mode: The arm's current mode.
        picking: What its bin picking remembers (searches, failed grasps, given-up spots).
        grasp_X_WG: The current pick's grasp, None before the first.
        hang_m: How far the current pick's object reaches below the pads (m, from its cloud).
        reach_m: How far it, or the gripper, reaches from the pads' centre horizontally, [along the
            closing axis, across it] (m, from its cloud).
        radius_m: How far the current pick's object reaches horizontally from the pads (m).
        height_m: How high (m) it may stand once let go (``releases.largest_extent``).
        delivered: Objects it released over the destination.
        released: What it remembers of them (``releases``).
        turned: The current carry is already re-planned with the wrist turned the other way.
    """

    mode: Mode = Mode.START
    picking: PickState = PickState()
    grasp_X_WG: RigidTransform | None = None
    hang_m: float = 0.0
    reach_m: np.ndarray | None = None
    radius_m: float = 0.0
    height_m: float = 0.0
    delivered: int = 0
    released: tuple[Released, ...] = ()
    turned: bool = False

    def copy(self) -> GeofencedMemory:
        """Returns a copy to update (every field is immutable or replaced, never mutated)."""
        return dc.replace(self)


class Arm(Protocol):
    """What the activity and the actions use of an arm's controller (``GeofencedArmController``)."""

    params: GeofenceParams
    workspace: ArmWorkspace
    picker: BinPicker  # chooses its grasps in its half
    off_wall: OffWallParams | None  # how it drags an object off the fence or a wall
    grasp_watch: Stopwatch  # times the grasp searches
    plan_watch: Stopwatch  # times the plans
    failure: str | None  # why the arm stopped short of emptying its half, if it did
    done_time: float | None  # when it parked (s)
    emptied_at: float | None  # when it found its half empty (s)

    def source_cloud(self, context: Context) -> tuple[PointCloud, np.ndarray]:
        """The source bin's cloud, and which of its points lie in the arm's half."""

    def search_model(self, searches: int) -> GripperModel:
        """The gripper model a search checks its candidates with, after ``searches`` fruitless ones."""


@dc.dataclass
class Percepts:
    """One arm's view of a control step, which the guards read.

    The CHOOSE activity adds its picking choice; a row's action writes the plan and the reason of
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
        choice: The CHOOSE activity's picking choice (None: it did not look).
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
    choice: PickChoice | None = None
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
    def closed_on_object(self) -> bool:
        """True if the closed fingers stopped on an object (not at the full opening)."""
        return closed_on_object(self.wsg_state)

    @property
    def drop_off_miss_m(self) -> float:
        """How far the gripper is (m) from the current plan's last key frame, or from the straight
        descent onto it (from the key frame ``over_drop``): an object already lying under the
        drop-off may stop the descent, and the release happens where it stopped."""
        plan, p = self.memory.plan, self.X_WG.translation()
        end = plan.poses[-1].translation()
        if "over_drop" not in plan.labels:
            return float(np.linalg.norm(p - end))
        top = plan.pose("over_drop").translation()
        d = top - end
        s = float(np.clip((p - end) @ d / max(float(d @ d), 1e-12), 0.0, 1.0))
        return float(np.linalg.norm(p - (end + s * d)))


# -- the CHOOSE activity ------------------------------------------------------------------------

def look_for_grasp(p: Percepts) -> None:
    """Perceives the source bin and lets the picking skill choose a grasp in the arm's half
    (``p.choice``); between fruitless searches it only waits."""
    arm, memory = p.arm, p.memory
    if p.t < memory.picking.next_search_s:
        return
    with arm.grasp_watch:
        cloud, own = arm.source_cloud(p.context)
        arm.picker.gripper = arm.search_model(memory.picking.searches)
        p.choice = arm.picker.choose(cloud, own, p.q, p.X_WG, p.t, memory.picking)
    memory.picking = p.choice.state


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
    """Parks and idles: nothing is left in the arm's half (the other half may still hold objects)."""
    p.arm.emptied_at = round(p.t, 3)
    _park(p, "its half is empty")


def give_up_objects(p: Percepts) -> None:
    """Records that no grasp was found on the objects the skill gave up on; the arm goes on with the rest."""
    p.arm.failure = p.arm.failure or "no grasp found"
    p.why = (f"{p.params.picking.max_grasp_searches} searches found no grasp ({p.choice.why}): "
             f"gives up the {p.choice.gave_up} objects it tried")


def start_pick(p: Percepts) -> None:
    """Plans the pick of the grasp found and remembers where it grasps."""
    X_WG = p.choice.X_WG
    with p.arm.plan_watch:
        p.plan = pick_plan(p.X_WG, X_WG, p.t, p.params.carry)
    p.memory.grasp_X_WG = X_WG
    p.memory.hang_m = hang_below_pads(p.choice.target, X_WG, p.arm.picker.gripper)
    p.memory.reach_m = reach_from_pads(p.choice.target, X_WG, p.arm.picker.gripper)
    p.memory.radius_m = object_radius(p.choice.target, X_WG, p.arm.picker.gripper)
    p.memory.height_m = largest_extent(p.choice.target, floor_height(p.arm.workspace.source))
    p.why = (f"grasp at {np.round(X_WG.translation(), 3)}, cost {p.choice.grasp.cost:.2f}, "
             f"object {p.memory.hang_m:.3f} m below the pads")


def start_drag(p: Percepts) -> None:
    """Plans the skill's drag of an object off the fence or a wall (``off_wall.drag_plan``),
    from the safe height; the arm looks again after it."""
    move = p.choice.off_wall
    with p.arm.plan_watch:
        p.plan = drag_plan(move, p.X_WG, p.t, p.params.path.safe_height, p.arm.off_wall)
    p.why = (f"no finger room ({p.choice.why}): drags the object at {np.round(move.p_WPress, 3)} "
             f"{p.arm.off_wall.drag:.2f} m along {np.round(move.away_W, 2)}")


def retry(p: Percepts) -> None:
    """Counts the failed grasp (the skill gives its spot up after ``max_attempts``, its object after
    ``max_object_attempts``), opens and backs off."""
    X_WG = p.memory.grasp_X_WG
    p.memory.picking, attempts, gave_up = p.arm.picker.failed_grasp(p.memory.picking, X_WG,
                                                                   X_WG.multiply(p.arm.picker.gripper.pad_center_G), p.t)
    p.plan = recover_plan(p.X_WG, p.t)
    p.why = f"fingers closed on nothing (attempt {attempts}{', gives the spot up' if gave_up else ''})"


def start_carry(p: Percepts) -> None:
    """Plans the carry: up to a height where the object clears the bins' walls, along the path at
    that height to this delivery's drop-off, and straight down to the object's release height."""
    _plan_carry(p)
    p.why = f"holding, opening {p.wsg_state[0]:.3f} m"


def carry_other_way(p: Percepts) -> None:
    """Re-plans a carry that stopped short of its drop-off from where the gripper stands, each way
    point turned half a turn about the approach axis: the same hold, the wrist turning the other
    way. A carry round the base turns the gripper, and can take the last wrist joint to its limit
    and stall there; the turn runs away from that limit (the joint turns the gripper about +G_y)."""
    miss = p.drop_off_miss_m
    _plan_carry(p, turn=-1.0 if p.q[6] > 0.0 else 1.0)
    p.why = f"stopped {miss:.2f} m short of the drop-off: turns the wrist the other way"


def _plan_carry(p: Percepts, turn: float = 0.0) -> None:
    """Plans this delivery's carry from the gripper's pose now (``carry_plan``): to the drop-off
    least covered by the arm's earlier releases, the object lowered no nearer to them than
    ``drop_clearance`` (``releases``)."""
    workspace, memory = p.arm.workspace, p.memory
    reach = float(np.max(memory.reach_m)) if memory.reach_m is not None else memory.radius_m
    path = workspace.path_to(choose_drop_off(workspace.drop_offs, memory.released, reach))
    above = lowest_above_released(memory.released, path[-1].translation(), reach, p.params.path.drop_clearance)
    heights = carry_heights(workspace, p.params.path, memory.hang_m, memory.reach_m, path[-1], above)
    with p.arm.plan_watch:
        p.plan = carry_plan(p.X_WG, path, p.t, p.params.path.safe_height, p.params.carry, heights, turn)
    p.memory.turned = bool(turn)


def stop_unreachable(p: Percepts) -> None:
    """Parks and reports that the drop-off is out of reach."""
    _park(p, f"did not reach the drop-off ({np.round(p.X_WG.translation(), 3)})", failure="unreachable")


def release(p: Percepts) -> None:
    """Opens over the destination and plans the way back; counts the delivery if it still held the object."""
    p.plan = return_plan(p.X_WG, p.memory.plan, p.t)
    if p.holding:
        p.memory.delivered += 1
        p.memory.released = (*p.memory.released, released_here(
            p.X_WG, p.arm.picker.gripper, p.memory.radius_m, p.memory.height_m, floor_height(p.arm.workspace.destination)))
    p.why = "released over the destination" if p.holding else "arrived empty-handed: the object slipped out"


# -- the table ----------------------------------------------------------------------------------

def _missed_drop_off(p: Percepts) -> bool:
    return p.plan_done and p.drop_off_miss_m > p.params.carry.arrival_tolerance


TABLE = (
    #          from          guard (pure)                              to            action            label
    Transition(Mode.START,   lambda p: p.t >= p.params.settle_s,       Mode.CHOOSE,  None,             "objects settled"),
    Transition(Mode.CHOOSE,  lambda p: p.choice and p.choice.nothing_left, Mode.DONE, park_empty,         "its half is empty"),
    Transition(Mode.CHOOSE,  lambda p: p.choice and p.choice.gave_up, Mode.CHOOSE, give_up_objects,  "no grasp found, again"),
    Transition(Mode.CHOOSE,  lambda p: p.choice and p.choice.X_WG is not None, Mode.PICK, start_pick,    "reachable grasp"),
    Transition(Mode.CHOOSE,  lambda p: p.choice and p.choice.off_wall is not None, Mode.DRAG, start_drag, "no finger room: drag"),
    Transition(Mode.PICK,    lambda p: p.plan_done and not p.closed_on_object, Mode.RECOVER, retry,    "closed on nothing"),
    Transition(Mode.PICK,    lambda p: p.plan_done,                    Mode.CARRY,   start_carry,      "holds"),
    Transition(Mode.CARRY,   lambda p: _missed_drop_off(p) and not p.memory.turned, Mode.CARRY, carry_other_way, "short: wrist the other way"),
    Transition(Mode.CARRY,   _missed_drop_off,                         Mode.DONE,    stop_unreachable, "missed the drop-off"),
    Transition(Mode.CARRY,   lambda p: p.plan_done,                    Mode.RETURN,  release,          "at the drop-off"),
    Transition(Mode.DRAG,    lambda p: p.plan_done,                    Mode.CHOOSE,  None,             "drag done"),
    Transition(Mode.RECOVER, lambda p: p.plan_done,                    Mode.CHOOSE,  None,             "recover done"),
    Transition(Mode.RETURN,  lambda p: p.plan_done,                    Mode.CHOOSE,  None,             "return done"),
)
"""One arm's transitions, in priority order: the first row out of the mode whose guard holds is taken."""

ACTIVITIES = (Activity(Mode.CHOOSE, look_for_grasp, "look for a grasp in its half"),)
"""CHOOSE perceives and searches (or waits out the pause after a fruitless search) on every step
it spends there, before its guards are read."""

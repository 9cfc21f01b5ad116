"""The modes of each arm of the single controller, and what an arm remembers between steps."""

from __future__ import annotations

import dataclasses as dc
from enum import Enum

import numpy as np
from pydrake.math import RigidTransform

from bimanual.skills.bin_picking import PickState
from bimanual.skills.controller import ArmMemory
from bimanual.skills.grip_watch import Grip
from bimanual.skills.trajectories import WSG_OPEN, KeyframePlan, Move, plan_moves


class Mode(Enum):
    """One arm's mode. Its own transitions are ``arm_table.ARM_TABLE``; the joint ones (both
    arms at once) are the scheduler's ``JointMove`` tables."""

    START = "start"
    CHOOSE = "choose"
    PICK = "pick"
    LIFT = "lift"
    RECOVER = "recover"
    WAIT_CARRY = "wait_carry"  # holds its object at its hold pose, above the bin it grasped from
    ASIDE = "aside"  # at its waiting pose, still holding: the other arm carries first
    CARRY = "carry"
    RELEASE = "release"
    WAIT_RETURN = "wait_return"  # stands still, open, at its drop-off
    CLEAR = "clear"  # at its waiting pose, empty: out of the other arm's way
    RETURN = "return"
    DONE = "done"  # nothing left to pick: takes part in the others' joint plans from its park pose


WAITING_MODES = frozenset({Mode.WAIT_CARRY, Mode.ASIDE, Mode.WAIT_RETURN, Mode.CLEAR, Mode.DONE})
"""Joint transitions start when every arm stands still in one of these."""
IDLE_MODES = frozenset({Mode.START, *WAITING_MODES})
"""Time spent here is time spent waiting (for the other arm or for nothing)."""
JOINT_MODES = frozenset({Mode.CARRY, Mode.ASIDE, Mode.CLEAR, Mode.RETURN, Mode.DONE})
"""Modes whose plans are joint plans."""
HOLDING_MODES = frozenset({Mode.WAIT_CARRY, Mode.ASIDE})
"""Modes of an arm that stands still holding its object."""


@dc.dataclass(frozen=True)
class Delivery:
    """A release the owner of the bin has not looked at yet: where, the carried object's colours, and
    whether the fingers still held it on arrival (if not, it may have fallen into the bin on the way)."""

    p_WDrop: np.ndarray
    colour: np.ndarray | None
    held: bool = True


@dc.dataclass
class SingleArmMemory(ArmMemory):
    """What one arm of the single controller remembers.

    Attributes:
        picking: What its bin picking remembers (searches, failed grasps, given-up spots).
        grasp_at: Where the pads close on the object of the current grasp (world).
        grasp_X_WG: The current grasp's gripper pose.
        carried_colour: The colours of the object grasped (``ownership.object_colour``).
        grip: The grip watched while the object is lifted and held (``grip_watch``), or None.
        seen: The source bin's points at the arm's last look, shape (N, 3).
        foreign: Those of them that the other arm delivered.
        seen_colours: The chromaticity of ``seen``.
        delivery: The arm's last release, until the bin's owner looks at it.
        dropped_at: Where the arm released every object so far.
        stopped: The safety stop halted both arms.
    """

    mode: Mode = Mode.START
    picking: PickState = PickState()
    grasp_at: np.ndarray | None = None
    grasp_X_WG: RigidTransform | None = None
    carried_colour: np.ndarray | None = None
    grip: Grip | None = None
    seen: np.ndarray | None = None
    foreign: np.ndarray | None = None
    seen_colours: np.ndarray | None = None
    delivery: Delivery | None = None
    dropped_at: tuple[np.ndarray, ...] = ()
    stopped: bool = False


def hold_plan(memory: ArmMemory, t: float) -> KeyframePlan | None:
    """Returns a plan that holds the commanded pose, open (None before the first plan)."""
    if memory.plan is None:
        return None
    X_hold = memory.plan.pose_at(t)
    return plan_moves(X_hold, WSG_OPEN, t, [Move("hold", X_hold, WSG_OPEN, hold=0.4)])

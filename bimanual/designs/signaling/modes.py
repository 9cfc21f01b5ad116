"""The modes of the two roles, GIVER and RECEIVER, and which role a mode belongs to.

An arm's mode says its role too: after every transfer its state machine leaves the last mode of
one role for a mode of the other (``GiverMode.RELEASE`` -> ``ReceiverMode.TO_WAIT``,
``ReceiverMode.DROP`` -> ``GiverMode.SETTLE``), so the arm needs no separate role variable.
"""

from __future__ import annotations

from enum import Enum

GIVER, RECEIVER = "GIVER", "RECEIVER"


class GiverMode(Enum):
    """What the GIVER is doing: picking from its bin, carrying, offering, letting go."""

    SETTLE = "settle"  # waits for the objects to settle: at the start, and after its drop as RECEIVER
    CHOOSE = "choose"  # looks at its bin until it is still, then for a grasp
    PICK = "pick"  # grasps and lifts
    RECOVER = "recover"  # closed on nothing: opens and backs off
    CARRY = "carry"  # carries the object to the hand-over pose
    OFFER = "offer"  # stands still at the hand-over pose: in_position = 1
    RELEASE = "release"  # opens and backs off (in_position stays 1 until it has backed off)
    RETURN_OBJECT = "return_object"  # gives up: puts the object back in its bin
    DONE = "done"


class ReceiverMode(Enum):
    """What the RECEIVER is doing: waiting, taking the object, carrying it to its bin."""

    START = "start"  # waits for the objects to settle
    TO_WAIT = "to_wait"  # moves to its waiting pose
    WAIT_GIVER = "wait_giver"  # waits for in_position, then looks for a hand-over grasp
    APPROACH = "approach"  # moves to the grasp, fingers open
    CLOSING = "closing"  # closes its fingers
    REGRASP = "regrasp"  # opens and backs off to try again
    HOLDING = "holding"  # holds the object firmly: grasped = 1, until in_position falls
    DELIVER = "deliver"  # carries the object to above its bin
    DROP = "drop"  # opens above its bin
    DONE = "done"


WAIT_MODES = (ReceiverMode.WAIT_GIVER, GiverMode.OFFER, ReceiverMode.HOLDING)
"""Modes spent waiting on the channel: the time in them is the arm's idle time."""

DONE_MODES = (GiverMode.DONE, ReceiverMode.DONE)


def role_of(mode: GiverMode | ReceiverMode) -> str:
    """Returns ``GIVER`` or ``RECEIVER``: the role whose mode it is."""
    return GIVER if isinstance(mode, GiverMode) else RECEIVER


def first_mode(role: str) -> GiverMode | ReceiverMode:
    """Returns the mode an arm starts in, in its first role."""
    return GiverMode.SETTLE if role == GIVER else ReceiverMode.START

"""What one arm's transition guards read, gathered each control step (``perceive``)."""

from __future__ import annotations

import dataclasses as dc
from typing import Any

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context

from bimanual.designs.single.modes import Mode, SingleArmMemory
from bimanual.designs.single.picking import GraspSearch
from bimanual.skills.bin_picking import closed_on_object
from bimanual.skills.grip_watch import slipping
from bimanual.skills.trajectories import KeyframePlan


WATCHED = (Mode.LIFT, Mode.WAIT_CARRY)
"""Modes in which the grip is watched: the object is lifted or held above the bin it came from."""


@dc.dataclass
class ArmPercepts:
    """One arm's percepts at one step; actions leave the plan and the reason of the mode they enter.

    Attributes:
        arm: The arm.
        t: Now (s).
        plan_done: Its plan's last key frame has passed.
        settled: The spawned objects had time to settle.
        first: The arm that picks first from this arm's source bin.
        X_WG: The measured gripper pose.
        holds: The fingers stopped on an object (``closed_on_object``).
        opening_m: The measured finger opening (m).
        slipping: Why the grip lifted or held over the source bin is slipping (``grip_watch``), or "".
        arrived: It ended within ``arrival_tolerance`` of its plan's last pose, or its carries do not swing.
        arrival_error_m: Its distance from its plan's last pose (m).
        lagging: It swings and lags its commanded pose by more than ``stall_tolerance``.
        lag_m: That lag (m), or None if it does not swing or has no plan.
        search: The grasp search of this step (``CHOOSE``'s activity), or None.
        controller, context, memories: What the actions act on (guards never read them).
        plan, why: Set by the action of the row taken: the plan and reason of the mode entered.
    """

    arm: str
    t: float
    plan_done: bool
    settled: bool
    first: str
    X_WG: RigidTransform
    holds: bool
    opening_m: float
    slipping: str
    arrived: bool
    arrival_error_m: float
    lagging: bool
    lag_m: float | None
    controller: Any  # the SingleController (its picker, placer, ownership, log, enter)
    context: Context
    memories: dict[str, SingleArmMemory]
    search: GraspSearch | None = None
    plan: KeyframePlan | None = None
    why: str = ""

    @property
    def memory(self) -> SingleArmMemory:
        """The arm's memory (the copy this step updates)."""
        return self.memories[self.arm]


def perceive(controller: Any, context: Context, memories: dict[str, SingleArmMemory], arm: str,
             t: float) -> ArmPercepts:
    """Gathers one arm's percepts (pure reads of the inputs and the memories)."""
    layout, params, senses = controller.layout, controller.params, controller.senses
    memory = memories[arm]
    X_WG, wsg = senses.X_WG(context, arm), senses.wsg(context, arm)
    swings = layout.swings(arm, params.layout.swing_angle)
    lag = None
    if memory.plan is not None and swings:
        lag = float(np.linalg.norm(X_WG.translation() - memory.plan.pose_at(t).translation()))
    error = np.inf
    if memory.plan is not None:
        error = float(np.linalg.norm(X_WG.translation() - memory.plan.poses[-1].translation()))
    first = next(a for a in layout.order if layout.source[a].name == layout.source[arm].name)
    return ArmPercepts(
        arm=arm, t=t, plan_done=memory.plan_done(t), settled=t >= params.picking.settle_s, first=first,
        X_WG=X_WG, holds=closed_on_object(wsg), opening_m=wsg[0],
        slipping=slipping(memory.grip, wsg, params.picking.watch) if memory.mode in WATCHED else "",
        arrived=error <= params.safety.arrival_tolerance or not swings, arrival_error_m=error,
        lagging=lag is not None and lag > params.safety.stall_tolerance, lag_m=lag,
        controller=controller, context=context, memories=memories)

"""What one arm senses in a control step (``Percepts``), and the plan every row into ``done`` makes."""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Callable

import numpy as np
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud

from bimanual.designs.signaling.arm import HandoverArm
from bimanual.designs.signaling.memory import HandoverChoice, HandoverMemory
from bimanual.designs.signaling.params import HandoverParams
from bimanual.skills.controller import holds_object
from bimanual.skills.grasping import GraspResult
from bimanual.skills.picking import ABOVE_BIN_HEIGHT
from bimanual.skills.trajectories import WSG_CLOSED, WSG_OPEN, KeyframePlan, Move, plan_moves, raised


@dc.dataclass
class Percepts:
    """What one arm senses in a control step; its activity's findings; the row's plan.

    Built by the controller every step from its input ports. Guards read it; the mode's activity
    adds what it found; the action of the row taken sets ``plan`` and ``why``, which the
    controller uses to enter the row's target.

    Attributes:
        t: Time (s).
        memory: The arm's memory (activities and actions update it).
        arm: The arm's plant, workspace, settings and planning (``HandoverArm``).
        q: Its joint positions.
        X_WG: Its gripper's pose (forward kinematics of ``q``).
        wsg: Its gripper's [opening (m), rate (m/s)].
        peer_in_position: The other controller's ``in_position``.
        peer_grasped: The other controller's ``grasped``.
        bin_cloud: Returns its bin's fused cloud (renders its cameras: only activities call it).
        zone_cloud: Returns the hand-over zone's fused cloud; its argument, boxes whose points
            need no normals (``fuse_camera_clouds``'s ``no_normals``), defaults to none.
        grasp: The GIVER's bin grasp, once found.
        grasp_pose: Its reachable pose X_WG.
        no_grasp: Why a finished bin search found nothing (None: it did not fail).
        search_exhausted: That search was the last the GIVER makes (the bin is empty, or it gave up on what it saw).
        handover_grasp: The RECEIVER's hand-over grasp, once found.
        search_failed: The RECEIVER's search this step found nothing.
        plan: The plan the action made (None: keep the current one).
        why: The reason recorded with the transition.
    """

    t: float
    memory: HandoverMemory
    arm: HandoverArm
    q: np.ndarray
    X_WG: RigidTransform
    wsg: np.ndarray
    peer_in_position: bool = False
    peer_grasped: bool = False
    bin_cloud: Callable[[], PointCloud] | None = None
    zone_cloud: Callable[..., PointCloud] | None = None
    grasp: GraspResult | None = None
    grasp_pose: RigidTransform | None = None
    no_grasp: str | None = None
    search_exhausted: bool = False
    handover_grasp: HandoverChoice | None = None
    search_failed: bool = False
    plan: KeyframePlan | None = None
    why: str = ""

    @property
    def params(self) -> HandoverParams:
        """The arm's settings."""
        return self.arm.params

    @property
    def plan_done(self) -> bool:
        """True when the current plan's last key frame has passed."""
        return self.memory.plan_done(self.t)

    @property
    def holds(self) -> bool:
        """True if its fingers stopped apart, on an object."""
        return holds_object(self.wsg)

    @property
    def in_mode_s(self) -> float:
        """How long it has been in its mode (s)."""
        return self.t - self.memory.mode_since

    @property
    def past_plan_s(self) -> float:
        """How long ago its plan ended (s; negative before)."""
        return self.t - self.memory.plan.end_time


def finish(p: Percepts, why: str, park: bool = True, plan: KeyframePlan | None = None) -> None:
    """Sets the plan for ``done``: rise to above-bin height (``park``), stay, or follow ``plan``."""
    if plan is None:
        opening = WSG_CLOSED if p.holds else WSG_OPEN
        z_park = p.arm.workspace.own_bin.center_W()[2] + ABOVE_BIN_HEIGHT
        X_end = raised(p.X_WG, max(p.X_WG.translation()[2], z_park)) if park else p.X_WG
        plan = plan_moves(p.X_WG, opening, p.t, [Move("park" if park else "stay", X_end, opening,
                                                      hold=None if park else 0.1)])
    p.plan, p.why = plan, why

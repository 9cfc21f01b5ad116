"""The geofenced arm's drag of an object off the fence, within its own half (``skills.off_wall``).

An object lying against the arm's virtual wall leaves the fence-side finger no room: no grasp that
keeps behind the wall closes on it. The picking skill plans its drag as off any wall (the virtual
wall is one of the arm's obstacles): the closed fingers press the object's top and drag it straight
away from the walls it touches, for the fence into the arm's own half. The design admits the drag
as it admits a grasp (``OffFenceCheck``): every pose keeps the whole ``FenceGripper`` (hand and link
6's sweep, swept back along the approach) behind the virtual wall, leaning its approach toward the
fence by the least lean that does it (turned about the closing axis through the fingertips, which
still touch the press point), and the arm reaches the poses in turn. A drag toward the fence (off a
bin wall facing it) is refused: it would bring the object into the dead band.

The arm's cloud ends at the dead band (``GeofencedArmController.source_cloud``): an object against
the virtual wall shows its nearest points that much farther from it, so the design's drag counts an
object as against a wall within ``off_fence_params``'s wider gap.
"""

from __future__ import annotations

import dataclasses as dc
from typing import Sequence

import numpy as np
from pydrake.math import RigidTransform

from bimanual.designs.geofenced.workspace import FenceGripper, fence_admits
from bimanual.planning.geofence import Plane
from bimanual.skills.bin_picking import rolled
from bimanual.skills.grasping import GraspParams, flipped_grasp, wsg_gripper_model
from bimanual.skills.off_wall import DRAG_POSES, OffWallParams, reach_refusal
from bimanual.station.geometry import Box

def off_fence_params(params: OffWallParams, hidden: float) -> OffWallParams:
    """Returns the drag's settings for an arm whose cloud leaves out ``hidden`` (m) in front of its
    virtual wall (the dead band beyond the band): its ``wall_gap`` grows by that much."""
    return dc.replace(params, wall_gap=params.wall_gap + hidden)


def leaned(poses: Sequence[RigidTransform], lean: float, p_GT: np.ndarray) -> tuple[RigidTransform, ...]:
    """Returns the poses turned by ``lean`` (rad) about their closing axis G_x through the closed
    fingertips' point p_GT: the fingertips stay, the approach G_y tilts."""
    return tuple(rolled(X, lean, p_GT) for X in poses)


class OffFenceCheck:
    """The geofenced arm's admit hook for a drag off a wall (``BinPicker.admit_off_wall``).

    Args:
        plant: The arm's controller plant (its reach).
        gripper: ``fence_gripper``'s model.
        wall: The arm's virtual wall.
        fence: The geofence, normal into the arm's half.
        grasp: The grasp search's settings (the fence check's margin and approach sweep).
        max_lean: The largest lean (rad) of the drag's approach toward the fence.
        lean_step: Leans are tried in steps of this (rad), the least first.
        reach_tries: Leaned pose sets the fence admits whose reach is checked, at most.
    """

    def __init__(self, plant, gripper: FenceGripper, wall: Box, fence: Plane, grasp: GraspParams,
                 max_lean: float, lean_step: float = np.deg2rad(1.0), reach_tries: int = 3):
        self.plant, self.gripper, self.wall, self.fence, self.grasp = plant, gripper, wall, fence, grasp
        self.leans = np.arange(0.0, max_lean + 1e-9, lean_step)
        self.reach_tries = reach_tries
        self.p_GT = np.array([0.0, float(wsg_gripper_model(0.0).boxes_G[1:, 1, 1].max()), 0.0])

    def __call__(self, poses: tuple[RigidTransform, ...], q: np.ndarray) -> tuple[tuple[RigidTransform, ...] | None, str]:
        """Returns (the poses to execute, "") or (None, why the drag is refused)."""
        away = poses[DRAG_POSES.index("drag")].translation() - poses[DRAG_POSES.index("press")].translation()
        if float(self.fence.normal @ away) < -1e-6:
            return None, "it would drag the object toward the fence"
        admitted = self.behind_fence(poses)
        if not admitted:
            return None, f"at no lean up to {np.degrees(self.leans[-1]):.0f} degrees do its poses keep behind the fence"
        why = ""
        for candidate in admitted[: self.reach_tries]:
            why = reach_refusal(self.plant, candidate, q)
            if not why:
                return candidate, ""
        return None, why

    def behind_fence(self, poses: Sequence[RigidTransform]) -> list[tuple[RigidTransform, ...]]:
        """Returns the leaned pose sets (least lean first; as given or finger-swapped, either way
        about the closing axis) whose every pose the fence check admits."""
        sets = [leaned(base, sign * lean, self.p_GT) for lean in self.leans
                for base in (tuple(poses), tuple(flipped_grasp(X) for X in poses)) for sign in (1.0, -1.0)]
        X = np.array([X_WG.GetAsMatrix4() for s in sets for X_WG in s])
        ok = fence_admits(X, self.gripper, self.wall, self.grasp).reshape(len(sets), len(poses)).all(axis=1)
        return [s for s, admitted in zip(sets, ok) if admitted]

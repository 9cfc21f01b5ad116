"""Where an arm releases its object, and the release itself.

Each delivery goes to the candidate drop-off (``Layout.drop_spots``) farthest from what lies in the
bin already, so the object neither lands on another nor knocks the owner's objects about; it is
lowered before the fingers open, by ``release_lower`` at least and further, as far as the arm
reaches, until the object's lowest point (as far below the pads as the pads were above the source
bin's floor at the grasp) is ``release_clearance`` above the destination's floor: an object let go
from high up bounces on the floor or on what lies there and can leave the bin.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context
from scipy.spatial import cKDTree

from bimanual.designs.single.layout import Layout
from bimanual.designs.single.modes import Delivery, SingleArmMemory
from bimanual.designs.single.ownership import Ownership
from bimanual.designs.single.params import SingleParams
from bimanual.designs.single.sensing import Senses
from bimanual.skills.controller import RegionView
from bimanual.skills.grasping import wsg_gripper_model
from bimanual.skills.motion import check_reachable
from bimanual.skills.trajectories import WSG_CLOSED, WSG_OPEN, KeyframePlan, Move, plan_moves, raised


class Placer:
    """Chooses drop-off spots and plans releases.

    Args:
        layout: The layout.
        params: The design's settings.
        senses: What the controller reads.
        ownership: What lies in each bin.
    """

    def __init__(self, layout: Layout, params: SingleParams, senses: Senses, ownership: Ownership):
        self.layout, self.params, self.senses, self.ownership = layout, params, senses, ownership

    def drop_spot(self, context: Context, memories: dict[str, SingleArmMemory], arm: str) -> RigidTransform:
        """Returns the arm's reachable drop-off spot farthest (in the floor plane) from what lies in
        its destination bin (``Ownership.bin_contents``). Reachable: inverse kinematics reaches the
        spot and the spot lowered by ``release_lower``; if none is, the first spot."""
        spots, order = self._by_clearance(memories, arm)
        if order is None:
            return spots[0]
        q = self.senses.q(context, arm)
        return next((spots[i] for i in order if self._reaches(arm, spots[i], q)), spots[0])

    def ranked_drop_spots(self, context: Context, memories: dict[str, SingleArmMemory], arm: str
                          ) -> list[RigidTransform]:
        """Returns every drop-off spot the arm reaches (``drop_spot``'s check), farthest from what
        lies in its destination bin first (in the layout's order while it is empty)."""
        spots, order = self._by_clearance(memories, arm)
        q = self.senses.q(context, arm)
        return [spots[i] for i in (range(len(spots)) if order is None else order) if self._reaches(arm, spots[i], q)]

    def _by_clearance(self, memories: dict[str, SingleArmMemory], arm: str
                      ) -> tuple[list[RigidTransform], np.ndarray | None]:
        """Returns (the arm's drop-off spots, their indices farthest in the floor plane from the
        bin's contents first), the order None while the destination bin is empty."""
        p_WP = self.ownership.bin_contents(memories, self.layout.destination[arm].name)
        spots = self.layout.drop_spots(arm)
        if len(p_WP) == 0:
            return spots, None
        clearance, _ = cKDTree(p_WP[:, :2]).query(np.array([X.translation()[:2] for X in spots]))
        return spots, np.argsort(-clearance, kind="stable")

    def _reaches(self, arm: str, X: RigidTransform, q: np.ndarray) -> bool:
        """True if inverse kinematics from ``q`` reaches the spot and the spot lowered by ``release_lower``."""
        X_low = raised(X, X.translation()[2] - self.params.picking.release_lower)
        return all(check_reachable(self.senses.plants[arm], Y, q) for Y in (X, X_low))

    def record_delivery(self, memory: SingleArmMemory) -> None:
        """Remembers a release of the carried object at the end of the arm's carry plan."""
        p_WDrop = memory.plan.poses[-1].translation()
        memory.delivery = Delivery(p_WDrop, memory.carried_colour)
        memory.dropped_at = (*memory.dropped_at, p_WDrop)

    def release(self, X_drop: RigidTransform, t: float) -> KeyframePlan:
        """Returns the plan that lowers the object by ``release_lower``, opens and stands still while it falls, and rises again."""
        return release_plan(X_drop, t, self.params)

    def release_held(self, X_drop: RigidTransform, t: float, grasp_at: np.ndarray, q: np.ndarray,
                     arm: str) -> KeyframePlan:
        """Returns the release of an object held at X_drop: lowered to ``release_height`` if the
        arm reaches it there, else as ``release``.

        Args:
            X_drop: The drop-off pose (the carry's end).
            t: Now (s).
            grasp_at: Where the pads closed on the object (world).
            q: The arm's joints now (the reach check of the lowered pose).
            arm: The arm.
        """
        z_low = self.release_height(X_drop, np.asarray(grasp_at, dtype=float), arm)
        if not check_reachable(self.senses.plants[arm], raised(X_drop, z_low), q):
            return release_plan(X_drop, t, self.params)
        return release_plan(X_drop, t, self.params, X_drop.translation()[2] - z_low)

    def release_height(self, X_drop: RigidTransform, grasp_at: np.ndarray, arm: str) -> float:
        """Returns the gripper's height (world z) at which the object carried to X_drop opens: its
        lowest point ``release_clearance`` above the destination's floor, the pads as high above
        that point as they were above the source's floor at the grasp; ``release_lower`` below
        X_drop at most."""
        pick = self.params.picking
        below = max(0.0, float(grasp_at[2]) - floor_z(self.layout.source[arm]))  # of the object, below the pads
        pads_above_body = float(X_drop.multiply(wsg_gripper_model(0.0).pad_center_G)[2] - X_drop.translation()[2])
        z_pads = floor_z(self.layout.destination[arm]) + pick.release_clearance + below
        return min(X_drop.translation()[2] - pick.release_lower, z_pads - pads_above_body)


def floor_z(view: RegionView) -> float:
    """Returns the world height of a bin region's floor (its region's bottom face)."""
    bottom = np.asarray(view.region.center, dtype=float) - [0.0, 0.0, 0.5 * float(view.region.size[2])]
    return float(view.X_WR.multiply(bottom)[2])


def release_plan(X_drop: RigidTransform, t: float, params: SingleParams, lower: float | None = None) -> KeyframePlan:
    """Returns the plan that lowers the object from X_drop by ``lower`` (m; default
    ``release_lower``), opens and stands still while it falls, and rises back to X_drop, at the lift speed."""
    pick = params.picking
    X_low = raised(X_drop, X_drop.translation()[2] - (pick.release_lower if lower is None else lower))
    return plan_moves(X_drop, WSG_CLOSED, t, [Move("lower", X_low, WSG_CLOSED),
                                              Move("open", X_low, WSG_OPEN, hold=pick.release_hold_s),
                                              Move("raise", X_drop, WSG_OPEN)], max_speed=pick.lift_speed)

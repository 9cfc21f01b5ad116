"""Releases without end-effector moves beside the other arm.

A swap ends with the arms' whole bodies as close as ``margin_m`` where they reach across each
other. The single design's release lowers the object by ``release_lower``, opens and rises again,
all through differential IK, which would move the links (and let the redundant joint drift)
next to the other arm. ``JointPlacer`` ends the carry at the lowered pose instead and opens there
without moving (the controller holds the path's last joints while the fingers open).
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context

from bimanual.designs.single.modes import SingleArmMemory
from bimanual.designs.single.placing import Placer
from bimanual.skills.trajectories import WSG_CLOSED, WSG_OPEN, KeyframePlan, Move, plan_moves, raised


class JointPlacer(Placer):
    """The single design's placer whose carries end where its releases open (``release_lower`` lower)."""

    def drop_spot(self, context: Context, memories: dict[str, SingleArmMemory], arm: str) -> RigidTransform:
        """Returns the single design's drop-off spot, lowered by ``release_lower``: where the carry ends."""
        X = super().drop_spot(context, memories, arm)
        return raised(X, X.translation()[2] - self.params.picking.release_lower)

    def ranked_drop_spots(self, context: Context, memories: dict[str, SingleArmMemory], arm: str
                          ) -> list[RigidTransform]:
        """Returns the single design's ranked drop-off spots, each lowered by ``release_lower``."""
        lower = self.params.picking.release_lower
        return [raised(X, X.translation()[2] - lower) for X in super().ranked_drop_spots(context, memories, arm)]

    def release(self, X_drop: RigidTransform, t: float) -> KeyframePlan:
        """Returns the plan that opens at the carry's end and stands still while the object falls."""
        return plan_moves(X_drop, WSG_CLOSED, t, [Move("open", X_drop, WSG_OPEN, hold=self.params.picking.release_hold_s)])

    def release_held(self, X_drop: RigidTransform, t: float, grasp_at: np.ndarray, q: np.ndarray,
                     arm: str) -> KeyframePlan:
        """Returns ``release``: the carry ended where the object opens, on the validated path."""
        return self.release(X_drop, t)


def other_pairs(spots: dict[str, list[RigidTransform]], tried: dict[str, RigidTransform], count: int
                ) -> list[dict[str, RigidTransform]]:
    """Returns up to ``count`` other pairs of drop-offs for a carry of both arms at once, the pairs
    whose spots lie farthest apart first: each arm's own choice (``drop_spot``) ignores where the
    other's goes, and two spots near each other can leave no goal that keeps the arms apart.

    Args:
        spots: {arm: its reachable drop-offs} (``ranked_drop_spots``), two arms.
        tried: {arm: the drop-off already tried}.
        count: The most pairs returned.

    Returns:
        [{arm: its drop-off}], none equal to ``tried`` (within 1 mm).
    """
    (a, spots_a), (b, spots_b) = spots.items()
    same = lambda X, Y: np.linalg.norm(X.translation() - Y.translation()) < 1e-3
    pairs = [{a: X, b: Y} for X in spots_a for Y in spots_b if not (same(X, tried[a]) and same(Y, tried[b]))]
    apart = [-np.linalg.norm(pair[a].translation() - pair[b].translation()) for pair in pairs]
    return [pairs[i] for i in np.argsort(apart, kind="stable")[:count]]

"""The key-frame plans of a geofenced arm: pick, carry along its path, release and return, park."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from bimanual.designs.geofenced.params import CarryParams
from bimanual.skills.grasping import closest_equivalent_grasp, flipped_grasp
from bimanual.skills.picking import LIFT_SPEED
from bimanual.skills.trajectories import (
    GRIP_DURATION,
    WSG_CLOSED,
    WSG_OPEN,
    KeyframePlan,
    Move,
    backed_off,
    plan_moves,
    raised,
)


def pick_plan(X_now: RigidTransform, X_WG: RigidTransform, t: float, carry: CarryParams) -> KeyframePlan:
    """Approaches the grasp X_WG from above it, closes the fingers, and lifts slowly."""
    lift = raised(X_WG, X_WG.translation()[2] + carry.lift_height)
    return plan_moves(X_now, WSG_OPEN, t, [
        Move("pre_grasp", backed_off(X_WG, 0.1), WSG_OPEN),
        Move("grasp", X_WG, WSG_OPEN),
        Move("close", X_WG, WSG_CLOSED, hold=GRIP_DURATION),
        Move("lift", lift, WSG_CLOSED, hold=carry.lift_height / LIFT_SPEED),
    ])


def recover_plan(X_now: RigidTransform, t: float) -> KeyframePlan:
    """Opens the fingers that closed on nothing and backs off along the approach axis."""
    return plan_moves(X_now, WSG_CLOSED, t, [Move("open", X_now, WSG_OPEN, hold=GRIP_DURATION),
                                             Move("back_off", backed_off(X_now, 0.1), WSG_OPEN)])


@dc.dataclass(frozen=True)
class CarryHeights:
    """The gripper heights of one carry, set by what hangs below the pads.

    Attributes:
        travel_z: The gripper's height (m) from the safe location until it stands over the drop-off.
        release_z: Its height (m) at the release, reached straight down from ``travel_z``.
    """

    travel_z: float
    release_z: float


def carry_plan(X_now: RigidTransform, path: tuple[RigidTransform, ...], t: float, safe_height: float,
               carry: CarryParams, heights: CarryHeights | None = None, turn: float = 0.0) -> KeyframePlan:
    """Lifts straight up to the safe height, rises to the travel height on the way to the safe
    location (above the source bin), follows the pre-planned path at that height until it stands
    over the drop-off, then descends straight down to the release.

    Nothing crosses a bin wall below the travel height, so an object hanging below the pads meets
    no wall on the way; the rise happens nearer the base, where the arm reaches higher.

    Args:
        X_now: The gripper's pose now.
        path: The arm's path, safe location first, drop-off last.
        t: Now (s).
        safe_height: The path's height (m), the travel height without ``heights``.
        carry: The carrying speed limits.
        heights: The travel and release heights of this carry (None: the safe height and the
            drop-off's own height).
        turn: +1 or -1 to take every way point in its finger-swapped form other than the one
            nearest the gripper now (the same hold, the wrist half a turn round), turning there
            through a quarter turn about +G_y (+1) or -G_y (-1) after the lift; 0 for none.
    """
    heights = heights or CarryHeights(safe_height, float(path[-1].translation()[2]))
    at = lambda X, z: RigidTransform(X.rotation(), [*X.translation()[:2], z])  # noqa: E731
    moves = [Move("lift", at(X_now, min(safe_height, heights.travel_z)), WSG_CLOSED)]
    if turn:
        moves.append(Move("turn", moves[0].pose @ RigidTransform(RotationMatrix.MakeYRotation(0.5 * np.pi * turn)),
                          WSG_CLOSED))
    way_points = [("safe" if i == 0 else f"path_{i}", at(X, heights.travel_z)) for i, X in enumerate(path[:-1])]
    way_points += [("over_drop", at(path[-1], heights.travel_z)), ("drop", at(path[-1], heights.release_z))]
    for label, X in way_points:
        twin = flipped_grasp(closest_equivalent_grasp(X, moves[0].pose)) if turn and label == "safe" else None
        moves.append(Move(label, twin or closest_equivalent_grasp(X, moves[-1].pose), WSG_CLOSED))
    return plan_moves(X_now, WSG_CLOSED, t, moves, carry.speed, carry.angular_speed, smooth=carry.smooth)


def return_plan(X_now: RigidTransform, carried: KeyframePlan, t: float) -> KeyframePlan:
    """Opens where the gripper stands (on its descent to the drop-off, or at it), then reverses the
    carry's path back to the safe location."""
    back = [Move(label, X, WSG_OPEN) for label, X in zip(reversed(carried.labels[1:-1]),
                                                            reversed(carried.poses[1:-1]))]
    return plan_moves(X_now, WSG_CLOSED, t, [Move("release", X_now, WSG_OPEN, hold=GRIP_DURATION), *back])


def park_plan(X_now: RigidTransform, X_safe: RigidTransform, t: float) -> KeyframePlan:
    """Moves to the safe location, fingers open, to wait there for good."""
    X_park = closest_equivalent_grasp(X_safe, X_now)
    return plan_moves(X_now, WSG_OPEN, t, [Move("park", X_park, WSG_OPEN)])

"""The key-frame plans of a geofenced arm: pick, carry along its path, release and return, park."""

from __future__ import annotations

from pydrake.math import RigidTransform

from bimanual.designs.geofenced.params import CarryParams
from bimanual.skills.grasping import closest_equivalent_grasp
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


def carry_plan(X_now: RigidTransform, path: tuple[RigidTransform, ...], t: float, safe_height: float,
               carry: CarryParams) -> KeyframePlan:
    """Lifts straight up to the safe height, then follows the pre-planned path to the drop-off.

    Args:
        X_now: The gripper's pose now.
        path: The arm's path, safe location first, drop-off last.
        t: Now (s).
        safe_height: The path's height (m).
        carry: The carrying speed limits.
    """
    X_lift = RigidTransform(X_now.rotation(), [*X_now.translation()[:2], safe_height])
    moves = [Move("lift", X_lift, WSG_CLOSED)]
    for i, X in enumerate(path):
        moves.append(Move("safe" if i == 0 else f"path_{i}", closest_equivalent_grasp(X, moves[-1].pose), WSG_CLOSED))
    return plan_moves(X_now, WSG_CLOSED, t, moves, carry.speed, carry.angular_speed)


def return_plan(X_now: RigidTransform, carried: KeyframePlan, t: float) -> KeyframePlan:
    """Opens over the drop-off, then reverses the carry's path back to the safe location."""
    X_drop = carried.poses[-1]
    back = [Move(label, X, WSG_OPEN) for label, X in zip(reversed(carried.labels[1:-1]),
                                                            reversed(carried.poses[1:-1]))]
    return plan_moves(X_now, WSG_CLOSED, t, [Move("release", X_drop, WSG_OPEN, hold=GRIP_DURATION), *back])


def park_plan(X_now: RigidTransform, X_safe: RigidTransform, t: float) -> KeyframePlan:
    """Moves to the safe location, fingers open, to wait there for good."""
    X_park = closest_equivalent_grasp(X_safe, X_now)
    return plan_moves(X_now, WSG_OPEN, t, [Move("park", X_park, WSG_OPEN)])

"""Moving an object off a wall it lies against, so that a finger fits beside it.

An object whose narrow side lies across a wall leaves no room for the finger on the wall's side,
and its long side is wider than the gripper opens. ``off_wall_move`` plans the motion that makes
room: the closed fingers come down on the object's top, press it onto the floor by
``press_depth`` and drag it ``drag`` (m) straight away from the wall (the pads' friction on the
object exceeds the floor's under the press), then rise; the arm looks again and grasps. The press
point is the middle of the object's top, moved away from the wall until the gripper's palm (its
narrow side turned to the wall) clears it. An object taller than ``max_aspect`` times its depth
along the drag tips over instead of sliding (a box standing on its end), and is not moved.
``drag_plan`` times the motion for any design's pose controller.
"""

from __future__ import annotations

import dataclasses as dc
from typing import Callable, Sequence

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import PointCloud

from bimanual.skills.grasping import GripperModel, wsg_gripper_model
from bimanual.skills.motion import check_reachable
from bimanual.skills.trajectories import MAX_ANGULAR_SPEED, WSG_CLOSED, WSG_OPEN, KeyframePlan, Move, plan_moves, raised
from bimanual.station.geometry import Box


@dc.dataclass(frozen=True)
class OffWallParams:
    """How an object is dragged off a wall.

    Attributes:
        wall_gap: An object whose points come this close (m) to a wall is against it.
        press_depth: The fingertips are commanded this far (m) below the object's top.
        drag: How far (m) the object is dragged away from the wall.
        max_aspect: Objects taller than this times their depth along the drag are not dragged.
        palm_clearance: The press point keeps this far (m) from the wall (half the palm's narrow
            side and a margin).
        top_band: Points within this (m) of the object's highest point are its top.
        press_offset: How far (m) the press point may move from the top's middle toward the
            design's point (``off_wall_move``'s ``toward_W``).
        press_behind: How far (m) the press point first moves from the top's middle back toward the
            wall(s), before the palm's clearance: the pads' friction on a low object pressed ahead
            of its middle tips it over its leading edge instead of sliding it (0: the middle).
        above: The fingertips first come down to this far (m) above the top.
        speed: Speed (m/s) of the press and the drag.
        press_hold_s: The press is held this long (s) before the drag.
        max_tries: Drags near one spot before the arm gives it up.
        try_radius: Drags within this distance (m) count as near one spot.
    """

    wall_gap: float = 0.015
    press_depth: float = 0.02
    drag: float = 0.06
    max_aspect: float = 1.5
    palm_clearance: float = 0.035
    top_band: float = 0.01
    press_offset: float = 0.03
    press_behind: float = 0.0
    above: float = 0.05
    speed: float = 0.05
    press_hold_s: float = 0.5
    max_tries: int = 2
    try_radius: float = 0.1


@dc.dataclass(frozen=True)
class OffWallMove:
    """A planned drag: the gripper poses in order, and what they act on.

    Attributes:
        poses: (above the press point, touching, pressed, dragged, raised) gripper poses X_WG,
            fingers closed.
        p_WPress: The press point on the object's top (m).
        away_W: The horizontal unit direction of the drag, away from the wall(s).
        walls: How many walls the object lies against.
    """

    poses: tuple[RigidTransform, ...]
    p_WPress: np.ndarray
    away_W: np.ndarray
    walls: int


DRAG_POSES = ("above", "touch", "press", "drag", "rise")
"""The names of ``OffWallMove.poses``, in order."""


def reach_refusal(plant, poses: Sequence[RigidTransform], q: np.ndarray,
                  accepts: Callable[[np.ndarray], bool] | None = None) -> str:
    """Returns "" if the arm reaches every pose of a drag in turn, else why not.

    Args:
        plant: The arm's controller plant.
        poses: The drag's gripper poses (``OffWallMove.poses``).
        q: The arm's joints now: each pose's inverse kinematics starts from the joints of the one before.
        accepts: A design's test of the joints found (e.g. the elbow bent), None: any joints.
    """
    for label, X_WG in zip(DRAG_POSES, poses):
        result = check_reachable(plant, X_WG, q)
        if not result:
            return f"the arm reaches its {label} pose by no joints"
        if accepts is not None and not accepts(result.q):
            return f"the arm reaches its {label} pose with the elbow straight"
        q = result.q
    return ""


def box_distances(p_WP: np.ndarray, box: Box) -> tuple[np.ndarray, np.ndarray]:
    """Returns each point's distance from a box (0 inside) and the unit direction from the
    box's nearest point to it in world (zero inside), shapes (N,) and (N, 3)."""
    X_BW = box.X_WB.inverse()
    p_BP = (X_BW.rotation().matrix() @ p_WP.T).T + X_BW.translation()
    half = 0.5 * np.asarray(box.size, dtype=float)
    d_B = p_BP - np.clip(p_BP, -half, half)
    distance = np.linalg.norm(d_B, axis=1)
    unit_B = np.divide(d_B, distance[:, None], out=np.zeros_like(d_B), where=distance[:, None] > 0)
    return distance, (box.X_WB.rotation().matrix() @ unit_B.T).T


def walls_touched(p_WT: np.ndarray, obstacles: Sequence[Box], gap: float) -> list[np.ndarray]:
    """Returns, per obstacle the object's points come within ``gap`` of from the side, the
    horizontal unit direction away from it (the floor below and boxes above are not walls)."""
    away = []
    for box in obstacles:
        distance, unit = box_distances(p_WT, box)
        near = distance <= distance.min() + 0.005
        if distance.min() > gap:
            continue
        direction = unit[near].mean(axis=0)
        horizontal = np.array([direction[0], direction[1], 0.0])
        if np.linalg.norm(horizontal) > 0.7 * np.linalg.norm(direction):
            away.append(horizontal / np.linalg.norm(horizontal))
    return away


def moved(X_WG: RigidTransform, d_W) -> RigidTransform:
    """Returns X_WG translated by d_W in world (same orientation)."""
    return RigidTransform(X_WG.rotation(), X_WG.translation() + np.asarray(d_W, dtype=float))


def press_pose(p_WPress: np.ndarray, away_W: np.ndarray, fingertip: float) -> RigidTransform:
    """Returns the gripper pose whose closed fingertips touch p_WPress from above, its narrow
    side (G_z) along the drag ``away_W``, G_y straight down."""
    G_y = np.array([0.0, 0.0, -1.0])
    G_z = np.asarray(away_W, dtype=float)
    R_WG = RotationMatrix(np.column_stack([np.cross(G_y, G_z), G_y, G_z]))
    return RigidTransform(R_WG, np.asarray(p_WPress, dtype=float) - fingertip * G_y)


def off_wall_move(target: PointCloud, obstacles: Sequence[Box], params: OffWallParams = OffWallParams(),
                  gripper: GripperModel | None = None,
                  toward_W: np.ndarray | None = None) -> tuple[OffWallMove | None, str]:
    """Plans the drag of an object off the walls it lies against (see the module doc).

    Args:
        target: The object's points.
        obstacles: The bin's boxes (walls, floor) and any virtual wall.
        params: The drag's settings.
        gripper: The gripper with its fingers closed (default: the WSG 50 closed).
        toward_W: The press point moves from the top's middle up to ``press_offset`` toward this
            point (e.g. the arm's base, for a shorter reach), staying on the top; None: the middle.

    Returns:
        (the move, "") or (None, why not).
    """
    p_WT = target.xyzs().T.astype(float)
    away = walls_touched(p_WT, obstacles, params.wall_gap)
    if not away:
        return None, "it lies against no wall"
    away_W = np.sum(away, axis=0)
    if np.linalg.norm(away_W) < 1e-6:
        return None, "it lies between two facing walls"
    away_W /= np.linalg.norm(away_W)
    depth = float(np.ptp(p_WT @ away_W))
    height = float(np.ptp(p_WT[:, 2]))
    if height > params.max_aspect * depth:
        return None, f"it stands {height:.3f} m tall on {depth:.3f} m across the wall: a drag would tip it over"
    z_top = float(p_WT[:, 2].max())
    top = p_WT[p_WT[:, 2] >= z_top - params.top_band]
    p_WPress = np.array([*(top[:, :2].mean(axis=0) - params.press_behind * away_W[:2]), z_top])
    if toward_W is not None:
        toward = np.asarray(toward_W, dtype=float)[:2] - p_WPress[:2]
        p_WPress[:2] += toward * min(1.0, params.press_offset / max(float(np.linalg.norm(toward)), 1e-9))
    room = min(box_distances(p_WPress[None], box)[0][0] for box in obstacles if walls_touched(p_WT, [box], params.wall_gap))
    p_WPress[:2] += max(0.0, params.palm_clearance - room) * away_W[:2]
    if np.linalg.norm(top[:, :2] - p_WPress[:2], axis=1).min() > 0.015:
        return None, f"its top is narrower than {params.palm_clearance:.3f} m from the wall for the palm"
    gripper = gripper or wsg_gripper_model(0.0)
    X_touch = press_pose(p_WPress, away_W, float(gripper.boxes_G[1:, 1, 1].max()))
    X_press = moved(X_touch, [0.0, 0.0, -params.press_depth])
    X_drag = moved(X_press, params.drag * away_W)
    poses = (moved(X_touch, [0.0, 0.0, params.above]), X_touch, X_press, X_drag,
             moved(X_drag, [0.0, 0.0, params.press_depth + params.above]))
    return OffWallMove(poses, p_WPress, away_W, len(away)), ""


def drag_plan(move: OffWallMove, X_now: RigidTransform, t: float, z_above: float,
              params: OffWallParams = OffWallParams(),
              max_angular_speed: float = MAX_ANGULAR_SPEED) -> KeyframePlan:
    """Returns the plan of a drag: the fingers closed, above the press point at ``z_above`` (or
    higher, where the gripper is), down onto the object's top, pressed, dragged away from the wall
    and raised at ``speed``, then opened at ``z_above``.

    Args:
        move: The drag (``off_wall_move``).
        X_now: The gripper's pose now.
        t: Now (s).
        z_above: The height (m) the gripper crosses the bin at.
        params: The drag's settings.
        max_angular_speed: The plan's angular speed limit (rad/s).
    """
    above, touch, press, drag, rise = move.poses
    X_high = raised(above, max(z_above, X_now.translation()[2]))
    slow = lambda a, b: float(np.linalg.norm(b.translation() - a.translation())) / params.speed  # noqa: E731
    return plan_moves(X_now, WSG_OPEN, t, [
        Move("close", X_now, WSG_CLOSED, hold=0.5),
        Move("above", X_high, WSG_CLOSED),
        Move("over_object", above, WSG_CLOSED),
        Move("touch", touch, WSG_CLOSED, hold=slow(above, touch)),
        Move("press", press, WSG_CLOSED, hold=slow(touch, press) + params.press_hold_s),
        Move("drag", drag, WSG_CLOSED, hold=slow(press, drag)),
        Move("rise", rise, WSG_CLOSED, hold=slow(drag, rise)),
        Move("open", raised(rise, max(z_above, rise.translation()[2])), WSG_OPEN)],
        max_angular_speed=max_angular_speed)

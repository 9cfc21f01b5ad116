"""Where a geofenced arm releases its object: away from what it released before, and above it.

The arm's drop-offs lie a few centimetres apart in its half of the destination bin, and an object
is lowered between the bin's walls before the fingers open. An object lowered onto one released
there before lands on its edge, is pushed up between the pads and turns in them; turned, it can
wedge the opened fingers apart and leave with the gripper, and the fingers themselves can knock
the object below. So the arm remembers what it released (where, how far it reaches, how high it
may stand: the destination's floor plus its largest extent seen in the source, for a box can land
on its end), takes the drop-off where the held object may go lowest over them (of those the one
farthest from them), and keeps the held object's lowest point ``drop_clearance`` above
the top of every remembered object its reach (the hand's included) overlaps there. The arm knows
only its own releases, which is all that lies in its half of the destination.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud

from bimanual.skills.grasping import GripperModel


@dc.dataclass(frozen=True)
class Released:
    """An object the arm let go over the destination, as it remembers it.

    Attributes:
        p_W: Where the pads' centre was, horizontally (m, (2,)).
        radius: How far the object reached horizontally from the pads' centre (m).
        top_z: How high it may lie there (m, world).
    """

    p_W: tuple[float, float]
    radius: float
    top_z: float


def object_radius(target: PointCloud, X_WG: RigidTransform, gripper: GripperModel) -> float:
    """Returns how far (m) a grasped object's points reach horizontally from the pads' centre."""
    r = target.xyzs()[:2].T - X_WG.multiply(gripper.pad_center_G)[:2]
    return float(np.max(np.linalg.norm(r, axis=1), initial=0.0))


def largest_extent(target: PointCloud, floor_z: float) -> float:
    """Returns a grasped object's largest extent seen (m): its top above the floor or its
    horizontal span, whichever is larger (a box let go may come to rest on its end)."""
    p = target.xyzs()
    return float(max(p[2].max() - floor_z, np.ptp(p[0]), np.ptp(p[1]), 0.0))


def released_here(X_WG: RigidTransform, gripper: GripperModel, radius: float, height: float,
                  floor_z: float) -> Released:
    """Returns what the arm remembers of the object it lets go with the gripper at X_WG.

    Args:
        X_WG: The gripper's pose at the release.
        gripper: The gripper model (its pads' centre).
        radius: The object's horizontal reach from the pads (``object_radius``).
        height: How high (m) it may stand once let go (its largest extent seen).
        floor_z: The destination's floor height (m).
    """
    p = X_WG.multiply(gripper.pad_center_G)
    return Released((float(p[0]), float(p[1])), float(radius), float(floor_z + height))


def choose_drop_off(drop_offs: tuple[RigidTransform, ...], released: tuple[Released, ...], reach: float) -> int:
    """Returns the index of the drop-off where the held object may go lowest over what the arm
    released before (``lowest_above_released``), of those the one farthest (horizontally) from
    every earlier release (the first if there is none, or on a tie).

    Args:
        drop_offs: The arm's drop-offs (gripper poses pointing down).
        released: What it released before.
        reach: How far the held object or the hand reaches horizontally from the pads (m).
    """
    if not released or len(drop_offs) < 2:
        return 0
    p_R = np.array([r.p_W for r in released])
    p_D = np.array([X.translation()[:2] for X in drop_offs])
    clearance = np.linalg.norm(p_D[:, None, :] - p_R[None, :, :], axis=2).min(axis=1)
    lowest = np.array([lowest_above_released(released, p, reach, 0.0) for p in p_D])
    free = lowest <= lowest.min() + 1e-3
    return int(np.argmax(np.where(free, clearance, -np.inf)))


def lowest_above_released(released: tuple[Released, ...], p_W: np.ndarray, reach: float,
                          clearance: float) -> float:
    """Returns how low (m) a held object's bottom may go at p_W: ``clearance`` above the top of
    every remembered object whose reach overlaps the held one's (``-inf`` if none does).

    Args:
        released: What the arm released before.
        p_W: Where the pads' centre stands (m, world; its horizontal part is used).
        reach: How far the held object or the hand reaches horizontally from the pads (m).
        clearance: What the held object keeps above them (m).
    """
    tops = [r.top_z for r in released
            if np.linalg.norm(np.asarray(r.p_W) - np.asarray(p_W)[:2]) < r.radius + reach]
    return max(tops, default=-np.inf) + clearance

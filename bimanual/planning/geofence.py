"""The geofence between two arms: a vertical plane derived from their base positions.

The plane is the perpendicular bisector of the two bases (projected on the floor), so each arm
owns the half-space on its side. A tolerance band of width ``band`` around the plane belongs to
neither arm (the paper's "dead areas").
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from bimanual.station.geometry import Box


@dc.dataclass(frozen=True)
class Plane:
    """A plane n·p = offset with a unit normal n.

    Attributes:
        normal: Unit normal (points toward the first arm's side).
        offset: n·p for points on the plane (m).
    """

    normal: np.ndarray
    offset: float

    def signed_distance(self, p_W: np.ndarray) -> np.ndarray:
        """Returns n·p - offset for points p (shape (3,) or (N, 3)): > 0 on the normal's side."""
        return np.asarray(p_W, dtype=float) @ self.normal - self.offset

    def flipped(self) -> "Plane":
        """Returns the same plane with its normal reversed (the other arm's view)."""
        return Plane(-self.normal, -self.offset)


def geofence_between(p_WB1: np.ndarray, p_WB2: np.ndarray) -> Plane:
    """Returns the vertical plane halfway between two arm bases, normal toward arm 1.

    Args:
        p_WB1: Arm 1's base position in world.
        p_WB2: Arm 2's base position in world.

    Returns:
        The plane; ``signed_distance`` is positive on arm 1's side.

    Raises:
        ValueError: the bases coincide in the floor plane.
    """
    d = np.asarray(p_WB1, dtype=float) - np.asarray(p_WB2, dtype=float)
    d[2] = 0.0
    if np.linalg.norm(d) < 1e-9:
        raise ValueError("the two arm bases coincide in the floor plane: no plane lies between them")
    normal = d / np.linalg.norm(d)
    midpoint = 0.5 * (np.asarray(p_WB1, dtype=float) + np.asarray(p_WB2, dtype=float))
    return Plane(normal, float(normal @ midpoint))


def virtual_wall(plane: Plane, band: float, thickness: float = 2.0, extent: float = 4.0) -> Box:
    """Returns the other arm's half, beyond the band, as a box obstacle for grasp planning.

    A grasp whose gripper (swept along its approach) touches this box would cross into the
    band or the other half: the "invisible wall" of the paper's Fig. 6.

    Args:
        plane: The geofence, normal into the arm's own half.
        band: Width of the tolerance band (m).
        thickness: Thickness of the box along the normal (m).
        extent: Its size along the plane (m).
    """
    n = plane.normal
    t = np.cross([0.0, 0.0, 1.0], n)
    R_WB = RotationMatrix(np.column_stack([n, t, np.cross(n, t)]))
    p_WB = (plane.offset + 0.5 * band - 0.5 * thickness) * n  # its face lies at the band's edge
    return Box(RigidTransform(R_WB, p_WB), np.array([thickness, extent, extent]))


def in_own_half(plane: Plane, p_W: np.ndarray, band: float) -> np.ndarray:
    """Returns which points lie in the normal's half, beyond the tolerance band.

    Args:
        plane: The geofence, normal toward the arm that owns the half.
        p_W: Points, shape (N, 3) (or one point).
        band: Width of the band around the plane that nobody owns (m).
    """
    return plane.signed_distance(p_W) > 0.5 * band

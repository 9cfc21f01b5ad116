"""Small geometry helpers in Drake's monogram notation (X_WC: pose of frame C in world W)."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix


def look_at(p_WC: np.ndarray, p_WT: np.ndarray, up_W: np.ndarray = np.array([0.0, 0.0, 1.0])) -> RigidTransform:
    """Returns the pose of a camera at p_WC that looks at the target point p_WT.

    The camera frame follows Drake's convention: +z forward (optical axis), +x right,
    +y down in the image.

    Args:
        p_WC: Camera position in world (m).
        p_WT: Target position in world (m).
        up_W: World "up", used to keep the image upright.

    Returns:
        X_WC.

    Raises:
        ValueError: the target coincides with the camera, or lies straight along ``up_W``.
    """
    p_WC = np.asarray(p_WC, dtype=float)
    forward = np.asarray(p_WT, dtype=float) - p_WC
    if np.linalg.norm(forward) < 1e-9:
        raise ValueError(f"look_at: target {p_WT} coincides with the camera position {p_WC}")
    z = forward / np.linalg.norm(forward)
    x = np.cross(z, up_W)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: the camera looks straight along up_W; pass another up_W")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return RigidTransform(RotationMatrix(np.column_stack([x, y, z])), p_WC)


def box_contains(p_BP: np.ndarray, center: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Returns which points lie inside an axis-aligned box.

    Args:
        p_BP: Points in the box's frame B, one per row, shape (N, 3).
        center: Box centre in B.
        size: Box edge lengths.

    Returns:
        Boolean mask, shape (N,).
    """
    offset = np.abs(np.asarray(p_BP) - np.asarray(center))
    return np.all(offset <= 0.5 * np.asarray(size), axis=1)


@dc.dataclass(frozen=True)
class Box:
    """A box obstacle: its centre frame's pose in world and its edge lengths.

    Attributes:
        X_WB: Pose of the box's centre frame B in world (the box is axis-aligned in B).
        size: Edge lengths along B's x, y, z (m).
    """

    X_WB: RigidTransform
    size: np.ndarray


def half_space_box(normal: np.ndarray, offset: float, size: float = 100.0) -> Box:
    """Returns a cube of edge ``size`` (m) with one face on the plane n·p = offset, on its far side.

    It holds the points p with ``offset - size <= n·p <= offset`` within ``size / 2`` of the
    plane's point nearest the origin along the plane: for a station a few metres across, the
    half-space n·p <= offset (e.g. the other arm's side of a geofence, as a ``no_normals`` box).

    Args:
        normal: The plane's unit normal n (the box lies against it).
        offset: n·p on the plane (m).
        size: The cube's edge (m).
    """
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    helper = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(n, helper)
    y /= np.linalg.norm(y)
    R_WB = RotationMatrix(np.column_stack([n, y, np.cross(n, y)]))
    return Box(RigidTransform(R_WB, n * (offset - 0.5 * size)), np.full(3, float(size)))

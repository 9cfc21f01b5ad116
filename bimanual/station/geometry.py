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

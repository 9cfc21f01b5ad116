"""Meshcat drawings of what the skills compute: normals, gripper models, grasp candidates, split clouds.

The notebooks draw with these; the controllers never do.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box as BoxShape
from pydrake.geometry import Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import PointCloud

from bimanual.skills.grasping import GraspResult, GripperModel, wsg_gripper_model
from bimanual.skills.handover_grasp import HandoverGraspResult
from bimanual.station.visualization import draw_triad


def draw_normals(
    meshcat: Meshcat,
    path: str,
    cloud: PointCloud,
    length: float = 0.01,
    stride: int = 1,
    rgba: Rgba = Rgba(0.1, 0.3, 1.0, 1.0),
) -> None:
    """Draws a cloud's normals in Meshcat as short line segments from the points.

    Args:
        meshcat: The Meshcat to draw in.
        path: Meshcat path of the segments, e.g. "/normals".
        cloud: A cloud with normals.
        length: Segment length (m).
        stride: Draw every ``stride``-th normal.
        rgba: Segment colour.
    """
    p_WP = cloud.xyzs()[:, ::stride].astype(float)
    n_W = cloud.normals()[:, ::stride].astype(float)
    meshcat.SetLineSegments(path, p_WP, p_WP + length * n_W, 1.0, rgba)


def draw_gripper(
    meshcat: Meshcat, path: str, X_WG: RigidTransform, rgba: Rgba, gripper: GripperModel | None = None
) -> None:
    """Draws a gripper model's boxes (palm, fingers) at X_WG in Meshcat.

    Args:
        meshcat: The Meshcat to draw in.
        path: Meshcat path of the drawing (its transform is set to X_WG).
        X_WG: The gripper's pose.
        rgba: Colour.
        gripper: The model (default: the WSG 50 fully open).
    """
    gripper = gripper or wsg_gripper_model()
    for i, bounds in enumerate(gripper.boxes_G):
        meshcat.SetObject(f"{path}/box_{i}", BoxShape(*(bounds[1] - bounds[0])), rgba)
        meshcat.SetTransform(f"{path}/box_{i}", RigidTransform(bounds.mean(axis=0)))
    meshcat.SetTransform(path, X_WG)


def draw_grasp_candidates(meshcat: Meshcat, result: GraspResult, path: str = "/grasps", count: int = 10) -> None:
    """Draws the cheapest feasible candidates, coloured by cost from green (cheapest) to red.

    Args:
        meshcat: The Meshcat to draw in.
        result: A grasp selection's result.
        path: Meshcat path under which the grippers are drawn (deleted first).
        count: How many candidates to draw.
    """
    meshcat.Delete(path)
    order = np.argsort(result.candidate_costs, kind="stable")[:count]
    costs = result.candidate_costs[order]
    spread = max(float(costs[-1] - costs[0]), 1e-9) if len(costs) else 1.0
    for rank, index in enumerate(order):
        red = float(result.candidate_costs[index] - costs[0]) / spread
        X = result.candidate_X_WG[index]
        rgba = Rgba(red, 1.0 - red, 0.1, 0.9 if rank == 0 else 0.35)
        draw_gripper(meshcat, f"{path}/{rank:02d}", RigidTransform(RotationMatrix(X[:3, :3]), X[:3, 3]), rgba)


def draw_split(
    meshcat: Meshcat,
    object_cloud: PointCloud,
    gripper_cloud: PointCloud,
    path: str = "/handover/split",
    point_size: float = 0.004,
) -> None:
    """Draws the split cloud: the object's points orange, the giver gripper's blue."""
    meshcat.SetObject(f"{path}/object", object_cloud, point_size, Rgba(1.0, 0.5, 0.0, 1.0))
    meshcat.SetObject(f"{path}/gripper", gripper_cloud, point_size, Rgba(0.1, 0.3, 1.0, 1.0))


def draw_handover_candidates(
    meshcat: Meshcat, result: HandoverGraspResult, path: str = "/handover/candidates", colormap: str = "viridis"
) -> None:
    """Draws every candidate: a sphere at its point, coloured by cost (grey: infeasible), and a
    small triad per feasible candidate; the chosen grasp gets a large triad.

    Args:
        meshcat: The Meshcat.
        result: A selection's result.
        path: Meshcat path (replaced).
        colormap: Matplotlib colormap of the costs (low to high).
    """
    from matplotlib import colormaps

    meshcat.Delete(path)
    costs = result.candidate_costs
    finite = costs[np.isfinite(costs)]
    lo, hi = (finite.min(), finite.max()) if len(finite) else (0.0, 1.0)
    cmap = colormaps[colormap]
    for k, (X, cost, p_WS) in enumerate(zip(result.candidate_X_WG, costs, result.candidate_points)):
        rgba = Rgba(*cmap((cost - lo) / max(hi - lo, 1e-9))[:3], 1.0) if np.isfinite(cost) else Rgba(0.6, 0.6, 0.6, 0.5)
        meshcat.SetObject(f"{path}/point_{k}", Sphere(0.003), rgba)
        meshcat.SetTransform(f"{path}/point_{k}", RigidTransform(p_WS))
        if np.isfinite(cost):
            draw_triad(meshcat, f"{path}/triad_{k}", RigidTransform(X), length=0.03, radius=0.001, opacity=0.5)
    if result.found:
        draw_triad(meshcat, f"{path}/chosen", result.X_WG, length=0.1, radius=0.003)

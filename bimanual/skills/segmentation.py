"""Objects in a bin's cloud: short hops between points, cut where two objects meet.

``perception.object_members`` links every two points closer than ``spacing``: objects that touch
come out as one. Where two objects touch, their surfaces meet in a valley (a concave crease): the
normals on either side turn toward each other. An object's own edges are ridges (convex): the
normals turn apart. ``CreaseCut`` stops the hops at the valleys: a point with a neighbour across a
concave crease links no point, and joins the segment of its nearest linked neighbour afterwards.
A curved object can show a valley of its own (a bottle's neck), and box edges leave slivers, so
a piece smaller than ``min_segment_points`` joins the neighbour it shares most hops with.

On the clutter piles of ``benchmarks/segmentation.py`` it leaves 4 merged segments instead of 16
(60 objects); the bin-picking skill uses it where a design asks (``PickingParams.creases``).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.perception import PointCloud
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from bimanual.skills.perception import object_members, subset


@dc.dataclass(frozen=True)
class CreaseCut:
    """Where the hops between points stop: concave creases, and how small a piece may stay alone.

    Attributes:
        angle_deg: A hop crosses a crease when its two normals differ by more than this (degrees)...
        concavity: ...and turn toward each other: (n_i - n_j) . (p_i - p_j) / |p_i - p_j| < -concavity.
        min_segment_points: A piece with fewer points joins the neighbouring piece it shares most hops with.
    """

    angle_deg: float = 20.0
    concavity: float = 0.1
    min_segment_points: int = 150


def crease_members(p_WP: np.ndarray, n_WP: np.ndarray, cut: CreaseCut = CreaseCut(), spacing: float = 0.012,
                   min_points: int = 20) -> list[np.ndarray]:
    """Splits points into objects by short hops that do not cross a concave crease.

    Args:
        p_WP: Points, shape (N, 3).
        n_WP: Their unit outward normals, shape (N, 3).
        cut: Where hops stop.
        spacing: Largest hop within one object (m).
        min_points: Smaller objects are dropped as noise.

    Returns:
        Each object's point indices, largest first.
    """
    if len(p_WP) == 0:
        return []
    pairs = cKDTree(p_WP).query_pairs(spacing, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    d = p_WP[i] - p_WP[j]
    length = np.linalg.norm(d, axis=1)
    # Coincident points (a hop of length 0) have no direction between them: no crease there.
    turn = np.einsum("ij,ij->i", n_WP[i] - n_WP[j], d) / np.where(length > 0.0, length, np.inf)
    valley = (turn < -cut.concavity) & (np.einsum("ij,ij->i", n_WP[i], n_WP[j]) < np.cos(np.radians(cut.angle_deg)))
    on_crease = np.zeros(len(p_WP), dtype=bool)
    on_crease[i[valley]] = on_crease[j[valley]] = True
    link = ~on_crease[i] & ~on_crease[j]
    graph = coo_matrix((np.ones(link.sum()), (i[link], j[link])), shape=(len(p_WP), len(p_WP)))
    _, labels = connected_components(graph, directed=False)
    linked = np.flatnonzero(~on_crease)
    if len(linked) and on_crease.any():
        labels[on_crease] = labels[linked[cKDTree(p_WP[linked]).query(p_WP[on_crease])[1]]]
    labels = _absorb_small_pieces(labels, i, j, cut.min_segment_points)
    sizes = np.bincount(labels)
    return [np.flatnonzero(labels == label) for label in np.argsort(-sizes, kind="stable") if sizes[label] >= min_points]


def _absorb_small_pieces(labels: np.ndarray, i: np.ndarray, j: np.ndarray, min_size: int) -> np.ndarray:
    """Returns the labels with every piece under ``min_size`` points, smallest first, merged into the
    neighbouring piece it shares most hops (i, j) with; a piece with no neighbour stays."""
    labels = labels.copy()
    a, b = labels[i], labels[j]
    for piece in np.argsort(np.bincount(labels), kind="stable"):
        size = np.count_nonzero(labels == piece)
        if size == 0 or size >= min_size:
            continue
        across = (a == piece) != (b == piece)
        if not across.any():
            continue
        into = np.bincount(np.where(a[across] == piece, b[across], a[across])).argmax()
        labels[labels == piece] = into
        a[a == piece] = into
        b[b == piece] = into
    return labels


def segment(cloud: PointCloud, cut: CreaseCut | None = None, spacing: float = 0.012,
            min_points: int = 20) -> list[PointCloud]:
    """Returns the objects of a cloud (bin walls removed) as clouds (all fields kept), largest first.

    Args:
        cloud: A cloud with normals, e.g. a bin's fused cloud.
        cut: Where hops stop (None, the skill's default: hops alone, ``perception.object_members``).
        spacing: Largest hop within one object (m).
        min_points: Smaller objects are dropped as noise.
    """
    if cut is None:
        groups = object_members(cloud, spacing, min_points)
    else:
        groups = crease_members(cloud.xyzs().T.astype(float), cloud.normals().T.astype(float), cut, spacing, min_points)
    clouds = []
    for members in groups:
        keep = np.zeros(cloud.size(), dtype=bool)
        keep[members] = True
        clouds.append(subset(cloud, keep))
    return clouds

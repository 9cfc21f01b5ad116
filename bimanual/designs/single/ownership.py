"""Which points of a bin's cloud are an arm's own objects, and which the other arm delivered.

In ``crossing`` each arm's source bin is the other arm's destination. Once an arm has delivered
and left the drop-off, the controller looks at that bin again: of what is new since the owner's
last look, the piece of the carried object's colour (else the largest) is the delivered object
(``delivered_points``); a carry that arrived empty-handed may have dropped its object into the bin
on the way, found by its colour alone. The owner tracks those points from look to look
(``foreign_points``) and never grasps them; the moved points of an object that keeps some of them
are foreign too (``moved_with_foreign``: a later delivery or a pick pushed it further than the
tracking follows); an object that moved away from where a delivered object's points vanished,
in that object's colours, is that object (``moved_like_vanished``: a can rolled off by the next
delivery keeps none of its tracked points); an own object that has not moved stays own even when
a delivery touches it (``mostly_marked_objects``). Objects an arm gave up on are left out whole (``given_up_points``).
"""

from __future__ import annotations

import numpy as np
from pydrake.perception import PointCloud
from pydrake.systems.framework import Context
from scipy.spatial import cKDTree

from bimanual.designs.single.layout import Layout
from bimanual.designs.single.modes import Mode, SingleArmMemory
from bimanual.designs.single.params import OwnershipParams
from bimanual.skills.perception import object_members, segment_objects, subset

MIN_NEW_POINTS = 20
"""Fewest new points of a piece of the carried object's colour for ``delivered_points`` to take it."""
EDGE_HOPS, EDGE_HOP_M = 2, 0.01
"""``delivered_points`` grows the piece of the carried object's colour by this many hops of this
length (m), to take in its edges and highlights, whose colours stray from the object's."""


def near(p_WP: np.ndarray, p_WQ: np.ndarray | None, radius: float) -> np.ndarray:
    """Returns which points of p_WP lie within ``radius`` of a point of p_WQ (none if p_WQ is empty)."""
    if p_WQ is None or len(p_WQ) == 0 or len(p_WP) == 0:
        return np.zeros(len(p_WP), dtype=bool)
    distance, _ = cKDTree(p_WQ).query(p_WP, distance_upper_bound=radius)
    return distance <= radius


def chromaticity(rgbs: np.ndarray) -> np.ndarray:
    """Returns the points' colours with the brightness divided out, r, g, b / (r + g + b), shape
    (N, 3), from a cloud's ``rgbs()`` (shape (3, N)): shading scales all three alike."""
    rgb = np.asarray(rgbs, dtype=float).T
    return rgb / np.maximum(rgb.sum(axis=1, keepdims=True), 1.0)


def object_colour(cloud: PointCloud, samples: int = 200, seed: int = 0) -> np.ndarray | None:
    """Returns an object's colours: the ``chromaticity`` of up to ``samples`` of its points, shape
    (K, 3) (an object may have several), or None without RGBs."""
    if not cloud.has_rgbs() or cloud.size() == 0:
        return None
    colours = chromaticity(cloud.rgbs())
    if len(colours) > samples:
        colours = colours[np.random.default_rng(seed).choice(len(colours), samples, replace=False)]
    return colours


def of_colour(colours: np.ndarray, colour: np.ndarray, tolerance: float, share: float = 0.1) -> np.ndarray:
    """Returns which points (``chromaticity``, shape (N, 3)) have one of an object's colours: within
    ``tolerance`` of at least ``share`` of its colour samples (``object_colour``, shape (K, 3), or
    one colour, shape (3,)): a colour only a few of its points have (edges, highlights) does not count."""
    samples = np.atleast_2d(colour)
    close = np.linalg.norm(colours[:, None, :] - samples[None, :, :], axis=2) <= tolerance
    return close.mean(axis=1) >= share


def delivered_points(p_WBefore: np.ndarray, p_WAfter: np.ndarray, p_WDrop: np.ndarray, radius: float,
                     reach: float, colours: np.ndarray | None = None, colour: np.ndarray | None = None,
                     colour_tolerance: float = 0.1, colours_before: np.ndarray | None = None,
                     still_radius: float = 0.01, held: bool = True) -> np.ndarray:
    """Returns which points of a bin's cloud belong to an object just released into it.

    Nothing else touched the bin between the two looks, so what is new is the object. With the
    carried object's ``colour``: of the pieces of the points of its colours, the one with the most
    new points within ``reach`` of the drop-off, all of it (else the one with the most new points
    anywhere: it rolled), grown by ``EDGE_HOPS`` to its edges; points within ``still_radius`` of a
    point of the same colour before are left out (an own object of that colour it touches). Without
    a colour, or no such piece: the largest object of the new points near the drop-off, if the
    fingers still ``held`` the object on arrival; else nothing (it fell elsewhere, or is not in the bin).

    Args:
        p_WBefore: The bin's points before the delivery, shape (M, 3).
        p_WAfter: Its points after, shape (N, 3).
        p_WDrop: The drop-off position.
        radius: Points this close to a point of the look before are not new (m).
        reach: How far from the drop-off (horizontally) the object may land (m).
        colours: The ``chromaticity`` of p_WAfter's points, shape (N, 3), or None.
        colour: The carried object's colours (``object_colour`` of its points at the grasp), or None.
        colour_tolerance: Largest colour distance (chromaticity) of a point of the object.
        colours_before: The ``chromaticity`` of p_WBefore's points, shape (M, 3), or None.
        still_radius: How near a point of the same colour before a point is unmoved (m).
        held: The fingers still held the object when the carry arrived (else it slipped out on the
            way and may lie anywhere in the bin, or elsewhere).

    Returns:
        A mask over p_WAfter.
    """
    fresh = ~near(p_WAfter, p_WBefore, radius) if len(p_WBefore) else np.ones(len(p_WAfter), dtype=bool)
    within = np.linalg.norm(p_WAfter[:, :2] - np.asarray(p_WDrop)[:2], axis=1) <= reach
    new = fresh & within
    if colours is not None and colour is not None:
        found = _piece_of_colour(p_WBefore, p_WAfter, colours, colour, colour_tolerance, colours_before,
                                 still_radius, new, fresh)
        if found is not None:
            return found
    if not held:
        return np.zeros(len(p_WAfter), dtype=bool)
    index = np.flatnonzero(new)
    cloud = PointCloud(len(index))
    cloud.mutable_xyzs()[:] = p_WAfter[index].T
    found = np.zeros(len(p_WAfter), dtype=bool)
    objects = [index[cKDTree(p_WAfter[index]).query(o.xyzs().T)[1]] for o in segment_objects(cloud)]  # largest first
    if objects:
        found[objects[0]] = True
    return found


def _piece_of_colour(p_WBefore, p_WAfter, colours, colour, colour_tolerance, colours_before, still_radius,
                     new, fresh) -> np.ndarray | None:
    """The piece of the carried object's colours with the most ``new`` (else ``fresh``) points,
    grown to its edges (``delivered_points``); None if no piece has ``MIN_NEW_POINTS`` of them."""
    unmoved = np.zeros(len(p_WAfter), dtype=bool)  # what lay there before, in the same colour
    if colours_before is not None and len(p_WBefore):
        distance, nearest = cKDTree(p_WBefore).query(p_WAfter)
        unmoved = (distance <= still_radius) & (np.linalg.norm(colours - colours_before[nearest], axis=1)
                                                <= colour_tolerance)
    alike = np.flatnonzero(of_colour(colours, colour, colour_tolerance) & ~unmoved)
    pieces = [alike[cKDTree(p_WAfter[alike]).query(piece.xyzs().T)[1]] for piece in _segments(p_WAfter[alike])]
    for counted in (new, fresh):  # new near the drop-off first; else new anywhere (it rolled beyond reach)
        if pieces and max(counted[piece].sum() for piece in pieces) >= MIN_NEW_POINTS:
            found = np.zeros(len(p_WAfter), dtype=bool)
            found[max(pieces, key=lambda piece: counted[piece].sum())] = True
            for _ in range(EDGE_HOPS):  # its edges and highlights, whose colours stray
                found |= near(p_WAfter, p_WAfter[found], EDGE_HOP_M) & ~unmoved
            return found
    return None


def given_up_points(cloud: PointCloud, p_WSpots: np.ndarray, radius: float) -> np.ndarray:
    """Returns which points belong to given-up objects: those within ``radius`` of a given-up
    spot, and every object with such a point, all of it (a box too wide to grasp is left out whole).

    Args:
        cloud: A bin's cloud.
        p_WSpots: The spots given up on, shape (S, 3).
        radius: How near a spot a point is part of it (m).

    Returns:
        A mask over the cloud's points.
    """
    marked = near(cloud.xyzs().T, p_WSpots, radius)
    return mostly_marked_objects(cloud, marked, fraction=np.finfo(float).tiny) if marked.any() else marked


def _segments(p_WP: np.ndarray) -> list[PointCloud]:
    """Returns ``segment_objects`` of bare points, shape (N, 3)."""
    cloud = PointCloud(len(p_WP))
    cloud.mutable_xyzs()[:] = p_WP.T
    return segment_objects(cloud)


def foreign_points(p_WP: np.ndarray, p_WSeen: np.ndarray | None, p_WForeign: np.ndarray | None, radius: float,
                   growth: float) -> np.ndarray:
    """Returns which points of a bin's cloud belong to delivered objects, tracked from the last look.

    A point is foreign if the nearest point of the last look, within ``radius``, was foreign, or
    if it is new (near no point of the last look: hidden then) and within ``growth`` of a foreign
    point: the rest of a delivered object, seen only now. Without a last look: near (``radius``)
    a foreign point.

    Args:
        p_WP: The bin's points now, shape (N, 3).
        p_WSeen: All its points at the last look, or None before the first.
        p_WForeign: The foreign ones (including deliveries since), or None.
        radius: How far a point may move between looks and still be the same (m).
        growth: How far from a foreign point a newly seen point is taken for the same object (m).

    Returns:
        A mask over p_WP.
    """
    if p_WSeen is None or len(p_WSeen) == 0:
        return near(p_WP, p_WForeign, radius)
    distance, nearest = cKDTree(p_WSeen).query(p_WP)
    seen = distance <= radius
    was_foreign = near(p_WSeen, p_WForeign, 1e-6)  # the foreign points are some of the seen ones
    return (seen & was_foreign[nearest]) | (~seen & near(p_WP, p_WForeign, growth))


def moved_points(p_WP: np.ndarray, p_WSeen: np.ndarray | None, radius: float) -> np.ndarray:
    """Returns which points of p_WP lie farther than ``radius`` from every point of the last look
    (all of them before the first): moved, or seen for the first time."""
    return ~near(p_WP, p_WSeen, radius) if p_WSeen is not None and len(p_WSeen) else np.ones(len(p_WP), dtype=bool)


def moved_with_foreign(cloud: PointCloud, foreign: np.ndarray, moved: np.ndarray, share: float,
                       min_points: int) -> np.ndarray:
    """Returns ``foreign`` plus the ``moved`` points of every object (``object_members``) that has
    at least ``min_points`` foreign points making at least ``share`` of it.

    A delivered object pushed (by a later delivery, or by the owner's pick) further than
    ``foreign_points`` follows keeps only some of its tracked points; the rest of it moved too,
    while an own object that lay still did not.

    Args:
        cloud: A bin's cloud.
        foreign: A mask over its points: those tracked as delivered.
        moved: A mask over its points: those not where a point of the last look was (``moved_points``).
        share: The least share of an object's points that are foreign for its moved points to be.
        min_points: The fewest foreign points of such an object.

    Returns:
        The grown mask.
    """
    grown = foreign.copy()
    if not foreign.any():
        return grown
    for members in object_members(cloud):
        if foreign[members].sum() >= min_points and foreign[members].mean() >= share:
            grown[members[moved[members]]] = True
    return grown


def moved_like_vanished(cloud: PointCloud, moved: np.ndarray, p_WSeen: np.ndarray, seen_colours: np.ndarray,
                        seen_foreign: np.ndarray, radius: float, tolerance: float, share: float,
                        min_points: int, samples: int = 200) -> np.ndarray:
    """Returns which ``moved`` points belong to a delivered object that moved beyond the tracking:
    the moved points of each object (``object_members``) of which at least ``share`` have the
    colours of the delivered points that vanished since the last look (near no point now), and
    more of them than have the colours of the own points that vanished.

    Args:
        cloud: A bin's cloud, with RGBs.
        moved: A mask over its points: not where a point of the last look was (``moved_points``).
        p_WSeen: The points of the last look, shape (M, 3).
        seen_colours: Their ``chromaticity``, shape (M, 3).
        seen_foreign: A mask over them: the delivered ones.
        radius: How near a point now a point of the last look is still there (m).
        tolerance: Largest colour distance (chromaticity) of a point of an object's colours.
        share: The least share of an object's moved points in the vanished delivered colours.
        min_points: The fewest vanished delivered points, and moved points of an object, that count.
        samples: Vanished points sampled for their colours (``object_colour``).

    Returns:
        A mask over the cloud's points.
    """
    found = np.zeros(cloud.size(), dtype=bool)
    vanished = ~near(p_WSeen, cloud.xyzs().T, radius)
    if (vanished & seen_foreign).sum() < min_points or not cloud.has_rgbs():
        return found
    rng = np.random.default_rng(0)
    gone = {kind: seen_colours[rng.permutation(np.flatnonzero(vanished & mask))[:samples]]
            for kind, mask in (("foreign", seen_foreign), ("own", ~seen_foreign))}
    colours = chromaticity(cloud.rgbs())
    for members in object_members(cloud):
        piece = members[moved[members]]
        if len(piece) < min_points:
            continue
        alike = {kind: of_colour(colours[piece], c, tolerance).mean() if len(c) >= min_points else 0.0
                 for kind, c in gone.items()}
        if alike["foreign"] >= share and alike["foreign"] > alike["own"]:
            found[piece] = True
    return found


def mostly_marked_objects(cloud: PointCloud, marked: np.ndarray, fraction: float = 0.5,
                          kept: np.ndarray | None = None, min_points: int = 40, min_share: float = 0.1) -> np.ndarray:
    """Returns ``marked`` grown to whole objects: every object (``segment_objects``) of which at
    least ``fraction`` of the points are marked is marked all over, but for the pieces of
    ``kept`` points in it with at least ``min_points`` points, if they make ``min_share`` of it.

    ``kept`` are points known not to be marked (own objects that have not moved since the last
    look): a delivery against one of them joins the two into one segment, and the own one stays
    unmarked. A smaller piece of kept points is a sliver where the two touch and goes with the segment.

    Args:
        cloud: A bin's cloud.
        marked: A mask over its points.
        fraction: The share of an object's points that marks all of it.
        kept: A mask over its points that stay unmarked in large enough pieces; None: none.
        min_points: The smallest piece of ``kept`` points that stays unmarked.
        min_share: The least share of an object that its kept pieces make for them to stay unmarked.

    Returns:
        The grown mask.
    """
    grown = marked.copy()
    if not marked.any():
        return grown
    tree = cKDTree(cloud.xyzs().T)
    keep = np.zeros(len(grown), dtype=bool)
    if kept is not None and kept.any():
        index = np.flatnonzero(kept)
        for piece in segment_objects(subset(cloud, kept), min_points=min_points):
            keep[index[cKDTree(cloud.xyzs().T[index]).query(piece.xyzs().T)[1]]] = True
    for segment in segment_objects(cloud):
        index = tree.query(segment.xyzs().T)[1]
        if marked[index].mean() >= fraction:
            kept_here = keep[index] if keep[index].mean() >= min_share else np.zeros(len(index), dtype=bool)
            grown[index[~kept_here]] = True
    return grown


class Ownership:
    """Keeps each arm's view of its source bin: what it saw last, and which of it was delivered.

    Args:
        layout: The layout (who owns which bin).
        params: The ownership settings.
        source_cloud: ``source_cloud(context, memory, arm)``: the arm's source bin's cloud.
    """

    def __init__(self, layout: Layout, params: OwnershipParams, source_cloud):
        self.layout, self.params, self._source_cloud = layout, params, source_cloud

    def track_own(self, memory: SingleArmMemory, cloud: PointCloud) -> np.ndarray:
        """Updates the arm's look at its source bin; returns which points of ``cloud`` are its own.

        Everything but the delivered objects is own, an object mostly foreign counting as foreign
        all over, but for the own points of the last look that have not moved (``still_radius``).
        """
        p = self.params
        p_WP = cloud.xyzs().T
        p_WSeen, p_WForeign = memory.seen, memory.foreign
        foreign = foreign_points(p_WP, p_WSeen, p_WForeign, p.own_radius, p.foreign_growth)
        moved = moved_points(p_WP, p_WSeen, p.own_radius)
        foreign = moved_with_foreign(cloud, foreign, moved, p.pushed_share, p.min_object_points)
        foreign |= self._moved_like_vanished(cloud, moved, memory)
        kept = None
        if p_WSeen is not None:  # own points of the last look that are still where they were
            kept = near(p_WP, p_WSeen[~near(p_WSeen, p_WForeign, 1e-6)], p.still_radius) & ~foreign
        foreign = mostly_marked_objects(cloud, foreign, kept=kept, min_points=p.min_object_points)
        memory.seen, memory.foreign = p_WP, p_WP[foreign]
        memory.seen_colours = chromaticity(cloud.rgbs()) if cloud.has_rgbs() else None
        return ~foreign

    def _moved_like_vanished(self, cloud: PointCloud, moved: np.ndarray, memory: SingleArmMemory) -> np.ndarray:
        """``moved_like_vanished`` against the arm's last look (none without one, its colours, or
        ``vanished_share``)."""
        p = self.params
        seen, colours = memory.seen, memory.seen_colours
        if (p.vanished_share is None or seen is None or colours is None or len(colours) != len(seen)
                or memory.foreign is None or len(memory.foreign) == 0):
            return np.zeros(cloud.size(), dtype=bool)
        return moved_like_vanished(cloud, moved, seen, colours, near(seen, memory.foreign, 1e-6), p.own_radius,
                                   p.colour_tolerance, p.vanished_share, p.min_object_points)

    def look_before_choosing(self, context: Context, memories: dict[str, SingleArmMemory], owner: str) -> None:
        """Looks at each delivery into the owner's source bin by an arm that has left the drop-off."""
        for arm, memory in memories.items():
            if (arm != owner and memory.delivery is not None
                    and self.layout.destination[arm].name == self.layout.source[owner].name
                    and memory.mode not in (Mode.CARRY, Mode.RELEASE, Mode.WAIT_RETURN)):
                self.delivery_look(context, memories, arm)

    def look_after_clearing(self, context: Context, memories: dict[str, SingleArmMemory]) -> None:
        """Looks at each delivery by an arm that has left its drop-off (before a joint move)."""
        modes = {arm: memory.mode for arm, memory in memories.items()}
        for arm, memory in memories.items():
            if memory.delivery is not None and modes[arm] is not Mode.WAIT_RETURN:
                self.delivery_look(context, memories, arm)

    def delivery_look(self, context: Context, memories: dict[str, SingleArmMemory], arm: str) -> None:
        """Looks at the bin an arm delivered into: the owner's foreign points take in the delivered
        object (``delivered_points``) and follow the earlier ones. A bin that is no arm's source
        needs no look: nobody picks there."""
        delivery, memories[arm].delivery = memories[arm].delivery, None
        owner = self.layout.owner(self.layout.destination[arm].name)
        if owner is None:
            return
        p, data = self.params, memories[owner]
        cloud = self._source_cloud(context, data, owner)
        p_WP = cloud.xyzs().T
        p_WSeen = data.seen if data.seen is not None else np.zeros((0, 3))
        colours = chromaticity(cloud.rgbs()) if cloud.has_rgbs() else None
        colours_seen = data.seen_colours
        new = delivered_points(p_WSeen, p_WP, delivery.p_WDrop, p.own_radius, p.delivery_reach, colours,
                               delivery.colour, p.colour_tolerance,
                               colours_seen if colours_seen is not None and len(colours_seen) == len(p_WSeen) else None,
                               p.still_radius, delivery.held)
        tracked = foreign_points(p_WP, p_WSeen, data.foreign, p.own_radius, p.foreign_growth)
        moved = moved_points(p_WP, p_WSeen, p.own_radius) & ~new  # what the delivery pushed
        tracked = moved_with_foreign(cloud, tracked, moved, p.pushed_share, p.min_object_points)
        tracked |= self._moved_like_vanished(cloud, moved, data)
        data.seen, data.foreign = p_WP, p_WP[new | tracked]
        data.seen_colours = colours

    def bin_contents(self, memories: dict[str, SingleArmMemory], bin_name: str) -> np.ndarray:
        """Returns where things lie in a bin, shape (N, 3): the owner's last look if the bin is one
        arm's source, else the drop-offs of every delivery into it so far."""
        owner = self.layout.owner(bin_name)
        if owner is not None:
            data = memories[owner]
            seen = data.seen if data.seen is not None else np.zeros((0, 3))
            foreign = data.foreign if data.foreign is not None else np.zeros((0, 3))
            return np.vstack([seen, foreign])
        drops = [p for arm in memories if self.layout.destination[arm].name == bin_name
                 for p in memories[arm].dropped_at]
        return np.array(drops).reshape(-1, 3)

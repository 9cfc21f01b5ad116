"""Objects that cross the fence: judged by the whole of them the arm's cameras see.

An arm takes points beyond the dead band only, so an object lying across the fence reaches it
cut: the part it may take is one end of the object, and a centre of mass estimated from that end
lies off the true one by up to half the hidden length. A grasp centred on the end then holds the
object far from its centre of mass: it swings in the grip as it is lifted and falls in the carry.
The cameras see the bin whole, so the arm judges such an object by all of it that they see: it
leaves it to the other arm when the object's middle lies beyond the dead band on the other side,
and the grasp's lever is that of the whole object. An object whose middle lies in the dead band
it still tries from its side, as it tries any object it sees part of there.

A whole found by following the cloud can take in a neighbour lying against the far end, which
moves its middle across the fence; the other arm, following the object from its side, can take in
one on this side and see the middle here, and both would leave it. So the arm leaves an object
only when the two views agree: the whole found back from its part beyond the dead band on the
other side (what the other arm takes) has its middle there too, ``margin`` past the band's edge.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.perception import PointCloud

from bimanual.planning.geofence import Plane
from bimanual.skills.perception import object_members, subset


@dc.dataclass(frozen=True)
class CrossingParams:
    """When a target counts as cut by the dead band, and how its whole is found.

    Attributes:
        reach: A target with a point this close (m) to the dead band's edge may go on beyond it.
        spacing: Largest hop (m) within one object (as the skill segments).
        corridor: Beyond the edge the object is followed this far (m) inside its span along the
            fence (its side faces, and a neighbour's face against them, left out) and below its top.
        margin: The object is left to the other arm when its middle lies this far (m) past the
            dead band's edge on the other side, seen from both sides.
    """

    reach: float = 0.005
    spacing: float = 0.012
    corridor: float = 0.004
    margin: float = 0.01


class CrossingCheck:
    """Finds the whole of a target cut by the dead band in the cloud the arm's cameras see, and
    says whether the arm may take it (``BinPicker``'s ``body_of``).

    Args:
        fence: The geofence, normal into the arm's half.
        half_width: The dead band's half-width (m): an object whose middle lies beyond it on the
            other side is the other arm's.
        params: See ``CrossingParams``.
    """

    def __init__(self, fence: Plane, half_width: float, params: CrossingParams = CrossingParams()):
        self.fence, self.half_width, self.params = fence, half_width, params
        self._seen: PointCloud | None = None

    def look(self, seen: PointCloud) -> None:
        """Takes the cloud of this search: every point the cameras see in the bin, both halves."""
        self._seen = seen

    def __call__(self, target: PointCloud) -> tuple[PointCloud, str]:
        """Returns (the target's whole object, "") if the arm may take it, or (it, why not: the
        object's middle lies in the other half, ``margin`` beyond the dead band, seen from both sides).

        A target that does not reach the dead band's edge is its own whole.
        """
        d = self.fence.signed_distance(target.xyzs().T)
        if self._seen is None or d.min() > self.half_width + self.params.reach:
            return target, ""
        body = self._body(target, self.fence)
        middle = self._middle(body, self.fence)
        if middle >= -self.half_width - self.params.margin:
            return body, ""
        other = self.fence.flipped()
        far = subset(body, other.signed_distance(body.xyzs().T) > self.half_width)  # the other arm's part
        middle_there = -self._middle(self._body(far, other), other) if far.size() else middle
        if middle_there >= -self.half_width - self.params.margin:
            return body, ""  # followed back from the other side its middle lies here: the views disagree
        return body, (f"it crosses the fence: its middle lies {middle:+.3f} m from it, in the other half "
                      f"({middle_there:+.3f} m seen from there)")

    @staticmethod
    def _middle(body: PointCloud, fence: Plane) -> float:
        """Returns the signed distance (m) from the fence of the middle of a body's extent across it."""
        d = fence.signed_distance(body.xyzs().T)
        return 0.5 * (float(d.min()) + float(d.max()))

    def _body(self, target: PointCloud, fence: Plane) -> PointCloud:
        """Returns the target with the points beyond the dead band's edge (on ``fence``'s side
        of the target) that continue it: those hop-linked to it strictly inside its span along
        the fence and no higher than its top (``corridor``), so that an object whose face touches
        its side there is not counted with it."""
        p_WT, p_WS = target.xyzs().T, self._seen.xyzs().T
        along = np.cross(fence.normal, [0.0, 0.0, 1.0])
        s_T, s_S = p_WT @ along, p_WS @ along
        margin = self.params.corridor
        beyond = (fence.signed_distance(p_WS) <= self.half_width) & (s_S > s_T.min() + margin) & \
            (s_S < s_T.max() - margin) & (p_WS[:, 2] <= p_WT[:, 2].max() + margin)
        points = np.concatenate([p_WT, p_WS[beyond]])
        joined = PointCloud(len(points))
        joined.mutable_xyzs()[:] = points.T
        linked = _linked(joined, len(p_WT), self.params.spacing)
        return subset(joined, linked) if linked.sum() > len(p_WT) else target


def _linked(cloud: PointCloud, seeds: int, spacing: float) -> np.ndarray:
    """Returns which points of ``cloud`` a chain of hops no longer than ``spacing`` joins to its
    first ``seeds`` (the objects of ``object_members`` that hold any of them)."""
    linked = np.zeros(cloud.size(), dtype=bool)
    for members in object_members(cloud, spacing, min_points=1):
        if members.min() < seeds:
            linked[members] = True
    return linked

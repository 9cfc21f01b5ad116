"""The workspace as the single controller knows it: the fence and every arm's poses, from the scenario.

Each arm has a route (source bin -> destination bin, ``SCENARIO_ROUTES``). The geofence is the
paper's "vertical plane splitting the boxes by half along the symmetric axis": the vertical plane
through the two source bins' centres (``crossing_fence``), or, with one shared source bin, the
plane halfway between the bases. When the bases straddle that plane (``straddles``: the arms face
each other across the bins, ``crossing``), every pose of an arm lies on its own side and the joint
plans are fenced (``facing_layout``).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import Diagram

from bimanual.designs.single.params import SingleParams
from bimanual.planning.geofence import geofence_between
from bimanual.planning.qcqp import Geofence
from bimanual.skills.controller import RegionView, down_pose
from bimanual.skills.perception import region_model_boxes
from bimanual.station.builder import base_pose, region_pose, station_plant
from bimanual.station.scenario import Scenario

SCENARIO_ROUTES: dict[str, dict[str, tuple[str, str]]] = {
    "crossing": {"left": ("bin_left", "bin_right"), "right": ("bin_right", "bin_left")},
    "crossing_side_by_side": {"left": ("bin_left", "bin_right"), "right": ("bin_right", "bin_left")},
    "shared_bin": {"left": ("bin_source", "bin_destination"), "right": ("bin_source", "bin_destination")},
}
"""{scenario: {arm: (source bin, destination bin)}}."""


def crossing_fence(p_WB1: np.ndarray, p_WB2: np.ndarray, p_WC1: np.ndarray, p_WC2: np.ndarray,
                   margin: float = 0.0) -> Geofence:
    """Returns the vertical plane through two bin centres, its normal toward arm 1's side.

    With the bases on opposite sides of the plane, arm 1's side is its base's; with both on one
    side, the normal points away from the bases (arm 1 keeps to the far halves).

    Args:
        p_WB1, p_WB2: The two arm bases in world (arm 1 first).
        p_WC1, p_WC2: The two bin centres in world.
        margin: Each planned mid-point stays this far from the plane (m).

    Raises:
        ValueError: the bin centres coincide in the floor plane, or both bases lie on the plane.
    """
    p_WB1, p_WB2, p_WC1, p_WC2 = (np.asarray(p, dtype=float) for p in (p_WB1, p_WB2, p_WC1, p_WC2))
    along = p_WC1 - p_WC2
    along[2] = 0.0
    if np.linalg.norm(along) < 1e-9:
        raise ValueError("the two bin centres coincide in the floor plane: no plane passes through both")
    n = np.cross(along / np.linalg.norm(along), [0.0, 0.0, 1.0])
    p_WC = 0.5 * (p_WC1 + p_WC2)
    s1, s2 = n @ (p_WB1 - p_WC), n @ (p_WB2 - p_WC)
    if s1 * s2 < 0:  # the bases straddle the plane: arm 1's side is its base's
        return Geofence.through(p_WC, np.sign(s1) * n, margin)
    ahead = -(s1 + s2)  # both on one side: the normal points away from them
    if abs(ahead) < 1e-9:
        raise ValueError("both arm bases lie on the plane through the bins: no side of it is either arm's")
    return Geofence.through(p_WC, np.sign(ahead) * n, margin)


def straddles(fence: Geofence, p_WB1: np.ndarray, p_WB2: np.ndarray) -> bool:
    """True if arm 1's base lies on the fence's normal side and arm 2's on the other: the arms
    face each other across the fence, and each can work on its own side of it with all its links."""
    n = fence.normal
    return bool(n @ np.asarray(p_WB1, dtype=float) > fence.offset > n @ np.asarray(p_WB2, dtype=float))


@dc.dataclass(frozen=True)
class Layout:
    """What the single controller knows of the workspace, all derived from the scenario.

    Attributes:
        order: (arm 1, arm 2) of the joint plans, also the turn order; arm 1 is on the fence
            normal's side.
        fence: The geofence of the planned mid-points (``layout_fence``).
        p_WB: {arm: base position}.
        source, destination: {arm: the bin it picks from / drops into}.
        survey: {arm: where it chooses a grasp and holds its object after the lift}.
        drop: {arm: its drop-off pose, above its destination bin}.
        park: {arm: where it goes when it has nothing left to do, outside every bin}.
        clearance: {arm: the baseline planner's clearance point}.
        drop_offsets: {arm: world offsets from ``drop`` of its other drop-off spots, shape (K, 3)}.
        wait: {arm: where it waits for the other arm, above its source bin (``waiting_pose``)}.
        fenced: Whether the joint plans keep to the fence (Eq. 2).
        facing: Whether each arm has a source bin of its own and the bases straddle the fence.
    """

    order: tuple[str, str]
    fence: Geofence
    p_WB: dict[str, np.ndarray]
    source: dict[str, RegionView]
    destination: dict[str, RegionView]
    survey: dict[str, RigidTransform]
    drop: dict[str, RigidTransform]
    park: dict[str, RigidTransform]
    clearance: dict[str, np.ndarray]
    drop_offsets: dict[str, np.ndarray] = dc.field(default_factory=dict)
    wait: dict[str, RigidTransform] = dc.field(default_factory=dict)
    fenced: bool = False
    facing: bool = False

    def drop_spots(self, arm: str) -> list[RigidTransform]:
        """Returns the arm's candidate drop-offs: ``drop`` moved by each of its ``drop_offsets``."""
        offsets = self.drop_offsets.get(arm, np.zeros((1, 3)))
        return [RigidTransform(self.drop[arm].rotation(), self.drop[arm].translation() + o) for o in offsets]

    def side(self, arm: str) -> float:
        """Returns +1 for the arm on the fence normal's side, -1 for the other."""
        return 1.0 if arm == self.order[0] else -1.0

    def routes(self) -> dict[str, tuple[str, str]]:
        """Returns {arm: (source bin name, destination bin name)}."""
        return {arm: (self.source[arm].name, self.destination[arm].name) for arm in self.order}

    def owner(self, bin_name: str) -> str | None:
        """Returns the arm whose source bin ``bin_name`` is, if it is one arm's only (else None)."""
        owners = [arm for arm in self.order if self.source[arm].name == bin_name]
        return owners[0] if len(owners) == 1 else None

    def swings(self, arm: str, angle: float = np.pi / 2) -> bool:
        """True if the arm's source and destination bins lie more than ``angle`` apart in bearing
        from its base: its carries swing around the base (``shared_bin``: to the bin behind)."""
        bearing = [np.arctan2(*(view.center_W() - self.p_WB[arm])[1::-1]) for view in (self.source[arm], self.destination[arm])]
        return abs((bearing[1] - bearing[0] + np.pi) % (2 * np.pi) - np.pi) > angle

    def shares(self, arm: str) -> bool:
        """True if another arm picks from the arm's source bin too (``shared_bin``)."""
        return any(other != arm and self.source[other].name == self.source[arm].name for other in self.order)


def layout_fence(p_WB1: np.ndarray, p_WB2: np.ndarray, p_WS1: np.ndarray, p_WS2: np.ndarray,
                 margin: float = 0.0) -> Geofence:
    """Returns a layout's geofence: the plane through the two source bins (``crossing_fence``)
    when the arms have a source bin each, else the plane halfway between the bases (design 1's).

    Args:
        p_WB1, p_WB2: The arm bases (arm 1 first).
        p_WS1, p_WS2: Their source bins' centres.
        margin: Each planned mid-point stays this far from the plane (m).
    """
    if np.linalg.norm(np.asarray(p_WS1, dtype=float) - np.asarray(p_WS2, dtype=float)) > 1e-9:
        return crossing_fence(p_WB1, p_WB2, p_WS1, p_WS2, margin)
    plane = geofence_between(p_WB1, p_WB2)
    return Geofence(plane.normal, plane.offset, margin)


def layout_for(station: Diagram, scenario: Scenario, params: SingleParams,
               routes: dict[str, tuple[str, str]] | None = None) -> Layout:
    """Derives the fence and the arms' survey, drop-off, park, waiting and clearance poses from the scenario.

    Directions (horizontal): ``outward`` from the other arm's base toward the arm's own; a bin's
    ``toward_bases``; ``ahead`` from the bases toward the source bins. Unfenced, drop-offs lie
    toward the bases from the destination's centre; fenced, on the arm's own side of the fence.

    Args:
        station: The station.
        scenario: Its scenario (two arms, the bins named in ``routes``).
        params: The design's settings.
        routes: {arm: (source bin, destination bin)}; None: ``SCENARIO_ROUTES[scenario.name]``.

    Raises:
        ValueError: no routes are known for the scenario.
    """
    if routes is None:
        if scenario.name not in SCENARIO_ROUTES:
            raise ValueError(f"no routes for scenario '{scenario.name}'; known: {', '.join(SCENARIO_ROUTES)}")
        routes = SCENARIO_ROUTES[scenario.name]
    p_WB, source, destination = _bins_and_bases(station, scenario, routes)
    arms, lp = tuple(routes), params.layout
    far = lp.far_arm
    near = next(arm for arm in arms if arm != far)
    fence = layout_fence(p_WB[far], p_WB[near], source[far].center_W(), source[near].center_W(), lp.fence_margin)
    if source[far].name != source[near].name and straddles(fence, p_WB[far], p_WB[near]):
        return facing_layout(params, (far, near), fence, p_WB, source, destination)
    n, role = fence.normal, lp.poses
    p_WMid = 0.5 * (p_WB[far] + p_WB[near])
    survey, drop, park, clearance, drop_offsets, wait = {}, {}, {}, {}, {}, {}
    for arm in arms:
        side = 1.0 if arm == far else -1.0
        outward = _horizontal_unit(p_WB[arm] - p_WB[near if arm == far else far])
        into = side * n if params.fenced else toward_bases(destination[arm], p_WMid, outward)
        ahead = -toward_bases(source[arm], p_WMid, outward)
        p_survey = source[arm].center_W() + side * lp.survey_offset * n
        survey[arm] = down_pose(_at_height(p_survey, lp.survey_z), p_survey - p_WB[arm])
        p_drop = destination[arm].center_W() + role.drop_along_normal * into + role.drop_toward_base * outward
        drop[arm] = down_pose(_at_height(p_drop, role.drop_height), p_drop - p_WB[arm])
        drop_offsets[arm] = np.array([a * outward + b * into for a, b in lp.drop_spots])
        p_park = p_WB[arm] + role.park_outward * outward + role.park_ahead * ahead
        park[arm] = down_pose(_at_height(p_park, role.park_height), p_park - p_WB[arm])
        p_WM = 0.5 * (source[arm].center_W() + destination[arm].center_W())  # between its bins
        clearance[arm] = _at_height(p_WM + side * role.clearance_along_normal * n, role.clearance_height)
        wait[arm] = waiting_pose(source[arm], p_WB[arm], outward, p_WMid, lp.wait_inset, lp.wait_z)
    return Layout((far, near), fence, p_WB, source, destination, survey, drop, park, clearance, drop_offsets, wait,
                  params.fenced)


def _bins_and_bases(station: Diagram, scenario: Scenario, routes: dict[str, tuple[str, str]]):
    """Returns ({arm: base position}, {arm: its source bin}, {arm: its destination bin})."""
    plant = station_plant(station)
    context = station.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    p_WB = {arm: base_pose(plant, scenario.arms[arm]).translation() for arm in routes}
    views = {name: RegionView(name, scenario.regions[name], region_pose(plant, plant_context, scenario.regions[name]),
                              tuple(region_model_boxes(station, context, scenario.regions[name])))
             for name in {bin_name for route in routes.values() for bin_name in route}}
    return p_WB, {arm: views[routes[arm][0]] for arm in routes}, {arm: views[routes[arm][1]] for arm in routes}


def facing_layout(params: SingleParams, order: tuple[str, str], fence: Geofence, p_WB: dict[str, np.ndarray],
                  source: dict[str, RegionView], destination: dict[str, RegionView]) -> Layout:
    """Returns the layout of two arms that face each other across the fence (``crossing``).

    Every pose of an arm lies on its own side of the fence (``own``: the horizontal fence normal
    toward its base). Drop-offs go into the arm's own half of the destination and away from the
    other bin (``away``); at the drop-off the fingers close along ``away``, parallel to the fence,
    so a can released lying on its side rolls within the arm's own half.

    Args:
        params: The design's settings.
        order: (arm 1, arm 2): arm 1's base is on the fence normal's side.
        fence: The fence (``crossing_fence``).
        p_WB: {arm: base position}.
        source, destination: {arm: its source / destination bin}.

    Returns:
        The layout, with ``fenced`` and ``facing`` True.
    """
    lp = params.layout
    role = lp.poses
    p_WMid = 0.5 * (p_WB[order[0]] + p_WB[order[1]])
    survey, drop, park, clearance, drop_offsets, wait = {}, {}, {}, {}, {}, {}
    for arm in order:
        own = (1.0 if arm == order[0] else -1.0) * _horizontal_unit(fence.normal)
        away = destination[arm].center_W() - source[arm].center_W()
        away = _horizontal_unit(away - (away @ own) * own)
        p_survey = source[arm].center_W() + lp.survey_offset * own
        survey[arm] = down_pose(_at_height(p_survey, lp.survey_z), p_survey - p_WB[arm])
        p_drop = destination[arm].center_W() + role.drop_along_normal * own + role.drop_toward_base * away
        drop[arm] = down_pose(_at_height(p_drop, role.drop_height), away)
        drop_offsets[arm] = np.array([a * away + b * own for a, b in lp.drop_spots])
        p_park = p_WB[arm] - role.park_ahead * own
        park[arm] = down_pose(_at_height(p_park, role.park_height), p_park - p_WB[arm])
        p_WM = 0.5 * (source[arm].center_W() + destination[arm].center_W())
        clearance[arm] = _at_height(p_WM + role.clearance_along_normal * own, role.clearance_height)
        wait[arm] = waiting_pose(source[arm], p_WB[arm], own, p_WMid, lp.wait_inset, lp.wait_z)
    return Layout(order, fence, p_WB, source, destination, survey, drop, park, clearance, drop_offsets, wait,
                  fenced=True, facing=True)


def footprint_half_extents(view: RegionView) -> np.ndarray:
    """Returns a region's half extents along the world axes (its box turned into world), shape (3,)."""
    R_WR = view.X_WR.rotation().matrix()
    return 0.5 * np.abs(R_WR) @ np.asarray(view.region.size, dtype=float)


def toward_bases(view: RegionView, p_WMid: np.ndarray, outward: np.ndarray) -> np.ndarray:
    """Returns the horizontal unit direction from a bin's centre toward the bases, across the
    bases' line (its component along ``outward`` removed).

    Raises:
        ValueError: the bin's centre lies on the bases' line.
    """
    toward = np.asarray(p_WMid, dtype=float) - view.center_W()
    toward[2] = 0.0
    toward -= (toward @ outward) * outward
    if np.linalg.norm(toward) < 1e-9:
        raise ValueError(f"bin '{view.name}' lies on the line joining the bases: no side of it faces them")
    return toward / np.linalg.norm(toward)


def waiting_pose(view: RegionView, p_WB: np.ndarray, outward: np.ndarray, p_WMid: np.ndarray, inset: float,
                 z: float) -> RigidTransform:
    """Returns where an arm waits above a bin while the other arm works in or near it.

    The pose is above the corner of the bin's footprint on the arm's own side (along
    ``outward``) and nearest the bases (``toward_bases``), ``inset`` inside the walls, at height
    ``z``, pointing down: as far from the other arm's drop-offs and paths as the bin allows.

    Args:
        view: The bin.
        p_WB: The arm's base position.
        outward: Unit horizontal direction from the other arm's base toward this arm's.
        p_WMid: The midpoint of the two bases.
        inset: Distance from the walls (m).
        z: World height of the gripper frame (m).
    """
    half = footprint_half_extents(view)
    toward = toward_bases(view, p_WMid, outward)
    reach = lambda u: float(half @ np.abs(u)) - inset  # noqa: E731  (how far the box extends along u, less the inset)
    p_WG = _at_height(view.center_W() + reach(outward) * outward + reach(toward) * toward, z)
    return down_pose(p_WG, p_WG - p_WB)


def _horizontal_unit(v: np.ndarray) -> np.ndarray:
    """Returns v projected on the floor plane and normalised."""
    v = np.array([v[0], v[1], 0.0])
    return v / np.linalg.norm(v)


def _at_height(p_W: np.ndarray, z: float) -> np.ndarray:
    """Returns p_W moved to world height z."""
    return np.array([p_W[0], p_W[1], z])

"""One arm's bin picking, shared by every design: look, choose an object and a grasp, count failures.

``BinPicker.choose`` takes the bin's cloud (walls removed, fused from its cameras) and the points
the arm may take, splits them into objects, orders the objects by how free they are (uncovered
first, then the top of a pile first, then the design's own preference), and samples grasps on one
object at a time, each checked against the whole cloud so it does not collide with the neighbours.
Candidates like a grasp that already failed (the pads' centre and closing axis, however the design
rolled or turned it) go last; an object whose grasps all cost more than ``max_cost`` waits for the
others (its grasps are taken on the last search only); the cheapest few are checked for reach
(inverse kinematics of the grasp and its pre-grasp, or the design's own check). A search that
finds nothing is counted and the next one waits ``search_pause_s`` (the objects settle, the cloud
changes) with more candidates; after ``max_grasp_searches`` in a row the arm gives up on the
objects it tried, with the reason, and goes on with the others. A reachable grasp above ``max_cost``
that a fruitless search found is remembered: the last search takes it if it finds no cheaper one of
its own and the pose still passes the selection's checks in the new cloud. ``failed_grasp`` counts a
grip that closed on nothing or slipped: after ``max_attempts`` near one spot the arm gives up on that
spot, and after ``max_object_attempts`` on the object chosen last (a grip near any of its points
counts, so grips failing at one spot after another on a large object end too) on that whole object.
Every search leaves a ``Decision`` in ``trace``: what it saw, what it tried and rejected and why, and
what it chose; a grip that failed is recorded there too.
The cloud a design picks from reaches ``headroom`` above the bin (``seen_whole``): objects stacked
above the walls keep their tops. With ``off_wall`` set, a search that would give up objects for
lack of finger room first drags one of them off the wall it lies against (``off_wall``), if the
design admits the motion, at most ``max_tries`` times near one spot; the choice then carries the
move, and the next search looks again.

The designs keep their own motions and state tables; this module decides *what* to pick.
"""

from __future__ import annotations

import dataclasses as dc
from typing import Callable, Sequence

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import PointCloud
from scipy.spatial import cKDTree

from bimanual.skills.controller import RegionView, holds_object
from bimanual.skills.grasping import (NO_ROOM, GraspParams, GraspResult, GripperModel, closest_equivalent_grasp,
                                      open_gripper, select_grasp, still_feasible)
from bimanual.skills.motion import check_reachable
from bimanual.skills.off_wall import OffWallMove, OffWallParams, off_wall_move
from bimanual.skills.perception import subset
from bimanual.skills.segmentation import CreaseCut, segment
from bimanual.skills.trajectories import WSG_OPEN, backed_off
from bimanual.station.geometry import Box


@dc.dataclass(frozen=True)
class PickingParams:
    """How an arm chooses what to pick, and when it stops trying.

    Attributes:
        min_object_points: Fewer points than this that the arm may take: nothing is left for it.
        objects_per_search: Objects one search tries, in order.
        num_candidates: Grasp candidates sampled per object; each fruitless search in a row adds as
            many again.
        reach_checks: Cheapest candidates per object whose reach is checked.
        max_grasp_searches: Fruitless searches in a row before the arm gives up.
        search_pause_s: Simulated time (s) between two searches that found nothing.
        max_attempts: Failed grips near one spot before the arm gives up on that spot.
        max_object_attempts: Failed grips near the points of the object chosen last (within
            ``give_up_radius`` of any of them) before the arm gives up on that whole object.
        give_up_radius: Points this close (m) to a given-up spot are no longer the arm's to take.
        approach_distance: The pre-grasp lies this far back along -G_y (m).
        prefer: Where on the object to grasp (``grasping.PREFERENCES``).
        cover_radius: An object with another object's points above it within this horizontal
            distance (m) of its own points is covered: it goes after the uncovered ones.
        creases: Where touching objects are told apart (``segmentation.CreaseCut``; None, the
            default: by gaps between them alone). The crease cut separates most touching objects
            of a pile but has not yet picked more of them (benchmarks/RESULTS.md, "Segmentation").
        headroom: How far (m) above its region a bin's cloud reaches (``seen_whole``): an object
            standing on another rises above the bin's walls, and cut at the walls' height its top
            is unseen, so a grasp would close inside it.
        off_wall: How an object against a wall is dragged off it before it is given up for lack
            of finger room (None: never).
        max_cost: A reachable grasp costing more than this (``grasping`` cost: off the centre of
            mass, few points between the pads) is taken only on the last of ``max_grasp_searches``
            searches, when no object tried has a cheaper one: before that the search goes on to
            the next object, or counts as fruitless and the next one samples more candidates
            (None: any cost is taken).
        grasp: The grasp sampler's settings.
    """

    min_object_points: int = 40
    objects_per_search: int = 6
    num_candidates: int = 100
    reach_checks: int = 5
    max_grasp_searches: int = 3
    search_pause_s: float = 0.5
    max_attempts: int = 3
    max_object_attempts: int = 6
    give_up_radius: float = 0.06
    approach_distance: float = 0.1
    prefer: str | None = None
    cover_radius: float = 0.01
    creases: CreaseCut | None = None
    headroom: float = 0.1
    off_wall: OffWallParams | None = None
    max_cost: float | None = None
    grasp: GraspParams = GraspParams()


@dc.dataclass(frozen=True)
class PickState:
    """What one arm's picking remembers between searches (kept in the arm's memory).

    Attributes:
        searches: Fruitless searches in a row.
        next_search_s: No search before this time (s): the pause after a fruitless one.
        failed_grasps: Grasp poses that closed on nothing or slipped.
        failed_at: Where they closed (p_WC, the pads' centre), not yet given up on.
        given_up: Spots the arm no longer takes points near.
        dragged_at: Where the arm pressed objects to drag them off a wall (``off_wall``).
        failed_on: Where every failed grip closed (the pads' centre), never forgotten.
        chosen: The object the last grasp was chosen on (``object_points``), shape (N, 3).
        costly: The cheapest reachable grasp above ``max_cost`` the fruitless searches in a row
            found (``Costly``), or None.
    """

    searches: int = 0
    next_search_s: float = 0.0
    failed_grasps: tuple[RigidTransform, ...] = ()
    failed_at: tuple[np.ndarray, ...] = ()
    given_up: tuple[np.ndarray, ...] = ()
    dragged_at: tuple[np.ndarray, ...] = ()
    failed_on: tuple[np.ndarray, ...] = ()
    chosen: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 3)))
    costly: Costly | None = None


@dc.dataclass(frozen=True)
class Costly:
    """A reachable grasp above ``max_cost`` that a search found but did not take.

    Attributes:
        X_WG: The candidate pose (before the design's reach check turned it).
        cost: Its cost.
        target: The object it was chosen on.
        grasp: That object's grasp selection.
    """

    X_WG: RigidTransform
    cost: float
    target: PointCloud
    grasp: GraspResult


@dc.dataclass(frozen=True)
class PickChoice:
    """What one call of ``BinPicker.choose`` decided.

    Attributes:
        X_WG: The grasp chosen (reachable), or None.
        target: The chosen object's points, or None.
        grasp: The grasp selection on the chosen object (or the last one tried), or None.
        why: Why no grasp was chosen ("" if one was).
        nothing_left: The arm has no object left to take (it may have given up on some).
        gave_up: Objects given up on by this search: it was the last of ``max_grasp_searches``
            fruitless ones in a row on them.
        waiting: No search ran: the pause after a fruitless search is not over.
        state: The picking state after this call.
        off_wall: The drag to execute before the next search (``off_wall``), or None.
    """

    X_WG: RigidTransform | None
    target: PointCloud | None
    grasp: GraspResult | None
    why: str
    nothing_left: bool
    gave_up: int
    waiting: bool
    state: PickState
    off_wall: OffWallMove | None = None


@dc.dataclass(frozen=True)
class Decision:
    """One search, as the trial record keeps it (plain values, for JSON).

    Attributes:
        t: When (s).
        arm: Which arm.
        objects: How many objects it saw that it may take.
        tried: Per object tried, in order: its top point (m) and the outcome ("grasp" or why not).
        outcome: "grasp", "nothing left", "no grasp", "off the wall" (a drag chosen instead of giving
            up: ``grasp_at`` holds its press point) or "gave up" (on the objects tried); for a grip
            that closed on nothing or slipped (``BinPicker.failed_grasp``), "grip failed", "put down"
            (a slipping object put down), "spot given up" or "object given up" (``tried`` then holds
            the pads' centre and the attempts near it and on its object); for an object carried to
            its destination (``BinPicker.carried``), "carried" or "arrived empty" (``tried`` then
            holds the pads' centre at the grasp and how far the fingers closed beyond their opening
            at the grip).
        grasp_at: The chosen grasp's position (m), or None.
        cost: The chosen grasp's cost, or None.
        searches: Fruitless searches in a row after this one.
    """

    t: float
    arm: str
    objects: int
    tried: tuple[tuple[tuple[float, float, float], str], ...]
    outcome: str
    grasp_at: tuple[float, float, float] | None = None
    cost: float | None = None
    searches: int = 0


Reach = Callable[[RigidTransform, np.ndarray, RigidTransform], RigidTransform | None]
"""A design's reach check: (candidate X_WG, joints q now, gripper pose now) -> the pose to execute
(e.g. the finger-swapped twin or a rolled variant) or None if the arm cannot take it."""


def seen_whole(view: RegionView, headroom: float) -> RegionView:
    """Returns a bin's view with its region reaching ``headroom`` (m) higher, for the cloud it is
    picked from: objects stacked above the walls are seen whole, tops and all.

    Only the top grows: the walls and floor are removed as for the region itself
    (``perception._off_walls`` keeps no margin from the region's top).
    """
    region = view.region
    center = np.asarray(region.center, dtype=float) + [0.0, 0.0, 0.5 * headroom]
    size = np.asarray(region.size, dtype=float) + [0.0, 0.0, headroom]
    return dc.replace(view, region=dc.replace(region, center=center.tolist(), size=size.tolist()))


def closed_on_object(wsg_state: np.ndarray, open_margin: float = 0.005) -> bool:
    """True if fingers told to close stopped on an object: apart (``holds_object``) and not still
    at the full opening (a finger jammed on a bin wall, or the object pushed away).

    Args:
        wsg_state: [opening, rate] of the gripper.
        open_margin: An opening within this of ``WSG_OPEN`` counts as not closed (m).
    """
    return holds_object(wsg_state) and float(wsg_state[0]) < WSG_OPEN - open_margin


def rolled(X_WG: RigidTransform, angle: float, p_GC: np.ndarray) -> RigidTransform:
    """Returns X_WG turned by ``angle`` about its closing axis G_x through the point p_GC (the
    pads' centre): the pads touch the same points, the approach G_y tilts."""
    X_GC = RigidTransform(np.asarray(p_GC, dtype=float))
    return X_WG @ X_GC @ RigidTransform(RotationMatrix.MakeXRotation(angle), np.zeros(3)) @ X_GC.inverse()


def same_grasp(X_a: RigidTransform, X_b: RigidTransform, distance: float = 0.02, angle: float = 0.35,
               p_GC: np.ndarray = np.zeros(3)) -> bool:
    """True if two gripper poses grasp alike: their points p_GC (the pads' centre: a grasp rolled
    about its closing axis or with its fingers swapped keeps it) within ``distance`` (m) of each
    other and their closing axes G_x within ``angle`` (rad) of parallel (either way: the grip is
    symmetric)."""
    if np.linalg.norm(X_a.multiply(p_GC) - X_b.multiply(p_GC)) > distance:
        return False
    cosine = abs(float(X_a.rotation().matrix()[:, 0] @ X_b.rotation().matrix()[:, 0]))
    return cosine >= np.cos(angle)


def covered(objects: Sequence[PointCloud], radius: float) -> list[bool]:
    """Returns, per object, whether another object's points lie above its points (within
    ``radius`` horizontally): something rests on it, so picking it would drag that along."""
    tops = [o.xyzs().T for o in objects]
    flags = []
    for i, p_i in enumerate(tops):
        above = False
        for j, p_j in enumerate(tops):
            if i == j or p_j[:, 2].max() <= p_i[:, 2].max():
                continue
            high = p_j[p_j[:, 2] > p_i[:, 2].max()]
            d = np.linalg.norm(high[:, None, :2] - p_i[None, ::4, :2], axis=2)
            above = above or bool((d.min(axis=1) < radius).any())
        flags.append(above)
    return flags


def free_first(objects: Sequence[PointCloud], radius: float,
               prefer: Callable[[PointCloud], float] | None = None) -> list[PointCloud]:
    """Returns the objects in picking order: uncovered before covered, then the design's
    preference (lower first), then the highest top first.

    Args:
        objects: The segmented objects.
        radius: See ``covered``.
        prefer: The design's key per object (e.g. 0 for objects nearer its own base, 1 otherwise).
    """
    flags = covered(objects, radius)
    keys = [(flag, prefer(o) if prefer else 0.0, -float(o.xyzs()[2].max())) for flag, o in zip(flags, objects)]
    return [objects[i] for i in sorted(range(len(objects)), key=lambda i: keys[i])]


def cover_spots(p_WP: np.ndarray, radius: float) -> tuple[np.ndarray, ...]:
    """Returns spots such that every point of ``p_WP`` (N, 3) lies within ``radius`` (m) of one."""
    p_WP, spots = np.asarray(p_WP, dtype=float), []
    left = np.ones(len(p_WP), dtype=bool)
    while left.any():
        spot = p_WP[np.flatnonzero(left)[0]]
        spots.append(spot)
        left &= np.linalg.norm(p_WP - spot, axis=1) > radius
    return tuple(spots)


def failures_near(p_WF: np.ndarray, p_WO: np.ndarray, radius: float) -> int:
    """Returns how many failed grips' pads' centres p_WF (K, 3) lie within ``radius`` (m) of an
    object's points p_WO (N, 3) (0 for an object with no points)."""
    if len(p_WO) == 0 or len(p_WF) == 0:
        return 0
    return int((cKDTree(p_WO).query(p_WF, distance_upper_bound=radius)[0] <= radius).sum())


def object_points(target: PointCloud, given_up: Sequence[np.ndarray], radius: float, most: int = 500) -> np.ndarray:
    """Returns what the failed-grip count per object keeps of a chosen object, shape (N, 3): at
    most ``most`` of its points (every k-th) and the given-up spots within twice ``radius`` (the
    give-up radius) of them: the target lacks the points within ``radius`` of those spots, where
    earlier grips on it failed."""
    p_WP = target.xyzs().T.astype(float)
    p_WP = p_WP[:: max(1, -(-len(p_WP) // most))]
    spots = np.array(given_up, dtype=float).reshape(-1, 3)
    if len(spots):
        spots = spots[cKDTree(p_WP).query(spots, distance_upper_bound=2 * radius)[0] <= 2 * radius]
    return np.concatenate([p_WP, spots])


def _top(target: PointCloud) -> tuple[float, float, float]:
    """Returns an object's highest point (m, rounded to a millimetre), as the trace names it."""
    return tuple(np.round(target.xyzs()[:, np.argmax(target.xyzs()[2])].astype(float), 3).tolist())


def default_reach(plant, approach_distance: float = 0.1) -> Reach:
    """Returns the reach check most arms use: the candidate in the finger-swapped form closest to
    the gripper now, with its pre-grasp and grasp both reachable by inverse kinematics.

    Args:
        plant: The arm's controller plant.
        approach_distance: The pre-grasp distance (m).
    """
    def reach(X_WG: RigidTransform, q: np.ndarray, X_now: RigidTransform) -> RigidTransform | None:
        X_WG = closest_equivalent_grasp(X_WG, X_now)
        pre = check_reachable(plant, backed_off(X_WG, approach_distance), q)
        return X_WG if pre and check_reachable(plant, X_WG, pre.q) else None
    return reach


class BinPicker:
    """Chooses one arm's grasps in a bin and keeps count of its failures (see the module doc).

    Args:
        arm: The arm's name (for the trace).
        params: The picking settings.
        rng: The grasp sampler's random generator.
        reach: The design's reach check (``default_reach`` for most).
        obstacles: Boxes no gripper may touch (the bin's walls, a virtual wall).
        gripper: The gripper shape the candidates are checked with (open fingers by default).
        prefer_object: The design's object preference (see ``free_first``).
        approach: The preferred approach direction for an object (default: straight down).
        admit: Which candidate poses X_WG, shape (M, 4, 4), the design admits (a vectorized check of
            its own bound, e.g. more of the arm against one obstacle); None: all.
        admit_off_wall: The design's check of a drag off a wall: (its poses, joints q now) -> (the
            poses it executes, e.g. turned half a turn about the approach, "") or (None, why not: its
            reach, its own bounds such as a geofence); None: no drag is made.
        press_toward: The point (e.g. the arm's base) a drag's press point leans toward
            (``off_wall_move``'s ``toward_W``); None: the top's middle.
        body_of: The design's view of an object beyond the part it may take: target -> (the
            whole object seen, "") or (it, why the arm does not take it); the grasp's lever is
            the whole's. None: each target is its own whole.
    """

    def __init__(self, arm: str, params: PickingParams, rng: np.random.Generator, reach: Reach,
                 obstacles: Sequence[Box] = (), gripper: GripperModel | None = None,
                 prefer_object: Callable[[PointCloud], float] | None = None,
                 approach: Callable[[PointCloud], np.ndarray] | None = None,
                 admit: Callable[[np.ndarray], np.ndarray] | None = None,
                 admit_off_wall: Callable[[tuple[RigidTransform, ...], np.ndarray],
                                          tuple[tuple[RigidTransform, ...] | None, str]] | None = None,
                 press_toward: np.ndarray | None = None,
                 body_of: Callable[[PointCloud], tuple[PointCloud, str]] | None = None):
        self.arm, self.params, self._rng, self._reach = arm, params, rng, reach
        self.body_of = body_of
        self.obstacles, self.gripper = tuple(obstacles), gripper or open_gripper()
        self.prefer_object, self.approach, self.admit = prefer_object, approach, admit
        self.admit_off_wall, self.press_toward = admit_off_wall, press_toward
        self.trace: list[Decision] = []

    def takeable(self, cloud: PointCloud, state: PickState) -> np.ndarray:
        """Returns which points of ``cloud`` lie farther than ``give_up_radius`` from every given-up spot."""
        p_WP = cloud.xyzs().T
        keep = np.ones(len(p_WP), dtype=bool)
        for spot in state.given_up:
            keep &= np.linalg.norm(p_WP - spot, axis=1) > self.params.give_up_radius
        return keep

    def choose(self, cloud: PointCloud, own: np.ndarray | None, q: np.ndarray, X_now: RigidTransform,
               t: float, state: PickState, prefer: Callable[[PointCloud], float] | None = None) -> PickChoice:
        """Searches the arm's objects for a reachable grasp, unless the pause is not over.

        Args:
            cloud: The bin's cloud (every object: grasps are checked against all of it).
            own: Which of its points the arm may take (None: all), before the given-up spots.
            q: The arm's joints now (the inverse kinematics seed).
            X_now: The gripper's pose now.
            t: Now (s).
            state: The picking state.
            prefer: This search's object preference (default: the constructor's).

        Returns:
            The choice, with the updated state.
        """
        if t < state.next_search_s:
            return PickChoice(None, None, None, "pausing between searches", False, 0, True, state)
        mine = self.takeable(cloud, state) & (own if own is not None else True)
        if mine.sum() < self.params.min_object_points:
            why = "none of its objects is left" + (f" but the {len(state.given_up)} it gave up on" if state.given_up else "")
            self._record(t, 0, (), "nothing left", state)
            return PickChoice(None, None, None, why, True, 0, False, state)
        objects = free_first(segment(subset(cloud, mine), self.params.creases), self.params.cover_radius,
                             prefer or self.prefer_object) or [subset(cloud, mine)]
        X_WG, target, grasp, tried, cost, costly = self._search(cloud, objects, q, X_now, state)
        if X_WG is not None:
            chosen = object_points(target, state.given_up, self.params.give_up_radius)
            state = dc.replace(state, searches=0, costly=None, chosen=chosen)
            self._record(t, len(objects), tried, "grasp", state, X_WG, cost)
            return PickChoice(X_WG, target, grasp, "", False, 0, False, state)
        why = tried[-1][1] if tried else "no object has enough points"
        state = dc.replace(state, searches=state.searches + 1, next_search_s=t + self.params.search_pause_s,
                           costly=costly)
        if state.searches < self.params.max_grasp_searches:
            self._record(t, len(objects), tried, "no grasp", state)
            return PickChoice(None, None, grasp, why, False, 0, False, state)
        move, tried = self._off_wall(objects, tried, q, state)
        if move is not None:
            state = dc.replace(state, searches=0, costly=None, dragged_at=(*state.dragged_at, move.p_WPress))
            self._record(t, len(objects), tried, "off the wall", state, RigidTransform(move.p_WPress))
            return PickChoice(None, None, grasp, why, False, 0, False, state, move)
        spots = tuple(spot for o in objects[: self.params.objects_per_search] for spot in self.spots(o))
        state = dc.replace(state, searches=0, costly=None, given_up=(*state.given_up, *spots))
        self._record(t, len(objects), tried, "gave up", state)
        return PickChoice(None, None, grasp, why, False, len(tried), False, state)

    def _off_wall(self, objects: list[PointCloud], tried: tuple, q: np.ndarray,
                  state: PickState) -> tuple[OffWallMove | None, tuple]:
        """Returns the first drag off a wall the design admits of an object tried that had no
        finger room, and ``tried`` with why each other such object was not dragged."""
        params = self.params.off_wall
        if params is None or self.admit_off_wall is None:
            return None, tried
        notes = list(tried)
        for k, (target, (top, why)) in enumerate(zip(objects, tried)):
            if why != NO_ROOM:
                continue
            move, reason = off_wall_move(target, self.obstacles, params, toward_W=self.press_toward)
            if move is not None:
                near = sum(np.linalg.norm(p - move.p_WPress) <= params.try_radius for p in state.dragged_at)
                reason = f"dragged {near} times near here" if near >= params.max_tries else ""
                if not reason:
                    poses, refused = self.admit_off_wall(move.poses, q)
                    move, reason = dc.replace(move, poses=poses or move.poses), refused if poses is None else ""
            if not reason:
                notes[k] = (top, f"{why}; dragged off the wall")
                return move, tuple(notes)
            notes[k] = (top, f"{why}; not dragged off the wall: {reason}")
        return None, tuple(notes)

    def spots(self, target: PointCloud) -> tuple[np.ndarray, ...]:
        """Returns spots that cover an object's points within ``give_up_radius`` (to give it up whole)."""
        return cover_spots(target.xyzs().T, self.params.give_up_radius)

    def _search(self, cloud: PointCloud, objects: list[PointCloud], q: np.ndarray, X_now: RigidTransform,
                state: PickState) -> tuple:
        """Tries the objects in order; returns (X_WG, target, grasp, tried, cost, None) for the first
        reachable grasp within ``max_cost`` (on the last search, the cheapest reachable one of any
        cost if none is, or ``state.costly`` if cheaper and it still holds: ``costly_taken``), or (None,
        None, the last selection, tried, None, the cheapest costly grasp found so far or None)."""
        params, tried, grasp = self.params, [], None
        own, own_at = None, None  # this search's cheapest costly grasp; (its pose as executed, its index in tried)
        last = state.searches + 1 >= params.max_grasp_searches
        for target in objects[: params.objects_per_search]:
            body, refused = self.body_of(target) if self.body_of else (target, "")
            if refused:
                tried.append((_top(target), refused))
                continue
            approach_W = self.approach(target) if self.approach else (0.0, 0.0, -1.0)
            grasp = select_grasp(cloud, self._rng, params.num_candidates * (1 + state.searches),
                                 obstacles=self.obstacles, approach_W=approach_W, prefer=params.prefer,
                                 gripper=self.gripper, target=target, params=params.grasp,
                                 body=None if body is target else body)
            X_WG, why, cost, X_candidate = (self._reachable(grasp, q, X_now, state) if grasp.found
                                            else (None, grasp.reason, None, None))
            if X_WG is not None and params.max_cost is not None and cost > params.max_cost:
                why = f"its cheapest reachable grasp costs {cost:.2f}, above {params.max_cost}"
                if own is None or cost < own.cost:
                    own, own_at = Costly(X_candidate, cost, target, grasp), (X_WG, len(tried))
                X_WG = None
            tried.append((_top(target), why or "grasp"))
            if X_WG is not None:
                return X_WG, target, grasp, tuple(tried), cost, None
        earlier = state.costly
        if last and earlier is not None and (own is None or earlier.cost < own.cost):
            if (X_WG := costly_taken(self, earlier, cloud, q, X_now, state)) is not None:
                tried.append((_top(earlier.target), f"taken: the last search, an earlier search's grasp of cost "
                                                    f"{earlier.cost:.2f}, still collision-free"))
                return X_WG, earlier.target, earlier.grasp, tuple(tried), earlier.cost, None
        if last and own is not None:
            X_WG, k = own_at
            tried[k] = (tried[k][0], f"{tried[k][1]}; taken: the last search, no cheaper one")
            return X_WG, own.target, own.grasp, tuple(tried), own.cost, None
        keep = earlier if own is None or (earlier is not None and earlier.cost <= own.cost) else own
        return None, None, grasp, tuple(tried), None, keep

    def _reachable(self, grasp: GraspResult, q: np.ndarray, X_now: RigidTransform,
                   state: PickState) -> tuple[RigidTransform | None, str, float | None, RigidTransform | None]:
        """Returns (the cheapest candidate the arm reaches as it executes it, "", its cost, the
        candidate) or (None, why, None, None): candidates like a failed grasp go last, those the
        design does not admit are left out."""
        costs = np.asarray(grasp.candidate_costs, dtype=float).copy()
        if self.admit is not None:
            costs[~np.asarray(self.admit(grasp.candidate_X_WG), dtype=bool)] = np.inf
            if not np.isfinite(costs).any():
                return None, f"the design admits none of the {len(costs)} collision-free grasps", None, None
        for index in range(len(costs)):
            X = RigidTransform(RotationMatrix(grasp.candidate_X_WG[index][:3, :3]), grasp.candidate_X_WG[index][:3, 3])
            if any(same_grasp(X, failed, p_GC=self.gripper.pad_center_G) for failed in state.failed_grasps):
                costs[index] += 1e6
        order = np.argsort(costs, kind="stable")[: self.params.reach_checks]
        order = order[np.isfinite(costs[order])]
        for index in order:
            X = grasp.candidate_X_WG[index]
            X_candidate = RigidTransform(RotationMatrix(X[:3, :3]), X[:3, 3])
            X_WG = self._reach(X_candidate, q, X_now)
            if X_WG is not None:
                return X_WG, "", float(grasp.candidate_costs[index]), X_candidate
        return None, f"none of the {len(order)} cheapest grasps is reachable", None, None

    def failed_grasp(self, state: PickState, X_WG: RigidTransform, p_WC: np.ndarray,
                     t: float, put_down: str = "") -> tuple[PickState, int, bool]:
        """Counts a grip that closed on nothing or slipped, and traces it ("grip failed", "put down"
        for a slipping object the design puts down, "spot given up" after ``max_attempts`` near
        the spot, or "object given up" after ``max_object_attempts`` on the object chosen last,
        with the pads' centre and the attempts).

        Args:
            state: The picking state.
            X_WG: The grasp that failed.
            p_WC: Where its pads closed (the pads' centre).
            t: Now (s): when the grip failed.
            put_down: Why the object is put down (the grip watch's reason), or "".

        Returns:
            (the new state, failed attempts near p_WC, True if the arm gave up on that spot or object).
        """
        p_WC = np.asarray(p_WC, dtype=float)
        state, attempts, on_object, spot, whole = counted_failure(state, X_WG, p_WC, self.params)
        at = tuple(np.round(p_WC, 3).tolist())
        note = (f"attempt {attempts} near this spot" + (f", {on_object} on its object" if len(state.chosen) else "")
                + (f"; put down: {put_down}" if put_down else ""))
        outcome = ("object given up" if whole else "spot given up" if spot else "put down" if put_down
                   else "grip failed")
        self._record(t, 0, ((at, note),), outcome, state, X_WG)
        return state, attempts, spot or whole

    def carried(self, state: PickState, X_WG: RigidTransform, p_WC: np.ndarray, t: float,
                opening_at_grip: float, opening: float, held: bool) -> None:
        """Traces a carry's end: "carried" if the fingers still hold the object, else "arrived
        empty", with how far (mm) they closed beyond their opening at the grip over the lift, the
        hold and the carry (the measure the grip watch's tolerance is checked against).

        Args:
            state: The picking state.
            X_WG: The grasp of the object carried.
            p_WC: Where its pads closed (the pads' centre).
            t: Now (s): the carry's end.
            opening_at_grip: The finger opening (m) when the close ended.
            opening: The finger opening (m) now.
            held: Whether the fingers still hold the object.
        """
        at = tuple(np.round(np.asarray(p_WC, dtype=float), 3).tolist())
        note = f"the fingers closed {1000 * (opening_at_grip - opening):.1f} mm beyond the grip ({opening_at_grip:.4f} to {opening:.4f} m)"
        self._record(t, 0, ((at, note),), "carried" if held else "arrived empty", state, X_WG)

    def _record(self, t: float, objects: int, tried: tuple, outcome: str, state: PickState,
                X_WG: RigidTransform | None = None, cost: float | None = None) -> None:
        """Appends one search to the trace."""
        grasp_at = tuple(np.round(X_WG.translation(), 3).tolist()) if X_WG is not None else None
        self.trace.append(Decision(round(t, 3), self.arm, objects, tried, outcome, grasp_at,
                                   None if cost is None else round(float(cost), 4), state.searches))

    def trace_records(self) -> list[dict]:
        """Returns the trace as plain dicts (for the trial's JSON record)."""
        return [dc.asdict(d) for d in self.trace]


def counted_failure(state: PickState, X_WG: RigidTransform, p_WC: np.ndarray,
                    params: PickingParams) -> tuple[PickState, int, int, bool, bool]:
    """Counts one failed grip in the picking state (``BinPicker.failed_grasp``).

    Args:
        state: The picking state.
        X_WG: The grasp that failed.
        p_WC: Where its pads closed (the pads' centre).
        params: ``max_attempts``, ``max_object_attempts``, ``give_up_radius``.

    Returns:
        (the new state, failed grips near p_WC, failed grips on the object chosen last, True if
        the spot is given up, True if the whole object is given up).
    """
    radius = params.give_up_radius
    failed = (*state.failed_at, p_WC)
    attempts = int(sum(np.linalg.norm(f - p_WC) <= radius for f in failed))
    on_object = failures_near(np.array([*state.failed_on, p_WC]), state.chosen, radius)
    state = dc.replace(state, failed_grasps=(*state.failed_grasps, X_WG), failed_at=failed,
                       failed_on=(*state.failed_on, p_WC))
    spot, whole = attempts >= params.max_attempts, on_object >= params.max_object_attempts
    if spot or whole:
        spots = (*cover_spots(state.chosen, radius), p_WC) if whole else (p_WC,)
        state = dc.replace(state, failed_at=tuple(f for f in failed if np.linalg.norm(f - p_WC) > radius),
                           given_up=(*state.given_up, *spots))
    return state, attempts, on_object, spot, whole


def costly_taken(picker: BinPicker, costly: Costly, cloud: PointCloud, q: np.ndarray, X_now: RigidTransform,
                 state: PickState) -> RigidTransform | None:
    """Returns an earlier search's costly grasp as the arm executes it, if it is still collision-free
    with its pads outside the new ``cloud`` (``still_feasible``), admitted by the design, unlike
    every failed grasp and reachable (the picker's own checks); else None."""
    X = costly.X_WG
    if not still_feasible(X, cloud, picker.gripper, picker.params.grasp, picker.obstacles):
        return None
    if picker.admit is not None and not bool(np.asarray(picker.admit(X.GetAsMatrix4()[None]))[0]):
        return None
    if any(same_grasp(X, failed, p_GC=picker.gripper.pad_center_G) for failed in state.failed_grasps):
        return None
    return picker._reach(X, q, X_now)

"""One arm's bin picking: choose a reachable grasp on one of its own objects, pick it, lift it.

Grasps are sampled on one own object at a time (the top of a pile first; in a shared bin the
objects the arm reaches best first) and checked against the whole cloud. Candidates like a grasp
that failed go last; after ``max_attempts`` failures near one spot that object is given up on. An
arm whose carries swing around its base (``Layout.swings``) only takes grasps within ``max_reach``
that it reaches from above with the elbow bent: at a far, nearly straight reach the differential
IK flips the elbow and cannot fold the arm again on the way to the bin behind it.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import PointCloud
from pydrake.systems.framework import Context

from bimanual.designs.single.layout import Layout
from bimanual.designs.single.modes import Mode, SingleArmMemory
from bimanual.designs.single.ownership import Ownership, object_colour
from bimanual.designs.single.params import SingleParams
from bimanual.designs.single.sensing import Senses
from bimanual.designs.single.stats import TrialLog
from bimanual.skills.controller import holds_object
from bimanual.skills.grasping import open_gripper, select_grasp, wsg_gripper_model
from bimanual.skills.motion import check_reachable
from bimanual.skills.perception import segment_objects, subset
from bimanual.skills.trajectories import WSG_CLOSED, WSG_OPEN, KeyframePlan, Move, backed_off, plan_moves, raised

ELBOW = 3  # index of the iiwa's elbow joint (joint 4) in an arm's positions


def rolled(X_WG: RigidTransform, angle: float, p_GC: np.ndarray) -> RigidTransform:
    """Returns X_WG turned by ``angle`` about its closing axis G_x through the point p_GC (the
    pads' centre): the pads touch the same points, the approach G_y tilts."""
    X_GC = RigidTransform(np.asarray(p_GC, dtype=float))
    return X_WG @ X_GC @ RigidTransform(RotationMatrix.MakeXRotation(angle), np.zeros(3)) @ X_GC.inverse()


def same_grasp(X_a: RigidTransform, X_b: RigidTransform, distance: float = 0.02, angle: float = 0.35) -> bool:
    """True if two gripper poses grasp alike: within ``distance`` (m) of each other and their
    closing axes G_x within ``angle`` (rad) of parallel (either way: the grip is symmetric)."""
    if np.linalg.norm(X_a.translation() - X_b.translation()) > distance:
        return False
    cosine = abs(float(X_a.rotation().matrix()[:, 0] @ X_b.rotation().matrix()[:, 0]))
    return cosine >= np.cos(angle)


def closed_on_object(wsg_state: np.ndarray, open_margin: float = 0.005) -> bool:
    """True if fingers told to close stopped on an object: apart (``holds_object``) but not still
    at the full opening (a finger jammed on a bin wall, or the object pushed away).

    Args:
        wsg_state: [opening, rate] of the gripper.
        open_margin: An opening within this of ``WSG_OPEN`` counts as not closed (m).
    """
    return holds_object(wsg_state) and float(wsg_state[0]) < WSG_OPEN - open_margin


@dc.dataclass(frozen=True)
class GraspSearch:
    """What one look at the source bin found.

    Attributes:
        X_now: The gripper's commanded pose when it looked.
        X_WG: The grasp chosen, or None.
        why: Why none was found ("" if one was).
        target: The grasped object's points, or None.
        nothing_left: Fewer own points than ``min_object_points``: the arm is done.
        searches: Fruitless searches in a row, this one included.
        exhausted: ``searches`` reached ``max_grasp_searches``.
    """

    X_now: RigidTransform
    X_WG: RigidTransform | None
    why: str
    target: PointCloud | None
    nothing_left: bool
    searches: int
    exhausted: bool


class Picker:
    """Chooses, plans and counts one arm's grasps.

    Args:
        layout: The layout.
        params: The design's settings.
        senses: What the controller reads.
        ownership: Which points are the arm's own.
        rng: The grasp sampler's random generator.
        log: Where failures and given-up objects are recorded.
    """

    def __init__(self, layout: Layout, params: SingleParams, senses: Senses, ownership: Ownership,
                 rng: np.random.Generator, log: TrialLog):
        self.layout, self.params, self.senses, self.ownership = layout, params, senses, ownership
        self._rng, self._log = rng, log

    def search(self, context: Context, memories: dict[str, SingleArmMemory], arm: str, t: float) -> GraspSearch:
        """Looks at the source bin and picks a reachable grasp on one of the arm's own objects;
        counts the search if it found none while own objects are left."""
        memory, own_params, pick = memories[arm], self.params.ownership, self.params.picking
        searches, shared = memory.searches, self._shares_with_busy_arm(arm, memories)
        with self._log.grasp_watch:
            cloud = self.senses.source_cloud(context, memory, arm)
            own = self.ownership.track_own(memory, cloud)
            if self.layout.facing:  # each arm works on its own side: beyond the fence is the other's
                own &= self.layout.side(arm) * self.layout.fence.signed_distance(cloud.xyzs().T) > -own_params.fence_reach
            X_now = self.senses.commanded(context, memory, arm, t)
            X_WG, why, target = None, "none of its objects is left in the source bin", None
            if memory.given_up:
                why += f" but the {len(memory.given_up)} it gave up on"
            if own.sum() >= own_params.min_object_points:
                X_WG, why, target = self._grasp_an_object(context, arm, cloud, subset(cloud, own), X_now, searches,
                                                          shared, memory.failed_grasps)
        nothing_left = X_WG is None and own.sum() < own_params.min_object_points
        if X_WG is not None:
            memory.searches = 0
        elif not nothing_left:
            memory.searches = searches + 1
        return GraspSearch(X_now, X_WG, why, target, nothing_left, memory.searches,
                           memory.searches >= pick.max_grasp_searches)

    def _shares_with_busy_arm(self, arm: str, memories: dict[str, SingleArmMemory]) -> bool:
        """True if another arm that is not done picks from the arm's source bin too."""
        return any(other != arm and memories[other].mode is not Mode.DONE
                   and self.layout.source[other].name == self.layout.source[arm].name for other in memories)

    def _grasp_an_object(self, context: Context, arm: str, cloud: PointCloud, own: PointCloud,
                         X_now: RigidTransform, searches: int, shared: bool,
                         failed: tuple[RigidTransform, ...]) -> tuple[RigidTransform | None, str, PointCloud | None]:
        """Tries the arm's own objects in ``_grasp_order``, more candidates after fruitless searches.

        Returns:
            (the grasp pose, "", the object's points) or (None, why none, None).
        """
        pick = self.params.picking
        objects = sorted(segment_objects(own), key=lambda o: self._grasp_order(arm, o, shared)) or [own]
        why = "no object has enough points"
        for target in objects[: pick.objects_per_search]:
            grasp = select_grasp(cloud, self._rng, pick.num_candidates * (1 + searches),
                                 obstacles=self.layout.source[arm].obstacles, prefer="middle",
                                 gripper=open_gripper(), target=target)
            X_WG, why = self._reachable_grasp(context, arm, grasp, X_now, failed)
            if X_WG is not None:
                return X_WG, "", target
        return None, why, None

    def _grasp_order(self, arm: str, target: PointCloud, shared: bool) -> tuple[bool, float]:
        """An object's sort key: the top of a pile first; in a shared bin first the objects whose
        centre is nearer the arm's base than the other's (the other arm takes the rest)."""
        p_WO = target.xyzs().T
        top = -float(p_WO[:, 2].max())
        if not shared:
            return False, top
        distance = {a: float(np.linalg.norm((p_WO.mean(axis=0) - p_WB)[:2])) for a, p_WB in self.layout.p_WB.items()}
        return distance[arm] > min(distance.values()), top

    def _reachable_grasp(self, context: Context, arm: str, grasp, X_now: RigidTransform,
                         failed: tuple[RigidTransform, ...]) -> tuple:
        """Returns (the cheapest grasp whose pose and pre-grasp IK reaches, "") or (None, why).

        Candidates like a failed grasp go last. An arm that reaches a candidate's spot but not its
        orientation tries it rolled about the closing axis by ``reach_rolls``. A swinging arm also
        must reach the poses above the grasp, all with the elbow bent by ``min_elbow_bend``.
        """
        if not grasp.found:
            return None, grasp.reason
        pick = self.params.picking
        costs = np.asarray(grasp.candidate_costs, dtype=float).copy()
        for index in range(len(costs)):  # a grasp like one that failed (slipped, closed on nothing) goes last
            if any(same_grasp(RigidTransform(grasp.candidate_X_WG[index]), X) for X in failed):
                costs[index] += 1e6
        order = np.argsort(costs, kind="stable")[: pick.reach_checks]
        q = self.senses.q(context, arm)
        swings = self.layout.swings(arm, self.params.layout.swing_angle)
        p_GC = open_gripper().pad_center_G
        for index in order:
            X_base = RigidTransform(grasp.candidate_X_WG[index])
            for roll in (0.0, *[sign * r for r in pick.reach_rolls for sign in (1.0, -1.0)]):
                X_WG = self.senses.wrist_centered(arm, rolled(X_base, roll, p_GC), X_now, q[-1])
                poses = [X_WG, backed_off(X_WG, 0.1)]
                if swings:
                    poses += [raised(X_WG, self.params.layout.survey_z), raised(X_WG, pick.lift_z)]
                    if np.linalg.norm((X_WG.translation() - self.layout.p_WB[arm])[:2]) > pick.max_reach:
                        continue
                reach = [check_reachable(self.senses.plants[arm], X, q) for X in poses]
                if all(reach) and (not swings or all(r.q[ELBOW] <= -pick.min_elbow_bend for r in reach)):
                    return X_WG, ""
                if swings or not reach[0] and reach[0].position_error > 0.01:
                    break  # rolls help an arm that reaches the spot but not the orientation
        return None, f"none of the {len(order)} cheapest grasps is reachable" + (
            f" from above with the elbow bent by {pick.min_elbow_bend} rad" if swings else "")

    def count_failed_grasp(self, arm: str, memory: SingleArmMemory, t: float) -> int:
        """Records a failed grasp at the arm's last grasp spot (its pads' centre); after
        ``max_attempts`` near one spot the arm gives up on that object. Returns the failed attempts
        near the spot."""
        radius = self.params.picking.give_up_radius
        spot = np.asarray(memory.grasp_at)
        if memory.grasp_X_WG is not None:
            memory.failed_grasps = (*memory.failed_grasps, memory.grasp_X_WG)
        failed = [*memory.failed_at, spot]
        memory.failed_at = tuple(failed)
        attempts = sum(np.linalg.norm(f - spot) <= radius for f in failed)
        if attempts >= self.params.picking.max_attempts:
            memory.failed_at = tuple(f for f in failed if np.linalg.norm(f - spot) > radius)
            memory.given_up = (*memory.given_up, spot)
            self._log.gave_up.append({"arm": arm, "at": np.round(spot, 3).tolist(), "t": round(t, 2)})
            self._log.fail("grasp failed")  # the spot and count are in gave_up
        return attempts

    def start_grasp(self, memory: SingleArmMemory, search: GraspSearch, t: float) -> KeyframePlan:
        """Remembers the grasp chosen and returns the plan above, down to it, and closing."""
        X_WG, X_now = search.X_WG, search.X_now
        memory.grasp_at = X_WG.multiply(wsg_gripper_model(0.0).pad_center_G)  # where the pads close, on the object
        memory.grasp_X_WG = X_WG
        memory.carried_colour = object_colour(search.target)
        return plan_moves(X_now, WSG_OPEN, t, [
            Move("above", raised(X_WG, max(self.params.layout.survey_z, X_now.translation()[2])), WSG_OPEN),
            Move("pre_grasp", backed_off(X_WG, 0.1), WSG_OPEN),
            Move("grasp", X_WG, WSG_OPEN),
            Move("close", X_WG, WSG_CLOSED, hold=0.6),
        ], max_angular_speed=self.params.planning.max_angular_speed)

    def lift(self, context: Context, arm: str, X_grasp: RigidTransform, t: float) -> KeyframePlan:
        """Returns the plan that lifts the object straight up and holds it at the survey pose."""
        X_lift = raised(X_grasp, self.params.picking.lift_z)
        X_hold = self.senses.wrist_centered(arm, self.layout.survey[arm], X_lift, self.senses.q(context, arm)[-1])
        return plan_moves(X_grasp, WSG_CLOSED, t, [Move("lift", X_lift, WSG_CLOSED), Move("hold", X_hold, WSG_CLOSED)],
                          max_speed=self.params.picking.lift_speed)

    def back_off(self, X_grasp: RigidTransform, t: float) -> KeyframePlan:
        """Returns the plan that opens at an empty grasp and rises to the survey height."""
        return plan_moves(X_grasp, WSG_CLOSED, t, [
            Move("open", X_grasp, WSG_OPEN, hold=0.4),
            Move("back_off", raised(X_grasp, self.params.layout.survey_z), WSG_OPEN)])

    def open_after_slip(self, X_now: RigidTransform, t: float) -> KeyframePlan:
        """Returns the plan that opens where the lift ended and lets a slipped object settle."""
        return plan_moves(X_now, WSG_CLOSED, t, [Move("open", X_now, WSG_OPEN, hold=self.params.picking.slip_settle_s)])

    def pause(self, X_now: RigidTransform, t: float) -> KeyframePlan:
        """Returns the plan that stands open after a fruitless search, letting the objects settle."""
        return plan_moves(X_now, WSG_OPEN, t, [Move("pause", X_now, WSG_OPEN, hold=self.params.picking.search_pause_s)])

    def park(self, context: Context, memory: SingleArmMemory, arm: str, t: float) -> KeyframePlan:
        """Returns the plan to the park pose (while the other arm picks first from a shared bin)."""
        X_now = self.senses.commanded(context, memory, arm, t)
        X_park = self.senses.wrist_centered(arm, self.layout.park[arm], X_now, self.senses.q(context, arm)[-1])
        return plan_moves(X_now, WSG_OPEN, t, [Move("park", X_park, WSG_OPEN)],
                          max_angular_speed=self.params.planning.max_angular_speed)

"""One arm's bin picking in the single controller, on the shared skill (``skills.bin_picking``).

The skill chooses: the arm's own objects (``Ownership``) in picking order (uncovered first, then,
in a shared bin, the objects nearer its own base, then the top of a pile), grasps checked against
the whole cloud, candidates like a failed grasp last, objects with only costly grasps (``max_cost``:
off their centre of mass, they turn in the pads and fall in the carry) after the others, a pause
between fruitless searches, and giving up on a spot after ``max_attempts`` failures and on the
object after ``max_object_attempts``. This module adds what is the single
controller's own: the reach check (the wrist turned to the middle of joint 7's range; rolls
about the closing axis for an arm that reaches the spot but not the orientation; an arm whose
carries swing around its base (``Layout.swings``) only takes grasps within ``max_reach`` that it
reaches from above with the elbow bent: at a far, nearly straight reach the differential IK flips
the elbow and cannot fold the arm again on the way to the bin behind it), the approach of such an
arm (straight down near its base; leaning out, away from the base, for an object farther than
``max_reach``, by the tilt that brings the gripper body back within it: the wrist stays nearer the
base and the elbow bent) and the pick's plans. Rolls about the closing axis of a swinging arm turn
the approach the same way, out from the base. In a shared bin the skill may drag an object off a
wall (``skills.off_wall``) before giving it up, pressing it nearer the arm's base than its top's
middle; the arm admits a drag whose poses its joints reach (for an arm whose carries swing: with
the elbow bent; no radius, as the drag is not carried around the base) and runs it as a recovery.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud
from pydrake.systems.framework import Context

from bimanual.designs.single.layout import Layout
from bimanual.designs.single.modes import Mode, SingleArmMemory
from bimanual.designs.single.ownership import Ownership, object_colour
from bimanual.designs.single.params import SingleParams
from bimanual.designs.single.sensing import Senses
from bimanual.designs.single.stats import TrialLog
from bimanual.skills.bin_picking import BinPicker, PickChoice, rolled
from bimanual.skills.grasping import ExtentParams, flipped_grasp, open_gripper, wsg_gripper_model
from bimanual.skills.off_wall import OffWallMove, OffWallParams, drag_plan, reach_refusal
from bimanual.skills.motion import check_reachable
from bimanual.skills.trajectories import WSG_CLOSED, WSG_OPEN, KeyframePlan, Move, backed_off, plan_moves, raised

ELBOW = 3  # index of the iiwa's elbow joint (joint 4) in an arm's positions


@dc.dataclass(frozen=True)
class GraspSearch:
    """What one look at the source bin found: the skill's choice and where the gripper was.

    Attributes:
        X_now: The gripper's commanded pose when it looked.
        choice: The picking skill's choice.
    """

    X_now: RigidTransform
    choice: PickChoice

    @property
    def X_WG(self) -> RigidTransform | None:
        """The grasp chosen, or None."""
        return self.choice.X_WG

    @property
    def why(self) -> str:
        """Why none was chosen ("" if one was)."""
        return self.choice.why

    @property
    def target(self) -> PointCloud | None:
        """The chosen object's points."""
        return self.choice.target

    @property
    def nothing_left(self) -> bool:
        """No own object is left: the arm is done."""
        return self.choice.nothing_left

    @property
    def searches(self) -> int:
        """Fruitless searches in a row, this one included."""
        return self.choice.state.searches

    @property
    def gave_up(self) -> int:
        """Objects given up on by this search (the last of ``max_grasp_searches`` fruitless ones)."""
        return self.choice.gave_up

    @property
    def off_wall(self) -> OffWallMove | None:
        """The drag off a wall the skill chose instead of giving an object up, or None."""
        return self.choice.off_wall

    @property
    def waiting(self) -> bool:
        """No search ran: the pause after a fruitless one is not over."""
        return self.choice.waiting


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
        self._log = log
        # The arm's table pauses after a fruitless search (``pause``: it stands open, RECOVER), so
        # the skill itself does not wait again.
        skill = dc.replace(params.picking.bin, min_object_points=params.ownership.min_object_points, search_pause_s=0.0)
        # A shared bin holds a pile against its walls: grasps there also close along the walls
        # (``grasping.ExtentParams``), objects against them are dragged off (``off_wall``); its
        # cloud reaches above them (``Senses``, ``headroom``).
        piled = dc.replace(skill, grasp=dc.replace(skill.grasp, extent=skill.grasp.extent or ExtentParams()),
                           off_wall=skill.off_wall or OffWallParams())
        self._off_wall = piled.off_wall
        self.skills = {arm: BinPicker(arm, piled if layout.shares(arm) else skill, rng, self._reach_check(arm),
                                      layout.source[arm].obstacles, approach=self._approach(arm),
                                      admit_off_wall=self._admit_off_wall(arm) if layout.shares(arm) else None,
                                      press_toward=layout.p_WB[arm])
                       for arm in layout.source}

    def search(self, context: Context, memories: dict[str, SingleArmMemory], arm: str, t: float) -> GraspSearch:
        """Looks at the source bin and lets the skill choose a reachable grasp on one of the arm's own objects."""
        memory, own_params = memories[arm], self.params.ownership
        X_now = self.senses.commanded(context, memory, arm, t)
        if t < memory.picking.next_search_s:
            return GraspSearch(X_now, self.skills[arm].choose(PointCloud(), None, None, X_now, t, memory.picking))
        shared = self._shares_with_busy_arm(arm, memories)
        with self._log.grasp_watch:
            cloud = self.senses.source_cloud(context, memory, arm)
            own = self.ownership.track_own(memory, cloud)
            if self.layout.facing:  # each arm works on its own side: beyond the fence is the other's
                own &= self.layout.side(arm) * self.layout.fence.signed_distance(cloud.xyzs().T) > -own_params.fence_reach
            prefer = (lambda target: self._nearer_other(arm, target)) if shared else None
            choice = self.skills[arm].choose(cloud, own, self.senses.q(context, arm), X_now, t, memory.picking, prefer)
        memory.picking = choice.state
        return GraspSearch(X_now, choice)

    def _shares_with_busy_arm(self, arm: str, memories: dict[str, SingleArmMemory]) -> bool:
        """True if another arm that is not done picks from the arm's source bin too."""
        return any(other != arm and memories[other].mode is not Mode.DONE
                   and self.layout.source[other].name == self.layout.source[arm].name for other in memories)

    def _nearer_other(self, arm: str, target: PointCloud) -> float:
        """1 if the object's centre is nearer another arm's base than this one's (the other arm takes it), else 0."""
        p_WO = target.xyzs().T.mean(axis=0)
        distance = {a: float(np.linalg.norm((p_WO - p_WB)[:2])) for a, p_WB in self.layout.p_WB.items()}
        return float(distance[arm] > min(distance.values()))

    def _approach(self, arm: str):
        """Returns the arm's approach direction per object for the skill (see the module doc), or
        None (straight down) for an arm whose carries do not swing."""
        if not self.layout.swings(arm, self.params.layout.swing_angle):
            return None
        pick, p_WB = self.params.picking, self.layout.p_WB[arm]
        depth = float(open_gripper().pad_center_G[1])  # the pads' centre lies this far along G_y from the body

        def approach(target: PointCloud) -> np.ndarray:
            out = target.xyzs().T.mean(axis=0)[:2] - p_WB[:2]
            distance = float(np.linalg.norm(out))
            tilt = np.arcsin(np.clip((distance - pick.max_reach + pick.reach_margin) / depth, 0.0, np.sin(pick.max_tilt)))
            return np.array([*(np.sin(tilt) * out / max(distance, 1e-9)), -np.cos(tilt)])
        return approach

    def _rolls(self, arm: str, X_base: RigidTransform, p_GC: np.ndarray, swings: bool) -> list[float]:
        """Returns the rolls about the closing axis to try, 0 first: both ways, or for a swinging
        arm only the way that leans the approach out from its base."""
        rolls = self.params.picking.reach_rolls
        if not swings:
            return [0.0, *[sign * r for r in rolls for sign in (1.0, -1.0)]]
        out = X_base.multiply(p_GC)[:2] - self.layout.p_WB[arm][:2]
        lean = [float(rolled(X_base, sign * rolls[0], p_GC).rotation().matrix()[:2, 1] @ out) for sign in (1.0, -1.0)]
        sign = 1.0 if lean[0] >= lean[1] else -1.0
        return [0.0, *[sign * r for r in rolls]]

    def _reach_check(self, arm: str):
        """Returns the arm's reach check for the skill (see the module doc)."""
        pick = self.params.picking
        p_GC = open_gripper().pad_center_G
        swings = self.layout.swings(arm, self.params.layout.swing_angle)

        def reach(X_base: RigidTransform, q: np.ndarray, X_now: RigidTransform) -> RigidTransform | None:
            for roll in self._rolls(arm, X_base, p_GC, swings):
                X_WG = self.senses.wrist_centered(arm, rolled(X_base, roll, p_GC), X_now, q[-1])
                poses = [X_WG, backed_off(X_WG, pick.bin.approach_distance)]
                if swings:
                    poses += [raised(X_WG, self.params.layout.survey_z), raised(X_WG, pick.lift_z)]
                    if np.linalg.norm((X_WG.translation() - self.layout.p_WB[arm])[:2]) > pick.max_reach:
                        continue  # a roll that leans out further brings the body nearer the base
                first = check_reachable(self.senses.plants[arm], poses[0], q)
                if not first and first.position_error > 0.01:
                    return None  # rolls help an arm that reaches the spot but not the orientation
                results = [first] if not first else [first, *(check_reachable(self.senses.plants[arm], X, q) for X in poses[1:])]
                if all(results) and (not swings or all(r.q[ELBOW] <= -pick.min_elbow_bend for r in results)):
                    return X_WG
            return None
        return reach

    def _admit_off_wall(self, arm: str):
        """Returns the arm's check of a drag's poses, as given or else turned half a turn about the
        approach (the closed fingers press alike): each reached in turn by inverse kinematics; an
        arm whose carries swing reaches them with the elbow bent by ``min_elbow_bend``. No radius
        limits a drag: ``max_reach`` bounds what an arm carries around its base, and a drag ends
        with the arm rising open over the bin, so what it can do is what its joints reach."""
        pick = self.params.picking
        swings = self.layout.swings(arm, self.params.layout.swing_angle)
        bent = (lambda q: q[ELBOW] <= -pick.min_elbow_bend) if swings else None

        def admit(poses: tuple[RigidTransform, ...], q: np.ndarray):
            why = ""
            for candidate in (poses, tuple(flipped_grasp(X) for X in poses)):
                why = reach_refusal(self.senses.plants[arm], candidate, q, bent)
                if not why:
                    return candidate, ""
            return None, why
        return admit

    def drag_off_wall(self, search: GraspSearch, t: float) -> KeyframePlan:
        """Returns the plan of the skill's drag off a wall (``off_wall.drag_plan``), crossing the bin
        at the survey height."""
        return drag_plan(search.off_wall, search.X_now, t, self.params.layout.survey_z, self._off_wall,
                         self.params.planning.max_angular_speed)

    def count_failed_grasp(self, arm: str, memory: SingleArmMemory, t: float, put_down: str = "") -> int:
        """Records a failed grasp at the arm's last grasp spot (its pads' centre); after
        ``max_attempts`` near one spot (or ``max_object_attempts`` on the object) the arm gives up on
        that spot (or object). Returns the failed attempts
        near the spot. ``put_down``: why a slipping object is put down (the trace's reason)."""
        memory.picking, attempts, gave_up = self.skills[arm].failed_grasp(memory.picking, memory.grasp_X_WG,
                                                                          np.asarray(memory.grasp_at), t, put_down)
        if gave_up:
            self._log.gave_up.append({"arm": arm, "at": np.round(memory.grasp_at, 3).tolist(), "t": round(t, 2)})
            self._log.fail("grasp failed")  # the spot and count are in gave_up
        return attempts

    def record_carry(self, arm: str, memory: SingleArmMemory, t: float, opening: float, held: bool) -> None:
        """Traces the end of the arm's carry (``BinPicker.carried``): the finger ``opening`` (m)
        now and whether the fingers still hold the object; nothing if no grip was watched."""
        if memory.grip is not None and memory.grasp_X_WG is not None:
            self.skills[arm].carried(memory.picking, memory.grasp_X_WG, np.asarray(memory.grasp_at), t,
                                     memory.grip.opening, opening, held)

    def start_grasp(self, memory: SingleArmMemory, search: GraspSearch, t: float) -> KeyframePlan:
        """Remembers the grasp chosen and returns the plan above, down to it, and closing."""
        X_WG, X_now = search.X_WG, search.X_now
        memory.grasp_at = X_WG.multiply(wsg_gripper_model(0.0).pad_center_G)  # where the pads close, on the object
        memory.grasp_X_WG = X_WG
        memory.carried_colour = object_colour(search.target)
        return grasp_plan(X_now, X_WG, t, self.params)

    def lift(self, context: Context, arm: str, X_grasp: RigidTransform, t: float) -> KeyframePlan:
        """Returns the plan that lifts the object straight up and holds it at the survey pose."""
        X_lift = raised(X_grasp, self.params.picking.lift_z)
        X_hold = self.senses.wrist_centered(arm, self.layout.survey[arm], X_lift, self.senses.q(context, arm)[-1])
        return lift_plan(X_grasp, X_hold, t, self.params)

    def back_off(self, X_grasp: RigidTransform, t: float) -> KeyframePlan:
        """Returns the plan that opens at an empty grasp and rises to the survey height."""
        return plan_moves(X_grasp, WSG_CLOSED, t, [
            Move("open", X_grasp, WSG_OPEN, hold=0.4),
            Move("back_off", raised(X_grasp, self.params.layout.survey_z), WSG_OPEN)])

    def put_down(self, memory: SingleArmMemory, t: float) -> KeyframePlan:
        """Returns the plan that lowers a slipping object from where the gripper is commanded now
        to ``put_down_above`` over its grasp pose, at the lift speed, opens and rises to the survey height."""
        pick = self.params.picking
        X_now, X_grasp = memory.plan.pose_at(t), memory.grasp_X_WG
        X_low = raised(X_now, X_grasp.translation()[2] + pick.put_down_above)
        return plan_moves(X_now, WSG_CLOSED, t, [
            Move("put_down", X_low, WSG_CLOSED),
            Move("open", X_low, WSG_OPEN, hold=pick.slip_settle_s),
            Move("back_off", raised(X_low, self.params.layout.survey_z), WSG_OPEN)], max_speed=pick.lift_speed)

    def open_after_slip(self, X_now: RigidTransform, t: float) -> KeyframePlan:
        """Returns the plan that opens where the lift ended and lets a slipped object settle."""
        return plan_moves(X_now, WSG_CLOSED, t, [Move("open", X_now, WSG_OPEN, hold=self.params.picking.slip_settle_s)])

    def pause(self, X_now: RigidTransform, t: float) -> KeyframePlan:
        """Returns the plan that stands open after a fruitless search, letting the objects settle."""
        return plan_moves(X_now, WSG_OPEN, t, [Move("pause", X_now, WSG_OPEN, hold=self.params.picking.bin.search_pause_s)])

    def park(self, context: Context, memory: SingleArmMemory, arm: str, t: float) -> KeyframePlan:
        """Returns the plan to the park pose (while the other arm picks first from a shared bin)."""
        X_now = self.senses.commanded(context, memory, arm, t)
        X_park = self.senses.wrist_centered(arm, self.layout.park[arm], X_now, self.senses.q(context, arm)[-1])
        return plan_moves(X_now, WSG_OPEN, t, [Move("park", X_park, WSG_OPEN)],
                          max_angular_speed=self.params.planning.max_angular_speed)


def grasp_plan(X_now: RigidTransform, X_WG: RigidTransform, t: float, params: SingleParams) -> KeyframePlan:
    """Returns the plan from X_now to above the grasp X_WG (at the survey height at least), down to
    it along its approach axis, and closing the fingers on the object."""
    return plan_moves(X_now, WSG_OPEN, t, [
        Move("above", raised(X_WG, max(params.layout.survey_z, X_now.translation()[2])), WSG_OPEN),
        Move("pre_grasp", backed_off(X_WG, 0.1), WSG_OPEN),
        Move("grasp", X_WG, WSG_OPEN),
        Move("close", X_WG, WSG_CLOSED, hold=0.6),
    ], max_angular_speed=params.planning.max_angular_speed)


def lift_plan(X_grasp: RigidTransform, X_hold: RigidTransform, t: float, params: SingleParams) -> KeyframePlan:
    """Returns the plan that lifts a grasped object straight up to ``lift_z`` and then holds it at
    X_hold, at the lift speed (slow, so the object does not swing)."""
    X_lift = raised(X_grasp, params.picking.lift_z)
    return plan_moves(X_grasp, WSG_CLOSED, t, [Move("lift", X_lift, WSG_CLOSED), Move("hold", X_hold, WSG_CLOSED)],
                      max_speed=params.picking.lift_speed)

"""What a ``single_joint`` arm holds, as the planner's collision body: the extent its grasp saw.

``JointPicker`` is the single design's picker that also keeps, for every grasp it starts, the
chosen object's points in the gripper body frame as a box (``HeldObject.from_points``). The
planner then keeps the whole object apart from the other arm, not a ball at the pads: a cracker
box or a bottle sticks out of a 5 cm ball by 5-10 cm. The boxes are keyed by the grasp pose, which
the arm's memory (in the Context) holds while it carries, so the box read is always the one of the
grasp the memory names.

It also holds each chosen pick to ``pick_check``: a pick that would come too close to the other
arm waits (its search answers "waiting", the choice kept) until the other arm's move has cleared.
"""

from __future__ import annotations

import dataclasses as dc
import time

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context

from bimanual.designs.single.modes import Mode, SingleArmMemory
from bimanual.designs.single.picking import GraspSearch, Picker, grasp_plan
from bimanual.designs.single_joint.executed import ExecutedCheck
from bimanual.designs.single_joint.params import PickCheckParams
from bimanual.designs.single_joint.pick_check import admits, least_distance, plan_joint_pick, predicted_joints
from bimanual.designs.single_joint.plans import ArmKinematics, JointPathPlan
from bimanual.planning.joint_space import BimanualModel, HeldObject, JointSpaceParams
from bimanual.skills.grasping import open_gripper
from bimanual.skills.trajectories import KeyframePlan


class JointPicker(Picker):
    """The single design's picker that records each grasped object's box in the gripper frame.

    Args:
        *args: ``Picker``'s.
        padding_m: Added to the points' box on every side (m).
        fallback_radius_m: The ball at the pads that stands for an object whose grasp is unknown (m).
        model: The planning model the pick check measures on (None: no check).
        check: The pick check's settings.
        executed: Where a joint-space pick's executed check runs (``executed``; None: unchecked).
        planning: The joint-space planner's settings for a pick planned in joint space.
        floor_m: The least distance such a path from a close start is accepted at (m).

    Attributes:
        pick_checks: One record per pick checked: arm, time, least predicted and start distances,
            how long it waited, how it started ("cleared", "joint path", or "unchecked" after
            ``max_wait_s`` or with no joint path and nothing to wait for) and why.
        park_requests: The done arms that stand in the way of a pick no joint path avoids: the
            controller parks them (``SingleJointController.park_in_the_way``).
    """

    MOVING = frozenset({Mode.PICK, Mode.LIFT, Mode.RECOVER})
    """The other arm's modes in which its gripper plan (differential IK) still moves it: a pick that
    meets it waits for that move; against an arm standing still, waiting would not help."""

    def __init__(self, *args, padding_m: float = 0.01, fallback_radius_m: float = 0.05,
                 model: BimanualModel | None = None, check: PickCheckParams = PickCheckParams(),
                 executed: ExecutedCheck | None = None,
                 planning: JointSpaceParams = JointSpaceParams(), floor_m: float = 0.005):
        super().__init__(*args)
        self._padding_m, self._fallback_radius_m = padding_m, fallback_radius_m
        self._p_GC = np.asarray(open_gripper().pad_center_G, dtype=float)
        self._boxes: list[tuple[RigidTransform, HeldObject]] = []
        self._model, self._check, self._executed = model, check, executed
        self._planning, self._floor_m = planning, floor_m
        self._forward = {arm: ArmKinematics(plant) for arm, plant in self.senses.plants.items()}
        self._home = {} if model is None else model.arm_q(model.plant.GetDefaultPositions())  # diff IK's pull
        self._waiting: dict[str, _WaitingPick] = {}
        self._joint_picks: dict[str, tuple[RigidTransform, JointPathPlan]] = {}  # {arm: (its grasp, its joint pick)}
        self.pick_checks: list[dict] = []
        self.park_requests: set[str] = set()  # done arms in the way of a pick that no joint path avoids

    def search(self, context: Context, memories: dict[str, SingleArmMemory], arm: str, t: float) -> GraspSearch:
        """Searches for a grasp (``Picker.search``), or keeps the one that waits, and answers
        "waiting" while the chosen pick would come too close to the other arm (``pick_check``)."""
        waiting = self._waiting.get(arm)
        if waiting is not None and t < waiting.next_check_s:
            return waiting.answer
        search = waiting.search if waiting is not None else super().search(context, memories, arm, t)
        others = [other for other in memories if other != arm]
        if search.X_WG is None or self._model is None or not others:
            self._waiting.pop(arm, None)
            return search
        other = others[0]
        joints = waiting.joints if waiting is not None else predicted_joints(
            self.senses.plants[arm], grasp_plan(search.X_now, search.X_WG, t, self.params), self.senses.q(context, arm),
            t, self._check.step_s, self._home[arm])
        since = waiting.since_s if waiting is not None else t
        least, start, moving = self._distances(context, memories, arm, other, joints, t)
        record, waited = {"t": t, "least_m": least, "start_m": start, "waited_s": t - since}, t - since
        if admits(least, start, self._check):
            return self._admit(arm, search, record, "cleared")
        if moving and waited < self._check.max_wait_s:
            return self._wait(arm, search, joints, since, t, f"its pick would come {least:.3f} m to the {other} arm")
        cpu = time.process_time()
        plan, why = self._joint_pick(context, memories, arm, other, search, t)
        record["joint_pick_cpu_s"] = time.process_time() - cpu
        if plan is not None:
            self._joint_picks[arm] = (search.X_WG, plan)
            return self._admit(arm, search, record, "joint path")
        if memories[other].mode is Mode.DONE and waited < self._check.max_wait_s:
            self.park_requests.add(other)
            return self._wait(arm, search, joints, since, t, f"waits for the done {other} arm to park ({why})")
        return self._admit(arm, search, record, "unchecked", why)

    def _wait(self, arm: str, search: GraspSearch, joints: list[np.ndarray], since: float, t: float,
              why: str) -> GraspSearch:
        """Keeps a pick waiting (its search answers "waiting" until it is checked again)."""
        answer = GraspSearch(search.X_now, dc.replace(search.choice, X_WG=None, waiting=True, why=why))
        self._waiting[arm] = _WaitingPick(search, answer, joints, since, t + self._check.recheck_s)
        return answer

    def _admit(self, arm: str, search: GraspSearch, record: dict, outcome: str, why: str = "") -> GraspSearch:
        """Lets a pick start: forgets its wait and records the check's numbers, its outcome and why."""
        self._waiting.pop(arm, None)
        self.pick_checks.append({"arm": arm, **{k: round(v, 4) for k, v in record.items()}, "outcome": outcome,
                                 "why": why})
        return search

    def _joint_pick(self, context: Context, memories: dict[str, SingleArmMemory], arm: str, other: str,
                    search: GraspSearch, t: float) -> tuple[JointPathPlan | None, str]:
        """Plans the pick in joint space with the other arm held where it stands (``plan_joint_pick``)."""
        q_now = {a: self.senses.q(context, a) for a in (arm, other)}
        before = dict(self._model.held)
        self._model.hold(self._held_by(memories, other))
        try:
            return plan_joint_pick(self._model, self._planning, self.senses.plants[arm], self._forward[arm], arm, q_now,
                                   grasp_plan(search.X_now, search.X_WG, t, self.params), t,
                                   self._check.descent_step_s, self._floor_m, self._home[arm])
        finally:
            self._model.hold(before)

    def _held_by(self, memories: dict[str, SingleArmMemory], other: str) -> dict[str, HeldObject]:
        """{other: its object's box} while it holds one (lifting or waiting to carry), else {}."""
        memory = memories[other]
        return {other: self.held_object(memory)} if memory.mode in (Mode.LIFT, Mode.WAIT_CARRY) else {}

    def _distances(self, context: Context, memories: dict[str, SingleArmMemory], arm: str, other: str,
                   joints: list[np.ndarray], t: float) -> tuple[float, float, bool]:
        """Returns the least distance of the pick's postures to the other arm's, the distance at
        their start (m), and whether the other arm still moves (by its gripper plan in a picking
        mode, or along a joint path) or is about to choose its next move (choosing, not waiting
        itself: of two arms choosing at once, the first to look waits for the other's choice)."""
        memory = memories[other]
        q_other = self.senses.q(context, other)
        moving = (memory.plan is not None and t < memory.plan.end_time
                  and (memory.mode in self.MOVING or isinstance(memory.plan, JointPathPlan)))
        moving |= memory.mode is Mode.CHOOSE and other not in self._waiting  # it decides next: wait for that
        follows = memory.plan is not None and t < memory.plan.end_time
        other_joints = (predicted_joints(self.senses.plants[other], memory.plan, q_other, t, self._check.step_s,
                                         self._home[other]) if follows else [q_other])
        held = self._held_by(memories, other)
        least = least_distance(self._model, arm, joints, other, other_joints, held)
        start = least_distance(self._model, arm, joints[:1], other, [q_other], held)
        return least, start, moving

    def start_grasp(self, memory: SingleArmMemory, search: GraspSearch, t: float) -> KeyframePlan:
        """Starts the grasp (``Picker.start_grasp``; the joint path ``search`` planned for it, if
        any) and records its object's box in the gripper frame."""
        plan = super().start_grasp(memory, search, t)
        for arm, (X_planned, joint_plan) in list(self._joint_picks.items()):
            if X_planned.IsNearlyEqualTo(search.X_WG, 1e-9):
                plan = joint_plan
                del self._joint_picks[arm]
                self._check_executed(arm, plan)
        if search.target is not None and search.target.size() > 0:
            self._boxes = [*self._boxes[-7:], (search.X_WG, held_box(search.X_WG, search.target.xyzs().T,
                                                                      self._padding_m, self._p_GC))]
        return plan

    def _check_executed(self, arm: str, plan: JointPathPlan) -> None:
        """Starts the executed check of a joint-space pick (arms only, the other arm standing),
        its entry written into the pick's ``pick_checks`` record."""
        if self._executed is None:
            return
        record = next((r for r in reversed(self.pick_checks) if r["arm"] == arm and r["outcome"] == "joint path"), None)
        record = record if record is not None else {"arm": arm}
        standing = tuple(other for other in self._home if other != arm)
        self._executed.start(record, self._model, {arm: plan}, plan.validated_m, arms_only=True, standing=standing)

    def held_object(self, memory: SingleArmMemory) -> HeldObject:
        """Returns the box of the object of the memory's grasp, or the fallback ball when no box was recorded."""
        X = memory.grasp_X_WG
        for X_WG, box in reversed(self._boxes):
            if X is not None and X.IsNearlyEqualTo(X_WG, 1e-9):
                return box
        return HeldObject.sphere(self._p_GC, self._fallback_radius_m)


@dc.dataclass(frozen=True)
class _WaitingPick:
    """A pick that waits: its search, the answer given meanwhile, its predicted joints, since when
    it waits and when it is checked again (s)."""

    search: GraspSearch
    answer: GraspSearch
    joints: list[np.ndarray]
    since_s: float
    next_check_s: float


def held_box(X_WG: RigidTransform, p_WO: np.ndarray, padding_m: float, p_GC: np.ndarray) -> HeldObject:
    """Returns the box around an object's world points in the frame of the gripper that grasps it at X_WG.

    Args:
        X_WG: The grasp's gripper body pose.
        p_WO: The object's points in world, shape (N, 3).
        padding_m: Added on every side (m).
        p_GC: The pads' centre in G (the box is cut to 15 cm around it).
    """
    p_GO = X_WG.inverse().multiply(np.asarray(p_WO, dtype=float).T).T
    return HeldObject.from_points(p_GO, padding_m, p_GC)

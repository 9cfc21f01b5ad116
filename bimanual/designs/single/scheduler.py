"""The joint transitions: both arms move on at once, on one jointly planned path.

They are taken when every arm stands still in a waiting mode (``WAITING_MODES``). Each row of a
``JointMove`` table says when it applies (a pure guard over the arms' modes) and which arms move
on to which mode; the scheduler takes the first row that applies and plans it:

* first, for every schedule, ``PARK``: a done arm away from its park pose goes there alone;
* ``together`` (the paper, unchecked): ``TOGETHER``, both arms carry at once, then return at once;
* ``one_at_a_time``: ``TURNS``, one arm at a time reaches into the other's bin while the other
  waits above its own;
* ``checked`` (the default): the first row of ``TOGETHER_FIRST`` that applies, planned with ``d``
  and then each larger ``retry_d``, taken if the whole-arm check predicts the links keep
  ``clearance`` apart along it (only the end effectors are planned, so the links can still meet);
  else the ``TURNS`` move.
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Callable

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context

from bimanual.designs.single.joint_plans import arm_plans, plan_joint
from bimanual.designs.single.layout import Layout
from bimanual.designs.single.modes import HOLDING_MODES, Mode, SingleArmMemory, hold_plan
from bimanual.designs.single.params import SingleParams
from bimanual.designs.single.placing import Placer
from bimanual.designs.single.sensing import Senses
from bimanual.designs.single.stats import TrialLog, plan_record
from bimanual.planning.clearance import ArmClearance
from bimanual.planning.recursive_planner import JointPlan, PlanningError
from bimanual.skills.state_machine import Transition
from bimanual.skills.trajectories import WSG_CLOSED, WSG_OPEN, pose_distance


def bins_in_use(mode: Mode, route: tuple[str, str]) -> set[str]:
    """Returns the bins an arm in ``mode`` works in or over (its route: (source, destination)).

    Picking, holding above the source and returning to it use the source; carrying, releasing
    and standing at the drop-off use the destination; waiting (``aside``, ``clear``), ``start``
    and ``done`` use none.
    """
    if mode in (Mode.CHOOSE, Mode.PICK, Mode.RECOVER, Mode.LIFT, Mode.WAIT_CARRY, Mode.RETURN):
        return {route[0]}
    if mode in (Mode.CARRY, Mode.RELEASE, Mode.WAIT_RETURN):
        return {route[1]}
    return set()


@dc.dataclass(frozen=True)
class JointView:
    """What the joint guards read: every arm's mode, the turn order, the routes, the unparked arms."""

    modes: dict[str, Mode]
    order: tuple[str, str]
    routes: dict[str, tuple[str, str]]
    unparked: tuple[str, ...] = ()

    @property
    def holding(self) -> list[str]:
        """The arms that stand still holding their objects, in turn order."""
        return [arm for arm in self.order if self.modes[arm] in HOLDING_MODES]

    @property
    def at_drop(self) -> list[str]:
        """The arms that stand at their drop-offs, in turn order."""
        return [arm for arm in self.order if self.modes[arm] is Mode.WAIT_RETURN]

    def all_in(self, *modes: Mode) -> bool:
        """True if every arm is in one of ``modes``."""
        return all(mode in modes for mode in self.modes.values())

    @property
    def own_sources(self) -> bool:
        """True if every arm has a source bin of its own."""
        return len({self.routes[arm][0] for arm in self.order}) == len(self.order)


@dc.dataclass(frozen=True)
class JointMove:
    """One row of a joint transition table.

    Attributes:
        kind: The joint plan's kind (``carry``, ``return``, ``clear``, ``park``).
        guard: Whether it applies (pure).
        moves: {arm: its next mode} for the arms that move on; the others stay put (done arms park).
        edges: The (from, to) mode pairs it takes, for the diagram.
        label: What the diagram prints.
    """

    kind: str
    guard: Callable[[JointView], bool]
    moves: Callable[[JointView], dict[str, Mode]]
    edges: tuple[tuple[Mode, Mode], ...]
    label: str


def _returns(view: JointView, moves: dict[str, Mode]) -> dict[str, Mode]:
    """``moves`` plus a return for each cleared arm whose source bin no other arm uses after them."""
    moves = dict(moves)
    for arm in view.order:
        if view.modes[arm] is not Mode.CLEAR:
            continue
        used = set().union(*(bins_in_use(moves.get(other, view.modes[other]), view.routes[other])
                             for other in view.order if other != arm))
        if view.routes[arm][0] not in used:
            moves[arm] = Mode.RETURN
    return moves


def _first_carries(view: JointView) -> dict[str, Mode]:
    """The first holding arm carries; the others holding above their bins wait aside."""
    holding = view.holding
    return {holding[0]: Mode.CARRY, **{arm: Mode.ASIDE for arm in holding[1:] if view.modes[arm] is Mode.WAIT_CARRY}}


def _all(mode: Mode, arms: Callable[[JointView], list[str]]) -> Callable[[JointView], dict[str, Mode]]:
    return lambda view: {arm: mode for arm in arms(view)}


_HOLDING = lambda view: view.holding  # noqa: E731
_AT_DROP = lambda view: view.at_drop  # noqa: E731

PARK = JointMove("park", lambda v: bool(v.unparked) and not v.all_in(Mode.DONE), lambda v: {},
                 ((Mode.DONE, Mode.DONE),), "a done arm parks alone")

TOGETHER = (
    JointMove("carry", lambda v: bool(v.holding) and v.all_in(Mode.WAIT_CARRY, Mode.DONE), _all(Mode.CARRY, _HOLDING),
              ((Mode.WAIT_CARRY, Mode.CARRY),), "all hold: carry at once"),
    JointMove("return", lambda v: bool(v.at_drop) and v.all_in(Mode.WAIT_RETURN, Mode.DONE),
              _all(Mode.RETURN, _AT_DROP), ((Mode.WAIT_RETURN, Mode.RETURN),), "all released: return at once"),
)

TURNS = (
    JointMove("clear", lambda v: bool(v.at_drop), _all(Mode.CLEAR, _AT_DROP),
              ((Mode.WAIT_RETURN, Mode.CLEAR),), "at the drop-off: clear out"),
    JointMove("carry", lambda v: bool(v.holding), lambda v: _returns(v, _first_carries(v)),
              ((Mode.WAIT_CARRY, Mode.CARRY), (Mode.ASIDE, Mode.CARRY), (Mode.WAIT_CARRY, Mode.ASIDE),
               (Mode.CLEAR, Mode.RETURN)), "first holder carries, others aside"),
    JointMove("return", lambda v: bool(_returns(v, {})), lambda v: _returns(v, {}),
              ((Mode.CLEAR, Mode.RETURN),), "source bin free: return"),
)

TOGETHER_FIRST = (
    JointMove("carry", lambda v: v.own_sources and len(v.holding) >= 2 and v.all_in(Mode.WAIT_CARRY, Mode.DONE),
              _all(Mode.CARRY, _HOLDING), ((Mode.WAIT_CARRY, Mode.CARRY),), "both hold: swap (if checked)"),
    JointMove("return", lambda v: v.own_sources and len(v.at_drop) >= 2 and v.all_in(Mode.WAIT_RETURN, Mode.DONE),
              _all(Mode.RETURN, _AT_DROP), ((Mode.WAIT_RETURN, Mode.RETURN),), "both released: return (if checked)"),
    JointMove("carry", lambda v: v.own_sources and bool(v.at_drop) and bool(v.holding),
              lambda v: {**_all(Mode.CLEAR, _AT_DROP)(v), **_first_carries(v)},
              ((Mode.WAIT_RETURN, Mode.CLEAR), (Mode.WAIT_CARRY, Mode.CARRY)), "clear out while the other carries"),
)

SCHEDULE_TABLES: dict[str, tuple[tuple[JointMove, ...], tuple[JointMove, ...]]] = {
    "together": (TOGETHER, ()),
    "one_at_a_time": (TURNS, ()),
    "checked": (TURNS, TOGETHER_FIRST),
}
"""{schedule: (the moves taken, the together moves tried first and checked)}."""


def first_move(table: tuple[JointMove, ...], view: JointView) -> JointMove | None:
    """Returns the first row of ``table`` whose guard holds, or None."""
    return next((row for row in table if row.guard(view)), None)


def next_joint_move(modes: dict[str, Mode], order: tuple[str, str], schedule: str,
                    routes: dict[str, tuple[str, str]]) -> tuple[str, dict[str, Mode]] | None:
    """Returns the move a schedule takes without checking (``checked`` falls back to it):
    (the joint plan's kind, {arm: its next mode}), or None."""
    view = JointView(modes, order, routes)
    row = first_move(SCHEDULE_TABLES[schedule][0], view)
    return None if row is None else (row.kind, row.moves(view))


def together_moves(modes: dict[str, Mode], order: tuple[str, str],
                   routes: dict[str, tuple[str, str]]) -> list[tuple[str, dict[str, Mode]]]:
    """Returns the together moves the ``checked`` schedule tries first (at most one)."""
    view = JointView(modes, order, routes)
    row = first_move(TOGETHER_FIRST, view)
    return [] if row is None else [(row.kind, row.moves(view))]


def joint_targets(layout: Layout, mode: Mode, schedule: str) -> dict[str, RigidTransform]:
    """Returns {arm: where it goes on entering ``mode``} (``carry``: the first drop-off spot).

    ``aside`` and ``clear``: the waiting pose above the arm's source bin (``Layout.wait``); with
    ``together`` (where these modes do not occur), the park pose.
    """
    waiting = layout.wait if schedule != "together" and layout.wait else layout.park
    return {Mode.CARRY: layout.drop, Mode.RETURN: layout.survey, Mode.ASIDE: waiting, Mode.CLEAR: waiting}[mode]


def joint_transitions(table: tuple[JointMove, ...]) -> tuple[Transition, ...]:
    """Returns a joint table's mode changes as ``Transition`` rows, one per (from, to) pair
    labelled with the joint plans that take it, to draw with an arm's table."""
    kinds: dict[tuple[Mode, Mode], list[str]] = {}
    for row in table:
        for edge in row.edges:
            kinds.setdefault(edge, [])
            if row.kind not in kinds[edge]:
                kinds[edge].append(row.kind)
    return tuple(Transition(source, lambda p: False, target, None, "joint " + "/".join(names))
                 for (source, target), names in kinds.items())


Planned = tuple[JointPlan, dict[str, float]]


class JointScheduler:
    """Takes the joint transitions: plans both arms' paths at once, checks them, starts them.

    Args:
        layout: The layout.
        params: The design's settings.
        senses: What the controller reads.
        placer: Where a carry ends (``Placer.drop_spot``).
        clearance: The whole-arm check; None: no check (``checked`` then takes turns).
        log: Where plans and failures are recorded.
        enter: The controller's ``enter(memory, arm, mode, t, plan, why)``.
    """

    def __init__(self, layout: Layout, params: SingleParams, senses: Senses, placer: Placer,
                 clearance: ArmClearance | None, log: TrialLog, enter):
        self.layout, self.params, self.senses, self.placer = layout, params, senses, placer
        self.clearance, self._log, self._enter = clearance, log, enter
        self._planning_error: PlanningError | None = None

    def view(self, context: Context, memories: dict[str, SingleArmMemory], t: float) -> JointView:
        """Returns what the joint guards read."""
        unparked = tuple(arm for arm, memory in memories.items() if memory.mode is Mode.DONE and np.linalg.norm(
            self.senses.commanded(context, memory, arm, t).translation() - self.layout.park[arm].translation()) > 0.01)
        return JointView({arm: m.mode for arm, m in memories.items()}, self.layout.order, self.layout.routes(), unparked)

    def step(self, context: Context, memories: dict[str, SingleArmMemory], t: float) -> None:
        """Takes the first joint move that applies (see the module docstring)."""
        view = self.view(context, memories, t)
        if PARK.guard(view) and self.park(context, memories, t):
            return
        taken, tried_first = SCHEDULE_TABLES[self.params.schedule]
        fallback = first_move(taken, view)
        if fallback is None:
            return
        rejected: list[dict] = []
        together = first_move(tried_first, view) if self.clearance is not None else None
        if together is not None and self._try_together(context, memories, t, together, view, rejected):
            return
        kind, moves, d = fallback.kind, fallback.moves(view), self.params.planning.d
        planned = self.plan_move(context, memories, t, moves, d)
        if planned is None:
            self._log.fail("planning failed")
            for arm, memory in memories.items():
                self._enter(memory, arm, Mode.DONE, t, hold_plan(memory, t), f"joint {kind} plan failed: {self._planning_error}")
            return
        self._start(memories, t, kind, moves, planned, d, self._check(context, planned, t), rejected)

    def park(self, context: Context, memories: dict[str, SingleArmMemory], t: float) -> bool:
        """Sends the done arms to their park poses while the others hold still; True if it started."""
        planned = self.plan_move(context, memories, t, {}, self.params.planning.d)
        if planned is None:
            return False
        self._start(memories, t, PARK.kind, {}, planned, self.params.planning.d, self._check(context, planned, t), [])
        return True

    def _try_together(self, context: Context, memories: dict[str, SingleArmMemory], t: float, row: JointMove,
                      view: JointView, rejected: list[dict]) -> bool:
        """Plans a together move with d, then each retry d; starts the first plan that passes the
        whole-arm check (True), recording in ``rejected`` those that failed it."""
        moves = row.moves(view)
        for d in (self.params.planning.d, *self.params.check.retry_d):
            planned = self.plan_move(context, memories, t, moves, d)
            if planned is None:
                continue
            check = self._check(context, planned, t)
            if check.min_distance_m >= self.params.check.clearance:
                self._start(memories, t, row.kind, moves, planned, d, check, rejected, together=True)
                return True
            rejected.append({"modes": {arm: mode.value for arm, mode in moves.items()}, "d": d,
                             "predicted_min_arm_distance_m": round(check.min_distance_m, 4)})
        return False

    def plan_move(self, context: Context, memories: dict[str, SingleArmMemory], t: float, moves: dict[str, Mode],
                  d: float) -> Planned | None:
        """Plans both arms' paths at once for a joint move; None if a QCQP step has no solution.

        Args:
            context: The controller's context.
            memories: Both arms' memories.
            t: Now (s).
            moves: {arm: its next mode} for the arms that move on; the others stay where they are
                (or go to their park pose, when done), in the same plan.
            d: The planned least end-effector distance (m).

        Returns:
            (the plan, {arm: its finger opening along it}) or None.
        """
        starts, ends, openings = self.move_ends(context, memories, t, moves)
        try:
            with self._log.plan_watch:
                plan = plan_joint(starts, ends, t, self.layout, self.params, d)
        except PlanningError as error:
            self._planning_error = error
            return None
        return plan, openings

    def move_ends(self, context: Context, memories: dict[str, SingleArmMemory], t: float, moves: dict[str, Mode]
                  ) -> tuple[dict[str, RigidTransform], dict[str, RigidTransform], dict[str, float]]:
        """Returns where a joint move starts and ends and how the fingers stand along it:
        ({arm: commanded pose now}, {arm: its end pose}, {arm: its finger opening}); see ``plan_move``."""
        starts = {arm: self.senses.commanded(context, memories[arm], arm, t) for arm in memories}
        ends, openings = {}, {}
        for arm, memory in memories.items():
            if arm in moves:
                ends[arm] = (self.placer.drop_spot(context, memories, arm) if moves[arm] is Mode.CARRY
                             else joint_targets(self.layout, moves[arm], self.params.schedule)[arm])
            else:
                ends[arm] = self.layout.park[arm] if memory.mode is Mode.DONE else starts[arm]
            ends[arm] = self.senses.wrist_centered(arm, ends[arm], starts[arm], self.senses.q(context, arm)[-1])
            holds = arm in moves and moves[arm] in (Mode.CARRY, Mode.ASIDE) or memory.mode in HOLDING_MODES
            openings[arm] = WSG_CLOSED if holds else WSG_OPEN
        return starts, ends, openings

    def _check(self, context: Context, planned: Planned, t: float):
        """Predicts the whole-arm distance along a planned joint move from both arms' measured
        joints (``ArmClearance.check``); None without a check."""
        if self.clearance is None:
            return None
        plan, openings = planned
        arms = tuple(openings)
        arm_plan = arm_plans(plan, self.layout.order, openings, "check")
        holding = frozenset(arm for arm in arms if openings[arm] == WSG_CLOSED)
        return self.clearance.check({arm: self.senses.q(context, arm) for arm in arms},
                                    {arm: arm_plan[arm].pose_at for arm in arms}, t, float(plan.times[-1]), holding)

    def _start(self, memories: dict[str, SingleArmMemory], t: float, kind: str, moves: dict[str, Mode],
               planned: Planned, d: float, check, rejected: list[dict], together: bool = False) -> None:
        """Starts a planned joint move and records it (``plan_record``, plus which arms move, the
        ``d`` it was planned with, the predicted whole-arm distance, whether it is a together move
        that passed the check and the together moves tried before it that failed the check)."""
        plan, openings = planned
        record = plan_record(plan, kind, self.params.planner, self._log.plan_watch.durations[-1])
        record["moving"] = [arm for arm, poses in zip(self.layout.order, (plan.poses1, plan.poses2))
                            if pose_distance(poses[0], poses[-1])[0] > 1e-3]
        record["d_m"] = d
        record["modes"] = {arm: mode.value for arm, mode in moves.items()}
        if check is not None:
            record["predicted_min_arm_distance_m"] = round(check.min_distance_m, 4)
            record["check_compute_s"] = round(check.compute_s, 4)
        record["together"] = together
        record["rejected"] = rejected
        self._log.plans.append(record)
        for arm, arm_plan in arm_plans(plan, self.layout.order, openings, kind).items():
            why = f"joint {kind} plan, {len(plan.times)} key frames, {plan.times[-1] - t:.2f} s"
            if together:
                why += f" (together: predicted arm distance {check.min_distance_m:.3f} m)"
            elif rejected:
                why += f" (taking turns: together, the arms would come {rejected[-1]['predicted_min_arm_distance_m']:.3f} m close)"
            self._enter(memories[arm], arm, moves.get(arm, memories[arm].mode), t, arm_plan, why)

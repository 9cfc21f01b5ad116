"""The safety stop: an arm that cannot follow its plan stops both arms where they stand.

An arm whose carries swing around its base (``Layout.swings``, ``shared_bin``) cannot follow a far,
nearly straight reach: its differential IK flips the elbow and stalls. Its links are then not where
the joint plans assume, so the other arm must not move on. ``SAFETY`` is checked for every arm
before the arms' own transitions: an arm lagging its command by more than ``stall_tolerance`` on its
way to a grasp gives that grasp up and chooses again; in any other mode it stops both arms
(failure ``unreachable``). An arm that ends a lift or a carry more than ``arrival_tolerance`` from
its target stops both arms too (``OFF_TARGET``, rows of the arm's own table).
"""

from __future__ import annotations

from bimanual.designs.single.modes import Mode, hold_plan
from bimanual.designs.single.percepts import ArmPercepts
from bimanual.skills.state_machine import Transition
from bimanual.skills.trajectories import WSG_OPEN, Move, plan_moves


def give_up_approach(p: ArmPercepts) -> None:
    """Counts the grasp as failed and holds where the arm is."""
    p.controller.picker.count_failed_grasp(p.arm, p.memory, p.t)
    p.plan = plan_moves(p.X_WG, WSG_OPEN, p.t, [Move("hold", p.X_WG, WSG_OPEN, hold=0.4)])
    p.why = f"lags its grasp approach by {p.lag_m:.3f} m"


def stop_both(p: ArmPercepts) -> None:
    """Stops every arm where it stands, its fingers as they are, for good (failure ``unreachable``)."""
    controller, t = p.controller, p.t
    controller.log.fail("unreachable")
    p.why = f"{p.arm} lags its command by {p.lag_m:.3f} m: both stop"
    for arm, memory in p.memories.items():
        X_hold = p.X_WG if arm == p.arm else controller.senses.X_WG(p.context, arm)
        opening = memory.plan.opening_at(t) if memory.plan is not None else WSG_OPEN
        plan = plan_moves(X_hold, opening, t, [Move("stop", X_hold, opening, hold=0.4)])
        memory.stopped = True
        if arm == p.arm:
            p.plan = plan
        else:
            controller.enter(memory, arm, Mode.DONE, t, plan, why=p.why)


def stop_off_target(p: ArmPercepts) -> None:
    """Ends both arms' work, holding where they are commanded (failure ``unreachable``)."""
    controller, t = p.controller, p.t
    controller.log.fail("unreachable")
    p.why = f"{p.arm} ended its {p.memory.mode.value} plan {p.arrival_error_m:.3f} m from its target"
    for arm, memory in p.memories.items():
        if arm != p.arm:
            controller.enter(memory, arm, Mode.DONE, t, hold_plan(memory, t), why=p.why)
    p.plan = hold_plan(p.memory, t)


def _lagging(p: ArmPercepts) -> bool:
    return p.lagging


def _off_target(p: ArmPercepts) -> bool:
    return p.plan_done and not p.arrived


SAFETY = (
    Transition(Mode.PICK, _lagging, Mode.RECOVER, give_up_approach, "lags its grasp approach"),
    *(Transition(mode, _lagging, Mode.DONE, stop_both, "lags its command: both stop")
      for mode in Mode if mode is not Mode.PICK),
)
"""Checked for every arm, in turn order of ``arms``, before any arm's own transitions."""

OFF_TARGET = tuple(Transition(mode, _off_target, Mode.DONE, stop_off_target, "ended off target: both stop")
                   for mode in (Mode.LIFT, Mode.CARRY))
"""The first rows of a lift's and a carry's ways out (in the arm's own table)."""

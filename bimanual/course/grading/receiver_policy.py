"""A RECEIVER whose next mode is a policy's choice: the harness of exercise E10.

The policy is a function ``policy(mode, percepts) -> next mode`` of plain values: the RECEIVER's mode
name (``ReceiverMode`` values) and a dict of numbers and booleans (``percept_values``, with the
controller's settings, ``policy_settings``). ``PolicyReceiver`` is the library's signaling controller
for everything else: the GIVER's role, the RECEIVER's search for a hand-over grasp (its activity) and
the motions. When the policy names a next mode, it takes the RECEIVER table's row from the current
mode to that mode and runs its action (among rows into ``done``, the first whose guard holds).

``run_policy_trial(policy, seed)`` runs one seeded ``handover`` trial with it. A student runs it in a
notebook with a function of their own; the grader runs it in the scoring process with a policy that
asks the student's worker (plain values both ways), so the outcome is the simulation's, never the
student's.
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Callable
from typing import Any

import numpy as np
from pydrake.systems.framework import Context

from bimanual.designs.signaling.arm_controller import HandoverArmController
from bimanual.designs.signaling.design import SignalingParams
from bimanual.designs.signaling.memory import HandoverMemory
from bimanual.designs.signaling.modes import RECEIVER, GiverMode, ReceiverMode, role_of
from bimanual.designs.signaling.params import HandoverParams
from bimanual.designs.signaling.percepts import Percepts
from bimanual.designs.signaling.receiver import RECEIVER_ACTIVITIES, RECEIVER_TABLE, over_own_bin, pads_error
from bimanual.evaluation.results import TrialResult
from bimanual.evaluation.runner import run_trial
from bimanual.skills.state_machine import Transition

Policy = Callable[[str, dict], Any]
POLICY_ARM = "right"
"""The arm whose RECEIVER follows the policy (the ``handover`` task's receiver)."""
TRIAL_TIME_S = 45.0
"""Simulated seconds of a policy trial (a hand-over takes about 33 s)."""
NEXT_MODES = tuple(m.value for m in ReceiverMode) + (GiverMode.SETTLE.value,)
"""What a policy may answer: a RECEIVER mode, or ``settle`` (the GIVER's first mode, after a drop)."""


class PolicyError(Exception):
    """The policy's answer is not a mode, or names a transition the RECEIVER does not have."""


def policy_settings(params: HandoverParams) -> dict[str, float]:
    """The controller's settings a RECEIVER policy needs, by the names ``percept_values`` uses."""
    approach, grip, motion, channel = params.receiver.approach, params.receiver.grip, params.motion, params.channel
    return {
        "settle_s": params.settle_s, "transfers_total": params.transfers,
        "wait_in_position_s": channel.wait_in_position_s, "wait_retreat_s": channel.wait_retreat_s,
        "max_searches": motion.max_grasp_searches, "max_attempts": approach.max_attempts,
        "arrival_wait_s": motion.arrival_wait_s, "grasp_tolerance_m": approach.grasp_tolerance,
        "grasp_angle_tolerance_rad": approach.grasp_angle_tolerance, "still_rate_mps": grip.still_rate,
        "width_tolerance_m": grip.width_tolerance, "grip_settle_s": grip.settle_s,
    }


def percept_values(p: Percepts) -> dict[str, Any]:
    """What the RECEIVER senses in a step as plain values (after its mode's activity), and its settings.

    Keys: ``t``, ``in_mode_s``, ``plan_done``, ``past_plan_s`` (s since its plan ended; negative
    before), ``peer_in_position``, ``grasp_found`` and ``search_failed`` (this step's grasp search),
    ``searches`` (failed searches in a row), ``attempts`` (grasp attempts at this hand-over),
    ``pads_off_m`` and ``pads_turn_rad`` (how far its pads and gripper are from the chosen grasp; inf
    before one is chosen), ``opening_m`` and ``rate_mps`` (its fingers), ``holds``, ``touching_m`` and
    ``widest_m`` (the chosen grasp's expected finger stop), ``over_bin``, ``transfers`` (done), and
    ``policy_settings``'s keys.
    """
    memory, choice = p.memory, p.memory.receive
    off, turn = pads_error(p) if choice is not None else (np.inf, np.inf)
    return {
        "t": float(p.t), "in_mode_s": float(p.in_mode_s), "plan_done": bool(p.plan_done),
        "past_plan_s": float(p.past_plan_s if memory.plan is not None else p.t),
        "peer_in_position": bool(p.peer_in_position), "grasp_found": p.handover_grasp is not None,
        "search_failed": bool(p.search_failed), "searches": int(memory.searches),
        "attempts": int(memory.receive_attempts), "pads_off_m": float(off), "pads_turn_rad": float(turn),
        "opening_m": float(p.wsg[0]), "rate_mps": float(p.wsg[1]), "holds": bool(p.holds),
        "touching_m": float(choice.touching) if choice is not None else np.inf,
        "widest_m": float(choice.widest) if choice is not None else np.inf,
        "over_bin": bool(over_own_bin(p)), "transfers": int(memory.transfers),
        **policy_settings(p.params),
    }


def row_to(source: ReceiverMode, answer: Any, p: Percepts) -> Transition | None:
    """The RECEIVER's row from ``source`` to the mode the policy named (None: it stays).

    Raises:
        PolicyError: the answer is not a mode name, or the table has no row from ``source`` to it.
    """
    if type(answer) is not str or answer not in NEXT_MODES:
        shown = "None: the TODO is not done yet" if answer is None else repr(answer)[:60]
        raise PolicyError(f"in '{source.value}' the policy answered {shown}; expected one of {', '.join(NEXT_MODES)}")
    if answer == source.value:
        return None
    rows = [row for row in RECEIVER_TABLE if row.source is source and row.target.value == answer]
    if not rows:
        ways = sorted({row.target.value for row in RECEIVER_TABLE if row.source is source})
        raise PolicyError(f"the policy goes from '{source.value}' to '{answer}': the RECEIVER has no such "
                          f"transition (out of '{source.value}' it goes to {', '.join(ways)})")
    return next((row for row in rows if row.guard(p)), rows[0])


class PolicyReceiver(HandoverArmController):
    """The signaling controller, except that in the RECEIVER's role a policy chooses the next mode.

    Args:
        *args: ``HandoverArmController``'s.
        policy: ``policy(mode, percept_values) -> next mode name``.
        **kwargs: ``HandoverArmController``'s.
    """

    def __init__(self, *args, policy: Policy, **kwargs):
        super().__init__(*args, **kwargs)
        self.policy = policy
        self.modes: list[tuple[float, str]] = []     # (t, mode entered), as the policy chose them
        self.error: str | None = None

    def step(self, context: Context, memories: dict[str, HandoverMemory]) -> None:
        """Runs the GIVER's table, or the RECEIVER's activity and the policy's choice of a row."""
        memory = memories[self.arm_name]
        if role_of(memory.mode) != RECEIVER or self.error is not None:
            super().step(context, memories)
            return
        p = self.percepts(context, memory)
        for activity in RECEIVER_ACTIVITIES:
            if activity.mode is memory.mode:
                activity.run(p)
        try:
            row = row_to(memory.mode, self.policy(memory.mode.value, percept_values(p)), p)
        except PolicyError as error:
            self.error = str(error)
            raise
        if row is not None:
            if row.action is not None:
                row.action(p)
            self._take(memory, row, p)
            self.modes.append((round(p.t, 3), row.target.value))


@dc.dataclass(frozen=True)
class PolicyTrial:
    """One trial with a RECEIVER policy.

    Attributes:
        seed: The trial's seed.
        result: The simulation's result (None when the policy failed before it ended).
        modes: (t, mode) the RECEIVER entered.
        error: Why the trial stopped early (a wrong answer of the policy), or None.
    """

    seed: int
    result: TrialResult | None
    modes: list[tuple[float, str]]
    error: str | None

    @property
    def success(self) -> bool:
        return self.error is None and self.result is not None and self.result.success

    def describe(self) -> str:
        """One line: the outcome and the RECEIVER's modes."""
        path = " -> ".join(["start", *[m for _, m in self.modes]])
        outcome = "hand-over done" if self.success else (self.error or f"failed: {self.result.failure}")
        return f"seed {self.seed}: {outcome}; the RECEIVER went {path}"


def run_policy_trial(policy: Policy, seed: int, time_limit_s: float = TRIAL_TIME_S) -> PolicyTrial:
    """Runs one seeded ``handover`` trial of the signaling design with the right arm's RECEIVER policy.

    Args:
        policy: ``policy(mode, percepts) -> next mode`` (``percept_values`` says what it gets).
        seed: The trial's seed.
        time_limit_s: Simulated seconds at most.

    Returns:
        The trial: its result, the modes the RECEIVER entered, the policy's error if it made one.
    """
    made: list[PolicyReceiver] = []

    def controller(*args, **kwargs) -> PolicyReceiver:
        made.append(PolicyReceiver(*args, policy=policy, **kwargs))
        return made[-1]

    params = SignalingParams(controller_types=((POLICY_ARM, controller),))
    try:
        result = run_trial("signaling", "handover", seed, time_limit_s=time_limit_s, design_params=params)
    except PolicyError as error:
        return PolicyTrial(seed, None, made[-1].modes if made else [], str(error))
    return PolicyTrial(seed, result, made[-1].modes, None)

"""E10: a RECEIVER policy (``receiver_next(mode, percepts) -> next mode``) that completes real hand-overs.

Graded twice: on scripted situations, whose next mode follows from the controller's own table (which
transition is wrong), and by seeded ``handover`` trials simulated here, in the scoring process
(``bimanual.course.grading.receiver_policy``): every control step sends the RECEIVER's mode and
percepts to the student's worker and takes the mode it answers, so the outcome is the simulation's.
A trial's seed comes from ``SEEDS``, on which the library's own RECEIVER completes the hand-over, chosen
per student. ``$BIMANUAL_E10_TRIALS`` sets how many trials (``DEFAULT_TRIALS``); full marks take
``PASS_FRACTION`` of them.
"""

from __future__ import annotations

import math
import os

from bimanual.course.grading import Case, Forbidden, GradingError, Submission
from bimanual_grader.checks import expect, given

NAME = "receiver_next"
LIBRARY = Forbidden(
    ("bimanual.designs.signaling.receiver", "bimanual.designs.signaling.arm_controller",
     "bimanual.skills.state_machine", "bimanual.course.grading.receiver_policy"),
    frozenset({"RECEIVER_TABLE", "RECEIVER_ACTIVITIES", "GIVER_TABLE", "TABLES", "firm_grasp", "loose_grip",
               "at_grasp_pose", "missed_grasp_pose", "missed_on_last_attempt", "loose_on_last_attempt",
               "searches_used_up", "no_in_position", "giver_stays", "giver_clear", "lost_it", "above_bin",
               "not_above_bin", "dropped_after_last_transfer", "row_to", "fire", "PolicyReceiver"}))
TRIALS_ENV = "BIMANUAL_E10_TRIALS"
DEFAULT_TRIALS = 4
PASS_FRACTION = 0.75
TRIAL_WALL_S = 240.0
"""Wall time allowed per trial (a hand-over takes 25-30 s alone, 2-3 times that on a busy machine)."""
SEEDS = tuple(s for s in (*range(0, 140), *range(280, 357)) if s not in {19, 20, 82, 125, 307})
"""``handover`` seeds on which the library's RECEIVER completes the hand-over
(benchmarks/results/signaling_handover*.json: 212 of 217)."""


def trials() -> int:
    """How many trials a student gets (``$BIMANUAL_E10_TRIALS``, else ``DEFAULT_TRIALS``)."""
    text = os.environ.get(TRIALS_ENV, str(DEFAULT_TRIALS))
    try:
        count = int(text)
    except ValueError:
        raise GradingError(f"${TRIALS_ENV} = {text!r}: expected a whole number of trials >= 1") from None
    if count < 1:
        raise GradingError(f"${TRIALS_ENV} = {count}: expected a whole number of trials >= 1")
    return count


def base_percepts(**changes) -> dict:
    """Percepts in which nothing has happened yet, with the controller's settings, and ``changes``."""
    from bimanual.course.grading.receiver_policy import policy_settings
    from bimanual.designs.signaling.params import HandoverParams

    values = {"t": 5.0, "in_mode_s": 1.0, "plan_done": False, "past_plan_s": -1.0, "peer_in_position": False,
              "grasp_found": False, "search_failed": False, "searches": 0, "attempts": 0, "pads_off_m": 0.05,
              "pads_turn_rad": 0.3, "opening_m": 0.1, "rate_mps": 0.0, "holds": False, "touching_m": 0.05,
              "widest_m": 0.07, "over_bin": False, "transfers": 0, **policy_settings(HandoverParams())}
    unknown = set(changes) - set(values)
    if unknown:
        raise KeyError(f"unknown percepts {sorted(unknown)}")
    return {**values, **changes}


DONE_PLAN = {"plan_done": True, "past_plan_s": 0.1}
FIRM = {**DONE_PLAN, "rate_mps": 0.0, "holds": True, "opening_m": 0.052}
SITUATIONS = (
    # (mode, percepts that differ from base_percepts, the controller's next mode, what holds)
    ("start", {"t": 0.2}, "start", "the objects are still settling"),
    ("start", {"t": 0.6}, "to_wait", "the objects have settled"),
    ("to_wait", {}, "to_wait", "still moving to the waiting pose"),
    ("to_wait", DONE_PLAN, "wait_giver", "at the waiting pose"),
    ("wait_giver", {"in_mode_s": 3.0}, "wait_giver", "no in_position yet"),
    ("wait_giver", {"peer_in_position": True, "grasp_found": True}, "approach", "in_position, a grasp found"),
    ("wait_giver", {"in_mode_s": 200.0}, "done", "no in_position for longer than wait_in_position_s"),
    ("wait_giver", {"peer_in_position": True, "search_failed": True, "searches": 1}, "wait_giver",
     "one search found nothing"),
    ("wait_giver", {"peer_in_position": True, "search_failed": True, "searches": 99}, "done",
     "the searches are used up"),
    ("approach", {"plan_done": False, "pads_off_m": 0.001, "pads_turn_rad": 0.01}, "approach", "still approaching"),
    ("approach", {**DONE_PLAN, "pads_off_m": 0.005, "pads_turn_rad": 0.05}, "closing", "at the grasp pose"),
    ("approach", {**DONE_PLAN, "pads_off_m": 0.005, "pads_turn_rad": 0.3, "past_plan_s": 0.2}, "approach",
     "turned too far, still time to arrive"),
    ("approach", {**DONE_PLAN, "pads_off_m": 0.03, "past_plan_s": 10.0}, "regrasp", "missed the grasp pose"),
    ("approach", {**DONE_PLAN, "pads_off_m": 0.03, "past_plan_s": 10.0, "attempts": 2}, "done",
     "missed on the last attempt"),
    ("closing", {"rate_mps": -0.05}, "closing", "the fingers are closing"),
    ("closing", FIRM, "holding", "a firm grasp"),
    ("closing", {**FIRM, "opening_m": 0.02, "past_plan_s": 2.0}, "regrasp", "stopped far narrower than expected"),
    ("closing", {**FIRM, "opening_m": 0.09, "attempts": 2}, "done", "stopped wider than expected, last attempt"),
    ("closing", {**DONE_PLAN, "rate_mps": -0.05, "past_plan_s": 0.3}, "closing", "still closing after the plan"),
    ("regrasp", DONE_PLAN, "wait_giver", "backed off"),
    ("holding", {"peer_in_position": True, "holds": True}, "holding", "the giver still holds on"),
    ("holding", {"holds": True}, "deliver", "the giver let go and backed off"),
    ("holding", {"holds": False}, "done", "the object is lost"),
    ("holding", {"peer_in_position": True, "holds": True, "in_mode_s": 200.0}, "done", "the giver never retreats"),
    ("deliver", {}, "deliver", "on the way"),
    ("deliver", {**DONE_PLAN, "over_bin": True}, "drop", "above its bin"),
    ("deliver", {**DONE_PLAN, "past_plan_s": 10.0}, "done", "arrived, but not above its bin"),
    ("drop", DONE_PLAN, "done", "dropped, the last transfer"),
    ("drop", {**DONE_PLAN, "transfers_total": 2}, "settle", "dropped, one more transfer: now the GIVER"),
)


def decisions(sub: Submission) -> str | tuple[float, str]:
    """The policy's next mode in each scripted situation; partial credit, the first wrong ones named."""
    sub.forbid(NAME, LIBRARY, "the RECEIVER's transitions")
    wrong = []
    for mode, changes, want, what in SITUATIONS:
        got = given(sub.call(NAME, mode, base_percepts(**changes)), NAME)
        expect(isinstance(got, str), f"{NAME} must return a mode name, got {type(got).__name__} {str(got)[:40]}")
        if got != want:
            wrong.append(f"in '{mode}' when {what} ({', '.join(f'{k} = {v}' for k, v in changes.items()) or 'nothing else'})"
                         f" you go to '{got}', the controller to '{want}'")
    if wrong:
        right = len(SITUATIONS) - len(wrong)
        return right / len(SITUATIONS), (f"{right} of {len(SITUATIONS)} situations right: " + "; ".join(wrong[:3])
                                         + (f"; and {len(wrong) - 3} more" if len(wrong) > 3 else ""))
    return f"all {len(SITUATIONS)} situations"


def handovers(sub: Submission) -> str | tuple[float, str]:
    """Seeded hand-overs simulated here with the policy choosing the RECEIVER's modes: a success rate."""
    from bimanual.course.grading.receiver_policy import run_policy_trial

    sub.forbid(NAME, LIBRARY, "the RECEIVER's transitions")
    count = trials()
    seeds = [int(s) for s in sub.rng(10).choice(SEEDS, size=min(count, len(SEEDS)), replace=False)]
    needed = max(1, math.ceil(PASS_FRACTION * len(seeds)))
    done = []
    for seed in seeds:
        done.append(run_policy_trial(lambda mode, percepts: sub.call(NAME, mode, percepts), seed))
        if done[-1].error is not None:  # the policy answered something the RECEIVER cannot do
            break
    successes = sum(t.success for t in done)
    lines = "; ".join(t.describe() for t in done)
    message = f"{successes} of {len(seeds)} hand-overs ({needed} for full marks): {lines}"
    if done[-1].error is not None and len(done) < len(seeds):
        message += f" (the other {len(seeds) - len(done)} trials not run)"
    if successes >= needed:
        return message
    return min(1.0, successes / needed), message


def cases() -> list[Case]:
    return [
        Case("E10.1 the next mode in scripted situations", 3, decisions),
        Case("E10.2 seeded hand-overs with your RECEIVER", 7, handovers, TRIAL_WALL_S * trials()),
    ]


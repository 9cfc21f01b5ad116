"""The RECEIVER: waits near the zone, takes the object on ``in_position``, carries it to its bin.

Its moves to its waiting pose and to a pre-grasp follow straight lines in joint space
(``joint_path_poses``) to inverse-kinematics solutions, so its posture stays the one IK chose. It
closes only once its pads are at the grasp (closing short of it pushes the object), and holds
the grasp firm only once its fingers have stopped at the width the cloud showed between the
pads: much narrower, they caught an edge; much wider, the approaching finger turned the object
in the giver's grip. Holding, it raises ``grasped`` and waits for ``in_position`` to fall. Its
carry backs off along -G_y, swings about its base by joint 1 alone, then turns top-down over its
bin (its wrist stays above the walls, and the opened fingers let the object fall).

``RECEIVER_TABLE`` is its state machine. After its last transfer it is done; otherwise its drop
row enters the GIVER's ``settle``.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform

from bimanual.designs.signaling.arm import HandoverArm
from bimanual.designs.signaling.modes import GIVER, GiverMode, ReceiverMode
from bimanual.designs.signaling.percepts import Percepts, finish
from bimanual.designs.signaling.receiver_grasp import choose_handover_grasp
from bimanual.designs.signaling.workspace import down_pose_near, swing_waypoints
from bimanual.skills.grasping import closest_equivalent_grasp, wsg_gripper_model
from bimanual.skills.motion import check_reachable
from bimanual.skills.picking import least_travel_grasp
from bimanual.skills.state_machine import Activity, Transition
from bimanual.skills.trajectories import GRIP_DURATION, WSG_CLOSED, WSG_OPEN, Move, backed_off, raised


def pads_G() -> np.ndarray:
    """Returns the pads' centre in the gripper frame (read from the gripper model when first asked)."""
    return wsg_gripper_model(0.0).pad_center_G


# -- what it looks at and where it goes ---------------------------------------------------------


def look_for_a_handover_grasp(p: Percepts) -> None:
    """Activity of WAIT_GIVER: while ``in_position`` is up, every ``search_interval_s`` searches a
    fresh zone cloud for a grasp (``p.handover_grasp``) or counts a failed search."""
    memory = p.memory
    if not p.peer_in_position or p.t < memory.next_search:
        return
    choice = choose_handover_grasp(p)
    if choice is None:  # look again a little later: a swinging object looks different
        memory.searches += 1
        memory.next_search = p.t + p.params.receiver.approach.search_interval_s
        p.search_failed = True
        return
    p.handover_grasp = choice


def carry_joints(arm: HandoverArm, X_back: RigidTransform, X_swung: RigidTransform, X_over: RigidTransform,
                 q_now: np.ndarray) -> tuple[list[np.ndarray], RigidTransform] | None:
    """Returns the joint way points of the carry from the hand-over to above its bin and its final
    pose, or None without an IK solution.

    First the swing about its base, at the hand-over's height, by joint 1 alone with the rest of
    the posture kept (differential IK following the swing in task space drifts into postures it
    cannot leave); then a straight joint-space line to the top-down pose over the bin
    (``least_travel_grasp``). Where joint 1 would pass its limit, the joint-space line goes
    straight from the hand-over.
    """
    at_back = check_reachable(arm.plant, X_back, q_now)
    if not at_back:
        return None
    p_WB = arm.workspace.p_WB
    heading = lambda X: float(np.arctan2(*(X.multiply(pads_G()) - p_WB)[1::-1]))  # noqa: E731
    sweep = (heading(X_swung) - heading(X_back) + np.pi) % (2 * np.pi) - np.pi
    q_swung = at_back.q.copy()
    q_swung[0] += sweep
    lower, upper = arm.plant.GetPositionLowerLimits(), arm.plant.GetPositionUpperLimits()
    waypoints = [at_back.q, q_swung] if lower[0] <= q_swung[0] <= upper[0] else [at_back.q]
    over = least_travel_grasp(arm.plant, X_over, waypoints[-1], approach_distance=0.0)
    return None if over is None else ([*waypoints, over[1]], over[0])


def pads_error(p: Percepts) -> tuple[float, float]:
    """Returns how far its pads are from their grasp position (m) and its gripper from its grasp
    orientation (rad)."""
    X_WG = p.memory.receive.X_WG
    off = float(np.linalg.norm(p.X_WG.multiply(pads_G()) - X_WG.multiply(pads_G())))
    turn = p.X_WG.rotation().InvertAndCompose(X_WG.rotation()).ToAngleAxis().angle()
    return off, turn


def over_own_bin(p: Percepts) -> bool:
    """True if its pads are above its bin, at least 5 cm inside the walls."""
    bin_view = p.arm.workspace.own_bin
    p_RG = bin_view.X_WR.inverse().multiply(p.X_WG.multiply(pads_G()))
    return bool(np.all(np.abs(p_RG[:2] - np.asarray(bin_view.region.center)[:2])
                       <= 0.5 * np.asarray(bin_view.region.size)[:2] - 0.05))


# -- guards (pure) ------------------------------------------------------------------------------


def settled(p: Percepts) -> bool:
    return p.t >= p.params.settle_s


def plan_done(p: Percepts) -> bool:
    return p.plan_done


def no_in_position(p: Percepts) -> bool:
    return not p.peer_in_position and p.in_mode_s > p.params.channel.wait_in_position_s


def searches_used_up(p: Percepts) -> bool:
    return p.search_failed and p.memory.searches >= p.params.motion.max_grasp_searches


def grasp_found(p: Percepts) -> bool:
    return p.handover_grasp is not None


def last_attempt(p: Percepts) -> bool:
    return p.memory.receive_attempts + 1 >= p.params.receiver.approach.max_attempts


def at_grasp_pose(p: Percepts) -> bool:
    if not p.plan_done:
        return False
    off, turn = pads_error(p)
    approach = p.params.receiver.approach
    return off <= approach.grasp_tolerance and turn <= approach.grasp_angle_tolerance


def missed_grasp_pose(p: Percepts) -> bool:
    return p.plan_done and p.past_plan_s > p.params.motion.arrival_wait_s


def missed_on_last_attempt(p: Percepts) -> bool:
    return missed_grasp_pose(p) and last_attempt(p)


def firm_grasp(p: Percepts) -> bool:
    opening, rate = p.wsg[:2]
    memory, grip = p.memory, p.params.receiver.grip
    return (p.plan_done and abs(rate) <= grip.still_rate and p.holds
            and memory.receive.touching - grip.width_tolerance <= opening <= memory.receive.widest)


def loose_grip(p: Percepts) -> bool:
    """The fingers have stopped (or had ``settle_s`` to), short of a firm grasp (rows after ``firm_grasp``)."""
    grip = p.params.receiver.grip
    still_closing = abs(p.wsg[1]) > grip.still_rate and p.past_plan_s < grip.settle_s
    return p.plan_done and not still_closing


def loose_on_last_attempt(p: Percepts) -> bool:
    return loose_grip(p) and last_attempt(p)


def giver_stays(p: Percepts) -> bool:
    return p.peer_in_position and p.in_mode_s > p.params.channel.wait_retreat_s


def giver_clear(p: Percepts) -> bool:
    return not p.peer_in_position


def lost_it(p: Percepts) -> bool:
    return giver_clear(p) and not p.holds


def above_bin(p: Percepts) -> bool:
    return p.plan_done and over_own_bin(p)


def not_above_bin(p: Percepts) -> bool:
    return p.plan_done and p.past_plan_s > p.params.motion.arrival_wait_s


def dropped_after_last_transfer(p: Percepts) -> bool:
    return p.plan_done and p.memory.transfers + 1 >= p.params.transfers


# -- actions ------------------------------------------------------------------------------------


def go_to_wait(p: Percepts) -> None:
    """Plans the move to its waiting pose, along a joint-space line where IK reaches it."""
    ws = p.arm.workspace
    reach = least_travel_grasp(p.arm.plant, ws.X_WG_wait, p.q, approach_distance=0.0)
    if reach is None:  # no IK solution: let differential IK get as close as it can
        moves = [Move("wait_pose", closest_equivalent_grasp(ws.X_WG_wait, p.X_WG), WSG_OPEN)]
    else:  # along the joint-space line: the wait posture is the one IK chose
        moves = [*p.arm.joint_moves(p.q, reach[1], WSG_OPEN, "to_wait"), Move("wait_pose", reach[0], WSG_OPEN)]
    p.plan = p.arm.plan(p.X_WG, WSG_OPEN, p.t, moves)
    p.memory.receive_attempts = 0
    p.memory.searches = 0
    p.why = "objects settled"


def no_in_position_signal(p: Percepts) -> None:
    p.arm.fail("timeout", p.t)
    finish(p, f"no in_position signal in {p.params.channel.wait_in_position_s:.0f} s")


def give_up_search(p: Percepts) -> None:
    p.arm.fail("receiver grasp failed", p.t)
    finish(p, f"{p.memory.searches} hand-over grasp searches found nothing")


def start_approach(p: Percepts) -> None:
    """Plans the approach: a joint-space line to the pre-grasp, then slowly and straight to the grasp."""
    memory, choice, motion = p.memory, p.handover_grasp, p.params.motion
    memory.searches = 0
    X_WG = choice.X_WG
    p.plan = p.arm.plan(p.X_WG, WSG_OPEN, p.t, [
        *p.arm.joint_moves(p.q, choice.q_pre, WSG_OPEN, "to_pre_grasp"),
        Move("pre_grasp", backed_off(X_WG, motion.approach_distance), WSG_OPEN),
        Move("grasp", X_WG, WSG_OPEN, hold=motion.approach_distance / motion.approach_speed),
    ])
    memory.receive = choice
    p.why = f"hand-over grasp at {np.round(X_WG.translation(), 3)}"


def close(p: Percepts) -> None:
    X_WG = p.memory.receive.X_WG
    p.plan = p.arm.plan(X_WG, WSG_OPEN, p.t, [Move("close", X_WG, WSG_CLOSED, hold=GRIP_DURATION)])
    p.why = "at the grasp pose: close"


def _open_and_back_off(p: Percepts, why: str, give_up: bool) -> None:
    """Plans opening and backing off to grasp again from a fresh cloud, or to give up."""
    memory = p.memory
    memory.receive_attempts += 1
    back = backed_off(p.X_WG, p.params.motion.approach_distance)
    plan = p.arm.plan(p.X_WG, p.wsg[0], p.t, [Move("open", p.X_WG, WSG_OPEN, hold=GRIP_DURATION),
                                              Move("back_off", back, WSG_OPEN)])
    if give_up:
        p.arm.fail("receiver grasp failed", p.t)
        finish(p, f"{why} ({memory.receive_attempts} attempts)", plan=plan)
    else:
        p.plan, p.why = plan, f"{why} (attempt {memory.receive_attempts})"


def _missed(p: Percepts) -> str:
    off, turn = pads_error(p)
    return f"did not reach the grasp pose (pads {off * 100:.1f} cm, {np.rad2deg(turn):.0f} deg off)"


def _loose(p: Percepts) -> str:
    return (f"fingers at {p.wsg[0]:.3f} m, expected {p.memory.receive.touching:.3f} m "
            f"to {p.memory.receive.widest:.3f} m")


def retry_after_miss(p: Percepts) -> None:
    _open_and_back_off(p, _missed(p), give_up=False)


def give_up_after_miss(p: Percepts) -> None:
    _open_and_back_off(p, _missed(p), give_up=True)


def retry_after_loose_grip(p: Percepts) -> None:
    _open_and_back_off(p, _loose(p), give_up=False)


def give_up_after_loose_grip(p: Percepts) -> None:
    _open_and_back_off(p, _loose(p), give_up=True)


def raise_grasped(p: Percepts) -> None:
    p.why = f"holding, opening {p.wsg[0]:.3f} m: grasped = 1"


def giver_did_not_retreat(p: Percepts) -> None:
    p.arm.fail("timeout", p.t)
    finish(p, f"the giver did not retreat in {p.params.channel.wait_retreat_s:.0f} s", park=False)


def knocked_out(p: Percepts) -> None:
    p.arm.fail("knocked out while retreating", p.t)
    finish(p, "lost the object while the giver retreated")


def carry_to_bin(p: Percepts) -> None:
    """Plans the carry: back off, swing about its base by joint 1, then top-down over its bin."""
    arm, motion = p.arm, p.params.motion
    X_back = backed_off(p.X_WG, motion.approach_distance)
    swing = swing_waypoints(X_back, arm.workspace.p_WB, arm.workspace.own_bin.center_W(), pads_G())
    p_W_over = arm.workspace.own_bin.center_W() + [0.0, 0.0, motion.release_height + pads_G()[1]]
    X_over = down_pose_near(p_W_over, swing[-1])
    back = Move("back_off", X_back, WSG_CLOSED, hold=motion.approach_distance / motion.approach_speed)
    carry = carry_joints(arm, X_back, swing[-1], X_over, p.q)
    if carry is None:  # no IK solution: swing in task space and let differential IK follow
        p.plan = arm.plan(p.X_WG, WSG_CLOSED, p.t, [
            back, *[Move(f"swing_{i}", X, WSG_CLOSED) for i, X in enumerate(swing)],
            Move("over_bin", X_over, WSG_CLOSED)], carrying=True)
    else:
        waypoints, X_end = carry
        moves = [back]
        for i, (q_a, q_b) in enumerate(zip(waypoints[:-1], waypoints[1:])):
            moves += arm.joint_moves(q_a, q_b, WSG_CLOSED, f"carry{i}", p.params.receiver.carry_joint_speed)
            moves.append(Move(f"carry{i}_end", arm.gripper_pose(q_b), WSG_CLOSED, hold=0.3))
        moves.append(Move("over_bin", X_end, WSG_CLOSED, hold=0.3))
        p.plan = arm.plan(p.X_WG, WSG_CLOSED, p.t, moves)
    p.why = "giver clear (in_position = 0): carry to its bin, grasped = 0"


def release_over_bin(p: Percepts) -> None:
    p.plan = p.arm.plan(p.X_WG, WSG_CLOSED, p.t, [
        Move("release", p.X_WG, WSG_OPEN, hold=GRIP_DURATION),
        Move("rise", raised(p.X_WG, p.X_WG.translation()[2] + 0.1), WSG_OPEN),
    ])
    p.why = "above its bin: release"


def not_over_bin(p: Percepts) -> None:
    p.arm.fail("unreachable", p.t)
    finish(p, f"did not get above its bin ({np.round(p.X_WG.translation(), 3)})", park=False)


def finish_transfers(p: Percepts) -> None:
    p.arm.count_transfer(p.memory)
    finish(p, "released over its bin, all transfers done", park=False)


def become_giver(p: Percepts) -> None:
    p.arm.count_transfer(p.memory)
    p.arm.record.roles.append(GIVER)
    p.memory.pick_attempts = 0
    p.memory.searches = 0
    p.why = "released over its bin, now GIVER"


R, G = ReceiverMode, GiverMode

RECEIVER_TABLE = (
    # Transition(from, guard (pure), to, action (plans the next motion), label)
    Transition(R.START, settled, R.TO_WAIT, go_to_wait, "objects settled"),
    Transition(R.TO_WAIT, plan_done, R.WAIT_GIVER, None, "at the waiting pose"),
    Transition(R.WAIT_GIVER, no_in_position, R.DONE, no_in_position_signal, "timeout"),
    Transition(R.WAIT_GIVER, searches_used_up, R.DONE, give_up_search, "searches used up"),
    Transition(R.WAIT_GIVER, grasp_found, R.APPROACH, start_approach, "peer_in_position, grasp found"),
    Transition(R.APPROACH, at_grasp_pose, R.CLOSING, close, "at the grasp pose"),
    Transition(R.APPROACH, missed_on_last_attempt, R.DONE, give_up_after_miss, "missed, attempts used up"),
    Transition(R.APPROACH, missed_grasp_pose, R.REGRASP, retry_after_miss, "missed the grasp pose"),
    Transition(R.CLOSING, firm_grasp, R.HOLDING, raise_grasped, "firm grasp"),
    Transition(R.CLOSING, loose_on_last_attempt, R.DONE, give_up_after_loose_grip, "loose, attempts used up"),
    Transition(R.CLOSING, loose_grip, R.REGRASP, retry_after_loose_grip, "loose grip"),
    Transition(R.REGRASP, plan_done, R.WAIT_GIVER, None, "backed off, re-perceiving"),
    Transition(R.HOLDING, giver_stays, R.DONE, giver_did_not_retreat, "timeout"),
    Transition(R.HOLDING, lost_it, R.DONE, knocked_out, "lost the object"),
    Transition(R.HOLDING, giver_clear, R.DELIVER, carry_to_bin, "peer_in_position = 0"),
    Transition(R.DELIVER, above_bin, R.DROP, release_over_bin, "above its bin"),
    Transition(R.DELIVER, not_above_bin, R.DONE, not_over_bin, "not above its bin"),
    Transition(R.DROP, dropped_after_last_transfer, R.DONE, finish_transfers, "dropped, last transfer"),
    Transition(R.DROP, plan_done, G.SETTLE, become_giver, "dropped: now GIVER"),
)
"""The RECEIVER's transitions, in priority order (the first row out of a mode whose guard holds)."""

RECEIVER_ACTIVITIES = (
    Activity(R.WAIT_GIVER, look_for_a_handover_grasp, "search for a grasp once in_position"),
)

"""The GIVER: picks the highest object in its bin, carries it to the agreed pose, lets go on ``grasped``.

Before each pick it looks at its bin until two looks ``still_interval_s`` apart agree: a can
lying on its side rolls across the bin for seconds, and a grasp planned on it closes on nothing.
Its carry goes straight up to ``carry_height`` above its bin (what hangs below the pads clears
the walls), swings about its own base (a straight line to the zone passes too close to it),
then comes down onto the hand-over pose, every move smooth (a jolt swings the hanging object
and it slips). There it raises ``in_position`` and waits for ``peer_grasped``; then it opens and
backs away along -G_y, straight up, only as far as its arm reaches with the elbow bent.

``GIVER_TABLE`` is its state machine. After its last transfer it is done; otherwise its release
row enters the RECEIVER's ``to_wait``: the arm goes on as RECEIVER.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud

from bimanual.designs.signaling import receiver
from bimanual.designs.signaling.arm import HandoverArm
from bimanual.designs.signaling.memory import HandoverMemory
from bimanual.designs.signaling.modes import RECEIVER, GiverMode, ReceiverMode
from bimanual.designs.signaling.params import HandoverParams
from bimanual.designs.signaling.percepts import Percepts, finish
from bimanual.designs.signaling.workspace import down_pose_near, swing_waypoints
from bimanual.skills.grasping import closest_equivalent_grasp, wsg_gripper_model
from bimanual.skills.motion import check_reachable
from bimanual.skills.picking import ABOVE_BIN_HEIGHT, LIFT_SPEED
from bimanual.skills.state_machine import Activity, Transition
from bimanual.skills.trajectories import GRIP_DURATION, WSG_CLOSED, WSG_OPEN, Move, backed_off, raised

# -- what it looks at ---------------------------------------------------------------------------


def bin_is_still(memory: HandoverMemory, cloud: PointCloud, t: float, params: HandoverParams) -> bool:
    """True once the bin's points have stopped moving.

    Their centroid moved less than ``still_tolerance`` since the last look, or the wait ran past
    ``max_still_wait_s``, or the bin looks empty. The first look of a pick only records.
    """
    if cloud.size() < params.perception.min_object_points:
        return True
    p_centroid = cloud.xyzs().mean(axis=1)
    last, memory.last_centroid = memory.last_centroid, None
    if memory.still_since is None:
        memory.still_since = t
    if last is not None and (np.linalg.norm(p_centroid - last) <= params.pick.still_tolerance
                             or t - memory.still_since > params.pick.max_still_wait_s):
        memory.still_since = None
        return True
    memory.last_centroid = p_centroid
    return False


def look_for_a_grasp(p: Percepts) -> None:
    """Activity of CHOOSE: every ``still_interval_s``, looks at the bin; once still, lets the
    picking skill choose a reachable grasp (``p.grasp_pose``) or say why none (``p.no_grasp``)."""
    memory, arm, params = p.memory, p.arm, p.params
    if p.t < max(memory.next_look, memory.picking.next_search_s):
        return
    with arm.grasp_watch:
        cloud = p.bin_cloud()
        if not bin_is_still(memory, cloud, p.t, params):
            memory.next_look = p.t + params.pick.still_interval_s
            return
        choice = arm.picker.choose(cloud, None, p.q, p.X_WG, p.t, memory.picking)
    memory.picking = choice.state
    if choice.X_WG is None:
        p.no_grasp = ": the bin looks empty" if choice.nothing_left else f": {choice.why}"
        p.search_exhausted = choice.nothing_left or choice.gave_up > 0
        return
    p.grasp, p.grasp_pose = choice.grasp, choice.X_WG


# -- where it goes ------------------------------------------------------------------------------


def carry_start(arm: HandoverArm, X_WG: RigidTransform, p_GC: np.ndarray, q: np.ndarray) -> RigidTransform:
    """Returns where the carry starts: ``carry_height`` above its bin's centre.

    Straight above X_WG if the arm reaches there, else with the pads over the bin's centre (over
    a far corner the arm is stretched straight, and the swing that follows runs its wrist into a
    joint limit).
    """
    p_WBin = arm.workspace.own_bin.center_W()
    X_up = raised(X_WG, max(p_WBin[2] + arm.params.offer.carry_height, X_WG.translation()[2]))
    if check_reachable(arm.plant, X_up, q):
        return X_up
    shift = p_WBin - X_WG.multiply(p_GC)
    return RigidTransform(X_up.rotation(), X_up.translation() + [shift[0], shift[1], 0.0])


def retreat_distance(arm: HandoverArm, X_WG: RigidTransform, q: np.ndarray) -> float:
    """Returns how far the giver backs away along -G_y from X_WG.

    ``retreat_distance``, or less where that is out of reach or leaves its elbow within
    ``min_elbow_bend`` of straight: straining for a pose out of reach, the elbow sinks onto the
    receiver's forearm.
    """
    offer = arm.params.offer
    for distance in np.linspace(offer.retreat_distance, offer.min_retreat_distance, 5):
        reach = check_reachable(arm.plant, backed_off(X_WG, distance), q)
        if reach and abs(reach.q[3]) >= offer.min_elbow_bend:
            return float(distance)
    return offer.min_retreat_distance


def return_object(p: Percepts, why: str) -> None:
    """Plans the way back: carry the object over its own bin and release it there."""
    p_drop = p.arm.workspace.own_bin.center_W() + [0.0, 0.0, p.params.motion.release_height]
    X_drop = down_pose_near(p_drop, p.X_WG)
    p.plan = p.arm.plan(p.X_WG, WSG_CLOSED, p.t, [
        Move("over_bin", X_drop, WSG_CLOSED),
        Move("release", X_drop, WSG_OPEN, hold=GRIP_DURATION),
    ], carrying=True)
    p.why = why


# -- guards (pure) ------------------------------------------------------------------------------


def objects_settled(p: Percepts) -> bool:
    return p.t >= p.memory.mode_since + p.params.settle_s


def searches_used_up(p: Percepts) -> bool:
    return p.search_exhausted


def grasp_found(p: Percepts) -> bool:
    return p.grasp_pose is not None


def closed_on_nothing(p: Percepts) -> bool:
    return p.plan_done and not p.holds


def closed_on_nothing_again(p: Percepts) -> bool:
    return closed_on_nothing(p) and p.memory.pick_attempts + 1 >= p.params.pick.max_attempts


def lifted(p: Percepts) -> bool:
    return p.plan_done and p.holds


def plan_done(p: Percepts) -> bool:
    return p.plan_done


def arrived_empty(p: Percepts) -> bool:
    return p.plan_done and not p.holds


def arrived_elsewhere(p: Percepts) -> bool:
    if not p.plan_done:
        return False
    X_target = p.memory.plan.poses[-1]
    return np.linalg.norm(p.X_WG.translation() - X_target.translation()) > p.params.offer.arrival_tolerance


def peer_grasped(p: Percepts) -> bool:
    return p.peer_grasped


def no_grasped_signal(p: Percepts) -> bool:
    return p.in_mode_s > p.params.channel.wait_grasped_s


def backed_off_after_last_transfer(p: Percepts) -> bool:
    return p.plan_done and p.memory.transfers + 1 >= p.params.transfers


# -- actions ------------------------------------------------------------------------------------


def start_looking(p: Percepts) -> None:
    p.why = "dropped object settled" if p.memory.transfers else "objects settled"


def give_up_search(p: Percepts) -> None:
    p.arm.fail("giver grasp failed", p.t)
    finish(p, f"{p.memory.picking.searches} searches found no grasp{p.no_grasp}")


def start_pick(p: Percepts) -> None:
    """Plans the pick: above the bin, pre-grasp, grasp, close, a slow lift."""
    p.memory.grasp_X_WG = p.grasp_pose
    X_WG, motion = p.grasp_pose, p.params.motion
    z_above = p.arm.workspace.own_bin.center_W()[2] + ABOVE_BIN_HEIGHT
    pre = backed_off(X_WG, motion.approach_distance)
    lift_height = p.params.pick.lift_height
    lift = raised(X_WG, X_WG.translation()[2] + lift_height)
    p.plan = p.arm.plan(p.X_WG, WSG_OPEN, p.t, [
        Move("above_bin", raised(pre, max(z_above, pre.translation()[2])), WSG_OPEN),
        Move("pre_grasp", pre, WSG_OPEN),
        Move("grasp", X_WG, WSG_OPEN, hold=motion.approach_distance / motion.approach_speed),
        Move("close", X_WG, WSG_CLOSED, hold=GRIP_DURATION),
        Move("lift", lift, WSG_CLOSED, hold=lift_height / LIFT_SPEED),
    ])
    p.why = f"grasp at {np.round(X_WG.translation(), 3)}, cost {p.grasp.cost:.2f}"


def give_up_pick(p: Percepts) -> None:
    _count_failed_grasp(p)
    p.arm.fail("giver grasp failed", p.t)
    finish(p, f"{p.memory.pick_attempts} grasps closed on nothing")


def _count_failed_grasp(p: Percepts) -> None:
    """Counts a grasp that closed on nothing, here and in the picking skill (which tries unlike grasps next)."""
    p.memory.pick_attempts += 1
    X_WG = p.memory.grasp_X_WG
    p_WC = X_WG.multiply(p.arm.picker.gripper.pad_center_G)
    p.memory.picking = p.arm.picker.failed_grasp(p.memory.picking, X_WG, p_WC, p.t)[0]


def open_and_back_off(p: Percepts) -> None:
    _count_failed_grasp(p)
    p.plan = p.arm.plan(p.X_WG, WSG_CLOSED, p.t, [Move("open", p.X_WG, WSG_OPEN, hold=GRIP_DURATION),
                                                  Move("back_off", backed_off(p.X_WG, 0.1), WSG_OPEN)])
    p.why = f"fingers closed on nothing (attempt {p.memory.pick_attempts})"


def start_carry(p: Percepts) -> None:
    """Plans the carry: up over its bin, a swing about its base, out and down onto the hand-over pose."""
    arm, offer = p.arm, p.params.offer
    p_GC = wsg_gripper_model(0.0).pad_center_G
    X_up = carry_start(arm, p.X_WG, p_GC, p.q)
    X_handover = arm.workspace.X_WG_handover
    # Out at the carry height the elbow would straighten: the swing ends just above the hand-over pose.
    swing = swing_waypoints(X_up, arm.workspace.p_WB, X_handover.multiply(p_GC), p_GC)
    swing[-1] = raised(swing[-1], X_handover.translation()[2] + offer.offer_approach_height)
    X_handover = closest_equivalent_grasp(X_handover, swing[-1])  # the twin that turns the wrist less
    p.plan = arm.plan(p.X_WG, WSG_CLOSED, p.t, [
        Move("above_bin", X_up, WSG_CLOSED),
        *[Move(f"swing_{i}", X, WSG_CLOSED) for i, X in enumerate(swing)],
        Move("handover", X_handover, WSG_CLOSED),
        Move("hold_still", X_handover, WSG_CLOSED, hold=offer.hold_still_s),
    ], carrying=True)
    p.why = f"holding, opening {p.wsg[0]:.3f} m"


def dropped(p: Percepts) -> None:
    p.arm.fail("dropped in transfer", p.t)
    finish(p, "arrived empty-handed: the object slipped out")


def missed_the_pose(p: Percepts) -> None:
    p.arm.fail("unreachable", p.t)
    return_object(p, f"did not reach the hand-over pose ({np.round(p.X_WG.translation(), 3)})")


def raise_in_position(p: Percepts) -> None:
    p.why = "at the hand-over pose: in_position = 1"


def release(p: Percepts) -> None:
    """Plans the release: open, then back away slowly along -G_y."""
    X_now = p.memory.plan.poses[-1]
    distance = retreat_distance(p.arm, X_now, p.q)
    p.plan = p.arm.plan(X_now, WSG_CLOSED, p.t, [
        Move("open", X_now, WSG_OPEN, hold=GRIP_DURATION),
        Move("retreat", backed_off(X_now, distance), WSG_OPEN, hold=distance / p.params.offer.retreat_speed),
    ])
    p.why = f"peer grasped: open and back off {distance:.2f} m"


def timeout_return(p: Percepts) -> None:
    p.arm.fail("timeout", p.t)
    return_object(p, f"no grasped signal in {p.params.channel.wait_grasped_s:.0f} s")


def finish_transfers(p: Percepts) -> None:
    p.arm.count_transfer(p.memory)
    finish(p, "retreated: in_position = 0, all transfers done")


def become_receiver(p: Percepts) -> None:
    p.arm.count_transfer(p.memory)
    p.arm.record.roles.append(RECEIVER)
    receiver.go_to_wait(p)
    p.why = "retreated: in_position = 0, now RECEIVER"


def put_back(p: Percepts) -> None:
    finish(p, "object put back in its bin")


G, R = GiverMode, ReceiverMode

GIVER_TABLE = (
    # Transition(from, guard (pure), to, action (plans the next motion), label)
    Transition(G.SETTLE, objects_settled, G.CHOOSE, start_looking, "objects settled"),
    Transition(G.CHOOSE, searches_used_up, G.DONE, give_up_search, "searches used up"),
    Transition(G.CHOOSE, grasp_found, G.PICK, start_pick, "grasp found"),
    Transition(G.PICK, closed_on_nothing_again, G.DONE, give_up_pick, "closed on nothing, attempts used up"),
    Transition(G.PICK, closed_on_nothing, G.RECOVER, open_and_back_off, "closed on nothing"),
    Transition(G.PICK, lifted, G.CARRY, start_carry, "holds"),
    Transition(G.RECOVER, plan_done, G.CHOOSE, None, "recovered"),
    Transition(G.CARRY, arrived_empty, G.DONE, dropped, "slipped out"),
    Transition(G.CARRY, arrived_elsewhere, G.RETURN_OBJECT, missed_the_pose, "missed the hand-over pose"),
    Transition(G.CARRY, plan_done, G.OFFER, raise_in_position, "arrived, holds"),
    Transition(G.OFFER, peer_grasped, G.RELEASE, release, "peer_grasped"),
    Transition(G.OFFER, no_grasped_signal, G.RETURN_OBJECT, timeout_return, "timeout"),
    Transition(G.RELEASE, backed_off_after_last_transfer, G.DONE, finish_transfers, "backed off, last transfer"),
    Transition(G.RELEASE, plan_done, R.TO_WAIT, become_receiver, "backed off: now RECEIVER"),
    Transition(G.RETURN_OBJECT, plan_done, G.DONE, put_back, "put back in its bin"),
)
"""The GIVER's transitions, in priority order (the first row out of a mode whose guard holds)."""

GIVER_ACTIVITIES = (
    Activity(G.CHOOSE, look_for_a_grasp, "look until still, search for a grasp"),
)

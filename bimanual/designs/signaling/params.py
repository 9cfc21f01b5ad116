"""Settings of the signaling design, grouped by what they tune.

``HandoverParams`` holds one group per concern: the channel's timeouts, the motions both roles
make, the GIVER's pick and its carry and offer, the RECEIVER's waiting pose, approach and grip
check, and the perception of the bin and the hand-over zone.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from bimanual.skills.bin_picking import PickingParams
from bimanual.skills.grasping import GraspParams
from bimanual.skills.handover_grasp import DEFAULT_PADS_OFFSET, HandoverGraspParams


@dc.dataclass(frozen=True)
class ChannelParams:
    """How long each wait on the channel lasts before the arm gives up ("timeout")."""

    wait_in_position_s: float = 40.0  # s: the RECEIVER waits this long for in_position to rise
    wait_grasped_s: float = 20.0  # s: the GIVER waits this long for grasped to rise
    wait_retreat_s: float = 8.0  # s: the RECEIVER, holding, waits this long for in_position to fall


@dc.dataclass(frozen=True)
class MotionParams:
    """Motions both roles make."""

    approach_distance: float = 0.1  # m: pre-grasp distance back along -G_y
    approach_speed: float = 0.1  # m/s: the last, straight approach to a grasp
    carry_speed: float = 0.3  # m/s: speed limit while carrying an object
    carry_angular_speed: float = 0.8  # rad/s: angular speed limit while carrying
    release_height: float = 0.3  # m: above its bin's centre where an arm lets an object fall
    arrival_wait_s: float = 2.0  # s: how long past its plan an arm waits to get where it was going
    max_grasp_searches: int = 3  # grasp searches in a row that find nothing before the arm gives up


@dc.dataclass(frozen=True)
class GiverPickParams:
    """The GIVER's pick from its bin."""

    still_interval_s: float = 0.3  # s: it looks at its bin again and again this far apart
    still_tolerance: float = 0.003  # m: until the points' centroid moved less than this between looks
    max_still_wait_s: float = 10.0  # s: or until it has waited this long
    objects_per_search: int = 3  # objects (highest first) a grasp search tries
    grasp: GraspParams = GraspParams(w_balance=3.0, w_lever=0.0)  # grasp selection: the object hangs from the pads to the hand-over
    lift_height: float = 0.1  # m: the first, slow lift from the bin
    max_attempts: int = 3  # grasps closing on nothing before "giver grasp failed"
    force_limit: float = 40.0  # N: its grip force as GIVER

    def picking(self, motion: MotionParams, min_object_points: int) -> PickingParams:
        """Returns the shared bin-picking skill's settings for the GIVER's pick (its upper half grasped:
        the object hangs from the pads all the way to the hand-over).

        No crease cut (``creases=None``) even where a design turns it on: its bin holds one object,
        so there is nothing to tell apart, and a crease cut would split a curved one (a bottle)."""
        return PickingParams(min_object_points=min_object_points, objects_per_search=self.objects_per_search,
                             max_grasp_searches=motion.max_grasp_searches, search_pause_s=self.still_interval_s,
                             max_attempts=self.max_attempts, approach_distance=motion.approach_distance,
                             prefer="upper_half", creases=None, grasp=self.grasp)


@dc.dataclass(frozen=True)
class GiverOfferParams:
    """The GIVER's carry to the hand-over pose, its offer and its retreat."""

    carry_height: float = 0.4  # m: above its bin's centre the carry starts (what hangs below clears the walls)
    offer_approach_height: float = 0.03  # m: it comes down onto its hand-over pose from this high above
    hold_still_s: float = 0.5  # s: it stands still at the hand-over pose before it raises in_position
    arrival_tolerance: float = 0.05  # m: how close to the hand-over pose its gripper must be
    retreat_distance: float = 0.15  # m: how far it backs off along -G_y after opening, if reachable
    min_retreat_distance: float = 0.06  # m: the least it backs off
    min_elbow_bend: float = 0.3  # rad: elbow (joint 4) at least this far from straight at the retreat's end
    retreat_speed: float = 0.05  # m/s: slow, so that it does not drag the object


@dc.dataclass(frozen=True)
class WaitPoseParams:
    """Where the RECEIVER waits (``workspace.waiting_pose``), from the giver's pads."""

    offset: float = 0.17  # m: behind them along -approach
    side: float = 0.03  # m: toward its own base along y
    drop: float = 0.1  # m: below them
    roll: float = np.pi / 4  # rad: turned about its approach, half way between the two families of grasps


@dc.dataclass(frozen=True)
class ReceiverApproachParams:
    """The RECEIVER's choice of a hand-over grasp and its approach to it."""

    grasp_weights: tuple[float, float, float] = (HandoverGraspParams.w1, HandoverGraspParams.w2,
                                                 HandoverGraspParams.w3)  # (W1, W2, W3) of Eq. 1
    search_interval_s: float = 0.5  # s: searches that found nothing are this far apart
    max_reach_checks: int = 8  # candidates (best first) checked for reachability per search
    max_travel: float = 1.2  # rad (largest joint): farther pre-grasps would sweep its arm through the giver's
    joint_speed: float = 0.6  # rad/s (largest joint): along the joint-space line to the pre-grasp
    open_clearance: float = 0.01  # m: its gripper keeps this clear of the giver's fully opened fingers
    grasp_tolerance: float = 0.01  # m: how close to their grasp position its pads must be to close
    grasp_angle_tolerance: float = 0.1  # rad: how close to its grasp orientation its gripper must be
    max_attempts: int = 3  # grasp attempts (each from a fresh cloud) before "receiver grasp failed"


@dc.dataclass(frozen=True)
class GripCheckParams:
    """When the RECEIVER's closed fingers hold the object firmly (then it raises grasped)."""

    width_tolerance: float = 0.012  # m: the fingers stop at most this short of touching the width seen
    max_wider: float = 0.04  # m: ... and at most this wider (where the width was seen): wider, the object turned
    still_rate: float = 0.005  # m/s: the fingers have stopped: opening or closing slower than this
    settle_s: float = 1.0  # s: ... within this long after the closing plan ends


@dc.dataclass(frozen=True)
class ReceiverParams:
    """The RECEIVER's waiting pose, approach, grip check and carry to its bin."""

    wait: WaitPoseParams = WaitPoseParams()
    approach: ReceiverApproachParams = ReceiverApproachParams()
    grip: GripCheckParams = GripCheckParams()
    carry_joint_speed: float = 0.5  # rad/s (largest joint): from the hand-over to above its bin
    force_limit: float = 15.0  # N: its grip force as RECEIVER: its first finger to touch pushes the held object


@dc.dataclass(frozen=True)
class PerceptionParams:
    """Thresholds on the clouds of the bin and the hand-over zone."""

    min_object_points: int = 40  # fewer bin points than this: the bin is empty
    min_zone_points: int = 30  # fewer zone points than this: nothing to grasp yet
    own_gripper_margin: float = 0.01  # m: the RECEIVER drops the zone points within this of its own gripper
    estimate_opening: bool = True  # estimate the giver's opening from the cloud (else assume WSG_OPEN)
    opening_margin: float = 0.005  # m: added to the estimated opening


@dc.dataclass(frozen=True)
class HandoverParams:
    """Settings of one signaling controller (both roles)."""

    transfers: int = 1  # hand-overs in total (1: left gives to right; 2: and back again)
    settle_s: float = 0.5  # s: wait this long at the start, and after dropping into a bin, for objects to settle
    period_s: float = 0.05  # s: controller update period
    pads_offset: tuple[float, float, float] = DEFAULT_PADS_OFFSET  # m: giver's pads from the zone's centre (x, y, z)
    channel: ChannelParams = ChannelParams()
    motion: MotionParams = MotionParams()
    pick: GiverPickParams = GiverPickParams()
    offer: GiverOfferParams = GiverOfferParams()
    receiver: ReceiverParams = ReceiverParams()
    perception: PerceptionParams = PerceptionParams()


def changed(params, path: str, value):
    """Returns a copy of nested frozen settings with one field changed, named by its dotted path.

    ``changed(HandoverParams(), "receiver.approach.grasp_weights", (1, 1, 2))``

    Args:
        params: The settings (a frozen dataclass of frozen dataclasses).
        path: The field's path, e.g. ``"offer.retreat_speed"``.
        value: Its new value.

    Raises:
        ValueError: naming a name on the path that is not a field.
    """
    head, _, rest = path.partition(".")
    if head not in {field.name for field in dc.fields(params)}:
        raise ValueError(f"{type(params).__name__} has no field '{head}'")
    return dc.replace(params, **{head: changed(getattr(params, head), rest, value) if rest else value})

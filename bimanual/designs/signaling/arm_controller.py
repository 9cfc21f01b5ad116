"""Design 2, ``signaling``: one arm controller class, GIVER or RECEIVER, talking over a channel.

Each arm has its own ``HandoverArmController`` (the paper's section III-B): it reads only its
own arm's state, its own gripper's state and its own cameras (its bin's and the hand-over
zone's), and it talks to the other controller over a channel of exactly two binary signals
each way::

    left.in_position  ----> right.peer_in_position      right.in_position ----> left.peer_in_position
    left.grasped      ----> right.peer_grasped          right.grasped     ----> left.peer_grasped

``in_position`` is raised by the GIVER while it stands still at the hand-over pose offering the
object, and stays up until it has opened and backed away; ``grasped`` is raised by the
RECEIVER once its fingers hold the object, and stays up until it starts carrying it away.

Workspace assumption (like the geofence of design 1): the hand-over pose is agreed in advance.
The giver's gripper stands at a FIXED pose ``X_WG_handover`` (``giver_handover_pose``): pointing
straight down, pads at the zone's centre plus ``pads_offset``, fingers closing across the
receiver's approach. The giver never tilts what it picked from above: the object hangs below
its pads, and the receiver takes it by the faces below or beside the giver's fingers. Each
controller derives both arms' hand-over poses from the two bases and the zone, so the receiver
knows X_WG_giver without being told. It *estimates* the giver's finger opening from the zone cloud: the
outermost points along the giver's G_x inside the fingers' slab are the fingers' outer faces
(``estimate_giver_opening``); when too few points are seen it falls back to the conservative
``WSG_OPEN`` (the fingers' widest: the split then treats the most space as the giver's).

The receiver's moves to its waiting pose and to a pre-grasp follow straight lines in joint
space (``joint_path_poses``) to inverse-kinematics solutions, of the grasp or its
finger-swapped twin, whichever needs less joint travel (``least_travel_grasp``); a
candidate further than ``max_approach_travel`` is passed over. Differential IK along the
straight task-space line ran joint 5 into its limit on the way to grasps a quarter turn from
the waiting posture, which is why the waiting pose is rolled half way between the two
families of grasps (``waiting_pose``).

Before each pick the giver looks at its bin until two looks ``still_interval_s`` apart agree
(the cloud's centroid moved less than ``still_tolerance``; at most ``max_still_wait_s``): a can
lying on its side rolls across the bin for seconds, and a grasp planned on it closes on nothing.
The receiver's carry to its bin: back off along -G_y, swing about its base by joint 1 alone
(the rest of its posture kept), then along a joint-space line to a top-down pose over its bin
(``_carry_joints``), so that its wrist stays above the bin's walls and the opened fingers let
the object fall instead of carrying it on the lower finger.

The giver's carry: straight up to ``carry_height`` above its bin (what hangs below clears the
walls; over the bin's centre instead where straight up is out of reach, ``_carry_start``), a
swing about its own base (a straight line would pass too close to it), then out and down to
``offer_approach_height`` above the hand-over pose and onto it, every move with a minimum-jerk
time scaling (a jolt swings the hanging object and it slips). After the hand-over it backs
away along -G_y only as far as its arm reaches with the elbow still bent
(``_retreat_distance``): 15 cm straight up from the agreed pose is beyond its reach, and
straining for it (with the pose 5 cm further out, as it was) its elbow sank onto the receiver's
forearm.

The GIVER's state machine (roles swap after every transfer; ``transfers`` in total)::

    start --settled--> choose --grasp found--> pick --holds--> carry --arrived, holds--> offer
             ^           |  ^                    |               |                      |  in_position = 1
             |           |  +---- recover <------+ (closed on     +--slipped--> done     |
             |           |        nothing; retries)     ("dropped in transfer")         |
             |           +--retries used up--> done ("giver grasp failed")              |
             |                                                                          |
             |      timeout --> return_object (back to its bin, release) --> done ("timeout")
             |                                                                          |
             |                                            peer_grasped --> release (open, rise along -G_y)
             |                                                                          |
             |                                              retreated: in_position = 0  v
             |                                         transfers left? --yes--> RECEIVER (to_wait)
             |                                                          --no---> done
             +--------------------------- (as RECEIVER, after its release) ------------+

The RECEIVER's state machine::

    start --settled--> to_wait --at waiting pose--> wait_giver --peer_in_position--> approach
                                                     |   ^                             |
                             timeout ("timeout") <---+   |                    at the grasp pose?
                                 |                       |                   yes |        | no, after
                                 v                       |                       v        | arrival_wait_s
                                done                     |                    closing     |
                                                         |                       |        |
                                                         +-- regrasp (open, <----+--------+
                                                             back off; retries   | fingers short of the
                                                             used up: "receiver  | width seen in the cloud
                                                             grasp failed")      |
                                                                                 | firm grasp
                                                                                 v
                        deliver <--peer_in_position = 0-- holding (grasped = 1) --timeout--> done
                          |  (back off, swing about its base until the object is above its bin,
                          |   rise and turn top-down)
                          v
                        drop (release, rise) --not above the bin--> done ("unreachable")
                          |
                          v
                   transfers left? --yes--> GIVER (settle, then choose)  --no--> done

Every wait on the channel has a timeout (``wait_in_position_s``, ``wait_grasped_s``,
``wait_retreat_s``): nothing waits forever; on a timeout the controller records a failure
reason from ``bimanual.evaluation.results.FAILURES`` and finishes cleanly.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import PointCloud
from pydrake.systems.framework import BasicVector, Context

from bimanual.skills.controller import (
    ArmMemory,
    CameraView,
    PlanFollowingController,
    RegionView,
    Stopwatch,
    down_pose,
    gripper_pose,
    holds_object,
    region_cloud_from,
)
from bimanual.skills.picking import ABOVE_BIN_HEIGHT, LIFT_SPEED, least_travel_grasp, reachable_grasp
from bimanual.skills.grasping import (
    GraspParams,
    GraspResult,
    GripperModel,
    closest_equivalent_grasp,
    gripper_boxes,
    gripper_overlaps,
    open_gripper,
    select_grasp,
    touching_opening,
    wsg_gripper_model,
)
from bimanual.skills.handover_grasp import (
    DEFAULT_PADS_OFFSET,
    HandoverGraspParams,
    giver_mask,
    select_handover_grasp,
)
from bimanual.skills.motion import check_reachable, joint_path_poses
from bimanual.station.geometry import Box
from bimanual.skills.perception import segment_objects, subset
from bimanual.skills.trajectories import GRIP_DURATION, WSG_CLOSED, WSG_OPEN, Move, backed_off, plan_moves, raised

GIVER, RECEIVER = "GIVER", "RECEIVER"
WAIT_MODES = ("wait_giver", "offer", "holding")  # modes spent waiting on the channel (idle time)


@dc.dataclass(frozen=True)
class HandoverParams:
    """Settings of the signaling design.

    Attributes:
        transfers: Hand-overs in total (1: left gives to right; 2: and back again).
        settle_s: Wait this long at the start (and after dropping into a bin) for objects to settle (s).
        pads_offset: The giver's pads' centre at the hand-over from the zone's centre: along x, along
            y toward the giver, up (m; ``handover_pads_point``).
        wait_offset: The receiver's pads wait this far behind the giver's pads along -approach (m),
        wait_side: ... this far toward its own base along y (m),
        wait_drop: ... and this far below them (m),
        wait_roll: ... turned this much about its approach (rad; ``waiting_pose``).
        approach_distance: Pre-grasp distance back along -G_y (m), both roles.
        approach_speed: Speed of the last approach to a grasp (m/s).
        lift_height: The giver's first, slow lift from the bin (m).
        retreat_distance: How far the giver backs off along -G_y after opening (m), or less, down to
        min_retreat_distance: ... this (m), where the arm would not reach (``_retreat_distance``)
            or would have its elbow (joint 4)
        min_elbow_bend: ... straighter than this (rad).
        retreat_speed: Its speed (m/s): slow, so it does not drag the object.
        carry_height: The giver lifts its gripper this high above its bin's centre before it
            swings to the hand-over, so that an object hanging below the pads clears the walls (m).
        offer_approach_height: The giver comes down onto its hand-over pose from this high above (m).
        carry_speed: Speed limit while carrying an object (m/s).
        carry_angular_speed: Angular speed limit while carrying (rad/s).
        hold_still_s: The giver stands still this long at the hand-over pose before it signals (s).
        release_height: Height above its bin's centre where the receiver opens, of its pads (m;
            when the giver returns an object, of its gripper frame).
        open_clearance: The receiver's gripper keeps this clear of the giver's fully opened fingers (m).
        arrival_tolerance: How close to a target the gripper must be (m).
        grasp_tolerance: How close to their grasp position the receiver's pads must be to close (m).
        grasp_angle_tolerance: How close to its grasp orientation the receiver's gripper must be (rad).
        max_wider: A firm grasp: where the cloud saw the object's width between the pads (at least
            ``HandoverGraspParams.min_seen_width``), the closed fingers stop at most this much wider
            than the opening at which they would touch it: much wider, the object has moved (the
            approaching finger bumped it round in the giver's grip: seed 71 of the 140 trials, a
            sugar box seen 3.8 cm across, was held at 9.4 cm and fell during the carry) and the
            pads hold it across another, unplanned width (m). In the successes among 60 traced
            trials they stopped at most 2.8 cm wider.
        width_tolerance: A firm grasp: the closed fingers stop at most this much short of the opening
            at which they would touch the object's width between the pads seen in the cloud (m).
        arrival_wait_s: How long past its plan the receiver waits to get there (s).
        grip_still_rate: A firm grasp: the closed fingers have stopped, opening or closing slower
            than this (m/s),
        grip_settle_s: ... within this long after the closing plan ends (s).
        max_pick_attempts: The giver's grasp attempts before "giver grasp failed".
        still_interval_s: Before each pick the giver looks at its bin, again and again this far
            apart (s),
        still_tolerance: ... until the points' centroid moved less than this between looks (m),
        max_still_wait_s: ... or once it has waited this long (s).
        max_grasp_searches: Grasp searches finding nothing (either role) before it gives up.
        search_interval_s: The receiver's searches that found nothing are this far apart (s).
        max_receive_attempts: The receiver's grasp attempts (each from a fresh cloud).
        giver_force_limit: The grip force (N) of the arm in the role GIVER (its bin pick and carry),
        receiver_force_limit: ... and in the role RECEIVER. Its first finger to touch the object
            pushes it, in the giver's grip, with the whole force until the other finger arrives;
            at 40 N the pushed object moved the giver's pads into the receiver's finger (seeds 18
            and 39 of the 140 trials). 15 N still holds a sugar box swinging from a grip 6 cm off
            its centre (seeds 57 and 92, which fell at the 6.6 N of a weaker finger controller).
        max_reach_checks: Candidates (best first) the receiver checks for reachability per search.
        max_approach_travel: The receiver takes a candidate only if its pre-grasp lies within
            this joint travel of where it stands (rad, largest joint): a longer joint move would
            sweep its arm through the giver's.
        approach_joint_speed: The receiver moves its joints to the pre-grasp along a straight
            joint-space line (``joint_path_poses``) at this speed (rad/s, largest joint).
        carry_joint_speed: ... and from the hand-over to above its bin, holding the object.
        wait_in_position_s: How long the receiver waits for the giver's ``in_position`` (s).
        wait_grasped_s: How long the giver waits for the receiver's ``grasped`` (s).
        wait_retreat_s: How long the receiver waits for ``in_position`` to fall (s).
        min_object_points: Fewer bin points than this: the bin is empty.
        min_zone_points: Fewer zone points than this: nothing to grasp yet.
        own_gripper_margin: The receiver drops the zone points within this of its own gripper (m).
        grasp_weights: (W1, W2, W3) of the hand-over cost, Eq. 1 (``HandoverGraspParams``).
        estimate_opening: Estimate the giver's opening from the cloud (else assume ``WSG_OPEN``).
        opening_margin: Added to the estimated opening (m).
        objects_per_search: Objects (highest first) the giver's grasp search tries.
        pick_params: The giver's grasp selection (``bimanual.skills.grasping``): the object hangs from its
            pads all the way to the hand-over, so a closing axis off the object's centroid (which
            lets it swing about the axis and slip) costs more than in a plain pick.
        stuck: Test double: this controller never moves and never signals (a peer that never answers).
        period_s: Controller update period (s).
    """

    transfers: int = 1
    settle_s: float = 0.5
    pads_offset: tuple[float, float, float] = DEFAULT_PADS_OFFSET
    wait_offset: float = 0.17
    wait_side: float = 0.03
    wait_drop: float = 0.1
    wait_roll: float = np.pi / 4
    approach_distance: float = 0.1
    approach_speed: float = 0.1
    lift_height: float = 0.1
    retreat_distance: float = 0.15
    min_retreat_distance: float = 0.06
    min_elbow_bend: float = 0.3
    retreat_speed: float = 0.05
    carry_height: float = 0.4
    offer_approach_height: float = 0.03
    carry_speed: float = 0.3
    carry_angular_speed: float = 0.8
    hold_still_s: float = 0.5
    release_height: float = 0.3
    open_clearance: float = 0.01
    arrival_tolerance: float = 0.05
    grasp_tolerance: float = 0.01
    grasp_angle_tolerance: float = 0.1
    width_tolerance: float = 0.012
    max_wider: float = 0.04
    arrival_wait_s: float = 2.0
    grip_still_rate: float = 0.005
    grip_settle_s: float = 1.0
    max_pick_attempts: int = 3
    still_interval_s: float = 0.3
    still_tolerance: float = 0.003
    max_still_wait_s: float = 10.0
    max_grasp_searches: int = 3
    search_interval_s: float = 0.5
    max_receive_attempts: int = 3
    giver_force_limit: float = 40.0
    receiver_force_limit: float = 15.0
    max_reach_checks: int = 8
    max_approach_travel: float = 1.2
    approach_joint_speed: float = 0.6
    carry_joint_speed: float = 0.5
    wait_in_position_s: float = 40.0
    wait_grasped_s: float = 20.0
    wait_retreat_s: float = 8.0
    min_object_points: int = 40
    min_zone_points: int = 30
    own_gripper_margin: float = 0.01
    grasp_weights: tuple[float, float, float] = (HandoverGraspParams.w1, HandoverGraspParams.w2, HandoverGraspParams.w3)
    estimate_opening: bool = True
    opening_margin: float = 0.005
    objects_per_search: int = 3
    pick_params: GraspParams = GraspParams(w_balance=3.0)
    stuck: bool = False
    period_s: float = 0.05


@dc.dataclass(frozen=True)
class HandoverWorkspace:
    """What one arm's controller knows in advance (workspace assumptions, no peer state).

    Attributes:
        arm_name: ``left`` or ``right``.
        first_role: ``GIVER`` or ``RECEIVER``.
        p_WB: Its base position.
        own_bin: The bin it picks from as GIVER and drops into as RECEIVER.
        zone: The hand-over zone.
        X_WG_handover: Its own gripper pose when it offers the object (as GIVER).
        X_WG_peer_handover: The other arm's offering pose (as RECEIVER, X_WG_giver).
        X_WG_wait: Its waiting pose as RECEIVER (``waiting_pose``: behind and below the giver's pads).
        approach_W: The receiver's preferred approach (``receiver_axes``).
        fallback_W: The receiver's fallback approach.
    """

    arm_name: str
    first_role: str
    p_WB: np.ndarray
    own_bin: RegionView
    zone: RegionView
    X_WG_handover: RigidTransform
    X_WG_peer_handover: RigidTransform
    X_WG_wait: RigidTransform
    approach_W: np.ndarray
    fallback_W: np.ndarray


def waiting_pose(p_WB: np.ndarray, p_W_peer_pads: np.ndarray, approach_W: np.ndarray,
                 params: HandoverParams) -> RigidTransform:
    """Returns the receiver's waiting pose: horizontal along its approach, behind and below
    where the giver's pads will stand, a little toward its own side, turned ``wait_roll``
    about the approach.

    There the receiver already has the posture of its hand-over grasps (which lie below the
    giver's pads, along the approach), so the last approach is short. The hanging object's
    faces give grasps closing across (roll 0) or up and down (roll 90 degrees); rolled half
    way, the wrist is within about 45 degrees of joint travel of either.

    Args:
        p_WB: The receiver's base.
        p_W_peer_pads: Where the giver's pads' centre will stand (``handover_pads_point``).
        approach_W: Its approach direction (world, horizontal).
        params: Offsets.

    Returns:
        X_WG_wait, approach G_y = approach_W, G_z up before the roll.
    """
    Gy = np.asarray(approach_W, float) / np.linalg.norm(approach_W)
    Gz = np.array([0.0, 0.0, 1.0])
    R_WG = RotationMatrix(np.column_stack([np.cross(Gy, Gz), Gy, Gz])) @ RotationMatrix.MakeYRotation(params.wait_roll)
    side = np.sign(p_WB[1] - p_W_peer_pads[1]) or 1.0
    p_W_pads = (np.asarray(p_W_peer_pads, float) - params.wait_offset * Gy
                + np.array([0.0, side * params.wait_side, -params.wait_drop]))
    return RigidTransform(R_WG, p_W_pads - R_WG.multiply(wsg_gripper_model(0.0).pad_center_G))


def estimate_giver_opening(p_WP: np.ndarray, X_WG_giver: RigidTransform, min_points: int = 10,
                           percentile: float = 98.0) -> float | None:
    """Estimates the giver's finger opening from the zone cloud.

    In the giver's frame, the points in the fingers' slab (the pads' extent along G_y and
    G_z) whose |G_x| is within the fingers' reach are the object (inner) and the fingers
    (outer): the outermost |G_x| on each side is a finger's outer face, which lies a fixed
    distance beyond half the opening (the WSG's fingers are symmetric). With both sides seen,
    the opening is the distance between the two outer faces, less the fingers: the giver's
    real pose may sit off the agreed one along G_x, which shifts both faces alike. With one
    side seen, it is twice that side's half.

    Args:
        p_WP: Zone points in world, shape (N, 3).
        X_WG_giver: The giver's (agreed) gripper pose.
        min_points: Fewer slab points than this on both sides: no estimate.
        percentile: Robust "outermost" (of |G_x|, per side).

    Returns:
        The opening (m), clipped to [0, WSG_OPEN], or None.
    """
    closed = wsg_gripper_model(0.0)
    outer = float(np.abs(closed.boxes_G[1:, :, 0]).max())  # finger outer face at zero opening
    pad = closed.closing_G
    p_GP = X_WG_giver.inverse().multiply(np.asarray(p_WP, float).T).T
    in_slab = ((p_GP[:, 1] >= pad[0, 1]) & (p_GP[:, 1] <= pad[1, 1])
               & (p_GP[:, 2] >= pad[0, 2]) & (p_GP[:, 2] <= pad[1, 2])
               & (np.abs(p_GP[:, 0]) <= 0.5 * WSG_OPEN + outer + 0.005))
    faces = []  # each side's outer face, |G_x|
    for sign in (-1.0, 1.0):
        x = sign * p_GP[in_slab, 0]
        x = x[x > 0]
        if len(x) >= min_points:
            faces.append(float(np.percentile(x, percentile)))
    if not faces:
        return None
    span = sum(faces) if len(faces) == 2 else 2.0 * faces[0]
    return float(np.clip(span - 2.0 * outer, 0.0, WSG_OPEN))


def opened_giver_boxes(X_WG_giver: RigidTransform, clearance: float) -> list[Box]:
    """Returns the giver's palm and finger boxes with its fingers fully open, grown by ``clearance``.

    The receiver keeps its gripper out of them: when the giver opens to let go, its fingers
    sweep out to ``WSG_OPEN`` and must not hit the receiver's fingers.
    """
    return [Box(b.X_WB, np.asarray(b.size) + 2.0 * clearance)
            for b in gripper_boxes(X_WG_giver, wsg_gripper_model(0.5 * WSG_OPEN))]


def clashes_with_opened_giver(X_WG: RigidTransform, opened: list[Box]) -> bool:
    """True if the receiver's open gripper at X_WG (its boxes, not the space between its pads)
    overlaps one of the opened giver's boxes."""
    model = open_gripper()
    boxes_only = GripperModel(boxes_G=model.boxes_G, closing_G=model.boxes_G[0])
    return any(gripper_overlaps(X_WG, box, boxes_only) for box in opened)


def swung(X_WG: RigidTransform, p_WB: np.ndarray, angle: float) -> RigidTransform:
    """Returns X_WG turned by ``angle`` about the vertical axis through an arm's base.

    The arm reaches such a pose by turning its first joint alone (the rest of its posture
    unchanged), so a pose the arm holds stays reachable all along the swing.
    """
    X_WB = RigidTransform(np.asarray(p_WB, float))
    return X_WB @ RigidTransform(RotationMatrix.MakeZRotation(angle)) @ X_WB.inverse() @ X_WG


def swing_waypoints(X_WG: RigidTransform, p_WB: np.ndarray, p_W_target: np.ndarray, p_GC: np.ndarray,
                    step: float = np.deg2rad(30)) -> list[RigidTransform]:
    """Returns way points that swing a held object around the arm's base to above a target.

    A straight Cartesian move between points on opposite sides of the base passes close to it
    (differential IK stalls there); swinging about the base keeps the arm's posture. The last
    way point is shifted horizontally so that the held point (``p_GC``, e.g. the pads' centre)
    is above the target.

    Args:
        X_WG: The gripper's pose now.
        p_WB: The arm's base.
        p_W_target: Where the held point must end up (its height is ignored).
        p_GC: The held point in the gripper frame.
        step: Largest heading step between way points (rad).

    Returns:
        The way points, the last one above the target.
    """
    p_WC = X_WG.multiply(p_GC)
    heading = lambda p: float(np.arctan2(p[1] - p_WB[1], p[0] - p_WB[0]))  # noqa: E731
    sweep = (heading(p_W_target) - heading(p_WC) + np.pi) % (2 * np.pi) - np.pi
    count = max(1, int(np.ceil(abs(sweep) / step)))
    points = [swung(X_WG, p_WB, sweep * s) for s in np.linspace(0.0, 1.0, count + 1)[1:]]
    last = points[-1]
    shift = np.asarray(p_W_target, float) - last.multiply(p_GC)
    shift[2] = 0.0
    points[-1] = RigidTransform(last.rotation(), last.translation() + shift)
    return points


def down_pose_near(p_WG: np.ndarray, X_WG_reference: RigidTransform, headings: int = 12) -> RigidTransform:
    """Returns the top-down gripper pose at p_WG that turns least from a reference pose.

    Args:
        p_WG: Gripper position.
        X_WG_reference: E.g. the gripper's pose now.
        headings: Closing-axis headings tried over half a turn (each with its finger-swapped twin).
    """
    best, best_angle = None, np.inf
    for angle in np.linspace(0.0, np.pi, headings, endpoint=False):
        X = closest_equivalent_grasp(down_pose(p_WG, np.array([np.cos(angle), np.sin(angle), 0.0])), X_WG_reference)
        turn = X_WG_reference.rotation().InvertAndCompose(X.rotation()).ToAngleAxis().angle()
        if turn < best_angle:
            best, best_angle = X, turn
    return best


class HandoverArmController(PlanFollowingController):
    """One arm's controller in the signaling design, GIVER or RECEIVER (roles swap per transfer).

    Input ports: ``iiwa_state`` (its arm's [q, v]), ``wsg_state`` ([opening, rate]),
    ``peer_in_position`` and ``peer_grasped`` (1-vectors, 0/1, from the other controller) and one
    ``<camera>.point_cloud`` per camera of its own (its bin's and the zone's). Output ports:
    ``X_WG_desired``, ``wsg_position``, ``wsg_force_limit`` (N, by role: ``giver_force_limit`` or
    ``receiver_force_limit``), ``in_position`` and ``grasped`` (1-vectors, 0/1).
    """

    def __init__(self, workspace: HandoverWorkspace, controller_plant, bin_cameras: list[CameraView],
                 zone_cameras: list[CameraView], rng: np.random.Generator, params: HandoverParams = HandoverParams()):
        super().__init__((workspace.arm_name,), params.period_s)
        self.workspace, self.params, self._rng = workspace, params, rng
        self.arm = workspace.arm_name
        self._plant = controller_plant
        self._plant_context = controller_plant.CreateDefaultContext()
        self._bin_cameras, self._zone_cameras = bin_cameras, zone_cameras
        self.DeclareVectorInputPort("iiwa_state", 2 * controller_plant.num_positions())
        self.DeclareVectorInputPort("wsg_state", 2)
        self.DeclareVectorInputPort("peer_in_position", 1)
        self.DeclareVectorInputPort("peer_grasped", 1)
        for camera in [*bin_cameras, *zone_cameras]:
            self.DeclareAbstractInputPort(f"{camera.name}.point_cloud", AbstractValue.Make(PointCloud()))
        state_only = {self.all_state_ticket()}  # no feedthrough: the channel forms no algebraic loop
        self.DeclareVectorOutputPort("in_position", 1, self._calc_in_position, prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort("grasped", 1, self._calc_grasped, prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort("wsg_force_limit", 1, self._calc_force_limit, prerequisites_of_calc=state_only)
        self.grasp_watch, self.plan_watch, self.handover_watch = Stopwatch(), Stopwatch(), Stopwatch()
        self.idle_s = 0.0
        self.done_time: float | None = None
        self.failure: str | None = None
        self.failure_time: float | None = None
        self.roles: list[str] = [workspace.first_role]
        self.transfers = 0
        self.opening_estimates: list[float | None] = []

    # -- the channel ---------------------------------------------------------------------------

    def _signal(self, context: Context, role: str, modes: tuple[str, ...]) -> float:
        memory = self.memories(context)[self.arm]
        return float(memory.data.get("role", self.workspace.first_role) == role and memory.mode in modes)

    def _calc_in_position(self, context: Context, out: BasicVector) -> None:
        out.SetAtIndex(0, self._signal(context, GIVER, ("offer", "release")))

    def _calc_grasped(self, context: Context, out: BasicVector) -> None:
        out.SetAtIndex(0, self._signal(context, RECEIVER, ("holding",)))

    def _calc_force_limit(self, context: Context, out: BasicVector) -> None:
        role = self.memories(context)[self.arm].data.get("role", self.workspace.first_role)
        out.SetAtIndex(0, self.params.receiver_force_limit if role == RECEIVER else self.params.giver_force_limit)

    def _peer(self, context: Context, port: str) -> bool:
        return bool(self.GetInputPort(port).Eval(context)[0] > 0.5)

    # -- what the arm senses ------------------------------------------------------------------

    def _q(self, context: Context) -> np.ndarray:
        return self.GetInputPort("iiwa_state").Eval(context)[: self._plant.num_positions()]

    def _X_WG(self, context: Context) -> RigidTransform:
        return gripper_pose(self._plant, self._plant_context, self._q(context))

    def _wsg(self, context: Context) -> np.ndarray:
        return self.GetInputPort("wsg_state").Eval(context)

    def initial_pose(self, context: Context, arm: str) -> RigidTransform:
        return self._X_WG(context)

    def initial_opening(self, arm: str) -> float:
        return WSG_OPEN

    def _cloud(self, context: Context, cameras: list[CameraView], view: RegionView) -> PointCloud:
        clouds = [self.GetInputPort(f"{c.name}.point_cloud").Eval(context) for c in cameras]
        return region_cloud_from(clouds, cameras, view)

    # -- bookkeeping ----------------------------------------------------------------------------

    def _go(self, memory: ArmMemory, mode: str, t: float, plan=None, why: str = "") -> None:
        """Switches mode, adding the time spent in a channel wait to the idle time."""
        if memory.mode in WAIT_MODES:
            self.idle_s += t - memory.mode_since
        self.enter(memory, self.arm, mode, t, plan, why=f"[{memory.data.get('role', self.workspace.first_role)}] {why}")

    def _fail(self, reason: str, t: float) -> None:
        if self.failure is None:
            self.failure, self.failure_time = reason, t

    def _finish(self, context: Context, memory: ArmMemory, t: float, why: str, park: bool = True,
                plan=None) -> None:
        """Enters ``done``: parks (rises to above-bin height), stays, or follows ``plan``."""
        if plan is None:
            X_now = self._X_WG(context)
            opening = WSG_CLOSED if holds_object(self._wsg(context)) else WSG_OPEN
            z_park = self.workspace.own_bin.center_W()[2] + ABOVE_BIN_HEIGHT
            X_end = raised(X_now, max(X_now.translation()[2], z_park)) if park else X_now
            plan = plan_moves(X_now, opening, t, [Move("park" if park else "stay", X_end, opening,
                                                       hold=None if park else 0.1)])
        self._go(memory, "done", t, plan, why)
        if self.done_time is None:
            self.done_time = t

    def _plan(self, X_now: RigidTransform, opening: float, t: float, moves: list[Move], carrying: bool = False):
        with self.plan_watch:
            if carrying:  # smooth: a jolt would swing the object in the grip
                return plan_moves(X_now, opening, t, moves, self.params.carry_speed, self.params.carry_angular_speed,
                                  smooth=True)
            return plan_moves(X_now, opening, t, moves)

    # -- the state machine --------------------------------------------------------------------

    def step(self, context: Context, memories: dict[str, ArmMemory]) -> None:
        memory = memories[self.arm]
        if self.params.stuck:
            return
        t = context.get_time()
        memory.data.setdefault("role", self.workspace.first_role)
        mode, role = memory.mode, memory.data["role"]
        if mode == "done":
            return
        if mode == "start" and t >= self.params.settle_s:
            if role == GIVER:
                self._go(memory, "choose", t, why="objects settled")
            else:
                self._to_wait(context, memory, t)
        elif mode == "settle" and t >= memory.mode_since + self.params.settle_s:
            self._go(memory, "choose", t, why="dropped object settled")
        elif mode == "choose":
            self._choose(context, memory, t)
        elif mode == "pick" and memory.plan_done(t):
            self._after_pick(context, memory, t)
        elif mode == "recover" and memory.plan_done(t):
            self._go(memory, "choose", t, why="recovered")
        elif mode == "carry" and memory.plan_done(t):
            self._arrive(context, memory, t)
        elif mode == "offer":
            self._offer(context, memory, t)
        elif mode == "release" and memory.plan_done(t):
            self._after_retreat(context, memory, t)
        elif mode == "return_object" and memory.plan_done(t):
            self._finish(context, memory, t, "object put back in its bin")
        elif mode == "to_wait" and memory.plan_done(t):
            self._go(memory, "wait_giver", t, why="at the waiting pose")
        elif mode == "wait_giver":
            self._wait_giver(context, memory, t)
        elif mode == "regrasp" and memory.plan_done(t):
            self._go(memory, "wait_giver", t, why="backed off, re-perceiving")
        elif mode == "approach" and memory.plan_done(t):
            self._close_if_arrived(context, memory, t)
        elif mode == "closing" and memory.plan_done(t):
            self._after_receive(context, memory, t)
        elif mode == "holding":
            self._holding(context, memory, t)
        elif mode == "deliver" and memory.plan_done(t):
            self._drop(context, memory, t)
        elif mode == "drop" and memory.plan_done(t):
            self._after_delivery(context, memory, t)

    # -- GIVER ----------------------------------------------------------------------------------

    def _choose(self, context: Context, memory: ArmMemory, t: float) -> None:
        """Picks a grasp on the highest object in its bin (upper half) and plans the pick."""
        if t < memory.data.get("next_look", 0.0):
            return
        with self.grasp_watch:
            cloud = self._cloud(context, self._bin_cameras, self.workspace.own_bin)
            if not self._still(memory, cloud, t):  # a can lying on its side rolls: wait for it
                memory.data["next_look"] = t + self.params.still_interval_s
                return
            grasp = self._grasp_an_object(cloud) if cloud.size() >= self.params.min_object_points else None
        if grasp is None or not grasp.found:
            searches = memory.counters.get("searches", 0) + 1
            memory.counters["searches"] = searches
            if searches >= self.params.max_grasp_searches:
                self._fail("giver grasp failed", t)
                self._finish(context, memory, t, f"{searches} searches found no grasp"
                             + (f": {grasp.reason}" if grasp is not None else ": the bin looks empty"))
            return
        X_now = self._X_WG(context)
        with self.plan_watch:
            X_WG = reachable_grasp(grasp, self._plant, self._q(context), X_now, self.params.approach_distance)
        if X_WG is None:
            memory.counters["searches"] = memory.counters.get("searches", 0) + 1
            return
        memory.counters["searches"] = 0
        z_above = self.workspace.own_bin.center_W()[2] + ABOVE_BIN_HEIGHT
        pre = backed_off(X_WG, self.params.approach_distance)
        lift = raised(X_WG, X_WG.translation()[2] + self.params.lift_height)
        plan = self._plan(X_now, WSG_OPEN, t, [
            Move("above_bin", raised(pre, max(z_above, pre.translation()[2])), WSG_OPEN),
            Move("pre_grasp", pre, WSG_OPEN),
            Move("grasp", X_WG, WSG_OPEN, hold=self.params.approach_distance / self.params.approach_speed),
            Move("close", X_WG, WSG_CLOSED, hold=GRIP_DURATION),
            Move("lift", lift, WSG_CLOSED, hold=self.params.lift_height / LIFT_SPEED),
        ])
        memory.data["grasp_at"] = X_WG.translation()
        self._go(memory, "pick", t, plan, why=f"grasp at {np.round(X_WG.translation(), 3)}, cost {grasp.cost:.2f}")

    def _still(self, memory: ArmMemory, cloud: PointCloud, t: float) -> bool:
        """True once the bin's points have stopped moving: their centroid moved less than
        ``still_tolerance`` since the last look (or the wait ran past ``max_still_wait_s``, or
        the bin looks empty). The first look of a pick only records."""
        if cloud.size() < self.params.min_object_points:
            return True
        p_centroid = cloud.xyzs().mean(axis=1)
        last = memory.data.pop("last_centroid", None)
        memory.data.setdefault("still_since", t)
        if last is not None and (np.linalg.norm(p_centroid - last) <= self.params.still_tolerance
                                 or t - memory.data["still_since"] > self.params.max_still_wait_s):
            memory.data.pop("still_since")
            return True
        memory.data["last_centroid"] = p_centroid
        return False

    def _grasp_an_object(self, cloud: PointCloud) -> GraspResult:
        """Tries the objects in the cloud from the highest down, grasping each by its upper half."""
        objects = sorted(segment_objects(cloud), key=lambda o: -o.xyzs()[2].max())
        grasp = GraspResult.none("no object has enough points")
        for target in objects[: self.params.objects_per_search]:
            grasp = select_grasp(cloud, self._rng, obstacles=self.workspace.own_bin.obstacles,
                                 gripper=open_gripper(), target=target, prefer="upper_half",
                                 params=self.params.pick_params)
            if grasp.found:
                break
        return grasp

    def _after_pick(self, context: Context, memory: ArmMemory, t: float) -> None:
        """Holds it: carry to the hand-over pose; closed on nothing: open, back off, retry."""
        X_now = self._X_WG(context)
        if not holds_object(self._wsg(context)):
            attempts = memory.counters.get("pick_attempts", 0) + 1
            memory.counters["pick_attempts"] = attempts
            if attempts >= self.params.max_pick_attempts:
                self._fail("giver grasp failed", t)
                self._finish(context, memory, t, f"{attempts} grasps closed on nothing")
                return
            plan = self._plan(X_now, WSG_CLOSED, t, [Move("open", X_now, WSG_OPEN, hold=GRIP_DURATION),
                                                      Move("back_off", backed_off(X_now, 0.1), WSG_OPEN)])
            self._go(memory, "recover", t, plan, why=f"fingers closed on nothing (attempt {attempts})")
            return
        p_GC = wsg_gripper_model(0.0).pad_center_G
        X_up = self._carry_start(X_now, p_GC, self._q(context))
        X_handover = self.workspace.X_WG_handover
        # Swing about the base (a straight line from the bin passes too close to it), then out and
        # down to just above the hand-over pose: out at the carry height the elbow would straighten.
        swing = swing_waypoints(X_up, self.workspace.p_WB, X_handover.multiply(p_GC), p_GC)
        swing[-1] = raised(swing[-1], X_handover.translation()[2] + self.params.offer_approach_height)
        X_handover = closest_equivalent_grasp(X_handover, swing[-1])  # the twin that turns the wrist less
        plan = self._plan(X_now, WSG_CLOSED, t, [
            Move("above_bin", X_up, WSG_CLOSED),
            *[Move(f"swing_{i}", X, WSG_CLOSED) for i, X in enumerate(swing)],
            Move("handover", X_handover, WSG_CLOSED),
            Move("hold_still", X_handover, WSG_CLOSED, hold=self.params.hold_still_s),
        ], carrying=True)
        self._go(memory, "carry", t, plan, why=f"holding, opening {self._wsg(context)[0]:.3f} m")

    def _carry_start(self, X_WG: RigidTransform, p_GC: np.ndarray, q: np.ndarray) -> RigidTransform:
        """Returns where the carry starts: ``carry_height`` above its bin's centre (what hangs below
        the pads clears the walls), straight above X_WG if the arm reaches there, else with the
        pads over the bin's centre (over a far corner the arm would be stretched straight, and
        the swing that follows ran its wrist into a joint limit)."""
        p_WBin = self.workspace.own_bin.center_W()
        X_up = raised(X_WG, max(p_WBin[2] + self.params.carry_height, X_WG.translation()[2]))
        if check_reachable(self._plant, X_up, q):
            return X_up
        shift = p_WBin - X_WG.multiply(p_GC)
        return RigidTransform(X_up.rotation(), X_up.translation() + [shift[0], shift[1], 0.0])

    def _retreat_distance(self, X_WG: RigidTransform, q: np.ndarray) -> float:
        """Returns how far the giver backs away along -G_y from X_WG: ``retreat_distance``, or less
        where that is out of reach or leaves its elbow within ``min_elbow_bend`` of straight
        (straining for a pose out of reach, the arm's elbow sank onto the receiver's forearm)."""
        for distance in np.linspace(self.params.retreat_distance, self.params.min_retreat_distance, 5):
            reach = check_reachable(self._plant, backed_off(X_WG, distance), q)
            if reach and abs(reach.q[3]) >= self.params.min_elbow_bend:
                return float(distance)
        return self.params.min_retreat_distance

    def _arrive(self, context: Context, memory: ArmMemory, t: float) -> None:
        """At the hand-over pose: offer (raise ``in_position``) if it still holds the object."""
        X_now, X_target = self._X_WG(context), memory.plan.poses[-1]
        if not holds_object(self._wsg(context)):
            self._fail("dropped in transfer", t)
            self._finish(context, memory, t, "arrived empty-handed: the object slipped out")
            return
        if np.linalg.norm(X_now.translation() - X_target.translation()) > self.params.arrival_tolerance:
            self._fail("unreachable", t)
            self._return_object(context, memory, t, f"did not reach the hand-over pose ({np.round(X_now.translation(), 3)})")
            return
        self._go(memory, "offer", t, why="at the hand-over pose: in_position = 1")

    def _offer(self, context: Context, memory: ArmMemory, t: float) -> None:
        """Waits for the receiver's ``grasped``; then opens and backs off along -G_y."""
        if self._peer(context, "peer_grasped"):
            X_now = memory.plan.poses[-1]
            distance = self._retreat_distance(X_now, self._q(context))
            plan = self._plan(X_now, WSG_CLOSED, t, [
                Move("open", X_now, WSG_OPEN, hold=GRIP_DURATION),
                Move("retreat", backed_off(X_now, distance), WSG_OPEN, hold=distance / self.params.retreat_speed),
            ])
            self._go(memory, "release", t, plan, why=f"peer grasped: open and back off {distance:.2f} m")
        elif t - memory.mode_since > self.params.wait_grasped_s:
            self._fail("timeout", t)
            self._return_object(context, memory, t, f"no grasped signal in {self.params.wait_grasped_s:.0f} s")

    def _return_object(self, context: Context, memory: ArmMemory, t: float, why: str) -> None:
        """Gives up holding: carries the object back over its own bin and releases it there."""
        X_now = self._X_WG(context)
        p_drop = self.workspace.own_bin.center_W() + [0.0, 0.0, self.params.release_height]
        X_drop = down_pose_near(p_drop, X_now)
        plan = self._plan(X_now, WSG_CLOSED, t, [
            Move("over_bin", X_drop, WSG_CLOSED),
            Move("release", X_drop, WSG_OPEN, hold=GRIP_DURATION),
        ], carrying=True)
        self._go(memory, "return_object", t, plan, why=why)

    def _after_retreat(self, context: Context, memory: ArmMemory, t: float) -> None:
        """Backed away (``in_position`` falls now): become RECEIVER, or done."""
        self.transfers += 1
        memory.counters["transfers"] = memory.counters.get("transfers", 0) + 1
        if memory.counters["transfers"] >= self.params.transfers:
            self._finish(context, memory, t, "retreated: in_position = 0, all transfers done")
            return
        memory.data["role"] = RECEIVER
        self.roles.append(RECEIVER)
        self._to_wait(context, memory, t, why="retreated: in_position = 0, now RECEIVER")

    # -- RECEIVER -------------------------------------------------------------------------------

    def _to_wait(self, context: Context, memory: ArmMemory, t: float, why: str = "objects settled") -> None:
        X_now, q = self._X_WG(context), self._q(context)
        reach = least_travel_grasp(self._plant, self.workspace.X_WG_wait, q, approach_distance=0.0)
        if reach is None:  # no IK solution: let differential IK get as close as it can
            moves = [Move("wait_pose", closest_equivalent_grasp(self.workspace.X_WG_wait, X_now), WSG_OPEN)]
        else:  # along the joint-space line: the wait posture is the one IK chose
            moves = [*self._joint_moves(q, reach[1], WSG_OPEN, "to_wait"), Move("wait_pose", reach[0], WSG_OPEN)]
        plan = self._plan(X_now, WSG_OPEN, t, moves)
        memory.counters["receive_attempts"] = 0
        memory.counters["searches"] = 0
        self._go(memory, "to_wait", t, plan, why=why)

    def _wait_giver(self, context: Context, memory: ArmMemory, t: float) -> None:
        """Waits for ``in_position``; then perceives the zone, chooses a grasp and approaches."""
        if not self._peer(context, "peer_in_position"):
            if t - memory.mode_since > self.params.wait_in_position_s:
                self._fail("timeout", t)
                self._finish(context, memory, t, f"no in_position signal in {self.params.wait_in_position_s:.0f} s")
            return
        if t < memory.data.get("next_search", 0.0):
            return
        X_now = self._X_WG(context)
        choice = self._choose_handover_grasp(context, X_now)
        if choice is None:  # look again a little later: a swinging object looks different
            searches = memory.counters.get("searches", 0) + 1
            memory.counters["searches"] = searches
            memory.data["next_search"] = t + self.params.search_interval_s
            if searches >= self.params.max_grasp_searches:
                self._fail("receiver grasp failed", t)
                self._finish(context, memory, t, f"{searches} hand-over grasp searches found nothing")
            return
        memory.counters["searches"] = 0
        X_WG, memory.data["receive_opening"], memory.data["receive_widest"], q_pre = choice
        plan = self._plan(X_now, WSG_OPEN, t, [
            *self._joint_moves(self._q(context), q_pre, WSG_OPEN, "to_pre_grasp"),
            Move("pre_grasp", backed_off(X_WG, self.params.approach_distance), WSG_OPEN),
            Move("grasp", X_WG, WSG_OPEN, hold=self.params.approach_distance / self.params.approach_speed),
        ])
        memory.data["receive_at"] = X_WG
        self._go(memory, "approach", t, plan, why=f"hand-over grasp at {np.round(X_WG.translation(), 3)}")

    def _close_if_arrived(self, context: Context, memory: ArmMemory, t: float) -> None:
        """Closes once the gripper is at the grasp pose; an arm that lags gets ``arrival_wait_s``
        more, then backs off and tries again (closing short of the pose pushes the object)."""
        X_now, X_WG = self._X_WG(context), memory.data["receive_at"]
        p_GC = wsg_gripper_model(0.0).pad_center_G
        off = np.linalg.norm(X_now.multiply(p_GC) - X_WG.multiply(p_GC))
        turn = X_now.rotation().InvertAndCompose(X_WG.rotation()).ToAngleAxis().angle()
        if off <= self.params.grasp_tolerance and turn <= self.params.grasp_angle_tolerance:
            plan = self._plan(X_WG, WSG_OPEN, t, [Move("close", X_WG, WSG_CLOSED, hold=GRIP_DURATION)])
            self._go(memory, "closing", t, plan, why="at the grasp pose: close")
        elif t - memory.plan.end_time > self.params.arrival_wait_s:
            self._retry_receive(context, memory, t, f"did not reach the grasp pose (pads {off * 100:.1f} cm, "
                                                    f"{np.rad2deg(turn):.0f} deg off)")

    def _choose_handover_grasp(self, context: Context,
                               X_now: RigidTransform) -> tuple[RigidTransform, float, float, np.ndarray] | None:
        """Returns a reachable receiver grasp from a fresh zone cloud (Algorithm 1), the finger
        opening at which its pads touch the width seen between them, the widest opening at which
        they may stop (``max_wider``; inf where the width was not seen) and the joints of its
        pre-grasp pose (inverse kinematics), or None."""
        ws = self.workspace
        with self.grasp_watch, self.handover_watch:
            cloud = self._cloud(context, self._zone_cameras, ws.zone)
            own = giver_mask(cloud.xyzs().T, X_now, self._wsg(context)[0], margin=self.params.own_gripper_margin)
            cloud = subset(cloud, ~own)  # its own gripper, waiting in the zone, is not the object
            if cloud.size() < self.params.min_zone_points:
                return None
            opening = estimate_giver_opening(cloud.xyzs().T, ws.X_WG_peer_handover) if self.params.estimate_opening else None
            self.opening_estimates.append(opening)
            giver_opening = WSG_OPEN if opening is None else min(WSG_OPEN, opening + self.params.opening_margin)
            w1, w2, w3 = self.params.grasp_weights
            params = HandoverGraspParams(w1=w1, w2=w2, w3=w3, approach_W=tuple(ws.approach_W), fallback_W=tuple(ws.fallback_W))
            result = select_handover_grasp(cloud, ws.X_WG_peer_handover, giver_opening, self._rng, params)
        if not result.found:
            return None
        with self.plan_watch:
            q = self._q(context)
            opened = opened_giver_boxes(ws.X_WG_peer_handover, self.params.open_clearance)
            tried = 0
            for index in result.candidate_order:
                if tried >= self.params.max_reach_checks:
                    break
                X = result.candidate_X_WG[index]
                X_WG = RigidTransform(RotationMatrix(X[:3, :3]), X[:3, 3])
                if clashes_with_opened_giver(X_WG, opened):
                    continue
                tried += 1
                reach = least_travel_grasp(self._plant, X_WG, q, self.params.approach_distance,
                                           self.params.max_approach_travel)
                if reach is not None:
                    width = result.candidate_widths[index]
                    touching = touching_opening(width)
                    widest = touching + self.params.max_wider if width >= params.min_seen_width else np.inf
                    return reach[0], touching, widest, reach[1]
        return None

    def _carry_joints(self, X_back: RigidTransform, X_swung: RigidTransform, X_over: RigidTransform,
                      q_now: np.ndarray) -> tuple[list[np.ndarray], RigidTransform] | None:
        """Returns the joint way points of the carry from the hand-over to above its bin and its
        final pose, or None without an IK solution.

        First the swing about its base, at the hand-over's height, by joint 1 alone with the
        rest of the posture kept (differential IK following the swing in task space drifted into
        postures it could not leave); then a straight joint-space line to the top-down pose over
        the bin (``least_travel_grasp``). Where joint 1 would pass its limit, the joint-space
        line goes straight from the hand-over.
        """
        at_back = check_reachable(self._plant, X_back, q_now)
        if not at_back:
            return None
        p_WB, p_GC = self.workspace.p_WB, wsg_gripper_model(0.0).pad_center_G
        heading = lambda X: float(np.arctan2(*(X.multiply(p_GC) - p_WB)[1::-1]))  # noqa: E731
        sweep = (heading(X_swung) - heading(X_back) + np.pi) % (2 * np.pi) - np.pi
        q_swung = at_back.q.copy()
        q_swung[0] += sweep
        lower, upper = self._plant.GetPositionLowerLimits(), self._plant.GetPositionUpperLimits()
        waypoints = [at_back.q, q_swung] if lower[0] <= q_swung[0] <= upper[0] else [at_back.q]
        over = least_travel_grasp(self._plant, X_over, waypoints[-1], approach_distance=0.0)
        return None if over is None else ([*waypoints, over[1]], over[0])

    def _joint_moves(self, q_from: np.ndarray, q_to: np.ndarray, opening: float, label: str,
                     speed: float | None = None) -> list[Move]:
        """Returns key frames along the joint-space line from ``q_from`` to ``q_to`` (the last
        one excluded: the caller ends on its exact pose), timed by ``speed`` (rad/s, largest
        joint; default ``approach_joint_speed``)."""
        poses = joint_path_poses(self._plant, q_from, q_to)
        step = float(np.max(np.abs(np.asarray(q_to) - q_from))) / len(poses)
        hold = max(step / (speed or self.params.approach_joint_speed), 0.05)
        return [Move(f"{label}_{i}", X, opening, hold=hold) for i, X in enumerate(poses[:-1])]

    def _after_receive(self, context: Context, memory: ArmMemory, t: float) -> None:
        """Checks the grip once the fingers have stopped: holds it -> raise ``grasped``; else open,
        back off and retry. Fingers still closing after ``GRIP_DURATION`` are pushing the object
        round in the giver's grip with one pad (or closing on nothing): they are given at most
        ``grip_settle_s`` more to stop."""
        (opening, rate), expected = self._wsg(context)[:2], memory.data.get("receive_opening", 0.0)
        if abs(rate) > self.params.grip_still_rate and t - memory.plan.end_time < self.params.grip_settle_s:
            return
        widest = memory.data.get("receive_widest", np.inf)
        if (abs(rate) <= self.params.grip_still_rate and holds_object(self._wsg(context))
                and expected - self.params.width_tolerance <= opening <= widest):
            self._go(memory, "holding", t, why=f"holding, opening {opening:.3f} m: grasped = 1")
            return
        self._retry_receive(context, memory, t, f"fingers at {opening:.3f} m, expected {expected:.3f} m "
                                                f"to {widest:.3f} m")

    def _retry_receive(self, context: Context, memory: ArmMemory, t: float, why: str) -> None:
        """Opens and backs off to grasp again from a fresh cloud, or gives up after the last attempt."""
        X_now = self._X_WG(context)
        attempts = memory.counters.get("receive_attempts", 0) + 1
        memory.counters["receive_attempts"] = attempts
        back = backed_off(X_now, self.params.approach_distance)
        plan = self._plan(X_now, self._wsg(context)[0], t, [Move("open", X_now, WSG_OPEN, hold=GRIP_DURATION),
                                                            Move("back_off", back, WSG_OPEN)])
        if attempts >= self.params.max_receive_attempts:
            self._fail("receiver grasp failed", t)
            self._finish(context, memory, t, f"{why} ({attempts} attempts)", plan=plan)
            return
        self._go(memory, "regrasp", t, plan, why=f"{why} (attempt {attempts})")

    def _holding(self, context: Context, memory: ArmMemory, t: float) -> None:
        """Waits for the giver to back away (``in_position`` falls), then delivers to its bin."""
        if self._peer(context, "peer_in_position"):
            if t - memory.mode_since > self.params.wait_retreat_s:
                self._fail("timeout", t)
                self._finish(context, memory, t, f"the giver did not retreat in {self.params.wait_retreat_s:.0f} s",
                             park=False)
            return
        X_now = self._X_WG(context)
        if not holds_object(self._wsg(context)):
            self._fail("knocked out while retreating", t)
            self._finish(context, memory, t, "lost the object while the giver retreated")
            return
        p_GC = wsg_gripper_model(0.0).pad_center_G
        X_back = backed_off(X_now, self.params.approach_distance)
        swing = swing_waypoints(X_back, self.workspace.p_WB, self.workspace.own_bin.center_W(), p_GC)
        # Over the bin it turns top-down, the object below its pads: its wrist stays above the
        # bin's walls, and once open it rises away along -G_y, the object falling free.
        p_W_over = self.workspace.own_bin.center_W() + [0.0, 0.0, self.params.release_height + p_GC[1]]
        X_over = down_pose_near(p_W_over, swing[-1])
        back = Move("back_off", X_back, WSG_CLOSED, hold=self.params.approach_distance / self.params.approach_speed)
        carry = self._carry_joints(X_back, swing[-1], X_over, self._q(context))
        if carry is None:  # no IK solution: swing in task space and let differential IK follow
            plan = self._plan(X_now, WSG_CLOSED, t, [
                back, *[Move(f"swing_{i}", X, WSG_CLOSED) for i, X in enumerate(swing)],
                Move("over_bin", X_over, WSG_CLOSED)], carrying=True)
        else:
            waypoints, X_end = carry
            moves = [back]
            for i, (q_a, q_b) in enumerate(zip(waypoints[:-1], waypoints[1:])):
                moves += self._joint_moves(q_a, q_b, WSG_CLOSED, f"carry{i}", self.params.carry_joint_speed)
                moves.append(Move(f"carry{i}_end", gripper_pose(self._plant, self._plant_context, q_b), WSG_CLOSED,
                                  hold=0.3))
            moves.append(Move("over_bin", X_end, WSG_CLOSED, hold=0.3))
            plan = self._plan(X_now, WSG_CLOSED, t, moves)
        self._go(memory, "deliver", t, plan, why="giver clear (in_position = 0): carry to its bin, grasped = 0")

    def _drop(self, context: Context, memory: ArmMemory, t: float) -> None:
        """Over its bin: release and rise (only if the gripper is really above the bin)."""
        X_now = self._X_WG(context)
        bin_view = self.workspace.own_bin
        p_RG = bin_view.X_WR.inverse().multiply(X_now.multiply(wsg_gripper_model(0.0).pad_center_G))
        inside = np.all(np.abs(p_RG[:2] - np.asarray(bin_view.region.center)[:2])
                        <= 0.5 * np.asarray(bin_view.region.size)[:2] - 0.05)
        if not inside and t - memory.plan.end_time <= self.params.arrival_wait_s:
            return  # the arm may lag behind its plan: give it a little longer
        if not inside:
            self._fail("unreachable", t)
            self._finish(context, memory, t, f"did not get above its bin ({np.round(X_now.translation(), 3)})", park=False)
            return
        plan = self._plan(X_now, WSG_CLOSED, t, [
            Move("release", X_now, WSG_OPEN, hold=GRIP_DURATION),
            Move("rise", raised(X_now, X_now.translation()[2] + 0.1), WSG_OPEN),
        ])
        self._go(memory, "drop", t, plan, why="above its bin: release")

    def _after_delivery(self, context: Context, memory: ArmMemory, t: float) -> None:
        """Released over its bin: become GIVER, or done."""
        self.transfers += 1
        memory.counters["transfers"] = memory.counters.get("transfers", 0) + 1
        if memory.counters["transfers"] >= self.params.transfers:
            self._finish(context, memory, t, "released over its bin, all transfers done", park=False)
            return
        memory.data["role"] = GIVER
        self.roles.append(GIVER)
        memory.counters["pick_attempts"] = 0
        memory.counters["searches"] = 0
        self._go(memory, "settle", t, why="released over its bin, now GIVER")

"""Design 3, ``single``: one controller for both arms, with a joint state machine and joint plans.

One ``LeafSystem`` (``SingleController``) reads both arms' states, both grippers' states and the
cameras of both bins, and commands both grippers' poses and openings. It runs the joint state
machine of the paper's Fig. 5: each arm picks on its own, but after every grasp and every drop
the arm that finishes first waits for the other; then both move on one jointly planned path
(key frames at shared times), together whenever a whole-arm check of that path says the links
keep clear of each other, else taking turns (schedule ``checked``, below). In ``crossing`` the
check passed on every joint move measured (60 trials): both arms swap bins at once, as in the
paper, and return at once.

Each arm's own transitions::

    start --settled--> choose --grasp found--> pick --holds--> lift --at the hold pose--> wait_carry
                        ^  ^  |  |               |               |
                        |  |  |  |               |               +--slipped out--------> recover --+
                        |  |  |  |               +--closed on nothing------------------> recover --+
                        |  |  |  +--no grasp yet (pause, look again)-------------------> recover --+
                        |  +--|------------------------------------------------------(retry)-------+
                        |     +--no own object left / max_grasp_searches found no grasp--> done
                        |
                        +--(return plan done)-- return        carry --arrived--> release --opened--> wait_return

The joint transitions (both arms at once, one joint plan; ``next_joint_move``), taken when every
arm stands still in a waiting mode (wait_carry, aside, wait_return, clear, done)::

    schedule "together" (the paper, unchecked):
        all holding arms in wait_carry           ==> carry  (lift -> drop-off), done arms -> park
        all arms in wait_return                  ==> return (drop-off -> survey)
    schedule "one_at_a_time" (taking turns):
        an arm in wait_return (at its drop-off)  ==> clear  (-> its waiting pose; the other holds still)
        else an arm holds an object              ==> carry for the first of them (far arm first),
                                                     aside (-> its waiting pose, still holding) for the others
        else arms in clear                       ==> return (waiting pose -> survey)
    schedule "checked" (the default): first the together moves (``together_moves``), each
    planned with d, then with each larger ``retry_d``, and taken if the predicted whole-arm
    distance along it keeps ``clearance``; if none passes, the "one_at_a_time" move:
        all holding arms in wait_carry           ==> carry for all (the paper's swap)
        all arms in wait_return                  ==> return for all
        an arm in wait_return, another holding   ==> clear for the first while the second carries
        otherwise (or no together move passes)   ==> as "one_at_a_time"

* ``wait_carry``: the arm holds its object at its hold pose, above the bin it grasped from.
* ``wait_return``: the arm stands still, open, at its drop-off, above the bin it dropped into.
* ``aside`` / ``clear``: at its waiting pose (``Layout.wait``), holding its object / empty: the
  turns of ``one_at_a_time``, and of ``checked`` when a together move fails its check. As in
  Fig. 5, the arm that finishes first waits above the bin it is about to use: after a drop,
  its source bin (it grasps there next); after a grasp, the bin it grasped from (where the
  swap would collide, the bin it carries to is the one the other arm is still leaving). The
  waiting pose is high (``wait_z``) over the corner of that bin's footprint on the arm's own
  side (``waiting_pose``), at least ``d`` from the other arm's drop-off spots.
* ``done``: nothing left to pick; it takes part in the others' joint plans from its park pose
  (outside both bins: it uses no bin any more). The ``together`` schedule has no waits of this
  kind (both arms move at once).
* A grasp that closes on nothing (or never closes), or whose object slips out during the lift,
  is retried from a fresh cloud, grasps like the failed ones last (``same_grasp``); after
  ``max_attempts`` failures near one spot (where the pads closed) that object is given up on,
  all of it (``given_up_points``; the trial's failure reason says so), and the arm goes on with
  the rest. A search that finds no grasp is repeated after a pause (``search_pause_s``), up to
  ``max_grasp_searches`` in a row.
* Own objects only (``crossing``): each arm's source bin is the other arm's destination. Once an arm has
  delivered and left the drop-off (cleared out, or returned with the other arm; at the latest
  just before the owner chooses again), the controller looks at that bin again: of the new objects near the
  drop-off since the owner's last look (from its hold pose; the owner has not touched the bin
  since), the one with the carried object's colour (else the largest) is the delivered object,
  grown to all its points of that colour (a delivery that knocks an own object aside and lands
  where it lay is mostly not new; ``delivered_points``), and the owner tracks those points from
  look to look and never grasps them; an own object that has not moved stays own even when a
  delivered one touches it (``mostly_marked_objects``). With the arms facing each other across
  the fence (``Layout.facing``), nothing more than ``fence_reach`` beyond the fence is an arm's
  own: its objects start on its side, and the other arm delivers into the other half. Grasps are sampled on one own object at a time (segments,
  the top of a pile first), checked against the whole cloud; an arm is done when no own points
  are left. Each delivery goes to the candidate drop-off (``drop_spots``) farthest from what
  lies in the bin already, released low (``drop_height``) inside the arm's own half of the bin.

Joint paths (``planner``): ``"qcqp"`` is the paper's Algorithm 2 (``plan_recursive`` with the
exact QCQP step, depth ``depth``, minimum end-effector distance ``d``); ``"clearance"`` is its
baseline, each moving arm passing a hand-designed clearance point (``plan_clearance_point``). Both
plan positions only; orientations are slerped between the ends. Key frames are equally spaced
in time (as in Algorithm 2); the duration is the shortest that keeps every segment within
the speed limit. An arm that stays put is part of the plan too (its start = its end): both
planners keep it there (``waits``), though the QCQP may push it aside.

The geofence (``crossing_fence``) is the paper's "vertical plane splitting the boxes by half
along the symmetric axis", computed from the scenario: the vertical plane through the two bin
centres. In ``crossing`` the arms face each other across the bins, so this plane (x = 0.55) is
also the bisector of the bases (the paper's symmetric axis; ``straddles``): every pose of an arm
lies on its own side, in the halves of both bins nearer its base (``facing_layout``; its
objects start there), and the joint plans are fenced (Eq. (2): the planned mid-points keep
``fence_margin`` from the plane). With both bases on one side of the bins (side by side),
the normal points away from the bases, ``far_arm`` keeps to the far halves and the other arm
to the near halves, and only the ``together`` schedule fences the plans.

Why the check (``checked``): only the end effectors are planned, as in the paper, so the links
can still meet. The single controller knows both arms, so before every joint move it predicts
where both arms' links will be along the planned path (``single_together.ArmClearance``: the
pose controllers' differential IK stepped along the plan, SceneGraph's signed distance between
the two arms' link and gripper geometry every 0.1 s) and moves the arms together only when
they keep ``clearance`` apart. In ``crossing`` each arm's links stay on its own side of the
fence and every swap passes (predicted 0.08 m; the monitor measures the same within the arms'
tracking error). With the bases side by side (both arms at x = 0, as in ``shared_bin``), each
arm would reach over the other into the far half of its bin: the two links' top-view lines
cross, at the crossing the far arm's forearm is as high as the near arm's wrist, and the
predicted links interpenetrate by 9-17 cm, so the swap never passes and the arms take turns
(the test builds that layout; ``schedule="together"`` keeps the paper's unchecked swap for
measuring such contacts). Every executed plan's predicted whole-arm distance is in the notes
(``move_counts``); the trial monitor measures the real one either way; nothing here hides a
contact.

Tasks: one layout (``layout_for``) for every task, from each arm's route (source bin ->
destination bin, ``SCENARIO_ROUTES``). In ``crossing`` each arm has its own source bin, the
other's destination. In ``shared_bin`` both arms clear ``bin_source`` into ``bin_destination``
with no dead band:

* In its turn an arm tries first the objects it reaches best (``_grasp_order``: centre nearer
  its base than the other's), then the others, anywhere in the bin, the middle strip included,
  which design 1 never touches; each grasp is checked for reach (see below).
* One arm at a time in each bin (``bins_in_use``). The first arm in ``order`` picks first; the
  other waits at its park pose meanwhile: the one wait that stays at the park pose, because the
  picking arm may reach anywhere in the bin, also below the corner where the waiting pose is.
  After that the work is pipelined: as one arm carries out of the source bin, the other returns
  into it (one joint plan) and picks while the first releases; the first clears out (to its
  waiting pose above the source bin's corner on its own side) once the second holds its object
  above the bin, and the second carries as the first returns.
* The destination is no arm's source, so nobody looks into it: each delivery goes to the
  drop-off spot farthest from the earlier drop-offs into it (``_bin_contents``).

In every task an object that slips out during the lift is seen at once (the fingers close on
nothing) and the arm chooses again instead of carrying nothing. In ``shared_bin`` each carry
swings the arm around its base to the bin behind it (``Layout.swings``), which an arm at a far,
nearly straight reach cannot do: the differential IK flips the elbow there and stalls. So such
an arm only takes grasps within ``max_reach`` of its base that it reaches from above with the
elbow bent (``min_elbow_bend``); an arm that lags its command by more than ``stall_tolerance``
(``_stalled``) or ends a lift or a carry more than ``arrival_tolerance`` from its target could
not follow its plan (its links are not where the joint plans assume): both arms stop where they
stand (failure ``unreachable``).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from scipy.spatial import cKDTree
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.perception import PointCloud
from pydrake.systems.framework import Context, Diagram, DiagramBuilder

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
from bimanual.designs.base import ControllerStats
from bimanual.skills.grasping import flipped_grasp, open_gripper, select_grasp, wsg_gripper_model
from bimanual.skills.motion import add_pose_controller, check_reachable
from bimanual.skills.perception import camera_pose, region_model_boxes, segment_objects, subset
from bimanual.planning.geofence import geofence_between
from bimanual.planning.qcqp import Geofence, solve_step_exact
from bimanual.planning.recursive_planner import JointPlan, PlanningError, abruptness, plan_clearance_point, plan_recursive
from bimanual.station.scenario import Scenario
from bimanual.planning.clearance import ArmClearance
from bimanual.station.builder import base_pose, region_pose, station_plant
from bimanual.skills.trajectories import WSG_CLOSED, WSG_OPEN, KeyframePlan, Move, backed_off, plan_moves, pose_distance, raised

PLANNERS = ("qcqp", "clearance")
SCHEDULES = ("checked", "one_at_a_time", "together")
WAITING_MODES = ("wait_carry", "aside", "wait_return", "clear", "done")  # joint transitions start from these
IDLE_MODES = ("start", *WAITING_MODES)  # time spent here is time spent waiting (for the other arm or for nothing)
JOINT_MODES = ("carry", "aside", "clear", "return", "done")  # modes whose plans are joint plans
ELBOW = 3  # index of the iiwa's elbow joint (joint 4) in an arm's positions


@dc.dataclass(frozen=True)
class RolePose:
    """Where an arm drops off, parks and passes its clearance point (``layout_for``).

    ``drop_along_normal`` goes from the destination bin's centre into the arm's own side of the
    fence (``together``) or toward the bases (``one_at_a_time``); ``clearance_along_normal`` into
    its own side of the fence from the midpoint of its source and destination bins; ``park_ahead`` from its base
    toward the source bins; ``drop_toward_base`` and ``park_outward`` go along the bases' line,
    toward the arm's own base side; heights are world heights of the gripper frame (m). With
    the arms facing each other across the fence (``facing_layout``), ``drop_along_normal`` and
    ``clearance_along_normal`` go into the arm's own side, ``drop_toward_base`` away from the
    other bin, ``park_ahead`` from the base toward the fence, and ``park_outward`` is unused.
    """

    drop_along_normal: float
    drop_toward_base: float
    drop_height: float
    park_ahead: float
    park_outward: float
    park_height: float
    clearance_along_normal: float
    clearance_height: float


@dc.dataclass(frozen=True)
class SingleParams:
    """Settings of the single-controller design.

    Attributes:
        planner: ``"qcqp"`` (Algorithm 2) or ``"clearance"`` (the hand-designed baseline).
        schedule: ``"checked"``: every joint move is first tried with the arms moving together
            (``together_moves``) and taken so if the predicted whole-arm distance along it keeps
            ``clearance`` (``single_together.ArmClearance``), else the arms take turns as in
            ``one_at_a_time``; ``"one_at_a_time"``: one arm at a time reaches into the other's bin
            while the other waits above its own (``Layout.wait``); ``"together"``: both swap bins
            at once, as in the paper, unchecked (in ``crossing`` the links then touch, see the
            module docstring).
        depth: Algorithm 2's recursion depth (2^depth + 1 key frames).
        d: Minimum end-effector distance at the planned key frames (m): the gripper's size.
        retry_d: Larger ``d`` a together move is planned with again when its plan with ``d``
            fails the whole-arm check (``checked``) (m).
        clearance: The least predicted whole-arm distance along a together move (``checked``) (m):
            the predicted distance is that of the arms following the plan exactly (differential
            IK, as the pose controllers), and the arms lag by up to ~5 cm on the real plant.
        fence_margin: How far from the geofence each planned mid-point stays (m).
        fence_reach: With the arms facing each other across the fence (``Layout.facing``), an arm
            takes as its own only points at most this far beyond the fence, on the other arm's
            side (m): what lies farther over is the other arm's delivery.
        far_arm: Arm 1 of the joint plans, on the fence normal's side: with the bases side by
            side, the arm that keeps to the far halves of the bins.
        far, near: Drop-off, park and clearance poses of the far and the near arm (``together``,
            bases side by side).
        alone: Those of either arm otherwise. In ``crossing`` (arms facing each other) every
            schedule uses them, on the arm's own side of the fence. With the bases side by side,
            ``one_at_a_time`` and ``checked`` use them: both arms reach the near half of the
            other's bin (``far_arm`` reaches little beyond the fence there) and park outside
            both bins when done; the plans are not fenced there.
        drop_spots: Where an arm may drop off, as (toward its base along the bases' line, into its
            own side of the fence; facing: away from the other bin, into its own half) offsets
            from its drop-off pose (m); it takes the one farthest
            from what lies in the bin already (``SingleController._drop_spot``). None goes nearer
            the bin's near wall (objects dropped there tip over it), nor within ~9 cm of the wall
            between the bins (in ``crossing``; a can dropped 6.5 cm from it came to rest on its
            rim, outside the bin).
        survey_offset: How far into its own side of the fence (from the source bin's centre)
            an arm waits to choose a grasp, and holds its object after the lift (m).
        survey_z: Height of that survey pose (m).
        wait_inset: How far inside the bin's walls (in the floor plane) an arm waits above the
            bin it will use next (``Layout.wait``) (m).
        wait_z: Height of that waiting pose (m): high, so that the other arm's forearm passes
            below the waiting arm's links when it delivers into the same bin.
        lift_z: Height to which a grasped object is first lifted straight up (m).
        settle_s: Wait this long at the start for spawned objects to settle (s).
        min_object_points: Fewer cloud points of the arm's own objects than this in its source
            bin means it is done.
        own_radius: How far a point may move between two looks at a bin and still be the same (m).
            Objects the other arm delivered are tracked this way from their release, so an arm
            never takes back what the other brought.
        delivery_reach: A delivered object lands this close (horizontally) to the drop-off (m).
        foreign_growth: A point first seen this close to a delivered object's is part of it (m).
        colour_tolerance: Largest distance of a point's colour (``chromaticity``) from the carried
            object's, seen at its grasp, for the point to be part of it after its delivery
            (``delivered_points``). The objects' colours lie >= 0.15 apart but for the sugar box
            and the soup can (0.04).
        still_radius: An own point of the last look this close to a point now: that object has not
            moved, and stays the arm's own even if a delivered object touches it
            (``mostly_marked_objects``) (m).
        objects_per_search: Objects (segments of the own cloud, highest first) tried per search.
        num_candidates: Grasp candidates sampled per object, times (1 + fruitless searches).
        max_attempts: Failed grasps near one spot before that object is given up on.
        max_grasp_searches: Grasp searches in a row that find nothing before the arm stops.
        give_up_radius: Cloud points this close to a given-up spot are ignored, with the rest of
            their object (``given_up_points``) (m).
        reach_checks: Grasp candidates (cheapest first) checked for reachability by IK.
        reach_rolls: Rolls about the closing axis tried for a candidate whose spot the arm reaches
            but not its orientation, each both ways (rad; ``SingleController._reachable_grasp``).
        search_pause_s: How long an arm waits after a grasp search that found nothing before it
            looks again (s): the objects settle (one that just slipped out may still roll).
        slip_settle_s: How long an arm stands open after its object slipped out in the lift (s).
        carry_speed: Speed limit of the joint plans' fastest segment (m/s).
        lift_speed: Speed of the lift (m/s): slow, so the object does not swing.
        max_angular_speed: Gripper angular speed limit (rad/s).
        arrival_tolerance: An arm farther than this from its target at the end of a lift or a
            carry did not follow its plan: both arms stop (failure ``unreachable``) (m).
        min_elbow_bend: The least elbow bend (joint 4, rad, the default posture's way) of a grasp
            of an arm whose carry swings around its base (``SingleController._reachable_grasp``).
        max_reach: The farthest (horizontally, from its base) such an arm grasps (m).
        stall_tolerance: Such an arm lagging its commanded pose by more than this stops both
            arms (``SingleController._stalled``) (m).
        swing_angle: A carry swings around the base if the source and destination bins lie this
            far apart in bearing from the base (rad; ``Layout.swings``).
        release_hold_s: How long the arm stands still while opening at the drop-off (s): the
            object falls and settles meanwhile (the delivered object is seen at the end).
        release_lower: How far below its drop-off pose the arm lowers the object before it
            opens (m): a short fall does not topple tall objects onto the others.
        period_s: Controller update period (s).
    """

    planner: str = "qcqp"
    schedule: str = "checked"
    depth: int = 4
    d: float = 0.25
    retry_d: tuple[float, ...] = (0.35, 0.45)
    clearance: float = 0.06
    fence_margin: float = 0.03
    fence_reach: float = 0.03
    far_arm: str = "right"
    far: RolePose = RolePose(drop_along_normal=0.06, drop_toward_base=0.08, drop_height=0.30,
                             park_ahead=0.60, park_outward=0.35, park_height=0.30,
                             clearance_along_normal=0.12, clearance_height=0.40)
    near: RolePose = RolePose(drop_along_normal=0.22, drop_toward_base=0.11, drop_height=0.60,
                              park_ahead=0.35, park_outward=0.25, park_height=0.50,
                              clearance_along_normal=0.16, clearance_height=0.60)
    alone: RolePose = RolePose(drop_along_normal=0.12, drop_toward_base=0.06, drop_height=0.45,
                               park_ahead=0.25, park_outward=0.30, park_height=0.60,
                               clearance_along_normal=0.16, clearance_height=0.60)
    drop_spots: tuple[tuple[float, float], ...] = ((0.0, 0.0), (-0.07, 0.0), (0.04, 0.0),
                                                   (0.0, -0.04), (-0.07, -0.04))
    survey_offset: float = 0.10
    survey_z: float = 0.50
    wait_inset: float = 0.02
    wait_z: float = 0.75
    lift_z: float = 0.45
    settle_s: float = 0.5
    min_object_points: int = 40
    own_radius: float = 0.03
    delivery_reach: float = 0.2
    foreign_growth: float = 0.05
    colour_tolerance: float = 0.1
    still_radius: float = 0.01
    objects_per_search: int = 3
    num_candidates: int = 100
    max_attempts: int = 3
    max_grasp_searches: int = 3
    give_up_radius: float = 0.06
    reach_checks: int = 8
    reach_rolls: tuple[float, ...] = (0.2, 0.4, 0.6)
    search_pause_s: float = 0.5
    slip_settle_s: float = 1.0
    carry_speed: float = 0.3
    lift_speed: float = 0.15
    max_angular_speed: float = 0.8
    arrival_tolerance: float = 0.05
    min_elbow_bend: float = 0.3
    max_reach: float = 0.72
    stall_tolerance: float = 0.2
    swing_angle: float = np.pi / 2
    release_hold_s: float = 1.0
    release_lower: float = 0.1
    period_s: float = 0.05

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise ValueError(f"planner={self.planner!r}; expected one of {PLANNERS}")
        if self.schedule not in SCHEDULES:
            raise ValueError(f"schedule={self.schedule!r}; expected one of {SCHEDULES}")

    def role(self, arm: str) -> RolePose:
        """Returns the drop-off, park and clearance offsets of an arm."""
        if self.schedule != "together":
            return self.alone
        return self.far if arm == self.far_arm else self.near

    @property
    def fenced(self) -> bool:
        """Whether the joint plans keep to the geofence (``together`` only)."""
        return self.schedule == "together"


# --- The layout: fence, poses, derived from the scenario -------------------------------------


def crossing_fence(p_WB1: np.ndarray, p_WB2: np.ndarray, p_WC1: np.ndarray, p_WC2: np.ndarray,
                   margin: float = 0.0) -> Geofence:
    """Returns the vertical plane through two bin centres: the paper's plane "splitting the boxes
    by half along the symmetric axis".

    Its normal points to arm 1's side. With the bases on opposite sides of the plane (``straddles``:
    the arms face each other across the bins, the layout the paper's fence implies), that is the side of
    arm 1's base: each arm keeps to the halves of both bins nearer its own base. With both bases
    on one side, it points away from the bases: arm 1 keeps to the far halves.

    Args:
        p_WB1, p_WB2: The two arm bases in world (arm 1 first).
        p_WC1, p_WC2: The two bin centres in world.
        margin: Each planned mid-point stays this far from the plane (m).

    Returns:
        The fence (normal toward arm 1's side).

    Raises:
        ValueError: the bin centres coincide in the floor plane, or both bases lie on the plane.
    """
    p_WB1, p_WB2, p_WC1, p_WC2 = (np.asarray(p, dtype=float) for p in (p_WB1, p_WB2, p_WC1, p_WC2))
    along = p_WC1 - p_WC2
    along[2] = 0.0
    if np.linalg.norm(along) < 1e-9:
        raise ValueError("the two bin centres coincide in the floor plane: no plane passes through both")
    n = np.cross(along / np.linalg.norm(along), [0.0, 0.0, 1.0])
    p_WC = 0.5 * (p_WC1 + p_WC2)
    s1, s2 = n @ (p_WB1 - p_WC), n @ (p_WB2 - p_WC)
    if s1 * s2 < 0:  # the bases straddle the plane: arm 1's side is its base's
        return Geofence.through(p_WC, np.sign(s1) * n, margin)
    ahead = -(s1 + s2)  # both on one side: the normal points away from them
    if abs(ahead) < 1e-9:
        raise ValueError("both arm bases lie on the plane through the bins: no side of it is either arm's")
    return Geofence.through(p_WC, np.sign(ahead) * n, margin)


def straddles(fence: Geofence, p_WB1: np.ndarray, p_WB2: np.ndarray) -> bool:
    """True if arm 1's base lies on the fence's normal side and arm 2's on the other: the arms
    face each other across the fence, and each can work on its own side of it with all its links."""
    n = fence.normal
    return bool(n @ np.asarray(p_WB1, dtype=float) > fence.offset > n @ np.asarray(p_WB2, dtype=float))


@dc.dataclass(frozen=True)
class Layout:
    """What the single controller knows of the workspace, all derived from the scenario.

    One layout for every task the design attempts: each arm has a route (source bin ->
    destination bin); in ``crossing`` the routes are swapped, in ``shared_bin`` both arms share
    both bins (``shares``).

    Attributes:
        order: (arm 1, arm 2) of the joint plans, also the turn order: arm 1 is on the fence
            normal's side (its base's side when the arms face each other; with the bases side by
            side, the far side).
        fence: The geofence of the planned mid-points (``layout_fence``).
        p_WB: {arm: base position}.
        source, destination: {arm: the bin it picks from / drops into}.
        survey: {arm: where it waits to choose a grasp, above its source bin}.
        drop: {arm: its drop-off pose, above its destination bin}.
        park: {arm: where it goes when it has nothing left to do, outside every bin}.
        clearance: {arm: the baseline's clearance point}.
        drop_offsets: {arm: where else it may drop off, world offsets from ``drop``, shape (K, 3)}.
        wait: {arm: where it waits for the other arm (``one_at_a_time``): above its source bin,
            the bin it grasps from next, over the footprint's corner on its own side nearest
            the bases, or nearest the other bin when the arms face each other (``waiting_pose``)}.
        fenced: Whether the joint plans keep to the fence (Eq. 2): with the ``together`` schedule,
            and in a ``facing`` layout, where every pose of an arm lies on its own side.
        facing: Whether each arm has a source bin of its own and the bases straddle the plane
            through the bins (``straddles``): the arms face each other across it and each works
            on its own side (``facing_layout``; ``crossing``). Not in ``shared_bin``, where the
            fence is the plane between the bases and an arm may pick anywhere in the shared bin.
    """

    order: tuple[str, str]
    fence: Geofence
    p_WB: dict[str, np.ndarray]
    source: dict[str, RegionView]
    destination: dict[str, RegionView]
    survey: dict[str, RigidTransform]
    drop: dict[str, RigidTransform]
    park: dict[str, RigidTransform]
    clearance: dict[str, np.ndarray]
    drop_offsets: dict[str, np.ndarray] = dc.field(default_factory=dict)
    wait: dict[str, RigidTransform] = dc.field(default_factory=dict)
    fenced: bool = False
    facing: bool = False

    def drop_spots(self, arm: str) -> list[RigidTransform]:
        """Returns the arm's candidate drop-offs: ``drop`` moved by each of its ``drop_offsets``."""
        offsets = self.drop_offsets.get(arm, np.zeros((1, 3)))
        return [RigidTransform(self.drop[arm].rotation(), self.drop[arm].translation() + o) for o in offsets]

    def side(self, arm: str) -> float:
        """Returns +1 for the arm on the fence normal's side, -1 for the other."""
        return 1.0 if arm == self.order[0] else -1.0

    def routes(self) -> dict[str, tuple[str, str]]:
        """Returns {arm: (source bin name, destination bin name)}."""
        return {arm: (self.source[arm].name, self.destination[arm].name) for arm in self.order}

    def owner(self, bin_name: str) -> str | None:
        """Returns the arm whose source bin ``bin_name`` is, if it is one arm's only (else None)."""
        owners = [arm for arm in self.order if self.source[arm].name == bin_name]
        return owners[0] if len(owners) == 1 else None

    def swings(self, arm: str, angle: float = np.pi / 2) -> bool:
        """True if the arm's source and destination bins lie more than ``angle`` apart in bearing
        from its base: its carries swing around the base (``shared_bin``: to the bin behind)."""
        bearing = [np.arctan2(*(view.center_W() - self.p_WB[arm])[1::-1]) for view in (self.source[arm], self.destination[arm])]
        return abs((bearing[1] - bearing[0] + np.pi) % (2 * np.pi) - np.pi) > angle

    def shares(self, arm: str) -> bool:
        """True if another arm picks from the arm's source bin too (``shared_bin``)."""
        return any(other != arm and self.source[other].name == self.source[arm].name for other in self.order)


SCENARIO_ROUTES: dict[str, dict[str, tuple[str, str]]] = {
    "crossing": {"left": ("bin_left", "bin_right"), "right": ("bin_right", "bin_left")},
    "shared_bin": {"left": ("bin_source", "bin_destination"), "right": ("bin_source", "bin_destination")},
}
CROSSING_ROUTES = SCENARIO_ROUTES["crossing"]


def layout_fence(p_WB1: np.ndarray, p_WB2: np.ndarray, p_WS1: np.ndarray, p_WS2: np.ndarray,
                 margin: float = 0.0) -> Geofence:
    """Returns the geofence of a layout: the plane through the two source bins (``crossing_fence``)
    when the arms have a source bin each, else (one shared source bin) the plane halfway
    between the bases, design 1's geofence, normal toward arm 1.

    Args:
        p_WB1, p_WB2: The arm bases (arm 1 first).
        p_WS1, p_WS2: Their source bins' centres.
        margin: Each planned mid-point stays this far from the plane (m).
    """
    if np.linalg.norm(np.asarray(p_WS1, dtype=float) - np.asarray(p_WS2, dtype=float)) > 1e-9:
        return crossing_fence(p_WB1, p_WB2, p_WS1, p_WS2, margin)
    plane = geofence_between(p_WB1, p_WB2)
    return Geofence(plane.normal, plane.offset, margin)


def layout_for(station: Diagram, scenario: Scenario, params: SingleParams,
               routes: dict[str, tuple[str, str]] | None = None) -> Layout:
    """Derives the fence and the arms' survey, drop-off, park, waiting and clearance poses from the scenario.

    Directions (all horizontal): ``outward`` from the other arm's base toward the arm's own;
    ``toward`` a bin, from its centre toward the bases (``toward_bases``), which is "the near
    half" of a bin in ``crossing``; ``ahead`` from the bases toward the source bins. Unfenced
    (``one_at_a_time``), drop-offs lie toward the bases from the destination's centre; fenced
    (``together``), on the arm's own side of the fence.

    Args:
        station: The station.
        scenario: Its scenario (two arms, the bins named in ``routes``).
        params: The design's settings.
        routes: {arm: (source bin, destination bin)}; None: ``SCENARIO_ROUTES[scenario.name]``.

    Returns:
        The layout.

    Raises:
        ValueError: no routes are known for the scenario.
    """
    if routes is None:
        if scenario.name not in SCENARIO_ROUTES:
            raise ValueError(f"no routes for scenario '{scenario.name}'; known: {', '.join(SCENARIO_ROUTES)}")
        routes = SCENARIO_ROUTES[scenario.name]
    plant = station_plant(station)
    context = station.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    arms = tuple(routes)
    p_WB = {arm: base_pose(plant, scenario.arms[arm]).translation() for arm in arms}
    views = {name: RegionView(name, scenario.regions[name], region_pose(plant, plant_context, scenario.regions[name]),
                              tuple(region_model_boxes(station, context, scenario.regions[name])))
             for name in {bin_name for route in routes.values() for bin_name in route}}
    source = {arm: views[routes[arm][0]] for arm in arms}
    destination = {arm: views[routes[arm][1]] for arm in arms}
    far = params.far_arm
    near = next(arm for arm in arms if arm != far)
    fence = layout_fence(p_WB[far], p_WB[near], source[far].center_W(), source[near].center_W(), params.fence_margin)
    if source[far].name != source[near].name and straddles(fence, p_WB[far], p_WB[near]):
        return facing_layout(params, (far, near), fence, p_WB, source, destination)
    n = fence.normal
    p_WMid = 0.5 * (p_WB[far] + p_WB[near])
    survey, drop, park, clearance, drop_offsets, wait = {}, {}, {}, {}, {}, {}
    for arm in arms:
        side = 1.0 if arm == far else -1.0
        outward = _horizontal_unit(p_WB[arm] - p_WB[near if arm == far else far])
        into = side * n if params.fenced else toward_bases(destination[arm], p_WMid, outward)
        ahead = -toward_bases(source[arm], p_WMid, outward)
        role = params.role(arm)
        p_survey = source[arm].center_W() + side * params.survey_offset * n
        survey[arm] = down_pose(_at_height(p_survey, params.survey_z), p_survey - p_WB[arm])
        p_drop = destination[arm].center_W() + role.drop_along_normal * into + role.drop_toward_base * outward
        drop[arm] = down_pose(_at_height(p_drop, role.drop_height), p_drop - p_WB[arm])
        drop_offsets[arm] = np.array([a * outward + b * into for a, b in params.drop_spots])
        p_park = p_WB[arm] + role.park_outward * outward + role.park_ahead * ahead
        park[arm] = down_pose(_at_height(p_park, role.park_height), p_park - p_WB[arm])
        p_WM = 0.5 * (source[arm].center_W() + destination[arm].center_W())  # between its bins
        clearance[arm] = _at_height(p_WM + side * role.clearance_along_normal * n, role.clearance_height)
        wait[arm] = waiting_pose(source[arm], p_WB[arm], outward, p_WMid, params.wait_inset, params.wait_z)
    return Layout((far, near), fence, p_WB, source, destination, survey, drop, park, clearance, drop_offsets, wait,
                  params.fenced)


def facing_layout(params: SingleParams, order: tuple[str, str], fence: Geofence, p_WB: dict[str, np.ndarray],
                  source: dict[str, RegionView], destination: dict[str, RegionView]) -> Layout:
    """Returns the layout of two arms that face each other across the fence (``crossing``).

    Every pose of an arm lies on its own side of the fence (``own``: the horizontal fence normal
    toward its base), so each arm works in the halves of both bins nearer its base and the joint
    plans are fenced (Eq. 2). Drop-offs go ``drop_along_normal`` into the arm's own half of the
    destination and ``drop_toward_base`` away from the other bin (``away``); the park pose is
    ``park_ahead`` in front of the base, between the bins; the waiting pose is above the source
    bin's corner on the arm's own side nearest the other bin (``waiting_pose``). Offsets are
    those of ``params.alone``. At the drop-off the fingers close along ``away``, parallel to the
    fence: a can released lying on its side rolls along its closing axis, so along the arm's own
    half rather than across the fence into the owner's (a soup can dropped with the fingers
    closing toward the fence rolled 33 cm, into the other half, and was taken back). A can that
    tips over as it lands may still roll across (seed 19's did); ``delivered_points`` then finds
    it by its colour.

    Args:
        params: The design's settings.
        order: (arm 1, arm 2): arm 1's base is on the fence normal's side.
        fence: The fence (``crossing_fence``).
        p_WB: {arm: base position}.
        source, destination: {arm: its source / destination bin}.

    Returns:
        The layout, with ``fenced`` and ``facing`` True.
    """
    role = params.alone
    p_WMid = 0.5 * (p_WB[order[0]] + p_WB[order[1]])
    survey, drop, park, clearance, drop_offsets, wait = {}, {}, {}, {}, {}, {}
    for arm in order:
        own = (1.0 if arm == order[0] else -1.0) * _horizontal_unit(fence.normal)
        away = destination[arm].center_W() - source[arm].center_W()
        away = _horizontal_unit(away - (away @ own) * own)
        p_survey = source[arm].center_W() + params.survey_offset * own
        survey[arm] = down_pose(_at_height(p_survey, params.survey_z), p_survey - p_WB[arm])
        p_drop = destination[arm].center_W() + role.drop_along_normal * own + role.drop_toward_base * away
        drop[arm] = down_pose(_at_height(p_drop, role.drop_height), away)  # a can rolls along the fence, not over it
        drop_offsets[arm] = np.array([a * away + b * own for a, b in params.drop_spots])
        p_park = p_WB[arm] - role.park_ahead * own
        park[arm] = down_pose(_at_height(p_park, role.park_height), p_park - p_WB[arm])
        p_WM = 0.5 * (source[arm].center_W() + destination[arm].center_W())
        clearance[arm] = _at_height(p_WM + role.clearance_along_normal * own, role.clearance_height)
        wait[arm] = waiting_pose(source[arm], p_WB[arm], own, p_WMid, params.wait_inset, params.wait_z)
    return Layout(order, fence, p_WB, source, destination, survey, drop, park, clearance, drop_offsets, wait,
                  fenced=True, facing=True)


def footprint_half_extents(view: RegionView) -> np.ndarray:
    """Returns a region's half extents along the world axes (its box turned into world), shape (3,)."""
    R_WR = view.X_WR.rotation().matrix()
    return 0.5 * np.abs(R_WR) @ np.asarray(view.region.size, dtype=float)


def toward_bases(view: RegionView, p_WMid: np.ndarray, outward: np.ndarray) -> np.ndarray:
    """Returns the horizontal unit direction from a bin's centre toward the bases, across the
    bases' line (its component along ``outward`` removed).

    Args:
        view: The bin.
        p_WMid: The midpoint of the two bases.
        outward: Unit horizontal direction along the bases' line.

    Raises:
        ValueError: the bin's centre lies on the bases' line.
    """
    toward = np.asarray(p_WMid, dtype=float) - view.center_W()
    toward[2] = 0.0
    toward -= (toward @ outward) * outward
    if np.linalg.norm(toward) < 1e-9:
        raise ValueError(f"bin '{view.name}' lies on the line joining the bases: no side of it faces them")
    return toward / np.linalg.norm(toward)


def waiting_pose(view: RegionView, p_WB: np.ndarray, outward: np.ndarray, p_WMid: np.ndarray, inset: float,
                 z: float) -> RigidTransform:
    """Returns where an arm waits above a bin while the other arm works in or near it.

    The pose is above the corner of the bin's footprint on the arm's own side (along
    ``outward``) and nearest the bases (``toward_bases``), ``inset`` inside the walls, at height
    ``z``, pointing down: as far from the other arm's drop-offs and paths as the bin allows.

    Args:
        view: The bin.
        p_WB: The arm's base position.
        outward: Unit horizontal direction from the other arm's base toward this arm's.
        p_WMid: The midpoint of the two bases.
        inset: Distance from the walls (m).
        z: World height of the gripper frame (m).

    Returns:
        X_WG of the waiting pose.
    """
    half = footprint_half_extents(view)
    toward = toward_bases(view, p_WMid, outward)
    reach = lambda u: float(half @ np.abs(u)) - inset  # noqa: E731  (how far the box extends along u, less the inset)
    p_WG = _at_height(view.center_W() + reach(outward) * outward + reach(toward) * toward, z)
    return down_pose(p_WG, p_WG - p_WB)


def rolled(X_WG: RigidTransform, angle: float, p_GC: np.ndarray) -> RigidTransform:
    """Returns X_WG turned by ``angle`` about its closing axis G_x through the point p_GC (the
    pads' centre): the pads touch the same points, the approach G_y tilts."""
    X_GC = RigidTransform(np.asarray(p_GC, dtype=float))
    return X_WG @ X_GC @ RigidTransform(RotationMatrix.MakeXRotation(angle), np.zeros(3)) @ X_GC.inverse()


def same_grasp(X_a: RigidTransform, X_b: RigidTransform, distance: float = 0.02, angle: float = 0.35) -> bool:
    """True if two gripper poses grasp alike: within ``distance`` (m) of each other and their
    closing axes G_x within ``angle`` (rad) of parallel (either way: the grip is symmetric)."""
    if np.linalg.norm(X_a.translation() - X_b.translation()) > distance:
        return False
    cosine = abs(float(X_a.rotation().matrix()[:, 0] @ X_b.rotation().matrix()[:, 0]))
    return cosine >= np.cos(angle)


def closed_on_object(wsg_state: np.ndarray, open_margin: float = 0.005) -> bool:
    """True if fingers told to close stopped on an object: apart (``holds_object``) but not still
    at the full opening (a finger jammed on a bin wall, or the object pushed away).

    Args:
        wsg_state: [opening, rate] of the gripper.
        open_margin: An opening within this of ``WSG_OPEN`` counts as not closed (m).
    """
    return holds_object(wsg_state) and float(wsg_state[0]) < WSG_OPEN - open_margin


def near(p_WP: np.ndarray, p_WQ: np.ndarray | None, radius: float) -> np.ndarray:
    """Returns which points of p_WP lie within ``radius`` of a point of p_WQ (none if p_WQ is empty)."""
    if p_WQ is None or len(p_WQ) == 0 or len(p_WP) == 0:
        return np.zeros(len(p_WP), dtype=bool)
    distance, _ = cKDTree(p_WQ).query(p_WP, distance_upper_bound=radius)
    return distance <= radius


def chromaticity(rgbs: np.ndarray) -> np.ndarray:
    """Returns the points' colours with the brightness divided out, r, g, b / (r + g + b), shape
    (N, 3), from a cloud's ``rgbs()`` (shape (3, N)): shading scales all three alike."""
    rgb = np.asarray(rgbs, dtype=float).T
    return rgb / np.maximum(rgb.sum(axis=1, keepdims=True), 1.0)


def object_colour(cloud: PointCloud, samples: int = 200, seed: int = 0) -> np.ndarray | None:
    """Returns an object's colours: the ``chromaticity`` of up to ``samples`` of its points, shape
    (K, 3) (an object may have several: the mustard bottle's cap is red), or None without RGBs."""
    if not cloud.has_rgbs() or cloud.size() == 0:
        return None
    colours = chromaticity(cloud.rgbs())
    if len(colours) > samples:
        colours = colours[np.random.default_rng(seed).choice(len(colours), samples, replace=False)]
    return colours


def of_colour(colours: np.ndarray, colour: np.ndarray, tolerance: float, share: float = 0.1) -> np.ndarray:
    """Returns which points (``chromaticity``, shape (N, 3)) have one of an object's colours: within
    ``tolerance`` of at least ``share`` of its colour samples (``object_colour``, shape (K, 3);
    one colour, shape (3,), counts as one sample): a colour only a few of its points have (edges,
    highlights) does not count."""
    samples = np.atleast_2d(colour)
    close = np.linalg.norm(colours[:, None, :] - samples[None, :, :], axis=2) <= tolerance
    return close.mean(axis=1) >= share


def delivered_points(p_WBefore: np.ndarray, p_WAfter: np.ndarray, p_WDrop: np.ndarray, radius: float,
                     reach: float, colours: np.ndarray | None = None, colour: np.ndarray | None = None,
                     colour_tolerance: float = 0.1, colours_before: np.ndarray | None = None,
                     still_radius: float = 0.01) -> np.ndarray:
    """Returns which points of a bin's cloud belong to an object just released into it.

    The two looks are taken before the delivery and once the object has settled, and nothing
    else touched the bin in between, so what is new is the object. With the carried object's
    ``colour``: of the pieces (``segment_objects``) of the points of its colours (``of_colour``,
    within ``colour_tolerance``), the one with the most points near no point of the look before within
    ``reach`` (horizontally) of the drop-off, all of it, new or not, wherever it rolled (a can
    came to rest 21 cm from its drop-off, partly beyond ``reach``); if no piece has enough new
    points there, the one with the most new points anywhere (a can rolled 33 cm, across the
    bin, before the look): a delivery that knocks an own
    object aside and lands where that one lay has few new points (most are near the old ones),
    the object it pushed away is all new, and touching it, the two are one segment. Without a
    colour (or no piece of it with ``MIN_NEW_POINTS`` new points): the largest object of the new
    points. (The other new pieces are what it knocked, or what an arm hid at the first look.) The
    piece of its colour is grown by ``EDGE_HOPS`` hops to its edges and highlights. With the
    look before's colours, points within ``still_radius`` of a point of the same colour before
    are left out: an own object of the delivered one's colour (two soup cans) that it touches
    but did not move.

    Args:
        p_WBefore: The bin's points before the delivery, shape (M, 3).
        p_WAfter: Its points after, shape (N, 3).
        p_WDrop: The drop-off position.
        radius: Points this close to a point of the look before are not new (m).
        reach: How far from the drop-off (horizontally) the object may land (m).
        colours: The ``chromaticity`` of p_WAfter's points, shape (N, 3), or None.
        colour: The carried object's colours (``object_colour`` of its points at the grasp), or None.
        colour_tolerance: Largest colour distance (chromaticity) of a point of the object.
        colours_before: The ``chromaticity`` of p_WBefore's points, shape (M, 3), or None.
        still_radius: How near a point of the same colour before a point is unmoved (m).

    Returns:
        A mask over p_WAfter.
    """
    fresh = ~near(p_WAfter, p_WBefore, radius) if len(p_WBefore) else np.ones(len(p_WAfter), dtype=bool)
    within = np.linalg.norm(p_WAfter[:, :2] - np.asarray(p_WDrop)[:2], axis=1) <= reach
    new = fresh & within
    index = np.flatnonzero(new)
    cloud = PointCloud(len(index))
    cloud.mutable_xyzs()[:] = p_WAfter[index].T
    found = np.zeros(len(p_WAfter), dtype=bool)
    if colours is not None and colour is not None:  # the pieces of its colour, new or not; the one most new
        unmoved = np.zeros(len(p_WAfter), dtype=bool)  # what lay there before, in the same colour
        if colours_before is not None and len(p_WBefore):
            distance, nearest = cKDTree(p_WBefore).query(p_WAfter)
            unmoved = (distance <= still_radius) & (np.linalg.norm(colours - colours_before[nearest], axis=1)
                                                    <= colour_tolerance)
        alike = np.flatnonzero(of_colour(colours, colour, colour_tolerance) & ~unmoved)
        pieces = [alike[cKDTree(p_WAfter[alike]).query(piece.xyzs().T)[1]] for piece in _segments(p_WAfter[alike])]
        for counted in (new, fresh):  # new near the drop-off first; else new anywhere (it rolled beyond reach)
            if pieces and max(counted[piece].sum() for piece in pieces) >= MIN_NEW_POINTS:
                found[max(pieces, key=lambda piece: counted[piece].sum())] = True
                for _ in range(EDGE_HOPS):  # its edges and highlights, whose colours stray
                    found |= near(p_WAfter, p_WAfter[found], EDGE_HOP_M) & ~unmoved
                return found
    objects = [index[cKDTree(p_WAfter[index]).query(o.xyzs().T)[1]] for o in segment_objects(cloud)]  # largest first
    if objects:
        found[objects[0]] = True
    return found


MIN_NEW_POINTS = 20
"""Fewest new points of a piece of the carried object's colour for ``delivered_points`` to take it."""
EDGE_HOPS, EDGE_HOP_M = 2, 0.01
"""``delivered_points`` grows the piece of the carried object's colour by this many hops of this
length (m): ~5-12% of an object's points (edges, where voxels mix colours, and highlights) stray
more than ``colour_tolerance`` from its colour."""


def given_up_points(cloud: PointCloud, p_WSpots: np.ndarray, radius: float) -> np.ndarray:
    """Returns which points belong to given-up objects: those within ``radius`` of a given-up
    spot, and every object with such a point (``mostly_marked_objects`` at any share). A radius alone kept the far
    end of a cracker box that lay flat, too wide to grasp from above, and the arm tried it at one
    spot after another until the time limit while the other arm waited, holding its object.

    Args:
        cloud: A bin's cloud.
        p_WSpots: The spots given up on, shape (S, 3).
        radius: How near a spot a point is part of it (m).

    Returns:
        A mask over the cloud's points.
    """
    marked = near(cloud.xyzs().T, p_WSpots, radius)
    return mostly_marked_objects(cloud, marked, fraction=np.finfo(float).tiny) if marked.any() else marked


def _segments(p_WP: np.ndarray) -> list[PointCloud]:
    """Returns ``segment_objects`` of bare points, shape (N, 3)."""
    cloud = PointCloud(len(p_WP))
    cloud.mutable_xyzs()[:] = p_WP.T
    return segment_objects(cloud)


def foreign_points(p_WP: np.ndarray, p_WSeen: np.ndarray | None, p_WForeign: np.ndarray | None, radius: float,
                   growth: float) -> np.ndarray:
    """Returns which points of a bin's cloud belong to delivered objects, tracked from the last look.

    A point is foreign if the nearest point of the last look, within ``radius``, was foreign (each
    point keeps its nearest old point's label: an own object touching a delivered one is not
    eaten into look by look), or if it is new (near no point of the last look: it was hidden
    then, e.g. under the releasing arm) and within ``growth`` of a foreign point: the rest of a
    delivered object, seen only now. Without a last look: near (``radius``) a foreign point.

    Args:
        p_WP: The bin's points now, shape (N, 3).
        p_WSeen: All its points at the last look, or None before the first.
        p_WForeign: The foreign ones (including deliveries since), or None.
        radius: How far a point may move between looks and still be the same (m).
        growth: How far from a foreign point a newly seen point is taken for the same object (m).

    Returns:
        A mask over p_WP.
    """
    if p_WSeen is None or len(p_WSeen) == 0:
        return near(p_WP, p_WForeign, radius)
    distance, nearest = cKDTree(p_WSeen).query(p_WP)
    seen = distance <= radius
    was_foreign = near(p_WSeen, p_WForeign, 1e-6)  # the foreign points are some of the seen ones
    return (seen & was_foreign[nearest]) | (~seen & near(p_WP, p_WForeign, growth))


def mostly_marked_objects(cloud: PointCloud, marked: np.ndarray, fraction: float = 0.5,
                          kept: np.ndarray | None = None, min_points: int = 40, min_share: float = 0.1) -> np.ndarray:
    """Returns ``marked`` grown to whole objects: every object (``segment_objects``) of which at
    least ``fraction`` of the points are marked is marked all over, but for the pieces of
    ``kept`` points in it with at least ``min_points`` points, if they make ``min_share`` of it.

    ``kept`` are points known not to be marked (the arm's own objects that have not moved since
    the last look): an object delivered against one of them joins it into one segment, and
    without them the whole pile would be taken for the delivered object (the own object was
    then never picked: the trial ended with it left in its bin). A smaller piece of kept points
    is a sliver where the two touch, or a few points of a delivered object that were taken for
    own at an earlier look (a 61-point piece of a 1764-point mustard bottle was grasped for
    one), and goes with the segment.

    Args:
        cloud: A bin's cloud.
        marked: A mask over its points.
        fraction: The share of an object's points that marks all of it.
        kept: A mask over its points that stay unmarked in large enough pieces; None: none.
        min_points: The smallest piece of ``kept`` points that stays unmarked.
        min_share: The least share of an object that its kept pieces make for them to stay unmarked.

    Returns:
        The grown mask.
    """
    grown = marked.copy()
    if not marked.any():
        return grown
    tree = cKDTree(cloud.xyzs().T)
    keep = np.zeros(len(grown), dtype=bool)
    if kept is not None and kept.any():
        index = np.flatnonzero(kept)
        for piece in segment_objects(subset(cloud, kept), min_points=min_points):
            keep[index[cKDTree(cloud.xyzs().T[index]).query(piece.xyzs().T)[1]]] = True
    for segment in segment_objects(cloud):
        index = tree.query(segment.xyzs().T)[1]
        if marked[index].mean() >= fraction:
            kept_here = keep[index] if keep[index].mean() >= min_share else np.zeros(len(index), dtype=bool)
            grown[index[~kept_here]] = True
    return grown


def _horizontal_unit(v: np.ndarray) -> np.ndarray:
    """Returns v projected on the floor plane and normalised."""
    v = np.array([v[0], v[1], 0.0])
    return v / np.linalg.norm(v)


def _at_height(p_W: np.ndarray, z: float) -> np.ndarray:
    """Returns p_W moved to world height z."""
    return np.array([p_W[0], p_W[1], z])


# --- Joint plans -----------------------------------------------------------------------------


def plan_joint(starts: dict[str, RigidTransform], ends: dict[str, RigidTransform], t_start: float,
               layout: Layout, params: SingleParams) -> JointPlan:
    """Plans both arms' synchronised key frames from ``starts`` to ``ends`` with the chosen planner.

    Orientations are slerped from each start to its end (the caller picks which of the two
    equivalent end orientations, see ``SingleController._wrist_centered``). The plan is timed so
    that its fastest segment keeps to ``carry_speed`` and its largest turn to
    ``max_angular_speed`` (key frames equally spaced in time).

    Args:
        starts, ends: {arm: gripper pose X_WG} at the start and the end.
        t_start: When the plan starts (s).
        layout: The layout (plan order, fence, clearance points).
        params: The design's settings.

    Returns:
        The plan (``poses1`` is ``layout.order[0]``'s).

    Raises:
        PlanningError: a QCQP step has no solution.
    """
    a1, a2 = layout.order
    X_s1, X_s2 = starts[a1], starts[a2]
    X_e1, X_e2 = ends[a1], ends[a2]
    if params.planner == "qcqp":
        fence = layout.fence if layout.fenced else None
        unit = plan_recursive(X_s1, X_s2, X_e1, X_e2, params.depth, 0.0, 1.0, params.d, fence, solve_step_exact)
    else:
        unit = plan_clearance_point(X_s1, X_s2, X_e1, X_e2, layout.clearance[a1], layout.clearance[a2], 0.0, 1.0)
    duration = plan_duration(unit, params.carry_speed, params.max_angular_speed)
    return JointPlan(t_start + duration * unit.times, unit.poses1, unit.poses2)


def plan_duration(plan: JointPlan, max_speed: float, max_angular_speed: float, min_duration: float = 0.5) -> float:
    """Returns the shortest duration of a plan with equally spaced key frames within the limits.

    Args:
        plan: The plan (its own times are ignored but for their count).
        max_speed: Speed limit of the fastest segment of either arm (m/s).
        max_angular_speed: Limit of either arm's average angular speed (rad/s).
        min_duration: The shortest duration returned (s).
    """
    segments = len(plan.times) - 1
    longest = max(np.linalg.norm(np.diff(p, axis=0), axis=1).max() for p in plan.positions())
    turn = max(pose_distance(poses[0], poses[-1])[1] for poses in (plan.poses1, plan.poses2))
    return max(segments * longest / max_speed, turn / max_angular_speed, min_duration)


def arm_plans(plan: JointPlan, order: tuple[str, str], openings: dict[str, float], kind: str) -> dict[str, KeyframePlan]:
    """Splits a joint plan into one ``KeyframePlan`` per arm (same times, constant openings)."""
    labels = [f"{kind}_{k}" for k in range(len(plan.times))]
    return {arm: KeyframePlan(plan.times.copy(), list(poses), np.full(len(plan.times), openings[arm]), labels)
            for arm, poses in zip(order, (plan.poses1, plan.poses2))}


def plan_record(plan: JointPlan, kind: str, planner: str, compute_s: float) -> dict:
    """Returns what the notes keep of one joint plan: timing, planned distances, abruptness."""
    peaks = abruptness(plan)
    return {
        "kind": kind,
        "planner": planner,
        "t_start": round(float(plan.times[0]), 3),
        "duration_s": round(float(plan.times[-1] - plan.times[0]), 3),
        "key_frames": len(plan.times),
        "compute_s": round(compute_s, 6),
        "min_key_frame_distance_m": round(float(plan.key_frame_distances().min()), 4),
        "min_ee_distance_m": round(plan.min_distance(), 4),
        "peak_acceleration": [round(a, 3) for a in peaks.acceleration],
        "peak_jerk": [round(j, 3) for j in peaks.jerk],
        "velocity_jump": [round(v, 3) for v in peaks.velocity_jump],
    }


def approach_turn(X_a: RigidTransform, X_b: RigidTransform) -> float:
    """Returns the signed angle (rad) of the short rotation from X_a to X_b about G_y.

    For gripper poses that differ by a turn about the approach axis (all the design's poses
    point down) this is the turn of the wrist's last joint, up to its sign.
    """
    angle_axis = (X_a.rotation().inverse() @ X_b.rotation()).ToAngleAxis()
    return float(angle_axis.angle() * np.sign(angle_axis.axis()[1] or 1.0))


def _wrist_sign(plant: MultibodyPlant, plant_context: Context) -> float:
    """Returns +1 if turning joint 7 by +a turns the gripper by +a about G_y, else -1."""
    q = plant.GetPositions(plant_context).copy()
    X_a = gripper_pose(plant, plant_context, q)
    q[-1] += 0.1
    X_b = gripper_pose(plant, plant_context, q)
    return float(np.sign(approach_turn(X_a, X_b)))


def bins_in_use(mode: str, route: tuple[str, str]) -> set[str]:
    """Returns the bins an arm in ``mode`` works in or over (its route: (source, destination)).

    Picking, holding above the source and returning to it use the source; carrying, releasing
    and standing at the drop-off use the destination; waiting (``aside``, ``clear``), ``start``
    and ``done`` use none.
    """
    if mode in ("choose", "pick", "recover", "lift", "wait_carry", "return"):
        return {route[0]}
    if mode in ("carry", "release", "wait_return"):
        return {route[1]}
    return set()


def next_joint_move(modes: dict[str, str], order: tuple[str, str], schedule: str,
                    routes: dict[str, tuple[str, str]]) -> tuple[str, dict[str, str]] | None:
    """Returns the joint transition to take when every arm stands still in a waiting mode.

    ``together``: all holding arms carry at once, then all return at once.
    ``one_at_a_time`` (and ``checked``, which tries ``together_moves`` first): an arm at its
    drop-off first clears out (to its waiting pose above the bin it grasps from next, ``Layout.wait``); then the next holding arm (``order[0]`` first)
    carries while every other holding arm waits aside (above the bin it grasped from). An arm
    that cleared out returns to its survey pose once no other arm uses its source bin
    (``bins_in_use``, after this move): in the same plan as a carry out of that bin (a shared
    source bin: the other arm picks while this one delivers), and one arm per bin.

    Args:
        modes: {arm: its mode}.
        order: The arms, in turn order (``Layout.order``).
        schedule: ``"checked"``, ``"one_at_a_time"`` or ``"together"``.
        routes: {arm: (source bin, destination bin)} (``Layout.routes``).

    Returns:
        (the joint plan's kind, {arm: its next mode} for the arms that move on), or None.
    """
    holding = [arm for arm in order if modes[arm] in ("wait_carry", "aside")]
    if schedule == "together":
        if holding and all(m in ("wait_carry", "done") for m in modes.values()):
            return "carry", {arm: "carry" for arm in holding}
        if "wait_return" in modes.values() and all(m in ("wait_return", "done") for m in modes.values()):
            return "return", {arm: "return" for arm in order if modes[arm] == "wait_return"}
        return None
    at_drop = [arm for arm in order if modes[arm] == "wait_return"]
    if at_drop:
        return "clear", {arm: "clear" for arm in at_drop}
    moves = {}
    if holding:
        moves = {holding[0]: "carry", **{arm: "aside" for arm in holding[1:] if modes[arm] == "wait_carry"}}
    for arm in order:
        if modes[arm] != "clear":
            continue
        used = set().union(*(bins_in_use(moves.get(other, modes[other]), routes[other]) for other in order if other != arm))
        if routes[arm][0] not in used:
            moves[arm] = "return"
    if not moves:
        return None
    return ("carry" if holding else "return"), moves


def together_moves(modes: dict[str, str], order: tuple[str, str],
                   routes: dict[str, tuple[str, str]]) -> list[tuple[str, dict[str, str]]]:
    """Returns the joint moves the ``checked`` schedule tries first, best first: those in which
    more arms move on at once than ``next_joint_move``'s ``one_at_a_time`` move would let.

    * Every arm holds its object above its source bin (``wait_carry``; done arms park): all carry
      at once, the paper's swap.
    * An arm stands at its drop-off (``wait_return``) while another holds its object: the first
      clears out (to its waiting pose) while the second carries, instead of one after the other.

    None when the arms share a source bin (``shared_bin``): there the turns already overlap (one
    returns into the source bin as the other carries out of it). Each move is taken only if the
    whole-arm check passes (``SingleController._move_together``); otherwise the arms take turns.

    Args:
        modes: {arm: its mode}, every arm in a waiting mode.
        order: The arms, in turn order (``Layout.order``).
        routes: {arm: (source bin, destination bin)}.

    Returns:
        A list of (the joint plan's kind, {arm: its next mode}), possibly empty.
    """
    if len({routes[arm][0] for arm in order}) < len(order):
        return []
    holding = [arm for arm in order if modes[arm] in ("wait_carry", "aside")]
    at_drop = [arm for arm in order if modes[arm] == "wait_return"]
    if len(holding) >= 2 and all(modes[arm] in ("wait_carry", "done") for arm in order):
        return [("carry", {arm: "carry" for arm in holding})]
    if len(at_drop) >= 2 and all(modes[arm] in ("wait_return", "done") for arm in order):
        return [("return", {arm: "return" for arm in at_drop})]
    if at_drop and holding:
        moves = {arm: "clear" for arm in at_drop}
        moves[holding[0]] = "carry"
        moves.update({arm: "aside" for arm in holding[1:] if modes[arm] == "wait_carry"})
        return [("carry", moves)]
    return []


def joint_targets(layout: Layout, mode: str, schedule: str) -> dict[str, RigidTransform]:
    """Returns {arm: where it goes on entering ``mode``} (``carry``: the first drop-off spot).

    ``aside`` and ``clear`` (``one_at_a_time``, ``checked``): its waiting pose above its source bin
    (``Layout.wait``), the bin it grasped from and grasps from next; ``together`` (where
    these modes do not occur) and a done arm: the park pose.

    Args:
        layout: The layout.
        mode: ``carry``, ``return``, ``aside`` or ``clear``.
        schedule: The schedule.
    """
    waiting = layout.wait if schedule != "together" and layout.wait else layout.park
    return {"carry": layout.drop, "return": layout.survey, "aside": waiting, "clear": waiting}[mode]


# --- The controller --------------------------------------------------------------------------


class SingleController(PlanFollowingController):
    """The one controller of both arms.

    Input ports: ``<arm>.iiwa_state`` ([q, v]) and ``<arm>.wsg_state`` ([opening, rate]) for both
    arms, and ``<camera>.point_cloud`` for every camera of both source bins. Output ports:
    ``<arm>.X_WG_desired`` and ``<arm>.wsg_position`` for both arms.

    Attributes:
        layout: The layout it was given.
        params: Its settings.
        events: The state machines' trace, (time, arm, new mode, why).
        plans: One ``plan_record`` per executed joint plan.
        failure: Its own failure reason (the first), or None.
        max_tracking_error: {arm: its largest gripper position error, measured vs commanded, on
            joint plans (m)}.
        clearance: The whole-arm check of joint plans (``single_together.ArmClearance``): it
            decides the ``checked`` schedule's together moves and predicts every plan's
            whole-arm distance for the notes; None: no check (``checked`` then takes turns).
    """

    def __init__(self, layout: Layout, controller_plants: dict[str, MultibodyPlant],
                 cameras: dict[str, list[CameraView]], rng: np.random.Generator,
                 params: SingleParams = SingleParams(), clearance: ArmClearance | None = None):
        arms = tuple(layout.source)
        super().__init__(arms, params.period_s)
        self.layout, self.params, self._rng = layout, params, rng
        self.clearance = clearance
        self._planning_error: PlanningError | None = None
        self.arms = arms
        self._plants = controller_plants
        self._plant_contexts = {arm: plant.CreateDefaultContext() for arm, plant in controller_plants.items()}
        self._cameras = cameras
        for arm in arms:
            self.DeclareVectorInputPort(f"{arm}.iiwa_state", 2 * controller_plants[arm].num_positions())
            self.DeclareVectorInputPort(f"{arm}.wsg_state", 2)
        for camera in {c.name: c for views in cameras.values() for c in views}.values():
            self.DeclareAbstractInputPort(f"{camera.name}.point_cloud", AbstractValue.Make(PointCloud()))
        self._q7_sign = {arm: _wrist_sign(plant, self._plant_contexts[arm]) for arm, plant in controller_plants.items()}
        self._q7_limit = {arm: float(plant.GetPositionUpperLimits()[-1]) for arm, plant in controller_plants.items()}
        self.grasp_watch, self.plan_watch = Stopwatch(), Stopwatch()
        self.plans: list[dict] = []
        self.gave_up: list[dict] = []
        self.failure: str | None = None
        self.done_time: float | None = None
        self.max_tracking_error = {arm: 0.0 for arm in arms}

    # -- what the controller senses -----------------------------------------------------------

    def _q(self, context: Context, arm: str) -> np.ndarray:
        return self.GetInputPort(f"{arm}.iiwa_state").Eval(context)[: self._plants[arm].num_positions()]

    def _X_WG(self, context: Context, arm: str) -> RigidTransform:
        return gripper_pose(self._plants[arm], self._plant_contexts[arm], self._q(context, arm))

    def _wsg(self, context: Context, arm: str) -> np.ndarray:
        return self.GetInputPort(f"{arm}.wsg_state").Eval(context)

    def _commanded(self, context: Context, memory: ArmMemory, arm: str, t: float) -> RigidTransform:
        """The pose commanded now (new plans start here, so the command never jumps)."""
        return memory.plan.pose_at(t) if memory.plan is not None else self._X_WG(context, arm)

    def _wrist_centered(self, arm: str, X_target: RigidTransform, X_from: RigidTransform, q7: float) -> RigidTransform:
        """Returns X_target or X_target turned half a turn about its approach axis (they grip the
        same way), whichever leaves joint 7 nearer the middle of its range after the slerp from
        X_from (the slerp turns the short way, so joint 7 turns by that angle)."""
        candidates = (X_target, flipped_grasp(X_target))
        return min(candidates, key=lambda X: abs(q7 + self._q7_sign[arm] * approach_turn(X_from, X)))

    def initial_pose(self, context: Context, arm: str) -> RigidTransform:
        return self._X_WG(context, arm)

    def initial_opening(self, arm: str) -> float:
        return WSG_OPEN

    def _source_cloud(self, context: Context, memory: ArmMemory, arm: str) -> PointCloud:
        """The arm's source bin's cloud, walls removed, minus the objects it gave up on."""
        cameras = self._cameras[arm]
        clouds = [self.GetInputPort(f"{c.name}.point_cloud").Eval(context) for c in cameras]
        cloud = region_cloud_from(clouds, cameras, self.layout.source[arm])
        given_up = memory.data.get("given_up", [])
        return cloud if not given_up else subset(cloud, ~given_up_points(cloud, np.array(given_up),
                                                                            self.params.give_up_radius))

    # -- the state machines -------------------------------------------------------------------

    def step(self, context: Context, memories: dict[str, ArmMemory]) -> None:
        t = context.get_time()
        self._measure_tracking(context, memories, t)
        if self._stalled(context, memories, t):
            return
        for arm in self.arms:
            self._step_arm(context, arm, memories, t)
        if all(memory.mode in WAITING_MODES and memory.plan_done(t) for memory in memories.values()):
            self._step_joint(context, memories, t)

    def _measure_tracking(self, context: Context, memories: dict[str, ArmMemory], t: float) -> None:
        """Keeps each arm's largest gripper position error (measured vs commanded) on joint plans."""
        for arm, memory in memories.items():
            if memory.mode in JOINT_MODES and memory.plan is not None:
                error = np.linalg.norm(self._X_WG(context, arm).translation() - memory.plan.pose_at(t).translation())
                self.max_tracking_error[arm] = max(self.max_tracking_error[arm], float(error))

    def _stalled(self, context: Context, memories: dict[str, ArmMemory], t: float) -> bool:
        """Stops both arms where they stand (failure ``unreachable``) once an arm whose carries swing
        around its base (``Layout.swings``) lags its commanded pose by more than
        ``stall_tolerance``: it cannot follow (a nearly straight or flipped elbow at a far reach),
        so its links are not where the plans assume and the other arm must not move on. An arm
        that lags on its way to a grasp (in its own bin, alone) instead holds where it is and
        chooses again (the grasp counts as failed). Returns whether it stopped them (now or before)."""
        if any(memory.data.get("stopped") for memory in memories.values()):
            return True
        for arm, memory in memories.items():
            if memory.plan is None or not self.layout.swings(arm, self.params.swing_angle):
                continue
            X_now = self._X_WG(context, arm)
            error = float(np.linalg.norm(X_now.translation() - memory.plan.pose_at(t).translation()))
            if error <= self.params.stall_tolerance:
                continue
            if memory.mode == "pick":  # on its way to a grasp: give up this grasp and choose again from here
                self._count_failed_grasp(arm, memory, t)
                plan = plan_moves(X_now, WSG_OPEN, t, [Move("hold", X_now, WSG_OPEN, hold=0.4)])
                self.enter(memory, arm, "recover", t, plan, why=f"lags its grasp approach by {error:.3f} m")
                continue
            self.failure = self.failure or "unreachable"
            for other, other_memory in memories.items():
                X_hold = self._X_WG(context, other)
                opening = other_memory.plan.opening_at(t) if other_memory.plan is not None else WSG_OPEN
                plan = plan_moves(X_hold, opening, t, [Move("stop", X_hold, opening, hold=0.4)])
                self.enter(other_memory, other, "done", t, plan, why=f"{arm} lags its command by {error:.3f} m: both stop")
                other_memory.data["stopped"] = True
            return True
        return False

    def _step_arm(self, context: Context, arm: str, memories: dict[str, ArmMemory], t: float) -> None:
        """The transitions an arm takes on its own (a release also tells the owner of the bin which
        points are the delivered object)."""
        memory = memories[arm]
        mode, finished = memory.mode, memory.plan_done(t)
        if mode == "start" and t >= self.params.settle_s:
            first = next(a for a in self.layout.order if self.layout.source[a].name == self.layout.source[arm].name)
            if first == arm:
                self.enter(memory, arm, "choose", t, why="objects settled")
            else:  # a shared source bin: one arm at a time in it; the other may pick anywhere, also below the corner
                X_now = self._commanded(context, memory, arm, t)
                X_park = self._wrist_centered(arm, self.layout.park[arm], X_now, self._q(context, arm)[-1])
                plan = plan_moves(X_now, WSG_OPEN, t, [Move("park", X_park, WSG_OPEN)],
                                  max_angular_speed=self.params.max_angular_speed)
                self.enter(memory, arm, "clear", t, plan, why=f"objects settled; {first} picks first from the shared bin")
        elif mode == "choose":
            self._look_at_deliveries(context, memories, arm)
            self._choose(context, arm, memory, t, self._shares_with_busy_arm(arm, memories))
        elif mode == "pick" and finished:
            self._after_pick(context, arm, memory, t)
        elif mode in ("recover", "return") and finished:
            self.enter(memory, arm, "choose", t, why=f"{mode} done")
        elif mode == "lift" and finished and not self._followed(context, memories, arm, t):
            pass
        elif mode == "lift" and finished and not closed_on_object(self._wsg(context, arm)):
            attempts = self._count_failed_grasp(arm, memory, t)
            X_now = memory.plan.poses[-1]
            plan = plan_moves(X_now, WSG_CLOSED, t, [Move("open", X_now, WSG_OPEN, hold=self.params.slip_settle_s)])
            self.enter(memory, arm, "recover", t, plan, why=f"the object slipped out during the lift (attempt {attempts})")
        elif mode == "lift" and finished:
            self._track_own(memory, self._source_cloud(context, memory, arm))
            self.enter(memory, arm, "wait_carry", t, why="lifted; waiting for the other arm")
        elif mode == "carry" and finished:
            self._release(context, arm, memories, t)
        elif mode == "release" and finished:
            self.enter(memory, arm, "wait_return", t, why="opened; waiting for the other arm")

    def _step_joint(self, context: Context, memories: dict[str, ArmMemory], t: float) -> None:
        """The joint transitions, taken when every arm stands still in a waiting mode
        (``next_joint_move``; with ``checked``, ``together_moves`` first); first, the look at each
        bin delivered into by an arm that has cleared out (the objects settled meanwhile)."""
        modes = {arm: memory.mode for arm, memory in memories.items()}
        for arm in self.arms:
            if "delivered_at" in memories[arm].data and modes[arm] != "wait_return":
                self._delivery_look(context, memories, arm)
        if self._park_alone(context, memories, t):
            return
        move = next_joint_move(modes, self.layout.order, self.params.schedule, self.layout.routes())
        if move is None:
            return
        rejected = []
        if self.params.schedule == "checked" and self.clearance is not None:
            for kind, moves in together_moves(modes, self.layout.order, self.layout.routes()):
                for d in (self.params.d, *self.params.retry_d):
                    planned = self._plan_move(context, memories, t, moves, d)
                    if planned is None:
                        continue
                    check = self._check(context, memories, planned, t)
                    if check.min_distance_m >= self.params.clearance:
                        self._start_move(memories, t, kind, moves, planned, d, check, rejected, together=True)
                        return
                    rejected.append({"modes": dict(moves), "d": d,
                                     "predicted_min_arm_distance_m": round(check.min_distance_m, 4)})
        kind, moves = move
        planned = self._plan_move(context, memories, t, moves, self.params.d)
        if planned is None:
            self.failure = self.failure or "planning failed"
            for arm in self.arms:
                self._finish(memories[arm], arm, t, f"joint {kind} plan failed: {self._planning_error}")
            return
        check = self._check(context, memories, planned, t) if self.clearance is not None else None
        self._start_move(memories, t, kind, moves, planned, self.params.d, check, rejected)

    def _park_alone(self, context: Context, memories: dict[str, ArmMemory], t: float) -> bool:
        """Sends each done arm that is not at its park pose there, while the other arms hold still
        (joint plan ``park``): a done arm may have stopped anywhere (deep in its bin, after giving
        up on an object), and parking it in the same plan as the other arm's carry can cross that
        carry. True if it started such a move."""
        unparked = [arm for arm in self.arms if memories[arm].mode == "done" and np.linalg.norm(
            self._commanded(context, memories[arm], arm, t).translation() - self.layout.park[arm].translation()) > 0.01]
        if not unparked or all(memories[arm].mode == "done" for arm in self.arms):
            return False
        planned = self._plan_move(context, memories, t, {}, self.params.d)
        if planned is None:
            return False
        check = self._check(context, memories, planned, t) if self.clearance is not None else None
        self._start_move(memories, t, "park", {}, planned, self.params.d, check, [])
        return True

    def _targets(self, mode: str) -> dict[str, RigidTransform]:
        """Where an arm entering ``mode`` goes (``carry``: see ``_drop_spot``)."""
        return joint_targets(self.layout, mode, self.params.schedule)

    def _plan_move(self, context: Context, memories: dict[str, ArmMemory], t: float, modes: dict[str, str],
                   d: float) -> tuple[JointPlan, dict[str, float]] | None:
        """Plans both arms' paths at once for a joint move; None if a QCQP step has no solution
        (the error is kept in ``_planning_error``).

        Args:
            context: The controller's context.
            memories: Both arms' memories.
            t: Now (s).
            modes: {arm: its next mode} for the arms that move on; the others (waiting, done)
                stay where they are (or go to their park pose, when done), in the same plan.
            d: The planned minimum end-effector distance (m).

        Returns:
            (the plan, {arm: its finger opening along it}) or None.
        """
        starts = {arm: self._commanded(context, memories[arm], arm, t) for arm in self.arms}
        ends, openings = {}, {}
        for arm in self.arms:
            if arm in modes:
                ends[arm] = (self._drop_spot(context, memories, arm) if modes[arm] == "carry"
                             else self._targets(modes[arm])[arm])
            else:
                ends[arm] = self.layout.park[arm] if memories[arm].mode == "done" else starts[arm]
            ends[arm] = self._wrist_centered(arm, ends[arm], starts[arm], self._q(context, arm)[-1])
            holds = arm in modes and modes[arm] in ("carry", "aside") or memories[arm].mode in ("wait_carry", "aside")
            openings[arm] = WSG_CLOSED if holds else WSG_OPEN
        try:
            with self.plan_watch:
                plan = plan_joint(starts, ends, t, self.layout, dc.replace(self.params, d=d))
        except PlanningError as error:
            self._planning_error = error
            return None
        return plan, openings

    def _check(self, context: Context, memories: dict[str, ArmMemory], planned: tuple[JointPlan, dict[str, float]],
               t: float):
        """Predicts the whole-arm distance along a planned joint move (``ArmClearance.check``)
        from both arms' measured joints."""
        plan, openings = planned
        arm_plan = arm_plans(plan, self.layout.order, openings, "check")
        holding = frozenset(arm for arm in self.arms if openings[arm] == WSG_CLOSED)
        return self.clearance.check({arm: self._q(context, arm) for arm in self.arms},
                                    {arm: arm_plan[arm].pose_at for arm in self.arms}, t, float(plan.times[-1]), holding)

    def _start_move(self, memories: dict[str, ArmMemory], t: float, kind: str, modes: dict[str, str],
                    planned: tuple[JointPlan, dict[str, float]], d: float, check, rejected: list[dict],
                    together: bool = False) -> None:
        """Starts a planned joint move and records it (``plan_record``, plus which arms move, the
        ``d`` it was planned with, the predicted whole-arm distance, whether it is a together move
        that passed the check and the together moves tried before it that failed the check)."""
        plan, openings = planned
        record = plan_record(plan, kind, self.params.planner, self.plan_watch.durations[-1])
        record["moving"] = [arm for arm, poses in zip(self.layout.order, (plan.poses1, plan.poses2))
                            if pose_distance(poses[0], poses[-1])[0] > 1e-3]
        record["d_m"] = d
        record["modes"] = dict(modes)
        if check is not None:
            record["predicted_min_arm_distance_m"] = round(check.min_distance_m, 4)
            record["check_compute_s"] = round(check.compute_s, 4)
        record["together"] = together
        record["rejected"] = rejected
        self.plans.append(record)
        for arm, arm_plan in arm_plans(plan, self.layout.order, openings, kind).items():
            why = f"joint {kind} plan, {len(plan.times)} key frames, {plan.times[-1] - t:.2f} s"
            if together:
                why += f" (together: predicted arm distance {check.min_distance_m:.3f} m)"
            elif rejected:
                why += f" (taking turns: together, the arms would come {rejected[-1]['predicted_min_arm_distance_m']:.3f} m close)"
            self.enter(memories[arm], arm, modes.get(arm, memories[arm].mode), t, arm_plan, why=why)

    def _shares_with_busy_arm(self, arm: str, memories: dict[str, ArmMemory]) -> bool:
        """True if another arm that is not done picks from the arm's source bin too."""
        return any(other != arm and memories[other].mode != "done"
                   and self.layout.source[other].name == self.layout.source[arm].name for other in self.arms)

    def _choose(self, context: Context, arm: str, memory: ArmMemory, t: float, shared: bool = False) -> None:
        """Sees the source bin and picks a reachable grasp on one of the arm's own objects, or
        decides that none is left.

        Args:
            context: The controller's context.
            arm: The arm.
            memory: Its memory.
            t: Now (s).
            shared: Whether another arm still picks from the same bin: then the arm tries the
                objects it reaches best first (``_grasp_order``).
        """
        searches = memory.counters.get("searches", 0)
        with self.grasp_watch:
            cloud = self._source_cloud(context, memory, arm)
            own = self._track_own(memory, cloud)
            if self.layout.facing:  # each arm works on its own side: beyond the fence is the other's
                own &= self.layout.side(arm) * self.layout.fence.signed_distance(cloud.xyzs().T) > -self.params.fence_reach
            X_now = self._commanded(context, memory, arm, t)
            X_WG, why, target = None, "none of its objects is left in the source bin", None
            if memory.data.get("given_up"):
                why += f" but the {len(memory.data['given_up'])} it gave up on"
            if own.sum() >= self.params.min_object_points:
                X_WG, why, target = self._grasp_an_object(context, arm, cloud, subset(cloud, own), X_now, searches, shared,
                                                  memory.data.get("failed_grasps", []))
        if X_WG is None and own.sum() < self.params.min_object_points:
            self._finish(memory, arm, t, why)
            return
        if X_WG is None:
            memory.counters["searches"] = searches + 1
            if searches + 1 >= self.params.max_grasp_searches:
                self.failure = self.failure or "no grasp found"
                self._finish(memory, arm, t, f"{searches + 1} searches found no grasp: {why}")
                return
            plan = plan_moves(X_now, WSG_OPEN, t, [Move("pause", X_now, WSG_OPEN, hold=self.params.search_pause_s)])
            self.enter(memory, arm, "recover", t, plan, why=f"search {searches + 1} found no grasp ({why}): looks again")
            return
        memory.counters["searches"] = 0
        memory.data["grasp_at"] = X_WG.multiply(wsg_gripper_model(0.0).pad_center_G)  # where the pads close, on the object
        memory.data["grasp_X_WG"] = X_WG
        memory.data["carried_colour"] = object_colour(target)
        plan = plan_moves(X_now, WSG_OPEN, t, [
            Move("above", raised(X_WG, max(self.params.survey_z, X_now.translation()[2])), WSG_OPEN),
            Move("pre_grasp", backed_off(X_WG, 0.1), WSG_OPEN),
            Move("grasp", X_WG, WSG_OPEN),
            Move("close", X_WG, WSG_CLOSED, hold=0.6),
        ], max_angular_speed=self.params.max_angular_speed)
        self.enter(memory, arm, "pick", t, plan, why=f"grasp at {np.round(X_WG.translation(), 3)}")

    def _track_own(self, memory: ArmMemory, cloud: PointCloud) -> np.ndarray:
        """Marks the cloud points of the arm's own objects: all but those of the objects the other
        arm delivered (``data["foreign"]``, updated to this look; ``data["seen"]``: its last look),
        an object mostly foreign counting as foreign all over, but for the own points of the
        last look that have not moved (``still_radius``): an own object that a delivery landed
        against stays the arm's own.

        Args:
            memory: The arm's memory.
            cloud: The source bin's cloud now.

        Returns:
            Which points of ``cloud`` belong to the arm's own objects, shape (N,).
        """
        p_WP = cloud.xyzs().T
        p_WSeen, p_WForeign = memory.data.get("seen"), memory.data.get("foreign")
        foreign = foreign_points(p_WP, p_WSeen, p_WForeign, self.params.own_radius, self.params.foreign_growth)
        kept = None
        if p_WSeen is not None:  # own points of the last look that are still where they were
            kept = near(p_WP, p_WSeen[~near(p_WSeen, p_WForeign, 1e-6)], self.params.still_radius) & ~foreign
        foreign = mostly_marked_objects(cloud, foreign, kept=kept, min_points=self.params.min_object_points)
        memory.data["seen"], memory.data["foreign"] = p_WP, p_WP[foreign]
        memory.data["seen_colours"] = chromaticity(cloud.rgbs()) if cloud.has_rgbs() else None
        return ~foreign

    def _grasp_an_object(self, context: Context, arm: str, cloud: PointCloud, own: PointCloud,
                         X_now: RigidTransform, searches: int, shared: bool = False,
                         failed: list[RigidTransform] = ()) -> tuple[RigidTransform | None, str, PointCloud | None]:
        """Tries the arm's own objects from the highest down (the top of a pile first; in a shared
        bin those it reaches best first, ``_grasp_order``), sampling more candidates after
        fruitless searches.

        Args:
            context: The controller's context.
            arm: The arm.
            cloud: The whole source bin (every point counts for collisions).
            own: Its points of the arm's own objects (grasps are sampled on these).
            X_now: The gripper's commanded pose now.
            searches: Fruitless searches so far.
            shared: Whether another arm still picks from the same bin.
            failed: The arm's grasps that failed so far (``_reachable_grasp``).

        Returns:
            (the grasp pose, "", the object's points) or (None, why none, None).
        """
        objects = sorted(segment_objects(own), key=lambda o: self._grasp_order(arm, o, shared)) or [own]
        why = "no object has enough points"
        for target in objects[: self.params.objects_per_search]:
            grasp = select_grasp(cloud, self._rng, self.params.num_candidates * (1 + searches),
                                 obstacles=self.layout.source[arm].obstacles, prefer="middle",
                                 gripper=open_gripper(), target=target)
            X_WG, why = self._reachable_grasp(context, arm, grasp, X_now, failed)
            if X_WG is not None:
                return X_WG, "", target
        return None, why, None

    def _grasp_order(self, arm: str, target: PointCloud, shared: bool) -> tuple[bool, float]:
        """Returns an object's sort key for the grasp search: the top of a pile first; in a shared
        bin (``shared``), first the objects the arm reaches best, i.e. whose centre is nearer its
        base than the other's (in the floor plane), anywhere in the bin: there is no dead band,
        and the other arm takes what this one cannot reach.

        Args:
            arm: The arm.
            target: The object's points.
            shared: Whether another arm still picks from the same bin.
        """
        p_WO = target.xyzs().T
        top = -float(p_WO[:, 2].max())
        if not shared:
            return False, top
        distance = {a: float(np.linalg.norm((p_WO.mean(axis=0) - p_WB)[:2])) for a, p_WB in self.layout.p_WB.items()}
        return distance[arm] > min(distance.values()), top

    def _reachable_grasp(self, context: Context, arm: str, grasp, X_now: RigidTransform,
                         failed: list[RigidTransform] = ()) -> tuple:
        """Returns (the cheapest grasp whose pose and pre-grasp IK reaches, None) or (None, why).

        Candidates like a grasp that failed before (``failed``, ``same_grasp``) go last. An arm
        that reaches a candidate's spot but not its orientation (near its base, pointing
        straight down is out of reach) tries it rolled about the closing axis G_x through the
        pads' centre by ``reach_rolls`` (the same contacts, the approach tilted).

        An arm whose carry swings around its base (``Layout.swings``) grasps within ``max_reach``
        of its base and must also reach the poses above the grasp (the approach at ``survey_z``,
        the lift at ``lift_z``), all with the elbow bent by ``min_elbow_bend`` the default way: at a far, nearly straight reach the
        differential IK flips the elbow and cannot fold the arm again on the way to the bin
        behind it (in ``shared_bin`` trials it stalled there, and the other arm met its links)."""
        if not grasp.found:
            return None, grasp.reason
        costs = np.asarray(grasp.candidate_costs, dtype=float).copy()
        for index in range(len(costs)):  # a grasp like one that failed (slipped, closed on nothing) goes last
            if any(same_grasp(RigidTransform(grasp.candidate_X_WG[index]), X) for X in failed):
                costs[index] += 1e6
        order = np.argsort(costs, kind="stable")[: self.params.reach_checks]
        q = self._q(context, arm)
        swings = self.layout.swings(arm, self.params.swing_angle)
        p_GC = open_gripper().pad_center_G
        for index in order:
            X_base = RigidTransform(grasp.candidate_X_WG[index])
            for roll in (0.0, *[sign * r for r in self.params.reach_rolls for sign in (1.0, -1.0)]):
                X_WG = self._wrist_centered(arm, rolled(X_base, roll, p_GC), X_now, q[-1])
                poses = [X_WG, backed_off(X_WG, 0.1)]
                if swings:
                    poses += [raised(X_WG, self.params.survey_z), raised(X_WG, self.params.lift_z)]
                    if np.linalg.norm((X_WG.translation() - self.layout.p_WB[arm])[:2]) > self.params.max_reach:
                        continue
                reach = [check_reachable(self._plants[arm], X, q) for X in poses]
                if all(reach) and (not swings or all(r.q[ELBOW] <= -self.params.min_elbow_bend for r in reach)):
                    return X_WG, ""
                if swings or not reach[0] and reach[0].position_error > 0.01:
                    break  # rolls help an arm that reaches the spot but not the orientation
        return None, f"none of the {len(order)} cheapest grasps is reachable" + (
            f" from above with the elbow bent by {self.params.min_elbow_bend} rad" if swings else "")

    def _after_pick(self, context: Context, arm: str, memory: ArmMemory, t: float) -> None:
        """Fingers closed: lift if they hold something, otherwise open, back off and retry."""
        X_grasp = memory.plan.poses[-1]
        if closed_on_object(self._wsg(context, arm)):
            X_lift = raised(X_grasp, self.params.lift_z)
            plan = plan_moves(X_grasp, WSG_CLOSED, t, [
                Move("lift", X_lift, WSG_CLOSED),
                Move("hold", self._wrist_centered(arm, self.layout.survey[arm], X_lift, self._q(context, arm)[-1]),
                     WSG_CLOSED),
            ], max_speed=self.params.lift_speed)
            self.enter(memory, arm, "lift", t, plan, why=f"holding, opening {self._wsg(context, arm)[0]:.3f} m")
            return
        attempts = self._count_failed_grasp(arm, memory, t)
        plan = plan_moves(X_grasp, WSG_CLOSED, t, [Move("open", X_grasp, WSG_OPEN, hold=0.4),
                                                   Move("back_off", raised(X_grasp, self.params.survey_z), WSG_OPEN)])
        self.enter(memory, arm, "recover", t, plan, why=f"fingers closed on nothing (attempt {attempts})")

    def _followed(self, context: Context, memories: dict[str, ArmMemory], arm: str, t: float) -> bool:
        """True if the arm ended its plan within ``arrival_tolerance`` of the plan's last pose, or
        its carries do not swing around its base (``Layout.swings``: there an arm that stalls is
        in the other's way); if not, it could not follow (its links are not where the joint
        plans assume), so both arms stop (failure ``unreachable``)."""
        error = float(np.linalg.norm(self._X_WG(context, arm).translation() - memories[arm].plan.poses[-1].translation()))
        if error <= self.params.arrival_tolerance or not self.layout.swings(arm, self.params.swing_angle):
            return True
        self.failure = self.failure or "unreachable"
        mode = memories[arm].mode
        for other in self.arms:
            self._finish(memories[other], other, t, f"{arm} ended its {mode} plan {error:.3f} m from its target")
        return False

    def _count_failed_grasp(self, arm: str, memory: ArmMemory, t: float) -> int:
        """Records a failed grasp at the arm's last grasp spot (its pads' centre); after ``max_attempts`` near one spot
        the arm gives up on that object. Returns the failed attempts near the spot."""
        spot = np.asarray(memory.data["grasp_at"])
        if "grasp_X_WG" in memory.data:
            memory.data["failed_grasps"] = [*memory.data.get("failed_grasps", []), memory.data["grasp_X_WG"]]
        failed = [*memory.data.get("failed_at", []), spot]
        memory.data["failed_at"] = failed
        attempts = sum(np.linalg.norm(f - spot) <= self.params.give_up_radius for f in failed)
        if attempts >= self.params.max_attempts:
            memory.data["failed_at"] = [f for f in failed if np.linalg.norm(f - spot) > self.params.give_up_radius]
            memory.data["given_up"] = [*memory.data.get("given_up", []), spot]
            self.gave_up.append({"arm": arm, "at": np.round(spot, 3).tolist(), "t": round(t, 2)})
            self.failure = self.failure or "grasp failed"  # the spot and count are in gave_up
        return attempts

    def _release(self, context: Context, arm: str, memories: dict[str, ArmMemory], t: float) -> None:
        """At the drop-off: lower the object, open and stand still while it falls, rise again.
        An arm that arrives more than ``arrival_tolerance`` short (it could not follow the plan)
        stops both arms: its links are not where the joint plan thinks."""
        memory = memories[arm]
        X_drop = memory.plan.poses[-1]
        error = float(np.linalg.norm(self._X_WG(context, arm).translation() - X_drop.translation()))
        if not self._followed(context, memories, arm, t):
            return
        holding = closed_on_object(self._wsg(context, arm))
        if holding:
            memory.counters["released"] = memory.counters.get("released", 0) + 1
            memory.data["delivered_at"] = X_drop.translation()
            memory.data["delivered_colour"] = memory.data.get("carried_colour")
            memory.data["dropped_at"] = [*memory.data.get("dropped_at", []), X_drop.translation()]
        X_low = raised(X_drop, X_drop.translation()[2] - self.params.release_lower)
        plan = plan_moves(X_drop, WSG_CLOSED, t, [Move("lower", X_low, WSG_CLOSED),
                                                  Move("open", X_low, WSG_OPEN, hold=self.params.release_hold_s),
                                                  Move("raise", X_drop, WSG_OPEN)], max_speed=self.params.lift_speed)
        why = (f"released over the destination (arrival error {error:.3f} m)" if holding
               else "arrived empty-handed: the object slipped out")
        self.enter(memory, arm, "release", t, plan, why=why)

    def _bin_contents(self, memories: dict[str, ArmMemory], bin_name: str) -> np.ndarray:
        """Returns where things lie in a bin, as the controller knows it, shape (N, 3): the owner's
        last look if the bin is one arm's source, else (a bin only delivered into, which the
        controller does not watch) the drop-offs of every delivery into it so far."""
        owner = self.layout.owner(bin_name)
        if owner is not None:
            data = memories[owner].data
            return np.vstack([data.get("seen", np.zeros((0, 3))), data.get("foreign", np.zeros((0, 3)))])
        drops = [p for arm in self.arms if self.layout.destination[arm].name == bin_name
                 for p in memories[arm].data.get("dropped_at", [])]
        return np.array(drops).reshape(-1, 3)

    def _drop_spot(self, context: Context, memories: dict[str, ArmMemory], arm: str) -> RigidTransform:
        """Returns the arm's reachable drop-off spot farthest (in the floor plane) from what lies
        in its destination bin (``_bin_contents``): the object neither lands on one nor
        knocks the owner's own objects about. Reachable: inverse kinematics reaches the spot and
        the spot lowered by ``release_lower``; if none is, the first spot."""
        p_WP = self._bin_contents(memories, self.layout.destination[arm].name)
        spots = self.layout.drop_spots(arm)
        if len(p_WP) == 0:
            return spots[0]
        p_WS = np.array([X.translation() for X in spots])
        clearance, _ = cKDTree(p_WP[:, :2]).query(p_WS[:, :2])
        q = self._q(context, arm)
        for index in np.argsort(-clearance, kind="stable"):
            X = spots[index]
            X_low = raised(X, X.translation()[2] - self.params.release_lower)
            if all(check_reachable(self._plants[arm], Y, q) for Y in (X, X_low)):
                return X
        return spots[0]

    def _look_at_deliveries(self, context: Context, memories: dict[str, ArmMemory], owner: str) -> None:
        """Before an arm chooses a grasp: the look at each delivery into its source bin not looked
        at yet, by an arm that has left the drop-off (``_delivery_look``). Arms that return
        together from their drop-offs (the swap) are looked at here, with the delivering arm away
        above its own bin, not while its gripper still hangs over the delivered object."""
        for arm in self.arms:
            if (arm != owner and "delivered_at" in memories[arm].data
                    and self.layout.destination[arm].name == self.layout.source[owner].name
                    and memories[arm].mode not in ("carry", "release", "wait_return")):
                self._delivery_look(context, memories, arm)

    def _delivery_look(self, context: Context, memories: dict[str, ArmMemory], arm: str) -> None:
        """A look at the bin an arm delivered into, once it has cleared out and the object has
        settled: what is new since the owner's last look (from its hold pose, and the owner has
        not touched the bin since) is the delivered object; the owner's
        foreign points take it in (``delivered_points``) and follow the earlier ones. A bin that
        is no arm's source (``shared_bin``'s destination) needs no look: nobody picks there."""
        owner = self.layout.owner(self.layout.destination[arm].name)
        if owner is None:
            memories[arm].data.pop("delivered_at")
            return
        cloud = self._source_cloud(context, memories[owner], owner)
        p_WP = cloud.xyzs().T
        data = memories[owner].data
        p_WSeen = data.get("seen", np.zeros((0, 3)))
        colours = chromaticity(cloud.rgbs()) if cloud.has_rgbs() else None
        colours_seen = data.get("seen_colours")
        new = delivered_points(p_WSeen, p_WP, memories[arm].data.pop("delivered_at"), self.params.own_radius,
                               self.params.delivery_reach, colours, memories[arm].data.pop("delivered_colour", None),
                               self.params.colour_tolerance,
                               colours_seen if colours_seen is not None and len(colours_seen) == len(p_WSeen) else None,
                               self.params.still_radius)
        tracked = foreign_points(p_WP, p_WSeen, data.get("foreign"), self.params.own_radius, self.params.foreign_growth)
        data["seen"], data["foreign"] = p_WP, p_WP[new | tracked]
        data["seen_colours"] = colours

    def _finish(self, memory: ArmMemory, arm: str, t: float, why: str) -> None:
        """The arm has nothing left to do: it holds where it is until a joint plan parks it."""
        X_hold = memory.plan.pose_at(t) if memory.plan is not None else None
        plan = None if X_hold is None else plan_moves(X_hold, WSG_OPEN, t, [Move("hold", X_hold, WSG_OPEN, hold=0.4)])
        self.enter(memory, arm, "done", t, plan, why=why)
        memory.data["done_at"] = t

    def finished(self, context: Context) -> bool:
        """True when every arm is done and still (no plan running)."""
        t = context.get_time()
        return all(m.mode == "done" and m.plan_done(t) for m in self.memories(context).values())

    def idle_times(self, end_time: float) -> dict[str, float]:
        """Returns each arm's time in ``IDLE_MODES`` (waiting for the other arm or for nothing) (s)."""
        idle = {arm: 0.0 for arm in self.arms}
        for arm in self.arms:
            trace = [(t, mode) for t, a, mode, _ in self.events if a == arm]
            spans = zip(trace, [*trace[1:], (end_time, None)])
            idle[arm] = sum(t1 - t0 for (t0, mode), (t1, _) in spans if mode in IDLE_MODES)
            if not trace:  # never left "start"
                idle[arm] = end_time
            elif trace[0][0] > 0.0:  # the start mode before the first event
                idle[arm] += trace[0][0]
        return idle


# --- The design's controllers, as the runner sees them ----------------------------------------


def joint_plan_summary(report: dict) -> dict:
    """Returns what a benchmark of the single design adds to its summary: executed and planned
    distances, tracking and the abruptness of the planned paths.

    Args:
        report: A ``run_benchmark`` report (or the JSON it wrote) of ``single`` or
            ``single_clearance``.

    Returns:
        {"trials", "successes", "min_ee_distance_m" (executed), "planned_min_ee_distance_m",
        "max_tracking_error_m", "trials_with_arm_contact", "joint_plans", "median_plan_duration_s",
        "peak_acceleration" and "peak_jerk" ({"median", "max"} over the joint plans, of either arm)}.

    Raises:
        ValueError: the report has no trials, or its trials hold no joint plans.
    """
    trials = report["trials"]
    plans = [plan for trial in trials for plan in trial["details"].get("joint_plans", [])]
    if not trials or not plans:
        raise ValueError("the report has no trials with joint plans (is it a benchmark of the single design?)")

    def spread(key: str) -> dict:
        peaks = np.array([max(plan[key]) for plan in plans])
        return {"median": round(float(np.median(peaks)), 3), "max": round(float(peaks.max()), 3)}

    return {
        "trials": len(trials),
        "successes": sum(trial["success"] for trial in trials),
        "min_ee_distance_m": min(trial["min_ee_distance_m"] for trial in trials),
        "planned_min_ee_distance_m": min(plan["min_ee_distance_m"] for plan in plans),
        "max_tracking_error_m": max(max(trial["details"]["max_tracking_error_m"].values()) for trial in trials),
        "trials_with_arm_contact": sum(trial["arm_contacts"] > 0 for trial in trials),
        "joint_plans": len(plans),
        "median_plan_duration_s": round(float(np.median([plan["duration_s"] for plan in plans])), 3),
        "peak_acceleration": spread("peak_acceleration"),
        "peak_jerk": spread("peak_jerk"),
    }


def move_counts(plans: list[dict]) -> dict:
    """Returns how a trial's joint moves went (from its ``plan_record``s):

    * ``together_moves``: plans on which both arms moved; ``turn_moves``: one arm moved, the
      other stood still;
    * ``checked_together``: together moves (``together_moves``) taken after passing the
      whole-arm check; ``checked_turns``: moves on which the arms took turns because every
      together move failed it; ``checks``: together plans checked (each ``d`` tried counts);
    * ``predicted_min_arm_distance_m``: the smallest predicted whole-arm distance of the
      executed plans (m).
    """
    predicted = [p["predicted_min_arm_distance_m"] for p in plans if "predicted_min_arm_distance_m" in p]
    return {
        "together_moves": sum(len(p.get("moving", [])) > 1 for p in plans),
        "turn_moves": sum(len(p.get("moving", [])) == 1 for p in plans),
        "checked_together": sum(bool(p.get("together")) for p in plans),
        "checked_turns": sum(bool(p.get("rejected")) and not p.get("together") for p in plans),
        "checks": sum(len(p.get("rejected", [])) + bool(p.get("together")) for p in plans),
        "predicted_min_arm_distance_m": min(predicted, default=None),
    }


class SingleControllers:
    """The single controller of a trial, as the runner sees it."""

    def __init__(self, controller: SingleController):
        self.controller = controller
        self._last_time = 0.0
        self._finish_time: float | None = None

    def finished(self, root_context: Context) -> bool:
        self._last_time = root_context.get_time()
        done = self.controller.finished(self.controller.GetMyContextFromRoot(root_context))
        if done and self._finish_time is None:
            self._finish_time = self._last_time
        return done

    def stats(self) -> ControllerStats:
        c = self.controller
        plans = c.plans
        notes = {
            "planner": {"qcqp": "Algorithm 2 (exact QCQP step)", "clearance": "clearance points"}[c.params.planner],
            "depth": c.params.depth if c.params.planner == "qcqp" else None,
            "d_m": c.params.d,
            "fence": {"normal": np.round(c.layout.fence.normal, 4).tolist(),
                      "offset_m": round(c.layout.fence.offset, 4), "margin_m": c.layout.fence.margin,
                      "far_arm": c.layout.order[0]},
            "joint_plans": plans,
            "planned_min_ee_distance_m": min((p["min_ee_distance_m"] for p in plans), default=None),
            "planned_min_key_frame_distance_m": min((p["min_key_frame_distance_m"] for p in plans), default=None),
            "peak_acceleration": max((max(p["peak_acceleration"]) for p in plans), default=None),
            "peak_jerk": max((max(p["peak_jerk"]) for p in plans), default=None),
            "max_tracking_error_m": {arm: round(e, 4) for arm, e in c.max_tracking_error.items()},
            "gave_up": c.gave_up,
            "schedule": c.params.schedule,
            **move_counts(plans),
            "exempt_objects": [],
        }
        return ControllerStats(
            idle_time_s=c.idle_times(self._last_time),
            grasp_compute_s=list(c.grasp_watch.durations),
            plan_compute_s=list(c.plan_watch.durations),
            failure=c.failure,
            finish_time_s=self._finish_time,
            notes=notes,
        )


def build(builder: DiagramBuilder, station: Diagram, scenario: Scenario, spawn, rng: np.random.Generator,
          params: SingleParams = SingleParams()) -> SingleControllers:
    """Adds the single controller (and both arms' pose controllers) to a trial's builder.

    Args:
        builder: The builder holding the station.
        station: The station.
        scenario: Its scenario (one of ``SCENARIO_ROUTES``: ``crossing``, ``shared_bin``).
        spawn: The trial's scene (unused: the controller sees the bins through its cameras).
        rng: The trial's random generator (grasp sampling).
        params: The design's settings (e.g. ``SingleParams(planner="clearance")``).

    Returns:
        The controllers, for the runner.
    """
    layout = layout_for(station, scenario, params)
    plant = station_plant(station)
    plant_context = plant.CreateDefaultContext()
    pose_controllers = {arm: add_pose_controller(builder, station, scenario, arm) for arm in layout.source}
    cameras = {arm: [CameraView(c, camera_pose(plant, plant_context, scenario.camera(c)).translation())
                     for c in layout.source[arm].region.cameras]
               for arm in layout.source}
    controller_plants = {arm: pc.controller_plant() for arm, pc in pose_controllers.items()}
    controller = builder.AddSystem(SingleController(
        layout, controller_plants, cameras, np.random.default_rng(rng.integers(2**32)), params,
        ArmClearance(station, scenario, controller_plants)))
    controller.set_name("single_controller")
    for arm, pose_controller in pose_controllers.items():
        config = scenario.arms[arm]
        builder.Connect(station.GetOutputPort(f"{config.iiwa}.state_estimated"), controller.GetInputPort(f"{arm}.iiwa_state"))
        builder.Connect(station.GetOutputPort(f"{config.wsg}.state_measured"), controller.GetInputPort(f"{arm}.wsg_state"))
        builder.Connect(controller.GetOutputPort(f"{arm}.X_WG_desired"), pose_controller.GetInputPort("X_WG_desired"))
        builder.Connect(controller.GetOutputPort(f"{arm}.wsg_position"), station.GetInputPort(f"{config.wsg}.position"))
    for camera in {c.name for views in cameras.values() for c in views}:
        builder.Connect(station.GetOutputPort(f"{camera}.point_cloud"), controller.GetInputPort(f"{camera}.point_cloud"))
    return SingleControllers(controller)

"""Settings of the single-controller design, grouped by what they tune."""

from __future__ import annotations

import dataclasses as dc

from bimanual.skills.bin_picking import PickingParams as BinPickingParams
from bimanual.skills.grip_watch import GripWatchParams

import numpy as np

PLANNERS = ("qcqp", "clearance")
SCHEDULES = ("checked", "one_at_a_time", "together")


@dc.dataclass(frozen=True)
class RolePose:
    """Where an arm drops off, parks and passes its clearance point, as offsets (``layout_for``).

    With the arms facing each other across the fence (``facing_layout``) the offsets go into the
    arm's own side of the fence, away from the other bin and in front of its base; with the bases
    side by side, toward the bases and along the bases' line.
    """

    drop_along_normal: float = 0.12  # m, from the destination bin's centre into the arm's side
    drop_toward_base: float = 0.06  # m, along the bases' line (facing: away from the other bin)
    drop_height: float = 0.45  # m, world height of the drop-off pose
    park_ahead: float = 0.25  # m, from the base toward the bins (facing: toward the fence)
    park_outward: float = 0.30  # m, along the bases' line, away from the other base (side by side)
    park_height: float = 0.60  # m, world height of the park pose
    clearance_along_normal: float = 0.16  # m, the baseline's clearance point, into the arm's side
    clearance_height: float = 0.60  # m, world height of the clearance point


@dc.dataclass(frozen=True)
class LayoutParams:
    """The poses and the fence derived from the scenario (``layout.layout_for``)."""

    far_arm: str = "right"  # arm 1 of the joint plans, on the fence normal's side
    poses: RolePose = RolePose()  # drop-off, park and clearance offsets of either arm
    drop_spots: tuple[tuple[float, float], ...] = ((0.0, 0.0), (-0.07, 0.0), (0.04, 0.0),
                                                   (0.0, -0.04), (-0.07, -0.04))  # m, candidate drop-off offsets
    survey_offset: float = 0.10  # m, from the source bin's centre into the arm's side: where it chooses
    survey_z: float = 0.50  # m, height of that survey pose
    wait_inset: float = 0.02  # m, the waiting pose's distance inside the bin's walls
    wait_z: float = 0.75  # m, height of the waiting pose: the other arm's forearm passes below
    fence_margin: float = 0.03  # m, each planned mid-point keeps this far from the fence (Eq. 2)
    swing_angle: float = np.pi / 2  # rad, bins this far apart in bearing from a base: its carries swing


@dc.dataclass(frozen=True)
class OwnershipParams:
    """Which cloud points are an arm's own objects (``ownership``)."""

    fence_reach: float = 0.03  # m, facing arms own nothing farther than this beyond the fence
    min_object_points: int = 40  # fewer own points than this: the arm is done
    own_radius: float = 0.03  # m, a point that moved less than this between two looks is the same
    delivery_reach: float = 0.2  # m, a delivered object lands this close (horizontally) to the drop-off
    foreign_growth: float = 0.05  # m, a point first seen this close to a delivered one is part of it
    colour_tolerance: float = 0.1  # chromaticity distance of a point of the delivered object's colour
    still_radius: float = 0.01  # m, an own point this close to one of the last look has not moved
    pushed_share: float = 0.2  # an object this much tracked as delivered is delivered wherever it moved
    vanished_share: float | None = None  # a moved object this much of a vanished delivered one's colours is it (None: off)


@dc.dataclass(frozen=True)
class PickingParams:
    """The per-arm bin picking and releasing (``picking``, ``placing``)."""

    settle_s: float = 0.5  # s, wait at the start for the spawned objects to settle
    bin: BinPickingParams = BinPickingParams(objects_per_search=3, reach_checks=8, prefer="middle",
                                             max_cost=1.0)  # the shared skill's choice
    reach_rolls: tuple[float, ...] = (0.2, 0.4, 0.6)  # rad, rolls about the closing axis tried, each both ways
    slip_settle_s: float = 1.0  # s, the arm stands open this long after its object slipped out
    lift_z: float = 0.45  # m, height to which a grasped object is lifted straight up
    lift_speed: float = 0.15  # m/s, of the lift and the release: slow, so the object does not swing
    min_elbow_bend: float = 0.3  # rad, least elbow bend (joint 4) of a grasp of an arm whose carries swing
    max_reach: float = 0.72  # m, farthest grasp (horizontally from the base) of such an arm
    reach_margin: float = 0.02  # m, such an arm leans its approach out for objects beyond max_reach less this
    max_tilt: float = 0.6  # rad, farthest such a lean turns the approach from straight down
    release_hold_s: float = 1.0  # s, the arm stands still while opening at the drop-off
    release_lower: float = 0.1  # m, how far below the drop-off pose the object is lowered before opening, at least
    release_clearance: float = 0.05  # m, and further, to this far above the destination floor, for what hung below the pads at the grasp
    watch: GripWatchParams = GripWatchParams()  # when a grip lifted or held over the bin counts as slipping
    put_down_above: float = 0.01  # m, a slipping object is lowered to this far above where it was grasped
    look_reuse_tolerance: float | None = 1e-5  # m, a shared bin's look this close to the last fitted one reuses it (None: off)


@dc.dataclass(frozen=True)
class JointPlanParams:
    """The joint paths of both arms (``joint_plans``)."""

    depth: int = 4  # Algorithm 2's recursion depth (2^depth + 1 key frames)
    d: float = 0.25  # m, least end-effector distance at the planned key frames: the gripper's size
    carry_speed: float = 0.3  # m/s, speed limit of the fastest segment
    max_angular_speed: float = 0.8  # rad/s, gripper angular speed limit of every plan
    smooth: bool = False  # refine all of the QCQP's key frames together (``planning.smoothing``)


@dc.dataclass(frozen=True)
class CheckParams:
    """The whole-arm check of the ``checked`` schedule (``scheduler``)."""

    retry_d: tuple[float, ...] = (0.35, 0.45)  # m, larger d a together move is planned with after failing
    clearance: float = 0.06  # m, least predicted whole-arm distance of a together move


@dc.dataclass(frozen=True)
class SafetyParams:
    """When the controller stops both arms (``safety``)."""

    arrival_tolerance: float = 0.05  # m, a swinging arm ending a lift or carry farther off its target
    stall_tolerance: float = 0.2  # m, a swinging arm lagging its command by more than this


@dc.dataclass(frozen=True)
class SingleParams:
    """Settings of the single-controller design.

    Attributes:
        planner: ``"qcqp"`` (Algorithm 2) or ``"clearance"`` (the hand-designed baseline).
        schedule: ``"checked"``: each joint move is first tried with the arms moving together and
            taken so if the whole-arm check passes, else the arms take turns; ``"one_at_a_time"``:
            they always take turns; ``"together"``: both move at once, unchecked (the paper).
        period_s: Controller update period (s).
    """

    planner: str = "qcqp"
    schedule: str = "checked"
    layout: LayoutParams = LayoutParams()
    ownership: OwnershipParams = OwnershipParams()
    picking: PickingParams = PickingParams()
    planning: JointPlanParams = JointPlanParams()
    check: CheckParams = CheckParams()
    safety: SafetyParams = SafetyParams()
    period_s: float = 0.05

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise ValueError(f"planner={self.planner!r}; expected one of {PLANNERS}")
        if self.schedule not in SCHEDULES:
            raise ValueError(f"schedule={self.schedule!r}; expected one of {SCHEDULES}")

    @property
    def fenced(self) -> bool:
        """Whether the joint plans keep to the geofence whatever the layout (``together``)."""
        return self.schedule == "together"

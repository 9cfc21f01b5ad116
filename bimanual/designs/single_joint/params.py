"""Settings of the ``single_joint`` design."""

from __future__ import annotations

import dataclasses as dc

from bimanual.designs.single.params import OwnershipParams, SingleParams
from bimanual.planning.joint_space import JointSpaceParams

JOINT_PLANNING = JointSpaceParams(velocity_scale=0.5, max_acceleration=2.0, control_points=5, influence_m=0.03,
                                  goal_lower=(-0.06, -0.1, 0.0), goal_upper=(0.06, 0.1, 0.2), path_cost="none")
"""The planner's settings here: half the iiwa's joint speed and 2 rad/s^2, so a held object stays
in the fingers, and goals searched within 6 cm of a drop-off along x and 10 cm along y (the bins'
long side in both crossing layouts), up to 20 cm higher, so a moved drop-off stays over the bin.
Five control points and pairs up to 3 cm beyond the margin in the constraint: fewer variables and
fewer pairs per evaluation, so a SNOPT solve costs less (``benchmarks/joint_planning.py
--control-points 6 5 --influence 0.05 0.03``); validation is as strict. The duration alone is
minimized (``path_cost="none"``): SNOPT converges in fewer iterations without the path length's
sum of norms, and the paths come out no longer (``benchmarks/joint_planning.py --path-cost``)."""

EMPTY_PLANNING = dc.replace(JOINT_PLANNING, velocity_scale=1.0, max_acceleration=4.0)
"""The planner's settings for a move in which no gripper holds an object (the returns, the parks):
the iiwa's full joint speed and 4 rad/s^2, since nothing can slip out of empty fingers; the rest as
``JOINT_PLANNING``."""


@dc.dataclass(frozen=True)
class PickCheckParams:
    """Settings of the pick check.

    Attributes:
        clearance_m: The least whole-arm distance a pick may come to the other arm (m).
        start_slack_m: A pick that starts closer than ``clearance_m`` may come this much closer than
            its start (the arms stand still at the start, so a posture that close is a swap's end) (m).
        floor_m: The least distance any pick is admitted at, however close it starts (m).
        step_s: The time between two predicted postures along a plan (s).
        descent_step_s: The time between two control points of a joint pick's descent (s): the
            B-spline through them lags them by about this much, so the fingers close at the grasp.
        recheck_s: How often a waiting pick is checked again (s).
        max_wait_s: The longest a pick waits; then it starts whatever the check says (s).
    """

    clearance_m: float = 0.015
    start_slack_m: float = 0.003
    floor_m: float = 0.005
    step_s: float = 0.2
    descent_step_s: float = 0.04
    recheck_s: float = 0.2
    max_wait_s: float = 8.0

    def __post_init__(self) -> None:
        for name in ("clearance_m", "start_slack_m", "floor_m", "max_wait_s"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"PickCheckParams: {name} must be >= 0, got {getattr(self, name)}")
        for name in ("step_s", "descent_step_s", "recheck_s"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"PickCheckParams: {name} must be > 0, got {getattr(self, name)}")


@dc.dataclass(frozen=True)
class SingleJointParams:
    """Settings of the ``single_joint`` design.

    Attributes:
        single: The single controller's settings (its schedule ``together``: no turns; a delivered
            object pushed beyond the tracking found by the colours of what vanished, ``vanished_share``:
            side by side, each drop-off lies near the last one, and a landing object rolls the one before).
        joint: The joint-space planner's settings for a move in which a gripper holds an object.
        joint_empty: Its settings for a move in which no gripper holds one (faster: ``EMPTY_PLANNING``).
        held_radius_m: The ball at the pads that stands for a held object whose grasp left no points (m).
        held_padding_m: Added on every side of a held object's box (``JointPicker``): it may shift
            in the fingers, and the cloud misses its hidden faces (m).
        record_samples: Gripper poses sampled along each path for its record (abruptness, distances).
        settle_s: How long after a swap's end the executed check still samples the arms (s).
        tracking_allowance_m: The most tracking error (both arms' together) the executed check
            subtracts from a swap's validated distance (``executed.py``): 95% of swaps track within
            6 mm, so 1 cm leaves the usual ones their measured error and holds the rest to 1 cm (m).
        executed_floor_m: The least executed distance the check accepts of any swap (m).
        start_floor_m: The least distance a path is accepted at when its start is inside the
            margin (``scheduler.start_margin``) (m).
        pick_check: The whole-arm check of each pick against the other arm (``pick_check``).
        drop_pair_retries: Other pairs of drop-offs a carry of both arms is planned to when its
            plan fails (``placing.other_pairs``).
    """

    single: SingleParams = SingleParams(schedule="together", ownership=OwnershipParams(vanished_share=0.5))
    joint: JointSpaceParams = JOINT_PLANNING
    joint_empty: JointSpaceParams = EMPTY_PLANNING
    held_radius_m: float = 0.05
    held_padding_m: float = 0.01
    record_samples: int = 41
    settle_s: float = 0.5
    tracking_allowance_m: float = 0.01
    executed_floor_m: float = 0.002
    start_floor_m: float = 0.005
    pick_check: PickCheckParams = PickCheckParams()
    drop_pair_retries: int = 2

    def __post_init__(self) -> None:
        if self.single.schedule != "together":
            raise ValueError(f"SingleJointParams: single.schedule={self.single.schedule!r}; expected 'together' "
                             "(every swap is planned for both arms at once)")
        if self.held_radius_m < 0.0:
            raise ValueError(f"SingleJointParams: held_radius_m must be >= 0, got {self.held_radius_m}")
        for name in ("tracking_allowance_m", "executed_floor_m", "start_floor_m"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"SingleJointParams: {name} must be >= 0, got {getattr(self, name)}")
        if self.held_padding_m < 0.0:
            raise ValueError(f"SingleJointParams: held_padding_m must be >= 0, got {self.held_padding_m}")
        if self.drop_pair_retries < 0:
            raise ValueError(f"SingleJointParams: drop_pair_retries must be >= 0, got {self.drop_pair_retries}")

    def planning(self, holding: bool) -> JointSpaceParams:
        """Returns the planner's settings for a move in which some gripper holds an object
        (``holding``: ``joint``) or none does (``joint_empty``)."""
        return self.joint if holding else self.joint_empty

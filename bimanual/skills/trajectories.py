"""Gripper pose and finger-opening trajectories through key frames.

Poses are world-frame gripper poses X_WG (G = the gripper's ``body`` frame: fingers close
along G_x, the gripper approaches along +G_y). A pose trajectory interpolates positions
linearly and orientations by slerp (``PiecewisePose.MakeLinear``), so each segment moves at
constant speed; ``segment_duration`` picks each segment's duration from speed limits.

``pick_and_place`` lays out the key frames of one pick and place::

    start -> pre_grasp -> grasp -> close -> lift -> transit -> pre_place -> place -> open -> retreat

Feed ``plan.pose_trajectory()`` to ``bimanual.skills.motion.PoseTrajectorySource`` and
``plan.gripper_trajectory()`` to the gripper (``bimanual.skills.motion.add_gripper_trajectory_source``).
"""

from __future__ import annotations

import dataclasses as dc
import functools
from collections.abc import Sequence

import numpy as np
from pydrake.math import RigidTransform
from pydrake.trajectories import PiecewisePolynomial, PiecewisePose

WSG_OPEN = 0.107  # m: finger opening of an open gripper (the WSG's range is 0..0.11)
WSG_CLOSED = 0.0  # m: commanded when grasping; the gripper squeezes at its force limit
GRIP_DURATION = 0.5  # s: the gripper holds still this long while it closes or opens

MAX_SPEED = 0.4  # m/s: default translational speed limit of the gripper
MAX_ANGULAR_SPEED = 1.0  # rad/s: default angular speed limit of the gripper
MIN_DURATION = 0.3  # s: shortest segment
_SHORTEST_SEGMENT = 1e-3  # s: keeps key-frame times increasing when min_duration is 0

PICK_PLACE_LABELS = (
    "start", "pre_grasp", "grasp", "close", "lift", "transit", "pre_place", "place", "open", "retreat",
)


def pose_trajectory(times: Sequence[float], poses: Sequence[RigidTransform]) -> PiecewisePose:
    """Returns the pose trajectory through key frames: linear in position, slerp in orientation.

    Args:
        times: Key-frame times (s), strictly increasing, at least two.
        poses: The key-frame poses X_WG, one per time.

    Returns:
        The ``PiecewisePose`` (it holds the end poses outside [times[0], times[-1]]).

    Raises:
        ValueError: fewer than two key frames, a length mismatch, or times not increasing.
    """
    times = _check_times(times, len(poses))
    return PiecewisePose.MakeLinear(list(times), list(poses))


def gripper_trajectory(times: Sequence[float], openings: Sequence[float]) -> PiecewisePolynomial:
    """Returns the finger-opening trajectory through key frames (first-order hold).

    Args:
        times: Key-frame times (s), strictly increasing, at least two.
        openings: Finger openings (m) at those times, in [0, 0.11].

    Returns:
        A 1-row ``PiecewisePolynomial`` (it holds its end values outside the time range).

    Raises:
        ValueError: as ``pose_trajectory``.
    """
    times = _check_times(times, len(openings))
    return PiecewisePolynomial.FirstOrderHold(times, np.asarray(openings, dtype=float).reshape(1, -1))


def _check_times(times: Sequence[float], count: int) -> np.ndarray:
    """Returns ``times`` as an array after checking it against the number of key frames."""
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or len(times) != count:
        raise ValueError(f"expected one time per key frame: {len(times)} times, {count} key frames")
    if count < 2:
        raise ValueError(f"a trajectory needs at least two key frames, got {count}")
    if np.any(np.diff(times) <= 0):
        raise ValueError(f"key-frame times must increase strictly, got {np.round(times, 4).tolist()}")
    return times


def pose_distance(X_A: RigidTransform, X_B: RigidTransform) -> tuple[float, float]:
    """Returns the distance between two poses.

    Args:
        X_A: A pose (in some frame W).
        X_B: Another pose in the same frame.

    Returns:
        (translation distance in m, rotation angle in rad, in [0, pi]).
    """
    distance = np.linalg.norm(X_B.translation() - X_A.translation())
    angle = X_A.rotation().InvertAndCompose(X_B.rotation()).ToAngleAxis().angle()
    return float(distance), float(angle)


def segment_duration(
    X_A: RigidTransform,
    X_B: RigidTransform,
    max_speed: float = MAX_SPEED,
    max_angular_speed: float = MAX_ANGULAR_SPEED,
    min_duration: float = MIN_DURATION,
) -> float:
    """Returns how long a straight (linear + slerp) move from X_A to X_B takes within limits.

    Args:
        X_A: Start pose.
        X_B: End pose.
        max_speed: Translational speed limit (m/s), > 0.
        max_angular_speed: Angular speed limit (rad/s), > 0.
        min_duration: The shortest duration (s) returned, >= 0 (also for X_A == X_B).

    Returns:
        max(distance / max_speed, angle / max_angular_speed, min_duration), in s.
    """
    if max_speed <= 0 or max_angular_speed <= 0 or min_duration < 0:
        raise ValueError(
            f"speed limits must be > 0 and min_duration >= 0, got {max_speed}, {max_angular_speed}, {min_duration}"
        )
    distance, angle = pose_distance(X_A, X_B)
    return max(distance / max_speed, angle / max_angular_speed, min_duration)


def backed_off(X_WG: RigidTransform, distance: float) -> RigidTransform:
    """Returns X_WG moved back by ``distance`` along the gripper's approach axis (-G_y)."""
    return X_WG @ RigidTransform([0.0, -distance, 0.0])


def raised(X_WG: RigidTransform, z: float) -> RigidTransform:
    """Returns X_WG with its position moved to world height ``z`` (same orientation)."""
    p_WG = X_WG.translation().copy()
    p_WG[2] = z
    return RigidTransform(X_WG.rotation(), p_WG)


SMOOTH_PEAK_SPEED = 1.875
"""Peak over mean speed of the minimum-jerk profile s = 10 u^3 - 15 u^4 + 6 u^5."""


def minimum_jerk_time(times: np.ndarray, t: float) -> float:
    """Maps a time in a key-frame segment to the time at which a constant-speed motion is where
    a minimum-jerk motion (zero velocity and acceleration at both key frames) is at t.

    Args:
        times: Key-frame times, increasing.
        t: A time within [times[0], times[-1]].
    """
    i = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
    t0, t1 = float(times[i]), float(times[i + 1])
    u = (t - t0) / (t1 - t0)
    return t0 + (t1 - t0) * (10 * u**3 - 15 * u**4 + 6 * u**5)


@dc.dataclass
class KeyframePlan:
    """Key frames of a gripper motion: times, gripper poses X_WG, finger openings, labels.

    Attributes:
        times: Key-frame times (s), strictly increasing.
        poses: Gripper poses X_WG at the key frames.
        openings: Commanded finger openings (m) at the key frames.
        labels: Key-frame names.
        smooth: Start and stop at every key frame with a minimum-jerk time scaling
            (``minimum_jerk_time``) instead of moving at constant speed between them: a jolt at a key
            frame swings what hangs in the gripper.
    """

    times: np.ndarray
    poses: list[RigidTransform]
    openings: np.ndarray
    labels: list[str]
    smooth: bool = False

    def pose_trajectory(self) -> PiecewisePose:
        """Returns the gripper pose trajectory through the key frames."""
        return pose_trajectory(self.times, self.poses)

    def gripper_trajectory(self) -> PiecewisePolynomial:
        """Returns the finger-opening trajectory through the key frames."""
        return gripper_trajectory(self.times, self.openings)

    def pose_at(self, t: float) -> RigidTransform:
        """Returns the commanded gripper pose at time t (held before the start and after the end)."""
        if len(self.times) == 1:
            return self.poses[0]
        t = float(np.clip(t, self.times[0], self.times[-1]))
        if self.smooth:
            t = minimum_jerk_time(self.times, t)
        return self._trajectory.GetPose(t)

    @functools.cached_property
    def _trajectory(self) -> PiecewisePose:
        return self.pose_trajectory()

    def opening_at(self, t: float) -> float:
        """Returns the commanded finger opening at time t (held outside the key frames)."""
        return float(np.interp(t, self.times, self.openings))

    def time(self, label: str) -> float:
        """Returns the time (s) of the key frame called ``label``."""
        return float(self.times[self._index(label)])

    def pose(self, label: str) -> RigidTransform:
        """Returns the gripper pose X_WG of the key frame called ``label``."""
        return self.poses[self._index(label)]

    @property
    def end_time(self) -> float:
        """The last key frame's time (s)."""
        return float(self.times[-1])

    def _index(self, label: str) -> int:
        if label not in self.labels:
            raise KeyError(f"no key frame '{label}'; key frames: {', '.join(self.labels)}")
        return self.labels.index(label)


@dc.dataclass(frozen=True)
class Move:
    """One key frame to reach: a pose and an opening, timed by the speed limits or held.

    Attributes:
        label: The key frame's name.
        pose: The gripper pose X_WG to reach.
        opening: The finger opening commanded at that key frame (m).
        hold: If given, the key frame comes this long after the previous one (s), whatever the
            distance (e.g. standing still while the fingers close).
    """

    label: str
    pose: RigidTransform
    opening: float
    hold: float | None = None


def plan_moves(
    X_WG_start: RigidTransform,
    opening_start: float,
    t_start: float,
    moves: Sequence[Move],
    max_speed: float = MAX_SPEED,
    max_angular_speed: float = MAX_ANGULAR_SPEED,
    min_duration: float = MIN_DURATION,
    smooth: bool = False,
) -> KeyframePlan:
    """Returns the key frames from the current pose through ``moves``, each timed by
    ``segment_duration`` (or by its ``hold``).

    Args:
        X_WG_start: The gripper's pose now.
        opening_start: The finger opening commanded now (m).
        t_start: Now (s).
        moves: The key frames to reach, in order.
        max_speed: Translational speed limit (m/s).
        max_angular_speed: Angular speed limit (rad/s).
        min_duration: Shortest timed move (s).
        smooth: Minimum-jerk segments (``KeyframePlan.smooth``); timed moves are stretched by
            ``SMOOTH_PEAK_SPEED`` so that the peak speed stays within the limits.

    Returns:
        A plan whose first key frame, labelled ``start``, is the current pose.
    """
    times, poses, openings, labels = [t_start], [X_WG_start], [opening_start], ["start"]
    stretch = SMOOTH_PEAK_SPEED if smooth else 1.0
    for move in moves:
        duration = move.hold if move.hold is not None else stretch * segment_duration(
            poses[-1], move.pose, max_speed, max_angular_speed, min_duration
        )
        times.append(times[-1] + max(duration, _SHORTEST_SEGMENT))
        poses.append(move.pose)
        openings.append(move.opening)
        labels.append(move.label)
    return KeyframePlan(np.array(times), poses, np.array(openings), labels, smooth)


def pick_and_place(
    X_WG_start: RigidTransform,
    X_WG_grasp: RigidTransform,
    X_WG_place: RigidTransform,
    t_start: float = 0.0,
    approach_distance: float = 0.1,
    lift_height: float = 0.15,
    clearance_height: float | None = None,
    max_speed: float = MAX_SPEED,
    max_angular_speed: float = MAX_ANGULAR_SPEED,
    min_duration: float = MIN_DURATION,
    grip_duration: float = GRIP_DURATION,
    open_width: float = WSG_OPEN,
    closed_width: float = WSG_CLOSED,
) -> KeyframePlan:
    """Plans the key frames of one pick and place.

    The gripper moves open from ``X_WG_start`` to the pre-grasp pose (the grasp backed off by
    ``approach_distance`` along -G_y), approaches the grasp, holds still while it closes, lifts
    straight up, transits (at the lift height) to above the pre-place pose, goes down to the
    pre-place pose, approaches the place pose, holds still while it opens, and retreats to the
    pre-place pose. Every move is timed by ``segment_duration``.

    Args:
        X_WG_start: The gripper's pose now.
        X_WG_grasp: The gripper pose that grasps the object.
        X_WG_place: The gripper pose that holds the object where it is released.
        t_start: Time of the first key frame (s).
        approach_distance: Length of the approach and retreat moves along G_y (m), >= 0.
        lift_height: How far the grasped object is lifted straight up (m), >= 0.
        clearance_height: If given, the lift and transit go at least this high (world z, m).
        max_speed: Translational speed limit (m/s).
        max_angular_speed: Angular speed limit (rad/s).
        min_duration: Shortest move (s).
        grip_duration: How long the gripper holds still to close and to open (s), > 0.
        open_width: Finger opening when open (m).
        closed_width: Finger opening commanded to grasp (m).

    Returns:
        The ``KeyframePlan`` with key frames labelled as ``PICK_PLACE_LABELS``.
    """
    if approach_distance < 0 or lift_height < 0 or grip_duration <= 0:
        raise ValueError(
            "approach_distance and lift_height must be >= 0 and grip_duration > 0, got "
            f"{approach_distance}, {lift_height}, {grip_duration}"
        )
    moves = pick_and_place_moves(X_WG_grasp, X_WG_place, approach_distance, lift_height, clearance_height,
                                 grip_duration, open_width, closed_width)
    return plan_moves(X_WG_start, open_width, t_start, moves, max_speed, max_angular_speed, min_duration)


def pick_and_place_moves(
    X_WG_grasp: RigidTransform,
    X_WG_place: RigidTransform,
    approach_distance: float,
    lift_height: float,
    clearance_height: float | None,
    grip_duration: float,
    open_width: float,
    closed_width: float,
) -> list[Move]:
    """Returns the moves of ``pick_and_place`` (its arguments of the same names), in order."""
    pre_grasp = backed_off(X_WG_grasp, approach_distance)
    pre_place = backed_off(X_WG_place, approach_distance)
    z_lift = X_WG_grasp.translation()[2] + lift_height
    if clearance_height is not None:
        z_lift = max(z_lift, clearance_height)
    lift = raised(X_WG_grasp, z_lift)
    transit = raised(pre_place, max(z_lift, pre_place.translation()[2]))
    return [
        Move("pre_grasp", pre_grasp, open_width),
        Move("grasp", X_WG_grasp, open_width),
        Move("close", X_WG_grasp, closed_width, grip_duration),
        Move("lift", lift, closed_width),
        Move("transit", transit, closed_width),
        Move("pre_place", pre_place, closed_width),
        Move("place", X_WG_place, closed_width),
        Move("open", X_WG_place, open_width, grip_duration),
        Move("retreat", pre_place, open_width),
    ]

"""Algorithm 2 of the paper: recursive bimanual end-effector key frames, and its baseline.

``plan_recursive`` starts from the key frames (start, end) and, ``depth`` times, inserts
between every two consecutive key frames the mid-points that one QCQP step (``bimanual.planning.qcqp``)
returns, at the mid time: 2^depth + 1 synchronised key frames. Only positions are planned;
orientations follow the slerp from the start to the end orientation at each key frame's time.
``JointPlan.trajectories`` interpolates linearly between key frames (``PiecewisePose.MakeLinear``,
as in the paper). ``plan_clearance_point`` is the paper's first, hand-designed alternative.

Interpolation between key frames: both arms move along straight segments over the same time
interval, so their relative position r(t) = p1(t) - p2(t) is itself linear on each segment and

    |r(tau)|^2 = (1 - tau)|r_a|^2 + tau|r_b|^2 - tau(1 - tau)|r_b - r_a|^2 >= d^2 - |r_b - r_a|^2 / 4

when both key frames are >= d apart. So key frames >= d apart do NOT keep the end effectors
>= d apart along the segment (the arms may swap sides in between), but the dip is bounded by
the change of relative position L = |r_b - r_a| over the segment: the path stays >= sqrt(d^2 -
L^2/4). Deeper plans have shorter segments, so the dip shrinks -- once a new key frame lands in
a dip (a step whose midpoints are already >= d apart keeps them, on the same straight segment).
``JointPlan.min_distance`` gives the exact minimum along the paths, ``JointPlan.distance_bound``
the guarantee; planning with d' = sqrt(d^2 + L^2/4) guarantees d along a segment of relative
step L.
"""

from __future__ import annotations

import dataclasses as dc
import math
from collections.abc import Callable

import numpy as np
from pydrake.geometry import Box, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.trajectories import PiecewisePolynomial, PiecewisePose

from bimanual.planning.qcqp import Plane, StepResult, _fence_terms, _solve_steps, solve_step_exact

Step = Callable[..., StepResult]  # step(s1, e1, s2, e2, d, geofence) -> StepResult


class PlanningError(RuntimeError):
    """A QCQP step of Algorithm 2 has no solution.

    Attributes:
        depth: The recursion level (1 = the first split) at which it failed.
        segment: Index of the key-frame interval [segment, segment + 1] at that level.
        reason: The step's reason.
    """

    def __init__(self, depth: int, segment: int, reason: str | None):
        self.depth, self.segment, self.reason = depth, segment, reason
        super().__init__(f"Algorithm 2: no mid-point at depth {depth}, segment {segment}: {reason}")


@dc.dataclass
class JointPlan:
    """Synchronised key frames of both end effectors.

    Attributes:
        times: Key-frame times (s), increasing, shape (N,).
        poses1: X_WG of arm 1's gripper at each key frame.
        poses2: X_WG of arm 2's gripper at each key frame.
    """

    times: np.ndarray
    poses1: list[RigidTransform]
    poses2: list[RigidTransform]

    def positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Returns (p_WG1, p_WG2): key-frame positions of both arms, shape (N, 3) each."""
        return (np.array([X.translation() for X in self.poses1]),
                np.array([X.translation() for X in self.poses2]))

    def trajectories(self) -> tuple[PiecewisePose, PiecewisePose]:
        """Returns both arms' key frames interpolated linearly (positions) and by slerp."""
        times = list(self.times)
        return PiecewisePose.MakeLinear(times, self.poses1), PiecewisePose.MakeLinear(times, self.poses2)

    def key_frame_distances(self) -> np.ndarray:
        """Returns |p1 - p2| at each key frame, shape (N,)."""
        p1, p2 = self.positions()
        return np.linalg.norm(p1 - p2, axis=1)

    def segment_min_distances(self) -> np.ndarray:
        """Returns the exact minimum of |p1(t) - p2(t)| on each segment, shape (N - 1,).

        r(t) = p1(t) - p2(t) is linear on a segment: this is the distance from the origin to the
        segment [r_a, r_b].
        """
        p1, p2 = self.positions()
        r = p1 - p2
        ra, dr = r[:-1], np.diff(r, axis=0)
        length2 = np.einsum("ij,ij->i", dr, dr)
        tau = np.clip(-np.einsum("ij,ij->i", ra, dr) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
        return np.linalg.norm(ra + tau[:, None] * dr, axis=1)

    def distance_bound(self) -> np.ndarray:
        """Returns the guarantee sqrt(min(|r_a|, |r_b|)^2 - |r_b - r_a|^2 / 4) per segment (0 if < 0)."""
        p1, p2 = self.positions()
        r = p1 - p2
        near2 = np.minimum(np.einsum("ij,ij->i", r[:-1], r[:-1]), np.einsum("ij,ij->i", r[1:], r[1:]))
        dr = np.diff(r, axis=0)
        return np.sqrt(np.maximum(near2 - 0.25 * np.einsum("ij,ij->i", dr, dr), 0.0))

    def min_distance(self, samples: int | None = None) -> float:
        """Returns the smallest end-effector distance along the interpolated paths.

        Args:
            samples: None for the exact minimum (closed form per segment); otherwise the
                minimum over that many uniformly spaced times of ``trajectories()``.
        """
        if samples is None:
            return float(self.segment_min_distances().min())
        traj1, traj2 = self.trajectories()
        t = np.linspace(self.times[0], self.times[-1], samples)
        p1 = traj1.get_position_trajectory().vector_values(t)
        p2 = traj2.get_position_trajectory().vector_values(t)
        return float(np.linalg.norm(p1 - p2, axis=0).min())


def _slerp(X_a: RigidTransform, X_b: RigidTransform, fractions: np.ndarray) -> list[RotationMatrix]:
    """Returns the orientations a fraction of the way along the slerp from X_a's to X_b's."""
    q_a, q_b = X_a.rotation().ToQuaternion(), X_b.rotation().ToQuaternion()
    return [RotationMatrix(q_a.slerp(f, q_b)) for f in np.asarray(fractions, dtype=float).tolist()]


def _poses(X_start: RigidTransform, X_end: RigidTransform, times: np.ndarray, p: np.ndarray,
           rotations: list[RotationMatrix] | None = None) -> list[RigidTransform]:
    """Returns the key frames at positions p, turned along the slerp (or by the given rotations)."""
    if rotations is None:  # each frame from its slerped quaternion (RigidTransform makes its rotation matrix)
        q_a, q_b = X_start.rotation().ToQuaternion(), X_end.rotation().ToQuaternion()
        fractions = ((times - times[0]) / (times[-1] - times[0])).tolist()
        return [RigidTransform(q_a.slerp(f, q_b), p_i) for f, p_i in zip(fractions, p)]
    return [RigidTransform(R, p_i) for R, p_i in zip(rotations, p)]


def _same_turn(X_a1: RigidTransform, X_b1: RigidTransform, X_a2: RigidTransform, X_b2: RigidTransform) -> bool:
    """Tells whether two arms turn alike: the same start and the same end rotation, to the bit."""
    return X_a1.rotation().IsExactlyEqualTo(X_a2.rotation()) and X_b1.rotation().IsExactlyEqualTo(X_b2.rotation())


def _check_times(t_start: float, t_end: float) -> None:
    if not t_end > t_start:
        raise ValueError(f"t_end ({t_end}) must be after t_start ({t_start})")


def plan_recursive(
    X_start1: RigidTransform, X_start2: RigidTransform, X_end1: RigidTransform, X_end2: RigidTransform,
    depth: int, t_start: float, t_end: float, d: float,
    geofence: Plane | None = None, step: Step = solve_step_exact,
) -> JointPlan:
    """Algorithm 2: 2^depth + 1 synchronised key frames from recursive QCQP mid-points.

    Args:
        X_start1, X_start2: Start poses X_WG of arm 1's and arm 2's gripper.
        X_end1, X_end2: End poses.
        depth: Number of splits (0: just start and end).
        t_start, t_end: Times of the first and last key frame (s).
        d: Minimum end-effector distance at every planned key frame (m).
        geofence: Optional plane each planned mid-point respects (see ``bimanual.planning.qcqp``).
        step: The QCQP solver, ``solve_step_exact`` or ``solve_step_program``.

    Returns:
        The plan. Planned key frames are >= d apart; the start and end frames are the caller's.

    Raises:
        PlanningError: a step is infeasible (it names the depth and segment). We raise rather
            than return a flagged plan: a plan with a missing mid-point is not executable.
    """
    if depth < 0 or int(depth) != depth:
        raise ValueError(f"depth must be a non-negative integer, got {depth}")
    _check_times(t_start, t_end)
    p1 = np.array([X_start1.translation(), X_end1.translation()])
    p2 = np.array([X_start2.translation(), X_end2.translation()])
    if step is solve_step_exact and depth > 0:  # solve_steps_exact's checks, once for all levels
        if not (np.isfinite(p1).all() and np.isfinite(p2).all()):
            raise ValueError(f"plan: start and end positions must be finite, got {p1.tolist()}, {p2.tolist()}")
        if not (math.isfinite(d) and d >= 0):
            raise ValueError(f"plan: the minimum distance d must be finite and >= 0, got {d}")
        fence = None if geofence is None else _fence_terms(geofence)
    for level in range(1, int(depth) + 1):
        n = len(p1)
        new1, new2 = np.empty((2 * n - 1, 3)), np.empty((2 * n - 1, 3))
        new1[::2], new2[::2] = p1, p2
        if step is solve_step_exact:  # the level's steps at once: the same points, faster
            batch = _solve_steps(p1[:-1], p1[1:], p2[:-1], p2[1:], d, fence)
            failed = [i for i, reason in enumerate(batch.reasons) if reason is not None]
            if failed:
                raise PlanningError(level, failed[0], batch.reasons[failed[0]])
            new1[1::2], new2[1::2] = batch.p1, batch.p2
        else:
            for i in range(n - 1):
                result = step(p1[i], p1[i + 1], p2[i], p2[i + 1], d, geofence)
                if not result.feasible:
                    raise PlanningError(level, i, result.reason)
                new1[2 * i + 1], new2[2 * i + 1] = result.p1, result.p2
        p1, p2 = new1, new2
    times = np.linspace(t_start, t_end, len(p1))  # = the algorithm's repeated mid times
    poses1 = _poses(X_start1, X_end1, times, p1)
    shared = [X.rotation() for X in poses1] if _same_turn(X_start1, X_end1, X_start2, X_end2) else None
    return JointPlan(times, poses1, _poses(X_start2, X_end2, times, p2, shared))


WAIT_TOL = 1e-6  # start and end positions this close (m): the arm waits


def waits(X_start: RigidTransform, X_end: RigidTransform, tol: float = WAIT_TOL) -> bool:
    """Returns whether an arm waits in a joint plan: its start and end positions coincide.

    Both planners keep a waiting arm where it is (it may still turn in place): Algorithm 2's
    step leaves it at its midpoint, its own position, unless the distance constraint pushes it;
    the baseline does not send it through its clearance point.
    """
    return bool(np.linalg.norm(X_end.translation() - X_start.translation()) <= tol)


def _mid_pose(clearance: np.ndarray | RigidTransform, X_a: RigidTransform, X_b: RigidTransform) -> RigidTransform:
    """Returns an arm's mid key frame in the baseline: where it stands if it ``waits``, else its
    clearance pose X_WC or point p_WC (orientation: the slerp half way from X_a to X_b)."""
    if waits(X_a, X_b):
        clearance = X_a.translation()
    if isinstance(clearance, RigidTransform):
        return clearance
    return RigidTransform(_slerp(X_a, X_b, np.array([0.5]))[0], np.asarray(clearance, dtype=float))


def plan_clearance_point(
    X_start1: RigidTransform, X_start2: RigidTransform, X_end1: RigidTransform, X_end2: RigidTransform,
    clearance1: np.ndarray | RigidTransform, clearance2: np.ndarray | RigidTransform,
    t_start: float, t_end: float,
) -> JointPlan:
    """The paper's baseline: each moving arm passes through a hand-designed clearance point.

    An arm that ``waits`` (start and end at the same position) stays there, as under Algorithm 2:
    sent through its clearance point, it would meet the moving arm on its way.

    Args:
        X_start1, X_start2, X_end1, X_end2: Start and end gripper poses X_WG.
        clearance1, clearance2: Each arm's clearance point p_WC (orientation: the slerp half way)
            or a full pose X_WC; ignored for an arm that waits.
        t_start, t_end: Start and end time (s); both arms reach their clearance point at the
            mid time.

    Returns:
        A 3-key-frame plan: start, clearance point, end.
    """
    _check_times(t_start, t_end)
    times = np.array([t_start, 0.5 * (t_start + t_end), t_end])
    return JointPlan(
        times,
        [X_start1, _mid_pose(clearance1, X_start1, X_end1), X_end1],
        [X_start2, _mid_pose(clearance2, X_start2, X_end2), X_end2],
    )


@dc.dataclass
class Abruptness:
    """Peak acceleration and jerk of each arm's end effector along a plan.

    Attributes:
        acceleration: Peak |d^2p/dt^2| of arm 1, arm 2 (m/s^2) along ``smooth_path``.
        jerk: Peak |d^3p/dt^3| of arm 1, arm 2 (m/s^3) along ``smooth_path``.
        velocity_jump: Largest change of velocity at a key frame of the piecewise-linear path
            (m/s): its acceleration is that jump times a Dirac pulse.
    """

    acceleration: tuple[float, float]
    jerk: tuple[float, float]
    velocity_jump: tuple[float, float]


def smooth_path(times: np.ndarray, p: np.ndarray) -> PiecewisePolynomial:
    """Returns the C2 cubic spline through key-frame positions p (N, 3) at their times.

    "Not-a-knot" ends (no made-up end velocities; three key frames give one parabola); two key
    frames give the straight line.
    """
    if len(times) < 3:
        return PiecewisePolynomial.FirstOrderHold(list(times), np.asarray(p).T)
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(list(times), np.asarray(p).T, False)


def abruptness(plan: JointPlan, samples: int = 400) -> Abruptness:
    """Measures how abrupt a plan is (the paper's "abrupt bumps").

    The piecewise-linear path has infinite acceleration at its kinks, so acceleration and jerk
    are measured on the smooth path through the same key frames at the same times: the C2
    cubic spline of ``smooth_path``, its derivatives evaluated analytically at ``samples``
    uniformly spaced times. The kinks of the linear path are reported as velocity jumps. Both
    reflect the plan's geometry and its timing (uniform key-frame times, uneven segments).

    Args:
        plan: The plan.
        samples: Number of sample times.

    Returns:
        The peaks, per arm.
    """
    t = np.linspace(plan.times[0], plan.times[-1], samples)
    peaks = []
    for p in plan.positions():
        spline = smooth_path(plan.times, p)
        acceleration = np.linalg.norm(spline.derivative(2).vector_values(t), axis=0).max()
        jerk = np.linalg.norm(spline.derivative(3).vector_values(t), axis=0).max()
        v = np.diff(p, axis=0) / np.diff(plan.times)[:, None]
        jump = np.linalg.norm(np.diff(v, axis=0), axis=1).max() if len(v) > 1 else 0.0
        peaks.append((float(acceleration), float(jerk), float(jump)))
    (a1, j1, v1), (a2, j2, v2) = peaks
    return Abruptness((a1, a2), (j1, j2), (v1, v2))


# --- Drawing -------------------------------------------------------------------------------

ARM_COLORS = (Rgba(0.85, 0.3, 0.1, 1.0), Rgba(0.1, 0.45, 0.85, 1.0))  # arm 1, arm 2
WALL_COLOR = Rgba(1.0, 0.4, 0.7, 0.25)  # the paper's pink "invisible wall"


def draw_plan(meshcat: Meshcat, plan: JointPlan, path: str = "/plan", radius: float = 0.012,
              colors: tuple[Rgba, Rgba] = ARM_COLORS) -> None:
    """Draws both arms' key frames (spheres) and their linear paths (lines) in Meshcat.

    Args:
        meshcat: The Meshcat to draw in.
        plan: The plan.
        path: Meshcat path; arm i's objects go under ``{path}/arm{i}``.
        radius: Key-frame sphere radius (m).
        colors: Arm 1's and arm 2's colour.
    """
    meshcat.Delete(path)
    for arm, (p, rgba) in enumerate(zip(plan.positions(), colors), start=1):
        meshcat.SetLine(f"{path}/arm{arm}/path", p.T, 3.0, rgba)
        for k, p_WK in enumerate(p):
            meshcat.SetObject(f"{path}/arm{arm}/key{k:03d}", Sphere(radius), rgba)
            meshcat.SetTransform(f"{path}/arm{arm}/key{k:03d}", RigidTransform(p_WK))


def wall_pose(plane: Plane, p_W_near: np.ndarray) -> RigidTransform:
    """Returns a frame on the plane nearest p_W_near: x along the normal, z as close to up as can be."""
    n = np.asarray(plane.normal, dtype=float) / np.linalg.norm(plane.normal)
    t = np.cross([0.0, 0.0, 1.0], n)
    t = t / np.linalg.norm(t) if np.linalg.norm(t) > 1e-9 else np.array([0.0, 1.0, 0.0])
    p_W_near = np.asarray(p_W_near, dtype=float)
    p_WC = p_W_near - (n @ p_W_near - plane.offset / np.linalg.norm(plane.normal)) * n
    return RigidTransform(RotationMatrix(np.column_stack([n, t, np.cross(n, t)])), p_WC)


def draw_geofence(meshcat: Meshcat, plane: Plane, p_W_near: np.ndarray, width: float = 1.0,
                  height: float = 1.0, path: str = "/geofence", rgba: Rgba = WALL_COLOR) -> None:
    """Draws a geofence as a thin translucent box centred on the plane's point nearest p_W_near."""
    meshcat.SetObject(path, Box(0.004, width, height), rgba)
    meshcat.SetTransform(path, wall_pose(plane, p_W_near))


def plot_top_view(ax, plan: JointPlan, geofence: Plane | None = None, label: str = "", **line_kwargs) -> None:
    """Draws both arms' paths and key frames seen from above (x right, y up) on matplotlib axes.

    Args:
        ax: Matplotlib axes.
        plan: The plan.
        geofence: Drawn as a dashed line if given.
        label: Legend prefix.
        line_kwargs: Passed to ``ax.plot`` (e.g. ``alpha``, ``linestyle``).
    """
    for arm, (p, rgba) in enumerate(zip(plan.positions(), ARM_COLORS), start=1):
        color = (rgba.r(), rgba.g(), rgba.b())
        style = {"linestyle": "-", "marker": "o", "markersize": 3, **line_kwargs}
        ax.plot(p[:, 0], p[:, 1], color=color, label=f"{label}arm {arm}", **style)
    if geofence is not None:
        X_WC = wall_pose(geofence, plan.positions()[0].mean(axis=0))
        ends = X_WC.translation()[:2] + np.outer([-0.5, 0.5], X_WC.rotation().col(1)[:2])
        ax.plot(ends[:, 0], ends[:, 1], "--", color=(1.0, 0.4, 0.7), label="geofence")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")

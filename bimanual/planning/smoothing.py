"""Whole-path smoothing of a joint plan: all key frames of both arms refined in one optimization.

Algorithm 2 (``recursive_planner.plan_recursive``) pushes each key frame apart on its own, so its
paths bend sharply where the distance constraint is active. ``smooth_plan`` resamples a plan at
``SmoothingParams.frames`` equally spaced times over the same time span and moves every frame of
both arms at once to minimise the path's squared jerk and acceleration (finite differences: the
integrals of |p'''|^2 and |p''|^2), subject to

* the end-effector distance along the whole linear path: for each segment [k, k + 1] of the
  relative position r = p1 - p2 one unit normal n_k, with n_k.r_k >= d and n_k.r_(k+1) >= d, so the
  whole segment, a convex combination, stays in that half-space and >= d from the origin;
* the geofence at every frame but the ends, where the plan is fenced (as Algorithm 2's mid-points);
* no segment faster than a speed limit (the caller's, else the input plan's fastest segment),
  so the plan keeps its duration within the limit the input was timed with;
* the start and end frames, and an arm the input keeps still, fixed.

Near a fixed frame closer to the other arm (or to the fence) than required, the bound starts at
that frame's value and grows at ``_RAMP`` times the speed limit: what the arms can reach.

The distance constraint is not convex; each iteration (sequential convex programming) takes n_k
from the current path: the direction of the segment's point nearest the origin. A feasible path
satisfies its own half-spaces (every point r of a segment has n_k.r >= |nearest point|), so once an
iterate is feasible every later one is, and the cost never rises. Each iteration is one convex
program (a QP with second-order cones for the speed limit) solved by Clarabel.

A plan timed by its speed limit whose key frames touch d leaves no room: a path that keeps d
between the key frames too is longer than the limit allows in that time, and ``smooth_plan`` raises
``SmoothingError``. Retiming alone (e.g. Drake's ``Toppra``) cannot help the QCQP's paths: a
piecewise-linear path under acceleration limits stops at every kink, so it gets slower, not smoother;
the path's shape has to change, as here.

Orientations are the input plan's at the new times (for Algorithm 2: the slerp from the start to
the end orientation).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform
from pydrake.solvers import ClarabelSolver, MathematicalProgram

from bimanual.planning.geofence import Plane
from bimanual.planning.recursive_planner import JointPlan, waits

_FEASIBILITY_TOL = 1e-6  # m: the smoothed path keeps the required distance this well
_SLACK = 1e-7  # m: bounds set by a fixed frame are that frame's value less this (strictly feasible)
_RAMP = 0.9  # near a fixed frame closer than required, bounds grow at this fraction of the speed limit


class SmoothingError(RuntimeError):
    """The smoothing program has no solution, or its result misses a constraint."""


@dc.dataclass(frozen=True)
class SmoothingParams:
    """Settings of ``smooth_plan``.

    Attributes:
        frames: Key frames of the smoothed plan (equally spaced in time), >= 4.
        jerk_weight: Weight of the integral of |jerk|^2 (s^2, relative to that of |acceleration|^2).
        iterations: Most convex programs solved (sequential convex programming).
        tolerance: Stop when the cost falls by less than this fraction in one iteration.
    """

    frames: int = 33
    jerk_weight: float = 0.05
    iterations: int = 8
    tolerance: float = 1e-3

    def __post_init__(self) -> None:
        if self.frames < 4 or self.iterations < 1 or self.jerk_weight < 0 or self.tolerance <= 0:
            raise ValueError(f"SmoothingParams: expected frames >= 4, iterations >= 1, jerk_weight >= 0 and "
                             f"tolerance > 0, got {self.frames}, {self.iterations}, {self.jerk_weight}, {self.tolerance}")


@dc.dataclass
class _Problem:
    """What stays the same over the iterations of one smoothing.

    Attributes:
        h: Time between key frames (s).
        fixed: (2, N) whether arm i's frame k is fixed.
        p_fixed: (2, N, 3) the fixed positions (the start positions elsewhere).
        required: (N - 1,) least end-effector distance on each segment (m).
        step: Longest segment of either arm (m): the speed limit times h.
        fence: (unit normal, offset) or None.
        fence_bounds: (2, N) least distance of arm i's frame k on its own side of the fence (m).
        hessian: The cost's Hessian over the stacked positions (2 N 3), scaled to a unit maximum.
    """

    h: float
    fixed: np.ndarray
    p_fixed: np.ndarray
    required: np.ndarray
    step: float
    fence: tuple[np.ndarray, float] | None
    fence_bounds: np.ndarray
    hessian: np.ndarray


def smooth_plan(plan: JointPlan, d: float, geofence: Plane | None = None, max_speed: float | None = None,
                params: SmoothingParams = SmoothingParams()) -> JointPlan:
    """Refines all key frames of a joint plan together, keeping its start, end and duration.

    Args:
        plan: The plan (e.g. Algorithm 2's), timed.
        d: Least end-effector distance along the whole path (m); a segment ending at a fixed frame
            closer than d keeps that frame's distance instead.
        geofence: The plan's fence (a ``Plane`` or a ``qcqp.Geofence`` with its margin), or None.
        max_speed: Speed limit of either end effector (m/s); None: the input's fastest segment's.
        params: The smoothing's settings.

    Returns:
        A plan with ``params.frames`` key frames over the same times: the same start and end
        poses, no segment faster than ``max_speed``, >= the required distance everywhere.

    Raises:
        SmoothingError: a convex program fails, or the result misses the distance constraint.
    """
    times = np.linspace(plan.times[0], plan.times[-1], params.frames)
    traj1, traj2 = plan.trajectories()
    p = np.stack([traj.get_position_trajectory().vector_values(times).T for traj in (traj1, traj2)])
    problem = _problem(plan, p, times, d, geofence, max_speed, params)
    cost = np.inf
    for _ in range(params.iterations):
        p, new_cost = _solve(problem, p)
        if cost - new_cost <= params.tolerance * abs(cost):
            break
        cost = new_cost
    shortfall = _segment_min_distances(p[0] - p[1]) - problem.required
    if shortfall.min() < -_FEASIBILITY_TOL:
        raise SmoothingError(f"smoothing: the path comes {-shortfall.min():.2e} m closer than required")
    poses = [[RigidTransform(traj.GetPose(t).rotation(), p_k) for t, p_k in zip(times, p_i)]
             for traj, p_i in zip((traj1, traj2), p)]
    return JointPlan(times, *poses)


def _problem(plan: JointPlan, p: np.ndarray, times: np.ndarray, d: float, geofence: Plane | None,
             max_speed: float | None, params: SmoothingParams) -> _Problem:
    """Returns the fixed data of a smoothing: fixed frames, required distances, fence, speed cap, cost."""
    n = len(times)
    fixed = np.zeros((2, n), dtype=bool)
    fixed[:, [0, -1]] = True
    for i, poses in enumerate((plan.poses1, plan.poses2)):
        if all(waits(poses[0], X) for X in poses):
            fixed[i] = True  # the input keeps this arm still
    if max_speed is None:
        max_speed = max(float((np.linalg.norm(np.diff(q, axis=0), axis=1) / np.diff(plan.times)).max())
                        for q in plan.positions())
    elif not max_speed > 0:
        raise ValueError(f"smooth_plan: max_speed must be > 0 m/s, got {max_speed}")
    rate = _RAMP * max_speed
    both = fixed.all(axis=0)
    distance = _ramp(np.where(both, np.linalg.norm(p[0] - p[1], axis=1) - _SLACK, np.inf), times, rate, d)
    fence, fence_bounds = None, np.full((2, n), -np.inf)
    if geofence is not None:
        normal = np.asarray(geofence.normal, dtype=float)
        length = np.linalg.norm(normal)
        fence = (normal / length, float(geofence.offset) / length)
        margin = float(getattr(geofence, "margin", 0.0))
        for arm, sign in ((0, 1.0), (1, -1.0)):  # arm 1 on the normal's side
            side = sign * (p[arm] @ fence[0] - fence[1])
            fence_bounds[arm] = _ramp(np.where(fixed[arm], side - _SLACK, np.inf), times, rate, margin)
    h = float(times[1] - times[0])
    return _Problem(h, fixed, np.where(fixed[..., None], p, p[:, :1]), np.minimum(distance[:-1], distance[1:]),
                    max_speed * h, fence, fence_bounds, _hessian(n, h, params.jerk_weight))


def _ramp(anchors: np.ndarray, times: np.ndarray, rate: float, target: float) -> np.ndarray:
    """Returns min(target, min_j anchors_j + rate |t - t_j|) at each time t: a bound that a path
    leaving the frames j (anchors_j inf where a frame is free) at ``rate`` can meet."""
    reach = anchors[None, :] + rate * np.abs(times[:, None] - times[None, :])
    return np.minimum(target, reach.min(axis=1))


def _hessian(n: int, h: float, jerk_weight: float) -> np.ndarray:
    """Returns the Hessian of h sum |D2 p / h^2|^2 + w h sum |D3 p / h^3|^2 over both arms' stacked
    positions (arm, frame, axis), scaled to a unit largest entry."""
    d2 = np.diff(np.eye(n), 2, axis=0) / h**2
    d3 = np.diff(np.eye(n), 3, axis=0) / h**3
    per_axis = h * (d2.T @ d2 + jerk_weight * d3.T @ d3)
    full = np.kron(np.eye(2), np.kron(per_axis, np.eye(3)))
    return full / np.abs(full).max()


def _segment_min_distances(r: np.ndarray) -> np.ndarray:
    """Returns the distance from the origin to each segment [r_k, r_(k+1)] of r (N, 3)."""
    return np.linalg.norm(_nearest_points(r), axis=1)


def _nearest_points(r: np.ndarray) -> np.ndarray:
    """Returns each segment's point nearest the origin, shape (N - 1, 3)."""
    ra, dr = r[:-1], np.diff(r, axis=0)
    length2 = np.einsum("ij,ij->i", dr, dr)
    tau = np.clip(-np.einsum("ij,ij->i", ra, dr) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    return ra + tau[:, None] * dr


def _normals(r: np.ndarray, problem: _Problem) -> np.ndarray:
    """Returns the unit normal of each segment's half-space: toward its point nearest the origin, or,
    where that point is too close and the segment ends at a fixed frame, toward that frame."""
    c = _nearest_points(r)
    close = np.linalg.norm(c, axis=1) < problem.required
    both = problem.fixed.all(axis=0)
    c = np.where((close & both[:-1])[:, None], r[:-1], c)
    c = np.where((close & both[1:] & ~both[:-1])[:, None], r[1:], c)
    mean = 0.5 * (r[:-1] + r[1:])
    c = np.where(np.linalg.norm(c, axis=1, keepdims=True) > 1e-9, c, mean + 1e-9)
    return c / np.linalg.norm(c, axis=1, keepdims=True)


def _solve(problem: _Problem, p: np.ndarray) -> tuple[np.ndarray, float]:
    """Solves one convex program about the path p (2, N, 3); returns the new path and its cost."""
    n = p.shape[1]
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(2 * n * 3, "p")
    index = np.arange(2 * n * 3).reshape(2, n, 3)
    prog.AddQuadraticCost(problem.hessian, np.zeros(len(x)), x, is_convex=True)
    flat_fixed = np.repeat(problem.fixed[..., None], 3, axis=2).ravel()
    prog.AddBoundingBoxConstraint(problem.p_fixed.ravel()[flat_fixed], problem.p_fixed.ravel()[flat_fixed],
                                  x[flat_fixed])
    normals = _normals(p[0] - p[1], problem)
    rows, bounds = [], []
    for k, normal in enumerate(normals):
        for frame in (k, k + 1):  # n_k.(p1 - p2) >= required at both ends of segment k
            row = np.zeros(len(x))
            row[index[0, frame]], row[index[1, frame]] = normal, -normal
            rows.append(row)
            bounds.append(problem.required[k])
    if problem.fence is not None:
        unit, offset = problem.fence
        for arm, sign in ((0, 1.0), (1, -1.0)):  # arm 1 on the normal's side
            for frame in np.flatnonzero(~problem.fixed[arm]):
                row = np.zeros(len(x))
                row[index[arm, frame]] = sign * unit
                rows.append(row)
                bounds.append(sign * offset + problem.fence_bounds[arm, frame])
    prog.AddLinearConstraint(np.array(rows), np.array(bounds), np.full(len(bounds), np.inf), x)
    for arm in range(2):
        for k in range(n - 1):
            if problem.fixed[arm, k] and problem.fixed[arm, k + 1]:
                continue
            a = np.zeros((4, len(x)))
            a[1:, index[arm, k + 1]], a[1:, index[arm, k]] = np.eye(3), -np.eye(3)
            prog.AddLorentzConeConstraint(a, np.array([problem.step, 0.0, 0.0, 0.0]), x)
    prog.SetInitialGuess(x, p.ravel())
    result = ClarabelSolver().Solve(prog)
    if not result.is_success():
        raise SmoothingError(f"smoothing: the convex program failed ({result.get_solution_result()})")
    solution = result.GetSolution(x)
    return solution.reshape(2, n, 3), float(solution @ problem.hessian @ solution)

"""One step of the paper's recursive bimanual planner: the QCQP of Eq. (2), with a geofence.

Given the start and end positions s1, e1 of arm 1's end effector and s2, e2 of arm 2's, find
mid-points p1, p2 that

    minimise   |p1 - s1|^2 + |p1 - e1|^2 + |p2 - s2|^2 + |p2 - e2|^2
    subject to |p1 - s1|^2 = |p1 - e1|^2,   |p2 - s2|^2 = |p2 - e2|^2,   |p1 - p2| >= d,
               n.p1 >= c + margin,   n.p2 <= c - margin          (optional geofence)

Two solvers return the same ``StepResult``:

* ``solve_step_program`` writes the problem as it reads in a Drake ``MathematicalProgram`` and
  hands it to SNOPT (IPOPT when SNOPT is not in the build): a local nonlinear solver.
* ``solve_step_exact`` solves it from its structure. Each equality is the perpendicular
  bisector plane of s_i, e_i (the quadratic terms cancel; Drake's parser notices too and adds
  a ``LinearEqualityConstraint``). In that plane |p - s|^2 + |p - e|^2 = 2|p - m|^2 + |s - e|^2/2
  with m the midpoint, so the unconstrained optimum is the pair of midpoints. The geofence adds
  half-spaces (still convex); only the distance constraint is non-convex. The solver enumerates
  the geofence's active sets; in each, the distance-free optimum is a closed-form projection
  and, where it is too close, every KKT point on the sphere |p1 - p2| = d comes from a 1-D
  "secular" equation (as in the trust-region subproblem) solved by bracketing, including the
  degenerate ("hard") cases where whole circles of points tie. The best feasible candidate is
  the global optimum. Most steps need none of that: when the sphere's own global optimum (one
  root of the secular equation, above its largest pole) keeps both arms off the fence, it is the
  answer, and ``_sphere_optimum`` computes it in closed form (the same points, to rounding); the
  enumeration answers the rest. ``solve_steps_exact`` solves many steps with one d and
  geofence, as Algorithm 2 does at each level: the steps answered by their midpoints together,
  the others each by the same code.

The geofence is any ``bimanual.planning.geofence.Plane`` (e.g. ``geofence_between`` of the two arm
bases, re-exported here) or a ``Geofence``, the same plane with a margin; None means no fence.

Notation: p_W... positions in world; a geofence's normal points to arm 1's side.
"""

from __future__ import annotations

import dataclasses as dc
import functools
import math
from collections.abc import Callable, Iterator

import numpy as np
from pydrake.solvers import (
    IpoptSolver,
    MathematicalProgram,
    NloptSolver,
    SnoptSolver,
    SolverInterface,
    SolverOptions,
)

from bimanual.planning.geofence import Plane, geofence_between

__all__ = [
    "Geofence", "Plane", "StepResult", "geofence_between", "solve_step_exact", "solve_step_program",
    "build_step_program", "constraint_violations", "step_cost", "default_solver", "initial_guess",
    "random_step", "compare_solvers", "Agreement", "StepBatch", "solve_steps_exact",
]

EXACT = "exact"
FEASIBILITY_TOL = 1e-8  # every feasible exact result satisfies all constraints this well
_ACCEPT_TOL = 1e-10  # candidate acceptance inside the exact solver
_DEGENERATE = 1e-12  # |e - s| below this: the equality constraint is vacuous
_HARD_TOL = 1e-9  # |component of the midpoint gap| below this: treated as the hard case


@dc.dataclass(frozen=True)
class Geofence(Plane):
    """A geofence plane n.p = offset (``bimanual.planning.geofence.Plane``) with a margin.

    Arm 1 keeps n.p1 >= offset + margin, arm 2 keeps n.p2 <= offset - margin. The normal is
    normalised on construction (any ``Plane`` works as a geofence too, with margin 0).

    Attributes:
        normal: Unit normal n, pointing to arm 1's side.
        offset: c in n.p = c (m).
        margin: Each end effector keeps at least this distance from the plane (m, >= 0).
    """

    margin: float = 0.0

    def __post_init__(self) -> None:
        n, c, margin = _fence_terms(self)
        object.__setattr__(self, "normal", n)
        object.__setattr__(self, "offset", c)
        object.__setattr__(self, "margin", margin)

    @classmethod
    def of(cls, plane: Plane, margin: float = 0.0) -> Geofence:
        """Returns the plane (e.g. from ``geofence_between``) with a margin."""
        return cls(plane.normal, plane.offset, margin)

    @classmethod
    def through(cls, p_WP: np.ndarray, n_W: np.ndarray, margin: float = 0.0) -> Geofence:
        """Returns the plane through p_WP with normal n_W (towards arm 1's side)."""
        n_W = np.asarray(n_W, dtype=float)
        return cls(n_W, float(n_W @ np.asarray(p_WP, dtype=float)), margin)


def _norm(v: np.ndarray) -> float:
    """Returns |v| of a 1-D float array: sqrt(v.v), as ``np.linalg.norm`` computes it, without its overhead."""
    return math.sqrt(v.dot(v))


def _fence_terms(geofence: Plane) -> tuple[np.ndarray, float, float]:
    """Returns (n, c, margin) of a geofence, n a unit vector (margin 0 for a plain Plane)."""
    normal = np.asarray(geofence.normal, dtype=float).reshape(3)
    length = _norm(normal)
    margin = float(getattr(geofence, "margin", 0.0))
    if not math.isfinite(length) or length < 1e-12:
        raise ValueError(f"geofence: normal {geofence.normal} is not a finite non-zero vector")
    if not (math.isfinite(geofence.offset) and math.isfinite(margin)) or margin < 0:
        raise ValueError(f"geofence: offset {geofence.offset} and margin {margin} must be finite, margin >= 0")
    return normal / length, float(geofence.offset) / length, margin


@dc.dataclass
class StepResult:
    """The mid-points of one step, or why there are none.

    Attributes:
        p1, p2: Mid-points of arm 1 and arm 2 (NaN when infeasible).
        cost: The objective of Eq. (2) at (p1, p2) (inf when infeasible).
        feasible: Whether (p1, p2) satisfies every constraint.
        reason: Why not, when ``feasible`` is False.
        solver: ``"exact"`` or the MathematicalProgram solver's name (e.g. ``"SNOPT"``).
    """

    p1: np.ndarray
    p2: np.ndarray
    cost: float
    feasible: bool
    reason: str | None
    solver: str


def _infeasible(reason: str, solver: str) -> StepResult:
    nan = np.full(3, np.nan)
    return StepResult(nan, nan.copy(), math.inf, False, reason, solver)


def step_cost(p1: np.ndarray, p2: np.ndarray, s1: np.ndarray, e1: np.ndarray, s2: np.ndarray, e2: np.ndarray) -> float:
    """Returns the objective of Eq. (2) at (p1, p2)."""
    terms = np.array([p1 - s1, p1 - e1, p2 - s2, p2 - e2])
    return float(np.sum(terms * terms))


def constraint_violations(
    p1: np.ndarray, p2: np.ndarray, s1: np.ndarray, e1: np.ndarray, s2: np.ndarray, e2: np.ndarray,
    d: float, geofence: Plane | None = None,
) -> dict[str, float]:
    """Returns how much (p1, p2) violates each constraint, in the form Eq. (2) writes it.

    Returns:
        {"equal1", "equal2": | |p-s|^2 - |p-e|^2 | (m^2), "distance": max(0, d^2 - |p1-p2|^2)
        (m^2), "fence1", "fence2": how far past its margin each arm is (m, 0 without a fence)}.
    """
    p1, p2 = np.asarray(p1, dtype=float), np.asarray(p2, dtype=float)
    return _violations(p1, p2, s1, e1, s2, e2, d, None if geofence is None else _fence_terms(geofence))


def _violations(p1, p2, s1, e1, s2, e2, d, fence: tuple[np.ndarray, float, float] | None) -> dict[str, float]:
    """``constraint_violations`` with the geofence as its ``_fence_terms`` (None: no fence)."""
    sq = lambda v: float(v @ v)  # noqa: E731
    out = {
        "equal1": abs(sq(p1 - s1) - sq(p1 - e1)),
        "equal2": abs(sq(p2 - s2) - sq(p2 - e2)),
        "distance": max(0.0, d * d - sq(p1 - p2)),
        "fence1": 0.0,
        "fence2": 0.0,
    }
    if fence is not None:
        n, c, margin = fence
        out["fence1"] = max(0.0, c + margin - float(n @ p1))
        out["fence2"] = max(0.0, float(n @ p2) - c + margin)
    return out


def _check_inputs(s1, e1, s2, e2, d) -> tuple[np.ndarray, ...]:
    points = tuple(np.asarray(p, dtype=float).reshape(3) for p in (s1, e1, s2, e2))
    if not np.isfinite(points).all():
        raise ValueError(f"step: start and end points must be finite, got {points}")
    if not (math.isfinite(d) and d >= 0):
        raise ValueError(f"step: the minimum distance d must be finite and >= 0, got {d}")
    return points


# --- The MathematicalProgram version -------------------------------------------------------


def default_solver() -> SolverInterface:
    """Returns SNOPT if this Drake build has it, else IPOPT, else NLopt.

    Eq. (2) is a small smooth non-convex NLP: it needs a nonlinear (SQP or interior-point)
    solver. SNOPT's active-set SQP lands exactly on the active constraints and is fast on
    tiny dense problems; IPOPT is the open-source fallback. (The convex solvers in the build,
    e.g. Clarabel or OSQP, refuse the non-convex ``|p1 - p2|^2 >= d^2``.)
    """
    for solver in (SnoptSolver(), IpoptSolver(), NloptSolver()):
        if solver.available() and solver.enabled():
            return solver
    raise RuntimeError("no nonlinear solver (SNOPT, IPOPT, NLopt) is available in this Drake build")


def _tight_options(solver: SolverInterface) -> SolverOptions:
    options = SolverOptions()
    if solver.solver_id() == SnoptSolver.id():
        options.SetOption(SnoptSolver.id(), "Major optimality tolerance", 1e-7)
        options.SetOption(SnoptSolver.id(), "Major feasibility tolerance", 1e-11)
    elif solver.solver_id() == IpoptSolver.id():
        options.SetOption(IpoptSolver.id(), "tol", 1e-9)
        options.SetOption(IpoptSolver.id(), "bound_relax_factor", 0.0)  # no relaxed constraints
    return options


def initial_guess(
    s1: np.ndarray, e1: np.ndarray, s2: np.ndarray, e2: np.ndarray, d: float, geofence: Plane | None = None
) -> np.ndarray:
    """Returns [p1; p2]: the midpoints, nudged apart within their planes when closer than d.

    The push is along the midpoints' difference projected on each arm's plane; when that
    vanishes (e.g. the arms swap places: equal midpoints), along the geofence normal (arm 1 to
    its side), else along any in-plane direction.
    """
    arm1, arm2 = _Arm.of(s1, e1), _Arm.of(s2, e2)
    gap = arm1.m - arm2.m
    if np.linalg.norm(gap) >= d:
        return np.concatenate([arm1.m, arm2.m])
    directions = [gap] + ([_fence_terms(geofence)[0]] if geofence is not None else []) + [arm1.B[:, 0], arm2.B[:, 0]]
    for u in directions:
        u1, u2 = arm1.B @ (arm1.B.T @ u), arm2.B @ (arm2.B.T @ u)  # u projected on each plane
        if np.linalg.norm(u1 + u2) > 1e-9 * max(np.linalg.norm(u), 1e-300):
            break
    alpha = (d - np.linalg.norm(gap)) / np.linalg.norm(u1 + u2)  # the gap grows by about d - |gap|
    return np.concatenate([arm1.m + alpha * u1, arm2.m - alpha * u2])


def build_step_program(
    s1: np.ndarray, e1: np.ndarray, s2: np.ndarray, e2: np.ndarray, d: float, geofence: Plane | None = None
) -> tuple[MathematicalProgram, np.ndarray, np.ndarray]:
    """Writes Eq. (2) (and the geofence) in a MathematicalProgram, term by term.

    Returns:
        (prog, p1, p2): the program and its two 3-vectors of decision variables.
    """
    prog = MathematicalProgram()
    p1 = prog.NewContinuousVariables(3, "p1")
    p2 = prog.NewContinuousVariables(3, "p2")
    sq = lambda v: v.dot(v)  # noqa: E731
    # numpy's object loops report stale floating-point flags as "invalid value": not ours.
    with np.errstate(invalid="ignore"):
        prog.AddQuadraticCost(sq(p1 - s1) + sq(p1 - e1) + sq(p2 - s2) + sq(p2 - e2), is_convex=True)
        prog.AddConstraint(sq(p1 - s1) == sq(p1 - e1))  # Drake parses these into linear equalities
        prog.AddConstraint(sq(p2 - s2) == sq(p2 - e2))
        prog.AddConstraint(sq(p1 - p2) >= d**2)  # a non-convex QuadraticConstraint
        if geofence is not None:
            n, c, margin = _fence_terms(geofence)
            prog.AddLinearConstraint(n.dot(p1) >= c + margin)
            prog.AddLinearConstraint(n.dot(p2) <= c - margin)
    return prog, p1, p2


def solve_step_program(
    s1: np.ndarray, e1: np.ndarray, s2: np.ndarray, e2: np.ndarray, d: float,
    geofence: Plane | None = None, solver: SolverInterface | None = None,
) -> StepResult:
    """Solves one step with a nonlinear solver on Drake's MathematicalProgram.

    Args:
        s1, e1, s2, e2: Start and end positions of arm 1's and arm 2's end effector (m).
        d: Minimum distance between the end effectors (m).
        geofence: Optional plane arm 1 stays on the positive side of, arm 2 on the other.
        solver: A Drake solver (default: ``default_solver()``, SNOPT in this build).

    Returns:
        The solver's point if it reports success and satisfies every constraint within 1e-6;
        otherwise ``feasible=False`` with the solver's result code or the violation.
    """
    s1, e1, s2, e2 = _check_inputs(s1, e1, s2, e2, d)
    solver = solver or default_solver()
    name = solver.solver_id().name()
    prog, p1, p2 = build_step_program(s1, e1, s2, e2, d, geofence)
    result = solver.Solve(prog, initial_guess(s1, e1, s2, e2, d, geofence), _tight_options(solver))
    if not result.is_success():
        return _infeasible(f"{name}: {result.get_solution_result().name}", name)
    q1, q2 = result.GetSolution(p1), result.GetSolution(p2)
    violation = max(constraint_violations(q1, q2, s1, e1, s2, e2, d, geofence).values())
    if violation > 1e-6:
        return _infeasible(f"{name} reported success but violates a constraint by {violation:.2e}", name)
    return StepResult(q1, q2, step_cost(q1, q2, s1, e1, s2, e2), True, None, name)


# --- The exact solver ----------------------------------------------------------------------


def _plane_basis(u: np.ndarray) -> np.ndarray:
    """Returns a 3x2 orthonormal basis of the plane normal to the unit vector u."""
    x, y, z = u.tolist()
    a = np.array([0.0, z, -y]) if abs(x) < 0.9 else np.array([-z, 0.0, x])  # u x e_x or u x e_y
    a /= math.sqrt(a @ a)
    a0, a1, a2 = a.tolist()  # the columns a and u x a, from Python floats (no numpy scalars)
    return np.array([[a0, y * a2 - z * a1], [a1, z * a0 - x * a2], [a2, x * a1 - y * a0]])


def _complement(q: np.ndarray) -> np.ndarray:
    """Returns a k x (k-1) orthonormal basis of the vectors normal to q (Householder)."""
    k = q.size
    v = q / _norm(q)
    v[0] += 1.0 if v[0] >= 0 else -1.0
    H = np.eye(k) - 2.0 * np.outer(v, v) / (v @ v)  # H e_0 = -+q/|q|, so H's other columns are normal to q
    return H[:, 1:]


@dc.dataclass
class _Arm:
    """One arm's equal-distance set {p : |p - s| = |p - e|} = {m + B x}."""

    m: np.ndarray  # midpoint
    B: np.ndarray  # 3x2 basis of the bisector plane, or I (3x3) when s == e

    @classmethod
    def of(cls, s: np.ndarray, e: np.ndarray) -> _Arm:
        u = np.asarray(e, dtype=float) - s
        length = _norm(u)
        B = np.eye(3) if length <= _DEGENERATE else _plane_basis(u / length)
        return cls(0.5 * (np.asarray(s, dtype=float) + e), B)


@dc.dataclass
class _Row:
    """One arm's geofence row q.x >= b in the reduced coordinates (q is zero off its block)."""

    q: np.ndarray  # full length k
    b: float
    block: slice  # the arm's coordinates in x
    x0: np.ndarray  # the point of q.x = b nearest the origin, b q / |q|^2

    @functools.cached_property
    def C(self) -> np.ndarray:
        """Orthonormal basis of the block's directions along the row's plane."""
        return _complement(self.q[self.block])


@dc.dataclass
class _Reduced:
    """The step in coordinates x = [x1; x2] (p_i = m_i + B_i x_i): min |x|^2 subject to the
    geofence rows and |D + M x| >= d, where D = m1 - m2 and M = [B1, -B2]."""

    arm1: _Arm
    arm2: _Arm
    D: np.ndarray
    M: np.ndarray
    rows: list[_Row]  # one per arm whose geofence row is not constant
    d: float

    def points(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k1 = self.arm1.B.shape[1]
        return self.arm1.m + self.arm1.B @ x[:k1], self.arm2.m + self.arm2.B @ x[k1:]

    def feasible(self, x: np.ndarray, skip: tuple[int, ...] = ()) -> bool:
        r = self.D + self.M @ x
        if r @ r < self.d * self.d - _ACCEPT_TOL:
            return False
        return all(row.q @ x >= row.b - _ACCEPT_TOL for j, row in enumerate(self.rows) if j not in skip)


def _reduce(s1, e1, s2, e2, d, fence: tuple[np.ndarray, float, float] | None) -> _Reduced | str:
    """Returns the step in reduced coordinates, or why the geofence (its ``_fence_terms``) is infeasible."""
    arm1, arm2 = _Arm.of(s1, e1), _Arm.of(s2, e2)
    k1, k2 = arm1.B.shape[1], arm2.B.shape[1]
    M = np.empty((3, k1 + k2))  # [B1, -B2]
    M[:, :k1], M[:, k1:] = arm1.B, -arm2.B
    reduced = _Reduced(arm1, arm2, arm1.m - arm2.m, M, [], d)
    if fence is None:
        return reduced
    n, c, margin = fence
    blocks = [  # arm 1: n.p1 >= c + margin; arm 2: -n.p2 >= -c + margin
        (slice(0, k1), arm1.B.T @ n, c + margin - n @ arm1.m),
        (slice(k1, k1 + k2), -(arm2.B.T @ n), margin - c + n @ arm2.m),
    ]
    for arm, (block, q_block, b) in enumerate(blocks, start=1):
        if q_block @ q_block > _DEGENERATE**2:
            q = np.zeros(k1 + k2)
            q[block] = q_block
            reduced.rows.append(_Row(q, float(b), block, b * q / (q @ q)))
        elif b > _ACCEPT_TOL:  # the arm's plane is parallel to the fence, on the wrong side
            return (
                f"arm {arm}'s equal-distance plane is parallel to the geofence and lies "
                f"{b:.4g} m on the wrong side of its margin"
            )
    return reduced


def _active_subspace(red: _Reduced, active: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Returns (x0, N): {x : q_j.x = b_j, j in active} = {x0 + N z}, x0 normal to range(N)."""
    k = red.M.shape[1]
    if not active:
        return np.zeros(k), np.eye(k)
    x0 = sum(red.rows[j].x0 for j in active)  # rows on different blocks: orthogonal
    N = np.zeros((k, k - len(active)))
    row, col = 0, 0
    for j, r in enumerate(red.rows):
        start = r.block.start
        if start > row:  # a block without an active row (arm 1 when only arm 2's row exists)
            N[row:start, col:col + start - row] = np.eye(start - row)
            col += start - row
        if j in active:
            N[r.block, col:col + r.C.shape[1]] = r.C
            col += r.C.shape[1]
        else:
            width = r.block.stop - r.block.start
            N[r.block, col:col + width] = np.eye(width)
            col += width
        row = r.block.stop
    if row < k:
        N[row:, col:] = np.eye(k - row)
    return x0, N


def _face_bound(red: _Reduced, active: tuple[int, ...]) -> float:
    """Returns |x0|^2 of a face: no point of that face costs less."""
    return sum(red.rows[j].b ** 2 / (red.rows[j].q @ red.rows[j].q) for j in active)


def _find_root(
    f: Callable[[float], float], df: Callable[[float], float], lo: float, hi: float, f_lo_negative: bool
) -> float:
    """Returns the root of f in (lo, hi), where f changes sign once: Newton kept in a bracket."""
    x = 0.5 * (lo + hi)
    for _ in range(200):
        fx = f(x)
        if fx == 0.0:
            return x
        if (fx < 0) == f_lo_negative:
            lo = x
        else:
            hi = x
        slope = df(x)
        step = fx / slope if slope != 0.0 else math.inf
        if abs(step) <= 1e-15 * abs(x):  # converged (checked before the bracket test)
            return x
        x_new = x - step
        if not lo < x_new < hi:  # Newton left the bracket: bisect
            x_new = 0.5 * (lo + hi)
            if not lo < x_new < hi:
                return x
        x = x_new
    return x


def _secular_roots(c0: float, s: list[float], A: list[float], d2: float) -> list[float]:
    """Returns every mu > 0 with c0 + sum_g A_g mu^2 / (mu - s_g)^2 = d2 (s sorted descending).

    The left side is convex between consecutive poles s_g, decreasing above the largest and
    increasing below the smallest, so each interval holds at most two roots.
    """
    terms = list(zip(A, s))
    phi = lambda mu: c0 + sum(a * (mu / (mu - sg)) ** 2 for a, sg in terms) - d2  # noqa: E731
    dphi = lambda mu: -2.0 * sum(a * sg * mu / (mu - sg) ** 3 for a, sg in terms)  # noqa: E731
    ddphi = lambda mu: 2.0 * sum(a * sg * (2 * mu + sg) / (mu - sg) ** 4 for a, sg in terms)  # noqa: E731
    roots = []
    if not terms:
        return roots
    if c0 + sum(A) < d2:  # above the largest pole, in lam = 1/mu in (0, 1/s_0): increasing
        g = lambda lam: c0 + sum(a / (1 - lam * sg) ** 2 for a, sg in terms) - d2  # noqa: E731
        dg = lambda lam: 2.0 * sum(a * sg / (1 - lam * sg) ** 3 for a, sg in terms)  # noqa: E731
        roots.append(1.0 / _find_root(g, dg, 0.0, 1.0 / s[0], True))
    for hi, lo in zip(s[:-1], s[1:]):  # between two poles: convex, +inf at both ends
        mu_min = _find_root(dphi, ddphi, lo, hi, True)
        if phi(mu_min) < 0:
            roots.append(_find_root(phi, dphi, lo, mu_min, False))
            roots.append(_find_root(phi, dphi, mu_min, hi, True))
    if c0 < d2:  # below the smallest pole: increasing from c0 - d2
        roots.append(_find_root(phi, dphi, 0.0, s[-1], True))
    return roots


def _sphere_candidates(Dp: np.ndarray, Mp: np.ndarray, d: float, directions: list[np.ndarray]) -> Iterator[np.ndarray]:
    """Yields KKT points z of min |z|^2 s.t. |Dp + Mp z| = d (multiplier > 0).

    Stationarity z = lam Mp^T r gives, along Mp's singular directions, r_j = a_j mu/(mu - s_j)
    with mu = 1/lam, a_j = u_j.Dp, s_j = sigma_j^2. A singular value whose a_j vanish (the hard
    case) allows mu = s_j with a free component t along its right singular vectors, |t| fixed:
    for those we yield the points of that sphere that best satisfy each of ``directions`` (the
    inactive geofence rows in z), plus one arbitrary point.
    """
    U, sigma, Vt = np.linalg.svd(Mp, full_matrices=False)
    keep = sigma > 1e-9
    U, sigma, V = U[:, keep], sigma[keep], Vt[keep].T
    a = U.T @ Dp
    perp = Dp - U @ a
    c0 = float(perp @ perp)
    sigma2, a2 = [v**2 for v in sigma.tolist()], (a**2).tolist()  # pow (as of numpy scalars), and numpy's square
    groups: list[list[int]] = []  # indices of (numerically) equal singular values
    for j, s2 in enumerate(sigma2):
        if groups and abs(sigma2[groups[-1][0]] - s2) < 1e-9:
            groups[-1].append(j)
        else:
            groups.append([j])
    s_g = [sigma2[g[0]] for g in groups]
    A_g = [sum(a2[j] for j in g) if len(g) <= 2 else float(np.sum(a[g] ** 2)) for g in groups]  # numpy's order of 3+
    regular = [i for i, A in enumerate(A_g) if A > _HARD_TOL**2]
    if regular:
        reg_idx = [j for i in regular for j in groups[i]]
        a_reg, sig_reg, V_reg, U_reg = a[reg_idx], sigma[reg_idx], V[:, reg_idx], U[:, reg_idx]
        for mu in _secular_roots(c0, [s_g[i] for i in regular], [A_g[i] for i in regular], d * d):
            yield V_reg @ (sig_reg * a_reg / (mu - sig_reg**2))
    for i, group in enumerate(groups):
        if i in regular:
            continue
        mu = s_g[i]
        if regular:
            z_p = V_reg @ (sig_reg * a_reg / (mu - sig_reg**2))
            r_p = perp + U_reg @ (a_reg * mu / (mu - sig_reg**2))
        else:  # no regular term: the sums above are empty, the point is the sphere's centre
            z_p, r_p = np.zeros(V.shape[0]), perp
        rho2 = d * d - float(r_p @ r_p)
        if rho2 < 0:
            continue
        V_g = V[:, group]
        t_norm = math.sqrt(rho2 / mu)
        first = np.zeros(len(group))
        first[0] = 1.0
        for w in [V_g.T @ q for q in directions] + [first]:
            w_norm = _norm(w)
            if w_norm > 1e-12:
                t = V_g @ (t_norm * w / w_norm)
                yield z_p + t
                if len(group) == 1 or not directions:
                    yield z_p - t


def _onto_sphere(Dp: np.ndarray, Mp: np.ndarray, z: np.ndarray, d: float) -> np.ndarray:
    """Rescales z so that |Dp + Mp z| = d exactly (removes root-finding round-off)."""
    w = Mp @ z
    aa, bb, cc = w @ w, Dp @ w, Dp @ Dp - d * d
    disc = bb * bb - aa * cc
    if aa < 1e-300 or disc < 0:
        return z
    alphas = ((-bb + math.sqrt(disc)) / aa, (-bb - math.sqrt(disc)) / aa)
    return min(alphas, key=lambda alpha: abs(alpha - 1.0)) * z


def _face(red: _Reduced, active: tuple[int, ...]) -> tuple[list[np.ndarray], float]:
    """Solves the step on one face (the rows in ``active`` held with equality).

    Returns:
        (candidates, bound): the feasible candidate points x of this face, and the optimal
        cost on it with the other rows dropped: a lower bound for this face and for every face
        that holds more rows with equality (those are subsets of it).
    """
    x0, N = _active_subspace(red, active)
    Dp, Mp = red.D + red.M @ x0, red.M @ N
    bound = float(x0 @ x0) if Dp @ Dp >= red.d * red.d else math.inf
    if bound < math.inf and red.feasible(x0):
        return [x0], bound  # the distance-free optimum of this face, and feasible
    inactive = [j for j in range(len(red.rows)) if j not in active]
    candidates = []
    for z in _sphere_candidates(Dp, Mp, red.d, [N.T @ red.rows[j].q for j in inactive]):
        x = x0 + N @ _onto_sphere(Dp, Mp, z, red.d)
        bound = min(bound, float(x @ x))
        if red.feasible(x, skip=active):
            candidates.append(x)
    return candidates, bound


def _midpoints_feasible(m1: np.ndarray, m2: np.ndarray, d: float, fence: tuple[np.ndarray, float, float] | None) -> bool:
    gap = m1 - m2
    if gap @ gap < d * d:
        return False
    if fence is None:
        return True
    n, c, margin = fence
    return n @ m1 >= c + margin and n @ m2 <= c - margin


def solve_step_exact(
    s1: np.ndarray, e1: np.ndarray, s2: np.ndarray, e2: np.ndarray, d: float, geofence: Plane | None = None
) -> StepResult:
    """Solves one step exactly (global optimum) from the problem's structure.

    Args:
        s1, e1, s2, e2: Start and end positions of arm 1's and arm 2's end effector (m).
        d: Minimum distance between the end effectors (m).
        geofence: Optional plane arm 1 stays on the positive side of, arm 2 on the other.

    Returns:
        The globally optimal pair (one of them when several tie, e.g. arms swapping places),
        satisfying every constraint within 1e-8; or ``feasible=False`` with the reason (an
        arm's equal-distance plane parallel to the geofence on the wrong side). When s_i == e_i
        arm i's equality is vacuous and p_i stays at s_i unless pushed.
    """
    s1, e1, s2, e2 = _check_inputs(s1, e1, s2, e2, d)
    found = _exact_points(s1, e1, s2, e2, d, None if geofence is None else _fence_terms(geofence))
    if isinstance(found, str):
        return _infeasible(found, EXACT)
    p1, p2 = found
    return StepResult(p1, p2, step_cost(p1, p2, s1, e1, s2, e2), True, None, EXACT)


def _exact_points(
    s1: np.ndarray, e1: np.ndarray, s2: np.ndarray, e2: np.ndarray, d: float, fence: tuple[np.ndarray, float, float] | None,
    m1: np.ndarray | None = None, m2: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray] | str:
    """Returns ``solve_step_exact``'s (p1, p2) of checked inputs (``_check_inputs``), or why there are none.

    Args:
        s1, e1, s2, e2: Start and end positions, float arrays of shape (3,).
        d: Minimum distance.
        fence: The geofence's ``_fence_terms``, or None.
        m1, m2: The midpoints 0.5 (s + e) when the caller has them (None: computed here).
    """
    if m1 is None or m2 is None:
        m1, m2 = 0.5 * (s1 + e1), 0.5 * (s2 + e2)
    if _midpoints_feasible(m1, m2, d, fence):  # the relaxation's optimum: nothing beats it
        return m1, m2
    return _sphere_optimum(s1, e1, s2, e2, d, fence) or _enumerated_points(s1, e1, s2, e2, d, fence)


def _enumerated_points(
    s1: np.ndarray, e1: np.ndarray, s2: np.ndarray, e2: np.ndarray, d: float, fence: tuple[np.ndarray, float, float] | None
) -> tuple[np.ndarray, np.ndarray] | str:
    """Returns ``_exact_points``' answer of a step whose midpoints are not feasible, from every
    face's KKT points (``_face``): the general solver, for every case."""
    red = _reduce(s1, e1, s2, e2, d, fence)
    if isinstance(red, str):
        return red
    best, best_cost = None, math.inf
    faces = [()] + [(j,) for j in range(len(red.rows))] + ([(0, 1)] if len(red.rows) == 2 else [])
    face_bounds = {face: _face_bound(red, face) for face in faces}
    bounds: dict[tuple[int, ...], float] = {}  # sorted so: a face comes after those it lies in
    for active in sorted(faces, key=face_bounds.__getitem__):
        bound = max([face_bounds[active]] + [b for face, b in bounds.items() if set(face) <= set(active)])
        if bound >= best_cost - 1e-14:  # no point of this face can do better
            continue
        candidates, bounds[active] = _face(red, active)
        for x in candidates:
            if x @ x < best_cost:
                best, best_cost = x, float(x @ x)
    if best is None:
        return "no candidate point satisfied the constraints (numerical trouble)"
    p1, p2 = red.points(best)
    violation = max(_violations(p1, p2, s1, e1, s2, e2, d, fence).values())
    if violation > FEASIBILITY_TOL:
        return f"the best candidate violates a constraint by {violation:.2e}"
    return p1, p2


# --- The distance sphere's global optimum in closed form -----------------------------------

_PARALLEL = 1e-24  # 1 - |n1.n2| at most this: the arms' planes are parallel (sigma_min <= 1e-12)
_SPLIT = 1e-7  # eigenvalue gaps above this: never merged by ``_sphere_candidates`` (below 1e-9)
_REGULAR = 1e-14  # a group's A above this: a regular term of the secular equation (hard: <= 1e-18)
_NEGLIGIBLE = 1e-22  # a group's A below this: a hard term, left out as ``_sphere_candidates`` does
_TOP = 1e-8  # A of the largest eigenvalue above this: the root keeps clear of its pole
_INSIDE = 1e-9  # |D|^2 below d^2 - this (m^2): the midpoints are too close, by more than rounding
_FENCE_CLEAR = 1e-9  # the optimum keeps this much more than its margin from the fence (m)


def _dot(u: tuple[float, ...], v: tuple[float, ...]) -> float:
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _cross(u: tuple[float, ...], v: tuple[float, ...]) -> tuple[float, float, float]:
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def _unit(u: tuple[float, ...]) -> tuple[float, float, float]:
    length = math.sqrt(_dot(u, u))
    return (u[0] / length, u[1] / length, u[2] / length)


def _eigenpairs(n1: tuple[float, ...], n2: tuple[float, ...]) -> tuple[list[float], list[tuple], bool] | None:
    """Returns the eigenpairs of S = P1 + P2 = 2I - n1 n1^T - n2 n2^T, in closed form.

    S = M M^T for ``_Reduced``'s M = [B1, -B2]: its eigenvalues are M's squared singular
    values. With c = n1.n2 and g = sign(c): 2 along n1 x n2 (the planes' common line),
    1 + |c| along n1 - g n2, and 1 - |c| = |n1 - g n2|^2 / 2 along n1 + g n2. Parallel planes
    have 2 twice (any basis of the common plane) and 0.

    Args:
        n1, n2: Both arms' unit directions e - s.

    Returns:
        (values, vectors, parallel): eigenvalues, descending, and unit eigenvectors; or None
        where two eigenvalues are close to ``_sphere_candidates``' merging threshold.
    """
    c = _dot(n1, n2)
    g = 1.0 if c >= 0.0 else -1.0
    v_minus = (n1[0] - g * n2[0], n1[1] - g * n2[1], n1[2] - g * n2[2])
    u_small = _unit((n1[0] + g * n2[0], n1[1] + g * n2[1], n1[2] + g * n2[2]))
    small = 0.5 * _dot(v_minus, v_minus)
    if small <= _PARALLEL:
        top = _unit(_cross(u_small, (1.0, 0.0, 0.0) if abs(u_small[0]) < 0.9 else (0.0, 1.0, 0.0)))
        return [2.0, 2.0, small], [top, _cross(u_small, top), u_small], True
    if small <= _SPLIT or 2.0 * abs(c) <= _SPLIT:
        return None
    return [2.0, 2.0 - small, small], [_unit(_cross(n1, n2)), _unit(v_minus), u_small], False


def _largest_root(const: float, A: list[float], s: list[float], d2: float) -> float:
    """Returns lam in (0, 1/2) with g(lam) = const + sum_j A_j / (1 - lam s_j)^2 - d^2 = 0 (s_0 = 2).

    g increases from const + sum(A) - d^2 < 0 to +inf there, convexly: its root is
    ``_secular_roots``' root above the largest pole (mu = 1/lam). Newton starts where the terms
    of that pole alone reach d^2 - const - (the other A_j), at or right of the root (the other
    terms are at least their A_j), and from there descends to it without overshooting: it stops
    where g is no longer positive or the step is below rounding.
    """
    top = sum(a for a, sj in zip(A, s) if sj == s[0])
    lam = 0.5 * (1.0 - math.sqrt(top / (d2 - const - (sum(A) - top))))
    for _ in range(100):
        f, slope = const - d2, 0.0
        for a, sj in zip(A, s):
            inv = 1.0 / (1.0 - lam * sj)
            term = a * inv * inv
            f += term
            slope += 2.0 * term * sj * inv
        if f <= 0.0:
            return lam
        step = f / slope
        lam -= step
        if step <= 4e-16 * lam:
            break
    return lam


def _sphere_optimum(
    s1: np.ndarray, e1: np.ndarray, s2: np.ndarray, e2: np.ndarray, d: float,
    fence: tuple[np.ndarray, float, float] | None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Returns ``_enumerated_points``' answer where it is the distance sphere's global optimum.

    In world coordinates, with n_i arm i's unit direction, P_i = I - n_i n_i^T the projector on
    its bisector plane, S = P1 + P2 and D = m1 - m2, the KKT points of min |y1|^2 + |y2|^2 on
    |D + y1 - y2| = d (y_i in plane i: ``_sphere_candidates`` with no fence row active) are

        y1 = P1 w,  y2 = -P2 w,  w = sum_j u_j a_j / (mu - s_j),  a_j = u_j.D,

    over S's eigenpairs (s_j, u_j) (``_eigenpairs``), mu a root of the secular equation
    |mu w|^2 = d^2. The root above S's largest eigenvalue is the global minimum (its multiplier
    keeps the Lagrangian convex: the S-lemma). Where that point keeps both arms off the fence's
    margin, no face holding a fence row does better: it is the step's answer, rescaled onto the
    sphere as ``_onto_sphere`` does.

    Returns:
        (p1, p2), or None for a step near a case the enumeration treats apart (an arm at rest,
        midpoints d apart, a hard or nearly hard term, eigenvalues near its merging threshold,
        a point on the fence's margin): ``_enumerated_points`` answers those.
    """
    s1, e1, s2, e2 = s1.tolist(), e1.tolist(), s2.tolist(), e2.tolist()
    m1 = [0.5 * (s + e) for s, e in zip(s1, e1)]
    m2 = [0.5 * (s + e) for s, e in zip(s2, e2)]
    D = [a - b for a, b in zip(m1, m2)]
    u1, u2 = [e - s for s, e in zip(s1, e1)], [e - s for s, e in zip(s2, e2)]
    gap2 = _dot(D, D)  # at least the largest eigenvalue's term a_0^2
    if not _TOP < gap2 < d * d - _INSIDE or min(_dot(u1, u1), _dot(u2, u2)) <= 1e-18:
        return None
    n1, n2 = _unit(u1), _unit(u2)
    eigen = _eigenpairs(n1, n2)
    if eigen is None:
        return None
    s, U, parallel = eigen
    a = [_dot(u, D) for u in U]
    terms = _secular_terms(a, parallel)
    if terms is None:
        return None
    weights, const = terms
    mu = 1.0 / _largest_root(const, weights, s, d * d)
    w = [0.0, 0.0, 0.0]
    for aj, sj, u, weight in zip(a, s, U, weights):
        if weight > 0.0:
            f = aj / (mu - sj)
            w = [wi + f * ui for wi, ui in zip(w, u)]
    t1, t2 = _dot(n1, w), _dot(n2, w)
    y1 = [wi - t1 * ni for wi, ni in zip(w, n1)]
    y2 = [t2 * ni - wi for wi, ni in zip(w, n2)]
    alpha = _sphere_scale(D, [a - b for a, b in zip(y1, y2)], d)
    p1 = [m + alpha * y for m, y in zip(m1, y1)]
    p2 = [m + alpha * y for m, y in zip(m2, y2)]
    if fence is not None:
        n, c, margin = fence
        n = n.tolist()
        if not (_dot(n, p1) - (c + margin) > _FENCE_CLEAR and (c - margin) - _dot(n, p2) > _FENCE_CLEAR):
            return None
    return np.array(p1), np.array(p2)


def _secular_terms(a: list[float], parallel: bool) -> tuple[list[float], float] | None:
    """Returns the weights A_j and the constant of ``_largest_root``'s secular equation.

    The terms are ``_sphere_candidates``' own: for parallel planes the common plane's two
    eigenvalues are one group and the zero singular value's term a constant; a hard term
    (A_j below ``_NEGLIGIBLE``) is left out.

    Args:
        a: D's components along ``_eigenpairs``' eigenvectors.
        parallel: Whether the planes are parallel.

    Returns:
        (weights, const), or None where the largest eigenvalue's term is too small to keep the
        root clear of its pole or a term is near the hard-case threshold.
    """
    A = [aj * aj for aj in a]
    if parallel:
        return (A[:2] + [0.0], A[2]) if A[0] + A[1] > _TOP else None
    if A[0] <= _TOP or any(_NEGLIGIBLE <= x <= _REGULAR for x in A):
        return None
    return [x if x > _REGULAR else 0.0 for x in A], 0.0


def _sphere_scale(D: list[float], w: list[float], d: float) -> float:
    """Returns ``_onto_sphere``'s scale: alpha closest to 1 with |D + alpha w| = d."""
    aa, bb, cc = _dot(w, w), _dot(D, w), _dot(D, D) - d * d
    disc = bb * bb - aa * cc
    if aa < 1e-300 or disc < 0:
        return 1.0
    alphas = ((-bb + math.sqrt(disc)) / aa, (-bb - math.sqrt(disc)) / aa)
    return min(alphas, key=lambda alpha: abs(alpha - 1.0))


@dc.dataclass
class StepBatch:
    """The mid-points of several steps (``solve_steps_exact``).

    Attributes:
        p1, p2: Mid-points of arm 1 and arm 2, shape (K, 3) (NaN where infeasible).
        reasons: Why each step has none (None where feasible), length K.
    """

    p1: np.ndarray
    p2: np.ndarray
    reasons: list[str | None]

    @property
    def feasible(self) -> np.ndarray:
        """Which steps have mid-points, shape (K,)."""
        return np.array([reason is None for reason in self.reasons], dtype=bool)


_CLEAR = 1e-12
"""Relative slack of ``solve_steps_exact``'s midpoint test: a step whose midpoints pass it by more
than rounding can move passes ``solve_step_exact``'s own test too."""


def solve_steps_exact(
    s1: np.ndarray, e1: np.ndarray, s2: np.ndarray, e2: np.ndarray, d: float, geofence: Plane | None = None
) -> StepBatch:
    """Solves K steps with one d and geofence, each as ``solve_step_exact`` solves it.

    Algorithm 2 solves a level's steps at once, and most of them are answered by their midpoints
    (already d apart and on their sides of the fence). Those whose midpoints pass that test by
    more than rounding (``_CLEAR``: gap^2 - d^2 > _CLEAR (gap^2 + d^2), and as much on each side
    of the fence) are answered together; every other step goes through ``solve_step_exact``'s
    own code. The points are the same, to the bit.

    Args:
        s1, e1, s2, e2: Start and end positions of arm 1's and arm 2's end effector, shape (K, 3).
        d: Minimum distance between the end effectors (m).
        geofence: Optional plane arm 1 stays on the positive side of, arm 2 on the other.

    Returns:
        The mid-points and reasons, in the order of the steps.
    """
    points = [np.asarray(p, dtype=float).reshape(-1, 3) for p in (s1, e1, s2, e2)]
    if len({len(p) for p in points}) != 1:
        raise ValueError(f"steps: s1, e1, s2, e2 must hold as many points, got {[len(p) for p in points]}")
    if not np.isfinite(np.concatenate(points)).all():
        raise ValueError("steps: start and end points must be finite")
    if not (math.isfinite(d) and d >= 0):
        raise ValueError(f"steps: the minimum distance d must be finite and >= 0, got {d}")
    return _solve_steps(*points, d, None if geofence is None else _fence_terms(geofence))


def _solve_steps(
    s1: np.ndarray, e1: np.ndarray, s2: np.ndarray, e2: np.ndarray, d: float, fence: tuple[np.ndarray, float, float] | None
) -> StepBatch:
    """``solve_steps_exact`` of checked inputs: float arrays (K, 3), d finite and >= 0, the
    geofence as its ``_fence_terms`` (None: no fence)."""
    m1, m2 = 0.5 * (s1 + e1), 0.5 * (s2 + e2)
    gap = m1 - m2
    clear = np.einsum("ij,ij->i", gap, gap) > d * d * ((1.0 + _CLEAR) / (1.0 - _CLEAR))
    if fence is not None:  # each side's slack is at least _CLEAR * (1 + |c| + margin + |m_i|_1)
        n, c, margin = fence
        slack = _CLEAR * (1.0 + abs(c) + margin + 3.0 * max(np.abs(m1).max(), np.abs(m2).max()))
        clear &= (m1 @ n > c + margin + slack) & (m2 @ n < c - margin - slack)
    p1, p2 = m1, m2  # the midpoints, where the other steps write their points
    reasons: list[str | None] = [None] * len(m1)
    for k in np.flatnonzero(~clear).tolist():
        found = _exact_points(s1[k], e1[k], s2[k], e2[k], d, fence, m1[k], m2[k])
        if isinstance(found, str):
            p1[k], p2[k], reasons[k] = np.nan, np.nan, found
        else:
            p1[k], p2[k] = found
    return StepBatch(p1, p2, reasons)


# --- Comparing the two solvers -------------------------------------------------------------


def random_step(rng: np.random.Generator) -> tuple:
    """Returns a random step (s1, e1, s2, e2, d, geofence) for comparing the solvers.

    Points are uniform in a 1 m cube and d in [0.05, 0.6] m (the distance constraint is active
    in about a third of them); half have a random, nearly vertical geofence near the origin
    (half of those with a margin up to 5 cm); in 8% one arm is at rest (s == e).
    """
    s1, e1, s2, e2 = rng.uniform(-0.5, 0.5, (4, 3))
    u = rng.random()
    if u < 0.05:
        e1 = s1.copy()
    elif u < 0.08:
        e2 = s2.copy()
    d = rng.uniform(0.05, 0.6)
    fence = None
    if rng.random() < 0.5:
        n = rng.normal(size=3) * [1.0, 1.0, 0.2]
        fence = Geofence(n, rng.uniform(-0.1, 0.1), rng.choice([0.0, rng.uniform(0, 0.05)]))
    return s1, e1, s2, e2, d, fence


@dc.dataclass
class Agreement:
    """How the MathematicalProgram solver compares with the exact one on a set of steps.

    Attributes:
        instances: Number of steps.
        converged: Steps where the program returned a feasible point.
        agreeing: Of those, steps where both arms' points agree within ``tol``.
        exact_worse: Steps where the program found a lower cost (beyond 1e-9): should be 0.
        solver: The program's solver name.
    """

    instances: int
    converged: int
    agreeing: int
    exact_worse: int
    solver: str

    @property
    def rate(self) -> float:
        """Agreeing / converged."""
        return self.agreeing / max(self.converged, 1)


def compare_solvers(instances: list[tuple], solver: SolverInterface | None = None, tol: float = 1e-6) -> Agreement:
    """Solves each step both ways and counts convergence and agreement.

    Args:
        instances: Steps (s1, e1, s2, e2, d, geofence), e.g. from ``random_step``.
        solver: The program's solver (default: ``default_solver()``).
        tol: Agreement tolerance on each point (m).
    """
    solver = solver or default_solver()
    converged = agreeing = exact_worse = 0
    for instance in instances:
        exact, program = solve_step_exact(*instance), solve_step_program(*instance, solver=solver)
        if not (exact.feasible and program.feasible):
            continue
        converged += 1
        error = max(np.linalg.norm(exact.p1 - program.p1), np.linalg.norm(exact.p2 - program.p2))
        agreeing += int(error <= tol)
        exact_worse += int(exact.cost > program.cost + 1e-9)
    return Agreement(len(instances), converged, agreeing, exact_worse, solver.solver_id().name())

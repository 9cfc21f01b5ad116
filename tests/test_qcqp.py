"""One QCQP step (bimanual.planning.qcqp: exact and MathematicalProgram) and Algorithm 2 (recursive_planner)."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.solvers import SnoptSolver

from bimanual.planning.qcqp import (
    Geofence,
    Plane,
    build_step_program,
    compare_solvers,
    constraint_violations,
    default_solver,
    geofence_between,
    random_step,
    solve_step_exact,
    solve_step_program,
    step_cost,
)
from bimanual.planning.recursive_planner import (
    PlanningError,
    abruptness,
    plan_clearance_point,
    plan_recursive,
)

SOLVERS = [solve_step_exact, solve_step_program]
D = 0.2
RANDOM_INSTANCES = 1000


def max_violation(result, s1, e1, s2, e2, d, geofence=None) -> float:
    return max(constraint_violations(result.p1, result.p2, s1, e1, s2, e2, d, geofence).values())


def tol(solve) -> float:
    return 1e-8 if solve is solve_step_exact else 1e-6


# --- The geofence --------------------------------------------------------------------------


def test_geofence_between_the_crossing_bases_is_the_vertical_bisector():
    fence = Geofence.of(geofence_between([0, 0.3, 0], [0, -0.3, 0]), margin=0.02)
    np.testing.assert_allclose(fence.normal, [0, 1, 0])
    assert fence.offset == pytest.approx(0.0) and fence.margin == 0.02
    assert fence.signed_distance([0, 0.3, 0]) == pytest.approx(0.3)  # arm 1's base: positive side


def test_geofence_between_is_vertical_for_bases_at_different_heights():
    p_WB1, p_WB2 = np.array([1.0, 1.0, 0.5]), np.array([0.0, 0.0, 0.0])
    fence = geofence_between(p_WB1, p_WB2)
    assert fence.normal[2] == 0.0
    assert fence.signed_distance(p_WB1) == pytest.approx(-fence.signed_distance(p_WB2))


def test_geofence_between_rejects_stacked_bases():
    with pytest.raises(ValueError, match="coincide"):
        geofence_between([0, 0, 0], [0, 0, 1])


def test_geofence_normalises_its_normal_and_offset():
    fence = Geofence([0, 2, 0], 1.0, margin=0.1)
    np.testing.assert_allclose(fence.normal, [0, 1, 0])
    assert fence.offset == pytest.approx(0.5) and isinstance(fence, Plane)
    with pytest.raises(ValueError):
        Geofence([0, 0, 0], 0.0)
    with pytest.raises(ValueError):
        Geofence([0, 1, 0], 0.0, margin=-0.1)


def test_a_plain_plane_with_a_long_normal_is_a_geofence_without_margin():
    a, b = np.array([0.55, 0.28, 0.68]), np.array([0.55, -0.28, 0.68])
    plain = solve_step_exact(a, b, b, a, D, Plane(np.array([2.0, 0, 0]), 1.1))  # x = 0.55
    fence = solve_step_exact(a, b, b, a, D, Geofence([1, 0, 0], 0.55))
    np.testing.assert_allclose(plain.p1, fence.p1)


# --- Hand-checked steps --------------------------------------------------------------------
#
# Arms swapping along a line: s1 = e2 = a, e1 = s2 = b, m = (a + b)/2. Both equalities are the
# same plane through m normal to b - a, where |p - a|^2 + |p - b|^2 = 2|p - m|^2 + |a - b|^2/2.
# Writing p1 = m + x1, p2 = m + x2 (x_i in the plane), the cost is 2(|x1|^2 + |x2|^2) + |a - b|^2
# subject to |x1 - x2| >= d. For a given separation x1 - x2 = v, |x1|^2 + |x2|^2 is least at
# x1 = -x2 = v/2, so the optimum is x1 = -x2 = (d/2) w for ANY unit w in the plane (a circle of
# optima), with cost |a - b|^2 + d^2. A wall through m with normal w in that plane (margin
# delta) picks w: p1 = m + max(d/2, delta) w, p2 = m - max(d/2, delta) w.


@pytest.mark.parametrize("solve", SOLVERS)
def test_swap_along_a_line_has_the_analytic_optimum(solve):
    a, b = np.array([0.55, 0.28, 0.68]), np.array([0.55, -0.28, 0.68])
    m = 0.5 * (a + b)
    result = solve(a, b, b, a, D)
    assert result.feasible
    assert result.cost == pytest.approx(np.sum((a - b) ** 2) + D**2, abs=1e-9)
    assert np.linalg.norm(result.p1 - result.p2) == pytest.approx(D, abs=1e-7)
    np.testing.assert_allclose(result.p1 + result.p2, 2 * m, atol=1e-7)
    assert abs((result.p1 - m) @ (b - a)) < 1e-7


@pytest.mark.parametrize("solve", SOLVERS)
@pytest.mark.parametrize("margin", [0.0, 0.02, 0.15])
def test_a_wall_through_the_swap_sends_each_arm_to_its_side(solve, margin):
    a, b = np.array([0.55, 0.28, 0.68]), np.array([0.55, -0.28, 0.68])
    m, w = 0.5 * (a + b), np.array([1.0, 0.0, 0.0])
    wall = Geofence.through(m, w, margin)
    result = solve(a, b, b, a, D, wall)
    assert result.feasible
    assert wall.signed_distance(result.p1) >= margin - 1e-8 and wall.signed_distance(result.p2) <= -margin + 1e-8
    half = max(D / 2, margin)
    assert result.cost == pytest.approx(np.sum((a - b) ** 2) + 4 * half**2, abs=1e-9)
    if margin > D / 2:  # the only optimum
        np.testing.assert_allclose(result.p1, m + half * w, atol=1e-6)
        np.testing.assert_allclose(result.p2, m - half * w, atol=1e-6)


def test_exact_breaks_ties_towards_the_walls_normal():
    # With margin < d/2 an arc of the circle of optima is feasible; the exact solver returns its
    # point farthest into each arm's side (the documented tie-break), here m +- (d/2) w.
    a, b = np.array([0.55, 0.28, 0.68]), np.array([0.55, -0.28, 0.68])
    m, w = 0.5 * (a + b), np.array([1.0, 0.0, 0.0])
    result = solve_step_exact(a, b, b, a, D, Geofence.through(m, w))
    np.testing.assert_allclose(result.p1, m + D / 2 * w, atol=1e-12)
    np.testing.assert_allclose(result.p2, m - D / 2 * w, atol=1e-12)


@pytest.mark.parametrize("solve", SOLVERS)
def test_midpoints_far_enough_apart_are_the_answer(solve):
    s1, e1, s2, e2 = np.array([[0, 0.5, 0], [1, 0.5, 0], [0, -0.5, 0], [1, -0.5, 0.2]], dtype=float)
    result = solve(s1, e1, s2, e2, D, geofence_between([0, 0.3, 0], [0, -0.3, 0]))
    np.testing.assert_allclose(result.p1, 0.5 * (s1 + e1), atol=1e-7)
    np.testing.assert_allclose(result.p2, 0.5 * (s2 + e2), atol=1e-7)
    assert result.cost == pytest.approx(0.5 * (np.sum((s1 - e1) ** 2) + np.sum((s2 - e2) ** 2)), abs=1e-9)


@pytest.mark.parametrize("solve", SOLVERS)
def test_an_arm_at_rest_has_no_equality_constraint(solve):
    # s2 == e2: |p2 - s2|^2 = |p2 - e2|^2 holds for every p2. Far away, p2 stays at s2.
    s1, e1, s2 = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.5, 1.0, 0])
    far = solve(s1, e1, s2, s2.copy(), D)
    np.testing.assert_allclose(far.p2, s2, atol=1e-7)
    # Parked on arm 1's midpoint: x1 (in arm 1's plane) and y = p2 - s2 (free) share the push,
    # x1 = -y = (d/2) w, cost = 2(d^2/4 + d^2/4) + |s1 - e1|^2/2.
    parked = solve(s1, e1, 0.5 * (s1 + e1), 0.5 * (s1 + e1), D)
    assert parked.cost == pytest.approx(D**2 + 0.5, abs=1e-9)
    assert np.linalg.norm(parked.p1 - parked.p2) == pytest.approx(D, abs=1e-7)


@pytest.mark.parametrize("solve", SOLVERS)
def test_both_arms_at_rest_are_pushed_apart_along_their_line(solve):
    # Both free: each moves (d - gap)/2 outwards, cost 2 * 2 * ((d - gap)/2)^2 = (d - gap)^2.
    s1, s2 = np.array([0.1, 0.0, 0.5]), np.array([0.0, 0.0, 0.5])
    result = solve(s1, s1.copy(), s2, s2.copy(), D)
    assert result.cost == pytest.approx((D - 0.1) ** 2, abs=1e-9)
    np.testing.assert_allclose(result.p1, [0.15, 0, 0.5], atol=1e-6)
    np.testing.assert_allclose(result.p2, [-0.05, 0, 0.5], atol=1e-6)


@pytest.mark.parametrize("solve", SOLVERS)
def test_parallel_planes_push_apart_within_the_planes(solve):
    # Planes x = 0.5 and x = 1 (0.5 apart), midpoints 0.1 apart in y: with d = 0.6 the in-plane
    # gap must grow to sqrt(0.36 - 0.25); each arm moves half the difference along y.
    s1, e1 = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])
    s2, e2 = np.array([0.0, 0.1, 0.0]), np.array([2.0, 0.1, 0.0])
    shift = 0.5 * (np.sqrt(0.11) - 0.1)
    result = solve(s1, e1, s2, e2, 0.6)
    np.testing.assert_allclose(result.p1, [0.5, -shift, 0], atol=1e-6)
    np.testing.assert_allclose(result.p2, [1.0, 0.1 + shift, 0], atol=1e-6)


@pytest.mark.parametrize("solve", SOLVERS)
def test_a_geofence_no_pair_can_satisfy_is_infeasible(solve):
    # Arm 1 goes from y = 0.3 to y = -0.1: its plane y = 0.1 is parallel to the wall y = 0.2.
    s1, e1 = np.array([0.5, 0.3, 0.5]), np.array([0.5, -0.1, 0.5])
    s2, e2 = np.array([0.5, -0.5, 0.5]), np.array([0.6, -0.5, 0.5])
    result = solve(s1, e1, s2, e2, D, Geofence([0, 1, 0], 0.2))
    assert not result.feasible and result.reason
    assert np.isnan(result.p1).all() and result.cost == np.inf
    if solve is solve_step_exact:
        assert "arm 1" in result.reason and "parallel" in result.reason


@pytest.mark.parametrize("solve", SOLVERS)
def test_margin_that_no_plane_point_meets_is_infeasible(solve):
    # Arm 2's plane x = 0.55 lies on the wall; a margin leaves no room on its side.
    a, b = np.array([0.55, 0.28, 0.68]), np.array([0.55, -0.28, 0.68])
    result = solve(a, b, b, a, D, Geofence.of(geofence_between([0, 0.3, 0], [0, -0.3, 0]), margin=0.01))
    assert not result.feasible


@pytest.mark.parametrize("solve", SOLVERS)
def test_random_walls_parallel_to_an_arms_plane_on_the_wrong_side_are_infeasible(solve):
    rng = np.random.default_rng(11)
    for _ in range(25):
        wall = Geofence(rng.normal(size=3), rng.uniform(-0.2, 0.2), rng.choice([0.0, 0.03]))
        arm = rng.integers(1, 3)
        side = -1.0 if arm == 1 else 1.0  # arm 1's midpoint on arm 2's side, or vice versa
        q = rng.uniform(-0.5, 0.5, 3)
        q += (wall.offset + side * rng.uniform(0.01, 0.3) - wall.normal @ q) * wall.normal
        s, e = q + 0.2 * wall.normal, q - 0.2 * wall.normal  # bisector plane parallel to the wall
        other = rng.uniform(-0.5, 0.5, (2, 3))
        points = (s, e, *other) if arm == 1 else (*other, s, e)
        result = solve(*points, rng.uniform(0.05, 0.4), wall)
        assert not result.feasible and result.reason and np.isnan(result.p1).all()


def test_bad_inputs_are_rejected():
    with pytest.raises(ValueError, match="d"):
        solve_step_exact(np.zeros(3), np.ones(3), np.ones(3), np.zeros(3), -0.1)
    with pytest.raises(ValueError, match="finite"):
        solve_step_program(np.full(3, np.nan), np.ones(3), np.ones(3), np.zeros(3), 0.1)


def test_the_program_is_eq_2_as_written():
    a, b = np.array([0.55, 0.28, 0.68]), np.array([0.55, -0.28, 0.68])
    prog, _, _ = build_step_program(a, b, b, a, D, Geofence([1, 0, 0], 0.55))
    kinds = sorted(type(binding.evaluator()).__name__ for binding in prog.GetAllConstraints())
    # Drake's parser notices the quadratic terms of the equalities cancel: they are planes.
    assert kinds == ["BoundingBoxConstraint", "BoundingBoxConstraint", "LinearEqualityConstraint",
                     "LinearEqualityConstraint", "QuadraticConstraint"]
    assert len(prog.quadratic_costs()) == 1
    if SnoptSolver().available() and SnoptSolver().enabled():
        assert default_solver().solver_id() == SnoptSolver.id()


# --- Random instances: exact versus MathematicalProgram ------------------------------------


@dc.dataclass
class Comparison:
    instances: list
    exact: list
    program: list

    def converged(self) -> list[int]:
        return [i for i, r in enumerate(self.program) if r.feasible]

    def agreeing(self) -> list[int]:
        return [i for i in self.converged()
                if max(np.linalg.norm(self.exact[i].p1 - self.program[i].p1),
                       np.linalg.norm(self.exact[i].p2 - self.program[i].p2)) <= 1e-6]


@pytest.fixture(scope="session")
def comparison() -> Comparison:
    rng = np.random.default_rng(20240607)
    instances = [random_step(rng) for _ in range(RANDOM_INSTANCES)]
    return Comparison(instances, [solve_step_exact(*i) for i in instances],
                      [solve_step_program(*i) for i in instances])


def test_exact_solutions_are_feasible(comparison):
    for instance, result in zip(comparison.instances, comparison.exact):
        assert result.feasible, result.reason  # no wall here is parallel to an arm's plane
        assert max_violation(result, *instance) <= 1e-8
        assert result.cost == pytest.approx(step_cost(result.p1, result.p2, *instance[:4]))
    active = sum(abs(np.linalg.norm(r.p1 - r.p2) - i[4]) < 1e-9 for i, r in zip(comparison.instances, comparison.exact))
    assert active > 0.2 * RANDOM_INSTANCES  # the distance constraint matters in many of them


def test_program_solutions_are_feasible(comparison):
    for i in comparison.converged():
        assert max_violation(comparison.program[i], *comparison.instances[i]) <= 1e-6


def test_exact_is_never_worse_than_the_program(comparison):
    for i in comparison.converged():
        assert comparison.exact[i].cost <= comparison.program[i].cost + 1e-9, comparison.instances[i]


def test_exact_and_program_agree_where_the_program_converges(comparison, record_property):
    converged, agreeing = len(comparison.converged()), len(comparison.agreeing())
    record_property("converged", converged)
    record_property("agreeing", agreeing)
    print(f"\nMathematicalProgram ({default_solver().solver_id().name()}) converged on {converged}/"
          f"{RANDOM_INSTANCES}; agrees with the exact solution within 1e-6 on {agreeing}/{converged}")
    assert converged >= 0.9 * RANDOM_INSTANCES
    assert agreeing >= 0.97 * converged
    for i in set(comparison.converged()) - set(comparison.agreeing()):  # a worse local optimum
        assert comparison.program[i].cost > comparison.exact[i].cost + 1e-9


def test_compare_solvers_counts_what_the_loop_above_sees(comparison):
    instances = comparison.instances[:100]
    agreement = compare_solvers(instances)
    assert agreement.instances == 100 and agreement.exact_worse == 0
    assert agreement.converged == sum(r.feasible for r in comparison.program[:100])
    assert agreement.agreeing == sum(i < 100 for i in comparison.agreeing())


def test_exact_beats_a_multistart_program():
    """Global optimality, spot-checked: 12 SNOPT starts per instance never find a lower cost."""
    rng = np.random.default_rng(7)
    solver = default_solver()
    for _ in range(40):
        instance = random_step(rng)
        exact = solve_step_exact(*instance)
        prog, p1, p2 = build_step_program(*instance)
        for _ in range(12):
            result = solver.Solve(prog, rng.uniform(-1, 1, 6), None)
            q1, q2 = result.GetSolution(p1), result.GetSolution(p2)
            if result.is_success() and max(constraint_violations(q1, q2, *instance).values()) < 1e-7:
                assert exact.cost <= step_cost(q1, q2, *instance[:4]) + 1e-8


# --- Algorithm 2 ---------------------------------------------------------------------------


@pytest.fixture(scope="session")
def crossing() -> dict:
    """Both arms swap bins in the crossing scenario: bin centres (from the scenario's welds,
    bin_left at (0.55, 0.28), bin_right at (0.55, -0.28)) at the default gripper height."""
    R_start, R_end = RollPitchYaw(np.pi / 2, 0, np.pi / 2), RollPitchYaw(np.pi / 2, 0, 0)
    left, right = np.array([0.55, 0.28, 0.68]), np.array([0.55, -0.28, 0.68])
    return dict(
        X_start1=RigidTransform(R_start, left), X_start2=RigidTransform(R_start, right),
        X_end1=RigidTransform(R_end, right), X_end2=RigidTransform(R_end, left),
        wall=Geofence.through(0.5 * (left + right), [1, 0, 0]),  # splits both bins
        bases=(np.array([0, 0.3, 0]), np.array([0, -0.3, 0])),
    )


def plan(crossing, depth, geofence="wall", step=solve_step_exact, d=D):
    c = crossing
    fence = c["wall"] if geofence == "wall" else geofence
    return plan_recursive(c["X_start1"], c["X_start2"], c["X_end1"], c["X_end2"], depth, 1.0, 5.0, d, fence, step)


@pytest.mark.parametrize("depth", [0, 1, 2, 3, 5])
def test_depth_k_gives_2_to_the_k_plus_1_key_frames(crossing, depth):
    result = plan(crossing, depth)
    assert len(result.times) == len(result.poses1) == len(result.poses2) == 2**depth + 1
    assert np.all(np.diff(result.times) > 0) and result.times[0] == 1.0 and result.times[-1] == 5.0
    p1, p2 = result.positions()
    np.testing.assert_allclose(p1[[0, -1]], [crossing["X_start1"].translation(), crossing["X_end1"].translation()])
    np.testing.assert_allclose(p2[[0, -1]], [crossing["X_start2"].translation(), crossing["X_end2"].translation()])
    assert np.all(result.key_frame_distances() >= D - 1e-8)
    assert np.all(crossing["wall"].signed_distance(p1) >= -1e-8)
    assert np.all(crossing["wall"].signed_distance(p2) <= 1e-8)


def test_orientations_are_slerped_not_planned(crossing):
    result = plan(crossing, 2)
    q_a, q_b = (crossing[k].rotation().ToQuaternion() for k in ("X_start1", "X_end1"))
    for t, X in zip(result.times, result.poses1):
        expected = q_a.slerp((t - 1.0) / 4.0, q_b)
        assert abs(abs(expected.wxyz() @ X.rotation().ToQuaternion().wxyz()) - 1) < 1e-12
    traj1, _ = result.trajectories()
    assert traj1.GetPose(3.0).IsNearlyEqualTo(result.poses1[2], 1e-12)


def test_linear_interpolation_between_key_frames_can_dip_below_d(crossing):
    """Key frames >= d apart do not keep the path >= d apart; the dip is bounded and shrinks.

    On a segment r(tau) = p1 - p2 is linear, |r|^2 = (1-tau)|r_a|^2 + tau|r_b|^2 - tau(1-tau)L^2
    with L = |r_b - r_a|, so |r| >= sqrt(d^2 - L^2/4) -- but not >= d.
    """
    deficits = []
    for depth in (1, 3, 6):
        result = plan(crossing, depth)
        exact_min = result.min_distance()
        assert result.min_distance(samples=4001) == pytest.approx(exact_min, abs=1e-6)
        assert result.min_distance(samples=101) >= exact_min - 1e-12
        assert np.all(result.segment_min_distances() >= result.distance_bound() - 1e-12)
        deficits.append(D - exact_min)
    assert deficits[0] > 0.01  # depth 1: the arms cut the corner towards each other
    assert deficits[2] < deficits[0] / 10  # deeper plans: shorter segments, smaller dips


def test_random_plans_keep_their_guarantees():
    rng = np.random.default_rng(3)
    for _ in range(30):
        s1, e1, s2, e2 = rng.uniform(-0.4, 0.4, (4, 3))
        if min(np.linalg.norm(s1 - s2), np.linalg.norm(e1 - e2)) < D:
            continue
        result = plan_recursive(*(RigidTransform(p) for p in (s1, s2, e1, e2)), 4, 0.0, 1.0, D)
        assert np.all(result.key_frame_distances() >= D - 1e-8)
        assert result.min_distance() >= result.distance_bound().min() - 1e-12
        assert result.min_distance(samples=200) >= result.min_distance() - 1e-12


def test_a_wall_between_the_bases_blocks_the_crossing(crossing):
    """The bisector of the bases (y = 0) also separates the bins: each arm must cross it."""
    fence = Geofence.of(geofence_between(*crossing["bases"]), margin=0.01)
    with pytest.raises(PlanningError, match="depth 1, segment 0") as error:
        plan(crossing, 3, geofence=fence)
    assert error.value.depth == 1 and error.value.segment == 0 and "parallel" in error.value.reason


def test_the_program_step_plans_the_same_key_frames(crossing):
    exact, program = plan(crossing, 3), plan(crossing, 3, step=solve_step_program)
    for X_e, X_p in zip(exact.poses1 + exact.poses2, program.poses1 + program.poses2):
        np.testing.assert_allclose(X_e.translation(), X_p.translation(), atol=1e-6)


def test_clearance_point_baseline_passes_through_its_points(crossing):
    c = crossing
    clearance1, clearance2 = np.array([0.75, 0.0, 0.68]), np.array([0.35, 0.0, 0.68])
    result = plan_clearance_point(c["X_start1"], c["X_start2"], c["X_end1"], c["X_end2"],
                                  clearance1, clearance2, 1.0, 5.0)
    assert len(result.times) == 3
    traj1, traj2 = result.trajectories()
    np.testing.assert_allclose(traj1.GetPose(3.0).translation(), clearance1)
    np.testing.assert_allclose(traj2.GetPose(3.0).translation(), clearance2)
    # r = p1 - p2 runs from (0, 0.56, 0) to (0.4, 0, 0): closest to 0 at 0.56 * 0.4 / |(0.4, 0.56)|
    assert result.min_distance() == pytest.approx(0.56 * 0.4 / np.hypot(0.56, 0.4))


def test_abruptness_is_zero_on_a_straight_path_and_grows_with_bumps(crossing):
    far = [RigidTransform([0.5, y, 0.5]) for y in (0.6, -0.6)]  # never near each other
    straight = plan_recursive(far[0], far[1], RigidTransform([0.7, 0.6, 0.5]), RigidTransform([0.7, -0.6, 0.5]),
                              4, 0.0, 2.0, D)
    smooth = abruptness(straight)
    assert max(smooth.acceleration + smooth.jerk + smooth.velocity_jump) < 1e-9
    bumpy = abruptness(plan(crossing, 5))
    assert min(bumpy.acceleration) > 0.1 and min(bumpy.velocity_jump) > 0.01


# --- The closed-form sphere optimum against the enumeration --------------------------------


def step_cases(seed: int, count: int) -> list[tuple]:
    """Returns ``random_step``'s steps, and near-swaps with walls (the steps of crossing plans)."""
    rng = np.random.default_rng(seed)
    cases = [random_step(rng) for _ in range(count)]
    for _ in range(count // 2):
        s1, s2 = rng.uniform(-0.4, 0.4, (2, 3))
        e1, e2 = s2 + rng.normal(scale=0.05, size=3), s1 + rng.normal(scale=0.05, size=3)
        wall = Geofence.through(0.5 * (s1 + s2), s1 - s2, rng.choice([0.0, 0.02])) if rng.random() < 0.5 else None
        cases.append((s1, e1, s2, e2, rng.uniform(0.05, 0.4), wall))
    return cases


def test_the_sphere_optimum_is_the_enumerations_answer_to_1e_12():
    """Wherever the closed form answers a step, the face enumeration returns the same points."""
    from bimanual.planning import qcqp

    answered = pushed = 0
    for s1, e1, s2, e2, d, fence in step_cases(seed=21, count=3000):
        s1, e1, s2, e2 = (np.asarray(p, dtype=float) for p in (s1, e1, s2, e2))
        terms = None if fence is None else qcqp._fence_terms(fence)
        if qcqp._midpoints_feasible(0.5 * (s1 + e1), 0.5 * (s2 + e2), d, terms):
            continue
        pushed += 1
        fast = qcqp._sphere_optimum(s1, e1, s2, e2, d, terms)
        if fast is None:
            continue
        answered += 1
        reference = qcqp._enumerated_points(s1, e1, s2, e2, d, terms)
        np.testing.assert_allclose(fast[0], reference[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(fast[1], reference[1], rtol=0, atol=1e-12)
    assert pushed > 1500 and answered > pushed // 4


def test_the_sphere_optimum_leaves_degenerate_steps_to_the_enumeration():
    from bimanual.planning import qcqp

    a, b = np.array([0.55, 0.28, 0.68]), np.array([0.55, -0.28, 0.68])
    wall = qcqp._fence_terms(Geofence.through(0.5 * (a + b), [1.0, 0.0, 0.0]))
    assert qcqp._sphere_optimum(a, b, b, a, D, wall) is None  # midpoints coincide: a circle of optima
    assert qcqp._sphere_optimum(a, a, b, b + [0, 0.01, 0], 0.6, None) is None  # arm 1 at rest
    near = b + [0.0, 0.05, 0.0]  # parallel paths 0.51 m apart, d = 0.6: pushed apart along y
    p1, p2 = qcqp._sphere_optimum(a, a + [0.1, 0, 0], near, near + [0.1, 0, 0], 0.6, None)
    np.testing.assert_allclose([p1[1], p2[1]], [0.325, -0.275], atol=1e-12)
    margin = qcqp._fence_terms(Geofence.through(0.5 * (a + near), [0.0, 1.0, 0.0], 0.35))
    assert qcqp._sphere_optimum(a, a + [0.1, 0, 0], near, near + [0.1, 0, 0], 0.6, margin) is None  # fence pushes


def test_plans_are_the_enumerations_key_frames_to_1e_12(monkeypatch):
    """Algorithm 2 with the closed form plans what it plans with the enumeration alone."""
    from bimanual.planning import qcqp

    from qcqp_fixtures import plans

    cases = plans(seed=4, count=25)
    closed_form, answered = qcqp._sphere_optimum, []

    def counted(*args):
        found = closed_form(*args)
        answered.append(found is not None)
        return found

    monkeypatch.setattr(qcqp, "_sphere_optimum", counted)
    fast = [plan_recursive(*case[:5], 0.0, 4.0, *case[5:]) if _plannable(case) else None for case in cases]
    assert sum(answered) > 20
    monkeypatch.setattr(qcqp, "_sphere_optimum", lambda *args: None)
    for case, quick in zip(cases, fast):
        if quick is None:
            continue
        slow = plan_recursive(*case[:5], 0.0, 4.0, *case[5:])
        for X_q, X_s in zip(quick.poses1 + quick.poses2, slow.poses1 + slow.poses2):
            np.testing.assert_allclose(X_q.GetAsMatrix4(), X_s.GetAsMatrix4(), rtol=0, atol=1e-12)


def _plannable(case: tuple) -> bool:
    try:
        plan_recursive(*case[:5], 0.0, 4.0, *case[5:])
    except PlanningError:
        return False
    return True


def test_a_plan_rejects_a_bad_distance_or_position():
    start, end = RigidTransform([0.5, 0.3, 0.6]), RigidTransform([0.5, -0.3, 0.6])
    with pytest.raises(ValueError, match="minimum distance d must be finite and >= 0, got nan"):
        plan_recursive(start, end, end, start, 3, 0.0, 1.0, float("nan"))
    with pytest.raises(ValueError, match="start and end positions must be finite"):
        plan_recursive(RigidTransform([np.inf, 0.0, 0.0]), end, end, start, 3, 0.0, 1.0, D)

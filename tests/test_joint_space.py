"""The joint-space planner for both arms (bimanual.planning.joint_space)."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.math import BsplineBasis
from pydrake.trajectories import BsplineTrajectory, PiecewisePolynomial

from bimanual.planning.joint_space import (
    BimanualModel,
    GoalRegion,
    HeldObject,
    JointSpaceParams,
    JointSpacePath,
    _dips,
    _trajectory_program,
    clearance_profile,
    plan_joint_space,
    plan_swap,
    validate,
    within_limits,
)
from bimanual.station.scenario import load_scenario, with_arm_bases

SIDE_BY_SIDE = {"left": ([0.0, 0.3, 0.0], 0.0), "right": ([0.0, -0.3, 0.0], 0.0)}


@pytest.fixture(scope="session")
def side_by_side() -> BimanualModel:
    return BimanualModel(with_arm_bases(load_scenario("crossing"), SIDE_BY_SIDE))


def test_dips_returns_the_lowest_and_end_samples_of_every_run_below_the_margin():
    s = np.linspace(0.0, 1.0, 11)
    d = np.array([0.05, 0.01, -0.02, 0.0, 0.05, 0.05, 0.015, 0.05, 0.05, 0.01, 0.005])
    assert _dips(s, d, 0.02) == pytest.approx([0.1, 0.2, 0.3, 0.6, 0.9, 1.0])
    assert _dips(s, np.full(11, 0.05), 0.02) == []


def test_only_the_iiwa_joints_move(side_by_side):
    fixed = side_by_side.held_fixed()
    assert fixed.sum() == side_by_side.plant.num_positions() - 14
    q = side_by_side.full_q({arm: np.full(7, 0.1 * i) for i, arm in enumerate(side_by_side.arms)})
    for i, (arm, q_arm) in enumerate(side_by_side.arm_q(q).items()):
        np.testing.assert_allclose(q_arm, 0.1 * i)


def test_the_planning_checker_leaves_out_base_links_against_the_scene_and_own_arm_pairs(side_by_side):
    plant, full, planning = side_by_side.plant, side_by_side.checker, side_by_side.planning_checker
    left = plant.GetModelInstanceByName("iiwa_left")
    base, wrist = plant.GetBodyByName("iiwa_link_1", left), plant.GetBodyByName("iiwa_link_6", left)
    floor = plant.GetBodyByName("floor")
    assert planning.IsCollisionFilteredBetween(base, floor) and not full.IsCollisionFilteredBetween(base, floor)
    assert not planning.IsCollisionFilteredBetween(wrist, floor)
    right_base = plant.GetBodyByName("iiwa_link_1", plant.GetModelInstanceByName("iiwa_right"))
    assert not planning.IsCollisionFilteredBetween(base, right_base)
    gripper = side_by_side.grippers["left"]
    assert planning.IsCollisionFilteredBetween(base, gripper) and not full.IsCollisionFilteredBetween(base, gripper)


def test_a_held_box_that_sticks_out_of_its_ball_is_kept_apart(side_by_side):
    model, params = side_by_side, JointSpaceParams()
    q = model.plant.GetDefaultPositions()
    p_GC = (0.0, 0.1, 0.0)
    X_WG = model.gripper_poses(q)["left"]
    assert X_WG.rotation().matrix()[2, 1] < -0.9  # G_y points down here: a long box along it reaches the floor
    reach = X_WG.multiply(np.array(p_GC))[2] + 0.05  # from the pads' centre to below the floor, m
    box = HeldObject((0.0, 0.1 + 0.5 * reach, 0.0), (0.06, reach + 0.1, 0.06))
    constraint = model.distance_constraint(params)
    try:
        model.hold({"left": HeldObject.sphere(p_GC, 0.05)})
        ball = model.distance(q)
        assert ball >= params.margin_m and constraint.CheckSatisfied(q)
        model.hold({"left": box})
        assert model.distance(q) < 0.0 and not constraint.CheckSatisfied(q)
        assert not model.checker.CheckConfigCollisionFree(q) and model.held == {"left": box}
    finally:
        model.hold({})
    assert model.distance(q) == pytest.approx(ball) and constraint.CheckSatisfied(q)


def test_held_object_from_points_is_their_padded_box_cut_around_the_pads():
    p_GO = np.array([[-0.03, 0.08, -0.02], [0.03, 0.2, 0.05]])
    held = HeldObject.from_points(p_GO, padding_m=0.01)
    assert held.center_G == pytest.approx((0.0, 0.14, 0.015)) and held.size == pytest.approx((0.08, 0.14, 0.09))
    far = HeldObject.from_points(np.vstack([p_GO, [[0.0, 0.6, 0.0]]]), 0.01, p_GC=np.array([0.0, 0.1, 0.0]))
    assert far.center_G[1] + 0.5 * far.size[1] == pytest.approx(0.25)  # cut 15 cm past the pads
    assert HeldObject.sphere((0.0, 0.1, 0.0), 0.05).shape().radius() == pytest.approx(0.05)
    with pytest.raises(ValueError, match="no points"):
        HeldObject.from_points(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="size positive"):
        HeldObject((0.0, 0.0, 0.0), (0.1, 0.0, 0.1))


def _rest_to_rest(q0: np.ndarray, q1: np.ndarray, duration: float) -> BsplineTrajectory:
    """A cubic B-spline from q0 to q1 at rest at both ends (its first and last two control points equal)."""
    basis = BsplineBasis(4, 6, initial_parameter_value=0.0, final_parameter_value=duration)
    return BsplineTrajectory(basis, [c.reshape(-1, 1) for c in (q0, q0, q0 + (q1 - q0) / 3,
                                                               q0 + 2 * (q1 - q0) / 3, q1, q1)])


def test_within_limits_checks_the_ends_and_the_joint_rates(side_by_side):
    params = JointSpaceParams(velocity_scale=0.5, max_acceleration=2.0)
    q0 = side_by_side.plant.GetDefaultPositions()
    q1 = side_by_side.full_q({arm: np.zeros(7) for arm in side_by_side.arms})
    assert within_limits(side_by_side, _rest_to_rest(q0, q1, 4.0), q0, q1, params)
    assert not within_limits(side_by_side, _rest_to_rest(q0, q1, 0.5), q0, q1, params)  # too fast
    assert not within_limits(side_by_side, _rest_to_rest(q0, q1, 4.0), q0, q1 + 0.01, params)  # off its end


def test_clearance_profile_steps_no_joint_more_than_the_step(side_by_side):
    q0 = side_by_side.plant.GetDefaultPositions()
    q1 = side_by_side.full_q({arm: np.zeros(7) for arm in side_by_side.arms})
    path = PiecewisePolynomial.FirstOrderHold([0.0, 2.0], np.column_stack([q0, q1]))
    times, distances = clearance_profile(side_by_side, path, 0.05)
    q = np.array([path.value(t).ravel() for t in times])
    assert times[0] == 0.0 and times[-1] == 2.0 and len(times) == len(distances)
    assert np.abs(np.diff(q, axis=0)).max() <= 0.05 + 1e-9
    assert validate(side_by_side, path, 0.05) == pytest.approx(distances.min())


def test_plan_rejects_positions_of_the_wrong_size(side_by_side):
    q = side_by_side.plant.GetDefaultPositions()
    with pytest.raises(ValueError, match="q_start has 7 positions"):
        plan_joint_space(side_by_side, q[:7], q, JointSpaceParams())


def test_path_cost_rejects_an_unknown_cost():
    with pytest.raises(ValueError, match="path_cost must be one of .* got 'jerk'"):
        JointSpaceParams(path_cost="jerk")


@pytest.mark.parametrize("cost, extra", [("none", 0), ("length", 4), ("energy", 4)])
def test_the_program_minimizes_the_duration_and_the_path_cost_asked_for(side_by_side, cost, extra):
    q = side_by_side.plant.GetDefaultPositions()
    params = JointSpaceParams(control_points=5, path_cost=cost)
    prog = _trajectory_program(side_by_side, q, q, params).get_mutable_prog()
    assert len(prog.GetAllCosts()) == 1 + extra  # the duration, and one term per control-point difference


def test_a_side_by_side_swap_minimizing_the_duration_alone_keeps_the_margin_and_the_limits(side_by_side):
    joints = _survey_and_drop_joints()
    q_start = side_by_side.full_q({arm: q[0] for arm, q in joints.items()})
    q_nominal = side_by_side.full_q({arm: q[1] for arm, q in joints.items()})
    params = JointSpaceParams(control_points=5, velocity_scale=0.5, max_acceleration=2.0, influence_m=0.03,
                              path_cost="none")
    plan = plan_swap(side_by_side, q_start, q_nominal, params, np.random.default_rng(0))
    assert plan.solved and plan.path.rounds >= 1  # the arms cross: the distance constraint was needed
    assert validate(side_by_side, plan.path.trajectory, params.validate_step_rad) >= params.margin_m - params.tolerance_m
    assert within_limits(side_by_side, plan.path.trajectory, q_start, plan.q_goal, params)


def test_goal_region_rejects_an_empty_box():
    with pytest.raises(ValueError, match="lower"):
        GoalRegion(RigidTransform(), (0.1, 0.0, 0.0), (0.0, 0.0, 0.0))


def _survey_and_drop_joints() -> dict[str, list[np.ndarray]]:
    """{arm: [its joints at the survey pose, at its drop-off]} side by side, each arm's own IK."""
    from bimanual.designs.single.layout import layout_for
    from bimanual.designs.single.params import SingleParams
    from bimanual.skills.motion import arm_controller_plant, check_reachable
    from bimanual.station.builder import make_station, station_plant

    scenario = with_arm_bases(load_scenario("crossing"), SIDE_BY_SIDE)
    station = make_station(scenario)
    layout, plant = layout_for(station, scenario, SingleParams()), station_plant(station)
    joints = {}
    for arm in layout.order:
        arm_plant = arm_controller_plant(station, scenario, arm)
        q_default = plant.GetDefaultPositions(plant.GetModelInstanceByName(scenario.arms[arm].iiwa))
        joints[arm] = [check_reachable(arm_plant, X, q_default).q for X in (layout.survey[arm], layout.drop[arm])]
    return joints


@pytest.mark.slow
def test_side_by_side_swap_is_planned_with_the_arms_kept_apart(side_by_side):
    from bimanual.planning.joint_space import plan_swap

    joints = _survey_and_drop_joints()
    q_start = side_by_side.full_q({arm: q[0] for arm, q in joints.items()})
    q_nominal = side_by_side.full_q({arm: q[1] for arm, q in joints.items()})
    params = JointSpaceParams()
    assert side_by_side.distance(q_nominal) < 0.0  # each arm's own IK drives the links into each other
    plan = plan_swap(side_by_side, q_start, q_nominal, params, np.random.default_rng(0))
    assert plan.moved_goal and plan.solved
    trajectory = plan.path.trajectory
    assert validate(side_by_side, trajectory, params.validate_step_rad) >= params.margin_m - params.tolerance_m
    np.testing.assert_allclose(trajectory.value(0.0).ravel(), q_start, atol=1e-6)
    np.testing.assert_allclose(trajectory.value(trajectory.end_time()).ravel(), plan.q_goal, atol=1e-6)
    X_WG, X_nominal = side_by_side.gripper_poses(plan.q_goal), side_by_side.gripper_poses(q_nominal)
    for arm in side_by_side.arms:
        offset = X_WG[arm].translation() - X_nominal[arm].translation()
        assert np.all(offset >= np.array(params.goal_lower) - 1e-4) and np.all(offset <= np.array(params.goal_upper) + 1e-4)


def test_a_validated_path_is_taken_though_snopt_stops_short(side_by_side, monkeypatch):
    import bimanual.planning.joint_space as joint_space
    from pydrake.solvers import SolutionResult

    def stops_short(prog, guess=None, options=None):  # every solve with the distance ends on SNOPT's iteration limit
        result = joint_space_solve(prog, guess, options)
        if options is not None:
            result.set_solution_result(SolutionResult.kIterationLimit)
        return result

    joint_space_solve = joint_space.Solve
    monkeypatch.setattr(joint_space, "Solve", stops_short)
    q0 = side_by_side.plant.GetDefaultPositions()
    q_arms = side_by_side.arm_q(q0)
    q1 = side_by_side.full_q({"left": q_arms["left"] + np.array([0.3, 0.1, 0.0, 0.1, 0.0, 0.0, 0.2])}, q0)
    params = JointSpaceParams(refine_rounds=1)
    free = plan_joint_space(side_by_side, q0, q1, params)  # far from everything: the first path keeps the margin
    assert free.solved and free.solver_success and free.rounds == 0
    path = plan_joint_space(side_by_side, q0, q1, params, guess=_rest_to_rest(q0, q1, 3.0))  # a solve with the distance
    assert path.solved and not path.solver_success and path.rounds == 1
    assert path.min_distance_m >= params.margin_m - params.tolerance_m
    assert within_limits(side_by_side, path.trajectory, q0, q1, params)
    apart = JointSpaceParams(refine_rounds=1, margin_m=path.min_distance_m + 0.05)  # validation fails: not taken
    assert not plan_joint_space(side_by_side, q0, q1, apart, guess=_rest_to_rest(q0, q1, 3.0)).solved


def test_a_model_made_with_a_held_radius_starts_with_a_ball_in_each_gripper():
    scenario = with_arm_bases(load_scenario("crossing"), SIDE_BY_SIDE)
    model = BimanualModel(scenario, held_radius_m=0.05, p_GC=(0.0, 0.1, 0.0))
    assert model.held == {arm: HeldObject.sphere((0.0, 0.1, 0.0), 0.05) for arm in model.arms}
    assert len(model.checker.GetAllAddedCollisionShapes()[BimanualModel.HELD_GROUP]) == 2


def test_joined_paths_keep_each_shape_one_after_the_other():
    from bimanual.planning.joint_space import join_paths

    first, second = _rest_to_rest(np.zeros(2), np.ones(2), 1.0), _rest_to_rest(np.ones(2), np.array([2.0, 1.0]), 2.0)
    joined = join_paths(first, second)
    assert joined.end_time() == pytest.approx(3.0)
    for t in (0.0, 0.3, 1.0):
        np.testing.assert_allclose(joined.value(t), first.value(t), atol=1e-12)
    for t in (1.5, 2.2, 3.0):
        np.testing.assert_allclose(joined.value(t), second.value(t - 1.0), atol=1e-12)
    np.testing.assert_allclose(joined.EvalDerivative(1.0, 1), 0.0, atol=1e-12)  # at rest where they meet


def test_a_swap_no_together_path_solves_takes_another_goal_then_turns(side_by_side, monkeypatch):
    import bimanual.planning.joint_space as joint_space

    calls = []
    plan_both = joint_space._plan_both

    def together_fails(model, q_start, q_goal, params, still=(), prior=None):  # a path moving both arms at once never keeps the margin
        calls.append(still)
        path = plan_both(model, q_start, q_goal, params, still)
        return path if still else dc.replace(path, solved=False)

    monkeypatch.setattr(joint_space, "_plan_both", together_fails)
    q0 = side_by_side.plant.GetDefaultPositions()
    q_arms = side_by_side.arm_q(q0)
    step = np.array([0.2, 0.1, 0.0, 0.1, 0.0, 0.0, 0.2])
    q1 = side_by_side.full_q({arm: q + step for arm, q in q_arms.items()}, q0)
    params = JointSpaceParams(goal_tries=3)
    plan = joint_space.plan_swap(side_by_side, q0, q1, params, np.random.default_rng(0))
    assert plan.solved and plan.attempt == "turns" and plan.turn_order == tuple(side_by_side.arms)
    assert calls[:2] == [(), ()]  # the nominal goal, then a goal with more room, both arms at once
    trajectory = plan.path.trajectory
    np.testing.assert_allclose(trajectory.value(trajectory.end_time()).ravel(), plan.q_goal, atol=1e-6)
    first, second = (side_by_side.arm_indices(arm) for arm in plan.turn_order)
    times = np.linspace(0.0, trajectory.end_time(), 200)
    moving = np.abs(np.array([trajectory.EvalDerivative(t, 1).ravel() for t in times])) > 1e-9
    assert moving[:, first].any() and moving[:, second].any()
    assert not np.any(moving[:, first].any(axis=1) & moving[:, second].any(axis=1))  # one arm at a time
    assert validate(side_by_side, trajectory, params.validate_step_rad) >= params.margin_m - params.tolerance_m
    alone = joint_space.plan_swap(side_by_side, q0, q1, dc.replace(params, turns=False), np.random.default_rng(0))
    assert not alone.solved and alone.attempt == "retry_goal" and alone.turn_order == ()


def test_a_goal_an_arm_s_own_ik_missed_is_searched_around_its_pose(side_by_side):
    from bimanual.planning.joint_space import plan_swap

    q0 = side_by_side.plant.GetDefaultPositions()
    q_arms = side_by_side.arm_q(q0)
    q_far = side_by_side.full_q({"left": q_arms["left"] + np.array([0.3, 0.1, 0.0, 0.1, 0.0, 0.0, 0.2])}, q0)
    X_missed = side_by_side.gripper_poses(q_far)["left"]
    params = JointSpaceParams(goal_lower=(-0.02,) * 3, goal_upper=(0.02,) * 3)
    plan = plan_swap(side_by_side, q0, q0, params, np.random.default_rng(0), missed={"left": X_missed})
    assert plan.moved_goal and plan.solved  # the nominal joints (the IK's best: here the start) are not the goal
    offset = side_by_side.gripper_poses(plan.q_goal)["left"].translation() - X_missed.translation()
    assert np.all(np.abs(offset) <= 0.02 + 1e-4)


def test_the_roomier_retry_plans_to_a_goal_apart_from_the_one_that_failed(side_by_side, monkeypatch):
    import bimanual.planning.joint_space as joint_space

    q0 = side_by_side.plant.GetDefaultPositions()
    q_arms = side_by_side.arm_q(q0)
    q_nominal = side_by_side.full_q({"left": q_arms["left"] + np.array([0.3, 0.1, 0.0, 0.1, 0.0, 0.0, 0.2])}, q0)
    planned = []

    def fails_first(model, q_start, q_goal, params, still=(), prior=None):  # the nominal goal's path fails, any other succeeds
        planned.append(q_goal)
        path = JointSpacePath(_rest_to_rest(q_start, q_goal, 2.0), len(planned) > 1, params.margin_m, 0.0)
        return path

    monkeypatch.setattr(joint_space, "_plan_both", fails_first)
    params = JointSpaceParams(goal_tries=4, retry_goal_room_m=0.02)
    assert side_by_side.distance(q_nominal) >= params.margin_m + params.retry_goal_room_m  # the nominal has the room
    plan = plan_swap(side_by_side, q0, q_nominal, params, np.random.default_rng(0))
    assert len(planned) == 2 and planned[0] is q_nominal
    assert plan.attempt == "retry_goal" and plan.solved
    assert np.abs(planned[1] - q_nominal).max() > params.retry_goal_apart_rad > 0.0
    assert side_by_side.distance(planned[1]) >= params.margin_m + params.retry_goal_room_m - params.tolerance_m


def test_a_swap_from_an_exit_passes_it_first_and_rises_straight_out(side_by_side):
    """``plan_from_exit``: the path reaches the exit joints (the left gripper 10 cm straight up),
    then the goal; its first leg keeps the gripper within 1 cm of the vertical through its start."""
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve

    from bimanual.planning.joint_space import plan_from_exit

    model = side_by_side
    q0 = model.plant.GetDefaultPositions()
    X0 = model.gripper_poses(q0)["left"]
    ik = InverseKinematics(model.plant, with_joint_limits=True)
    p_up = X0.translation() + [0.0, 0.0, 0.1]
    ik.AddPositionConstraint(model.grippers["left"].body_frame(), np.zeros(3), model.plant.world_frame(), p_up, p_up)
    ik.AddOrientationConstraint(model.grippers["left"].body_frame(), RotationMatrix(), model.plant.world_frame(),
                                X0.rotation(), 0.01)
    fixed = model.held_fixed() | np.isin(np.arange(q0.size), model.arm_indices("right"))
    ik.get_mutable_prog().AddBoundingBoxConstraint(q0[fixed], q0[fixed], ik.q()[fixed])
    ik.get_mutable_prog().AddQuadraticErrorCost(np.eye(q0.size), q0, ik.q())
    result = Solve(ik.prog(), q0)
    assert result.is_success()
    q_exit = result.GetSolution(ik.q())
    q_arms = model.arm_q(q0)
    q_goal = model.full_q({"left": q_arms["left"] + [0.3, 0.1, 0.0, 0.1, 0.0, 0.0, 0.0], "right": q_arms["right"]}, q0)
    params = JointSpaceParams(control_points=5, velocity_scale=0.5, max_acceleration=2.0)
    plan = plan_from_exit(model, q0, q_exit, q_goal, params, np.random.default_rng(0))
    assert plan.solved
    trajectory = plan.path.trajectory
    values = np.array([trajectory.value(t).ravel() for t in np.linspace(0.0, trajectory.end_time(), 400)])
    passes = np.abs(values - q_exit).max(axis=1)
    k = int(np.argmin(passes))
    assert passes[k] < 1e-4  # the joined path stands at the exit between its legs (at rest: the samples near it)
    np.testing.assert_allclose(values[-1], q_goal, atol=1e-6)
    p_first = np.array([model.gripper_poses(q)["left"].translation() for q in values[:k + 1]])
    assert np.linalg.norm(p_first[:, :2] - X0.translation()[:2], axis=1).max() < 0.01
    assert p_first[-1, 2] - X0.translation()[2] == pytest.approx(0.1, abs=1e-3)
    assert validate(model, trajectory, params.validate_step_rad) >= params.margin_m - params.tolerance_m


def test_the_goal_search_starts_from_the_guesses_it_is_given(side_by_side, monkeypatch):
    """``plan_swap``'s goal searches start from the nominal goal, the start, then its ``guesses``
    (the scheduler gives the goals its earlier moves of the kind found)."""
    import bimanual.planning.joint_space as joint_space

    seen = []

    def no_goal(model, goals, q_seed, params, rng, guesses=(), avoid=(), avoid_rad=0.0):
        seen.append(guesses)
        return None

    monkeypatch.setattr(joint_space, "goal_configuration", no_goal)
    q0 = side_by_side.plant.GetDefaultPositions()
    earlier = q0 + 0.1
    plan = joint_space.plan_swap(side_by_side, q0, q0, JointSpaceParams(), np.random.default_rng(0),
                                 missed={"left": side_by_side.gripper_poses(q0)["left"]}, guesses=(earlier,))
    assert not plan.solved and len(seen) == 2  # the goal search, then the roomier one
    for guesses in seen:
        assert len(guesses) == 2 and guesses[0] is q0 and guesses[1] is earlier


def test_a_path_moved_to_new_ends_starts_and_ends_there_at_rest():
    from bimanual.planning.joint_space import moved_to

    basis = BsplineBasis(4, 5, initial_parameter_value=0.0, final_parameter_value=2.0)
    points = [np.array([[0.0], [0.0]]), np.array([[0.0], [0.0]]), np.array([[0.5], [1.0]]),
              np.array([[1.0], [1.0]]), np.array([[1.0], [1.0]])]
    path = BsplineTrajectory(basis, points)
    q_start, q_goal = np.array([0.1, -0.1]), np.array([1.2, 0.9])
    moved = moved_to(path, q_start, q_goal)
    assert moved.end_time() == path.end_time()
    np.testing.assert_allclose(moved.value(0.0).ravel(), q_start, atol=1e-12)
    np.testing.assert_allclose(moved.value(2.0).ravel(), q_goal, atol=1e-12)
    for t in (0.0, 2.0):
        np.testing.assert_allclose(moved.EvalDerivative(t, 1).ravel(), 0.0, atol=1e-12)
    np.testing.assert_allclose(moved.control_points()[2].ravel(), [0.5 + 0.5 * 0.1 + 0.5 * 0.2, 1.0 - 0.05 - 0.05])


def test_shortfall_is_the_mean_depth_below_the_margin():
    from bimanual.planning.joint_space import shortfall

    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    assert shortfall(t, np.full(5, 0.03), 0.02) == 0.0
    assert shortfall(t, np.array([0.01, 0.02, 0.02, 0.02, 0.01]), 0.02) == pytest.approx(0.01 / 4)  # the trapezoids at the ends
    assert shortfall(t, np.array([0.01, 0.0, 0.02, 0.02, 0.01]), 0.02) > shortfall(t, np.array([0.01, 0.02, 0.02, 0.02, 0.01]), 0.02)


def test_a_swap_near_an_earlier_one_starts_from_its_path(side_by_side):
    """The survey-to-drop-off swap side by side (each arm's own IK drives the links together),
    planned once; its path, moved to the ends of a swap from a start beside it, starts that swap's
    solve: the path keeps the margin in fewer solves than from the shortest free path."""
    from bimanual.planning.joint_space import plan_joint_space, plan_swap

    joints = _survey_and_drop_joints()
    q_start = side_by_side.full_q({arm: q[0] for arm, q in joints.items()})
    params = JointSpaceParams(control_points=5)
    first = plan_swap(side_by_side, q_start, side_by_side.full_q({arm: q[1] for arm, q in joints.items()}), params,
                      np.random.default_rng(0))
    assert first.solved and first.path.rounds >= 1
    nudge = np.array([0.05, -0.03, 0.0, 0.04, 0.0, -0.03, 0.0])
    q_next = side_by_side.full_q({arm: q[0] + nudge for arm, q in joints.items()})
    alone = plan_joint_space(side_by_side, q_next, first.q_goal, params)
    guided = plan_joint_space(side_by_side, q_next, first.q_goal, params, prior=first.path.trajectory)
    assert guided.solved and guided.min_distance_m >= params.margin_m - params.tolerance_m
    assert guided.from_prior and not alone.from_prior and guided.rounds < alone.rounds
    np.testing.assert_allclose(guided.trajectory.value(0.0).ravel(), q_next, atol=1e-3)

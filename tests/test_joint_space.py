"""The joint-space planner for both arms (bimanual.planning.joint_space)."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.trajectories import PiecewisePolynomial

from bimanual.planning.joint_space import (
    BimanualModel,
    GoalRegion,
    JointSpaceParams,
    _dips,
    clearance_profile,
    plan_joint_space,
    validate,
)
from bimanual.station.scenario import load_scenario, with_arm_bases

SIDE_BY_SIDE = {"left": ([0.0, 0.3, 0.0], 0.0), "right": ([0.0, -0.3, 0.0], 0.0)}


@pytest.fixture(scope="module")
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


def test_a_held_ball_brings_the_other_arm_closer():
    scenario = with_arm_bases(load_scenario("crossing"), SIDE_BY_SIDE)
    bare, holding = BimanualModel(scenario), BimanualModel(scenario, held_radius_m=0.05)
    q = bare.plant.GetDefaultPositions()

    def nearest_to_gripper(model: BimanualModel) -> float:
        clearance = model.checker.CalcRobotClearance(q, 2.0)
        pair = {model.grippers["left"].index(), model.plant.GetBodyByName("floor").index()}
        return min(d for r, o, d in zip(clearance.robot_indices(), clearance.other_indices(), clearance.distances())
                   if {r, o} == pair)

    assert nearest_to_gripper(holding) < nearest_to_gripper(bare) - 0.01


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


def test_goal_region_rejects_an_empty_box():
    with pytest.raises(ValueError, match="lower"):
        GoalRegion(RigidTransform(), (0.1, 0.0, 0.0), (0.0, 0.0, 0.0))


@pytest.mark.slow
def test_side_by_side_swap_is_planned_with_the_arms_kept_apart(side_by_side):
    from bimanual.designs.single.layout import layout_for
    from bimanual.designs.single.params import SingleParams
    from bimanual.planning.joint_space import plan_swap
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

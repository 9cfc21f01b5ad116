"""Design single_joint (bimanual.designs.single_joint) and task crossing_side_by_side."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource
from pydrake.math import BsplineBasis, RigidTransform
from pydrake.trajectories import BsplineTrajectory

from bimanual.designs.registry import get_design
from bimanual.designs.single_joint.command import JointCommandSelector
from bimanual.designs.single_joint.executed import ExecutedCheck, ExecutedSwap
from bimanual.designs.single_joint.params import EMPTY_PLANNING, JOINT_PLANNING, SingleJointParams
from bimanual.designs.single_joint.plans import ArmKinematics, JointPathPlan, arm_path_plans, hold_joints, standing_still
from bimanual.designs.single_joint.scheduler import start_margin
from bimanual.designs.single.params import SingleParams
from bimanual.evaluation.compare import comparison_matrix
from bimanual.evaluation.tasks import get_task
from bimanual.planning.joint_space import BimanualModel, JointSpaceParams
from bimanual.skills.motion import arm_controller_plant
from bimanual.skills.trajectories import WSG_CLOSED, WSG_OPEN, Move, plan_moves, raised
from bimanual.station.builder import base_pose, make_station, station_plant
from bimanual.station.scenario import load_scenario, with_arm_bases

SIDE_BY_SIDE = {"left": ([0.0, 0.3, 0.0], 0.0), "right": ([0.0, -0.3, 0.0], 0.0)}


@pytest.fixture(scope="session")
def scenario():
    return load_scenario(get_task("crossing_side_by_side").scenario)


@pytest.fixture(scope="session")
def model(scenario) -> BimanualModel:
    return BimanualModel(scenario)


@pytest.fixture(scope="session")
def kinematics(scenario) -> dict[str, ArmKinematics]:
    station = make_station(scenario)
    return {arm: ArmKinematics(arm_controller_plant(station, scenario, arm)) for arm in scenario.arms}


def _path(model: BimanualModel, q_from: dict, q_to: dict, duration: float = 2.0) -> BsplineTrajectory:
    """A straight joint-space path between two positions of both arms, as a cubic B-spline."""
    a, b = model.full_q(q_from), model.full_q(q_to)
    basis = BsplineBasis(4, 6, initial_parameter_value=0.0, final_parameter_value=duration)
    return BsplineTrajectory(basis, [(a + (b - a) * s).reshape(-1, 1) for s in np.linspace(0, 1, 6)])


def test_the_task_s_scenario_places_the_bases_as_with_arm_bases_does(scenario):
    moved = with_arm_bases(load_scenario("crossing"), SIDE_BY_SIDE)
    file_plant, moved_plant = station_plant(make_station(scenario)), station_plant(make_station(moved))
    for arm in scenario.arms:
        X_file, X_moved = base_pose(file_plant, scenario.arms[arm]), base_pose(moved_plant, moved.arms[arm])
        assert X_file.IsNearlyEqualTo(X_moved, 1e-12), arm
    assert scenario.name == "crossing_side_by_side" and set(scenario.regions) == set(moved.regions)
    task = get_task("crossing_side_by_side")
    assert task.time_limit_s == get_task("crossing").time_limit_s
    assert task.start_regions == get_task("crossing").start_regions


def test_the_new_cells_are_in_the_comparison():
    cells = {(c.design, c.task): c for c in comparison_matrix()}
    for key in (("single_joint", "crossing"), ("single_joint", "crossing_side_by_side"),
                ("single", "crossing_side_by_side")):
        assert cells[key].attempted, key
    assert not cells[("single_joint", "shared_bin")].attempted
    assert get_design("single_joint").cannot["handover"] == get_design("single").cannot["handover"]


def test_params_keep_the_together_schedule():
    assert SingleJointParams().single.schedule == "together"
    with pytest.raises(ValueError, match="single.schedule='checked'; expected 'together'"):
        SingleJointParams(single=SingleParams())
    with pytest.raises(ValueError, match="velocity_scale must be in \\(0, 1\\], got 0.0"):
        JointSpaceParams(velocity_scale=0.0)


def test_a_move_with_nothing_in_the_grippers_is_planned_at_full_speed():
    params = SingleJointParams()
    assert params.planning(holding=True) is params.joint and params.joint.velocity_scale == 0.5
    empty = params.planning(holding=False)
    assert empty is params.joint_empty and empty.velocity_scale == 1.0 and empty.max_acceleration > params.joint.max_acceleration
    assert dc.replace(EMPTY_PLANNING, velocity_scale=0.5, max_acceleration=2.0) == JOINT_PLANNING  # only the rates differ


@pytest.mark.parametrize("use_planned, expected", [(True, 2.0), (False, 1.0)])
def test_the_selector_passes_the_planned_joints_only_while_a_path_runs(use_planned, expected):
    builder = DiagramBuilder()
    selector = builder.AddSystem(JointCommandSelector(7))
    builder.Connect(builder.AddSystem(ConstantVectorSource(np.ones(7))).get_output_port(),
                    selector.GetInputPort("diff_ik.joint_positions"))
    builder.Connect(builder.AddSystem(ConstantVectorSource(np.full(7, 2.0))).get_output_port(),
                    selector.GetInputPort("planned.joint_positions"))
    builder.Connect(builder.AddSystem(ConstantValueSource(AbstractValue.Make(use_planned))).get_output_port(),
                    selector.GetInputPort("use_planned"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    value = selector.GetOutputPort("iiwa.position").Eval(selector.GetMyContextFromRoot(context))
    assert value == pytest.approx(np.full(7, expected))


def test_a_close_start_lowers_the_margin_to_what_the_arms_have():
    params = JointSpaceParams()
    assert start_margin(params, 0.1) is params
    assert start_margin(params, params.margin_m + params.tolerance_m) is params
    assert start_margin(params, 0.02).margin_m == pytest.approx(0.02 - params.tolerance_m)
    assert start_margin(params, 0.0).margin_m == pytest.approx(0.005)  # the floor


@pytest.mark.parametrize("start_m", [0.0, 0.003, 0.005, 0.006, 0.008, 0.01, 0.012, 0.015, 0.02, 0.024])
def test_a_close_start_is_never_accepted_below_the_floor(start_m):
    params, floor = JointSpaceParams(), 0.005
    close = start_margin(params, start_m, floor)
    accepted_at = close.margin_m - close.tolerance_m
    assert accepted_at >= floor - 1e-12 and close.tolerance_m >= 0.0
    if start_m >= floor:  # the start itself is acceptable: a path that keeps its distance is taken
        assert accepted_at <= start_m + 1e-12


def test_arm_plans_follow_the_path_and_hold_its_end(model, kinematics):
    q0 = {arm: np.array([0.0, 0.3, 0.0, -1.4, 0.0, 1.2, 0.0]) for arm in model.arms}
    q1 = {arm: q + np.array([0.4, 0.1, 0.0, 0.2, 0.0, -0.1, 0.3]) for arm, q in q0.items()}
    path = _path(model, q0, q1)
    indices = {arm: model.arm_indices(arm) for arm in model.arms}
    plans = arm_path_plans(path, 5.0, indices, kinematics, {"left": WSG_CLOSED, "right": WSG_OPEN}, "carry", 11)
    for arm, plan in plans.items():
        assert plan.times[0] == 5.0 and plan.end_time == pytest.approx(7.0)
        assert plan.q_at(4.0) == pytest.approx(q0[arm]) and plan.q_at(9.0) == pytest.approx(q1[arm])
        assert plan.pose_at(6.0).IsNearlyEqualTo(kinematics[arm](plan.q_at(6.0)), 1e-12)
        assert plan.poses[-1].IsNearlyEqualTo(kinematics[arm](q1[arm]), 1e-9)
    assert plans["left"].opening_at(6.0) == WSG_CLOSED and plans["right"].opening_at(6.0) == WSG_OPEN
    X_end = plans["left"].poses[-1]
    release = plan_moves(X_end, WSG_CLOSED, 7.0, [Move("open", X_end, WSG_OPEN, hold=1.0)])
    assert standing_still(release, X_end)
    moved = plan_moves(X_end, WSG_CLOSED, 7.0, [Move("up", raised(X_end, X_end.translation()[2] + 0.05), WSG_CLOSED)])
    assert not standing_still(moved, X_end)
    hold = hold_joints(plans["left"], release)
    assert isinstance(hold, JointPathPlan) and hold.end_time == release.end_time
    for t in (7.0, 7.5, release.end_time + 1.0):
        assert hold.q_at(t) == pytest.approx(q1["left"])
    assert hold.opening_at(release.end_time) == WSG_OPEN


def test_the_executed_check_bounds_the_distance_by_the_tracking_errors(model, kinematics):
    q0 = {arm: np.array([0.0, 0.3, 0.0, -1.4, 0.0, 1.2, 0.0]) for arm in model.arms}
    q1 = {arm: q + 0.2 for arm, q in q0.items()}
    path = _path(model, q0, q1)
    indices = {arm: model.arm_indices(arm) for arm in model.arms}
    plans = arm_path_plans(path, 0.0, indices, kinematics, {arm: WSG_OPEN for arm in model.arms}, "return", 5)
    check = ExecutedCheck(settle_s=0.5)
    record = {}
    check.start(record, model, plans, planned_min_m=0.05)
    check.sample(1.0, {arm: plans[arm].q_at(1.0) for arm in model.arms}, plans)  # on the path: no error
    off = {arm: plans[arm].q_at(1.5) + (0.02 if arm == "left" else 0.0) for arm in model.arms}
    check.sample(1.5, off, {arm: dc.replace(plan) for arm, plan in plans.items()})  # copies are the same path
    check.sample(3.0, off, plans)  # after the settling time: finished
    assert len(check.swaps) == 1 and record["executed"] is check.swaps[0]
    entry = record["executed"]
    assert entry["samples"] == 2
    assert entry["tracking_error_m"]["right"] == 0.0 and entry["tracking_error_m"]["left"] > 0.0
    assert entry["bound_m"] == pytest.approx(0.05 - min(0.01, entry["tracking_error_m"]["left"]), abs=1e-4)
    assert entry["min_distance_m"] == pytest.approx(min(model.distance(model.full_q(q), 0.1) for q in (
        {arm: plans[arm].q_at(1.0) for arm in model.arms}, off)), abs=1e-4)
    swap = ExecutedSwap({}, model, plans, planned_min_m=0.05, until_s=1.0, min_distance_m=0.01,
                        tracking_m={"left": 0.004, "right": 0.004})
    assert swap.finish()["ok"] is False  # 0.01 m < 0.05 - 0.008 m


@pytest.mark.parametrize("planned, tracking, executed, bound, within, ok", [
    (0.02, (0.002, 0.001), 0.0175, 0.017, True, True),    # the measured error subtracted
    (0.02, (0.04, 0.02), 0.0105, 0.01, False, True),      # tracked badly: held to the plan less the allowance
    (0.02, (0.04, 0.02), 0.005, 0.01, False, False),      # which a vacuous bound (-0.04 m) would have passed
    (0.006, (0.004, 0.003), 0.001, 0.002, True, False),   # never below the floor
])
def test_the_executed_bound_subtracts_at_most_the_allowance_and_keeps_the_floor(planned, tracking, executed, bound,
                                                                              within, ok):
    swap = ExecutedSwap({}, None, {}, planned_min_m=planned, until_s=1.0, allowance_m=0.01, floor_m=0.002,
                        min_distance_m=executed, tracking_m=dict(zip(("left", "right"), tracking)))
    entry = swap.finish()
    assert entry["bound_m"] == pytest.approx(bound) and entry["tracked_within_allowance"] is within
    assert entry["ok"] is ok
    with pytest.raises(ValueError, match="allowance_m"):
        ExecutedCheck(settle_s=0.5, allowance_m=-0.01)


@pytest.mark.slow
def test_a_side_by_side_swap_runs_both_arms_at_once_and_keeps_its_margin():
    from bimanual.evaluation.runner import build_trial

    trial = build_trial("single_joint", "crossing_side_by_side", 0)
    trial.simulate(12.0)  # picks, the first swap (both carry at once) and the releases
    controller = trial.controllers.controller
    controller.executed.finish()
    swaps = [p for p in controller.log.plans if "joint_space" in p]
    assert swaps and swaps[0]["kind"] == "carry" and sorted(swaps[0]["moving"]) == ["left", "right"]
    assert controller.failure is None and not controller.scheduler.failed
    first = swaps[0]
    assert first["joint_space"]["min_distance_m"] >= first["joint_space"]["margin_m"] - JointSpaceParams().tolerance_m
    executed = first["executed"]
    assert executed["samples"] > 10 and executed["ok"]
    tracking = sum(executed["tracking_error_m"].values())
    assert trial.monitor.log.arm_contacts() == 0
    assert trial.monitor.log.min_arm_distance() >= first["joint_space"]["margin_m"] - JointSpaceParams().tolerance_m - tracking
    notes = trial.controllers.stats().notes["joint_space"]
    assert notes["swaps"] >= 1 and notes["executed_ok"] and len(notes["planning_s"]) >= 1


def test_side_by_side_deliveries_land_apart_from_the_objects_still_to_be_picked(scenario):
    from bimanual.designs.single.layout import layout_for

    layout = layout_for(make_station(scenario), scenario, dc.replace(SingleJointParams().single, schedule="checked"))
    start = get_task("crossing_side_by_side").start_placement(scenario)
    for arm in layout.order:
        destination = layout.destination[arm]
        owner_start = start[destination.name]  # the start region is in the bin's frame (the task checks it)
        p_WS = destination.X_WR.multiply(np.asarray(owner_start.center, dtype=float))
        half_W = 0.5 * np.abs(destination.X_WR.rotation().matrix()) @ np.asarray(owner_start.size, dtype=float)
        assert p_WS[0] - half_W[0] == pytest.approx(0.55)  # the half of the bin away from the bases
        for X in layout.drop_spots(arm):  # the horizontal gap between each drop-off and the owner's start box
            gap = np.maximum(np.abs(X.translation() - p_WS)[:2] - half_W[:2], 0.0)
            assert np.linalg.norm(gap) >= 0.07, (arm, X.translation())


def test_the_picker_keeps_the_grasped_object_s_box_in_the_gripper_frame():
    from pydrake.math import RigidTransform, RollPitchYaw

    from bimanual.designs.single_joint.holding import held_box

    X_WG = RigidTransform(RollPitchYaw(np.pi / 2, 0.0, 0.3), [0.5, -0.2, 0.3])
    p_GO = np.array([[-0.04, 0.06, -0.1], [0.04, 0.18, 0.1], [0.0, 0.1, 0.0]])  # a box longer than a 5 cm ball
    box = held_box(X_WG, X_WG.multiply(p_GO.T).T, 0.01, np.array([0.0, 0.1, 0.0]))
    assert box.center_G == pytest.approx((0.0, 0.12, 0.0), abs=1e-9)
    assert box.size == pytest.approx((0.1, 0.14, 0.22), abs=1e-9) and not box.ball



def test_a_return_s_goal_is_sought_from_where_its_carry_left_and_a_park_s_from_home():
    """Differential IK keeps the elbow posture an arm's picks start from: a return is sought near
    the joints its carry left from (not the drop-off's), a park near the home joints, a carry near now."""
    from bimanual.designs.single.modes import Mode, SingleArmMemory
    from bimanual.designs.single_joint.scheduler import JointSpaceScheduler

    scheduler = JointSpaceScheduler.__new__(JointSpaceScheduler)  # only the goal seeds' state
    scheduler._home, scheduler._carried_from = {"left": np.zeros(7), "right": np.zeros(7)}, {}
    memories = {"left": SingleArmMemory(mode=Mode.WAIT_CARRY), "right": SingleArmMemory(mode=Mode.DONE)}
    lifted, dropped = {"left": np.full(7, 0.3), "right": np.zeros(7)}, {"left": np.full(7, -0.8), "right": np.zeros(7)}
    np.testing.assert_array_equal(scheduler._goal_seed("left", {"left": Mode.CARRY}, memories, lifted), lifted["left"])
    memories["left"] = SingleArmMemory(mode=Mode.WAIT_RETURN)
    np.testing.assert_array_equal(scheduler._goal_seed("left", {"left": Mode.RETURN}, memories, dropped), lifted["left"])
    np.testing.assert_array_equal(scheduler._goal_seed("right", {"left": Mode.RETURN}, memories, {"right": np.ones(7)}),
                                  np.zeros(7))  # the done arm parks: home


def test_a_pick_that_would_drive_an_arm_into_the_other_is_not_admitted(scenario, model):
    """The pick check predicts the joints along a gripper plan and measures them against the other
    arm: the right gripper led onto the left arm's elbow comes into it; led outward it keeps its room."""
    from bimanual.designs.single_joint.params import PickCheckParams
    from bimanual.designs.single_joint.pick_check import admits, least_distance, predicted_joints

    station = make_station(scenario)
    plant = station_plant(station)
    q = {arm: plant.GetDefaultPositions(plant.GetModelInstanceByName(scenario.arms[arm].iiwa)) for arm in scenario.arms}
    right = arm_controller_plant(station, scenario, "right")
    X_right = ArmKinematics(right)(q["right"])
    params = PickCheckParams()
    start = least_distance(model, "right", [q["right"]], "left", [q["left"]], {})
    assert start > 0.1

    def least_along(p_WG):
        X_to = RigidTransform(X_right.rotation(), p_WG)
        plan = plan_moves(X_right, WSG_OPEN, 0.0, [Move("above", X_to, WSG_OPEN)])
        joints = predicted_joints(right, plan, q["right"], 0.0, params.step_s, q["right"])
        assert len(joints) > 2 and np.abs(joints[-1] - q["right"]).max() > 0.05
        return least_distance(model, "right", joints, "left", [q["left"]], {})

    into = least_along(model.body_origins(model.full_q(q))["left"][4])  # iiwa_link_4's origin, at the elbow
    outward = least_along(X_right.translation() + [0.05, -0.15, -0.05])
    assert into < 0.0 and not admits(into, start, params)
    assert outward > params.clearance_m and admits(outward, start, params)
    assert model.held == {}  # the check leaves the model's held objects as they were


def test_a_pick_that_starts_close_may_not_come_closer_than_its_slack():
    from bimanual.designs.single_joint.params import PickCheckParams
    from bimanual.designs.single_joint.pick_check import admits

    params = PickCheckParams(clearance_m=0.015, start_slack_m=0.003)
    assert admits(0.015, 0.2, params) and not admits(0.0149, 0.2, params)
    assert admits(0.0071, 0.01, params) and not admits(0.0069, 0.01, params)
    with pytest.raises(ValueError, match="step_s must be > 0"):
        PickCheckParams(step_s=0.0)


def _joint_pick_below_the_right_gripper(scenario, model):
    """Both arms at their default joints; the right arm's pick of a grasp 30 cm below and beside its
    gripper, planned in joint space. Returns ({arm: joints}, the pick's key frames, the plan)."""
    from bimanual.designs.single.picking import grasp_plan
    from bimanual.designs.single_joint.params import JOINT_PLANNING
    from bimanual.designs.single_joint.pick_check import plan_joint_pick

    station = make_station(scenario)
    plant = station_plant(station)
    q = {arm: plant.GetDefaultPositions(plant.GetModelInstanceByName(scenario.arms[arm].iiwa)) for arm in scenario.arms}
    right = arm_controller_plant(station, scenario, "right")
    forward = ArmKinematics(right)
    X_now = forward(q["right"])
    pick = grasp_plan(X_now, RigidTransform(X_now.rotation(), X_now.translation() + [0.1, -0.05, -0.3]), 1.0,
                      SingleParams())
    plan, why = plan_joint_pick(model, JOINT_PLANNING, right, forward, "right", q, pick, 1.0,
                                SingleJointParams().pick_check.descent_step_s, 0.005, q["right"])
    assert plan is not None, why
    return q, pick, plan


def test_a_pick_planned_in_joint_space_reaches_above_the_grasp_and_descends_onto_it(scenario, model):
    """``plan_joint_pick``: one joint path from the joints now, through the pose above the grasp, down
    to the grasp, the fingers closing at the end; the other arm's distance kept along it."""
    from bimanual.designs.single_joint.params import JOINT_PLANNING

    q, pick, plan = _joint_pick_below_the_right_gripper(scenario, model)
    assert plan.labels == ["start", "above", "pre_grasp", "grasp", "close"]
    np.testing.assert_allclose(plan.q_at(1.0), q["right"], atol=1e-9)
    for label in ("above", "grasp"):
        X = plan.pose_at(plan.time(label))
        assert np.linalg.norm(X.translation() - pick.pose(label).translation()) < 5e-3, label
    assert plan.opening_at(plan.end_time) == WSG_CLOSED and plan.opening_at(plan.time("grasp")) == WSG_OPEN
    distances = [model.arm_distance(model.full_q({**q, "right": plan.q_at(t)}))
                 for t in np.linspace(1.0, plan.end_time, 40)]
    assert min(distances) >= JOINT_PLANNING.margin_m - JOINT_PLANNING.tolerance_m


def test_a_joint_space_pick_is_checked_as_executed_on_the_arms_alone(scenario, model):
    """A joint-space pick's executed check: the arms' distance at the measured joints against the
    pick's validated distance, the standing arm's error measured from where it stood."""
    from bimanual.designs.single_joint.params import JOINT_PLANNING

    q, pick, plan = _joint_pick_below_the_right_gripper(scenario, model)
    times = np.linspace(1.0, plan.end_time, 30)
    distances = [model.arm_distance(model.full_q({**q, "right": plan.q_at(t)}), up_to=0.1) for t in times]
    assert JOINT_PLANNING.margin_m - JOINT_PLANNING.tolerance_m <= plan.validated_m <= min(distances) + 1e-3
    for stray, ok in ((0.0, True), (0.3, None)):
        check, record = ExecutedCheck(settle_s=0.5), {"arm": "right"}
        check.start(record, model, {"right": plan}, plan.validated_m, arms_only=True, standing=("left",))
        for k, t in enumerate(times):
            left = q["left"] + (np.r_[stray, np.zeros(6)] if k > 0 else 0.0)
            check.sample(t, {"right": plan.q_at(t), "left": left}, {"right": plan, "left": None})
        check.finish()
        entry = record["executed"]
        assert entry is check.swaps[-1] and entry["samples"] == len(times)
        if ok:
            assert entry["ok"] and entry["tracking_error_m"] == {"right": 0.0, "left": 0.0}
            assert entry["min_distance_m"] == pytest.approx(min(distances), abs=1e-4)
        else:
            assert entry["tracking_error_m"]["left"] > 0.05

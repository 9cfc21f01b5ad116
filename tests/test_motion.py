"""End-effector control: both arms track world-frame gripper poses at once; reachability."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from bimanual.skills.motion import (
    PoseTrajectorySource,
    UnreachableError,
    add_gripper_trajectory_source,
    add_pose_controller,
    add_pose_trajectory_source,
    arm_controller_plant,
    check_reachable,
    gripper_frame,
    gripper_pose,
    joint_path_poses,
    pose_error,
)
from bimanual.station.scenario import load_scenario
from bimanual.station.builder import connect_constant_commands, default_commands, make_station, region_pose, station_plant
from bimanual.skills.trajectories import (
    PICK_PLACE_LABELS,
    SMOOTH_PEAK_SPEED,
    WSG_CLOSED,
    WSG_OPEN,
    Move,
    gripper_trajectory,
    pick_and_place,
    plan_moves,
    pose_trajectory,
    segment_duration,
)

# Gripper frame G: fingers close along G_x, approach along +G_y.
R_DOWN = RotationMatrix(np.column_stack([[0, 1, 0], [0, 0, -1], [-1, 0, 0]]))  # G_y = -W_z, G_x = W_y
SIDE = {"left": 1.0, "right": -1.0}  # which side of the world's xz-plane the arm stands on
HOLD = 0.7  # s: the targets are held this long after the trajectory ends


def _targets(scenario, plant, context, arm_name: str) -> list[RigidTransform]:
    """Key frames of one arm: now, above its own bin, then its next work pose.

    handover: the hand-over zone, on the arm's own side, approaching toward the other arm.
    crossing: down into its own bin (pre-grasp height), the wrist turned a quarter turn.
    """
    arm, side = scenario.arms[arm_name], SIDE[arm_name]
    bin_region = scenario.regions[f"bin_{arm_name}"]
    p_WBin = region_pose(plant, context, bin_region).multiply(np.asarray(bin_region.center))
    above_bin = RigidTransform(R_DOWN, p_WBin + [0, 0, 0.3])
    if "handover_zone" in scenario.regions:
        zone = scenario.regions["handover_zone"]
        p_WZ = region_pose(plant, context, zone).multiply(np.asarray(zone.center))
        R_toward_other = RotationMatrix.MakeZRotation(np.pi if side > 0 else 0.0)  # G_y = -side * W_y
        work = RigidTransform(R_toward_other, p_WZ + [0, side * 0.15, 0])
    else:
        work = RigidTransform(R_DOWN @ RotationMatrix.MakeYRotation(np.pi / 2), p_WBin + [0, 0, 0.12])
    return [gripper_pose(plant, context, arm), above_bin, work]


def _timed(poses: list[RigidTransform]) -> list[float]:
    times = [0.0]
    for X_A, X_B in zip(poses, poses[1:]):
        times.append(times[-1] + segment_duration(X_A, X_B))
    return times


def _run_both_arms(scenario_name: str) -> dict:
    """Simulates both arms tracking their targets at the same time; returns measurements."""
    scenario = load_scenario(scenario_name)
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scenario))
    plant = station_plant(station)
    default_context = plant.CreateDefaultContext()
    controllers, trajectories, reach = {}, {}, {}
    for arm_name in scenario.arms:  # one implementation, instantiated per arm
        poses = _targets(scenario, plant, default_context, arm_name)
        trajectories[arm_name] = pose_trajectory(_timed(poses), poses)
        controllers[arm_name] = add_pose_controller(builder, station, scenario, arm_name)
        add_pose_trajectory_source(builder, controllers[arm_name], trajectories[arm_name])
        opening = gripper_trajectory([0.0, 1.0], [0.05, WSG_OPEN])
        add_gripper_trajectory_source(builder, station, scenario, arm_name, opening)
        q0 = plant.GetDefaultPositions(plant.GetModelInstanceByName(scenario.arms[arm_name].iiwa))
        reach[arm_name] = [check_reachable(controllers[arm_name].controller_plant(), X, q0) for X in poses[1:]]
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.Initialize()
    root = simulator.get_context()
    plant_context = plant.GetMyContextFromRoot(root)
    end = max(trajectory.end_time() for trajectory in trajectories.values()) + HOLD
    separation, moved_together = np.inf, False
    for t in np.arange(0.1, end + 1e-9, 0.1):
        simulator.AdvanceTo(min(t, end))
        p = {name: gripper_pose(plant, plant_context, arm).translation() for name, arm in scenario.arms.items()}
        separation = min(separation, np.linalg.norm(p["left"] - p["right"]))
        moved = [np.linalg.norm(p[n] - trajectories[n].GetPose(0).translation()) > 0.1 for n in p]
        moved_together |= all(moved) and t < min(tr.end_time() for tr in trajectories.values())
    simulator.AdvanceTo(end)
    result = {"reach": reach, "separation": separation, "moved_together": moved_together}
    for name, arm in scenario.arms.items():
        X_WG = gripper_pose(plant, plant_context, arm)  # the station plant's gripper frame `body`
        controller_context = controllers[name].GetMyContextFromRoot(root)
        result[name] = {
            "error": pose_error(trajectories[name].GetPose(end), X_WG),
            "tracking_ok": controllers[name].GetOutputPort("tracking_ok").Eval(controller_context),
            "opening": station.GetOutputPort(f"{arm.wsg}.state_measured").Eval(station.GetMyContextFromRoot(root))[0],
        }
    return result


@pytest.fixture(scope="session", params=["handover", "crossing"])
def both_arms(request):
    return request.param, _run_both_arms(request.param)


def test_targets_are_reachable(both_arms):
    name, result = both_arms
    for arm_name, checks in result["reach"].items():
        assert all(checks), f"{name}/{arm_name}: " + "; ".join(c.describe() for c in checks)


@pytest.mark.parametrize("arm_name", ["left", "right"])
def test_both_arms_track_world_pose_trajectories(both_arms, arm_name):
    name, result = both_arms
    position, angle = result[arm_name]["error"]
    assert position < 5e-3, f"{name}/{arm_name}: final position error {1e3 * position:.2f} mm"
    assert angle < 0.05, f"{name}/{arm_name}: final orientation error {angle:.4f} rad"
    assert result[arm_name]["tracking_ok"]
    assert abs(result[arm_name]["opening"] - WSG_OPEN) < 5e-3  # the gripper followed its trajectory too


def test_arms_move_at_once_and_stay_apart(both_arms):
    name, result = both_arms
    assert result["moved_together"], f"{name}: the arms did not move at the same time"
    assert result["separation"] > 0.25, f"{name}: grippers came within {result['separation']:.3f} m"


def test_unreachable_target_is_reported_ahead_and_at_run_time():
    scenario = load_scenario("handover")
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scenario))
    plant = station_plant(station)
    arm = scenario.arms["left"]
    X_WG_now = gripper_pose(plant, plant.CreateDefaultContext(), arm)
    X_WG_far = RigidTransform(X_WG_now.rotation(), X_WG_now.translation() + [2.0, 0, 0])  # 2 m away
    controller = add_pose_controller(builder, station, scenario, "left")
    q0 = plant.GetDefaultPositions(plant.GetModelInstanceByName(arm.iiwa))

    result = check_reachable(controller.controller_plant(), X_WG_far, q0)
    assert not result and result.position_error > 1.0
    with pytest.raises(UnreachableError, match="UNREACHABLE"):
        check_reachable(controller.controller_plant(), X_WG_far, q0, raise_if_unreachable=True)
    assert check_reachable(controller.controller_plant(), X_WG_now, q0)

    add_pose_trajectory_source(builder, controller, pose_trajectory([0.0, 0.3], [X_WG_now, X_WG_far]))
    commands = default_commands(station, scenario)
    del commands[f"{arm.iiwa}.position"]  # the controller drives it; the right arm holds still
    connect_constant_commands(builder, station, commands)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.8)
    context = controller.GetMyContextFromRoot(simulator.get_context())
    position_error, _ = controller.GetOutputPort("tracking_error").Eval(context)
    assert position_error > 1.0
    assert not controller.GetOutputPort("tracking_ok").Eval(context)


def test_pose_trajectory_source_holds_the_ends():
    X_A, X_B = RigidTransform([0.1, 0.2, 0.3]), RigidTransform(RotationMatrix.MakeZRotation(0.5), [0.4, 0.2, 0.3])
    source = PoseTrajectorySource(pose_trajectory([1.0, 2.0], [X_A, X_B]))
    context = source.CreateDefaultContext()
    for t, expected in ((0.0, X_A), (1.5, None), (5.0, X_B)):
        context.SetTime(t)
        X = source.get_output_port().Eval(context)
        if expected is None:
            np.testing.assert_allclose(X.translation(), [0.25, 0.2, 0.3], atol=1e-12)
        else:
            assert X.IsNearlyEqualTo(expected, 1e-12)


def test_trajectories_reject_bad_times():
    with pytest.raises(ValueError, match="increase"):
        pose_trajectory([0.0, 0.0], [RigidTransform(), RigidTransform()])
    with pytest.raises(ValueError, match="one time per key frame"):
        gripper_trajectory([0.0, 1.0, 2.0], [0.1, 0.0])


def test_segment_duration_is_monotonic_in_distance_and_respects_limits():
    durations = [segment_duration(RigidTransform(), RigidTransform([d, 0, 0])) for d in np.linspace(0, 1, 21)]
    assert np.all(np.diff(durations) >= 0) and durations[-1] > durations[0]
    assert durations[0] == pytest.approx(0.3)  # min_duration
    assert segment_duration(RigidTransform(), RigidTransform([0.8, 0, 0]), max_speed=0.4) == pytest.approx(2.0)
    turn = RigidTransform(RotationMatrix.MakeZRotation(1.5), [0.0, 0.0, 0.0])
    assert segment_duration(RigidTransform(), turn, max_angular_speed=1.0) == pytest.approx(1.5)


def test_pick_and_place_key_frames_and_timing():
    X_start = RigidTransform(R_DOWN, [0.45, 0.5, 0.6])
    X_grasp = RigidTransform(R_DOWN, [0.1, 1.0, 0.1])
    X_place = RigidTransform(RotationMatrix.MakeZRotation(np.pi), [0.55, 0.15, 0.45])
    max_speed, max_angular_speed = 0.4, 1.0
    plan = pick_and_place(X_start, X_grasp, X_place, t_start=1.0, max_speed=max_speed,
                          max_angular_speed=max_angular_speed)
    assert plan.labels == list(PICK_PLACE_LABELS)
    assert plan.times[0] == 1.0 and np.all(np.diff(plan.times) > 0)
    for i in range(len(plan.times) - 1):  # each linear/slerp segment moves at constant speed
        dt = plan.times[i + 1] - plan.times[i]
        distance, angle = pose_error(plan.poses[i], plan.poses[i + 1])
        assert distance / dt <= max_speed + 1e-9 and angle / dt <= max_angular_speed + 1e-9, plan.labels[i + 1]
    # Pre-grasp backs off along -G_y; the gripper closes while holding still, then lifts straight up.
    offset_G = X_grasp.inverse().multiply(plan.pose("pre_grasp").translation())
    np.testing.assert_allclose(offset_G, [0, -0.1, 0], atol=1e-12)
    assert plan.pose("close").IsNearlyEqualTo(X_grasp, 1e-12)
    assert plan.time("close") - plan.time("grasp") >= 0.5
    lift = plan.pose("lift").translation() - X_grasp.translation()
    np.testing.assert_allclose(lift, [0, 0, 0.15], atol=1e-12)
    assert plan.pose("open").IsNearlyEqualTo(X_place, 1e-12)
    assert plan.pose("retreat").IsNearlyEqualTo(plan.pose("pre_place"), 1e-12)
    openings = dict(zip(plan.labels, plan.openings))
    assert openings["grasp"] == WSG_OPEN and openings["close"] == WSG_CLOSED
    assert openings["place"] == WSG_CLOSED and openings["open"] == WSG_OPEN
    # The trajectories pass through the key frames.
    gripper = plan.gripper_trajectory()
    poses = plan.pose_trajectory()
    for t, X, opening in zip(plan.times, plan.poses, plan.openings):
        assert poses.GetPose(t).IsNearlyEqualTo(X, 1e-9)
        assert gripper.value(t)[0, 0] == pytest.approx(opening)


def test_smooth_plans_stop_at_every_key_frame_within_the_speed_limit():
    moves = [Move("a", RigidTransform([0.3, 0.0, 0.0]), 0.1), Move("b", RigidTransform([0.3, 0.2, 0.0]), 0.1)]
    linear = plan_moves(RigidTransform(), 0.1, 0.0, moves, max_speed=0.3)
    smooth = plan_moves(RigidTransform(), 0.1, 0.0, moves, max_speed=0.3, smooth=True)
    np.testing.assert_allclose(np.diff(smooth.times), SMOOTH_PEAK_SPEED * np.diff(linear.times))
    dt = 1e-3
    t = np.arange(smooth.times[0], smooth.times[-1] - dt, dt)
    p = np.array([smooth.pose_at(ti).translation() for ti in t])
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / dt
    assert speed.max() <= 0.3 * 1.001  # the peak of the minimum-jerk profile is the limit
    for key in smooth.times[1:-1]:  # at rest at each key frame (the linear plan moves on at 0.3 m/s)
        i = int(round((key - t[0]) / dt))
        assert speed[i - 1] < 0.01 and speed[i] < 0.01
    for key, X in zip(smooth.times, smooth.poses):  # and still through the key frames on time
        np.testing.assert_allclose(smooth.pose_at(key).translation(), X.translation(), atol=1e-9)


def test_joint_path_poses_follow_the_joint_space_line():
    scenario = load_scenario("handover")
    station = make_station(scenario)
    plant = arm_controller_plant(station, scenario, "right")
    q_from = np.array([0.0, 0.1, 0.0, -1.2, 0.0, 1.6, 0.0])
    q_to = np.array([1.2, 0.8, 0.2, -1.6, -1.0, 1.2, 1.4])
    poses = joint_path_poses(plant, q_from, q_to, max_step=0.15)
    assert len(poses) == int(np.ceil(1.4 / 0.15))  # the largest joint change sets the count
    context = plant.CreateDefaultContext()
    G = gripper_frame(plant)
    for k, X in enumerate(poses, start=1):
        plant.SetPositions(context, q_from + (q_to - q_from) * k / len(poses))
        np.testing.assert_allclose(X.GetAsMatrix4(), G.CalcPoseInWorld(context).GetAsMatrix4(), atol=1e-12)
    plant.SetPositions(context, q_to)
    assert pose_error(poses[-1], G.CalcPoseInWorld(context))[0] < 1e-12


def test_the_grasp_twin_with_less_joint_travel_is_taken():
    from bimanual.skills.picking import least_travel_grasp
    from bimanual.skills.grasping import flipped_grasp

    scenario = load_scenario("handover")
    station = make_station(scenario)
    plant = arm_controller_plant(station, scenario, "right")
    q = np.array([0.4, 0.6, 0.0, -1.4, 0.0, 1.0, 1.2])  # joint 7 well past the middle
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    X_now = gripper_frame(plant).CalcPoseInWorld(context)
    # a grasp a little ahead, turned 100 degrees about the approach: its twin is 80 degrees away
    X = X_now.multiply(RigidTransform(RotationMatrix.MakeYRotation(np.deg2rad(100.0)), [0.0, 0.05, 0.0]))
    X_chosen, q_pre = least_travel_grasp(plant, X, q, approach_distance=0.05)
    np.testing.assert_allclose(X_chosen.GetAsMatrix4(), flipped_grasp(X).GetAsMatrix4(), atol=1e-12)
    assert np.max(np.abs(q_pre - q)) < np.deg2rad(90.0)
    assert least_travel_grasp(plant, X, q, approach_distance=0.05, max_travel=0.2) is None

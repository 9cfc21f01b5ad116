"""Whole-path smoothing of joint plans (bimanual.planning.smoothing) and its switch in the single controller."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from bimanual.designs.single.joint_plans import plan_duration, plan_joint
from bimanual.designs.single.layout import Layout
from bimanual.designs.single.params import JointPlanParams, SingleParams
from bimanual.planning.qcqp import Geofence
from bimanual.planning.recursive_planner import JointPlan, abruptness, plan_recursive
from bimanual.planning.smoothing import SmoothingError, SmoothingParams, smooth_plan

D = 0.2
SPEED = 0.4  # m/s, the speed limit of the smoothed plans
R_WG = RollPitchYaw(np.pi / 2, 0, np.pi / 2)
P_LEFT, P_RIGHT = np.array([0.55, 0.28, 0.68]), np.array([0.55, -0.28, 0.68])
WALL = Geofence.through(0.5 * (P_LEFT + P_RIGHT), [1.0, 0.0, 0.0], margin=0.02)  # splits both bins


def pose(p, yaw: float = 0.0) -> RigidTransform:
    return RigidTransform(RollPitchYaw(np.pi / 2, 0, np.pi / 2 + yaw), np.asarray(p, dtype=float))


@pytest.fixture(scope="session")
def swap() -> JointPlan:
    """Algorithm 2's fenced bin swap, over 3 s (the distance constraint is active in the middle)."""
    return plan_recursive(pose(P_LEFT), pose(P_RIGHT, 0.5), pose(P_RIGHT, 0.3), pose(P_LEFT), 4, 1.0, 4.0, D, WALL)


@pytest.fixture(scope="session")
def smoothed(swap) -> JointPlan:
    return smooth_plan(swap, D, WALL, SPEED)


def peak_speed(plan: JointPlan) -> float:
    return max(float((np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(plan.times)).max())
               for p in plan.positions())


def test_smoothing_keeps_the_ends_the_times_and_the_orientations(swap, smoothed):
    assert len(smoothed.times) == SmoothingParams().frames
    assert smoothed.times[0] == swap.times[0] and smoothed.times[-1] == swap.times[-1]
    for before, after in ((swap.poses1, smoothed.poses1), (swap.poses2, smoothed.poses2)):
        for X_a, X_b in ((before[0], after[0]), (before[-1], after[-1])):
            np.testing.assert_allclose(X_b.GetAsMatrix4(), X_a.GetAsMatrix4(), atol=1e-9)
    traj2 = swap.trajectories()[1]
    for t, X in zip(smoothed.times, smoothed.poses2):  # the input's slerp at the new times
        np.testing.assert_allclose(X.rotation().matrix(), traj2.GetPose(t).rotation().matrix(), atol=1e-9)


def test_smoothing_meets_the_targets_on_the_swap(swap, smoothed):
    before, after = abruptness(swap), abruptness(smoothed)
    assert max(before.jerk) > 1.0  # the swap is abrupt to begin with
    assert max(after.jerk) <= max(before.jerk) / 3
    assert max(after.acceleration) <= max(before.acceleration) / 2
    assert peak_speed(swap) <= SPEED and peak_speed(smoothed) <= SPEED + 1e-6
    assert plan_duration(smoothed, SPEED, 0.8, 0.0) <= smoothed.times[-1] - smoothed.times[0] + 1e-6


def test_smoothing_keeps_the_distance_along_the_whole_path_and_the_fence(swap, smoothed):
    assert swap.min_distance() < D  # the linear path between the QCQP's key frames dips
    assert smoothed.min_distance() >= D - 1e-6  # exact, on every segment
    assert smoothed.min_distance(samples=3000) >= D - 1e-6
    p1, p2 = smoothed.positions()
    assert np.all(WALL.signed_distance(p1[1:-1]) >= WALL.margin - 1e-6)
    assert np.all(WALL.signed_distance(p2[1:-1]) <= -WALL.margin + 1e-6)


def test_an_arm_the_plan_keeps_still_stays_still():
    p_wait = np.array([0.55, 0.0, 0.68])
    times = np.linspace(0.0, 2.0, 9)
    zigzag = 0.03 * (np.arange(9) % 2)  # arm 2 passes 0.22-0.25 m from arm 1, with bumps
    p2 = np.column_stack([0.3 + zigzag, np.linspace(0.3, -0.3, 9), np.full(9, 0.68)])
    plan = JointPlan(times, [pose(p_wait)] * 9, [pose(p) for p in p2])
    moved = smooth_plan(plan, D, max_speed=SPEED)
    p1, _ = moved.positions()
    np.testing.assert_allclose(p1, np.tile(p_wait, (len(p1), 1)), atol=1e-12)
    assert moved.min_distance() >= D - 1e-6
    assert max(abruptness(moved).jerk) <= max(abruptness(plan).jerk) / 3


def test_near_ends_closer_than_d_the_bound_grows_from_their_distance():
    close = 0.12  # the start frames: closer than D
    plan = plan_recursive(pose([0.55, 0.06, 0.68]), pose([0.55, -0.06, 0.68]), pose([0.55, 0.4, 0.68]),
                          pose([0.55, -0.4, 0.68]), 3, 0.0, 2.0, D)
    moved = smooth_plan(plan, D, max_speed=SPEED)
    distances = moved.segment_min_distances()
    assert distances.min() >= close - 1e-6 and distances[len(distances) // 2:].min() >= D - 1e-6
    ramp = close + 0.9 * SPEED * (moved.times[:-1] - moved.times[0])  # the bound grows from the start's distance
    assert np.all(distances >= np.minimum(D, ramp) - 1e-6)


def test_a_detour_the_speed_limit_does_not_allow_raises():
    still = pose([0.0, 0.0, 0.7])  # arm 2 stands on arm 1's straight path, pinned by its own speed
    plan = JointPlan(np.array([0.0, 1.0]), [pose([-0.5, 0.0, 0.7]), pose([0.5, 0.0, 0.7])], [still, still])
    with pytest.raises(SmoothingError, match="smoothing"):
        smooth_plan(plan, D)


def test_a_speed_limit_that_is_not_positive_is_refused(swap):
    with pytest.raises(ValueError, match="max_speed"):
        smooth_plan(swap, D, WALL, 0.0)


@pytest.mark.parametrize("bad", [dict(frames=3), dict(iterations=0), dict(jerk_weight=-1.0), dict(tolerance=0.0)])
def test_bad_smoothing_params_are_refused(bad):
    with pytest.raises(ValueError, match="SmoothingParams"):
        SmoothingParams(**bad)


LAYOUT = Layout(order=("right", "left"), fence=WALL, p_WB={}, source={}, destination={}, survey={}, drop={},
                park={}, clearance={}, fenced=True)
SMOOTH = SingleParams(planning=dc.replace(JointPlanParams(), smooth=True))


def test_the_single_controller_smooths_its_qcqp_plans_when_asked():
    turn = 2.0  # rad, both wrists: the plan's duration is set by the angular speed limit
    starts = {"right": pose(P_LEFT), "left": pose(P_RIGHT)}
    ends = {"right": pose(P_RIGHT, turn), "left": pose(P_LEFT, turn)}
    plain = plan_joint(starts, ends, 2.0, LAYOUT, SingleParams())
    smooth = plan_joint(starts, ends, 2.0, LAYOUT, SMOOTH)
    assert len(plain.times) == 2**SMOOTH.planning.depth + 1 and len(smooth.times) == SmoothingParams().frames
    assert smooth.times[0] == plain.times[0] == 2.0 and smooth.times[-1] == pytest.approx(plain.times[-1])
    assert smooth.min_distance() >= SMOOTH.planning.d - 1e-6 and peak_speed(smooth) <= SMOOTH.planning.carry_speed + 1e-6
    assert max(abruptness(smooth).jerk) <= max(abruptness(plain).jerk) / 3


def test_a_plan_at_the_speed_limit_is_executed_unrefined():
    """The swap without turns is timed by its fastest segment: a path that keeps d between the key
    frames too is longer than the speed limit allows in that time, so the controller keeps the QCQP's."""
    starts, ends = {"right": pose(P_LEFT), "left": pose(P_RIGHT)}, {"right": pose(P_RIGHT), "left": pose(P_LEFT)}
    plain = plan_joint(starts, ends, 0.0, LAYOUT, SingleParams())
    assert peak_speed(plain) == pytest.approx(SMOOTH.planning.carry_speed)
    with pytest.raises(SmoothingError):
        smooth_plan(plain, SMOOTH.planning.d, WALL, SMOOTH.planning.carry_speed)
    kept = plan_joint(starts, ends, 0.0, LAYOUT, SMOOTH)
    np.testing.assert_allclose(np.concatenate(kept.positions()), np.concatenate(plain.positions()))

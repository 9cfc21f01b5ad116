"""Dragging an object off a wall (``skills.off_wall``) and the picking skill's use of it: on scripted
clouds beside a scripted wall, and (slow) a sugar box against a bin's wall in Drake's contact,
dragged off it by the arm and then grasped and lifted."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform

from bimanual.skills.bin_picking import BinPicker, PickingParams, PickState
from bimanual.skills.grasping import NO_ROOM, wsg_gripper_model
from bimanual.skills.off_wall import OffWallParams, box_distances, drag_plan, off_wall_move, walls_touched
from bimanual.station.geometry import Box
from tests.test_grasping import box_surface_cloud

WALL = Box(RigidTransform([0.125, 0.0, 0.1]), np.array([0.05, 0.6, 0.2]))  # inner face at x = 0.1
FLOOR = Box(RigidTransform([0.0, 0.0, -0.0075]), np.array([0.5, 0.6, 0.015]))
ANYWHERE = lambda X, q, X_now: X  # noqa: E731


def against_wall(size, gap=0.003):
    """A box lying on the floor with its +x face ``gap`` from the wall's inner face."""
    size = np.asarray(size, dtype=float)
    return box_surface_cloud(size, RigidTransform([0.1 - gap - size[0] / 2, 0.0, size[2] / 2]))


def test_box_distances_give_the_distance_and_the_way_out():
    distance, unit = box_distances(np.array([[0.05, 0.0, 0.1], [0.125, 0.0, 0.1]]), WALL)
    assert distance == pytest.approx([0.05, 0.0])
    assert unit[0] == pytest.approx([-1.0, 0.0, 0.0]) and unit[1] == pytest.approx(np.zeros(3))


def test_a_box_lying_against_a_wall_is_pressed_in_its_top_and_dragged_away():
    params = OffWallParams()
    target = against_wall([0.09, 0.176, 0.039])
    (away,) = walls_touched(target.xyzs().T, [WALL, FLOOR], params.wall_gap)  # the floor is no wall
    assert away == pytest.approx([-1.0, 0.0, 0.0])
    move, why = off_wall_move(target, [WALL, FLOOR], params)
    assert why == "" and move.walls == 1 and move.away_W == pytest.approx([-1.0, 0.0, 0.0])
    assert move.p_WPress[2] == pytest.approx(0.039) and 0.1 - move.p_WPress[0] >= params.palm_clearance - 1e-9
    above, touch, press, drag, rise = move.poses
    tip = float(wsg_gripper_model(0.0).boxes_G[1:, 1, 1].max())
    assert touch.multiply([0.0, tip, 0.0]) == pytest.approx(move.p_WPress)  # the closed fingertips touch the top
    assert press.translation()[2] == pytest.approx(touch.translation()[2] - params.press_depth)
    assert drag.translation() - press.translation() == pytest.approx([-params.drag, 0.0, 0.0])
    assert rise.translation()[2] > touch.translation()[2] and above.translation()[2] > touch.translation()[2]
    G_z = touch.rotation().matrix()[:, 2]
    assert G_z == pytest.approx([-1.0, 0.0, 0.0])  # the palm's narrow side turned to the wall
    plan = drag_plan(move, RigidTransform([0.0, 0.0, 0.6]), 2.0, 0.5, params)
    assert plan.poses[-1].translation()[2] == pytest.approx(0.5)
    drag_time = np.diff([plan.times[plan.labels.index(k)] for k in ("press", "drag")])[0]
    assert drag_time == pytest.approx(params.drag / params.speed)


def test_objects_that_would_tip_or_touch_no_wall_are_not_dragged():
    move, why = off_wall_move(against_wall([0.06, 0.16, 0.21]), [WALL, FLOOR])
    assert move is None and "tip it over" in why  # a cracker box standing on its end
    move, why = off_wall_move(against_wall([0.09, 0.176, 0.039], gap=0.05), [WALL, FLOOR])
    assert move is None and why == "it lies against no wall"


def test_a_box_in_a_corner_is_dragged_out_of_it():
    side = Box(RigidTransform([0.0, 0.125, 0.1]), np.array([0.6, 0.05, 0.2]))  # inner face at y = 0.1
    target = box_surface_cloud([0.09, 0.12, 0.04], RigidTransform([0.1 - 0.048, 0.1 - 0.063, 0.02]))
    move, why = off_wall_move(target, [WALL, side, FLOOR])
    assert why == "" and move.walls == 2 and move.away_W == pytest.approx(np.array([-1.0, -1.0, 0.0]) / np.sqrt(2))


def test_the_skill_drags_an_object_it_would_give_up_for_lack_of_room_and_bounds_the_drags():
    """The long box against the wall leaves no finger room; the search drags it instead of giving
    it up, at most ``max_tries`` times near one spot, then gives it up, naming why in the decision trace."""
    target = against_wall([0.09, 0.176, 0.039])
    params = PickingParams(max_grasp_searches=1, search_pause_s=0.0, off_wall=OffWallParams(max_tries=2))
    admitted = []
    picker = BinPicker("left", params, np.random.default_rng(0), ANYWHERE, [WALL, FLOOR],
                       admit_off_wall=lambda poses, q: (admitted.append(poses) or poses, ""))
    state, outcomes = PickState(), []
    for k in range(3):
        choice = picker.choose(target, None, np.zeros(7), RigidTransform(), float(k), state)
        state = choice.state
        outcomes.append((choice.off_wall is not None, choice.gave_up))
    assert choice.why == NO_ROOM
    assert outcomes == [(True, 0), (True, 0), (False, 1)] and len(admitted) == 2
    trace = picker.trace_records()
    assert [d["outcome"] for d in trace] == ["off the wall", "off the wall", "gave up"]
    assert trace[0]["tried"][0][1] == f"{NO_ROOM}; dragged off the wall"
    assert trace[2]["tried"][0][1] == f"{NO_ROOM}; not dragged off the wall: dragged 2 times near here"
    assert len(state.dragged_at) == 2


def test_a_design_that_refuses_the_drag_gives_the_object_up_with_the_reason():
    target = against_wall([0.09, 0.176, 0.039])
    params = PickingParams(max_grasp_searches=1, off_wall=OffWallParams())
    refusing = BinPicker("left", params, np.random.default_rng(0), ANYWHERE, [WALL, FLOOR],
                         admit_off_wall=lambda poses, q: (None, "the drag crosses the fence"))
    choice = refusing.choose(target, None, np.zeros(7), RigidTransform(), 0.0, PickState())
    assert choice.off_wall is None and choice.gave_up == 1
    assert refusing.trace_records()[0]["tried"][0][1].endswith("not dragged off the wall: the drag crosses the fence")
    without = BinPicker("left", PickingParams(max_grasp_searches=1), np.random.default_rng(0), ANYWHERE, [WALL, FLOOR])
    assert without.choose(target, None, np.zeros(7), RigidTransform(), 0.0, PickState()).gave_up == 1


@pytest.mark.slow
def test_a_sugar_box_against_the_bins_wall_is_dragged_off_it_then_grasped_and_lifted():
    from tests.off_wall_scene import drag_then_lift
    result = drag_then_lift("004_sugar_box")
    assert result.first_why == NO_ROOM and result.dragged
    assert result.moved_m[0] < -0.03  # away from the far wall, in the bin
    assert result.grasp_found and result.lift.success, result.lift.reason


def test_the_press_point_leans_toward_the_design_s_point_and_stays_on_the_top():
    target = against_wall([0.09, 0.176, 0.039])
    middle, _ = off_wall_move(target, [WALL, FLOOR])
    leaning, _ = off_wall_move(target, [WALL, FLOOR], toward_W=np.array([0.0, 1.0, 0.0]))
    shift = leaning.p_WPress - middle.p_WPress
    assert np.linalg.norm(shift) == pytest.approx(OffWallParams().press_offset, abs=1e-3) and shift[1] > 0.025


def test_a_swinging_arm_admits_a_drag_its_joints_reach_with_the_elbow_bent_beyond_its_grasp_radius():
    """``single`` on ``shared_bin``: the left arm's drag of an object in the bin's middle against the
    far wall lies beyond ``max_reach`` (0.72 m) from its base, yet its joints reach every pose with
    the elbow bent; a drag on the bin's far side from it is refused because no joints reach it."""
    from bimanual.evaluation.runner import build_trial
    from bimanual.skills.off_wall import moved, press_pose

    trial = build_trial("single", "shared_bin", seed=0)
    controller = trial.controllers.controller
    context = controller.GetMyContextFromRoot(trial.simulator.get_context())
    q = controller.senses.q(context, "left")
    admit, pick = controller.picker.skills["left"].admit_off_wall, controller.params.picking

    def drag(p_WPress):
        X = press_pose(np.asarray(p_WPress), np.array([-1.0, 0.0, 0.0]), 0.12)
        return (moved(X, [0, 0, 0.05]), X, moved(X, [0, 0, -0.02]), moved(X, [-0.06, 0, -0.02]), moved(X, [-0.06, 0, 0.05]))

    middle = drag([0.62, 0.0, 0.10])
    assert np.linalg.norm(middle[0].translation()[:2] - controller.layout.p_WB["left"][:2]) > pick.max_reach
    poses, why = admit(middle, q)
    assert why == "" and poses is not None
    poses, why = admit(drag([0.64, -0.2, 0.08]), q)
    assert poses is None and "by no joints" in why

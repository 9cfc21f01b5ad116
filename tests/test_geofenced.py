"""Design 1, geofenced: each controller sees only its own arm; the fence, band and paths keep
the arms apart; a seeded trial delivers its objects without a contact or a fence crossing."""

from __future__ import annotations

import dataclasses as dc
from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from bimanual.designs.base import input_sources
from bimanual.designs.geofenced.modes import ACTIVITIES, TABLE, GeofencedMemory, Mode, Percepts
from bimanual.skills.bin_picking import PickChoice, PickState
from bimanual.skills.state_machine import check_table, fire, step
from bimanual.skills.trajectories import WSG_CLOSED, WSG_OPEN, Move, plan_moves
from bimanual.planning.geofence import geofence_between, in_own_half, virtual_wall
from bimanual.designs.geofenced.params import GeofenceParams
from bimanual.designs.geofenced.motions import carry_plan
from bimanual.designs.geofenced.workspace import (FenceGripper, arm_workspaces, carry_heights, dead_band_half_width,
                                                  fence_gripper, fence_lean, fence_reach, floor_height,
                                                  hang_below_pads, lean_away, lowest_clear_bottom, reach_from_pads)
from bimanual.skills.grasping import GripperModel, gripper_overlaps, open_gripper, scene_free
from pydrake.perception import PointCloud
from bimanual.evaluation.runner import build_trial
from bimanual.station.scenario import load_scenario
from bimanual.station.builder import make_station, station_plant


@pytest.fixture(scope="session")
def trial():
    return build_trial("geofenced", "shared_bin", seed=0)


def percepts(mode: Mode, t: float = 1.0, opening: float = 0.05, plan=None, **found) -> Percepts:
    """Hand-made percepts: an arm at the origin, gripper pointing down, its memory in ``mode``."""
    memory = GeofencedMemory(mode=mode, plan=plan)
    arm = SimpleNamespace(params=GeofenceParams(), failure=None, done_time=None, emptied_at=None,
                          workspace=SimpleNamespace(path=(RigidTransform([0.4, 0.3, 0.5]),), rim_z=0.2), picker=picker())
    return Percepts(arm, None, memory, t, np.zeros(7), RigidTransform(), np.array([opening, 0.0]), **found)


def picker():
    """A picking skill like the controller's, with no reach check needed."""
    from bimanual.skills.bin_picking import BinPicker
    return BinPicker("left", GeofenceParams().picking, np.random.default_rng(0), lambda X, q, X_now: X)


def cylinder_points(p_top: np.ndarray, radius: float, height: float) -> PointCloud:
    """Points on an upright cylinder's side, its top's centre at ``p_top`` (a can between the pads)."""
    angle, z = np.meshgrid(np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False), np.linspace(0.0, -height, 11))
    points = np.stack([p_top[0] + radius * np.cos(angle.ravel()), p_top[1] + radius * np.sin(angle.ravel()),
                       p_top[2] + z.ravel()], axis=1)
    cloud = PointCloud(len(points))
    cloud.mutable_xyzs()[:] = points.T
    return cloud


def choice(state: PickState = PickState(), **fields) -> PickChoice:
    """A picking choice that found nothing, with ``fields`` replaced."""
    base = dict(X_WG=None, target=None, grasp=None, why="no object has enough points", nothing_left=False,
                gave_up=0, waiting=False, state=state)
    return PickChoice(**{**base, **fields})


def test_the_table_uses_the_modes_and_reaches_them_all():
    check_table(TABLE, Mode, Mode.START)
    assert [a.mode for a in ACTIVITIES] == [Mode.CHOOSE]
    assert GeofencedMemory().mode is Mode.START


def test_an_arm_starts_choosing_once_the_objects_have_settled():
    settle = GeofenceParams().settle_s
    assert fire(TABLE, Mode.START, percepts(Mode.START, t=0.5 * settle)) is None
    assert fire(TABLE, Mode.START, percepts(Mode.START, t=settle)).target is Mode.CHOOSE


def test_choose_parks_when_the_half_is_empty_and_gives_up_objects_without_a_grasp():
    p = percepts(Mode.CHOOSE, choice=choice(nothing_left=True))
    assert step(TABLE, (), Mode.CHOOSE, p).target is Mode.DONE and p.arm.failure is None
    assert p.arm.emptied_at == p.t  # it idles from here on, and the trial records when
    most = GeofenceParams().picking.max_grasp_searches
    assert fire(TABLE, Mode.CHOOSE, percepts(Mode.CHOOSE, choice=choice(PickState(searches=most - 1)))) is None
    assert fire(TABLE, Mode.CHOOSE, percepts(Mode.CHOOSE)) is None  # waiting out the pause: no choice
    p = percepts(Mode.CHOOSE, choice=choice(gave_up=2))
    row = step(TABLE, (), Mode.CHOOSE, p)
    assert row.target is Mode.CHOOSE and p.arm.failure == "no grasp found" and p.arm.done_time is None
    assert p.why == f"{most} searches found no grasp (no object has enough points): gives up the 2 objects it tried"


def test_a_pick_that_closes_on_nothing_recovers_and_gives_the_spot_up_at_the_last_attempt():
    attempts = GeofenceParams().picking.max_attempts
    memory = GeofencedMemory(mode=Mode.PICK, grasp_X_WG=RigidTransform([0.5, 0.2, 0.1]))
    for attempt in range(1, attempts + 1):
        p = percepts(Mode.PICK, opening=0.0)
        p.memory = memory.copy()
        row = step(TABLE, ACTIVITIES, Mode.PICK, p)
        last = attempt == attempts
        assert row.target is Mode.RECOVER
        assert p.why == f"fingers closed on nothing (attempt {attempt}{', gives the spot up' if last else ''})"
        assert len(p.memory.picking.given_up) == (1 if last else 0)
        assert len(memory.picking.failed_grasps) == attempt - 1  # the copy changed, not the original
        memory = p.memory


def test_fingers_at_the_full_opening_did_not_close_on_an_object():
    assert fire(TABLE, Mode.PICK, percepts(Mode.PICK, opening=0.107)).target is Mode.RECOVER


def test_a_pick_that_holds_carries_and_a_carry_short_of_the_drop_off_parks():
    assert fire(TABLE, Mode.PICK, percepts(Mode.PICK, opening=0.05)).target is Mode.CARRY
    far = plan_moves(RigidTransform(), WSG_CLOSED, 0.0, [Move("drop", RigidTransform([0.0, 0.0, 0.3]), WSG_CLOSED)])
    assert fire(TABLE, Mode.CARRY, percepts(Mode.CARRY, t=0.1, plan=far)) is None  # still on the way
    short = fire(TABLE, Mode.CARRY, percepts(Mode.CARRY, t=far.end_time, plan=far))
    assert short.target is Mode.CARRY and short.action.__name__ == "carry_other_way"  # once: the wrist turned round
    p = percepts(Mode.CARRY, t=far.end_time, plan=far)
    p.memory.turned = True
    assert fire(TABLE, Mode.CARRY, p).target is Mode.DONE
    here = plan_moves(RigidTransform(), WSG_CLOSED, 0.0, [Move("drop", RigidTransform(), WSG_OPEN, hold=0.5)])
    assert fire(TABLE, Mode.CARRY, percepts(Mode.CARRY, t=here.end_time, plan=here)).target is Mode.RETURN


def test_the_controller_step_enters_choose_after_settling(trial):
    controller = trial.controllers.controllers["left"]
    context = trial.diagram.CreateDefaultContext()
    context.SetTime(GeofenceParams().settle_s)
    own = controller.GetMyContextFromRoot(context)
    memories = {name: m.copy() for name, m in controller.memories(own).items()}
    controller.step(own, memories)
    assert memories["left"].mode is Mode.CHOOSE
    assert controller.events[-1] == (GeofenceParams().settle_s, "left", "choose", "objects settled")


def test_searches_take_the_whole_fence_model_and_the_hand_with_link_6_admitted_in_turn(trial):
    controller = trial.controllers.controllers["left"]
    assert isinstance(controller.fence_model, FenceGripper)
    np.testing.assert_array_equal(controller.hand_model.boxes_G, controller.fence_model.hand_G)
    assert [controller.search_model(n) for n in range(3)] == [controller.fence_model, controller.hand_model,
                                                              controller.fence_model]
    assert controller.picker.admit is not None
    assert trial.controllers.dead_band_half_width == pytest.approx(dead_band_half_width(GeofenceParams(),
                                                                                        controller.fence_model))


def test_the_trial_records_objects_that_end_in_the_dead_band_and_when_each_arm_emptied_its_half(trial):
    controllers = trial.controllers
    plant = station_plant(trial.station)
    context = trial.diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    fence = controllers.controllers["left"].workspace.fence
    outside = [n for n in trial.spawn.object_poses if n not in controllers.exempt]
    moved = outside[0]
    body = plant.get_body(plant.GetBodyIndices(plant.GetModelInstanceByName(moved))[0])
    for name, X_WO in trial.spawn.object_poses.items():
        plant.SetFreeBodyPose(plant_context, plant.get_body(plant.GetBodyIndices(plant.GetModelInstanceByName(name))[0]), X_WO)
    assert set(controllers.band_check(context)) == set(controllers.exempt)  # as spawned
    p_WO = np.array([0.55, 0.0, 0.06]) + (0.9 * controllers.dead_band_half_width) * fence.normal
    plant.SetFreeBodyPose(plant_context, body, RigidTransform(p_WO))
    assert moved in controllers.band_check(context)
    controllers.finished(context)
    notes = controllers.stats().notes
    assert notes["moved_into_band"] == [moved]
    assert set(notes["emptied_half"]) == {"left", "right"}


def test_each_controller_reads_only_its_own_arm_gripper_and_cameras(trial):
    scenario = trial.spawn.scenario
    for arm_name, controller in trial.controllers.controllers.items():
        arm = scenario.arms[arm_name]
        sources = input_sources(trial.diagram, controller)
        assert set(sources) == {c.get_input_port(i).get_name() for c in [controller]
                                for i in range(c.num_input_ports())}, "an input is unconnected"
        for port, (system, output) in sources.items():
            assert system == trial.station.get_name(), f"{arm_name}.{port} is fed by {system}"
            instance = output.split(".")[0]
            assert instance in (arm.iiwa, arm.wsg) or instance in arm.cameras, f"{arm_name}.{port} <- {output}"
        other = [a for a in scenario.arms if a != arm_name][0]
        assert not any(output.startswith((scenario.arms[other].iiwa, scenario.arms[other].wsg))
                       for _, output in sources.values())


def test_the_fence_is_derived_from_the_bases():
    plane = geofence_between(np.array([0.2, 0.5, 0.0]), np.array([0.2, -0.3, 0.0]))
    np.testing.assert_allclose(plane.normal, [0, 1, 0])
    assert plane.offset == pytest.approx(0.1)
    assert in_own_half(plane, np.array([[0, 0.2, 0], [0, 0.11, 0]]), band=0.04).tolist() == [True, False]
    wall = virtual_wall(plane, band=0.04)
    p_BW = wall.X_WB.inverse().multiply(np.array([0.0, 0.12, 0.0]))
    assert p_BW[0] == pytest.approx(0.5 * wall.size[0])  # its face stands at the band's edge


def test_every_path_way_point_lies_in_its_arms_half():
    scenario = load_scenario("shared_bin")
    params = GeofenceParams()
    for arm_name, workspace in arm_workspaces(make_station(scenario), scenario, params).items():
        points = np.array([X.translation() for X in workspace.path])
        assert np.all(workspace.fence.signed_distance(points) >= 0.5 * params.fence.band + params.path.side_offset - 1e-9)
        # the gripper points down along the whole path
        assert all(X.rotation().matrix()[2, 1] == pytest.approx(-1.0) for X in workspace.path)


def test_at_the_dead_band_edge_the_leaning_gripper_stays_behind_the_virtual_wall():
    scenario = load_scenario("shared_bin")
    params = GeofenceParams()
    gripper = fence_gripper(make_station(scenario), scenario, "left")
    fence = geofence_between(np.array([0.0, 1.0, 0.0]), np.array([0.0, -1.0, 0.0]))  # the plane y = 0, normal +y
    edge = dead_band_half_width(params, gripper)
    assert fence_reach(gripper, 0.0)[0] == pytest.approx(np.abs(gripper.boxes_G[:, :, 2]).max())  # upright: the widest box
    assert 0.5 * params.fence.band < edge < 0.5 * params.fence.band + fence_reach(gripper, 0.0)[0]
    for d, leans in ((0.3, False), (edge, True)):
        target = PointCloud(1)
        target.mutable_xyzs()[:] = np.array([[0.5, d, 0.1]]).T
        y_W = lean_away(fence, params, gripper, target)
        assert (y_W[1] < 0) == leans  # near the fence the approach leans toward it
        x_W = np.array([1.0, 0.0, 0.0])  # the housing along the fence
        R_WG = np.column_stack([x_W, y_W, np.cross(x_W, y_W)])
        p_WG = target.xyzs()[:, 0] - R_WG @ gripper.pad_center_G
        corners = np.concatenate([[box[i, 0], box[j, 1], box[k, 2]] for box in gripper.boxes_G
                                  for i in (0, 1) for j in (0, 1) for k in (0, 1)]).reshape(-1, 3)
        y_corners = (p_WG + corners @ R_WG.T)[:, 1]
        assert y_corners.min() >= 0.5 * params.fence.band - 1e-6  # every box behind the wall
    assert np.rad2deg(fence_lean(gripper)) < 30.0


@pytest.fixture(scope="module")
def shared_bin_station():
    scenario = load_scenario("shared_bin")
    return scenario, make_station(scenario)


def link_6_box_W(station, scenario, X_WG: RigidTransform, q7: float) -> np.ndarray:
    """The corners in world of the left arm's link 6 collision box, its gripper at X_WG and its
    last joint at q7 (link 6's pose relative to the gripper depends on q7 alone)."""
    plant = station_plant(station)
    arm = scenario.arms["left"]
    iiwa = plant.GetModelInstanceByName(arm.iiwa)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, iiwa, np.r_[np.zeros(6), q7])
    link_6 = plant.GetBodyByName("iiwa_link_6", iiwa)
    X_G6 = plant.CalcRelativeTransform(context, plant.GetFrameByName("body", plant.GetModelInstanceByName(arm.wsg)),
                                       link_6.body_frame())
    inspector = station.GetSubsystemByName("scene_graph").model_inspector()
    (geometry,) = plant.GetCollisionGeometriesForBody(link_6)
    half = 0.5 * np.array(inspector.GetShape(geometry).size())
    unit = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    return (X_WG @ X_G6 @ inspector.GetPoseInFrame(geometry)).multiply((unit * half).T).T


def test_the_fence_check_bounds_link_6_at_every_angle_of_the_last_joint(shared_bin_station):
    scenario, station = shared_bin_station
    gripper = fence_gripper(station, scenario, "left")
    assert isinstance(gripper, FenceGripper) and len(gripper.boxes_G) == gripper.hand_boxes + 1
    sweep = gripper.boxes_G[-1]
    lowest = []
    for q7 in np.linspace(-3.0, 3.0, 61):
        p_G6 = link_6_box_W(station, scenario, RigidTransform(), q7)
        assert np.all(p_G6 >= sweep[0] - 1e-9) and np.all(p_G6 <= sweep[1] + 1e-9)
        lowest.append(p_G6[:, 2].min())
    assert min(lowest) == pytest.approx(sweep[0, 2], abs=1e-3)  # the bound is reached: no wider than link 6 turns
    assert sweep[1, 2] > gripper.hand_G[:, 1, 2].max() + 0.04  # link 6 reaches farther aside than the hand


def test_a_grasp_whose_hand_keeps_the_fence_but_link_6_crosses_it_is_refused(shared_bin_station):
    scenario, station = shared_bin_station
    params = GeofenceParams()
    gripper = fence_gripper(station, scenario, "left")
    hand = GripperModel(gripper.hand_G, gripper.closing_G)
    fence = geofence_between(np.array([0.0, 1.0, 0.0]), np.array([0.0, -1.0, 0.0]))  # the plane y = 0, normal +y
    wall = virtual_wall(fence, params.fence.band)
    R_WG = RotationMatrix(np.column_stack([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]))  # down, housing along x
    for d, crosses in ((0.08, True), (0.2, False)):  # the pads' centre's distance from the fence
        X_WG = RigidTransform(R_WG, np.array([0.5, d, 0.1]) - R_WG.multiply(gripper.pad_center_G))
        p_W6 = link_6_box_W(station, scenario, X_WG, q7=0.8)  # a corner of link 6 toward the fence
        assert (fence.signed_distance(p_W6).min() < 0.5 * params.fence.band) == crosses
        assert not gripper_overlaps(X_WG, wall, hand)  # the hand alone keeps behind the virtual wall
        assert gripper_overlaps(X_WG, wall, gripper) == crosses  # with link 6's sweep it is refused
        scene = scene_free(X_WG.rotation().matrix()[None], X_WG.translation()[None], gripper,
                           params.picking.grasp, [wall], None)
        assert bool(scene[0]) != crosses  # the grasp search's own check agrees


def test_a_held_object_reaches_below_the_pads_as_far_as_it_can_swing():
    X_WG = RigidTransform([0.0, 0.0, 0.5])  # G_x along world x, pads 0.108 m below along G_y
    p_WC = X_WG.multiply(open_gripper().pad_center_G)
    points = p_WC + np.array([[0.0, 0.0, -0.15], [0.3, 0.0, 0.0], [0.0, 0.04, 0.03]])  # below, along the axis, aside
    cloud = PointCloud(len(points))
    cloud.mutable_xyzs()[:] = points.T
    assert hang_below_pads(cloud, X_WG, open_gripper()) == pytest.approx(0.15)  # the point on the axis never swings


def test_a_carry_clears_the_bin_walls_and_descends_straight_onto_its_drop_off():
    scenario = load_scenario("shared_bin")
    params = GeofenceParams()
    workspace = arm_workspaces(make_station(scenario), scenario, params)["left"]
    pad = open_gripper().pad_center_G[1]
    for hang in (0.0, 0.08, 0.2):
        heights = carry_heights(workspace, params.path, hang)
        X_grasp = RigidTransform(workspace.path[0].rotation(), [0.45, 0.15, 0.15])
        plan = carry_plan(X_grasp, workspace.path, 0.0, params.path.safe_height, params.carry, heights)
        p = np.array([X.translation() for X in plan.poses])
        assert plan.labels[1:3] == ["lift", "safe"] and plan.labels[-2:] == ["over_drop", "drop"]
        np.testing.assert_allclose(p[1, :2], p[0, :2])  # the lift is vertical, to the safe height at most
        assert p[1, 2] == pytest.approx(min(params.path.safe_height, heights.travel_z))
        np.testing.assert_allclose(p[-1, :2], workspace.path[-1].translation()[:2])
        np.testing.assert_allclose(p[-2, :2], p[-1, :2])  # the last segment is vertical
        assert np.all(p[2:-1, 2] == pytest.approx(heights.travel_z))  # across the walls at the travel height
        lowest = p[2:, 2] - pad - hang  # the held object's lowest point from the safe location on
        assert lowest.min() >= workspace.rim_z + params.path.drop_clearance - 1e-9
        assert heights.travel_z >= params.path.safe_height
    assert carry_heights(workspace, params.path, 0.0).release_z == pytest.approx(workspace.path[-1].translation()[2])


def test_a_small_object_is_released_low_in_the_destination_and_a_long_one_above_the_rim():
    scenario = load_scenario("shared_bin")
    params = GeofenceParams()
    workspace = arm_workspaces(make_station(scenario), scenario, params)["left"]
    pad = open_gripper().pad_center_G[1]
    floor_z = floor_height(workspace.destination)
    X_grasp = RigidTransform(workspace.path[0].rotation(), [0.45, 0.15, 0.15])
    can = cylinder_points(X_grasp.multiply(open_gripper().pad_center_G), radius=0.033, height=0.1)
    reach, hang = reach_from_pads(can, X_grasp, open_gripper()), hang_below_pads(can, X_grasp, open_gripper())
    assert reach[0] == pytest.approx(0.073, abs=1e-3) and reach[1] == pytest.approx(0.033, abs=2e-3)  # the housing, the can
    low = carry_heights(workspace, params.path, hang, reach, workspace.drop_offs[0])
    assert low.release_z == pytest.approx(floor_z + params.path.drop_clearance + hang + pad, abs=2e-3)  # just above the floor
    assert lowest_clear_bottom(workspace.destination, workspace.drop_offs[1], reach, params.path.wall_margin) > floor_z + 0.02
    long = carry_heights(workspace, params.path, 0.2, np.array([0.1, 0.08]), workspace.drop_offs[0])
    assert long.release_z == pytest.approx(workspace.rim_z + params.path.drop_clearance + 0.2 + pad)  # it would meet a wall
    off = dc.replace(params.path, release_inside=False)
    assert carry_heights(workspace, off, hang, reach, workspace.drop_offs[0]).release_z >= workspace.rim_z + pad


def test_a_release_happens_where_an_object_under_the_drop_off_stops_the_descent():
    over, drop = RigidTransform([0.0, 0.0, 0.5]), RigidTransform([0.0, 0.0, 0.2])
    plan = plan_moves(over, WSG_CLOSED, 0.0, [Move("over_drop", over, WSG_CLOSED), Move("drop", drop, WSG_CLOSED)])
    p = percepts(Mode.CARRY, t=plan.end_time, plan=plan)
    p.X_WG = RigidTransform([0.01, 0.0, 0.33])  # stopped on the way down
    assert p.drop_off_miss_m == pytest.approx(0.01)
    assert fire(TABLE, Mode.CARRY, p).target is Mode.RETURN
    p.X_WG = RigidTransform([0.0, 0.08, 0.33])  # off the descent
    assert fire(TABLE, Mode.CARRY, p).action.__name__ == "carry_other_way"


def test_a_carry_starts_and_stops_at_each_key_frame_without_a_jolt():
    scenario = load_scenario("shared_bin")
    params = GeofenceParams()
    workspace = arm_workspaces(make_station(scenario), scenario, params)["left"]
    X_grasp = RigidTransform(workspace.path[0].rotation(), [0.45, 0.15, 0.15])
    plan = carry_plan(X_grasp, workspace.path, 0.0, params.path.safe_height, params.carry)
    assert plan.smooth
    for t0, t1 in zip(plan.times[1:-1], plan.times[2:]):
        if t1 - t0 < 0.05:
            continue
        near = [plan.pose_at(t).translation() for t in (t0, t0 + 0.01, t1 - 0.01, t1)]
        middle = [plan.pose_at(t).translation() for t in (0.5 * (t0 + t1) - 0.005, 0.5 * (t0 + t1) + 0.005)]
        speed_ends = max(np.linalg.norm(near[1] - near[0]), np.linalg.norm(near[3] - near[2])) / 0.01
        speed_middle = np.linalg.norm(middle[1] - middle[0]) / 0.01
        assert speed_ends < 0.05 * max(speed_middle, 1e-3) + 1e-6  # at rest at both key frames
        assert speed_middle <= params.carry.speed + 1e-3


def test_a_carry_turned_the_other_way_holds_alike_with_the_wrist_half_a_turn_round():
    scenario = load_scenario("shared_bin")
    params = GeofenceParams()
    workspace = arm_workspaces(make_station(scenario), scenario, params)["right"]
    X_grasp = RigidTransform(workspace.path[0].rotation(), [0.45, -0.15, 0.15])
    usual = carry_plan(X_grasp, workspace.path, 0.0, params.path.safe_height, params.carry)
    for turn in (1.0, -1.0):
        other = carry_plan(X_grasp, workspace.path, 0.0, params.path.safe_height, params.carry, turn=turn)
        assert other.labels == [*usual.labels[:2], "turn", *usual.labels[2:]]
        quarter = usual.poses[1].rotation().InvertAndCompose(other.poses[2].rotation()).ToAngleAxis()
        assert quarter.angle() == pytest.approx(0.5 * np.pi) and quarter.axis() @ [0.0, turn, 0.0] == pytest.approx(1.0)
        for X_usual, X_other in zip(usual.poses[2:], other.poses[3:]):
            np.testing.assert_allclose(X_other.translation(), X_usual.translation())  # the same way points
            half = X_usual.rotation().InvertAndCompose(X_other.rotation()).ToAngleAxis()
            assert half.angle() == pytest.approx(np.pi) and abs(half.axis()[1]) == pytest.approx(1.0)  # about G_y
        steps = [a.rotation().InvertAndCompose(b.rotation()).ToAngleAxis().angle()
                 for a, b in zip(other.poses[1:], other.poses[2:])]
        assert max(steps) < 0.5 * np.pi + 0.2  # no half turn between two key frames: its way is never in doubt


def test_the_drop_offs_lie_apart_inside_the_arms_half_of_the_destination():
    scenario = load_scenario("shared_bin")
    params = GeofenceParams()
    for workspace in arm_workspaces(make_station(scenario), scenario, params).values():
        spots = [workspace.path_to(k)[-1].translation() for k in range(4)]
        assert len({tuple(np.round(s, 4)) for s in spots}) == 3 and np.allclose(spots[3], spots[0])
        assert all(workspace.path_to(k)[:-1] == workspace.path[:-1] for k in range(3))
        destination = workspace.destination
        p_R = np.array([destination.X_WR.inverse().multiply(s) for s in spots]) - destination.region.center
        assert np.all(np.abs(p_R[:, :2]) < 0.5 * np.array(destination.region.size[:2]) - 0.09)  # well inside
        assert np.all(workspace.fence.signed_distance(np.array(spots)) > 0.5 * params.fence.band + params.path.side_offset - 1e-9)


@pytest.mark.slow
def test_a_seeded_trial_delivers_its_objects_without_contact_or_crossing():
    """Seed 6: every object outside the dead area reaches bin_destination, the arms never touch,
    and the recorded gripper positions never cross into the band. (Not every seed does: RESULTS.md,
    "`geofenced` on `shared_bin`", names the seeds that fail, and why.)"""
    trial = build_trial("geofenced", "shared_bin", seed=6)
    trial.simulate()
    result = trial.result(wall_time_s=0.0)
    assert result.success, (result.failure, result.details)
    required = result.objects_total - result.details["objects_in_dead_band"]
    assert result.objects_delivered >= required >= 3
    assert result.arm_contacts == 0 and result.objects_dropped == 0 and result.details["drops"] == []
    p_WG = trial.monitor.log.gripper_positions()
    fence = trial.controllers.controllers["left"].workspace.fence
    half_band = 0.5 * trial.controllers.controllers["left"].params.fence.band
    assert fence.signed_distance(p_WG[:, 0]).min() > half_band
    assert fence.signed_distance(p_WG[:, 1]).max() < -half_band

"""The fast paths give what the plain ones give: the monitor's arm distance, a camera's cropped
cloud, and the trial profile's timers (each category counts its own time only)."""

import importlib.util
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.perception import BaseField, Fields, PointCloud

from bimanual.evaluation.monitors import ARM_DISTANCE_RANGE_M, TrialMonitor
from bimanual.skills.perception import _crop, crop_to_region, fuse_clouds, region_model_boxes, remove_bin_walls
from bimanual.station.builder import make_station, region_pose, station_plant
from bimanual.station.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def shared_bin():
    station = make_station("shared_bin")
    return station, station.CreateDefaultContext()


def _pairwise_arm_distance(query, arm_geometries) -> float:
    """The scene-wide pairwise query filtered to pairs of one arm's and the other's geometry."""
    left, right = arm_geometries[:2]
    nearest = ARM_DISTANCE_RANGE_M
    for pair in query.ComputeSignedDistancePairwiseClosestPoints(ARM_DISTANCE_RANGE_M):
        if (pair.id_A in left and pair.id_B in right) or (pair.id_A in right and pair.id_B in left):
            nearest = min(nearest, pair.distance)
    return nearest


def test_arm_distance_equals_the_scene_wide_pairwise_query(shared_bin):
    station, context = shared_bin
    plant = station_plant(station)
    scene_graph = station.GetSubsystemByName("scene_graph")
    monitor = TrialMonitor(plant, scene_graph.model_inspector(), load_scenario("shared_bin"))
    plant_context = plant.GetMyMutableContextFromRoot(context)
    arms = [plant.GetModelInstanceByName(n) for n in ("iiwa_left", "iiwa_right")]
    q0 = plant.GetPositions(plant_context, arms[0])
    rng = np.random.default_rng(0)
    near = 0
    for _ in range(60):
        for arm, swing in zip(arms, (-1.0, 1.0)):
            plant.SetPositions(plant_context, arm, q0 + rng.uniform(-1.5, 1.5, 7) + swing * rng.uniform(0, 1.2) * np.eye(7)[0])
        query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
        expected = _pairwise_arm_distance(query, monitor._arm_geometries)
        assert monitor._arm_distance(query) == expected
        near += expected < ARM_DISTANCE_RANGE_M
    assert near >= 10  # the check saw arms within range, not only the cap


def _raw_cloud(rng, X_WR, region, n=5000) -> PointCloud:
    """Points in and around a region's box (a fifth of them non-finite), with colours."""
    cloud = PointCloud(n, Fields(BaseField.kXYZs | BaseField.kRGBs))
    center, size = np.asarray(region.center), np.asarray(region.size)
    p_RP = rng.uniform(center - 0.6 * size, center + 0.6 * size, size=(n, 3))
    xyz = X_WR.multiply(p_RP.T).astype(np.float32)
    xyz[:, rng.random(n) < 0.2] = np.nan  # pixels that saw nothing
    cloud.mutable_xyzs()[:] = xyz
    cloud.mutable_rgbs()[:] = rng.integers(0, 255, size=(3, n), dtype=np.uint8)
    return cloud


@pytest.mark.parametrize("walls", [False, True])
def test_one_pass_crop_keeps_the_points_fuse_crop_and_wall_removal_keep(shared_bin, walls):
    station, context = shared_bin
    region = load_scenario("shared_bin").regions["bin_source"]
    plant = station_plant(station)
    X_WR = region_pose(plant, plant.GetMyContextFromRoot(context), region)
    boxes = region_model_boxes(station, context, region) if walls else None
    cloud = _raw_cloud(np.random.default_rng(1), X_WR, region)
    expected = crop_to_region(fuse_clouds([cloud]), X_WR, region)
    if walls:
        expected = remove_bin_walls(expected, X_WR, region, 0.01, boxes)
    got = _crop(cloud, X_WR, region, boxes, 0.01)
    assert 0 < got.size() < cloud.size()
    np.testing.assert_array_equal(got.xyzs(), expected.xyzs())
    np.testing.assert_array_equal(got.rgbs(), expected.rgbs())


def _trial_profile():
    spec = importlib.util.spec_from_file_location("trial_profile", ROOT / "benchmarks" / "trial_profile.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_profile_categories_count_their_own_time_only():
    clock = _trial_profile().CategoryClock()
    inner = clock.wrap("inner", lambda: time.sleep(0.05))

    def outer_body():
        time.sleep(0.05)
        inner()

    clock.wrap("outer", outer_body)()
    assert clock.calls == {"outer": 1, "inner": 1}
    assert 0.05 <= clock.seconds["inner"] < 0.09
    assert 0.05 <= clock.seconds["outer"] < 0.09  # the nested call's time is not the outer's


def test_decision_split_stopwatches_time_cpu_and_are_restored():
    from bimanual.skills.controller import Stopwatch

    undo = _trial_profile()._cpu_stopwatches()
    try:
        watch = Stopwatch()
        with watch:
            time.sleep(0.05)  # wall time passes, hardly any CPU time
    finally:
        undo()
    assert watch.durations[0] < 0.02
    wall = Stopwatch()
    with wall:
        time.sleep(0.05)
    assert wall.durations[0] >= 0.05


def test_trial_profile_stopwatches_keep_wall_time_and_give_cpu_beside_it():
    from bimanual.skills.controller import Stopwatch

    cpu_of = {}
    undo = _trial_profile()._cpu_beside_stopwatches(cpu_of)
    try:
        watch = Stopwatch()
        with watch:
            time.sleep(0.05)  # wall time passes, hardly any CPU time
        with watch:
            sum(range(200_000))
    finally:
        undo()
    slept, summed = (round(d, 5) for d in watch.durations)
    assert watch.durations[0] >= 0.05 and cpu_of[slept] == [pytest.approx(0.0, abs=0.02)]
    assert 0 < cpu_of[summed][0] <= watch.durations[1] + 0.01
    calls = sum(len(v) for v in cpu_of.values())
    with Stopwatch():
        pass
    assert sum(len(v) for v in cpu_of.values()) == calls  # restored


def test_physics_cost_plant_override_sets_the_trials_time_step_and_contact_approximation(monkeypatch):
    import bimanual.evaluation.runner as runner

    monkeypatch.setattr(runner, "make_station", runner.make_station)  # restored after the test
    _benchmark("physics_cost")._override_plant(0.004, "similar")
    plant = station_plant(runner.make_station(load_scenario("handover")))
    assert plant.time_step() == 0.004
    assert plant.get_discrete_contact_approximation().name == "kSimilar"


def test_every_profiled_function_exists():
    profile = _trial_profile()
    profile._import_designs()
    missing = [t for categories in (profile.CATEGORIES, profile.DECISION_CATEGORIES)
               for targets in categories.values() for t in targets if profile._resolve(t) is None]
    assert missing == []


def _benchmark(name: str):
    spec = importlib.util.spec_from_file_location(f"bench_{name}", ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_speed_figures_say_how_far_each_is_from_its_target(tmp_path):
    speed = _benchmark("speed")
    slow_trial = speed.figure(1.2, 2.5, True, "here")
    assert slow_trial["meets_target"] is False and slow_trial["ratio_to_target"] == 0.48
    fast_grasp = speed.figure(0.02, 0.1, False, "here")
    assert fast_grasp["meets_target"] is True and fast_grasp["ratio_to_target"] == 5.0
    sweep = tmp_path / "sweep.json"
    sweep.write_text('{"design": "signaling", "task": "handover", "trials": [{"wall_time_s": 60}, {"wall_time_s": 180}]}')
    (name, row), = speed.sweep_figure(sweep).items()
    assert name == "2 signaling/handover trials on 2 workers (min)" and row["value"] == 2.0
    sweep.write_text('{"trials": []}')
    with pytest.raises(ValueError, match="sweep.json: expected a benchmark JSON"):
        speed.sweep_figure(sweep)
    build = tmp_path / "build.json"
    build.write_text('{"design": "signaling", "task": "handover", "commit": "abc", "median_cpu_s": '
                     '{"text": {"total": 0.4, "spawn": 0.1}, "files": {"total": 2.0, "spawn": 0.2}}}')
    row = speed.build_figure(build)
    assert row["cell"] == "signaling/handover" and row["median_cpu_s"] == {"text": 0.4, "files": 2.0}
    build.write_text("{}")
    with pytest.raises(ValueError, match="build.json: expected a benchmarks/build_cost.py JSON"):
        speed.build_figure(build)


def test_depth_point_cloud_holds_the_point_clouds_points_without_colour(shared_bin):
    station, context = shared_bin
    camera = "camera_bin_source_0"
    coloured = station.GetOutputPort(f"{camera}.point_cloud").Eval(context)
    depth_only = station.GetOutputPort(f"{camera}.depth_point_cloud").Eval(context)
    assert depth_only.has_xyzs() and not depth_only.has_rgbs()
    np.testing.assert_array_equal(depth_only.xyzs(), coloured.xyzs())


def test_cameras_render_the_plants_state_from_their_own_scene_graph(shared_bin):
    station, _ = shared_bin
    plant = station_plant(station)
    assert station.GetSubsystemByName("scene_graph").RendererCount() == 0  # nothing to update per step
    assert station.GetSubsystemByName("render_scene_graph").RendererCount() == 1
    region = load_scenario("shared_bin").regions["bin_source"]
    body = plant.get_body(sorted(plant.GetFloatingBaseBodies())[0])
    depths = []
    for height in (-5.0, 0.15):  # out of sight, then in the middle of the bin
        context = station.CreateDefaultContext()
        plant_context = plant.GetMyMutableContextFromRoot(context)
        X_WR = region_pose(plant, plant_context, region)
        p_WO = X_WR.multiply(np.array([0.0, 0.0, height]))
        plant.SetFreeBodyPose(plant_context, body, RigidTransform(p_WO))
        depths.append(station.GetOutputPort(f"{region.cameras[0]}.depth_image").Eval(context).data.copy())
    closer = np.nan_to_num(depths[1], posinf=9.0) < np.nan_to_num(depths[0], posinf=9.0) - 0.01
    assert closer.sum() > 100  # the object moved into view: the render poses follow the plant's state


def test_crop_near_the_faces_of_a_rotated_region_keeps_the_reference_points(shared_bin):
    """Points a hair inside and outside each face of a turned region: the near-region pre-test
    drops none that the full transform keeps."""
    from pydrake.math import RollPitchYaw

    region = load_scenario("shared_bin").regions["bin_source"]
    X_WR = RigidTransform(RollPitchYaw(0.3, -0.2, 0.9), [0.4, -0.3, 0.2])
    rng = np.random.default_rng(3)
    center, half = np.asarray(region.center), 0.5 * np.asarray(region.size)
    n = 6000
    p_RP = rng.uniform(center - half, center + half, size=(n, 3))
    axis = rng.integers(0, 3, n)
    side = rng.choice([-1.0, 1.0], n)
    p_RP[np.arange(n), axis] = center[axis] + side * half[axis] + rng.uniform(-1e-6, 1e-6, n)
    cloud = PointCloud(n, Fields(BaseField.kXYZs))
    cloud.mutable_xyzs()[:] = X_WR.multiply(p_RP.T).astype(np.float32)
    expected = crop_to_region(fuse_clouds([cloud]), X_WR, region)
    got = _crop(cloud, X_WR, region, None, 0.01)
    assert 0.2 * n < got.size() < 0.8 * n  # points on both sides of the faces
    np.testing.assert_array_equal(got.xyzs(), expected.xyzs())


def test_gripper_model_of_the_parsed_plant_equals_a_fresh_parse(monkeypatch):
    """The WSG model is parsed once and re-posed per finger position: the same boxes, to the bit,
    as a model parsed for that position alone, whatever positions came before."""
    from bimanual.skills import grasping

    positions = [0.055, 0.0, *np.random.default_rng(0).uniform(0.0, 0.055, 6)]
    cached = [grasping.wsg_gripper_model.__wrapped__(f) for f in positions]
    monkeypatch.setattr(grasping, "_wsg_plant", grasping._wsg_plant.__wrapped__)  # parse at every call
    for f, model in zip(positions, cached):
        fresh = grasping.wsg_gripper_model.__wrapped__(f)
        np.testing.assert_array_equal(model.boxes_G, fresh.boxes_G)
        np.testing.assert_array_equal(model.closing_G, fresh.closing_G)


def test_the_planner_benchmark_compares_a_revision_plan_for_plan():
    """``qcqp_planner.py --compare REV`` times the solver of a git revision beside this one's, and
    says whether both plan the same key frames (HEAD: the same code)."""
    side = _benchmark("qcqp_planner").compare("HEAD", 2)
    assert side["revision"] == "HEAD" and side["same_key_frames"] is True
    assert {"now_plan_cpu_ms", "then_plan_cpu_ms", "now_step_wall_ms", "then_step_wall_ms"} <= set(side)
    assert all(side[k] > 0 for k in ("now_plan_cpu_ms", "then_plan_cpu_ms"))


def test_a_transform_of_some_columns_equals_those_columns_of_the_whole():
    """``_crop`` transforms only the points near the region: what ``RigidTransform.multiply``
    gives a column does not depend on the others (whatever the number of columns)."""
    from pydrake.math import RollPitchYaw

    rng = np.random.default_rng(0)
    for _ in range(20):
        X = RigidTransform(RollPitchYaw(*rng.uniform(-3, 3, 3)), rng.uniform(-1, 1, 3)).inverse()
        p = rng.uniform(-2, 2, (3, 3000)).astype(np.float32)
        whole = X.multiply(p)
        for n in (1, 2, 5, 13, 17, 257):
            columns = np.sort(rng.choice(3000, n, replace=False))
            np.testing.assert_array_equal(X.multiply(p[:, columns]), whole[:, columns])


def test_physics_cost_diff_ik_override_sets_the_ik_and_the_drivers_interpolator_period(monkeypatch):
    import bimanual.station.iiwa_driver as iiwa_driver
    from pydrake.systems.framework import DiagramBuilder

    from bimanual.skills.motion import PoseController, add_pose_controller

    monkeypatch.setattr(PoseController, "__init__", PoseController.__init__)  # restored after the test
    monkeypatch.setattr(iiwa_driver, "kIiwaLcmStatusPeriod", iiwa_driver.kIiwaLcmStatusPeriod)
    physics_cost = _benchmark("physics_cost")
    physics_cost._override_diff_ik_period(0.003)
    physics_cost._override_diff_ik_period(0.006)  # a later override replaces the earlier
    scenario = load_scenario("handover")
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scenario))
    controller = add_pose_controller(builder, station, scenario, "left")
    assert controller.integrator().get_parameters().get_time_step() == 0.006
    interpolator = station.GetSubsystemByName("iiwa_left.driver").GetSubsystemByName("velocity_interpolator")
    periods = [s.GetUniquePeriodicDiscreteUpdateAttribute() for s in interpolator.GetSystems()]
    assert [a.period_sec() for a in periods if a is not None] == [0.006]

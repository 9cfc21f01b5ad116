"""The station: builds from every scenario, exports its ports, holds still, and its cameras see."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from pydrake.geometry import QueryObject
from pydrake.manipulation import SchunkWsgDriver
from pydrake.multibody.parsing import GetScopedFrameByName
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from bimanual.station.camera_window import camera_window, full_focal
from bimanual.station.scenario import SCENARIO_NAMES, load_scenario, region_corners
from bimanual.station.builder import (
    connect_constant_commands,
    default_commands,
    make_station,
    region_pose,
    regions_outside_image,
    station_plant,
)

IIWA_INPUTS = ("position",)
IIWA_OUTPUTS = ("position_commanded", "position_measured", "velocity_estimated", "state_estimated",
                "torque_commanded", "torque_measured", "torque_external")
WSG_INPUTS = ("position", "force_limit")
WSG_OUTPUTS = ("state_measured", "force_measured")
CAMERA_OUTPUTS = ("rgb_image", "depth_image", "point_cloud")
STATION_OUTPUTS = ("body_poses", "query_object", "contact_results", "plant_state")


@pytest.fixture(scope="session", params=SCENARIO_NAMES)
def built(request):
    """(scenario, station, context) for each named scenario, built once per module."""
    scenario = load_scenario(request.param)
    station = make_station(scenario)
    return scenario, station, station.CreateDefaultContext()


def _input_names(system) -> set[str]:
    return {system.get_input_port(i).get_name() for i in range(system.num_input_ports())}


def _output_names(system) -> set[str]:
    return {system.get_output_port(i).get_name() for i in range(system.num_output_ports())}


def test_station_has_no_continuous_state(built):
    """The plant and the drivers are discrete: the simulator steps from event to event, no integrator between."""
    _, _, context = built
    assert context.num_continuous_states() == 0
    assert context.num_discrete_state_groups() > 0


def test_station_has_plant_instances_and_ports(built):
    scenario, station, _ = built
    plant = station_plant(station)
    for instance in ("iiwa_left", "wsg_left", "iiwa_right", "wsg_right"):
        assert plant.HasModelInstanceNamed(instance)
    assert plant.num_actuated_dofs() == 2 * (7 + 2)
    inputs, outputs = _input_names(station), _output_names(station)
    for arm in scenario.arms.values():
        assert {f"{arm.iiwa}.{p}" for p in IIWA_INPUTS} <= inputs
        assert {f"{arm.iiwa}.{p}" for p in IIWA_OUTPUTS} <= outputs
        assert {f"{arm.wsg}.{p}" for p in WSG_INPUTS} <= inputs
        assert {f"{arm.wsg}.{p}" for p in WSG_OUTPUTS} <= outputs
    for camera in scenario.cameras:
        assert {f"{camera.name}.{p}" for p in CAMERA_OUTPUTS} <= outputs
    assert set(STATION_OUTPUTS) <= outputs


def test_holding_the_default_posture_for_two_seconds(built):
    """Only the position inputs are connected (force limit defaults); every joint stays put."""
    scenario = built[0]
    station = make_station(scenario)  # its own: a station added to a builder gets a parent
    builder = DiagramBuilder()
    builder.AddSystem(station)
    connect_constant_commands(builder, station, default_commands(station, scenario))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant = station_plant(station)
    plant_context = plant.GetMyContextFromRoot(simulator.get_context())
    instances = [plant.GetModelInstanceByName(n) for arm in scenario.arms.values() for n in (arm.iiwa, arm.wsg)]
    q0 = {i: plant.GetPositions(plant_context, i).copy() for i in instances}
    simulator.AdvanceTo(2.0)
    for instance in instances:
        drift = np.abs(plant.GetPositions(plant_context, instance) - q0[instance])
        assert drift.max() < 1e-3, f"{plant.GetModelInstanceName(instance)} drifted {drift.max():.2e}"


def _grip_force(scenario, width: float) -> float:
    """The left gripper's grip force (N) commanded closed with its fingers ``width`` apart."""
    station = make_station(scenario)
    context = station.CreateDefaultContext()
    plant = station_plant(station)
    wsg = plant.GetModelInstanceByName(scenario.arms["left"].wsg)
    plant.SetPositions(plant.GetMyContextFromRoot(context), wsg, [-width / 2, width / 2])
    station.GetInputPort("wsg_left.position").FixValue(context, [0.0])
    return float(station.GetOutputPort("wsg_left.force_measured").Eval(context)[0])


def test_a_closed_gripper_squeezes_a_thin_object_at_its_force_limit():
    scenario = load_scenario("handover")
    for width in (0.01, 0.028, 0.08):  # thinner than the gelatin box's 2.8 cm up to a wide box
        assert _grip_force(scenario, width) == pytest.approx(scenario.arms["left"].wsg_force_limit)
    # The controller's own default gain (200 N/m) would squeeze a 2.8 cm box with 5.6 N.
    scenario.arms["left"].wsg_driver = SchunkWsgDriver(pid_gains=[200.0, 0.0, 5.0])
    assert _grip_force(scenario, 0.028) == pytest.approx(5.6)


def _world_cloud(station, context, camera: str) -> np.ndarray:
    """Returns the finite points of a camera's world-frame cloud, shape (N, 3)."""
    cloud = station.GetOutputPort(f"{camera}.point_cloud").Eval(context)
    xyz = cloud.xyzs().T
    return xyz[np.all(np.isfinite(xyz), axis=1)]


def test_every_region_is_in_view_of_its_cameras(built):
    """Each region's box (a bin, the hand-over zone) projects inside each of its cameras' images,
    and nothing blocks the line of sight to its centre."""
    scenario, station, context = built
    plant = station_plant(station)
    plant_context = plant.GetMyContextFromRoot(context)
    for region_name, region in scenario.regions.items():
        X_WR = region_pose(plant, plant_context, region)
        p_WR = X_WR.multiply(np.vstack([region_corners(region), region.center]).T)
        for camera_name in region.cameras:
            camera = scenario.camera(camera_name)
            intrinsics = camera.MakeCameras()[1].core().intrinsics()
            X_WC = GetScopedFrameByName(plant, camera.X_PB.base_frame).CalcPoseInWorld(plant_context)
            p_CR = X_WC.inverse().multiply(p_WR)
            assert np.all(p_CR[2] > 0), f"{camera_name}: {region_name} is behind the camera"
            uv = (intrinsics.intrinsic_matrix() @ p_CR)[:2] / p_CR[2]
            assert np.all((uv >= 0) & (uv < [[intrinsics.width()], [intrinsics.height()]])), (
                f"{camera_name}: part of {region_name} is outside the image"
            )
            u, v = np.round(uv[:, -1]).astype(int)
            depth = station.GetOutputPort(f"{camera_name}.depth_image").Eval(context).data[v, u, 0]
            assert depth >= p_CR[2, -1] - 0.5 * min(region.size), f"{camera_name}: {region_name} is occluded"


def test_every_camera_sees_the_inside_of_its_bin(built):
    """Each bin camera has thousands of points inside the bin (walls, floor, objects)."""
    scenario, station, context = built
    plant = station_plant(station)
    plant_context = plant.GetMyContextFromRoot(context)
    for region_name, region in _bins(scenario):
        X_WR = region_pose(plant, plant_context, region)
        for camera in region.cameras:
            p_RP = X_WR.inverse().multiply(_world_cloud(station, context, camera).T).T
            inside = np.all(np.abs(p_RP - region.center) <= 0.5 * np.asarray(region.size) + 0.01, axis=1)
            assert inside.sum() > 2000, f"{camera} has only {inside.sum()} points in {region_name}"


def _bins(scenario):
    return [(name, region) for name, region in scenario.regions.items() if name.startswith("bin_")]


def test_point_clouds_lie_on_known_geometry(built):
    """Points inside the bins are within 3 mm of the scene's collision geometry (the bin cameras
    render 320x240, a pixel about 3.5 mm wide on the bin floor)."""
    scenario, station, context = built
    query: QueryObject = station.GetOutputPort("query_object").Eval(context)
    plant = station_plant(station)
    plant_context = plant.GetMyContextFromRoot(context)
    rng = np.random.default_rng(0)
    for region_name, region in _bins(scenario):
        X_WR = region_pose(plant, plant_context, region)
        for camera in region.cameras:
            p_WP = _world_cloud(station, context, camera)
            p_RP = X_WR.inverse().multiply(p_WP.T).T
            inside = np.all(np.abs(p_RP - region.center) <= 0.5 * np.asarray(region.size), axis=1)
            sample = p_WP[inside][rng.choice(inside.sum(), size=min(300, inside.sum()), replace=False)]
            distances = [
                min((abs(d.distance) for d in query.ComputeSignedDistanceToPoint(p, 0.01)), default=np.inf)
                for p in sample
            ]
            assert np.max(distances) < 3e-3, f"{camera}: a point is {np.max(distances) * 1e3:.1f} mm off"


@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_default_mode_uses_only_bundled_models(name):
    """Nothing in a default-mode station comes from (or could download) package://drake_models:
    the parser's package map has no drake_models (bimanual.station.models removes it), every model file
    is bundled, and the tests run with an empty Drake cache (tests/conftest.py)."""
    scenario = load_scenario(name)
    assert all(uri.startswith("package://bimanual/") for uri in scenario.model_files().values())
    station = make_station(scenario, canonical=False)
    assert station_plant(station).num_model_instances() == 2 + len(scenario.model_files())


@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_canonical_mode_loads_every_scenario(name, shared_drake_models):
    """With Drake's own models (from a local drake_models copy) every scenario builds and renders."""
    scenario = load_scenario(name)
    station = make_station(scenario, canonical=True, drake_models=shared_drake_models)
    plant = station_plant(station)
    inspector = station.GetSubsystemByName("scene_graph").model_inspector()
    link = plant.GetBodyByName("iiwa_link_3", plant.GetModelInstanceByName("iiwa_left"))
    visuals = plant.GetVisualGeometriesForBody(link)
    assert visuals and all(type(inspector.GetShape(g)).__name__ == "Mesh" for g in visuals)
    context = station.CreateDefaultContext()
    camera = scenario.cameras[0].name
    depth = station.GetOutputPort(f"{camera}.depth_image").Eval(context).data
    assert np.isfinite(depth).mean() > 0.5


def test_each_camera_renders_the_window_of_its_regions(built):
    """Every region camera's image is the window of its full image that holds its regions' boxes
    (``camera_window``): the full image's focal length and pixel grid, the window the poses give."""
    scenario, station, context = built
    plant = station_plant(station)
    plant_context = plant.GetMyContextFromRoot(context)
    for camera in scenario.cameras:
        if not any(camera.name in r.cameras for r in scenario.regions.values()):
            continue
        intrinsics = camera.MakeCameras()[1].core().intrinsics()
        focal = intrinsics.focal_y()
        assert intrinsics.focal_x() == focal, camera.name
        full_height = round(2.0 * focal * np.tan(np.radians(22.5)))  # the files' 45 degrees
        window = camera_window(scenario, plant, plant_context, camera.name, (full_height * 4 // 3, full_height),
                               full_focal(full_height, 45.0))
        assert (intrinsics.width(), intrinsics.height()) == (window.width, window.height), camera.name
        assert (intrinsics.center_x(), intrinsics.center_y()) == (window.center_x, window.center_y), camera.name
        assert focal == pytest.approx(window.focal, rel=1e-12), camera.name


def test_every_region_lies_wholly_in_the_images_of_its_cameras(built):
    scenario, station, context = built
    plant = station_plant(station)
    plant_context = plant.GetMyContextFromRoot(context)
    assert {c.name: regions_outside_image(scenario, c, plant, plant_context) for c in scenario.cameras} == {
        c.name: [] for c in scenario.cameras}


def test_a_camera_whose_image_misses_part_of_its_region_warns_naming_both():
    scenario = load_scenario("handover")
    camera = next(c for c in scenario.cameras if c.name == "camera_bin_left_0")
    camera.width, camera.height = 100, 100  # its window, stale: the bin's far side falls outside
    with pytest.warns(UserWarning, match="camera 'camera_bin_left_0' sees only part of region\\(s\\) bin_left"):
        make_station(scenario)


def test_a_window_renders_the_full_image_s_pixels():
    """A camera's window gives the depths of the same pixels of its full image (to float32 rounding)."""
    scenario = load_scenario("handover")
    full = copy.deepcopy(scenario)
    name = "camera_handover_0"
    camera = next(c for c in full.cameras if c.name == name)
    camera.width, camera.height, camera.center_x, camera.center_y = 640, 480, None, None
    stations = [make_station(s) for s in (scenario, full)]
    window, whole = (s.GetOutputPort(f"{name}.depth_image").Eval(s.CreateDefaultContext()).data[..., 0]
                     for s in stations)
    intrinsics = scenario.camera(name).MakeCameras()[1].core().intrinsics()
    u0, v0 = round(319.5 - intrinsics.center_x()), round(239.5 - intrinsics.center_y())
    part = whole[v0:v0 + window.shape[0], u0:u0 + window.shape[1]]
    np.testing.assert_array_equal(np.isfinite(part), np.isfinite(window))
    seen = np.isfinite(part)
    assert seen.mean() > 0.5
    np.testing.assert_allclose(window[seen], part[seen], atol=1e-4)

"""Region clouds: points on the surfaces, outward normals, bin walls removed."""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.perception import BaseField, Fields, PointCloud

from bimanual.skills.perception import (
    Box,
    camera_pose,
    points_in_boxes,
    region_cloud,
    region_model_boxes,
    remove_bin_walls,
)
from bimanual.station.scenario import Region
from bimanual.station.spawning import object_bounds, object_body, object_scene

SUGAR = "004_sugar_box"


@pytest.fixture(scope="session")
def sugar_scene():
    """The sugar box lying flat in the middle of bin_left, settled."""
    region_z = 0.015  # bin floor top in bin_base
    X_WB = RigidTransform([0.1, 1.05, 0.0])  # bin_left::bin_base in handover.yaml
    half_z = -object_bounds(SUGAR)[0, 2]
    X_WO = X_WB.multiply(RigidTransform([0.0, 0.0, region_z + half_z + 0.001]))
    return object_scene(SUGAR, np.random.default_rng(0), X_WO=X_WO, settle_s=0.3)


def _distances(scene, p_WP: np.ndarray, only_object: bool = False) -> np.ndarray:
    """Returns each point's smallest |signed distance| to the scene's (or the object's) geometry."""
    query = scene.station.GetOutputPort("query_object").Eval(scene.station_context)
    object_ids = set(scene.plant.GetCollisionGeometriesForBody(object_body(scene.plant, scene.instance)))
    distances = []
    for p in p_WP:
        results = query.ComputeSignedDistanceToPoint(p, threshold=0.05)
        d = [abs(r.distance) for r in results if not only_object or r.id_G in object_ids]
        distances.append(min(d, default=np.inf))
    return np.array(distances)


def test_fused_cloud_lies_on_the_object_and_bin_surfaces(sugar_scene):
    cloud = region_cloud(sugar_scene.station, sugar_scene.station_context, sugar_scene.scenario, "bin_left")
    assert cloud.size() > 5000 and cloud.has_normals()
    p_WP = cloud.xyzs().T[np.random.default_rng(1).choice(cloud.size(), 1500, replace=False)]
    distances = _distances(sugar_scene, p_WP)
    # The bin cameras render 320x240, a pixel about 3.5 mm wide on the bin floor: points lie 1-2 mm
    # from the surfaces they sample, a few on faces seen at a grazing angle up to 3 mm.
    assert np.max(distances) < 0.003 and np.quantile(distances, 0.95) < 0.0025


def test_top_face_normals_point_up(sugar_scene):
    cloud = region_cloud(sugar_scene.station, sugar_scene.station_context, sugar_scene.scenario, "bin_left")
    X_WO = sugar_scene.X_WO()
    p_OP = X_WO.inverse().multiply(cloud.xyzs()).T
    lower, upper = object_bounds(SUGAR)
    interior = np.all(np.abs(p_OP[:, :2]) < upper[:2] - 0.01, axis=1) & (np.abs(p_OP[:, 2] - upper[2]) < 0.002)
    assert interior.sum() > 100
    n_W = cloud.normals().T[interior]
    angle = np.degrees(np.arccos(np.clip(n_W @ X_WO.rotation().col(2), -1, 1)))
    assert angle.max() < 5.0
    np.testing.assert_allclose(np.linalg.norm(cloud.normals(), axis=0), 1.0, atol=1e-5)


def test_wall_removal_leaves_only_the_object(sugar_scene):
    cloud = region_cloud(
        sugar_scene.station, sugar_scene.station_context, sugar_scene.scenario, "bin_left", remove_walls=True
    )
    assert cloud.size() > 300
    distances = _distances(sugar_scene, cloud.xyzs().T, only_object=True)
    assert np.max(distances) < 0.003 and np.quantile(distances, 0.95) < 0.0025  # as on the surfaces above
    assert cloud.xyzs()[2].min() > 0.015 + 0.01 - 1e-6  # 1 cm above the bin floor


def test_bin_boxes_and_camera_pose(sugar_scene):
    region = sugar_scene.scenario.regions["bin_left"]
    boxes = region_model_boxes(sugar_scene.station, sugar_scene.station_context, region)
    assert len(boxes) == 6  # floor, four walls, ramp
    zone = sugar_scene.scenario.regions["handover_zone"]
    assert region_model_boxes(sugar_scene.station, sugar_scene.station_context, zone) == []
    camera = sugar_scene.scenario.cameras[0]
    sensor = sugar_scene.station.GetSubsystemByName(f"rgbd_sensor_{camera.name}")
    sensor_context = sensor.GetMyContextFromRoot(sugar_scene.simulator.get_context())
    X_WC = sensor.body_pose_in_world_output_port().Eval(sensor_context)
    assert camera_pose(sugar_scene.plant, sugar_scene.plant_context, camera).IsNearlyEqualTo(X_WC, 1e-9)


def _cloud(p: np.ndarray) -> PointCloud:
    cloud = PointCloud(len(p), Fields(BaseField.kXYZs | BaseField.kNormals))
    cloud.mutable_xyzs()[:] = p.T
    cloud.mutable_normals()[:] = np.array([[0, 0, 1.0]] * len(p)).T
    return cloud


def test_remove_bin_walls_keeps_the_inside_margin():
    region = Region(frame="world", center=[0, 0, 0.1], size=[0.4, 0.4, 0.2])
    ramp = Box(RigidTransform([0.15, 0.0, 0.1]), np.array([0.02, 0.4, 0.2]))
    p = np.array([[0, 0, 0.005], [0, 0, 0.015], [0.195, 0, 0.1], [0.185, 0, 0.1], [0.15, 0, 0.1], [0, 0, 0.19]])
    kept = remove_bin_walls(_cloud(p), RigidTransform(), region, margin=0.01, boxes=[ramp])
    np.testing.assert_allclose(kept.xyzs().T, p[[1, 3, 5]], atol=1e-7)
    np.testing.assert_array_equal(points_in_boxes(p, [ramp]), [False, False, False, False, True, False])

"""Point clouds: fusing drops nothing but blanks, cropping keeps exactly what is inside."""

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import BaseField, Fields, PointCloud

from bimanual.skills.perception import (LookReuse, _crop, _off_walls, camera_cloud, crop_to_region,
                                        exact_normal_clearance, fuse_camera_clouds, fuse_clouds, points_in_boxes)
from bimanual.station.geometry import Box, half_space_box
from bimanual.station.scenario import Region, load_scenario
from bimanual.station.builder import make_station, region_pose, station_plant


def _cloud(p: np.ndarray) -> PointCloud:
    cloud = PointCloud(len(p), Fields(BaseField.kXYZs | BaseField.kRGBs))
    cloud.mutable_xyzs()[:] = p.T
    cloud.mutable_rgbs()[:] = np.arange(len(p)) % 256
    return cloud


def test_crop_in_a_rotated_region_frame():
    region = Region(frame="world", center=[0.1, 0, 0], size=[0.2, 0.1, 0.1])
    X_WR = RigidTransform(RotationMatrix.MakeZRotation(np.pi / 2), [1.0, 0, 0])  # R_x along W_y
    p_R = np.array([[0.1, 0, 0], [0.19, 0.04, 0.04], [0.21, 0, 0], [0.1, 0.06, 0]])
    cropped = crop_to_region(_cloud(X_WR.multiply(p_R.T).T), X_WR, region)
    np.testing.assert_allclose(cropped.xyzs().T, X_WR.multiply(p_R[:2].T).T)
    np.testing.assert_array_equal(cropped.rgbs()[0], [0, 1])  # the fields travel with the points


def test_fuse_drops_only_non_finite_points():
    a = _cloud(np.array([[0, 0, 0], [np.inf, 0, 0], [1, 1, 1.0]]))
    b = _cloud(np.array([[np.nan, np.nan, np.nan], [2, 2, 2.0]]))
    fused = fuse_clouds([a, b])
    np.testing.assert_allclose(fused.xyzs().T, [[0, 0, 0], [1, 1, 1], [2, 2, 2]])


def test_depth_only_cameras_fuse_when_one_sees_nothing_of_the_region():
    # A depth cloud (<camera>.depth_point_cloud) has no RGB; a camera whose crop is empty must give a
    # cloud with the same fields as the others, or Concatenate refuses to fuse them.
    region = Region(frame="world", center=[0, 0, 0.05], size=[0.2, 0.2, 0.1])
    rng = np.random.default_rng(0)
    plane = np.c_[rng.uniform(-0.09, 0.09, (400, 2)), np.full(400, 0.02)]
    seen, unseen = PointCloud(400, Fields(BaseField.kXYZs)), PointCloud(1, Fields(BaseField.kXYZs))
    seen.mutable_xyzs()[:] = plane.T
    unseen.mutable_xyzs()[:] = [[1.0], [1.0], [1.0]]  # outside the region
    for clouds in ([seen, unseen], [unseen, seen], [unseen]):
        fused = fuse_camera_clouds(clouds, [np.array([0, 0, 1.0])] * len(clouds), RigidTransform(), region)
        assert fused.has_normals() and not fused.has_rgbs()
        assert (fused.size() > 100) == (seen in clouds)


def _bent_sheet(rng: np.random.Generator, n: int = 6000) -> PointCloud:
    """A cloud on a sheet folded along x = 0 (a roof: z = 0.05 - 0.3 |x|), XYZ only."""
    xy = rng.uniform(-0.09, 0.09, (n, 2))
    cloud = PointCloud(n, Fields(BaseField.kXYZs))
    cloud.mutable_xyzs()[:] = np.c_[xy, 0.05 - 0.3 * np.abs(xy[:, 0])].T
    return cloud


def test_no_normal_boxes_keep_the_normals_away_from_them():
    # Points inside a no_normals box get no fit (a unit normal toward the camera); every point
    # farther than the fit's radius from the box has the normal it has without the box, and the
    # fused points exact_normal_clearance away from it too.
    region = Region(frame="world", center=[0, 0, 0.03], size=[0.2, 0.2, 0.1])
    raw, p_WC = _bent_sheet(np.random.default_rng(3)), np.array([0.0, 0.0, 1.0])
    box = Box(RigidTransform([0.02, 0.0, 0.04]), np.array([0.06, 0.3, 0.1]))
    plain = camera_cloud(raw, RigidTransform(), region, p_WC, 0.005, 0.01)
    skipped = camera_cloud(raw, RigidTransform(), region, p_WC, 0.005, 0.01, no_normals=[box])
    np.testing.assert_array_equal(plain.xyzs(), skipped.xyzs())
    p_WP = plain.xyzs().T
    inside, far = points_in_boxes(p_WP, [box]), ~points_in_boxes(p_WP, [box], margin=0.01)
    assert inside.sum() > 300 and far.sum() > 300
    np.testing.assert_array_equal(skipped.normals()[:, far], plain.normals()[:, far])
    toward = p_WC[:, None] - p_WP[inside].T
    np.testing.assert_allclose(skipped.normals()[:, inside], toward / np.linalg.norm(toward, axis=0), atol=1e-6)
    assert not np.allclose(skipped.normals()[:, inside], plain.normals()[:, inside], atol=0.05)
    fused = [fuse_camera_clouds([raw], [p_WC], RigidTransform(), region, no_normals=boxes) for boxes in ([], [box])]
    np.testing.assert_array_equal(fused[0].xyzs(), fused[1].xyzs())
    clear = ~points_in_boxes(fused[0].xyzs().T, [box], margin=exact_normal_clearance())
    assert clear.sum() > 100
    np.testing.assert_array_equal(fused[0].normals()[:, clear], fused[1].normals()[:, clear])


def test_half_space_box_holds_the_far_side_of_its_plane():
    normal, offset = np.array([0.0, -1.0, 0.0]), 0.02  # the points with y >= -0.02
    box = half_space_box(normal, offset)
    p_WP = np.array([[0.3, -0.01, 0.1], [-2.0, 5.0, -1.0], [0.3, -0.03, 0.1], [0.0, -0.0201, 0.0]])
    np.testing.assert_array_equal(points_in_boxes(p_WP, [box]), [True, True, False, False])
    tilted = half_space_box(np.array([1.0, 1.0, 0.0]), 0.0)
    np.testing.assert_array_equal(points_in_boxes(np.array([[-1.0, 0.5, 3.0], [1.0, -0.5, 3.0]]), [tilted]),
                                  [True, False])


def test_fused_bin_cloud_holds_every_camera():
    scenario = load_scenario("handover")
    station = make_station(scenario)
    context = station.CreateDefaultContext()
    plant = station_plant(station)
    region = scenario.regions["bin_left"]
    X_WR = region_pose(plant, plant.GetMyContextFromRoot(context), region)
    per_camera = [station.GetOutputPort(f"{c}.point_cloud").Eval(context) for c in region.cameras]
    inside = [crop_to_region(fuse_clouds([c]), X_WR, region).size() for c in per_camera]
    fused = crop_to_region(fuse_clouds(per_camera), X_WR, region)
    assert min(inside) > 2000 and fused.size() == sum(inside)


def test_camera_crop_keeps_what_the_region_and_wall_tests_keep():
    # _crop's one pass keeps the points crop_to_region, then the bin's wall margin and the wall
    # boxes keep, in order, also points exactly on the region's faces and in a rotated frame.
    rng = np.random.default_rng(7)
    region = Region(frame="world", center=[0.05, -0.02, 0.1], size=[0.3, 0.2, 0.15])
    X_WR = RigidTransform(RotationMatrix.MakeZRotation(0.4) @ RotationMatrix.MakeXRotation(0.1), [0.5, 0.2, 0.3])
    center, half = np.asarray(region.center), 0.5 * np.asarray(region.size)
    p_R = center + rng.uniform(-1.2, 1.2, (4000, 3)) * half
    on = rng.random(4000) < 0.3
    face = rng.integers(0, 3, 4000)
    p_R[on, face[on]] = center[face[on]] + rng.choice([-1.0, 1.0], on.sum()) * half[face[on]]
    p_R[::50] = np.nan  # pixels that saw nothing
    cloud = _cloud(X_WR.multiply(p_R.T).T)
    walls = [Box(X_WR.multiply(RigidTransform(center + [0.1, 0, 0])), np.array([0.05, 0.3, 0.3]))]
    for margin in (0.0, 0.01):
        cropped = _crop(cloud, X_WR, region, walls, margin)
        expected = crop_to_region(fuse_clouds([cloud]), X_WR, region)
        p_RP = X_WR.inverse().multiply(expected.xyzs()).T
        keep = _off_walls(p_RP, region, margin) & ~points_in_boxes(expected.xyzs().T, walls, margin)
        assert 500 < keep.sum() < expected.size()
        np.testing.assert_array_equal(cropped.xyzs(), expected.xyzs()[:, keep])
        np.testing.assert_array_equal(cropped.rgbs(), expected.rgbs()[:, keep])
    np.testing.assert_array_equal(_crop(cloud, X_WR, region, None, 0.01).xyzs(), expected.xyzs())


def test_a_coarser_thinning_fits_fewer_points_of_the_same_surface():
    region = Region(frame="world", center=[0, 0, 0.03], size=[0.2, 0.2, 0.1])
    raw, p_WC = _bent_sheet(np.random.default_rng(3)), np.array([0.0, 0.0, 1.0])
    half = camera_cloud(raw, RigidTransform(), region, p_WC, 0.005, 0.01)
    np.testing.assert_array_equal(camera_cloud(raw, RigidTransform(), region, p_WC, 0.005, 0.01,
                                               thin_size=0.0025).xyzs(), half.xyzs())
    whole = camera_cloud(raw, RigidTransform(), region, p_WC, 0.005, 0.01, thin_size=0.005)
    assert whole.size() < 0.5 * half.size()
    # the sheet's normals (its slope is 0.3 either side of x = 0) come out the same away from the crease
    p = whole.xyzs().T
    away = np.abs(p[:, 0]) > 0.02
    expected = np.c_[0.3 * np.sign(p[away, 0]), np.zeros(away.sum()), np.ones(away.sum())] / np.hypot(0.3, 1.0)
    np.testing.assert_allclose(whole.normals()[:, away].T, expected, atol=0.02)


def _jittered(cloud: PointCloud, shift: float, colour: int | None = None) -> PointCloud:
    """A copy of a cloud with every point moved by ``shift`` along z (and, if given, one colour changed)."""
    copy = PointCloud(cloud.size(), cloud.fields())
    copy.mutable_xyzs()[:] = cloud.xyzs() + np.float32(shift) * np.array([[0], [0], [1]], dtype=np.float32)
    if cloud.has_rgbs():
        copy.mutable_rgbs()[:] = cloud.rgbs()
        if colour is not None:
            copy.mutable_rgbs()[0, 0] = colour
    return copy


def test_a_look_at_the_same_points_reuses_the_last_fitted_cloud():
    # A camera whose cropped points all lie within the tolerance of the last fitted look's (the same
    # colours) gets that look's cloud back; points moved farther, another colour, other settings or
    # other no_normals boxes are fitted anew; every look is compared with the fitted one, not the last.
    region = Region(frame="world", center=[0, 0, 0.03], size=[0.2, 0.2, 0.1])
    sheet, p_WC = _bent_sheet(np.random.default_rng(3)), np.array([0.0, 0.0, 1.0])
    raw = _cloud(sheet.xyzs().T)
    reuse = LookReuse(tolerance=1e-5)
    first = camera_cloud(raw, RigidTransform(), region, p_WC, 0.005, 0.01, reuse=reuse)
    plain = camera_cloud(raw, RigidTransform(), region, p_WC, 0.005, 0.01)
    np.testing.assert_array_equal(first.normals(), plain.normals())
    assert camera_cloud(_jittered(raw, 4e-6), RigidTransform(), region, p_WC, 0.005, 0.01, reuse=reuse) is first
    assert (reuse.hits, reuse.misses) == (1, 1)
    assert camera_cloud(_jittered(raw, 8e-6), RigidTransform(), region, p_WC, 0.005, 0.01, reuse=reuse) is first
    moved = camera_cloud(_jittered(raw, 2e-5), RigidTransform(), region, p_WC, 0.005, 0.01, reuse=reuse)
    assert moved is not first and (reuse.hits, reuse.misses) == (2, 2)
    assert camera_cloud(_jittered(raw, 2e-5), RigidTransform(), region, p_WC, 0.005, 0.01, reuse=reuse) is moved
    recoloured = _jittered(raw, 2e-5, colour=int(raw.rgbs()[0, 0]) ^ 1)
    assert camera_cloud(recoloured, RigidTransform(), region, p_WC, 0.005, 0.01, reuse=reuse) is not moved
    assert camera_cloud(raw, RigidTransform(), region, p_WC, 0.005, 0.01, thin_size=0.005, reuse=reuse) is not first
    box = Box(RigidTransform([0.02, 0.0, 0.04]), np.array([0.06, 0.3, 0.1]))
    boxed = camera_cloud(raw, RigidTransform(), region, p_WC, 0.005, 0.01, no_normals=[box], reuse=reuse)
    assert boxed is not first
    assert camera_cloud(raw, RigidTransform(), region, p_WC, 0.005, 0.01, no_normals=[box], reuse=reuse) is boxed
    moved_box = Box(RigidTransform([0.03, 0.0, 0.04]), box.size)
    other = camera_cloud(raw, RigidTransform(), region, p_WC, 0.005, 0.01, no_normals=[moved_box], reuse=reuse)
    assert other is not boxed

"""Antipodal grasp selection: the gripper model, the checks, the choice, and real lifts."""

import numpy as np
import pytest
from pydrake.geometry.optimization import HPolyhedron
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.perception import BaseField, Fields, PointCloud

from bimanual.skills.grasping import (
    BALANCE_SCALE,
    COST_TERMS,
    ExtentParams,
    GraspParams,
    GraspResult,
    boxes_overlap,
    cost_terms,
    extent_center,
    fingers_straddle,
    gripper_boxes,
    gripper_overlaps,
    open_gripper,
    remove_gripper_points,
    select_grasp,
    wsg_gripper_model,
    extent_axes,
    scene_free,
    wall_offsets,
)
from bimanual.planning.geofence import Plane, virtual_wall
from bimanual.skills.perception import subset
from bimanual.evaluation.lift_trial import lift_trial, select_bin_grasp
from bimanual.station.models import BUNDLED_MODELS, OBJECTS
from bimanual.station.geometry import Box
from bimanual.station.scenario import load_scenario
from bimanual.evaluation.tasks import inside_fixtures, place_apart, region_frames
from bimanual.station.spawning import (
    object_bounds,
    object_box,
    object_scene,
    random_object_pose,
    resting_poses,
    scenario_with_objects,
)


def box_surface_cloud(size, X_WB=RigidTransform(), spacing=0.005, faces=("+x", "-x", "+y", "-y", "+z")) -> PointCloud:
    """Points on some faces of a box, with outward normals (a synthetic 'camera' cloud)."""
    half = 0.5 * np.asarray(size)
    points, normals = [], []
    for face in faces:
        axis, sign = "xyz".index(face[1]), 1.0 if face[0] == "+" else -1.0
        u, v = [a for a in range(3) if a != axis]
        gu = np.arange(-half[u], half[u] + 1e-9, spacing)
        gv = np.arange(-half[v], half[v] + 1e-9, spacing)
        U, V = np.meshgrid(gu, gv)
        p = np.zeros((U.size, 3))
        p[:, u], p[:, v], p[:, axis] = U.ravel(), V.ravel(), sign * half[axis]
        n = np.zeros_like(p)
        n[:, axis] = sign
        points.append(p)
        normals.append(n)
    p_B, n_B = np.concatenate(points), np.concatenate(normals)
    cloud = PointCloud(len(p_B), Fields(BaseField.kXYZs | BaseField.kNormals))
    cloud.mutable_xyzs()[:] = X_WB.multiply(p_B.T)
    cloud.mutable_normals()[:] = X_WB.rotation().multiply(n_B.T)
    return cloud


def test_gripper_model_matches_the_wsg_file():
    gripper = wsg_gripper_model()
    assert gripper.boxes_G.shape == (3, 2, 3)  # palm, left finger, right finger
    np.testing.assert_allclose(gripper.closing_G[:, 0], [-0.058, 0.058], atol=1e-6)  # pads' inner faces
    assert abs(gripper.pad_center_G[1] - 0.108) < 0.001
    assert 0.11 < gripper.opening < 0.12


def test_separating_axis_test_agrees_with_an_exact_intersection():
    rng = np.random.default_rng(3)
    for _ in range(60):
        poses = [RigidTransform(RollPitchYaw(rng.uniform(-3, 3, 3)), rng.uniform(-0.1, 0.1, 3)) for _ in range(2)]
        halves = rng.uniform(0.01, 0.08, (2, 3))
        polytopes = [_posed_box(X, h) for X, h in zip(poses, halves)]
        exact = not polytopes[0].Intersection(polytopes[1]).IsEmpty()
        R = [X.rotation().matrix() for X in poses]
        p = [X.translation() for X in poses]
        assert bool(boxes_overlap(R[0], p[0], halves[0], R[1], p[1], halves[1])) == exact


def test_separating_axis_test_broadcasts_as_pair_by_pair():
    # Leading dimensions of every shape (B's half sizes shared): each pair decided as on its own.
    rng = np.random.default_rng(5)
    R_A, R_B = (np.array([RollPitchYaw(rng.uniform(-3, 3, 3)).ToRotationMatrix().matrix()
                          for _ in range(35)]).reshape(7, 5, 3, 3) for _ in range(2))
    p_A, p_B = rng.uniform(-0.1, 0.1, (7, 5, 3)), rng.uniform(-0.1, 0.1, (7, 5, 3))
    half_A, half_B = rng.uniform(0.01, 0.08, (7, 5, 3)), rng.uniform(0.01, 0.08, 3)
    batch = boxes_overlap(R_A, p_A, half_A, R_B, p_B, half_B)
    assert batch.shape == (7, 5) and 0 < batch.sum() < 35
    for i, j in np.ndindex(7, 5):
        assert batch[i, j] == boxes_overlap(R_A[i, j], p_A[i, j], half_A[i, j], R_B[i, j], p_B[i, j], half_B)


def _posed_box(X_WB: RigidTransform, half: np.ndarray) -> HPolyhedron:
    """An HPolyhedron of a box with half sizes ``half`` at pose X_WB."""
    box = HPolyhedron.MakeBox(-half, half)
    R = X_WB.rotation().matrix()
    return HPolyhedron(box.A() @ R.T, box.b() + box.A() @ R.T @ X_WB.translation())


def test_box_on_the_floor_is_grasped_from_above_across_its_narrow_side():
    X_WB = RigidTransform(RollPitchYaw(0, 0, 0.3), [0.2, 0.1, 0.03])
    cloud = box_surface_cloud([0.05, 0.15, 0.06], X_WB)
    result = select_grasp(cloud, np.random.default_rng(0))
    assert result.found and result.num_feasible > 0, result.reason
    assert fingers_straddle(result.X_WG, Box(X_WB, np.array([0.05, 0.15, 0.06])))
    assert result.X_WG.rotation().col(1)[2] < -0.9  # approaching from above
    assert abs(result.X_WG.rotation().col(0) @ X_WB.rotation().col(0)) > 0.95  # across the 5 cm side
    assert abs(result.width - 0.05) < 0.006
    assert set(result.terms) == {"antipodal", "orientation", "preference", "centering", "balance", "lever"}


def test_a_long_box_is_grasped_near_its_middle_not_its_end():
    # A 5 x 24 cm box seen from above and one side, at random yaws: the lever term puts the pads
    # within 2 cm of its centre of mass along its length; without it the grasps land anywhere.
    def along(seed: int, params: GraspParams) -> float:
        rng = np.random.default_rng(100 + seed)
        size = np.array([0.05, 0.24, 0.06])
        X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, rng.uniform(-np.pi, np.pi)), [0.5, 0.1, 0.03])
        cloud = box_surface_cloud(size, X_WB, faces=("+x", "+y", "-y", "+z"))
        result = select_grasp(cloud, np.random.default_rng(seed), gripper=open_gripper(), params=params)
        assert result.found, result.reason
        return abs((result.X_WG.multiply(open_gripper().pad_center_G) - X_WB.translation()) @ X_WB.rotation().col(1))

    assert max(along(seed, GraspParams()) for seed in range(4)) <= 0.02
    assert max(along(seed, GraspParams(w_lever=0.0)) for seed in range(4)) > 0.04


def test_a_tall_objects_low_grasp_costs_no_lever_and_an_offset_one_does():
    # A 6 x 6 x 20 cm box standing: grasps closing across it on its vertical centre line cost no
    # lever at any height (its centre straight above or below tips nothing), while the balance
    # term of the nearby points' centroid grows with the height below it; 3 cm off the centre
    # line, perpendicular to the closing axis, the lever is 3 cm.
    size = np.array([0.06, 0.06, 0.2])
    X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, 0.4), [0.5, 0.1, 0.1])
    cloud = box_surface_cloud(size, X_WB)
    p_WP, n_WP = cloud.xyzs().T.astype(float), cloud.normals().T.astype(float)
    gripper = open_gripper()
    R_WB = X_WB.rotation().matrix()
    R_WG = np.stack([np.column_stack([R_WB[:, 0], [0.0, 0.0, -1.0], np.cross(R_WB[:, 0], [0.0, 0.0, -1.0])])] * 3)
    p_WC = np.array([X_WB.translation() + [0, 0, dz] for dz in (-0.07, 0.07, -0.07)])
    p_WC[2] += 0.03 * R_WB[:, 1]
    p_WG = p_WC - R_WG @ gripper.pad_center_G
    closing = np.ones((3, len(p_WP)), dtype=bool)
    terms = cost_terms(R_WG, p_WG, closing, p_WP, n_WP, gripper, None, None, 0.15)
    lever, balance = terms[:, COST_TERMS.index("lever")] * BALANCE_SCALE, terms[:, COST_TERMS.index("balance")]
    assert lever[0] < 0.002 and lever[1] < 0.002
    assert abs(lever[2] - 0.03) < 0.003
    assert balance[0] > 0.5  # the centroid of the points within 15 cm lies 2.5 cm or more above the low grasp


def test_extent_center_is_nearer_the_centre_than_the_centroid_of_a_box_seen_from_above_and_one_side():
    size = np.array([0.16, 0.06, 0.21])
    X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, 0.7), [0.5, 0.1, 0.105])
    p_WP = box_surface_cloud(size, X_WB, faces=("+y", "+x", "+z")).xyzs().T.astype(float)
    truth = X_WB.translation()[:2]
    assert np.linalg.norm(extent_center(p_WP)[:2] - truth) < 0.002
    assert np.linalg.norm(p_WP[:, :2].mean(axis=0) - truth) > 0.01


def test_slides_reach_a_slim_box_standing_by_two_walls():
    # A 2.8 cm slab stands 6.6 cm from one wall and 2.5 cm from another; the wall-side face is
    # unseen. Placed at a pad, every sampled point puts the 14.6 cm housing into a wall; slid
    # along G_x off the wall, the gripper fits.
    size = np.array([0.028, 0.09, 0.075])
    X_WB = RigidTransform([-0.015, 0.0, 0.0375])
    cloud = box_surface_cloud(size, X_WB, faces=("+x", "+y", "-y", "+z"))
    walls = [Box(RigidTransform([-0.12, 0.0, 0.105]), np.array([0.05, 0.63, 0.21])),
             Box(RigidTransform([0.1, 0.095, 0.105]), np.array([0.39, 0.05, 0.21]))]
    placed = select_grasp(cloud, np.random.default_rng(0), obstacles=walls, gripper=open_gripper(),
                          params=GraspParams(slides=(0.0,)))
    assert not placed.found, placed.X_WG
    slid = select_grasp(cloud, np.random.default_rng(0), obstacles=walls, gripper=open_gripper())
    assert slid.found, slid.reason
    assert fingers_straddle(slid.X_WG, Box(X_WB, size), open_gripper())
    assert not any(gripper_overlaps(slid.X_WG, wall, open_gripper()) for wall in walls)
    assert abs(slid.X_WG.rotation().col(0)[0]) > 0.95  # across the slab's 2.8 cm


def _box_beside(size, yaw: float, low_corner: dict[int, float], spacing: float = 0.004) -> tuple[RigidTransform, PointCloud]:
    """A box on the floor at ``yaw``, placed so its corners' largest world coordinate along each
    axis in ``low_corner`` equals the value given (its far corner there), and its cloud."""
    size = np.asarray(size)
    X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, yaw), [0.0, 0.0, 0.5 * size[2]])
    corners = X_WB.multiply((np.array(np.meshgrid(*[[-0.5, 0.5]] * 3)).reshape(3, -1).T * size).T)
    p = X_WB.translation()
    for axis, value in low_corner.items():
        p[axis] += value - corners[axis].max()
    X_WB = RigidTransform(X_WB.rotation(), p)
    return X_WB, box_surface_cloud(size, X_WB, spacing=spacing)


FENCE = Plane(np.array([0.0, 1.0, 0.0]), 0.0)  # the arm's half is y > 0; its virtual wall stands at y = 1 cm


@pytest.mark.parametrize("size, yaw, y", [((0.05, 0.09, 0.06), 1.0, 0.035), ((0.06, 0.1, 0.05), 1.2, 0.04)])
def test_a_box_at_an_angle_beside_the_fence_is_grasped_along_it_only_from_its_extent(size, yaw, y):
    # The box's centre lies 3.5-4 cm from the fence, its long side 20-30 degrees off the fence,
    # its part beyond the virtual wall unseen; a bin wall stands 2 cm beyond its far end. Each
    # face normal's closing axis puts the housing (14.6 cm along G_x) into the virtual wall or
    # the bin wall; closing along the fence, the gripper fits.
    size = np.asarray(size)
    X_WB, _ = _box_beside(size, yaw, {0: 0.575})
    X_WB = RigidTransform(X_WB.rotation(), [X_WB.translation()[0], y, 0.5 * size[2]])
    cloud = box_surface_cloud(size, X_WB, spacing=0.004)
    cloud = subset(cloud, FENCE.signed_distance(cloud.xyzs().T) > 0.01)
    walls = [Box(RigidTransform([0.5, 0.2, -0.0075]), np.array([0.49, 0.63, 0.015])),
             Box(RigidTransform([0.62, 0.2, 0.105]), np.array([0.05, 0.63, 0.21])), virtual_wall(FENCE, 0.02)]
    approach = np.array([0.0, -np.sin(0.15), -np.cos(0.15)])  # leaning toward the fence (``lean_away``)
    kwargs = dict(obstacles=walls, approach_W=approach, gripper=open_gripper())
    for seed in range(3):
        normals = select_grasp(cloud, np.random.default_rng(seed), **kwargs)
        assert not normals.found, normals.X_WG
        result = select_grasp(cloud, np.random.default_rng(seed), params=GraspParams(extent=ExtentParams()), **kwargs)
        assert result.found, result.reason
        assert not any(gripper_overlaps(result.X_WG, wall, open_gripper()) for wall in walls)
        assert fingers_straddle(result.X_WG, Box(X_WB, size - 0.006), open_gripper())  # within the cloud's spacing
        assert abs(result.X_WG.rotation().col(0)[0]) > 0.9  # closing along the fence


def test_a_box_at_an_angle_in_a_bin_corner_is_grasped_only_from_its_extent():
    # A slab stands at 57 degrees 1 cm from one wall and 5 mm from the other, its wall-side
    # faces unseen: the normals' axes put a finger or the housing into a wall.
    size = np.array([0.035, 0.09, 0.09])
    X_WB, cloud = _box_beside(size, 1.0, {0: 0.11, 1: 0.115})
    cloud = subset(cloud, (cloud.xyzs()[0] < 0.118) & (cloud.xyzs()[1] < 0.118))
    walls = [Box(RigidTransform([0.0, 0.0, -0.0075]), np.array([0.49, 0.63, 0.015])),
             Box(RigidTransform([0.145, 0.0, 0.105]), np.array([0.05, 0.63, 0.21])),
             Box(RigidTransform([0.0, 0.145, 0.105]), np.array([0.39, 0.05, 0.21]))]
    for seed in range(3):
        normals = select_grasp(cloud, np.random.default_rng(seed), obstacles=walls, gripper=open_gripper())
        assert not normals.found, normals.X_WG
        result = select_grasp(cloud, np.random.default_rng(seed), obstacles=walls, gripper=open_gripper(),
                              params=GraspParams(extent=ExtentParams()))
        assert result.found, result.reason
        assert not any(gripper_overlaps(result.X_WG, wall, open_gripper()) for wall in walls)
        assert fingers_straddle(result.X_WG, Box(X_WB, size - 0.006), open_gripper())


def test_extent_axes_are_the_principal_axes_the_walls_and_a_fan():
    size = np.array([0.04, 0.12, 0.05])
    X_WB, cloud = _box_beside(size, 0.3, {})
    wall = virtual_wall(FENCE, 0.02)
    far = Box(RigidTransform([0.0, -2.0, 0.1]), np.array([0.05, 0.05, 0.2]))
    axes = extent_axes(cloud.xyzs().T.astype(float), [wall, far], ExtentParams(yaws=4, wall_reach=0.2))
    assert axes.shape == (2 + 1 + 4, 3) and np.allclose(axes[:, 2], 0.0) and np.allclose(np.linalg.norm(axes, axis=1), 1.0)
    assert abs(axes[0] @ X_WB.rotation().col(0)) > 0.999  # the narrow side first
    assert abs(axes[1] @ X_WB.rotation().col(1)) > 0.999
    assert abs(axes[2][0]) > 0.999  # along the fence; the far box adds none
    assert len(extent_axes(cloud.xyzs().T.astype(float), [far], ExtentParams())) == 0  # no wall near: none


def test_extent_candidates_are_off_by_default_and_leave_the_normals_search_as_it_is():
    cloud = box_surface_cloud([0.05, 0.15, 0.06], RigidTransform(RollPitchYaw(0, 0, 0.3), [0.0, 0.0, 0.03]))
    wall = [Box(RigidTransform([0.0, 0.12, 0.1]), np.array([0.4, 0.05, 0.2]))]  # 9.5 cm from its centre
    plain = select_grasp(cloud, np.random.default_rng(4), obstacles=wall)
    explicit = select_grasp(cloud, np.random.default_rng(4), obstacles=wall, params=GraspParams(extent=None))
    assert plain.X_WG.IsExactlyEqualTo(explicit.X_WG) and np.array_equal(plain.candidate_costs, explicit.candidate_costs)
    extent = GraspParams(extent=ExtentParams())
    alone = select_grasp(cloud, np.random.default_rng(4), params=extent)  # no wall near: the normals alone
    assert alone.num_candidates == 100 and np.array_equal(alone.candidate_costs, select_grasp(
        cloud, np.random.default_rng(4)).candidate_costs)
    extended = select_grasp(cloud, np.random.default_rng(4), obstacles=wall, params=extent)
    assert extended.num_candidates > plain.num_candidates and extended.num_feasible > plain.num_feasible
    assert extended.cost <= plain.cost  # the normals' candidates are all still there
    poses = extended.candidate_X_WG
    R, p = poses[:, :3, :3], poses[:, :3, 3]
    assert scene_free(R, p, open_gripper(), GraspParams(), (), 0.0).all()


def test_same_seed_same_grasp_and_seeds_differ():
    cloud = box_surface_cloud([0.05, 0.15, 0.06], RigidTransform([0.0, 0.0, 0.03]))
    a, b = (select_grasp(cloud, np.random.default_rng(7)) for _ in range(2))
    assert a.X_WG.IsExactlyEqualTo(b.X_WG) and a.cost == b.cost
    c = select_grasp(cloud, np.random.default_rng(8))
    assert not c.X_WG.IsExactlyEqualTo(a.X_WG)


def test_prefer_upper_half_in_the_air():
    size = np.array([0.05, 0.06, 0.2])
    X_WB = RigidTransform([0.5, 0.0, 0.45])
    cloud = box_surface_cloud(size, X_WB, faces=("+x", "-x", "+y", "-y", "+z", "-z"))
    for prefer, sign in (("upper_half", 1.0), ("lower_half", -1.0)):
        result = select_grasp(cloud, np.random.default_rng(1), approach_W=None, floor_z=None, prefer=prefer)
        p_WC = result.X_WG.multiply(wsg_gripper_model().pad_center_G)
        assert sign * (p_WC[2] - 0.45) > 0.02, (prefer, p_WC)


def test_no_grasp_is_a_result_not_an_exception():
    empty = PointCloud(0, Fields(BaseField.kXYZs | BaseField.kNormals))
    result = select_grasp(empty, np.random.default_rng(0))
    assert not result.found and result.X_WG is None and result.reason and result.cost == np.inf
    assert not select_grasp(PointCloud(10), np.random.default_rng(0)).found  # no normals
    # A wide flat floor patch: nothing to close the fingers on.
    floor = box_surface_cloud([0.4, 0.4, 0.0], RigidTransform([0, 0, 0.02]), faces=("+z",))
    result = select_grasp(floor, np.random.default_rng(0))
    assert isinstance(result, GraspResult) and not result.found and result.num_candidates == 100
    # The only box is too wide for the gripper.
    wide = box_surface_cloud([0.2, 0.2, 0.05], RigidTransform([0, 0, 0.025]))
    assert not select_grasp(wide, np.random.default_rng(0)).found


def _concatenate(clouds: list[PointCloud]) -> PointCloud:
    fused = PointCloud(sum(c.size() for c in clouds), Fields(BaseField.kXYZs | BaseField.kNormals))
    fused.mutable_xyzs()[:] = np.concatenate([c.xyzs() for c in clouds], axis=1)
    fused.mutable_normals()[:] = np.concatenate([c.normals() for c in clouds], axis=1)
    return fused


def test_hand_over_split_and_giver_as_obstacle():
    """A giver holds a box across its pads; the receiver's grasp avoids the giver's gripper."""
    giver = wsg_gripper_model(0.02)  # fingers 2 cm out: holding a ~4.6 cm object
    X_WG_giver = RigidTransform(RollPitchYaw(0, 0, np.pi), [0.55, 0.15, 0.45])  # G_y along -W_y
    p_WO = X_WG_giver.multiply(giver.pad_center_G)
    held = box_surface_cloud([0.046, 0.06, 0.16], RigidTransform(p_WO), faces=("+x", "-x", "+y", "-y", "+z", "-z"))
    on_gripper = [box_surface_cloud(b.size, b.X_WB, faces=("+x", "-x", "+y", "-y", "+z", "-z"))
                  for b in gripper_boxes(X_WG_giver, giver)]
    cloud = _concatenate([held, *on_gripper])
    split = remove_gripper_points(cloud, X_WG_giver, giver, margin=0.005)
    assert 0.8 * held.size() < split.size() <= held.size()
    obstacles = gripper_boxes(X_WG_giver, giver)
    result = select_grasp(split, np.random.default_rng(0), obstacles=obstacles, floor_z=None, approach_W=None)
    assert result.found, result.reason
    # Neither the receiver's gripper nor the space between its pads touches the giver's gripper.
    assert not any(gripper_overlaps(result.X_WG, box) for box in obstacles)


def test_spawned_poses_rest_in_the_bin_centre_and_repeat_with_the_seed():
    scenario = load_scenario("handover")
    region = scenario.regions["bin_left"]
    X_WR = RigidTransform([0.1, 1.05, 0.0])
    for name in OBJECTS:
        poses = [random_object_pose(name, region, X_WR, np.random.default_rng(s)) for s in range(5)]
        again = random_object_pose(name, region, X_WR, np.random.default_rng(0))
        assert again.IsExactlyEqualTo(poses[0])
        for X_WO in poses:
            box = object_box(name, X_WO)
            corners = box.X_WB.multiply((np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T * 0.5 * box.size).T).T
            p_RC = X_WR.inverse().multiply(corners.T).T
            assert abs(p_RC[:, 2].min() - (0.015 + 0.003)) < 1e-6  # 3 mm above the floor, to settle
            assert np.all(np.abs(p_RC[:, :2]) < np.array([0.195, 0.265]) - 0.07)  # central, away from the walls
            assert min(box.size) <= 0.09 and p_RC[:, 2].max() - p_RC[:, 2].min() <= 0.16
    assert all(len(resting_poses(name)) >= 2 for name in OBJECTS)
    lying_flat = [p for p in resting_poses("003_cracker_box", graspable=False) if p.size_W[2] < 0.07]
    assert lying_flat and not [p for p in resting_poses("003_cracker_box") if p.size_W[2] < 0.07]
    np.testing.assert_allclose(object_bounds("003_cracker_box")[1] - object_bounds("003_cracker_box")[0],
                               [0.159, 0.211, 0.061], atol=1e-6)


def test_task_spawns_keep_objects_out_of_the_bins_ramp():
    scenario = load_scenario("handover")
    X_WR, fixtures = region_frames(scenario)
    assert len(fixtures["bin_left"]) == 6 and fixtures["handover_zone"] == []  # floor, 4 walls, ramp
    inside = {True: 0, False: 0}
    for with_fixtures in (True, False):
        for seed in range(60):
            name = OBJECTS[seed % len(OBJECTS)]
            X_WO = place_apart(name, scenario.regions["bin_left"], X_WR["bin_left"], [], np.random.default_rng(seed),
                               fixtures=fixtures["bin_left"] if with_fixtures else ())
            inside[with_fixtures] += inside_fixtures(object_box(name, X_WO), fixtures["bin_left"])
    assert inside[True] == 0 and inside[False] > 5  # without the check, about one in five starts in the ramp


def test_scenario_with_objects_replaces_the_objects():
    scenario = load_scenario("handover")
    new = scenario_with_objects(scenario, {"a": "005_tomato_soup_can", "b": "061_foam_brick"})
    files = new.model_files()
    assert files["a"] == BUNDLED_MODELS["005_tomato_soup_can"] and files["b"] == BUNDLED_MODELS["061_foam_brick"]
    assert "foam_brick" not in files and "foam_brick" in scenario.model_files()  # the original is unchanged


@pytest.mark.parametrize("object_name", OBJECTS)
def test_grasp_straddles_each_object_in_a_bin(object_name):
    scene = object_scene(object_name, np.random.default_rng(OBJECTS.index(object_name)), settle_s=0.3)
    result = select_bin_grasp(scene, np.random.default_rng(0))
    assert result.found, result.reason
    assert fingers_straddle(result.X_WG, object_box(object_name, scene.X_WO()))
    assert result.X_WG.rotation().col(1)[2] < -0.5  # from above


@pytest.mark.slow
@pytest.mark.parametrize("object_name", OBJECTS)
def test_chosen_grasp_lifts_each_object_10_cm(object_name):
    """The real arm: pre-grasp, grasp, close, lift 10 cm, hold 1 s (``lift_trial``)."""
    result = lift_trial(object_name, seed=0)
    assert result.grasp.found and result.X_WG is not None, result.reason
    assert result.success, result.reason
    assert result.rise >= 0.09 and result.between_fingers


def test_crossing_objects_start_in_their_owners_half_of_the_bin():
    """crossing: each bin's objects start in its start region, the half on its owner's side of the
    plane x = 0.55 between the facing bases (the left arm's base at x = 0, the right arm's at 1.1)."""
    import dataclasses as dc

    from bimanual.evaluation.tasks import get_task

    task = get_task("crossing")
    for seed in range(4):
        spawn = task.spawn(seed)
        for name, X_WO in spawn.object_poses.items():
            x = X_WO.translation()[0]
            assert (x < 0.55) if spawn.sources[name] == "bin_left" else (x > 0.55), (seed, name, x)
            assert spawn.inside(spawn.sources[name], X_WO.translation())[0]
    with pytest.raises(ValueError, match="start region 'nowhere'.*is not a region"):
        dc.replace(task, start_regions={"bin_left": "nowhere"}).spawn(0)
    with pytest.raises(ValueError, match="expected the frame of 'bin_left'"):
        dc.replace(task, start_regions={"bin_left": "start_right"}).spawn(0)


def test_region_frames_are_computed_once_per_scenario(monkeypatch):
    """A second ask for the same scenario builds no station; a scenario with moved bases gets its own frames."""
    from bimanual.evaluation import tasks
    from bimanual.station.scenario import load_scenario, with_arm_bases

    crossing = load_scenario("crossing")
    poses, boxes = tasks.region_frames(crossing)
    moved = with_arm_bases(crossing, {"left": ([0.0, 0.1, 0.0], 0.0)})
    moved_poses, _ = tasks.region_frames(moved)

    def no_station(*args, **kwargs):
        raise AssertionError("region_frames built a station for a scenario it has seen")

    monkeypatch.setattr(tasks, "make_station", no_station)
    again, again_boxes = tasks.region_frames(load_scenario("crossing"))
    assert set(again) == set(poses) and all(again[n].IsExactlyEqualTo(poses[n]) for n in poses)
    assert [len(b) for b in again_boxes.values()] == [len(b) for b in boxes.values()]
    assert set(moved_poses) == set(poses)
    with pytest.raises(AssertionError, match="built a station"):
        tasks.region_frames(with_arm_bases(crossing, {"left": ([0.0, 0.2, 0.0], 0.0)}))


# ---------------------------------------------------------------------------------------------
# The fast cloud and scene checks decide exactly as their reference computations


def _reference_masks(R_WG, p_WG, p_WP, gripper, params):
    """The cloud masks computed the plain way: every point in every frame, ``_inside`` per box."""
    from bimanual.skills.grasping import _box_tests, _inside, points_in_gripper_frames

    xyz = points_in_gripper_frames(R_WG, p_WG, p_WP)
    abs_xyz = [np.abs(xyz[0]), None, np.abs(xyz[2])]
    touching = np.zeros(xyz.shape[1:], dtype=bool)
    for bounds, mirrored in _box_tests(gripper.swept(params.approach_distance)):
        touching |= _inside(xyz, abs_xyz, bounds, mirrored)
    return touching.any(axis=1), _inside(xyz, abs_xyz, gripper.closing_G)


def _candidate_poses(cloud, count, seed):
    """The candidate poses (every roll and slide) of ``count`` sampled points."""
    from bimanual.skills.grasping import sample_candidates

    p_WP, n_WP = cloud.xyzs().T.astype(float), cloud.normals().T.astype(float)
    R, p = sample_candidates(p_WP, n_WP, np.random.default_rng(seed), count, open_gripper(), GraspParams(),
                             np.array([0.0, 0.0, -1.0]))
    return R.reshape(-1, 3, 3), p.reshape(-1, 3)


@pytest.mark.parametrize("seed", range(3))
def test_cloud_checks_decide_as_every_point_in_every_frame(seed):
    from bimanual.skills.grasping import CloudChecks, cloud_feasible

    cloud = box_surface_cloud([0.05, 0.15, 0.06], RigidTransform(RollPitchYaw(0, 0, 0.3), [0.2, 0.1, 0.03]), 0.004)
    far = box_surface_cloud([0.1, 0.1, 0.1], RigidTransform([0.8, 0.1, 0.05]), 0.004)  # beyond the gripper's reach
    p_WP = np.concatenate([cloud.xyzs(), far.xyzs()], axis=1).T.astype(float)
    gripper, params = open_gripper(), GraspParams()
    R, p = _candidate_poses(cloud, 20, seed)
    collide, closing = _reference_masks(R, p, p_WP, gripper, params)
    ok = ~collide & (closing.sum(axis=1) >= params.min_points)
    assert 5 <= ok.sum() and collide.sum() >= 100  # both verdicts occur
    checks = CloudChecks(p_WP, gripper, params)
    fast_ok, fast_closing = checks.feasible(R, p)
    np.testing.assert_array_equal(fast_ok, ok)
    np.testing.assert_array_equal(fast_closing, closing[ok])
    few = np.flatnonzero(ok)[:3]
    few_ok, few_closing = checks.feasible(R[few], p[few])
    np.testing.assert_array_equal(few_ok, ok[few])
    np.testing.assert_array_equal(few_closing, closing[few][ok[few]])
    unsampled_ok, unsampled_closing = checks.feasible(R, p, sample=False)
    np.testing.assert_array_equal(unsampled_ok, ok)
    np.testing.assert_array_equal(unsampled_closing, closing[ok])
    fast_collide, fast_closing = checks.masks(R, p)
    np.testing.assert_array_equal(fast_collide, collide)
    np.testing.assert_array_equal(fast_closing, closing)
    np.testing.assert_array_equal(cloud_feasible(R, p, p_WP, gripper, params)[1], closing)
    assert not (checks.touch_sample(R, p) & ~collide).any()  # a sampled touch is a touch
    none_collide, none_closing = checks.masks(R[:0], p[:0])
    assert none_collide.shape == (0,) and none_closing.shape == (0, len(p_WP))


@pytest.mark.parametrize("seed", range(4))
def test_grid_checks_decide_as_every_point_in_every_frame_on_random_poses(seed):
    """Poses of every orientation near a noisy cloud, cells of several sizes: the grid's pairs
    give the dense masks to the bit (points on cell borders and box faces included)."""
    from bimanual.skills.grasping import CloudChecks

    rng = np.random.default_rng(seed)
    cloud = box_surface_cloud([0.06, 0.12, 0.08], RigidTransform(RollPitchYaw(*rng.uniform(-1, 1, 3)), [0.3, 0, 0.1]))
    p_WP = cloud.xyzs().T.astype(float) + rng.normal(scale=0.002, size=(cloud.size(), 3))
    p_WP[:50] = np.round(p_WP[:50] / 0.015) * 0.015  # on cell corners
    gripper, params = open_gripper(), GraspParams()
    R = np.array([RollPitchYaw(*a).ToRotationMatrix().matrix() for a in rng.uniform(-np.pi, np.pi, (60, 3))])
    p = p_WP[rng.integers(len(p_WP), size=60)] - R @ gripper.pad_center_G + rng.normal(scale=0.02, size=(60, 3))
    collide, closing = _reference_masks(R, p, p_WP, gripper, params)
    assert 5 <= collide.sum() <= 55 and closing.sum() > 100  # both verdicts, points between the pads
    for cell, block in ((0.005, 1 << 16), (0.015, 1 << 16), (0.015, 3000), (0.05, 1)):  # a few poses at a time too
        fast_collide, fast_closing = CloudChecks(p_WP, gripper, params, block=block, cell=cell).masks(R, p)
        np.testing.assert_array_equal(fast_collide, collide)
        np.testing.assert_array_equal(fast_closing, closing)


def test_point_grid_holds_every_point_once_in_its_cell():
    from bimanual.skills.grasping import _PointGrid

    p_WP = np.random.default_rng(5).uniform(-0.2, 0.3, (700, 3))
    grid = _PointGrid(p_WP, 0.04)
    assert sorted(grid.members) == list(range(len(p_WP))) and grid.count.sum() == len(p_WP)
    cell = np.repeat(np.arange(len(grid.count)), grid.count)
    centers = grid.centers.T.astype(float)[cell]
    assert np.all(np.abs(p_WP[grid.members] - centers) <= 0.02 + 1e-6)
    m, n = grid.points_of(np.array([0, 0, 3]), np.array([1, 4, 1]))
    assert list(m) == [0] * (grid.count[1] + grid.count[4]) + [3] * grid.count[1]
    assert set(n[m == 3]) == set(grid.members[grid.start[1]:grid.start[1] + grid.count[1]])
    assert len(_PointGrid(np.zeros((0, 3)), 0.04).count) == 0


def test_pair_coordinates_equal_the_dense_coordinates_to_the_bit():
    from bimanual.skills.grasping import _coordinates, _pair_coordinates, _pair_order_holds

    assert _pair_order_holds()
    rng = np.random.default_rng(3)
    R = rng.normal(size=(50, 3, 3)).astype(np.float32)
    offset, P = rng.normal(size=(3, 50)).astype(np.float32), rng.normal(size=(3, 400)).astype(np.float32)
    m, n = np.sort(rng.integers(50, size=3000)), rng.integers(400, size=3000)
    np.testing.assert_array_equal(_pair_coordinates(R, offset, P, m, n), _coordinates(R, offset, P)[:, m, n])


def test_cloud_arrays_drop_rows_without_finite_points_and_normals():
    from bimanual.skills.grasping import _cloud_arrays

    cloud = box_surface_cloud([0.05, 0.05, 0.05], spacing=0.01)
    xyz, normals = cloud.mutable_xyzs(), cloud.mutable_normals()
    xyz[0, 3], normals[2, 7], normals[:, 9] = np.nan, np.inf, 0.0
    p_WP, n_WP = cloud.xyzs().T.astype(float), cloud.normals().T.astype(float)
    keep = np.all(np.isfinite(p_WP), axis=1) & np.all(np.isfinite(n_WP), axis=1)
    keep &= np.linalg.norm(n_WP, axis=1) > 0.5
    for rows in (None, np.arange(cloud.size()) % 3 > 0):
        mask = keep if rows is None else keep & rows
        p, n = _cloud_arrays(cloud, rows)
        np.testing.assert_array_equal(p, p_WP[mask])
        np.testing.assert_array_equal(n, n_WP[mask] / np.linalg.norm(n_WP[mask], axis=1, keepdims=True))
    p, n = _cloud_arrays(box_surface_cloud([0.05, 0.05, 0.05], spacing=0.01))  # nothing to drop
    assert len(p) == cloud.size() and np.allclose(np.linalg.norm(n, axis=1), 1.0)


def test_points_in_boxes_is_the_plain_box_test():
    from bimanual.skills.perception import points_in_boxes

    rng = np.random.default_rng(4)
    p_WP = rng.uniform(-0.3, 0.3, (2000, 3))
    boxes = [Box(RigidTransform(RollPitchYaw(*rng.uniform(-1, 1, 3)), rng.uniform(-0.1, 0.1, 3)),
                 rng.uniform(0.05, 0.3, 3)) for _ in range(3)]
    expected = np.zeros(len(p_WP), dtype=bool)
    for box in boxes:
        p_BP = box.X_WB.inverse().multiply(p_WP.T).T
        expected |= np.all(np.abs(p_BP) <= 0.5 * np.asarray(box.size) + 0.01, axis=1)
    assert 100 < expected.sum() < 1900
    np.testing.assert_array_equal(points_in_boxes(p_WP, boxes, 0.01), expected)


def test_float32_bounds_decide_as_the_float64_bounds():
    from bimanual.skills.grasping import _f32_at_least, _f32_at_most

    rng = np.random.default_rng(0)
    for bound in rng.uniform(-0.2, 0.2, 200):
        near = np.float32(bound) + np.arange(-3, 4, dtype=np.float32) * np.spacing(np.float32(bound))
        np.testing.assert_array_equal(near <= _f32_at_most(bound), near.astype(float) <= bound)
        np.testing.assert_array_equal(near >= _f32_at_least(bound), near.astype(float) >= bound)


def test_rotated_vectors_equal_the_einsum_to_the_bit():
    from bimanual.skills.grasping import rotated

    rng = np.random.default_rng(1)
    for count in (1, 7, 2100):
        R, v = rng.normal(size=(count, 3, 3)), rng.normal(size=(5, 3))
        np.testing.assert_array_equal(rotated(R, v), np.einsum("mij,aj->mai", R, v))


def test_closing_extent_and_pairs_equal_the_dense_computation():
    from bimanual.skills.grasping import closing_extent, nonzero_pairs

    rng = np.random.default_rng(2)
    R, p_WG, p_WP = rng.normal(size=(40, 3, 3)), rng.normal(size=(40, 3)), rng.normal(size=(500, 3))
    closing = rng.random((40, 500)) < 0.05
    closing[3] = False
    x = np.einsum("mj,mnj->mn", R[:, :, 0], p_WP[None] - p_WG[:, None])
    lo, hi = closing_extent(R, p_WG, closing, p_WP)
    np.testing.assert_array_equal(lo, np.where(closing, x, np.inf).min(axis=1))
    np.testing.assert_array_equal(hi, np.where(closing, x, -np.inf).max(axis=1))
    for m, n in zip(nonzero_pairs(closing), np.nonzero(closing)):
        np.testing.assert_array_equal(m, n)
    np.testing.assert_array_equal(closing_extent(R, p_WG, closing, p_WP, nonzero_pairs(closing))[0], lo)


@pytest.mark.parametrize("near, found", [(0.02, False), (0.03, False), (0.035, True), (0.04, True)])
def test_a_sugar_box_flat_along_the_fence_is_grasped_only_with_room_for_a_finger_behind_the_wall(near, found):
    # 17.5 cm along the fence (wider than the pads' 11.3 cm opening), 8.9 cm across it: only a
    # closing axis across the fence fits, and its fence-side finger (1.5 cm) must stay behind the
    # virtual wall 1 cm from the fence. From 3.5 cm the slide fitted to the wall leaves it room;
    # no lean of the approach or extent candidate finds room closer than that.
    size = np.array([0.175, 0.089, 0.038])
    X_WB = RigidTransform([0.5, near + 0.5 * size[1], 0.5 * size[2]])
    cloud = box_surface_cloud(size, X_WB, spacing=0.004)
    cloud = subset(cloud, FENCE.signed_distance(cloud.xyzs().T) > 0.01)
    walls = [Box(RigidTransform([0.5, 0.2, -0.0075]), np.array([0.49, 0.63, 0.015])), virtual_wall(FENCE, 0.02)]
    for lean in (0.0, 0.4):
        approach = np.array([0.0, -np.sin(lean), -np.cos(lean)])
        result = select_grasp(cloud, np.random.default_rng(0), obstacles=walls, approach_W=approach,
                              gripper=open_gripper(), params=GraspParams(extent=ExtentParams()))
        assert result.found == found, result.reason
        if found:
            assert abs(result.X_WG.rotation().col(0)[1]) > 0.99  # across the fence
            assert not any(gripper_overlaps(result.X_WG, wall, open_gripper()) for wall in walls)


def test_a_box_on_its_edge_a_finger_from_a_wall_is_grasped_only_with_the_slide_fitted_to_the_wall():
    # A cracker box on its long edge, its 6 cm side across a bin wall 2.2 cm away (the wall-side
    # face unseen). The finger (1.5 cm) fits into the gap only with the pads' centre slid off the
    # wall by the gap the gripper needs (``wall_offsets``); the fixed 2 cm steps along the axis
    # leave it in the wall or on the box. From 2 cm no slide fits.
    size = np.array([0.06, 0.21, 0.16])
    walls = [Box(RigidTransform([0.55, 0.0, 0.008]), np.array([0.49, 0.63, 0.015])),
             Box(RigidTransform([0.33, 0.0, 0.105]), np.array([0.05, 0.63, 0.21]))]
    for gap, found in ((0.022, True), (0.02, False)):
        X_WB = RigidTransform([0.355 + gap + 0.5 * size[0], 0.1, 0.0155 + 0.5 * size[2]])
        cloud = box_surface_cloud(size, X_WB, spacing=0.004, faces=("+x", "+y", "-y", "+z"))
        for seed in range(3):
            steps = select_grasp(cloud, np.random.default_rng(seed), obstacles=walls, gripper=open_gripper(),
                                 params=GraspParams(extent=ExtentParams(fit_walls=False)))
            assert not steps.found, steps.X_WG
            fitted = select_grasp(cloud, np.random.default_rng(seed), obstacles=walls, gripper=open_gripper(),
                                  params=GraspParams(extent=ExtentParams()))
            assert fitted.found == found, (gap, fitted.reason)
            if found:
                assert not any(gripper_overlaps(fitted.X_WG, wall, open_gripper()) for wall in walls)
                assert fingers_straddle(fitted.X_WG, Box(X_WB, size - 0.006), open_gripper())
                assert abs(fitted.X_WG.rotation().col(0)[0]) > 0.95  # across the box's 6 cm, toward the wall


def test_wall_offsets_slide_off_the_walls_an_axis_runs_into_only():
    gripper, params = open_gripper(), GraspParams(extent=ExtentParams())
    walls = [Box(RigidTransform([0.33, 0.0, 0.105]), np.array([0.05, 0.63, 0.21])),   # face at x = 0.355
             Box(RigidTransform([0.55, 0.29, 0.105]), np.array([0.39, 0.05, 0.21]))]  # face at y = 0.265
    R_x = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # G_x along +x, G_y down
    R_y = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # G_x along +y, G_y down
    p_WC = np.array([[0.40, 0.20, 0.1], [0.40, 0.20, 0.1]])
    slide = wall_offsets(np.array([R_x, R_y]), p_WC, gripper, params, walls, params.extent)
    need = 0.073 + params.scene_margin + params.extent.fit_gap  # the housing's end from the pads' centre, the gap
    np.testing.assert_allclose(slide[0, 0], 0.355 + need - 0.40, atol=1e-6)  # off the x wall, along +G_x
    np.testing.assert_allclose(slide[1, 1], -(0.20 + need - 0.265), atol=1e-6)  # off the y wall, along -G_x
    assert np.isnan(slide[1, 0]) and np.isnan(slide[0, 1])  # an axis along a wall: no slide moves off it
    far = wall_offsets(np.array([R_x]), np.array([[0.50, 0.10, 0.1]]), gripper, params, walls,
                       ExtentParams(wall_reach=0.3))
    assert far.shape == (1, 2) and np.isnan(far).all()  # 14.5 cm from the x wall the housing clears it


def test_a_box_lying_flat_wider_than_the_opening_has_no_grasp_from_above():
    # A cracker box on its largest face: 16 by 21 cm, both wider than the pads' 11.3 cm opening.
    cloud = box_surface_cloud([0.21, 0.16, 0.06], RigidTransform(RollPitchYaw(0, 0, 0.4), [0.5, 0.15, 0.03]), spacing=0.004)
    floor = [Box(RigidTransform([0.5, 0.2, -0.0075]), np.array([0.49, 0.63, 0.015]))]
    result = select_grasp(cloud, np.random.default_rng(0), obstacles=floor, gripper=open_gripper(),
                          params=GraspParams(extent=ExtentParams()))
    assert not result.found and "collision-free with enough points" in result.reason


def _pads_inside(X_WG: np.ndarray, X_WB: RigidTransform, size: np.ndarray, gripper) -> bool:
    """True if either pad's middle lies inside the box (5 mm in from its faces)."""
    for x in (gripper.closing_G[0, 0] - 0.005, gripper.closing_G[1, 0] + 0.005):
        p_WP = X_WG[:3, :3] @ np.array([x, gripper.pad_center_G[1], gripper.pad_center_G[2]]) + X_WG[:3, 3]
        if np.all(np.abs(X_WB.inverse().multiply(p_WP)) < 0.5 * size - 0.005):
            return True
    return False


def test_a_pad_under_a_lying_bottles_top_past_its_end_face_is_rejected():
    # A 6 x 19 x 7 cm box lying along y, seen on its end (+y) and top faces: a pose straddling
    # the end face with the closing axis along the box, the fingers reaching the pads through
    # unseen faces (as at a far bottle's sparse near side), puts one pad in the box, under its top;
    # across the box in its middle both pads are beside it. A box 4 cm long leaves that pad out.
    from bimanual.skills.grasping import _cloud_arrays, pads_outside

    gripper, params = open_gripper(), GraspParams()

    def pose(Gx, center) -> tuple[np.ndarray, np.ndarray]:
        R = np.column_stack([Gx, [0.0, 0.0, -1.0], np.cross(Gx, [0.0, 0.0, -1.0])])
        return R, np.asarray(center) - R @ gripper.pad_center_G

    end, middle = pose([0.0, 1.0, 0.0], [0.6, 0.005, 0.035]), pose([1.0, 0.0, 0.0], [0.6, -0.09, 0.035])
    R, p = np.array([end[0], middle[0]]), np.array([end[1], middle[1]])
    long_box = box_surface_cloud([0.06, 0.19, 0.07], RigidTransform([0.6, -0.09, 0.035]), faces=("+y", "+z"))
    assert pads_outside(R, p, _cloud_arrays(long_box)[0], gripper, params).tolist() == [False, True]
    short_box = box_surface_cloud([0.06, 0.04, 0.07], RigidTransform([0.6, -0.015, 0.035]), faces=("+y", "+z"))
    assert pads_outside(R[:1], p[:1], _cloud_arrays(short_box)[0], gripper, params).tolist() == [True]
    # a gripper model with more boxes (the geofenced design's hand with its wrist) finds the same pads
    from bimanual.skills.grasping import GripperModel
    wrist = np.array([[[-0.04, -0.1, -0.04], [0.04, -0.036, 0.04]]])
    more = GripperModel(np.concatenate([wrist, gripper.boxes_G]), gripper.closing_G)
    assert pads_outside(R, p, _cloud_arrays(long_box)[0], more, params).tolist() == [False, True]


def test_no_chosen_grasp_puts_a_pad_inside_a_box_seen_on_three_faces():
    # select_grasp on the long box seen on its end, top and near side, leaning approach: no
    # candidate left has a pad inside the box (without the check some do, on these seeds).
    gripper, size = open_gripper(), np.array([0.06, 0.19, 0.07])
    X_WB = RigidTransform([0.6, -0.09, 0.035])
    cloud = box_surface_cloud(size, X_WB, faces=("+y", "+z", "-x"))

    def inside(params: GraspParams) -> int:
        count = 0
        for seed in range(6):
            result = select_grasp(cloud, np.random.default_rng(seed), approach_W=(0.5, 0.0, -0.85), gripper=gripper,
                                  params=params)
            assert result.found, result.reason
            count += sum(_pads_inside(X, X_WB, size, gripper) for X in result.candidate_X_WG)
        return count

    assert inside(GraspParams()) == 0
    assert inside(GraspParams(pad_cover=None)) > 0

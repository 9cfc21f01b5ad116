"""The receiver's hand-over grasp (Algorithm 1, Eq. 1): synthetic clouds and the rendered station.

Synthetic scene: the giver's gripper (frame G_x = -W_x, G_y = -W_y, G_z = W_z, the hand-over
pose of the left arm) holds a sugar-box-sized box, its thin side across the fingers and its long
side along the approach; points are sampled on the box's faces (outward normals) and on the
giver's palm and finger boxes. Station scene: ``handover_scene`` poses the left arm by inverse
kinematics with the object between its fingers and renders the three hand-over cameras.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import BaseField, Fields, PointCloud

from bimanual.course.scenes import handover_scene
from bimanual.skills.grasping import fingers_straddle, gripper_boxes, open_gripper, wsg_gripper_model
from bimanual.skills.handover_grasp import (
    REJECTIONS,
    TERMS,
    HandoverGraspParams,
    candidate_frames,
    centered_positions,
    cost_terms,
    face_shares,
    giver_boxes,
    giver_mask,
    handover_cost,
    lever_limits,
    levers,
    mirrored,
    pad_gaps,
    rank,
    receiver_axes,
    select_handover_grasp,
    split_cloud,
    widths,
)
from bimanual.station.geometry import Box
from bimanual.skills.perception import points_in_boxes

X_WG_GIVER = RigidTransform(RotationMatrix.MakeZRotation(np.pi), [0.55, 0.15, 0.45])
SIZE_G = np.array([0.039, 0.176, 0.09])  # the object's box along G_x (across the fingers), G_y, G_z
P_GC = np.array([0.0, 0.108 + 0.25 * SIZE_G[1], 0.0])  # the pads hold the middle of its near half
PAD_OFFSET = wsg_gripper_model(0.0).closing_G[1, 0]  # a pad's inner face at a closed finger
GIVER_OPENING = SIZE_G[0] - 2.0 * PAD_OFFSET  # right minus left finger joint: the pads touch the box
SPACING = 0.004


def box_surface(box: Box, spacing: float = SPACING) -> tuple[np.ndarray, np.ndarray]:
    """Returns grid points on a box's six faces with outward unit normals, in world."""
    half = 0.5 * np.asarray(box.size)
    points, normals = [], []
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        gu, gv = (np.linspace(-half[a], half[a], max(2, int(round(2 * half[a] / spacing)) + 1)) for a in (u, v))
        grid_u, grid_v = (g.ravel() for g in np.meshgrid(gu, gv, indexing="ij"))
        for sign in (-1.0, 1.0):
            p = np.zeros((len(grid_u), 3))
            p[:, axis], p[:, u], p[:, v] = sign * half[axis], grid_u, grid_v
            n = np.zeros_like(p)
            n[:, axis] = sign
            points.append(p), normals.append(n)
    R_WB = box.X_WB.rotation().matrix()
    return box.X_WB.multiply(np.concatenate(points).T).T, np.concatenate(normals) @ R_WB.T


def make_cloud(p_W: np.ndarray, n_W: np.ndarray) -> PointCloud:
    """Returns a cloud with XYZs and normals."""
    cloud = PointCloud(len(p_W), Fields(BaseField.kXYZs | BaseField.kNormals))
    cloud.mutable_xyzs()[:] = p_W.T
    cloud.mutable_normals()[:] = n_W.T
    return cloud


def synthetic_scene() -> dict:
    """The giver holding a box: object and gripper points (each hidden where the other covers it)."""
    obj = Box(X_WG_GIVER.multiply(RigidTransform(P_GC)), SIZE_G)
    giver = gripper_boxes(X_WG_GIVER, wsg_gripper_model(0.5 * GIVER_OPENING))
    p_O, n_O = box_surface(obj)
    keep = ~points_in_boxes(p_O, giver, 0.001)  # under the pads: unseen
    p_O, n_O = p_O[keep], n_O[keep]
    p_L, n_L = (np.concatenate(a) for a in zip(*(box_surface(b) for b in giver)))
    keep = ~points_in_boxes(p_L, [obj], -0.0002)  # the finger faces pressed on the box: unseen
    p_L, n_L = p_L[keep], n_L[keep]
    cloud = make_cloud(np.concatenate([p_O, p_L]), np.concatenate([n_O, n_L]))
    return dict(cloud=cloud, p_object=p_O, p_giver=p_L, object_box=obj)


@pytest.fixture(scope="session")
def synthetic() -> dict:
    return synthetic_scene()


@pytest.fixture(scope="session")
def station_scene():
    scene = handover_scene("004_sugar_box", giver="left")
    return scene, scene.cloud()


def closing_box(X_WG: RigidTransform, gripper=None) -> Box:
    """The box between the open pads, posed."""
    gripper = gripper or open_gripper()
    bounds = gripper.closing_G
    return Box(X_WG.multiply(RigidTransform(bounds.mean(axis=0))), bounds[1] - bounds[0])


def pose(X: np.ndarray) -> RigidTransform:
    return RigidTransform(RotationMatrix(X[:3, :3]), X[:3, 3])


def assert_clear(X_WG: RigidTransform, p_cloud: np.ndarray, p_giver: np.ndarray) -> None:
    """The open receiver touches no cloud point and holds no giver point between its pads."""
    assert not points_in_boxes(p_cloud, gripper_boxes(X_WG, open_gripper())).any()
    assert not points_in_boxes(p_giver, [closing_box(X_WG)]).any()


# ---------------------------------------------------------------------------------------------
# Split


def test_split_synthetic(synthetic):
    object_cloud, gripper_cloud = split_cloud(synthetic["cloud"], X_WG_GIVER, GIVER_OPENING)
    assert object_cloud.size() + gripper_cloud.size() == synthetic["cloud"].size()
    giver = giver_boxes(X_WG_GIVER, GIVER_OPENING)
    in_gripper = points_in_boxes(synthetic["p_giver"], giver, 0.005)
    in_object = ~points_in_boxes(synthetic["p_object"], giver, 0.005)
    assert in_gripper.mean() > 0.95
    assert in_object.mean() > 0.95
    assert gripper_cloud.size() == in_gripper.sum() + (~in_object).sum()
    assert object_cloud.has_normals() and gripper_cloud.has_normals()


def test_split_station(station_scene):
    """Rendered: the points near the object's box and far from the giver's go to the object."""
    scene, cloud = station_scene
    object_cloud, gripper_cloud = split_cloud(cloud, scene.X_WG_giver, scene.giver_opening)
    p = cloud.xyzs().T
    near_object = points_in_boxes(p, [scene.object_box()], 0.003)
    near_giver = points_in_boxes(p, giver_boxes(scene.X_WG_giver, scene.giver_opening), 0.003)
    assert near_object.sum() > 300 and near_giver.sum() > 300
    on_object_side = ~points_in_boxes(p, giver_boxes(scene.X_WG_giver, scene.giver_opening), 0.005)
    assert on_object_side[near_object & ~near_giver].mean() > 0.95
    assert not on_object_side[near_giver & ~near_object].any()
    assert object_cloud.size() == on_object_side.sum()
    assert gripper_cloud.size() > 300


# ---------------------------------------------------------------------------------------------
# Candidate frames and Eq. 1


def test_candidate_frames_are_algorithm_1():
    rng = np.random.default_rng(1)
    n = rng.normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    R = candidate_frames(n)
    assert np.allclose(np.einsum("kji,kjl->kil", R, R), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.allclose(R[:, :, 0], n)  # G_x = N_p
    Gy = np.array([1.0, 0.0, 0.0]) - n[:, :1] * n  # [1,0,0] - ([1,0,0]^T G_x) G_x
    assert np.allclose(R[:, :, 1], Gy / np.linalg.norm(Gy, axis=1, keepdims=True))
    assert np.allclose(R[:, :, 2], np.cross(R[:, :, 0], R[:, :, 1]))


def test_degenerate_normal_uses_the_fallback_axis():
    n = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [1.0, 1e-4, -1e-4], [0.999, 0.0, 0.0447]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    R = candidate_frames(n)
    assert np.all(np.isfinite(R))
    assert np.allclose(np.einsum("kji,kjl->kil", R, R), np.eye(3), atol=1e-9)
    assert np.allclose(R[:2, :, 1], [[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]])  # world y, projected
    assert np.all(R[:, 1, 1] > 0.99)  # nearly parallel: world y too (within ~3 degrees)
    R_z = candidate_frames(n[:1], fallback_W=(0.0, 0.0, 1.0))
    assert np.allclose(R_z[0, :, 1], [0.0, 0.0, 1.0])
    with pytest.raises(ValueError):
        HandoverGraspParams(fallback_W=(1.0, 0.0, 0.01))


def test_cost_matches_hand_computed_reference():
    params = HandoverGraspParams(w1=1.5, w2=0.7, w3=2.5)
    R_giver = RotationMatrix.MakeZRotation(np.pi)  # giver closes along world -x
    s = 1.0 / np.sqrt(2.0)
    cases = [
        # (G_x, G_y, N_p, expected C)
        ([0, 0, 1], [1, 0, 0], [0, 0, 1], -1.5 - 0.7),  # G_y = world x: W1 term = -W1; G_x _|_ giver
        ([1, 0, 0], [0, 1, 0], [1, 0, 0], -0.7 + 2.5),  # approach across x; closing parallel to the giver
        ([0, 0, 1], [-1, 0, 0], [0, 0, 1], 1.5 - 0.7),  # approaching along -x: +W1
        ([s, 0, s], [s, 0, -s], [0, 0, 1], -1.5 * s - 0.7 * 0.5 + 2.5 * 0.5),
        ([0, 1, 0], [1, 0, 0], [0, s, s], -1.5 - 0.7 * 0.5),
    ]
    for Gx, Gy, n_p, expected in cases:
        R = np.column_stack([Gx, Gy, np.cross(Gx, Gy)])[None].astype(float)
        assert handover_cost(R, np.array([n_p], float), R_giver, params)[0] == pytest.approx(expected)
        terms = cost_terms(R, np.array([n_p], float), R_giver, params.approach_W)[0]
        assert terms[0] == pytest.approx(np.dot([1, 0, 0], Gy))
        assert terms[1] == pytest.approx(np.dot(n_p, Gx) ** 2)
        assert terms[2] == pytest.approx(np.dot(Gx, [-1, 0, 0]) ** 2)


def test_parallel_to_the_giver_costs_w3_more():
    params = HandoverGraspParams()
    R_giver = RotationMatrix.MakeZRotation(np.pi)
    perpendicular = np.column_stack([[0, 0, 1], [1, 0, 0], [0, 1, 0]]).astype(float)
    parallel = np.column_stack([[1, 0, 0], [0, 0, -1], [0, 1, 0]]).astype(float)  # same G_z, rolled
    n = np.array([[0, 0, 1], [1, 0, 0]], float)
    cost = handover_cost(np.stack([perpendicular, parallel]), n, R_giver, params)
    approach = cost_terms(np.stack([perpendicular, parallel]), n, R_giver, params.approach_W)[:, 0]
    assert cost[1] - cost[0] == pytest.approx(params.w3 + params.w1 * (approach[0] - approach[1]))
    no_w1 = HandoverGraspParams(w1=0.0)
    cost = handover_cost(np.stack([perpendicular, parallel]), n, R_giver, no_w1)
    assert cost[1] - cost[0] == pytest.approx(no_w1.w3)


# ---------------------------------------------------------------------------------------------
# Selection on the synthetic scene


def test_synthetic_grasp_is_clear_and_the_argmin(synthetic):
    params = HandoverGraspParams()
    result = select_handover_grasp(synthetic["cloud"], X_WG_GIVER, GIVER_OPENING, np.random.default_rng(0), params)
    assert result.found, result.reason
    assert result.num_candidates == 100 and 0 < result.num_feasible < 100
    assert set(result.candidate_rejections) == set(REJECTIONS) and set(result.terms) == set(TERMS)
    feasible = result.candidate_feasible
    assert result.num_feasible == feasible.sum()
    for X in result.candidate_X_WG[feasible]:
        assert_clear(pose(X), synthetic["cloud"].xyzs().T, synthetic["p_giver"])
    # Brute force: score every feasible candidate one by one with Eq. 1 written out.
    a, g = np.array([1.0, 0.0, 0.0]), X_WG_GIVER.rotation().matrix()[:, 0]
    costs = {}
    for k in np.flatnonzero(feasible):
        R, n = result.candidate_X_WG[k, :3, :3], result.candidate_normals[k]
        costs[k] = -params.w1 * a @ R[:, 1] - params.w2 * (n @ R[:, 0]) ** 2 + params.w3 * (R[:, 0] @ g) ** 2
    least = min(costs.values())
    assert result.cost == pytest.approx(least) and result.index in costs
    # Ties (the least cost's tie_tol bucket) go to the pads sitting most fully on the object and
    # nearest (horizontally) to the object's centre: brute force too.
    p_object = split_cloud(synthetic["cloud"], X_WG_GIVER, GIVER_OPENING)[0].xyzs().T.astype(float)
    both = np.concatenate([p_object, mirrored(p_object, X_WG_GIVER)])
    p_WC = 0.5 * (both.min(axis=0) + both.max(axis=0))
    offsets = {}
    for k in (k for k, c in costs.items() if c < least + params.tie_tol):
        X = pose(result.candidate_X_WG[k])
        between = p_object[points_in_boxes(p_object, [closing_box(X)])]
        p_GC = X.inverse().multiply(between.mean(axis=0)) - open_gripper().pad_center_G
        lever = (p_WC - X.multiply(open_gripper().pad_center_G))[:2]
        offsets[k] = np.hypot(p_GC[1], p_GC[2]) + np.hypot(*lever)
    assert len(offsets) > 1  # the flat faces tie
    best = min(offsets, key=offsets.get)
    assert result.index == best
    assert np.allclose(result.X_WG.GetAsMatrix4(), result.candidate_X_WG[best])
    plain = select_handover_grasp(
        synthetic["cloud"], X_WG_GIVER, GIVER_OPENING, np.random.default_rng(0), HandoverGraspParams(tie_tol=0.0)
    )
    assert plain.index == min(costs, key=costs.get)  # the plain argmin: the first least cost
    assert np.all(np.isinf(result.candidate_costs[~feasible]))
    # The chosen grasp: horizontal along +x, closing perpendicular to the giver, on the box.
    assert result.terms["approach"] > 0.99 and result.terms["giver_parallel"] < 0.01
    assert fingers_straddle(result.X_WG, synthetic["object_box"], open_gripper())


def test_synthetic_candidates_parallel_to_the_giver_cost_more(synthetic):
    result = select_handover_grasp(synthetic["cloud"], X_WG_GIVER, GIVER_OPENING, np.random.default_rng(2))
    feasible = result.candidate_feasible
    parallel = feasible & (result.candidate_terms["giver_parallel"] > 0.9)
    good = feasible & (result.candidate_terms["giver_parallel"] < 0.1) & (result.candidate_terms["approach"] > 0.9)
    assert parallel.any() and good.any()  # the +-x faces (normals along the giver's closing axis)
    assert result.candidate_costs[parallel].min() > result.candidate_costs[good].max()


def test_degenerate_candidates_in_the_scene(synthetic):
    """The box's +-x faces have normals along world x: their candidates approach along world y."""
    result = select_handover_grasp(synthetic["cloud"], X_WG_GIVER, GIVER_OPENING, np.random.default_rng(2))
    along_x = np.abs(result.candidate_normals[:, 0]) > 0.999
    assert along_x.any()
    R = result.candidate_X_WG[along_x, :3, :3]
    assert np.all(np.isfinite(R)) and np.allclose(R[:, :, 1], [0.0, 1.0, 0.0])
    assert np.allclose(result.candidate_terms["approach"][along_x], 0.0)


def test_infeasible_candidates_are_skipped_not_a_break(synthetic):
    """Algorithm 1's `break`: read literally, an infeasible first candidate would end the search."""
    for seed in range(50):
        result = select_handover_grasp(synthetic["cloud"], X_WG_GIVER, GIVER_OPENING, np.random.default_rng(seed))
        if not result.candidate_feasible[0]:
            break
    else:
        pytest.fail("no seed whose first candidate is infeasible")
    assert result.found and result.index > 0 and result.num_feasible > 1
    assert np.isinf(result.candidate_costs[0])


def test_same_seed_same_grasp(synthetic):
    first, again, other = (
        select_handover_grasp(synthetic["cloud"], X_WG_GIVER, GIVER_OPENING, np.random.default_rng(seed))
        for seed in (7, 7, 8)
    )
    assert np.array_equal(first.X_WG.GetAsMatrix4(), again.X_WG.GetAsMatrix4())
    assert np.array_equal(first.candidate_costs, again.candidate_costs)
    assert not np.array_equal(first.candidate_points, other.candidate_points)


def test_approach_axis_is_a_parameter(synthetic):
    """A receiver on the far side approaches along -x: the chosen G_y follows."""
    params = HandoverGraspParams(approach_W=(-1.0, 0.0, 0.0))
    result = select_handover_grasp(synthetic["cloud"], X_WG_GIVER, GIVER_OPENING, np.random.default_rng(0), params)
    assert result.found
    assert result.X_WG.rotation().matrix()[0, 1] < -0.99
    assert np.allclose(receiver_axes([0.0, -0.5, 0.0], [0.55, 0.0, 0.45]), [[1, 0, 0], [0, 1, 0]])
    assert np.allclose(receiver_axes([0.0, 0.5, 0.0], [0.55, 0.0, 0.45]), [[1, 0, 0], [0, -1, 0]])
    assert np.allclose(receiver_axes([1.2, 0.5, 0.0], [0.55, 0.0, 0.45]), [[-1, 0, 0], [0, -1, 0]])


def test_empty_object_cloud_gives_no_grasp(synthetic):
    only_giver = make_cloud(synthetic["p_giver"], np.tile([0.0, 0.0, 1.0], (len(synthetic["p_giver"]), 1)))
    for cloud in (only_giver, make_cloud(np.zeros((0, 3)), np.zeros((0, 3)))):
        result = select_handover_grasp(cloud, X_WG_GIVER, GIVER_OPENING, np.random.default_rng(0))
        assert not result.found and result.X_WG is None and result.cost == np.inf
        assert "empty" in result.reason and result.num_object_points == 0


# ---------------------------------------------------------------------------------------------
# Station: the left arm holds the object in the hand-over zone, three cameras see it


def test_station_handover_grasp(station_scene):
    scene, cloud = station_scene
    assert scene.giver == "left" and scene.receiver == "right"
    assert np.allclose(scene.receiver_axes(), [[1, 0, 0], [0, 1, 0]])
    _, gripper_cloud = split_cloud(cloud, scene.X_WG_giver, scene.giver_opening)
    p_cloud, p_giver = cloud.xyzs().T, gripper_cloud.xyzs().T
    found = 0
    for seed in range(5):
        result = select_handover_grasp(cloud, scene.X_WG_giver, scene.giver_opening, np.random.default_rng(seed))
        assert result.found, result.reason
        found += 1
        for X in result.candidate_X_WG[result.candidate_feasible]:
            assert_clear(pose(X), p_cloud, p_giver)
        assert fingers_straddle(result.X_WG, scene.object_box(), open_gripper())  # the true object
        # The giver points down and closes across a; with W3 < W1 the approach along a wins.
        assert result.terms["approach"] > 0.9, result.terms
    assert found == 5
    # The split keeps the object's points and nothing of the giver's fingers: every object point
    # lies on the true object (its box grown by the depth cameras' noise), so its hull is the
    # object's and not the space between the giver's fingers.
    object_cloud, _ = split_cloud(cloud, scene.X_WG_giver, scene.giver_opening)
    box = scene.object_box()
    grown = Box(box.X_WB, np.asarray(box.size) + 2 * 0.005)
    assert points_in_boxes(object_cloud.xyzs().T, [grown]).mean() > 0.99


def test_extra_checks_only_remove_candidates(synthetic):
    """Switched off, the extra checks leave the paper's Collision and IsBetweenFingers alone."""
    paper = HandoverGraspParams(approach_distance=0.0, min_points=0, avoid_giver_boxes=False, check_hull=False,
                                max_lever=None, max_unseen_lever=None)
    rng = (np.random.default_rng(4) for _ in range(2))
    full, bare = (select_handover_grasp(synthetic["cloud"], X_WG_GIVER, GIVER_OPENING, next(rng), p)
                  for p in (HandoverGraspParams(), paper))
    assert np.array_equal(full.candidate_points, bare.candidate_points)
    assert np.all(bare.candidate_feasible[full.candidate_feasible])
    assert bare.num_feasible >= full.num_feasible
    for name in ("few_points", "scene", "object_hull", "lever"):
        assert not bare.candidate_rejections[name].any()


# ---------------------------------------------------------------------------------------------
# Ranking, widths, levers and the giver's arm


def test_rank_orders_by_cost_then_tie_break_within_a_bucket():
    costs = np.array([0.2002, 0.2006, np.inf, -1.0, -0.9995, 0.5])
    tie_break = np.array([0.1, 0.05, 0.0, 0.2, 0.1, 0.0])
    order = rank(costs, tie_break, tie_tol=1e-3)
    assert list(order) == [4, 3, 1, 0, 5]  # infeasible (inf) left out
    assert list(rank(costs, tie_break, tie_tol=0.0)) == [3, 4, 0, 1, 5]


def test_widths_and_levers_of_a_box_between_the_pads():
    gripper = open_gripper()
    R = RotationMatrix.MakeZRotation(0.0).matrix()[None]  # G_x = W_x
    p_WG = np.array([[0.0, -gripper.pad_center_G[1], 0.0]])  # pads' centre at the origin
    rng = np.random.default_rng(0)
    p_WP = rng.uniform([-0.02, -0.01, -0.01], [0.02, 0.01, 0.01], size=(200, 3))  # 4 cm across G_x
    closing = np.ones((1, len(p_WP)), dtype=bool)
    assert widths(R, closing, p_WP)[0] == pytest.approx(0.04, abs=1e-3)
    assert widths(R, np.zeros_like(closing), p_WP)[0] == 0.0
    assert levers(R, p_WG, np.array([0.03, 0.04, -0.5]), gripper)[0] == pytest.approx(0.05)  # hangs below


def test_candidates_move_to_centre_the_object_seen_between_their_pads():
    R = np.stack([np.eye(3), np.eye(3)])  # G_x = W_x
    p_WG = np.array([[-0.036, 0.0, 0.0], [0.0, 0.0, 0.0]])
    rng = np.random.default_rng(0)
    p_WP = rng.uniform([-0.014, -0.01, -0.01], [0.014, 0.01, 0.01], size=(200, 3))  # 2.8 cm across G_x
    face = np.abs(p_WP[:, 0] - 0.014) < 0.002  # the second candidate saw only one face
    closing = np.stack([np.ones(len(p_WP), dtype=bool), face])
    p_WC, moved = centered_positions(R, p_WG, closing, p_WP, min_width=0.01)
    assert moved.tolist() == [True, False]
    np.testing.assert_allclose(p_WC[0], [0.0, 0.0, 0.0], atol=1e-3)  # the box's mid-plane at the pads' centre
    np.testing.assert_array_equal(p_WC[1], p_WG[1])


def test_the_chosen_grasp_centres_the_object_between_its_pads(station_scene):
    scene, cloud = station_scene
    object_cloud, _ = split_cloud(cloud, scene.X_WG_giver, scene.giver_opening)
    p_WO = object_cloud.xyzs().T
    for center, limit in ((True, 0.004), (False, np.inf)):
        params = HandoverGraspParams(center=center)
        result = select_handover_grasp(cloud, scene.X_WG_giver, scene.giver_opening, np.random.default_rng(0), params)
        assert result.found, result.reason
        X_GW = result.X_WG.inverse()
        p_GO = X_GW.multiply(p_WO.T).T
        between = (np.abs(p_GO[:, 1] - open_gripper().pad_center_G[1]) < 0.012) & (np.abs(p_GO[:, 2]) < 0.011)
        between &= np.abs(p_GO[:, 0]) < 0.058
        mid = 0.5 * (p_GO[between, 0].min() + p_GO[between, 0].max())
        assert abs(mid) < limit, (center, mid)
        if not center:
            assert abs(mid) > 0.01  # placed at one pad, the object sits off the gripper's centre


def test_pad_gaps_measure_how_far_the_object_falls_short_of_the_pads_ends():
    gripper = open_gripper()
    R = np.eye(3)[None]  # G = W
    p_WG = np.array([[0.0, -gripper.pad_center_G[1], 0.0]])  # pads' centre at the origin
    back, front = gripper.closing_G[:, 1] - gripper.pad_center_G[1]  # the pads' ends along G_y
    y = np.linspace(-0.05, 0.05, 101)
    p_WP = np.stack([np.zeros_like(y), y, np.zeros_like(y)], axis=1)  # a rod along the approach
    covered = (np.abs(p_WP[:, 1]) <= front)[None]
    assert pad_gaps(R, p_WG, covered, p_WP, gripper)[0] == pytest.approx(0.0, abs=1e-3)
    rim = (covered & (p_WP[:, 1] >= back + 0.008))  # the object's near end 8 mm into the pads
    assert pad_gaps(R, p_WG, rim, p_WP, gripper)[0] == pytest.approx(0.008, abs=1e-3)
    assert pad_gaps(R, p_WG, np.zeros_like(covered), p_WP, gripper)[0] == pytest.approx(front - back)


def test_shallow_candidates_are_rejected(station_scene):
    scene, cloud = station_scene
    rng = (np.random.default_rng(4) for _ in range(2))
    loose, strict = (select_handover_grasp(cloud, scene.X_WG_giver, scene.giver_opening, next(rng), p)
                     for p in (HandoverGraspParams(max_pad_gap=None), HandoverGraspParams(max_pad_gap=-0.001)))  # no pad is over-covered
    assert np.array_equal(loose.candidate_points, strict.candidate_points)
    assert not loose.candidate_rejections["shallow"].any() and strict.candidate_rejections["shallow"].all()
    assert not strict.found


def test_a_centre_above_the_pads_is_a_lever_unless_it_lies_along_their_normal():
    gripper = open_gripper()
    p_WG = np.array([[0.0, -gripper.pad_center_G[1], 0.0]])  # pads' centre at the origin (G = W)
    side = RotationMatrix.MakeZRotation(0.0).matrix()[None]  # normal G_x = W_x, horizontal
    assert levers(side, p_WG, np.array([0.0, 0.0, 0.04]), gripper)[0] == pytest.approx(0.04)  # tips over
    assert levers(side, p_WG, np.array([0.0, 0.03, 0.04]), gripper)[0] == pytest.approx(0.05)
    assert levers(side, p_WG, np.array([0.0, 0.0, -0.04]), gripper)[0] == pytest.approx(0.0, abs=1e-6)  # hangs
    # pads top and bottom (G_x = W_z): a centre straight above them presses on the lower pad
    X_WG = RigidTransform(RotationMatrix.MakeYRotation(-np.pi / 2), [0.0, 0.0, 0.0])
    top_bottom = X_WG.rotation().matrix()[None]
    assert top_bottom[0, :, 0] == pytest.approx([0.0, 0.0, 1.0])
    p_WG = (X_WG.translation() - top_bottom[0] @ gripper.pad_center_G)[None]
    assert levers(top_bottom, p_WG, np.array([0.0, 0.0, 0.04]), gripper)[0] == pytest.approx(0.0, abs=1e-6)


def test_pads_far_from_the_objects_centre_are_rejected(station_scene):
    scene, cloud = station_scene
    loose = HandoverGraspParams(max_lever=None, max_unseen_lever=None)
    strict = HandoverGraspParams(max_lever=0.03)
    rng = (np.random.default_rng(2) for _ in range(2))
    bare, checked = (select_handover_grasp(cloud, scene.X_WG_giver, scene.giver_opening, next(rng), p)
                     for p in (loose, strict))
    assert np.array_equal(bare.candidate_points, checked.candidate_points)
    np.testing.assert_array_equal(checked.candidate_rejections["lever"], checked.candidate_levers > 0.03)
    assert not bare.candidate_rejections["lever"].any()
    assert checked.num_feasible < bare.num_feasible  # some feasible grasps held the object at its tip
    assert np.all(checked.candidate_levers[checked.candidate_feasible] <= 0.03)


def test_grips_whose_far_side_is_unseen_may_only_hold_near_the_centre(station_scene):
    params = HandoverGraspParams(max_lever=0.05, min_seen_width=0.01, max_unseen_lever=0.02)
    np.testing.assert_allclose(lever_limits(np.array([0.0, 0.009, 0.01, 0.04]), params), [0.02, 0.02, 0.05, 0.05])
    assert np.all(lever_limits(np.zeros(2), HandoverGraspParams(max_lever=None, max_unseen_lever=None)) == np.inf)
    scene, cloud = station_scene
    rng = (np.random.default_rng(2) for _ in range(2))
    loose, strict = (select_handover_grasp(cloud, scene.X_WG_giver, scene.giver_opening, next(rng), p)
                     for p in (HandoverGraspParams(max_unseen_lever=None), HandoverGraspParams(max_unseen_lever=0.0)))
    assert np.array_equal(loose.candidate_points, strict.candidate_points)
    unseen = strict.candidate_widths < HandoverGraspParams().min_seen_width
    assert np.all(strict.candidate_rejections["lever"][unseen & (strict.candidate_levers > 0.0)])
    assert np.array_equal(strict.candidate_rejections["lever"][~unseen], loose.candidate_rejections["lever"][~unseen])
    assert strict.num_feasible <= loose.num_feasible


def test_pads_on_a_face_pass_and_pads_on_an_edge_do_not():
    box = Box(RigidTransform(), np.array([0.09, 0.06, 0.04]))
    p, n = box_surface(box)
    # the middle of the +x face, 4 mm from its +y edge, on that edge with a blended normal
    p_S = np.array([[0.045, 0.0, 0.0], [0.045, 0.026, 0.0], [0.045, 0.03, 0.0]])
    n_S = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [np.sqrt(0.5), np.sqrt(0.5), 0.0]])
    share = face_shares(p_S, n_S, p, n, radius=0.01, angle=np.deg2rad(25.0))
    assert share[0] == 1.0
    assert 0.5 < share[1] < 0.9  # the pad would hang over the edge
    assert share[2] == 0.0  # no point near it has its normal: G_x would close diagonally
    assert face_shares(p_S[:1] + 1.0, n_S[:1], p, n, 0.01, 0.4)[0] == 1.0  # no neighbours: no evidence


def test_edge_candidates_are_rejected_and_nothing_else_changes(station_scene):
    scene, cloud = station_scene
    rng = (np.random.default_rng(3) for _ in range(2))
    loose, strict = (select_handover_grasp(cloud, scene.X_WG_giver, scene.giver_opening, next(rng), p)
                     for p in (HandoverGraspParams(min_face_share=0.0), HandoverGraspParams()))
    assert np.array_equal(loose.candidate_points, strict.candidate_points)
    assert not loose.candidate_rejections["edge"].any()
    edge = strict.candidate_rejections["edge"]
    assert edge.any() and not edge.all()
    others = ~np.any([m for k, m in strict.candidate_rejections.items() if k != "edge"], axis=0)
    np.testing.assert_array_equal(strict.candidate_feasible, others & ~edge)
    assert strict.found and not edge[strict.index]


def test_the_split_gives_the_givers_arm_behind_its_palm_to_the_giver(station_scene):
    scene, _ = station_scene
    X = scene.X_WG_giver
    palm_front = open_gripper().boxes_G[0, 1, 1]
    behind = X.multiply(np.array([[0.2, palm_front - 0.3, 0.1], [-0.3, palm_front - 0.05, -0.2]]).T).T
    in_front = X.multiply(np.array([[0.0, palm_front + 0.08, 0.0]]).T).T
    mask = giver_mask(np.vstack([behind, in_front]), X, scene.giver_opening)
    assert list(mask) == [True, True, False]


# ---------------------------------------------------------------------------------------------
# The fast checks decide exactly as their plain reference computations


def _station_candidates(scene, cloud, seed: int, count: int = 100):
    """Seeded candidates of the station scene, and the split's object and giver points."""
    from bimanual.skills.grasping import _cloud_arrays
    from bimanual.skills.handover_grasp import candidate_poses

    params = HandoverGraspParams()
    on_giver = giver_mask(cloud.xyzs().T, scene.X_WG_giver, scene.giver_opening, margin=params.split_margin)
    p_WO, n_WO = _cloud_arrays(cloud, ~on_giver)
    p_WL = cloud.xyzs().T[on_giver].astype(float)
    index = np.random.default_rng(seed).integers(len(p_WO), size=count)
    R_WG, p_WG = candidate_poses(p_WO[index], n_WO[index], open_gripper(), params)
    return R_WG, p_WG, p_WO, n_WO, p_WL, index


@pytest.mark.parametrize("seed", range(3))
def test_candidate_checks_decide_as_every_point_in_every_frame(station_scene, seed):
    from bimanual.skills.grasping import _box_tests, _inside, points_in_gripper_frames, scene_free
    from bimanual.skills.handover_grasp import check_handover_candidates, handover_hull, reaches_into_hull

    scene, cloud = station_scene
    params, gripper = HandoverGraspParams(), open_gripper()
    R_WG, p_WG, p_WO, _, p_WL, _ = _station_candidates(scene, cloud, seed)
    giver = gripper_boxes(scene.X_WG_giver, wsg_gripper_model(0.5 * scene.giver_opening))
    rejections, closing = check_handover_candidates(R_WG, p_WG, p_WO, p_WL, scene.X_WG_giver, giver, gripper, params)
    xyz = points_in_gripper_frames(R_WG, p_WG, np.concatenate([p_WO, p_WL]))  # every point, every frame
    abs_xyz = [np.abs(xyz[0]), None, np.abs(xyz[2])]
    touching = np.zeros(xyz.shape[1:], dtype=bool)
    for bounds, mirror in _box_tests(gripper.swept(params.approach_distance)):
        touching |= _inside(xyz, abs_xyz, bounds, mirror)
    between = _inside(xyz, abs_xyz, gripper.closing_G)
    n = len(p_WO)
    np.testing.assert_array_equal(rejections["collision"], touching.any(axis=1))
    np.testing.assert_array_equal(rejections["between_fingers"], between[:, n:].any(axis=1))
    np.testing.assert_array_equal(rejections["few_points"], between[:, :n].sum(axis=1) < params.min_points)
    np.testing.assert_array_equal(closing, between[:, :n])
    scene_params = params.grasp_params()
    np.testing.assert_array_equal(rejections["scene"], ~scene_free(R_WG, p_WG, gripper, scene_params, giver, 0.0))
    hull = handover_hull(p_WO, scene.X_WG_giver, params)
    np.testing.assert_array_equal(rejections["object_hull"], reaches_into_hull(R_WG, p_WG, gripper, hull, 0.002))
    for name in ("collision", "between_fingers", "scene"):
        assert rejections[name].any() and not rejections[name].all()


def test_hull_check_samples_the_boxes_as_box_samples_does(station_scene):
    from bimanual.skills.grasping import rotated
    from bimanual.skills.handover_grasp import box_samples, handover_hull, reaches_into_hull

    scene, cloud = station_scene
    R_WG, p_WG, p_WO, _, _, _ = _station_candidates(scene, cloud, 4)
    gripper = open_gripper()
    hull = handover_hull(p_WO, scene.X_WG_giver, HandoverGraspParams())
    p_WQ = p_WG[:, None] + rotated(R_WG, box_samples(gripper.boxes_G))
    signed = np.max(p_WQ @ hull.normals.T + hull.offsets, axis=-1)  # every sample, every facet
    expected = np.any(signed < -0.002, axis=1)
    assert expected.any() and not expected.all()
    np.testing.assert_array_equal(reaches_into_hull(R_WG, p_WG, gripper, hull, 0.002), expected)


def test_face_shares_count_as_every_pair(station_scene):
    scene, cloud = station_scene
    _, _, p_WO, n_WO, _, index = _station_candidates(scene, cloud, 5)
    p_WS, n_WS = p_WO[index], n_WO[index]
    radius, angle = 0.01, np.deg2rad(25.0)
    near = np.linalg.norm(p_WS[:, None] - p_WO[None], axis=2) <= radius  # every pair
    alike = near & ((n_WS @ n_WO.T) >= np.cos(angle))
    expected = alike.sum(axis=1) / near.sum(axis=1)
    shares = face_shares(p_WS, n_WS, p_WO, n_WO, radius, angle)
    np.testing.assert_array_equal(shares, expected)
    assert (shares < 0.9).any() and (shares == 1.0).any()


def test_object_centre_is_the_box_around_the_points_and_their_mirror_images(station_scene):
    from bimanual.skills.handover_grasp import object_center

    scene, cloud = station_scene
    _, _, p_WO, _, _, _ = _station_candidates(scene, cloud, 0)
    both = np.concatenate([p_WO, mirrored(p_WO, scene.X_WG_giver)])
    np.testing.assert_array_equal(object_center(p_WO, scene.X_WG_giver), 0.5 * (both.min(axis=0) + both.max(axis=0)))

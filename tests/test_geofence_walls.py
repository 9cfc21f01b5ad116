"""Design 1, geofenced: the fence is checked with link 6's sweep, the bin's walls with the hand.

Scripted scenes (a box's visible faces as a cloud with normals, in the ``shared_bin`` source bin,
the left arm's half): no trial runs.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import BaseField, Fields, PointCloud

from bimanual.designs.geofenced.params import GeofenceParams
from bimanual.designs.geofenced.workspace import arm_workspaces, fence_admits, fence_gripper, lean_away
from bimanual.planning.geofence import virtual_wall
from bimanual.skills.bin_picking import BinPicker, PickState
from bimanual.skills.grasping import GripperModel, gripper_overlaps, scene_free, select_grasp, tilted_toward_approach
from bimanual.skills.perception import subset
from bimanual.station.builder import make_station
from bimanual.station.scenario import load_scenario

FLOOR_Z = 0.015  # m: the top of the source bin's floor
SUGAR_FLAT = (0.089, 0.175, 0.044)  # m: a sugar box lying on its broad face
SUGAR_UP = (0.089, 0.044, 0.175)  # m: a sugar box standing on its end


def box_cloud(center: np.ndarray, size: tuple[float, float, float], step: float = 0.005) -> PointCloud:
    """Returns points every ``step`` on an axis-aligned box's top and sides (the faces cameras
    above see), with outward normals."""
    half, points, normals = 0.5 * np.asarray(size), [], []
    for axis in range(3):
        for sign in ((1.0,) if axis == 2 else (-1.0, 1.0)):
            u_axis, v_axis = [a for a in range(3) if a != axis]
            u, v = np.meshgrid(np.arange(-half[u_axis], half[u_axis] + 1e-9, step),
                               np.arange(-half[v_axis], half[v_axis] + 1e-9, step))
            face = np.zeros((u.size, 3))
            face[:, u_axis], face[:, v_axis], face[:, axis] = u.ravel(), v.ravel(), sign * half[axis]
            points.append(face + center)
            normals.append(np.tile(np.eye(3)[axis] * sign, (len(face), 1)))
    cloud = PointCloud(sum(len(p) for p in points), Fields(BaseField.kXYZs | BaseField.kNormals))
    cloud.mutable_xyzs()[:] = np.concatenate(points).T
    cloud.mutable_normals()[:] = np.concatenate(normals).T
    return cloud


@pytest.fixture(scope="module")
def left_arm():
    """The left arm's fence model, hand model, bin walls, virtual wall and workspace."""
    scenario = load_scenario("shared_bin")
    station = make_station(scenario)
    params = GeofenceParams()
    workspace = arm_workspaces(station, scenario, params)["left"]
    fence = fence_gripper(station, scenario, "left")
    hand = GripperModel(fence.hand_G, fence.closing_G)
    return dict(params=params, workspace=workspace, fence=fence, hand=hand, walls=list(workspace.source.obstacles),
                wall=virtual_wall(workspace.fence, params.fence.band))


def search(arm: dict, cloud: PointCloud, gripper: GripperModel):
    """The grasp search a pick runs on ``cloud`` with ``gripper`` against the walls and the virtual wall."""
    approach = lean_away(arm["workspace"].fence, arm["params"], arm["fence"], cloud)
    return select_grasp(cloud, np.random.default_rng(0), 100, obstacles=[*arm["walls"], arm["wall"]],
                        approach_W=approach, gripper=gripper, target=cloud, params=arm["params"].picking.grasp)


def wall_y(arm: dict) -> float:
    """Where the left arm's virtual wall stands (m): the fence is the plane y = 0, the band around it."""
    return 0.5 * arm["params"].fence.band


def resting(size: tuple[float, float, float], x: float, y: float) -> np.ndarray:
    """The centre of a box of ``size`` resting on the bin's floor at (x, y)."""
    return np.array([x, y, FLOOR_Z + 0.5 * size[2]])


def test_a_flat_box_beside_a_wall_has_a_grasp_for_the_hand_with_link_6_kept_off_the_fence_only(left_arm):
    # A sugar box lying flat 2.5 cm from the bin's near wall (x = 0.355), 4 cm from the virtual wall.
    cloud = box_cloud(resting(SUGAR_FLAT, 0.355 + 0.025 + 0.5 * SUGAR_FLAT[0], wall_y(left_arm) + 0.04 + 0.5 * SUGAR_FLAT[1]), SUGAR_FLAT)
    whole = search(left_arm, cloud, left_arm["fence"])
    assert not whole.found  # link 6's sweep meets the near wall's top at every candidate
    hand = search(left_arm, cloud, left_arm["hand"])
    assert hand.found
    X = hand.candidate_X_WG
    admitted = fence_admits(X, left_arm["fence"], left_arm["wall"], left_arm["params"].picking.grasp)
    assert admitted.any()
    for index in np.flatnonzero(admitted):
        X_WG = RigidTransform(RotationMatrix(X[index, :3, :3]), X[index, :3, 3])
        assert not gripper_overlaps(X_WG, left_arm["wall"], left_arm["fence"])  # link 6 behind the fence
        assert not any(gripper_overlaps(X_WG, wall, left_arm["hand"]) for wall in left_arm["walls"])


def test_near_the_fence_the_whole_model_finds_the_rolls_the_hands_search_passes_over(left_arm):
    # A sugar box standing 1 cm from the near wall, 7 cm from the virtual wall: the hand's search keeps
    # each candidate's first roll its hand fits, and at those link 6 crosses the fence.
    cloud = box_cloud(resting(SUGAR_UP, 0.355 + 0.01 + 0.5 * SUGAR_UP[0], wall_y(left_arm) + 0.07 + 0.5 * SUGAR_UP[1]), SUGAR_UP)
    hand = search(left_arm, cloud, left_arm["hand"])
    assert hand.found and not fence_admits(hand.candidate_X_WG, left_arm["fence"], left_arm["wall"],
                                           left_arm["params"].picking.grasp).any()
    whole = search(left_arm, cloud, left_arm["fence"])
    assert whole.found
    assert fence_admits(whole.candidate_X_WG, left_arm["fence"], left_arm["wall"], left_arm["params"].picking.grasp).all()


def test_fence_admits_agrees_with_the_search_check_of_the_whole_model(left_arm):
    cloud = box_cloud(resting(SUGAR_UP, 0.55, wall_y(left_arm) + 0.03 + 0.5 * SUGAR_UP[1]), SUGAR_UP)
    X = search(left_arm, cloud, left_arm["hand"]).candidate_X_WG
    params = left_arm["params"].picking.grasp
    expected = scene_free(X[:, :3, :3], X[:, :3, 3], left_arm["fence"], params, [left_arm["wall"]], None)
    admitted = fence_admits(X, left_arm["fence"], left_arm["wall"], params)
    np.testing.assert_array_equal(admitted, expected)
    assert admitted.any() and not admitted.all()  # beside the fence some hand grasps cross with link 6


def test_the_picker_leaves_out_what_the_design_does_not_admit(left_arm):
    cloud = box_cloud(resting(SUGAR_UP, 0.55, 0.15), SUGAR_UP)
    reached = []

    def reach(X_WG, q, X_now):
        reached.append(X_WG.translation())
        return X_WG

    def picker(admit):
        return BinPicker("left", left_arm["params"].picking, np.random.default_rng(0), reach,
                         [*left_arm["walls"], left_arm["wall"]], left_arm["hand"], admit=admit)

    none = picker(lambda X: np.zeros(len(X), dtype=bool)).choose(cloud, None, np.zeros(7), RigidTransform(), 1.0, PickState())
    assert none.X_WG is None and not reached
    assert none.why.startswith("the design admits none of the") and none.why.endswith("collision-free grasps")
    free = picker(None).choose(cloud, None, np.zeros(7), RigidTransform(), 1.0, PickState())
    cheapest = free.X_WG.translation()
    others = lambda X: ~np.all(np.isclose(X[:, :3, 3], cheapest, atol=1e-9), axis=1)  # noqa: E731  (all but the cheapest)
    next_one = picker(others).choose(cloud, None, np.zeros(7), RigidTransform(), 1.0, PickState())
    assert next_one.X_WG is not None and not np.allclose(next_one.X_WG.translation(), cheapest)
    costs = np.asarray(next_one.grasp.candidate_costs)
    chosen = np.flatnonzero(np.all(np.isclose(next_one.grasp.candidate_X_WG[:, :3, 3], next_one.X_WG.translation()), axis=1))
    assert costs[chosen].min() == pytest.approx(costs[others(next_one.grasp.candidate_X_WG)].min())  # the cheapest admitted


def test_a_grasp_closing_across_the_fence_tilts_so_the_wrist_leans_away(left_arm):
    # A sugar box lying flat along the fence (too long to close along it), 4 cm from the fence: a grasp
    # closing across it must keep link 6 behind the fence, which only the approach's lean does.
    size = (SUGAR_FLAT[1], SUGAR_FLAT[0], SUGAR_FLAT[2])
    box = box_cloud(resting(size, 0.5, 0.04 + 0.5 * size[1]), size)
    cloud = subset(box, box.xyzs()[1] > wall_y(left_arm))  # the design's cloud ends at the virtual wall
    params = left_arm["params"].picking.grasp
    assert params.max_tilt > 0.0

    def admitted(grasp_params):
        arm = dict(left_arm, params=dc.replace(left_arm["params"], picking=dc.replace(left_arm["params"].picking,
                                                                                       grasp=grasp_params)))
        found = [np.zeros((0, 4, 4))]
        for model in (left_arm["fence"], left_arm["hand"]):  # the searches in turn (``search_model``)
            result = search(arm, cloud, model)
            if result.found:
                X = result.candidate_X_WG
                found.append(X[fence_admits(X, left_arm["fence"], left_arm["wall"], grasp_params)])
        return np.concatenate(found)

    assert len(admitted(dc.replace(params, max_tilt=0.0))) == 0  # closing along the normal: link 6 crosses
    X = admitted(params)
    assert len(X) > 0
    for X_WG in X:
        Gx, Gy = X_WG[:3, 0], X_WG[:3, 1]
        assert abs(Gx[1]) > 0.8  # closing across the fence
        assert Gy[1] < -0.1  # the approach leans toward the fence: the wrist away from it
        assert np.degrees(np.arccos(min(1.0, abs(Gx[1])))) <= np.degrees(params.max_tilt) + 1e-6


def test_tilted_toward_approach_turns_the_axis_square_to_the_approach_by_at_most_the_bound():
    lean = np.deg2rad(20.0)
    a_W = np.array([0.0, -np.sin(lean), -np.cos(lean)])
    Gx = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    full = tilted_toward_approach(Gx, a_W, np.deg2rad(30.0))
    np.testing.assert_allclose(full @ a_W, 0.0, atol=1e-12)  # square to the approach: all of its lean kept
    np.testing.assert_allclose(full[2], Gx[2])  # already square: unturned
    part = tilted_toward_approach(Gx[:1], a_W, np.deg2rad(10.0))[0]
    assert np.degrees(np.arccos(part @ Gx[0])) == pytest.approx(10.0)
    assert abs(part @ a_W) < abs(Gx[0] @ a_W)
    np.testing.assert_allclose(np.linalg.norm(full, axis=1), 1.0)

"""The geofenced arm judges an object the dead band cuts by all of it its cameras see
(``designs/geofenced/crossing.py``), on scripted clouds of boxes across the fence."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.perception import PointCloud

from bimanual.designs.geofenced.crossing import CrossingCheck
from bimanual.planning.geofence import Plane
from bimanual.skills.grasping import GraspParams, select_grasp, wsg_gripper_model
from bimanual.skills.perception import subset
from tests.test_geofence_walls import FLOOR_Z, box_cloud

HALF_WIDTH = 0.0208  # m: the dead band's half-width
FENCE = Plane(np.array([0.0, 1.0, 0.0]), 0.0)  # the left arm's view: its half is y > 0
CRACKER_STANDING = (0.06, 0.21, 0.16)  # m: a cracker box standing on its long side, long along y


def joined(*clouds: PointCloud) -> PointCloud:
    """Returns one cloud of several (points and normals)."""
    cloud = PointCloud(sum(c.size() for c in clouds), clouds[0].fields())
    cloud.mutable_xyzs()[:] = np.concatenate([c.xyzs() for c in clouds], axis=1)
    cloud.mutable_normals()[:] = np.concatenate([c.normals() for c in clouds], axis=1)
    return cloud


def mine(cloud: PointCloud) -> PointCloud:
    """Returns the points of a cloud the left arm may take (beyond the dead band)."""
    return subset(cloud, FENCE.signed_distance(cloud.xyzs().T) > HALF_WIDTH)


def check(seen: PointCloud) -> CrossingCheck:
    crossing = CrossingCheck(FENCE, HALF_WIDTH)
    crossing.look(seen)
    return crossing


@pytest.mark.parametrize("center_y, taken", [(-0.05, False), (0.07, True), (0.0, True)])
def test_an_object_across_the_fence_is_left_to_the_other_arm_with_its_middle_beyond_the_dead_band(center_y, taken):
    box = box_cloud(np.array([0.55, center_y, FLOOR_Z + 0.08]), CRACKER_STANDING)
    target = mine(box)
    body, why = check(box)(target)
    assert body.size() > target.size()  # the part beyond the dead band's edge is found
    assert body.xyzs()[1].min() == pytest.approx(center_y - 0.105, abs=0.002)
    assert (why == "") == taken
    if not taken:
        assert "crosses the fence" in why


def test_an_object_whose_middle_lies_just_past_the_dead_band_is_still_taken():
    """Within ``margin`` of the band's edge both arms may try it: neither leaves it for the other."""
    box = box_cloud(np.array([0.55, -0.025, FLOOR_Z + 0.08]), CRACKER_STANDING)
    body, why = check(box)(mine(box))
    assert body.size() > mine(box).size()
    assert why == ""


def test_an_object_both_arms_see_merged_with_a_neighbour_beyond_its_far_end_is_not_left_by_either():
    """Each arm's whole takes in the low box against the object's far end: the left arm sees its
    middle in the right half and the right arm in the left; the views disagree, so neither leaves it."""
    box = box_cloud(np.array([0.55, 0.01, FLOOR_Z + 0.08]), CRACKER_STANDING)  # y from -0.095 to 0.115
    right_end = box_cloud(np.array([0.55, -0.145, FLOOR_Z + 0.025]), (0.05, 0.1, 0.05))  # against y = -0.095
    left_end = box_cloud(np.array([0.55, 0.165, FLOOR_Z + 0.025]), (0.05, 0.1, 0.05))  # against y = 0.115
    seen = joined(box, right_end, left_end)
    body, why = check(seen)(mine(box))
    assert body.xyzs()[1].min() == pytest.approx(-0.195, abs=0.002)  # its whole takes in the right end's box
    assert why == ""
    other = CrossingCheck(FENCE.flipped(), HALF_WIDTH)
    other.look(seen)
    theirs = subset(joined(box, right_end), FENCE.signed_distance(joined(box, right_end).xyzs().T) < -HALF_WIDTH)
    body, why = other(theirs)
    assert body.xyzs()[1].max() == pytest.approx(0.215, abs=0.002)  # the right arm's takes in the left end's
    assert why == ""


def test_an_object_clear_of_the_dead_band_is_its_own_whole():
    box = box_cloud(np.array([0.55, 0.12, FLOOR_Z + 0.08]), (0.06, 0.1, 0.16))
    target = mine(box)
    body, why = check(box)(target)
    assert body is target and why == ""


def test_an_object_touching_it_across_the_fence_beside_its_span_is_not_counted_with_it():
    box = box_cloud(np.array([0.55, 0.07, FLOOR_Z + 0.08]), CRACKER_STANDING)
    beside = box_cloud(np.array([0.55 + 0.03 + 0.05, -0.08, FLOOR_Z + 0.05]), (0.1, 0.1, 0.1))  # its face on the box's
    seen = joined(box, beside)
    body, why = check(seen)(mine(box))
    assert why == ""
    assert body.xyzs()[1].min() == pytest.approx(0.07 - 0.105, abs=0.002)  # the box's own end, not the neighbour's


def test_the_grasp_lever_of_a_cut_object_is_that_of_its_whole():
    """Pads centred on the part beyond the dead band hold the whole far from its centre of mass."""
    box = box_cloud(np.array([0.55, 0.07, FLOOR_Z + 0.08]), CRACKER_STANDING)
    target = mine(box)
    body, _ = check(box)(target)
    params = GraspParams(num_rolls=1)
    p_GC = wsg_gripper_model().pad_center_G
    part = select_grasp(box, np.random.default_rng(0), 200, target=target, params=params)
    whole = select_grasp(box, np.random.default_rng(0), 200, target=target, params=params, body=body)
    assert part.found and whole.found
    assert part.X_WG.multiply(p_GC)[1] > 0.1  # the pads over the middle of the part the arm may take
    assert whole.X_WG.multiply(p_GC)[1] == pytest.approx(0.07, abs=0.015)  # over the whole's middle

"""The single controller's release: how far a carried object is lowered before the fingers open."""

from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from bimanual.designs.single.params import SingleParams
from bimanual.designs.single.placing import Placer, floor_z, release_plan
from bimanual.skills.controller import RegionView
from bimanual.skills.grasping import wsg_gripper_model
from bimanual.station.scenario import Region


def _placer(source_z: float, destination_z: float) -> Placer:
    """A placer whose arm picks from a bin standing at ``source_z`` into one at ``destination_z``."""
    region = Region(frame="bin::bin_base", center=[0.0, 0.0, 0.11], size=[0.39, 0.53, 0.19])
    views = {name: RegionView(name, region, RigidTransform([x, 0.0, z]))
             for name, x, z in (("source", 0.5, source_z), ("destination", -0.5, destination_z))}
    layout = SimpleNamespace(source={"left": views["source"]}, destination={"left": views["destination"]})
    return Placer(layout, SingleParams(), senses=None, ownership=None)


def _pads_z(X_WG: RigidTransform) -> float:
    return float(X_WG.multiply(wsg_gripper_model(0.0).pad_center_G)[2])


def test_floor_is_the_regions_bottom():
    assert floor_z(_placer(0.0, 0.1).layout.destination["left"]) == pytest.approx(0.115)


@pytest.mark.parametrize("destination_z", [0.0, 0.05])
def test_an_object_grasped_low_is_let_go_just_above_the_destination_floor(destination_z):
    placer, pick = _placer(0.0, destination_z), SingleParams().picking
    X_drop = RigidTransform(RotationMatrix.MakeXRotation(-np.pi / 2), [-0.5, 0.0, 0.45])  # G_y straight down
    grasp_at = np.array([0.5, 0.0, 0.015 + 0.03])  # the pads 3 cm above the source floor
    z = placer.release_height(X_drop, grasp_at, "left")
    pads = _pads_z(RigidTransform(X_drop.rotation(), [-0.5, 0.0, z]))
    assert pads == pytest.approx(destination_z + 0.015 + pick.release_clearance + 0.03)
    assert X_drop.translation()[2] - z > pick.release_lower  # lower than the fixed lowering alone
    plan = release_plan(X_drop, 0.0, SingleParams(), X_drop.translation()[2] - z)
    assert min(X.translation()[2] for X in plan.poses) == pytest.approx(z)


def test_an_object_grasped_high_is_lowered_by_release_lower_at_least():
    placer, pick = _placer(0.0, 0.0), SingleParams().picking
    X_drop = RigidTransform(RotationMatrix.MakeXRotation(-np.pi / 2), [-0.5, 0.0, 0.45])
    z = placer.release_height(X_drop, np.array([0.5, 0.0, 0.4]), "left")  # stacked high: hangs far below the pads
    assert z == pytest.approx(0.45 - pick.release_lower)


def _spots_placer(reaches_below_x: float) -> Placer:
    """A placer with three drop-offs along x (0, 0.1, 0.2 m), an object lying at x = 0 in the bin
    and an arm that reaches the spots with x below ``reaches_below_x``."""
    spots = [RigidTransform([x, 0.0, 0.4]) for x in (0.0, 0.1, 0.2)]
    layout = SimpleNamespace(drop_spots=lambda arm: spots, destination={"left": SimpleNamespace(name="bin")})
    ownership = SimpleNamespace(bin_contents=lambda memories, name: np.array([[0.0, 0.0, 0.1]]))
    placer = Placer(layout, SingleParams(), senses=SimpleNamespace(q=lambda context, arm: np.zeros(7)),
                    ownership=ownership)
    placer._reaches = lambda arm, X, q: X.translation()[0] < reaches_below_x
    return placer


def test_drop_spots_rank_the_reachable_ones_farthest_from_the_bins_contents_first():
    placer = _spots_placer(reaches_below_x=0.15)
    ranked = placer.ranked_drop_spots(None, {}, "left")
    assert [X.translation()[0] for X in ranked] == pytest.approx([0.1, 0.0])
    assert placer.drop_spot(None, {}, "left").translation()[0] == pytest.approx(0.1)


def test_other_pairs_of_drop_offs_lie_farthest_apart_first_and_skip_the_tried_one():
    from bimanual.designs.single_joint.placing import other_pairs

    spots = {"left": [RigidTransform([0.0, y, 0.4]) for y in (0.1, 0.2)],
             "right": [RigidTransform([0.0, -y, 0.4]) for y in (0.1, 0.2)]}
    tried = {"left": spots["left"][0], "right": spots["right"][0]}
    pairs = other_pairs(spots, tried, count=2)
    gaps = [pair["left"].translation()[1] - pair["right"].translation()[1] for pair in pairs]
    assert gaps == pytest.approx([0.4, 0.3])
    assert other_pairs(spots, tried, count=0) == []
    assert len(other_pairs(spots, tried, count=10)) == 3  # every pair but the tried one

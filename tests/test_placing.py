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

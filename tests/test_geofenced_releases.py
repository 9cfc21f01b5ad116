"""A geofenced arm releases away from what it released before, and above it
(``designs/geofenced/releases.py``), on the shared bin's workspace and hand-made releases."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform

from bimanual.designs.geofenced.params import GeofenceParams
from bimanual.designs.geofenced.releases import (Released, choose_drop_off, largest_extent, lowest_above_released,
                                                 object_radius, released_here)
from bimanual.designs.geofenced.workspace import (arm_workspaces, carry_heights, floor_height, hang_below_pads,
                                                  reach_from_pads)
from bimanual.skills.grasping import open_gripper
from bimanual.station.builder import make_station
from bimanual.station.scenario import load_scenario
from tests.test_geofenced import cylinder_points


@pytest.fixture(scope="module")
def workspace():
    scenario = load_scenario("shared_bin")
    return arm_workspaces(make_station(scenario), scenario, GeofenceParams())["left"]


def at_pads(X_drop: RigidTransform) -> np.ndarray:
    return X_drop.multiply(open_gripper().pad_center_G)


def test_each_release_goes_to_the_drop_off_farthest_from_the_earlier_ones(workspace):
    spots, reach = workspace.drop_offs, 0.02
    assert choose_drop_off(spots, (), reach) == 0
    first = Released(tuple(at_pads(spots[0])[:2]), 0.02, 0.1)
    second = choose_drop_off(spots, (first,), reach)
    assert second != 0
    third = Released(tuple(at_pads(spots[second])[:2]), 0.02, 0.1)
    assert choose_drop_off(spots, (first, third), reach) not in (0, second)


def test_with_every_drop_off_covered_the_next_goes_where_the_lowest_object_lies(workspace):
    spots = workspace.drop_offs
    tops = (0.05, 0.2, 0.08)  # a box standing on its end at the second drop-off
    released = tuple(Released(tuple(at_pads(X)[:2]), 0.05, top) for X, top in zip(spots, tops))
    far = int(np.argmax([np.linalg.norm(X.translation() - spots[1].translation()) for X in spots]))
    assert choose_drop_off(spots, released, 0.07) == far  # beyond the standing box's reach, over the low ones


def test_an_objects_largest_extent_is_its_height_or_its_span():
    lying = cylinder_points(np.array([0.5, 0.1, 0.1]), radius=0.033, height=0.085)  # top 0.085 above a floor at 0.015
    assert largest_extent(lying, 0.015) == pytest.approx(0.085, abs=1e-3)
    assert largest_extent(lying, 0.09) == pytest.approx(0.066, abs=1e-3)  # wider than it stands above that floor


def test_a_held_object_is_lowered_no_nearer_than_the_clearance_to_an_object_it_overlaps(workspace):
    params = GeofenceParams().path
    pad = open_gripper().pad_center_G[1]
    X_drop = workspace.drop_offs[0]
    X_held = RigidTransform(X_drop.rotation(), X_drop.translation() + [0.0, 0.0, -0.2])
    can = cylinder_points(at_pads(X_held), radius=0.033, height=0.1)
    reach, hang = reach_from_pads(can, X_held, open_gripper()), hang_below_pads(can, X_held, open_gripper())
    floor_z = floor_height(workspace.destination)
    empty = carry_heights(workspace, params, hang, reach, X_drop, lowest_above_released((), at_pads(X_drop), reach.max(),
                                                                                          params.drop_clearance))
    assert empty.release_z == pytest.approx(floor_z + params.drop_clearance + hang + pad, abs=2e-3)
    below = Released(tuple(at_pads(X_drop)[:2] + [0.07, 0.0]), 0.05, floor_z + 0.08)  # a can lying 7 cm along
    above = lowest_above_released((below,), at_pads(X_drop), reach.max(), params.drop_clearance)
    assert above == pytest.approx(floor_z + 0.08 + params.drop_clearance)
    raised = carry_heights(workspace, params, hang, reach, X_drop, above)
    assert raised.release_z == pytest.approx(above + hang + pad)  # its lowest point clear of the can's top
    far = Released(tuple(at_pads(X_drop)[:2] + [0.0, 0.2]), 0.05, floor_z + 0.08)  # out of reach: no effect
    assert lowest_above_released((far,), at_pads(X_drop), reach.max(), params.drop_clearance) == -np.inf
    tall = Released(below.p_W, 0.05, workspace.rim_z + 0.1)  # a pile above the rim: released above the rim
    assert carry_heights(workspace, params, hang, reach, X_drop, lowest_above_released(
        (tall,), at_pads(X_drop), reach.max(), params.drop_clearance)).release_z == pytest.approx(
        carry_heights(workspace, params, hang).release_z)


def test_a_release_is_remembered_where_the_pads_were_as_high_as_the_object_lay(workspace):
    X_grasp = RigidTransform(workspace.path[0].rotation(), [0.45, 0.15, 0.15])
    can = cylinder_points(at_pads(X_grasp) + [0.0, 0.0, 0.02], radius=0.033, height=0.1)
    radius = object_radius(can, X_grasp, open_gripper())
    assert radius == pytest.approx(0.033, abs=2e-3)
    X_drop = workspace.drop_offs[1]
    released = released_here(X_drop, open_gripper(), radius, 0.1, 0.015)
    np.testing.assert_allclose(released.p_W, at_pads(X_drop)[:2])
    assert released.top_z == pytest.approx(0.115) and released.radius == radius


def test_an_arm_remembers_its_release_and_carries_the_next_object_to_another_drop_off(workspace):
    from types import SimpleNamespace

    from bimanual.designs.geofenced.modes import GeofencedMemory, Mode, Percepts, release, start_carry
    from bimanual.skills.controller import Stopwatch
    from bimanual.skills.trajectories import WSG_CLOSED, Move, plan_moves
    from tests.test_geofenced import picker

    arm = SimpleNamespace(params=GeofenceParams(), workspace=workspace, picker=picker(), plan_watch=Stopwatch())
    X_first = workspace.drop_offs[0]
    carried = plan_moves(X_first, WSG_CLOSED, 0.0, [Move("drop", X_first, WSG_CLOSED)])
    memory = GeofencedMemory(mode=Mode.CARRY, plan=carried, radius_m=0.05, height_m=0.08,
                             hang_m=0.05, reach_m=np.array([0.07, 0.05]))
    p = Percepts(arm, None, memory, carried.end_time, np.zeros(7), X_first, np.array([0.05, 0.0]))
    release(p)
    assert memory.delivered == 1 and len(memory.released) == 1
    assert memory.released[0].top_z == pytest.approx(floor_height(workspace.destination) + 0.08)
    X_grasp = RigidTransform(workspace.path[0].rotation(), [0.45, 0.15, 0.15])
    p = Percepts(arm, None, memory, 0.0, np.zeros(7), X_grasp, np.array([0.05, 0.0]))
    start_carry(p)
    end = p.plan.poses[-1].translation()
    assert not np.allclose(end[:2], X_first.translation()[:2])  # another drop-off
    assert any(np.allclose(end[:2], X.translation()[:2]) for X in workspace.drop_offs[1:])

"""Design 1, geofenced: each controller sees only its own arm; the fence, band and paths keep
the arms apart; a seeded trial delivers its objects without a contact or a fence crossing."""

from __future__ import annotations

import numpy as np
import pytest

from bimanual.designs.base import input_sources
from bimanual.planning.geofence import geofence_between, in_own_half, virtual_wall
from bimanual.designs.geofenced.params import GeofenceParams
from bimanual.designs.geofenced.workspace import arm_workspaces
from bimanual.evaluation.runner import build_trial
from bimanual.station.scenario import load_scenario
from bimanual.station.builder import make_station


@pytest.fixture(scope="module")
def trial():
    return build_trial("geofenced", "shared_bin", seed=0)




def test_each_controller_reads_only_its_own_arm_gripper_and_cameras(trial):
    scenario = trial.spawn.scenario
    for arm_name, controller in trial.controllers.controllers.items():
        arm = scenario.arms[arm_name]
        sources = input_sources(trial.diagram, controller)
        assert set(sources) == {c.get_input_port(i).get_name() for c in [controller]
                                for i in range(c.num_input_ports())}, "an input is unconnected"
        for port, (system, output) in sources.items():
            assert system == trial.station.get_name(), f"{arm_name}.{port} is fed by {system}"
            instance = output.split(".")[0]
            assert instance in (arm.iiwa, arm.wsg) or instance in arm.cameras, f"{arm_name}.{port} <- {output}"
        other = [a for a in scenario.arms if a != arm_name][0]
        assert not any(output.startswith((scenario.arms[other].iiwa, scenario.arms[other].wsg))
                       for _, output in sources.values())


def test_the_fence_is_derived_from_the_bases():
    plane = geofence_between(np.array([0.2, 0.5, 0.0]), np.array([0.2, -0.3, 0.0]))
    np.testing.assert_allclose(plane.normal, [0, 1, 0])
    assert plane.offset == pytest.approx(0.1)
    assert in_own_half(plane, np.array([[0, 0.2, 0], [0, 0.11, 0]]), band=0.04).tolist() == [True, False]
    wall = virtual_wall(plane, band=0.04)
    p_BW = wall.X_WB.inverse().multiply(np.array([0.0, 0.12, 0.0]))
    assert p_BW[0] == pytest.approx(0.5 * wall.size[0])  # its face stands at the band's edge


def test_every_path_way_point_lies_in_its_arms_half():
    scenario = load_scenario("shared_bin")
    params = GeofenceParams()
    for arm_name, workspace in arm_workspaces(make_station(scenario), scenario, params).items():
        points = np.array([X.translation() for X in workspace.path])
        assert np.all(workspace.fence.signed_distance(points) >= 0.5 * params.fence.band + params.path.side_offset - 1e-9)
        # the gripper points down along the whole path
        assert all(X.rotation().matrix()[2, 1] == pytest.approx(-1.0) for X in workspace.path)


@pytest.mark.slow
def test_a_seeded_trial_delivers_its_objects_without_contact_or_crossing():
    """Seed 8: every object outside the dead area reaches bin_destination, the arms never touch,
    and the recorded gripper positions never cross into the band."""
    trial = build_trial("geofenced", "shared_bin", seed=8)
    trial.simulate()
    result = trial.result(wall_time_s=0.0)
    assert result.success, (result.failure, result.details)
    required = result.objects_total - result.details["objects_in_dead_band"]
    assert result.objects_delivered >= required >= 3
    assert result.arm_contacts == 0 and result.objects_dropped == 0
    p_WG = trial.monitor.log.gripper_positions()
    fence = trial.controllers.controllers["left"].workspace.fence
    half_band = 0.5 * trial.controllers.controllers["left"].params.fence.band
    assert fence.signed_distance(p_WG[:, 0]).min() > half_band
    assert fence.signed_distance(p_WG[:, 1]).max() < -half_band

"""The cameras' SceneGraph holds the plant's perception geometry, posed as the plant's bodies are."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from pydrake.geometry import Role

from bimanual.station.builder import make_station, station_plant
from bimanual.station.render_scene import camera_in_world
from bimanual.station.scenario import load_scenario


@pytest.fixture(scope="session")
def handover():
    scenario = load_scenario("handover")
    return scenario, make_station(scenario)


def _perception_poses(scene_graph, context) -> list[tuple[str, np.ndarray]]:
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    inspector = query.inspector()
    return [(inspector.GetName(g), query.GetPoseInWorld(g).GetAsMatrix4())
            for g in inspector.GetAllGeometryIds(Role.kPerception)]


def test_every_perception_geometry_is_rendered_where_the_plant_has_it(handover):
    _, station = handover
    context = station.CreateDefaultContext()
    plant = station_plant(station)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    q = plant.GetPositions(plant_context)
    plant.SetPositions(plant_context, q + np.linspace(0.1, 0.3, q.size))  # arms, fingers and the object moved
    main = _perception_poses(station.GetSubsystemByName("scene_graph"), context)
    render = _perception_poses(station.GetSubsystemByName("render_scene_graph"), context)
    assert len(main) == len(render) > 50
    assert [name for name, _ in main] == [name for name, _ in render]
    for (name, X_main), (_, X_render) in zip(main, render):
        assert np.array_equal(X_main, X_render), name
    render_inspector = station.GetSubsystemByName("render_scene_graph").model_inspector()
    assert render_inspector.num_geometries() == len(render)  # nothing but what the cameras see


def test_cameras_are_posed_in_the_world_where_their_housings_are(handover):
    scenario, station = handover
    plant = station_plant(station)
    context = plant.CreateDefaultContext()
    for camera in scenario.cameras:
        world = camera_in_world(camera, plant, context)
        assert world.X_PB.base_frame == "world" and camera.X_PB.base_frame != "world"
        housing = plant.GetFrameByName("base", plant.GetModelInstanceByName(camera.name))
        expected = housing.CalcPoseInWorld(context).multiply(camera.X_PB.GetDeterministicValue())
        assert world.X_PB.GetDeterministicValue().IsNearlyEqualTo(expected, 1e-15)


def test_a_camera_on_a_moving_frame_is_refused(handover):
    scenario, station = handover
    plant = station_plant(station)
    camera = copy.deepcopy(scenario.cameras[0])
    camera.X_PB.base_frame = "wsg_left::body"
    with pytest.raises(ValueError, match=f"camera '{camera.name}'.*'wsg_left::body' is not welded to the world"):
        camera_in_world(camera, plant, plant.CreateDefaultContext())

"""The cameras' own SceneGraph: the plant's perception geometry, posed only when a camera renders.

A render engine in the plant's SceneGraph would have every geometry's pose pushed into it
whenever the plant's geometry poses update, that is at every contact query of every time step,
while the cameras render only when a controller looks. So the cameras render from a second
SceneGraph. It holds a copy of every perception-role geometry of the plant's SceneGraph (the
same shapes, poses in their frames and properties), one frame per body, and its frame poses are
the plant's body poses, computed on demand (``RenderPoses``).

Copying the geometry takes milliseconds. The other way to a second SceneGraph, parsing the
scenario's models again into a plant of its own, took about 0.8 s of CPU of a 1.6-1.9 s station
build (``benchmarks/station.py``; ``benchmarks/RESULTS.md``, *Station build and simulation
speed*). The images are those of such a parse up to float32 rounding (a depth differs by at most
a few tens of µm in a few pixels: the renderer orders its geometry by id).
"""

from __future__ import annotations

import copy

from pydrake.common.schema import Transform
from pydrake.common.value import AbstractValue
from pydrake.geometry import FramePoseVector, GeometryFrame, GeometryInstance, Role, SceneGraph
from pydrake.multibody.parsing import GetScopedFrameByName
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.sensors import CameraConfig


class RenderPoses(LeafSystem):
    """The render SceneGraph's frame poses: each copied body's pose in world.

    Input ``body_poses``: the plant's body poses (``MultibodyPlant.get_body_poses_output_port``).
    Output ``geometry_pose``: a ``FramePoseVector`` with X_WB for every frame in ``frames``.
    """

    def __init__(self, plant: MultibodyPlant, frames: dict) -> None:
        """Args:
            plant: The plant whose body poses come in.
            frames: {the plant's BodyIndex: the render SceneGraph's FrameId for that body}.
        """
        super().__init__()
        self._frames = dict(frames)
        self.DeclareAbstractInputPort("body_poses", plant.get_body_poses_output_port().Allocate())
        self.DeclareAbstractOutputPort("geometry_pose", lambda: AbstractValue.Make(FramePoseVector()), self._calc)

    def _calc(self, context, output) -> None:
        X_WB = self.GetInputPort("body_poses").Eval(context)
        poses = output.get_mutable_value()
        poses.clear()
        for body_index, frame_id in self._frames.items():
            poses.set_value(frame_id, X_WB[int(body_index)])


def add_render_scene(builder: DiagramBuilder, plant: MultibodyPlant, scene_graph: SceneGraph) -> SceneGraph:
    """Adds the cameras' SceneGraph, named ``render_scene_graph``, and the system that poses it.

    Args:
        builder: The station's builder.
        plant: The station's (finalized) plant.
        scene_graph: The plant's SceneGraph, whose perception geometry is copied.

    Returns:
        The render SceneGraph (no renderer yet: ``add_camera`` adds the cameras' ones).
    """
    render_graph = builder.AddSystem(SceneGraph())
    render_graph.set_name("render_scene_graph")
    source_id = render_graph.RegisterSource("station_perception_geometry")
    inspector = scene_graph.model_inspector()
    frames = {}
    for index in range(plant.num_bodies()):
        body = plant.get_body(BodyIndex(index))
        geometries = _perception_geometries(plant, inspector, body)
        if not geometries:
            continue
        if body.index() != plant.world_body().index():
            name = f"{plant.GetModelInstanceName(body.model_instance())}::{body.name()}"
            frames[body.index()] = render_graph.RegisterFrame(source_id, GeometryFrame(name))
        for geometry_id in geometries:
            _register_copy(render_graph, source_id, frames.get(body.index()), inspector, geometry_id)
    poses = builder.AddSystem(RenderPoses(plant, frames))
    poses.set_name("render_poses")
    builder.Connect(plant.get_body_poses_output_port(), poses.GetInputPort("body_poses"))
    builder.Connect(poses.GetOutputPort("geometry_pose"), render_graph.get_source_pose_port(source_id))
    return render_graph


def _perception_geometries(plant: MultibodyPlant, inspector, body) -> list:
    """Returns a body's perception-role geometries, in the order they were registered."""
    frame_id = plant.GetBodyFrameIdIfExists(body.index())
    if frame_id is None:
        return []
    return sorted(inspector.GetGeometries(frame_id, Role.kPerception), key=lambda geometry_id: geometry_id.get_value())


def _register_copy(render_graph: SceneGraph, source_id, frame_id, inspector, geometry_id) -> None:
    """Registers a copy of a geometry: its shape, pose in its frame and perception properties
    (anchored to the world when ``frame_id`` is None)."""
    instance = GeometryInstance(inspector.GetPoseInFrame(geometry_id), inspector.GetShape(geometry_id),
                                inspector.GetName(geometry_id))
    instance.set_perception_properties(inspector.GetPerceptionProperties(geometry_id))
    if frame_id is None:
        render_graph.RegisterAnchoredGeometry(source_id, instance)
    else:
        render_graph.RegisterGeometry(source_id, frame_id, instance)


def camera_in_world(camera: CameraConfig, plant: MultibodyPlant, plant_context) -> CameraConfig:
    """Returns a copy of a camera's config posed in the world frame instead of its base frame.

    The render SceneGraph has no plant frames of its own, but every SceneGraph shares the world
    frame; the cameras are welded to fixed housings, so their world pose is the default one.

    Args:
        camera: The camera's config.
        plant: The station's plant (the base frame's).
        plant_context: A context of the plant (any state: the base frame is welded).

    Raises:
        ValueError: the camera's base frame moves (it is not welded to the world).
    """
    X_PB = camera.X_PB.GetDeterministicValue()
    if camera.X_PB.base_frame in (None, "", "world"):
        return camera
    frame = GetScopedFrameByName(plant, camera.X_PB.base_frame)
    if not plant.IsAnchored(frame.body()):
        raise ValueError(f"camera '{camera.name}': its base frame '{camera.X_PB.base_frame}' is not welded to "
                         "the world; the station's cameras must be fixed")
    world = copy.copy(camera)
    world.X_PB = Transform(frame.CalcPoseInWorld(plant_context) @ X_PB)
    world.X_PB.base_frame = "world"
    return world

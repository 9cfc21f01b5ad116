"""Seeded object placement: objects resting on a stable face at a random spot in a bin.

    scenario = scenario_with_objects(load_scenario("handover"), {"obj": "004_sugar_box"})
    X_WO = random_object_pose("004_sugar_box", region, X_WR, np.random.default_rng(0))
    set_object_pose(plant, plant_context, "obj", X_WO)

An object's resting poses are its bounding box's six faces down; by default only the
*graspable* ones are used: no taller than a bin and with a side narrow enough for the
parallel-jaw gripper to straddle from above (e.g. the cracker box stands on a long edge, its
60 mm thickness across the bin, rather than lying flat with 158 x 210 mm on top).
"""

from __future__ import annotations

import copy
import dataclasses as dc
import functools

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.geometry import Box as BoxShape
from pydrake.geometry import Cylinder, Meshcat, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.parsing import AddModel, ModelDirective
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import RigidBody
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder

from bimanual.station.model_loading import add_model
from bimanual.station.models import BUNDLED_MODELS, OBJECTS, make_parser
from bimanual.station.geometry import Box
from bimanual.station.scenario import Region, Scenario, load_scenario
from bimanual.station.builder import (
    connect_constant_commands,
    default_commands,
    make_station,
    region_pose,
    station_plant,
)

MAX_GRASP_WIDTH = 0.09
"""Widest side (m) counted as graspable: the gripper opens 0.11 m, less room to place it."""

MAX_HEIGHT = 0.16
"""Tallest resting height (m) counted as graspable: the bins' walls are about 0.2 m high."""


@dc.dataclass(frozen=True)
class RestingPose:
    """One way an object rests on a horizontal support.

    Attributes:
        R_WO: The object's orientation (before a yaw about world z).
        height: Height of the object's origin above the support (m).
        p_OC_W: The object's bounding-box centre from its origin, in world axes (m).
        size_W: The bounding box's extents along world x, y, z (m).
    """

    R_WO: RotationMatrix
    height: float
    p_OC_W: np.ndarray
    size_W: np.ndarray


@functools.lru_cache(maxsize=None)
def object_bounds(object_name: str) -> np.ndarray:
    """Returns an object's bounding box [lower, upper] in its body frame, from its model file.

    Args:
        object_name: One of ``bimanual.station.models.OBJECTS``.

    Returns:
        Shape (2, 3), from the collision boxes, cylinders and spheres of the body.
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    instance = add_model(make_parser(plant, canonical=False), _object_uri(object_name))
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    body = plant.get_body(plant.GetBodyIndices(instance)[0])
    corners = []
    for geometry_id in plant.GetCollisionGeometriesForBody(body):
        half = _shape_half_size(inspector.GetShape(geometry_id))
        corners.append(inspector.GetPoseInFrame(geometry_id).multiply((_corners() * half).T).T)
    corners = np.concatenate(corners)
    return np.array([corners.min(axis=0), corners.max(axis=0)])


def _object_uri(object_name: str) -> str:
    """Returns the bundled model URI of an object (KeyError lists the objects)."""
    if object_name not in OBJECTS:
        raise KeyError(f"unknown object '{object_name}'; expected one of {', '.join(OBJECTS)}")
    return BUNDLED_MODELS[object_name]


def _shape_half_size(shape) -> np.ndarray:
    """Returns the half extents of a box, cylinder (axis z) or sphere."""
    if isinstance(shape, BoxShape):
        return 0.5 * np.array(shape.size())
    if isinstance(shape, Cylinder):
        return np.array([shape.radius(), shape.radius(), 0.5 * shape.length()])
    if isinstance(shape, Sphere):
        return np.full(3, shape.radius())
    raise ValueError(f"unsupported object shape {shape}")


def _corners() -> np.ndarray:
    """Returns the corners of the cube [-1, 1]^3, shape (8, 3)."""
    return np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)


@functools.lru_cache(maxsize=None)
def resting_poses(object_name: str, graspable: bool = True) -> tuple[RestingPose, ...]:
    """Returns the ways an object rests on one of its bounding box's faces.

    Computed once per object in a process (a spawn samples hundreds of poses, and each sample
    asks again), so the poses are shared: their arrays are read-only.

    Args:
        object_name: One of ``OBJECTS``.
        graspable: Keep only poses at most ``MAX_HEIGHT`` tall with a horizontal side at most
            ``MAX_GRASP_WIDTH`` wide.

    Returns:
        The resting poses (at zero yaw).
    """
    bounds = object_bounds(object_name)
    poses = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            down_O = np.zeros(3)
            down_O[axis] = sign  # this body axis points down
            R_WO = _rotation_taking(down_O, np.array([0.0, 0.0, -1.0]))
            corners_W = R_WO.multiply((_box_corners(bounds)).T).T
            lower, upper = corners_W.min(axis=0), corners_W.max(axis=0)
            pose = RestingPose(R_WO, float(-lower[2]), 0.5 * (lower + upper), upper - lower)
            pose.p_OC_W.setflags(write=False)
            pose.size_W.setflags(write=False)
            if not graspable or (pose.size_W[2] <= MAX_HEIGHT and min(pose.size_W[:2]) <= MAX_GRASP_WIDTH):
                poses.append(pose)
    return tuple(poses)


def _box_corners(bounds: np.ndarray) -> np.ndarray:
    """Returns the 8 corners of the box [lower, upper], shape (8, 3)."""
    center, half = bounds.mean(axis=0), 0.5 * (bounds[1] - bounds[0])
    return center + _corners() * half


def _rotation_taking(a: np.ndarray, b: np.ndarray) -> RotationMatrix:
    """Returns a rotation that maps the unit vector a onto the unit vector b (axis-aligned a)."""
    axis = np.cross(a, b)
    if np.linalg.norm(axis) < 1e-9:
        if np.dot(a, b) > 0:
            return RotationMatrix()
        return RotationMatrix.MakeXRotation(np.pi) if abs(a[0]) < 0.9 else RotationMatrix.MakeYRotation(np.pi)
    angle = np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))
    return RotationMatrix(AngleAxis(angle, axis / np.linalg.norm(axis)))


def random_object_pose(
    object_name: str,
    region: Region,
    X_WR: RigidTransform,
    rng: np.random.Generator,
    clearance: float = 0.08,
    drop_height: float = 0.003,
    graspable: bool = True,
) -> RigidTransform:
    """Samples a pose of an object resting in a bin: a stable face down, random yaw and spot.

    The object's footprint stays ``clearance`` inside the region's side faces (room for the
    fingers and a bin's ramp) and it starts ``drop_height`` above the region's bottom face
    (a bin's floor) so it settles when simulated.

    Args:
        object_name: One of ``OBJECTS``.
        region: The bin's region (its box's bottom face is the bin floor).
        X_WR: The region frame's pose in world (assumed z-up).
        rng: Random generator.
        clearance: Gap (m) between the footprint's circumscribed circle and the side faces.
        drop_height: Height (m) above the floor to start from.
        graspable: Use only graspable resting poses (``resting_poses``).

    Returns:
        X_WO, the pose of the object's body frame in world.
    """
    poses = resting_poses(object_name, graspable)
    pose = poses[int(rng.integers(len(poses)))]
    yaw = RotationMatrix.MakeZRotation(rng.uniform(-np.pi, np.pi))
    radius = 0.5 * float(np.linalg.norm(pose.size_W[:2]))
    center, size = np.asarray(region.center, dtype=float), np.asarray(region.size, dtype=float)
    room = np.maximum(0.5 * size[:2] - radius - clearance, 0.0)
    p_RC = np.append(center[:2] + rng.uniform(-room, room), center[2] - 0.5 * size[2])
    p_RO = p_RC - yaw.multiply(pose.p_OC_W) * np.array([1.0, 1.0, 0.0])
    p_RO[2] += pose.height + drop_height
    return X_WR.multiply(RigidTransform(yaw.multiply(pose.R_WO), p_RO))


def scenario_with_objects(scenario: Scenario, objects: dict[str, str]) -> Scenario:
    """Returns a copy of a scenario whose objects are replaced.

    Every ``add_model`` of a bundled object (``OBJECTS``) is removed, and one ``add_model``
    per entry of ``objects`` is added where the first one was (at the world origin until
    ``set_object_pose`` places it).

    Args:
        scenario: The scenario.
        objects: {model instance name: object name from ``OBJECTS``}.

    Returns:
        The new scenario (the original is unchanged).
    """
    object_uris = {BUNDLED_MODELS[name] for name in OBJECTS}
    kept, insert_at = [], None
    for directive in scenario.directives:
        if directive.add_model and directive.add_model.file in object_uris:
            insert_at = len(kept) if insert_at is None else insert_at
            continue
        kept.append(directive)
    added = [_add_model(name, _object_uri(object_name)) for name, object_name in objects.items()]
    insert_at = len(kept) if insert_at is None else insert_at
    new = copy.deepcopy(scenario)
    new.directives = kept[:insert_at] + added + kept[insert_at:]
    return new


def _add_model(name: str, uri: str) -> ModelDirective:
    """Returns an ``add_model`` directive."""
    return ModelDirective(add_model=AddModel(name=name, file=uri))


def object_body(plant: MultibodyPlant, instance_name: str) -> RigidBody:
    """Returns the (single) body of an object's model instance."""
    return plant.get_body(plant.GetBodyIndices(plant.GetModelInstanceByName(instance_name))[0])


def set_object_pose(plant: MultibodyPlant, plant_context: Context, instance_name: str, X_WO: RigidTransform) -> None:
    """Places an object's body at X_WO, at rest.

    Args:
        plant: The plant.
        plant_context: Its context (changed).
        instance_name: The object's model instance.
        X_WO: The pose of its body frame in world.
    """
    body = object_body(plant, instance_name)
    plant.SetFreeBodyPose(plant_context, body, X_WO)
    plant.SetFreeBodySpatialVelocity(plant_context, body, SpatialVelocity.Zero())


def object_name_of(scenario: Scenario, instance_name: str) -> str:
    """Returns the object (``OBJECTS`` name) a scenario's model instance loads.

    Raises:
        KeyError: the instance is not a bundled object of the scenario.
    """
    uri = scenario.model_files().get(instance_name)
    for name in OBJECTS:
        if BUNDLED_MODELS[name] == uri:
            return name
    raise KeyError(f"model instance '{instance_name}' of scenario '{scenario.name}' is not a bundled object")


def place_objects(
    plant: MultibodyPlant,
    plant_context: Context,
    scenario: Scenario,
    placements: dict[str, str],
    rng: np.random.Generator,
) -> dict[str, RigidTransform]:
    """Puts objects at random resting poses in regions (``random_object_pose``).

    Args:
        plant: The station's plant.
        plant_context: Its context (changed).
        scenario: The scenario (for the objects' models and the regions).
        placements: {object model instance: region name}.
        rng: Random generator.

    Returns:
        {instance: X_WO} as placed.
    """
    poses = {}
    for instance, region_name in placements.items():
        region = scenario.regions[region_name]
        X_WR = region_pose(plant, plant_context, region)
        poses[instance] = random_object_pose(object_name_of(scenario, instance), region, X_WR, rng)
        set_object_pose(plant, plant_context, instance, poses[instance])
    return poses


@dc.dataclass
class ObjectScene:
    """A station holding one object that has settled in a region, under a simulator.

    Attributes:
        scenario: The scenario (its objects replaced by the one).
        station: The station system inside ``diagram``.
        diagram: The station with its arms and grippers held at their defaults.
        simulator: The simulator of ``diagram`` (advanced by the settling time).
        instance: The object's model instance name.
        region_name: The region it lies in.
        X_WO_placed: Where it was placed (before settling).
    """

    scenario: Scenario
    station: Diagram
    diagram: Diagram
    simulator: Simulator
    instance: str
    region_name: str
    X_WO_placed: RigidTransform

    @property
    def station_context(self) -> Context:
        """The station's context inside the simulator's."""
        return self.station.GetMyContextFromRoot(self.simulator.get_context())

    @property
    def plant(self) -> MultibodyPlant:
        """The station's plant."""
        return station_plant(self.station)

    @property
    def plant_context(self) -> Context:
        """The plant's context inside the simulator's."""
        return self.plant.GetMyContextFromRoot(self.simulator.get_context())

    def X_WO(self) -> RigidTransform:
        """The object's current pose."""
        return object_body(self.plant, self.instance).EvalPoseInWorld(self.plant_context)


def object_scene(
    object_name: str,
    rng: np.random.Generator,
    scenario: Scenario | str = "handover",
    region_name: str = "bin_left",
    instance: str = "object",
    settle_s: float = 0.5,
    X_WO: RigidTransform | None = None,
    meshcat: Meshcat | None = None,
) -> ObjectScene:
    """Builds a station with one object at a random resting pose in a region and settles it.

    Args:
        object_name: One of ``OBJECTS``.
        rng: Random generator for the pose.
        scenario: A scenario or its name; its objects are replaced by this one.
        region_name: The region (a bin) to place it in.
        instance: The object's model instance name.
        settle_s: Simulated time to let it settle (s).
        X_WO: Place the object here instead of at a random pose.
        meshcat: If given, the station draws to it.

    Returns:
        The scene, its simulator advanced to ``settle_s``.
    """
    base = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    new = scenario_with_objects(base, {instance: object_name})
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(new, meshcat=meshcat))
    connect_constant_commands(builder, station, default_commands(station, new))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant = station_plant(station)
    plant_context = plant.GetMyContextFromRoot(simulator.get_mutable_context())
    if X_WO is None:
        X_WO = place_objects(plant, plant_context, new, {instance: region_name}, rng)[instance]
    else:
        set_object_pose(plant, plant_context, instance, X_WO)
    simulator.AdvanceTo(settle_s)
    return ObjectScene(new, station, diagram, simulator, instance, region_name, X_WO)


def object_box(object_name: str, X_WO: RigidTransform) -> Box:
    """Returns an object's bounding box (``object_bounds``) posed in world."""
    bounds = object_bounds(object_name)
    return Box(X_WO.multiply(RigidTransform(bounds.mean(axis=0))), bounds[1] - bounds[0])

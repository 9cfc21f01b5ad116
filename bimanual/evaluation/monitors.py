"""Trial monitors: a LeafSystem that samples the simulation and keeps a log of what happened.

The monitor reads the station's ``body_poses``, ``query_object`` and ``contact_results``
outputs at a fixed rate and records, per sample: the gripper positions, the smallest signed
distance between the two arms' collision geometry, whether the arms touch, the objects'
positions, which grippers touch each object, and whether an object touches the floor.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Capsule, Cylinder, Ellipsoid, QueryObject, SceneGraphInspector, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import ContactResults, MultibodyPlant
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, LeafSystem

from bimanual.station.scenario import Scenario
from bimanual.station.builder import WSG_BODY

ARM_DISTANCE_RANGE_M = 0.5  # signed distances are searched up to this; farther reads as this
FLOOR_INSTANCE = "floor"


@dc.dataclass
class TrialLog:
    """What a monitor recorded, one row per sample (arrays grow as the simulation runs)."""

    arms: tuple[str, ...]
    objects: tuple[str, ...]
    times: list[float] = dc.field(default_factory=list)
    p_WG: list[np.ndarray] = dc.field(default_factory=list)  # per sample: (arms, 3)
    opening: list[np.ndarray] = dc.field(default_factory=list)  # per sample: (arms,) finger opening, m
    arm_distance: list[float] = dc.field(default_factory=list)
    arm_contact: list[bool] = dc.field(default_factory=list)
    p_WO: list[np.ndarray] = dc.field(default_factory=list)  # per sample: (objects, 3)
    gripper_contact: list[np.ndarray] = dc.field(default_factory=list)  # (objects, arms) bool
    floor_contact: list[np.ndarray] = dc.field(default_factory=list)  # (objects,) bool

    def gripper_positions(self) -> np.ndarray:
        """Returns p_WG over time, shape (samples, arms, 3)."""
        return np.array(self.p_WG).reshape(-1, len(self.arms), 3)

    def object_positions(self) -> np.ndarray:
        """Returns p_WO over time, shape (samples, objects, 3)."""
        return np.array(self.p_WO).reshape(-1, len(self.objects), 3)

    def openings(self) -> np.ndarray:
        """Returns each gripper's finger opening over time, shape (samples, arms)."""
        return np.array(self.opening).reshape(-1, len(self.arms))

    def min_ee_distance(self) -> float:
        """Returns the smallest distance between the two grippers' frames over the trial."""
        p = self.gripper_positions()
        if len(self.arms) < 2 or not len(p):
            return float("inf")
        return float(np.linalg.norm(p[:, 0] - p[:, 1], axis=1).min())

    def min_arm_distance(self) -> float:
        """Returns the smallest arm-to-arm signed distance (capped at ARM_DISTANCE_RANGE_M)."""
        return float(min(self.arm_distance, default=ARM_DISTANCE_RANGE_M))

    def arm_contacts(self) -> int:
        """Returns how many separate arm-arm contact episodes happened (rising edges)."""
        flags = np.array(self.arm_contact, dtype=bool)
        return int(np.sum(flags[1:] & ~flags[:-1]) + (flags[0] if len(flags) else 0))


def bounding_radius(shape) -> float:
    """Returns the radius of a sphere about a shape's frame that holds it (inf if unknown)."""
    if isinstance(shape, Sphere):
        return shape.radius()
    if isinstance(shape, Box):
        return 0.5 * float(np.linalg.norm(shape.size()))
    if isinstance(shape, Cylinder):
        return float(np.hypot(shape.radius(), 0.5 * shape.length()))
    if isinstance(shape, Capsule):
        return shape.radius() + 0.5 * shape.length()
    if isinstance(shape, Ellipsoid):
        return max(shape.a(), shape.b(), shape.c())
    return np.inf


class ArmPairs:
    """The smallest signed distance between two arms' geometries, with few exact queries.

    Every pair of one arm's and the other arm's collision geometries is a candidate; a pair's
    distance is at least the distance between its two bounding spheres, so pairs are queried
    (``ComputeSignedDistancePairClosestPoints``) nearest bound first, until the next bound is
    beyond the smallest distance found or ``ARM_DISTANCE_RANGE_M``. The result is the minimum
    over all pairs, capped at ``ARM_DISTANCE_RANGE_M``, as the scene-wide pairwise query
    filtered to arm pairs would give, at a fraction of its cost.
    """

    def __init__(self, inspector: SceneGraphInspector, arm_geometries: list[set]):
        if len(arm_geometries) < 2:
            self._a, self._b = [], []
        else:
            self._a, self._b = (sorted(g, key=lambda i: i.get_value()) for g in arm_geometries[:2])
        self._radius_a = np.array([bounding_radius(inspector.GetShape(g)) for g in self._a])
        self._radius_b = np.array([bounding_radius(inspector.GetShape(g)) for g in self._b])
        self._allowed = np.array([[not inspector.CollisionFiltered(a, b) for b in self._b] for a in self._a],
                                 dtype=bool).reshape(len(self._a), len(self._b))

    def nearest(self, query: QueryObject) -> float:
        """Returns the smallest arm-to-arm signed distance, at most ``ARM_DISTANCE_RANGE_M``."""
        nearest = ARM_DISTANCE_RANGE_M
        if not self._a or not self._b:
            return nearest
        p_a = np.array([query.GetPoseInWorld(g).translation() for g in self._a])
        p_b = np.array([query.GetPoseInWorld(g).translation() for g in self._b])
        gap = np.linalg.norm(p_a[:, None, :] - p_b[None, :, :], axis=2)
        bound = np.where(self._allowed, gap - self._radius_a[:, None] - self._radius_b[None, :], np.inf)
        order = np.argsort(bound, axis=None, kind="stable")
        for i, j in zip(*np.unravel_index(order, bound.shape)):
            if bound[i, j] >= nearest:
                break
            nearest = min(nearest, query.ComputeSignedDistancePairClosestPoints(self._a[i], self._b[j]).distance)
        return nearest


class TrialMonitor(LeafSystem):
    """Samples the station and appends to a ``TrialLog``.

    Input ports: ``body_poses``, ``query_object``, ``contact_results`` (connect the station's
    outputs of the same names). It has no outputs; read ``monitor.log`` after simulating.
    """

    def __init__(self, plant: MultibodyPlant, inspector: SceneGraphInspector, scenario: Scenario,
                 period_s: float = 0.05):
        super().__init__()
        self._plant = plant
        self._inspector = inspector
        arms = tuple(scenario.arms)
        instances = {name: [plant.GetModelInstanceByName(n) for n in (arm.iiwa, arm.wsg)]
                     for name, arm in scenario.arms.items()}
        self._gripper_bodies = [plant.GetBodyByName(WSG_BODY, plant.GetModelInstanceByName(arm.wsg)).index()
                                for arm in scenario.arms.values()]
        self._finger_bodies = [tuple(plant.GetBodyByName(f, plant.GetModelInstanceByName(arm.wsg)).index()
                                     for f in ("left_finger", "right_finger")) for arm in scenario.arms.values()]
        self._closed_gap = self._finger_gaps(plant.get_body_poses_output_port().Eval(plant.CreateDefaultContext()),
                                             zero_fingers=(plant, scenario))
        self._arm_of_body = {b: i for i, name in enumerate(arms) for inst in instances[name]
                             for b in plant.GetBodyIndices(inst)}
        self._finger_arm = {b: i for i, arm in enumerate(scenario.arms.values())
                            for b in plant.GetBodyIndices(plant.GetModelInstanceByName(arm.wsg))}
        self._arm_geometries = [
            {g for inst in instances[name] for b in plant.GetBodyIndices(inst)
             for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))}
            for name in arms
        ]
        self._arm_pairs = ArmPairs(inspector, self._arm_geometries)
        object_bodies = sorted(plant.GetFloatingBaseBodies())
        self._object_bodies = object_bodies
        self._object_of_body = {b: i for i, b in enumerate(object_bodies)}
        floor = plant.GetModelInstanceByName(FLOOR_INSTANCE) if plant.HasModelInstanceNamed(FLOOR_INSTANCE) else None
        self._floor_bodies = set(plant.GetBodyIndices(floor)) if floor is not None else set()
        objects = tuple(plant.GetModelInstanceName(plant.get_body(b).model_instance()) for b in object_bodies)
        self.log = TrialLog(arms=arms, objects=objects)

        self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareAbstractInputPort("query_object", AbstractValue.Make(QueryObject()))
        self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self.DeclarePeriodicPublishEvent(period_s, 0.0, self._sample)

    def _finger_gaps(self, poses, zero_fingers=None) -> np.ndarray:
        """Returns, per gripper, the distance between its finger frames along the closing axis G_x.

        With ``zero_fingers`` = (plant, scenario), evaluates it with the finger joints at zero
        instead (the gap of closed fingers), to offset the measured gaps into openings.
        """
        if zero_fingers is not None:
            plant, scenario = zero_fingers
            context = plant.CreateDefaultContext()
            for arm in scenario.arms.values():
                plant.SetPositions(context, plant.GetModelInstanceByName(arm.wsg), np.zeros(2))
            poses = plant.get_body_poses_output_port().Eval(context)
        gaps = []
        for g, (left, right) in zip(self._gripper_bodies, self._finger_bodies):
            X_GW = poses[g].inverse()
            gaps.append((X_GW.multiply(poses[right].translation()) - X_GW.multiply(poses[left].translation()))[0])
        return np.array(gaps)

    def _sample(self, context: Context) -> None:
        poses = self.GetInputPort("body_poses").Eval(context)
        log = self.log
        log.times.append(context.get_time())
        log.p_WG.append(np.array([poses[b].translation() for b in self._gripper_bodies]))
        log.opening.append(self._finger_gaps(poses) - self._closed_gap)
        log.p_WO.append(np.array([poses[b].translation() for b in self._object_bodies]).reshape(-1, 3))
        log.arm_distance.append(self._arm_distance(self.GetInputPort("query_object").Eval(context)))
        self._record_contacts(self.GetInputPort("contact_results").Eval(context))

    def _arm_distance(self, query: QueryObject) -> float:
        """Returns the smallest signed distance between the first two arms' geometries."""
        return self._arm_pairs.nearest(query)

    def _record_contacts(self, contacts: ContactResults) -> None:
        arms, objects = len(self.log.arms), len(self._object_bodies)
        gripper = np.zeros((objects, arms), dtype=bool)
        floor = np.zeros(objects, dtype=bool)
        arm_contact = False
        pairs = [(info.bodyA_index(), info.bodyB_index())
                 for info in (contacts.point_pair_contact_info(i) for i in range(contacts.num_point_pair_contacts()))]
        for i in range(contacts.num_hydroelastic_contacts()):
            info = contacts.hydroelastic_contact_info(i)
            pairs.append(self._hydroelastic_bodies(info))
        for a, b in pairs:
            for x, y in ((a, b), (b, a)):
                if x in self._object_of_body:
                    if y in self._finger_arm:
                        gripper[self._object_of_body[x], self._finger_arm[y]] = True
                    if y in self._floor_bodies:
                        floor[self._object_of_body[x]] = True
            arm_a, arm_b = self._arm_of_body.get(a), self._arm_of_body.get(b)
            if arm_a is not None and arm_b is not None and arm_a != arm_b:
                arm_contact = True
        self.log.gripper_contact.append(gripper)
        self.log.floor_contact.append(floor)
        self.log.arm_contact.append(arm_contact)

    def _hydroelastic_bodies(self, info) -> tuple:
        """Returns the two body indices of a hydroelastic contact."""
        surface = info.contact_surface()
        return tuple(self._plant.GetBodyFromFrameId(self._inspector.GetFrameId(g)).index()
                     for g in (surface.id_M(), surface.id_N()))


def add_trial_monitor(builder: DiagramBuilder, station: Diagram, scenario: Scenario, period_s: float = 0.05) -> TrialMonitor:
    """Adds a TrialMonitor fed by the station's outputs; returns it (read ``.log`` later)."""
    plant = station.GetSubsystemByName("plant")
    inspector = station.GetSubsystemByName("scene_graph").model_inspector()
    monitor = builder.AddSystem(TrialMonitor(plant, inspector, scenario, period_s))
    monitor.set_name("trial_monitor")
    for port in ("body_poses", "query_object", "contact_results"):
        builder.Connect(station.GetOutputPort(port), monitor.GetInputPort(port))
    return monitor

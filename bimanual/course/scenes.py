"""Posed scenes for the notebooks: the giver's arm holding an object in the hand-over zone.

``handover_scene`` builds a station and poses it by inverse kinematics, without simulating, so
notebook 05 and ``benchmarks/grasp_selection.py`` can look at the receiver's grasp
(``bimanual.skills.handover_grasp``) on a fixed scene.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.perception import PointCloud
from pydrake.systems.framework import Context, Diagram

from bimanual.skills.grasping import touching_opening, wsg_gripper_model
from bimanual.skills.handover_grasp import (
    HANDOVER_REGION,
    giver_handover_pose,
    handover_pads_point,
    receiver_axes,
)
from bimanual.skills.motion import arm_controller_plant, check_reachable, gripper_pose
from bimanual.skills.perception import region_cloud
from bimanual.station.builder import base_pose, make_station, region_pose, station_plant
from bimanual.station.geometry import Box
from bimanual.station.scenario import Scenario, load_scenario
from bimanual.station.spawning import object_bounds, object_box, scenario_with_objects, set_object_pose


def giver_hold(object_name: str, palm_gap: float = 0.015) -> tuple[RigidTransform, float]:
    """Returns how a giver holds an object: X_GO and the finger opening.

    The object's thinnest side goes across the fingers (G_x), its longest along the approach
    G_y, and the pads hold the middle of its half nearest the palm (the paper's giver grasps
    "around its upper half", leaving room for the receiver), but no closer to the palm than
    ``palm_gap``. The fingers touch the object's sides.

    Args:
        object_name: One of ``bimanual.station.models.OBJECTS``.
        palm_gap: Least gap between the object and the palm (m).

    Returns:
        (X_GO, giver_opening).
    """
    lower, upper = object_bounds(object_name)
    size = upper - lower
    thin, middle, long = np.argsort(size)
    R_GO = np.zeros((3, 3))
    R_GO[0, thin], R_GO[1, long], R_GO[2, middle] = 1.0, 1.0, 1.0
    R_GO[2, middle] = np.linalg.det(R_GO)  # a proper rotation
    closed = wsg_gripper_model(0.0)
    palm_top = closed.boxes_G[0, 1, 1]
    y_center = max(closed.pad_center_G[1] + 0.25 * size[long], palm_top + palm_gap + 0.5 * size[long])
    p_GC = np.array([closed.pad_center_G[0], y_center, closed.pad_center_G[2]])
    X_GO = RigidTransform(RotationMatrix(R_GO), p_GC - R_GO @ (0.5 * (lower + upper)))
    return X_GO, touching_opening(size[thin])  # the pads' inner faces touch the sides


@dc.dataclass
class HandoverScene:
    """A station with the giver's gripper holding an object in the hand-over zone (no simulation).

    Attributes:
        scenario: The scenario (its objects replaced by the one held).
        station: The station.
        station_context: Its context, the giver's arm and fingers and the object posed.
        object_name: The object held.
        instance: Its model instance name.
        giver: The giver arm's name.
        receiver: The receiver arm's name.
        X_WG_giver: The giver gripper's pose (as posed by inverse kinematics).
        giver_opening: Its finger opening (m).
        X_WO: The object's pose.
    """

    scenario: Scenario
    station: Diagram
    station_context: Context
    object_name: str
    instance: str
    giver: str
    receiver: str
    X_WG_giver: RigidTransform
    giver_opening: float
    X_WO: RigidTransform

    @property
    def plant(self) -> MultibodyPlant:
        """The station's plant."""
        return station_plant(self.station)

    @property
    def plant_context(self) -> Context:
        """The plant's context."""
        return self.plant.GetMyContextFromRoot(self.station_context)

    def cloud(self, voxel_size: float = 0.005) -> PointCloud:
        """Renders the hand-over cameras and returns the zone's fused cloud with normals."""
        return region_cloud(self.station, self.station_context, self.scenario, HANDOVER_REGION, voxel_size)

    def object_box(self) -> Box:
        """The held object's bounding box in world."""
        return object_box(self.object_name, self.X_WO)

    def receiver_axes(self) -> tuple[np.ndarray, np.ndarray]:
        """(approach_W, fallback_W) for the receiver (``receiver_axes``)."""
        p_WB = base_pose(self.plant, self.scenario.arms[self.receiver]).translation()
        return receiver_axes(p_WB, self.X_WO.translation())


def default_giver_pose(
    scenario: Scenario, plant: MultibodyPlant, plant_context: Context, giver: str, receiver: str
) -> RigidTransform:
    """Returns the agreed hand-over pose (``giver_handover_pose``) of the giver in a scenario:
    pads at ``handover_pads_point``, fingers closing across the receiver's approach
    (``receiver_axes``)."""
    zone = scenario.regions[HANDOVER_REGION]
    p_WZ = region_pose(plant, plant_context, zone).multiply(np.asarray(zone.center, dtype=float))
    approach_W, _ = receiver_axes(base_pose(plant, scenario.arms[receiver]).translation(), p_WZ)
    p_W_pads = handover_pads_point(p_WZ, base_pose(plant, scenario.arms[giver]).translation())
    return giver_handover_pose(p_W_pads, approach_W)


def handover_scene(
    object_name: str = "004_sugar_box",
    giver: str = "left",
    scenario: Scenario | str = "handover",
    X_WG_giver: RigidTransform | None = None,
    instance: str = "object",
    meshcat: Meshcat | None = None,
) -> HandoverScene:
    """Poses the giver's arm (inverse kinematics) holding an object in the hand-over zone.

    The giver's joints come from ``check_reachable`` (``InverseKinematics`` on its controller
    plant), its fingers touch the object's sides (``giver_hold``), and the object is placed
    between them with ``SetFreeBodyPose``. Nothing is welded or simulated; the other arm stays
    at its default posture.

    Args:
        object_name: One of ``bimanual.station.models.OBJECTS``.
        giver: The arm holding the object; the other one receives.
        scenario: A scenario or its name (with a ``handover_zone`` region).
        X_WG_giver: The giver gripper's target pose (default: ``default_giver_pose``).
        instance: The object's model instance name.
        meshcat: If given, the station draws to it (the posed scene is published).

    Returns:
        The scene.

    Raises:
        UnreachableError: the giver cannot reach X_WG_giver.
    """
    base = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    new = scenario_with_objects(base, {instance: object_name})
    receiver = next(name for name in new.arms if name != giver)
    station = make_station(new, meshcat=meshcat)
    context = station.CreateDefaultContext()
    plant = station_plant(station)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    X_GO, opening = giver_hold(object_name)
    if X_WG_giver is None:
        X_WG_giver = default_giver_pose(new, plant, plant_context, giver, receiver)
    arm = new.arms[giver]
    iiwa, wsg = plant.GetModelInstanceByName(arm.iiwa), plant.GetModelInstanceByName(arm.wsg)
    controller_plant = arm_controller_plant(station, new, giver)
    reach = check_reachable(controller_plant, X_WG_giver, plant.GetPositions(plant_context, iiwa), raise_if_unreachable=True)
    plant.SetPositions(plant_context, iiwa, reach.q)
    plant.GetJointByName("left_finger_sliding_joint", wsg).set_translation(plant_context, -0.5 * opening)
    plant.GetJointByName("right_finger_sliding_joint", wsg).set_translation(plant_context, 0.5 * opening)
    X_WG = gripper_pose(plant, plant_context, arm)  # as posed (IK leaves a sub-millimetre error)
    X_WO = X_WG.multiply(X_GO)
    set_object_pose(plant, plant_context, instance, X_WO)
    if meshcat is not None:
        station.ForcedPublish(context)
    return HandoverScene(new, station, context, object_name, instance, giver, receiver, X_WG, opening, X_WO)

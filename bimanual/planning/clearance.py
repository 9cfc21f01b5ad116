"""The whole-arm check of a joint plan: how close two arms' links come when both move at once.

The QCQP planner (``bimanual.planning.recursive_planner``) plans only the end effectors, so two
arms that move at once on a joint plan may still meet with their links. ``ArmClearance``
predicts, before a joint plan runs, where both arms' links will be along it and how close they
come:

1. Each arm's joint path: the same differential IK as the arm's pose controller
   (``DoDifferentialInverseKinematics`` with ``motion.make_diff_ik_parameters``: joint position
   and velocity limits, the pull toward the default posture), stepped along the plan's poses
   from the arm's measured joints, at ``time_step``.
2. At samples every ``sample_s`` along the plan, both arms' joints are set in a copy of the
   station's plant and SceneGraph gives the smallest signed distance between the two arms'
   collision geometry (links and gripper), the quantity the trial monitor measures. An object
   an arm holds is not in that model: it counts as a ball of ``object_radius`` at the pads'
   centre, and its distance to the other arm's geometry counts too.
"""

from __future__ import annotations

import dataclasses as dc
import time
from typing import Callable

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import DifferentialInverseKinematicsStatus, DoDifferentialInverseKinematics
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram

from bimanual.skills.grasping import open_gripper
from bimanual.skills.motion import gripper_frame, make_diff_ik_parameters
from bimanual.station.scenario import Scenario
from bimanual.station.builder import WSG_BODY, station_plant


@dc.dataclass(frozen=True)
class ClearanceCheck:
    """What ``ArmClearance.check`` predicted for one joint plan.

    Attributes:
        min_distance_m: The smallest predicted signed distance between the two arms' geometry (m).
        at_s: When along the plan (s from its start) it occurs.
        max_lag_m: The largest predicted gripper position error of either arm (m): how far the
            differential IK falls behind the planned poses (its joint limits and speed limits).
        compute_s: The wall time the check took (s).
    """

    min_distance_m: float
    at_s: float
    max_lag_m: float
    compute_s: float


class ArmClearance:
    """Predicts both arms' joint paths along a joint plan and the whole-arm distance between them.

    Args:
        station: The station (a context of its own is made: the simulation's is not touched).
        scenario: Its scenario (which model instances form each arm).
        controller_plants: {arm: its controller plant} (as the pose controllers use).
        time_step: Step of the predicted differential IK (s).
        sample_s: Spacing of the distance samples along the plan (s).
        max_distance: Signed distances are searched up to this; farther reads as this (m).
        object_radius: A held object counts as a ball this big at the pads' centre (m).
    """

    def __init__(self, station: Diagram, scenario: Scenario, controller_plants: dict[str, MultibodyPlant],
                 time_step: float = 0.02, sample_s: float = 0.1, max_distance: float = 0.5,
                 object_radius: float = 0.05):
        self._station = station
        self._context = station.CreateDefaultContext()
        self._plant = station_plant(station)
        self._plant_context = self._plant.GetMyMutableContextFromRoot(self._context)
        self._query = station.GetOutputPort("query_object")
        self.arms = tuple(controller_plants)
        self._iiwa = {arm: self._plant.GetModelInstanceByName(scenario.arms[arm].iiwa) for arm in self.arms}
        self._geometries = {
            arm: {g for name in (scenario.arms[arm].iiwa, scenario.arms[arm].wsg)
                  for b in self._plant.GetBodyIndices(self._plant.GetModelInstanceByName(name))
                  for g in self._plant.GetCollisionGeometriesForBody(self._plant.get_body(b))}
            for arm in self.arms
        }
        self._controller_plants = controller_plants
        self._controller_contexts = {arm: plant.CreateDefaultContext() for arm, plant in controller_plants.items()}
        self._diff_ik = {arm: make_diff_ik_parameters(plant, time_step, self._plant.GetDefaultPositions(self._iiwa[arm]))
                         for arm, plant in controller_plants.items()}
        self._grippers = {arm: self._plant.GetBodyByName(WSG_BODY, self._plant.GetModelInstanceByName(scenario.arms[arm].wsg))
                          for arm in self.arms}
        self._p_GC = open_gripper().pad_center_G
        self.time_step, self.sample_s, self.max_distance = time_step, sample_s, max_distance
        self.object_radius = object_radius

    def joint_path(self, arm: str, q0: np.ndarray, pose_at: Callable[[float], RigidTransform], t0: float,
                   t1: float) -> tuple[np.ndarray, np.ndarray, float]:
        """Predicts an arm's joints along its planned gripper poses (differential IK from ``q0``).

        Args:
            arm: The arm.
            q0: Its joints at the start (7).
            pose_at: Its planned gripper pose X_WG at a time.
            t0, t1: The plan's start and end (s).

        Returns:
            (times, shape (N,); joints, shape (N, 7); the largest gripper position lag (m)).
        """
        plant, context = self._controller_plants[arm], self._controller_contexts[arm]
        frame, params = gripper_frame(plant), self._diff_ik[arm]
        times = np.append(np.arange(t0, t1, self.time_step), t1)
        q, path, lag = np.array(q0, dtype=float), [], 0.0
        for t in times:
            X_WG = pose_at(t)
            plant.SetPositions(context, q)
            lag = max(lag, float(np.linalg.norm(frame.CalcPoseInWorld(context).translation() - X_WG.translation())))
            path.append(q.copy())
            result = DoDifferentialInverseKinematics(plant, context, X_WG, frame, params)
            if result.status == DifferentialInverseKinematicsStatus.kSolutionFound:
                q = q + self.time_step * result.joint_velocities
        return times, np.array(path), lag

    def distance(self, q: dict[str, np.ndarray], holding: frozenset[str] = frozenset()) -> float:
        """Returns the smallest signed distance between the two arms' geometry with joints ``q``
        ({arm: 7 joints}), and between the objects the arms in ``holding`` hold (balls of
        ``object_radius`` at the pads' centre) and the other arm's, capped at ``max_distance`` (m)."""
        for arm, q_arm in q.items():
            self._plant.SetPositions(self._plant_context, self._iiwa[arm], q_arm)
        a, b = (self._geometries[arm] for arm in self.arms[:2])
        nearest = self.max_distance
        query = self._query.Eval(self._context)
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(self.max_distance):
            if (pair.id_A in a and pair.id_B in b) or (pair.id_A in b and pair.id_B in a):
                nearest = min(nearest, pair.distance)
        for arm in holding:
            others = set().union(*(self._geometries[o] for o in self.arms if o != arm))
            p_WC = self._plant.EvalBodyPoseInWorld(self._plant_context, self._grippers[arm]).multiply(self._p_GC)
            for d in query.ComputeSignedDistanceToPoint(p_WC, self.max_distance + self.object_radius):
                if d.id_G in others:
                    nearest = min(nearest, d.distance - self.object_radius)
        return float(nearest)

    def check(self, q0: dict[str, np.ndarray], pose_at: dict[str, Callable[[float], RigidTransform]],
              t0: float, t1: float, holding: frozenset[str] = frozenset()) -> ClearanceCheck:
        """Predicts how close the two arms (and the objects they hold) come along a joint plan.

        Args:
            q0: {arm: its joints now}.
            pose_at: {arm: its planned gripper pose at a time}.
            t0, t1: The plan's start and end (s).
            holding: The arms that hold an object along the plan.

        Returns:
            The prediction.
        """
        start = time.perf_counter()
        paths, lag = {}, 0.0
        for arm in self.arms:
            times, path, arm_lag = self.joint_path(arm, q0[arm], pose_at[arm], t0, t1)
            paths[arm], lag = path, max(lag, arm_lag)
        every = max(1, int(round(self.sample_s / self.time_step)))
        samples = sorted({*range(0, len(times), every), len(times) - 1})
        distances = [self.distance({arm: paths[arm][k] for arm in self.arms}, holding) for k in samples]
        worst = int(np.argmin(distances))
        return ClearanceCheck(distances[worst], float(times[samples[worst]] - t0), lag, time.perf_counter() - start)

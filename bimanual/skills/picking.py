"""Choosing which bin grasp the arm executes: the cheapest reachable one, or the twin with less travel.

``reachable_grasp`` takes the cheapest candidate of a grasp selection whose pre-grasp and grasp
the arm reaches; ``least_travel_grasp`` picks, of a grasp and its finger-swapped twin, the one the
joints reach with less travel. The designs' controllers use both; the pick-and-lift trial
(``bimanual.evaluation.lift_trial``) uses the first.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant

from bimanual.skills.grasping import GraspResult, closest_equivalent_grasp, flipped_grasp
from bimanual.skills.motion import check_reachable
from bimanual.skills.trajectories import backed_off

LIFT_SPEED = 0.1
"""Speed (m/s) of the lift: slow, so the object does not swing in the grip."""
ABOVE_BIN_HEIGHT = 0.3
"""How high above a bin region's centre (m) the gripper goes before its pre-grasp pose."""


def reachable_grasp(
    result: GraspResult,
    controller_plant: MultibodyPlant,
    q_start: np.ndarray,
    X_WG_start: RigidTransform,
    approach_distance: float = 0.1,
    max_tries: int = 5,
) -> RigidTransform | None:
    """Returns the cheapest candidate grasp whose pre-grasp and grasp poses the arm can reach.

    Each candidate is taken in the finger-swapped form closest to the current gripper pose.

    Args:
        result: A grasp selection's result (its candidates are tried cheapest first).
        controller_plant: The arm's controller plant (``bimanual.skills.motion.arm_controller_plant``).
        q_start: The arm's joint positions now (the IK seed).
        X_WG_start: The gripper's pose now.
        approach_distance: Pre-grasp distance back along -G_y (m).
        max_tries: Candidates to try.

    Returns:
        The grasp pose, or None.
    """
    for index in np.argsort(result.candidate_costs, kind="stable")[:max_tries]:
        X = result.candidate_X_WG[index]
        X_WG = closest_equivalent_grasp(RigidTransform(RotationMatrix(X[:3, :3]), X[:3, 3]), X_WG_start)
        pre_grasp = check_reachable(controller_plant, backed_off(X_WG, approach_distance), q_start)
        if pre_grasp and check_reachable(controller_plant, X_WG, pre_grasp.q):
            return X_WG
    return None


def least_travel_grasp(
    controller_plant: MultibodyPlant,
    X_WG: RigidTransform,
    q_start: np.ndarray,
    approach_distance: float = 0.1,
    max_travel: float = np.inf,
) -> tuple[RigidTransform, np.ndarray] | None:
    """Returns the grasp, as given or finger-swapped, whose pre-grasp the joints reach with the
    least travel from ``q_start``, and the pre-grasp's joints.

    The two twins hold the object alike, but one may need the wrist turned far round, or past
    a joint limit, where the other needs little: the choice is made in joint space (inverse
    kinematics for each), not by the gripper's rotation.

    Args:
        controller_plant: The arm's controller plant.
        X_WG: A grasp (or any) pose.
        q_start: The arm's joints now (the IK seed).
        approach_distance: The pre-grasp lies this far back along -G_y (m); both it and X_WG
            must be reachable. 0: X_WG alone.
        max_travel: Largest joint travel allowed to the pre-grasp (rad, largest joint).

    Returns:
        (X_WG or its twin, joints at its pre-grasp), or None if neither is reachable within
        ``max_travel``.
    """
    q_start = np.asarray(q_start, dtype=float)
    best = None
    for X in (X_WG, flipped_grasp(X_WG)):
        pre = check_reachable(controller_plant, backed_off(X, approach_distance), q_start)
        if not pre or (approach_distance > 0.0 and not check_reachable(controller_plant, X, pre.q)):
            continue
        travel = float(np.max(np.abs(pre.q - q_start)))
        if travel <= max_travel and (best is None or travel < best[2]):
            best = (X, pre.q, travel)
    return None if best is None else best[:2]

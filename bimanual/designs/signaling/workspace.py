"""What an arm knows in advance (``HandoverWorkspace``) and the geometry of its hand-over motions.

The hand-over pose is a workspace assumption, like the geofence of design 1: the GIVER's
gripper stands at a fixed pose ``X_WG_handover`` (``giver_handover_pose``), pointing straight
down, pads at the zone's centre plus ``pads_offset``, fingers closing across the RECEIVER's
approach. Each controller derives both arms' hand-over poses from the two bases and the zone,
so the RECEIVER knows X_WG_giver without being told.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from bimanual.designs.signaling.params import WaitPoseParams
from bimanual.skills.controller import RegionView, down_pose
from bimanual.skills.grasping import closest_equivalent_grasp, wsg_gripper_model


@dc.dataclass(frozen=True)
class HandoverWorkspace:
    """What one arm's controller knows in advance (workspace assumptions, no peer state).

    Attributes:
        arm_name: ``left`` or ``right``.
        first_role: ``GIVER`` or ``RECEIVER``.
        p_WB: Its base position.
        own_bin: The bin it picks from as GIVER and drops into as RECEIVER.
        zone: The hand-over zone.
        X_WG_handover: Its own gripper pose when it offers the object (as GIVER).
        X_WG_peer_handover: The other arm's offering pose (as RECEIVER, X_WG_giver).
        X_WG_wait: Its waiting pose as RECEIVER (``waiting_pose``).
        approach_W: The RECEIVER's preferred approach (``receiver_axes``).
        fallback_W: Its fallback approach.
    """

    arm_name: str
    first_role: str
    p_WB: np.ndarray
    own_bin: RegionView
    zone: RegionView
    X_WG_handover: RigidTransform
    X_WG_peer_handover: RigidTransform
    X_WG_wait: RigidTransform
    approach_W: np.ndarray
    fallback_W: np.ndarray


def waiting_pose(p_WB: np.ndarray, p_W_peer_pads: np.ndarray, approach_W: np.ndarray,
                 params: WaitPoseParams) -> RigidTransform:
    """Returns the RECEIVER's waiting pose: horizontal along its approach, behind and below where
    the giver's pads will stand, a little toward its own side, turned ``roll`` about the approach.

    There the RECEIVER already has the posture of its hand-over grasps (which lie below the
    giver's pads, along the approach), so the last approach is short. The hanging object's faces
    give grasps closing across (roll 0) or up and down (roll 90 degrees); rolled half way, the
    wrist is within about 45 degrees of joint travel of either.

    Args:
        p_WB: The RECEIVER's base.
        p_W_peer_pads: Where the giver's pads' centre will stand (``handover_pads_point``).
        approach_W: Its approach direction (world, horizontal).
        params: The offsets.

    Returns:
        X_WG_wait, approach G_y = approach_W, G_z up before the roll.
    """
    Gy = np.asarray(approach_W, float) / np.linalg.norm(approach_W)
    Gz = np.array([0.0, 0.0, 1.0])
    R_WG = RotationMatrix(np.column_stack([np.cross(Gy, Gz), Gy, Gz])) @ RotationMatrix.MakeYRotation(params.roll)
    side = np.sign(p_WB[1] - p_W_peer_pads[1]) or 1.0
    p_W_pads = (np.asarray(p_W_peer_pads, float) - params.offset * Gy
                + np.array([0.0, side * params.side, -params.drop]))
    return RigidTransform(R_WG, p_W_pads - R_WG.multiply(wsg_gripper_model(0.0).pad_center_G))


def swung(X_WG: RigidTransform, p_WB: np.ndarray, angle: float) -> RigidTransform:
    """Returns X_WG turned by ``angle`` about the vertical axis through an arm's base.

    The arm reaches such a pose by turning its first joint alone (the rest of its posture
    unchanged), so a pose the arm holds stays reachable all along the swing.
    """
    X_WB = RigidTransform(np.asarray(p_WB, float))
    return X_WB @ RigidTransform(RotationMatrix.MakeZRotation(angle)) @ X_WB.inverse() @ X_WG


def swing_waypoints(X_WG: RigidTransform, p_WB: np.ndarray, p_W_target: np.ndarray, p_GC: np.ndarray,
                    step: float = np.deg2rad(30)) -> list[RigidTransform]:
    """Returns way points that swing a held object around the arm's base to above a target.

    A straight Cartesian move between points on opposite sides of the base passes close to it
    (differential IK stalls there); swinging about the base keeps the arm's posture. The last
    way point is shifted horizontally so that the held point (``p_GC``, e.g. the pads' centre)
    is above the target.

    Args:
        X_WG: The gripper's pose now.
        p_WB: The arm's base.
        p_W_target: Where the held point must end up (its height is ignored).
        p_GC: The held point in the gripper frame.
        step: Largest heading step between way points (rad).

    Returns:
        The way points, the last one above the target.
    """
    p_WC = X_WG.multiply(p_GC)
    heading = lambda p: float(np.arctan2(p[1] - p_WB[1], p[0] - p_WB[0]))  # noqa: E731
    sweep = (heading(p_W_target) - heading(p_WC) + np.pi) % (2 * np.pi) - np.pi
    count = max(1, int(np.ceil(abs(sweep) / step)))
    points = [swung(X_WG, p_WB, sweep * s) for s in np.linspace(0.0, 1.0, count + 1)[1:]]
    last = points[-1]
    shift = np.asarray(p_W_target, float) - last.multiply(p_GC)
    shift[2] = 0.0
    points[-1] = RigidTransform(last.rotation(), last.translation() + shift)
    return points


def down_pose_near(p_WG: np.ndarray, X_WG_reference: RigidTransform, headings: int = 12) -> RigidTransform:
    """Returns the top-down gripper pose at p_WG that turns least from a reference pose.

    Args:
        p_WG: Gripper position.
        X_WG_reference: E.g. the gripper's pose now.
        headings: Closing-axis headings tried over half a turn (each with its finger-swapped twin).
    """
    best, best_angle = None, np.inf
    for angle in np.linspace(0.0, np.pi, headings, endpoint=False):
        X = closest_equivalent_grasp(down_pose(p_WG, np.array([np.cos(angle), np.sin(angle), 0.0])), X_WG_reference)
        turn = X_WG_reference.rotation().InvertAndCompose(X.rotation()).ToAngleAxis().angle()
        if turn < best_angle:
            best, best_angle = X, turn
    return best

"""How the RECEIVER chooses its hand-over grasp from the zone cloud (Algorithm 1 of the paper).

It drops the points of its own gripper, *estimates* the giver's finger opening from the cloud
(the outermost points along the giver's G_x inside the fingers' slab are the fingers' outer
faces; with too few points it assumes the widest, ``WSG_OPEN``, which leaves the giver the most
space), ranks candidate grasps by the hand-over cost (Eq. 1, ``select_handover_grasp``) and
takes the first one that keeps clear of the giver's opened fingers and whose pre-grasp lies
within ``max_travel`` of joint travel (a longer joint move would sweep its arm through the
giver's).
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import PointCloud

from bimanual.designs.signaling.memory import HandoverChoice
from bimanual.designs.signaling.percepts import Percepts
from bimanual.skills.grasping import (GripperModel, gripper_boxes, gripper_overlaps, open_gripper, touching_opening,
                                      wsg_gripper_model)
from bimanual.skills.handover_grasp import (HandoverGraspParams, HandoverGraspResult, giver_boxes, giver_mask,
                                            select_handover_grasp)
from bimanual.skills.perception import exact_normal_clearance, subset
from bimanual.skills.picking import least_travel_grasp
from bimanual.skills.trajectories import WSG_OPEN
from bimanual.station.geometry import Box


def estimate_giver_opening(p_WP: np.ndarray, X_WG_giver: RigidTransform, min_points: int = 10,
                           percentile: float = 98.0) -> float | None:
    """Estimates the giver's finger opening from the zone cloud.

    In the giver's frame, the points in the fingers' slab (the pads' extent along G_y and G_z)
    whose |G_x| is within the fingers' reach are the object (inner) and the fingers (outer): the
    outermost |G_x| on each side is a finger's outer face, which lies a fixed distance beyond half
    the opening (the WSG's fingers are symmetric). With both sides seen, the opening is the
    distance between the two outer faces, less the fingers: the giver's real pose may sit off the
    agreed one along G_x, which shifts both faces alike. With one side seen, it is twice that
    side's half.

    Args:
        p_WP: Zone points in world, shape (N, 3).
        X_WG_giver: The giver's (agreed) gripper pose.
        min_points: Fewer slab points than this on both sides: no estimate.
        percentile: Robust "outermost" (of |G_x|, per side).

    Returns:
        The opening (m), clipped to [0, WSG_OPEN], or None.
    """
    closed = wsg_gripper_model(0.0)
    outer = float(np.abs(closed.boxes_G[1:, :, 0]).max())  # finger outer face at zero opening
    pad = closed.closing_G
    p_GP = X_WG_giver.inverse().multiply(np.asarray(p_WP, float).T).T
    in_slab = ((p_GP[:, 1] >= pad[0, 1]) & (p_GP[:, 1] <= pad[1, 1])
               & (p_GP[:, 2] >= pad[0, 2]) & (p_GP[:, 2] <= pad[1, 2])
               & (np.abs(p_GP[:, 0]) <= 0.5 * WSG_OPEN + outer + 0.005))
    faces = []  # each side's outer face, |G_x|
    for sign in (-1.0, 1.0):
        x = sign * p_GP[in_slab, 0]
        x = x[x > 0]
        if len(x) >= min_points:
            faces.append(float(np.percentile(x, percentile)))
    if not faces:
        return None
    span = sum(faces) if len(faces) == 2 else 2.0 * faces[0]
    return float(np.clip(span - 2.0 * outer, 0.0, WSG_OPEN))


def opened_giver_boxes(X_WG_giver: RigidTransform, clearance: float) -> list[Box]:
    """Returns the giver's palm and finger boxes with its fingers fully open, grown by ``clearance``.

    The RECEIVER keeps its gripper out of them: when the giver opens to let go, its fingers sweep
    out to ``WSG_OPEN`` and must not hit the receiver's fingers.
    """
    return [Box(b.X_WB, np.asarray(b.size) + 2.0 * clearance)
            for b in gripper_boxes(X_WG_giver, wsg_gripper_model(0.5 * WSG_OPEN))]


def clashes_with_opened_giver(X_WG: RigidTransform, opened: list[Box]) -> bool:
    """True if the receiver's open gripper at X_WG (its boxes, not the space between its pads)
    overlaps one of the opened giver's boxes."""
    model = open_gripper()
    boxes_only = GripperModel(boxes_G=model.boxes_G, closing_G=model.boxes_G[0])
    return any(gripper_overlaps(X_WG, box, boxes_only) for box in opened)


def rank_handover_grasps(p: Percepts, cloud: PointCloud) -> tuple[HandoverGraspResult, HandoverGraspParams] | None:
    """Ranks hand-over grasps on a zone cloud (Eq. 1), its own gripper's points dropped; None if
    too few points remain. Records the estimate of the giver's opening."""
    ws, perception = p.arm.workspace, p.params.perception
    own = giver_mask(cloud.xyzs().T, p.X_WG, p.wsg[0], margin=perception.own_gripper_margin)
    cloud = subset(cloud, ~own)  # its own gripper, waiting in the zone, is not the object
    if cloud.size() < perception.min_zone_points:
        return None
    opening = estimate_giver_opening(cloud.xyzs().T, ws.X_WG_peer_handover) if perception.estimate_opening else None
    p.arm.record.opening_estimates.append(opening)
    giver_opening = WSG_OPEN if opening is None else min(WSG_OPEN, opening + perception.opening_margin)
    params = handover_grasp_params(p)
    return select_handover_grasp(cloud, ws.X_WG_peer_handover, giver_opening, p.arm.rng, params), params


def handover_grasp_params(p: Percepts) -> HandoverGraspParams:
    """Returns the hand-over grasp's settings: the arm's cost weights and its workspace's approach."""
    ws = p.arm.workspace
    w1, w2, w3 = p.params.receiver.approach.grasp_weights
    return HandoverGraspParams(w1=w1, w2=w2, w3=w3, approach_W=tuple(ws.approach_W), fallback_W=tuple(ws.fallback_W))


def no_normal_boxes(p: Percepts) -> list[Box]:
    """Returns the boxes of the zone whose points need no normals (``zone_no_normal_boxes``)."""
    return zone_no_normal_boxes(p.X_WG, p.wsg[0], p.arm.workspace.X_WG_peer_handover,
                                p.params.perception.own_gripper_margin, handover_grasp_params(p).split_margin)


def zone_no_normal_boxes(X_WG_own: RigidTransform, own_opening: float, X_WG_giver: RigidTransform,
                         own_margin: float, split_margin: float) -> list[Box]:
    """Returns the boxes of the zone whose points need no normals: deep inside the two grippers.

    The RECEIVER drops the points of its own gripper and arm (``giver_mask`` at its pose and
    opening, grown by ``own_margin``) and reads only the positions of the giver's
    (``select_handover_grasp``'s split, grown by ``split_margin``; the opening estimate). Its
    boxes and the giver's palm and arm box (its fingers move with the opening, which the cloud
    estimates) are grown by those margins less ``exact_normal_clearance``, so every point whose
    normal is read keeps the normal it has without them.

    Args:
        X_WG_own: The receiver's gripper pose.
        own_opening: Its finger opening (m).
        X_WG_giver: The giver's (agreed) gripper pose.
        own_margin: The growth of its own boxes when its points are dropped (m).
        split_margin: The growth of the giver's boxes in the split (m).
    """
    clearance = exact_normal_clearance()
    giver = giver_boxes(X_WG_giver, WSG_OPEN)
    grown = ([(b, own_margin - clearance) for b in giver_boxes(X_WG_own, own_opening)]
             + [(b, split_margin - clearance) for b in (giver[0], giver[-1])])
    boxes = [Box(b.X_WB, np.asarray(b.size) + 2.0 * g) for b, g in grown]
    return [b for b in boxes if np.all(b.size > 0.0)]


def first_reachable(p: Percepts, result: HandoverGraspResult, params: HandoverGraspParams) -> HandoverChoice | None:
    """Returns the best-ranked candidate clear of the opened giver whose pre-grasp the arm reaches
    (of at most ``max_reach_checks`` tried), or None."""
    approach = p.params.receiver.approach
    opened = opened_giver_boxes(p.arm.workspace.X_WG_peer_handover, approach.open_clearance)
    tried = 0
    for index in result.candidate_order:
        if tried >= approach.max_reach_checks:
            break
        X = result.candidate_X_WG[index]
        X_WG = RigidTransform(RotationMatrix(X[:3, :3]), X[:3, 3])
        if clashes_with_opened_giver(X_WG, opened):
            continue
        tried += 1
        reach = least_travel_grasp(p.arm.plant, X_WG, p.q, p.params.motion.approach_distance, approach.max_travel)
        if reach is not None:
            width = result.candidate_widths[index]
            touching = touching_opening(width)
            widest = touching + p.params.receiver.grip.max_wider if width >= params.min_seen_width else np.inf
            return HandoverChoice(reach[0], touching, widest, reach[1])
    return None


def choose_handover_grasp(p: Percepts) -> HandoverChoice | None:
    """Returns a reachable hand-over grasp from a fresh zone cloud, or None."""
    arm = p.arm
    with arm.grasp_watch, arm.handover_watch:
        ranked = rank_handover_grasps(p, p.zone_cloud(no_normal_boxes(p)))
    if ranked is None or not ranked[0].found:
        return None
    with arm.plan_watch:
        return first_reachable(p, *ranked)

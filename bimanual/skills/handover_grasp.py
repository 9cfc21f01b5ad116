"""The receiver's grasp for a mid-air hand-over: Algorithm 1 and the cost of Eq. 1 of the paper.

The GIVER holds the object in the hand-over zone; three cameras see the zone. The receiver

1. splits the fused cloud (``region_cloud(..., "handover_zone")``) into the giver gripper's
   points and the object's (``split_cloud``: points inside the giver's palm and finger boxes,
   at its finger opening and slightly grown, or in a box behind its palm (flange and last
   link), are the gripper's);
2. samples ``num_candidates`` random object points S with outward normals N_p and builds one
   gripper frame per point exactly as Algorithm 1 (``candidate_frames``)::

       G_x = N_p,   G_y = a - (a . G_x) G_x  (normalised),   G_z = G_x x G_y,

   with a = ``approach_W`` (the paper's [1, 0, 0]);
3. rejects a candidate whose gripper touches a cloud point (object or giver) or whose open
   fingers would enclose a giver point ("IsBetweenFingers"), and scores the others by Eq. 1::

       C = -W1 a^T (R_G [0, 1, 0]) - W2 |N_p^T R_Gx|^2 + W3 |R_Gx^T R_Gx^GIVER|^2;

4. returns the cheapest (``select_handover_grasp``).

On a posed scene (``bimanual.course.scenes.handover_scene``)::

    scene = handover_scene("004_sugar_box")
    result = select_handover_grasp(scene.cloud(), scene.X_WG_giver, scene.giver_opening, rng)
    if result.found: X_WG = result.X_WG

Gripper frame G (the WSG ``body``, both grippers): fingers close along G_x (left finger at -x,
right finger at +x), the approach is +G_y, the pads' centre (where a held object's centre
sits) is at y ~ 0.108. Gripper shapes and the point-in-box checks are ``bimanual.skills.grasping``'s
(``GripperModel``, ``cloud_feasible``, ``scene_free``).

Choices the paper leaves open, and what this module does:

* **Placement.** The paper's X_WG = [R, Ps[idx]] puts the frame's origin (the palm) at the
  point. Here the point sits at a finger pad instead: with G_x = N_p (outward), the pad that
  pushes on S along -N_p is the *right* pad (at +x, pushing along -G_x), so the frame is placed
  with S ``finger_clearance`` inside the right pad's inner face, at the pads' centre along G_y
  and G_z: p_GS = [x_right_pad - clearance, y_pad, 0], p_WG = p_WS - R_WG p_GS. Along G_x that
  is "half the opening minus the clearance" from the closing centre, and along -G_y the pad
  depth back from the point: the object lies between the pads, toward -G_x.
* **Degenerate normals.** If N_p is (anti)parallel to a (|a - (a.N_p) N_p| < ``degenerate_tol``,
  about 3 degrees), a's projection is zero or noise; ``fallback_W`` (default world +y) is
  projected instead. Such grasps approach across a, so Eq. 1's first term gives them ~0.
* **Infeasible candidates are skipped.** Algorithm 1 writes ``costs <- inf; break`` for an
  infeasible candidate: read literally, the *first* collision ends the search and the argmin
  runs over the candidates sampled so far. Its intent (the text: the cost "choose[s] between
  all the feasible candidates") is to skip it: here every candidate is checked, infeasible ones
  keep cost inf (``candidate_costs``), and the argmin is over the feasible ones.
* **Approach direction a.** The first term, -W1 a . G_y, is least when the approach G_y is
  along a: a horizontal a keeps the gripper horizontal ("penalize deviation of the gripper
  from a horizontal position"). G_y is the direction the gripper moves in while approaching, so
  a must point *from the receiver toward the object*. The paper's a = +x suits a receiver
  standing at -x of the zone. In the ``handover`` scenario both arms stand at x = 0 and the
  zone is at x = 0.5, so +x is right for either arm as receiver: no flip between left and
  right. A receiver beyond the zone (x > 0.5) needs a = -x; ``receiver_axes`` derives a (and
  the fallback, toward the giver) from where the receiver stands.
* **The second term is constant under Algorithm 1.** With G_x = N_p, |N_p^T R_Gx|^2 = 1 for
  every candidate, so W2 shifts all costs equally and never changes the choice; the term is
  kept so that C is Eq. 1 for any pose (hand-made or perturbed candidates).
* **Checks beyond the paper** (each can be switched off in ``HandoverGraspParams``): the cloud
  check uses the gripper swept back over its approach (``approach_distance``); at least
  ``min_points`` object points must lie between the pads (else there is nothing to hold); the
  gripper keeps clear of the giver's boxes (its pose is an input of Algorithm 1 anyway, and
  the cameras see only part of it); and the gripper's boxes must not reach into the convex hull
  of the object's points (``check_hull``): the cameras do not see the object's far side, so a
  finger placed *inside* the object can touch no observed point. The hull also holds the
  points' mirror images across the giver's closing mid-plane (``mirror_hull``): parallel jaws
  centre what they hold, so that is where the unseen side is.
  Last, the pads' lever on the object's estimated centre must be at most ``max_lever``
  (``levers``: the horizontal distance, and how far the centre stands above the pads): a grip
  at the tip of a box, or under its centre, holds it while the giver does too, and lets it turn
  out once the giver opens. Where the points between the pads span less than ``min_seen_width``
  along the closing axis, only the face at the sampled pad was seen and the far pad's contact is
  a guess: the lever may then be at most ``max_unseen_lever``. And the pad must land on a face:
  of the object points around the sampled point, at least ``min_face_share`` must have normals
  like its own (``face_shares``); near an edge the cloud's normals blend the two faces', and
  G_x = N_p would close diagonally across the object with a pad half off it (unless only edge
  candidates are left). Along the approach the object must cover the pads to within
  ``max_pad_gap`` of both their ends (``pad_gaps``): pads only half on an object's rim lose it.
* **Switching them all off** (``approach_distance=0, min_points=0, avoid_giver_boxes=False,
  check_hull=False, max_lever=None, max_unseen_lever=None, max_pad_gap=None, min_face_share=0``) leaves exactly the paper's
  Collision and IsBetweenFingers.

Default weights (W1, W2, W3) = (1, 1, 0.5): every term is a (squared) cosine of an angle between
unit vectors, in [0, 1], so unit weights give each term's full swing the same price. W2 cannot
change the choice (above), and 1 keeps C the paper's plain sum. W3 against W1 decides the one
real trade-off. The giver points down and closes across a (``giver_handover_pose``), so a grasp
on the faces the giver pinches (below or beside its fingers) approaches along a (term 1 gains
W1) but closes along the giver's axis (term 3 costs W3), while one on the faces facing a closes
perpendicular to the giver but approaches across a: the first wins iff W3 < W1. W3 = 0.5 lets
the approach win: from its waiting posture the receiver's arm reaches along a, and a grasp
approached across a (a quarter turn of the wrist and a different elbow posture) is often not
reached (``benchmarks/handover_ablation.py`` measures it). W3 > 0 still prefers, among grasps
approached along a, the one perpendicular to the giver: a flat object's flange beside the giver's
fingers, pinched top and bottom, over the faces the giver's pads already hold.

Ties: Eq. 1 depends only on orientations, so all points of a flat face cost the same. Costs
in the same ``tie_tol``-wide bucket count as equal (``rank``), and the tie goes to the candidate
whose pads sit most fully on the object (``pad_offsets``) and nearest, horizontally, to the
object's centre (``levers``: once the giver lets go, the weight hangs on that lever arm, and
a centre standing above the pads tips over), instead of to whichever was sampled first.
"""

from __future__ import annotations

import dataclasses as dc
import functools
from collections.abc import Callable, Sequence

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import PointCloud
from scipy.spatial import ConvexHull, QhullError, cKDTree

from bimanual.skills.grasping import (
    CloudChecks,
    GraspParams,
    GripperModel,
    _cloud_arrays,
    closing_extent,
    gripper_boxes,
    nonzero_pairs,
    open_gripper,
    rotated,
    scene_free,
    wsg_gripper_model,
)
from bimanual.skills.perception import points_in_boxes, subset
from bimanual.station.geometry import Box

TERMS = ("approach", "normal", "giver_parallel")
"""Eq. 1's terms, unweighted: a . G_y, (N_p . G_x)^2, (G_x . G_x^GIVER)^2."""
REJECTIONS = ("collision", "between_fingers", "few_points", "scene", "object_hull", "lever", "shallow", "edge")
"""Why a candidate is infeasible (``HandoverGraspResult.candidate_rejections``)."""
HANDOVER_REGION = "handover_zone"


@dc.dataclass(frozen=True)
class HandoverGraspParams:
    """Cost weights and search settings of the hand-over grasp.

    Attributes:
        w1: Weight of the approach term, -w1 a . G_y (gripper horizontal, along a).
        w2: Weight of the normal term, -w2 (N_p . G_x)^2 (constant under Algorithm 1).
        w3: Weight of the giver term, +w3 (G_x . G_x^GIVER)^2 (perpendicular to the giver).
        num_candidates: Object points sampled (one candidate each).
        approach_W: a, the preferred approach direction in world (the paper's [1, 0, 0]).
        fallback_W: Projected instead of a when N_p is (anti)parallel to a.
        degenerate_tol: |a - (a . N_p) N_p| below this counts as parallel.
        finger_clearance: Gap (m) between the sampled point and the right pad's inner face.
        approach_distance: How far back along -G_y (m) the gripper's path is checked.
        min_points: Fewest object points between the pads (0: no such check).
        split_margin: Growth (m) of the giver's boxes when splitting the cloud. The giver stands
            up to about a centimetre off its agreed pose (tracking error); with less margin its
            fingers' points count as the object's, and the object's hull then fills the space
            between the fingers, which rejects every grasp but the shallowest.
        avoid_giver_boxes: Also keep the gripper clear of the giver's boxes (not only its points).
        scene_margin: Clearance (m) from the giver's boxes and the floor: the giver stands up to
            about a centimetre off its agreed pose, so less lets the fingers meet.
        floor_z: Floor height the gripper stays above (None: none).
        check_hull: Reject grippers reaching into the object points' convex hull.
        mirror_hull: Add the points' mirror images across the giver's closing mid-plane to the
            hull (the unseen far side of an object centred between the giver's pads).
        hull_margin: A gripper sample point this deep inside the hull (m) counts.
        max_lever: Reject pads whose lever on the object's estimated centre (``levers``: the
            horizontal distance, and the height of the centre above the pads) is longer than
            this (m): once the giver lets go, the object's weight turns it about the pads, and a
            grip at the tip of a box, or under its centre, lets go of it (None: no such check).
        min_seen_width: A candidate whose object points between the pads span less than this
            along G_x (``widths``) has seen only the face at its sampled pad: where the far pad
            lands (a face, an edge, the giver's side of the object) is a guess,
        max_unseen_lever: ... so its lever may be at most this (m; None: as ``max_lever``): such
            grips hold objects by their centre, not by a corner, since a box pinched far from its
            centre where only one face was seen falls as the giver lets go.
        max_pad_gap: Along the approach G_y, the object's points between the pads must reach within
            this (m) of each end of the pads (``pad_gaps``; None: no such check): pads that only
            half reach onto the object's near end hold it by its rim, and the giver, standing up
            to a centimetre off its agreed pose, can move it out of them.
        face_radius: The object points within this of a sampled point (m) lie under the pad
            placed on it (the WSG's pads are 2.4 x 2.2 cm),
        face_angle: ... and those whose normals are within this of its normal (rad) are on its face;
        min_face_share: ... a candidate needs at least this share of them on its face (0: no such
            check). Near an edge the cloud's normals blend the two faces' (a point on a bottle's
            edge can have a normal 45 degrees off both), G_x = N_p then closes diagonally across
            the object, and a pad half off its face holds it by the edge. Where every otherwise
            feasible candidate is on an edge, the edge candidates stay feasible: an edge grip is a
            last resort, not none.
        center: Move each candidate along G_x so that the object points seen between its pads
            sit midway between them, where they span at least ``min_seen_width`` and the moved
            pose is feasible (``centered_positions``). Placed with its sampled point at one pad, a
            thin object sits up to 3.6 cm off the gripper's centre: the first pad to touch pushes
            it, in the giver's grip, until the other arrives, and at a gentle force the other
            may never arrive.
        tie_tol: Costs in a bucket this wide tie (``rank``); the tie goes to the candidate whose pads
            sit most fully on the object and nearest its centre (``pad_offsets`` + ``levers``).
            0: the plain argmin.
    """

    w1: float = 1.0
    w2: float = 1.0
    w3: float = 0.5
    num_candidates: int = 100
    approach_W: tuple[float, float, float] = (1.0, 0.0, 0.0)
    fallback_W: tuple[float, float, float] = (0.0, 1.0, 0.0)
    degenerate_tol: float = 0.05
    finger_clearance: float = 0.008
    approach_distance: float = 0.1
    min_points: int = 8
    split_margin: float = 0.012
    avoid_giver_boxes: bool = True
    scene_margin: float = 0.01
    floor_z: float | None = 0.0
    check_hull: bool = True
    mirror_hull: bool = True
    hull_margin: float = 0.002
    max_lever: float | None = 0.05
    min_seen_width: float = 0.01
    max_unseen_lever: float | None = 0.03
    max_pad_gap: float | None = 0.006
    face_radius: float = 0.01
    face_angle: float = np.deg2rad(25.0)
    min_face_share: float = 0.9
    center: bool = True
    tie_tol: float = 0.01

    def __post_init__(self) -> None:
        a, b = _unit(np.asarray(self.approach_W, float)), _unit(np.asarray(self.fallback_W, float))
        if abs(a @ b) > 0.9:
            raise ValueError(f"fallback_W {self.fallback_W} is nearly parallel to approach_W {self.approach_W}")

    def signed_weights(self) -> np.ndarray:
        """Returns the factors of ``TERMS`` in Eq. 1: (-w1, -w2, +w3)."""
        return np.array([-self.w1, -self.w2, self.w3])

    def grasp_params(self) -> GraspParams:
        """Returns ``bimanual.skills.grasping``'s settings for its cloud and scene checks."""
        return dc.replace(
            GraspParams(), min_points=0, approach_distance=self.approach_distance, scene_margin=self.scene_margin
        )


@dc.dataclass
class HandoverGraspResult:
    """The receiver's grasp, or why there is none, with every candidate for plotting.

    Attributes:
        found: Whether a feasible candidate exists.
        X_WG: The chosen gripper pose (None when not found).
        cost: Its Eq. 1 cost (inf when not found).
        terms: Its unweighted terms, by name (``TERMS``).
        num_candidates: Candidates sampled (K).
        num_feasible: Feasible candidates.
        reason: Why there is no grasp ("" when found).
        num_object_points, num_gripper_points: The split's sizes.
        candidate_X_WG: Every candidate's pose, shape (K, 4, 4).
        candidate_costs: Their costs, inf where infeasible, shape (K,).
        candidate_terms: Their unweighted terms, {name: shape (K,)}.
        candidate_rejections: Why each is infeasible, {``REJECTIONS`` name: shape (K,)}.
        candidate_points: The sampled points p_WS, shape (K, 3).
        candidate_normals: Their normals N_p, shape (K, 3).
        candidate_offsets: Their ``pad_offsets``, shape (K,).
        candidate_levers: Their ``levers``, shape (K,); the tie-break is offset + lever.
        candidate_widths: The extent along G_x of the object's points between each candidate's
            pads (what the closed fingers should measure), shape (K,); 0 where none.
        candidate_order: The feasible candidates' indices, best first (``rank``).
        index: The chosen candidate's index (-1 when not found).
    """

    found: bool
    X_WG: RigidTransform | None = None
    cost: float = np.inf
    terms: dict[str, float] = dc.field(default_factory=dict)
    num_candidates: int = 0
    num_feasible: int = 0
    reason: str = ""
    num_object_points: int = 0
    num_gripper_points: int = 0
    candidate_X_WG: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 4, 4)))
    candidate_costs: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    candidate_terms: dict[str, np.ndarray] = dc.field(default_factory=dict)
    candidate_rejections: dict[str, np.ndarray] = dc.field(default_factory=dict)
    candidate_points: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 3)))
    candidate_normals: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 3)))
    candidate_offsets: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    candidate_levers: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    candidate_widths: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    candidate_order: np.ndarray = dc.field(default_factory=lambda: np.zeros(0, dtype=int))
    index: int = -1

    @property
    def candidate_feasible(self) -> np.ndarray:
        """Which candidates are feasible, shape (K,)."""
        return np.isfinite(self.candidate_costs)

    @classmethod
    def none(cls, reason: str, **fields) -> HandoverGraspResult:
        """Returns a "no grasp" result."""
        return cls(found=False, reason=reason, **fields)


# ---------------------------------------------------------------------------------------------
# Splitting the cloud


def giver_boxes(
    X_WG_giver: RigidTransform,
    giver_opening: float,
    gripper: Callable[[float], GripperModel] = wsg_gripper_model,
    wrist_depth: float = 0.6,
    wrist_half_width: float = 0.4,
) -> list[Box]:
    """Returns the giver's boxes for the split: its palm and fingers, and an arm box behind the palm.

    The arm box (``wrist_half_width`` either side of the palm along G_x and G_z, from the palm's
    front face ``wrist_depth`` back along -G_y) holds the giver's flange, wrist and forearm,
    which reach into the zone's crop when the giver points down: nothing held lies behind the
    front of the palm.

    Args:
        X_WG_giver: The giver gripper's pose.
        giver_opening: Its finger opening (m): right minus left finger joint position.
        gripper: Builds the gripper model from one finger's travel (``wsg_gripper_model``).
        wrist_depth: Depth of the arm box (m); 0 for the gripper's boxes only.
        wrist_half_width: Its half width (m).
    """
    model = gripper(0.5 * float(giver_opening))
    boxes = gripper_boxes(X_WG_giver, model)
    if wrist_depth > 0.0:
        palm_front = model.boxes_G[0, 1, 1]
        lower = np.array([-wrist_half_width, palm_front - wrist_depth, -wrist_half_width])
        upper = np.array([wrist_half_width, palm_front, wrist_half_width])
        boxes.append(Box(X_WG_giver.multiply(RigidTransform(0.5 * (lower + upper))), upper - lower))
    return boxes


def giver_mask(
    p_WP: np.ndarray,
    X_WG_giver: RigidTransform,
    giver_opening: float,
    gripper: Callable[[float], GripperModel] = wsg_gripper_model,
    margin: float = 0.005,
) -> np.ndarray:
    """Returns which points lie on the giver: in its boxes (``giver_boxes``) grown by ``margin``.

    Args:
        p_WP: Points in world, shape (N, 3).
        X_WG_giver: The giver gripper's pose.
        giver_opening: Its finger opening (m).
        gripper: Builds the gripper model from one finger's travel.
        margin: Growth of the boxes' half sizes (m).

    Returns:
        Mask, shape (N,).
    """
    return points_in_boxes(p_WP, giver_boxes(X_WG_giver, giver_opening, gripper), margin)


def split_cloud(
    cloud: PointCloud,
    X_WG_giver: RigidTransform,
    giver_opening: float,
    gripper: Callable[[float], GripperModel] = wsg_gripper_model,
    margin: float = 0.005,
) -> tuple[PointCloud, PointCloud]:
    """Splits a hand-over cloud into the object's points and the giver gripper's (``giver_mask``).

    The giver's points are those inside its palm and finger boxes at ``giver_opening``, and
    in a wrist box behind the palm (``giver_boxes``), each grown by ``margin``.

    Args:
        cloud: World-frame cloud of the hand-over zone (``region_cloud``).
        X_WG_giver: The giver gripper's pose.
        giver_opening: Its finger opening (m).
        gripper: Builds the gripper model from one finger's travel.
        margin: Growth of the giver's boxes (m).

    Returns:
        (object_cloud, gripper_cloud), both with the cloud's fields.
    """
    on_giver = giver_mask(cloud.xyzs().T, X_WG_giver, giver_opening, gripper, margin)
    return subset(cloud, ~on_giver), subset(cloud, on_giver)


# ---------------------------------------------------------------------------------------------
# Candidates and their cost


def _unit(v: np.ndarray) -> np.ndarray:
    """Returns v scaled to unit length along its last axis."""
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def candidate_frames(
    n_W: np.ndarray,
    approach_W: Sequence[float] = (1.0, 0.0, 0.0),
    fallback_W: Sequence[float] = (0.0, 1.0, 0.0),
    degenerate_tol: float = 0.05,
) -> np.ndarray:
    """Returns Algorithm 1's rotations: G_x = N_p, G_y = a projected off G_x, G_z = G_x x G_y.

    Args:
        n_W: Unit normals N_p, shape (K, 3).
        approach_W: a.
        fallback_W: Projected instead where |a - (a . N_p) N_p| < ``degenerate_tol``.
        degenerate_tol: Length of the projection below which N_p counts as parallel to a.

    Returns:
        R_WG, shape (K, 3, 3), columns G_x, G_y, G_z.
    """
    Gx = _unit(np.asarray(n_W, dtype=float))
    a, b = _unit(np.asarray(approach_W, dtype=float)), _unit(np.asarray(fallback_W, dtype=float))
    Gy = a - (Gx @ a)[:, None] * Gx
    degenerate = np.linalg.norm(Gy, axis=1) < degenerate_tol
    Gy[degenerate] = b - (Gx[degenerate] @ b)[:, None] * Gx[degenerate]
    Gy = _unit(Gy)
    return np.stack([Gx, Gy, np.cross(Gx, Gy)], axis=-1)


def candidate_poses(
    p_WS: np.ndarray, n_WS: np.ndarray, gripper: GripperModel, params: HandoverGraspParams
) -> tuple[np.ndarray, np.ndarray]:
    """Returns the candidates' poses: Algorithm 1's frames, each point at the right pad.

    Args:
        p_WS: Sampled object points, shape (K, 3).
        n_WS: Their outward unit normals, shape (K, 3).
        gripper: The receiver's gripper model.
        params: Approach axes and finger clearance.

    Returns:
        (R_WG, p_WG): shapes (K, 3, 3) and (K, 3).
    """
    R_WG = candidate_frames(n_WS, params.approach_W, params.fallback_W, params.degenerate_tol)
    center = gripper.pad_center_G
    p_GS = np.array([gripper.closing_G[1, 0] - params.finger_clearance, center[1], center[2]])
    return R_WG, p_WS - R_WG @ p_GS


def cost_terms(
    R_WG: np.ndarray, n_W: np.ndarray, R_WG_giver: RotationMatrix | np.ndarray, approach_W: Sequence[float]
) -> np.ndarray:
    """Returns Eq. 1's unweighted terms (``TERMS``) of gripper rotations.

    Args:
        R_WG: Rotations, shape (K, 3, 3).
        n_W: The sampled points' normals N_p, shape (K, 3).
        R_WG_giver: The giver gripper's rotation.
        approach_W: a (the paper's [1, 0, 0]).

    Returns:
        Shape (K, 3): a . G_y, (N_p . G_x)^2, (G_x . G_x^GIVER)^2.
    """
    R_giver = R_WG_giver.matrix() if isinstance(R_WG_giver, RotationMatrix) else np.asarray(R_WG_giver)
    a = _unit(np.asarray(approach_W, dtype=float))
    Gx, Gy = R_WG[:, :, 0], R_WG[:, :, 1]
    return np.stack([Gy @ a, np.sum(n_W * Gx, axis=1) ** 2, (Gx @ R_giver[:, 0]) ** 2], axis=1)


def handover_cost(
    R_WG: np.ndarray, n_W: np.ndarray, R_WG_giver: RotationMatrix | np.ndarray, params: HandoverGraspParams
) -> np.ndarray:
    """Returns Eq. 1, C = -W1 a.G_y - W2 (N_p.G_x)^2 + W3 (G_x.G_x^GIVER)^2, shape (K,)."""
    return cost_terms(R_WG, n_W, R_WG_giver, params.approach_W) @ params.signed_weights()


# ---------------------------------------------------------------------------------------------
# Feasibility


def box_samples(boxes_G: np.ndarray) -> np.ndarray:
    """Returns a 3 x 3 x 3 grid (corners, edge and face centres, centre) of each box, shape (27 B, 3)."""
    t = np.array(np.meshgrid(*[[0.0, 0.5, 1.0]] * 3, indexing="ij")).reshape(3, -1).T
    return (boxes_G[:, None, 0] + t[None] * (boxes_G[:, None, 1] - boxes_G[:, None, 0])).reshape(-1, 3)


@functools.lru_cache(maxsize=8)
def _box_samples_of(data: bytes, shape: tuple[int, ...]) -> np.ndarray:
    """``box_samples`` of boxes given as bytes: a gripper has few shapes, each is sampled once."""
    samples = box_samples(np.frombuffer(data).reshape(shape))
    samples.flags.writeable = False
    return samples


@dc.dataclass(frozen=True)
class Hull:
    """A convex hull as facets n . p + d <= 0 (inside), with its vertices' bounding box.

    Attributes:
        normals: Outward unit facet normals, shape (F, 3).
        offsets: d per facet, shape (F,).
        center: The bounding box's centre, shape (3,).
        half: Its half sizes, shape (3,).
    """

    normals: np.ndarray
    offsets: np.ndarray
    center: np.ndarray
    half: np.ndarray


def mirrored(p_WP: np.ndarray, X_WG_giver: RigidTransform) -> np.ndarray:
    """Returns points mirrored across the giver's closing mid-plane (the plane x = 0 of G).

    Parallel jaws centre what they hold between the pads, so the object's far side (which no
    camera of the zone sees) is about the mirror image of its near side.
    """
    Gx = X_WG_giver.rotation().matrix()[:, 0]
    return p_WP - 2.0 * ((p_WP - X_WG_giver.translation()) @ Gx)[:, None] * Gx


def object_hull(p_WP: np.ndarray) -> Hull | None:
    """Returns the convex hull of points, or None if they are too few or flat (no volume)."""
    if len(p_WP) < 4:
        return None
    try:
        hull = ConvexHull(p_WP)
    except QhullError:  # coplanar or collinear points
        return None
    lower, upper = p_WP[hull.vertices].min(axis=0), p_WP[hull.vertices].max(axis=0)
    return Hull(hull.equations[:, :3], hull.equations[:, 3], 0.5 * (lower + upper), 0.5 * (upper - lower))


def reaches_into_hull(
    R_WG: np.ndarray, p_WG: np.ndarray, gripper: GripperModel, hull: Hull | None, margin: float
) -> np.ndarray:
    """Returns which poses put a gripper box sample point ``margin`` deep inside a convex hull.

    Args:
        R_WG: Rotations, shape (M, 3, 3).
        p_WG: Positions, shape (M, 3).
        gripper: The gripper model (its palm and finger boxes are sampled, ``box_samples``).
        hull: The hull (``object_hull``), or None (nothing is inside).
        margin: Depth (m).

    Returns:
        Mask, shape (M,).
    """
    inside = np.zeros(len(p_WG), dtype=bool)
    if hull is None:
        return inside
    boxes = np.ascontiguousarray(gripper.boxes_G, dtype=float)
    p_WQ = p_WG[:, None] + rotated(R_WG, _box_samples_of(boxes.tobytes(), boxes.shape))  # (M, S, 3)
    # Only samples within the hull's vertices' bounding box can be inside: test those alone
    # (the box axis by axis: numpy's all() over an axis of three is slower than two ands).
    in_box = np.abs(p_WQ[..., 0] - hull.center[0]) <= hull.half[0]
    for axis in (1, 2):
        in_box &= np.abs(p_WQ[..., axis] - hull.center[axis]) <= hull.half[axis]
    m, s = nonzero_pairs(in_box)
    signed = p_WQ[m, s] @ hull.normals.T + hull.offsets  # (Q, F)
    inside[m[signed.max(axis=1) < -margin]] = True
    return inside


def check_handover_candidates(
    R_WG: np.ndarray,
    p_WG: np.ndarray,
    p_W_object: np.ndarray,
    p_W_giver: np.ndarray,
    X_WG_giver: RigidTransform,
    giver: Sequence[Box],
    gripper: GripperModel,
    params: HandoverGraspParams,
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Checks candidate poses: Algorithm 1's Collision and IsBetweenFingers, and the extra checks.

    Args:
        R_WG: Rotations, shape (M, 3, 3).
        p_WG: Positions, shape (M, 3).
        p_W_object: The object's points, shape (N, 3).
        p_W_giver: The giver gripper's points, shape (L, 3).
        X_WG_giver: The giver gripper's pose (its closing mid-plane mirrors the object's points
            for the hull, ``mirror_hull``).
        giver: The giver gripper's boxes, posed (``gripper_boxes``).
        gripper: The receiver's model (fingers at full opening).
        params: Settings.

    Returns:
        (rejections, closing): {``REJECTIONS`` name: mask (M,)}: collision (the swept gripper
        touches a point), between_fingers (a giver point lies between the open pads),
        few_points (fewer than ``min_points`` object points between the pads), scene (a giver
        box or the floor), object_hull (a box reaches into the object's hull); and which
        object points lie between the pads, shape (M, N).
    """
    checks = CloudChecks(np.concatenate([p_W_object, p_W_giver]), gripper, params.grasp_params())
    return _checked(R_WG, p_WG, len(p_W_object), checks, giver, params, handover_hull(p_W_object, X_WG_giver, params))


def handover_hull(p_W_object: np.ndarray, X_WG_giver: RigidTransform, params: HandoverGraspParams) -> Hull | None:
    """Returns the hull the candidates must keep out of (``check_hull``, ``mirror_hull``), or None."""
    return _hull_of(p_W_object, mirrored(p_W_object, X_WG_giver) if params.mirror_hull else None, params)


def _hull_of(p_W_object: np.ndarray, p_W_mirror: np.ndarray | None, params: HandoverGraspParams) -> Hull | None:
    """``handover_hull`` with the mirror images given (None: the object's points alone)."""
    if not params.check_hull:
        return None
    return object_hull(p_W_object if p_W_mirror is None else np.concatenate([p_W_object, p_W_mirror]))


def _checked(
    R_WG: np.ndarray, p_WG: np.ndarray, n: int, checks: CloudChecks, giver: Sequence[Box],
    params: HandoverGraspParams, hull: Hull | None,
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """``check_handover_candidates`` on the cloud checks of the object's ``n`` points followed by
    the giver's, with the object's hull given (``handover_hull``)."""
    grasp_params, gripper = checks.params, checks.gripper
    collide, closing = checks.masks(R_WG, p_WG)
    obstacles = list(giver) if params.avoid_giver_boxes else []
    rejections = {
        "collision": collide,
        "between_fingers": closing[:, n:].any(axis=1),
        "few_points": np.count_nonzero(closing[:, :n], axis=1) < params.min_points,
        "scene": ~scene_free(R_WG, p_WG, gripper, grasp_params, obstacles, params.floor_z),
        "object_hull": reaches_into_hull(R_WG, p_WG, gripper, hull, params.hull_margin),
    }
    return rejections, closing[:, :n]


def pad_offsets(
    R_WG: np.ndarray, p_WG: np.ndarray, closing: np.ndarray, p_WP: np.ndarray, gripper: GripperModel
) -> np.ndarray:
    """Returns how far the centroid of the points between the pads is from the pads' centre,
    in the pads' plane (along G_y and G_z): small when the pads sit fully on the object.

    Args:
        R_WG: Rotations, shape (M, 3, 3).
        p_WG: Positions, shape (M, 3).
        closing: Which points lie between the pads, shape (M, N).
        p_WP: The points, shape (N, 3).
        gripper: The gripper model.

    Returns:
        Distances (m), shape (M,); inf where no point lies between the pads.
    """
    count = np.count_nonzero(closing, axis=1)
    centroid = (closing.astype(float) @ p_WP) / np.maximum(count, 1)[:, None]
    offset = centroid - p_WG - R_WG @ gripper.pad_center_G
    in_plane = np.einsum("mi,mij->mj", offset, R_WG[:, :, 1:])
    return np.where(count > 0, np.linalg.norm(in_plane, axis=1), np.inf)


def pad_gaps(R_WG: np.ndarray, p_WG: np.ndarray, closing: np.ndarray, p_WP: np.ndarray,
             gripper: GripperModel, pairs: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Returns how far short of the pads' ends, along the approach G_y, the points between them
    stop: the larger of the gaps at the back (palm side) and at the front (fingertips).

    Args:
        R_WG: Rotations, shape (M, 3, 3).
        p_WG: Positions, shape (M, 3).
        closing: Which points lie between the pads, shape (M, N).
        p_WP: The points, shape (N, 3).
        gripper: The gripper model (its ``closing_G`` spans the pads along y).
        pairs: ``nonzero_pairs(closing)``, where the caller has it already.

    Returns:
        Gaps (m), shape (M,); the pads' length where no point lies between them.
    """
    lowest, highest = closing_extent(R_WG[:, :, [1, 0, 2]], p_WG, closing, p_WP, pairs)  # along G_y
    back, front = gripper.closing_G[:, 1]
    gaps = np.maximum(lowest - back, front - highest)
    return np.where(np.isfinite(lowest), gaps, front - back)  # lowest is inf where no point is between


def levers(R_WG: np.ndarray, p_WG: np.ndarray, p_WC: np.ndarray, gripper: GripperModel) -> np.ndarray:
    """Returns each candidate's lever: how far its grip lets the object turn once the giver lets go.

    Two parts, combined as a hypotenuse. The weight's arm: the horizontal distance from the pads'
    centre to the object's centre (the torque of gravity about the pads is the weight times it).
    The tip height: how far the centre stands *above* the line through the pads' centre along
    their normal G_x. Held below its centre the object is an inverted pendulum about that line;
    once the giver opens it swings over until it hangs, and slides out on the way, whatever the
    grip force. A centre below the pads hangs: no tip height.

    Args:
        R_WG: Rotations, shape (M, 3, 3).
        p_WG: Positions, shape (M, 3).
        p_WC: The object's estimated centre (``object_center``).
        gripper: The gripper model.

    Returns:
        Distances (m), shape (M,).
    """
    r = np.asarray(p_WC, float) - (p_WG + R_WG @ gripper.pad_center_G)
    normal = R_WG[:, :, 0]
    across = r - np.einsum("mi,mi->m", r, normal)[:, None] * normal  # r perpendicular to G_x
    return np.hypot(np.hypot(r[:, 0], r[:, 1]), np.maximum(across[:, 2], 0.0))


def widths(R_WG: np.ndarray, closing: np.ndarray, p_WP: np.ndarray,
           pairs: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Returns the extent along each candidate's closing axis G_x of the points between its pads.

    Args:
        R_WG: Rotations, shape (M, 3, 3).
        closing: Which points lie between the pads, shape (M, N).
        p_WP: The points, shape (N, 3).
        pairs: ``nonzero_pairs(closing)``, where the caller has it already.

    Returns:
        Widths (m), shape (M,); 0 where no point lies between the pads.
    """
    lower, upper = closing_extent(R_WG, np.zeros((len(R_WG), 3)), closing, p_WP, pairs)
    return np.where(np.isfinite(lower), upper - lower, 0.0)  # lower is inf where no point is between


def lever_limits(width: np.ndarray, params: HandoverGraspParams) -> np.ndarray:
    """Returns each candidate's longest allowed lever (m): ``max_lever``, or ``max_unseen_lever``
    where the points between its pads span less than ``min_seen_width`` (the far side unseen).

    Args:
        width: ``widths`` per candidate, shape (M,).
        params: The settings.
    """
    seen = np.inf if params.max_lever is None else params.max_lever
    unseen = seen if params.max_unseen_lever is None else min(seen, params.max_unseen_lever)
    return np.where(np.asarray(width) < params.min_seen_width, unseen, seen)


def face_shares(p_WS: np.ndarray, n_WS: np.ndarray, p_WO: np.ndarray, n_WO: np.ndarray, radius: float,
                angle: float) -> np.ndarray:
    """Returns, for each sampled point, the share of the object points within ``radius`` of it whose
    normals lie within ``angle`` of its normal: 1 in the middle of a face, less near an edge.

    Args:
        p_WS: Sampled points, shape (K, 3).
        n_WS: Their unit normals, shape (K, 3).
        p_WO: The object's points, shape (N, 3).
        n_WO: Their unit normals, shape (N, 3).
        radius: Neighbourhood radius (m).
        angle: Largest angle between normals on one face (rad).

    Returns:
        Shares in [0, 1], shape (K,) (1 for a point with no neighbours but itself).
    """
    # Two KD-trees find the pairs within the radius (and a hair beyond) as arrays, with no Python
    # list per point; each is decided by the distance np.linalg.norm gives it, which is the same
    # for a pair alone as in the full array.
    pairs = cKDTree(p_WS).sparse_distance_matrix(cKDTree(p_WO), radius + 1e-6, output_type="ndarray")
    k, n = pairs["i"].astype(np.intp), pairs["j"].astype(np.intp)
    near = np.linalg.norm(p_WS[k] - p_WO[n], axis=1) <= radius
    k, n = k[near], n[near]
    alike = (n_WS @ n_WO.T)[k, n] >= np.cos(angle)
    count = np.bincount(k, minlength=len(p_WS))
    same = np.bincount(k[alike], minlength=len(p_WS))
    return np.where(count > 0, same / np.maximum(count, 1), 1.0)


def centered_positions(R_WG: np.ndarray, p_WG: np.ndarray, closing: np.ndarray, p_WO: np.ndarray,
                       min_width: float) -> tuple[np.ndarray, np.ndarray]:
    """Returns candidate positions moved along G_x to centre the object points between the pads.

    Args:
        R_WG: Candidate rotations, shape (K, 3, 3).
        p_WG: Their positions, shape (K, 3).
        closing: Which object points lie between each candidate's pads, shape (K, N).
        p_WO: The object points, shape (N, 3).
        min_width: Only candidates whose points span at least this along G_x move (m): where
            only the sampled face was seen, the object's far side is a guess.

    Returns:
        (p_WC, moved): the positions, shape (K, 3), and which moved, shape (K,).
    """
    lo, hi = closing_extent(R_WG, p_WG, closing, p_WO)
    moved = np.isfinite(lo) & (hi - lo >= min_width)
    shift = np.where(moved, 0.5 * (lo + hi), 0.0)
    return p_WG + shift[:, None] * R_WG[:, :, 0], moved


def object_center(p_WO: np.ndarray, X_WG_giver: RigidTransform) -> np.ndarray:
    """Returns the centre of the bounding box of the object's points and their mirror images
    across the giver's closing mid-plane (``mirrored``): an estimate of its centre of mass."""
    return _center_of(p_WO, mirrored(p_WO, X_WG_giver))


def _center_of(p_WO: np.ndarray, p_W_mirror: np.ndarray) -> np.ndarray:
    """``object_center`` with the mirror images given."""
    lower = np.minimum(p_WO.min(axis=0), p_W_mirror.min(axis=0))
    upper = np.maximum(p_WO.max(axis=0), p_W_mirror.max(axis=0))
    return 0.5 * (lower + upper)


def rank(costs: np.ndarray, tie_break: np.ndarray, tie_tol: float) -> np.ndarray:
    """Returns the feasible candidates' indices, best first.

    By cost; costs in the same ``tie_tol``-wide bucket (counted from the least) are equal, and
    among them the least ``tie_break`` goes first. ``tie_tol`` = 0: by cost alone (stable).

    Args:
        costs: Eq. 1 per candidate, inf where infeasible.
        tie_break: Per candidate (``pad_offsets`` + ``levers``).
        tie_tol: Bucket width of equal costs.
    """
    feasible = np.flatnonzero(np.isfinite(costs))
    if len(feasible) == 0 or tie_tol <= 0:
        return feasible[np.argsort(costs[feasible], kind="stable")]
    bucket = np.floor((costs[feasible] - costs[feasible].min()) / tie_tol)
    return feasible[np.lexsort((tie_break[feasible], bucket))]


# ---------------------------------------------------------------------------------------------
# Algorithm 1


def select_handover_grasp(
    cloud: PointCloud,
    X_WG_giver: RigidTransform,
    giver_opening: float,
    rng: np.random.Generator,
    params: HandoverGraspParams = HandoverGraspParams(),
    gripper: GripperModel | None = None,
    giver_gripper: Callable[[float], GripperModel] = wsg_gripper_model,
) -> HandoverGraspResult:
    """Selects the receiver's grasp on the object the giver holds (Algorithm 1, Eq. 1).

    Splits the cloud (``split_cloud``'s mask), samples candidates, rejects the infeasible ones
    (``check_handover_candidates``, then ``_hold_rejections``), centres the others between the
    pads if ``params.center``, and scores the feasible ones by Eq. 1.

    Args:
        cloud: World-frame cloud of the hand-over zone with outward normals (``region_cloud``).
        X_WG_giver: The giver gripper's pose.
        giver_opening: Its finger opening (m).
        rng: Random generator (the same seed gives the same grasp).
        params: Weights and settings.
        gripper: The receiver's model (default: ``open_gripper()``, fingers as open as commanded).
        giver_gripper: Builds the giver's model from one finger's travel.

    Returns:
        The cheapest feasible candidate (ties: ``rank``), or ``HandoverGraspResult.none(reason)``.
    """
    gripper = gripper or open_gripper()
    on_giver = giver_mask(cloud.xyzs().T, X_WG_giver, giver_opening, giver_gripper, params.split_margin)
    p_WO, n_WO = _cloud_arrays(cloud, ~on_giver)
    p_WL = cloud.xyzs().T[on_giver].astype(float)
    sizes = dict(num_object_points=len(p_WO), num_gripper_points=len(p_WL))
    if len(p_WO) == 0 or params.num_candidates <= 0:
        return HandoverGraspResult.none("the object's cloud is empty (no points with normals)", **sizes)
    index = rng.integers(len(p_WO), size=params.num_candidates)
    p_WS, n_WS = p_WO[index], n_WO[index]
    R_WG, p_WG = candidate_poses(p_WS, n_WS, gripper, params)
    giver = gripper_boxes(X_WG_giver, giver_gripper(0.5 * float(giver_opening)))
    p_W_mirror = mirrored(p_WO, X_WG_giver)  # the object's unseen far side (the hull, the centre)
    hull = _hull_of(p_WO, p_W_mirror if params.mirror_hull else None, params)
    checks = CloudChecks(np.concatenate([p_WO, p_WL]), gripper, params.grasp_params())  # object points first
    rejections, closing = _checked(R_WG, p_WG, len(p_WO), checks, giver, params, hull)
    if params.center:
        _center_feasible(R_WG, p_WG, closing, rejections, p_WO, checks, hull, giver, params)
    offsets, lever, width = _hold_rejections(R_WG, p_WG, closing, rejections, p_WS, n_WS, p_WO, n_WO,
                                             _center_of(p_WO, p_W_mirror), gripper, params)
    return _scored(R_WG, p_WG, p_WS, n_WS, rejections, offsets, lever, width, X_WG_giver, params, sizes)


def _center_feasible(
    R_WG: np.ndarray, p_WG: np.ndarray, closing: np.ndarray, rejections: dict[str, np.ndarray],
    p_WO: np.ndarray, checks: CloudChecks, hull: Hull | None, giver: list[Box], params: HandoverGraspParams,
) -> None:
    """Moves each candidate to centre the points between its pads, where the moved pose is feasible.

    Only the candidates ``centered_positions`` moves are checked again (those of
    ``check_handover_candidates``, the scene and the hull first, and a pose fails at its first
    failed check); ``p_WG``, ``closing`` and ``rejections`` are updated in place for those whose
    centred pose passes every check.
    """
    p_WC, moved = centered_positions(R_WG, p_WG, closing, p_WO, params.min_seen_width)
    m = np.flatnonzero(moved)
    grasp_params, gripper = checks.params, checks.gripper
    obstacles = list(giver) if params.avoid_giver_boxes else []
    m = m[scene_free(R_WG[m], p_WC[m], gripper, grasp_params, obstacles, params.floor_z)]
    m = m[~reaches_into_hull(R_WG[m], p_WC[m], gripper, hull, params.hull_margin)]
    collide, between = checks.masks(R_WG[m], p_WC[m])  # no sample first: about 2 in 60 collide here
    n = len(p_WO)
    ok = ~collide & ~between[:, n:].any(axis=1) & (np.count_nonzero(between[:, :n], axis=1) >= params.min_points)
    keep = m[ok]
    p_WG[keep], closing[keep] = p_WC[keep], between[ok, :n]
    for mask in rejections.values():
        mask[keep] = False


def _hold_rejections(
    R_WG: np.ndarray, p_WG: np.ndarray, closing: np.ndarray, rejections: dict[str, np.ndarray],
    p_WS: np.ndarray, n_WS: np.ndarray, p_WO: np.ndarray, n_WO: np.ndarray,
    p_WC: np.ndarray, gripper: GripperModel, params: HandoverGraspParams,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Adds the checks of how the pads would hold the object: "lever", "shallow" and "edge".

    ``p_WC`` is the object's estimated centre (``object_center``).

    Edge candidates are rejected only while some candidate passes every other check: they are a
    last resort.

    Returns:
        (pad offsets, levers, widths) of every candidate (``pad_offsets``, ``levers``, ``widths``).
    """
    offsets = pad_offsets(R_WG, p_WG, closing, p_WO, gripper)
    lever = levers(R_WG, p_WG, p_WC, gripper)
    pairs = nonzero_pairs(closing)  # (candidate, object point) between its pads, for both extents
    width = widths(R_WG, closing, p_WO, pairs)
    rejections["lever"] = lever > lever_limits(width, params)
    gaps = pad_gaps(R_WG, p_WG, closing, p_WO, gripper, pairs)
    rejections["shallow"] = gaps > (np.inf if params.max_pad_gap is None else params.max_pad_gap)
    edge = face_shares(p_WS, n_WS, p_WO, n_WO, params.face_radius, params.face_angle) < params.min_face_share
    others = ~np.any(list(rejections.values()), axis=0)
    rejections["edge"] = edge if (others & ~edge).any() else np.zeros_like(edge)
    return offsets, lever, width


def _scored(
    R_WG: np.ndarray, p_WG: np.ndarray, p_WS: np.ndarray, n_WS: np.ndarray, rejections: dict[str, np.ndarray],
    offsets: np.ndarray, lever: np.ndarray, width: np.ndarray, X_WG_giver: RigidTransform,
    params: HandoverGraspParams, sizes: dict[str, int],
) -> HandoverGraspResult:
    """Scores the feasible candidates by Eq. 1 and returns the first in ``rank`` order, or why none is feasible."""
    feasible = ~np.any(list(rejections.values()), axis=0)
    terms = cost_terms(R_WG, n_WS, X_WG_giver.rotation(), params.approach_W)
    costs = np.where(feasible, terms @ params.signed_weights(), np.inf)
    X = np.zeros((len(p_WG), 4, 4))
    X[:, :3, :3], X[:, :3, 3], X[:, 3, 3] = R_WG, p_WG, 1.0
    fields = dict(
        num_candidates=params.num_candidates,
        num_feasible=int(feasible.sum()),
        candidate_X_WG=X,
        candidate_costs=costs,
        candidate_terms={name: terms[:, i] for i, name in enumerate(TERMS)},
        candidate_rejections=rejections,
        candidate_points=p_WS,
        candidate_normals=n_WS,
        candidate_offsets=offsets,
        candidate_levers=lever,
        candidate_widths=width,
        candidate_order=rank(costs, offsets + lever, params.tie_tol),
        **sizes,
    )
    if not feasible.any():
        counts = ", ".join(f"{name} {int(mask.sum())}" for name, mask in rejections.items())
        return HandoverGraspResult.none(f"all {params.num_candidates} candidates are infeasible ({counts})", **fields)
    best = int(fields["candidate_order"][0])
    return HandoverGraspResult(
        found=True,
        X_WG=RigidTransform(RotationMatrix(R_WG[best]), p_WG[best]),
        cost=float(costs[best]),
        terms={name: float(terms[best, i]) for i, name in enumerate(TERMS)},
        index=best,
        **fields,
    )


def receiver_axes(p_W_receiver: np.ndarray, p_W_object: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Returns (approach_W, fallback_W) for a receiver standing at ``p_W_receiver``.

    The paper's a = [1, 0, 0], signed so that the approach G_y points from the receiver toward
    the object along world x; the fallback is world y, signed the same way (for the arms side
    by side along y of the ``handover`` scenario: toward the giver).

    Args:
        p_W_receiver: Where the receiver stands (e.g. its base).
        p_W_object: The object (e.g. the hand-over zone's centre).
    """
    d = np.asarray(p_W_object, dtype=float) - np.asarray(p_W_receiver, dtype=float)
    return np.array([np.sign(d[0]) or 1.0, 0.0, 0.0]), np.array([0.0, np.sign(d[1]) or 1.0, 0.0])


DEFAULT_PADS_OFFSET = (0.0, 0.08, -0.02)
"""Where the giver's pads' centre stands at the hand-over, from the zone's centre (m): along
world x, along world y toward the giver's side, and up. Pointing straight down, the giver
reaches there with its elbow bent (joint 4 at about -0.8 rad in the handover scenario), the
receiver below and in front of it. Further out the giver's arm is nearly straight and has little
room to back away after it lets go; nearer, the receiver's own arm is cramped below the giver."""


def handover_pads_point(p_WZ: np.ndarray, p_WB_giver: np.ndarray, offset: Sequence[float] = DEFAULT_PADS_OFFSET) -> np.ndarray:
    """Returns where the giver's pads' centre stands at the hand-over (``DEFAULT_PADS_OFFSET``).

    Args:
        p_WZ: The zone's centre.
        p_WB_giver: The giver's base (the y offset points toward its side).
        offset: (x, y toward the giver, z) from the zone's centre (m).
    """
    side = np.sign(p_WB_giver[1] - p_WZ[1]) or 1.0
    return np.asarray(p_WZ, float) + np.array([offset[0], side * offset[1], offset[2]])


def giver_handover_pose(p_W_pads: np.ndarray, approach_W: np.ndarray) -> RigidTransform:
    """Returns the agreed pose of the giver's gripper at the hand-over: pointing straight down.

    The giver keeps the object as it picked it, from above, so the object hangs below its pads
    and its weight pulls along the fingers. Tilting the gripper horizontal would turn the part
    of the object below the pads into a lever about the pads' normal, which the pads' friction
    cannot hold for the heavier objects.
    G_z, the fingers' width, points along the receiver's approach a, so the giver closes across
    a and the receiver, coming along a, finds the object's faces below and beside the giver's
    fingers free.

    Args:
        p_W_pads: Where the giver's pads' centre stands (world).
        approach_W: The receiver's approach a (world; its horizontal part is used).

    Returns:
        X_WG: G_y = -z (down), G_z = a, G_x = G_y x G_z.
    """
    Gy = np.array([0.0, 0.0, -1.0])
    Gz = _unit(np.array([approach_W[0], approach_W[1], 0.0]))
    R_WG = RotationMatrix(np.column_stack([np.cross(Gy, Gz), Gy, Gz]))
    pad_center_G = wsg_gripper_model(0.0).pad_center_G
    return RigidTransform(R_WG, np.asarray(p_W_pads, float) - R_WG.multiply(pad_center_G))

"""Antipodal grasp selection on a point cloud with normals (Robotic Manipulation, ch. 5).

A candidate starts from a random cloud point S with outward normal n_W: the gripper's
closing axis G_x is set along -n_W (S at the left finger pad) or +n_W (S at the right pad),
its approach axis G_y as close as possible to a preferred approach direction, and roll angles
about G_x are tried, smallest first. A pose is rejected if the gripper (palm and fingers at
full opening, swept back along -G_y over the approach) touches a cloud point, a scene box or
the floor, or if too few points lie between the finger pads. Each candidate keeps its first
feasible roll, is shifted along G_x to centre the points between the pads (if still
feasible), and is scored by

    cost = w_antipodal * (1 - mean (n_G . G_x)^2 between the fingers)
         + w_orientation * (1 - G_y . approach_W) / 2
         + w_preference * |z_centre - z_target| / (height / 2)   (``prefer``; 0 if None)
         + w_centering * |centroid between the fingers - pad centre| / (opening / 2)
         + w_balance * (distance of the nearby points' centroid from the closing axis) / 5 cm
         + w_lever * |(c_W - p_WC) . (G_x x z_W)| / 5 cm

(balance: the centroid of the cloud points within ``object_radius`` of the grasp centre, or of
those in the preferred half with ``prefer``. lever: the arm gravity's torque about the closing
axis acts through, c_W the object's estimated centre of mass (``extent_center`` of the
target's points within ``object_radius``): the horizontal offset of that centre from the
closing axis, perpendicular to it; a vertical offset tips nothing. Lifted, an object held
off its centre of mass turns in the pads, whose point contacts give little torsional friction.)

and the cheapest wins. With ``GraspParams.extent`` set, further candidates take their closing
axis from the object's own horizontal extent instead of a normal (``extent_candidates``): beside
a wall or the fence, where every face normal puts a finger or the housing into the wall, they
close along the wall with the housing beside it. Everything is batched with numpy over candidates. The cloud check
(``CloudChecks``) tries a sample of the cloud first, since a colliding pose touches many points,
and for the poses the sample clears only the points in the cells of a grid of the cloud that
the gripper's boxes reach (about one pair (pose, point) in twelve); the points are expressed in
the gripper frames in float32, and each test decides exactly as on every point in every frame
at once (``points_in_gripper_frames``).

    result = select_grasp(cloud, np.random.default_rng(0), obstacles=boxes)
    if result.found: X_WG = result.X_WG

The gripper frame G is the WSG ``body`` frame: fingers close along G_x (left finger at -x),
the approach is +G_y, an object held between the pads sits at about y = +0.108.
"""

from __future__ import annotations

import dataclasses as dc
import functools
from collections.abc import Callable, Sequence

import numpy as np
from scipy.spatial import cKDTree
from pydrake.geometry import Box as BoxShape
from pydrake.geometry import SceneGraphInspector, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.perception import PointCloud
from pydrake.systems.framework import DiagramBuilder

from bimanual.station.models import BUNDLED_MODELS, make_parser
from bimanual.station.geometry import Box
from bimanual.skills.perception import points_in_boxes, subset
from bimanual.station.builder import WSG_BODY
from bimanual.skills.trajectories import WSG_OPEN

COST_TERMS = ("antipodal", "orientation", "preference", "centering", "balance", "lever")
BALANCE_SCALE = 0.05
"""Distance (m) of the object's centroid (or the lever of its centre of mass) from the closing axis
that costs as much as a 90 degree misalignment of the normals."""
NO_ROOM = "no candidate is collision-free with enough points between the fingers"
"""``select_grasp``'s reason when no candidate leaves room for the fingers (``bin_picking`` then may
drag the object off a wall, ``off_wall``)."""
PAD_INSIDE = "every collision-free candidate puts a pad under the object's surface, inside it"
"""``select_grasp``'s reason when every candidate left has a pad behind the surface nearest it (``pads_outside``)."""
PREFERENCES = {None: None, "upper_half": 0.75, "lower_half": 0.25, "middle": 0.5}
"""``prefer`` values: the target height of the grasp centre as a fraction of the object's."""


@dc.dataclass(frozen=True)
class GripperModel:
    """The gripper's shape for candidate checks, as boxes axis-aligned in the gripper frame G.

    Attributes:
        boxes_G: Collision boxes (palm, each finger with its pad) at the model's opening,
            as [lower corner, upper corner] in G, shape (B, 2, 3).
        closing_G: The box swept by the pads as they close, [lower, upper] in G.
    """

    boxes_G: np.ndarray
    closing_G: np.ndarray

    @property
    def pad_center_G(self) -> np.ndarray:
        """The centre of the closing box: where a grasped object's centre sits."""
        return self.closing_G.mean(axis=0)

    @property
    def opening(self) -> float:
        """The distance between the pads (m)."""
        return float(self.closing_G[1, 0] - self.closing_G[0, 0])

    def swept(self, distance: float) -> np.ndarray:
        """Returns ``boxes_G`` stretched back along -G_y by ``distance`` (the approach)."""
        boxes = self.boxes_G.copy()
        boxes[:, 0, 1] -= distance
        return boxes


@dc.dataclass(frozen=True)
class ExtentParams:
    """Candidates placed on the object's horizontal extent (``extent_candidates``), for objects
    beside bin walls and the fence.

    A sampled point's normal gives closing axes square to one of the object's faces. Beside a
    wall that face is not square to, each of them puts a finger, or the gripper's long housing
    (which lies along the closing axis), into the wall, and the axis that fits, along the wall, is
    never sampled. These candidates take the closing axis G_x, horizontal, from the object's
    principal axes in the floor plane, from the faces of the walls near it (the housing along
    the wall), and from an even fan of yaws between; they put the pads' centre over the middle of
    the object's extent at its top, and slide it along G_x and across it, away from a wall.

    Attributes:
        yaws: Closing axes evenly spaced over half a turn, besides the principal axes and walls.
        along: Offsets of the pads' centre along G_x from the extent's middle (m): where a wall
            or a neighbour leaves one finger no room, the object still fits between the pads.
        across: Slides of the pads' centre across G_x, horizontal (m): the housing away from a wall.
        wall_reach: A scene box whose nearest vertical face lies within this distance (m) of the
            object's centre adds the directions along that face.
        fit_walls: Also slide the pads' centre along G_x to where the gripper just clears each
            near wall the closing axis runs into (``wall_offsets``): an object standing a finger's
            width from a wall fits between the pads there, and the fixed ``along`` steps miss it.
        fit_gap: How far (m) beyond ``GraspParams.scene_margin`` the fitted gripper keeps from the wall.
    """

    yaws: int = 6
    along: tuple[float, ...] = (0.0, 0.02, -0.02)
    across: tuple[float, ...] = (0.0, 0.015, -0.015)
    wall_reach: float = 0.12
    fit_walls: bool = True
    fit_gap: float = 0.002


@dc.dataclass(frozen=True)
class GraspParams:
    """Settings of the candidate search and the cost weights.

    Attributes:
        num_rolls: Roll angles tried about G_x per sampled point.
        max_roll: The rolls span [-max_roll, max_roll] about the preferred approach (rad).
        finger_clearance: Gap between the sampled point and its pad at placement (m).
        slides: Further placements tried, in order, when none of a point's rolls is feasible:
            the gripper slid this far (m) along G_x towards the point's face, so the point sits
            deeper between the pads and the housing moves off a bin wall beyond the object's
            far side. ``(0.0,)`` places the point at its pad only.
        min_points: Fewest cloud points between the pads for a feasible grasp.
        approach_distance: How far back along -G_y the gripper's path is checked (m).
        scene_margin: Clearance kept from scene boxes and the floor (m).
        deepen: Move feasible candidates along the approach so the pads sit ``grip_depth``
            beyond the object's nearest surface (``deepen_candidates``), by at most ``max_deepen``.
        grip_depth: How far (m) past the object's near surface the pads' centre goes.
        max_deepen: Largest such move (m).
        center: Shift each feasible candidate along G_x to centre the points between the
            pads (kept if still feasible).
        object_radius: Cloud points this close to a grasp centre (m) make up "the object" for
            the balance and lever terms (a neighbour merged into the target's segment farther
            away does not move its centre).
        w_antipodal, w_orientation, w_preference, w_centering, w_balance, w_lever: Cost weights
            (the lever replaces the balance by default: ``w_balance=0``).
        extent: Also try candidates on the object's horizontal extent (``ExtentParams``; None:
            sampled points' normals alone).
        pad_cover: A pad with a cloud point within this distance (m, horizontally) of its middle
            and above it lies under a surface, inside the object: such a pose is left out
            (``pads_outside``); None: no such check.
        max_tilt: The most (rad) a sampled point's closing axis turns from its normal toward square
            to the preferred approach (``tilted_toward_approach``): an approach leaning across the
            closing axis (the wrist away from the fence, a grasp closing across it) keeps up to this
            much of its lean instead of none; 0: the closing axis along the normal.
    """

    num_rolls: int = 7
    max_roll: float = np.pi / 3
    finger_clearance: float = 0.008
    slides: tuple[float, ...] = (0.0, 0.02, 0.04)
    min_points: int = 8
    approach_distance: float = 0.1
    scene_margin: float = 0.003
    center: bool = True
    deepen: bool = True
    grip_depth: float = 0.02
    max_deepen: float = 0.03
    w_antipodal: float = 1.0
    w_orientation: float = 1.0
    w_preference: float = 1.0
    w_centering: float = 1.0
    w_balance: float = 0.0
    w_lever: float = 1.0
    object_radius: float = 0.15
    extent: ExtentParams | None = None
    pad_cover: float | None = 0.006
    max_tilt: float = 0.0

    def weights(self) -> np.ndarray:
        """Returns the weights in ``COST_TERMS`` order."""
        return np.array([self.w_antipodal, self.w_orientation, self.w_preference, self.w_centering, self.w_balance,
                         self.w_lever])


@dc.dataclass
class GraspResult:
    """The chosen grasp, or why there is none.

    Attributes:
        found: Whether a feasible grasp was found.
        X_WG: The gripper pose (None when not found).
        cost: Its total cost (inf when not found).
        terms: Its cost terms, by name (``COST_TERMS``), unweighted.
        num_candidates: Sampled points.
        num_feasible: Sampled points with at least one feasible roll.
        width: Extent of the points between the pads along G_x (m): the object's width.
        reason: Why there is no grasp ("" when found).
        candidate_X_WG: The best feasible pose of every feasible candidate, shape (F, 4, 4).
        candidate_costs: Their costs, shape (F,).
        candidate_terms: Their unweighted cost terms, {name: shape (F,)}.
    """

    found: bool
    X_WG: RigidTransform | None = None
    cost: float = np.inf
    terms: dict[str, float] = dc.field(default_factory=dict)
    num_candidates: int = 0
    num_feasible: int = 0
    width: float = np.nan
    reason: str = ""
    candidate_X_WG: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 4, 4)))
    candidate_costs: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    candidate_terms: dict[str, np.ndarray] = dc.field(default_factory=dict)

    @classmethod
    def none(cls, reason: str, num_candidates: int = 0) -> GraspResult:
        """Returns a "no grasp" result."""
        return cls(found=False, reason=reason, num_candidates=num_candidates)


def touching_opening(width: float) -> float:
    """Returns the WSG's finger opening (right minus left finger joint, m) at which both pads
    touch an object ``width`` across (0 for anything thinner than the closed pads' gap)."""
    return max(0.0, float(width) - wsg_gripper_model(0.0).opening)


@functools.lru_cache(maxsize=4)
def wsg_gripper_model(finger_position: float = 0.055) -> GripperModel:
    """Builds the gripper's box model from the WSG 50 model file.

    Each body's collision geometries (boxes, and spheres as their bounding cubes) are
    expressed in the ``body`` frame with both fingers ``finger_position`` from closed, and
    merged into one box per body; the closing box spans the pads' inner faces.

    Args:
        finger_position: Each finger's joint travel from closed (m); 0.055 is fully open.

    Returns:
        The gripper model.
    """
    plant, scene_graph, wsg, context = _wsg_plant()
    plant.GetJointByName("left_finger_sliding_joint").set_translation(context, -finger_position)
    plant.GetJointByName("right_finger_sliding_joint").set_translation(context, finger_position)
    inspector = scene_graph.model_inspector()
    frame_G = plant.GetFrameByName(WSG_BODY, wsg)
    boxes, pads = [], []
    for index in plant.GetBodyIndices(wsg):
        body = plant.get_body(index)
        X_GB = plant.CalcRelativeTransform(context, frame_G, body.body_frame())
        bounds = [_geometry_bounds_G(inspector, g, X_GB) for g in plant.GetCollisionGeometriesForBody(body)]
        names = [inspector.GetName(g) for g in plant.GetCollisionGeometriesForBody(body)]
        boxes.append(_union(bounds))
        pads += [b for b, name in zip(bounds, names) if name.endswith("::pad")]
    return GripperModel(np.array(boxes), _closing_box(pads))


@functools.cache
def _wsg_plant() -> tuple:
    """Returns (plant, scene_graph, model instance, plant context) of the WSG 50 model alone.

    Parsed once: parsing is most of a model's cost, and each finger position only re-poses the
    context's two finger joints (what the plant computes from them does not depend on the past).
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    (wsg,) = make_parser(plant, canonical=False).AddModels(url=BUNDLED_MODELS["wsg50"])
    plant.Finalize()
    return plant, scene_graph, wsg, plant.CreateDefaultContext()


def _geometry_bounds_G(inspector: SceneGraphInspector, geometry_id, X_GB: RigidTransform) -> np.ndarray:
    """Returns the bounding box [lower, upper] in G of one box or sphere geometry."""
    shape = inspector.GetShape(geometry_id)
    if isinstance(shape, BoxShape):
        half = 0.5 * np.array(shape.size())
    elif isinstance(shape, Sphere):
        half = np.full(3, shape.radius())
    else:
        raise ValueError(f"gripper geometry {inspector.GetName(geometry_id)}: unsupported shape {shape}")
    X_GS = X_GB.multiply(inspector.GetPoseInFrame(geometry_id))
    corners = X_GS.multiply((_unit_corners() * half).T).T
    return np.array([corners.min(axis=0), corners.max(axis=0)])


def _unit_corners() -> np.ndarray:
    """Returns the 8 corners of the cube [-1, 1]^3, shape (8, 3)."""
    return np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)


def _union(bounds: Sequence[np.ndarray]) -> np.ndarray:
    """Returns the bounding box of several [lower, upper] boxes."""
    stacked = np.array(bounds)
    return np.array([stacked[:, 0].min(axis=0), stacked[:, 1].max(axis=0)])


def _closing_box(pads: Sequence[np.ndarray]) -> np.ndarray:
    """Returns the box between two pad boxes: inner faces in x, the pads' extent in y and z."""
    if len(pads) != 2:
        raise ValueError(f"expected two finger pads in the gripper model, found {len(pads)}")
    left, right = sorted(pads, key=lambda b: b[0, 0])
    lower = np.array([left[1, 0], max(left[0, 1], right[0, 1]), max(left[0, 2], right[0, 2])])
    upper = np.array([right[0, 0], min(left[1, 1], right[1, 1]), min(left[1, 2], right[1, 2])])
    return np.array([lower, upper])


def select_grasp(
    cloud: PointCloud,
    rng: np.random.Generator,
    num_candidates: int = 100,
    obstacles: Sequence[Box] = (),
    floor_z: float | None = 0.0,
    approach_W: Sequence[float] | None = (0.0, 0.0, -1.0),
    prefer: str | None = None,
    params: GraspParams = GraspParams(),
    gripper: GripperModel | None = None,
    target: PointCloud | None = None,
    body: PointCloud | None = None,
) -> GraspResult:
    """Selects an antipodal grasp on a cloud with normals.

    Args:
        cloud: World-frame cloud with outward unit normals (``region_cloud``), holding the
            object(s) to grasp and anything the gripper must not touch.
        rng: Random generator (the same seed gives the same grasp).
        num_candidates: Points to sample; each is tried at ``params.num_rolls`` rolls.
        obstacles: Scene boxes the gripper must stay clear of (``region_model_boxes``).
        floor_z: Height of the floor the gripper must stay above (None: no floor).
        approach_W: Preferred approach direction G_y in world (bin picks: straight down),
            or None for no preference.
        prefer: Which part of the object to grasp, a key of ``PREFERENCES``.
        params: Search settings and cost weights.
        gripper: The gripper's box model (default: the WSG 50 fully open).
        target: The object to grasp, when the cloud holds several (``segment_objects``):
            candidates are sampled on it and the preference, balance and lever terms use it; the
            whole ``cloud`` still counts for collisions. Default: the whole cloud.
        body: The whole object when ``target`` is the part the arm may take, for the lever term.

    Returns:
        The cheapest feasible grasp, or ``GraspResult.none(reason)``.
    """
    if prefer not in PREFERENCES:
        raise ValueError(f"prefer={prefer!r}; expected one of {list(PREFERENCES)}")
    gripper = gripper or wsg_gripper_model()
    p_WP, n_WP = _cloud_arrays(cloud)
    if len(p_WP) < params.min_points:
        return GraspResult.none(f"the cloud has {len(p_WP)} points with normals, fewer than {params.min_points}")
    p_WT, n_WT = (p_WP, n_WP) if target is None else _cloud_arrays(target)
    if len(p_WT) < params.min_points:
        return GraspResult.none(f"the target has {len(p_WT)} points with normals, fewer than {params.min_points}")
    a_W = None if approach_W is None else _unit(np.asarray(approach_W, dtype=float))
    R_WG, p_WG = sample_candidates(p_WT, n_WT, rng, num_candidates, gripper, params, a_W)
    checks = CloudChecks(p_WP, gripper, params)  # one grid of the cloud for every check below
    if params.extent is not None:
        R_WE, p_WE = extent_candidates(p_WT, gripper, params, a_W, obstacles)
        (R_WG, p_WG), num_candidates = _joined(R_WG, p_WG, R_WE, p_WE), num_candidates + len(p_WE)
    index, roll, closing = first_feasible_rolls(R_WG, p_WG, p_WP, gripper, params, obstacles, floor_z, checks)
    R, p = R_WG[index, roll], p_WG[index, roll]
    if len(p) == 0:
        return GraspResult.none(NO_ROOM, num_candidates)
    R, p, closing = _settled(R, p, closing, p_WP, gripper, params, obstacles, floor_z, checks)
    if len(p) == 0:
        return GraspResult.none(PAD_INSIDE, num_candidates)
    terms = cost_terms(R, p, closing, p_WP, n_WP, gripper, a_W, prefer, params.object_radius, p_WT,
                       None if body is None else _finite_points(body))
    return _result(R, p, closing, terms, params, num_candidates, p_WP)


def _settled(R: np.ndarray, p: np.ndarray, closing: np.ndarray, p_WP: np.ndarray, gripper: GripperModel,
             params: GraspParams, obstacles: Sequence[Box], floor_z: float | None,
             checks: CloudChecks) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns the feasible poses deepened and centred (as ``params`` asks), without those with a
    pad under the cloud (``pads_outside``, unless ``pad_cover`` is None): (R, p, closing)."""
    if params.deepen:
        p, closing = deepen_candidates(R, p, closing, p_WP, gripper, params, obstacles, floor_z, checks)
    if params.center:
        p, closing = center_candidates(R, p, closing, p_WP, gripper, params, obstacles, floor_z, checks)
    if params.pad_cover is None:
        return R, p, closing
    outside = pads_outside(R, p, p_WP, gripper, params)
    return R[outside], p[outside], closing[outside]


def _joined(R_a: np.ndarray, p_a: np.ndarray, R_b: np.ndarray, p_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Returns two sets of candidates (rows of placements) as one, for one ``first_feasible_rolls``.

    A set with fewer placements per candidate is padded with repeats of each row's last one (a
    repeat is feasible only if the placement it repeats is, so it is never a row's first).
    """
    if len(p_b) == 0:
        return R_a, p_a
    width = max(p_a.shape[1], p_b.shape[1])

    def padded(R: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        extra = width - p.shape[1]
        return (np.concatenate([R, np.repeat(R[:, -1:], extra, axis=1)], axis=1),
                np.concatenate([p, np.repeat(p[:, -1:], extra, axis=1)], axis=1))

    (R_a, p_a), (R_b, p_b) = padded(R_a, p_a), padded(R_b, p_b)
    return np.concatenate([R_a, R_b]), np.concatenate([p_a, p_b])


def _finite_points(cloud: PointCloud) -> np.ndarray:
    """Returns the cloud's finite points (positions alone), shape (N, 3)."""
    p_WP = cloud.xyzs().T.astype(float)
    return p_WP[np.isfinite(p_WP).all(axis=1)]


def _cloud_arrays(cloud: PointCloud, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Returns the cloud's points and normals, shape (N, 3) each, without non-finite rows.

    Args:
        cloud: The cloud.
        rows: Only these points (a mask or indices), as of ``subset(cloud, rows)``.
    """
    if cloud.size() == 0 or not cloud.has_normals():
        return np.zeros((0, 3)), np.zeros((0, 3))
    p_WP = cloud.xyzs().T.astype(float)
    n_WP = cloud.normals().T.astype(float)
    if rows is not None:
        p_WP, n_WP = p_WP[rows], n_WP[rows]
    length = np.linalg.norm(n_WP, axis=1)
    keep = length > 0.5  # False for NaN; the points' coordinates below, axis by axis
    for axis in range(3):
        keep &= np.isfinite(p_WP[:, axis]) & np.isfinite(n_WP[:, axis])
    if keep.all():  # the usual case: no copies
        return p_WP, n_WP / length[:, None]
    return p_WP[keep], n_WP[keep] / length[keep][:, None]


def _unit(v: np.ndarray) -> np.ndarray:
    """Returns v scaled to unit length along its last axis."""
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def sample_candidates(
    p_WP: np.ndarray,
    n_WP: np.ndarray,
    rng: np.random.Generator,
    num_candidates: int,
    gripper: GripperModel,
    params: GraspParams,
    approach_W: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """Samples candidate gripper poses: a random point at a pad, G_x along its normal, rolls
    (and slides: ``GraspParams.slides``).

    Args:
        p_WP: Cloud points, shape (N, 3).
        n_WP: Their outward unit normals, shape (N, 3).
        rng: Random generator.
        num_candidates: Points to sample (K).
        gripper: The gripper model.
        params: Search settings (rolls, clearance).
        approach_W: Preferred approach direction (unit), or None.

    Returns:
        (R_WG, p_WG): rotations, shape (K, S * R, 3, 3), and positions, shape (K, S * R, 3),
        for S slides and R rolls: every roll at the first slide, then at the next.
    """
    index = rng.integers(len(p_WP), size=num_candidates)
    side = rng.choice([-1.0, 1.0], size=num_candidates)  # -1: the point at the left pad
    Gx = side[:, None] * n_WP[index]  # the left pad's inward direction is +G_x = -n
    if params.max_tilt > 0.0 and approach_W is not None:
        Gx = tilted_toward_approach(Gx, approach_W, params.max_tilt)
    R_WG = _rolled(Gx, _approach_perpendicular(Gx, approach_W, rng), params)  # (K, R, 3, 3)
    inner = gripper.closing_G[:, 0]  # the pads' inner faces along x: [left, right]
    depth = params.finger_clearance + np.asarray(params.slides, dtype=float)  # (S,)
    x_S = np.where(side[:, None] < 0, inner[0] + depth, inner[1] - depth)  # (K, S)
    p_GS = np.stack([x_S, np.full_like(x_S, gripper.pad_center_G[1]), np.zeros_like(x_S)], axis=-1)
    p_WG = p_WP[index][:, None, None] - np.einsum("krij,ksj->ksri", R_WG, p_GS)  # (K, S, R, 3)
    S = len(depth)
    return np.tile(R_WG, (1, S, 1, 1)), p_WG.reshape(len(index), S * R_WG.shape[1], 3)


def tilted_toward_approach(Gx: np.ndarray, approach_W: np.ndarray, max_tilt: float) -> np.ndarray:
    """Returns closing axes turned, each in the plane of it and the approach, by at most
    ``max_tilt`` (rad) toward square to ``approach_W``, so that the approach perpendicular to them
    keeps more of the preferred direction.

    Args:
        Gx: Unit closing axes, shape (K, 3).
        approach_W: The preferred approach (unit).
        max_tilt: The largest turn (rad).

    Returns:
        Unit axes, shape (K, 3).
    """
    a = np.asarray(approach_W, dtype=float)
    c = Gx @ a  # cos of the angle between each axis and the approach
    square = a[None] - c[:, None] * Gx  # toward the approach within the plane, square to the axis
    norm = np.linalg.norm(square, axis=1)
    u = np.where(norm[:, None] > 1e-9, square / np.maximum(norm, 1e-9)[:, None], 0.0)
    turn = np.minimum(max_tilt, np.abs(np.arcsin(np.clip(c, -1.0, 1.0))))  # what it takes to be square
    # A turn by -sign(c) * turn toward u moves the axis away from the approach when c > 0, toward it when c < 0.
    angle = -np.sign(c) * turn
    return _unit(np.cos(angle)[:, None] * Gx + np.sin(angle)[:, None] * u)


def _rolled(Gx: np.ndarray, Gy0: np.ndarray, params: GraspParams) -> np.ndarray:
    """Returns the rotations [G_x, G_y, G_z] of closing axes G_x at every roll (``roll_angles``)
    about them from the approach axes Gy0 (unit, perpendicular to G_x), shape (K, R, 3, 3)."""
    Gz0 = np.cross(Gx, Gy0)
    roll = roll_angles(params)
    c, s = np.cos(roll)[None, :, None], np.sin(roll)[None, :, None]
    Gy = c * Gy0[:, None] + s * Gz0[:, None]
    Gz = c * Gz0[:, None] - s * Gy0[:, None]
    return np.stack([np.broadcast_to(Gx[:, None], Gy.shape), Gy, Gz], axis=-1)


def roll_angles(params: GraspParams) -> np.ndarray:
    """Returns the roll angles to try, in [-max_roll, max_roll], smallest magnitude first."""
    roll = np.linspace(-params.max_roll, params.max_roll, params.num_rolls)
    return roll[np.argsort(np.abs(roll), kind="stable")]


def extent_candidates(
    p_WT: np.ndarray,
    gripper: GripperModel,
    params: GraspParams,
    approach_W: np.ndarray | None,
    obstacles: Sequence[Box] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """Places candidates on an object's horizontal extent (``ExtentParams``), from above.

    An object with no wall within ``extent.wall_reach`` gets none: away from walls the normals'
    candidates fit. Each closing axis (``extent_axes``) along which the object's points in the
    strip the pads sweep span less than the pads' gap is tried with the pads' centre at the object's top over the middle of the
    object's extent along the axis and across it, then at each offset along it (one candidate
    each), each slid across it (smallest first), at every roll about G_x through the pads' centre
    around the preferred approach; ``first_feasible_rolls`` keeps each candidate's first feasible
    placement.

    Args:
        p_WT: The object's points, shape (N, 3).
        gripper: The gripper model.
        params: Search settings (``params.extent`` must be set; the rolls).
        approach_W: Preferred approach direction (unit), or None for straight down.
        obstacles: Scene boxes (their faces near the object add closing axes).

    Returns:
        (R_WG, p_WG): shape (D * A, C * R, 3, 3) and (D * A, C * R, 3) for D axes, A offsets
        along, C across and R rolls, in the order tried: every roll at the first slide across,
        then at the next (as ``sample_candidates`` orders its slides).
    """
    extent = params.extent
    P = np.ascontiguousarray(p_WT.T)  # (3, N): the reductions below run along contiguous rows
    Gx = extent_axes(p_WT, obstacles, extent)[:, :2]  # (D, 2)
    across_W = np.stack([-Gx[:, 1], Gx[:, 0]], axis=1)
    u, w = Gx @ P[:2], across_W @ P[:2]  # (D, N)
    w_mid = 0.5 * (w.min(axis=1) + w.max(axis=1)) if P.shape[1] else np.zeros(len(Gx))
    across = np.asarray(extent.across, dtype=float)
    w_C = w_mid[:, None] + across[None]  # (D, C)
    # The points in the strip the pads sweep at each slide: the object must fit between the pads there.
    strip = np.abs(w[:, None] - w_C[:, :, None]) <= gripper.closing_G[1, 2]  # (D, C, N)
    lo, hi = np.where(strip, u[:, None], np.inf).min(axis=2), np.where(strip, u[:, None], -np.inf).max(axis=2)
    fits = (hi - lo < gripper.opening).any(axis=1)
    Gx, across_W, w_C, lo, hi = Gx[fits], across_W[fits], w_C[fits], lo[fits], hi[fits]
    # An empty strip (lo = inf, hi = -inf) takes the middle of the object's whole extent instead.
    with np.errstate(invalid="ignore"):  # its inf + -inf, which np.where discards
        u_mid = np.where(np.isfinite(lo), 0.5 * (lo + hi), 0.5 * (lo.min(axis=1) + hi.max(axis=1))[:, None])
    Gx = np.concatenate([Gx, np.zeros((len(Gx), 1))], axis=1)
    a_W = np.array([0.0, 0.0, -1.0]) if approach_W is None else approach_W
    R = _rolled(Gx, _unit(a_W - (Gx @ a_W)[:, None] * Gx), params)  # (D, R, 3, 3); a_W is not horizontal
    z_top = P[2].max() if P.shape[1] else 0.0
    p_WM = np.concatenate([u_mid[:, :1] * Gx[:, :2] + w_C[:, :1] * across_W, np.full((len(Gx), 1), z_top)], axis=1)
    along = _along_offsets(R[:, 0], p_WM, gripper, params, obstacles)  # p_WM: the pads' centre unslid
    u_C = u_mid[:, None] + along[:, :, None]  # (D, A, C)
    p_WC = np.zeros((*u_C.shape, 3))
    p_WC[..., :2] = u_C[..., None] * Gx[:, None, None, :2] + w_C[:, None, :, None] * across_W[:, None, None]
    p_WC[..., 2] = z_top
    p_WG = p_WC[:, :, :, None] - (R @ gripper.pad_center_G)[:, None, None]  # (D, A, C, R, 3)
    D, A, C, num_rolls = len(Gx), along.shape[1], len(across), R.shape[1]
    R_WG = np.broadcast_to(R[:, None, None], (D, A, C, num_rolls, 3, 3))
    keep = np.isfinite(along).reshape(D * A)  # a fitted slide where no wall needs one: no candidate
    return R_WG.reshape(D * A, C * num_rolls, 3, 3)[keep], p_WG.reshape(D * A, C * num_rolls, 3)[keep]


def _along_offsets(R_WG: np.ndarray, p_WM: np.ndarray, gripper: GripperModel, params: GraspParams,
                   obstacles: Sequence[Box]) -> np.ndarray:
    """Returns the slides along G_x tried per closing axis, shape (D, A): ``extent.along``, then
    with ``extent.fit_walls`` one per near wall (``wall_offsets``; NaN where none is needed).

    Args:
        R_WG: One rotation per closing axis, shape (D, 3, 3).
        p_WM: The pads' centre per axis over the extent's middle, shape (D, 3).
        gripper, params, obstacles: As for ``extent_candidates``.
    """
    extent = params.extent
    along = np.broadcast_to(np.asarray(extent.along, dtype=float), (len(R_WG), len(extent.along)))
    if not extent.fit_walls or len(R_WG) == 0:
        return along
    return np.concatenate([along, wall_offsets(R_WG, p_WM, gripper, params, obstacles, extent)], axis=1)


def wall_offsets(
    R_WG: np.ndarray,
    p_WC: np.ndarray,
    gripper: GripperModel,
    params: GraspParams,
    obstacles: Sequence[Box],
    extent: ExtentParams,
) -> np.ndarray:
    """Returns, per closing axis and near wall, the slide along G_x that puts the gripper just
    clear of the wall, shape (D, W); NaN where the gripper clears that wall already, where the
    axis runs along the wall, or where the slide would leave the pads' centre beyond the pads.

    The gripper's extent toward a wall (its support in the wall's normal) comes from its boxes
    swept back along the approach; the slide moves the pads' centre away from the wall along
    G_x until that extent ends ``scene_margin + fit_gap`` before the wall's face.

    Args:
        R_WG: One rotation per closing axis, shape (D, 3, 3).
        p_WC: The pads' centre per axis before the slide, shape (D, 3).
        gripper: The gripper model.
        params: The margin, the approach distance.
        obstacles: Scene boxes (those within ``extent.wall_reach`` whose nearest face is vertical count).
        extent: The settings.
    """
    faces = _wall_faces(p_WC.mean(axis=0), obstacles, extent.wall_reach)
    if len(faces) == 0:
        return np.zeros((len(R_WG), 0))
    normal, p_WF = faces[:, :3], faces[:, 3:]  # outward unit normals and a point on each face
    boxes = gripper.swept(params.approach_distance)  # (B, 2, 3)
    centre, half = boxes.mean(axis=1), 0.5 * (boxes[:, 1] - boxes[:, 0])
    corners = (centre[:, None] + half[:, None] * _unit_corners()[None]).reshape(-1, 3) - gripper.pad_center_G
    reach = np.einsum("dij,cj,wi->dwc", R_WG, corners, -normal).max(axis=2)  # (D, W): toward each wall
    clear = np.einsum("dwi,wi->dw", p_WC[:, None] - p_WF[None], normal) - reach  # the gap left now
    need = params.scene_margin + extent.fit_gap - clear
    along = R_WG[:, :, 0] @ normal.T  # (D, W): how much a slide along G_x moves off each wall
    with np.errstate(divide="ignore", invalid="ignore"):
        slide = need / along
    useless = (need <= 0.0) | (np.abs(along) < 0.3) | (np.abs(slide) > 0.5 * gripper.opening)
    return np.where(useless, np.nan, slide)


def _wall_faces(p_WC: np.ndarray, obstacles: Sequence[Box], reach: float) -> np.ndarray:
    """Returns the nearest face of each box within ``reach`` of p_WC whose nearest face is
    vertical, as [outward unit normal, a point on the face], shape (W, 6)."""
    if not obstacles:
        return np.zeros((0, 6))
    R_WB = np.array([box.X_WB.rotation().matrix() for box in obstacles])  # (O, 3, 3)
    p_WB = np.array([box.X_WB.translation() for box in obstacles])
    half = 0.5 * np.array([box.size for box in obstacles])
    local = np.einsum("oji,oj->oi", R_WB, p_WC - p_WB)
    gap = np.abs(local) - half
    nearest = np.argmax(gap, axis=1)
    rows = np.arange(len(obstacles))
    normal = R_WB[rows, :, nearest] * np.sign(local[rows, nearest])[:, None]
    near = (np.linalg.norm(np.maximum(gap, 0.0), axis=1) <= reach) & (np.abs(normal[:, 2]) < 0.5)
    p_WF = p_WB + normal * half[rows, nearest][:, None]
    return np.concatenate([normal, p_WF], axis=1)[near]


def extent_axes(p_WT: np.ndarray, obstacles: Sequence[Box], extent: ExtentParams) -> np.ndarray:
    """Returns horizontal closing axes for ``extent_candidates``, unit, shape (D, 3).

    In order: the object's principal axes in the floor plane (narrow side first), the
    directions along the nearest vertical face of every scene box within ``extent.wall_reach``
    of the object's centre, and ``extent.yaws`` axes evenly spaced over half a turn; none if
    no such wall is near.

    Args:
        p_WT: The object's points, shape (N, 3).
        obstacles: Scene boxes.
        extent: The settings.
    """
    P = np.ascontiguousarray(p_WT.T)
    walls = _wall_directions(P.mean(axis=1), obstacles, extent.wall_reach)
    if len(walls) == 0 or P.shape[1] == 0:
        return np.zeros((0, 3))
    xy = P[:2] - P[:2].mean(axis=1, keepdims=True)
    _, principal = np.linalg.eigh(xy @ xy.T)  # columns: narrow side's axis first
    yaw = np.arange(extent.yaws) * np.pi / max(extent.yaws, 1)
    axes = [principal.T, walls, np.stack([np.cos(yaw), np.sin(yaw)], axis=1)]
    planar = np.concatenate(axes)
    return np.concatenate([planar, np.zeros((len(planar), 1))], axis=1)


def _wall_directions(p_WC: np.ndarray, obstacles: Sequence[Box], reach: float) -> np.ndarray:
    """Returns, in the floor plane, the direction along the nearest face of each box within
    ``reach`` of p_WC whose nearest face is vertical, shape (W, 2).

    Args:
        p_WC: The object's centre.
        obstacles: Scene boxes.
        reach: Largest distance (m) from p_WC to a box.
    """
    if not obstacles:
        return np.zeros((0, 2))
    R_WB = np.array([box.X_WB.rotation().matrix() for box in obstacles])  # (O, 3, 3)
    p_WB = np.array([box.X_WB.translation() for box in obstacles])
    gap = np.abs(np.einsum("oji,oj->oi", R_WB, p_WC - p_WB)) - 0.5 * np.array([box.size for box in obstacles])
    nearest = np.argmax(gap, axis=1)  # the face the centre lies farthest outside of (or least inside)
    normal = R_WB[np.arange(len(obstacles)), :, nearest]  # (O, 3)
    near = (np.linalg.norm(np.maximum(gap, 0.0), axis=1) <= reach) & (np.abs(normal[:, 2]) < 0.5)
    along = np.stack([-normal[near, 1], normal[near, 0]], axis=1)
    return along / np.linalg.norm(along, axis=1, keepdims=True)


def _approach_perpendicular(Gx: np.ndarray, approach_W: np.ndarray | None, rng: np.random.Generator) -> np.ndarray:
    """Returns unit G_y axes perpendicular to G_x, closest to the approach direction.

    Where there is no approach preference, or it is (nearly) along G_x, a random
    perpendicular direction is used.
    """
    guess = rng.normal(size=Gx.shape) if approach_W is None else np.broadcast_to(approach_W, Gx.shape).copy()
    along = np.abs(np.sum(guess * Gx, axis=1)) > 0.99 * np.linalg.norm(guess, axis=1)
    guess[along] = rng.normal(size=(int(along.sum()), 3))
    Gy = guess - np.sum(guess * Gx, axis=1, keepdims=True) * Gx
    return _unit(Gy)


def first_feasible_rolls(
    R_WG: np.ndarray,
    p_WG: np.ndarray,
    p_WP: np.ndarray,
    gripper: GripperModel,
    params: GraspParams,
    obstacles: Sequence[Box] = (),
    floor_z: float | None = 0.0,
    checks: CloudChecks | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Finds each candidate's first feasible roll (placement), trying them in order.

    The scene is checked for every pose at once; the cloud (``CloudChecks``) for the first
    rolls one at a time, and then for all the others at once, only for the candidates still
    without a feasible roll.

    Args:
        R_WG: Rotations, shape (K, R, 3, 3), rolls in the order to try.
        p_WG: Positions, shape (K, R, 3).
        p_WP: Cloud points, shape (N, 3).
        gripper: The gripper model.
        params: Search settings.
        obstacles: Scene boxes.
        floor_z: Floor height, or None.
        checks: The cloud checks of ``p_WP`` (default: made here).

    Returns:
        (index, roll, closing): the feasible candidates, their first feasible roll, and which
        points lie between the pads at that pose, shape (F, N).
    """
    K, R = p_WG.shape[:2]
    free = scene_free(R_WG.reshape(-1, 3, 3), p_WG.reshape(-1, 3), gripper, params, obstacles, floor_z)
    free = free.reshape(K, R)
    checks = checks or CloudChecks(p_WP, gripper, params)
    roll = np.full(K, -1)
    closing = np.zeros((K, len(p_WP)), dtype=bool)
    first = 0
    while first < R:
        width = 1 if first < 3 else R - first  # few candidates fail three rolls and pass a later one
        k, j = nonzero_pairs((roll < 0)[:, None] & free[:, first:first + width])
        ok, between = checks.feasible(R_WG[k, first + j], p_WG[k, first + j])
        found, index = np.unique(k[ok], return_index=True)  # each candidate's first feasible roll
        roll[found] = first + j[ok][index]
        closing[found] = between[index]
        first += width
    index = np.flatnonzero(roll >= 0)
    return index, roll[index], closing[index]


def check_candidates(
    R_WG: np.ndarray,
    p_WG: np.ndarray,
    p_WP: np.ndarray,
    gripper: GripperModel,
    params: GraspParams,
    obstacles: Sequence[Box] = (),
    floor_z: float | None = 0.0,
    checks: CloudChecks | None = None,
    sample: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Checks poses against the scene and the cloud.

    Args:
        R_WG: Rotations, shape (M, 3, 3).
        p_WG: Positions, shape (M, 3).
        p_WP: Cloud points, shape (N, 3).
        gripper: The gripper model.
        params: Search settings (margins, approach distance, fewest points).
        obstacles: Scene boxes.
        floor_z: Floor height, or None.
        checks: The cloud checks of ``p_WP`` (default: made here).
        sample: Try a sample of the cloud first (``CloudChecks.feasible``).

    Returns:
        (feasible, closing): feasible mask, shape (M,), and which points lie between the
        pads of the feasible poses, shape (M, N) (rows of the others may be all False).
    """
    feasible = scene_free(R_WG, p_WG, gripper, params, obstacles, floor_z)
    closing = np.zeros((len(p_WG), len(p_WP)), dtype=bool)
    index = np.flatnonzero(feasible)
    checks = checks or CloudChecks(p_WP, gripper, params)
    ok, closing[index[ok]] = checks.feasible(R_WG[index], p_WG[index], sample)
    feasible[index[~ok]] = False
    return feasible, closing


def still_feasible(X_WG: RigidTransform, cloud: PointCloud, gripper: GripperModel, params: GraspParams,
                   obstacles: Sequence[Box] = (), floor_z: float | None = 0.0) -> bool:
    """Returns whether one pose chosen on an earlier cloud still passes ``select_grasp``'s checks
    on ``cloud``: the swept gripper clear of the scene and the cloud, enough points between the
    pads, and (unless ``pad_cover`` is None) neither pad under the cloud (``pads_outside``)."""
    R, p, p_WP = X_WG.rotation().matrix()[None], X_WG.translation()[None], _cloud_arrays(cloud)[0]
    feasible, _ = check_candidates(R, p, p_WP, gripper, params, obstacles, floor_z, sample=False)
    if not feasible[0] or params.pad_cover is None:
        return bool(feasible[0])
    return bool(pads_outside(R, p, p_WP, gripper, params)[0])


def cloud_feasible(
    R_WG: np.ndarray, p_WG: np.ndarray, p_WP: np.ndarray, gripper: GripperModel, params: GraspParams
) -> tuple[np.ndarray, np.ndarray]:
    """Returns which poses touch no point and hold enough points between the pads.

    Returns:
        (ok, closing): shape (M,) and (M, N).
    """
    collide, closing = _cloud_masks(R_WG, p_WG, p_WP, gripper, params)
    return ~collide & (np.count_nonzero(closing, axis=1) >= params.min_points), closing


class CloudChecks:
    """The cloud checks of candidate poses (``cloud_feasible``), fast for many poses on one cloud.

    A pose is infeasible if one point touches its swept gripper, and most poses touch a dozen
    points or more, so every ``stride``-th point of the cloud finds most collisions
    (``touch_sample``). The exact check (``masks``, and ``feasible`` for the poses the sample
    clears) tests only the points near each pose: the cloud is bucketed in cubic cells
    (``_PointGrid``), a cell's points are tested for a pose only if the cell's centre lies in one
    of the pose's boxes grown by the cell's half diagonal, and those (pose, point) pairs are
    tested one by one. Each pair is tested as ``_cloud_masks`` tests it (the same float32
    coordinates, ``_pair_coordinates``), so the verdicts are ``cloud_feasible``'s. (A KD-tree's
    ball query does not help here: the ball around the swept gripper, 15 cm in radius, holds most
    of a bin's or a hand-over zone's cloud, while its long thin boxes reach about one cell in
    twelve.)

    Args:
        p_WP: The cloud's points, shape (N, 3).
        gripper: The gripper model.
        params: Approach distance and fewest points between the pads.
        stride: Spacing of the sample's points.
        block: Pairs (pose, point) tested at once (bounds the temporaries).
        cell: The grid's cell size (m). Measured on the bin and hand-over clouds (100
            candidates): 1.5 cm leaves about 8% of the pairs to test; smaller cells leave fewer
            but cost more in the cells' own test.
    """

    def __init__(self, p_WP: np.ndarray, gripper: GripperModel, params: GraspParams, stride: int = 8,
                 block: int = 1 << 16, cell: float = 0.015):
        self.p_WP = np.asarray(p_WP, dtype=float)
        self.gripper, self.params = gripper, params
        self._P = np.ascontiguousarray(self.p_WP.T, dtype=np.float32)
        self._samples = [np.ascontiguousarray(self._P[:, ::s]) for s in (4 * stride, stride) if len(self.p_WP) >= 8 * s]
        self._plan = _BoxPlan.of(gripper, params.approach_distance)
        self._cell = cell
        self._block = block

    @functools.cached_property
    def _grid(self) -> _PointGrid:
        """The cloud's cells (made at the first exact check, then shared by every later one)."""
        return _PointGrid(self.p_WP, self._cell)

    @functools.cached_property
    def _cell_plan(self) -> _BoxPlan:
        """The box tests grown by a cell's half diagonal (and a margin far beyond float32 rounding)."""
        return _BoxPlan.of(self.gripper, self.params.approach_distance, grow=0.5 * np.sqrt(3.0) * self._cell + 1e-4)

    def touch_sample(self, R_WG: np.ndarray, p_WG: np.ndarray) -> np.ndarray:
        """Returns which poses touch one of the sampled points (so they are infeasible), shape (M,).

        A sparser sample first, then the ``stride``-th points for the poses it clears.
        """
        touch = np.zeros(len(p_WG), dtype=bool)
        R, offset = _frames_f32(R_WG, p_WG)
        for sample in self._samples:
            rows = np.flatnonzero(~touch)
            if len(rows) == 0:
                break
            touching, _ = self.classify(R[rows], offset[:, rows], sample)
            touch[rows] = touching.any(axis=1)
        return touch

    def feasible(self, R_WG: np.ndarray, p_WG: np.ndarray, sample: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Returns ``cloud_feasible``'s verdict, and the closing masks of the feasible poses only.

        Args:
            R_WG: Rotations, shape (M, 3, 3).
            p_WG: Positions, shape (M, 3).
            sample: Settle the poses that touch a sampled point first (``touch_sample``): worth
                it where many poses collide, wasted where few do.

        Returns:
            (ok, closing): shape (M,), and which points lie between the pads of each feasible
            pose, in order, shape (number of feasible poses, N).
        """
        ok = np.zeros(len(p_WG), dtype=bool)
        rows = np.flatnonzero(~self.touch_sample(R_WG, p_WG)) if sample else np.arange(len(p_WG))
        collide, closing = self.masks(R_WG[rows], p_WG[rows])
        good = ~collide & (np.count_nonzero(closing, axis=1) >= self.params.min_points)
        ok[rows[good]] = True
        return ok, closing[good]

    def masks(self, R_WG: np.ndarray, p_WG: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Returns ``_cloud_masks``' (collide, closing) of every pose with the whole cloud.

        Returns:
            (collide, closing): shape (M,) and (M, N).
        """
        if len(R_WG) == 0:
            return np.zeros(0, dtype=bool), np.zeros((0, len(self.p_WP)), dtype=bool)
        R, offset = _frames_f32(R_WG, p_WG)
        if not _pair_order_holds():  # pairs would not be tested to the bit: every pair, densely
            touching, closing = self.classify(R, offset)
            return touching.any(axis=1), closing
        collide = np.zeros(len(R), dtype=bool)
        closing = np.zeros((len(R), len(self.p_WP)), dtype=bool)
        grid = self._grid
        rows = max(1, self._block // max(len(grid.count), 1))  # poses at a time: bounded temporaries
        for start in range(0, len(R), rows):
            part = slice(start, start + rows)
            # The cells each pose's grown boxes reach, then every point of those cells, pair by pair.
            cell_touching, cell_between = self.classify(R[part], offset[:, part], grid.centers, self._cell_plan)
            m, n = grid.points_of(*nonzero_pairs(cell_touching | cell_between))
            touching, between = self._plan.classify(_pair_coordinates(R[part], offset[:, part], self._P, m, n))
            collide[start + m[touching]] = True
            closing[start + m[between], n[between]] = True
        return collide, closing

    def classify(self, R: np.ndarray, offset: np.ndarray, columns: np.ndarray | None = None,
                 plan: _BoxPlan | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Returns (touching, between) of every pose with the points ``columns`` (float32, (3, C)).

        Runs a few poses at a time: arrays of more than about 100 kB are fresh memory from the
        system at every allocation (a page fault per 4 kB), smaller ones are reused.

        Args:
            R: Rotations in float32, shape (M, 3, 3).
            offset: ``_frames_f32``'s origin terms, shape (3, M).
            columns: The points (default: the whole cloud).
            plan: The box tests (default: the gripper's).
        """
        P = self._P if columns is None else columns
        plan = plan or self._plan
        touching = np.empty((len(R), P.shape[1]), dtype=bool)
        between = np.empty_like(touching)
        rows = max(1, self._block // max(P.shape[1], 1))
        for start in range(0, len(R), rows):
            part = slice(start, start + rows)
            xyz = _coordinates(R[part], offset[:, part], P)
            touching[part], between[part] = plan.classify(xyz)
        return touching, between


class _PointGrid:
    """A cloud's points bucketed in cubic cells of one size (``CloudChecks``' exact check).

    Attributes:
        centers: The centres of the cells that hold points, float32, shape (3, C).
        members: The points' indices, cell by cell, shape (N,).
        start: Where each cell's points begin in ``members``, shape (C,).
        count: How many points each cell holds, shape (C,).
    """

    def __init__(self, p_WP: np.ndarray, cell: float):
        index = np.floor(np.ascontiguousarray(p_WP.T) / cell).astype(np.int64)  # each point's cell, (3, N)
        low = index.min(axis=1, keepdims=True) if index.shape[1] else np.zeros((3, 1), dtype=np.int64)
        index -= low
        size = index.max(axis=1) + 1 if index.shape[1] else np.ones(3, dtype=np.int64)
        key = (index[0] * size[1] + index[1]) * size[2] + index[2]
        self.members = np.argsort(key, kind="stable")
        key = key[self.members]
        self.start = np.flatnonzero(np.concatenate(([True], key[1:] != key[:-1]))) if len(key) else key
        self.count = np.diff(np.append(self.start, len(key)))
        corner = index[:, self.members[self.start]] + low
        self.centers = np.ascontiguousarray((corner + 0.5) * cell, dtype=np.float32)

    def points_of(self, m: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Returns the pairs (pose, point) of every point in cell ``c[i]`` for pose ``m[i]``.

        Args:
            m: Poses, shape (Q,), in increasing order.
            c: Their cells, shape (Q,).

        Returns:
            (poses, points): shape (P,) each, poses in increasing order.
        """
        count = self.count[c]
        first = np.cumsum(count) - count  # where each cell's points begin in the output
        position = np.arange(int(count.sum())) + np.repeat(self.start[c] - first, count)
        return np.repeat(m, count), self.members[position]


def _pair_coordinates(R: np.ndarray, offset: np.ndarray, P: np.ndarray, m: np.ndarray,
                      n: np.ndarray) -> np.ndarray:
    """Returns points ``n`` in the frames of poses ``m``, shape (3, Q), equal to the bit to
    ``_coordinates(R, offset, P)[:, m, n]``.

    numpy's float32 einsum of ``_coordinates`` sums the three products in order, (0 + 1) + 2,
    and so does this (checked at first use, ``_pair_order_holds``).

    Args:
        R: Rotations in float32, shape (M, 3, 3).
        offset: ``_frames_f32``'s origin terms, shape (3, M).
        P: Points in float32, shape (3, N).
        m: Poses, shape (Q,), in increasing order (their rows are repeated, not gathered).
        n: Points, shape (Q,).
    """
    repeats = np.bincount(m, minlength=len(R))
    R_m = np.repeat(R.reshape(len(R), 9).T, repeats, axis=1)  # row 3 j + a: R[m, j, a]
    offset_m = np.repeat(offset, repeats, axis=1)
    P_n = [np.take(P[j], n) for j in range(3)]
    xyz = np.empty((3, len(m)), dtype=np.float32)
    for a in range(3):
        np.multiply(R_m[a], P_n[0], out=xyz[a])
        xyz[a] += R_m[3 + a] * P_n[1]
        xyz[a] += R_m[6 + a] * P_n[2]
        xyz[a] -= offset_m[a]
    return xyz


@functools.cache
def _pair_order_holds() -> bool:
    """Tells whether ``_pair_coordinates`` equals ``_coordinates`` here, to the bit."""
    rng = np.random.default_rng(0)
    for poses, points in ((1, 5), (37, 101), (200, 333)):
        R = rng.normal(size=(poses, 3, 3)).astype(np.float32)
        offset = rng.normal(size=(3, poses)).astype(np.float32)
        P = np.ascontiguousarray(rng.normal(size=(3, points)), dtype=np.float32)
        m, n = nonzero_pairs(np.ones((poses, points), dtype=bool))
        if not np.array_equal(_pair_coordinates(R, offset, P, m, n), _coordinates(R, offset, P).reshape(3, -1)):
            return False
    return True


class _BoxPlan:
    """The box tests of the cloud checks: whether gripper-frame points lie in the swept gripper's
    boxes (fingers merged, ``_box_tests``) or in its closing box.

    Each test of ``_inside`` (one axis of one box) becomes one or two comparisons of a float32
    coordinate (or its absolute value) with float32 bounds that decide exactly as its float64
    bounds do (``_f32_at_most``), and boxes sharing a bound share its comparison.
    """

    def __init__(self, tests: list[tuple[np.ndarray, bool]], closing: np.ndarray, atol: float = 1e-6):
        self._boxes = [self._axis_tests(bounds, mirrored, atol) for bounds, mirrored in [*tests, (closing, False)]]

    @classmethod
    @functools.lru_cache(maxsize=16)
    def _cached(cls, data: bytes, closing: bytes, shape: tuple[int, ...]) -> _BoxPlan:
        """Returns the plan of swept boxes and a closing box given as bytes (one per gripper shape)."""
        boxes = np.frombuffer(data).reshape(shape)
        return cls(_box_tests(boxes), np.frombuffer(closing).reshape(2, 3))

    @classmethod
    def of(cls, gripper: GripperModel, approach_distance: float, grow: float = 0.0) -> _BoxPlan:
        """Returns the plan of a gripper swept back by ``approach_distance`` (cached).

        Args:
            gripper: The gripper model.
            approach_distance: How far back along -G_y its boxes are swept (m).
            grow: Every box (and the closing box) grown by this on each side (m).
        """
        growth = np.array([-grow, grow])[:, None]
        swept = np.ascontiguousarray(gripper.swept(approach_distance) + growth, dtype=float)
        closing = np.ascontiguousarray(gripper.closing_G + growth, dtype=float)
        return cls._cached(swept.tobytes(), closing.tobytes(), swept.shape)

    @staticmethod
    def _axis_tests(bounds: np.ndarray, mirrored: bool, atol: float) -> list[tuple[int, bool, np.float32, np.float32]]:
        """Returns [(axis, on |coordinate|, lowest, highest)] of one box, as ``_inside`` tests it."""
        tests = []
        for axis in range(3):
            lo, hi = bounds[:, axis]
            absolute = axis != 1 and (mirrored and axis == 0 or abs(lo + hi) < atol)
            if absolute and not (mirrored and axis == 0):
                lo, hi = -np.inf, max(hi, -lo)
            tests.append((axis, absolute, _f32_at_least(lo), _f32_at_most(hi)))
        return tests

    def classify(self, xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Returns (touching: in any of the swept boxes, between: in the closing box) per point.

        Args:
            xyz: Float32 gripper-frame coordinates, shape (3, ...) (may be overwritten).
        """
        inside: list[np.ndarray | None] = [None] * len(self._boxes)
        for axis in (2, 0, 1):
            c = xyz[axis]
            if all(box[axis][1] for box in self._boxes):  # only |coordinate| is tested: in place
                c = a = np.abs(c, out=c)
            else:
                a = np.abs(c) if axis != 1 else None
            done: dict[tuple, np.ndarray] = {}  # boxes sharing a bound share its comparison
            for b, box in enumerate(self._boxes):
                _, absolute, lo, hi = box[axis]
                v = a if absolute else c
                if (absolute, hi) not in done:
                    done[absolute, hi] = v <= hi
                test = done[absolute, hi]
                if lo != -np.inf:
                    if (absolute, lo, 0) not in done:
                        done[absolute, lo, 0] = v >= lo
                    test = test & done[absolute, lo, 0]
                inside[b] = test if inside[b] is None else inside[b] & test
        touching = inside[0]
        for mask in inside[1:-1]:
            touching = touching | mask
        return touching, inside[-1]


def _f32_at_most(bound: float) -> np.float32:
    """Returns the largest float32 <= bound: for float32 x, x <= bound iff x <= it."""
    v = np.float32(bound)
    return np.nextafter(v, np.float32(-np.inf)) if float(v) > bound else v


def _f32_at_least(bound: float) -> np.float32:
    """Returns the smallest float32 >= bound: for float32 x, x >= bound iff x >= it."""
    v = np.float32(bound)
    return np.nextafter(v, np.float32(np.inf)) if float(v) < bound else v


def rotated(R: np.ndarray, v_G: np.ndarray) -> np.ndarray:
    """Returns ``np.einsum("mij,aj->mai", R, v_G)``: vectors of frame G in M frames, shape (M, A, 3).

    Computed elementwise in the order numpy's einsum sums the three products, which is about
    three times faster for many frames; that the two agree to the bit is checked once, and
    einsum is used where they do not.
    """
    return _rotated_elementwise(R, v_G) if _einsum_order_holds() else np.einsum("mij,aj->mai", R, v_G)


def _rotated_elementwise(R: np.ndarray, v_G: np.ndarray) -> np.ndarray:
    """Returns ``rotated``'s vectors summed as ((0 + 2) + 1), numpy's float64 einsum order."""
    return np.stack([(R[:, i, 0, None] * v_G[:, 0] + R[:, i, 2, None] * v_G[:, 2]) + R[:, i, 1, None] * v_G[:, 1]
                     for i in range(3)], axis=-1)


@functools.cache
def _einsum_order_holds() -> bool:
    """Tells whether ``_rotated_elementwise`` equals numpy's einsum here, to the bit."""
    rng = np.random.default_rng(0)
    R, v = rng.normal(size=(64, 3, 3)), rng.normal(size=(27, 3))
    return bool(np.array_equal(np.einsum("mij,aj->mai", R, v), _rotated_elementwise(R, v)))


def scene_free(
    R_WG: np.ndarray,
    p_WG: np.ndarray,
    gripper: GripperModel,
    params: GraspParams,
    obstacles: Sequence[Box],
    floor_z: float | None,
) -> np.ndarray:
    """Returns which poses keep the (swept) gripper and its closing box off boxes and floor.

    Args:
        R_WG: Rotations, shape (M, 3, 3).
        p_WG: Positions, shape (M, 3).
        gripper: The gripper model.
        params: Margins and approach distance.
        obstacles: Scene boxes.
        floor_z: Floor height, or None.

    Returns:
        Mask, shape (M,).
    """
    bounds = np.concatenate([gripper.swept(params.approach_distance), gripper.closing_G[None]])
    center_G, half_G = bounds.mean(axis=1), 0.5 * (bounds[:, 1] - bounds[:, 0])
    p_WA = p_WG[:, None] + rotated(R_WG, center_G)  # box centres, (M, A, 3)
    free = np.ones(len(p_WG), dtype=bool)
    if floor_z is not None:
        lowest = p_WA[..., 2] - np.einsum("mj,aj->ma", np.abs(R_WG[:, 2, :]), half_G)
        free &= np.all(lowest >= floor_z + params.scene_margin, axis=1)
    if obstacles:
        R_WO = np.array([box.X_WB.rotation().matrix() for box in obstacles])
        p_WO = np.array([box.X_WB.translation() for box in obstacles])
        half_O = np.array([0.5 * np.asarray(box.size) for box in obstacles]) + params.scene_margin
        index = np.flatnonzero(free)  # a pose below the floor needs no obstacle test
        free[index] = ~_touches_obstacles(R_WG[index], p_WA[index], half_G, R_WO, p_WO, half_O)
    return free


def _touches_obstacles(
    R_WG: np.ndarray, p_WA: np.ndarray, half_A: np.ndarray, R_WO: np.ndarray, p_WO: np.ndarray, half_O: np.ndarray
) -> np.ndarray:
    """Returns which poses have a gripper box (M poses x A boxes) overlapping an obstacle (O).

    World-aligned bounding boxes rule most pairs out; the separating-axis test decides the rest
    (where they are many, first one pair per pose, then the other pairs of the poses still clear).
    """
    extent_A = rotated(np.abs(R_WG), half_A)  # (M, A, 3)
    extent_O = np.einsum("oij,oj->oi", np.abs(R_WO), half_O)  # (O, 3)
    close = np.ones((len(half_A), len(p_WO), len(R_WG)), dtype=bool)  # (A, O, M): poses innermost
    center, extent = np.ascontiguousarray(p_WA.transpose(2, 1, 0)), np.ascontiguousarray(extent_A.transpose(2, 1, 0))
    for i in range(3):
        gap = np.abs(center[i][:, None, :] - p_WO[None, :, i, None]) - extent[i][:, None, :]
        close &= gap - extent_O[None, :, i, None] <= 0.0
    a, o, m = np.nonzero(close)
    touches = np.zeros(len(R_WG), dtype=bool)
    first = np.zeros(len(m), dtype=bool)
    first[np.unique(m, return_index=True)[1]] = True  # one pair per pose first: most poses are settled by it
    for pairs in (first, ~first) if len(m) > 256 else (np.ones(len(m), dtype=bool),):
        pairs &= ~touches[m]
        mp, ap, op = m[pairs], a[pairs], o[pairs]
        touches[mp[boxes_overlap(R_WG[mp], p_WA[mp, ap], half_A[ap], R_WO[op], p_WO[op], half_O[op])]] = True
    return touches


def boxes_overlap(
    R_WA: np.ndarray, p_WA: np.ndarray, half_A: np.ndarray, R_WB: np.ndarray, p_WB: np.ndarray, half_B: np.ndarray
) -> np.ndarray:
    """Separating-axis test of oriented boxes, broadcast over the leading dimensions.

    Args:
        R_WA: Box A orientations, shape (..., 3, 3); columns are A's axes in world.
        p_WA: Box A centres, shape (..., 3).
        half_A: Box A half sizes, shape (..., 3).
        R_WB, p_WB, half_B: The same for box B.

    Returns:
        Whether each pair overlaps, shape (...).
    """
    R = np.einsum("...ji,...jk->...ik", R_WA, R_WB)  # B's axes in A
    t = np.einsum("...ji,...j->...i", R_WA, p_WB - p_WA)  # B's centre in A
    absR = np.abs(R) + 1e-9
    half_A, half_B = np.broadcast_to(half_A, t.shape), np.broadcast_to(half_B, t.shape)
    separated = np.any(np.abs(t) > half_A + np.einsum("...ij,...j->...i", absR, half_B), axis=-1)
    t_B = np.einsum("...ij,...i->...j", R, t)
    separated |= np.any(np.abs(t_B) > np.einsum("...ij,...i->...j", absR, half_A) + half_B, axis=-1)
    # The nine cross axes A_i x B_j at once (the same products and sums per axis as one by one).
    i, i1, i2, j, j1, j2 = _CROSS_AXES
    distance = np.abs(t[..., i2] * R[..., i1, j] - t[..., i1] * R[..., i2, j])
    radius = (
        half_A[..., i1] * absR[..., i2, j] + half_A[..., i2] * absR[..., i1, j]
        + half_B[..., j1] * absR[..., i, j2] + half_B[..., j2] * absR[..., i, j1]
    )
    separated |= np.any(distance > radius, axis=-1)
    return ~separated


_CROSS_AXES = tuple(np.array(axes) for axes in zip(*[(i, (i + 1) % 3, (i + 2) % 3, j, (j + 1) % 3, (j + 2) % 3)
                                                      for i in range(3) for j in range(3)]))
"""(i, i + 1, i + 2, j, j + 1, j + 2) mod 3 of the separating-axis test's nine cross axes A_i x B_j."""


def _cloud_masks(
    R_WG: np.ndarray, p_WG: np.ndarray, p_WP: np.ndarray, gripper: GripperModel, params: GraspParams
) -> tuple[np.ndarray, np.ndarray]:
    """Returns, per pose, whether a point touches the swept gripper, and which lie between the pads.

    Every point is expressed in every gripper frame (``points_in_gripper_frames``' coordinates,
    a block of poses at a time, ``CloudChecks``).

    Returns:
        (collide, closing): shape (M,) and (M, N).
    """
    return CloudChecks(p_WP, gripper, params).masks(R_WG, p_WG)


def _frames_f32(R_WG: np.ndarray, p_WG: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Returns the rotations in float32 and the frames' origin terms R^T p_WG, shape (3, M),
    as ``points_in_gripper_frames`` computes them."""
    R = R_WG.astype(np.float32)
    return R, np.einsum("mja,mj->am", R, p_WG.astype(np.float32))


def _coordinates(R: np.ndarray, offset: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Returns points in gripper frames, shape (3, M, C), exactly as ``points_in_gripper_frames``.

    Args:
        R: Rotations in float32, shape (M, 3, 3).
        offset: ``_frames_f32``'s origin terms, shape (3, M).
        P: Points in float32, shape (3, C).
    """
    xyz = np.einsum("mja,jn->amn", R, P)
    xyz -= offset[:, :, None]
    return xyz


def _box_tests(boxes: np.ndarray, atol: float = 1e-6) -> list[tuple[np.ndarray, bool]]:
    """Merges boxes that mirror each other across G's y-z plane (the fingers) into one test.

    Returns:
        [(bounds, mirrored)]: a mirrored test is the box at +x, applied to |x|.
    """
    boxes = np.asarray(boxes, dtype=float)
    return _merged_box_tests(boxes.tobytes(), boxes.shape, atol)


@functools.lru_cache(maxsize=16)
def _merged_box_tests(data: bytes, shape: tuple[int, ...], atol: float) -> list[tuple[np.ndarray, bool]]:
    """``_box_tests`` of boxes given as bytes (a gripper has few shapes: each is merged once)."""
    boxes = np.frombuffer(data).reshape(shape)
    tests, merged = [], set()
    for i, box in enumerate(boxes):
        if i in merged:
            continue
        mirror = box.copy()
        mirror[:, 0] = -box[::-1, 0]
        twins = [j for j in range(i + 1, len(boxes)) if j not in merged and np.allclose(boxes[j], mirror, atol=atol)]
        twin = twins[0] if twins else None
        if twin is None or abs(box[0, 0] + box[1, 0]) < atol:
            tests.append((box.copy(), False))
        else:
            merged.add(twin)
            tests.append(((box if box[0, 0] > 0 else boxes[twin]).copy(), True))
    return tests


def points_in_gripper_frames(R_WG: np.ndarray, p_WG: np.ndarray, p_WP: np.ndarray) -> np.ndarray:
    """Returns every point in every gripper frame as coordinates, shape (3, M, N) (float32).

    One einsum (numpy's own loops: BLAS threads would only contend on a small shared machine,
    so the large products here all use einsum).

    Args:
        R_WG: Rotations, shape (M, 3, 3).
        p_WG: Positions, shape (M, 3).
        p_WP: Points, shape (N, 3).
    """
    R = R_WG.astype(np.float32)
    xyz = np.einsum("mja,jn->amn", R, np.ascontiguousarray(p_WP.T, dtype=np.float32))
    xyz -= np.einsum("mja,mj->am", R, p_WG.astype(np.float32))[:, :, None]
    return xyz


def _inside(
    xyz: np.ndarray,
    abs_xyz: Sequence[np.ndarray | None],
    bounds: np.ndarray,
    mirrored: bool = False,
    atol: float = 1e-6,
) -> np.ndarray:
    """Returns which points lie in the box [lower, upper]: the definition of the cloud checks'
    box test (``_BoxPlan`` decides exactly as this does, a few comparisons fewer).

    Args:
        xyz: Point coordinates, shape (3, ...).
        abs_xyz: Their absolute values per axis (None where not computed): a box symmetric
            about 0 on that axis is tested on it with one comparison.
        bounds: The box, shape (2, 3).
        mirrored: Test the x bounds on |x| (the box and its mirror image across x = 0).
        atol: Tolerance of "symmetric".
    """
    inside = None
    for axis in range(3):
        lo, hi = bounds[:, axis]
        if abs_xyz[axis] is not None and (mirrored and axis == 0 or abs(lo + hi) < atol):
            a = abs_xyz[axis]
            test = (a <= max(hi, -lo)) if not (mirrored and axis == 0) else (a >= lo) & (a <= hi)
        else:
            test = (xyz[axis] >= lo) & (xyz[axis] <= hi)
        inside = test if inside is None else inside & test
    return inside


def _nearest_between(R_WG: np.ndarray, p_WG: np.ndarray, p_WP: np.ndarray, gripper: GripperModel) -> np.ndarray:
    """Returns each pose's least G_y of the points between its pads along G_x and G_z (inf: none)."""
    p_GP = points_in_gripper_frames(R_WG, p_WG, p_WP)  # (3, F, N)
    lower, upper = gripper.closing_G
    between = (p_GP[0] > lower[0]) & (p_GP[0] < upper[0]) & (p_GP[2] > lower[2]) & (p_GP[2] < upper[2])
    return np.where(between, p_GP[1], np.inf).min(axis=1)  # the object's surface nearest the palm


def _by_rows(function: Callable[..., np.ndarray], num_rows: int, num_points: int, *rows: np.ndarray,
             block: int = 1 << 16, **shared) -> np.ndarray:
    """Returns ``function(*rows, **shared)`` computed a few rows (poses) at a time, concatenated.

    Each row's result depends on that row alone, so the values are those of one call; blocks
    of about ``block`` pose-point pairs keep the temporaries small (fresh large arrays cost a
    page fault per 4 kB here).
    """
    step = max(1, block // max(num_points, 1))
    if num_rows <= step:
        return function(*rows, **shared)
    parts = [function(*(r[i:i + step] for r in rows), **shared) for i in range(0, num_rows, step)]
    return np.concatenate(parts)


def deepen_candidates(
    R_WG: np.ndarray,
    p_WG: np.ndarray,
    closing: np.ndarray,
    p_WP: np.ndarray,
    gripper: GripperModel,
    params: GraspParams,
    obstacles: Sequence[Box],
    floor_z: float | None,
    checks: CloudChecks | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Pushes feasible poses along their approach axis +G_y so the pads sit well on the object.

    A candidate is placed with its sampled point at the pads' centre, so a point near an
    object's near edge (its top, for a grasp from above) leaves the pads half off the object
    and the grip slips. Each pose is moved so the pads' centre lies ``params.grip_depth``
    beyond the nearest point between the fingers, by at most ``params.max_deepen``, and keeps
    the move only if it stays feasible (else half of it, else none).

    Args:
        R_WG, p_WG, closing, p_WP, gripper, params, obstacles, floor_z, checks: As for ``center_candidates``.

    Returns:
        (p_WG, closing) after deepening.
    """
    nearest = _by_rows(_nearest_between, len(p_WG), len(p_WP), R_WG, p_WG, p_WP=p_WP, gripper=gripper)
    wanted = np.clip(nearest + params.grip_depth - gripper.pad_center_G[1], 0.0, params.max_deepen)
    wanted = np.where(np.isfinite(wanted), wanted, 0.0)
    p_out, closing_out = p_WG.copy(), closing.copy()
    todo = np.flatnonzero(wanted > 1e-4)
    for fraction in (1.0, 0.5):
        if len(todo) == 0:
            break
        shifted = p_WG[todo] + (fraction * wanted[todo])[:, None] * R_WG[todo, :, 1]
        # Moved feasible poses seldom touch the cloud (none of about 40 per bin selection): no sample first.
        ok, closing_shifted = check_candidates(R_WG[todo], shifted, p_WP, gripper, params, obstacles, floor_z,
                                               checks, sample=False)
        p_out[todo[ok]], closing_out[todo[ok]] = shifted[ok], closing_shifted[ok]
        todo = todo[~ok]
    return p_out, closing_out


def nonzero_pairs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Returns ``np.nonzero`` of a 2-D mask (row-major order), via the faster ``np.flatnonzero``."""
    index = np.flatnonzero(mask)
    return np.divmod(index, mask.shape[1]) if mask.shape[1] else (index, index)


def closing_extent(R_WG: np.ndarray, p_WG: np.ndarray, closing: np.ndarray, p_WP: np.ndarray,
                   pairs: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Returns where the points between each pose's pads begin and end along its G_x.

    Args:
        R_WG: Rotations, shape (M, 3, 3).
        p_WG: Positions, shape (M, 3).
        closing: Which points lie between the pads, shape (M, N).
        p_WP: The points, shape (N, 3).
        pairs: ``nonzero_pairs(closing)``, where the caller has it already.

    Returns:
        (lo, hi): gripper-frame x of the nearest and farthest such point, shape (M,) each
        (inf and -inf where none lies between the pads).
    """
    m, n = nonzero_pairs(closing) if pairs is None else pairs
    x = _along(R_WG[:, :, 0], p_WG, p_WP, m, n)
    lo, hi = np.full(len(closing), np.inf), np.full(len(closing), -np.inf)
    if len(m):
        start = np.flatnonzero(np.concatenate(([True], m[1:] != m[:-1])))  # each pose's first pair (m is sorted)
        lo[m[start]], hi[m[start]] = np.minimum.reduceat(x, start), np.maximum.reduceat(x, start)
    return lo, hi


def _along(axis_W: np.ndarray, p_WG: np.ndarray, p_WP: np.ndarray, m: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Returns axis_W[m] . (p_WP[n] - p_WG[m]) for pairs (pose m, point n), shape (Q,).

    The products and sums are in the order of ``np.einsum("mj,mnj->mn", axis_W, p_WP[None] -
    p_WG[:, None])`` over all pairs, so each value equals that einsum's to the bit.
    """
    d = [p_WP[:, j][n] - p_WG[:, j][m] for j in range(3)]
    return (axis_W[:, 0][m] * d[0] + axis_W[:, 1][m] * d[1]) + axis_W[:, 2][m] * d[2]


def pads_outside(R_WG: np.ndarray, p_WG: np.ndarray, p_WP: np.ndarray, gripper: GripperModel,
                 params: GraspParams) -> np.ndarray:
    """Returns which poses keep both pads out from under the cloud's surfaces: no point lies
    within ``pad_cover`` (horizontally) of a pad's middle and above the pad (higher than its
    middle by half the pad's length).

    A pad under a surface is inside the object (or under an overhang): e.g. a lying bottle's
    end face between the pads and the other pad in the bottle, below its top. The cloud holds
    surfaces only, and a finger that reaches such a pad through a face the cameras see sparsely
    or not at all (the near side of a far object, under a leaning approach) touches no point.
    ``pad_cover`` is less than half a finger's thickness: a pad touching an object's side keeps
    the edge of its top that far away.

    Args:
        R_WG: Rotations, shape (F, 3, 3).
        p_WG: Positions, shape (F, 3).
        p_WP: Cloud points, shape (N, 3).
        gripper: The gripper model.
        params: ``pad_cover``.

    Returns:
        Shape (F,), True where neither pad lies under the cloud.
    """
    (x_lo, y_lo, z_lo), (x_hi, y_hi, z_hi) = gripper.closing_G
    boxes = gripper.boxes_G
    fingers = (boxes[np.argmin(np.abs(boxes[:, 1, 0] - x_lo))], boxes[np.argmin(np.abs(boxes[:, 0, 0] - x_hi))])  # beside the pads
    middle_G = np.array([[0.5 * (box[0, 0] + box[1, 0]), 0.5 * (y_lo + y_hi), 0.5 * (z_lo + z_hi)] for box in fingers])
    p_WM = (np.einsum("fij,kj->fki", R_WG, middle_G) + p_WG[:, None]).reshape(-1, 3)  # (2F, 3): both pads
    if len(p_WP) == 0 or len(p_WM) == 0:
        return np.ones(len(R_WG), dtype=bool)
    pairs = cKDTree(p_WM[:, :2]).sparse_distance_matrix(cKDTree(p_WP[:, :2]), params.pad_cover, output_type="ndarray")
    top = np.full(len(p_WM), -np.inf)
    np.maximum.at(top, pairs["i"], p_WP[pairs["j"], 2])  # the highest point over each pad
    return ~(top > p_WM[:, 2] + 0.5 * (y_hi - y_lo)).reshape(-1, 2).any(axis=1)


def center_candidates(
    R_WG: np.ndarray,
    p_WG: np.ndarray,
    closing: np.ndarray,
    p_WP: np.ndarray,
    gripper: GripperModel,
    params: GraspParams,
    obstacles: Sequence[Box],
    floor_z: float | None,
    checks: CloudChecks | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Shifts feasible poses along G_x to centre the points between the pads.

    A shifted pose replaces its original only if it is feasible too.

    Args:
        R_WG: Rotations, shape (F, 3, 3).
        p_WG: Positions, shape (F, 3).
        closing: Which points lie between the pads, shape (F, N).
        p_WP: Cloud points, shape (N, 3).
        gripper, params, obstacles, floor_z, checks: As for ``check_candidates``.

    Returns:
        (p_WG, closing) after centring.
    """
    lo, hi = closing_extent(R_WG, p_WG, closing, p_WP)
    shifted = p_WG + (0.5 * (lo + hi) - gripper.pad_center_G[0])[:, None] * R_WG[:, :, 0]
    ok, closing_shifted = check_candidates(R_WG, shifted, p_WP, gripper, params, obstacles, floor_z, checks,
                                           sample=False)  # as in deepen_candidates: few collide
    return np.where(ok[:, None], shifted, p_WG), np.where(ok[:, None], closing_shifted, closing)


def cost_terms(
    R_WG: np.ndarray,
    p_WG: np.ndarray,
    closing: np.ndarray,
    p_WP: np.ndarray,
    n_WP: np.ndarray,
    gripper: GripperModel,
    approach_W: np.ndarray | None,
    prefer: str | None,
    object_radius: float = 0.15,
    p_WT: np.ndarray | None = None,
    p_WB: np.ndarray | None = None,
) -> np.ndarray:
    """Returns the unweighted cost terms of feasible poses, shape (F, 6), ``COST_TERMS`` order.

    Args:
        R_WG: Rotations, shape (F, 3, 3).
        p_WG: Positions, shape (F, 3).
        closing: Which points lie between the pads, shape (F, N).
        p_WP: Cloud points, shape (N, 3).
        n_WP: Their normals, shape (N, 3).
        gripper: The gripper model.
        approach_W: Preferred approach direction, or None.
        prefer: Preferred part of the object (``PREFERENCES``), or None.
        object_radius: Radius of "the object" around a grasp centre (m), for the balance and lever terms.
        p_WT: The target object's points, for the preference, balance and lever terms (default: all).
        p_WB: The whole object's points when the target is part of it, for the lever term (default: p_WT).
    """
    if len(p_WG) > 1 and len(p_WG) * len(p_WP) > 1 << 16:  # by rows: each row's terms depend on it alone
        return _by_rows(cost_terms, len(p_WG), len(p_WP), R_WG, p_WG, closing, p_WP=p_WP, n_WP=n_WP,
                        gripper=gripper, approach_W=approach_W, prefer=prefer, object_radius=object_radius,
                        p_WT=p_WT, p_WB=p_WB, block=1 << 15)
    f, n = nonzero_pairs(closing)  # the sums below run over the points between the pads only
    count = np.bincount(f, minlength=len(closing)).astype(float)
    n_x = _along(R_WG[:, :, 0], np.zeros((len(R_WG), 3)), n_WP, f, n)
    antipodal = 1.0 - np.bincount(f, n_x**2, minlength=len(closing)) / count
    orientation = np.zeros(len(R_WG)) if approach_W is None else 0.5 * (1.0 - R_WG[:, :, 1] @ approach_W)
    p_WC = p_WG + R_WG @ gripper.pad_center_G  # grasp centres
    p_WT = p_WP if p_WT is None else p_WT
    preference, part = _preference(p_WC, p_WT, prefer)
    centroid = np.stack([np.bincount(f, p_WP[n, j], minlength=len(closing)) for j in range(3)], axis=1) / count[:, None]
    centering = np.linalg.norm(centroid - p_WC, axis=1) / (0.5 * gripper.opening)
    balance = _balance(R_WG[:, :, 0], p_WC, p_WT[part], object_radius)
    lever = _lever(R_WG[:, :, 0], p_WC, p_WT if p_WB is None else p_WB, object_radius)
    return np.stack([antipodal, orientation, preference, centering, balance, lever], axis=1)


def _preference(p_WC: np.ndarray, p_WP: np.ndarray, prefer: str | None) -> tuple[np.ndarray, np.ndarray]:
    """Returns the preference term of grasp centres, and which points make up the preferred part.

    The object's height is the cloud's z range; the term is the grasp centre's height offset
    from the target height (``PREFERENCES``) over half the object's height.

    Returns:
        (term, part): shape (F,) and a mask of the points, shape (N,) (all for None).
    """
    fraction = PREFERENCES[prefer]
    if fraction is None:
        return np.zeros(len(p_WC)), np.ones(len(p_WP), dtype=bool)
    z_lo, z_hi = p_WP[:, 2].min(), p_WP[:, 2].max()
    z_mid, half = 0.5 * (z_lo + z_hi), max(0.5 * (z_hi - z_lo), 1e-3)
    term = np.abs(p_WC[:, 2] - (z_lo + fraction * (z_hi - z_lo))) / half
    if fraction > 0.5:
        return term, p_WP[:, 2] >= z_mid
    if fraction < 0.5:
        return term, p_WP[:, 2] <= z_mid
    return term, np.ones(len(p_WP), dtype=bool)


def _balance(Gx_W: np.ndarray, p_WC: np.ndarray, p_WP: np.ndarray, object_radius: float) -> np.ndarray:
    """Returns the distance of the nearby points' centroid from each closing axis / BALANCE_SCALE.

    Args:
        Gx_W: Closing axes, shape (F, 3).
        p_WC: Grasp centres on them, shape (F, 3).
        p_WP: The object's (or its preferred part's) points, shape (N, 3).
        object_radius: Points this close to a grasp centre count (m).
    """
    cross = np.einsum("fj,nj->fn", p_WC, p_WP)
    squared = np.sum(p_WP**2, axis=1)[None] - 2.0 * cross + np.sum(p_WC**2, axis=1)[:, None]
    near = squared <= object_radius**2  # (F, N)
    count = np.count_nonzero(near, axis=1)
    centroid = (near.astype(float) @ p_WP) / np.maximum(count, 1.0)[:, None]  # a sum: BLAS, not einsum
    offset = np.where((count > 0)[:, None], centroid - p_WC, 0.0)
    offset -= np.sum(offset * Gx_W, axis=1, keepdims=True) * Gx_W
    return np.linalg.norm(offset, axis=1) / BALANCE_SCALE


def extent_center(p_WP: np.ndarray) -> np.ndarray:
    """Returns an object's estimated centre of mass from its seen points: the centre of their
    extent along their principal axes in the floor plane (an oriented bounding box), at the
    middle of their height.

    The cameras see the top faces and the faces turned to them, so the points' centroid leans
    towards those; the extent's middle depends only on the outermost points seen
    (benchmarks/center_of_mass.py measures the estimates). Only its horizontal part enters
    the lever term.

    Args:
        p_WP: The object's points, shape (N, 3), N >= 1.
    """
    xy = _extent_centers(p_WP[:, :2], np.ones((1, len(p_WP)), dtype=bool))[0]
    return np.array([xy[0], xy[1], 0.5 * (p_WP[:, 2].min() + p_WP[:, 2].max())])


def _extent_centers(xy: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Returns, per row of a mask, the middle of the masked points' extent along their own
    principal axes in the plane, shape (F, 2) (a row with no point: the origin).

    Args:
        xy: Points in the floor plane, shape (N, 2).
        rows: Which points each estimate takes, shape (F, N).
    """
    weights = rows.astype(float)
    x, y = xy[:, 0], xy[:, 1]
    count = np.maximum(weights.sum(axis=1), 1.0)
    # Elementwise sums over (F, N) (a matrix product with two columns runs slower here).
    m_x, m_y = (weights * x).sum(axis=1) / count, (weights * y).sum(axis=1) / count
    a = (weights * (x * x)).sum(axis=1) / count - m_x**2
    b = (weights * (x * y)).sum(axis=1) / count - m_x * m_y
    c = (weights * (y * y)).sum(axis=1) / count - m_y**2
    angle = 0.5 * np.arctan2(2.0 * b, a - c)  # the principal axes of the 2x2 covariance
    cos, sin = np.cos(angle), np.sin(angle)
    found = rows.any(axis=1)
    middle = np.stack([m_x, m_y], axis=1)
    for e_x, e_y in ((cos, sin), (-sin, cos)):
        u = x[None] * e_x[:, None] + y[None] * e_y[:, None]  # (F, N): each point along the row's axis
        lo, hi = np.where(rows, u, np.inf).min(axis=1), np.where(rows, u, -np.inf).max(axis=1)
        shift = np.where(found, 0.5 * (lo + hi) - (e_x * m_x + e_y * m_y), 0.0)  # from the row's mean
        middle += shift[:, None] * np.stack([e_x, e_y], axis=1)
    return middle


def _lever(Gx_W: np.ndarray, p_WC: np.ndarray, p_WP: np.ndarray, object_radius: float) -> np.ndarray:
    """Returns the lever of gravity about each closing axis / BALANCE_SCALE: the offset of the
    object's estimated centre of mass (``extent_center`` of its points within ``object_radius`` of
    the grasp centre, horizontally) from the grasp centre along G_x x z_W: horizontal, and
    perpendicular to the axis.

    The torque of the weight m g about the axis through p_WC along G_x is m g (c - p_WC) . (G_x x z_W):
    an offset straight below or above the axis, or along it, costs nothing, and an axis nearer the
    vertical has a shorter lever (|G_x x z_W| is the sine of its angle from z_W).

    Args:
        Gx_W: Closing axes, shape (F, 3).
        p_WC: Grasp centres on them, shape (F, 3).
        p_WP: The object's points, shape (N, 3).
        object_radius: Points this close to a grasp centre count (m).
    """
    if len(p_WP) == 0 or len(p_WC) == 0:
        return np.zeros(len(p_WC))
    d_x, d_y = p_WP[None, :, 0] - p_WC[:, None, 0], p_WP[None, :, 1] - p_WC[:, None, 1]
    near = d_x**2 + d_y**2 <= object_radius**2  # (F, N)
    c_W = np.where(near.any(axis=1)[:, None], _extent_centers(p_WP[:, :2], near), p_WC[:, :2])
    r = c_W - p_WC[:, :2]
    return np.abs(r[:, 0] * Gx_W[:, 1] - r[:, 1] * Gx_W[:, 0]) / BALANCE_SCALE  # r . (G_x x z_W)


def _result(
    R_WG: np.ndarray,
    p_WG: np.ndarray,
    closing: np.ndarray,
    terms: np.ndarray,
    params: GraspParams,
    num_candidates: int,
    p_WP: np.ndarray,
) -> GraspResult:
    """Returns the result for the feasible poses: the cheapest one, and all of them."""
    cost = terms @ params.weights()
    best = int(np.argmin(cost))
    X = np.zeros((len(p_WG), 4, 4))
    X[:, :3, :3], X[:, :3, 3], X[:, 3, 3] = R_WG, p_WG, 1.0
    x_G = (p_WP[closing[best]] - p_WG[best]) @ R_WG[best, :, 0]
    return GraspResult(
        found=True,
        X_WG=RigidTransform(RotationMatrix(R_WG[best]), p_WG[best]),
        cost=float(cost[best]),
        terms={name: float(v) for name, v in zip(COST_TERMS, terms[best])},
        num_candidates=num_candidates,
        num_feasible=len(p_WG),
        width=float(np.ptp(x_G)),
        candidate_X_WG=X,
        candidate_costs=cost,
        candidate_terms={name: terms[:, i] for i, name in enumerate(COST_TERMS)},
    )


def object_between_fingers(X_WG: RigidTransform, object_box: Box, gripper: GripperModel | None = None) -> bool:
    """Tells whether an object's box reaches into the space between the (open) finger pads.

    Args:
        X_WG: The gripper's pose.
        object_box: The object's bounding box in world (``spawning.object_box``).
        gripper: The gripper model (default: the WSG 50 fully open).
    """
    gripper = gripper or wsg_gripper_model()
    return bool(_overlaps_in_G(X_WG, gripper.closing_G[None], object_box)[0])


def fingers_straddle(X_WG: RigidTransform, object_box: Box, gripper: GripperModel | None = None) -> bool:
    """Tells whether open fingers at X_WG straddle an object: it is between them, in neither.

    Args:
        X_WG: The gripper's pose.
        object_box: The object's bounding box in world.
        gripper: The gripper model (default: the WSG 50 fully open).
    """
    gripper = gripper or wsg_gripper_model()
    in_fingers = _overlaps_in_G(X_WG, gripper.boxes_G, object_box).any()
    return object_between_fingers(X_WG, object_box, gripper) and not in_fingers


def gripper_overlaps(X_WG: RigidTransform, box: Box, gripper: GripperModel | None = None) -> bool:
    """Tells whether a gripper at X_WG (its boxes or the space between its pads) overlaps a box.

    Args:
        X_WG: The gripper's pose.
        box: A box in world.
        gripper: The gripper model (default: the WSG 50 fully open).
    """
    gripper = gripper or wsg_gripper_model()
    bounds = np.concatenate([gripper.boxes_G, gripper.closing_G[None]])
    return bool(_overlaps_in_G(X_WG, bounds, box).any())


def _overlaps_in_G(X_WG: RigidTransform, bounds_G: np.ndarray, box: Box) -> np.ndarray:
    """Returns which boxes [lower, upper] in G overlap a world box, shape (B,)."""
    R_WG = X_WG.rotation().matrix()
    p_WA = X_WG.multiply(bounds_G.mean(axis=1).T).T
    half_A = 0.5 * (bounds_G[:, 1] - bounds_G[:, 0])
    R_WB, p_WB = box.X_WB.rotation().matrix(), box.X_WB.translation()
    return boxes_overlap(R_WG[None], p_WA, half_A, R_WB[None], p_WB[None], 0.5 * np.asarray(box.size)[None])


def gripper_boxes(X_WG: RigidTransform, gripper: GripperModel | None = None) -> list[Box]:
    """Returns a gripper model's collision boxes posed at X_WG (e.g. a giver's gripper as obstacles).

    Args:
        X_WG: The gripper's pose.
        gripper: The model at the gripper's opening (``wsg_gripper_model(opening / 2)``).
    """
    gripper = gripper or wsg_gripper_model()
    return [
        Box(X_WG.multiply(RigidTransform(bounds.mean(axis=0))), bounds[1] - bounds[0]) for bounds in gripper.boxes_G
    ]


def remove_gripper_points(
    cloud: PointCloud, X_WG: RigidTransform, gripper: GripperModel | None = None, margin: float = 0.01
) -> PointCloud:
    """Drops the points on a gripper: the paper's split of a hand-over cloud into object and gripper.

    Args:
        cloud: A world-frame cloud (e.g. of the hand-over zone).
        X_WG: The gripper's pose.
        gripper: The model at the gripper's opening.
        margin: Growth of the gripper's boxes (m).

    Returns:
        The points outside the grown boxes, with their other fields.
    """
    on_gripper = points_in_boxes(cloud.xyzs().T, gripper_boxes(X_WG, gripper), margin)
    return subset(cloud, ~on_gripper)


def flipped_grasp(X_WG: RigidTransform) -> RigidTransform:
    """Returns the same parallel-jaw grasp with the fingers swapped: X_WG turned half a turn about G_y."""
    return X_WG @ RigidTransform(RotationMatrix.MakeYRotation(np.pi))


def closest_equivalent_grasp(X_WG: RigidTransform, X_WG_reference: RigidTransform) -> RigidTransform:
    """Returns X_WG or its finger-swapped twin, whichever needs less rotation from a reference pose.

    Args:
        X_WG: A grasp pose.
        X_WG_reference: E.g. the gripper's current pose (less wrist turning to get there).
    """
    flipped = flipped_grasp(X_WG)
    angle = [X_WG_reference.rotation().InvertAndCompose(X.rotation()).ToAngleAxis().angle() for X in (X_WG, flipped)]
    return X_WG if angle[0] <= angle[1] else flipped


def open_gripper() -> GripperModel:
    """Returns the gripper model opened as wide as ``bimanual.skills.trajectories.WSG_OPEN`` commands."""
    return wsg_gripper_model(0.5 * WSG_OPEN)

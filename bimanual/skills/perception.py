"""Point clouds: fuse the cameras' world-frame clouds, crop them to a region, fit normals.

``region_cloud(station, context, scenario, "bin_left", remove_walls=True)`` is the cloud a
grasp planner works on: every camera of the region cropped, with normals that point out of
the surfaces (toward the camera that saw them), fused, down-sampled and without the bin.
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Sequence

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from pydrake.geometry import Box as BoxShape
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import GetScopedFrameByName
from pydrake.multibody.plant import MultibodyPlant
from pydrake.perception import BaseField, Concatenate, Fields, PointCloud
from pydrake.systems.framework import Context, Diagram
from pydrake.systems.sensors import CameraConfig

from bimanual.station.geometry import Box, box_contains
from bimanual.station.scenario import Region, Scenario
from bimanual.station.builder import region_pose


def fuse_clouds(clouds: list[PointCloud]) -> PointCloud:
    """Returns one cloud holding the finite points of several world-frame clouds.

    Args:
        clouds: Clouds in the same (world) frame, e.g. the ``<camera>.point_cloud`` outputs.

    Returns:
        Their concatenation without the non-finite points (pixels that saw nothing).
    """
    fused = Concatenate(clouds)
    keep = np.all(np.isfinite(fused.xyzs()), axis=0)
    return subset(fused, keep)


def crop_to_region(cloud: PointCloud, X_WR: RigidTransform, region: Region) -> PointCloud:
    """Returns the points of a world-frame cloud that lie inside a region's box.

    Args:
        cloud: A cloud in world.
        X_WR: The pose of the region's frame in world (``bimanual.station.builder.region_pose``).
        region: The region (its box is axis-aligned in its own frame).

    Returns:
        The points inside the box, with their other fields.
    """
    p_RP = X_WR.inverse().multiply(cloud.xyzs()).T
    return subset(cloud, box_contains(p_RP, region.center, region.size))


def subset(cloud: PointCloud, keep: np.ndarray) -> PointCloud:
    """Returns a new cloud with the points where ``keep`` is True (all fields kept)."""
    fields = cloud.fields()
    subset = PointCloud(int(keep.sum()), fields)
    subset.mutable_xyzs()[:] = cloud.xyzs()[:, keep]
    if cloud.has_rgbs():
        subset.mutable_rgbs()[:] = cloud.rgbs()[:, keep]
    if cloud.has_normals():
        subset.mutable_normals()[:] = cloud.normals()[:, keep]
    return subset


def camera_pose(plant: MultibodyPlant, plant_context: Context, camera: CameraConfig) -> RigidTransform:
    """Returns X_WC, the world pose of a camera's body (its ``X_PB`` on its base frame).

    Args:
        plant: The station's plant.
        plant_context: The plant's context.
        camera: The camera's config.

    Returns:
        The camera body's pose in world.
    """
    X_PB = camera.X_PB.GetDeterministicValue()
    base = camera.X_PB.base_frame or "world"
    if base == "world":
        return X_PB
    return GetScopedFrameByName(plant, base).CalcPoseInWorld(plant_context).multiply(X_PB)


def camera_cloud(
    cloud: PointCloud,
    X_WR: RigidTransform,
    region: Region,
    p_WC: np.ndarray,
    voxel_size: float,
    normal_radius: float,
    walls: Sequence[Box] | None = None,
    wall_margin: float = 0.01,
    no_normals: Sequence[Box] = (),
    thin_size: float | None = None,
    reuse: LookReuse | None = None,
) -> PointCloud:
    """Crops one camera's world-frame cloud to a region and gives it outward normals.

    Normals come from a plane fit to each point's neighbourhood (``EstimateNormals``) and
    are turned toward the camera that saw the point (``FlipNormalsTowardPoint``). The points
    inside a ``no_normals`` box get no fit (their normal points at the camera), which saves the
    fit where no consumer reads a normal (e.g. an arm's own gripper). A point farther than
    ``normal_radius`` from every such box has every neighbour of its fit outside them, so its
    normal is the one it gets without the boxes (but where two neighbours tie for the last of
    the 30 nearest: the search may take the other, which turns a rare point's normal by about
    1e-3).

    Args:
        cloud: The camera's ``<camera>.point_cloud`` (world frame; may hold non-finite points).
        X_WR: The region frame's pose in world.
        region: The region to crop to.
        p_WC: The camera's position in world.
        voxel_size: The cloud is thinned to voxels of half this size before fitting normals
            (unless ``thin_size`` says otherwise).
        normal_radius: Neighbourhood radius of the plane fit (m).
        walls: If given, the bin's walls and floor (and these boxes) are removed first
            (``remove_bin_walls``): they are most of the points, so the normal fit gets cheaper.
        wall_margin: How far (m) kept points stay from the walls and floor.
        no_normals: Boxes whose points get no plane fit (see above).
        thin_size: Edge (m) of the thinning voxels, if not half of ``voxel_size``: the fit's cost
            grows with the thinned points (a third as many at the whole voxel as at half of it).
        reuse: If given, a look showing the points of the last fitted look of this camera with
            these settings (``no_normals`` boxes included) gets that look's cloud (``LookReuse``).

    Returns:
        The cropped cloud with unit normals (points outside the ``no_normals`` boxes whose
        normal could not be fit dropped).
    """
    cropped = _crop(cloud, X_WR, region, walls, wall_margin)
    if cropped.size() == 0:
        return _with_normals(cropped)
    thin = 0.5 * voxel_size if thin_size is None else thin_size
    key = None if reuse is None else _look_key(p_WC, X_WR, region, (voxel_size, normal_radius, thin, walls is None,
                                                                    wall_margin), no_normals)
    seen = None if key is None else reuse.seen(key, cropped)
    if seen is not None:
        return seen
    thinned = fit_normals(cropped.VoxelizedDownSample(thin), p_WC, normal_radius, no_normals)
    fitted = subset(thinned, np.all(np.isfinite(thinned.normals()), axis=0))
    if key is not None:
        reuse.keep(key, cropped, fitted)
    return fitted


def _look_key(p_WC: np.ndarray, X_WR: RigidTransform, region: Region, settings: tuple,
              no_normals: Sequence[Box]) -> tuple:
    """Returns what a camera's look is reused under (``LookReuse``): the camera, the region and
    its pose, the thinning and fit settings, the ``no_normals`` boxes."""
    boxes = tuple((box.X_WB.GetAsMatrix34().tobytes(), np.asarray(box.size, float).tobytes()) for box in no_normals)
    return (np.asarray(p_WC, float).tobytes(), X_WR.GetAsMatrix34().tobytes(), tuple(region.center),
            tuple(region.size), settings, boxes)


@dc.dataclass
class LookReuse:
    """Gives a camera's last fitted cloud back while the camera sees the same points (``camera_cloud``).

    A pile at rest renders its points about a micrometre apart from one look to the next (the
    contact solver's creep), so a look whose cropped points (the same count, in the same order,
    colours equal) all lie within ``tolerance`` of those of the look last thinned and fitted gets
    that look's cloud back (the same object: ``fuse_camera_clouds`` copies it, nothing changes
    it) instead of a new thinning and normal fit. Compared with the fitted look, not the one
    before, so slow drift still refits once it adds up to ``tolerance``.

    Attributes:
        tolerance: Largest coordinate difference (m) of a point seen again.
        hits: Looks given back.
        misses: Looks thinned and fitted.
    """

    tolerance: float
    hits: int = 0
    misses: int = 0
    _last: dict = dc.field(default_factory=dict, repr=False)  # key -> (xyzs, rgbs or None, fitted cloud)

    def seen(self, key: tuple, cropped: PointCloud) -> PointCloud | None:
        """Returns the fitted cloud of the look kept under ``key`` if ``cropped`` shows the same points, else None."""
        last = self._last.get(key)
        xyz = cropped.xyzs()
        same = (last is not None and last[0].shape == xyz.shape
                and (last[1] is None) == (not cropped.has_rgbs())
                and (last[1] is None or np.array_equal(last[1], cropped.rgbs()))
                and float(np.max(np.abs(last[0] - xyz), initial=0.0)) <= self.tolerance)
        self.hits += same
        return last[2] if same else None

    def keep(self, key: tuple, cropped: PointCloud, fitted: PointCloud) -> None:
        """Keeps a look just thinned and fitted, as the one later looks under ``key`` are compared with."""
        self.misses += 1
        self._last[key] = (cropped.xyzs().copy(), cropped.rgbs().copy() if cropped.has_rgbs() else None, fitted)


def fit_normals(cloud: PointCloud, p_WC: np.ndarray, normal_radius: float,
                no_normals: Sequence[Box] = ()) -> PointCloud:
    """Returns a cloud with normals fit to its points' neighbourhoods, turned toward the camera.

    Args:
        cloud: A thinned camera cloud (world frame).
        p_WC: The camera's position in world.
        normal_radius: Neighbourhood radius of the plane fit (m).
        no_normals: The points inside these boxes get no fit: their normal points at the camera.

    Returns:
        ``cloud`` itself with normals added, or, with points skipped, a copy (non-finite normals
        where a fit failed).
    """
    skip = points_in_boxes(cloud.xyzs().T, no_normals) if no_normals else np.zeros(cloud.size(), dtype=bool)
    fit = subset(cloud, ~skip) if skip.any() else cloud
    fit.EstimateNormals(radius=normal_radius, num_closest=30)
    fit.FlipNormalsTowardPoint(np.asarray(p_WC, dtype=np.float32))
    if fit is cloud:
        return cloud
    out = _with_normals(cloud)
    out.mutable_normals()[:, ~skip] = fit.normals()
    toward = np.asarray(p_WC, dtype=np.float32)[:, None] - out.xyzs()[:, skip]
    out.mutable_normals()[:, skip] = toward / np.maximum(np.linalg.norm(toward, axis=0), 1e-9)
    return out


def exact_normal_clearance(voxel_size: float = 0.005, normal_radius: float = 0.01) -> float:
    """Returns how far (m) a fused point must lie from every ``no_normals`` box to keep its normal
    (``camera_cloud``: but for ties among a point's nearest neighbours).

    A fused point averages the points of its voxel (``fuse_camera_clouds``), which lie within
    the voxel's diagonal of it; each of those keeps its normal at ``normal_radius`` from the
    boxes (``camera_cloud``).
    """
    return normal_radius + float(np.sqrt(3.0)) * voxel_size


def _crop(cloud: PointCloud, X_WR: RigidTransform, region: Region, walls: Sequence[Box] | None,
          wall_margin: float) -> PointCloud:
    """Returns the finite points of a raw cloud inside a region, less its walls if given.

    The same points, in the same order, as ``crop_to_region(fuse_clouds([cloud]), ...)`` then
    ``remove_bin_walls``, in one pass: only the points near the region (``_near_region``) are
    transformed into its frame and tested there as ``crop_to_region`` tests them, and only the
    kept points are copied (a raw cloud is every pixel of the camera; most of them are dropped).
    """
    xyz = cloud.xyzs()
    near = _near_region(xyz, X_WR, region)
    p_RP = X_WR.inverse().multiply(xyz[:, near])  # (3, N)
    inside = _rows_in_box(p_RP, np.asarray(region.center, dtype=float), 0.5 * np.asarray(region.size, dtype=float))
    keep, p_RP = near[inside], p_RP[:, inside]
    if walls is not None:
        keep = keep[_rows_between(p_RP, *_wall_bounds(region, wall_margin))]
        clear = ~points_in_boxes(xyz[:, keep].T, walls, wall_margin)
        keep = keep[clear]
    mask = np.zeros(cloud.size(), dtype=bool)
    mask[keep] = True
    return subset(cloud, mask)


NEAR_REGION_MARGIN = 1e-4
"""Growth (m) of a region's world bounding box in ``_near_region``: far more than the rounding of
float32 coordinates and of the transform into the region's frame, so no point inside is missed."""


def _near_region(xyz: np.ndarray, X_WR: RigidTransform, region: Region) -> np.ndarray:
    """Returns the indices (ascending) of the points of a raw cloud in the region's world bounding box.

    The box of the region's eight corners in world, grown by ``NEAR_REGION_MARGIN``, holds every
    point inside the region, and tested on the float32 coordinates it costs a few comparisons per
    point instead of a transform (non-finite points fail every comparison). Each axis tests only
    the points the axes before it kept.

    Args:
        xyz: The cloud's points in world, shape (3, N) (float32, may hold non-finite points).
        X_WR: The region frame's pose in world.
        region: The region.
    """
    half = 0.5 * np.asarray(region.size, dtype=float)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half + region.center
    p_WK = X_WR.multiply(corners.T)
    lower = p_WK.min(axis=1) - NEAR_REGION_MARGIN
    upper = p_WK.max(axis=1) + NEAR_REGION_MARGIN
    near = np.arange(xyz.shape[1])
    for axis in np.argsort(upper - lower):  # the narrowest extent first: usually the most selective
        c = xyz[axis, near] if len(near) < xyz.shape[1] else xyz[axis]
        near = near[(c >= np.float32(lower[axis])) & (c <= np.float32(upper[axis]))]
    return near


def _off_walls(p_RP: np.ndarray, region: Region, margin: float) -> np.ndarray:
    """Returns which points (region frame, (N, 3)) keep ``margin`` from a bin region's side faces and bottom."""
    lower, upper = _wall_bounds(region, margin)
    return np.all((p_RP >= lower) & (p_RP <= upper), axis=1)


def _wall_bounds(region: Region, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Returns the corners (region frame) of the part of a bin region ``margin`` from its side faces and bottom."""
    center = np.asarray(region.center, dtype=float)
    size = np.asarray(region.size, dtype=float)
    return center - 0.5 * size + margin, center + 0.5 * size - np.array([margin, margin, 0.0])


def _rows_in_box(p_RP: np.ndarray, center: np.ndarray, half: np.ndarray) -> np.ndarray:
    """``box_contains`` (``|p - center| <= half``) on points as columns, shape (3, N), axis by axis
    on the rows: the same comparisons, faster than ``all()`` over rows of three."""
    ok = np.abs(p_RP[0] - center[0]) <= half[0]
    for axis in (1, 2):
        ok &= np.abs(p_RP[axis] - center[axis]) <= half[axis]
    return ok


def _rows_between(p_RP: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """``_off_walls``'s test (``lower <= p <= upper``) on points as columns, shape (3, N), axis by axis."""
    ok = (p_RP[0] >= lower[0]) & (p_RP[0] <= upper[0])
    for axis in (1, 2):
        ok &= (p_RP[axis] >= lower[axis]) & (p_RP[axis] <= upper[axis])
    return ok


def fuse_camera_clouds(
    clouds: Sequence[PointCloud],
    p_WC: Sequence[np.ndarray],
    X_WR: RigidTransform,
    region: Region,
    voxel_size: float = 0.005,
    normal_radius: float = 0.01,
    walls: Sequence[Box] | None = None,
    wall_margin: float = 0.01,
    no_normals: Sequence[Box] = (),
    thin_size: float | None = None,
    reuse: LookReuse | None = None,
) -> PointCloud:
    """Returns a region's fused cloud with outward normals, from its cameras' raw clouds.

    Per camera: ``camera_cloud`` (crop, optionally drop the walls, fit normals toward that
    camera); then fuse, down-sample to ``voxel_size`` voxels and renormalize the normals.
    Controllers call this on their camera input ports; ``region_cloud`` on a station.

    Args:
        clouds: The cameras' world-frame clouds.
        p_WC: The cameras' positions, in the same order.
        X_WR: The region frame's pose in world.
        region: The region.
        voxel_size: Edge of the down-sampling voxels (m).
        normal_radius: Neighbourhood radius of the normal fit (m).
        walls: If given, remove the bin's walls and floor and these boxes (``camera_cloud``).
        wall_margin: How far (m) kept points stay from the walls and floor.
        no_normals: Boxes whose points get no plane fit (``camera_cloud``): the fused points
            ``exact_normal_clearance`` or farther from them have the normals they have without.
        thin_size: Each camera's thinning voxel (m) before the fit, if not half of ``voxel_size``.
        reuse: Gives back a camera's last fitted cloud while it sees the same points (``LookReuse``).

    Returns:
        A world-frame cloud with XYZs, unit normals and, when the cameras' clouds have them, RGBs.
    """
    per_camera = [camera_cloud(c, X_WR, region, p, voxel_size, normal_radius, walls, wall_margin, no_normals,
                               thin_size, reuse)
                  for c, p in zip(clouds, p_WC)]
    fused = Concatenate(per_camera).VoxelizedDownSample(voxel_size) if per_camera else _with_normals(PointCloud(0))
    _normalize_normals(fused)
    return fused


def region_cloud(
    station: Diagram,
    station_context: Context,
    scenario: Scenario,
    region_name: str,
    voxel_size: float = 0.005,
    normal_radius: float = 0.01,
    remove_walls: bool = False,
    wall_margin: float = 0.01,
) -> PointCloud:
    """Returns the fused, cropped, down-sampled cloud of a region with outward normals.

    Evaluates the region's cameras on the station and fuses them (``fuse_camera_clouds``).

    Args:
        station: A station from ``make_station(scenario)``.
        station_context: The station's context (its plant state is what the cameras see).
        scenario: The scenario the station was built from.
        region_name: A key of ``scenario.regions``.
        voxel_size: Edge of the down-sampling voxels (m).
        normal_radius: Neighbourhood radius of the normal fit (m).
        remove_walls: Also drop the points on the region frame's model (a bin's walls and
            floor), see ``remove_bin_walls``.
        wall_margin: How far (m) kept points stay from the walls and floor.

    Returns:
        A world-frame cloud with XYZs, RGBs and unit normals.
    """
    region = scenario.regions[region_name]
    plant = station.GetSubsystemByName("plant")
    plant_context = station.GetSubsystemContext(plant, station_context)
    X_WR = region_pose(plant, plant_context, region)
    clouds = [station.GetOutputPort(f"{name}.point_cloud").Eval(station_context) for name in region.cameras]
    p_WC = [camera_pose(plant, plant_context, scenario.camera(name)).translation() for name in region.cameras]
    walls = region_model_boxes(station, station_context, region) if remove_walls else None
    return fuse_camera_clouds(clouds, p_WC, X_WR, region, voxel_size, normal_radius, walls, wall_margin)


def object_members(cloud: PointCloud, spacing: float = 0.012, min_points: int = 20) -> list[np.ndarray]:
    """Splits a cloud (bin walls removed) into objects: groups of points linked by short hops.

    Two points belong to the same object if a chain of points, each within ``spacing`` of the
    next, joins them (connected components of the ``spacing``-neighbour graph, via a KD-tree).

    Args:
        cloud: A cloud, e.g. ``region_cloud(..., remove_walls=True)``.
        spacing: Largest hop within one object (m); a little more than the voxel size.
        min_points: Smaller groups are dropped as noise.

    Returns:
        Each object's point indices into ``cloud``, largest object first.
    """
    p_WP = cloud.xyzs().T
    if len(p_WP) == 0:
        return []
    pairs = cKDTree(p_WP).query_pairs(spacing, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(p_WP), len(p_WP)))
    count, labels = connected_components(graph, directed=False)
    sizes = np.bincount(labels, minlength=count)
    order = [label for label in np.argsort(-sizes, kind="stable") if sizes[label] >= min_points]
    return [np.flatnonzero(labels == label) for label in order]


def segment_objects(cloud: PointCloud, spacing: float = 0.012, min_points: int = 20) -> list[PointCloud]:
    """Returns the objects of a cloud (``object_members``) as clouds (all fields kept), largest first."""
    clouds = []
    for members in object_members(cloud, spacing, min_points):
        keep = np.zeros(cloud.size(), dtype=bool)
        keep[members] = True
        clouds.append(subset(cloud, keep))
    return clouds


def remove_bin_walls(
    cloud: PointCloud,
    X_WR: RigidTransform,
    region: Region,
    margin: float = 0.01,
    boxes: Sequence[Box] = (),
) -> PointCloud:
    """Drops the points on a bin's walls and floor.

    Keeps the points at least ``margin`` inside the region's side faces and above its bottom
    face (a bin region is the bin's inside, so those faces are the walls and the floor), and
    at least ``margin`` away from every box in ``boxes`` (e.g. a ramp inside the bin).

    Args:
        cloud: A world-frame cloud.
        X_WR: The region frame's pose in world.
        region: The bin's region.
        margin: Clearance from walls, floor and boxes (m).
        boxes: Further obstacles whose points to drop (``region_model_boxes``).

    Returns:
        The remaining points, with their other fields.
    """
    p_WP = cloud.xyzs().T
    keep = _off_walls(X_WR.inverse().multiply(p_WP.T).T, region, margin)
    keep &= ~points_in_boxes(p_WP, boxes, margin)
    return subset(cloud, keep)


def points_in_boxes(p_WP: np.ndarray, boxes: Sequence[Box], margin: float = 0.0) -> np.ndarray:
    """Returns which points lie inside any of the boxes grown by ``margin``.

    Args:
        p_WP: Points in world, shape (N, 3).
        boxes: The boxes.
        margin: Growth of every half size (m).

    Returns:
        Boolean mask, shape (N,).
    """
    inside = np.zeros(len(p_WP), dtype=bool)
    xyz_W = np.asarray(p_WP, dtype=float).T  # (3, N)
    for box in boxes:
        p_BP = box.X_WB.inverse().multiply(xyz_W)  # (3, N)
        half = 0.5 * np.asarray(box.size) + margin
        in_box = np.abs(p_BP[0]) <= half[0]  # axis by axis: faster than all() over an axis of three
        for axis in (1, 2):
            in_box &= np.abs(p_BP[axis]) <= half[axis]
        inside |= in_box
    return inside


def region_model_boxes(station: Diagram, station_context: Context, region: Region) -> list[Box]:
    """Returns the collision boxes of the model whose frame a region is expressed in.

    For a bin region (frame ``bin_left::bin_base``) these are the bin's floor, walls and any
    other box; for a world-frame region there are none.

    Args:
        station: A station.
        station_context: Its context.
        region: The region.

    Returns:
        The model's collision boxes, posed in world.
    """
    if region.frame == "world" or "::" not in region.frame:
        return []
    return model_collision_boxes(station, station_context, region.frame.split("::", 1)[0])


def model_collision_boxes(station: Diagram, station_context: Context, model_instance: str) -> list[Box]:
    """Returns the box-shaped collision geometries of a model instance, posed in world.

    Args:
        station: A station (it holds subsystems ``plant`` and ``scene_graph``).
        station_context: Its context.
        model_instance: The model instance's name, e.g. ``bin_left``.

    Returns:
        One ``Box`` per box collision geometry of the instance's bodies.
    """
    plant = station.GetSubsystemByName("plant")
    plant_context = station.GetSubsystemContext(plant, station_context)
    inspector = station.GetSubsystemByName("scene_graph").model_inspector()
    boxes = []
    for index in plant.GetBodyIndices(plant.GetModelInstanceByName(model_instance)):
        body = plant.get_body(index)
        X_WB = body.EvalPoseInWorld(plant_context)
        for geometry_id in plant.GetCollisionGeometriesForBody(body):
            shape = inspector.GetShape(geometry_id)
            if isinstance(shape, BoxShape):
                X_BG = inspector.GetPoseInFrame(geometry_id)
                boxes.append(Box(X_WB.multiply(X_BG), np.array(shape.size())))
    return boxes


def _normalize_normals(cloud: PointCloud) -> None:
    """Scales a cloud's normals to unit length in place (averaging shortens them)."""
    if cloud.size() == 0:
        return
    normals = cloud.mutable_normals()
    length = np.linalg.norm(normals, axis=0)
    normals[:] = normals / np.maximum(length, 1e-9)


def _with_normals(cloud: PointCloud) -> PointCloud:
    """Returns an empty-or-not copy of a cloud with a normal field added, and RGB where the cloud has it.

    The fields follow the camera's (``<camera>.depth_point_cloud`` has no RGB), so ``Concatenate``,
    which needs every cloud to have the same fields, fuses an empty camera with the others.
    """
    colour = BaseField.kRGBs if cloud.has_rgbs() else BaseField.kNone
    fields = Fields(BaseField.kXYZs | colour | BaseField.kNormals)
    copy = PointCloud(cloud.size(), fields)
    copy.mutable_xyzs()[:] = cloud.xyzs()
    if cloud.has_rgbs():
        copy.mutable_rgbs()[:] = cloud.rgbs()
    return copy



"""The workspace assumptions of the geofenced design, derived from the scenario.

Each arm is told its half of the source bin (the side of the geofence, the plane halfway between
the two bases, where its own base stands), the bins, and a pre-planned path on its own side from
its safe location to its drop-off. Nothing here tells an arm about the other arm.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.geometry import Box as BoxShape
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import PointCloud
from pydrake.systems.framework import Diagram

from bimanual.designs.geofenced.motions import CarryHeights
from bimanual.designs.geofenced.params import GeofenceParams, PathParams
from bimanual.planning.geofence import Plane, geofence_between
from bimanual.skills.controller import RegionView, down_pose
from bimanual.skills.grasping import (GraspParams, GripperModel, boxes_overlap, closest_equivalent_grasp,
                                     open_gripper, scene_free)
from bimanual.skills.perception import region_model_boxes
from bimanual.station.builder import IIWA_LINK_FLANGE, WSG_BODY, base_pose, region_pose, station_plant
from bimanual.station.geometry import Box
from bimanual.station.scenario import Scenario


@dc.dataclass(frozen=True)
class ArmWorkspace:
    """What one arm's controller is told about its workspace (nothing about the other arm).

    Attributes:
        arm_name: ``left`` or ``right``.
        fence: The geofence, normal pointing into this arm's half.
        source: The source bin.
        destination: The destination bin.
        path: The pre-planned path, way points from the safe location (first) to the drop-off (last).
        rim_z: The height (m) of the highest bin wall a carried object passes over.
        drop_offs: Where deliveries are released (the path's last pose first), spread along the
            destination bin so the objects do not pile up on one spot (``releases.choose_drop_off``).
    """

    arm_name: str
    fence: Plane
    source: RegionView
    destination: RegionView
    path: tuple[RigidTransform, ...]
    rim_z: float
    drop_offs: tuple[RigidTransform, ...] = ()

    def path_to(self, drop_off: int) -> tuple[RigidTransform, ...]:
        """Returns the path whose last pose is drop-off ``drop_off`` (modulo their number)."""
        if not self.drop_offs:
            return self.path
        return (*self.path[:-1], self.drop_offs[drop_off % len(self.drop_offs)])


def safe_path(p_WB: np.ndarray, fence: Plane, source: RegionView, destination: RegionView,
              path: PathParams, band: float) -> tuple[RigidTransform, ...]:
    """Returns an arm's pre-planned path from its safe location to its drop-off.

    The path is an arc around the arm's own base, at ``path.path_radius`` and the safe height,
    that swings from the source bin's side to the destination's side the short way round (joint 1
    turns less than half a turn, well within its limits). Way points that would lie within
    ``path.side_offset`` of the band are pushed back into the arm's own half along the fence's
    normal, so every way point, and every straight segment between them (a half-space is convex),
    stays in the arm's half. Its ends are the safe location (above the source bin, toward the
    base) and the drop-off (above the arm's half of the destination bin, the pads
    ``drop_clearance`` above its rim: the release height of an object that hangs nothing below
    the pads; ``carry_heights`` raises it by what does). The gripper points
    down, its fingers closing along the radius.

    Args:
        p_WB: The arm's base position.
        fence: The geofence, normal into the arm's half.
        source: The source bin.
        destination: The destination bin.
        path: Heights, radius and offset.
        band: The width of the geofence's tolerance band (m).

    Returns:
        The way points X_WG, safe location first, drop-off last.
    """
    n = fence.normal
    into_half = lambda p: p + max(0.0, path.side_offset + 0.5 * band - fence.signed_distance(p)) * n  # noqa: E731
    p_drop = into_half(destination.center_W())
    p_drop[2] = rim_height(destination) + open_gripper().pad_center_G[1] + path.drop_clearance
    start = _angle(source.center_W() - p_WB)
    sweep = (_angle(p_drop - p_WB) - start + np.pi) % (2 * np.pi) - np.pi  # the short way, in (-pi, pi]
    steps = max(2, int(np.ceil(abs(sweep) / np.deg2rad(40))))
    poses = []
    for angle in start + sweep * np.linspace(0, 1, steps + 1)[:-1]:
        radial = np.array([np.cos(angle), np.sin(angle), 0.0])
        p = into_half(p_WB + path.path_radius * radial)
        p[2] = path.safe_height
        poses.append(down_pose(p, radial))
    poses.append(down_pose(p_drop, p_drop - p_WB))
    for i in range(1, len(poses)):
        poses[i] = closest_equivalent_grasp(poses[i], poses[i - 1])
    return tuple(poses)


def drop_offs(path: tuple[RigidTransform, ...], fence: Plane, spread: float) -> tuple[RigidTransform, ...]:
    """Returns the drop-offs an arm uses in turn: its path's last pose, then that pose moved
    ``spread`` either way along the fence (the destination bin's length in the arm's half).

    Args:
        path: The arm's path (drop-off last).
        fence: The geofence.
        spread: The distance between neighbouring drop-offs (m); 0 for one drop-off.
    """
    X_drop = path[-1]
    along = np.cross([0.0, 0.0, 1.0], fence.normal)
    return tuple(RigidTransform(X_drop.rotation(), X_drop.translation() + k * spread * along)
                 for k in ((0.0, -1.0, 1.0) if spread > 0 else (0.0,)))


def rim_height(view: RegionView) -> float:
    """Returns the height (m) of a bin's highest wall: the top of its scene boxes (the region's
    top face if it has none)."""
    tops = [float(np.max(box.X_WB.multiply(0.5 * box.size[:, None] * _CORNERS.T)[2])) for box in view.obstacles]
    return max(tops, default=float(view.center_W()[2] + 0.5 * view.region.size[2]))


_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)


def hang_below_pads(target: PointCloud, X_WG: RigidTransform, gripper: GripperModel) -> float:
    """Returns how far (m) a grasped object can reach below the pads: the largest distance of its
    points from the closing axis through the pads' centre.

    A held object can only swing about that axis (the pads pin the rest), so no turn of it in the
    grip brings a point lower than this.

    Args:
        target: The object's points at grasp time.
        X_WG: The grasp.
        gripper: The gripper model (its pads' centre).
    """
    p_WC = X_WG.multiply(gripper.pad_center_G)
    x_W = X_WG.rotation().matrix()[:, 0]
    r = target.xyzs().T - p_WC
    return float(np.max(np.linalg.norm(r - np.outer(r @ x_W, x_W), axis=1), initial=0.0))


def reach_from_pads(target: PointCloud, X_WG: RigidTransform, gripper: GripperModel) -> np.ndarray:
    """Returns how far (m) a grasped object, or the gripper's hand holding it (``FenceGripper.hand_G``;
    link 6, higher up, is left out), reaches from the pads' centre, horizontally: along the closing
    axis (the pads pin the object there: no swing in the grip changes it) and across it (as grasped).

    Args:
        target: The object's points at grasp time.
        X_WG: The grasp (its approach about straight down).
        gripper: The gripper model (its pads' centre).

    Returns:
        [along, across] (m).
    """
    r = target.xyzs().T - X_WG.multiply(gripper.pad_center_G)
    x = X_WG.rotation().matrix()[:, 0].copy()
    x[2] = 0.0
    x /= max(np.linalg.norm(x), 1e-9)
    along = r[:, :2] @ x[:2]
    across = np.linalg.norm(r[:, :2] - np.outer(along, x[:2]), axis=1)
    hand = gripper.hand_G if isinstance(gripper, FenceGripper) else gripper.boxes_G
    r_G = np.abs(hand - gripper.pad_center_G).max(axis=(0, 1))  # the fingers, housing and flange
    return np.array([np.max(np.abs(along), initial=r_G[0]), np.max(across, initial=r_G[2])])


def floor_height(view: RegionView) -> float:
    """Returns the height (m) of a bin's floor: the lowest top of its scene boxes (the region's
    bottom face if it has none)."""
    tops = [float(np.max(box.X_WB.multiply(0.5 * box.size[:, None] * _CORNERS.T)[2])) for box in view.obstacles]
    return min(tops, default=float(view.center_W()[2] - 0.5 * view.region.size[2]))


def lowest_clear_bottom(view: RegionView, X_drop: RigidTransform, reach_m: np.ndarray, margin: float,
                        steps: int = 20) -> float:
    """Returns how low (m) a held object's bottom may go, lowered straight down at the drop-off,
    and stay clear of the bin's walls (its floor if nothing is in the way, its rim at worst).

    The object stays within ``reach_m`` = [along, across] of the pads' centre (``reach_from_pads``);
    a box that long and wide (plus ``margin`` each side), from the bottom up to the rim, must meet no
    scene box (a leaning wall leaves more room higher up).

    Args:
        view: The destination bin.
        X_drop: The gripper's pose at the drop-off (its approach straight down).
        reach_m: The held object's reach from the pads' centre.
        margin: Clearance kept from the walls (m).
        steps: Heights tried between the floor and the rim.
    """
    floor_z, rim_z = floor_height(view), rim_height(view)
    x = X_drop.rotation().matrix()[:, 0]
    R = RotationMatrix.MakeZRotation(float(np.arctan2(x[1], x[0]))).matrix()
    p = X_drop.translation()
    walls = [(w.X_WB.rotation().matrix(), w.X_WB.translation(), 0.5 * w.size) for w in view.obstacles]
    for bottom in np.linspace(floor_z + 1e-3, rim_z, steps):
        half = np.array([reach_m[0] + margin, reach_m[1] + margin, 0.5 * (rim_z - bottom)])
        centre = np.array([p[0], p[1], 0.5 * (bottom + rim_z)])
        if not any(bool(boxes_overlap(R, centre, half, *wall)) for wall in walls):
            return float(bottom)
    return rim_z


def carry_heights(workspace: ArmWorkspace, path: PathParams, hang_m: float, reach_m: np.ndarray | None = None,
                  X_drop: RigidTransform | None = None, above_z: float = -np.inf) -> CarryHeights:
    """Returns the heights of a carry whose object reaches ``hang_m`` below the pads: its lowest
    point stays ``drop_clearance`` above every bin wall on the way, and at the release above the
    rim or, lowered between the destination's walls, above as low a point as they leave room for
    (``lowest_clear_bottom``): a short fall, after which a tall object neither bounces nor tips out.

    Args:
        workspace: The arm's workspace (its bins' rim height, its drop-off).
        path: The path's safe height and clearance.
        hang_m: What hangs below the pads (``hang_below_pads``), capped at ``path.max_hang``.
        reach_m: The held object's horizontal reach (``reach_from_pads``); None: the release
            stays above the rim.
        X_drop: This carry's drop-off (default: the path's last pose).
        above_z: The lowest the object's bottom may go there for what lies below it
            (``releases.lowest_above_released``); above the rim at most.
    """
    hang = min(hang_m, path.max_hang)
    pad = open_gripper().pad_center_G[1]
    pads_z = workspace.rim_z + path.drop_clearance + hang + pad
    X_drop = X_drop or workspace.path[-1]
    above_rim = max(float(X_drop.translation()[2]), pads_z)  # every drop-off lies as high
    release_z = above_rim
    if path.release_inside and reach_m is not None and hang_m <= path.max_hang:
        bottom = lowest_clear_bottom(workspace.destination, X_drop, reach_m, path.wall_margin)
        release_z = min(above_rim, max(bottom + path.drop_clearance, above_z) + hang + pad)
    return CarryHeights(float(max(path.safe_height, pads_z)), float(release_z))


def _angle(v: np.ndarray) -> float:
    """Returns the heading of a vector in the floor plane (rad)."""
    return float(np.arctan2(v[1], v[0]))


def arm_workspaces(station: Diagram, scenario: Scenario, params: GeofenceParams,
                   source: str = "bin_source", destination: str = "bin_destination") -> dict[str, ArmWorkspace]:
    """Derives each arm's geofence half, bins and pre-planned path from the scenario.

    Args:
        station: The station.
        scenario: Its scenario (two arms named ``left`` and ``right``).
        params: The design's settings.
        source: The region both arms pick from.
        destination: The region both arms drop into.

    Returns:
        {arm name: its workspace}.
    """
    plant = station_plant(station)
    context = station.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    p_WB = {name: base_pose(plant, arm).translation() for name, arm in scenario.arms.items()}
    fence = geofence_between(p_WB["left"], p_WB["right"])
    views = {}
    for name in (source, destination):
        region = scenario.regions[name]
        views[name] = RegionView(name, region, region_pose(plant, plant_context, region),
                                 tuple(region_model_boxes(station, context, region)))
    workspaces = {}
    for arm_name, arm_fence in (("left", fence), ("right", fence.flipped())):
        path = safe_path(p_WB[arm_name], arm_fence, views[source], views[destination], params.path, params.fence.band)
        rim_z = max(rim_height(views[source]), rim_height(views[destination]))
        workspaces[arm_name] = ArmWorkspace(arm_name, arm_fence, views[source], views[destination], path, rim_z,
                                            drop_offs(path, arm_fence, params.path.drop_spread))
    return workspaces


@dc.dataclass(frozen=True)
class FenceGripper(GripperModel):
    """The shape a grasp near the fence keeps out of the band, as boxes in the gripper frame G.

    ``boxes_G`` holds the open gripper's boxes and the flange link's (they turn with G: the hand),
    then the box bounding link 6 at every angle of joint 7 (it turns about the approach axis
    relative to G, and nothing but the arm's own posture fixes that angle).

    Attributes:
        hand_boxes: How many of ``boxes_G``, from the first, belong to the hand.
    """

    hand_boxes: int = 0

    @property
    def hand_G(self) -> np.ndarray:
        """The hand's boxes (the gripper and flange, without link 6's sweep), shape (B, 2, 3)."""
        return self.boxes_G[: self.hand_boxes]


def fence_admits(X_WG: np.ndarray, gripper: FenceGripper, wall: Box, params: GraspParams) -> np.ndarray:
    """Returns which candidate poses keep the whole ``FenceGripper`` (hand and link 6's sweep,
    swept back along the approach) off the virtual wall: the fence's own check, which the bin's
    walls do not get (link 6 swings about joint 7 high above the pads; beside a wall the hand
    alone is what the walls are checked with).

    Args:
        X_WG: Candidate poses, shape (M, 4, 4).
        gripper: ``fence_gripper``'s model.
        wall: The virtual wall (``geofence.virtual_wall``).
        params: The grasp search's settings (its margin and approach distance).
    """
    X_WG = np.asarray(X_WG, dtype=float)
    return scene_free(X_WG[:, :3, :3], X_WG[:, :3, 3], gripper, params, [wall], None)


def fence_gripper(station: Diagram, scenario: Scenario, arm_name: str) -> FenceGripper:
    """Returns the open gripper's boxes, the arm's wrist (the flange link's collision boxes) and
    the volume link 6 sweeps about joint 7 (``swept_about_joint``), all in the gripper frame G.

    Two wrists above grasps on either side of the fence would meet long before the fingers do;
    link 6, wider than the flange, reaches farther toward the fence than the wrist it carries.
    With both in the check a grasp near the fence leans them away.

    Args:
        station: The station.
        scenario: Its scenario.
        arm_name: The arm.

    Raises:
        ValueError: a link in the check has collision geometry other than boxes.
    """
    plant = station_plant(station)
    arm = scenario.arms[arm_name]
    iiwa = plant.GetModelInstanceByName(arm.iiwa)
    inspector = station.GetSubsystemByName("scene_graph").model_inspector()
    context = plant.CreateDefaultContext()
    frame_G = plant.GetFrameByName(WSG_BODY, plant.GetModelInstanceByName(arm.wsg))
    flange = plant.GetBodyByName(IIWA_LINK_FLANGE, iiwa)
    X_GF = plant.CalcRelativeTransform(context, frame_G, flange.body_frame())
    gripper = open_gripper()
    boxes = [gripper.boxes_G]
    flange_corners = _collision_corners(plant, inspector, flange, arm.iiwa)
    if len(flange_corners):
        points = X_GF.multiply(flange_corners.T).T
        boxes.append(np.array([[points.min(axis=0), points.max(axis=0)]]))
    hand = sum(len(b) for b in boxes)
    joint = plant.GetJointByName(IIWA_JOINT_WRIST, iiwa)
    link_corners = _collision_corners(plant, inspector, joint.parent_body(), arm.iiwa)
    if len(link_corners):
        boxes.append(swept_about_joint(plant, context, joint, frame_G, link_corners)[None])
    return FenceGripper(np.concatenate(boxes), gripper.closing_G, hand_boxes=hand)


IIWA_JOINT_WRIST = "iiwa_joint_7"
"""The arm's last joint: it turns the flange and gripper about the approach axis relative to link 6."""


def swept_about_joint(plant, context, joint, frame_G, corners_P: np.ndarray) -> np.ndarray:
    """Returns the box in G that bounds the parent link's points at every angle of a revolute joint
    whose child is fixed to G: the link turns about the joint's axis relative to G, so its points
    fill a cylinder about that axis (the farthest point's radius, the points' span along it), and
    the box is that cylinder's bounds in G (exact along any direction across the axis or along it).

    Args:
        plant: The plant.
        context: Its context (the joint's angle is not read: any angle gives the same volume).
        joint: The revolute joint.
        frame_G: The gripper frame, fixed to the joint's child.
        corners_P: The parent link's collision box corners in the parent's body frame, shape (N, 3).

    Returns:
        [lower corner, upper corner] in G, shape (2, 3).
    """
    X_FP = joint.frame_on_parent().GetFixedPoseInBodyFrame().inverse()
    axis = np.asarray(joint.revolute_axis(), dtype=float)
    p_F = X_FP.multiply(corners_P.T).T  # about the axis through F's origin (= the child frame M's)
    along = p_F @ axis
    radius = float(np.max(np.linalg.norm(p_F - np.outer(along, axis), axis=1)))
    X_GM = plant.CalcRelativeTransform(context, frame_G, joint.frame_on_child())
    a_G = X_GM.rotation().multiply(axis)
    ends = X_GM.translation() + np.outer([along.min(), along.max()], a_G)
    side = radius * np.sqrt(np.clip(1.0 - a_G**2, 0.0, 1.0))
    return np.array([ends.min(axis=0) - side, ends.max(axis=0) + side])


def _collision_corners(plant, inspector, body, model: str) -> np.ndarray:
    """Returns the corners of a body's collision boxes in its body frame, shape (8 * boxes, 3).

    Raises:
        ValueError: the body has collision geometry other than boxes.
    """
    corners = []
    for geometry in plant.GetCollisionGeometriesForBody(body):
        shape = inspector.GetShape(geometry)
        if not isinstance(shape, BoxShape):
            raise ValueError(f"{model}::{body.name()}: collision geometry {inspector.GetName(geometry)} "
                             f"is a {type(shape).__name__}; the fence check expects boxes")
        corners.append(inspector.GetPoseInFrame(geometry).multiply((_CORNERS * 0.5 * np.array(shape.size())).T).T)
    return np.concatenate(corners) if corners else np.zeros((0, 3))


def fence_reach(gripper: GripperModel, lean: float | np.ndarray) -> np.ndarray:
    """Returns how far (m) the gripper reaches toward the fence beyond its pads' centre, with its
    long housing (G_x) along the fence and its approach leaning ``lean`` (rad) toward the fence.

    Leaning turns the gripper about G_x through the pads' centre: a corner r (from the pads'
    centre, in G) reaches r_y sin(lean) + r_z cos(lean) toward the fence, so the housing and the
    wrist above the pads swing away while the fingertips below swing closer. Either side of G_z
    may face the fence (the finger-swapped twin); the one reaching less counts.

    Args:
        gripper: The gripper model (``fence_gripper``: its boxes and the wrist).
        lean: The approach's lean, one angle or an array.
    """
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)])
    r = np.concatenate([box[corners, [0, 1, 2]] for box in gripper.boxes_G]) - gripper.pad_center_G
    lean = np.atleast_1d(np.asarray(lean, dtype=float))
    reach = [np.max(r[:, 1][None] * np.sin(lean)[:, None] + side * r[:, 2][None] * np.cos(lean)[:, None], axis=1)
             for side in (1.0, -1.0)]
    return np.minimum(*reach)


def fence_lean(gripper: GripperModel, max_lean: float = np.pi / 4) -> float:
    """Returns the lean (rad) at which the gripper reaches least toward the fence (``fence_reach``),
    searched in steps of half a degree up to ``max_lean``."""
    leans = np.arange(0.0, max_lean, np.deg2rad(0.5))
    return float(leans[np.argmin(fence_reach(gripper, leans))])


def dead_band_half_width(params: GeofenceParams, gripper: GripperModel | None = None) -> float:
    """Returns how close to the fence (m) an object's centre may lie and still be graspable.

    A grasp from above with the gripper's long housing along the fence has its pads' centre over
    the object's centre; leaning its approach toward the fence (``fence_lean``) swings the housing
    and wrist away until the fingertips reach no farther than they must. That reach
    (``fence_reach``) must stay behind the virtual wall, ``tracking_error`` from the plane.

    Args:
        params: The design's settings.
        gripper: The gripper model (``fence_gripper``; the open WSG without its wrist by default).
    """
    gripper = gripper or open_gripper()
    return 0.5 * params.fence.band + float(fence_reach(gripper, fence_lean(gripper))[0])


def lean_away(fence: Plane, params: GeofenceParams, gripper: GripperModel, target: PointCloud) -> np.ndarray:
    """Returns the approach direction for a grasp on ``target``: straight down, or leaning toward
    the fence (fingers toward it, housing and wrist away) just enough that a gripper with its pads
    over the object's centre stays behind the virtual wall, at most ``fence_lean``.

    The grasp search's rolls still try other tilts around it.

    Args:
        fence: The geofence, normal into the arm's half.
        params: The design's settings.
        gripper: ``fence_gripper``'s model.
        target: The object's points.

    Returns:
        The approach direction G_y (unit, world).
    """
    d = float(fence.signed_distance(target.xyzs().T.mean(axis=0)))
    leans = np.arange(0.0, fence_lean(gripper) + 1e-9, np.deg2rad(0.5))
    clear = 0.5 * params.fence.band + fence_reach(gripper, leans) <= d
    lean = leans[np.argmax(clear)] if clear.any() else leans[-1]
    return np.array([0.0, 0.0, -np.cos(lean)]) - np.sin(lean) * fence.normal  # fingers toward the fence, wrist away


def dead_band_objects(spawn, fence: Plane, params: GeofenceParams, gripper: GripperModel | None = None) -> list[str]:
    """Returns the objects whose centres start in the dead area (neither arm will pick them);
    ``gripper`` as in ``dead_band_half_width``."""
    reach = dead_band_half_width(params, gripper)
    return sorted(name for name, X_WO in spawn.object_poses.items()
                  if abs(fence.signed_distance(X_WO.translation())) <= reach)

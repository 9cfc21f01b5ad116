"""Settings of the geofenced design, grouped by what they tune."""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from bimanual.designs.geofenced.crossing import CrossingParams
from bimanual.skills.bin_picking import PickingParams
from bimanual.skills.grasping import ExtentParams, GraspParams
from bimanual.skills.off_wall import OffWallParams


@dc.dataclass(frozen=True)
class FenceParams:
    """The geofence's tolerance, from which the band and the dead area follow.

    Each arm keeps its gripper and wrist ``tracking_error`` away from the fence's plane (its virtual
    wall stands there), so two arms whose parts each stray no farther toward the fence than that
    from their commands never touch across it: the band the grippers may not enter is
    ``2 * tracking_error`` wide. Near the fence a
    grasp turns the gripper's long housing along the fence and leans its approach so the housing
    and wrist swing away from it, so an object is graspable once its centre lies beyond the wall by
    what the leaning gripper still reaches toward the fence (``workspace.dead_band_half_width``).
    """

    # m: the most the fence check's boxes (``workspace.FenceGripper``) were seen to stray toward the fence from
    # their command while picking beside it, rounded up to a millimetre (benchmarks/fence_tracking.py; RESULTS.md)
    tracking_error: float = 0.006

    @property
    def band(self) -> float:
        """Width (m) of the band around the fence that no gripper enters."""
        return 2.0 * self.tracking_error


@dc.dataclass(frozen=True)
class PathParams:
    """The pre-planned path from the safe location to the drop-off."""

    safe_height: float = 0.5  # m: height of the safe location and of the path
    path_radius: float = 0.5  # m: radius of the path's arc around the arm's base
    drop_clearance: float = 0.03  # m: what the held object keeps above the bins' walls, in transit and at the release
    max_hang: float = 0.25  # m: the most a held object is taken to reach below the pads (the largest objects' diagonal)
    drop_spread: float = 0.07  # m: the drop-offs' spacing along the destination bin (three, used in turn)
    side_offset: float = 0.16  # m: how far beyond the band, into its own half, the path and drop-off stay
    # Release inside the destination bin, the held object's lowest point ``drop_clearance`` above as low a
    # point as its walls leave room for (``workspace.lowest_clear_bottom``); False: above the rim.
    release_inside: bool = True
    wall_margin: float = 0.01  # m: what a held object lowered into the destination keeps from its walls


@dc.dataclass(frozen=True)
class CarryParams:
    """Moving with an object: the first lift, speed limits, and the arrival check."""

    lift_height: float = 0.1  # m: the first, slow lift right after the grasp
    speed: float = 0.3  # m/s: gripper speed limit while carrying
    angular_speed: float = 0.8  # rad/s: gripper angular speed limit while carrying
    arrival_tolerance: float = 0.05  # m: how close to the drop-off's straight descent the gripper must be to release
    smooth: bool = True  # minimum-jerk segments: the carry starts and stops at each key frame without a jolt


@dc.dataclass(frozen=True)
class GeofenceParams:
    """Settings of the geofenced design."""

    fence: FenceParams = FenceParams()
    # Grasps beside the fence and the bin walls close along them (``grasping.ExtentParams``); a grasp
    # closing across the fence tilts its closing axis up to ``max_tilt`` so the approach keeps the lean
    # that swings the wrist and link 6 away from it (within the pads' friction cone, mu = 1: 45 degrees);
    # the pads go to the object's middle height, where a carry's accelerations turn it least in the grip.
    # An object against the fence or a wall that no grasp fits beside is dragged off it into the arm's
    # half first (``off_wall``; the design's check: ``off_fence``), pressed behind its seen top's middle:
    # the dead band hides the part nearest the fence, and the leaned fingertips press ahead of their centre.
    picking: PickingParams = PickingParams(prefer="middle", grasp=GraspParams(extent=ExtentParams(),
                                                                              max_tilt=float(np.deg2rad(23.0))),
                                           off_wall=OffWallParams(press_behind=0.03))
    # An object the dead band cuts judged by all of it the cameras see (``crossing``: left to the
    # other arm if its middle lies beyond the dead band on that side, seen from both sides, the
    # grasp's lever the whole's), or None, the default: by the part the arm may take. Off while an
    # object left to the other arm may be one that arm finds no grasp on (benchmarks/RESULTS.md,
    # "geofenced on shared_bin").
    crossing: CrossingParams | None = None
    path: PathParams = PathParams()
    carry: CarryParams = CarryParams()
    # m: source cameras' thinning before the normal fit (None: half the fused voxel). The fused voxel (0.005)
    # makes the decision about 40% cheaper but picks worse (benchmarks/RESULTS.md, "geofenced on shared_bin").
    look_thin_size: float | None = None
    settle_s: float = 0.5  # s: wait this long at the start for the spawned objects to settle
    period_s: float = 0.05  # s: controller update period

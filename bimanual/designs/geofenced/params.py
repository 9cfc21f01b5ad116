"""Settings of the geofenced design, grouped by what they tune."""

from __future__ import annotations

import dataclasses as dc


@dc.dataclass(frozen=True)
class FenceParams:
    """The geofence's tolerance band and the dead area beside it.

    Objects whose centres lie closer to the fence than ``band / 2 + dead_zone`` are in the paper's
    "dead areas": neither arm picks them.
    """

    band: float = 0.1  # m: width of the band around the fence that no gripper enters (its edge is the virtual wall)
    dead_zone: float = 0.03  # m: how far beyond the band an object's centre must lie to be graspable (half a gripper)


@dc.dataclass(frozen=True)
class SearchParams:
    """How an arm looks for a grasp in its half of the source bin, and when it gives up."""

    min_object_points: int = 40  # points: fewer in the arm's half means the half is empty
    max_attempts: int = 3  # failed grasps near one spot before the arm gives up on that spot
    max_grasp_searches: int = 3  # grasp searches in a row that find nothing before the arm stops
    objects_per_search: int = 6  # objects (highest first) one search tries
    num_candidates: int = 100  # candidates per object; each fruitless search in a row adds as many again
    give_up_radius: float = 0.06  # m: points this close to a given-up spot are ignored


@dc.dataclass(frozen=True)
class PathParams:
    """The pre-planned path from the safe location to the drop-off."""

    safe_height: float = 0.5  # m: height of the safe location and of the path
    path_radius: float = 0.5  # m: radius of the path's arc around the arm's base
    drop_height: float = 0.42  # m: height of the gripper frame when it releases over the destination
    side_offset: float = 0.12  # m: how far beyond the band, into its own half, the path and drop-off stay


@dc.dataclass(frozen=True)
class CarryParams:
    """Moving with an object: the first lift, speed limits, and the arrival check."""

    lift_height: float = 0.1  # m: the first, slow lift right after the grasp
    speed: float = 0.3  # m/s: gripper speed limit while carrying
    angular_speed: float = 0.8  # rad/s: gripper angular speed limit while carrying
    arrival_tolerance: float = 0.05  # m: how close to the drop-off the gripper must be to release


@dc.dataclass(frozen=True)
class GeofenceParams:
    """Settings of the geofenced design."""

    fence: FenceParams = FenceParams()
    search: SearchParams = SearchParams()
    path: PathParams = PathParams()
    carry: CarryParams = CarryParams()
    settle_s: float = 0.5  # s: wait this long at the start for the spawned objects to settle
    period_s: float = 0.05  # s: controller update period

"""Camera windows: a camera renders only the part of its full image that holds its regions.

A region's camera keeps the pixel grid of its full image (the same focal length, each pixel the
same ray) but renders the rectangle of pixels its regions' boxes project into: the clouds a
controller crops to a region are the full image's (up to the renderer's float32 rounding), and
the renderer and the depth image's cloud process the window's pixels only. The scenario files
give each camera its window (``width``, ``height``, ``center_x``, ``center_y`` and a
``!FocalLength``); ``scenario_windows`` computes them from the cameras' and regions' poses, and
``python -m bimanual.station.camera_window SCENARIO WIDTH HEIGHT`` prints them for a full image
of WIDTH x HEIGHT pixels at the file's vertical field of view.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context

from bimanual.station.builder import region_corners_in_camera
from bimanual.station.scenario import Scenario, load_scenario

WINDOW_MARGIN_PX = 2
"""Pixels the window extends beyond the regions' projected corners (then clipped to the image)."""


@dc.dataclass(frozen=True)
class CameraWindow:
    """A camera's window of its full image.

    Attributes:
        name: The camera.
        u0: The window's first column in the full image.
        v0: Its first row.
        width: Its width (pixels).
        height: Its height (pixels).
        focal: The full image's focal length (pixels, the same along x and y).
        center_x: The principal point's column in the window (the full image's centre less u0).
        center_y: Its row in the window.
    """

    name: str
    u0: int
    v0: int
    width: int
    height: int
    focal: float
    center_x: float
    center_y: float

    def yaml(self) -> str:
        """Returns the camera's window as scenario YAML keys."""
        return (f"  width: {self.width}\n  height: {self.height}\n"
                f"  focal: !FocalLength {{x: {self.focal!r}, y: {self.focal!r}}}\n"
                f"  center_x: {self.center_x}\n  center_y: {self.center_y}\n")


def full_focal(height: int, fov_y_degrees: float) -> float:
    """Returns the focal length (pixels) of an image ``height`` pixels high with that vertical field of view."""
    return 0.5 * height / math.tan(0.5 * math.radians(fov_y_degrees))


def camera_window(scenario: Scenario, plant: MultibodyPlant, plant_context: Context, name: str,
                  full_size: tuple[int, int], focal: float) -> CameraWindow:
    """Returns the window of a camera's full image that holds every region it looks at.

    Args:
        scenario: The scenario (its regions list their cameras).
        plant: A plant of the scenario (``station_plant(make_station(scenario))``).
        plant_context: Its context (cameras and region frames are welded: any state).
        name: The camera.
        full_size: The full image's (width, height).
        focal: The full image's focal length (pixels).

    Raises:
        ValueError: no region lists the camera, or a region's corner is behind it.
    """
    camera = scenario.camera(name)
    regions = [r for r in scenario.regions.values() if name in r.cameras]
    if not regions:
        raise ValueError(f"camera_window: no region of scenario '{scenario.name}' lists camera '{name}'")
    p_CK = np.hstack([region_corners_in_camera(camera, r, plant, plant_context) for r in regions])
    if np.any(p_CK[2] <= 0.0):
        raise ValueError(f"camera_window: a corner of a region of camera '{name}' is behind it")
    width, height = full_size
    cx, cy = 0.5 * width - 0.5, 0.5 * height - 0.5
    u, v = focal * p_CK[0] / p_CK[2] + cx, focal * p_CK[1] / p_CK[2] + cy
    u0, v0 = max(0, math.floor(u.min()) - WINDOW_MARGIN_PX), max(0, math.floor(v.min()) - WINDOW_MARGIN_PX)
    u1 = min(width - 1, math.ceil(u.max()) + WINDOW_MARGIN_PX)
    v1 = min(height - 1, math.ceil(v.max()) + WINDOW_MARGIN_PX)
    return CameraWindow(name, u0, v0, u1 - u0 + 1, v1 - v0 + 1, focal, cx - u0, cy - v0)


def scenario_windows(scenario: Scenario, full_size: tuple[int, int], fov_y_degrees: float,
                     cameras: list[str] | None = None) -> list[CameraWindow]:
    """Returns the windows of a scenario's region cameras (or of the cameras named) for full images
    of ``full_size`` pixels at a vertical field of view (``camera_window``)."""
    from bimanual.station.builder import make_station, station_plant

    plant = station_plant(make_station(scenario))
    context = plant.CreateDefaultContext()
    names = cameras or [c.name for c in scenario.cameras if any(c.name in r.cameras for r in scenario.regions.values())]
    focal = full_focal(full_size[1], fov_y_degrees)
    return [camera_window(scenario, plant, context, name, full_size, focal) for name in names]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Prints a scenario's camera windows as YAML keys.")
    parser.add_argument("scenario", help="a scenario name or YAML path")
    parser.add_argument("width", type=int, help="the full image's width (pixels)")
    parser.add_argument("height", type=int, help="the full image's height (pixels)")
    parser.add_argument("--fov-y", type=float, default=45.0, help="the full image's vertical field of view (degrees)")
    parser.add_argument("--cameras", nargs="*", help="only these cameras")
    args = parser.parse_args(argv)
    for window in scenario_windows(load_scenario(args.scenario), (args.width, args.height), args.fov_y, args.cameras):
        print(f"# {window.name}: columns {window.u0}-{window.u0 + window.width - 1}, "
              f"rows {window.v0}-{window.v0 + window.height - 1} of {args.width}x{args.height}")
        print(window.yaml(), end="")


if __name__ == "__main__":
    main()

"""Meshcat helpers on pydrake's own Meshcat: one server, recorded replays, triads, sliders.

Typical use (a notebook or a script)::

    meshcat = start_meshcat()
    station = make_station("handover", meshcat=meshcat)
    ...  # build a diagram around the station
    simulate_and_record(diagram, meshcat, duration_s=2.0)
    export_replay(meshcat, "out/replay.html")   # open the file in any browser, offline

``export_replay`` writes ``Meshcat.StaticHtml()``: one self-contained file (about 3 MB for the
handover station) with the meshcat viewer's JavaScript inlined and the scene and recorded
animation embedded as base64 msgpack commands in ``data:`` URIs. It loads no
``<script src=...>``, stylesheet or other URL, so it needs no server and no network. (The
inlined JavaScript mentions a few http(s) URLs, e.g. for WebXR controller profiles, that a
replay never fetches.) Sliders and buttons are not part of it.

``BIMANUAL_SHORT`` (see ``is_short_mode``) tells notebooks and demos to run short, as the
tests do; ``bimanual.course.run_modes`` adds the classroom (default) and full modes.

``frame_work`` points the camera at the arms and bins and hides the camera bodies; trials drawn
in Meshcat are framed by the runner, and ``export_replay`` keeps what it hid hidden.
"""

from __future__ import annotations

import dataclasses as dc
import logging
import os
from pathlib import Path

import numpy as np
from pydrake.geometry import Cylinder, Meshcat, MeshcatParams, MeshcatVisualizer, Rgba
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.meshcat import JointSliders
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder

SHORT_MODE_ENV = "BIMANUAL_SHORT"
MESHCAT_HOST_ENV = "BIMANUAL_MESHCAT_HOST"
"""Where Meshcat listens: ``localhost`` unless this names another interface (``*``: all of them)."""
_TRUE = ("1", "true", "yes")
_FALSE = ("", "0", "false", "no")

_meshcat: Meshcat | None = None


def start_meshcat(host: str | None = None) -> Meshcat:
    """Starts pydrake's Meshcat server once per process and returns it (later calls reuse it).

    Headless-safe: it opens a port (the first free one from 7000), no browser. It listens on
    localhost only, so nobody else on the network sees the scene; ``host`` (or the
    ``BIMANUAL_MESHCAT_HOST`` environment variable) names another interface, ``*`` all of them
    (e.g. to view it from another machine). The "Meshcat listening at ..." log line is
    silenced; print ``meshcat.web_url()`` for the URL.

    Args:
        host: The interface to listen on (default: ``BIMANUAL_MESHCAT_HOST``, else ``localhost``);
            ignored once the server runs.

    Returns:
        The process's shared ``pydrake.geometry.Meshcat``.
    """
    global _meshcat
    if _meshcat is None:
        host = host or os.environ.get(MESHCAT_HOST_ENV, "").strip() or "localhost"
        logger = logging.getLogger("drake")
        level = logger.level
        logger.setLevel(max(logging.WARNING, level))
        try:
            _meshcat = Meshcat(MeshcatParams(host=host))
        finally:
            logger.setLevel(level)
    return _meshcat


def is_short_mode() -> bool:
    """Returns whether ``BIMANUAL_SHORT`` asks for a short run (notebooks, demos, tests).

    Returns:
        True for "1", "true" or "yes"; False when unset, empty, "0", "false" or "no"
        (case-insensitive, surrounding blanks ignored).

    Raises:
        ValueError: for any other value, naming the variable.
    """
    raw = os.environ.get(SHORT_MODE_ENV, "")
    value = raw.strip().lower()
    if value in _TRUE:
        return True
    if value in _FALSE:
        return False
    raise ValueError(
        f"environment variable {SHORT_MODE_ENV}={raw!r}: expected one of "
        f"{', '.join(_TRUE + _FALSE[1:])} (or unset)"
    )


def find_meshcat_visualizers(diagram: Diagram) -> list[MeshcatVisualizer]:
    """Returns every MeshcatVisualizer in a diagram, searching nested diagrams too.

    Args:
        diagram: The diagram to search (e.g. a diagram holding a station made with meshcat).

    Returns:
        The visualizers, in the diagrams' system order (may be empty).
    """
    found = []
    for system in diagram.GetSystems():
        if isinstance(system, MeshcatVisualizer):
            found.append(system)
        elif isinstance(system, Diagram):
            found.extend(find_meshcat_visualizers(system))
    return found


def simulate_and_record(
    diagram: Diagram,
    meshcat: Meshcat,
    duration_s: float,
    context: Context | None = None,
) -> Simulator:
    """Simulates a diagram for ``duration_s`` while its MeshcatVisualizers record, then
    publishes the recording to ``meshcat`` as an animation (which ``export_replay`` saves).

    Any earlier recording on the visualizers is deleted first. The simulator runs as fast
    as it can (no real-time pacing), so this never waits for a browser.

    Args:
        diagram: A root diagram with at least one MeshcatVisualizer (e.g. around a station
            made with ``make_station(..., meshcat=meshcat)``).
        meshcat: The Meshcat the visualizers draw to.
        duration_s: Simulated time to advance by (s), from the context's current time.
        context: The diagram's root context to simulate from (default: a default context).

    Returns:
        The Simulator, after ``AdvanceTo``; its context holds the final state.

    Raises:
        ValueError: if the diagram has no MeshcatVisualizer or ``duration_s`` < 0.
    """
    if duration_s < 0:
        raise ValueError(f"duration_s must be >= 0, got {duration_s}")
    visualizers = find_meshcat_visualizers(diagram)
    if not visualizers:
        raise ValueError(
            f"diagram '{diagram.get_name()}' has no MeshcatVisualizer; build the station with "
            "make_station(..., meshcat=meshcat)"
        )
    simulator = Simulator(diagram, context) if context is not None else Simulator(diagram)
    for visualizer in visualizers:
        visualizer.DeleteRecording()
        visualizer.StartRecording()
    simulator.Initialize()
    root = simulator.get_context()
    simulator.AdvanceTo(root.get_time() + duration_s)
    for visualizer in visualizers:  # the last periodic publish may fall short of the end time
        visualizer.ForcedPublish(visualizer.GetMyContextFromRoot(root))
        visualizer.StopRecording()
    meshcat.PublishRecording()
    return simulator


def export_replay(meshcat: Meshcat, path: str | Path) -> Path:
    """Writes Meshcat's current scene and published recording as one self-contained HTML file.

    The file inlines the meshcat viewer's JavaScript and all data (``data:`` URIs; no
    ``<script src=...>``, no server or network needed): open it in any browser to replay.

    Args:
        meshcat: The Meshcat to snapshot (after ``simulate_and_record``, with its animation).
        path: The .html file to write; missing parent directories are created.

    Returns:
        The absolute path written.

    Raises:
        ValueError: the file cannot be written there, naming the path and the reason.
    """
    path = Path(path).expanduser().resolve()
    hide_paths(meshcat)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(meshcat.StaticHtml(), encoding="utf-8")
    except OSError as error:
        raise ValueError(f"cannot write the replay '{path}': {error.strerror or error}") from None
    return path


CAMERA_BODY_PREFIX = "camera_"
"""Model instances whose names start with this are the station's camera bodies (visual only)."""
CAMERA_ELEVATION_DEG = 35.0
"""How far above the horizontal the framing camera looks down at the work (degrees)."""
CAMERA_TURN_DEG = 25.0
"""How far the framing camera turns about the vertical from square-on to the arms, for depth (degrees)."""
CAMERA_FOV_DEG = 75.0
"""Meshcat's default vertical field of view (degrees), which ``frame_work`` fits the work into."""
IIWA_WORK_HEIGHT_M = 0.9
"""About how tall an iiwa stands while it works (m): the top of the box ``frame_work`` frames."""
_hidden_paths: dict[int, set[str]] = {}
"""{id of a Meshcat: the paths ``frame_work`` hid}, hidden again by ``export_replay`` (a
MeshcatVisualizer's initialization deletes and redraws its geometry, visible)."""


@dc.dataclass(frozen=True)
class Framing:
    """Where ``frame_work`` put Meshcat's camera, and what it hid.

    Attributes:
        camera: The camera's position in world (m).
        target: The point it looks at (m).
        hidden: The Meshcat paths hidden (camera bodies, the grid and the axes).
    """

    camera: np.ndarray
    target: np.ndarray
    hidden: tuple[str, ...]


def work_points(plant: MultibodyPlant, plant_context: Context) -> dict[str, np.ndarray]:
    """Returns the base positions (world, m) of every arm (``iiwa*``) and bin (``bin*``) of a station.

    Args:
        plant: The station's plant.
        plant_context: Its context (the welded poses).

    Raises:
        ValueError: if the plant has fewer than two arms.
    """
    points = {}
    for i in range(plant.num_model_instances()):
        instance = ModelInstanceIndex(i)
        name = plant.GetModelInstanceName(instance)
        if name.startswith(("iiwa", "bin")):
            body = plant.get_body(plant.GetBodyIndices(instance)[0])
            points[name] = body.EvalPoseInWorld(plant_context).translation()
    if sum(name.startswith("iiwa") for name in points) < 2:
        raise ValueError(f"expected two iiwa model instances to frame, found: {', '.join(points) or 'none'}")
    return points


def frame_work(meshcat: Meshcat, plant: MultibodyPlant, plant_context: Context | None = None) -> Framing:
    """Points Meshcat's camera at the arms and bins so that they fill the view, and hides the
    camera bodies (black boxes floating between the viewer and the work), the grid and the axes.

    The camera looks square-on at the line between the two arms' bases (turned by
    ``CAMERA_TURN_DEG`` for depth, ``CAMERA_ELEVATION_DEG`` from above), at the centre of the box
    holding the bases, the bins and the arms' height, from where that box's bounding sphere fits
    the field of view. ``export_replay`` keeps the hidden paths hidden in the replay.

    Args:
        meshcat: The Meshcat to frame.
        plant: The station's plant (``station_plant(station)``).
        plant_context: Its context (default: a default context).

    Returns:
        The framing.
    """
    points = work_points(plant, plant_context or plant.CreateDefaultContext())
    bases = [p for name, p in points.items() if name.startswith("iiwa")]
    corners = np.array([*points.values(), *(p + [0.0, 0.0, IIWA_WORK_HEIGHT_M] for p in bases)])
    low, high = corners.min(axis=0), corners.max(axis=0)
    target = 0.5 * (low + high)
    radius = 0.5 * float(np.linalg.norm(high - low)) + 0.2  # the grippers reach a little past the bases
    distance = radius / np.tan(np.radians(0.5 * CAMERA_FOV_DEG))
    u = bases[-1] - bases[0]
    azimuth = np.arctan2(u[0], -u[1]) + np.radians(CAMERA_TURN_DEG)  # square-on: u turned by +90 degrees
    elevation = np.radians(CAMERA_ELEVATION_DEG)
    direction = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    camera = target + distance * direction
    meshcat.SetCameraPose(camera, target)
    hidden = ["/Grid", "/Axes"] + [f"/drake/visualizer/{plant.GetModelInstanceName(ModelInstanceIndex(i))}"
                                   for i in range(plant.num_model_instances())
                                   if plant.GetModelInstanceName(ModelInstanceIndex(i)).startswith(CAMERA_BODY_PREFIX)]
    _hidden_paths.setdefault(id(meshcat), set()).update(hidden)
    hide_paths(meshcat)
    return Framing(camera, target, tuple(hidden))


def hide_paths(meshcat: Meshcat) -> None:
    """Hides again what ``frame_work`` hid in this Meshcat (after a visualizer redrew its scene)."""
    for path in sorted(_hidden_paths.get(id(meshcat), ())):
        meshcat.SetProperty(path, "visible", False)


def draw_triad(
    meshcat: Meshcat,
    path: str,
    X_PT: RigidTransform,
    length: float = 0.1,
    radius: float = 0.004,
    opacity: float = 1.0,
) -> None:
    """Draws a coordinate triad: x red, y green, z blue cylinders from the frame's origin.

    Meshcat-only drawing (like pydrake.visualization.AddFrameTriadIllustration, which adds
    SceneGraph geometry instead). Adds ``{path}/x-axis``, ``{path}/y-axis``, ``{path}/z-axis``
    and sets ``path``'s transform, so redraw or move it with ``meshcat.SetTransform(path, X)``
    and remove it with ``meshcat.Delete(path)``.

    Args:
        meshcat: The Meshcat to draw in.
        path: The triad's Meshcat path, e.g. "/triads/handover_zone" (relative paths are
            under "/drake").
        X_PT: The triad's pose in ``path``'s parent (the world for a top-level path).
        length: Axis length (m).
        radius: Axis radius (m).
        opacity: Alpha of the axes, in [0, 1].
    """
    meshcat.SetTransform(path, X_PT)
    # A Cylinder lies along its own z axis: turn it onto each axis, centred half-way along.
    rotations = (
        RotationMatrix.MakeYRotation(np.pi / 2),
        RotationMatrix.MakeXRotation(np.pi / 2),
        RotationMatrix(),
    )
    for i, (axis, rotation) in enumerate(zip("xyz", rotations)):
        rgb = np.eye(3)[i]
        axis_path = f"{path}/{axis}-axis"
        meshcat.SetObject(axis_path, Cylinder(radius, length), Rgba(*rgb, opacity))
        meshcat.SetTransform(axis_path, RigidTransform(rotation, 0.5 * length * np.eye(3)[i]))


def add_joint_sliders(
    builder: DiagramBuilder,
    meshcat: Meshcat,
    plant: MultibodyPlant,
    initial_value: np.ndarray | None = None,
) -> JointSliders:
    """Adds pydrake's JointSliders (one Meshcat slider per plant position) to a builder.

    Creating the sliders never blocks. To pose interactively, build the diagram and call
    ``sliders.Run(diagram, timeout=...)``, which blocks until Meshcat's "Stop" button or the
    timeout; guard it with ``is_short_mode()`` (e.g. ``timeout=0.1`` when short). Remove the
    sliders afterwards with ``meshcat.DeleteAddedControls()``.

    Args:
        builder: The builder that holds (the station holding) ``plant``.
        meshcat: The Meshcat to add the sliders to.
        plant: The plant to pose, e.g. ``station_plant(station)``.
        initial_value: Initial slider values, one per plant position (default: the plant's
            default positions).

    Returns:
        The JointSliders system (already added to ``builder``).
    """
    sliders = builder.AddSystem(JointSliders(meshcat, plant, initial_value=initial_value))
    sliders.set_name("joint_sliders")
    return sliders

"""Demo: both arms reach toward the hand-over zone, close and open their grippers, and return.

Run ``python -m bimanual.course.demo`` (``--duration 6`` for a longer one; ``make demo`` is the
designs' first run, ``bimanual.course.first_run``). It
simulates the ``handover`` station headless, records it in Meshcat and writes a
self-contained HTML replay (default ``out/handover_demo.html``, relative to the current
directory), then prints the replay's absolute path and the Meshcat URL. It never waits for
a browser or a key: the Meshcat server stops when the process exits, so open the HTML file.

Each arm follows a joint-space first-order-hold trajectory (a ``TrajectorySource`` on its
``iiwa_*.position`` input): default posture -> reach -> hold -> default. The right arm's
targets mirror the left's in the xz-plane (joints 1, 3, 5, 7 negated), which keeps the arms
apart (about 0.27 m between them at the reach pose).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from bimanual.station.scenario import Scenario, load_scenario
from bimanual.station.builder import default_commands, make_station, station_plant
from bimanual.station.visualization import (
    draw_triad,
    export_replay,
    frame_work,
    is_short_mode,
    simulate_and_record,
    start_meshcat,
)

SCENARIO = "handover"
DEFAULT_OUT = Path("out") / "handover_demo.html"
DEFAULT_DURATION_S = 4.0
SHORT_DURATION_S = 1.0  # default duration when BIMANUAL_SHORT is set

# The left arm's reach pose (rad): turned toward the zone (joint 1 < 0 turns the left arm,
# at y = +0.5, toward y = 0), shoulder and elbow forward, wrist turned. The gripper ends
# near (0.58, +0.22, 0.38) m, the right one at the mirror image.
Q_REACH_LEFT = np.array([-0.45, 0.6, 0.0, -1.3, 0.0, 1.0, 0.8])
# Mirrors joint positions from the left arm (at y = +0.5) to the right one (at y = -0.5).
MIRROR = np.array([-1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
WSG_CLOSED_M = 0.02
# Knot times as fractions of the duration.
ARM_KNOTS = (0.0, 0.35, 0.65, 1.0)  # default, reach, (hold) reach, default
WSG_KNOTS = (0.0, 0.35, 0.5, 0.65, 1.0)  # open, open, closed, open, open


@dataclass
class DemoResult:
    """What ``run_demo`` produced.

    Attributes:
        path: The HTML replay written (absolute).
        url: The Meshcat server's URL (live only while this process runs).
        simulator: The simulator after the run.
        q_default: {iiwa instance: default joint positions}.
        q_final: {iiwa instance: measured joint positions at the end}.
        max_deviation: {iiwa instance: max over time and joints of |q_measured - q_default|}.
        wall_time_s: Wall-clock time of build + simulation + export.
    """

    path: Path
    url: str
    simulator: Simulator
    q_default: dict[str, np.ndarray] = field(default_factory=dict)
    q_final: dict[str, np.ndarray] = field(default_factory=dict)
    max_deviation: dict[str, float] = field(default_factory=dict)
    wall_time_s: float = 0.0


def reach_pose(side: str) -> np.ndarray:
    """Returns the reach pose (7 joint positions, rad) of the ``"left"`` or ``"right"`` arm."""
    if side == "left":
        return Q_REACH_LEFT.copy()
    if side == "right":
        return MIRROR * Q_REACH_LEFT
    raise ValueError(f"side: '{side}'; expected 'left' or 'right'")


def arm_trajectory(q_default: np.ndarray, q_reach: np.ndarray, duration_s: float) -> PiecewisePolynomial:
    """Returns default -> reach -> hold -> default over ``duration_s``, linear in joint space.

    Args:
        q_default: Start and end joint positions (7,).
        q_reach: The reach joint positions (7,).
        duration_s: Total time (s), > 0.

    Returns:
        A 7-row FirstOrderHold PiecewisePolynomial on [0, duration_s].
    """
    samples = np.column_stack([q_default, q_reach, q_reach, q_default])
    return PiecewisePolynomial.FirstOrderHold(duration_s * np.array(ARM_KNOTS), samples)


def gripper_trajectory(opening_m: float, closed_m: float, duration_s: float) -> PiecewisePolynomial:
    """Returns the finger opening (m): open -> closes while the arm holds the reach -> open.

    Args:
        opening_m: The open (default) finger opening.
        closed_m: The finger opening when closed.
        duration_s: Total time (s), > 0.

    Returns:
        A 1-row FirstOrderHold PiecewisePolynomial on [0, duration_s].
    """
    samples = np.array([[opening_m, opening_m, closed_m, opening_m, opening_m]])
    return PiecewisePolynomial.FirstOrderHold(duration_s * np.array(WSG_KNOTS), samples)


def build_demo(
    meshcat: Meshcat, duration_s: float, scenario: Scenario | None = None
) -> tuple[Diagram, Diagram, dict[str, VectorLogSink]]:
    """Builds the handover station with trajectory sources on its position inputs.

    Args:
        meshcat: The Meshcat the station's visualizer draws to.
        duration_s: Duration of the trajectories (s).
        scenario: The scenario (default: ``handover``); needs arms named left and right.

    Returns:
        (diagram, station, {iiwa instance: logger of its position_measured output}).
    """
    scenario = scenario or load_scenario(SCENARIO)
    station = make_station(scenario, meshcat=meshcat)
    builder = DiagramBuilder()
    builder.AddSystem(station)
    defaults = default_commands(station, scenario)
    loggers = {}
    for side, arm in scenario.arms.items():
        q_default = defaults[f"{arm.iiwa}.position"]
        trajectories = {
            f"{arm.iiwa}.position": arm_trajectory(q_default, reach_pose(side), duration_s),
            f"{arm.wsg}.position": gripper_trajectory(
                float(defaults[f"{arm.wsg}.position"][0]), WSG_CLOSED_M, duration_s
            ),
        }
        for port_name, trajectory in trajectories.items():
            source = builder.AddSystem(TrajectorySource(trajectory))
            source.set_name(f"{port_name}.trajectory")
            builder.Connect(source.get_output_port(), station.GetInputPort(port_name))
        logger = LogVectorOutput(station.GetOutputPort(f"{arm.iiwa}.position_measured"), builder, 0.01)
        logger.set_name(f"{arm.iiwa}.position_log")
        loggers[arm.iiwa] = logger
    diagram = builder.Build()
    diagram.set_name("handover_demo")
    return diagram, station, loggers


def run_demo(
    duration_s: float = DEFAULT_DURATION_S,
    out: str | Path = DEFAULT_OUT,
    meshcat: Meshcat | None = None,
) -> DemoResult:
    """Builds, simulates and records the demo, and writes the HTML replay.

    Clears ``meshcat`` (scene and recording) first: the demo owns the scene.

    Args:
        duration_s: Simulated time (s), > 0.
        out: The HTML file to write (parent directories are created).
        meshcat: The Meshcat to use (default: ``start_meshcat()``).

    Returns:
        The DemoResult (path, URL, simulator, joint positions).
    """
    if not duration_s > 0:
        raise ValueError(f"duration_s must be > 0, got {duration_s}")
    start = time.perf_counter()
    meshcat = meshcat or start_meshcat()
    meshcat.Delete()
    meshcat.DeleteRecording()
    scenario = load_scenario(SCENARIO)
    diagram, station, loggers = build_demo(meshcat, duration_s, scenario)
    frame_work(meshcat, station_plant(station))
    zone = scenario.regions["handover_zone"]
    draw_triad(meshcat, "/demo/handover_zone", RigidTransform(np.asarray(zone.center)), length=0.15)

    simulator = simulate_and_record(diagram, meshcat, duration_s)
    path = export_replay(meshcat, out)

    plant = station_plant(station)
    context = simulator.get_context()
    plant_context = plant.GetMyContextFromRoot(context)
    result = DemoResult(path=path, url=meshcat.web_url(), simulator=simulator)
    for name, logger in loggers.items():
        instance = plant.GetModelInstanceByName(name)
        q_default = plant.GetDefaultPositions(instance)
        result.q_default[name] = q_default
        result.q_final[name] = plant.GetPositions(plant_context, instance).copy()
        log = logger.FindLog(context).data()  # (7, samples)
        result.max_deviation[name] = float(np.abs(log - q_default[:, None]).max())
    result.wall_time_s = time.perf_counter() - start
    return result


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m bimanual.course.demo [--duration S] [--out FILE.html]``.

    Returns:
        The exit status (0).
    """
    parser = argparse.ArgumentParser(prog="python -m bimanual.course.demo", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--duration", type=float, default=None,
        help=f"simulated seconds (default {DEFAULT_DURATION_S:g}, or {SHORT_DURATION_S:g} with BIMANUAL_SHORT=1)",
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"HTML replay to write (default {DEFAULT_OUT})")
    args = parser.parse_args(None if argv is None else [str(a) for a in argv])
    if args.duration is None:
        args.duration = SHORT_DURATION_S if is_short_mode() else DEFAULT_DURATION_S
    if not args.duration > 0:
        parser.error(f"--duration must be > 0, got {args.duration}")
    result = run_demo(duration_s=args.duration, out=args.out)
    moved = ", ".join(f"{name} {dev:.2f} rad" for name, dev in result.max_deviation.items())
    print(f"bimanual demo: simulated {args.duration:g} s in {result.wall_time_s:.1f} s (max joint travel: {moved})")
    print(f"Replay (self-contained HTML, open in a browser): {result.path}")
    print(f"Meshcat (live only while this process runs): {result.url}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

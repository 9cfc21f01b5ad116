"""Benchmark: how long the station takes to build, and how fast it simulates.

Prints JSON: the median wall and CPU time of building the station (`make_station`) and the
median real-time factors (simulated seconds per wall second, and per CPU second of this process)
of holding the default posture for `--sim-seconds` of the `handover` scenario, with the
simulator's step count and the station's continuous state size (its integrator's work). No
camera output is evaluated, so nothing renders. The load average is recorded beside them: on a
shared machine the wall figures depend on it, the CPU figures much less.

    .venv/bin/python benchmarks/station.py [--scenario handover] [--repeats 3] [--sim-seconds 10]
        [--json FILE]
"""

# No "from __future__ import annotations": the dataclasses below are made while the module loads
# outside sys.modules (tests/test_benchmarks_import.py), which string annotations do not allow.
import argparse
import dataclasses as dc
import os
import platform
import statistics
import subprocess
import time
from pathlib import Path

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from bimanual.station.scenario import load_scenario
from bimanual.station.builder import connect_constant_commands, default_commands, make_station
from bimanual.evaluation.store import emit_json


@dc.dataclass(frozen=True)
class Timing:
    """Wall and CPU seconds of one measured span."""

    wall_s: float
    cpu_s: float


def time_build(scenario) -> Timing:
    """Returns the wall and CPU time of one make_station call."""
    start, cpu_start = time.perf_counter(), time.process_time()
    make_station(scenario)
    return Timing(time.perf_counter() - start, time.process_time() - cpu_start)


@dc.dataclass(frozen=True)
class HoldRun:
    """One simulation of the station holding its default posture."""

    timing: Timing
    steps: int
    derivative_evaluations: int
    continuous_states: int


def hold_posture(scenario, sim_seconds: float) -> HoldRun:
    """Simulates the station holding its default posture for ``sim_seconds``."""
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scenario))
    connect_constant_commands(builder, station, default_commands(station, scenario))
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    start, cpu_start = time.perf_counter(), time.process_time()
    simulator.AdvanceTo(sim_seconds)
    timing = Timing(time.perf_counter() - start, time.process_time() - cpu_start)
    return HoldRun(timing, simulator.get_num_steps_taken(),
                   simulator.get_integrator().get_num_derivative_evaluations(),
                   simulator.get_context().num_continuous_states())


def _commit() -> str | None:
    """Returns the HEAD commit of the package's git work tree (None outside git)."""
    import bimanual

    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(bimanual.__file__).resolve().parent,
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="handover")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sim-seconds", type=float, default=10.0)
    parser.add_argument("--json", type=Path, help="also write the JSON here")
    args = parser.parse_args(argv)
    if args.repeats < 1 or not args.sim_seconds > 0:
        parser.error(f"--repeats must be >= 1 and --sim-seconds > 0, got {args.repeats} and {args.sim_seconds}")
    scenario = load_scenario(args.scenario)
    load_before = os.getloadavg()
    builds = [time_build(scenario) for _ in range(args.repeats)]
    runs = [hold_posture(scenario, args.sim_seconds) for _ in range(args.repeats)]
    factors = [args.sim_seconds / r.timing.wall_s for r in runs]
    cpu_factors = [args.sim_seconds / r.timing.cpu_s for r in runs]
    result = {
        "benchmark": "station",
        "scenario": scenario.name,
        "commit": _commit(),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "load_average_1min": [round(load_before[0], 2), round(os.getloadavg()[0], 2)],
        "repeats": args.repeats,
        "build_median_s": round(statistics.median(b.wall_s for b in builds), 4),
        "build_all_s": [round(b.wall_s, 4) for b in builds],
        "build_cpu_median_s": round(statistics.median(b.cpu_s for b in builds), 4),
        "sim_seconds": args.sim_seconds,
        "time_step_s": scenario.plant_config.time_step,
        "real_time_factor_median": round(statistics.median(factors), 3),
        "real_time_factor_all": [round(f, 3) for f in factors],
        "cpu_real_time_factor_median": round(statistics.median(cpu_factors), 3),
        "cpu_real_time_factor_all": [round(f, 3) for f in cpu_factors],
        "simulator_steps_per_sim_s": round(runs[0].steps / args.sim_seconds, 1),
        "derivative_evaluations_per_sim_s": round(runs[0].derivative_evaluations / args.sim_seconds, 1),
        "continuous_states": runs[0].continuous_states,
        "cameras_rendering": False,
        "machine": f"{platform.machine()}, {platform.python_version()}",
    }
    emit_json(result, args.json, indent=1)
    return result


if __name__ == "__main__":
    main()

"""Benchmark: how long the station takes to build, and how fast it simulates.

Prints JSON: the median wall time of building the station (`make_station`) and the median
real-time factor (simulated seconds per wall second) of holding the default posture for
`--sim-seconds` of the `handover` scenario. No camera output is evaluated, so nothing renders.

    .venv/bin/python benchmarks/station.py [--scenario handover] [--repeats 3] [--sim-seconds 10]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from bimanual.station.scenario import load_scenario
from bimanual.station.builder import connect_constant_commands, default_commands, make_station


def time_build(scenario) -> float:
    """Returns the wall time (s) of one make_station call."""
    start = time.perf_counter()
    make_station(scenario)
    return time.perf_counter() - start


def real_time_factor(scenario, sim_seconds: float) -> float:
    """Returns simulated seconds per wall second for holding the default posture."""
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scenario))
    connect_constant_commands(builder, station, default_commands(station, scenario))
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(sim_seconds)
    return sim_seconds / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="handover")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sim-seconds", type=float, default=10.0)
    args = parser.parse_args(argv)
    scenario = load_scenario(args.scenario)
    builds = [time_build(scenario) for _ in range(args.repeats)]
    factors = [real_time_factor(scenario, args.sim_seconds) for _ in range(args.repeats)]
    result = {
        "benchmark": "station",
        "scenario": scenario.name,
        "repeats": args.repeats,
        "build_median_s": round(statistics.median(builds), 4),
        "build_all_s": [round(b, 4) for b in builds],
        "sim_seconds": args.sim_seconds,
        "time_step_s": scenario.plant_config.time_step,
        "real_time_factor_median": round(statistics.median(factors), 3),
        "real_time_factor_all": [round(f, 3) for f in factors],
        "cameras_rendering": False,
        "machine": f"{platform.machine()}, {platform.python_version()}",
    }
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()

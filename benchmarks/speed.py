"""Benchmark: the speed figures of one place, each beside its target and the paper's figure.

Prints one JSON object with, per figure, the measured value, the target, the ratio to the target
and where it came from:

* trials: real-time factor (simulated / wall seconds) and median in-trial grasp decision
  (``grasp_compute_s``: look, fuse, choose) of geofenced/shared_bin, signaling/handover and
  single/crossing, read from a ``benchmarks/trial_profile.py`` JSON (``--profile``), or run
  here without cProfile (``--run-trials``, one trial per design, a few minutes);
* the hand-over grasp (Eq. 1, 100 candidates) and the bin grasp, stand-alone
  (``benchmarks/grasp_selection.py``), beside the paper's 2.5 s for the hand-over grasp;
* the exact QCQP depth-5 plan (``benchmarks/qcqp_planner.py``);
* one look of the hand-over zone's three cameras, with colour and depth only;
* 140 hand-over trials on two workers: the sum of a sweep file's trial wall times over two
  (``--sweep``, default ``benchmarks/results/signaling_handover.json``).

    .venv/bin/python benchmarks/speed.py [--profile benchmarks/results/trial_profile_after.json]
        [--run-trials] [--repeats 20] [--sweep FILE] [--json OUT]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import json
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"

PAPER_HANDOVER_GRASP_S = 2.5
"""The paper's hand-over grasp computation time (s)."""

TRIAL_TARGETS = {"signaling/handover": 2.5, "single/crossing": 2.0, "geofenced/shared_bin": 2.0}
"""Real-time factor each trial is to reach (issue: trials at least 2.5x faster than real time)."""
GRASP_DECISION_TARGET_S = 0.100
HANDOVER_GRASP_TARGET_S = 0.010
BIN_GRASP_TARGET_S = 0.025
QCQP_PLAN_TARGET_MS = 1.0
SWEEP_TARGET_MIN = 15.0


def _benchmark(name: str):
    """Imports a sibling benchmark script as a module."""
    spec = importlib.util.spec_from_file_location(f"benchmark_{name}", ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def figure(value: float | None, target: float, higher_is_better: bool, source: str, **extra) -> dict:
    """Returns one figure: value, target, how far from it (value/target or target/value: >= 1 meets it)."""
    met = None if value is None else (value / target if higher_is_better else target / value if value > 0 else None)
    return {"value": value, "target": target, "meets_target": None if met is None else met >= 1.0,
            "ratio_to_target": None if met is None else round(met, 3), "source": source, **extra}


def trial_figures(profiles: list[dict], source: str) -> dict:
    """Returns each trial's real-time factor and median grasp decision as figures."""
    out = {}
    for p in profiles:
        cell = f"{p['design']}/{p['task']}"
        out[f"{cell} real-time factor"] = figure(
            p["real_time_factor"], TRIAL_TARGETS.get(cell, 2.0), True, source,
            seed=p["seed"], sim_time_s=p["sim_time_s"], wall_time_s=p["wall_time_s"],
            cpu_real_time_factor=p.get("cpu_real_time_factor"))
        if p.get("grasp_compute_median_s") is not None:
            out[f"{cell} grasp decision median (s)"] = figure(
                round(p["grasp_compute_median_s"], 4), GRASP_DECISION_TARGET_S, False, source,
                paper_handover_grasp_s=PAPER_HANDOVER_GRASP_S,
                paper_ratio=round(PAPER_HANDOVER_GRASP_S / p["grasp_compute_median_s"], 1))
    return out


def planner_figures(repeats: int) -> dict:
    """Times the stand-alone grasp selections and the QCQP plan."""
    grasp = _benchmark("grasp_selection")
    with contextlib.redirect_stdout(io.StringIO()):
        selection = grasp.main(["--repeats", str(repeats)])
    qcqp = _benchmark("qcqp_planner")
    from bimanual.planning.qcqp import solve_step_exact

    plan_ms = qcqp.median_ms(lambda: qcqp.swap_plan(solve_step_exact), repeats)
    source = "measured now (benchmarks/grasp_selection.py, benchmarks/qcqp_planner.py)"
    return {
        "hand-over grasp, 100 candidates (s)": figure(
            selection["handover_median_s"], HANDOVER_GRASP_TARGET_S, False, source,
            paper_s=PAPER_HANDOVER_GRASP_S, paper_ratio=round(PAPER_HANDOVER_GRASP_S / selection["handover_median_s"], 1),
            cpu_median_s=selection.get("handover_cpu_median_s")),
        "bin grasp, 100 candidates (s)": figure(
            selection["median_s"], BIN_GRASP_TARGET_S, False, source, cpu_median_s=selection.get("cpu_median_s")),
        "QCQP depth-5 exact plan (ms)": figure(plan_ms, QCQP_PLAN_TARGET_MS, False, source),
    }


def look_figures(repeats: int) -> dict:
    """Times one look of the hand-over zone's three cameras (render and convert to world-frame
    clouds) with colour (``<camera>.point_cloud``) and depth only (``<camera>.depth_point_cloud``),
    each on a fresh context (nothing cached), the two in turn."""
    import statistics

    from bimanual.station.builder import make_station
    from bimanual.station.scenario import load_scenario

    scenario = load_scenario("handover")
    station = make_station(scenario)
    cameras = scenario.regions["handover_zone"].cameras
    times: dict[str, list[float]] = {"point_cloud": [], "depth_point_cloud": []}
    for _ in range(repeats):
        for port in times:
            context = station.CreateDefaultContext()
            start = time.perf_counter()
            for camera in cameras:
                station.GetOutputPort(f"{camera}.{port}").Eval(context)
            times[port].append(time.perf_counter() - start)
    colour, depth = (round(statistics.median(times[p]), 4) for p in times)
    return {"look, 3 cameras, colour and depth (s)": {"value": colour, "source": "measured now"},
            "look, 3 cameras, depth only (s)": {"value": depth, "source": "measured now",
                                                "ratio_to_colour": round(colour / depth, 2)}}


def sweep_figure(path: Path) -> dict:
    """Returns the wall time of a sweep's trials on two workers (minutes) as a figure."""
    report = json.loads(path.read_text())
    trials = report.get("trials")
    if not isinstance(trials, list) or not trials:
        raise ValueError(f"{path}: expected a benchmark JSON with a non-empty 'trials' list")
    minutes = sum(float(t["wall_time_s"]) for t in trials) / 2 / 60
    return {f"{len(trials)} {report.get('design')}/{report.get('task')} trials on 2 workers (min)": figure(
        round(minutes, 1), SWEEP_TARGET_MIN, False, f"{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}: "
        "sum of the trials' wall times / 2", measured=report.get("measured"))}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", type=Path, default=RESULTS / "trial_profile_after.json",
                        help="a benchmarks/trial_profile.py JSON to read the trials from")
    parser.add_argument("--run-trials", action="store_true", help="run one trial per design here instead")
    parser.add_argument("--repeats", type=int, default=20, help="repeats of the planner timings")
    parser.add_argument("--sweep", type=Path, default=RESULTS / "signaling_handover.json")
    parser.add_argument("--json", type=Path, help="also write the JSON here")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1, got {args.repeats}")
    if args.run_trials:
        with contextlib.redirect_stdout(io.StringIO()):
            profile = _benchmark("trial_profile").main(["--no-cprofile"])
        trials = trial_figures(profile["profiles"], "measured now (benchmarks/trial_profile.py --no-cprofile)")
    elif args.profile.is_file():
        profile = json.loads(args.profile.read_text())
        if "profiles" not in profile:
            parser.error(f"{args.profile}: expected a benchmarks/trial_profile.py JSON (a 'profiles' list)")
        trials = trial_figures(profile["profiles"], f"{args.profile.name} (commit {profile.get('commit')}, "
                                                    f"cProfile {'on' if profile.get('cprofile') else 'off'})")
    else:
        parser.error(f"--profile {args.profile}: no such file (or pass --run-trials)")
    figures = {**trials, **planner_figures(args.repeats), **look_figures(max(3, args.repeats // 4))}
    if args.sweep.is_file():
        figures.update(sweep_figure(args.sweep))
    report = {
        "benchmark": "speed",
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": f"{platform.machine()}, {platform.python_version()}",
        "paper_handover_grasp_s": PAPER_HANDOVER_GRASP_S,
        "figures": figures,
    }
    text = json.dumps(report, indent=1)
    print(text)
    if args.json is not None:
        args.json.write_text(text + "\n")
    return report


if __name__ == "__main__":
    main()

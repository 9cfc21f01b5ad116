"""Benchmark: the speed figures of one place, each beside its target and the paper's figure.

Prints one JSON object with, per figure, the measured value, the target, the ratio to the target
and where it came from:

* trials: real-time factor (simulated / wall seconds: host-bound, with the CPU one beside it)
  and median in-trial grasp decision (``grasp_compute_s``: look, fuse, choose; wall, with its CPU
  median beside it where the profile has it) of geofenced/shared_bin, signaling/handover,
  single/crossing and single/shared_bin, read from a ``benchmarks/trial_profile.py`` JSON
  (``--profile``), or run here without cProfile (``--run-trials``, one trial per cell, minutes);
* the hand-over grasp (Eq. 1, 100 candidates) and the bin grasp, stand-alone
  (``benchmarks/grasp_selection.py``), beside the paper's 2.5 s for the hand-over grasp;
* the exact QCQP depth-5 plan (``benchmarks/qcqp_planner.py``);
* one look of the hand-over zone's three cameras, with colour and depth only;
* the receiver's grasp decision on the posed hand-over scene (``decision_figures``: render the
  zone's three cameras, fuse (no normal fit deep in the grippers, as in a trial, where the
  version has it), drop its own gripper's points, choose the grasp; the arm's IK
  check is not included), and with ``--compare REV`` the same decision with the perception and
  grasping modules as of REV, the two in turn, with whether they chose the same grasp;
* 140 hand-over trials on two workers: the sum of a sweep file's trial wall times over two
  (``--sweep``, default ``benchmarks/results/signaling_handover.json``);
* beside the figures (the issue sets no target for it), a trial's build (``runner.build_trial``)
  after the first in a process, in CPU seconds, with the models parsed from their text and from
  their files, read from a ``benchmarks/build_cost.py`` JSON (``--build``).

    .venv/bin/python benchmarks/speed.py [--profile benchmarks/results/trial_profile_look.json]
        [--run-trials] [--repeats 20] [--sweep FILE] [--build FILE] [--compare REV] [--json OUT]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import inspect
import io
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bimanual.evaluation.store import emit_json, provenance

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"

PAPER_HANDOVER_GRASP_S = 2.5
"""The paper's hand-over grasp computation time (s)."""

TRIAL_TARGETS = {"signaling/handover": 2.5, "single/crossing": 2.0, "geofenced/shared_bin": 2.0,
                 "single/shared_bin": 2.0}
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
                cpu_median_s=p.get("grasp_compute_cpu_median_s"),
                paper_handover_grasp_s=PAPER_HANDOVER_GRASP_S,
                paper_ratio=round(PAPER_HANDOVER_GRASP_S / p["grasp_compute_median_s"], 1))
    return out


def planner_figures(repeats: int, revision: str | None = None) -> dict:
    """Times the stand-alone grasp selections and the QCQP plan (and, with ``revision``, those of
    that revision in turn with this version's, as ``--compare`` of each benchmark does)."""
    grasp = _benchmark("grasp_selection")
    with contextlib.redirect_stdout(io.StringIO()):
        selection = grasp.main(["--repeats", str(repeats)] + (["--compare", revision] if revision else []))
    qcqp = _benchmark("qcqp_planner")
    from bimanual.planning.qcqp import solve_step_exact

    plan_ms = qcqp.median_ms(lambda: qcqp.swap_plan(solve_step_exact), repeats)
    source = "measured now (benchmarks/grasp_selection.py, benchmarks/qcqp_planner.py)"
    compared = {}
    if revision:
        side = qcqp.compare(revision, repeats)
        then = selection["compare"]
        compared = {
            f"QCQP depth-5 exact plan, side by side with {revision} (ms)": {
                "now_wall_ms": side["now_plan_wall_ms"], "now_cpu_ms": side["now_plan_cpu_ms"],
                "then_wall_ms": side["then_plan_wall_ms"], "then_cpu_ms": side["then_plan_cpu_ms"],
                "cpu_speed_up": round(side["then_plan_cpu_ms"] / side["now_plan_cpu_ms"], 2),
                "same_key_frames": side["same_key_frames"], "target": QCQP_PLAN_TARGET_MS},
            f"hand-over grasp, side by side with {revision} (s)": {
                "now_s": selection["handover_median_s"], "now_cpu_s": selection["handover_cpu_median_s"],
                "then_s": then["handover_median_s"], "then_cpu_s": then["handover_cpu_median_s"],
                "target": HANDOVER_GRASP_TARGET_S},
        }
    plan_cpu_ms = qcqp.timed_in_turn({"plan": lambda: qcqp.swap_plan(solve_step_exact)}, repeats)["plan"]["cpu_ms"]
    return {
        "hand-over grasp, 100 candidates (s)": figure(
            selection["handover_median_s"], HANDOVER_GRASP_TARGET_S, False, source,
            paper_s=PAPER_HANDOVER_GRASP_S, paper_ratio=round(PAPER_HANDOVER_GRASP_S / selection["handover_median_s"], 1),
            cpu_median_s=selection.get("handover_cpu_median_s")),
        "bin grasp, 100 candidates (s)": figure(
            selection["median_s"], BIN_GRASP_TARGET_S, False, source, cpu_median_s=selection.get("cpu_median_s")),
        "QCQP depth-5 exact plan (ms)": figure(plan_ms, QCQP_PLAN_TARGET_MS, False, source, cpu_median_ms=plan_cpu_ms),
        **compared,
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


DECISION_MODULES = ("perception", "grasping", "handover_grasp")
"""The modules of ``bimanual.skills`` a grasp decision runs through, in import order."""


def skills_at(revision: str) -> dict:
    """Imports ``bimanual/skills/{perception,grasping,handover_grasp}.py`` as of a git revision, each
    importing the others of that revision (as ``<name>_at_revision``)."""
    folder = Path(tempfile.mkdtemp(prefix="speed_"))
    for name in DECISION_MODULES:
        shown = subprocess.run(["git", "-C", str(ROOT), "show", f"{revision}:bimanual/skills/{name}.py"],
                               capture_output=True, text=True)
        if shown.returncode != 0:
            raise SystemExit(f"--compare {revision}: git show bimanual/skills/{name}.py failed: {shown.stderr.strip()}")
        text = shown.stdout
        for other in DECISION_MODULES:
            text = text.replace(f"from bimanual.skills.{other} import", f"from {other}_at_revision import")
        (folder / f"{name}_at_revision.py").write_text(text)
    sys.path.insert(0, str(folder))
    return {name: importlib.import_module(f"{name}_at_revision") for name in DECISION_MODULES}


def decision_figures(repeats: int, revision: str | None = None) -> dict:
    """Times the receiver's grasp decision on the posed hand-over scene, each repeat on a fresh
    context (the cameras render) and at a slightly different giver opening (as the estimate is in
    a trial, so no gripper model is cached), with this version's modules and, with ``revision``,
    with that revision's, the two in turn."""
    import numpy as np

    from bimanual.course.scenes import handover_scene
    from bimanual.designs.signaling.params import PerceptionParams
    from bimanual.designs.signaling.receiver_grasp import zone_no_normal_boxes
    from bimanual.skills import grasping, handover_grasp, perception
    from bimanual.skills.motion import gripper_pose
    from bimanual.station.builder import region_pose, station_plant

    scene = handover_scene("004_sugar_box")
    station, region = scene.station, scene.scenario.regions["handover_zone"]
    plant = station_plant(station)
    plant_context = plant.GetMyContextFromRoot(scene.station_context)
    X_WR = region_pose(plant, plant_context, region)
    p_WC = [perception.camera_pose(plant, plant_context, scene.scenario.camera(c)).translation() for c in region.cameras]
    walls = tuple(perception.region_model_boxes(station, scene.station_context, region))
    X_WG_own = gripper_pose(plant, plant_context, scene.scenario.arms[scene.receiver])
    no_normals = zone_no_normal_boxes(X_WG_own, 0.1, scene.X_WG_giver, PerceptionParams().own_gripper_margin,
                                      handover_grasp.HandoverGraspParams().split_margin)
    versions = {"now": {"perception": perception, "grasping": grasping, "handover_grasp": handover_grasp}}
    if revision:
        versions[revision] = skills_at(revision)

    def decide(modules: dict, k: int):
        P, H = modules["perception"], modules["handover_grasp"]
        context = scene.station_context.Clone()
        clouds = [station.GetOutputPort(f"{c}.depth_point_cloud").Eval(context) for c in region.cameras]
        skip = {"no_normals": no_normals} if "no_normals" in inspect.signature(P.fuse_camera_clouds).parameters else {}
        cloud = P.fuse_camera_clouds(clouds, p_WC, X_WR, region, walls=walls, **skip)
        cloud = P.subset(cloud, ~H.giver_mask(cloud.xyzs().T, X_WG_own, 0.1 - 1e-5 * k, margin=0.01))
        opening = scene.giver_opening + 0.005 + 1e-5 * k
        return H.select_handover_grasp(cloud, scene.X_WG_giver, opening, np.random.default_rng(k))

    wall: dict[str, list[float]] = {v: [] for v in versions}
    cpu: dict[str, list[float]] = {v: [] for v in versions}
    chosen: dict[str, list] = {v: [] for v in versions}
    for k in range(repeats + 1):
        for version, modules in versions.items():
            start, start_cpu = time.perf_counter(), time.process_time()
            result = decide(modules, k)
            if k > 0:  # the first round warms up
                wall[version].append(time.perf_counter() - start)
                cpu[version].append(time.process_time() - start_cpu)
                chosen[version].append(None if not result.found else result.X_WG.GetAsMatrix4().tobytes())
    out = {}
    for version in versions:
        name = "hand-over grasp decision: render, fuse, choose (s)" + ("" if version == "now" else f", at {version}")
        out[name] = figure(round(statistics.median(wall[version]), 4), GRASP_DECISION_TARGET_S, False,
                           "measured now (benchmarks/speed.py decision_figures)",
                           cpu_median_s=round(statistics.median(cpu[version]), 4), repeats=repeats,
                           **({} if version == "now" else {"same_grasps": chosen[version] == chosen["now"]}))
    return out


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


def build_figure(path: Path) -> dict:
    """Returns a ``build_cost.py`` JSON's median CPU seconds per trial build, per variant."""
    report = json.loads(path.read_text())
    if "median_cpu_s" not in report:
        raise ValueError(f"{path}: expected a benchmarks/build_cost.py JSON (a 'median_cpu_s' mapping)")
    return {"cell": f"{report['design']}/{report['task']}",
            "median_cpu_s": {v: parts["total"] for v, parts in report["median_cpu_s"].items()},
            "source": f"{path.name} (commit {report.get('commit')}, {report.get('date')})"}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", type=Path, default=RESULTS / "trial_profile_look.json",
                        help="a benchmarks/trial_profile.py JSON to read the trials from")
    parser.add_argument("--run-trials", action="store_true", help="run one trial per design here instead")
    parser.add_argument("--repeats", type=int, default=20, help="repeats of the planner timings")
    parser.add_argument("--sweep", type=Path, default=RESULTS / "signaling_handover.json")
    parser.add_argument("--build", type=Path, default=RESULTS / "build_cost.json",
                        help="a benchmarks/build_cost.py JSON (the trial build's CPU time)")
    parser.add_argument("--compare", metavar="REV",
                        help="also time the planners and the grasp decision as of this git revision")
    parser.add_argument("--json", type=Path, help="also write the JSON here")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1, got {args.repeats}")
    load_before = os.getloadavg()[0]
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
    figures = {**trials, **planner_figures(args.repeats, args.compare), **look_figures(max(3, args.repeats // 4)),
               **decision_figures(max(3, args.repeats // 2), args.compare)}
    if args.sweep.is_file():
        figures.update(sweep_figure(args.sweep))
    report = {
        "benchmark": "speed",
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "commit": provenance()["git_commit"],
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "machine": f"{platform.machine()}, {platform.python_version()}",
        "paper_handover_grasp_s": PAPER_HANDOVER_GRASP_S,
        "figures": figures,
    }
    if args.build.is_file():
        report["trial_build"] = build_figure(args.build)
    emit_json(report, args.json, indent=1)
    return report


if __name__ == "__main__":
    main()

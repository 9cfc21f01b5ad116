"""Benchmark: where one trial's wall time goes, per design.

Runs one seeded trial of each design (or the one asked for) and splits its wall time into the
station build, the physics (the simulator and every C++ system: plant, drivers, differential IK),
camera rendering, point-cloud processing, grasp selection, IK and planning, the controllers'
other Python updates and the monitors. The split comes from timers wrapped around known
functions for the length of the run; each category counts its own time only (a grasp search
inside a controller update is grasp time, not controller time), and physics is the simulated
span minus every timed Python callback inside it. The process's CPU time is given beside the wall
time: on a shared machine it depends less on what else runs; so does the machine's load average
(1-minute, at the start and the end). The simulator's step count, its integrator's derivative
evaluations and the diagram's continuous state size tell how much integration the physics did. With ``--cprofile`` (the default) the run is
also profiled and the top functions by cumulative time are listed. Prints JSON; ``--json``
writes it to a file too.

    .venv/bin/python benchmarks/trial_profile.py [--design signaling] [--task handover] [--seed 0]
        [--top 25] [--no-cprofile] [--json benchmarks/results/trial_profile.json] [--record DIR]
        [--split decision]

``--split decision`` instead splits the CPU time of the trial's grasp decisions (the trial JSON's
``grasp_compute_s``: look, fuse, choose) into rendering, fusing and cropping, the own-gripper and
opening estimates, segmentation, candidate selection and the IK checks.

With no ``--design`` it profiles geofenced/shared_bin, signaling/handover, single/crossing and
single/shared_bin, one after another in this process. Each trial's grasp decisions are timed in
wall time (``grasp_compute_median_s``, as the trial JSON records them) and in CPU time
(``grasp_compute_cpu_median_s``: what they cost, whatever else runs on the host).
"""


import argparse
import cProfile
import dataclasses as dc
import functools
import importlib
import json
import os
import platform
import pstats
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from bimanual.evaluation.store import emit_json

ROOT = Path(__file__).resolve().parent.parent

DEFAULT_CELLS = (("geofenced", "shared_bin"), ("signaling", "handover"), ("single", "crossing"), ("single", "shared_bin"))

CATEGORIES = {
    "rendering": (
        "bimanual.designs.signaling.arm_controller:HandoverArmController._cloud",
        "bimanual.designs.geofenced.controller:GeofencedArmController.source_cloud",
        "bimanual.designs.single.sensing:Senses.source_cloud",
    ),
    "point_cloud": (
        "bimanual.skills.perception:fuse_camera_clouds",
        "bimanual.skills.perception:object_members",
        "bimanual.skills.perception:segment_objects",
        "bimanual.skills.handover_grasp:split_cloud",
        "bimanual.skills.grasping:remove_gripper_points",
        "bimanual.designs.signaling.receiver_grasp:estimate_giver_opening",
    ),
    "grasp_selection": (
        "bimanual.skills.grasping:select_grasp",
        "bimanual.skills.handover_grasp:select_handover_grasp",
    ),
    "ik_and_planning": (
        "bimanual.skills.motion:check_reachable",
        "bimanual.skills.motion:joint_path_poses",
        "bimanual.planning.qcqp:solve_step_exact",
        "bimanual.planning.qcqp:solve_step_program",
        "bimanual.planning.recursive_planner:plan_recursive",
        "bimanual.planning.recursive_planner:plan_clearance_point",
        "bimanual.planning.clearance:ArmClearance.check",
        "bimanual.planning.clearance:ArmClearance.joint_path",
        "bimanual.planning.clearance:ArmClearance.distance",
    ),
    "controllers": (
        "bimanual.skills.controller:PlanFollowingController._update",
        "bimanual.skills.controller:PlanFollowingController._pose",
        "bimanual.skills.controller:PlanFollowingController._opening",
        "bimanual.designs.signaling.arm_controller:HandoverArmController._calc_force_limit",
        "bimanual.skills.motion:PoseTrajectorySource._calc",
        "bimanual.skills.motion:TrackingMonitor._calc_measured",
        "bimanual.skills.motion:TrackingMonitor._calc_error",
        "bimanual.skills.motion:TrackingMonitor._calc_ok",
    ),
    "monitors": (
        "bimanual.evaluation.monitors:TrialMonitor._sample",
    ),
}
"""Each category's functions, as ``module:qualified name``. Names that a version of the package
does not have are skipped (and listed in the output as ``missing``)."""

DECISION_CATEGORIES = {
    "render": (
        "bimanual.designs.signaling.arm_controller:HandoverArmController._cloud",
        "bimanual.designs.geofenced.controller:GeofencedArmController.source_cloud",
        "bimanual.designs.single.sensing:Senses.source_cloud",
    ),
    "crop": ("bimanual.skills.perception:_crop",),
    "normals": ("bimanual.skills.perception:fit_normals",),
    "fuse": ("bimanual.skills.perception:fuse_camera_clouds",),
    "own_gripper_and_opening": (
        "bimanual.skills.handover_grasp:giver_mask",
        "bimanual.designs.signaling.receiver_grasp:estimate_giver_opening",
        "bimanual.skills.grasping:remove_gripper_points",
    ),
    "segmentation": (
        "bimanual.skills.segmentation:segment",
        "bimanual.skills.bin_picking:free_first",
        "bimanual.skills.bin_picking:BinPicker.takeable",
        "bimanual.skills.perception:object_members",
    ),
    "candidates": (
        "bimanual.skills.grasping:select_grasp",
        "bimanual.skills.handover_grasp:select_handover_grasp",
    ),
    "ik_checks": ("bimanual.skills.bin_picking:BinPicker._reachable",),
}
"""``--split decision``: the parts of a grasp decision (look, fuse, choose), each its own CPU time.
The render category is the cameras' port evaluations (rendering and the depth image's cloud: depth
only for ``signaling`` and ``geofenced``, which read ``<camera>.depth_point_cloud``, colour and depth
for ``single``, whose ownership reads the colours); crop is each camera's crop to the region (less
its walls), normals the 2.5 mm thinning's plane fit, fuse the rest of ``fuse_camera_clouds`` (the
thinning, the fused 5 mm down-sampling and the normals' renormalization). The
hand-over receiver's reach checks (``receiver_grasp.first_reachable``) are planning time, outside
``grasp_compute_s``, and are not counted."""


class CategoryClock:
    """Accumulates each category's own wall time: entering a nested category pauses the outer one."""

    def __init__(self, now: Callable[[], float] = time.perf_counter) -> None:
        self.seconds: dict[str, float] = {}
        self._now = now
        self.calls: dict[str, int] = {}
        self._stack: list[tuple[str, float]] = []

    def wrap(self, category: str, function: Callable) -> Callable:
        """Returns ``function`` timed under ``category``."""
        @functools.wraps(function)
        def timed(*args, **kwargs):
            now = self._now()
            if self._stack:
                outer, since = self._stack[-1]
                self.seconds[outer] = self.seconds.get(outer, 0.0) + now - since
            self._stack.append((category, now))
            self.calls[category] = self.calls.get(category, 0) + 1
            try:
                return function(*args, **kwargs)
            finally:
                end = self._now()
                _, since = self._stack.pop()
                self.seconds[category] = self.seconds.get(category, 0.0) + end - since
                if self._stack:
                    self._stack[-1] = (self._stack[-1][0], end)

        timed.__wrapped_by_trial_profile__ = True
        return timed


def _resolve(target: str) -> tuple[object, str, Callable] | None:
    """Returns (owner, attribute, function) for ``module:qualname``, or None if it does not exist."""
    module_name, _, qualname = target.partition(":")
    try:
        owner = importlib.import_module(module_name)
    except ImportError:
        return None
    *path, attribute = qualname.split(".")
    for name in path:
        owner = getattr(owner, name, None)
        if owner is None:
            return None
    function = owner.__dict__.get(attribute) if isinstance(owner, type) else getattr(owner, attribute, None)
    return None if function is None else (owner, attribute, function)


def install_timers(clock: CategoryClock, categories: dict[str, tuple[str, ...]] = CATEGORIES,
                   ) -> tuple[list[Callable[[], None]], list[str]]:
    """Wraps every category's functions, in their classes and wherever a module imported them.

    Args:
        clock: The clock the wrapped functions report to.
        categories: Each category's functions (``CATEGORIES`` or ``DECISION_CATEGORIES``).

    Returns:
        (undo callbacks, targets not found).
    """
    undo, missing = [], []
    for category, targets in categories.items():
        for target in targets:
            found = _resolve(target)
            if found is None:
                missing.append(target)
                continue
            owner, attribute, function = found
            timed = clock.wrap(category, function)
            holders = [owner] if isinstance(owner, type) else [
                m for m in list(sys.modules.values())
                if getattr(m, "__name__", "").startswith("bimanual") and getattr(m, attribute, None) is function]
            for holder in holders:
                setattr(holder, attribute, timed)
                undo.append(functools.partial(setattr, holder, attribute, function))
    return undo, missing


def _import_designs() -> None:
    """Imports every module the categories name, so that ``from x import f`` copies get wrapped too."""
    from bimanual.designs.registry import get_design

    for design in ("geofenced", "signaling", "single", "single_clearance"):
        try:
            get_design(design)
        except ValueError:
            pass
    for target in (t for c in (CATEGORIES, DECISION_CATEGORIES) for targets in c.values() for t in targets):
        try:
            importlib.import_module(target.partition(":")[0])
        except ImportError:
            pass


@dc.dataclass
class Profile:
    """One trial's time split."""

    design: str
    task: str
    seed: int
    success: bool
    failure: str | None
    sim_time_s: float
    wall_time_s: float
    real_time_factor: float
    cpu_time_s: float
    cpu_real_time_factor: float
    split_s: dict[str, float]
    calls: dict[str, int]
    grasp_compute_median_s: float | None
    grasp_compute_cpu_median_s: float | None
    untimed_python_in_simulator_s: float | None
    simulator_steps: int
    derivative_evaluations: int
    continuous_states: int
    top_functions: list[dict]
    missing: list[str]


def _top_functions(profiler: cProfile.Profile, top: int) -> list[dict]:
    """Returns the ``top`` functions by cumulative time (file:line(function), calls, own and cumulative s)."""
    stats = pstats.Stats(profiler)
    rows = []
    for (file, line, name), (_, calls, own, cumulative, _) in stats.stats.items():
        where = name if file == "~" else f"{Path(file).as_posix().split('/site-packages/')[-1].split('/main/')[-1]}:{line}({name})"
        rows.append({"function": where, "calls": calls, "own_s": round(own, 3), "cumulative_s": round(cumulative, 3)})
    rows.sort(key=lambda r: -r["cumulative_s"])
    return rows[:top]


def _python_inside(profiler: cProfile.Profile, file_suffix: str, name: str) -> float:
    """Returns the time a Python function spent in the Python functions below it.

    Drake's bindings are not Python functions, so cProfile counts ``Simulator.AdvanceTo``'s own
    work as the own time of the Python function that called it (``Trial.simulate``); what remains
    of that function's cumulative time is the Python the simulator called back.
    """
    stats = pstats.Stats(profiler).stats
    return sum(ct - tt for key, (_, _, tt, ct, _) in stats.items() if key[0].endswith(file_suffix) and key[2] == name)


def profile_trial(design: str, task: str, seed: int, top: int = 25, use_cprofile: bool = True,
                  record: Path | None = None) -> Profile:
    """Runs one trial with the category timers (and cProfile) and returns its time split.

    Args:
        design: The design.
        task: The task.
        seed: The seed.
        top: How many cProfile functions to list.
        use_cprofile: Profile with cProfile too (else timers only).
        record: If given, a folder: the trial's JSON record is written there as
            ``<design>__<task>__<seed>.json``, as ``tools/regression.py record`` names it (the
            timers do not change what the robots do, so ``tools/regression.py diff`` compares it).
    """
    import numpy as np
    from bimanual.evaluation import runner

    _import_designs()
    clock = CategoryClock()
    undo, missing = install_timers(clock)
    cpu_of = {}
    undo.append(_cpu_beside_stopwatches(cpu_of))
    profiler = cProfile.Profile() if use_cprofile else None
    try:
        if profiler is not None:
            profiler.enable()
        start, cpu_start = time.perf_counter(), time.process_time()
        trial = runner.build_trial(design, task, seed)
        built = time.perf_counter()
        trial.stop_rule = clock.wrap("monitors", trial.stop_rule)
        trial.simulator.set_monitor(trial.stop_rule)
        before_sim = dict(clock.seconds)
        trial.simulate()
        end, cpu_end = time.perf_counter(), time.process_time()
        if profiler is not None:
            profiler.disable()
    finally:
        for restore in undo:
            restore()
    result = trial.result(end - start)
    if record is not None:
        record.mkdir(parents=True, exist_ok=True)
        (record / f"{design}__{task}__{seed}.json").write_text(
            json.dumps(result.to_json(), indent=2, sort_keys=True) + "\n")
    total = dict(clock.seconds)
    during_sim = sum(total.values()) - sum(before_sim.values())
    split = {"build": built - start - sum(before_sim.values()), "physics": end - built - during_sim}
    split.update({category: total.get(category, 0.0) for category in CATEGORIES})
    grasp = result.grasp_compute_s
    return Profile(
        design=design, task=task, seed=seed, success=result.success, failure=result.failure,
        sim_time_s=result.sim_time_s, wall_time_s=round(end - start, 3),
        real_time_factor=round(result.sim_time_s / (end - start), 3),
        cpu_time_s=round(cpu_end - cpu_start, 3), cpu_real_time_factor=round(result.sim_time_s / (cpu_end - cpu_start), 3),
        split_s={k: round(v, 3) for k, v in split.items()}, calls=dict(clock.calls),
        grasp_compute_median_s=float(np.median(grasp)) if grasp else None,
        grasp_compute_cpu_median_s=round(float(np.median([cpu_of[t].pop(0) for t in grasp])), 4) if grasp else None,
        untimed_python_in_simulator_s=None if profiler is None else round(
            _python_inside(profiler, "runner.py", "simulate") - during_sim, 3),
        simulator_steps=trial.simulator.get_num_steps_taken(),
        derivative_evaluations=trial.simulator.get_integrator().get_num_derivative_evaluations(),
        continuous_states=trial.simulator.get_context().num_continuous_states(),
        top_functions=_top_functions(profiler, top) if profiler is not None else [],
        missing=missing,
    )


@dc.dataclass
class DecisionSplit:
    """One trial's grasp decisions (the ``Stopwatch``es of ``grasp_compute_s``) split by part, in CPU seconds."""

    design: str
    task: str
    seed: int
    success: bool
    decisions: int
    decision_cpu_s: list[float]
    decision_cpu_median_s: float | None
    split_cpu_s: dict[str, float]
    calls: dict[str, int]
    missing: list[str]


def _cpu_stopwatches() -> Callable[[], None]:
    """Makes every ``Stopwatch`` time CPU instead of wall time; returns the undo callback."""
    from bimanual.skills.controller import Stopwatch

    enter, leave = Stopwatch.__enter__, Stopwatch.__exit__

    def cpu_enter(watch):
        watch._start = time.process_time()
        return watch

    def cpu_exit(watch, *exc):
        watch.durations.append(time.process_time() - watch._start)

    Stopwatch.__enter__, Stopwatch.__exit__ = cpu_enter, cpu_exit

    def undo() -> None:
        Stopwatch.__enter__, Stopwatch.__exit__ = enter, leave

    return undo


GRASP_COMPUTE_DIGITS = 5
"""The decimals of the trial record's ``grasp_compute_s`` (``runner``'s result rounds them)."""


def _cpu_beside_stopwatches(cpu_of: dict[float, list[float]]) -> Callable[[], None]:
    """Makes every ``Stopwatch`` also time CPU: ``cpu_of[wall duration rounded as the trial's
    record rounds it]`` lists the CPU durations of the calls with that wall duration, in order (the
    wall durations it records are unchanged); returns the undo callback."""
    from bimanual.skills.controller import Stopwatch

    enter, leave = Stopwatch.__enter__, Stopwatch.__exit__

    def both_enter(watch):
        watch._cpu_start = time.process_time()
        return enter(watch)

    def both_exit(watch, *exc):
        leave(watch, *exc)
        cpu_of.setdefault(round(watch.durations[-1], GRASP_COMPUTE_DIGITS), []).append(
            time.process_time() - watch._cpu_start)

    Stopwatch.__enter__, Stopwatch.__exit__ = both_enter, both_exit

    def undo() -> None:
        Stopwatch.__enter__, Stopwatch.__exit__ = enter, leave

    return undo


def split_decisions(design: str, task: str, seed: int, sim_seconds: float | None = None) -> DecisionSplit:
    """Runs one trial and splits the CPU time of its grasp decisions into ``DECISION_CATEGORIES``.

    The stopwatches behind ``grasp_compute_s`` time CPU for the run, so the decisions' total and
    the parts compare (the parts run only inside decisions; what they leave is the controllers' own
    Python around them).

    Args:
        design: The design.
        task: The task.
        seed: The seed.
        sim_seconds: Simulate this long (default: the whole trial).
    """
    import numpy as np
    from bimanual.evaluation import runner

    _import_designs()
    clock = CategoryClock(time.process_time)
    undo, missing = install_timers(clock, DECISION_CATEGORIES)
    undo.append(_cpu_stopwatches())
    try:
        trial = runner.build_trial(design, task, seed)
        trial.simulate(sim_seconds)
    finally:
        for restore in undo:
            restore()
    result = trial.result(0.0)
    cpu = list(result.grasp_compute_s)
    split = {c: round(clock.seconds.get(c, 0.0), 3) for c in DECISION_CATEGORIES}
    split["other"] = round(sum(cpu) - sum(split.values()), 3)
    return DecisionSplit(design=design, task=task, seed=seed, success=result.success, decisions=len(cpu),
                         decision_cpu_s=[round(t, 4) for t in cpu],
                         decision_cpu_median_s=float(np.median(cpu)) if cpu else None,
                         split_cpu_s=split, calls=dict(clock.calls), missing=missing)


def _commit(folder: Path) -> str | None:
    """Returns the HEAD commit of the git work tree holding ``folder`` (None outside git)."""
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=folder, capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", help="one design (default: geofenced, signaling and single in turn)")
    parser.add_argument("--task", help="its task (default: the design's task in the default cells)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--top", type=int, default=25, help="how many cProfile functions to list")
    parser.add_argument("--no-cprofile", action="store_true", help="timers only (no cProfile overhead)")
    parser.add_argument("--json", type=Path, help="also write the JSON here")
    parser.add_argument("--record", type=Path, help="also write each trial's record into this folder")
    parser.add_argument("--split", choices=("trial", "decision"), default="trial",
                        help="split the whole trial's wall time, or its grasp decisions' CPU time")
    args = parser.parse_args(argv)
    if args.seed < 0 or args.top < 0:
        parser.error(f"--seed and --top must be >= 0, got {args.seed} and {args.top}")
    if args.design is None:
        cells = list(DEFAULT_CELLS)
    else:
        defaults = dict(reversed(DEFAULT_CELLS))  # a design's first cell is its default task
        task = args.task or defaults.get(args.design)
        if task is None:
            parser.error(f"--task is needed for design '{args.design}' (defaults exist for {', '.join(defaults)})")
        cells = [(args.design, task)]
    from bimanual.evaluation.runner import quiet_drake_warnings

    profiles, load_before = [], os.getloadavg()
    for design, task in cells:
        with quiet_drake_warnings():
            if args.split == "decision":
                profiles.append(split_decisions(design, task, args.seed))
            else:
                profiles.append(profile_trial(design, task, args.seed, args.top, not args.no_cprofile, args.record))
        print(f"{design}/{task} seed {args.seed} done", file=sys.stderr)
    import bimanual

    package = Path(bimanual.__file__).resolve().parent
    report = {
        "benchmark": "trial_profile",
        "package": str(package),
        "commit": _commit(package),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "split": args.split,
        "cprofile": not args.no_cprofile and args.split == "trial",
        "load_average_1min": [round(load_before[0], 2), round(os.getloadavg()[0], 2)],
        "machine": f"{platform.machine()}, {platform.python_version()}",
        "profiles": [dc.asdict(p) for p in profiles],
    }
    emit_json(report, args.json, indent=1)
    return report


if __name__ == "__main__":
    main()

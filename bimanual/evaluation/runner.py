"""Runs trials: station + design + monitor, simulated until done or out of time, then scored.

``run_trial`` runs one seeded trial; ``run_benchmark`` runs many in worker processes through a
standard ``concurrent.futures`` executor (pass your own, e.g. a Dask or Ray one, as
``executor``).
"""

from __future__ import annotations

import concurrent.futures as futures
import contextlib
import dataclasses as dc
import logging
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, EventStatus

from bimanual.designs.base import Controllers
from bimanual.designs.registry import Design, check_design_can_do, get_design
from bimanual.evaluation.monitors import TrialMonitor, add_trial_monitor
from bimanual.evaluation.results import TrialResult, summarize
from bimanual.station.spawning import set_object_pose
from bimanual.station.builder import make_station, station_plant
from bimanual.evaluation.tasks import Spawn, Task, get_task, score

@dc.dataclass
class Trial:
    """A built trial, ready to simulate: for ``run_trial`` and for notebooks that look inside.

    Attributes:
        design: The design.
        task: The task.
        seed: The seed.
        spawn: The trial's scene.
        diagram: Station + controllers + monitor.
        simulator: Its simulator, objects placed.
        station: The station inside ``diagram``.
        controllers: What the design's ``build`` returned.
        monitor: The trial monitor (its ``log`` fills as the simulation runs).
    """

    design: Design
    task: Task
    seed: int
    spawn: Spawn
    diagram: Diagram
    simulator: Simulator
    station: Diagram
    controllers: Controllers
    monitor: TrialMonitor

    def simulate(self, time_limit_s: float | None = None) -> None:
        """Simulates until the controllers finish or the time limit (the task's by default)."""
        limit = time_limit_s if time_limit_s is not None else self.task.time_limit_s
        with quiet_drake_warnings():
            self.simulator.AdvanceTo(limit)

    def result(self, wall_time_s: float) -> TrialResult:
        """Scores the simulated trial."""
        context = self.simulator.get_context()
        stats = self.controllers.stats()
        log = self.monitor.log
        outcome = score(self.spawn, log, exempt=set(stats.notes.get("exempt_objects", ())),
                        failure=stats.failure, timed_out=not self.controllers.finished(context))
        return TrialResult(
            seed=self.seed,
            design=self.design.name,
            task=self.task.name,
            success=outcome.success,
            objects_total=len(self.spawn.destinations),
            objects_delivered=len(outcome.delivered),
            objects_dropped=len(outcome.dropped),
            sim_time_s=round(context.get_time(), 4),
            wall_time_s=round(wall_time_s, 3),
            makespan_s=outcome.makespan_s,
            idle_time_s={arm: round(t, 3) for arm, t in stats.idle_time_s.items()},
            min_ee_distance_m=round(log.min_ee_distance(), 4),
            min_arm_distance_m=round(log.min_arm_distance(), 4),
            arm_contacts=log.arm_contacts(),
            grasp_compute_s=[round(t, 5) for t in stats.grasp_compute_s],
            plan_compute_s=[round(t, 6) for t in stats.plan_compute_s],
            failure=outcome.failure,
            details={**outcome.details, **stats.notes, "delivered": outcome.delivered, "dropped": outcome.dropped},
        )


SETTLE_AFTER_FINISH_S = 1.0
"""The simulation runs on this long after the controllers finish, so that an object just let go
of lands before the trial is scored."""


def _stop_after_settling(diagram: Diagram, controllers) -> Callable[[Context], EventStatus]:
    """Returns a Simulator monitor that ends the simulation ``SETTLE_AFTER_FINISH_S`` after the
    controllers first report that they are finished."""
    finished_at: list[float] = []

    def monitor(root: Context) -> EventStatus:
        if not finished_at and controllers.finished(root):
            finished_at.append(root.get_time())
        if finished_at and root.get_time() >= finished_at[0] + SETTLE_AFTER_FINISH_S:
            return EventStatus.ReachedTermination(diagram, "controllers finished, objects settled")
        return EventStatus.Succeeded()

    return monitor


def build_trial(design_name: str, task_name: str, seed: int, meshcat=None, spawn: Spawn | None = None,
                design_params=None) -> Trial:
    """Builds one seeded trial: the task's scene, the station, the design's controllers, a monitor.

    Args:
        design_name: The design.
        task_name: The task.
        seed: The seed (the scene's and the controllers' random choices).
        meshcat: If given, the station draws into it.
        spawn: A scene to use instead of the task's seeded one (e.g. a hand-made failure case).
        design_params: The design's settings (its ``build``'s ``params``, e.g.
            ``signaling.SignalingParams``); None for its defaults.

    Raises:
        ValueError: unknown design or task, a design that cannot attempt the task, a bad seed.
    """
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    design, task = get_design(design_name), get_task(task_name)
    check_design_can_do(design, task.name)
    spawn = spawn or task.spawn(seed)
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(spawn.scenario, meshcat=meshcat))
    options = {} if design_params is None else {"params": design_params}
    controllers = design.build(builder, station, spawn.scenario, spawn, np.random.default_rng(seed), **options)
    monitor = add_trial_monitor(builder, station, spawn.scenario)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant = station_plant(station)
    plant_context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    for name, X_WO in spawn.object_poses.items():
        set_object_pose(plant, plant_context, name, X_WO)
    simulator.set_monitor(_stop_after_settling(diagram, controllers))
    return Trial(design, task, seed, spawn, diagram, simulator, station, controllers, monitor)


def run_trial(design_name: str, task_name: str, seed: int, meshcat=None, record: str | Path | None = None,
              time_limit_s: float | None = None, spawn: Spawn | None = None, design_params=None) -> TrialResult:
    """Runs one seeded trial and scores it.

    Args:
        design_name: A registered design (``geofenced``, ``signaling``, ``single``).
        task_name: A task (``shared_bin``, ``handover``, ``crossing``).
        seed: The trial's seed (>= 0): the same seed gives the same trial.
        meshcat: If given, the station draws into it (live).
        record: If given, a self-contained Meshcat replay is written there.
        time_limit_s: Overrides the task's time limit.
        spawn: A scene to use instead of the task's seeded one.
        design_params: The design's settings (``build_trial``); None for its defaults.

    Returns:
        The trial's result.

    Raises:
        ValueError: unknown design or task, a design that cannot attempt the task, a bad seed.
    """
    if record is not None and meshcat is None:
        from bimanual.station.visualization import start_meshcat

        meshcat = start_meshcat()
    wall_start = time.perf_counter()
    trial = build_trial(design_name, task_name, seed, meshcat, spawn, design_params)
    visualizers = _start_recording(trial.diagram) if record is not None else []
    trial.simulate(time_limit_s)
    if visualizers:
        _write_recording(visualizers, meshcat, record)
    return trial.result(time.perf_counter() - wall_start)


@contextlib.contextmanager
def quiet_drake_warnings():
    """Silences Drake's warnings (e.g. differential IK's "stuck" notices) inside the block."""
    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


def _start_recording(diagram) -> list:
    from bimanual.station.visualization import find_meshcat_visualizers

    visualizers = find_meshcat_visualizers(diagram)
    for visualizer in visualizers:
        visualizer.DeleteRecording()
        visualizer.StartRecording()
    return visualizers


def _write_recording(visualizers: list, meshcat, record: str | Path) -> None:
    from bimanual.station.visualization import export_replay

    for visualizer in visualizers:
        visualizer.StopRecording()
    meshcat.PublishRecording()
    export_replay(meshcat, record)


def trial_seeds(seed: int, trials: int) -> list[int]:
    """Returns the seeds of a benchmark's trials: ``seed, seed + 1, ..., seed + trials - 1``.

    Consecutive seeds keep every trial reproducible on its own (``run --seed``) and let tasks
    that cycle through objects (``handover``) give each object the same number of trials.
    """
    if seed < 0 or trials < 1:
        raise ValueError(f"expected seed >= 0 and trials >= 1, got seed={seed}, trials={trials}")
    return list(range(seed, seed + trials))


def _run_one(args: tuple) -> dict:
    """Worker entry point: runs a trial (design, task, seed, design_params), returns its JSON."""
    design_name, task_name, seed, design_params = args
    return run_trial(design_name, task_name, seed, design_params=design_params).to_json()


def run_benchmark(design_name: str, task_name: str, trials: int, seed: int = 0, workers: int = 1,
                  executor: futures.Executor | None = None, progress=sys.stderr, design_params=None) -> dict:
    """Runs seeded trials, possibly in parallel, and summarizes them.

    Args:
        design_name: The design.
        task_name: The task.
        trials: How many trials (>= 1).
        seed: The first trial's seed; trial i uses ``seed + i``.
        workers: Worker processes when no executor is given (1 runs in this process).
        executor: Any ``concurrent.futures.Executor`` (its ``submit`` is used).
        progress: Where the progress bar goes (None for none).
        design_params: The design's settings for every trial (``build_trial``; picklable).

    Returns:
        {"design", "task", "seed", "trials": [trial JSON...], "summary": {...}}.
    """
    check_design_can_do(get_design(design_name), get_task(task_name).name)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    jobs = [(design_name, task_name, s, design_params) for s in trial_seeds(seed, trials)]
    records: list[dict] = []
    own = executor is None and workers > 1
    pool = futures.ProcessPoolExecutor(max_workers=workers) if own else executor
    try:
        if pool is None:
            for job in jobs:
                records.append(_run_one(job))
                _progress(progress, len(records), trials)
        else:
            pending = [pool.submit(_run_one, job) for job in jobs]
            for done in futures.as_completed(pending):
                records.append(done.result())
                _progress(progress, len(records), trials)
    finally:
        if own:
            pool.shutdown()
    records.sort(key=lambda r: r["seed"])
    results = [TrialResult.from_json(r) for r in records]
    return {"design": design_name, "task": task_name, "seed": seed, "trials": records, "summary": summarize(results)}


def _progress(stream, done: int, total: int, width: int = 30) -> None:
    """Draws a one-line progress bar."""
    if stream is None:
        return
    filled = int(width * done / total)
    stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} trials")
    if done == total:
        stream.write("\n")
    stream.flush()


def format_trial(result: TrialResult) -> str:
    """Returns a short human summary of one trial."""
    verdict = "success" if result.success else f"failure: {result.failure}"
    grasp = f"{np.median(result.grasp_compute_s) * 1e3:.1f} ms median" if result.grasp_compute_s else "none"
    return "\n".join([
        f"{result.design} on {result.task}, seed {result.seed}: {verdict}",
        f"  objects delivered {result.objects_delivered}/{result.objects_total}, dropped {result.objects_dropped}",
        f"  simulated {result.sim_time_s:.1f} s in {result.wall_time_s:.1f} s wall; makespan {result.makespan_s}",
        f"  idle left {result.idle_time_s.get('left', 0):.1f} s, right {result.idle_time_s.get('right', 0):.1f} s",
        f"  min gripper distance {result.min_ee_distance_m:.3f} m, min arm distance {result.min_arm_distance_m:.3f} m,"
        f" arm contacts {result.arm_contacts}",
        f"  grasp selection: {len(result.grasp_compute_s)} calls, {grasp}",
    ])


def format_summary(report: dict) -> str:
    """Returns the benchmark's summary as a small table."""
    s = report["summary"]
    low, high = s["success_ci95"]

    def fmt(value, scale=1.0, unit=""):
        return "-" if value is None else f"{value * scale:.3g}{unit}"

    rows = [
        ("trials", str(s["trials"])),
        ("success rate", f"{s['success_rate']:.1%} (95% CI {low:.1%}-{high:.1%})"),
        ("objects delivered", fmt(s["objects_delivered_rate"], 100, "%")),
        ("median makespan", fmt(s["median_makespan_s"], 1, " s")),
        ("median wall time / trial", fmt(s["median_wall_time_s"], 1, " s")),
        ("grasp compute median / p95", f"{fmt(s['median_grasp_compute_s'], 1e3, ' ms')} / "
                                       f"{fmt(s['p95_grasp_compute_s'], 1e3, ' ms')}"),
        ("median idle left / right", f"{s['median_idle_time_s']['left']:.1f} s / {s['median_idle_time_s']['right']:.1f} s"),
        ("min arm distance", fmt(s["min_arm_distance_m"], 1, " m")),
        ("arm contacts", str(s["arm_contacts"])),
        ("failures", ", ".join(f"{k}: {v}" for k, v in s["failures"].items()) or "none"),
        ("per object (succeeded/trials)", ", ".join(
            f"{name} {row['successes']}/{row['trials']}" for name, row in s.get("per_object", {}).items()) or "-"),
    ]
    width = max(len(k) for k, _ in rows)
    title = f"{report['design']} on {report['task']} (seeds {report['seed']}..{report['seed'] + s['trials'] - 1})"
    return "\n".join([title] + [f"  {k:<{width}}  {v}" for k, v in rows])

"""Runs trials: station + design + monitor, simulated until done or out of time, then scored.

``run_trial`` runs one seeded trial within a wall-time budget; ``run_jobs`` runs many
(``TrialJob``s) in this process or on any ``concurrent.futures`` executor (processes, threads,
a Dask cluster's: ``cluster``) and hands each finished trial on as it arrives, so the caller
saves it at once. A trial that raises becomes a record with failure "error" and its traceback, and the
sweep goes on. ``run_benchmark`` and ``compare`` both run their trials through ``run_jobs``.
"""

from __future__ import annotations

import concurrent.futures as futures
import contextlib
import dataclasses as dc
import logging
import math
import signal
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Callable, Iterable

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, EventStatus

from bimanual.designs.base import Controllers
from bimanual.designs.registry import Design, check_design_can_do, get_design
from bimanual.evaluation import cluster
from bimanual.evaluation.monitors import TrialMonitor, add_trial_monitor
from bimanual.evaluation.results import TrialResult, summarize
from bimanual.evaluation.store import check_out_dir, load_trial, locked, provenance, save_trial, trial_path
from bimanual.station.spawning import set_object_pose
from bimanual.station.builder import make_station, station_plant
from bimanual.evaluation.tasks import Spawn, Task, get_task, score

WALL_TIME_FACTOR = 8.0
"""Default wall-time budget of a trial: this many times its simulated time limit. Trials run at
about 1-1.5 s of wall time per simulated second here, 2-3 s on a busy 2-core machine; a trial
that takes 8 is stuck (e.g. searching without pause), and is stopped as "wall_time_exceeded"."""
WALL_TIME_FLOOR_S = 120.0
"""The smallest wall-time budget: the first perception and grasp searches cost seconds whatever the
time limit, so a trial cut to a few simulated seconds (``--time-limit 3``) still gets this long."""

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
        stop_rule: The simulator's monitor: ends the run once the controllers finished and
            objects settled.
        wall_time_exceeded: Whether ``simulate`` stopped the run at its wall-time budget.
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
    stop_rule: Callable[[Context], EventStatus] | None = None
    wall_time_exceeded: bool = False

    def simulate(self, time_limit_s: float | None = None, wall_time_limit_s: float | None = None) -> None:
        """Simulates until the controllers finish, the time limit (the task's by default) or the wall-time budget.

        Args:
            time_limit_s: Simulated seconds at most.
            wall_time_limit_s: Wall-clock seconds at most for this call (None: no budget). The
                budget is checked after every simulator step, so a step that never returns is
                not stopped; one that is merely slow is.
        """
        limit = time_limit_s if time_limit_s is not None else self.task.time_limit_s
        if wall_time_limit_s is not None:
            self.simulator.set_monitor(self._within_budget(time.perf_counter() + wall_time_limit_s))
        try:
            with quiet_drake_warnings():
                self.simulator.AdvanceTo(limit)
        finally:
            if self.stop_rule is not None:
                self.simulator.set_monitor(self.stop_rule)
            else:
                self.simulator.clear_monitor()

    def _within_budget(self, deadline: float) -> Callable[[Context], EventStatus]:
        """Returns a Simulator monitor: ``stop_rule``, and a stop once the wall clock passes ``deadline``."""
        def monitor(root: Context) -> EventStatus:
            if time.perf_counter() > deadline:
                self.wall_time_exceeded = True
                return EventStatus.ReachedTermination(self.diagram, "wall-time budget exceeded")
            return self.stop_rule(root) if self.stop_rule is not None else EventStatus.Succeeded()

        return monitor

    def result(self, wall_time_s: float) -> TrialResult:
        """Scores the simulated trial."""
        context = self.simulator.get_context()
        stats = self.controllers.stats()
        log = self.monitor.log
        outcome = score(self.spawn, log, exempt=set(stats.notes.get("exempt_objects", ())),
                        failure=stats.failure, timed_out=not self.controllers.finished(context))
        success, failure = outcome.success, outcome.failure
        if self.wall_time_exceeded:
            success, failure = False, "wall_time_exceeded"
        return TrialResult(
            seed=self.seed,
            design=self.design.name,
            task=self.task.name,
            success=success,
            objects_total=len(self.spawn.destinations),
            objects_delivered=len(outcome.delivered),
            objects_dropped=len(outcome.dropped),
            sim_time_s=round(context.get_time(), 4),
            wall_time_s=round(wall_time_s, 3),
            makespan_s=outcome.makespan_s,
            idle_time_s={arm: round(t, 3) for arm, t in stats.idle_time_s.items()},
            min_ee_distance_m=_finite(log.min_ee_distance()),
            min_arm_distance_m=_finite(log.min_arm_distance()),
            arm_contacts=log.arm_contacts(),
            grasp_compute_s=[round(t, 5) for t in stats.grasp_compute_s],
            plan_compute_s=[round(t, 6) for t in stats.plan_compute_s],
            failure=failure,
            details={**outcome.details, **stats.notes, "delivered": outcome.delivered, "dropped": outcome.dropped},
        )


def _finite(distance: float) -> float | None:
    """Returns a distance rounded to 0.1 mm, or None when nothing was measured (inf)."""
    return round(distance, 4) if math.isfinite(distance) else None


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


def build_trial(design_name: str | Design, task_name: str, seed: int, meshcat=None, spawn: Spawn | None = None,
                design_params=None) -> Trial:
    """Builds one seeded trial: the task's scene, the station, the design's controllers, a monitor.

    Args:
        design_name: A registered design's name, or a ``Design`` (e.g. one written in a notebook).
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
    design = design_name if isinstance(design_name, Design) else get_design(design_name)
    task = get_task(task_name)
    check_design_can_do(design, task.name)
    spawn = spawn or task.spawn(seed)
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(spawn.scenario, meshcat=meshcat))
    if meshcat is not None:
        from bimanual.station.visualization import frame_work

        frame_work(meshcat, station_plant(station))  # the camera on the arms and bins, camera bodies hidden
    options = {} if design_params is None else {"params": design_params}
    controllers = design.build(builder, station, spawn.scenario, spawn, np.random.default_rng(seed), **options)
    monitor = add_trial_monitor(builder, station, spawn.scenario)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant = station_plant(station)
    plant_context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    for name, X_WO in spawn.object_poses.items():
        set_object_pose(plant, plant_context, name, X_WO)
    stop_rule = _stop_after_settling(diagram, controllers)
    simulator.set_monitor(stop_rule)
    return Trial(design, task, seed, spawn, diagram, simulator, station, controllers, monitor, stop_rule)


def run_trial(design_name: str | Design, task_name: str, seed: int, meshcat=None, record: str | Path | None = None,
              time_limit_s: float | None = None, spawn: Spawn | None = None, design_params=None,
              wall_time_factor: float | None = WALL_TIME_FACTOR,
              wall_time_floor_s: float = WALL_TIME_FLOOR_S) -> TrialResult:
    """Runs one seeded trial and scores it.

    Args:
        design_name: A registered design (``geofenced``, ``signaling``, ``single``) or a ``Design``.
        task_name: A task (``shared_bin``, ``handover``, ``crossing``).
        seed: The trial's seed (>= 0): the same seed gives the same trial.
        meshcat: If given, the station draws into it (live).
        record: If given, a self-contained Meshcat replay is written there.
        time_limit_s: Overrides the task's time limit.
        spawn: A scene to use instead of the task's seeded one.
        design_params: The design's settings (``build_trial``); None for its defaults.
        wall_time_factor: The simulation's wall-time budget, in multiples of its simulated time
            limit (None: no budget). A trial that passes it ends with failure "wall_time_exceeded".
        wall_time_floor_s: The smallest budget (s), whatever the time limit.

    Returns:
        The trial's result.

    Raises:
        ValueError: unknown design or task, a design that cannot attempt the task, a bad seed,
            a time limit or factor that is not a finite number > 0.
    """
    check_positive(time_limit_s, "time limit (s)")
    check_positive(wall_time_factor, "wall-time factor")
    if record is not None and meshcat is None:
        from bimanual.station.visualization import start_meshcat

        meshcat = start_meshcat()
    wall_start = time.perf_counter()
    trial = build_trial(design_name, task_name, seed, meshcat, spawn, design_params)
    visualizers = _start_recording(trial.diagram) if record is not None else []
    limit = time_limit_s if time_limit_s is not None else trial.task.time_limit_s
    budget = None if wall_time_factor is None else max(wall_time_factor * limit, wall_time_floor_s)
    try:
        with _hard_deadline(None if budget is None else HARD_STOP_FACTOR * budget):
            trial.simulate(limit, budget)
    except WallTimeExceeded:
        trial.wall_time_exceeded = True
    if visualizers:
        _write_recording(visualizers, meshcat, record)
    return trial.result(time.perf_counter() - wall_start)


HARD_STOP_FACTOR = 2.0
"""A trial stuck inside one simulator step (the budget is checked between steps) is interrupted at
this many times its budget, where the platform has ``signal.setitimer`` and the trial runs in its
process's main thread (as in worker processes)."""


class WallTimeExceeded(Exception):
    """Raised inside a trial stuck in one simulator step, at ``HARD_STOP_FACTOR`` times its budget."""


@contextlib.contextmanager
def _hard_deadline(seconds: float | None):
    """Raises ``WallTimeExceeded`` in the block after ``seconds`` of wall time (SIGALRM; main thread only)."""
    if seconds is None or threading.current_thread() is not threading.main_thread() \
            or not hasattr(signal, "setitimer"):
        yield
        return

    def interrupt(signum, frame):
        raise WallTimeExceeded(f"stuck for {seconds:.0f} s of wall time")

    previous = signal.signal(signal.SIGALRM, interrupt)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def check_positive(value: float | None, what: str) -> None:
    """Raises ValueError unless ``value`` is None or a finite number > 0."""
    if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                              or not math.isfinite(value) or value <= 0):
        raise ValueError(f"{what} must be a finite number > 0, got {value!r}")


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


@dc.dataclass(frozen=True)
class TrialJob:
    """One trial to run: picklable, for worker processes.

    Attributes:
        design: The design's name.
        task: The task's name.
        seed: The trial's seed.
        time_limit_s: Overrides the task's time limit (None: the task's own).
        record: Where to write the trial's Meshcat replay (None: no replay).
        design_params: The design's settings (None: its defaults; picklable).
        wall_time_factor: The wall-time budget in multiples of the time limit (None: none).
    """

    design: str
    task: str
    seed: int
    time_limit_s: float | None = None
    record: str | None = None
    design_params: object = None
    wall_time_factor: float | None = WALL_TIME_FACTOR


def run_job(job: TrialJob) -> dict:
    """Runs one trial (in this process or a worker) and returns its JSON record.

    A recorded trial draws into this process's Meshcat, cleared first, and writes its replay.
    A trial that raises (or whose Drake code calls ``sys.exit``) returns a record with failure
    "error" and the traceback in ``details``, so the sweep around it goes on.
    """
    start = time.perf_counter()
    try:
        meshcat = None
        if job.record is not None:
            from bimanual.station.visualization import start_meshcat

            meshcat = start_meshcat()
            meshcat.Delete()
            meshcat.DeleteRecording()
        return run_trial(job.design, job.task, job.seed, meshcat=meshcat, record=job.record,
                         time_limit_s=job.time_limit_s, design_params=job.design_params,
                         wall_time_factor=job.wall_time_factor).to_json()
    except (Exception, SystemExit) as error:
        return TrialResult.error(job.design, job.task, job.seed, error, traceback.format_exc(),
                                 time.perf_counter() - start).to_json()


def run_jobs(jobs: Iterable[TrialJob], on_result: Callable[[TrialJob, dict], None],
             executor: futures.Executor | None = None, run: Callable[[TrialJob], dict] | None = None) -> None:
    """Runs trials and hands each record to ``on_result`` (in this thread) the moment it arrives.

    Args:
        jobs: The trials.
        on_result: Called with (job, record) per finished trial, in the order they finish: save it
            there. It may be called twice for one trial (when interrupted while saving it), so it
            must be idempotent (overwrite, not append).
        executor: Any ``concurrent.futures.Executor`` (None: one after another in this process).
            On a Dask one (``Client.get_executor()``) each worker first checks that it runs
            what this process runs, and replays come back to be written here (``cluster``).
        run: What runs one job (None: ``run_job``; picklable for process executors).

    On an exception here (Ctrl-C, a broken worker pool, a Dask worker that refuses) the trials not
    started are cancelled, those already finished are still handed on, and the exception
    propagates; trials still running are left to the executor's owner (``worker_pool`` stops its
    workers). A trial whose Dask workers kept dying is handed on as an "error" record.
    """
    run = run or run_job
    if executor is None:
        for job in jobs:
            record = run(job)
            try:
                on_result(job, record)
            except KeyboardInterrupt:  # while saving a finished trial: save it, then stop
                on_result(job, record)
                raise
        return
    if cluster.is_dask_executor(executor):
        run = cluster.RemoteRun(cluster.local_identity(), run)
    pending = {executor.submit(run, job): job for job in jobs}
    try:
        for future in futures.as_completed(pending):
            on_result(pending[future], _finished_record(pending[future], future))
            del pending[future]  # only once handed on: an interrupt inside on_result hands it on again
    except BaseException:
        for future in pending:
            future.cancel()
        for future, job in pending.items():
            if future.done() and not future.cancelled() and future.exception() is None:
                on_result(job, cluster.unpack(job, future.result()))
        raise


def _finished_record(job: TrialJob, future: futures.Future) -> dict:
    """Returns a finished future's trial record; raises its exception unless its Dask workers kept dying."""
    try:
        return cluster.unpack(job, future.result())
    except Exception as error:
        record = cluster.lost_worker_record(job, error)
        if record is None:
            raise
        return record


def _ignore_interrupts() -> None:
    """Worker initializer: Ctrl-C in a terminal reaches the parent only, which decides what stops."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def worker_pool(workers: int, executor: futures.Executor | None = None):
    """Yields the executor to run trials on: ``executor`` if given, None for one worker, else a process pool.

    An own pool is shut down afterwards; when the block raises (Ctrl-C), its workers are
    terminated at once instead of finishing trials nobody would keep.
    """
    if executor is not None or workers == 1:
        yield executor
        return
    pool = futures.ProcessPoolExecutor(max_workers=workers, initializer=_ignore_interrupts)
    try:
        yield pool
    except BaseException:
        processes = list((getattr(pool, "_processes", None) or {}).values())  # the pool's own, not public
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(5)
        raise
    pool.shutdown()


def run_benchmark(design_name: str, task_name: str, trials: int, seed: int = 0, workers: int = 1,
                  executor: futures.Executor | None = None, progress=sys.stderr, design_params=None,
                  out_dir: str | Path | None = None, time_limit_s: float | None = None,
                  wall_time_factor: float | None = WALL_TIME_FACTOR) -> dict:
    """Runs seeded trials, possibly in parallel, and summarizes them.

    Args:
        design_name: The design.
        task_name: The task.
        trials: How many trials (>= 1).
        seed: The first trial's seed; trial i uses ``seed + i``.
        workers: Worker processes when no executor is given (1 runs in this process).
        executor: Any ``concurrent.futures.Executor`` (its ``submit`` is used), e.g. a Dask
            ``Client.get_executor()`` (``cluster``); None: ``workers`` local processes.
        progress: Where the progress bar goes (None for none).
        design_params: The design's settings for every trial (``build_trial``; picklable).
        out_dir: If given, a trial folder (``bimanual.evaluation.store``): each trial is saved
            there as it finishes, and trials already there are reused, so an interrupted
            benchmark resumes. Its trials are taken as they are, whatever ``design_params`` they
            ran with: use one folder per variant.
        time_limit_s: Overrides the task's time limit.
        wall_time_factor: Each trial's wall-time budget in multiples of its time limit (None: none).

    Returns:
        {"design", "task", "seed", "trials": [trial JSON...], "summary": {...}}.

    Raises:
        ValueError: bad names, counts, limits, an unusable ``out_dir`` or one in use.
    """
    check_design_can_do(get_design(design_name), get_task(task_name).name)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    check_positive(time_limit_s, "time limit (s)")
    check_positive(wall_time_factor, "wall-time factor")
    jobs = [TrialJob(design_name, task_name, s, time_limit_s, None, design_params, wall_time_factor)
            for s in trial_seeds(seed, trials)]
    records: dict[int, dict] = {}
    with contextlib.ExitStack() as stack:
        if out_dir is not None:
            out_dir = check_out_dir(out_dir)
            stack.enter_context(locked(out_dir))
            for job in jobs:
                path = trial_path(out_dir, design_name, task_name, job.seed)
                if path.exists():
                    records[job.seed] = load_trial(path, time_limit_s)["trial"]
        measured = provenance() if out_dir is not None else None

        def finish(job: TrialJob, record: dict) -> None:
            if out_dir is not None:
                save_trial(trial_path(out_dir, job.design, job.task, job.seed), record, job.time_limit_s, measured)
            records[job.seed] = record
            _progress(progress, len(records), trials)

        pool = stack.enter_context(worker_pool(workers, executor))
        run_jobs([j for j in jobs if j.seed not in records], finish, pool)
    ordered = [records[s] for s in sorted(records)]
    results = [TrialResult.from_json(r) for r in ordered]
    return {"design": design_name, "task": task_name, "seed": seed, "trials": ordered, "summary": summarize(results)}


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
    if result.failure == "error":
        return "\n".join([f"{result.design} on {result.task}, seed {result.seed}: {verdict} "
                          f"(the trial raised: {result.details.get('error', '')})",
                          str(result.details.get("traceback", "")).rstrip()])
    grasp = f"{np.median(result.grasp_compute_s) * 1e3:.1f} ms median" if result.grasp_compute_s else "none"

    def metres(value: float | None) -> str:
        return "-" if value is None else f"{value:.3f} m"

    return "\n".join([
        f"{result.design} on {result.task}, seed {result.seed}: {verdict}",
        f"  objects delivered {result.objects_delivered}/{result.objects_total}, dropped {result.objects_dropped}",
        f"  simulated {result.sim_time_s:.1f} s in {result.wall_time_s:.1f} s wall; makespan {result.makespan_s}",
        f"  idle left {result.idle_time_s.get('left', 0):.1f} s, right {result.idle_time_s.get('right', 0):.1f} s",
        f"  min gripper distance {metres(result.min_ee_distance_m)}, min arm distance {metres(result.min_arm_distance_m)},"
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
        ("errors (trials that raised)", str(s.get("errors", 0))),
        ("per object (succeeded/trials)", ", ".join(
            f"{name} {row['successes']}/{row['trials']}" for name, row in s.get("per_object", {}).items()) or "-"),
    ]
    width = max(len(k) for k, _ in rows)
    title = f"{report['design']} on {report['task']} (seeds {report['seed']}..{report['seed'] + s['trials'] - 1})"
    return "\n".join([title] + [f"  {k:<{width}}  {v}" for k, v in rows])

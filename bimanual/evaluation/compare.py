"""Compares the designs: every design on every task it can attempt, in seeded, resumable trials.

The comparison matrix (``comparison_matrix``) holds one ``Cell`` per (design, task) of the
registry: attempted when the task is in ``Design.tasks``, otherwise with ``Design.cannot[task]``
as the reason. ``run_comparison`` runs trials with seeds ``S, S+1, ...`` in every attempted cell
(as ``run_benchmark`` does) and writes into one folder::

    DIR/.lock                                  held while a run writes (a second run on DIR is refused)
    DIR/trials/<design>__<task>__<seed>.json   one finished trial each, written as soon as it ends
    DIR/replays/<design>__<task>.html          a Meshcat replay of the cell's first trial
    DIR/results.json                           trials, per-cell summaries, reasons, metadata
    DIR/report.html                            tables and figures (``bimanual.evaluation.report``)

Running again with the same DIR skips the trials already there (each checked,
``bimanual.evaluation.store``), so an interrupted comparison resumes where it stopped, and more
trials can be added later. Trials run through ``runner.run_jobs``, on any ``concurrent.futures``
executor; a trial that raises is kept as failure "error" and the comparison goes on.
"""

from __future__ import annotations

import concurrent.futures as futures
import dataclasses as dc
import json
import sys
from pathlib import Path
from typing import TextIO

from bimanual.designs.registry import DESIGNS, get_design
from bimanual.evaluation import store
from bimanual.evaluation.results import TrialResult, summarize, write_json
from bimanual.evaluation.runner import WALL_TIME_FACTOR, TrialJob, check_positive, run_jobs, trial_seeds, worker_pool
from bimanual.evaluation.store import (TRIALS_DIR, check_out_dir, load_trial, locked, measured_range, provenance,
                                       save_trial)
from bimanual.evaluation.tasks import TASKS, get_task

REPLAYS_DIR = "replays"
RESULTS_FILE = "results.json"
REPORT_FILE = "report.html"


@dc.dataclass(frozen=True)
class Cell:
    """One (design, task) pair of the comparison.

    Attributes:
        design: The design's name.
        task: The task's name.
        reason: Why the design cannot attempt the task; None when it can.
    """

    design: str
    task: str
    reason: str | None = None

    @property
    def attempted(self) -> bool:
        """Whether the design can attempt the task."""
        return self.reason is None

    @property
    def key(self) -> str:
        """The cell's file-name stem: ``<design>__<task>``."""
        return f"{self.design}__{self.task}"


def comparison_matrix(designs: list[str] | None = None, tasks: list[str] | None = None) -> list[Cell]:
    """Returns every (design, task) cell, attempted or with the reason it is not.

    Args:
        designs: The designs to include (default: all registered, in registry order).
        tasks: The tasks to include (default: all, in registry order).

    Returns:
        The cells, design-major.

    Raises:
        ValueError: an unknown design or task (listing the valid ones), or an empty filter.
    """
    design_names = _checked_names(designs, DESIGNS, get_design, "designs")
    task_names = _checked_names(tasks, TASKS, lambda name: get_task(name), "tasks")
    cells = []
    for design_name in design_names:
        design = get_design(design_name)
        for task_name in task_names:
            reason = None
            if task_name not in design.tasks:
                reason = design.cannot.get(task_name, "it was not built for it")
            cells.append(Cell(design_name, task_name, reason))
    return cells


def _checked_names(names: list[str] | None, registry: dict, lookup, what: str) -> list[str]:
    """Returns ``names`` (default: the registry's) after ``lookup`` checked each one."""
    if names is None:
        return list(registry)
    if not names:
        raise ValueError(f"the {what} filter is empty; expected one or more of: {', '.join(registry)}")
    for name in names:
        lookup(name)
    return list(dict.fromkeys(names))


def trial_path(out_dir: Path, cell: Cell, seed: int) -> Path:
    """Returns the file of one finished trial: ``DIR/trials/<design>__<task>__<seed>.json``."""
    return store.trial_path(out_dir, cell.design, cell.task, seed)


def replay_path(out_dir: Path, cell: Cell) -> Path:
    """Returns the cell's Meshcat replay: ``DIR/replays/<design>__<task>.html``."""
    return out_dir / REPLAYS_DIR / f"{cell.key}.html"


def plan_jobs(out_dir: Path, cells: list[Cell], seeds: list[int], time_limit_s: float | None,
              wall_time_factor: float | None = WALL_TIME_FACTOR) -> list[TrialJob]:
    """Returns the trials still to run: those with no trial file (or, for a cell's first seed, no replay).

    Args:
        out_dir: The comparison's folder.
        cells: The cells (not attempted ones are skipped).
        seeds: The seeds of every cell's trials; the first one is recorded.
        time_limit_s: The time limit of this run.
        wall_time_factor: Each trial's wall-time budget in multiples of its time limit.

    Returns:
        The jobs, cell by cell, in seed order.

    Raises:
        ValueError: a finished trial's file is malformed or of another time limit.
    """
    jobs = []
    for cell in (c for c in cells if c.attempted):
        for seed in seeds:
            record = replay_path(out_dir, cell) if seed == seeds[0] else None
            path = trial_path(out_dir, cell, seed)
            if path.exists() and (record is None or record.exists()):
                load_trial(path, time_limit_s)  # a finished trial of another run raises here
                continue
            jobs.append(TrialJob(cell.design, cell.task, seed, time_limit_s, None if record is None else str(record),
                                 wall_time_factor=wall_time_factor))
    return jobs


def run_and_save(out_dir: Path, jobs: list[TrialJob], measured: dict, executor: futures.Executor | None = None,
                 progress: TextIO | None = sys.stderr, run=None) -> None:
    """Runs the jobs (``runner.run_jobs``) and saves each trial the moment it finishes, printing one line each.

    Args:
        out_dir: The comparison's folder.
        jobs: The trials to run.
        measured: ``provenance()`` of this run, saved with each trial.
        executor: Any ``concurrent.futures.Executor`` (None: in this process).
        progress: Where the progress lines go (None for none).
        run: What runs one job (None: ``runner.run_job``).
    """
    done: set[tuple[str, str, int]] = set()

    def finish(job: TrialJob, record: dict) -> None:
        save_trial(trial_path(out_dir, Cell(job.design, job.task), job.seed), record, job.time_limit_s, measured)
        done.add((job.design, job.task, job.seed))
        _report_progress(progress, TrialResult.from_json(record), len(done), len(jobs))

    run_jobs(jobs, finish, executor, run)


def _report_progress(stream: TextIO | None, result: TrialResult, done: int, total: int) -> None:
    """Prints one line for a finished trial."""
    if stream is None:
        return
    verdict = "success" if result.success else f"failure ({result.failure})"
    if result.failure == "error":
        verdict += f": {result.details.get('error', '')}"
    stream.write(f"[{done}/{total}] {result.design} on {result.task}, seed {result.seed}: {verdict}, "
                 f"{result.objects_delivered}/{result.objects_total} delivered, {result.wall_time_s:.0f} s\n")
    stream.flush()


def cell_entry(out_dir: Path, cell: Cell, seeds: list[int], records: list[dict]) -> dict:
    """Returns a cell's entry of results.json: its reason, or its trials' summary and replay.

    Args:
        out_dir: The comparison's folder.
        cell: The cell.
        seeds: Its trials' seeds.
        records: Its trials' JSON records (empty when not attempted).

    Returns:
        {"design", "task", "attempted", "reason"} and, when attempted, "seeds", "summary" (see
        ``results.summarize``; plus "objects_delivered" and "objects_total" counts), "replay"
        (relative to DIR).
    """
    entry = {"design": cell.design, "task": cell.task, "attempted": cell.attempted, "reason": cell.reason}
    if not cell.attempted:
        return entry
    results = [TrialResult.from_json(record) for record in records]
    summary = summarize(results)
    summary["objects_delivered"] = sum(r.objects_delivered for r in results)
    summary["objects_total"] = sum(r.objects_total for r in results)
    entry.update(seeds=seeds, summary=summary, replay=replay_path(out_dir, cell).relative_to(out_dir).as_posix())
    return entry


def run_comparison(out_dir: str | Path, trials: int, seed: int = 0, workers: int = 1,
                   designs: list[str] | None = None, tasks: list[str] | None = None,
                   time_limit_s: float | None = None, progress: TextIO | None = sys.stderr,
                   executor: futures.Executor | None = None,
                   wall_time_factor: float | None = WALL_TIME_FACTOR) -> dict:
    """Runs (or resumes) the comparison and writes DIR/results.json and DIR/report.html.

    Args:
        out_dir: The comparison's folder (created; finished trials in it are reused; locked while
            this runs).
        trials: Trials per attempted cell (>= 1).
        seed: The first seed; trial i of every cell uses ``seed + i``.
        workers: Worker processes when no executor is given (>= 1; 1 runs in this process).
        designs: Only these designs (default: all).
        tasks: Only these tasks (default: all).
        time_limit_s: Cuts every trial short (> 0; default: each task's own limit).
        progress: Where the progress lines go (None for none).
        executor: Any ``concurrent.futures.Executor`` to run the trials on (instead of ``workers``),
            e.g. a Dask ``Client.get_executor()`` (``cluster``).
        wall_time_factor: Each trial's wall-time budget in multiples of its time limit (None: none).

    Returns:
        The content of results.json: {"metadata", "cells", "trials"}.

    Raises:
        ValueError: unknown names, bad counts, seeds or limits, an unusable --out or one another
            run holds, a malformed finished trial or one of a run with another time limit.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    check_positive(time_limit_s, "time limit (s)")
    check_positive(wall_time_factor, "wall-time factor")
    seeds = trial_seeds(seed, trials)
    cells = comparison_matrix(designs, tasks)
    out_dir = check_out_dir(out_dir)
    with locked(out_dir):
        jobs = plan_jobs(out_dir, cells, seeds, time_limit_s, wall_time_factor)
        if progress is not None:
            attempted = sum(c.attempted for c in cells)
            progress.write(f"compare: {attempted} of {len(cells)} cells attempted, {attempted * trials} trials, "
                           f"{attempted * trials - len(jobs)} already in {out_dir}, {len(jobs)} to run\n")
        now = provenance()
        with worker_pool(workers, executor) as pool:
            run_and_save(out_dir, jobs, now, pool, progress)
        return write_results(out_dir, cells, seeds, seed, time_limit_s, now)


def write_results(out_dir: Path, cells: list[Cell], seeds: list[int], seed: int, time_limit_s: float | None,
                  now: dict) -> dict:
    """Reads every cell's finished trials and writes DIR/results.json and DIR/report.html.

    Returns:
        The content of results.json.
    """
    stored = {c: [load_trial(trial_path(out_dir, c, s), time_limit_s) for s in seeds] for c in cells if c.attempted}
    everything = [s for files in stored.values() for s in files]
    results = {
        "metadata": {**now, "seed": seed, "trials": len(seeds), "seeds": seeds, "time_limit_s": time_limit_s,
                     "designs": sorted({c.design for c in cells}), "tasks": sorted({c.task for c in cells}),
                     "measured": measured_range(everything)},
        "cells": [cell_entry(out_dir, c, seeds, [s["trial"] for s in stored.get(c, [])]) for c in cells],
        "trials": [s["trial"] for s in everything],
    }
    write_json(out_dir / RESULTS_FILE, results)
    from bimanual.evaluation.report import write_report

    write_report(results, out_dir / REPORT_FILE)
    return results


def load_results(path: str | Path) -> dict:
    """Reads a comparison's results.json (a file, or the folder holding it).

    Raises:
        ValueError: a missing or unreadable file.
    """
    path = Path(path)
    if path.is_dir():
        path = path / RESULTS_FILE
    try:
        results = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise ValueError(f"cannot read comparison results {path}: {error}") from None
    if not {"metadata", "cells", "trials"} <= set(results):
        raise ValueError(f"{path} is not a comparison's results.json (expected keys metadata, cells, trials)")
    return results

"""Compares the designs: every design on every task it can attempt, in seeded, resumable trials.

The comparison matrix (``comparison_matrix``) holds one ``Cell`` per (design, task) of the
registry: attempted when the task is in ``Design.tasks``, otherwise with ``Design.cannot[task]``
as the reason. ``run_comparison`` runs trials with seeds ``S, S+1, ...`` in every attempted cell
(as ``run_benchmark`` does) and writes into one folder::

    DIR/trials/<design>__<task>__<seed>.json   one finished trial each, written as soon as it ends
    DIR/replays/<design>__<task>.html          a Meshcat replay of the cell's first trial
    DIR/results.json                           trials, per-cell summaries, reasons, metadata
    DIR/report.html                            tables and figures (``bimanual.evaluation.report``)

Running again with the same DIR skips the trials already there, so an interrupted comparison
resumes where it stopped, and more trials can be added later.
"""

from __future__ import annotations

import concurrent.futures as futures
import dataclasses as dc
import datetime
import importlib.metadata
import json
import subprocess
import sys
from pathlib import Path
from typing import TextIO

from bimanual import __version__
from bimanual.designs.registry import DESIGNS, get_design
from bimanual.evaluation.results import TrialResult, summarize, write_json
from bimanual.evaluation.runner import run_trial, trial_seeds
from bimanual.evaluation.tasks import TASKS, get_task

TRIALS_DIR = "trials"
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


@dc.dataclass(frozen=True)
class TrialJob:
    """One trial to run: picklable, for worker processes.

    Attributes:
        design: The design's name.
        task: The task's name.
        seed: The trial's seed.
        time_limit_s: Overrides the task's time limit (None: the task's own).
        record: Where to write the trial's Meshcat replay (None: no replay).
    """

    design: str
    task: str
    seed: int
    time_limit_s: float | None
    record: str | None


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


def check_out_dir(out_dir: str | Path) -> Path:
    """Returns the output folder, created if missing.

    Raises:
        ValueError: if the path exists and is not a folder.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"--out '{out_dir}' is a file; expected a folder (created if missing)")
    out_dir.mkdir(parents=True, exist_ok=True)
    return out_dir


def trial_path(out_dir: Path, cell: Cell, seed: int) -> Path:
    """Returns the file of one finished trial: ``DIR/trials/<design>__<task>__<seed>.json``."""
    return out_dir / TRIALS_DIR / f"{cell.key}__{seed}.json"


def replay_path(out_dir: Path, cell: Cell) -> Path:
    """Returns the cell's Meshcat replay: ``DIR/replays/<design>__<task>.html``."""
    return out_dir / REPLAYS_DIR / f"{cell.key}.html"


def load_trial(path: Path, time_limit_s: float | None) -> dict:
    """Reads a finished trial's file, checking it was run with the same time limit.

    Args:
        path: A file written by ``save_trial``.
        time_limit_s: The time limit of this run (None: the task's own).

    Returns:
        {"time_limit_s", "measured": ``provenance()`` of the run that measured it, "trial": the
        trial's JSON record (``TrialResult.to_json``)}.

    Raises:
        ValueError: an unreadable file or another time limit.
    """
    try:
        stored = json.loads(path.read_text())
        stored_limit = stored["time_limit_s"]
        TrialResult.from_json(stored["trial"])
        stored["measured"]["git_commit"]
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ValueError(f"cannot read finished trial {path} ({error!r}); delete it to run the trial again") from None
    if stored_limit != time_limit_s:
        raise ValueError(
            f"{path} was run with time limit {stored_limit}, this run asks for {time_limit_s}; "
            "use the same --time-limit or another --out")
    return stored


def save_trial(path: Path, record: dict, time_limit_s: float | None, measured: dict) -> Path:
    """Writes a finished trial atomically (a temporary file renamed), so an interrupt leaves no half file.

    Args:
        path: The trial's file (``trial_path``).
        record: The trial's JSON record.
        time_limit_s: The time limit it ran with.
        measured: ``provenance()`` of the run that measured it (version, commit, date).

    Returns:
        The path.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_suffix(".tmp")
    stored = {"time_limit_s": time_limit_s, "measured": measured, "trial": record}
    temporary.write_text(json.dumps(stored, indent=2) + "\n")
    temporary.replace(path)
    return path


def plan_jobs(out_dir: Path, cells: list[Cell], seeds: list[int], time_limit_s: float | None) -> list[TrialJob]:
    """Returns the trials still to run: those with no trial file (or, for a cell's first seed, no replay).

    Args:
        out_dir: The comparison's folder.
        cells: The cells (not attempted ones are skipped).
        seeds: The seeds of every cell's trials; the first one is recorded.
        time_limit_s: The time limit of this run.

    Returns:
        The jobs, cell by cell, in seed order.
    """
    jobs = []
    for cell in (c for c in cells if c.attempted):
        for seed in seeds:
            record = replay_path(out_dir, cell) if seed == seeds[0] else None
            path = trial_path(out_dir, cell, seed)
            if path.exists() and (record is None or record.exists()):
                load_trial(path, time_limit_s)  # a finished trial of another run raises here
                continue
            jobs.append(TrialJob(cell.design, cell.task, seed, time_limit_s, None if record is None else str(record)))
    return jobs


def run_job(job: TrialJob) -> dict:
    """Runs one trial (in this process or a worker); returns its JSON record.

    A recorded trial draws into this process's Meshcat, cleared first, and writes its replay.
    """
    meshcat = None
    if job.record is not None:
        from bimanual.station.visualization import start_meshcat

        meshcat = start_meshcat()
        meshcat.Delete()
        meshcat.DeleteRecording()
    return run_trial(job.design, job.task, job.seed, meshcat=meshcat, record=job.record,
                     time_limit_s=job.time_limit_s).to_json()


def run_jobs(out_dir: Path, jobs: list[TrialJob], workers: int, measured: dict,
             progress: TextIO | None = sys.stderr) -> None:
    """Runs the jobs and saves each trial as soon as it finishes, printing one line per trial.

    Args:
        out_dir: The comparison's folder.
        jobs: The trials to run.
        workers: Worker processes (1 runs the trials in this process).
        measured: ``provenance()`` of this run, saved with each trial.
        progress: Where the progress lines go (None for none).
    """
    def finish(job: TrialJob, record: dict, done: int) -> None:
        save_trial(trial_path(out_dir, Cell(job.design, job.task), job.seed), record, job.time_limit_s, measured)
        _report_progress(progress, TrialResult.from_json(record), done, len(jobs))

    if workers == 1:
        for done, job in enumerate(jobs, start=1):
            finish(job, run_job(job), done)
        return
    with futures.ProcessPoolExecutor(max_workers=workers) as pool:
        pending = {pool.submit(run_job, job): job for job in jobs}
        try:
            for done, future in enumerate(futures.as_completed(pending), start=1):
                finish(pending[future], future.result(), done)
        except BaseException:
            for future in pending:
                future.cancel()
            raise


def _report_progress(stream: TextIO | None, result: TrialResult, done: int, total: int) -> None:
    """Prints one line for a finished trial."""
    if stream is None:
        return
    verdict = "success" if result.success else f"failure ({result.failure})"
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


def provenance() -> dict:
    """Returns what trials run now are measured with: package and Drake versions, git commit, date."""
    root = Path(__file__).resolve().parents[2]

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    status = git("status", "--porcelain", "--", "bimanual", "data")
    return {
        "bimanual_version": __version__,
        "drake_version": importlib.metadata.version("drake"),
        "python_version": sys.version.split()[0],
        "git_commit": git("rev-parse", "HEAD"),
        "git_dirty": None if status is None else bool(status),  # uncommitted changes to bimanual/ or data/
        "measured_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def measured_range(stored: list[dict]) -> dict:
    """Returns when and with which commits the trials were measured (a resumed comparison may span several).

    Args:
        stored: Finished trials' files (``load_trial``).

    Returns:
        {"first", "last": ISO dates or None, "git_commits": sorted distinct commits,
        "git_dirty": whether any trial ran with uncommitted changes}.
    """
    dates = sorted(s["measured"]["measured_at"] for s in stored)
    return {
        "first": dates[0] if dates else None,
        "last": dates[-1] if dates else None,
        "git_commits": sorted({s["measured"]["git_commit"] or "unknown" for s in stored}),
        "git_dirty": any(bool(s["measured"]["git_dirty"]) for s in stored),
    }


def run_comparison(out_dir: str | Path, trials: int, seed: int = 0, workers: int = 1,
                   designs: list[str] | None = None, tasks: list[str] | None = None,
                   time_limit_s: float | None = None, progress: TextIO | None = sys.stderr) -> dict:
    """Runs (or resumes) the comparison and writes DIR/results.json and DIR/report.html.

    Args:
        out_dir: The comparison's folder (created; finished trials in it are reused).
        trials: Trials per attempted cell (>= 1).
        seed: The first seed; trial i of every cell uses ``seed + i``.
        workers: Worker processes (>= 1; 1 runs in this process).
        designs: Only these designs (default: all).
        tasks: Only these tasks (default: all).
        time_limit_s: Cuts every trial short (> 0; default: each task's own limit).
        progress: Where the progress lines go (None for none).

    Returns:
        The content of results.json: {"metadata", "cells", "trials"}.

    Raises:
        ValueError: unknown names, bad counts or seeds, an --out that is a file, finished trials
            of a run with another time limit.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if time_limit_s is not None and not time_limit_s > 0:
        raise ValueError(f"time limit must be > 0 s, got {time_limit_s}")
    seeds = trial_seeds(seed, trials)
    cells = comparison_matrix(designs, tasks)
    out_dir = check_out_dir(out_dir)
    jobs = plan_jobs(out_dir, cells, seeds, time_limit_s)
    if progress is not None:
        attempted = sum(c.attempted for c in cells)
        progress.write(f"compare: {attempted} of {len(cells)} cells attempted, {attempted * trials} trials, "
                       f"{attempted * trials - len(jobs)} already in {out_dir}, {len(jobs)} to run\n")
    now = provenance()
    run_jobs(out_dir, jobs, workers, now, progress)
    stored = {c: [load_trial(trial_path(out_dir, c, s), time_limit_s) for s in seeds] for c in cells if c.attempted}
    everything = [s for files in stored.values() for s in files]
    results = {
        "metadata": {**now, "seed": seed, "trials": trials, "seeds": seeds, "time_limit_s": time_limit_s,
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

"""A first run that fits a coffee break: one short trial of each design, replays, and the report.

``python -m bimanual.course.first_run`` (``make demo``) runs one seeded trial of each design on
its own task, in parallel worker processes, cut at ``DEMO_TIME_LIMIT_S`` simulated seconds:
design 1 clearing the shared bin (``geofenced`` on ``shared_bin``), design 2 handing an object
over mid-air (``signaling`` on ``handover``), design 3 swapping objects between two bins
(``single`` on ``crossing``). Each trial is recorded as a self-contained Meshcat replay, and the
comparison report is written over the three; a progress bar runs meanwhile, and the end says what
to open. The folder is a comparison folder (``bimanual.evaluation.compare``): run again, it
reuses the finished trials. The full comparison (every design on every task it can attempt,
several seeds, each task's own time limit) is ``make compare``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Callable, TextIO

from bimanual.course.run_modes import SETUP_S_PER_TRIAL, TimedBar
from bimanual.evaluation.compare import REPORT_FILE, Cell, comparison_matrix, plan_jobs, replay_path, trial_path, write_results
from bimanual.evaluation.results import TrialResult
from bimanual.evaluation.runner import TrialJob, run_jobs, worker_pool
from bimanual.evaluation.store import check_out_dir, locked, provenance, save_trial

DEMO_CELLS = (("geofenced", "shared_bin"), ("signaling", "handover"), ("single", "crossing"))
"""(design, task): each design on the task that shows it best."""
DEMO_SEED = 2
"""The seed of every demo trial (the same scene each run)."""
DEMO_TIME_LIMIT_S = 36.0
"""Simulated seconds per trial: the hand-over and the swap finish within it (about 30 s), the
shared bin is partly cleared (its whole run takes about a minute)."""
DEFAULT_OUT = Path("out") / "demo"
DEFAULT_WORKERS = 3
"""One worker process per trial, so all three run at once."""
CPU_S_PER_SIM_S = 0.75
"""CPU seconds one simulated second of a demo trial takes on this machine's cores, besides its
``SETUP_S_PER_TRIAL`` (the three trials' simulations together: about 73 CPU seconds for 98
simulated, ``benchmarks/RESULTS.md``, *Trial speed*)."""
DEMO_WALL_TIME_FACTOR = 30.0
"""A demo trial is stopped only if it takes 30 times its simulated time: far beyond the compare
default, so that a machine busy with other work slows the demo down but does not cut it short."""


def demo_cells() -> list[Cell]:
    """Returns the demo's cells, checked against the registry (each design can attempt its task)."""
    matrix = {(c.design, c.task): c for c in comparison_matrix()}
    cells = [matrix[pair] for pair in DEMO_CELLS]
    for cell in cells:
        if not cell.attempted:
            raise ValueError(f"demo cell {cell.design} on {cell.task}: the design cannot attempt it ({cell.reason})")
    return cells


def expected_wall_s(jobs: int, workers: int, time_limit_s: float, other_load: float = 0.0,
                    cores: int = 2) -> float:
    """Returns the run's wall-clock estimate: rounds of ``workers`` trials at once on ``cores`` cores.

    The trials are CPU-bound: each takes ``SETUP_S_PER_TRIAL + CPU_S_PER_SIM_S * time_limit_s``
    of CPU time, and runs slower by the number of processes per core (its own round's and the others').

    Args:
        jobs: Trials to run.
        workers: Trials at once.
        time_limit_s: Simulated seconds per trial, at most.
        other_load: Processes of other work competing for the cores (the load average before the
            run): the trials share the cores with them, so each runs slower.
        cores: The machine's cores.
    """
    if jobs == 0:
        return 0.0
    at_once = min(jobs, workers)
    slowdown = max(1.0, (at_once + max(0.0, other_load)) / cores)  # more to run than cores: each runs slower
    rounds = -(-jobs // workers)
    return rounds * slowdown * (SETUP_S_PER_TRIAL + CPU_S_PER_SIM_S * time_limit_s)


def machine_load() -> tuple[float, int]:
    """Returns (the one-minute load average, the cores): what the demo's trials will share the machine with."""
    cores = os.cpu_count() or 2
    try:
        return os.getloadavg()[0], cores
    except OSError:  # not available on this platform: assume an idle machine
        return 0.0, cores


def run_first(out_dir: str | Path = DEFAULT_OUT, workers: int = DEFAULT_WORKERS, seed: int = DEMO_SEED,
              time_limit_s: float = DEMO_TIME_LIMIT_S, stream: TextIO = sys.stderr,
              run: Callable[[TrialJob], dict] | None = None) -> dict:
    """Runs (or reuses) the demo's trials with their replays and writes results.json and report.html.

    Args:
        out_dir: The demo's folder (a comparison folder; finished trials in it are reused).
        workers: Worker processes (1: in this process).
        seed: The seed of every trial.
        time_limit_s: Simulated seconds per trial.
        stream: Where the progress bar and the per-trial lines go.
        run: What runs one job (None: ``runner.run_job``; picklable for worker processes).

    Returns:
        The content of results.json.

    Raises:
        ValueError: an unusable folder, one another run holds, or bad counts.
    """
    if workers < 1 or not time_limit_s > 0:
        raise ValueError(f"expected workers >= 1 and time_limit_s > 0, got {workers}, {time_limit_s}")
    cells = demo_cells()
    out_dir = check_out_dir(out_dir)
    with locked(out_dir):
        jobs = plan_jobs(out_dir, cells, [seed], time_limit_s, DEMO_WALL_TIME_FACTOR)
        now = provenance()
        load, cores = machine_load()
        expected = expected_wall_s(len(jobs), workers, time_limit_s, load, cores)
        stream.write(f"demo: {len(jobs)} of {len(cells)} trials to run ({len(cells) - len(jobs)} already in "
                     f"{out_dir}), {workers} at once, up to {time_limit_s:g} s simulated each; "
                     f"load average {load:.1f} on {cores} cores before the start\n")
        with TimedBar(len(jobs), expected, "demo", stream) as bar, worker_pool(workers) as pool:
            def finish(job: TrialJob, record: dict) -> None:
                save_trial(trial_path(out_dir, Cell(job.design, job.task), job.seed), record, job.time_limit_s, now)
                bar.advance(outcome_line(TrialResult.from_json(record)))

            run_jobs(jobs, finish, pool, run)
        return write_results(out_dir, cells, [seed], seed, time_limit_s, now)


def outcome_line(result: TrialResult) -> str:
    """Returns one line on a finished demo trial."""
    if result.success:
        verdict = "success"
    elif result.failure == "timeout":
        verdict = "cut at the demo's time limit"
    else:
        verdict = f"failure ({result.failure})"
    return (f"  {result.design} on {result.task}: {verdict}, {result.objects_delivered}/{result.objects_total} "
            f"delivered in {result.sim_time_s:.0f} s simulated ({result.wall_time_s:.0f} s wall)")


def what_to_open(out_dir: Path, results: dict) -> str:
    """Returns the closing lines: the report, a replay per design, and the full comparison's command."""
    lines = ["", "Open in a browser (self-contained files, no server needed):",
             f"  the report:  {(out_dir / REPORT_FILE).resolve()}"]
    for cell in results["cells"]:
        path = replay_path(out_dir, Cell(cell["design"], cell["task"])).resolve()
        lines.append(f"  {cell['design']:9s} on {cell['task']:10s} replay:  {path}")
    lines.append("The full comparison (every design on every task it can attempt, 3 seeds each): make compare")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m bimanual.course.first_run [--out DIR] [--workers N] [--seed S] [--time-limit S]``."""
    parser = argparse.ArgumentParser(prog="python -m bimanual.course.first_run", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"the demo's folder (default {DEFAULT_OUT})")
    parser.add_argument("--workers", type=int, default=DEFAULT_WORKERS, help=f"worker processes (default {DEFAULT_WORKERS})")
    parser.add_argument("--seed", type=int, default=DEMO_SEED, help=f"every trial's seed (default {DEMO_SEED})")
    parser.add_argument("--time-limit", type=float, default=DEMO_TIME_LIMIT_S,
                        help=f"simulated seconds per trial (default {DEMO_TIME_LIMIT_S:g})")
    args = parser.parse_args(argv)
    if args.workers < 1 or args.seed < 0 or not args.time_limit > 0:
        parser.error(f"expected --workers >= 1, --seed >= 0, --time-limit > 0; got {args.workers}, {args.seed}, "
                     f"{args.time_limit}")
    start = time.perf_counter()
    try:
        results = run_first(args.out, args.workers, args.seed, args.time_limit)
    except ValueError as error:
        print(f"demo: {error}", file=sys.stderr)
        return 2
    from bimanual.evaluation.report import format_table

    print(f"demo: done in {time.perf_counter() - start:.0f} s (load average {machine_load()[0]:.1f} at the end)")
    print(format_table(results))
    print(what_to_open(args.out, results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

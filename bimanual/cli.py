"""The command line: ``python -m bimanual {run,benchmark,compare,check,grade}``.

Every bad input ends in one line on stderr and exit status 2, before any work starts: argparse
checks names, counts and numbers; output paths are checked (writable, a file where a file is
expected) before the first trial; ``ValueError`` from the library (e.g. a design that cannot
attempt a task, a trial folder another run holds) is printed the same way.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

MAX_WORKERS = max(2, 2 * (os.cpu_count() or 1))
"""The most worker processes a command starts: twice the machine's cores (each trial is one busy core)."""


def _nonnegative_int(text: str) -> int:
    """argparse type: an integer >= 0 (seeds)."""
    return _int_within(text, 0, None)


def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (counts)."""
    return _int_within(text, 1, None)


def _worker_count(text: str) -> int:
    """argparse type: a number of worker processes, 1..MAX_WORKERS."""
    return _int_within(text, 1, MAX_WORKERS)


def _int_within(text: str, low: int, high: int | None) -> int:
    """Returns ``text`` as an integer in [low, high]; ArgumentTypeError states the range."""
    expected = f"a whole number >= {low}" if high is None else f"a whole number from {low} to {high}"
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got '{text}'") from None
    if value < low or (high is not None and value > high):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {value}")
    return value


def _positive_seconds(text: str) -> float:
    """argparse type: a finite number > 0 (time limits, timeouts, factors); no inf, no nan."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got '{text}'") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got '{text}'")
    return value


def _executor(text: str) -> str | None:
    """argparse type: ``local`` (None) or ``dask://HOST:PORT`` (the scheduler's ``tcp://`` address)."""
    from bimanual.evaluation.cluster import parse_executor

    try:
        return parse_executor(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def make_parser() -> argparse.ArgumentParser:
    """Returns the argument parser of ``python -m bimanual``."""
    from bimanual.designs.registry import DESIGNS
    from bimanual.evaluation.runner import WALL_TIME_FACTOR, WALL_TIME_FLOOR_S
    from bimanual.evaluation.tasks import TASKS

    designs, tasks = sorted(DESIGNS), sorted(TASKS)
    parser = argparse.ArgumentParser(prog="python -m bimanual", description="Dual-arm controller designs in Drake.")
    commands = parser.add_subparsers(dest="command", required=True)
    budget = {"type": _positive_seconds, "default": WALL_TIME_FACTOR,
              "help": f"stop a trial whose wall time passes this many times its simulated time limit, and at "
                      f"least {WALL_TIME_FLOOR_S:g} s (failure wall_time_exceeded; default {WALL_TIME_FACTOR:g})"}

    run = commands.add_parser("run", help="run one trial and print a summary")
    run.add_argument("--design", required=True, choices=designs)
    run.add_argument("--task", required=True, choices=tasks)
    run.add_argument("--seed", type=_nonnegative_int, default=0)
    run.add_argument("--record", type=Path, help="write a self-contained Meshcat replay (.html)")
    run.add_argument("--meshcat", action="store_true", help="serve live Meshcat while it runs")
    run.add_argument("--meshcat-host", default=None,
                     help="interface Meshcat listens on (default localhost; '*' for all)")
    run.add_argument("--json", type=Path, help="write the trial's JSON record here")
    run.add_argument("--time-limit", type=_positive_seconds, help="simulated seconds (default: the task's)")
    run.add_argument("--wall-time-factor", **budget)

    bench = commands.add_parser("benchmark", help="run many seeded trials and summarize them")
    bench.add_argument("--design", required=True, choices=designs)
    bench.add_argument("--task", required=True, choices=tasks)
    bench.add_argument("--trials", type=_positive_int, required=True)
    bench.add_argument("--seed", type=_nonnegative_int, default=0, help="seeds of the trials derive from it")
    _add_executor_options(bench)
    bench.add_argument("--json", type=Path, help="write trials and summary here")
    bench.add_argument("--out", type=Path, help="folder that keeps each trial as it finishes; trials already "
                                                "there are reused (resume). Default: a new folder "
                                                "out/benchmark/<design>__<task>__<time>")
    bench.add_argument("--time-limit", type=_positive_seconds, help="simulated seconds per trial (default: the task's)")
    bench.add_argument("--wall-time-factor", **budget)

    compare = commands.add_parser("compare", help="run every design on every task it can attempt; table, "
                                  "results.json and report.html (resumable)")
    compare.add_argument("--trials", type=_positive_int, default=3, help="trials per cell (default 3)")
    compare.add_argument("--seed", type=_nonnegative_int, default=0, help="trial i of each cell uses seed + i")
    _add_executor_options(compare)
    compare.add_argument("--out", type=Path, default=Path("out") / "compare",
                         help="folder for trials, replays, results.json, report.html; finished trials there are "
                              "skipped (default out/compare)")
    compare.add_argument("--designs", nargs="+", metavar="DESIGN", help=f"only these ({', '.join(designs)})")
    compare.add_argument("--tasks", nargs="+", metavar="TASK", help=f"only these ({', '.join(tasks)})")
    compare.add_argument("--time-limit", type=_positive_seconds,
                         help="cut every trial short at this many simulated seconds")
    compare.add_argument("--wall-time-factor", **budget)

    commands.add_parser("check", help="verify the install: models offline, station, camera, Meshcat")

    _add_grade_parser(commands)
    return parser


def _add_executor_options(command: argparse.ArgumentParser) -> None:
    """``--workers`` and ``--executor``: where a sweep's trials run."""
    command.add_argument("--workers", type=_worker_count, default=1,
                         help=f"worker processes (1 to {MAX_WORKERS}) of --executor local")
    command.add_argument("--executor", type=_executor, default=None, metavar="{local,dask://HOST:PORT}",
                         help="where trials run: local worker processes (default), or the workers of a Dask "
                              "scheduler (pip install -e '.[cluster]'; see docs/cluster.md)")


def _add_grade_parser(commands) -> None:
    """The ``grade`` subcommand's arguments."""
    grade = commands.add_parser("grade", help="grade an exercise notebook (notebooks/exercises/E*.ipynb)")
    grade.add_argument("notebook", type=Path)
    grade.add_argument("--exercise", help="E1, E2, ...: the exercise to grade it as (required)")
    grade.add_argument("--bundle", type=Path, help="folder holding the grading bundle bimanual_grader/ "
                       "(default $BIMANUAL_GRADER)")
    grade.add_argument("--student", help="seed the tests' inputs for this student (default: the file name)")
    grade.add_argument("--json", type=Path, help="write Gradescope's results.json here")
    grade.add_argument("--figures", type=Path, help="write the failed tests' counterexamples here as PNG files")
    grade.add_argument("--timeout", type=_positive_seconds, default=300.0, help="seconds for the whole notebook")


def main(argv: list[str] | None = None) -> int:
    """Runs the command line; returns the exit status."""
    args = make_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except ValueError as error:  # bad names, paths or combinations: one clear line, no traceback
        print(f"error: {error}", file=sys.stderr)
        return 2
    except SystemExit as error:
        if not isinstance(error.code, str):  # a command's own exit status
            raise
        # A condition Drake checks (DRAKE_DEMAND) leaves pydrake as SystemExit(message).
        print(f"error: Drake refused the input: {' '.join(error.code.split())}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from bimanual.evaluation.results import write_json
    from bimanual.evaluation.runner import format_trial, run_trial
    from bimanual.evaluation.store import check_out_file

    for option, path in (("--json", args.json), ("--record", args.record)):
        if path is not None:
            check_out_file(path, option)
    meshcat = None
    if args.meshcat or args.record:
        from bimanual.station.visualization import start_meshcat

        meshcat = start_meshcat(args.meshcat_host)
        if args.meshcat:
            print(f"Meshcat: {meshcat.web_url()}")
    result = run_trial(args.design, args.task, args.seed, meshcat=meshcat, record=args.record,
                       time_limit_s=args.time_limit, wall_time_factor=args.wall_time_factor)
    print(format_trial(result))
    if args.record:
        print(f"replay: {args.record.resolve()}")
    if args.json:
        print(f"json: {write_json(args.json, result.to_json()).resolve()}")
    return 0


def _benchmark(args: argparse.Namespace) -> int:
    """Runs the trials, each kept as it finishes in --out (by default a new folder, so an earlier run's
    trials are never reused unasked); Ctrl-C says how to resume."""
    from bimanual.evaluation.results import write_json
    from bimanual.evaluation.runner import format_summary, run_benchmark
    from bimanual.evaluation.cluster import open_executor
    from bimanual.evaluation.store import check_out_dir, check_out_file

    if args.json is not None:
        check_out_file(args.json, "--json")
    if args.out is None:
        args.out = Path("out") / "benchmark" / f"{args.design}__{args.task}__{time.strftime('%Y%m%d-%H%M%S')}"
    check_out_dir(args.out)
    _check_workers_or_executor(args)
    try:
        with open_executor(args.executor, progress=sys.stderr) as executor:
            report = run_benchmark(args.design, args.task, args.trials, args.seed, workers=args.workers,
                                   executor=executor, out_dir=args.out, time_limit_s=args.time_limit,
                                   wall_time_factor=args.wall_time_factor, progress=sys.stderr)
    except KeyboardInterrupt:
        print(f"\ninterrupted: finished trials are saved in {args.out}; run the same command with "
              f"--out {args.out} to resume", file=sys.stderr)
        return 130
    print(format_summary(report))
    if args.json:
        print(f"json: {write_json(args.json, report).resolve()}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    """Runs or resumes the comparison; on Ctrl-C says how to resume."""
    from bimanual.evaluation.cluster import open_executor
    from bimanual.evaluation.compare import REPORT_FILE, RESULTS_FILE, run_comparison
    from bimanual.evaluation.report import format_table

    _check_workers_or_executor(args)
    try:
        with open_executor(args.executor, progress=sys.stderr) as executor:
            results = run_comparison(args.out, args.trials, args.seed, workers=args.workers, designs=args.designs,
                                     tasks=args.tasks, time_limit_s=args.time_limit, progress=sys.stderr,
                                     executor=executor, wall_time_factor=args.wall_time_factor)
    except KeyboardInterrupt:
        print(f"\ninterrupted: finished trials are saved in {args.out}; run the same command to resume",
              file=sys.stderr)
        return 130
    print(format_table(results))
    print(f"results: {(args.out / RESULTS_FILE).resolve()}")
    print(f"report:  {(args.out / REPORT_FILE).resolve()}")
    return 0


def _check_workers_or_executor(args: argparse.Namespace) -> None:
    """Refuses --workers with a Dask executor: the cluster's workers run the trials there."""
    if args.executor is not None and args.workers != 1:
        raise ValueError(f"--workers {args.workers} starts local worker processes; with --executor "
                         f"dask://... the Dask workers run the trials (leave --workers out)")


def _check(args: argparse.Namespace) -> int:
    from bimanual.course.install_check import run_checks

    results = run_checks()
    for result in results:
        print(f"[{'ok' if result.ok else 'FAIL'}] {result.name}: {result.detail} ({result.seconds:.1f} s)")
    return 0 if all(r.ok for r in results) else 1


def _grade(args: argparse.Namespace) -> int:
    """Prints the score per test; 0 even for low scores, 1 if the notebook cannot be graded."""
    from bimanual.course.grading import GradingError, grade_notebook, write_figures, write_results
    from bimanual.evaluation.store import check_out_dir, check_out_file

    if args.json is not None:
        check_out_file(args.json, "--json")
    if args.figures is not None:
        check_out_dir(args.figures, "--figures")
    if args.exercise is None:
        print("error: grade needs --exercise E<n>: the exercise to grade the notebook as", file=sys.stderr)
        return 2
    try:
        report = grade_notebook(args.notebook, args.exercise, bundle=args.bundle, student=args.student,
                                timeout_s=args.timeout)
    except GradingError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    print(report.format())
    if args.json:
        print(f"json: {write_results(report, args.json).resolve()}")
    if args.figures:
        for path in write_figures(report, args.figures):
            print(f"figure: {path.resolve()}")
    return 0


COMMANDS = {"run": _run, "benchmark": _benchmark, "compare": _compare, "check": _check, "grade": _grade}

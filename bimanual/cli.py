"""The command line: ``python -m bimanual {run,benchmark,compare,check,grade}``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _nonnegative_int(text: str) -> int:
    """argparse type: an integer >= 0 (seeds)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got '{text}'") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {value}")
    return value


def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (counts)."""
    value = _nonnegative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {value}")
    return value


def make_parser() -> argparse.ArgumentParser:
    """Returns the argument parser of ``python -m bimanual``."""
    from bimanual.designs.registry import DESIGNS
    from bimanual.evaluation.tasks import TASKS

    designs, tasks = sorted(DESIGNS), sorted(TASKS)
    parser = argparse.ArgumentParser(prog="python -m bimanual", description="Dual-arm controller designs in Drake.")
    commands = parser.add_subparsers(dest="command", required=True)

    run = commands.add_parser("run", help="run one trial and print a summary")
    run.add_argument("--design", required=True, choices=designs)
    run.add_argument("--task", required=True, choices=tasks)
    run.add_argument("--seed", type=_nonnegative_int, default=0)
    run.add_argument("--record", type=Path, help="write a self-contained Meshcat replay (.html)")
    run.add_argument("--meshcat", action="store_true", help="serve live Meshcat while it runs")
    run.add_argument("--json", type=Path, help="write the trial's JSON record here")

    bench = commands.add_parser("benchmark", help="run many seeded trials and summarize them")
    bench.add_argument("--design", required=True, choices=designs)
    bench.add_argument("--task", required=True, choices=tasks)
    bench.add_argument("--trials", type=_positive_int, required=True)
    bench.add_argument("--seed", type=_nonnegative_int, default=0, help="seeds of the trials derive from it")
    bench.add_argument("--workers", type=_positive_int, default=1, help="worker processes")
    bench.add_argument("--json", type=Path, help="write trials and summary here")

    compare = commands.add_parser("compare", help="run every design on every task it can attempt; table, "
                                  "results.json and report.html (resumable)")
    compare.add_argument("--trials", type=_positive_int, default=3, help="trials per cell (default 3)")
    compare.add_argument("--seed", type=_nonnegative_int, default=0, help="trial i of each cell uses seed + i")
    compare.add_argument("--workers", type=_positive_int, default=1, help="worker processes")
    compare.add_argument("--out", type=Path, default=Path("out") / "compare",
                         help="folder for trials, replays, results.json, report.html; finished trials there are "
                              "skipped (default out/compare)")
    compare.add_argument("--designs", nargs="+", metavar="DESIGN", help=f"only these ({', '.join(designs)})")
    compare.add_argument("--tasks", nargs="+", metavar="TASK", help=f"only these ({', '.join(tasks)})")
    compare.add_argument("--time-limit", type=float, help="cut every trial short at this many simulated seconds")

    commands.add_parser("check", help="verify the install: models offline, station, camera, Meshcat")

    grade = commands.add_parser("grade", help="grade an exercise notebook (notebooks/exercises/E*.ipynb)")
    grade.add_argument("notebook", type=Path)
    grade.add_argument("--json", type=Path, help="write Gradescope's results.json here")
    grade.add_argument("--timeout", type=float, default=300.0, help="seconds for the whole notebook")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Runs the command line; returns the exit status."""
    args = make_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except ValueError as error:  # bad names or combinations: one clear line, no traceback
        print(f"error: {error}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from bimanual.evaluation.results import write_json
    from bimanual.evaluation.runner import format_trial, run_trial

    meshcat = None
    if args.meshcat or args.record:
        from bimanual.station.visualization import start_meshcat

        meshcat = start_meshcat()
        if args.meshcat:
            print(f"Meshcat: {meshcat.web_url()}")
    result = run_trial(args.design, args.task, args.seed, meshcat=meshcat, record=args.record)
    print(format_trial(result))
    if args.record:
        print(f"replay: {args.record.resolve()}")
    if args.json:
        print(f"json: {write_json(args.json, result.to_json()).resolve()}")
    return 0


def _benchmark(args: argparse.Namespace) -> int:
    from bimanual.evaluation.results import write_json
    from bimanual.evaluation.runner import format_summary, run_benchmark

    report = run_benchmark(args.design, args.task, args.trials, args.seed, workers=args.workers)
    print(format_summary(report))
    if args.json:
        print(f"json: {write_json(args.json, report).resolve()}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    """Runs or resumes the comparison; on Ctrl-C says how to resume."""
    from bimanual.evaluation.compare import REPORT_FILE, RESULTS_FILE, run_comparison
    from bimanual.evaluation.report import format_table

    try:
        results = run_comparison(args.out, args.trials, args.seed, workers=args.workers, designs=args.designs,
                                 tasks=args.tasks, time_limit_s=args.time_limit, progress=sys.stderr)
    except KeyboardInterrupt:
        print(f"\ninterrupted: finished trials are saved in {args.out}; run the same command to resume",
              file=sys.stderr)
        return 130
    print(format_table(results))
    print(f"results: {(args.out / RESULTS_FILE).resolve()}")
    print(f"report:  {(args.out / REPORT_FILE).resolve()}")
    return 0


def _check(args: argparse.Namespace) -> int:
    from bimanual.course.install_check import run_checks

    results = run_checks()
    for result in results:
        print(f"[{'ok' if result.ok else 'FAIL'}] {result.name}: {result.detail} ({result.seconds:.1f} s)")
    return 0 if all(r.ok for r in results) else 1


def _grade(args: argparse.Namespace) -> int:
    """Prints the score per test; 0 even for low scores, 1 if the notebook cannot be graded."""
    from bimanual.course.grading import GradingError, grade_notebook, write_results

    try:
        report = grade_notebook(args.notebook, timeout_s=args.timeout)
    except GradingError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    print(report.format())
    if args.json:
        print(f"json: {write_results(report, args.json).resolve()}")
    return 0


COMMANDS = {"run": _run, "benchmark": _benchmark, "compare": _compare, "check": _check, "grade": _grade}

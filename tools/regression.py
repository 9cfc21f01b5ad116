"""Records seeded trials of every comparison cell, and compares two such recordings.

A refactoring must not change what the robots do. Record before it, record after it, compare:

    .venv/bin/python tools/regression.py record out/regression/before   # seeds 0-9, every cell
    .venv/bin/python tools/regression.py record out/regression/after
    .venv/bin/python tools/regression.py diff out/regression/before out/regression/after

``record`` writes one ``<design>__<task>__<seed>.json`` per trial (the trial's JSON record) and
skips trials already there, so an interrupted recording resumes. ``diff`` prints JSON: how many
trials are identical and, for the others, which fields differ. Wall-clock fields
(``wall_time_s``, every key ending in ``compute_s``) are ignored and of the compute-timing lists
(``grasp_compute_s``, ``plan_compute_s``, ``handover_grasp_s``) only the counts are compared,
since they vary between runs of the same code.

``--cells signaling__handover --seeds 1`` records a subset (a quick check while refactoring).
"""

from __future__ import annotations

import argparse
import concurrent.futures as futures
import json
import sys
from pathlib import Path

from bimanual.evaluation.results import comparable, differences


def cells() -> list[tuple[str, str]]:
    """Returns the (design, task) pairs that ``compare`` attempts."""
    from bimanual.evaluation.compare import comparison_matrix

    return [(c.design, c.task) for c in comparison_matrix() if c.attempted]


def run_one(design: str, task: str, seed: int, wall_time_factor: float | None) -> dict:
    """Runs one trial (wall-time budget: ``wall_time_factor`` times its time limit); returns its JSON record."""
    from bimanual.evaluation.runner import quiet_drake_warnings, run_trial

    with quiet_drake_warnings():
        return run_trial(design, task, seed, wall_time_factor=wall_time_factor).to_json()


def record(out: Path, seeds: list[int], workers: int, only: list[str] | None = None,
           wall_time_factor: float | None = 8.0) -> None:
    """Runs every cell's seeds into ``out``, one file per trial, skipping those already there.

    Args:
        out: The recording's folder.
        seeds: The seeds of every cell.
        workers: Worker processes.
        only: Only these cells (``<design>__<task>``); None for all.
        wall_time_factor: Each trial's wall-time budget in multiples of its time limit (None: none;
            on a busy machine a budget can end a trial that would have finished, and the recordings
            then differ for the machine's sake).
    """
    out.mkdir(parents=True, exist_ok=True)
    chosen = [(d, t) for d, t in cells() if only is None or f"{d}__{t}" in only]
    jobs = [(d, t, s) for d, t in chosen for s in seeds if not (out / f"{d}__{t}__{s}.json").exists()]
    print(f"regression: {len(jobs)} trials to run into {out}", file=sys.stderr)
    with futures.ProcessPoolExecutor(max_workers=workers) as pool:
        pending = {pool.submit(run_one, *job, wall_time_factor): job for job in jobs}
        for done, future in enumerate(futures.as_completed(pending), start=1):
            design, task, seed = pending[future]
            trial = future.result()
            path = out / f"{design}__{task}__{seed}.json"
            path.write_text(json.dumps(trial, indent=2, sort_keys=True) + "\n")
            print(f"[{done}/{len(jobs)}] {path.name}: success={trial['success']} "
                  f"{trial['wall_time_s']:.0f} s", file=sys.stderr)


def diff(before: Path, after: Path) -> dict:
    """Compares two recordings file by file.

    Returns:
        {"trials": files in either, "identical": count, "missing": files in only one,
        "differing": {file: [field paths]}}.
    """
    names = sorted({p.name for p in before.glob("*.json")} | {p.name for p in after.glob("*.json")})
    missing = [n for n in names if not (before / n).exists() or not (after / n).exists()]
    differing = {}
    for name in (n for n in names if n not in missing):
        a = comparable(json.loads((before / name).read_text()))
        b = comparable(json.loads((after / name).read_text()))
        if paths := differences(a, b):
            differing[name] = paths
    return {"trials": len(names), "identical": len(names) - len(missing) - len(differing),
            "missing": missing, "differing": differing}


def main(argv: list[str] | None = None) -> int:
    """Runs ``record`` or ``diff``; returns the exit code (1 when the recordings differ)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    rec = commands.add_parser("record", help="run seeded trials of every cell into a folder")
    rec.add_argument("out", type=Path)
    rec.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 (default 10)")
    rec.add_argument("--workers", type=int, default=2)
    rec.add_argument("--cells", nargs="+", help="only these cells (<design>__<task>)")
    rec.add_argument("--wall-time-factor", type=float, default=8.0,
                     help="each trial's wall-time budget in multiples of its time limit (0: none)")
    cmp = commands.add_parser("diff", help="compare two recordings")
    cmp.add_argument("before", type=Path)
    cmp.add_argument("after", type=Path)
    args = parser.parse_args(argv)
    if args.command == "record":
        if args.wall_time_factor < 0:
            parser.error(f"--wall-time-factor {args.wall_time_factor}: expected a number >= 0 (0: no budget)")
        record(args.out, list(range(args.seeds)), args.workers, args.cells, args.wall_time_factor or None)
        return 0
    report = diff(args.before, args.after)
    print(json.dumps(report, indent=2))
    return 0 if report["identical"] == report["trials"] else 1


if __name__ == "__main__":
    sys.exit(main())

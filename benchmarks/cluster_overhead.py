"""Benchmark: what running trials through a Dask cluster costs over local worker processes.

The same seeded trials (``run_benchmark``, each saved into its own trial folder) run in turn on
local worker processes (``--executor local``, ``--workers N``) and on a ``LocalCluster`` of N
single-threaded worker processes (``--executor dask://...``), in the order local, dask, dask,
local, ... (``--rounds`` pairs), so drift in the machine's load falls on both alike. The cluster
is started and its workers checked once, before the first round (``cluster_start_s``): a
cluster serves many sweeps. Prints JSON: each round's wall time, the medians, the overhead
(dask median / local median - 1), the summed wall time of the trials themselves on each side
(how loaded the cores were), and whether both sides gave the same trial records (wall-clock
fields aside). On a machine whose load drifts, the raw medians differ by whatever the other
processes took; ``overhead_per_trial_second`` compares instead each sweep's wall time per second
of its trials' own wall time (summed over trials, divided by the workers): what the executor adds
around the trials (dispatch, results coming back, workers waiting).

    .venv/bin/python benchmarks/cluster_overhead.py [--trials 20] [--rounds 1] [--time-limit 0.5]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from distributed import Client, LocalCluster

from bimanual.evaluation.cluster import check_workers
from bimanual.evaluation.runner import run_benchmark
from bimanual.evaluation.store import provenance

WALL_CLOCK_FIELDS = ("wall_time_s", "grasp_compute_s", "plan_compute_s")


def _sweep(args: argparse.Namespace, out: Path, executor=None) -> tuple[float, list[dict]]:
    """Runs the trials into a new folder; returns the sweep's wall time and the trial records."""
    start = time.perf_counter()
    report = run_benchmark(args.design, args.task, args.trials, args.seed, workers=args.workers, executor=executor,
                           out_dir=out, time_limit_s=args.time_limit, progress=None)
    return time.perf_counter() - start, report["trials"]


def _comparable(records: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in WALL_CLOCK_FIELDS} for r in records]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", default="single")
    parser.add_argument("--task", default="crossing")
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2, help="local worker processes = Dask workers")
    parser.add_argument("--time-limit", type=float, default=0.5, help="simulated seconds per trial")
    parser.add_argument("--rounds", type=int, default=1, help="pairs of sweeps (local+dask, then dask+local, ...)")
    args = parser.parse_args()

    walls: dict[str, list[float]] = {"local": [], "dask": []}
    trial_walls: dict[str, list[float]] = {"local": [], "dask": []}
    records: dict[str, list[dict]] = {}
    started = time.perf_counter()
    with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None) as local, \
            Client(local, set_as_default=False) as client, tempfile.TemporaryDirectory() as scratch:
        client.wait_for_workers(args.workers, timeout=300)
        check_workers(client)
        cluster_start_s = time.perf_counter() - started
        order = [side for pair in range(args.rounds) for side in (("local", "dask") if pair % 2 == 0 else ("dask", "local"))]
        for index, side in enumerate(order):
            executor = client.get_executor(pure=False) if side == "dask" else None
            wall, trials = _sweep(args, Path(scratch) / f"{index}_{side}", executor)
            walls[side].append(round(wall, 2))
            trial_walls[side].append(round(sum(t["wall_time_s"] for t in trials), 2))
            records.setdefault(side, trials)
            print(f"{side}: {wall:.1f} s", file=sys.stderr, flush=True)
    local_s, dask_s = statistics.median(walls["local"]), statistics.median(walls["dask"])
    per_trial_second = {side: [round(wall * args.workers / work, 4) for wall, work in zip(walls[side], trial_walls[side])]
                        for side in walls}
    print(json.dumps({
        "benchmark": "cluster_overhead",
        "design": args.design, "task": args.task, "trials": args.trials, "seed": args.seed,
        "time_limit_s": args.time_limit, "workers": args.workers, "rounds": args.rounds,
        "local_wall_s": walls["local"], "dask_wall_s": walls["dask"],
        "local_median_s": round(local_s, 2), "dask_median_s": round(dask_s, 2),
        "overhead": round(dask_s / local_s - 1, 4),
        "local_trial_wall_sum_s": trial_walls["local"], "dask_trial_wall_sum_s": trial_walls["dask"],
        "local_wall_per_trial_second": per_trial_second["local"],
        "dask_wall_per_trial_second": per_trial_second["dask"],
        "overhead_per_trial_second": round(statistics.median(per_trial_second["dask"])
                                           / statistics.median(per_trial_second["local"]) - 1, 4),
        "cluster_start_s": round(cluster_start_s, 2),
        "same_records": _comparable(records["local"]) == _comparable(records["dask"]),
        "measured": provenance(),
    }, indent=2))


if __name__ == "__main__":
    main()

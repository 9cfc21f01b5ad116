"""Benchmark: the CPU time of building a trial (``runner.build_trial``), models parsed from text or from files.

A sweep's worker builds one trial after another in one process, so what a build costs after the
first is what every trial pays. Two variants run in turn in this process, ``--rounds`` times
over ``--seeds`` seeds each: ``text`` is the package as it is (``station.model_loading``: every
SDFormat model parsed from its text, the scenario file read and checked once per process);
``files`` swaps in what it replaced (``ProcessModelDirectives`` and ``Parser.AddModels`` on the
files, the scenario read and checked at every load). The first build of the process (imports,
the per-process caches of both variants) is reported apart. Output: JSON with each variant's
median CPU seconds per build and its parts (the spawn, ``make_station``, the design's
controllers, the diagram and simulator), and the load average.

    .venv/bin/python benchmarks/build_cost.py [--design signaling] [--task handover] [--seeds 3]
        [--rounds 3] [--json FILE]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from bimanual.evaluation.store import emit_json

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

VARIANTS = ("text", "files")


@contextlib.contextmanager
def files_variant():
    """Builds with the model files parsed by Drake from the files and the scenario loaded uncached."""
    from pydrake.multibody.parsing import ModelDirectives, ProcessModelDirectives

    from bimanual.station import builder, scenario, spawning

    def process(directives, plant, parser):
        ProcessModelDirectives(ModelDirectives(directives=list(directives)), plant, parser)

    def add_model(parser, url, name=None):
        renaming = parser.GetAutoRenaming()
        parser.SetAutoRenaming(True)
        (instance,) = parser.AddModels(url=url)
        parser.SetAutoRenaming(renaming)
        if name is not None:
            parser.plant().RenameModelInstance(instance, name)
        return instance

    saved = builder.process_directives, builder.add_model, spawning.add_model, scenario.load_scenario
    uncached = scenario.load_scenario

    def load_uncached(name_or_path):
        scenario._load_checked.cache_clear()
        return uncached(name_or_path)

    builder.process_directives, builder.add_model, spawning.add_model = process, add_model, add_model
    scenario.load_scenario = load_uncached
    patched_modules = [m for m in list(sys.modules.values())
                       if getattr(m, "__name__", "").startswith("bimanual.") and getattr(m, "load_scenario", None) is uncached]
    for module in patched_modules:
        module.load_scenario = load_uncached
    try:
        yield
    finally:
        builder.process_directives, builder.add_model, spawning.add_model, scenario.load_scenario = saved
        for module in patched_modules:
            module.load_scenario = uncached


def timed_build(design: str, task: str, seed: int) -> dict[str, float]:
    """Builds one trial; returns the CPU seconds of the build and of its parts."""
    from bimanual.evaluation import runner
    from bimanual.evaluation.tasks import get_task
    from bimanual.station import builder

    parts = {"spawn": 0.0, "make_station": 0.0}
    spawn_of, make_station = get_task(task).__class__.spawn, builder.make_station

    def timed(name, function):
        def wrapper(*args, **kwargs):
            start = time.process_time()
            try:
                return function(*args, **kwargs)
            finally:
                parts[name] += time.process_time() - start
        return wrapper

    get_task(task).__class__.spawn = timed("spawn", spawn_of)
    runner.make_station = timed("make_station", make_station)
    try:
        start = time.process_time()
        runner.build_trial(design, task, seed)
        total = time.process_time() - start
    finally:
        get_task(task).__class__.spawn, runner.make_station = spawn_of, make_station
    return {"total": total, **parts, "rest": total - sum(parts.values())}


def run(design: str, task: str, seeds: int, rounds: int) -> dict:
    """Builds the trials of ``seeds`` seeds per variant, the variants in turn, ``rounds`` times."""
    import trial_profile

    trial_profile._import_designs()
    first = timed_build(design, task, 0)
    builds = {v: [] for v in VARIANTS}
    for _ in range(rounds):
        for variant in VARIANTS:
            with files_variant() if variant == "files" else contextlib.nullcontext():
                builds[variant] += [timed_build(design, task, seed) for seed in range(seeds)]
    medians = {v: {k: round(statistics.median(b[k] for b in runs), 4) for k in runs[0]} for v, runs in builds.items()}
    return {"benchmark": "build_cost", "design": design, "task": task, "seeds": seeds, "rounds": rounds,
            "first_build_cpu_s": {k: round(x, 4) for k, x in first.items()},
            "median_cpu_s": medians,
            "builds_cpu_s": {v: [round(b["total"], 4) for b in runs] for v, runs in builds.items()},
            "ratio_files_over_text": round(medians["files"]["total"] / medians["text"]["total"], 2)}


def _commit() -> str | None:
    """The repository's commit, if it is a git checkout."""
    done = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True)
    return done.stdout.strip() or None


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", default="signaling")
    parser.add_argument("--task", default="handover")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    load = [os.getloadavg()[0]]
    result = run(args.design, args.task, args.seeds, args.rounds)
    load.append(os.getloadavg()[0])
    result.update(commit=_commit(), date=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                  load_average_1min=[round(x, 2) for x in load])
    emit_json(result, args.json, indent=1)
    return result


if __name__ == "__main__":
    main()

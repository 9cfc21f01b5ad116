"""Benchmark: the joint-space plans of ``single_joint`` trials, recorded and replayed with other settings.

``record`` runs trials (``run_trial``, one after the other) and keeps every plan request of the
design's scheduler: the inputs of each ``plan_swap`` and ``plan_from_exit`` call (both arms'
positions, the held objects, the planner's settings, the missed poses, the goal guesses, the
prior path), with its CPU time (``time.process_time``). ``replay`` plans each request again, once
per variant (the recorded settings with some fields replaced), and prints JSON: per variant, the
CPU time per request (median, p95, sum), how many solved and the planned durations' sum; per
request, each variant's CPU time, solved, duration and solves. The planner is deterministic for
given inputs (its goal search restarts from a generator seeded the same for every variant), so
the variants differ in their settings alone; these are the plans trials make, with the starts
and goals their picks and drop-offs lead to, which the layout's swaps of ``joint_planning.py``
do not cover.

    .venv/bin/python benchmarks/joint_replay.py record --task crossing_side_by_side --seeds 4 5 6 --out REQUESTS.pkl
    .venv/bin/python benchmarks/joint_replay.py replay REQUESTS.pkl --variants base path_cost=none \\
        "path_cost=none;empty.velocity_scale=1.0;empty.max_acceleration=4.0" [--json OUT]

A variant is ``base`` (the recorded settings) or ``;``-separated ``field=value`` replacements of
``JointSpaceParams``; a field prefixed ``empty.`` is replaced only in requests with nothing held.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses as dc
import pickle
import statistics
import time
from pathlib import Path

import numpy as np

import bimanual.designs.single_joint.scheduler as scheduler
from bimanual.evaluation.runner import run_trial
from bimanual.evaluation.store import emit_json, provenance
from bimanual.evaluation.tasks import get_task
from bimanual.planning import joint_space
from bimanual.station.scenario import load_scenario

PLANNERS = {"plan_swap": joint_space.plan_swap, "plan_from_exit": joint_space.plan_from_exit}
"""The scheduler's planning calls, by name: ``record`` wraps them, ``replay`` calls them."""


def record(task: str, seeds: list[int], out: Path) -> None:
    """Runs ``single_joint`` trials of ``task`` and writes every plan request to ``out`` (a pickle)."""
    requests = []
    for name, planner in PLANNERS.items():
        def wrapped(model, *args, _name=name, _planner=planner, **kwargs):
            started = time.process_time()
            plan = _planner(model, *args, **kwargs)
            requests.append({"planner": _name, "seed": seed, "held": dict(model.held), "kwargs": kwargs,
                             "args": [a for a in args if not isinstance(a, np.random.Generator)],
                             "cpu_s": time.process_time() - started, "solved": plan.solved})
            return plan
        setattr(scheduler, name, wrapped)
    for seed in seeds:
        result = run_trial("single_joint", task, seed, wall_time_factor=None)
        print(f"seed {seed}: success {result.success}, {len(requests)} requests so far", flush=True)
    out.write_bytes(pickle.dumps({"task": task, "seeds": seeds, "provenance": provenance(), "requests": requests}))


def parse_variant(text: str) -> tuple[dict, dict]:
    """Returns ({field: value} for every request, {field: value} for requests with nothing held)."""
    every, empty = {}, {}
    if text == "base":
        return every, empty
    fields = {f.name for f in dc.fields(joint_space.JointSpaceParams)}
    for item in text.split(";"):
        key, _, value = item.partition("=")
        target, key = (empty, key[len("empty."):]) if key.startswith("empty.") else (every, key)
        if key not in fields or not value:
            raise ValueError(f"joint_replay: variant item {item!r}: expected FIELD=VALUE, FIELD one of "
                             f"JointSpaceParams' fields")
        try:
            target[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            target[key] = value
    return every, empty


def replay_one(model: joint_space.BimanualModel, request: dict, variant: tuple[dict, dict]) -> dict:
    """Plans one recorded request with a variant's settings; returns its CPU time, solved, duration, solves."""
    args = list(request["args"])
    at = 2 if request["planner"] == "plan_swap" else 3  # where the settings sit among the arguments
    every, empty = variant
    args[at] = dc.replace(args[at], **every, **({} if request["held"] else empty))
    model.hold(request["held"])
    rng = np.random.default_rng(0)
    started = time.process_time()
    plan = PLANNERS[request["planner"]](model, *args[:at + 1], rng, *args[at + 1:], **request["kwargs"])
    path = plan.path
    return {"cpu_s": round(time.process_time() - started, 4), "solved": plan.solved,
            "duration_s": None if path is None else round(path.duration_s, 3),
            "solves": None if path is None else path.rounds}


def replay(requests_file: Path, variants: list[str]) -> dict:
    """Replays every recorded request with each variant; returns the report."""
    recorded = pickle.loads(requests_file.read_bytes())
    model = joint_space.BimanualModel(load_scenario(get_task(recorded["task"]).scenario))
    parsed = {text: parse_variant(text) for text in variants}
    rows = []
    for request in recorded["requests"]:
        row = {"seed": request["seed"], "planner": request["planner"], "holding": bool(request["held"]),
               "recorded_cpu_s": round(request["cpu_s"], 4)}
        row.update({text: replay_one(model, request, variant) for text, variant in parsed.items()})
        rows.append(row)
        print(f"{row['seed']} {row['planner']}: " + ", ".join(f"{t} {row[t]['cpu_s']:.2f} s" for t in variants), flush=True)
    summary = {}
    for text in variants:
        cpu = [row[text]["cpu_s"] for row in rows]
        summary[text] = {"cpu_s": {"median": round(statistics.median(cpu), 3), "p95": round(float(np.percentile(cpu, 95)), 3),
                                   "sum": round(sum(cpu), 2)},
                         "solved": sum(row[text]["solved"] for row in rows), "requests": len(rows),
                         "duration_s_sum": round(sum(row[text]["duration_s"] or 0.0 for row in rows), 2)}
    return {"task": recorded["task"], "seeds": recorded["seeds"], "recorded_with": recorded["provenance"],
            "provenance": provenance(), "variants": summary, "requests": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    rec = commands.add_parser("record", help="run trials and keep their plan requests")
    rec.add_argument("--task", default="crossing_side_by_side")
    rec.add_argument("--seeds", type=int, nargs="+", required=True)
    rec.add_argument("--out", type=Path, required=True)
    rep = commands.add_parser("replay", help="plan the recorded requests again with each variant")
    rep.add_argument("requests", type=Path)
    rep.add_argument("--variants", nargs="+", default=["base"])
    rep.add_argument("--json", type=Path, help="also write the report here")
    args = parser.parse_args()
    if args.command == "record":
        record(args.task, args.seeds, args.out)
    else:
        emit_json(replay(args.requests, args.variants), args.json, indent=1)


if __name__ == "__main__":
    main()

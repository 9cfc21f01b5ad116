"""Benchmark: the hand-over cost (Eq. 1) with one term dropped at a time.

Runs the ``signaling`` design on the ``handover`` task with the receiver's weights
(W1, W2, W3) at their defaults and with each weight set to zero in turn, on the same seeds
(seed S, S+1, ...: the handover task cycles through the seven objects), and prints JSON: per
variant the success rate with its Wilson interval, the failure reasons, each seed's outcome,
the seeds whose trial is the same as with all terms (the same robot behaviour: equal records but for
compute times, ``evaluation.results.comparable``) and the hand-over grasp's compute time.

    .venv/bin/python benchmarks/handover_ablation.py [--trials 14] [--seed 0] [--workers 1] [--out FILE]
        [--store DIR]

With ``--store DIR`` every trial is saved as it finishes, one trial folder per variant under DIR
(``bimanual.evaluation.store``), and trials already there are reused: the 4 x 140 trials of the full
ablation can run in several sittings.
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from bimanual.designs.signaling.design import SignalingParams
from bimanual.designs.signaling.params import HandoverParams, changed
from bimanual.evaluation.compare import provenance
from bimanual.evaluation.results import comparable
from bimanual.evaluation.runner import run_benchmark
from bimanual.evaluation.store import emit_json


def variants(defaults: tuple[float, float, float]) -> dict[str, tuple[float, float, float]]:
    """Returns {name: (W1, W2, W3)}: the defaults, then each weight dropped to zero."""
    out = {"all terms": defaults}
    for i, term in enumerate(("W1 (approach)", "W2 (normal)", "W3 (giver)")):
        weights = list(defaults)
        weights[i] = 0.0
        out[f"no {term}"] = tuple(weights)
    return out


def variant_folder(name: str) -> str:
    """Returns a variant's folder name: ``"no W1 (approach)"`` -> ``"no_W1"``."""
    return "_".join(name.split(" (")[0].split())


def run(trials: int, seed: int, workers: int, store: Path | None = None) -> dict:
    """Runs every variant on the same seeds; returns the JSON-ready summary.

    Args:
        trials: Trials per variant.
        seed: The first seed.
        workers: Trial processes.
        store: If given, each variant's trials are kept in ``store/<variant>`` and reused.
    """
    start = time.perf_counter()
    rows, reference = {}, None
    for name, weights in variants(HandoverParams().receiver.approach.grasp_weights).items():
        params = SignalingParams(arm=changed(HandoverParams(), "receiver.approach.grasp_weights", weights))
        out_dir = store / variant_folder(name) if store else None
        report = run_benchmark("signaling", "handover", trials, seed, workers, progress=None, design_params=params,
                               out_dir=out_dir)
        summary = report["summary"]
        behaviour = {r["seed"]: comparable(r) for r in report["trials"]}
        reference = reference or behaviour  # the first variant, all terms
        rows[name] = {
            "weights": list(weights),
            "successes": sum(r["success"] for r in report["trials"]),
            "trials": summary["trials"],
            "success_rate": summary["success_rate"],
            "success_ci95": summary["success_ci95"],
            "failures": summary["failures"],
            "outcomes": {str(r["seed"]): r["failure"] or "success" for r in report["trials"]},
            "same_trial_as_all_terms": sum(behaviour[s] == reference.get(s) for s in behaviour),
            "handover_grasp_s": [t for r in report["trials"] for t in r["details"].get("handover_grasp_s", [])],
        }
    return {"benchmark": "handover_ablation", "seed": seed, "trials": trials, "variants": rows,
            "wall_s": round(time.perf_counter() - start, 1), "measured": provenance()}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=14, help="trials per variant (seeds S..S+N-1)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--out", type=Path, help="also write the JSON here")
    parser.add_argument("--store", type=Path, help="keep each variant's trials here and reuse them (resumable)")
    args = parser.parse_args(argv)
    logging.getLogger("drake").setLevel(logging.ERROR)
    result = run(args.trials, args.seed, args.workers, args.store)
    emit_json(result, args.out, indent=2)
    return result


if __name__ == "__main__":
    main()

"""Sentences and tables about the committed results, rendered from ``benchmarks/results/``.

The notebooks and the README quote measured numbers (success rates, intervals, compute times).
Typed by hand, such a number goes stale when the benchmark is re-run; rendered from the committed
file, it cannot. This module loads the result files into typed summaries and formats them::

    from bimanual.course.results_text import load_benchmark, rate_text
    rate_text(load_benchmark("signaling_handover"))   # 'K/N (R%, 95% CI L-H%)'

Every loader raises :class:`ResultsError` with the file and the key when a file is missing or
does not have the expected shape.
"""

from __future__ import annotations

import json
import statistics
from dataclasses import dataclass, field
from pathlib import Path

from scipy.stats import binomtest

from bimanual.evaluation.tasks import handover_object

RESULTS_DIR = Path(__file__).resolve().parents[2] / "benchmarks" / "results"

# The README's headline table: (result file, what it measures). Seeds are read from the file.
HEADLINES: tuple[tuple[str, str], ...] = (
    ("geofenced_shared_bin_integrated", "two arms, one fence, one shared bin"),
    ("geofenced_shared_bin_integrated_fresh", "the shared bin on fresh seeds"),
    ("signaling_handover", "mid-air hand-over (Eq. 1, Algorithm 1)"),
    ("signaling_handover_heldout", "hand-over on fresh seeds"),
    ("single_crossing", "arms swap bins on jointly planned paths"),
    ("single_crossing_heldout", "crossing on fresh seeds"),
    ("single_clearance_crossing", "crossing with the clearance-point planner"),
    ("single_shared_bin_pick", "one controller on the shared bin, no dead band"),
    ("single_joint_crossing_side_by_side", "beyond the paper: both arms planned in joint space, bases side by side"),
    ("single_joint_crossing", "both arms planned in joint space, bases facing"),
)


class ResultsError(ValueError):
    """A result file is missing or lacks a key the course reads."""


@dataclass(frozen=True)
class BenchmarkSummary:
    """One benchmark run: a design on a task over consecutive seeds."""

    name: str                      # the file's stem under benchmarks/results/
    design: str
    task: str
    first_seed: int
    trials: int
    successes: int
    ci95: tuple[float, float]      # Wilson 95% interval of the success rate
    failures: dict[str, int]       # failure reason -> trials
    median_grasp_compute_s: float | None


@dataclass(frozen=True)
class AblationVariant:
    """One variant of the Eq. 1 ablation: the weights and what they did over the seeds."""

    name: str
    weights: tuple[float, float, float]
    trials: int
    successes: int
    ci95: tuple[float, float]
    failures: dict[str, int]
    median_grasp_s: float | None
    outcomes: dict[int, str] = field(default_factory=dict)  # seed -> "success" or the failure reason
    same_trials: int | None = None  # seeds whose trial did exactly what the all-terms trial did


@dataclass(frozen=True)
class PairedDifference:
    """Where a variant and the reference disagree on the seeds both ran (McNemar's exact test).

    The variants run the same seeds, so the seeds on which both succeed or both fail say nothing
    about the difference; the test asks whether the disagreeing seeds split unevenly.
    """

    seeds: int               # seeds both ran
    only_reference: int      # seeds the reference succeeds on and the variant fails
    only_variant: int        # seeds the variant succeeds on and the reference fails
    p_value: float           # two-sided exact binomial test of the split (1.0 when none disagree)


@dataclass(frozen=True)
class Ablation:
    """The Eq. 1 ablation (``benchmarks/handover_ablation.py``): every variant on the same seeds."""

    first_seed: int
    trials: int
    wall_s: float
    variants: tuple[AblationVariant, ...]


def _read(name: str, results_dir: Path | None) -> tuple[Path, dict]:
    """Reads ``<results_dir>/<name>.json``; raises ResultsError naming the file when it cannot."""
    path = (results_dir or RESULTS_DIR) / f"{name}.json"
    try:
        return path, json.loads(path.read_text())
    except FileNotFoundError:
        raise ResultsError(f"{path}: no such result file (run the benchmark that writes it)") from None
    except json.JSONDecodeError as error:
        raise ResultsError(f"{path}: not valid JSON ({error})") from None


def _get(data: dict, key: str, path: Path):
    """``data[key]``, or a ResultsError naming the file and the key."""
    if not isinstance(data, dict) or key not in data:
        raise ResultsError(f"{path}: expected a key {key!r}")
    return data[key]


def _ci(values, path: Path) -> tuple[float, float]:
    if not (isinstance(values, list) and len(values) == 2):
        raise ResultsError(f"{path}: success_ci95 must be [low, high], got {values!r}")
    return float(values[0]), float(values[1])


def load_benchmark(name: str, results_dir: Path | None = None) -> BenchmarkSummary:
    """Loads a benchmark file (``python -m bimanual benchmark --json`` or ``compare`` for one cell).

    Args:
        name: The file's stem under ``benchmarks/results/``, e.g. ``"signaling_handover"``.
        results_dir: Another folder to read from (tests).

    Returns:
        The run's summary.
    """
    path, data = _read(name, results_dir)
    summary = _get(data, "summary", path)
    trials = int(_get(summary, "trials", path))
    runs = _get(data, "trials", path)
    return BenchmarkSummary(
        name=name, design=str(_get(data, "design", path)), task=str(_get(data, "task", path)),
        first_seed=int(_get(data, "seed", path)), trials=trials,
        successes=sum(bool(_get(t, "success", path)) for t in runs),
        ci95=_ci(_get(summary, "success_ci95", path), path),
        failures={str(k): int(v) for k, v in (summary.get("failures") or {}).items()},
        median_grasp_compute_s=summary.get("median_grasp_compute_s"))


def load_ablation(results_dir: Path | None = None, name: str = "handover_ablation") -> Ablation:
    """Loads the Eq. 1 ablation; the 140-seed run, once committed under the same name, is read alike.

    Args:
        results_dir: Another folder to read from (tests).
        name: The file's stem.

    Returns:
        Every variant, in the file's order ("all terms" first).
    """
    path, data = _read(name, results_dir)
    variants = []
    for variant, row in _get(data, "variants", path).items():
        weights = tuple(float(w) for w in _get(row, "weights", path))
        if len(weights) != 3:
            raise ResultsError(f"{path}: variant {variant!r} needs 3 weights, got {weights}")
        grasp = row.get("handover_grasp_s") or []
        variants.append(AblationVariant(
            name=variant, weights=weights, trials=int(_get(row, "trials", path)),
            successes=int(_get(row, "successes", path)), ci95=_ci(_get(row, "success_ci95", path), path),
            failures={str(k): int(v) for k, v in (row.get("failures") or {}).items()},
            median_grasp_s=statistics.median(grasp) if grasp else None,
            outcomes={int(seed): str(outcome) for seed, outcome in (row.get("outcomes") or {}).items()},
            same_trials=None if row.get("same_trial_as_all_terms") is None else int(row["same_trial_as_all_terms"])))
    if not variants:
        raise ResultsError(f"{path}: 'variants' is empty")
    return Ablation(first_seed=int(_get(data, "seed", path)), trials=int(_get(data, "trials", path)),
                    wall_s=float(data.get("wall_s", 0.0)), variants=tuple(variants))


def percent(x: float) -> str:
    """A rate as a whole percentage, e.g. ``0.971 -> '97%'``."""
    return f"{100 * x:.0f}%"


def rate_text(run: BenchmarkSummary | AblationVariant) -> str:
    """``'K/N (R%, 95% CI L-H%)'``: successes, rate and Wilson interval."""
    low, high = run.ci95
    return (f"{run.successes}/{run.trials} ({percent(run.successes / run.trials)}, "
            f"95% CI {100 * low:.0f}-{100 * high:.0f}%)")


def seeds_text(first_seed: int, trials: int) -> str:
    """``'seeds 0-139'``."""
    return f"seeds {first_seed}-{first_seed + trials - 1}"


def failures_text(failures: dict[str, int]) -> str:
    """``'collision x2, unreachable x1'``, most frequent first; ``'none'`` when empty."""
    ordered = sorted(failures.items(), key=lambda kv: (-kv[1], kv[0]))
    return ", ".join(f"{reason} x{n}" for reason, n in ordered) or "none"


def headline_table(results_dir: Path | None = None) -> str:
    """The README's table of headline results, one row per entry of ``HEADLINES``, as Markdown."""
    lines = ["| design | task | what it shows | seeds | success (95% CI) |",
             "| --- | --- | --- | --- | --- |"]
    for name, what in HEADLINES:
        run = load_benchmark(name, results_dir)
        lines.append(f"| `{run.design}` | `{run.task}` | {what} | "
                     f"{seeds_text(run.first_seed, run.trials).removeprefix('seeds ')} | {rate_text(run)} |")
    return "\n".join(lines)


def intervals_overlap(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether two intervals share a point."""
    return a[0] <= b[1] and b[0] <= a[1]


def ablation_table(ablation: Ablation) -> str:
    """The ablation as a Markdown table: variant, weights, success with interval, failures, how many trials
    did exactly what the all-terms trial of their seed did (the same grasps, the same motion), grasp time."""
    lines = ["| variant | (W1, W2, W3) | success (95% CI) | failures | trials the same as all terms "
             "| hand-over grasp (median) |",
             "| --- | --- | --- | --- | --- | --- |"]
    for v in ablation.variants:
        grasp = "-" if v.median_grasp_s is None else f"{1e3 * v.median_grasp_s:.0f} ms"
        same = "-" if v.same_trials is None else f"{v.same_trials}/{v.trials}"
        lines.append(f"| {v.name} | {v.weights} | {rate_text(v)} | {failures_text(v.failures)} | {same} | {grasp} |")
    return "\n".join(lines)


def paired_difference(reference: AblationVariant, variant: AblationVariant) -> PairedDifference | None:
    """Compares two variants seed by seed; None when the file holds no per-seed outcomes.

    Args:
        reference: Usually "all terms".
        variant: The variant to compare.

    Returns:
        The disagreeing seeds each way and McNemar's exact p-value.
    """
    seeds = sorted(set(reference.outcomes) & set(variant.outcomes))
    if not seeds:
        return None
    ok_reference = [reference.outcomes[s] == "success" for s in seeds]
    ok_variant = [variant.outcomes[s] == "success" for s in seeds]
    only_reference = sum(a and not b for a, b in zip(ok_reference, ok_variant))
    only_variant = sum(b and not a for a, b in zip(ok_reference, ok_variant))
    disagree = only_reference + only_variant
    p_value = binomtest(only_variant, disagree, 0.5).pvalue if disagree else 1.0
    return PairedDifference(len(seeds), only_reference, only_variant, float(p_value))


def ablation_verdict(ablation: Ablation, alpha: float = 0.05) -> str:
    """What the ablation shows about each term, read from the data (no typed numbers).

    A variant differs from "all terms" when the two Wilson intervals do not overlap, or when the
    seeds on which they disagree split unevenly (``paired_difference``, p < ``alpha``); otherwise
    the run cannot separate the term from noise, and the sentence says so.
    """
    base, others = ablation.variants[0], ablation.variants[1:]
    parts = [f"{ablation.trials} trials per variant ({seeds_text(ablation.first_seed, ablation.trials)}); "
             f"*{base.name}*: {rate_text(base)}."]
    separated = []
    for v in others:
        paired = paired_difference(base, v)
        differs = not intervals_overlap(v.ci95, base.ci95) or (paired is not None and paired.p_value < alpha)
        separated += [v] if differs else []
        verb = "differs from" if differs else "cannot be told apart from"
        seeds = "" if paired is None else (f" (on the same seeds: {paired.only_reference} lost, "
                                           f"{paired.only_variant} won; McNemar's exact test p = {paired.p_value:.2f})")
        changed = "" if v.same_trials is None else (
            f" Its robots do something other than with *{base.name}* on {v.trials - v.same_trials} of the "
            f"{v.trials} seeds.")
        parts.append(f"*{v.name}*: {rate_text(v)}{seeds}, {verb} *{base.name}*.{changed}")
    if not separated:
        parts.append("At this many seeds no term of Eq. 1 is shown to matter for the success rate: neither "
                     "the intervals nor the seeds the variants disagree on separate them. Compare the failure "
                     "reasons, the objects and the grasp times instead, or run more seeds "
                     "(`benchmarks/handover_ablation.py --trials N`).")
    return " ".join(parts)


def ablation_by_object(ablation: Ablation) -> str:
    """The ablation per handed-over object, as a Markdown table of successes per variant.

    Returns:
        One row per object (in the order the seeds cycle through them), one column per variant;
        an empty string when the file holds no per-seed outcomes.
    """
    if not all(v.outcomes for v in ablation.variants):
        return ""
    objects = list(dict.fromkeys(handover_object(s) for s in sorted(ablation.variants[0].outcomes)))
    lines = ["| object | " + " | ".join(v.name for v in ablation.variants) + " |",
             "| --- |" + " --- |" * len(ablation.variants)]
    for name in objects:
        cells = []
        for v in ablation.variants:
            ran = [o for s, o in v.outcomes.items() if handover_object(s) == name]
            cells.append(f"{sum(o == 'success' for o in ran)}/{len(ran)}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)

"""The notebooks' own minimal controllers, run outside the notebook: what the library's version buys.

Notebooks 04, 06 and 08 each build a minimal controller for their design in cells tagged
``minimal`` that end with a ``Design`` named ``MINIMAL``. ``minimal_design`` runs those cells (and
nothing else of the notebook) and returns that design, so the very code a student reads is what
the comparison ran. ``compare_with_library`` runs it and the library's design on the same seeds,
one trial at a time, and writes both sets of results to one JSON file, which the notebook reads in
short and classroom mode::

    python -m bimanual.course.open_box notebooks/04_geofenced_controllers.ipynb geofenced shared_bin \\
        --seeds 0 1 2 --json benchmarks/results/course/04_minimal_vs_library.json
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import json
import sys
import types
from collections import Counter
from pathlib import Path

from bimanual.course.run_modes import progress
from bimanual.designs.registry import Design
from bimanual.evaluation.results import TrialResult, write_json
from bimanual.evaluation.runner import run_trial
from bimanual.evaluation.store import provenance

MINIMAL_TAG = "minimal"
"""The cell tag of a notebook's minimal controller cells."""


def minimal_cells(notebook: str | Path) -> list[str]:
    """Returns the sources of a notebook's code cells tagged ``minimal``, in order.

    Raises:
        ValueError: the file is not a notebook, or it has no such cell.
    """
    path = Path(notebook)
    try:
        cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
    except (OSError, ValueError, KeyError) as error:
        raise ValueError(f"{path}: not a readable notebook ({error})") from None
    sources = ["".join(c["source"]) for c in cells
               if c.get("cell_type") == "code" and MINIMAL_TAG in c.get("metadata", {}).get("tags", [])]
    if not sources:
        raise ValueError(f"{path}: no code cell tagged '{MINIMAL_TAG}' (the minimal controller's cells)")
    return sources


def minimal_lines(notebook: str | Path) -> int:
    """Returns how many lines a notebook's ``minimal`` cells hold in all, blank lines and docstrings included.

    Raises:
        ValueError: the file is not a notebook, or it has no such cell.
    """
    return sum(len(source.splitlines()) for source in minimal_cells(notebook))


def minimal_design(notebook: str | Path) -> Design:
    """Runs a notebook's ``minimal`` cells and returns the ``Design`` they name ``MINIMAL``.

    Raises:
        ValueError: no such cells, or they define no ``MINIMAL`` design.
    """
    module = types.ModuleType(f"bimanual_minimal_{Path(notebook).stem}")
    sys.modules[module.__name__] = module  # dataclasses look their module up there
    for source in minimal_cells(notebook):
        exec(compile(source, f"{notebook} (minimal cell)", "exec"), module.__dict__)  # the notebook's own code
    design = module.__dict__.get("MINIMAL")
    if not isinstance(design, Design):
        raise ValueError(f"{notebook}: the '{MINIMAL_TAG}' cells define no Design named MINIMAL")
    return design


@dc.dataclass(frozen=True)
class OpenBoxResults:
    """The minimal controller and the library's design on the same seeds.

    Attributes:
        task: The task.
        seeds: The seeds.
        minimal: The minimal controller's results, seed by seed.
        library: The library's results, seed by seed.
        metadata: Where and when they were measured (``store.provenance``), and the command.
    """

    task: str
    seeds: list[int]
    minimal: list[TrialResult]
    library: list[TrialResult]
    metadata: dict

    def to_json(self) -> dict:
        """Returns the JSON record."""
        return {"task": self.task, "seeds": self.seeds, "metadata": self.metadata,
                "minimal": [r.to_json() for r in self.minimal], "library": [r.to_json() for r in self.library]}

    @classmethod
    def from_json(cls, record: dict) -> "OpenBoxResults":
        """Reads the JSON record back."""
        return cls(record["task"], list(record["seeds"]), [TrialResult.from_json(r) for r in record["minimal"]],
                   [TrialResult.from_json(r) for r in record["library"]], dict(record["metadata"]))


def load(path: str | Path) -> OpenBoxResults:
    """Reads a committed comparison.

    Raises:
        ValueError: a missing or malformed file, naming it.
    """
    path = Path(path)
    try:
        return OpenBoxResults.from_json(json.loads(path.read_text()))
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ValueError(f"cannot read the minimal-vs-library results {path}: {error}") from None


def compare_with_library(minimal: Design, library: str, task: str, seeds: list[int],
                         time_limit_s: float | None = None) -> OpenBoxResults:
    """Runs the minimal design and the library's on each seed, one trial at a time, with a progress bar.

    No wall-time budget: on a busy machine a trial runs slower but is not cut short, so the
    outcomes depend on the controllers alone.
    """
    runs = [(design, seed) for seed in seeds for design in (minimal, library)]
    results: dict[str, list[TrialResult]] = {"minimal": [], "library": []}
    for design, seed in progress(runs, f"{minimal.name} and {library}"):
        key = "minimal" if design is minimal else "library"
        results[key].append(run_trial(design, task, seed, time_limit_s=time_limit_s, wall_time_factor=None))
    return OpenBoxResults(task, list(seeds), results["minimal"], results["library"], provenance())


def outcome(result: TrialResult) -> str:
    """Returns a trial's outcome in a few words: "success" or its failure reason."""
    return "success" if result.success else (result.failure or "failure")


def table(results: OpenBoxResults) -> str:
    """Returns the seed-by-seed outcomes, delivered counts, and the failure reasons counted."""
    lines = [f"{'seed':>4}  {'minimal (this notebook)':34s}  library"]
    for seed, mine, theirs in zip(results.seeds, results.minimal, results.library):
        lines.append(f"{seed:>4}  {outcome(mine) + f', {mine.objects_delivered}/{mine.objects_total}':34s}  "
                     f"{outcome(theirs)}, {theirs.objects_delivered}/{theirs.objects_total}")
    for name, rows in (("minimal", results.minimal), ("library", results.library)):
        wins = sum(r.success for r in rows)
        reasons = Counter(r.failure for r in rows if not r.success)
        why = ", ".join(f"{reason} x{n}" for reason, n in reasons.most_common()) or "none"
        lines.append(f"{name}: {wins}/{len(rows)} succeeded; failures: {why}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m bimanual.course.open_box NOTEBOOK LIBRARY_DESIGN TASK --seeds S... --json F``."""
    parser = argparse.ArgumentParser(prog="python -m bimanual.course.open_box", description=__doc__.splitlines()[0])
    parser.add_argument("notebook", type=Path)
    parser.add_argument("library", help="the library's design to compare with (e.g. geofenced)")
    parser.add_argument("task")
    parser.add_argument("--seeds", type=int, nargs="+", required=True)
    parser.add_argument("--time-limit", type=float, default=None, help="simulated seconds per trial (default: the task's)")
    parser.add_argument("--json", type=Path, required=True, help="where to write the results")
    args = parser.parse_args(argv)
    try:
        design = minimal_design(args.notebook)
        results = compare_with_library(design, args.library, args.task, args.seeds, args.time_limit)
    except ValueError as error:
        print(f"open_box: {error}", file=sys.stderr)
        return 2
    command = " ".join(["python -m bimanual.course.open_box", *map(str, argv if argv is not None else sys.argv[1:])])
    record = results.to_json()
    record["metadata"]["command"] = command
    write_json(args.json, record)
    print(table(results))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

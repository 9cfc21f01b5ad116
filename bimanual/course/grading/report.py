"""Grade reports and Gradescope's ``results.json``."""

from __future__ import annotations

import dataclasses as dc
import json
from pathlib import Path


@dc.dataclass
class TestResult:
    """One graded case (a Gradescope test)."""

    name: str
    score: float
    max_score: float
    output: str


@dc.dataclass
class GradeReport:
    """All cases of one exercise, and notes on the run (failed cells, the notebook's own claims)."""

    exercise: str
    tests: list[TestResult]
    notes: list[str] = dc.field(default_factory=list)
    title: str = ""

    @property
    def score(self) -> float:
        return float(sum(t.score for t in self.tests))

    @property
    def max_score(self) -> float:
        return float(sum(t.max_score for t in self.tests))

    def to_json(self) -> dict:
        """Gradescope's results.json: {"score", "max_score", "output", "tests": [...]}."""
        return {
            "score": self.score,
            "max_score": self.max_score,
            "output": "\n".join([f"{self.exercise}: {self.title}", *self.notes]),
            "tests": [dc.asdict(t) for t in self.tests],
        }

    def format(self) -> str:
        """One line per case and the total."""
        lines = [f"{self.exercise} ({self.title})", *[f"  note: {n}" for n in self.notes]]
        for t in self.tests:
            mark = "ok  " if t.score >= t.max_score else "FAIL"
            lines.append(f"  [{mark}] {t.name}: {t.score:g}/{t.max_score:g}  {t.output}")
        lines.append(f"  score: {self.score:g}/{self.max_score:g}")
        return "\n".join(lines)


def write_results(report: GradeReport, path: str | Path) -> Path:
    """Writes Gradescope's ``results.json``; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report.to_json(), indent=2) + "\n")
    return path

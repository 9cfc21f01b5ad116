"""Grade reports, Gradescope's ``results.json`` and the counterexamples' PNG files."""

from __future__ import annotations

import base64
import dataclasses as dc
import html
import json
import re
from pathlib import Path


@dc.dataclass
class TestResult:
    """One graded case (a Gradescope test)."""

    name: str
    score: float
    max_score: float
    output: str
    figure: bytes | None = None        # PNG of the counterexample, drawn by the scoring process

    def to_json(self) -> dict:
        """Gradescope's test entry; with a figure, its output is HTML with the PNG inline."""
        entry = {"name": self.name, "score": self.score, "max_score": self.max_score, "output": self.output}
        if self.figure is not None:
            image = base64.b64encode(self.figure).decode("ascii")
            entry["output"] = (f"<p>{html.escape(self.output)}</p>\n"
                               f'<img alt="counterexample" src="data:image/png;base64,{image}"/>')
            entry["output_format"] = "html"
        return entry

    @property
    def figure_name(self) -> str:
        """The PNG's file name: the test's number (``E1.3.png``)."""
        return re.sub(r"[^\w.-]", "_", self.name.split()[0] if self.name.split() else "test") + ".png"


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
            "tests": [t.to_json() for t in self.tests],
        }

    def format(self) -> str:
        """One line per case and the total."""
        lines = [f"{self.exercise} ({self.title})", *[f"  note: {n}" for n in self.notes]]
        for t in self.tests:
            mark = "ok  " if t.score >= t.max_score else "FAIL"
            drawn = "  [counterexample drawn]" if t.figure is not None else ""
            lines.append(f"  [{mark}] {t.name}: {t.score:g}/{t.max_score:g}  {t.output}{drawn}")
        lines.append(f"  score: {self.score:g}/{self.max_score:g}")
        return "\n".join(lines)


def write_results(report: GradeReport, path: str | Path) -> Path:
    """Writes Gradescope's ``results.json``; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report.to_json(), indent=2) + "\n")
    return path


def write_figures(report: GradeReport, folder: str | Path) -> list[Path]:
    """Writes each failed test's counterexample as ``folder/E<n>.<k>.png``; returns the paths."""
    folder = Path(folder)
    paths = []
    for test in report.tests:
        if test.figure is not None:
            path = folder / test.figure_name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(test.figure)
            paths.append(path)
    return paths

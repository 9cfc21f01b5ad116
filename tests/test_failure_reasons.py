"""Every failure reason a design's code can record is one the results accept."""

from __future__ import annotations

import re
from pathlib import Path

from bimanual.evaluation.results import FAILURES

PACKAGE = Path(__file__).resolve().parents[1] / "bimanual"
# The two ways a design records a failure: a log's fail("...") and a failure="..." field.
RECORDED = re.compile(r"""\.fail\(\s*["']([^"']+)["']\s*\)|\bfailure\s*=\s*["']([^"']+)["']""")


def recorded_reasons() -> dict[str, list[str]]:
    """Returns {reason: the files that record it} over the package's sources."""
    found: dict[str, list[str]] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        for match in RECORDED.finditer(path.read_text()):
            reason = match.group(1) or match.group(2)
            found.setdefault(reason, []).append(str(path.relative_to(PACKAGE)))
    return found


def test_the_scan_finds_the_designs_failures():
    reasons = recorded_reasons()
    assert {"no grasp found", "grasp failed", "unreachable", "planning failed"} <= set(reasons)


def test_every_recorded_failure_reason_is_known():
    unknown = {reason: files for reason, files in recorded_reasons().items() if reason not in FAILURES}
    assert not unknown, f"failure reasons not in bimanual.evaluation.results.FAILURES: {unknown}"

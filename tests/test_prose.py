"""The course's prose reads as teaching: no commit hashes, no engineering history, a fixed frame.

Every notebook's markdown and README.md are linted for commit-hash-like strings and for
post-mortems (what a seed did once, what the code used to do). Engineering history lives with
the results, in benchmarks/RESULTS.md, which is not linted. Each course notebook (``NN_*.ipynb``)
also opens with what it teaches, what it assumes and how long it takes, and ends with a summary
and a few questions.

Each pattern has cases it must catch (taken from real lab-log prose) and honest teaching text it
must leave alone, so the lint cannot pass by matching nothing.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import nbformat
import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = REPO_ROOT / "notebooks"

# 7-40 hex digits with at least one digit and one letter: what `git log --oneline` prints.
HASH = re.compile(r"(?<![0-9A-Za-z_])(?=[0-9a-f]*[0-9])(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}(?![0-9A-Za-z_])")

HISTORY = {
    "a seed's post-mortem": re.compile(
        r"\bseeds? \d+(?:\s*(?:-|–|,|and)\s*\d+)*\b[^.\n]{0,60}?\b(?:failed|fell|dropped|slipped|timed out"
        r"|broke|crashed)\b", re.I),
    "what the code used to do": re.compile(
        r"\bused to (?:be|fail|drop|take|give|pick|return|time|miss|stop|open|close|hit|need)\b", re.I),
    "before a change": re.compile(r"\bbefore (?:this|that|the|my|our) (?:change|fix|commit|refactor\w*|rewrite)\b", re.I),
    "a trace": re.compile(r"\btraced\b", re.I),
    "a change log": re.compile(r"\bBefore:|\(before[:,]|\bFix(?:es|ed)?:|\bthis session\b|\bnot re-?run\b"
                               r"|\bearlier runs?\b|\bre-?measured\b", re.I),
    "a regression": re.compile(r"\bregressed\b|\ba regression\b|\bregressions? (?:in|from|since|after)\b", re.I),
    "a commit": re.compile(r"\b(?:at|since|from|after|before) commit\b|\bcommit provenance\b", re.I),
    "set from failures": re.compile(r"\bset from failed\b|\bfound (?:on|by) failed\b|\bafter (?:a|the) failed\b", re.I),
    "a bug story": re.compile(r"\b(?:fixed|found) (?:a|the) bug\b|\bpost-?mortem\b|\bthe old code\b", re.I),
}

CAUGHT = [  # real lab-log sentences; each must be flagged
    "commit `bd2f48a`",
    "What changed since `1dd435c`, each traced to failed seeds",
    "Each limit is set from failed hand-over trials.",
    "seed 17 failed because the box turned in the grip",
    "seeds 3, 9 and 12 dropped the can",
    "The receiver used to pick the shallowest grasp.",
    "Before this change the giver stood higher.",
    "We traced it to the wrist.",
    "a regression in the hand-over rate after the planner changed",
    "the rate measured at commit abc, and since commit def",
    "(seed 256, traced; seed 179 also started inside the bin)",
    "Before: 135/140 (96%), with 131/140 on seeds 140-279",
    "(before this session's changes; not re-run)",
    "Fixes: a done arm parks alone, a delivery is looked at only once the arm has left",
    "Seeds 1, 2, 11 and 19 failed in earlier runs of this layout.",
]

LEFT_ALONE = [  # honest teaching text; none may be flagged
    "The pseudo-inverse is used to solve J v = V for the joint velocities.",
    "Seed 3 places the bottle on its side; the grasp fails when the fingers hit the bin.",
    "A grasp fails if the object falls between the grippers.",
    "Before the trial starts, the giver waits in its posture.",
    "The camera's pose is known, so each point is in the world frame.",
    "Run `git log` to see what changed.",
    "X_WG is the gripper frame in the world; colour #1f77b4.",
    "The design commits to one hand-over pose in advance.",
    "Each trial file records the commit and date it was measured at.",
    "`tools/regression.py` records seeded trials and compares two recordings.",
    "Before the giver opens, the receiver closes; re-run the comparison after the controllers change.",
    "A fixed input port holds its value in the context.",
]


def flagged(text: str) -> list[str]:
    """What in ``text`` reads as engineering history: one 'kind: match' string per hit."""
    hits = [f"commit-hash-like string: {m.group(0)}" for m in HASH.finditer(text)]
    for kind, pattern in HISTORY.items():
        hits += [f"{kind}: {m.group(0)!r}" for m in pattern.finditer(text)]
    return hits


def committed_notebooks() -> list[Path]:
    """``*.ipynb`` under notebooks/ that git tracks (a glob outside a git checkout)."""
    try:
        out = subprocess.run(["git", "ls-files", "-z", "--", "notebooks"], cwd=REPO_ROOT, check=True,
                             capture_output=True, text=True).stdout
        paths = [REPO_ROOT / p for p in out.split("\0") if p.endswith(".ipynb")]
    except (OSError, subprocess.CalledProcessError):
        paths = list(NOTEBOOKS.rglob("*.ipynb"))
    return sorted(p for p in paths if ".ipynb_checkpoints" not in p.parts and p.is_file())


def course_notebooks() -> list[Path]:
    """The numbered course notebooks, ``notebooks/NN*_*.ipynb`` (not the exercises)."""
    return [p for p in committed_notebooks() if p.parent == NOTEBOOKS and re.match(r"\d\d", p.name)]


def markdown_cells(path: Path) -> list[str]:
    return [cell.source for cell in nbformat.read(path, as_version=4).cells if cell.cell_type == "markdown"]


def _id(path: Path) -> str:
    return str(path.relative_to(REPO_ROOT))


@pytest.mark.parametrize("text", CAUGHT)
def test_the_lint_catches_lab_log_prose(text):
    assert flagged(text), f"not flagged: {text!r}"


@pytest.mark.parametrize("text", LEFT_ALONE)
def test_the_lint_leaves_teaching_text_alone(text):
    assert not flagged(text), flagged(text)


@pytest.mark.parametrize("path", committed_notebooks(), ids=_id)
def test_notebook_markdown_has_no_history(path):
    hits = [f"markdown cell {i}: {hit}" for i, source in enumerate(markdown_cells(path)) for hit in flagged(source)]
    assert not hits, f"{path.name}: engineering history belongs in benchmarks/RESULTS.md:\n  " + "\n  ".join(hits)


def test_readme_has_no_history():
    text = (REPO_ROOT / "README.md").read_text()
    hits = [f"line {n}: {hit}" for n, line in enumerate(text.splitlines(), 1) for hit in flagged(line)]
    assert not hits, "README.md: engineering history belongs in benchmarks/RESULTS.md:\n  " + "\n  ".join(hits)


@pytest.mark.parametrize("path", course_notebooks(), ids=_id)
def test_notebook_opens_with_what_it_teaches(path):
    first = markdown_cells(path)[0]
    missing = [key for key in ("**What you will learn**", "**Assumes**", "**Time**") if key not in first]
    assert not missing, f"{path.name}: the first markdown cell lacks {missing}"
    time_text = first[first.index("**Time**"):].split("\n\n", 1)[0]  # the paragraph
    assert re.search(r"\bshort\b", time_text, re.I) and re.search(r"\bfull\b", time_text, re.I), (
        f"{path.name}: **Time** gives no time for short and full mode: {time_text!r}")


@pytest.mark.parametrize("path", course_notebooks(), ids=_id)
def test_notebook_ends_with_summary_and_questions(path):
    last = markdown_cells(path)[-1]
    assert "## Summary" in last and "## Check yourself" in last, (
        f"{path.name}: the last markdown cell needs '## Summary' and '## Check yourself'")
    questions = last.split("## Check yourself", 1)[1]
    items = re.findall(r"^\s*(?:\d+\.|[*-]) ", questions, re.M)
    assert len(items) >= 2, f"{path.name}: 'Check yourself' has {len(items)} questions, expected a few"


def test_every_course_notebook_is_listed_in_the_readme():
    readme = (REPO_ROOT / "README.md").read_text()
    missing = [p.name for p in course_notebooks() if p.name not in readme]
    assert not missing, f"README.md: the notebook list lacks {missing}"


def test_the_readme_headline_table_is_rendered_from_the_committed_results():
    from bimanual.course.results_text import headline_table

    table = headline_table()
    assert table in (REPO_ROOT / "README.md").read_text(), (
        "README.md: the headline table differs from the committed results; paste the output of\n"
        "  python -c 'from bimanual.course.results_text import headline_table; print(headline_table())'")

"""Builds the course from the masters: student handouts, solutions and one Gradescope autograder per exercise.

    python course_masters/assign.py --out out/course [--handouts notebooks/exercises]

Each master ``course_masters/E<n>_*.ipynb`` is one notebook with the solution between otter-grader's
markers (``# BEGIN SOLUTION`` / ``# END SOLUTION``, ``# BEGIN SOLUTION NO PROMPT``, ``... # SOLUTION``;
otter's own ``replace_solutions`` strips them, so masters read as they do for ``otter assign``). It writes:

* ``OUT/student/E<n>_*.ipynb``: the handouts (notebooks only, outputs cleared), also into ``--handouts``;
* ``OUT/solutions/E<n>_*.ipynb``: the masters without the markers;
* ``OUT/autograder/E<n>_autograder.zip``: ``setup.sh`` (installs the ``bimanual`` wheel inside the zip and
  the package's ``data/``),
  ``run_autograder`` (grades ``/autograder/submission`` as E<n> with ``python -m bimanual_grader``, which runs
  the notebook in a separate worker process), the wheel and the grading bundle ``bimanual_grader/``.

The tests and references live only in ``bimanual_grader/`` and in the zips; never in the handouts or the wheel.
"""

from __future__ import annotations

import argparse
import copy
import json
import re
import shutil
import stat
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

MASTERS = Path(__file__).resolve().parent
ROOT = MASTERS.parent
BUNDLE = MASTERS / "bimanual_grader"

SETUP_SH = """#!/usr/bin/env bash
# Gradescope runs this once while building the autograder image (Python >= 3.12: Drake 1.58 needs it).
set -euo pipefail
cd "$(dirname "$0")"
python3 -m pip install --no-input --disable-pip-version-check ./bimanual-*.whl
# The wheel holds the package only; its models and scenarios go where it looks for them (models.DATA_DIR).
data_dir=$(cd / && python3 -c "from bimanual.station.models import DATA_DIR; print(DATA_DIR)")
mkdir -p "$data_dir"
cp -r data/. "$data_dir/"
"""

RUN_AUTOGRADER = """#!/usr/bin/env bash
# Gradescope runs this per submission. The exercise is {exercise}, whatever the notebook says about itself.
set -u
ROOT="${{AUTOGRADER_ROOT:-/autograder}}"
cd "$ROOT/source"
mkdir -p "$ROOT/results"
exec python3 -m bimanual_grader --exercise {exercise} --submission "$ROOT/submission" \\
    --metadata "$ROOT/submission_metadata.json" --json "$ROOT/results/results.json" --forget-bundle \\
    --worker-user auto
"""

MARKER = re.compile(r"\s*# (BEGIN|END) SOLUTION( NO PROMPT)?\s*$")
LINE_MARKER = re.compile(r"\s*# SOLUTION( NO PROMPT)?\s*$")


def masters() -> list[Path]:
    """The master notebooks, E1 first."""
    found = sorted(MASTERS.glob("E*.ipynb"), key=lambda p: int(re.match(r"E(\d+)", p.name).group(1)))
    if not found:
        raise SystemExit(f"error: no master notebooks E<n>_*.ipynb in {MASTERS}")
    return found


def handout_source(source: str) -> str:
    """A code cell as students get it: otter-grader's solution replacement."""
    from otter.assign.solutions import replace_solutions

    return "\n".join(replace_solutions(source.split("\n"), "python"))


def solution_source(source: str) -> str:
    """A code cell of the solution: the markers removed, the code kept."""
    lines = [line for line in source.split("\n") if not MARKER.fullmatch(line)]
    return "\n".join(LINE_MARKER.sub("", line) for line in lines)


def _split(source: str) -> list[str]:
    lines = source.split("\n")
    return [line + "\n" for line in lines[:-1]] + ([lines[-1]] if lines[-1] else [])


def convert(master: dict, to_source, exercise: str) -> dict:
    """The master with each code cell passed through ``to_source`` and no outputs."""
    nb = copy.deepcopy(master)
    for cell in nb["cells"]:
        if cell["cell_type"] != "code":
            continue
        cell["source"] = _split(to_source("".join(cell["source"])))
        cell["outputs"], cell["execution_count"] = [], None
    nb["metadata"]["bimanual"] = {"exercise": exercise}
    return nb


def write_notebook(nb: dict, path: Path) -> None:
    """Writes a notebook as the repository keeps them (indent 1, UTF-8, trailing newline)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(nb, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")


def build_wheel(out: Path) -> Path:
    """Builds the ``bimanual`` wheel offline from a copy of the package (no build/ left in the tree)."""
    with tempfile.TemporaryDirectory() as tmp:
        source = Path(tmp) / "source"
        shutil.copytree(ROOT / "bimanual", source / "bimanual", ignore=shutil.ignore_patterns("__pycache__"))
        shutil.copy(ROOT / "pyproject.toml", source)
        out.mkdir(parents=True, exist_ok=True)
        subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                        "--disable-pip-version-check", "-w", str(out), str(source)], check=True, cwd=tmp)
    (wheel,) = sorted(out.glob("bimanual-*.whl"))
    return wheel


def _add(archive: zipfile.ZipFile, name: str, data: bytes, executable: bool = False) -> None:
    info = zipfile.ZipInfo(name, date_time=(2026, 1, 1, 0, 0, 0))
    info.external_attr = ((0o755 if executable else 0o644) | stat.S_IFREG) << 16
    info.compress_type = zipfile.ZIP_DEFLATED
    archive.writestr(info, data)


def build_zip(exercise: str, wheel: Path, path: Path) -> Path:
    """One exercise's Gradescope autograder zip."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w") as archive:
        _add(archive, "setup.sh", SETUP_SH.encode(), executable=True)
        _add(archive, "run_autograder", RUN_AUTOGRADER.format(exercise=exercise).encode(), executable=True)
        _add(archive, wheel.name, wheel.read_bytes())
        for file in sorted(BUNDLE.rglob("*.py")):
            _add(archive, f"bimanual_grader/{file.relative_to(BUNDLE).as_posix()}", file.read_bytes())
        for file in sorted(p for p in (ROOT / "data").rglob("*") if p.is_file()):
            _add(archive, file.relative_to(ROOT).as_posix(), file.read_bytes())
    return path


def build(out: Path, handouts: Path | None = None, wheel: Path | None = None) -> dict[str, list[Path]]:
    """Writes the handouts, solutions and autograder zips; returns the paths by kind."""
    built: dict[str, list[Path]] = {"student": [], "solutions": [], "autograder": []}
    wheel = wheel or build_wheel(out / "wheel")
    for master_path in masters():
        exercise = re.match(r"(E\d+)", master_path.name).group(1)
        master = json.loads(master_path.read_text(encoding="utf-8"))
        handout = convert(master, handout_source, exercise)
        for folder in [out / "student", *([handouts] if handouts else [])]:
            write_notebook(handout, folder / master_path.name)
        built["student"].append(out / "student" / master_path.name)
        write_notebook(convert(master, solution_source, exercise), out / "solutions" / master_path.name)
        built["solutions"].append(out / "solutions" / master_path.name)
        built["autograder"].append(build_zip(exercise, wheel, out / "autograder" / f"{exercise}_autograder.zip"))
    return built


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "course", help="where to write (default out/course)")
    parser.add_argument("--handouts", type=Path, help="also write the handouts here (e.g. notebooks/exercises)")
    parser.add_argument("--wheel", type=Path, help="a built bimanual wheel to put in the zips (default: build one)")
    args = parser.parse_args(argv)
    for kind, paths in build(args.out, args.handouts, args.wheel).items():
        print(f"{kind}: {', '.join(str(p) for p in paths)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

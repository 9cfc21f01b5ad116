"""A folder of finished trials: one checked JSON file per trial, written atomically, under a lock.

``compare`` and ``benchmark --out`` keep their trials here, so a sweep that is interrupted, or
in which one trial raises, keeps every trial that finished and resumes from them::

    DIR/.lock                                  held (flock) while a run writes into DIR
    DIR/trials/<design>__<task>__<seed>.json   {"time_limit_s", "measured", "trial"}

A trial file is checked when read: the stored keys and their types, the trial record
(``TrialResult.from_json``), and that the record names the design, task and seed of its file
name. A bad file is named with what is wrong and how to run the trial again.
"""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import importlib.metadata
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Iterator

from bimanual import __version__
from bimanual.evaluation.results import TrialResult

TRIALS_DIR = "trials"
LOCK_FILE = ".lock"
MEASURED_KEYS = {"bimanual_version": str, "drake_version": str, "python_version": str,
                 "git_commit": (str, type(None)), "git_dirty": (bool, type(None)), "measured_at": str}
"""The ``provenance()`` keys every trial file stores under "measured", with their JSON types."""


def check_out_dir(out_dir: str | Path, option: str = "--out") -> Path:
    """Returns the output folder, created if missing, after checking that files can be written in it.

    Args:
        out_dir: The folder.
        option: The command-line option to name in errors.

    Raises:
        ValueError: the path is a file, or the folder cannot be created or written.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"{option} '{out_dir}' is a file; expected a folder (created if missing)")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ValueError(f"{option} '{out_dir}': cannot create the folder ({error.strerror})") from None
    problem = _cannot_write_in(out_dir)
    if problem:
        raise ValueError(f"{option} '{out_dir}': cannot write in the folder ({problem})")
    return out_dir


def _cannot_write_in(folder: Path) -> str | None:
    """Returns why no file can be created in ``folder`` (a real probe, right for root too), or None."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            return None
    except OSError as error:
        return error.strerror or str(error)


def check_out_file(path: str | Path, option: str) -> Path:
    """Checks, before any work, that a file can be written at ``path`` (its folder is created).

    Args:
        path: The file to be written later.
        option: The command-line option to name in errors (``--json``).

    Raises:
        ValueError: the path is a folder, or its folder cannot be created or written.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{option} '{path}' is a folder; expected a file name")
    parent = path.parent
    if parent.exists() and not parent.is_dir():
        raise ValueError(f"{option} '{path}': '{parent}' is a file, not a folder")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ValueError(f"{option} '{path}': cannot create the folder '{parent}' ({error.strerror})") from None
    problem = _cannot_write_in(parent)
    if problem:
        raise ValueError(f"{option} '{path}': cannot write in the folder '{parent}' ({problem})")
    if path.exists():
        try:
            with open(path, "a"):
                pass
        except OSError as error:
            raise ValueError(f"{option} '{path}': the file cannot be written ({error.strerror})") from None
    return path


@contextlib.contextmanager
def locked(out_dir: Path) -> Iterator[Path]:
    """Holds ``DIR/.lock`` while the block runs, so that two runs never write into one folder.

    The lock is an ``flock``: the system releases it when the process ends, even when killed.

    Raises:
        ValueError: another process holds the folder.
    """
    path = Path(out_dir) / LOCK_FILE
    with open(path, "a+") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            raise ValueError(f"'{out_dir}' is in use by another run ({holder}, lock {path}); wait for it to "
                             "finish or use another folder") from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()}\n")
        handle.flush()
        try:
            yield path
        finally:
            handle.seek(0)
            handle.truncate()
            fcntl.flock(handle, fcntl.LOCK_UN)


def trial_path(out_dir: Path, design: str, task: str, seed: int) -> Path:
    """Returns the file of one finished trial: ``DIR/trials/<design>__<task>__<seed>.json``."""
    return Path(out_dir) / TRIALS_DIR / f"{design}__{task}__{seed}.json"


def _check_stored(stored: object, path: Path) -> None:
    """Checks a trial file's keys and types and that its record agrees with its name.

    Raises:
        ValueError: naming the file and what is wrong.
    """
    if not isinstance(stored, dict) or set(stored) != {"time_limit_s", "measured", "trial"}:
        keys = sorted(stored) if isinstance(stored, dict) else type(stored).__name__
        raise ValueError(f"{path}: expected a JSON object with keys measured, time_limit_s, trial; got {keys}")
    limit = stored["time_limit_s"]
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, (int, float)) or not limit > 0):
        raise ValueError(f"{path}: key 'time_limit_s': expected null or a number > 0, got {json.dumps(limit)}")
    measured = stored["measured"]
    if not isinstance(measured, dict):
        raise ValueError(f"{path}: key 'measured': expected an object, got {type(measured).__name__}")
    for key, kinds in MEASURED_KEYS.items():
        if key not in measured:
            raise ValueError(f"{path}: key 'measured.{key}' is missing")
        if not isinstance(measured[key], kinds) or (kinds is str and not measured[key]):
            raise ValueError(f"{path}: key 'measured.{key}': unexpected {json.dumps(measured[key])[:60]}")
    try:
        datetime.datetime.fromisoformat(measured["measured_at"])
    except ValueError:
        raise ValueError(f"{path}: key 'measured.measured_at': expected an ISO date, "
                         f"got {measured['measured_at']!r}") from None
    record = TrialResult.from_json(stored["trial"], where=f"{path}: key 'trial'")
    named = f"{record.design}__{record.task}__{record.seed}.json"
    if path.name != named:
        raise ValueError(f"{path}: its record is trial {named} (design {record.design}, task {record.task}, "
                         f"seed {record.seed}), not the one its file name says")


def load_trial(path: Path, time_limit_s: float | None) -> dict:
    """Reads and checks a finished trial's file; it must have been run with the same time limit.

    Args:
        path: A file written by ``save_trial``.
        time_limit_s: The time limit of this run (None: the task's own).

    Returns:
        {"time_limit_s", "measured": ``provenance()`` of the run that measured it, "trial": the
        trial's JSON record (``TrialResult.to_json``)}.

    Raises:
        ValueError: an unreadable or malformed file, or one of another time limit.
    """
    try:
        stored = json.loads(path.read_text())
        _check_stored(stored, path)
    except (OSError, ValueError) as error:
        text = str(error) if str(error).startswith(str(path)) else f"{path}: {error}"
        raise ValueError(f"bad finished trial: {text}; delete the file to run the trial again") from None
    if stored["time_limit_s"] != time_limit_s:
        raise ValueError(
            f"{path} was run with time limit {stored['time_limit_s']}, this run asks for {time_limit_s}; "
            "use the same --time-limit or another folder")
    return stored


def save_trial(path: Path, record: dict, time_limit_s: float | None, measured: dict) -> Path:
    """Writes a finished trial atomically (a temporary file renamed), so an interrupt leaves no half file.

    Args:
        path: The trial's file (``trial_path``).
        record: The trial's JSON record.
        time_limit_s: The time limit it ran with.
        measured: ``provenance()`` of the run that measured it (version, commit, date).

    Returns:
        The path.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_suffix(".tmp")
    stored = {"time_limit_s": time_limit_s, "measured": measured, "trial": record}
    try:
        temporary.write_text(json.dumps(stored, indent=2) + "\n")
        temporary.replace(path)
    finally:
        temporary.unlink(missing_ok=True)
    return path


def provenance() -> dict:
    """Returns what trials run now are measured with: package and Drake versions, git commit, date."""
    root = Path(__file__).resolve().parents[2]

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    status = git("status", "--porcelain", "--", "bimanual", "data")
    return {
        "bimanual_version": __version__,
        "drake_version": importlib.metadata.version("drake"),
        "python_version": sys.version.split()[0],
        "git_commit": git("rev-parse", "HEAD"),
        "git_dirty": None if status is None else bool(status),  # uncommitted changes to bimanual/ or data/
        "measured_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def measured_range(stored: list[dict]) -> dict:
    """Returns when and with which commits the trials were measured (a resumed comparison may span several).

    Args:
        stored: Finished trials' files (``load_trial``).

    Returns:
        {"first", "last": ISO dates or None, "git_commits": sorted distinct commits,
        "git_dirty": whether any trial ran with uncommitted changes}.
    """
    dates = sorted(s["measured"]["measured_at"] for s in stored)
    return {
        "first": dates[0] if dates else None,
        "last": dates[-1] if dates else None,
        "git_commits": sorted({s["measured"]["git_commit"] or "unknown" for s in stored}),
        "git_dirty": any(bool(s["measured"]["git_dirty"]) for s in stored),
    }


def emit_json(result: object, path: str | Path | None = None, indent: int = 1) -> str:
    """Prints a benchmark's result as JSON and, given a path, writes it there too (its folder made).

    Args:
        result: Anything ``json.dumps`` takes.
        path: Where to write it (None: print only).
        indent: The JSON's indent.

    Returns:
        The JSON text.
    """
    text = json.dumps(result, indent=indent)
    print(text)
    if path is not None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text + "\n", encoding="utf-8")
    return text

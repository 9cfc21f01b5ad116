"""The scoring process: runs a notebook in a worker, grades the answers with the bundle's cases.

``grade_notebook(path, exercise, bundle)`` never executes the student's code itself. It reads the
notebook as data, starts a worker (``sandbox.Worker``) that runs the cells, then runs the exercise's
cases from the instructor's grading bundle. A case asks the worker for values or calls
(``Submission.value`` / ``Submission.call``), gets plain data back and compares it with references it
computes itself. The exercise is the one the caller names; the notebook's own claim is only noted.

A cell that raises anything is a failed cell and the next cells run. A cell that ends the worker
(``os._exit``, a signal, a limit) or passes the time left is failed too: the worker is started again
without it. A call that kills the worker or passes its case's time limit fails that case; the next
case gets a fresh worker.
"""

from __future__ import annotations

import dataclasses as dc
import hashlib
import importlib
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

import bimanual.course.grading.wire as wire
from bimanual.course.grading.figures import Plot, render
from bimanual.course.grading.notebook import Forbidden, Notebook, NotebookError, forbidden_uses, notebook_uses
from bimanual.course.grading.report import GradeReport, TestResult
from bimanual.course.grading.sandbox import (
    CellOutcome,
    Limits,
    Worker,
    WorkerBroken,
    WorkerGone,
    WorkerTimeout,
    become_subreaper,
    descendants,
    kill_new_descendants,
)

BUNDLE_MODULE = "bimanual_grader"
BUNDLE_ENV = "BIMANUAL_GRADER"
"""The grading bundle's package name, and the variable naming the folder that holds it."""

MAX_RESTARTS = 6


class GradingError(Exception):
    """The notebook cannot be graded at all (missing, unreadable, unknown exercise, no bundle)."""


class Failed(AssertionError):
    """A case's property does not hold; the message says what is wrong, the figure (a
    ``figures.Plot``, or None) draws the counterexample."""

    def __init__(self, message: str, figure: Plot | None = None):
        super().__init__(message)
        self.figure = figure


class StudentError(Exception):
    """The student's code raised, returned something that is not plain data, or ended its process."""


class CaseTimeout(Exception):
    """A call ran past its case's time limit."""


@dc.dataclass(frozen=True)
class Case:
    """One graded property: ``check(submission)`` returns a message (or a fraction of the weight and a
    message, for partial credit), or raises ``Failed``."""

    name: str
    weight: float
    check: Callable[[Submission], str | tuple[float, str]]
    time_limit_s: float = 20.0


class Submission:
    """The scoring side of a notebook: its code as data, and its running worker behind a wall."""

    def __init__(self, notebook: Notebook, seed: int, limits: Limits, workdir: Path, env: dict[str, str]):
        self.notebook, self.seed, self.limits = notebook, seed, limits
        self._workdir, self._env = workdir, env
        self._worker: Worker | None = None
        self.cell_errors: dict[int, str] = {}
        self._skip: set[int] = set()
        self._restarts = 0
        self.deadline = float("inf")
        become_subreaper()
        self._before = descendants()

    def rng(self, stream: int) -> np.random.Generator:
        """A generator for one stream of test inputs, seeded by this student's seed."""
        return np.random.default_rng([self.seed, stream])

    def value(self, name: str) -> Any:
        """The notebook's variable ``name`` as plain data; StudentError if it is missing or not plain."""
        return self._request("get", name, (), {})

    def call(self, name: str, *args: Any, **kwargs: Any) -> Any:
        """Calls the notebook's function with plain (or ``wire.Tagged``) arguments; returns plain data."""
        return self._request("call", name, args, kwargs)

    def forbid(self, function: str, forbidden: Forbidden, what: str) -> None:
        """Fails unless ``function`` is the student's own code (see ``notebook.forbidden_uses``)."""
        uses = forbidden_uses(self.notebook, function, forbidden)
        if uses:
            raise Failed(f"{'; '.join(uses)}: {what} is what this part asks you to write (0 for this part)")

    def forbid_anywhere(self, forbidden: Forbidden, what: str) -> None:
        """Fails if the notebook imports or names a banned routine anywhere."""
        uses = notebook_uses(self.notebook, forbidden)
        if uses:
            raise Failed(f"the notebook {', '.join(uses)}: {what} (0 for this part)")

    def _request(self, op: str, name: str, args: tuple, kwargs: dict) -> Any:
        timeout = min(self.deadline - time.monotonic(), 600.0)
        if timeout <= 0:
            raise CaseTimeout("the case's time is up")
        worker = self._running()
        try:
            status, value = worker.request(op, name, args, kwargs, timeout_s=timeout)
        except WorkerTimeout:
            self._worker = None
            raise CaseTimeout(f"`{name}` did not return in time; the notebook's processes were killed") from None
        except WorkerGone as error:
            self._worker = None
            raise StudentError(f"the notebook's process {error} while running `{name}`") from None
        except wire.WireError as error:
            self.close()
            raise StudentError(f"`{name}`: {error}") from None
        if status == "error":
            raise StudentError(value)
        return value

    def _running(self) -> Worker:
        """The worker, started (again) with every cell that has not ended or stalled a worker."""
        while self._worker is None:
            if self._restarts > MAX_RESTARTS:
                raise StudentError("the notebook's process kept ending; no more attempts")
            self._restarts += 1
            try:
                self._worker = self._start()
            except WorkerBroken as error:
                raise GradingError(str(error)) from None
        return self._worker

    def _start(self) -> Worker | None:
        shutil.rmtree(self._workdir, ignore_errors=True)
        self._workdir.mkdir(parents=True)
        shutil.copystat(self._workdir.parent, self._workdir)
        owner = self._workdir.parent.stat()
        os.chown(self._workdir, owner.st_uid, owner.st_gid)
        worker = Worker(self._workdir, self.limits, self._env)
        cells = [c for c in self.notebook.cells if c[0] not in self._skip]
        try:
            outcomes = worker.start(cells, time.monotonic() + self.limits.notebook_s)
        except WorkerBroken:
            worker.kill()
            raise
        except (WorkerGone, WorkerTimeout) as error:
            outcomes: list[CellOutcome] = error.outcomes
            self._record(outcomes)
            stuck = next((index for index, _ in cells if index not in {o.index for o in outcomes}), None)
            if stuck is not None:
                reason = "ran past the notebook's time" if isinstance(error, WorkerTimeout) else f"ended it: {error}"
                self.cell_errors[stuck] = f"code cell {stuck} {reason}; skipped"
                self._skip.add(stuck)
            worker.kill()
            return None
        self._record(outcomes)
        return worker

    def _record(self, outcomes: list[CellOutcome]) -> None:
        for outcome in outcomes:
            if not outcome.ok and outcome.index not in self.cell_errors:
                self.cell_errors[outcome.index] = f"code cell {outcome.index} raised {outcome.error}"

    def start(self) -> None:
        """Runs the cells now (so that cell errors are known even if no case asks for anything)."""
        try:
            self._running()
        except StudentError:
            pass

    def close(self) -> None:
        """Kills the worker's process group and any process it left behind."""
        if self._worker is not None:
            self._worker.kill()
            self._worker = None
        kill_new_descendants(self._before)


def run_case(case: Case, submission: Submission) -> TestResult:
    """Runs one case: full weight if it passes, 0 otherwise (the message says why)."""
    start = time.monotonic()
    submission.deadline = start + case.time_limit_s
    figure = None
    try:
        message = case.check(submission)
        fraction, message = message if isinstance(message, tuple) else (1.0, message)
        score, output = case.weight * min(max(float(fraction), 0.0), 1.0), message or "passed"
    except AssertionError as error:
        score, output = 0.0, f"failed: {error}"
        figure, output = counterexample(getattr(error, "figure", None), output)
    except CaseTimeout as error:
        score, output = 0.0, f"timed out after {case.time_limit_s:g} s: {error}"
    except StudentError as error:
        score, output = 0.0, f"error: {error}"
    except Exception as error:  # a wrong value (a string where a number belongs, ...) fails the case
        score, output = 0.0, f"error while checking your answer: {type(error).__name__}: {error}"
    finally:
        submission.deadline = float("inf")
    return TestResult(case.name, score, case.weight, f"{output} ({time.monotonic() - start:.2f} s)", figure)


def counterexample(plot: Plot | None, output: str) -> tuple[bytes | None, str]:
    """The PNG of a failed case's counterexample (None without one), and the output, which says so
    when the drawing itself fails (the score stands)."""
    if plot is None:
        return None, output
    try:
        return render(plot), output
    except Exception as error:  # a drawing that fails loses the picture, not the case's message
        return None, f"{output} [no figure: {type(error).__name__}: {error}]"


def load_bundle(bundle: str | Path | None = None) -> ModuleType:
    """The instructor's grading bundle: the one already loaded, else the package ``bimanual_grader`` in
    the folder ``bundle`` (or ``$BIMANUAL_GRADER``), else an importable one.

    Raises:
        GradingError: no bundle there.
    """
    if BUNDLE_MODULE in sys.modules:
        return sys.modules[BUNDLE_MODULE]
    folder = bundle or os.environ.get(BUNDLE_ENV)
    if folder:
        folder = Path(folder).resolve()
        parent = folder.parent if folder.name == BUNDLE_MODULE else folder
        if not (parent / BUNDLE_MODULE / "__init__.py").is_file():
            raise GradingError(f"{folder}: no grading bundle there (expected the folder holding {BUNDLE_MODULE}/)")
        if str(parent) not in sys.path:
            sys.path.insert(0, str(parent))
    try:
        return importlib.import_module(BUNDLE_MODULE)
    except ModuleNotFoundError as error:
        if error.name != BUNDLE_MODULE:
            raise
        raise GradingError("grading needs the instructor's bundle (course_masters/ in the repository, or the "
                           f"autograder zip's source folder): pass --bundle FOLDER or set {BUNDLE_ENV}") from None


def student_seed(student: str, exercise: str) -> int:
    """A seed of a student's own test inputs (stable, different between students and exercises)."""
    return int.from_bytes(hashlib.sha256(f"{exercise}:{student}".encode()).digest()[:8], "little")


def worker_env(root: Path, user: str | None = None) -> dict[str, str]:
    """The worker's environment: short runs, headless plots, caches and home inside ``root`` (owned by
    ``user`` when the worker runs as that user)."""
    cache = os.environ.get("XDG_CACHE_HOME") if user is None else None
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(root / "home"), "MPLBACKEND": "Agg",
           "MPLCONFIGDIR": str(root / "mpl"), "BIMANUAL_SHORT": "1", "LANG": "C.UTF-8",
           "XDG_CACHE_HOME": cache or str(root / "cache")}
    for folder in ("home", "mpl", "cache", "work"):
        (root / folder).mkdir(parents=True, exist_ok=True)
    if user is not None:
        import pwd

        account = pwd.getpwnam(user)
        for path in [root, *root.rglob("*")]:
            os.chown(path, account.pw_uid, account.pw_gid)
    return env


def grade_notebook(path: str | Path, exercise: str, *, bundle: str | Path | None = None, student: str | None = None,
                   timeout_s: float = 300.0, limits: Limits | None = None) -> GradeReport:
    """Grades a notebook as ``exercise`` with the bundle's cases (see the module docstring).

    Args:
        path: The submitted notebook.
        exercise: E1, E2, ... (the notebook's own metadata does not change it).
        bundle: Folder holding ``bimanual_grader/`` (else ``$BIMANUAL_GRADER`` or an installed one).
        student: Who submitted it; seeds the test inputs (default: the notebook's file name).
        timeout_s: Time for all of the notebook's cells.
        limits: Memory and output caps (``sandbox.Limits``).

    Raises:
        GradingError: no bundle, an unknown exercise, a missing or unreadable notebook.
    """
    grader = load_bundle(bundle)
    exercise = str(exercise).upper()
    if exercise not in grader.EXERCISES:
        raise GradingError(f"unknown exercise {exercise!r}; the bundle grades {', '.join(grader.EXERCISES)}")
    try:
        notebook = Notebook.read(path)
    except NotebookError as error:
        raise GradingError(str(error)) from None
    notes = []
    if notebook.claimed_exercise not in (None, exercise):
        notes.append(f"the notebook's metadata names {notebook.claimed_exercise}; graded as {exercise}")
    seed = student_seed(student or notebook.path.stem, exercise)
    limits = dc.replace(limits or Limits(), notebook_s=float(timeout_s))
    with tempfile.TemporaryDirectory(prefix="bimanual-grade-") as tmp:
        submission = Submission(notebook, seed, limits, Path(tmp) / "work", worker_env(Path(tmp), limits.user))
        try:
            submission.start()
            tests = [run_case(case, submission) for case in grader.cases(exercise)]
        finally:
            submission.close()
    notes += [submission.cell_errors[k] for k in sorted(submission.cell_errors)]
    return GradeReport(exercise, tests, notes, title=grader.EXERCISES[exercise])

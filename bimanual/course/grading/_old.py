"""Autograder of the exercise notebooks ``notebooks/exercises/E1..E5``.

Each exercise has a few weighted cases; each case reads the student's variables from a
namespace (the notebook's globals) and grades *properties*, never exact arrays:

* E1 ``grasp_in_own_half`` agrees with the reference on random and near-fence gripper poses;
* E2 ``GIVER_ROWS`` and ``RECEIVER_ROWS`` are the signaling controller's own transition tables
  (``reference_rows``: (mode, event, next mode)), in priority order along scripted runs, and
  ``IN_POSITION_MODES``/``GRASPED_MODES`` are the modes in which it raises its two signals;
* E3 ``handover_cost`` (Eq. 1) has the reference's values and ranks random candidates alike;
* E4 ``solve_step`` returns a feasible pair (1e-6) whose cost is within 1e-6 (relative) of
  ``bimanual.planning.qcqp.solve_step_exact``'s global optimum;
* E5 ``choose_design`` follows the paper's rules and ``table`` has one row per task.

How a notebook is executed (``grade_notebook``): a fresh ``python -m bimanual.course.grading``
subprocess (``BIMANUAL_SHORT=1``, ``MPLBACKEND=Agg``, cwd the notebook's folder) reads the
notebook with nbformat, drops IPython magics (lines starting with ``%`` or ``!``) and the
self-check cell (any cell calling ``self_check(``), ``exec``s the code cells in order in one
namespace (a cell that raises is reported and the next cells still run), grades that namespace
with a time limit per case (SIGALRM) and prints the report as JSON. The parent kills it after
``timeout_s``. ``self_check(exercise, globals())`` grades an in-memory namespace instead (the
notebooks' last cell). Reports serialise to Gradescope's ``results.json``.

    report = grade_notebook("notebooks/exercises/E3_handover_cost.ipynb")
    write_results(report, "results.json")
"""

from __future__ import annotations

import contextlib
import dataclasses as dc
import io
import itertools
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

EXERCISE_TITLES = {
    "E1": "geofence test of a grasp",
    "E2": "GIVER/RECEIVER transition tables",
    "E3": "hand-over cost (Eq. 1)",
    "E4": "QCQP step (Eq. 2) with MathematicalProgram",
    "E5": "choosing a design",
}
DESIGN_NAMES = ("single", "signaling", "geofenced")


class GradingError(Exception):
    """The notebook cannot be graded at all (missing, unreadable, unknown exercise, crash)."""


# ---------------------------------------------------------------------------------------------
# Reports


@dc.dataclass
class TestResult:
    """One graded case (a Gradescope test)."""

    name: str
    score: float
    max_score: float
    output: str


@dc.dataclass
class GradeReport:
    """All cases of one exercise."""

    exercise: str
    tests: list[TestResult]
    notes: list[str] = dc.field(default_factory=list)

    @property
    def score(self) -> float:
        return float(sum(t.score for t in self.tests))

    @property
    def max_score(self) -> float:
        return float(sum(t.max_score for t in self.tests))

    def to_json(self) -> dict:
        """Gradescope's results.json: {"score", "max_score", "tests": [...], "output"}."""
        return {
            "score": self.score,
            "max_score": self.max_score,
            "output": "\n".join([f"{self.exercise}: {EXERCISE_TITLES.get(self.exercise, '')}", *self.notes]),
            "tests": [dc.asdict(t) for t in self.tests],
        }

    @classmethod
    def from_json(cls, exercise: str, data: dict) -> GradeReport:
        notes = data.get("output", "").splitlines()[1:]
        return cls(exercise, [TestResult(**t) for t in data["tests"]], notes)

    def format(self) -> str:
        """One line per case and the total."""
        lines = [f"{self.exercise} ({EXERCISE_TITLES.get(self.exercise, '')})", *[f"  note: {n}" for n in self.notes]]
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


# ---------------------------------------------------------------------------------------------
# Cases


@dc.dataclass(frozen=True)
class Case:
    """One graded property: ``check(namespace)`` returns a message, or raises AssertionError."""

    name: str
    weight: float
    check: Callable[[dict], str]
    time_limit_s: float = 10.0


class CaseTimeout(Exception):
    """A case ran past its time limit."""


@contextlib.contextmanager
def _time_limit(seconds: float) -> Iterator[None]:
    """Raises CaseTimeout after ``seconds`` (main thread only; elsewhere no limit)."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "setitimer"):
        yield
        return

    def _raise(signum, frame):
        raise CaseTimeout(f"took longer than {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, _raise)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _function(ns: dict, name: str) -> Callable:
    """The student's function, or AssertionError when it is missing."""
    f = ns.get(name)
    assert callable(f), f"`{name}` is not defined (or not a function)"
    return f


def _not_none(value, what: str):
    assert value is not None, f"{what} returned None: the TODO is not done yet"
    return value


def run_case(case: Case, ns: dict) -> TestResult:
    """Runs one case: full weight if it passes, 0 otherwise (the message says why)."""
    start = time.perf_counter()
    try:
        with _time_limit(case.time_limit_s), contextlib.redirect_stdout(io.StringIO()):
            message = case.check(ns)
        score, output = case.weight, message or "passed"
    except AssertionError as error:
        score, output = 0.0, f"failed: {error}"
    except CaseTimeout as error:
        score, output = 0.0, f"timed out: {error}"
    except NotImplementedError:
        score, output = 0.0, "failed: NotImplementedError (the TODO is not done yet)"
    except Exception as error:  # a student's bug is a failed case, not a crashed grader
        score, output = 0.0, f"error: {type(error).__name__}: {error}"
    return TestResult(case.name, score, case.weight, f"{output} ({time.perf_counter() - start:.2f} s)")


def grade_namespace(exercise: str, ns: dict) -> GradeReport:
    """Grades the variables of an exercise's notebook (a dict such as ``globals()``)."""
    return GradeReport(exercise, [run_case(case, ns) for case in cases(exercise)])


def self_check(exercise: str, ns: dict) -> GradeReport:
    """Grades a notebook's own ``globals()`` and prints the score (the notebooks' last cell)."""
    report = grade_namespace(exercise, ns)
    print(report.format())
    return report


def cases(exercise: str) -> list[Case]:
    """The cases of an exercise; ValueError for an unknown one."""
    if exercise not in CASES:
        raise ValueError(f"unknown exercise '{exercise}'; known: {', '.join(CASES)}")
    return CASES[exercise]()


# ---------------------------------------------------------------------------------------------
# E1: the geofence test of a grasp


def gripper_corners(X_WG) -> np.ndarray:
    """All corners of the (fully open) WSG model's boxes posed at X_WG, shape (8 B, 3)."""
    from bimanual.skills.grasping import gripper_boxes

    signs = np.array(list(itertools.product([-0.5, 0.5], repeat=3)))
    corners = [box.X_WB.multiply((signs * box.size).T).T for box in gripper_boxes(X_WG)]
    return np.vstack(corners)


def reference_grasp_in_own_half(X_WG, p_WB_own, p_WB_other, band: float) -> bool:
    """E1's reference: the frame's origin and every gripper-box corner beyond the band."""
    from bimanual.planning.geofence import geofence_between, in_own_half

    plane = geofence_between(p_WB_own, p_WB_other)
    points = np.vstack([X_WG.translation(), gripper_corners(X_WG)])
    return bool(np.all(in_own_half(plane, points, band)))


def _random_grasps(rng: np.random.Generator, count: int, spread: float) -> list[tuple]:
    """Random (X_WG, p_WB_own, p_WB_other, band): bases ~0.6 m apart, frames within ``spread``
    of the fence's midpoint, random orientations."""
    from pydrake.math import RigidTransform, RotationMatrix
    from scipy.spatial.transform import Rotation

    out = []
    for _ in range(count):
        angle = rng.uniform(0, 2 * np.pi)
        axis = np.array([np.cos(angle), np.sin(angle), 0.0])
        center = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), 0.0])
        half = rng.uniform(0.25, 0.45)
        own, other = center + half * axis, center - half * axis
        own[2], other[2] = rng.uniform(0, 0.1, 2)
        across = np.array([-axis[1], axis[0], 0.0])
        p = center + rng.uniform(-spread, spread) * axis + rng.uniform(-0.3, 0.3) * across + [0, 0, rng.uniform(0.1, 0.5)]
        R = RotationMatrix(Rotation.random(random_state=rng).as_matrix())
        out.append((RigidTransform(R, p), own, other, float(rng.uniform(0.0, 0.12))))
    return out


def _agree_e1(ns: dict, samples: list[tuple]) -> str:
    f = _function(ns, "grasp_in_own_half")
    wrong = 0
    for X, own, other, band in samples:
        answer = _not_none(f(X, own, other, band), "grasp_in_own_half")
        assert isinstance(answer, (bool, np.bool_)), f"expected a bool, got {type(answer).__name__}"
        wrong += bool(answer) != reference_grasp_in_own_half(X, own, other, band)
    assert wrong == 0, f"disagrees with the reference on {wrong} of {len(samples)} poses"
    positives = sum(reference_grasp_in_own_half(*s) for s in samples)
    return f"agrees on {len(samples)} poses ({positives} inside)"


def _e1_cases() -> list[Case]:
    from pydrake.math import RigidTransform, RotationMatrix

    def obvious(ns: dict) -> str:
        f = _function(ns, "grasp_in_own_half")
        own, other = np.array([0.0, 0.4, 0.0]), np.array([0.0, -0.4, 0.0])
        X_in, X_out = RigidTransform([0.5, 0.3, 0.3]), RigidTransform([0.5, -0.3, 0.3])
        assert _not_none(f(X_in, own, other, 0.05), "grasp_in_own_half") is not None
        assert bool(f(X_in, own, other, 0.05)), "a gripper 0.3 m into its own half counts as outside"
        assert not bool(f(X_out, own, other, 0.05)), "a gripper in the other arm's half counts as inside"
        assert not bool(f(X_in, other, own, 0.05)), "swapping the bases must swap the halves"
        return "own half yes, other half no, bases swapped"

    def fingers(ns: dict) -> str:
        f = _function(ns, "grasp_in_own_half")
        own, other = np.array([0.0, 0.4, 0.0]), np.array([0.0, -0.4, 0.0])
        # approach G_y toward the fence (-y): the frame is 6 cm inside, the fingertips beyond it
        R = RotationMatrix(np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]]))
        X = RigidTransform(R, [0.5, 0.06, 0.3])
        assert reference_grasp_in_own_half(X, own, other, 0.02) is False
        assert not _not_none(f(X, own, other, 0.02), "grasp_in_own_half"), (
            "the frame is inside but the fingers reach past the fence: check every box corner"
        )
        X_band = RigidTransform([0.5, 0.03, 0.3])  # frame itself within the band of 0.1
        assert not f(X_band, own, other, 0.1), "a frame inside the tolerance band counts as outside"
        return "fingertips across the fence, frame inside the band"

    return [
        Case("E1.1 own half, other half, swapped bases", 1, obvious),
        Case("E1.2 the boxes' corners and the band count", 2, fingers),
        Case("E1.3 agrees with the reference on random poses", 3,
             lambda ns: _agree_e1(ns, _random_grasps(np.random.default_rng(11), 150, 0.6))),
        Case("E1.4 agrees near the fence", 2,
             lambda ns: _agree_e1(ns, _random_grasps(np.random.default_rng(12), 150, 0.15))),
    ]


# ---------------------------------------------------------------------------------------------
# E2: the GIVER/RECEIVER transition tables

E2_ROLES = ("GIVER", "RECEIVER")
E2_NAMES = {"GIVER": "GIVER_ROWS", "RECEIVER": "RECEIVER_ROWS"}
E2_FIRST_MODES = {"GIVER": "settle", "RECEIVER": "start"}  # where each role's machine starts


def reference_rows(role: str) -> list[tuple[str, str, str]]:
    """The controller's own table of a role as (mode, event, next mode) strings, in priority order:
    the mode's value, the row's label, the target's value (``bimanual.designs.signaling``)."""
    from bimanual.designs.signaling.giver import GIVER_TABLE
    from bimanual.designs.signaling.receiver import RECEIVER_TABLE

    table = GIVER_TABLE if role == "GIVER" else RECEIVER_TABLE
    return [(row.source.value, row.label, row.target.value) for row in table]


def reference_channel() -> dict[str, set[str]]:
    """The modes in which the controller raises each signal: {"in_position": {...}, "grasped": {...}}."""
    from bimanual.designs.signaling.channel import RAISED_IN

    return {signal: {mode.value for mode in modes} for signal, modes in RAISED_IN.items()}


def walk(rows: list[tuple[str, str, str]], start: str, script: list[set[str]]) -> list[str]:
    """Follows a table along a script: at each step, the first row out of the current mode whose
    event is among the step's events; returns the mode after each step."""
    mode, modes = start, []
    for events in script:
        mode = next((target for source, event, target in rows if source == mode and event in events), mode)
        modes.append(mode)
    return modes


def _student_rows(ns: dict, role: str) -> list[tuple[str, str, str]]:
    name = E2_NAMES[role]
    rows = ns.get(name)
    assert rows is not None, f"`{name}` is not defined"
    assert len(rows) > 0, f"`{name}` is empty: the TODO is not done yet"
    out = []
    for row in rows:
        assert isinstance(row, (tuple, list)) and len(row) == 3, f"{name}: expected (mode, event, next mode), got {row!r}"
        out.append(tuple(str(x) for x in row))
    return out


def _same_rows(ns: dict, role: str) -> str:
    got, want = _student_rows(ns, role), reference_rows(role)
    missing = [r for r in want if r not in got]
    extra = [r for r in got if r not in want]
    assert not missing and not extra, (
        f"{len(missing)} rows missing, e.g. {missing[:2]}; {len(extra)} not in the controller's table, e.g. {extra[:2]}")
    return f"all {len(want)} rows of the controller's {role} table"


def _channel(ns: dict) -> str:
    want = reference_channel()
    for signal, name in (("in_position", "IN_POSITION_MODES"), ("grasped", "GRASPED_MODES")):
        got = ns.get(name)
        assert got is not None, f"`{name}` is not defined"
        got = {str(m) for m in got}
        assert got, f"`{name}` is empty: the TODO is not done yet"
        assert got == want[signal], f"{signal} is up in {sorted(want[signal])}, you have {sorted(got)}"
    return "in_position and grasped are up in the right modes"


# Scripts: the events that hold at each step. Several at once test the rows' priority where the
# controller's guards can hold together (the first row out of a mode wins).
_E2_SCRIPTS = {
    "GIVER": [
        ("a hand-over, then the way back as RECEIVER", [
            {"objects settled"}, {"grasp found"}, {"holds"}, {"arrived, holds"}, {"peer_grasped", "timeout"},
            {"backed off: now RECEIVER"}, {"at the waiting pose"}, {"peer_in_position, grasp found"},
            {"at the grasp pose"}, {"firm grasp", "loose grip"}, {"peer_in_position = 0"}, {"above its bin"},
            {"dropped: now GIVER", "dropped, last transfer"}]),
        ("its last transfer", [
            {"objects settled"}, {"grasp found"}, {"holds"}, {"arrived, holds"}, {"peer_grasped"},
            {"backed off: now RECEIVER", "backed off, last transfer"}]),
        ("a grasp on nothing, then one too many", [
            {"objects settled"}, {"grasp found"}, {"closed on nothing"}, {"recovered"}, {"grasp found"},
            {"closed on nothing", "closed on nothing, attempts used up"}]),
        ("no grasped signal", [
            {"objects settled"}, {"grasp found"}, {"holds"}, {"arrived, holds"}, {"timeout"}, {"put back in its bin"}]),
        ("the object slips out", [{"objects settled"}, {"grasp found"}, {"holds"}, {"slipped out", "arrived, holds"}]),
        ("no grasp in its bin", [{"objects settled"}, {"searches used up"}]),
    ],
    "RECEIVER": [
        ("a hand-over, then the way back as GIVER", [
            {"objects settled"}, {"at the waiting pose"}, {"peer_in_position, grasp found"},
            {"at the grasp pose"}, {"firm grasp"}, {"peer_in_position = 0"}, {"above its bin"},
            {"dropped: now GIVER"}, {"objects settled"}, {"grasp found"}, {"holds"}]),
        ("a miss and a loose grip, then one too many", [
            {"objects settled"}, {"at the waiting pose"}, {"peer_in_position, grasp found"},
            {"missed the grasp pose"}, {"backed off, re-perceiving"}, {"peer_in_position, grasp found"},
            {"at the grasp pose"}, {"loose grip"}, {"backed off, re-perceiving"},
            {"peer_in_position, grasp found"}, {"at the grasp pose"}, {"loose grip", "loose, attempts used up"}]),
        ("a last miss", [
            {"objects settled"}, {"at the waiting pose"}, {"peer_in_position, grasp found"},
            {"missed the grasp pose", "missed, attempts used up"}]),
        ("no in_position signal", [{"objects settled"}, {"at the waiting pose"}, {"timeout"}]),
        ("no grasp in the zone", [{"objects settled"}, {"at the waiting pose"}, {"searches used up"}]),
        ("the giver never backs off", [
            {"objects settled"}, {"at the waiting pose"}, {"peer_in_position, grasp found"},
            {"at the grasp pose"}, {"firm grasp"}, {"timeout"}]),
        ("the object is lost while the giver backs off", [
            {"objects settled"}, {"at the waiting pose"}, {"peer_in_position, grasp found"},
            {"at the grasp pose"}, {"firm grasp"}, {"lost the object", "peer_in_position = 0"}]),
        ("not above its bin", [
            {"objects settled"}, {"at the waiting pose"}, {"peer_in_position, grasp found"},
            {"at the grasp pose"}, {"firm grasp"}, {"peer_in_position = 0"}, {"not above its bin"}]),
    ],
}


def _scripted(ns: dict) -> str:
    rows = {role: _student_rows(ns, role) for role in E2_ROLES}
    count = 0
    for role, other in (("GIVER", "RECEIVER"), ("RECEIVER", "GIVER")):
        ours, theirs = rows[role] + rows[other], reference_rows(role) + reference_rows(other)
        for what, script in _E2_SCRIPTS[role]:
            start = E2_FIRST_MODES[role]
            got, want = walk(ours, start, script), walk(theirs, start, script)
            step = next((k for k, (g, w) in enumerate(zip(got, want)) if g != w), None)
            assert step is None, (f"{role}, {what}: at step {step} ({sorted(script[step])}) your table goes to "
                                  f"'{got[step]}', the controller's to '{want[step]}'")
            count += 1
    return f"{count} scripted runs follow the controller's modes"


def _e2_cases() -> list[Case]:
    return [
        Case("E2.1 the GIVER's rows", 3, lambda ns: _same_rows(ns, "GIVER")),
        Case("E2.2 the RECEIVER's rows", 3, lambda ns: _same_rows(ns, "RECEIVER")),
        Case("E2.3 the channel's two signals", 1, _channel),
        Case("E2.4 scripted runs, rows in priority order", 3, _scripted),
    ]


# ---------------------------------------------------------------------------------------------
# E3: the hand-over cost


def reference_handover_cost(R_WG, n_W, R_WG_giver, w1, w2, w3, approach_W=(1.0, 0.0, 0.0)) -> np.ndarray:
    """E3's reference: Eq. 1 via ``bimanual.skills.handover_grasp.cost_terms``."""
    from bimanual.skills.handover_grasp import cost_terms

    return cost_terms(np.asarray(R_WG, float), np.asarray(n_W, float), np.asarray(R_WG_giver, float), approach_W) @ [
        -w1, -w2, w3]


def _random_candidates(rng: np.random.Generator, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from scipy.spatial.transform import Rotation

    R = Rotation.random(count, random_state=rng).as_matrix()
    n = rng.normal(size=(count, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return R, n, Rotation.random(random_state=rng).as_matrix()


def _cost(ns: dict, *args, **kwargs) -> np.ndarray:
    out = _not_none(_function(ns, "handover_cost")(*args, **kwargs), "handover_cost")
    return np.asarray(out, dtype=float)


def _e3_shape(ns: dict) -> str:
    rng = np.random.default_rng(31)
    for count in (1, 7):
        R, n, Rg = _random_candidates(rng, count)
        c = _cost(ns, R, n, Rg, 1.0, 1.0, 2.0)
        assert c.shape == (count,), f"for {count} candidates expected shape ({count},), got {c.shape}"
        assert np.all(np.isfinite(c)), "costs must be finite"
    R, n, Rg = _random_candidates(rng, 100_000)
    start = time.perf_counter()
    c = _cost(ns, R, n, Rg, 1.0, 1.0, 2.0)
    seconds = time.perf_counter() - start
    assert c.shape == (100_000,), f"expected shape (100000,), got {c.shape}"
    assert seconds < 2.0, f"100000 candidates took {seconds:.1f} s: vectorise (no Python loop)"
    return f"shape (K,), 100000 candidates in {seconds:.3f} s"


def _e3_values(ns: dict) -> str:
    rng = np.random.default_rng(32)
    R, n, Rg = _random_candidates(rng, 200)
    c, ref = _cost(ns, R, n, Rg, 1.0, 1.0, 2.0), reference_handover_cost(R, n, Rg, 1.0, 1.0, 2.0)
    err = float(np.max(np.abs(c - ref)))
    assert err < 1e-8, f"costs differ from Eq. 1 by up to {err:.3g}"
    return f"max error {err:.1e}"


def _kendall(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.stats import kendalltau

    return float(kendalltau(a, b).statistic)


def _e3_ranking(ns: dict) -> str:
    rng = np.random.default_rng(33)
    taus = []
    for _ in range(5):
        R, n, Rg = _random_candidates(rng, 300)
        w = rng.uniform(0.1, 3.0, 3)
        c, ref = _cost(ns, R, n, Rg, *w), reference_handover_cost(R, n, Rg, *w)
        taus.append(_kendall(c, ref))
        assert int(np.argmin(c)) == int(np.argmin(ref)), f"with weights {np.round(w, 2)} a different candidate is cheapest"
    assert min(taus) > 0.999, f"ranks differ from the reference (Kendall tau {min(taus):.3f})"
    return f"same ranking on 5 random batches (Kendall tau >= {min(taus):.4f})"


def _e3_terms(ns: dict) -> str:
    rng = np.random.default_rng(34)
    R, n, Rg = _random_candidates(rng, 300)
    for w, what in (((1, 0, 0), "approach"), ((0, 1, 0), "normal"), ((0, 0, 1), "giver")):
        tau = _kendall(_cost(ns, R, n, Rg, *w), reference_handover_cost(R, n, Rg, *w))
        assert tau > 0.999, f"the {what} term alone (weights {w}) ranks differently (Kendall tau {tau:.3f}): check its sign"
    a = np.array([0.0, 1.0, 0.0])
    tau = _kendall(_cost(ns, R, n, Rg, 1, 0, 0, approach_W=a), reference_handover_cost(R, n, Rg, 1, 0, 0, a))
    assert tau > 0.999, f"with approach_W = {a} the ranking differs (Kendall tau {tau:.3f})"
    return "each term's sign, and approach_W"


def _e3_cases() -> list[Case]:
    return [
        Case("E3.1 vectorised, shape (K,)", 1, _e3_shape),
        Case("E3.2 values of Eq. 1", 2, _e3_values),
        Case("E3.3 ranks random candidates like the reference", 3, _e3_ranking),
        Case("E3.4 each term and approach_W", 2, _e3_terms),
    ]


# ---------------------------------------------------------------------------------------------
# E4: the QCQP step


def _steps(kind: str, count: int, seed: int) -> list[tuple]:
    """Instances (s1, e1, s2, e2, d, fence) on which the repository's MathematicalProgram
    solver (``solve_step_program``) reaches the exact global optimum."""
    from bimanual.planning.qcqp import Geofence, solve_step_exact, solve_step_program

    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        s1, e1 = rng.uniform(-0.4, 0.4, (2, 3)) + [0, 0.25, 0]
        s2, e2 = rng.uniform(-0.4, 0.4, (2, 3)) - [0, 0.25, 0]
        fence = Geofence([0.0, 1.0, 0.0], 0.0, 0.02) if kind == "fence" else None
        if fence is not None:
            s1[1], e1[1], s2[1], e2[1] = abs(s1[1]) + 0.05, abs(e1[1]) + 0.05, -abs(s2[1]) - 0.05, -abs(e2[1]) - 0.05
        gap = np.linalg.norm(0.5 * (s1 + e1 - s2 - e2))
        d = gap * (0.5 if kind == "inactive" else rng.uniform(1.3, 2.5))
        exact, program = solve_step_exact(s1, e1, s2, e2, d, fence), solve_step_program(s1, e1, s2, e2, d, fence)
        if exact.feasible and program.feasible and abs(program.cost - exact.cost) <= 1e-8 * max(1.0, exact.cost):
            out.append((s1, e1, s2, e2, float(d), fence))
    return out


def check_step_answer(answer, s1, e1, s2, e2, d, fence, tol: float = 1e-6) -> str:
    """Asserts that (p1, p2) is feasible within ``tol`` and within ``tol`` (relative) of the
    global optimum cost; returns a message."""
    from bimanual.planning.qcqp import constraint_violations, solve_step_exact, step_cost

    answer = _not_none(answer, "solve_step")
    assert len(answer) == 2, f"expected (p1, p2), got {answer!r}"
    p1, p2 = (np.asarray(p, dtype=float).reshape(3) for p in answer)
    assert np.all(np.isfinite(p1)) and np.all(np.isfinite(p2)), "p1, p2 must be finite"
    violations = constraint_violations(p1, p2, s1, e1, s2, e2, d, fence)
    worst = max(violations, key=violations.get)
    assert violations[worst] <= tol, f"violates constraint '{worst}' by {violations[worst]:.2e}"
    cost, best = step_cost(p1, p2, s1, e1, s2, e2), solve_step_exact(s1, e1, s2, e2, d, fence).cost
    assert abs(cost - best) <= tol * max(abs(best), 1e-3), f"cost {cost:.8f} but the optimum is {best:.8f}"
    return f"feasible, cost {cost:.6f} = optimum"


def _e4_check(ns: dict, kind: str, count: int, seed: int) -> str:
    f = _function(ns, "solve_step")
    for k, (s1, e1, s2, e2, d, fence) in enumerate(_steps(kind, count, seed)):
        try:
            check_step_answer(f(s1.copy(), e1.copy(), s2.copy(), e2.copy(), d, fence), s1, e1, s2, e2, d, fence)
        except AssertionError as error:
            raise AssertionError(f"instance {k} (d = {d:.3f}, fence {fence is not None}): {error}") from None
    return f"{count} instances feasible and optimal"


def _e4_cases() -> list[Case]:
    return [
        Case("E4.1 distance inactive: the midpoints", 1, lambda ns: _e4_check(ns, "inactive", 2, 41)),
        Case("E4.2 distance active", 3, lambda ns: _e4_check(ns, "active", 4, 42), 20.0),
        Case("E4.3 with a geofence", 3, lambda ns: _e4_check(ns, "fence", 4, 43), 20.0),
    ]


# ---------------------------------------------------------------------------------------------
# E5: choosing a design


def task_properties(task: dict, d: float = 0.2) -> dict[str, bool]:
    """The properties of a sketched task that decide the design (E5's helper).

    Args:
        task: {"name", "bases": {"left": p, "right": p}, "band": m, "moves": [{"arm": "left" |
            "right" | "either", "start": p, "goal": p}, ...]}: each move carries one object;
            a named arm must carry it itself, "either" lets the arms share the work.
        d: Minimum gripper distance for the QCQP check (m).

    Returns:
        {"paths_cross": a named arm must reach into the other arm's half (or the band);
         "handoff": an "either" object starts in one half and ends in the other;
         "fenced_step_feasible": one QCQP step (Eq. 2 with the geofence) is feasible for each
         pair of simultaneous left/right moves (``bimanual.planning.qcqp.solve_step_exact``)}.
    """
    from bimanual.planning.geofence import geofence_between, in_own_half
    from bimanual.planning.qcqp import Geofence, solve_step_exact

    left, right = (np.asarray(task["bases"][k], float) for k in ("left", "right"))
    band = float(task.get("band", 0.0))
    plane = geofence_between(left, right)
    halves = {"left": plane, "right": plane.flipped()}
    owner = lambda p: next((a for a, h in halves.items() if in_own_half(h, p, band)), None)  # noqa: E731
    paths_cross = handoff = False
    for move in task["moves"]:
        points = np.array([move["start"], move["goal"]], float)
        if move["arm"] in halves:
            paths_cross |= not bool(np.all(in_own_half(halves[move["arm"]], points, band)))
        else:
            ends = {owner(points[0]), owner(points[1])}
            handoff |= ends == {"left", "right"}
    lefts = [m for m in task["moves"] if m["arm"] == "left"]
    rights = [m for m in task["moves"] if m["arm"] == "right"]
    fence = Geofence.of(plane, 0.5 * band)
    feasible = all(
        solve_step_exact(a["start"], a["goal"], b["start"], b["goal"], d, fence).feasible for a, b in zip(lefts, rights)
    )
    return {"paths_cross": bool(paths_cross), "handoff": bool(handoff), "fenced_step_feasible": bool(feasible)}


def reference_choose_design(props: dict) -> str:
    """E5's reference: crossing paths need one controller; a hand-off only needs two signals;
    independent halves need nothing shared."""
    if props["paths_cross"]:
        return "single"
    return "signaling" if props["handoff"] else "geofenced"


def _all_props() -> list[dict]:
    return [
        {"paths_cross": a, "handoff": b, "fenced_step_feasible": c}
        for a, b, c in itertools.product([False, True], repeat=3)
    ]


def _choose(ns: dict, props: dict) -> str:
    return _not_none(_function(ns, "choose_design")(dict(props)), "choose_design")


def _e5_rule(ns: dict, which: str) -> str:
    for props in _all_props():
        got, want = _choose(ns, props), reference_choose_design(props)
        if which == "names":
            assert got in DESIGN_NAMES, f"{props}: '{got}' is not one of {DESIGN_NAMES}"
        elif which == reference_choose_design(props):
            assert got == want, f"{props}: got '{got}', expected '{want}'"
    return {"names": "always a design name", "single": "single whenever the paths cross",
            "signaling": "signaling for a hand-off only", "geofenced": "geofenced for independent halves"}[which]


def _e5_table(ns: dict) -> str:
    tasks, table = ns.get("tasks"), ns.get("table")
    assert isinstance(tasks, list) and tasks, "`tasks` (the list of sketched tasks) is missing"
    assert table is not None, "`table` is None: the TODO is not done yet"
    rows = table.to_dict("records") if hasattr(table, "to_dict") else list(table)
    by_name = {str(row["task"]): row for row in rows}
    for task in tasks:
        assert task["name"] in by_name, f"no row for task '{task['name']}'"
        want = reference_choose_design(task_properties(task))
        got = by_name[task["name"]]["design"]
        assert got == want, f"task '{task['name']}': the table says '{got}', its properties call for '{want}'"
    return f"{len(tasks)} rows match their tasks' properties"


def _e5_my_task(ns: dict) -> str:
    task = _not_none(ns.get("my_task"), "my_task")
    assert isinstance(task, dict) and {"name", "bases", "moves"} <= set(task), "my_task needs name, bases, moves"
    given = {t["name"] for t in ns.get("given_tasks", [])}
    assert task["name"] not in given, f"my_task must be a new scenario, not '{task['name']}'"
    assert len(task["moves"]) >= 1, "my_task has no moves"
    props = task_properties(task)
    tasks = ns.get("tasks") or []
    assert any(t is task or t.get("name") == task["name"] for t in tasks), "add my_task to `tasks`"
    return f"'{task['name']}': {props} -> {reference_choose_design(props)}"


def _e5_cases() -> list[Case]:
    return [
        Case("E5.1 returns a design name", 1, lambda ns: _e5_rule(ns, "names")),
        Case("E5.2 single when paths cross", 2, lambda ns: _e5_rule(ns, "single")),
        Case("E5.3 signaling when only a hand-off is needed", 2, lambda ns: _e5_rule(ns, "signaling")),
        Case("E5.4 geofenced when the halves are independent", 2, lambda ns: _e5_rule(ns, "geofenced")),
        Case("E5.5 a new scenario", 1, _e5_my_task),
        Case("E5.6 the comparison table", 2, _e5_table),
    ]


CASES: dict[str, Callable[[], list[Case]]] = {
    "E1": _e1_cases, "E2": _e2_cases, "E3": _e3_cases, "E4": _e4_cases, "E5": _e5_cases,
}


# ---------------------------------------------------------------------------------------------
# Notebooks


def notebook_exercise(path: str | Path) -> str:
    """The exercise of a notebook: its metadata ``bimanual.exercise``, else its file name (E3_...)."""
    import nbformat

    path = Path(path)
    if not path.is_file():
        raise GradingError(f"no such notebook: {path}")
    try:
        nb = nbformat.read(path, as_version=4)
    except Exception as error:
        raise GradingError(f"cannot read {path} as a notebook: {error}") from None
    exercise = nb.metadata.get("bimanual", {}).get("exercise")
    if exercise is None:
        match = re.match(r"(E\d+)", path.name, re.IGNORECASE)
        exercise = match.group(1).upper() if match else None
    if exercise not in CASES:
        raise GradingError(
            f"{path.name}: unknown exercise {exercise!r} (name the file E1_...ipynb .. E5_...ipynb "
            f"or set metadata bimanual.exercise); known: {', '.join(CASES)}"
        )
    return exercise


def notebook_code(path: str | Path) -> list[str]:
    """The notebook's code cells, without IPython magics and without the self-check cell."""
    import nbformat

    nb = nbformat.read(Path(path), as_version=4)
    sources = []
    for cell in nb.cells:
        if cell.cell_type != "code" or "self_check(" in cell.source:
            continue
        lines = [line for line in cell.source.splitlines() if not line.lstrip().startswith(("%", "!"))]
        sources.append("\n".join(lines))
    return sources


def exec_notebook(path: str | Path) -> tuple[dict, list[str]]:
    """Runs the notebook's code cells in one fresh namespace; returns it and the cells' errors."""
    ns: dict = {"__name__": "__main__"}
    errors = []
    for k, source in enumerate(notebook_code(path)):
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                exec(compile(source, f"<{Path(path).name} cell {k}>", "exec"), ns)
        except Exception as error:
            last = traceback.format_exception_only(type(error), error)[-1].strip()
            errors.append(f"code cell {k} raised {last}")
    return ns, errors


def grade_notebook(path: str | Path, timeout_s: float = 300.0) -> GradeReport:
    """Executes a notebook in a fresh subprocess and grades it (see the module docstring).

    Raises:
        GradingError: missing or unreadable notebook, unknown exercise, or the run crashed or
        timed out as a whole.
    """
    path = Path(path).resolve()
    exercise = notebook_exercise(path)
    env = dict(os.environ, BIMANUAL_SHORT="1", MPLBACKEND="Agg")
    try:
        run = subprocess.run(
            [sys.executable, "-m", "bimanual.course.grading", str(path)],
            cwd=path.parent, env=env, capture_output=True, text=True, timeout=timeout_s,
        )
    except subprocess.TimeoutExpired:
        raise GradingError(f"{path.name}: did not finish within {timeout_s:g} s") from None
    lines = run.stdout.strip().splitlines()
    if run.returncode != 0 or not lines:
        raise GradingError(f"{path.name}: the grading run crashed (exit {run.returncode}):\n{run.stderr[-2000:]}")
    return GradeReport.from_json(exercise, json.loads(lines[-1]))


def _worker(path: str) -> int:
    """The subprocess of ``grade_notebook``: run the cells, grade, print the report's JSON."""
    sys.path.insert(0, os.getcwd())
    exercise = notebook_exercise(path)
    ns, errors = exec_notebook(path)
    report = grade_namespace(exercise, ns)
    report.notes.extend(errors)
    sys.stdout.write("\n" + json.dumps(report.to_json()) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(_worker(sys.argv[1]))

"""How long the notebooks run: short (the tests), classroom (the default) or full mode.

``BIMANUAL_SHORT=1`` (set by the tests) asks for the short mode: seconds per cell, trials cut
short. Otherwise ``BIMANUAL_MODE`` chooses: ``classroom`` (the default, a few minutes per
notebook: one full trial where a notebook shows one, committed results for the benchmarks) or
``full`` (the notebook's own benchmarks too, tens of minutes). A long cell says how long it will
take before it starts (``announce``) and shows a tqdm progress bar over its trials (``progress``).

Typical notebook use::

    MODE = run_mode()
    seeds = by_mode(short=[], classroom=[0], full=[0, 1, 2, 3])
    announce("the minimal controller on its seeds", trials=len(seeds), sim_s=60.0)
    results = [run_trial(design, "shared_bin", seed) for seed in progress(seeds, "trials")]
"""

from __future__ import annotations

import dataclasses as dc
import os
import sys
import threading
import time
from enum import Enum
from typing import Iterable, Iterator, TypeVar

from tqdm.auto import tqdm

from bimanual.station.visualization import SHORT_MODE_ENV, is_short_mode

MODE_ENV = "BIMANUAL_MODE"
WALL_S_PER_SIM_S = 2.0
"""Wall-clock seconds one simulated second of a trial takes here (1-1.5 s on an idle 2-core
machine, 2-3 s on a busy one), for the estimates ``announce`` prints."""
SETUP_S_PER_TRIAL = 10.0
"""Wall-clock seconds a trial spends before its simulation starts (station, perception, first grasp search)."""

T = TypeVar("T")


class RunMode(Enum):
    """How much a notebook runs."""

    SHORT = "short"
    CLASSROOM = "classroom"
    FULL = "full"


def run_mode() -> RunMode:
    """Returns the run mode: short if ``BIMANUAL_SHORT`` is set, else ``BIMANUAL_MODE`` (default classroom).

    Raises:
        ValueError: ``BIMANUAL_MODE`` (or ``BIMANUAL_SHORT``) holds another value, naming it.
    """
    if is_short_mode():
        return RunMode.SHORT
    raw = os.environ.get(MODE_ENV, "")
    value = raw.strip().lower() or RunMode.CLASSROOM.value
    try:
        return RunMode(value)
    except ValueError:
        raise ValueError(f"environment variable {MODE_ENV}={raw!r}: expected one of "
                         f"{', '.join(m.value for m in RunMode)} (or unset: classroom)") from None


def by_mode(short: T, classroom: T, full: T, mode: RunMode | None = None) -> T:
    """Returns the value for the run mode (``run_mode()`` unless given)."""
    mode = mode or run_mode()
    return {RunMode.SHORT: short, RunMode.CLASSROOM: classroom, RunMode.FULL: full}[mode]


@dc.dataclass(frozen=True)
class Estimate:
    """How long a cell's trials will take.

    Attributes:
        trials: How many trials.
        sim_s: Simulated seconds each, at most.
        wall_s: The wall-clock estimate (s), from ``WALL_S_PER_SIM_S`` and ``SETUP_S_PER_TRIAL``.
    """

    trials: int
    sim_s: float
    wall_s: float

    def text(self) -> str:
        """Returns the estimate as one phrase, e.g. "3 trials of up to 60 s simulated: about 7 min"."""
        if self.trials == 0:
            return "no trials"
        minutes = self.wall_s / 60.0
        took = f"about {minutes:.0f} min" if minutes >= 1.5 else f"about {max(self.wall_s, 1.0):.0f} s"
        plural = "s" if self.trials != 1 else ""
        return f"{self.trials} trial{plural} of up to {self.sim_s:g} s simulated: {took}"


def estimate(trials: int, sim_s: float) -> Estimate:
    """Returns the wall-clock estimate of ``trials`` trials of up to ``sim_s`` simulated seconds each.

    Raises:
        ValueError: a negative trial count or a simulated time that is not > 0.
    """
    if trials < 0 or not sim_s > 0:
        raise ValueError(f"expected trials >= 0 and sim_s > 0, got trials={trials}, sim_s={sim_s}")
    return Estimate(trials, sim_s, trials * (SETUP_S_PER_TRIAL + WALL_S_PER_SIM_S * sim_s))


def announce(what: str, trials: int, sim_s: float, mode: RunMode | None = None) -> Estimate:
    """Prints what a cell is about to run and how long it will take, before it starts.

    Args:
        what: What runs, e.g. "the minimal controller on seeds 0-2".
        trials: How many trials.
        sim_s: Simulated seconds per trial, at most.
        mode: The run mode (default ``run_mode()``), printed with how to change it.

    Returns:
        The estimate.
    """
    mode = mode or run_mode()
    guess = estimate(trials, sim_s)
    other = (f"set {MODE_ENV}=full for the full run" if mode is not RunMode.FULL
             else f"{MODE_ENV}=classroom runs less")
    if mode is RunMode.SHORT:
        other = f"short mode ({SHORT_MODE_ENV}=1)"
    print(f"[{mode.value} mode] {what}: {guess.text()} ({other})", flush=True)
    return guess


def progress(items: Iterable[T], description: str, total: int | None = None, unit: str = "trials") -> Iterator[T]:
    """Yields the items while a tqdm progress bar counts them (``tqdm.auto``: a widget in Jupyter,
    text on a terminal).

    Args:
        items: What the loop runs over (e.g. the seeds).
        description: The bar's label.
        total: How many there are (default ``len(items)`` where it has one).
        unit: What one item is, for the bar (plural).
    """
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    yield from tqdm(items, desc=description, total=total, unit=unit.rstrip("s") or unit)


def simulate(trial, time_limit_s: float | None = None, step_s: float = 1.0) -> None:
    """Simulates a built trial (``runner.build_trial``) with a progress bar over simulated seconds.

    It stops where ``trial.simulate`` would: at the time limit (the task's by default) or once
    the controllers finished and the objects settled.

    Args:
        trial: The trial.
        time_limit_s: Simulated seconds at most.
        step_s: How often the bar moves (simulated s).
    """
    limit = time_limit_s if time_limit_s is not None else trial.task.time_limit_s
    ends = [min(limit, step_s * (i + 1)) for i in range(int(-(-limit // step_s)))]
    context = trial.simulator.get_context()
    for end in progress(ends, f"{trial.design.name} on {trial.task.name}", unit="simulated s"):
        trial.simulate(end)
        if context.get_time() < end - 1e-9:  # the stop rule ended the run: controllers done
            break


class TimedBar:
    """A progress bar over trials that run elsewhere (worker processes): redrawn every second with
    the trials finished, the time elapsed and the estimate, so a long wait shows it is moving.

    On a stream that is not a terminal (a log file, CI) it writes one line per finished trial instead.
    Not tqdm: a tqdm bar redraws only when a trial finishes, so a bar over three trials that take
    minutes each in other processes would sit still; this one ticks on its own and shows the estimate.
    Use as a context manager; call ``advance`` as each trial finishes::

        with TimedBar(total=3, expected_s=150, description="demo") as bar:
            ...  # on each finished trial: bar.advance("geofenced on shared_bin: success")
    """

    def __init__(self, total: int, expected_s: float, description: str, stream=None, width: int = 24,
                 period_s: float = 1.0):
        self.total, self.expected_s, self.description = total, expected_s, description
        self.done = 0
        self._stream = stream or sys.stderr
        self._width, self._period_s = width, period_s
        self._start = time.perf_counter()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._tick, daemon=True)
        self._live = bool(getattr(self._stream, "isatty", lambda: False)())

    def __enter__(self) -> "TimedBar":
        self._start = time.perf_counter()
        self._draw()
        if self._live:
            self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        if self._live:
            self._stop.set()
            self._thread.join()
            self._draw(end="\n")

    def advance(self, note: str = "") -> None:
        """Counts one finished trial; ``note`` (e.g. its outcome) is printed on a line of its own."""
        with self._lock:
            self.done += 1
            if note:
                self._stream.write(("\r\033[K" if self._live else "") + note + "\n")
        self._draw()

    def line(self) -> str:
        """Returns the bar's text, e.g. ``demo |########----------------| 1/3 trials, 0:52 of about 2:30``."""
        elapsed = time.perf_counter() - self._start
        filled = round(self._width * self.done / self.total) if self.total else self._width
        return (f"{self.description} |{'#' * filled}{'-' * (self._width - filled)}| {self.done}/{self.total} trials, "
                f"{_clock(elapsed)} of about {_clock(self.expected_s)}")

    def _draw(self, end: str = "") -> None:
        with self._lock:
            if self._live:
                self._stream.write("\r\033[K" + self.line() + end)
            else:
                self._stream.write(self.line() + "\n")
            self._stream.flush()

    def _tick(self) -> None:
        while not self._stop.wait(self._period_s):
            self._draw()


def _clock(seconds: float) -> str:
    """Returns seconds as m:ss."""
    seconds = max(0, int(round(seconds)))
    return f"{seconds // 60}:{seconds % 60:02d}"

"""Sweeps lose nothing: a raising trial is an "error" record, Ctrl-C keeps finished trials, a stuck
trial is stopped at its wall-time budget, a trial folder is locked and its files are checked."""

from __future__ import annotations

import concurrent.futures as futures
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from pydrake.systems.framework import LeafSystem

from bimanual.designs.base import ControllerStats
from bimanual.designs.registry import DESIGNS, Design, register
from bimanual.evaluation import compare, runner
from bimanual.evaluation.results import TrialResult, summarize
from bimanual.evaluation.runner import TrialJob, run_benchmark, run_job, run_trial
from bimanual.evaluation.store import load_trial, locked, save_trial, trial_path
from bimanual.station.builder import connect_constant_commands, default_commands


@pytest.fixture(autouse=True)
def ctrl_c_raises():
    """Ctrl-C raises KeyboardInterrupt here even when the tests run as a background job (which starts
    with SIGINT ignored, and passes that on to every process it starts)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)

CANNED = dict(design="geofenced", task="shared_bin", success=True, objects_total=6, objects_delivered=6,
              objects_dropped=0, sim_time_s=30.0, wall_time_s=0.0, makespan_s=28.0, idle_time_s={"left": 1.0},
              min_ee_distance_m=0.4, min_arm_distance_m=0.2, arm_contacts=0, grasp_compute_s=[0.01],
              plan_compute_s=[], failure=None, details={"picking": {"trace": [{"saw": 3}]}})


def canned_trial(design_name, task_name, seed, **kwargs) -> TrialResult:
    """A finished trial without simulating: for the sweep machinery alone."""
    return TrialResult(**{**CANNED, "design": design_name, "task": task_name, "seed": seed})


class Sleeper(LeafSystem):
    """A controller stuck in its update: every 10 ms of simulated time it sleeps 50 ms of wall time."""

    def __init__(self):
        super().__init__()
        self.DeclarePeriodicUnrestrictedUpdateEvent(0.01, 0.0, self._update)

    def _update(self, context, state):
        time.sleep(0.05)


class NeverFinished:
    """The ``Controllers`` of a design that never finishes."""

    def finished(self, root_context) -> bool:
        return False

    def stats(self) -> ControllerStats:
        return ControllerStats()


def _build_stuck(builder, station, scenario, spawn, rng, **params):
    connect_constant_commands(builder, station, default_commands(station, scenario))
    builder.AddSystem(Sleeper())
    return NeverFinished()


class Hanger(LeafSystem):
    """A controller that never returns from its first update (stuck inside one simulator step)."""

    def __init__(self):
        super().__init__()
        self.DeclarePeriodicUnrestrictedUpdateEvent(0.01, 0.0, self._update)

    def _update(self, context, state):
        time.sleep(3600)


def _build_hanging(builder, station, scenario, spawn, rng, **params):
    connect_constant_commands(builder, station, default_commands(station, scenario))
    builder.AddSystem(Hanger())
    return NeverFinished()


def _build_raising(builder, station, scenario, spawn, rng, **params):
    raise RuntimeError("the controller could not be built")


@pytest.fixture
def test_designs():
    """Registers the designs ``stuck`` and ``raising`` (shared_bin only) for one test."""
    names = {"stuck": _build_stuck, "hanging": _build_hanging, "raising": _build_raising}
    for name, build in names.items():
        register(Design(name, "test design", ("shared_bin",), {}, build))
    yield
    for name in names:
        DESIGNS.pop(name)


def test_a_stuck_trial_ends_at_its_wall_time_budget(test_designs):
    result = run_trial("stuck", "shared_bin", 0, time_limit_s=4.0, wall_time_factor=0.25, wall_time_floor_s=0.0)
    assert result.failure == "wall_time_exceeded" and not result.success
    assert 0 < result.sim_time_s < 1.0  # the 1 s budget holds 200 ms of this trial's simulation at most
    assert TrialResult.from_json(json.loads(json.dumps(result.to_json()))) == result


def test_a_trial_stuck_inside_one_step_is_interrupted_at_twice_its_budget(test_designs):
    result = run_trial("hanging", "shared_bin", 0, time_limit_s=4.0, wall_time_factor=0.25, wall_time_floor_s=0.0)
    assert result.failure == "wall_time_exceeded" and result.sim_time_s < 0.02  # returned at all: interrupted


def test_a_raising_trial_is_an_error_record(test_designs):
    record = run_job(TrialJob("raising", "shared_bin", 3))
    result = TrialResult.from_json(record)
    assert (result.failure, result.seed, result.success) == ("error", 3, False)
    assert result.details["error"] == "RuntimeError: the controller could not be built"
    assert "Traceback" in result.details["traceback"] and "_build_raising" in result.details["traceback"]
    summary = summarize([result, canned_trial("raising", "shared_bin", 4)])
    assert summary["errors"] == 1 and summary["failures"] == {} and summary["successes"] == 1
    assert "error" in runner.format_trial(result)


def _interrupting_trial(calls: list[int], raising_seed: int, interrupt_seed: int):
    """A fake ``run_trial``: canned results, one seed raises, one sends this process SIGINT (Ctrl-C)."""
    def fake(design_name, task_name, seed, **kwargs):
        calls.append(seed)
        if seed == raising_seed:
            raise ValueError("a bug in one trial")
        if seed == interrupt_seed:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(2.0)  # the main thread is interrupted meanwhile
        return canned_trial(design_name, task_name, seed)

    return fake


def test_benchmark_with_a_raising_trial_a_ctrl_c_and_a_resume_loses_no_finished_trial(tmp_path, monkeypatch):
    calls: list[int] = []
    monkeypatch.setattr(runner, "run_trial", _interrupting_trial(calls, raising_seed=1, interrupt_seed=3))
    with futures.ThreadPoolExecutor(max_workers=1) as pool, pytest.raises(KeyboardInterrupt):
        run_benchmark("geofenced", "shared_bin", 6, out_dir=tmp_path, executor=pool, progress=None)
    saved = sorted(p.name for p in (tmp_path / "trials").iterdir())
    assert saved[:3] == [f"geofenced__shared_bin__{s}.json" for s in (0, 1, 2)]  # finished before the Ctrl-C
    assert "geofenced__shared_bin__1.json" in saved  # the raising trial is kept, as an error
    first_run = set(calls)
    calls.clear()
    monkeypatch.setattr(runner, "run_trial", _interrupting_trial(calls, raising_seed=1, interrupt_seed=-1))
    with futures.ThreadPoolExecutor(max_workers=2) as pool:
        report = run_benchmark("geofenced", "shared_bin", 6, out_dir=tmp_path, executor=pool, progress=None)
    assert first_run == {0, 1, 2, 3} and sorted(calls) == [3, 4, 5]  # nothing finished runs twice
    assert [t["seed"] for t in report["trials"]] == list(range(6))
    assert report["summary"]["errors"] == 1 and report["summary"]["successes"] == 5
    assert report["trials"][1]["details"]["error"] == "ValueError: a bug in one trial"


def test_compare_goes_on_past_a_raising_trial_and_resumes(tmp_path, monkeypatch):
    calls: list[int] = []
    monkeypatch.setattr(runner, "run_trial", _interrupting_trial(calls, raising_seed=0, interrupt_seed=-1))
    out = tmp_path / "out"
    (out / "replays").mkdir(parents=True)
    (out / "replays" / "geofenced__shared_bin.html").write_text("<html>")  # no replay to record
    results = compare.run_comparison(out, trials=3, designs=["geofenced"], tasks=["shared_bin"], progress=None)
    [cell] = results["cells"]
    assert cell["summary"]["errors"] == 1 and cell["summary"]["trials"] == 3
    assert "errors (trials that raised) x1" in compare_table(results)
    calls.clear()
    compare.run_comparison(out, trials=3, designs=["geofenced"], tasks=["shared_bin"], progress=None)
    assert calls == []  # the error record is a finished trial: a resume does not run it again


def compare_table(results: dict) -> str:
    from bimanual.evaluation.report import format_table

    return format_table(results)


WORKERS_SCRIPT = textwrap.dedent("""
    import signal, sys, time
    signal.signal(signal.SIGINT, signal.default_int_handler)  # even if started with SIGINT ignored
    from bimanual.evaluation import runner
    from bimanual.evaluation.results import TrialResult
    sys.path.insert(0, {tests!r})
    from test_sweeps import canned_trial

    def slow(design_name, task_name, seed, **kwargs):
        time.sleep(0.3 if seed < 2 else 3600.0)
        return canned_trial(design_name, task_name, seed)

    runner.run_trial = slow
    print("ready", flush=True)
    try:
        runner.run_benchmark("geofenced", "shared_bin", 6, workers=2, out_dir={out!r}, progress=None)
    except KeyboardInterrupt:
        print("interrupted", flush=True)
""")


def test_ctrl_c_to_the_parent_keeps_finished_trials_and_stops_the_workers(tmp_path, repo_root):
    script = WORKERS_SCRIPT.format(tests=str(repo_root / "tests"), out=str(tmp_path))
    process = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert process.stdout.readline().strip() == "ready"
    deadline = time.monotonic() + 60
    trials = tmp_path / "trials"
    while time.monotonic() < deadline and len(list(trials.glob("*.json")) if trials.exists() else []) < 2:
        time.sleep(0.1)
    time.sleep(0.5)  # seeds 2 and 3 are running (an hour each)
    process.send_signal(signal.SIGINT)
    try:
        output, _ = process.communicate(timeout=60)  # ends only if the running trials are not waited for
    finally:
        process.kill()
    assert "interrupted" in output
    assert sorted(p.name for p in trials.glob("*.json")) == [f"geofenced__shared_bin__{s}.json" for s in (0, 1)]


def _saved(tmp_path, **changes):
    """Saves a canned trial of seed 7 with some record fields changed; returns its path."""
    path = trial_path(tmp_path, "geofenced", "shared_bin", 7)
    record = {**canned_trial("geofenced", "shared_bin", 7).to_json(), **changes}
    save_trial(path, record, None, compare.provenance())
    return path


@pytest.mark.parametrize("changes, message", [
    ({"success": "false"}, "key 'success': expected bool, got str \"false\""),
    ({"seed": 8}, "its record is trial geofenced__shared_bin__8.json"),
    ({"design": "single"}, "design single, task shared_bin, seed 7), not the one its file name says"),
    ({"objects_total": 6.5}, "key 'objects_total': expected int"),
    ({"failure": "gremlins"}, "key 'failure': 'gremlins' is not one of"),
    ({"details": []}, "key 'details': expected dict"),
    ({"extra": 1}, "unknown key(s) extra"),
])
def test_a_bad_trial_file_is_named_with_what_is_wrong(tmp_path, changes, message):
    path = _saved(tmp_path, **changes)
    with pytest.raises(ValueError) as error:
        load_trial(path, None)
    assert str(path) in str(error.value) and message in str(error.value)
    assert "delete the file to run the trial again" in str(error.value)


def test_a_trial_file_without_its_date_is_refused(tmp_path):
    path = _saved(tmp_path)
    stored = json.loads(path.read_text())
    del stored["measured"]["measured_at"]
    path.write_text(json.dumps(stored))
    with pytest.raises(ValueError, match="measured.measured_at' is missing"):
        load_trial(path, None)


def test_details_may_hold_any_json_object(tmp_path):
    path = _saved(tmp_path, details={"picking": {"decisions": [{"chose": "a", "rejected": ["b"]}]}, "drops": {}})
    assert load_trial(path, None)["trial"]["details"]["picking"]["decisions"][0]["chose"] == "a"


def test_a_second_run_on_a_locked_folder_is_refused(tmp_path):
    with locked(tmp_path):
        with pytest.raises(ValueError, match="is in use by another run"):
            compare.run_comparison(tmp_path, trials=1, designs=["geofenced"], tasks=["shared_bin"], progress=None)
        with pytest.raises(ValueError, match="is in use by another run"):
            run_benchmark("geofenced", "shared_bin", 1, out_dir=tmp_path, progress=None)
    assert not (tmp_path / "trials").exists()

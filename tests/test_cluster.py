"""Trials on a Dask cluster: a LocalCluster gives the local executor's trials, loses none when a worker
dies, and its workers refuse to run another version of the package than the client's."""

from __future__ import annotations

import json
import os
import signal
import socket
import threading
import time
from pathlib import Path

import pytest
from distributed import Client, LocalCluster

from bimanual.cli import main
from bimanual.evaluation import cluster
from bimanual.evaluation.cluster import RemoteRun, WorkerIdentity, WorkerMismatch, parse_executor
from bimanual.evaluation.compare import run_comparison
from bimanual.evaluation.runner import TrialJob, run_benchmark
from bimanual.evaluation.store import TRIALS_DIR, load_trial

pytestmark = pytest.mark.xdist_group("dask_cluster")  # with pytest-xdist's --dist loadgroup: one cluster, one process

# The cheapest real cell, cut short: a few seconds of wall time per trial.
CELL = {"designs": ["single"], "tasks": ["crossing"]}
TIME_LIMIT_S = 0.5
WALL_CLOCK_FIELDS = ("wall_time_s", "grasp_compute_s", "plan_compute_s")
"""Trial record fields measured in wall-clock time: they differ from run to run."""


@pytest.fixture(scope="module")
def dask_client():
    """A LocalCluster of two single-threaded worker processes (no dashboard) and a client on it."""
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as local:
        with Client(local, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=120)
            yield client


def _address(client: Client) -> str:
    """The ``--executor`` value of the client's scheduler."""
    return client.scheduler.address.replace("tcp://", "dask://")


def _other_commit(monkeypatch) -> WorkerIdentity:
    """Makes this process (the client) claim another commit than the workers run; returns that identity."""
    mine = cluster.local_identity()
    other = WorkerIdentity(mine.bimanual_version, mine.drake_version, "0" * 40, mine.source_digest)
    monkeypatch.setattr(cluster, "local_identity", lambda: other)
    return other


def _trials(out: Path) -> dict[str, dict]:
    """Every trial file of a folder, checked, by file name."""
    return {p.name: load_trial(p, TIME_LIMIT_S) for p in sorted((out / TRIALS_DIR).glob("*.json"))}


def _without_wall_clock(record: dict) -> dict:
    return {key: value for key, value in record.items() if key not in WALL_CLOCK_FIELDS}


@pytest.mark.parametrize("text, address", [("local", None), ("dask://127.0.0.1:8786", "tcp://127.0.0.1:8786"),
                                           ("dask://scheduler.example:1", "tcp://scheduler.example:1")])
def test_executor_values_name_a_scheduler(text, address):
    assert parse_executor(text) == address


@pytest.mark.parametrize("text", ["dask", "tcp://127.0.0.1:8786", "dask://127.0.0.1", "dask://:8786",
                                  "dask://host:0", "dask://host:70000", "dask://host:port", "processes"])
def test_bad_executor_values_exit_2_with_one_line(text, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["compare", "--executor", text, "--out", str(tmp_path)])
    assert exit_.value.code == 2
    assert f"expected 'local' or 'dask://HOST:PORT' (a Dask scheduler), got '{text}'" in capsys.readouterr().err


def test_workers_and_a_dask_executor_are_refused_together(tmp_path, capsys):
    argv = ["compare", "--executor", "dask://127.0.0.1:8786", "--workers", "2", "--out", str(tmp_path)]
    assert main(argv) == 2
    assert "--workers 2 starts local worker processes; with --executor dask://" in capsys.readouterr().err


def test_an_unreachable_scheduler_is_one_line_naming_it(tmp_path, monkeypatch, capsys):
    with socket.socket() as probe:  # a port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 1.0)
    argv = ["benchmark", "--design", "single", "--task", "crossing", "--trials", "1",
            "--executor", f"dask://127.0.0.1:{port}", "--out", str(tmp_path)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"error: cannot reach the Dask scheduler at tcp://127.0.0.1:{port} within 1 s" in err
    assert len(err.strip().splitlines()) == 1 and not list(tmp_path.glob("trials/*"))


def test_a_worker_of_another_commit_refuses_before_running_the_trial():
    mine = cluster.worker_identity()
    client = WorkerIdentity(mine.bimanual_version, mine.drake_version, "f" * 40, "0" * 64)

    def never(job):
        raise AssertionError("a refusing worker ran the trial")

    with pytest.raises(WorkerMismatch) as refusal:
        RemoteRun(client, never)(TrialJob("single", "crossing", 0))
    message = str(refusal.value)
    assert message.startswith("Dask worker (this process) refuses to run trials: it runs git commit ")
    assert "(the client has ffffffffffff)" in message and "source digest" in message
    assert "install the client's version on every worker" in message


def test_a_trial_whose_workers_kept_dying_is_an_error_record_and_other_errors_propagate():
    from types import SimpleNamespace

    from distributed import KilledWorker

    job = TrialJob("single", "crossing", 7)
    lost = KilledWorker("RemoteRun-1", SimpleNamespace(address="tcp://127.0.0.1:4000"), 3)
    record = cluster.lost_worker_record(job, lost)
    assert (record["design"], record["task"], record["seed"], record["failure"]) == ("single", "crossing", 7, "error")
    assert record["details"]["error"].startswith("KilledWorker: ")
    assert "delete the trial's file to run it again" in record["details"]["traceback"]
    assert cluster.lost_worker_record(job, RuntimeError("a broken pool")) is None


def test_the_command_line_refuses_workers_that_differ_before_any_trial(dask_client, tmp_path, monkeypatch, capsys):
    _other_commit(monkeypatch)
    argv = ["benchmark", "--design", "single", "--task", "crossing", "--trials", "2", "--time-limit", "0.5",
            "--executor", _address(dask_client), "--out", str(tmp_path)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: 2 of 2 Dask workers differ from the client: Dask worker tcp://127.0.0.1:")
    assert "it runs git commit " in err and "(the client has 000000000000)" in err
    assert not list(tmp_path.glob("trials/*"))


def test_a_sweep_on_workers_that_differ_stops_at_their_refusal(dask_client, tmp_path, monkeypatch):
    """A client's own executor is not checked up front: each worker refuses at its first trial."""
    _other_commit(monkeypatch)
    started = time.perf_counter()
    with pytest.raises(WorkerMismatch, match="refuses to run trials: it runs git commit"):
        run_benchmark("single", "crossing", 2, executor=dask_client.get_executor(), out_dir=tmp_path,
                      time_limit_s=TIME_LIMIT_S, progress=None)
    assert time.perf_counter() - started < 30 and not list(tmp_path.glob("trials/*"))


@pytest.mark.slow
def test_compare_through_a_local_cluster_gives_the_local_trials(dask_client, tmp_path, capsys):
    """The README's laptop recipe: `compare --executor dask://...` writes the trials a local run writes."""
    local, remote = tmp_path / "local", tmp_path / "dask"
    run_comparison(local, trials=2, seed=0, time_limit_s=TIME_LIMIT_S, progress=None, **CELL)
    argv = ["compare", "--trials", "2", "--time-limit", str(TIME_LIMIT_S), "--executor", _address(dask_client),
            "--out", str(remote), "--designs", "single", "--tasks", "crossing"]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "dask: 2 workers at tcp://127.0.0.1:" in err and "as this client does" in err
    local_trials, remote_trials = _trials(local), _trials(remote)
    assert list(remote_trials) == ["single__crossing__0.json", "single__crossing__1.json"]
    for name, stored in local_trials.items():
        assert _without_wall_clock(remote_trials[name]["trial"]) == _without_wall_clock(stored["trial"])
    replay = remote / "replays" / "single__crossing.html"
    assert replay.stat().st_size > 100_000 and replay.read_bytes().lstrip().startswith(b"<")
    results = json.loads((remote / "results.json").read_text())
    assert [t["seed"] for t in results["trials"]] == [0, 1]


def _kill_a_busy_worker_after_the_first_trial(client: Client, trials: Path, seen: dict,
                                              sweep_over: threading.Event) -> None:
    """Waits for the first saved trial, then SIGKILLs a worker that is running a trial and waits
    until the scheduler counts that trial as lost (``suspicious``)."""
    while not sweep_over.is_set() and not list(trials.glob("*.json")):
        time.sleep(0.2)
    if sweep_over.is_set():
        return
    seen["before"] = {p.name: p.read_bytes() for p in trials.glob("*.json")}
    busy = [address for address, keys in client.processing().items() if keys]
    if not busy:
        return
    pids = client.run(os.getpid, workers=busy[:1])
    seen["killed"] = pids
    for pid in pids.values():
        os.kill(pid, signal.SIGKILL)
    while not sweep_over.is_set() and "suspicious" not in seen:
        lost = client.run_on_scheduler(lambda dask_scheduler: sorted(
            str(key) for key, task in dask_scheduler.tasks.items() if task.suspicious))
        if lost:
            seen["suspicious"] = lost
        time.sleep(0.2)


@pytest.mark.slow
def test_a_killed_worker_loses_no_finished_trial_and_its_trial_runs_again(dask_client, tmp_path):
    seen: dict = {}
    sweep_over = threading.Event()
    killer = threading.Thread(target=_kill_a_busy_worker_after_the_first_trial,
                              args=(dask_client, tmp_path / TRIALS_DIR, seen, sweep_over))
    killer.start()
    try:
        run_benchmark("single", "crossing", 4, seed=10, executor=dask_client.get_executor(), out_dir=tmp_path,
                      time_limit_s=TIME_LIMIT_S, progress=None)
    finally:
        sweep_over.set()
        killer.join(30)
    assert len(seen.get("killed", ())) == 1, f"no worker was running a trial: {seen}"
    assert seen.get("suspicious"), "the killed worker was running no trial"  # Dask counted a lost trial
    trials = _trials(tmp_path)
    assert list(trials) == [f"single__crossing__{seed}.json" for seed in (10, 11, 12, 13)]
    assert all(stored["trial"]["failure"] != "error" for stored in trials.values())
    assert seen["before"] and all((tmp_path / TRIALS_DIR / name).read_bytes() == text
                                  for name, text in seen["before"].items())

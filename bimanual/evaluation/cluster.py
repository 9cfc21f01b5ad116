"""Runs trials on a Dask cluster: ``--executor dask://HOST:PORT``, or any ``Client.get_executor()``.

A Dask task ships one trial's description (a ``TrialJob``: design, task, seed, parameters, time
limit) and returns its JSON record; the client saves each record as it arrives (``runner.run_jobs``),
so resume, the folder lock and the trial files work as they do locally. A cell's replay is written
on the worker into a temporary file and brought back with the record, for the client to save.

Before its first trial a worker checks that it runs what the client runs (``WorkerIdentity``: the
package version, Drake's version, the git commit and a digest of the package's files) and refuses
otherwise (``WorkerMismatch``). A worker that dies loses only the trial it was running: the Dask
scheduler runs that trial again on another worker, up to ``distributed.scheduler.allowed-failures``
times; a trial whose workers kept dying is kept as failure "error".

Dask is an optional dependency (``pip install -e '.[cluster]'``): it is imported only here, and
only when a cluster is asked for.
"""

from __future__ import annotations

import concurrent.futures as futures
import contextlib
import dataclasses as dc
import functools
import hashlib
import importlib
import importlib.metadata
import sys
import tempfile
from pathlib import Path
from typing import Any, Callable, Iterator, TextIO

from bimanual import __version__
from bimanual.evaluation.results import TrialResult
from bimanual.evaluation.store import provenance

SCHEME = "dask://"
CONNECT_TIMEOUT_S = 10.0
"""How long ``dask_executor`` tries to reach the scheduler before it gives up."""
INSTALL_HINT = "pip install -e '.[cluster]'"

_PACKAGE_ROOT = Path(__file__).resolve().parents[1]
_DATA_ROOT = _PACKAGE_ROOT.parent / "data"


def parse_executor(text: str) -> str | None:
    """Returns the scheduler address an ``--executor`` value names, or None for ``local``.

    Args:
        text: ``local`` or ``dask://HOST:PORT``.

    Returns:
        ``tcp://HOST:PORT``, or None (trials run in local worker processes).

    Raises:
        ValueError: anything else, or a port that is not a number from 1 to 65535.
    """
    if text == "local":
        return None
    expected = f"expected 'local' or '{SCHEME}HOST:PORT' (a Dask scheduler), got '{text}'"
    if not text.startswith(SCHEME):
        raise ValueError(expected)
    host, _, port = text[len(SCHEME):].rpartition(":")
    if not host or "/" in host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(expected)
    return f"tcp://{host}:{int(port)}"


@dc.dataclass(frozen=True)
class WorkerIdentity:
    """What a process runs, compared between the client and each worker.

    Attributes:
        bimanual_version: The package's version.
        drake_version: Drake's version.
        git_commit: The commit of the package's checkout (None outside a git checkout).
        source_digest: SHA-256 of the package's files and data/: it differs when the files do,
            committed or not.
    """

    bimanual_version: str
    drake_version: str
    git_commit: str | None
    source_digest: str

    def differences(self, client: WorkerIdentity) -> list[str]:
        """Returns one phrase per field in which this (a worker's) identity differs from the client's."""
        return [f"{field.name.replace('_', ' ')} {_short(getattr(self, field.name))} "
                f"(the client has {_short(getattr(client, field.name))})"
                for field in dc.fields(self) if getattr(self, field.name) != getattr(client, field.name)]


def _short(value: str | None) -> str:
    """A commit or digest cut to 12 characters; None as "none"."""
    return "none" if value is None else value[:12]


def local_identity() -> WorkerIdentity:
    """Returns what this process runs (package files read now, git asked now)."""
    measured = provenance()
    return WorkerIdentity(__version__, importlib.metadata.version("drake"), measured["git_commit"], _source_digest())


def _source_digest() -> str:
    """SHA-256 over the package's files (no bytecode) and data/, by relative path."""
    digest = hashlib.sha256()
    roots = [root for root in (_PACKAGE_ROOT, _DATA_ROOT) if root.is_dir()]
    for root in roots:
        for path in sorted(p for p in root.rglob("*") if p.is_file() and "__pycache__" not in p.parts):
            digest.update(f"{root.name}/{path.relative_to(root).as_posix()}\0".encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


@functools.cache
def worker_identity() -> WorkerIdentity:
    """Returns what this worker process runs, once per process, after loading the designs and Drake."""
    importlib.import_module("bimanual.designs.registry")
    return local_identity()


class WorkerMismatch(ValueError):
    """A Dask worker runs another version of the package than the client."""


def _refusal(worker: str, differences: list[str]) -> str:
    """The one-line message of a worker that refuses to run trials."""
    return (f"Dask worker {worker} refuses to run trials: it runs {'; '.join(differences)}; install the client's "
            "version on every worker (the same commit, no local edits) and restart the workers")


@dc.dataclass(frozen=True)
class RemoteTrial:
    """What a Dask task sends back: the trial's JSON record and, when asked for, its replay.

    Attributes:
        record: The trial's JSON record (``TrialResult.to_json``).
        replay_html: The Meshcat replay's file content (None when none was asked for).
    """

    record: dict
    replay_html: bytes | None = None


@dc.dataclass(frozen=True)
class RemoteRun:
    """The function a Dask task calls on one job: checks the worker, runs the job, returns a ``RemoteTrial``.

    Attributes:
        client: The client's identity, which the worker must match.
        run: What runs one job on the worker (``runner.run_job``).
    """

    client: WorkerIdentity
    run: Callable[[Any], dict]

    def __call__(self, job: Any) -> RemoteTrial:
        """Runs one ``TrialJob`` (a replay, if asked for, goes to a temporary file and comes back).

        Raises:
            WorkerMismatch: this worker runs something else than the client.
        """
        differences = worker_identity().differences(self.client)
        if differences:
            raise WorkerMismatch(_refusal(_this_worker(), differences))
        if job.record is None:
            return RemoteTrial(self.run(job))
        with tempfile.TemporaryDirectory(prefix="bimanual-replay-") as folder:
            replay = Path(folder) / Path(job.record).name
            record = self.run(dc.replace(job, record=str(replay)))
            return RemoteTrial(record, replay.read_bytes() if replay.exists() else None)


def _this_worker() -> str:
    """The address of the Dask worker running this task ("this process" outside one)."""
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return "(this process)"


def is_dask_executor(executor: futures.Executor | None) -> bool:
    """Whether ``executor`` runs its tasks on a Dask cluster (``Client.get_executor()``)."""
    module = sys.modules.get("distributed.cfexecutor")
    return module is not None and isinstance(executor, module.ClientExecutor)


def unpack(job: Any, value: dict | RemoteTrial) -> dict:
    """Returns a finished job's record; a ``RemoteTrial``'s replay is written (client side) to ``job.record``."""
    if not isinstance(value, RemoteTrial):
        return value
    if value.replay_html is not None and job.record is not None:
        path = Path(job.record)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(value.replay_html)
    return value.record


def lost_worker_record(job: Any, error: BaseException) -> dict | None:
    """Returns an "error" record for a trial whose workers kept dying (Dask's ``KilledWorker``), else None.

    Dask runs a trial whose worker died again elsewhere; only after ``allowed-failures`` deaths
    does it give up with ``KilledWorker``. The trial is then kept as failure "error" (delete its
    file to run it again), and the sweep goes on.
    """
    if type(error).__name__ != "KilledWorker" or not type(error).__module__.startswith("distributed"):
        return None
    message = (f"the Dask workers running this trial died each time ({error}); delete the trial's file "
               "to run it again")
    return TrialResult.error(job.design, job.task, job.seed, error, message, 0.0).to_json()


def check_workers(client: Any, progress: TextIO | None = None) -> int:
    """Asks every connected worker what it runs (loading Drake there) and refuses unless all match the client.

    Args:
        client: A ``distributed.Client``.
        progress: Where to say how many workers answered (None for nowhere).

    Returns:
        The number of workers checked (0: none yet; each one checks itself before its first trial).

    Raises:
        WorkerMismatch: naming each worker that differs, and how.
    """
    mine = local_identity()
    try:
        theirs = client.run(worker_identity)
    except ImportError as error:
        raise WorkerMismatch(f"a Dask worker cannot import the package ({error}); install it on every worker "
                             f"({INSTALL_HINT}, the client's commit) and restart the workers") from None
    problems = [_refusal(address, found.differences(mine)) for address, found in sorted(theirs.items())
                if found.differences(mine)]
    if problems:
        raise WorkerMismatch(problems[0] if len(problems) == 1 else
                             f"{len(problems)} of {len(theirs)} Dask workers differ from the client: "
                             + " | ".join(problems))
    if progress is not None:
        waiting = "; trials start as workers join" if not theirs else ""
        progress.write(f"dask: {len(theirs)} workers at {client.scheduler.address} run bimanual {mine.bimanual_version}"
                       f" at commit {_short(mine.git_commit)}, as this client does{waiting}\n")
    return len(theirs)


@contextlib.contextmanager
def dask_executor(address: str, timeout_s: float | None = None,
                  progress: TextIO | None = None) -> Iterator[futures.Executor]:
    """Connects to a Dask scheduler, checks its workers and yields its ``concurrent.futures`` executor.

    Args:
        address: The scheduler (``tcp://HOST:PORT``, see ``parse_executor``).
        timeout_s: How long to try to reach it (None: ``CONNECT_TIMEOUT_S``).
        progress: Where to say how many workers were checked.

    Raises:
        ValueError: Dask is not installed, the scheduler cannot be reached, or a worker differs
            from the client (``WorkerMismatch``).
    """
    try:
        from distributed import Client
    except ImportError:
        raise ValueError(f"--executor {SCHEME}...: Dask is not installed; {INSTALL_HINT}") from None
    timeout_s = CONNECT_TIMEOUT_S if timeout_s is None else timeout_s
    try:
        client = Client(address, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError) as error:
        raise ValueError(f"cannot reach the Dask scheduler at {address} within {timeout_s:g} s "
                         f"({' '.join(str(error).split())[:160]}); start it with `dask scheduler` and workers with "
                         f"`dask worker {address}`") from None
    try:
        check_workers(client, progress)
        yield client.get_executor(pure=False)
    finally:
        client.close()


@contextlib.contextmanager
def open_executor(address: str | None, progress: TextIO | None = None) -> Iterator[futures.Executor | None]:
    """Yields the executor an ``--executor`` value names: None for local, else ``dask_executor(address)``."""
    if address is None:
        yield None
        return
    with dask_executor(address, progress=progress) as executor:
        yield executor

"""The scoring process's handle on a student's worker process (``bimanual.course.grading.worker``).

The worker runs in its own session and process group, in an empty working folder, with
``python -I`` (no ``PYTHONPATH``, no current folder on the path: the instructor's bundle is not
importable from it), its memory capped (``RLIMIT_AS``) and every file it writes, its printed output
included, capped (``RLIMIT_FSIZE``). A timeout, a limit or the end of grading kills the whole group
with SIGKILL. With ``Limits.user`` (Gradescope runs everything as root) the worker runs as that
unprivileged user: it can neither signal the scoring process nor write its results, nor read what root
keeps to itself. The scoring process is a child subreaper (Linux ``PR_SET_CHILD_SUBREAPER``), so a
process that leaves the group (``setsid``) and is orphaned becomes its child, and
``kill_new_descendants`` ends it too. Requests and answers travel over two pipes as lines of JSON (``wire``); the scoring
process waits for each answer with a deadline and reads at most ``Limits.message_bytes`` of it.
"""

from __future__ import annotations

import ctypes
import dataclasses as dc
import os
import pwd
import resource
import select
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import bimanual.course.grading.wire as wire


@dc.dataclass(frozen=True)
class Limits:
    """What a notebook may use."""

    memory_bytes: int = 4 << 30           # address space of the worker (RLIMIT_AS)
    user: str | None = None               # run the worker as this user (the scoring process is root)
    output_bytes: int = 8 << 20           # any file it writes, its stdout and stderr included (RLIMIT_FSIZE)
    notebook_s: float = 300.0             # all cells together
    message_bytes: int = 256 << 20        # one answer


class WorkerGone(Exception):
    """The worker ended (or was killed) before it answered."""


class WorkerTimeout(Exception):
    """The worker did not answer in time; its process group is killed."""


class WorkerBroken(Exception):
    """The worker could not start (before any of the notebook's code ran): the grading setup is wrong."""


@dc.dataclass(frozen=True)
class CellOutcome:
    """How one code cell ended."""

    index: int
    ok: bool
    error: str = ""


class Worker:
    """One running worker: ``start(cells)``, then ``request(...)``; ``kill()`` ends its process group."""

    def __init__(self, workdir: Path, limits: Limits, env: dict[str, str]):
        self.workdir, self.limits, self.env = workdir, limits, env
        self._process: subprocess.Popen | None = None
        self._requests = None
        self._replies: int | None = None
        self._buffer = b""
        self._next_id = 0

    def _set_limits(self) -> None:  # runs in the child between fork and exec
        resource.setrlimit(resource.RLIMIT_AS, (self.limits.memory_bytes, self.limits.memory_bytes))
        resource.setrlimit(resource.RLIMIT_FSIZE, (self.limits.output_bytes, self.limits.output_bytes))
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
        if self.limits.user is not None:
            account = pwd.getpwnam(self.limits.user)
            os.setgroups([])
            os.setgid(account.pw_gid)
            os.setuid(account.pw_uid)

    def start(self, cells: list[tuple[int, str]], deadline: float) -> list[CellOutcome]:
        """Starts the worker and runs ``cells``; returns each cell's outcome, in order, as far as it got.

        Raises:
            WorkerGone: the worker ended during a cell (the outcomes so far are in ``.outcomes``).
            WorkerTimeout: the cells passed ``deadline`` (``time.monotonic()``).
        """
        requests_r, requests_w = os.pipe()
        replies_r, replies_w = os.pipe()
        log = open(self.workdir.parent / "output.txt", "ab")  # noqa: SIM115 - the child keeps it open
        try:
            self._process = subprocess.Popen(
                [sys.executable, "-I", "-m", "bimanual.course.grading.worker", str(requests_r), str(replies_w)],
                cwd=self.workdir, env=self.env, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                pass_fds=(requests_r, replies_w), start_new_session=True, preexec_fn=self._set_limits,
            )
        finally:
            log.close()
            os.close(requests_r)
            os.close(replies_w)
        self._requests = os.fdopen(requests_w, "wb")
        self._replies = replies_r
        limits = {"memory_gb": self.limits.memory_bytes / 2**30, "output_mb": self.limits.output_bytes / 2**20}
        self._send({"cells": [list(c) for c in cells], "limits": limits})
        try:
            started = self._receive(deadline)
        except (WorkerGone, WorkerTimeout) as error:
            raise WorkerBroken(f"the worker process did not start ({error}): {self._log_tail()}") from None
        if started.get("started") is not True:
            raise WorkerBroken(f"the worker process sent {str(started)[:80]} before starting")
        outcomes = []
        while True:
            try:
                message = self._receive(deadline)
            except (WorkerGone, WorkerTimeout) as error:
                error.outcomes = outcomes
                raise
            if message.get("ready") is True:
                return outcomes
            outcomes.append(CellOutcome(int(message.get("cell", -1)), message.get("ok") is True,
                                        str(message.get("error", ""))[:600]))

    def request(self, op: str, name: str, args: tuple = (), kwargs: dict | None = None,
                timeout_s: float = 10.0) -> Any:
        """Asks the worker for a variable (``op="get"``) or a call's result (``op="call"``).

        Returns:
            ("ok", value) with a decoded plain value, or ("error", message).

        Raises:
            WorkerGone, WorkerTimeout: as in ``start``; wire.WireError: a malformed answer.
        """
        self._next_id += 1
        message = {"id": self._next_id, "op": op, "name": name}
        if op == "call":
            message.update(args=wire.encode(list(args)), kwargs=wire.encode(dict(kwargs or {})))
        self._send(message)
        reply = self._receive(time.monotonic() + timeout_s)
        if reply.get("id") != self._next_id:
            raise wire.WireError(f"an answer to request {reply.get('id')!r}, expected {self._next_id}")
        if reply.get("ok") is True:
            return "ok", wire.decode(reply.get("value"))
        return "error", str(reply.get("error", "failed"))[:600]

    def _send(self, message: dict) -> None:
        try:
            self._requests.write(wire.dumps(message))
            self._requests.flush()
        except (BrokenPipeError, OSError):
            raise WorkerGone(self._ended()) from None

    def _receive(self, deadline: float) -> dict:
        while b"\n" not in self._buffer:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self.kill()
                raise WorkerTimeout("did not answer in time; its processes were killed")
            ready, _, _ = select.select([self._replies], [], [], remaining)
            if not ready:
                continue
            chunk = os.read(self._replies, 1 << 20)
            if not chunk:
                raise WorkerGone(self._ended())
            self._buffer += chunk
            if len(self._buffer) > self.limits.message_bytes:
                self.kill()
                raise WorkerGone(f"sent an answer over {self.limits.message_bytes >> 20} MB; it was killed")
        line, self._buffer = self._buffer.split(b"\n", 1)
        return wire.loads(line)

    def _log_tail(self, chars: int = 800) -> str:
        """The end of the worker's output (its traceback, when it failed to start)."""
        try:
            return (self.workdir.parent / "output.txt").read_text(errors="replace")[-chars:].strip()
        except OSError:
            return ""

    def _ended(self) -> str:
        """Why the worker is gone, after waiting briefly for its exit status."""
        process = self._process
        try:
            code = process.wait(timeout=5) if process else None
        except subprocess.TimeoutExpired:
            code = None
        self.kill()
        if code is not None and code < 0:
            name = signal.Signals(-code).name
            if -code == signal.SIGXFSZ:
                return f"was stopped by {name}: its output passed {self.limits.output_bytes >> 20} MB"
            return f"was killed by {name}" + (" (out of memory?)" if -code == signal.SIGKILL else "")
        return f"exited (status {code})"

    def kill(self) -> None:
        """Kills the worker's whole process group (also its own subprocesses) and closes the pipes."""
        process, self._process = self._process, None
        if process is not None:
            try:
                os.killpg(process.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            process.wait()
        if self._requests is not None:
            try:
                self._requests.close()
            except OSError:
                pass
            self._requests = None
        if self._replies is not None:
            os.close(self._replies)
            self._replies = None


PR_SET_CHILD_SUBREAPER = 36


def become_subreaper() -> None:
    """Orphaned descendants of this process are reparented to it instead of to init (Linux only)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def descendants(pid: int | None = None) -> set[int]:
    """The process ids below ``pid`` (default: this process), from /proc."""
    children: dict[int, set[int]] = {}
    for entry in os.listdir("/proc") if os.path.isdir("/proc") else []:
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as stat:
                ppid = int(stat.read().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        children.setdefault(ppid, set()).add(int(entry))
    found, todo = set(), [os.getpid() if pid is None else pid]
    while todo:
        for child in children.get(todo.pop(), ()):
            if child not in found:
                found.add(child)
                todo.append(child)
    return found


def kill_new_descendants(before: set[int], rounds: int = 3) -> None:
    """Kills (SIGKILL) and reaps every descendant not in ``before``, until none is left."""
    for _ in range(rounds):
        new = descendants() - before
        if not new:
            return
        for pid in new:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        time.sleep(0.05)
        for pid in new:
            try:
                os.waitpid(pid, os.WNOHANG)
            except ChildProcessError:
                pass


def can_run_as(user: str) -> bool:
    """Whether this interpreter, with ``bimanual``, starts as ``user`` (only root can switch users)."""
    if os.geteuid() != 0:
        return False
    try:
        account = pwd.getpwnam(user)
    except KeyError:
        return False

    def switch() -> None:
        os.setgroups([])
        os.setgid(account.pw_gid)
        os.setuid(account.pw_uid)

    try:
        run = subprocess.run([sys.executable, "-I", "-c", "import bimanual.course.grading.worker"], cwd="/",
                             env={"PATH": "/usr/bin:/bin", "HOME": "/"}, preexec_fn=switch, capture_output=True,
                             timeout=120)
    except (OSError, subprocess.SubprocessError):
        return False
    return run.returncode == 0

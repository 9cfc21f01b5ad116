"""The student's process: runs a notebook's code cells, then answers the scoring process's requests.

Started by ``bimanual.course.grading.sandbox`` as ``python -I -m bimanual.course.grading.worker REQ RESP``
(two pipe descriptors). It reads one program message (the cells), runs each cell in one namespace and
reports each cell's outcome, then serves requests until its input closes:

* ``{"id", "op": "call", "name", "args", "kwargs"}``: calls the notebook's function with the decoded
  arguments (poses arrive as ``RigidTransform``, geofences as ``Geofence``);
* ``{"id", "op": "get", "name"}``: the value of a notebook variable.

Each answer is ``{"id", "ok": true, "value"}`` with a plain value (``wire.encode``) or
``{"id", "ok": false, "error"}``. This process holds no reference and computes no score: whatever it
sends is data that the scoring process checks.
"""

from __future__ import annotations

import builtins
import os
import sys
import traceback
from typing import Any, BinaryIO

import bimanual.course.grading.wire as wire

MESSAGE_LIMIT = 500
"""Characters of an error message sent back."""


def _rigid_transform(payload) -> Any:
    import numpy as np
    from pydrake.math import RigidTransform

    return RigidTransform(np.array(payload, dtype=float))


def _geofence(payload) -> Any:
    from bimanual.planning.qcqp import Geofence

    return Geofence(payload["normal"], float(payload["offset"]), float(payload["margin"]))


INPUTS = {"__rigid_transform__": _rigid_transform, "__geofence__": _geofence}


def describe(error: BaseException, limits: dict) -> str:
    """One line: the exception, where in the notebook it was raised, and a limit it hit."""
    text = f"{type(error).__name__}: {error}"
    if isinstance(error, MemoryError):
        text += f" (the notebook's memory is capped at {float(limits.get('memory_gb', 0)):g} GB)"
    if isinstance(error, OSError) and error.errno == 27:
        text = (f"output capped: the notebook printed (or wrote a file) past {float(limits.get('output_mb', 0)):g} MB; "
                "print less")
    frames = [f for f in traceback.extract_tb(error.__traceback__) if f.filename.startswith("<cell")]
    if frames:
        text += f" [{frames[-1].filename.strip('<>')}, line {frames[-1].lineno}]"
    return text[:MESSAGE_LIMIT]


def run_cells(cells: list, ns: dict, send, limits: dict) -> None:
    """Runs each (index, source) cell; any exception, even SystemExit, fails only that cell."""
    for index, source in cells:
        try:
            exec(compile(str(source), f"<cell {index}>", "exec"), ns)
            sys.stdout.flush()
            send({"cell": index, "ok": True})
        except BaseException as error:  # noqa: BLE001 - KeyboardInterrupt and SystemExit fail the cell
            send({"cell": index, "ok": False, "error": describe(error, limits)})


def answer(request: dict, ns: dict, limits: dict) -> dict:
    """The reply to one request."""
    reply: dict[str, Any] = {"id": request.get("id")}
    name = str(request.get("name"))
    try:
        if name not in ns:
            raise NameError(f"`{name}` is not defined")
        target = ns[name]
        if request.get("op") == "call":
            if not callable(target):
                raise TypeError(f"`{name}` is not a function")
            args = wire.decode(request.get("args", []), extra=INPUTS)
            kwargs = wire.decode(request.get("kwargs", {"__dict__": {}}), extra=INPUTS)
            target = target(*args, **kwargs)
            sys.stdout.flush()
        reply.update(ok=True, value=wire.encode(target))
    except wire.WireError as error:
        reply.update(ok=False, error=f"`{name}` returned {error}"[:MESSAGE_LIMIT])
    except BaseException as error:  # noqa: BLE001 - the student's failure is an answer, not a crash
        reply.update(ok=False, error=describe(error, limits))
    return reply


def serve(requests: BinaryIO, replies: BinaryIO) -> int:
    """Reads the program, runs the cells, answers requests until the input closes."""
    def send(message: dict) -> None:
        replies.write(wire.dumps(message))
        replies.flush()

    program = wire.loads(requests.readline())
    send({"started": True})
    limits = program.get("limits", {})
    ns: dict = {"__name__": "__main__", "__builtins__": builtins}
    run_cells(program.get("cells", []), ns, send, limits)
    send({"ready": True})
    for line in requests:
        send(answer(wire.loads(line), ns, limits))
    return 0


def main(argv: list[str]) -> int:
    """Entry point: ``REQ RESP`` descriptors; neither is inherited by the notebook's own subprocesses."""
    fds = [int(a) for a in argv[1:3]]
    for fd in fds:
        os.set_inheritable(fd, False)
    with os.fdopen(fds[0], "rb") as requests, os.fdopen(fds[1], "wb") as replies:
        return serve(requests, replies)


if __name__ == "__main__":
    sys.exit(main(sys.argv))

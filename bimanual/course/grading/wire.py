"""The values that cross between the scoring process and the student's worker: plain data only.

Every message is one line of JSON. Besides JSON's own types a value may be a tagged object:
``{"__ndarray__": {"dtype", "shape", "b64"}}`` (numbers or booleans, raw bytes in base64),
``{"__tuple__": [...]}``, ``{"__set__": [...]}``, and, from the scoring process to the worker only,
``{"__rigid_transform__": 4x4}`` and ``{"__geofence__": {"normal", "offset", "margin"}}``, which the
worker turns into ``pydrake.math.RigidTransform`` and ``bimanual.planning.qcqp.Geofence``.

``decode`` builds nothing but ``None``, bool, int, float, str, list, tuple, frozenset, dict with str
keys and numpy arrays of the allowed dtypes: whatever the student's process sends, the scoring process
compares plain values (an object with a rigged ``__eq__`` cannot cross).
"""

from __future__ import annotations

import base64
import dataclasses as dc
import json
from collections.abc import Callable
from typing import Any

import numpy as np

DTYPES = ("float64", "float32", "int64", "int32", "int16", "int8", "uint8", "bool")
"""Array dtypes that may cross (little-endian, native)."""


class WireError(ValueError):
    """A value that is not plain data, or a message that is not well formed."""


@dc.dataclass(frozen=True)
class Tagged:
    """An already encoded tagged object (a pose or a geofence for the worker)."""

    data: dict


def encode(value: Any, depth: int = 0) -> Any:
    """Returns ``value`` as JSON-ready data (see the module docstring).

    Raises:
        WireError: for any other type (a student's object, a function, a module, ...).
    """
    if depth > 20:
        raise WireError("nested deeper than 20 levels")
    if isinstance(value, Tagged):
        return value.data
    if value is Ellipsis:
        raise WireError("`...`: the TODO is not done yet")
    if value is None or isinstance(value, (bool, np.bool_)):
        return None if value is None else bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, str):
        return str.__str__(value)
    if isinstance(value, np.ndarray):
        return _encode_array(value)
    if isinstance(value, tuple):
        return {"__tuple__": [encode(v, depth + 1) for v in value]}
    if isinstance(value, list):
        return [encode(v, depth + 1) for v in value]
    if isinstance(value, (set, frozenset)):
        return {"__set__": [encode(v, depth + 1) for v in value]}
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise WireError("a dict's keys must be strings")
        return {"__dict__": {str.__str__(k): encode(v, depth + 1) for k, v in value.items()}}
    raise WireError(f"a {type(value).__name__} is not a plain value (number, bool, string, array, list, "
                    "tuple, set or dict)")


def _encode_array(array: np.ndarray) -> dict:
    array = np.asarray(array)
    if array.dtype.name not in DTYPES:
        raise WireError(f"an array of dtype {array.dtype} (expected numbers or booleans)")
    data = np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<"))
    return {"__ndarray__": {"dtype": array.dtype.name, "shape": list(array.shape),
                            "b64": base64.b64encode(data.tobytes()).decode("ascii")}}


def decode(data: Any, depth: int = 0, extra: dict[str, Callable[[Any], Any]] | None = None) -> Any:
    """Inverse of ``encode`` for plain values (tuples and lists stay apart; sets become frozensets).

    Args:
        data: Parsed JSON.
        depth: Nesting level (limits recursion).
        extra: Constructors of further tags (the worker's poses and geofences).

    Raises:
        WireError: for anything that ``encode`` does not produce.
    """
    if depth > 21:
        raise WireError("nested deeper than 20 levels")
    if data is None or type(data) in (bool, int, float, str):
        return data
    if type(data) is list:
        return [decode(v, depth + 1, extra) for v in data]
    if type(data) is not dict or len(data) != 1:
        raise WireError(f"unexpected value {str(data)[:80]!r}")
    (tag, payload), = data.items()
    if extra and tag in extra:
        return extra[tag](payload)
    if tag == "__tuple__" and type(payload) is list:
        return tuple(decode(v, depth + 1, extra) for v in payload)
    if tag == "__set__" and type(payload) is list:
        items = [decode(v, depth + 1, extra) for v in payload]
        if not all(type(v) in (bool, int, float, str, tuple) for v in items):
            raise WireError("a set may only hold numbers, strings and tuples")
        return frozenset(items)
    if tag == "__dict__" and type(payload) is dict:
        return {str(k): decode(v, depth + 1, extra) for k, v in payload.items()}
    if tag == "__ndarray__" and type(payload) is dict:
        return _decode_array(payload)
    raise WireError(f"unexpected tag {tag!r}")


def _decode_array(payload: dict) -> np.ndarray:
    dtype, shape = payload.get("dtype"), payload.get("shape")
    if dtype not in DTYPES or type(shape) is not list or not all(type(n) is int and n >= 0 for n in shape):
        raise WireError(f"an array with dtype {dtype!r} and shape {shape!r}")
    raw = base64.b64decode(str(payload.get("b64", "")), validate=True)
    array = np.frombuffer(raw, dtype=np.dtype(dtype).newbyteorder("<"))
    if array.size != int(np.prod(shape)):
        raise WireError(f"an array of {array.size} values for shape {tuple(shape)}")
    return array.astype(np.dtype(dtype)).reshape(shape)


def dumps(message: Any) -> bytes:
    """One message as one line of JSON (NaN and infinities allowed)."""
    return json.dumps(message, separators=(",", ":")).encode() + b"\n"


def loads(line: bytes) -> dict:
    """Parses one message line; WireError unless it is a JSON object."""
    try:
        message = json.loads(line)
    except ValueError as error:
        raise WireError(f"a message that is not JSON ({error})") from None
    if type(message) is not dict:
        raise WireError("a message that is not a JSON object")
    return message


def rigid_transform(X) -> Tagged:
    """A RigidTransform (or a 4x4 matrix) for the worker, which rebuilds a RigidTransform."""
    matrix = X.GetAsMatrix4() if hasattr(X, "GetAsMatrix4") else np.asarray(X, float)
    return Tagged({"__rigid_transform__": np.asarray(matrix, float).tolist()})


def geofence(fence) -> Tagged | None:
    """A ``bimanual.planning.qcqp.Geofence`` (or None) for the worker."""
    if fence is None:
        return None
    return Tagged({"__geofence__": {"normal": np.asarray(fence.normal, float).tolist(),
                                    "offset": float(fence.offset), "margin": float(fence.margin)}})

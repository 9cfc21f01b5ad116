"""Small helpers shared by the exercises' cases."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from bimanual.course.grading import Failed, Plot


def expect(condition: Any, message: str, figure: Callable[[], Plot] | None = None) -> None:
    """Raises ``Failed(message)`` unless ``condition`` holds (unlike ``assert``, also under ``python -O``),
    with the counterexample ``figure()`` draws, if given."""
    if not condition:
        raise Failed(message, figure=figure() if figure is not None else None)


def given(value: Any, what: str) -> Any:
    """The value, or Failed when it is None (the TODO is not done yet)."""
    expect(value is not None, f"{what} is None: the TODO is not done yet")
    return value


def array(value: Any, what: str, shape: tuple | None = None) -> np.ndarray:
    """The value as a finite float array of ``shape`` (None: any), or Failed saying what it is instead."""
    given(value, what)
    ok = isinstance(value, (np.ndarray, list, tuple, int, float)) and not isinstance(value, bool)
    expect(ok, f"{what}: expected numbers, got a {type(value).__name__}")
    try:
        out = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise Failed(f"{what}: expected an array of numbers, got {str(value)[:60]}") from None
    if shape is not None:
        expect(out.shape == shape, f"{what}: expected shape {shape}, got {out.shape}")
    expect(np.all(np.isfinite(out)), f"{what}: not every value is finite")
    return out

"""Meshcat slider explorers for the notebooks: drag a slider, the scene redraws.

An explorer is a set of named sliders and an update function that redraws Meshcat (and may
print) for one set of slider values. In a browser, :func:`run_explorer` polls the sliders and
calls the update whenever a value changes, until **Stop** is pressed or the timeout passes. In
short mode (the tests, ``is_short_mode()``) it calls the update once for each of a few fixed
values and returns, so the notebook runs unattended under nbmake.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from pydrake.geometry import Meshcat

from bimanual.station.visualization import is_short_mode

STOP_BUTTON = "Stop explorer"


@dataclass(frozen=True)
class Slider:
    """One Meshcat slider: its range, step and starting value (in the slider's units)."""

    name: str
    low: float
    high: float
    step: float
    value: float

    def __post_init__(self) -> None:
        if not (self.low <= self.value <= self.high) or self.step <= 0:
            raise ValueError(f"slider {self.name!r}: need low <= value <= high and step > 0, got "
                             f"low={self.low}, value={self.value}, high={self.high}, step={self.step}")


def run_explorer(
    meshcat: Meshcat,
    sliders: Sequence[Slider],
    update: Callable[[dict[str, float]], None],
    fixed: Sequence[Mapping[str, float]] = (),
    timeout_s: float = 120.0,
    short: bool | None = None,
    poll_s: float = 0.05,
) -> list[dict[str, float]]:
    """Runs an explorer: sliders in Meshcat drive ``update`` until Stop, or fixed values in short mode.

    Args:
        meshcat: The Meshcat that shows the sliders and the scene.
        sliders: The sliders, in the order Meshcat lists them.
        update: Redraws for one set of values, ``{slider name: value}``.
        fixed: Values tried in short mode, each a partial ``{name: value}`` over the defaults.
        timeout_s: In a browser, how long the explorer runs without a Stop.
        short: Short mode; ``None`` reads ``is_short_mode()``.
        poll_s: How often the sliders are read.

    Returns:
        Every set of values ``update`` was called with, in order.
    """
    defaults = {s.name: s.value for s in sliders}
    unknown = sorted({k for values in fixed for k in values} - set(defaults))
    if unknown:
        raise ValueError(f"fixed slider values name unknown sliders {unknown}; sliders are {sorted(defaults)}")
    seen: list[dict[str, float]] = []

    def call(values: dict[str, float]) -> None:
        seen.append(dict(values))
        update(dict(values))

    if is_short_mode() if short is None else short:
        for values in [{}, *fixed]:
            call({**defaults, **values})
        return seen
    for s in sliders:
        meshcat.AddSlider(s.name, s.low, s.high, s.step, s.value)
    meshcat.AddButton(STOP_BUTTON)
    try:
        print(f"Drag the sliders in Meshcat ({meshcat.web_url()}); press '{STOP_BUTTON}' to finish.")
        current = {name: meshcat.GetSliderValue(name) for name in defaults}
        call(current)
        end = time.monotonic() + timeout_s
        while meshcat.GetButtonClicks(STOP_BUTTON) == 0 and time.monotonic() < end:
            values = {name: meshcat.GetSliderValue(name) for name in defaults}
            if values != current:
                current = values
                call(current)
            time.sleep(poll_s)
    finally:
        for name in defaults:
            meshcat.DeleteSlider(name)
        meshcat.DeleteButton(STOP_BUTTON)
    return seen

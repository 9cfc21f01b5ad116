"""Counterexamples drawn by the scoring process: a failed case's picture, from plain values only.

A case that fails raises ``Failed(message, figure=Plot(draw, values))``. ``render`` passes the values
through the wire (``wire.encode`` / ``decode``: numbers, strings, arrays, lists, dicts) before
``draw(fig, **values)`` sees them, so a drawing never touches anything of the student's but data,
and draws with matplotlib's Agg canvas (no display, no pyplot state). The report embeds the PNG in
Gradescope's results.json as an HTML ``<img>``; ``python -m bimanual grade --figures DIR`` also
writes the files.
"""

from __future__ import annotations

import dataclasses as dc
import io
import json
from collections.abc import Callable
from typing import Any

import bimanual.course.grading.wire as wire

FIGSIZE_IN, DPI = (6.4, 4.4), 90
"""The size of a counterexample's picture (inches) and its resolution."""


@dc.dataclass(frozen=True)
class Plot:
    """A counterexample to draw: ``draw(fig, **values)`` with ``values`` plain data.

    Attributes:
        draw: The bundle's drawing function; it adds axes to a matplotlib ``Figure``.
        values: What it draws (only what ``wire.encode`` accepts).
    """

    draw: Callable[..., None]
    values: dict[str, Any]


def plain(values: dict[str, Any]) -> dict[str, Any]:
    """The values as they come back from the wire (WireError for anything that is not plain data)."""
    return wire.decode(json.loads(wire.dumps(wire.encode(dict(values)))))


def render(plot: Plot) -> bytes:
    """Draws a counterexample; returns the PNG's bytes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    values = plain(plot.values)
    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    plot.draw(fig, **values)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    return buffer.getvalue()

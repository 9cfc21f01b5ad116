"""State machines as data: an Enum of modes, one transition table, and the loop that runs it.

Every controller in the package is written the same way::

    class Giver(Enum):
        CHOOSE = "choose"
        PICK = "pick"
        ...

    TABLE = (
        #          from          guard (pure: reads, never acts)     to          action            label
        Transition(Giver.CHOOSE, lambda p: p.grasp is not None,       Giver.PICK, start_pick,       "grasp found"),
        Transition(Giver.PICK,   lambda p: p.plan_done and p.holding, Giver.CARRY, start_carry,     "holds"),
        ...
    )

Each control step the controller gathers what it senses into a percepts object, then ``fire``
returns the first row out of the current mode whose guard holds; the controller runs that row's
action (which plans the next motion) and enters its target. A mode may also have an *activity*
(``Activity``): work done on every step spent in the mode, such as looking for a grasp, whose
result the guards then read. Guards never act, so a reader sees every way out of a mode in one
place, a test can drive the table with hand-made percepts, and ``draw`` renders the very table
the controller runs.
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Callable, Sequence
from enum import Enum
from typing import Any


@dc.dataclass(frozen=True)
class Transition:
    """One row of a transition table.

    Attributes:
        source: The mode the row leaves.
        guard: Whether to take it, from the step's percepts; pure (reads, never acts).
        target: The mode it enters.
        action: What to do on the way (plan a motion, raise a signal, record a failure), called
            as ``action(percepts)``; None for nothing.
        label: What the diagram prints on the arrow.
    """

    source: Enum
    guard: Callable[[Any], bool]
    target: Enum
    action: Callable[[Any], None] | None = None
    label: str = ""


@dc.dataclass(frozen=True)
class Activity:
    """Work a controller does on every step it spends in a mode, before the guards are read.

    Attributes:
        mode: The mode.
        run: Called as ``run(percepts)``; it may look (perceive, search for a grasp) and store
            what it found on the percepts for the guards.
        label: What the diagram prints inside the mode ("do: ...").
    """

    mode: Enum
    run: Callable[[Any], None]
    label: str = ""


def fire(table: Sequence[Transition], mode: Enum, percepts: Any) -> Transition | None:
    """Returns the first row out of ``mode`` whose guard holds, or None to stay.

    Args:
        table: The transition table, in priority order.
        mode: The current mode.
        percepts: What the controller senses this step (the guards' only input).

    Returns:
        The row to take, or None.
    """
    for row in table:
        if row.source is mode and row.guard(percepts):
            return row
    return None


def step(table: Sequence[Transition], activities: Sequence[Activity], mode: Enum, percepts: Any) -> Transition | None:
    """Runs one control step: the mode's activity, then the first row whose guard holds and its action.

    Args:
        table: The transition table.
        activities: The modes' activities (at most one per mode).
        mode: The current mode.
        percepts: What the controller senses this step.

    Returns:
        The row taken (the caller enters ``row.target``), or None to stay.
    """
    for activity in activities:
        if activity.mode is mode:
            activity.run(percepts)
    row = fire(table, mode, percepts)
    if row is not None and row.action is not None:
        row.action(percepts)
    return row


def check_table(table: Sequence[Transition], modes: type[Enum], initial: Enum,
                exits: tuple[type[Enum], ...] = ()) -> None:
    """Checks a table against its modes: every row uses them and every mode is reachable.

    Args:
        table: The transition table.
        modes: Its modes.
        initial: The mode it starts in.
        exits: Other machines' mode Enums its rows may enter (e.g. the other role's).

    Raises:
        ValueError: naming the row's mode that is not a member of ``modes``, or the unreachable modes.
    """
    for row in table:
        for end, allowed in ((row.source, (modes,)), (row.target, (modes, *exits))):
            if not isinstance(end, allowed):
                raise ValueError(f"transition '{row.label}' uses {end!r}, not a mode of {modes.__name__}")
    unreachable = set(modes) - set(reachable(table, initial))
    if unreachable:
        names = ", ".join(sorted(m.name for m in unreachable))
        raise ValueError(f"{modes.__name__}: modes not reachable from {initial.name}: {names}")


def reachable(table: Sequence[Transition], initial: Enum) -> list[Enum]:
    """Returns the modes reachable from ``initial``, in breadth-first order."""
    order, frontier = [initial], [initial]
    while frontier:
        frontier = [row.target for mode in frontier for row in table
                    if row.source is mode and row.target not in order]
        frontier = list(dict.fromkeys(frontier))
        order += frontier
    return order


def to_dot(table: Sequence[Transition], activities: Sequence[Activity] = (), name: str = "modes") -> str:
    """Returns the table as Graphviz DOT source (render with ``dot -Tsvg``)."""
    lines = [f"digraph {name} {{", "  rankdir=LR; node [shape=box, style=rounded];"]
    doing = {a.mode: a.label for a in activities}
    modes = list(dict.fromkeys([m for row in table for m in (row.source, row.target)]))
    for mode in modes:
        label = mode.name + (f"\\ndo: {doing[mode]}" if doing.get(mode) else "")
        lines.append(f'  {mode.name} [label="{label}"];')
    for row in table:
        lines.append(f'  {row.source.name} -> {row.target.name} [label="{row.label}"];')
    lines.append("}")
    return "\n".join(lines)


def layout(table: Sequence[Transition], initial: Enum) -> dict[Enum, tuple[float, float]]:
    """Returns a position per mode for drawing: column = breadth-first depth from ``initial``.

    Modes of the table not reachable from ``initial`` (another machine's, entered by a row) go in
    one more column on the right.
    """
    depth = {initial: 0}
    for mode in reachable(table, initial):
        for row in table:
            if row.source is mode and row.target not in depth:
                depth[row.target] = depth[mode] + 1
    last = max(depth.values()) + 1
    for row in table:
        for mode in (row.source, row.target):
            depth.setdefault(mode, last)
    columns: dict[int, list[Enum]] = {}
    for mode, d in depth.items():
        columns.setdefault(d, []).append(mode)
    return {mode: (float(d), -float(i) + 0.5 * (len(column) - 1))
            for d, column in columns.items() for i, mode in enumerate(column)}


def draw(table: Sequence[Transition], initial: Enum, activities: Sequence[Activity] = (), ax=None,
         title: str = ""):
    """Draws the table with matplotlib: a box per mode, an arrow per row labelled with its guard.

    Args:
        table: The transition table.
        initial: The mode the machine starts in (leftmost).
        activities: Printed inside their modes.
        ax: A matplotlib Axes (default: a new figure's).
        title: The plot's title.

    Returns:
        The Axes.
    """
    import matplotlib.pyplot as plt

    position = layout(table, initial)
    if ax is None:
        width = 3.2 * (1 + max(x for x, _ in position.values()))
        height = 1.6 * (1 + max(-y for _, y in position.values()) - min(-y for _, y in position.values()))
        _, ax = plt.subplots(figsize=(min(width, 24), max(height, 3)))
    doing = {a.mode: a.label for a in activities}
    for mode, (x, y) in position.items():
        text = mode.name + (f"\ndo: {doing[mode]}" if doing.get(mode) else "")
        ax.text(x, y, text, ha="center", va="center", fontsize=8, zorder=3,
                bbox={"boxstyle": "round", "facecolor": "#e8f0fe" if mode is not initial else "#c6f6d5"})
    xs, ys = [p[0] for p in position.values()], [p[1] for p in position.values()]
    ax.set_xlim(min(xs) - 0.7, max(xs) + 0.7)
    ax.set_ylim(min(ys) - 0.8, max(ys) + 0.8)
    to_display, to_data = ax.transData.transform, ax.transData.inverted().transform
    seen: dict[tuple[Enum, Enum], int] = {}
    for row in table:
        (x0, y0), (x1, y1) = position[row.source], position[row.target]
        k = seen[row.source, row.target] = seen.get((row.source, row.target), -1) + 1
        if row.source is row.target:  # a row that stays: its label above the mode
            ax.text(x0, y0 + 0.3 + 0.15 * k, f"\u21ba {row.label}", ha="center", fontsize=6, color="#333")
            continue
        bend = 0.2 + 0.25 * k  # rows between the same two modes bend apart
        ax.annotate("", xy=(x1, y1), xytext=(x0, y0), zorder=1,
                    arrowprops={"arrowstyle": "->", "color": "#555", "shrinkA": 18, "shrinkB": 18,
                                "connectionstyle": f"arc3,rad={bend}"})
        # The arc's midpoint: matplotlib's arc3 puts its control point rad * (dy, -dx) from the chord's
        # midpoint, in display coordinates.
        (u0, v0), (u1, v1) = to_display((x0, y0)), to_display((x1, y1))
        x_mid, y_mid = to_data((0.5 * (u0 + u1) + 0.5 * bend * (v1 - v0), 0.5 * (v0 + v1) - 0.5 * bend * (u1 - u0)))
        ax.text(x_mid, y_mid, row.label, ha="center", va="center", fontsize=6, color="#333", zorder=2,
                bbox={"boxstyle": "round,pad=0.1", "facecolor": "white", "edgecolor": "none", "alpha": 0.8})
    ax.set_axis_off()
    if title:
        ax.set_title(title)
    return ax

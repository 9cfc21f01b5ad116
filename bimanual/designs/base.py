"""What every design's ``build`` returns: the controllers' interface to the trial runner.

A design adds its controllers to a builder that already holds the station and returns a
``Controllers`` object, which the runner asks whether the work is finished and, afterwards, for
the controllers' own measurements (``ControllerStats``).
"""

from __future__ import annotations

import dataclasses as dc
from typing import Protocol

from pydrake.systems.framework import Context, Diagram


@dc.dataclass
class ControllerStats:
    """What a design's controllers measured about themselves during a trial.

    Attributes:
        idle_time_s: {arm: simulated time it spent with nothing to do (s)}.
        grasp_compute_s: Wall-clock durations of the grasp searches (s).
        plan_compute_s: Wall-clock durations of the motion planning (s).
        failure: The controllers' own reason when they gave up, or None.
        finish_time_s: When the controllers declared the work done (simulated s), or None.
        notes: Design-specific facts for the trial's record.
    """

    idle_time_s: dict[str, float] = dc.field(default_factory=lambda: {"left": 0.0, "right": 0.0})
    grasp_compute_s: list[float] = dc.field(default_factory=list)
    plan_compute_s: list[float] = dc.field(default_factory=list)
    failure: str | None = None
    finish_time_s: float | None = None
    notes: dict = dc.field(default_factory=dict)


class Controllers(Protocol):
    """What a design's ``build`` returns."""

    def finished(self, root_context: Context) -> bool:
        """True once every controller has nothing left to do (the runner then stops)."""

    def stats(self) -> ControllerStats:
        """The controllers' own measurements, read after the simulation."""


class UntilDone:
    """Plan-following controllers as the runner sees them: finished once every arm of each is in
    the mode ``done`` with its plan over; they report no measurements but ``notes``.

    Args:
        controllers: {name: controller}, each with ``memories(context)`` ({arm: ArmMemory}).
        done: The mode of an arm with nothing left to do.
        notes: Facts for the trial's record (e.g. ``exempt_objects``).
    """

    def __init__(self, controllers: dict, done, notes: dict | None = None):
        self.controllers, self.done, self.notes = controllers, done, dict(notes or {})

    def finished(self, root_context: Context) -> bool:
        t = root_context.get_time()
        return all(m.mode is self.done and m.plan_done(t) for c in self.controllers.values()
                   for m in c.memories(c.GetMyContextFromRoot(root_context)).values())

    def stats(self) -> ControllerStats:
        return ControllerStats(notes=dict(self.notes))


def input_sources(diagram: Diagram, system) -> dict[str, tuple[str, str]]:
    """Returns what feeds each input port of a system inside a diagram.

    Used to check what a design's controllers can know: {input port name: (source system name,
    source output port name)}; unconnected inputs are absent.
    """
    sources = {}
    for (sink, input_index), (source, output_index) in diagram.connection_map().items():
        if sink is system:
            sources[system.get_input_port(input_index).get_name()] = (
                source.get_name(), source.get_output_port(output_index).get_name())
    return sources

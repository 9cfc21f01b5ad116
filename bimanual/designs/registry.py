"""The registry of controller designs: each by name, with the tasks it can attempt and why not the others.

A design's ``build`` function adds its controllers to a builder that already holds the station
and returns a ``Controllers`` object (``bimanual.designs.base``).
"""

from __future__ import annotations

import dataclasses as dc
from typing import Callable

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

from bimanual.designs.base import Controllers
from bimanual.designs.geofenced.controller import build as build_geofenced
from bimanual.designs.signaling.design import build as build_signaling
from bimanual.designs.single.clearance_points import build as build_single_clearance
from bimanual.designs.single.controller import build as build_single
from bimanual.designs.single_joint.controller import build as build_single_joint
from bimanual.station.scenario import Scenario


BuildFunction = Callable[[DiagramBuilder, Diagram, Scenario, "object", np.random.Generator], Controllers]


@dc.dataclass(frozen=True)
class Design:
    """A registered controller design.

    Attributes:
        name: The design's name on the command line.
        summary: One line for listings.
        tasks: The tasks it can attempt.
        cannot: {task: why not} for the tasks it cannot attempt.
        build: Adds its controllers: ``build(builder, station, scenario, spawn, rng, **params)``.
    """

    name: str
    summary: str
    tasks: tuple[str, ...]
    cannot: dict[str, str]
    build: BuildFunction


DESIGNS: dict[str, Design] = {}


def register(design: Design) -> None:
    """Adds a design to the registry (names are unique)."""
    if design.name in DESIGNS:
        raise ValueError(f"design '{design.name}' is registered twice")
    DESIGNS[design.name] = design


def get_design(name: str) -> Design:
    """Returns the design called ``name``.

    Raises:
        ValueError: listing the valid design names.
    """
    if name not in DESIGNS:
        raise ValueError(f"unknown design '{name}'; valid designs: {', '.join(DESIGNS) or '(none)'}")
    return DESIGNS[name]


def check_design_can_do(design: Design, task_name: str) -> None:
    """Raises ValueError (with the design's reason and the tasks it can do) if it cannot."""
    if task_name not in design.tasks:
        reason = design.cannot.get(task_name, "it was not built for it")
        raise ValueError(
            f"design '{design.name}' cannot attempt task '{task_name}': {reason}; "
            f"it can attempt: {', '.join(design.tasks)}"
        )


register(Design(
    name="geofenced",
    summary="separate controllers with workspace assumptions (geofence, safe locations, pre-planned paths)",
    tasks=("shared_bin",),
    cannot={
        "handover": "its controllers share nothing, so one cannot know when the other holds the object",
        "crossing": ("its workspace is one source bin that the geofence splits between the arms, and one destination; "
                     "in crossing each arm has a source bin of its own and delivers into the other arm's, which its "
                     "controllers were not written for"),
        "crossing_side_by_side": ("its workspace is one source bin that the geofence splits between the arms; in "
                                  "crossing_side_by_side each arm has a source bin of its own and delivers into the "
                                  "other arm's"),
    },
    build=build_geofenced,
))


_SINGLE_CANNOT = {
    "handover": ("its state machine only picks from a bin and drops into a bin: it has no hand-over modes (offer the "
                 "object in the zone, take it with the hand-over grasp of Eq. 1, let go once the other arm holds it), "
                 "it reads no hand-over zone camera, and its joint plans keep the grippers at least d = 0.25 m apart "
                 "where a hand-over must bring them together"),
}
register(Design(
    name="single",
    summary="one controller for both arms: joint state machine, QCQP joint paths (Algorithm 2)",
    tasks=("crossing", "shared_bin", "crossing_side_by_side"),
    cannot=_SINGLE_CANNOT,
    build=build_single,
))
register(Design(
    name="single_clearance",
    summary="the single controller with the paper's baseline joint paths: hand-designed clearance points",
    tasks=("crossing",),
    cannot={
        **_SINGLE_CANNOT,
        "shared_bin": ("its clearance points are hand-designed for moves between two bins side by side: in shared_bin "
                       "one joint plan carries one arm from the bin in front to the bin behind while the other enters "
                       "the source bin, and the baseline sends every moving arm through its clearance point between "
                       "the bases, both at once, with nothing keeping them apart"),
        "crossing_side_by_side": ("its clearance points keep only the grippers apart: with the bases side by side "
                                  "each arm reaches across the other, and the baseline sends both through their "
                                  "points at once, links crossing, with no whole-arm check"),
    },
    build=build_single_clearance,
))
register(Design(
    name="single_joint",
    summary="the single controller with both arms' swaps planned and commanded in joint space, whole arms apart",
    tasks=("crossing", "crossing_side_by_side"),
    cannot={
        **_SINGLE_CANNOT,
        "shared_bin": ("its joint moves end at goals near the drop-off and survey poses: in shared_bin both arms pick "
                       "from one bin, where the single design's fence and turn-taking keep them apart, and its "
                       "together-only schedule has no turns"),
    },
    build=build_single_joint,
))
register(Design(
    name="signaling",
    summary="separate controllers with a communication channel (in_position / grasped): mid-air hand-over",
    tasks=("handover",),
    cannot={
        "shared_bin": "its GIVER/RECEIVER state machine passes one object between the arms; it never shares a bin",
        "crossing": "it passes objects through the hand-over zone instead of crossing into the other arm's bin",
        "crossing_side_by_side": ("it passes objects through the hand-over zone instead of crossing into the other "
                                  "arm's bin"),
    },
    build=build_signaling,
))

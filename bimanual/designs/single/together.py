"""Design variant ``single_together``: the paper's unchecked simultaneous swap.

The single controller with ``schedule="together"``: both arms carry at once along the jointly
planned (fenced) QCQP paths, and return at once, whatever their links do. In ``crossing`` the arms
face each other across the bins and the whole-arm check passes anyway, so the default schedule
``checked`` moves them the same way; with the bases side by side the links would meet, which
end-effector planning cannot see. ``benchmarks/single_schedule.py`` registers it in its own
process and measures how often the arms touch; the command line does not list it.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

from bimanual.designs.single.controller import SingleControllers, SingleParams
from bimanual.designs.single.controller import build as build_single
from bimanual.station.scenario import Scenario


def build(builder: DiagramBuilder, station: Diagram, scenario: Scenario, spawn, rng: np.random.Generator,
          params: SingleParams | None = None) -> SingleControllers:
    """Adds the single controller with both arms moving together, unchecked (see ``controller.build``)."""
    return build_single(builder, station, scenario, spawn, rng, params or SingleParams(schedule="together"))

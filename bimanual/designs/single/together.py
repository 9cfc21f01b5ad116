"""Design variant ``single_together``: the single controller with the paper's unchecked swap.

Both arms carry at once along the jointly planned paths, and return at once, whatever their
links do (``schedule="together"``). ``benchmarks/single_schedule.py`` registers it in its own
process to measure how often the arms touch; the command line does not list it.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

from bimanual.designs.single.controller import SingleControllers
from bimanual.designs.single.controller import build as build_single
from bimanual.designs.single.params import SingleParams
from bimanual.station.scenario import Scenario


def build(builder: DiagramBuilder, station: Diagram, scenario: Scenario, spawn, rng: np.random.Generator,
          params: SingleParams | None = None) -> SingleControllers:
    """Adds the single controller with both arms moving together, unchecked (see ``controller.build``)."""
    return build_single(builder, station, scenario, spawn, rng, params or SingleParams(schedule="together"))

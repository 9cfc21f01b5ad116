"""Design ``single_clearance``: the single controller with the paper's baseline planner.

The same controller as ``bimanual.designs.single.controller`` (state machine, grasps, timing), but its
joint paths pass each moving arm through a hand-designed clearance point (``plan_clearance_point``)
instead of Algorithm 2, so the two can be benchmarked side by side from the command line.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

from bimanual.station.scenario import Scenario
from bimanual.designs.single.controller import SingleControllers, SingleParams
from bimanual.designs.single.controller import build as build_single


def build(builder: DiagramBuilder, station: Diagram, scenario: Scenario, spawn, rng: np.random.Generator,
          params: SingleParams = SingleParams(planner="clearance")) -> SingleControllers:
    """Adds the single controller with clearance-point joint paths (see ``single_controller.build``)."""
    return build_single(builder, station, scenario, spawn, rng, params)

"""Design ``single_clearance``: the single controller with the paper's baseline planner.

The same controller (state machines, grasps, timing), but its joint paths pass each moving arm
through a hand-designed clearance point (``plan_clearance_point``) instead of Algorithm 2.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

from bimanual.station.scenario import Scenario
from bimanual.designs.single.controller import SingleControllers
from bimanual.designs.single.controller import build as build_single
from bimanual.designs.single.params import SingleParams


def build(builder: DiagramBuilder, station: Diagram, scenario: Scenario, spawn, rng: np.random.Generator,
          params: SingleParams = SingleParams(planner="clearance")) -> SingleControllers:
    """Adds the single controller with clearance-point joint paths (see ``controller.build``)."""
    return build_single(builder, station, scenario, spawn, rng, params)

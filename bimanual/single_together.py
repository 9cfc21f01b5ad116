"""Design variant ``single_together``: the single controller with the paper's simultaneous swap.

The same controller as ``bimanual.single_controller``, with ``schedule="together"``: both arms
carry at once along the jointly planned (fenced) QCQP paths, and return at once. In ``crossing``
the links can touch, which end-effector planning cannot see; ``benchmarks/single_schedule.py``
measures how often. It is not registered as a design of its own (the benchmark registers it in
its process), so the command line lists the two designs the README compares.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

from bimanual.scenario import Scenario
from bimanual.single_controller import SingleControllers, SingleParams
from bimanual.single_controller import build as build_single


def build(builder: DiagramBuilder, station: Diagram, scenario: Scenario, spawn, rng: np.random.Generator,
          params: SingleParams = SingleParams(schedule="together")) -> SingleControllers:
    """Adds the single controller with both arms moving together (see ``single_controller.build``)."""
    return build_single(builder, station, scenario, spawn, rng, params)

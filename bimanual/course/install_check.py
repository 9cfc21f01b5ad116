"""`python -m bimanual check`: verify an install, offline, one line per check."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np


@dataclass
class CheckResult:
    """The outcome of one install check."""

    name: str
    ok: bool
    detail: str
    seconds: float


def check_models_offline() -> str:
    """Parses every bundled model with ``drake_models`` absent from the package map."""
    from pydrake.multibody.plant import MultibodyPlant

    from bimanual.station.models import BUNDLED_MODELS, make_parser

    plant = MultibodyPlant(time_step=0.0)
    parser = make_parser(plant, canonical=False)
    parser.SetAutoRenaming(True)
    if parser.package_map().Contains("drake_models"):
        raise RuntimeError("the default parser still maps package://drake_models")
    for uri in BUNDLED_MODELS.values():
        parser.AddModels(url=uri)
    plant.Finalize()
    return f"{len(BUNDLED_MODELS)} bundled models parse with no drake_models package"


def check_station_and_camera() -> str:
    """Builds the handover station and renders one depth image."""
    from bimanual.station.scenario import load_scenario
    from bimanual.station.builder import make_station

    scenario = load_scenario("handover")
    station = make_station(scenario)
    context = station.CreateDefaultContext()
    camera = scenario.cameras[0].name
    depth = station.GetOutputPort(f"{camera}.depth_image").Eval(context).data
    seen = float(np.isfinite(depth).mean())
    if seen < 0.5:
        raise RuntimeError(f"{camera} rendered a depth image with only {seen:.0%} valid pixels")
    return f"handover station built; {camera} sees {seen:.0%} of its pixels"


def check_meshcat() -> str:
    """Starts pydrake's Meshcat server."""
    from bimanual.station.visualization import start_meshcat

    meshcat = start_meshcat()
    return f"Meshcat at {meshcat.web_url()}"


CHECKS: tuple[tuple[str, Callable[[], str]], ...] = (
    ("models resolve offline", check_models_offline),
    ("a station builds and a camera renders", check_station_and_camera),
    ("Meshcat starts", check_meshcat),
)


def run_checks() -> list[CheckResult]:
    """Runs every check; a check that raises fails with its message.

    Returns:
        One result per check, in order.
    """
    results = []
    for name, check in CHECKS:
        start = time.perf_counter()
        try:
            detail, ok = check(), True
        except Exception as error:  # a failed check reports, it does not stop the others
            detail, ok = f"{type(error).__name__}: {error}", False
        results.append(CheckResult(name, ok, detail, time.perf_counter() - start))
    return results

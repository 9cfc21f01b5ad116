"""Replays open framed on the work, and trials accept a design written outside the registry."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant

from bimanual.designs.registry import get_design
from bimanual.evaluation.runner import build_trial
from bimanual.station.builder import make_station, station_plant
from bimanual.station.visualization import export_replay, frame_work, work_points


@pytest.mark.parametrize("scenario", ["shared_bin", "handover", "crossing"])
def test_frame_work_looks_at_the_arms_and_hides_the_camera_bodies(meshcat, scenario):
    meshcat.Delete()
    station = make_station(scenario, meshcat=meshcat)
    plant = station_plant(station)
    points = work_points(plant, plant.CreateDefaultContext())
    framing = frame_work(meshcat, plant)
    bases = np.array([p for name, p in points.items() if name.startswith("iiwa")])
    spread = np.ptp(np.array(list(points.values())), axis=0)
    assert np.allclose(framing.target[:2], 0.5 * (np.min(list(points.values()), axis=0)
                                                  + np.max(list(points.values()), axis=0))[:2])
    distance = np.linalg.norm(framing.camera - framing.target)
    assert 0.8 * np.linalg.norm(spread) < distance < 3.0 * np.linalg.norm(spread) + 1.0
    # square-on to the line between the bases (turned by less than 45 degrees)
    u, view = bases[1] - bases[0], framing.camera - framing.target
    assert abs(u[:2] @ view[:2]) < np.cos(np.radians(45)) * np.linalg.norm(u[:2]) * np.linalg.norm(view[:2])
    cameras = [name for name in framing.hidden if "camera_" in name]
    assert len(cameras) == 6 or len(cameras) == 9
    assert {"/Grid", "/Axes"} <= set(framing.hidden)


class RecordingMeshcat:
    """Records the Meshcat calls ``frame_work`` and ``export_replay`` make."""

    def __init__(self):
        self.calls: list[tuple] = []

    def SetCameraPose(self, camera, target):
        self.calls.append(("camera", tuple(camera), tuple(target)))

    def SetProperty(self, path, name, value):
        self.calls.append(("property", path, name, value))

    def StaticHtml(self):
        self.calls.append(("html",))
        return "<html></html>"


def test_export_replay_hides_the_framed_paths_again(tmp_path):
    station = make_station("shared_bin")
    meshcat = RecordingMeshcat()
    framing = frame_work(meshcat, station_plant(station))
    meshcat.calls.clear()  # a visualizer's initialization would now redraw them, visible
    export_replay(meshcat, tmp_path / "replay.html")
    hidden = [call[1] for call in meshcat.calls if call[:1] == ("property",) and call[2:] == ("visible", False)]
    assert sorted(hidden) == sorted(framing.hidden)
    assert meshcat.calls[-1] == ("html",)


def test_work_points_needs_two_arms():
    plant = MultibodyPlant(0.0)
    plant.Finalize()
    with pytest.raises(ValueError, match="two iiwa"):
        work_points(plant, plant.CreateDefaultContext())


def test_build_trial_takes_a_design_object():
    design = dc.replace(get_design("geofenced"), name="my_geofenced")
    trial = build_trial(design, "shared_bin", seed=0)
    assert trial.design is design and trial.controllers.finished(trial.simulator.get_context()) is False
    with pytest.raises(ValueError, match="cannot attempt task 'handover'"):
        build_trial(design, "handover", seed=0)

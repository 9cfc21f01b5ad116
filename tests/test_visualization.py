"""Meshcat helpers and the demo: short-mode parsing, recorded self-contained replays, triads,
joint sliders, and a demo run in which both arms move."""

from __future__ import annotations

import base64
import re

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.meshcat import JointSliders
from pydrake.systems.framework import DiagramBuilder

from bimanual.course import demo
from bimanual.station.scenario import load_scenario
from bimanual.station.builder import connect_constant_commands, default_commands, make_station, station_plant
from bimanual.station.visualization import (
    SHORT_MODE_ENV,
    add_joint_sliders,
    draw_triad,
    export_replay,
    find_meshcat_visualizers,
    is_short_mode,
    simulate_and_record,
    start_meshcat,
)


@pytest.mark.parametrize(
    "value, expected",
    [("1", True), ("true", True), ("YES", True), (" yes ", True), ("0", False), ("", False), ("false", False)],
)
def test_is_short_mode_parses(monkeypatch, value, expected):
    monkeypatch.setenv(SHORT_MODE_ENV, value)
    assert is_short_mode() is expected


def test_is_short_mode_unset_is_false(monkeypatch):
    monkeypatch.delenv(SHORT_MODE_ENV, raising=False)
    assert is_short_mode() is False


@pytest.mark.parametrize("value", ["2", "on", "maybe"])
def test_is_short_mode_rejects_other_values(monkeypatch, value):
    monkeypatch.setenv(SHORT_MODE_ENV, value)
    with pytest.raises(ValueError, match=SHORT_MODE_ENV):
        is_short_mode()


def test_start_meshcat_reuses_one_server():
    first = start_meshcat()
    assert start_meshcat() is first
    assert first.web_url().startswith("http://")


def _station_diagram(meshcat):
    scenario = load_scenario("handover")
    station = make_station(scenario, meshcat=meshcat)
    builder = DiagramBuilder()
    builder.AddSystem(station)
    connect_constant_commands(builder, station, default_commands(station, scenario))
    return builder.Build()


def test_export_replay_writes_self_contained_html(meshcat, tmp_path):
    meshcat.Delete()
    diagram = _station_diagram(meshcat)
    assert len(find_meshcat_visualizers(diagram)) == 1  # found inside the nested station
    simulator = simulate_and_record(diagram, meshcat, 0.2)
    assert simulator.get_context().get_time() == pytest.approx(0.2)
    assert meshcat.HasPath("/drake/visualizer/iiwa_left")

    path = export_replay(meshcat, tmp_path / "sub" / "dir" / "replay.html")
    assert path.is_absolute() and path.is_file()
    html = path.read_text(encoding="utf-8")
    assert len(html) > 500_000  # the viewer's JavaScript, the meshes and the animation
    assert html.lstrip().lower().startswith("<!doctype html") or "<html" in html[:1000].lower()
    # Self-contained: no external scripts, stylesheets or images.
    assert not re.search(r"<script[^>]*\bsrc\s*=", html, re.IGNORECASE)
    assert not re.search(r"<link[^>]*\bhref\s*=\s*[\"']?https?:", html, re.IGNORECASE)
    assert not re.search(r"<img[^>]*\bsrc\s*=\s*[\"']?https?:", html, re.IGNORECASE)
    # The scene travels as base64 msgpack commands in data: URIs, fetched by inline scripts.
    assert not re.search(r"fetch\(\s*[\"'](?!data:)", html)
    commands = [base64.b64decode(c) for c in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)]
    assert len(commands) > 20
    assert any(b"set_object" in c and b"iiwa_left" in c for c in commands)
    assert sum(b"set_animation" in c for c in commands) == 1


def test_simulate_and_record_needs_a_visualizer(meshcat):
    diagram = _station_diagram(meshcat=None)
    with pytest.raises(ValueError, match="no MeshcatVisualizer"):
        simulate_and_record(diagram, meshcat, 0.1)


def test_draw_triad_adds_three_axes(meshcat):
    meshcat.Delete("/test_triad")
    draw_triad(meshcat, "/test_triad/zone", RigidTransform([0.55, 0.0, 0.45]), length=0.2, opacity=0.5)
    for axis in "xyz":
        assert meshcat.HasPath(f"/test_triad/zone/{axis}-axis")
    meshcat.Delete("/test_triad")
    assert not meshcat.HasPath("/test_triad/zone")


def test_add_joint_sliders_does_not_block(meshcat):
    scenario = load_scenario("handover")
    station = make_station(scenario, meshcat=meshcat)
    plant = station_plant(station)
    builder = DiagramBuilder()
    builder.AddSystem(station)
    sliders = add_joint_sliders(builder, meshcat, plant)
    try:
        assert isinstance(sliders, JointSliders)
        names = meshcat.GetSliderNames()
        assert len(names) == plant.num_positions()
        assert any("iiwa_joint_1" in name for name in names)
        diagram = builder.Build()
        q = sliders.Run(diagram, timeout=0.05)  # returns at the timeout: no browser needed
        np.testing.assert_allclose(q, plant.GetPositions(plant.CreateDefaultContext()))
    finally:
        meshcat.DeleteAddedControls()


def test_demo_trajectories_are_mirrored():
    left, right = demo.reach_pose("left"), demo.reach_pose("right")
    np.testing.assert_allclose(right[[0, 2, 4, 6]], -left[[0, 2, 4, 6]])
    np.testing.assert_allclose(right[[1, 3, 5]], left[[1, 3, 5]])
    q0 = np.zeros(7)
    trajectory = demo.arm_trajectory(q0, left, 2.0)
    np.testing.assert_allclose(trajectory.value(0.0).ravel(), q0)
    np.testing.assert_allclose(trajectory.value(1.0).ravel(), left)
    np.testing.assert_allclose(trajectory.value(2.0).ravel(), q0)


def test_demo_main_writes_replay(tmp_path, capsys):
    out = tmp_path / "d.html"
    assert demo.main(["--duration", "1", "--out", out]) == 0
    printed = capsys.readouterr().out
    assert out.is_file() and out.stat().st_size > 500_000
    assert str(out.resolve()) in printed
    assert "http://" in printed
    travel = dict(re.findall(r"(iiwa_\w+) ([0-9.]+) rad", printed))
    assert set(travel) == {"iiwa_left", "iiwa_right"}
    assert all(float(t) > 0.1 for t in travel.values()), printed


def test_demo_arms_move_and_stay_apart(meshcat, tmp_path):
    result = demo.run_demo(duration_s=1.0, out=tmp_path / "d.html", meshcat=meshcat)
    assert result.path == (tmp_path / "d.html").resolve() and result.path.is_file()
    assert result.simulator.get_context().get_time() == pytest.approx(1.0)
    assert set(result.max_deviation) == {"iiwa_left", "iiwa_right"}
    for name, deviation in result.max_deviation.items():
        assert deviation > 0.1, f"{name} moved only {deviation:.3f} rad"
    # Mirrored commands give mirrored motion.
    np.testing.assert_allclose(
        result.q_final["iiwa_right"], demo.MIRROR * result.q_final["iiwa_left"], atol=1e-3
    )
    assert result.wall_time_s < 60


def test_skill_drawings_reach_meshcat():
    """``course.drawing`` draws normals, grasp candidates (cheapest first) and a hand-over split."""
    from pydrake.perception import BaseField, Fields, PointCloud

    from bimanual.course.drawing import draw_grasp_candidates, draw_handover_candidates, draw_normals, draw_split
    from bimanual.skills.grasping import GraspResult
    from bimanual.skills.handover_grasp import HandoverGraspResult

    meshcat = start_meshcat()
    cloud = PointCloud(3, Fields(BaseField.kXYZs | BaseField.kNormals))
    cloud.mutable_xyzs()[:] = np.eye(3)
    cloud.mutable_normals()[:] = np.eye(3)
    draw_normals(meshcat, "/test_drawing/normals", cloud)
    X = np.stack([np.eye(4)] * 3)
    X[:, 0, 3] = [0.0, 0.1, 0.2]
    grasp = GraspResult(found=True, X_WG=RigidTransform(), candidate_X_WG=X, candidate_costs=np.array([2.0, 0.0, 1.0]))
    draw_grasp_candidates(meshcat, grasp, path="/test_drawing/grasps", count=2)
    assert meshcat.HasPath("/test_drawing/grasps/00/box_0") and meshcat.HasPath("/test_drawing/grasps/01")
    assert not meshcat.HasPath("/test_drawing/grasps/02")
    handover = HandoverGraspResult(found=True, X_WG=RigidTransform(), candidate_X_WG=X,
                                   candidate_costs=np.array([0.5, np.inf, -0.5]), candidate_points=X[:, :3, 3])
    draw_handover_candidates(meshcat, handover, path="/test_drawing/handover")
    assert meshcat.HasPath("/test_drawing/handover/triad_0") and not meshcat.HasPath("/test_drawing/handover/triad_1")
    assert meshcat.HasPath("/test_drawing/handover/point_1") and meshcat.HasPath("/test_drawing/handover/chosen")
    draw_split(meshcat, cloud, cloud, path="/test_drawing/split")
    assert meshcat.HasPath("/test_drawing/split/object") and meshcat.HasPath("/test_drawing/split/gripper")
    meshcat.Delete("/test_drawing")

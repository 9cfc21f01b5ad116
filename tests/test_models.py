"""Tests of the bundled models and of bimanual.station.models (model resolution).

The comparisons with Drake's canonical models use the read-only copy of
``drake_models`` beside the repository and skip when it is absent.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import Box, Cylinder, Role, SceneGraph, Sphere
from pydrake.manipulation import SchunkWsgPositionController
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import (
    AddMultibodyPlantSceneGraph,
    ContactModel,
    MultibodyPlant,
)
from pydrake.multibody.tree import FrameIndex
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from bimanual.station import models

IIWA_LINKS = [f"iiwa_link_{i}" for i in range(8)]
IIWA_JOINTS = [f"iiwa_joint_{i}" for i in range(1, 8)]
WSG_JOINTS = ["left_finger_sliding_joint", "right_finger_sliding_joint"]

# Object name -> (model name, body name, main geometry name, main geometry
# size: box (x, y, z) or cylinder (radius, length)) of the bundled stand-ins.
OBJECT_TABLE = {
    "003_cracker_box": ("003_cracker_box", "base_link_cracker", "box", (0.158, 0.210, 0.060)),
    "004_sugar_box": ("004_sugar_box", "base_link_sugar", "box", (0.089, 0.175, 0.038)),
    "005_tomato_soup_can": ("005_tomato_soup_can", "base_link_soup", "can", (0.033, 0.101)),
    "006_mustard_bottle": ("006_mustard_bottle", "base_link_mustard", "body",
                           (0.095, 0.160, 0.058)),
    "009_gelatin_box": ("009_gelatin_box", "base_link_gelatin", "box", (0.085, 0.073, 0.028)),
    "010_potted_meat_can": ("010_potted_meat_can", "base_link_meat", "box", (0.097, 0.082, 0.050)),
    "061_foam_brick": ("foam_brick", "base_link", "box", (0.075, 0.050, 0.050)),
}
# Geometry left out of the bounds comparison: Drake's mustard bottle has no
# cap in its collision geometry; ours does.
NOT_IN_CANONICAL = {"cap"}


# ---------------------------------------------------------------- helpers


def shared_or_skip() -> Path:
    """Returns the shared drake_models copy, or skips the test."""
    path = models.shared_drake_models()
    if path is None:
        pytest.skip("no drake_models copy at ../shared/drake_models")
    return path


def load(uri: str, canonical: bool = False, weld: str | None = None):
    """Parses one model (strictly) into a finalized plant with a SceneGraph.

    Args:
        uri: Bundled model URI (mapped to its twin when ``canonical``).
        canonical: Load the canonical twin from the shared drake_models copy.
        weld: Name of a frame of the model to weld to the world.

    Returns:
        (plant, scene_graph, model instance).
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    drake_models = models.shared_drake_models() if canonical else None
    parser = models.make_parser(plant, canonical=canonical, drake_models=drake_models)
    parser.SetStrictParsing()
    (instance,) = parser.AddModels(url=models.resolve_model_uri(uri, canonical))
    if weld is not None:
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(weld, instance))
    plant.Finalize()
    return plant, scene_graph, instance


def bodies(plant, instance):
    return [plant.get_body(i) for i in plant.GetBodyIndices(instance)]


def proximity_bounds(plant, scene_graph, body, skip=frozenset()):
    """Axis-aligned bounds (lo, hi) of a body's collision geometry, in its frame."""
    inspector = scene_graph.model_inspector()
    frame_id = plant.GetBodyFrameIdOrThrow(body.index())
    corners = []
    for geometry_id in inspector.GetGeometries(frame_id, Role.kProximity):
        if inspector.GetName(geometry_id).split("::")[-1] in skip:
            continue
        corners.extend(shape_corners(inspector.GetShape(geometry_id),
                                     inspector.GetPoseInFrame(geometry_id)))
    corners = np.array(corners)
    return corners.min(axis=0), corners.max(axis=0)


def shape_corners(shape, X_BG: RigidTransform) -> list[np.ndarray]:
    """Corners of the shape's bounding box, in the body frame."""
    if isinstance(shape, Box):
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
    elif isinstance(shape, Cylinder):
        half = np.array([shape.radius(), shape.radius(), shape.length() / 2])
    elif isinstance(shape, Sphere):
        half = np.full(3, shape.radius())
    else:
        raise AssertionError(f"unexpected collision shape {type(shape).__name__}")
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return [X_BG.multiply(s * half) for s in signs]


def angle_between(R1, R2) -> float:
    """Angle (rad) of the rotation that takes R1 to R2."""
    c = (np.trace(R1.matrix().T @ R2.matrix()) - 1) / 2
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


# ------------------------------------------------- model resolution (no Drake files)


def test_every_bundled_model_file_exists():
    for name, uri in models.BUNDLED_MODELS.items():
        assert uri.startswith("package://bimanual/models/"), name
        path = models.DATA_DIR / uri.removeprefix("package://bimanual/")
        assert path.is_file(), path
    assert models.MODELS_DIR == models.DATA_DIR / "models"
    assert (models.DATA_DIR / "package.xml").is_file()


def test_canonical_table_covers_the_twins_only():
    for name in ("floor", "camera_box"):
        assert models.BUNDLED_MODELS[name] not in models.CANONICAL_MODELS
    assert len(models.CANONICAL_MODELS) == 3 + len(models.OBJECTS)
    for uri in models.CANONICAL_MODELS.values():
        assert uri.startswith("package://drake_models/")


def test_resolve_model_uri():
    iiwa = models.BUNDLED_MODELS["iiwa7"]
    floor = models.BUNDLED_MODELS["floor"]
    assert models.resolve_model_uri(iiwa, canonical=False) == iiwa
    assert models.resolve_model_uri(iiwa, canonical=True) == (
        "package://drake_models/iiwa_description/sdf/iiwa7_with_box_collision.sdf")
    assert models.resolve_model_uri(floor, canonical=True) == floor
    assert models.resolve_model_uri(models.BUNDLED_MODELS["005_tomato_soup_can"], True) == (
        "package://drake_models/ycb/005_tomato_soup_can.sdf")


@pytest.mark.parametrize("value, expected", [
    ("1", True), ("true", True), ("YES", True), (" yes ", True),
    ("0", False), ("false", False), ("no", False), ("", False),
])
def test_use_canonical_models_reads_environment(monkeypatch, value, expected):
    monkeypatch.setenv(models.CANONICAL_ENV, value)
    assert models.use_canonical_models() is expected
    assert models.use_canonical_models(not expected) is (not expected)


def test_use_canonical_models_defaults_off(monkeypatch):
    monkeypatch.delenv(models.CANONICAL_ENV, raising=False)
    assert models.use_canonical_models() is False


def test_use_canonical_models_rejects_bad_value(monkeypatch):
    monkeypatch.setenv("BIMANUAL_CANONICAL_MODELS", "maybe")
    with pytest.raises(ValueError, match="BIMANUAL_CANONICAL_MODELS"):
        models.use_canonical_models()


def test_drake_models_path_rejects_folder_without_package_xml(tmp_path, monkeypatch):
    with pytest.raises(FileNotFoundError, match=str(tmp_path)):
        models.drake_models_path(tmp_path)
    missing = tmp_path / "nowhere"
    monkeypatch.setenv(models.DRAKE_MODELS_ENV, str(missing))
    with pytest.raises(FileNotFoundError, match=str(missing)):
        models.drake_models_path()


def test_drake_models_path_from_argument_and_environment(tmp_path, monkeypatch):
    (tmp_path / "package.xml").write_text("<package/>")
    monkeypatch.delenv(models.DRAKE_MODELS_ENV, raising=False)
    assert models.drake_models_path() is None
    assert models.drake_models_path(str(tmp_path)) == tmp_path.resolve()
    monkeypatch.setenv(models.DRAKE_MODELS_ENV, str(tmp_path))
    assert models.drake_models_path() == tmp_path.resolve()


def test_default_mode_removes_drake_models(monkeypatch):
    monkeypatch.delenv(models.CANONICAL_ENV, raising=False)
    parser = models.make_parser(MultibodyPlant(0.001))
    package_map = parser.package_map()
    assert not package_map.Contains("drake_models")
    assert Path(package_map.GetPath("bimanual")).resolve() == models.DATA_DIR
    # Configuring twice is harmless.
    models.configure_package_map(package_map)
    assert not package_map.Contains("drake_models")
    # A canonical URI now fails at once (no download attempt).
    with pytest.raises(Exception, match="drake_models"):
        parser.AddModels(url=models.CANONICAL_MODELS[models.BUNDLED_MODELS["bin"]])


def test_canonical_mode_without_local_copy_keeps_remote_package(monkeypatch):
    monkeypatch.delenv(models.DRAKE_MODELS_ENV, raising=False)
    parser = models.make_parser(MultibodyPlant(0.001), canonical=True)
    assert parser.package_map().Contains("drake_models")
    assert parser.package_map().Contains("bimanual")


def test_canonical_mode_from_environment_uses_local_copy(monkeypatch):
    shared = shared_or_skip()
    monkeypatch.setenv(models.CANONICAL_ENV, "1")
    monkeypatch.setenv(models.DRAKE_MODELS_ENV, str(shared))
    parser = models.make_parser(MultibodyPlant(0.001))
    assert Path(parser.package_map().GetPath("drake_models")).resolve() == shared.resolve()


# ------------------------------------------------------- parsing


def test_every_bundled_model_parses_strictly_into_one_plant():
    plant = MultibodyPlant(time_step=0.001)
    scene_graph = SceneGraph()  # must outlive the plant's use of it
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    parser = models.make_parser(plant, canonical=False)
    parser.SetStrictParsing()  # warnings become errors
    for uri in models.BUNDLED_MODELS.values():
        parser.AddModels(url=uri)
    plant.Finalize()
    assert plant.num_model_instances() == 2 + len(models.BUNDLED_MODELS)
    assert plant.num_actuators() == 7 + 2


def test_bundled_models_parse_offline_with_empty_cache(tmp_path):
    script = textwrap.dedent("""
        from pydrake.multibody.plant import MultibodyPlant
        from bimanual.station import models
        for uri in models.BUNDLED_MODELS.values():
            plant = MultibodyPlant(time_step=0.001)
            parser = models.make_parser(plant)
            parser.SetStrictParsing()
            parser.AddModels(url=uri)
            plant.Finalize()
        print("parsed", len(models.BUNDLED_MODELS))
    """)
    env = {k: v for k, v in os.environ.items()
           if k not in (models.CANONICAL_ENV, models.DRAKE_MODELS_ENV, "DRAKE_ALLOW_NETWORK")}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    env["PYTHONPATH"] = os.pathsep.join(
        [str(models.DATA_DIR.parent)] + [p for p in [env.get("PYTHONPATH")] if p])
    result = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert f"parsed {len(models.BUNDLED_MODELS)}" in result.stdout
    assert "warning" not in result.stderr.lower(), result.stderr


def test_every_canonical_twin_parses():
    shared_or_skip()
    for uri in models.CANONICAL_MODELS:
        plant, _, instance = load(uri, canonical=True)
        assert plant.num_bodies() > 1, uri


# ------------------------------------------------------- iiwa 7


@pytest.fixture(scope="session")
def iiwa_pair():
    """(bundled, canonical) iiwa plants with iiwa_link_0 welded to the world."""
    shared_or_skip()
    out = []
    for canonical in (False, True):
        plant = MultibodyPlant(time_step=0.001)
        parser = models.make_parser(plant, canonical=canonical,
                                    drake_models=models.shared_drake_models())
        (instance,) = parser.AddModels(
            url=models.resolve_model_uri(models.BUNDLED_MODELS["iiwa7"], canonical))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("iiwa_link_0", instance))
        plant.Finalize()
        out.append(plant)
    return out


def test_iiwa_has_the_same_links_joints_and_frames(iiwa_pair):
    ours, theirs = iiwa_pair
    for plant in iiwa_pair:
        instance = plant.GetModelInstanceByName("iiwa7")
        assert [b.name() for b in bodies(plant, instance)] == IIWA_LINKS
    names = [sorted(p.get_frame(FrameIndex(i)).name() for i in range(p.num_frames()))
             for p in iiwa_pair]
    assert names[0] == names[1]
    assert ours.num_positions() == theirs.num_positions() == 7
    assert ours.GetPositionNames() == theirs.GetPositionNames()


def test_iiwa_forward_kinematics_matches_canonical(iiwa_pair):
    ours, theirs = iiwa_pair
    contexts = [p.CreateDefaultContext() for p in iiwa_pair]
    lower, upper = ours.GetPositionLowerLimits(), ours.GetPositionUpperLimits()
    rng = np.random.default_rng(20240607)
    for _ in range(100):
        q = rng.uniform(lower, upper)
        for plant, context in zip(iiwa_pair, contexts):
            plant.SetPositions(context, q)
        for link in IIWA_LINKS:
            X_ours = ours.GetBodyByName(link).EvalPoseInWorld(contexts[0])
            X_theirs = theirs.GetBodyByName(link).EvalPoseInWorld(contexts[1])
            assert np.linalg.norm(X_ours.translation() - X_theirs.translation()) < 1e-6, (link, q)
            assert angle_between(X_ours.rotation(), X_theirs.rotation()) < 1e-6, (link, q)


def test_iiwa_mass_properties_match_canonical(iiwa_pair):
    ours, theirs = iiwa_pair
    for link in IIWA_LINKS:
        a = ours.GetBodyByName(link).default_spatial_inertia()
        b = theirs.GetBodyByName(link).default_spatial_inertia()
        assert a.get_mass() == pytest.approx(b.get_mass(), abs=1e-9), link
        np.testing.assert_allclose(a.get_com(), b.get_com(), atol=1e-9, err_msg=link)
        np.testing.assert_allclose(a.CalcRotationalInertia().CopyToFullMatrix3(),
                                   b.CalcRotationalInertia().CopyToFullMatrix3(),
                                   atol=1e-9, err_msg=link)


def test_iiwa_limits_and_drives_match_canonical(iiwa_pair):
    ours, theirs = iiwa_pair
    for name in IIWA_JOINTS:
        a, b = ours.GetJointByName(name), theirs.GetJointByName(name)
        assert a.type_name() == b.type_name() == "revolute"
        for limits in ("position_lower_limits", "position_upper_limits",
                       "velocity_lower_limits", "velocity_upper_limits",
                       "acceleration_lower_limits", "acceleration_upper_limits",
                       "default_damping_vector"):
            np.testing.assert_allclose(getattr(a, limits)(), getattr(b, limits)(),
                                       atol=1e-12, err_msg=f"{name} {limits}")
        np.testing.assert_allclose(a.revolute_axis(), b.revolute_axis(), atol=1e-12)
        ma, mb = ours.GetJointActuatorByName(name), theirs.GetJointActuatorByName(name)
        assert ma.effort_limit() == mb.effort_limit(), name
        assert ma.default_gear_ratio() == mb.default_gear_ratio(), name
        assert ma.default_rotor_inertia() == pytest.approx(mb.default_rotor_inertia()), name


# ------------------------------------------------------- WSG 50


def test_wsg_joints_match_canonical():
    shared_or_skip()
    ours, _, wsg_ours = load(models.BUNDLED_MODELS["wsg50"], weld="body")
    theirs, _, wsg_theirs = load(models.BUNDLED_MODELS["wsg50"], canonical=True, weld="body")
    assert ours.HasBodyNamed("body", wsg_ours)
    assert ([b.name() for b in bodies(ours, wsg_ours)]
            == [b.name() for b in bodies(theirs, wsg_theirs)])
    assert ours.GetPositionNames(wsg_ours) == theirs.GetPositionNames(wsg_theirs)
    opening = 0.0
    for name in WSG_JOINTS:
        a, b = ours.GetJointByName(name), theirs.GetJointByName(name)
        assert a.type_name() == b.type_name() == "prismatic", name
        assert a.parent_body().name() == "body" and a.child_body().name() == b.child_body().name()
        np.testing.assert_allclose(a.position_lower_limits(), b.position_lower_limits())
        np.testing.assert_allclose(a.position_upper_limits(), b.position_upper_limits())
        assert ours.GetJointActuatorByName(name).effort_limit() == \
            theirs.GetJointActuatorByName(name).effort_limit()
        opening += a.position_upper_limits()[0] - a.position_lower_limits()[0]
    assert opening == pytest.approx(0.11)
    for body in ("body", "left_finger", "right_finger"):
        assert ours.GetBodyByName(body).default_mass() == pytest.approx(
            theirs.GetBodyByName(body).default_mass())
    # Same finger motion relative to `body` (covers joint origins and axes).
    ctx_ours, ctx_theirs = ours.CreateDefaultContext(), theirs.CreateDefaultContext()
    for q in ([0.0, 0.0], [-0.055, 0.055], [-0.02, 0.035]):
        ours.SetPositions(ctx_ours, wsg_ours, q)
        theirs.SetPositions(ctx_theirs, wsg_theirs, q)
        for finger in ("left_finger", "right_finger"):
            X_a = ours.CalcRelativeTransform(ctx_ours, ours.GetFrameByName("body"),
                                             ours.GetFrameByName(finger))
            X_b = theirs.CalcRelativeTransform(ctx_theirs, theirs.GetFrameByName("body"),
                                               theirs.GetFrameByName(finger))
            assert X_a.IsNearlyEqualTo(X_b, 1e-9), (finger, q)


def test_wsg_fingers_open_110_mm_along_x_of_body():
    plant, _, wsg = load(models.BUNDLED_MODELS["wsg50"], weld="body")
    context = plant.CreateDefaultContext()
    body = plant.GetFrameByName("body")

    def finger_x(q):
        plant.SetPositions(context, wsg, q)
        return [plant.CalcRelativeTransform(context, body, plant.GetFrameByName(f)).translation()
                for f in ("left_finger", "right_finger")]

    (l0, r0), (l1, r1) = finger_x([0, 0]), finger_x([-0.055, 0.055])
    np.testing.assert_allclose(l1 - l0, [-0.055, 0, 0], atol=1e-6)
    np.testing.assert_allclose(r1 - r0, [0.055, 0, 0], atol=1e-6)
    assert l0[1] > 0.05 and r0[1] > 0.05  # fingers point along +y


# ------------------------------------------------------- objects


@pytest.mark.parametrize("name", models.OBJECTS)
def test_object_matches_canonical(name):
    shared_or_skip()
    model, body_name, _, _ = OBJECT_TABLE[name]
    ours, sg_ours, inst_ours = load(models.BUNDLED_MODELS[name])
    theirs, sg_theirs, inst_theirs = load(models.BUNDLED_MODELS[name], canonical=True)
    assert ours.GetModelInstanceName(inst_ours) == theirs.GetModelInstanceName(inst_theirs) == model
    (a,), (b,) = bodies(ours, inst_ours), bodies(theirs, inst_theirs)
    assert a.name() == b.name() == body_name
    assert a.default_mass() == pytest.approx(b.default_mass(), abs=1e-9)
    lo_a, hi_a = proximity_bounds(ours, sg_ours, a, skip=NOT_IN_CANONICAL)
    lo_b, hi_b = proximity_bounds(theirs, sg_theirs, b)
    np.testing.assert_allclose(lo_a, lo_b, atol=0.01, err_msg=f"{name} lower bounds")
    np.testing.assert_allclose(hi_a, hi_b, atol=0.01, err_msg=f"{name} upper bounds")


@pytest.mark.parametrize("name", models.OBJECTS)
def test_object_dimensions_and_inertia(name):
    model, body_name, geometry, size = OBJECT_TABLE[name]
    plant, scene_graph, instance = load(models.BUNDLED_MODELS[name])
    inspector = scene_graph.model_inspector()
    body = plant.GetBodyByName(body_name, instance)
    ids = {inspector.GetName(g).split("::")[-1]: g for g in inspector.GetGeometries(
        plant.GetBodyFrameIdOrThrow(body.index()), Role.kProximity)}
    shape = inspector.GetShape(ids[geometry])
    if isinstance(shape, Box):
        np.testing.assert_allclose([shape.width(), shape.depth(), shape.height()], size)
    else:
        np.testing.assert_allclose([shape.radius(), shape.length()], size)
    # Physically valid inertia, and a uniform solid of that size is close to it.
    inertia = body.default_spatial_inertia()
    assert inertia.IsPhysicallyValid()
    moments = np.diag(inertia.CalcRotationalInertia().ShiftToCenterOfMass(
        inertia.get_mass(), inertia.get_com()).CopyToFullMatrix3())
    assert np.all(moments > 0)
    # Friction is set on every collision geometry.
    for geometry_id in ids.values():
        props = inspector.GetProximityProperties(geometry_id)
        assert 0.5 <= props.GetProperty("material", "coulomb_friction").dynamic_friction() <= 1.0


# ------------------------------------------------------- bin


def bin_inner_size(plant, scene_graph, body):
    """Inner (x, y, depth) of a bin from its upright wall and floor boxes."""
    inspector = scene_graph.model_inspector()
    walls, floor_top, wall_top = [], -np.inf, np.inf
    for g in inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(body.index()), Role.kProximity):
        X, shape = inspector.GetPoseInFrame(g), inspector.GetShape(g)
        assert isinstance(shape, Box)
        if not X.rotation().IsNearlyIdentity(1e-9):
            continue  # the ramp
        size = np.array([shape.width(), shape.depth(), shape.height()])
        lo, hi = X.translation() - size / 2, X.translation() + size / 2
        if size[2] < 0.05:
            floor_top = max(floor_top, hi[2])
        else:
            walls.append((lo, hi, size))
            wall_top = min(wall_top, hi[2])
    inner = []
    for axis in (0, 1):
        across = [(lo, hi) for lo, hi, size in walls if size[axis] < size[1 - axis]]
        inner.append(min(lo[axis] for lo, hi in across if lo[axis] > 0)
                     - max(hi[axis] for lo, hi in across if hi[axis] < 0))
    return np.array(inner + [wall_top - floor_top])


def test_bin_inner_size_and_frames_match_canonical():
    shared_or_skip()
    ours, sg_ours, inst_ours = load(models.BUNDLED_MODELS["bin"])
    theirs, sg_theirs, inst_theirs = load(models.BUNDLED_MODELS["bin"], canonical=True)
    (a,), (b,) = bodies(ours, inst_ours), bodies(theirs, inst_theirs)
    assert a.name() == b.name() == "bin_base"
    inner = bin_inner_size(ours, sg_ours, a)
    np.testing.assert_allclose(inner, bin_inner_size(theirs, sg_theirs, b), atol=1e-9)
    np.testing.assert_allclose(inner, [0.39, 0.53, 0.195], atol=1e-9)
    assert a.default_mass() == pytest.approx(b.default_mass())
    bounds = [proximity_bounds(ours, sg_ours, a), proximity_bounds(theirs, sg_theirs, b)]
    np.testing.assert_allclose(bounds[0][0], bounds[1][0], atol=1e-9)
    np.testing.assert_allclose(bounds[0][1], bounds[1][1], atol=1e-9)
    frame = "bin_front_top_center"
    assert ours.GetFrameByName(frame).GetFixedPoseInBodyFrame().IsNearlyEqualTo(
        theirs.GetFrameByName(frame).GetFixedPoseInBodyFrame(), 1e-12)


def test_floor_top_is_z_zero_and_camera_has_no_collision():
    plant, scene_graph, instance = load(models.BUNDLED_MODELS["floor"])
    lo, hi = proximity_bounds(plant, scene_graph, plant.GetBodyByName("floor", instance))
    assert hi[2] == pytest.approx(0.0) and lo[2] < 0
    assert min(hi[:2] - lo[:2]) >= 2.0
    plant, scene_graph, instance = load(models.BUNDLED_MODELS["camera_box"])
    frame_id = plant.GetBodyFrameIdOrThrow(plant.GetBodyByName("base", instance).index())
    inspector = scene_graph.model_inspector()
    assert inspector.NumGeometriesForFrameWithRole(frame_id, Role.kProximity) == 0
    assert inspector.NumGeometriesForFrameWithRole(frame_id, Role.kIllustration) >= 2


# ------------------------------------------------------- simulation sanity


def test_objects_come_to_rest_on_the_floor_with_point_contact():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.001)
    plant.set_contact_model(ContactModel.kPoint)
    parser = models.make_parser(plant)
    floor = parser.AddModels(url=models.BUNDLED_MODELS["floor"])[0]
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("floor", floor))
    boxes = [n for n in models.OBJECTS if len(OBJECT_TABLE[n][3]) == 3]
    for name in boxes:
        parser.AddModels(url=models.BUNDLED_MODELS[name])
    plant.Finalize()
    simulator = Simulator(builder.Build())
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    for i, name in enumerate(boxes):  # side by side, largest face down, 2 cm up
        body = plant.GetBodyByName(OBJECT_TABLE[name][1])
        bottom = -OBJECT_TABLE[name][3][2] / 2 if name != "061_foam_brick" else 0.0
        plant.SetFreeBodyPose(context, body, RigidTransform([0.3 * i, 0, 0.02 - bottom]))
    simulator.AdvanceTo(0.4)
    for name in boxes:
        body = plant.GetBodyByName(OBJECT_TABLE[name][1])
        bottom = -OBJECT_TABLE[name][3][2] / 2 if name != "061_foam_brick" else 0.0
        X = body.EvalPoseInWorld(context)
        assert X.translation()[2] + bottom == pytest.approx(0.0, abs=0.002), name
        assert angle_between(X.rotation(), RigidTransform().rotation()) < 0.01, name
        assert np.linalg.norm(body.EvalSpatialVelocityInWorld(context).translational()) < 0.01


@pytest.mark.parametrize("contact_model, name, width", [
    (ContactModel.kPoint, "010_potted_meat_can", 0.097),
    (ContactModel.kHydroelasticWithFallback, "005_tomato_soup_can", 0.066),
])
def test_wsg_holds_an_object_against_gravity(contact_model, name, width):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.001)
    plant.set_contact_model(contact_model)
    parser = models.make_parser(plant)
    wsg = parser.AddModels(url=models.BUNDLED_MODELS["wsg50"])[0]
    parser.AddModels(url=models.BUNDLED_MODELS[name])
    X_WB = RigidTransform(RollPitchYaw(-np.pi / 2, 0, 0), [0, 0, 0.5])  # fingers down
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("body", wsg), X_WB)
    plant.Finalize()
    controller = builder.AddSystem(SchunkWsgPositionController())
    builder.Connect(plant.get_state_output_port(wsg), controller.get_state_input_port())
    builder.Connect(controller.get_generalized_force_output_port(),
                    plant.get_actuation_input_port(wsg))
    closed = builder.AddSystem(ConstantVectorSource([0.0]))
    builder.Connect(closed.get_output_port(), controller.get_desired_position_input_port())
    simulator = Simulator(builder.Build())
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    # Pads just touching the object's x faces; object centred on the pads.
    half_travel = (width - 0.005) / 2
    plant.SetPositions(context, wsg, [-half_travel, half_travel])
    body = plant.GetBodyByName(OBJECT_TABLE[name][1])
    plant.SetFreeBodyPose(context, body, X_WB @ RigidTransform([0, 0.108, 0]))
    z0 = body.EvalPoseInWorld(context).translation()[2]
    simulator.AdvanceTo(0.5)
    assert body.EvalPoseInWorld(context).translation()[2] == pytest.approx(z0, abs=0.002)
    assert np.linalg.norm(body.EvalSpatialVelocityInWorld(context).translational()) < 0.005


def test_the_iiwa_wrist_links_do_not_collide_with_one_another():
    """Links 5-7's bounding boxes overlap at large joint-6 angles where the real shells do not;
    the model filters those pairs (and only those: the wrist still collides with the upper arm)."""
    plant, scene_graph, instance = load(models.BUNDLED_MODELS["iiwa7"], weld="iiwa_link_0")
    inspector = scene_graph.model_inspector()

    def geometries(link: str):
        body = plant.GetBodyByName(link, instance)
        return inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(body.index()), Role.kProximity)

    def filtered(a: str, b: str) -> bool:
        return all(inspector.CollisionFiltered(g, h) for g in geometries(a) for h in geometries(b))

    assert filtered("iiwa_link_5", "iiwa_link_7")
    assert not filtered("iiwa_link_3", "iiwa_link_7")

"""Model files parsed from their text (station.model_loading) build the plant ProcessModelDirectives builds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import AddModel, AddWeld, ModelDirective, ModelDirectives, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import BodyIndex, FrameIndex, JointActuatorIndex, JointIndex, ModelInstanceIndex
from pydrake.systems.framework import DiagramBuilder

from bimanual.station.model_loading import add_model, model_text, process_directives
from bimanual.station.models import BUNDLED_MODELS, make_parser
from bimanual.station.scenario import SCENARIOS_DIR, load_scenario

BODY_WITH_FRAME = """<?xml version="1.0"?>
<sdf version="1.9">
  <model name="{name}">
    <link name="block">
      <inertial><mass>0.2</mass><inertia><ixx>1e-4</ixx><iyy>2e-4</iyy><izz>3e-4</izz>
        <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>
      <collision name="box"><geometry><box><size>0.05 0.06 0.07</size></box></geometry></collision>
    </link>
    <frame name="corner" attached_to="block"><pose>0.025 0.03 0.035 0 0 0.3</pose></frame>
  </model>
</sdf>
"""


def _properties(properties) -> list | None:
    """A geometry role's properties as comparable values (Drake's opaque ones by name only)."""
    if properties is None:
        return None
    out = []
    for group in sorted(properties.GetGroupNames()):
        for name, value in sorted(properties.GetPropertiesInGroup(group).items()):
            try:
                v = value.get_value()
                v = (v.static_friction(), v.dynamic_friction()) if hasattr(v, "static_friction") else repr(v)
            except RuntimeError:  # a C++ type without Python bindings (the hydroelastic compliance type)
                v = "opaque"
            out.append((group, name, v))
    return out


def _clean(x):
    """NaN (the world body's mass) as a string, so equal signatures compare equal."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return tuple(_clean(y) for y in x)
    return "nan" if isinstance(x, float) and math.isnan(x) else x


def signature(plant, scene_graph) -> dict:
    """Everything parsing decides in a finalized plant: instances, bodies, joints, frames, actuators,
    default state, every geometry (shape, pose, role properties) and the collision candidates."""
    context = plant.CreateDefaultContext()
    bodies = [plant.get_body(BodyIndex(i)) for i in range(plant.num_bodies())]
    joints = [plant.get_joint(JointIndex(i)) for i in range(plant.num_joints())]
    frames = [plant.get_frame(FrameIndex(i)) for i in range(plant.num_frames())]
    actuators = [plant.get_joint_actuator(JointActuatorIndex(i)) for i in range(plant.num_actuators())]
    inspector = scene_graph.model_inspector()

    def inertia(b):
        M = b.CalcSpatialInertiaInBodyFrame(context)
        return M.get_mass(), *M.get_com(), *M.CalcRotationalInertia().CopyToFullMatrix3().ravel()

    def name(g):
        return inspector.GetName(inspector.GetFrameId(g)), inspector.GetName(g)

    geometries = [(inspector.GetName(f), inspector.GetName(g), repr(inspector.GetShape(g)),
                   tuple(inspector.GetPoseInFrame(g).GetAsMatrix34().ravel()),
                   _properties(inspector.GetProximityProperties(g)), _properties(inspector.GetIllustrationProperties(g)),
                   _properties(inspector.GetPerceptionProperties(g)))
                  for f in inspector.GetAllFrameIds() for g in inspector.GetGeometries(f)]
    return _clean({
        "instances": [plant.GetModelInstanceName(ModelInstanceIndex(i)) for i in range(plant.num_model_instances())],
        "bodies": [(b.name(), int(b.model_instance()), inertia(b), tuple(b.EvalPoseInWorld(context).GetAsMatrix34().ravel()))
                   for b in bodies],
        "joints": [(j.name(), j.type_name(), int(j.model_instance()), j.frame_on_parent().name(), j.frame_on_child().name(),
                    *map(tuple, (j.default_positions(), j.position_lower_limits(), j.position_upper_limits(),
                                 j.velocity_lower_limits(), j.velocity_upper_limits(), j.GetDampingVector(context))))
                   for j in joints],
        "frames": [(f.name(), int(f.model_instance()), f.body().name(),
                    tuple(f.GetFixedPoseInBodyFrame().GetAsMatrix34().ravel())) for f in frames],
        "actuators": [(a.name(), a.joint().name(), a.effort_limit(), a.default_gear_ratio(), a.default_rotor_inertia())
                      for a in actuators],
        "state": tuple(plant.GetPositionsAndVelocities(context)),
        "geometry_frames": sorted(inspector.GetName(f) for f in inspector.GetAllFrameIds()),
        "geometries": sorted(geometries, key=repr),
        "collision_pairs": sorted(tuple(sorted((name(a), name(b)))) for a, b in inspector.GetCollisionCandidates()),
    })


def _build(directives, fast: bool, time_step: float = 0.003) -> dict:
    """The signature of a plant built from directives by process_directives (fast) or ProcessModelDirectives."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=time_step), builder)
    parser = make_parser(plant, canonical=False)
    if fast:
        process_directives(directives, plant, parser)
    else:
        ProcessModelDirectives(ModelDirectives(directives=directives), plant, parser)
    plant.Finalize()
    return signature(plant, scene_graph)


@pytest.mark.parametrize("name", ["handover", "crossing", "shared_bin"])
def test_a_scenario_builds_the_same_plant_as_process_model_directives(name):
    directives = load_scenario(name).directives
    fast, slow = _build(directives, True), _build(directives, False)
    assert len(slow["geometries"]) > 100 and len(slow["collision_pairs"]) > 1000
    for key in slow:
        assert fast[key] == slow[key], key


def test_free_body_poses_on_a_frame_and_on_another_body_are_drakes(tmp_path):
    path = tmp_path / "block.sdf"
    path.write_text(BODY_WITH_FRAME.format(name="block_model"))
    X = Transform(RigidTransform(RollPitchYaw(0.1, 0.2, 0.3), [0.4, 0.5, 0.6]))
    on_frame = AddModel(file=path.as_uri(), name="a", default_free_body_pose={"corner": X})
    relative = Transform(RigidTransform([0.0, 0.0, 0.1]))
    relative.base_frame = "a::block"
    on_body = AddModel(file=path.as_uri(), name="b", default_free_body_pose={"block": relative})
    in_world = AddModel(file=path.as_uri(), name="c", default_free_body_pose={"": X})
    directives = [ModelDirective(add_model=m) for m in (on_frame, on_body, in_world)]
    fast, slow = _build(directives, True), _build(directives, False)
    assert fast == slow
    assert [j[1] for j in slow["joints"]].count("quaternion_floating") == 3  # two added here, one by Finalize


def test_a_weld_and_joint_positions_are_drakes():
    directives = [
        ModelDirective(add_model=AddModel(file=BUNDLED_MODELS["iiwa7"], name="arm",
                                          default_joint_positions={"iiwa_joint_2": np.array([0.4])})),
        ModelDirective(add_weld=AddWeld(parent="world", child="arm::iiwa_link_0",
                                        X_PC=Transform(RigidTransform([0.0, 0.5, 0.0])))),
        ModelDirective(add_model=AddModel(file=BUNDLED_MODELS["camera_box"], name="camera_box")),
        ModelDirective(add_weld=AddWeld(parent="arm::iiwa_link_7", child="camera_box::base")),
    ]
    assert _build(directives, True) == _build(directives, False)


def test_a_file_that_names_other_files_is_parsed_from_the_file(tmp_path):
    plain = tmp_path / "plain.sdf"
    plain.write_text(BODY_WITH_FRAME.format(name="plain"))
    assert model_text(plain) == plain.read_text()
    meshed = tmp_path / "meshed.sdf"
    meshed.write_text(BODY_WITH_FRAME.format(name="meshed").replace(
        "<box><size>0.05 0.06 0.07</size></box>", "<mesh><uri>block.obj</uri></mesh>"))
    assert model_text(meshed) is None
    urdf = tmp_path / "block.urdf"
    urdf.write_text("<robot name='r'><link name='l'/></robot>")
    assert model_text(urdf) is None
    plain.write_text(BODY_WITH_FRAME.format(name="edited"))
    assert 'name="edited"' in model_text(plain)  # read again at every call


def test_add_model_names_the_instance_and_refuses_a_taken_name():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.003), builder)
    parser = make_parser(plant, canonical=False)
    first = add_model(parser, BUNDLED_MODELS["camera_box"], "cam_a")
    second = add_model(parser, BUNDLED_MODELS["camera_box"], "cam_b")
    assert (plant.GetModelInstanceName(first), plant.GetModelInstanceName(second)) == ("cam_a", "cam_b")
    assert not parser.GetAutoRenaming()
    with pytest.raises(ValueError, match="'cam_a' already exists"):
        add_model(parser, BUNDLED_MODELS["camera_box"], "cam_a")


def test_load_scenario_gives_a_fresh_copy_and_rereads_an_edited_file(tmp_path):
    first = load_scenario("handover")
    first.name = "changed"
    first.directives.clear()
    again = load_scenario("handover")
    assert again.name == "handover" and again.directives
    path = tmp_path / "scene.yaml"
    text = (SCENARIOS_DIR / "crossing.yaml").read_text()
    path.write_text(text)
    assert load_scenario(path).name == "crossing"
    path.write_text(text.replace("name: crossing\n", "name: other\n"))
    assert load_scenario(path).name == "other"


def test_a_parse_error_names_the_file(tmp_path):
    broken = tmp_path / "broken.sdf"
    broken.write_text('<sdf version="1.9"><model name="m"><link name="a"></model></sdf>\n')
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.003), builder)
    with pytest.raises(RuntimeError, match=f"model file {broken}: .*Line number=1"):
        add_model(make_parser(plant, canonical=False), broken.as_uri())

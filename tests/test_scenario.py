"""Scenario files: the three named scenarios load, and bad input gets a clear error."""

from pathlib import Path

import pytest

from bimanual.station.scenario import SCENARIO_NAMES, SCENARIOS_DIR, ScenarioError, load_scenario, scenario_path, with_arm_bases


@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_named_scenarios_load(name):
    scenario = load_scenario(name)
    assert scenario.name == name
    assert set(scenario.arms) == {"left", "right"}
    bins = [r for r in scenario.regions if r.startswith("bin_")]
    assert len(bins) == 2
    for region_name in bins:
        assert len(scenario.regions[region_name].cameras) >= 3, region_name
    assert all(camera.depth for camera in scenario.cameras)


def test_handover_has_a_handover_zone_with_three_cameras():
    scenario = load_scenario("handover")
    assert len(scenario.regions["handover_zone"].cameras) == 3


def test_a_path_loads_like_a_name(tmp_path):
    copy = tmp_path / "my_scene.yaml"
    copy.write_text((SCENARIOS_DIR / "crossing.yaml").read_text().replace("name: crossing\n", ""))
    scenario = load_scenario(copy)
    assert scenario.name == "my_scene"  # the file stem when the file names none
    assert scenario_path("crossing") == SCENARIOS_DIR / "crossing.yaml"


def _variant(tmp_path: Path, old: str, new: str) -> Path:
    """Writes the handover scenario with one text replacement; returns its path."""
    text = (SCENARIOS_DIR / "handover.yaml").read_text()
    assert old in text, f"test setup: {old!r} not in handover.yaml"
    path = tmp_path / "variant.yaml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_unknown_name_lists_the_choices():
    with pytest.raises(ScenarioError, match="unknown scenario 'handoff'.*shared_bin, handover, crossing"):
        load_scenario("handoff")


def test_malformed_yaml_names_the_file(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("arms: {left: [\n")
    with pytest.raises(ScenarioError, match=r"broken\.yaml: not valid YAML"):
        load_scenario(path)


def test_unknown_top_level_key(tmp_path):
    path = _variant(tmp_path, "arms:\n", "armz:\n")
    with pytest.raises(ScenarioError, match=r"variant\.yaml: unknown key 'armz'; expected one of .*arms"):
        load_scenario(path)


def test_unknown_nested_key_names_its_place(tmp_path):
    path = _variant(tmp_path, "left: {iiwa: iiwa_left, wsg: wsg_left,", "left: {iiwa: iiwa_left, wgs: wsg_left,")
    with pytest.raises(ScenarioError, match=r"variant\.yaml: arms\.left: unknown key 'wgs'; expected one of cameras, driver, iiwa, wsg"):
        load_scenario(path)


def test_unknown_camera_key(tmp_path):
    path = _variant(tmp_path, "  width: 175\n", "  widht: 175\n")
    with pytest.raises(ScenarioError, match=r"cameras\[0\]: unknown key 'widht'"):
        load_scenario(path)


def test_wrong_shape_is_reported(tmp_path):
    path = _variant(tmp_path, "  left: {iiwa: iiwa_left, wsg: wsg_left, cameras: [camera_bin_left_0, camera_bin_left_1, camera_bin_left_2, camera_handover_0, camera_handover_1, camera_handover_2]}", "  left: [iiwa_left]")
    with pytest.raises(ScenarioError, match=r"arms\.left: expected a mapping"):
        load_scenario(path)


def test_missing_model_file(tmp_path):
    path = _variant(tmp_path, "package://bimanual/models/bin/bin.sdf", "package://bimanual/models/bin/bn.sdf")
    with pytest.raises(ScenarioError, match=r"directives\[\d+\]\.add_model\.file: 'package://bimanual/models/bin/bn\.sdf' does not exist"):
        load_scenario(path)


def test_driver_for_a_missing_instance(tmp_path):
    path = _variant(tmp_path, "right: {iiwa: iiwa_right, wsg: wsg_right,", "right: {iiwa: iiwa_rigth, wsg: wsg_right,")
    with pytest.raises(ScenarioError, match=r"arms\.right\.iiwa: 'iiwa_rigth' is not a model instance.*iiwa_right"):
        load_scenario(path)


def test_region_with_an_unknown_camera(tmp_path):
    path = _variant(tmp_path, "cameras: [camera_handover_0,", "cameras: [camera_handover_9,")
    with pytest.raises(ScenarioError, match=r"regions\.handover_zone\.cameras: 'camera_handover_9' is not a camera"):
        load_scenario(path)


def test_bad_value_type_is_reported_with_the_file(tmp_path):
    path = _variant(tmp_path, "time_step: 0.003", "time_step: fast")
    with pytest.raises(ScenarioError, match=r"variant\.yaml: .*"):
        load_scenario(path)


def test_arm_with_an_unknown_camera(tmp_path):
    path = _variant(tmp_path, "wsg: wsg_left, cameras: [camera_bin_left_0,", "wsg: wsg_left, cameras: [camera_bin_lft_0,")
    with pytest.raises(ScenarioError, match=r"arms\.left\.cameras: 'camera_bin_lft_0' is not a camera"):
        load_scenario(path)


def test_arm_bases_can_be_moved_in_a_copy():
    import numpy as np

    from bimanual.station.builder import base_pose, make_station, station_plant

    scenario = load_scenario("crossing")
    moved = with_arm_bases(scenario, {"right": ([0.0, -0.3, 0.0], 0.0)})
    plant = station_plant(make_station(moved))
    np.testing.assert_allclose(base_pose(plant, moved.arms["right"]).translation(), [0, -0.3, 0], atol=1e-12)
    original = station_plant(make_station(scenario))
    np.testing.assert_allclose(base_pose(original, scenario.arms["right"]).translation(), [1.1, 0, 0], atol=1e-12)
    assert np.allclose(base_pose(plant, moved.arms["left"]).translation(), base_pose(original, scenario.arms["left"]).translation())
    with pytest.raises(ScenarioError, match="no arm 'middle'"):
        with_arm_bases(scenario, {"middle": ([0, 0, 0], 0.0)})


@pytest.mark.parametrize("old, new, message", [
    ("time_step: 0.003", "time_step: -0.002", r"plant_config\.time_step: -0\.002; expected a number > 0"),
    ("time_step: 0.003", "time_step: .nan", r"plant_config\.time_step: nan; expected a finite number"),
    ("contact_model: point", "contact_model: springy", r"plant_config: Drake refuses it: Unknown contact_model"),
    ("X_PC: {translation: [0, 0.5, 0]", "X_PC: {translation: [0, .nan, 0]",
     r"directives\[\d+\]\.add_weld\.X_PC\.translation\[1\]: nan; expected a finite number"),
    ("rotation: !Rpy {deg: [0, 0, 0]}}", "rotation: !Rpy {deg: [0, .inf, 0]}}", r"directives\[\d+\]\.add_weld\.X_PC\.rotation\.value\.deg\[1\]: inf; expected a finite number"),
    ("right: {iiwa: iiwa_right, wsg: wsg_right,", "right: {iiwa: iiwa_left, wsg: wsg_left,",
     r"arms\.right\.iiwa: 'iiwa_left' is already arms\.left\.iiwa; each arm needs model instances of its own"),
    ("left: {iiwa: iiwa_left, wsg: wsg_left,", "left: {iiwa: wsg_left, wsg: iiwa_left,",
     r"arms\.left\.iiwa: 'wsg_left' is the model 'package://bimanual/models/wsg50/wsg50\.sdf'; expected an iiwa arm"),
    ("right: {iiwa: iiwa_right, wsg: wsg_right,", "centre: {iiwa: iiwa_right, wsg: wsg_right,",
     r"arms: left, centre; expected exactly left and right"),
    ("left: {iiwa: iiwa_left, wsg: wsg_left,", "left: {iiwa: iiwa_left, wsg: wsg_left, wsg_force_limit: -40,",
     r"arms\.left\.wsg_force_limit: -40\.0; expected a number > 0"),
    ("  width: 175\n", "  width: -175\n", r"cameras\[camera_bin_left_0\]: Drake refuses it: Invalid camera configuration: Width"),
    ("  fps: 10.0\n", "  fps: 0\n", r"cameras\[camera_bin_left_0\]\.fps: 0\.0; expected a number > 0"),
    ("name: handover\n", "name: handover\nname: other\n", r"line 9: key 'name' appears twice in one mapping \(first on line 8\)"),
    ("size: [0.39,", "size: [-0.39,", r"regions\.bin_left\.size: \[-0\.39, 0\.53, 0\.19\]; expected three positive lengths"),
])
def test_values_drake_would_reject_or_accept_wrongly_are_scenario_errors(tmp_path, old, new, message):
    with pytest.raises(ScenarioError, match=r"variant\.yaml: " + message):
        load_scenario(_variant(tmp_path, old, new))


def test_one_arm_is_refused(tmp_path):
    text = (SCENARIOS_DIR / "handover.yaml").read_text()
    right = next(line for line in text.splitlines() if line.startswith("  right: {iiwa: iiwa_right"))
    path = tmp_path / "one_arm.yaml"
    path.write_text(text.replace(right + "\n", ""))
    with pytest.raises(ScenarioError, match=r"one_arm\.yaml: arms: left; expected exactly left and right"):
        load_scenario(path)


def test_a_folder_is_named_as_such(tmp_path):
    with pytest.raises(ScenarioError, match=f"scenario '{tmp_path}' is a folder; expected a scenario .yaml file"):
        load_scenario(tmp_path)


def test_a_large_file_is_refused_at_once(tmp_path):
    import time

    path = tmp_path / "large.yaml"
    path.write_text((SCENARIOS_DIR / "handover.yaml").read_text() + "#" * 10_000_000 + "\n")
    start = time.perf_counter()
    with pytest.raises(ScenarioError, match=r"large\.yaml: \d+ bytes; scenario files are at most 1000000 bytes"):
        load_scenario(path)
    assert time.perf_counter() - start < 1.0


def test_an_alias_bomb_is_refused(tmp_path):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [*a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}]"
              for i in range(1, 9)]
    path = tmp_path / "bomb.yaml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ScenarioError, match=r"bomb\.yaml: more than 200000 values once its aliases are expanded"):
        load_scenario(path)


def test_not_utf8_is_refused(tmp_path):
    path = tmp_path / "binary.yaml"
    path.write_bytes(b"name: \xff\xfe\n")
    with pytest.raises(ScenarioError, match=r"binary\.yaml: cannot read it as UTF-8 text"):
        load_scenario(path)

"""Scenario files: the dual-arm scene as YAML, on pydrake's own schema types.

A scenario is a YAML file with these top-level keys (all but ``directives`` and ``arms``
are optional)::

    name: handover                 # defaults to the file's stem
    plant_config: {...}            # pydrake MultibodyPlantConfig
    directives: [...]              # pydrake ModelDirective list (ProcessModelDirectives)
    arms:                          # one entry per arm: which model instances form it
      left: {iiwa: iiwa_left, wsg: wsg_left}
    cameras: [...]                 # pydrake CameraConfig list (ApplyCameraConfig)
    regions:                       # named boxes: bins, the hand-over zone
      bin_left: {frame: bin_left::bin_base, center: [0, 0, 0.11], size: [0.39, 0.53, 0.19],
                 cameras: [camera_bin_left_0, ...]}

``load_scenario`` checks the file against this schema before pydrake reads it, so that a
typo gives an error naming the file, the key and what was expected.
"""

# No "from __future__ import annotations" here: pydrake's YAML loader reads the dataclass
# field types at run time and needs real types, not strings.
import copy
import dataclasses as dc
import types
import typing
from pathlib import Path

import numpy as np
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_load_file, yaml_load_typed
from pydrake.manipulation import IiwaDriver, SchunkWsgDriver
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import ModelDirective
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.sensors import CameraConfig

from bimanual.station.models import DATA_DIR

SCENARIOS_DIR = DATA_DIR / "scenarios"
SCENARIO_NAMES = ("shared_bin", "handover", "crossing")


class ScenarioError(ValueError):
    """A scenario file (or a scenario object) is not what the station expects."""


def _default_iiwa_driver() -> IiwaDriver:
    return IiwaDriver(control_mode="position_only")


@dc.dataclass
class ArmConfig:
    """The model instances that make up one arm, and its driver settings.

    Attributes:
        iiwa: Name of the iiwa model instance (an ``add_model`` name in the directives).
        wsg: Name of the gripper model instance welded to that iiwa.
        driver: pydrake's ``IiwaDriver`` settings (``control_mode``, gains, filter).
        cameras: The cameras this arm's own controller may read (separate-controller designs
            give each arm only these).
        wsg_driver: pydrake's ``SchunkWsgDriver`` settings: ``pid_gains`` [kp, ki, kd] are the
            finger controller's gains on the commanded opening (pydrake's default, kp = 7200 N/m,
            puts the fingers at the force limit once they lag the command by 5.6 mm, so a
            closed command squeezes any object wider than that at the limit).
        wsg_force_limit: The gripper's default grip force limit (N) when nothing drives the
            station's ``<wsg>.force_limit`` input (the WSG 50 grips with up to 80 N).

    The arm's default posture is the directives' ``default_joint_positions`` of both models.
    """

    iiwa: str = ""
    wsg: str = ""
    driver: IiwaDriver = dc.field(default_factory=_default_iiwa_driver)
    cameras: list[str] = dc.field(default_factory=list)
    wsg_driver: SchunkWsgDriver = dc.field(default_factory=SchunkWsgDriver)
    wsg_force_limit: float = 40.0


@dc.dataclass
class Region:
    """An axis-aligned box in a frame: a bin's inside, the hand-over zone.

    Attributes:
        frame: Scoped frame name the box is expressed in (``world`` or ``bin_left::bin_base``).
        center: Box centre in that frame (m).
        size: Box edge lengths (m), all positive.
        cameras: Names of the cameras that look at this region.
    """

    frame: str = "world"
    center: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    size: list[float] = dc.field(default_factory=lambda: [0.1, 0.1, 0.1])
    cameras: list[str] = dc.field(default_factory=list)


@dc.dataclass
class Scenario:
    """A dual-arm scene: models and welds, arms, cameras and named regions."""

    name: str = ""
    plant_config: MultibodyPlantConfig = dc.field(default_factory=MultibodyPlantConfig)
    directives: list[ModelDirective] = dc.field(default_factory=list)
    arms: dict[str, ArmConfig] = dc.field(default_factory=dict)
    cameras: list[CameraConfig] = dc.field(default_factory=list)
    regions: dict[str, Region] = dc.field(default_factory=dict)

    def model_files(self) -> dict[str, str]:
        """Returns {model instance name: model file URI} for every ``add_model``."""
        return {d.add_model.name: d.add_model.file for d in self.directives if d.add_model}

    def camera(self, name: str) -> CameraConfig:
        """Returns the camera config called ``name`` (KeyError lists the cameras)."""
        for camera in self.cameras:
            if camera.name == name:
                return camera
        raise KeyError(f"no camera '{name}'; cameras: {[c.name for c in self.cameras]}")


def scenario_path(name_or_path: str | Path) -> Path:
    """Resolves a scenario name (``handover``) or a path to a YAML file.

    Args:
        name_or_path: One of ``SCENARIO_NAMES`` or a path to a scenario file.

    Returns:
        The path of the scenario file.

    Raises:
        ScenarioError: unknown name and no such file.
    """
    if str(name_or_path) in SCENARIO_NAMES:
        return SCENARIOS_DIR / f"{name_or_path}.yaml"
    path = Path(name_or_path)
    if path.is_file():
        return path
    raise ScenarioError(
        f"unknown scenario '{name_or_path}': expected one of {', '.join(SCENARIO_NAMES)} "
        "or the path of a scenario .yaml file"
    )


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Loads and checks a scenario.

    Args:
        name_or_path: A scenario name (``shared_bin``, ``handover``, ``crossing``) or a path.

    Returns:
        The checked ``Scenario``.

    Raises:
        ScenarioError: the file is malformed, has an unknown key, names a missing model file,
            or a driver/camera/region for a model instance or camera that does not exist.
    """
    path = scenario_path(name_or_path)
    try:
        raw = yaml_load_file(str(path))
    except Exception as e:  # PyYAML's own errors carry line numbers; keep them.
        raise ScenarioError(f"{path}: not valid YAML: {e}") from e
    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: expected a mapping of scenario keys, got {type(raw).__name__}")
    check_schema(raw, Scenario, where=str(path))
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path))
    except Exception as e:
        raise ScenarioError(f"{path}: {e}") from e
    scenario.name = scenario.name or path.stem
    check_scenario(scenario, where=str(path))
    return scenario


def _fields(schema: object) -> dict[str, object] | None:
    """Returns {field name: type} for a dataclass or a pydrake serializable, else None."""
    if dc.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dc.fields(schema)}
    drake_fields = getattr(schema, "__fields__", None)
    if isinstance(drake_fields, tuple):
        return {f.name: f.type for f in drake_fields}
    return None


def check_schema(node: object, schema: object, where: str, key: str = "") -> None:
    """Checks that a loaded YAML tree has only keys the schema knows, recursively.

    Values are checked only for shape (mapping/list); pydrake checks the rest.

    Args:
        node: The loaded YAML (dicts, lists, scalars).
        schema: A dataclass, a pydrake serializable class, or a typing form of them.
        where: The file, for error messages.
        key: The dotted key of ``node`` inside the file (``arms.left``); "" for the root.

    Raises:
        ScenarioError: naming the file, the key and what was expected.
    """
    here = f"{where}: {key}" if key else where
    origin = typing.get_origin(schema)
    args = typing.get_args(schema)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in args if a is not type(None)]
        if len(options) == 1:  # Optional[T]
            check_schema(node, options[0], where, key)
        return  # real variants are tagged (!Rpy, ...); pydrake reports those itself
    if origin is list:
        if not isinstance(node, list):
            raise ScenarioError(f"{here}: expected a list, got {_describe(node)}")
        for i, item in enumerate(node):
            check_schema(item, args[0], where, f"{key}[{i}]")
        return
    if origin is dict:
        if not isinstance(node, dict):
            raise ScenarioError(f"{here}: expected a mapping, got {_describe(node)}")
        for name, item in node.items():
            check_schema(item, args[1], where, f"{key}.{name}" if key else str(name))
        return
    fields = _fields(schema)
    if fields is None:
        return
    if not isinstance(node, dict):
        raise ScenarioError(f"{here}: expected a mapping with keys {sorted(fields)}, got {_describe(node)}")
    for name, item in node.items():
        if name not in fields:
            raise ScenarioError(f"{here}: unknown key '{name}'; expected one of {', '.join(sorted(fields))}")
        check_schema(item, fields[name], where, f"{key}.{name}" if key else str(name))


def _describe(node: object) -> str:
    """Returns a short 'type value' description of a YAML node."""
    return f"{type(node).__name__} {repr(node)[:60]}"


def check_scenario(scenario: Scenario, where: str = "scenario") -> None:
    """Checks cross-references: arms, cameras and regions name things that exist.

    Args:
        scenario: The scenario to check.
        where: The file (or description) named in error messages.

    Raises:
        ScenarioError: naming the key, the bad value and what was expected.
    """
    files = scenario.model_files()
    for i, directive in enumerate(scenario.directives):
        if directive.add_model:
            _check_model_file(directive.add_model.file, f"{where}: directives[{i}].add_model.file")
    if not scenario.arms:
        raise ScenarioError(f"{where}: arms: expected at least one arm, e.g. left: {{iiwa: ..., wsg: ...}}")
    for arm_name, arm in scenario.arms.items():
        for key in ("iiwa", "wsg"):
            instance = getattr(arm, key)
            if instance not in files:
                raise ScenarioError(
                    f"{where}: arms.{arm_name}.{key}: '{instance}' is not a model instance of "
                    f"the directives; expected one of {', '.join(sorted(files))}"
                )
        if arm.driver.control_mode != "position_only":
            raise ScenarioError(
                f"{where}: arms.{arm_name}.driver.control_mode: '{arm.driver.control_mode}'; "
                "expected 'position_only' (the station exports position inputs only)"
            )
    camera_names = [c.name for c in scenario.cameras]
    for arm_name, arm in scenario.arms.items():
        for camera in arm.cameras:
            if camera not in camera_names:
                raise ScenarioError(
                    f"{where}: arms.{arm_name}.cameras: '{camera}' is not a camera; expected one of {', '.join(camera_names)}"
                )
    for camera in scenario.cameras:
        if camera_names.count(camera.name) > 1:
            raise ScenarioError(f"{where}: cameras: the name '{camera.name}' is used twice")
        _check_frame(camera.X_PB.base_frame or "world", files, f"{where}: cameras[{camera.name}].X_PB.base_frame")
    for region_name, region in scenario.regions.items():
        key = f"{where}: regions.{region_name}"
        _check_frame(region.frame, files, f"{key}.frame")
        if len(region.center) != 3 or len(region.size) != 3:
            raise ScenarioError(f"{key}: center and size must have 3 numbers each")
        if min(region.size) <= 0:
            raise ScenarioError(f"{key}.size: {region.size}; expected three positive lengths")
        for camera in region.cameras:
            if camera not in camera_names:
                raise ScenarioError(
                    f"{key}.cameras: '{camera}' is not a camera; expected one of {', '.join(camera_names)}"
                )


def _check_model_file(uri: str, key: str) -> None:
    """Checks that a bundled (package://bimanual/...) or local model file exists."""
    if uri.startswith("package://bimanual/"):
        path = DATA_DIR / uri.removeprefix("package://bimanual/")
    elif uri.startswith("file://"):
        path = Path(uri.removeprefix("file://"))
    elif uri.startswith("package://"):
        return  # another package (e.g. drake_models in canonical mode): the parser resolves it
    else:
        raise ScenarioError(f"{key}: '{uri}'; expected a package:// or file:// URI")
    if not path.is_file():
        raise ScenarioError(f"{key}: '{uri}' does not exist (looked for {path})")


def _check_frame(frame: str, instances: dict[str, str], key: str) -> None:
    """Checks that a scoped frame name's model instance is one of the directives'."""
    if frame == "world" or "::" not in frame:
        return
    instance = frame.split("::", 1)[0]
    if instance not in instances:
        raise ScenarioError(
            f"{key}: '{frame}' names model instance '{instance}', which the directives do not add; "
            f"expected one of {', '.join(sorted(instances))}"
        )


def with_arm_bases(scenario: Scenario, bases: dict[str, tuple[list[float], float]]) -> Scenario:
    """Returns a copy of a scenario with some arms' bases welded elsewhere on the floor.

    Args:
        scenario: The scenario.
        bases: {arm name: (base translation in world [x, y, z] (m), yaw about z (degrees))}.

    Returns:
        The new scenario (the original is unchanged).

    Raises:
        ScenarioError: an arm is not in the scenario, or its iiwa is not welded to the world.
    """
    new = copy.deepcopy(scenario)
    for arm, (p_WB, yaw_deg) in bases.items():
        if arm not in new.arms:
            raise ScenarioError(f"{scenario.name}: no arm '{arm}' to move; arms: {', '.join(new.arms)}")
        iiwa = new.arms[arm].iiwa
        welds = [d.add_weld for d in new.directives if d.add_weld and d.add_weld.parent == "world"
                 and d.add_weld.child.startswith(f"{iiwa}::")]
        if len(welds) != 1:
            raise ScenarioError(f"{scenario.name}: arms.{arm}: expected one add_weld of '{iiwa}' to the world, "
                                f"found {len(welds)}")
        X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, np.radians(yaw_deg)), np.asarray(p_WB, dtype=float))
        welds[0].X_PC = Transform(X_WB)
    return new


def region_corners(region: Region) -> np.ndarray:
    """Returns the 8 corners of a region's box in the region's frame, shape (8, 3)."""
    half = 0.5 * np.asarray(region.size)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return np.asarray(region.center) + signs * half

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

``load_scenario`` checks the file against this schema before pydrake reads it, and the loaded
scenario against what the station needs, so that a typo gives a ``ScenarioError`` naming the
file, the key and what was expected instead of a Drake failure later: a file over
``MAX_SCENARIO_BYTES``, a duplicated key or a YAML alias, an unknown key, non-finite numbers,
non-positive sizes, rates and limits, a plant config or camera Drake refuses, arms other than
``left`` and ``right``, one model instance in two arms, an arm whose ``iiwa`` or ``wsg`` names a
model of the other kind.
"""

# No "from __future__ import annotations" here: pydrake's YAML loader reads the dataclass
# field types at run time and needs real types, not strings.
import copy
import dataclasses as dc
import functools
import math
import types
import typing
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_load_typed
from pydrake.manipulation import IiwaDriver, SchunkWsgDriver
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import ModelDirective
from pydrake.multibody.plant import ApplyMultibodyPlantConfig, MultibodyPlant, MultibodyPlantConfig
from pydrake.systems.sensors import CameraConfig

from bimanual.station.models import DATA_DIR

SCENARIOS_DIR = DATA_DIR / "scenarios"
SCENARIO_NAMES = ("shared_bin", "handover", "crossing")
ARM_NAMES = ("left", "right")
MAX_SCENARIO_BYTES = 1_000_000
"""Scenario files are a few kB; a larger file is refused before it is read."""
MAX_SCENARIO_NODES = 200_000
"""Values in a scenario's YAML tree with aliases (``*camera``) expanded; more is refused (an alias bomb)."""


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
    if path.is_dir():
        raise ScenarioError(f"scenario '{name_or_path}' is a folder; expected a scenario .yaml file")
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
        small = path.stat().st_size <= MAX_SCENARIO_BYTES
        content = path.read_bytes() if small else None
    except OSError:
        content = None  # read_yaml names the file and the error
    if content is None:
        return _load_checked(path, path.resolve(), content)
    return copy.deepcopy(_load_checked(path, path.resolve(), content))


@functools.lru_cache(maxsize=64)
def _load_checked(path: Path, resolved: Path, content: bytes | None) -> Scenario:
    """Reads and checks a scenario file once per content in a process: every trial's spawn loads its
    scenario, and reading and checking it takes about 0.1 s of CPU (``resolved``, the absolute path,
    tells apart files of one name in different folders; their model URIs may resolve differently)."""
    raw = read_yaml(path)
    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: expected a mapping of scenario keys, got {type(raw).__name__}")
    check_schema(raw, Scenario, where=str(path))
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path))
    except (Exception, SystemExit) as e:  # Drake's own checks may end in SystemExit
        raise ScenarioError(f"{path}: {e}") from None
    scenario.name = scenario.name or path.stem
    check_scenario(scenario, where=str(path))
    return scenario


class _StrictLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """PyYAML's safe loader (libyaml's when present) that refuses duplicated keys and keeps Drake's tags' values."""

    def construct_mapping(self, node, deep=False):
        seen: dict[object, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":  # "<<: *base": its keys may be overridden
                continue
            key = self.construct_object(key_node, deep=True)
            if key in seen:
                raise ScenarioError(f"line {key_node.start_mark.line + 1}: key '{key}' appears twice in one mapping "
                                    f"(first on line {seen[key]}); expected each key once")
            seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)


def _construct_tagged(loader: yaml.SafeLoader, suffix: str, node: yaml.Node) -> object:
    """Builds a Drake-tagged node (``!Rpy {...}``) as its plain mapping, list or scalar."""
    if isinstance(node, yaml.MappingNode):
        return loader.construct_mapping(node, deep=True)
    if isinstance(node, yaml.SequenceNode):
        return loader.construct_sequence(node, deep=True)
    return loader.construct_scalar(node)


_StrictLoader.add_multi_constructor("!", _construct_tagged)


def read_yaml(path: Path) -> object:
    """Reads a scenario file's YAML tree, refusing large files, duplicated keys and alias bombs.

    Raises:
        ScenarioError: naming the file (and the line, for YAML errors).
    """
    try:
        size = path.stat().st_size
        if size > MAX_SCENARIO_BYTES:
            raise ScenarioError(f"{path}: {size} bytes; scenario files are at most {MAX_SCENARIO_BYTES} bytes")
        text = path.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"{path}: cannot read it as UTF-8 text: {e}") from None
    try:
        tree = yaml.load(text, Loader=_StrictLoader)
    except ScenarioError as e:
        raise ScenarioError(f"{path}: {e}") from None
    except (yaml.YAMLError, ValueError, TypeError, RecursionError) as e:  # PyYAML's errors carry line numbers
        raise ScenarioError(f"{path}: not valid YAML: {e}") from None
    stack, count = [tree], 0
    while stack:
        node = stack.pop()
        count += 1
        if count > MAX_SCENARIO_NODES:
            raise ScenarioError(f"{path}: more than {MAX_SCENARIO_NODES} values once its aliases are expanded; "
                                "expected a scenario of a few hundred")
        stack.extend(node.values() if isinstance(node, dict) else node if isinstance(node, list) else ())
    return tree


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
    """Checks a scenario against what the station needs before Drake sees it.

    Cross-references (arms, cameras and regions name things that exist), numbers (finite
    everywhere; positive where a size, rate, step or force must be), poses Drake can evaluate,
    and the plant config and cameras as Drake itself would check them.

    Args:
        scenario: The scenario to check.
        where: The file (or description) named in error messages.

    Raises:
        ScenarioError: naming the key, the bad value and what was expected.
    """
    files = scenario.model_files()
    _check_numbers(scenario, where)
    _check_plant_config(scenario.plant_config, f"{where}: plant_config")
    for i, directive in enumerate(scenario.directives):
        if directive.add_model:
            _check_model_file(directive.add_model.file, f"{where}: directives[{i}].add_model.file")
    _check_arms(scenario, files, where)
    _check_cameras(scenario, files, where)
    camera_names = [c.name for c in scenario.cameras]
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


def _nodes(value: object, key: str) -> typing.Iterator[tuple[str, object]]:
    """Yields (dotted key, value) for everything inside a value (dataclasses, pydrake serializables,
    lists, dicts, arrays), then the value itself: the innermost key first."""
    if isinstance(value, np.ndarray):
        children = ((f"{key}[{i}]", v) for i, v in enumerate(value.ravel()))
    elif isinstance(value, (list, tuple)):
        children = ((f"{key}[{i}]", v) for i, v in enumerate(value))
    elif isinstance(value, dict):
        children = ((f"{key}.{k}", v) for k, v in value.items())
    elif dc.is_dataclass(value) and not isinstance(value, type):
        children = ((f"{key}.{f.name}", getattr(value, f.name)) for f in dc.fields(value))
    elif isinstance(getattr(type(value), "__fields__", None), tuple):
        children = ((f"{key}.{f.name}", getattr(value, f.name)) for f in type(value).__fields__)
    else:
        children = ()
    for child_key, child in children:
        yield from _nodes(child, child_key)
    yield key, value


def _check_numbers(scenario: Scenario, where: str) -> None:
    """Checks that every number is finite and every pose (``Transform``) evaluates."""
    for key, value in _nodes(scenario, ""):
        key = key.lstrip(".")
        if isinstance(value, (float, np.floating)) and not math.isfinite(value):
            raise ScenarioError(f"{where}: {key}: {value}; expected a finite number")
        if isinstance(value, Transform):
            try:
                value.GetDeterministicValue()
            except (Exception, SystemExit) as e:
                raise ScenarioError(f"{where}: {key}: not a valid pose: {e}") from None


def _positive(value: float, key: str, allow_zero: bool = False) -> None:
    """Raises ScenarioError unless ``value`` > 0 (>= 0 with ``allow_zero``)."""
    if not (value >= 0 if allow_zero else value > 0):
        raise ScenarioError(f"{key}: {value}; expected a number {'>=' if allow_zero else '>'} 0")


def _check_plant_config(config: MultibodyPlantConfig, key: str) -> None:
    """Checks the plant config as Drake would apply it (on an empty plant), with a discrete time step."""
    _positive(config.time_step, f"{key}.time_step")  # the station simulates a discrete plant
    try:
        ApplyMultibodyPlantConfig(config, MultibodyPlant(config.time_step))
    except (Exception, SystemExit) as e:
        raise ScenarioError(f"{key}: Drake refuses it: {e}") from None


def _check_arms(scenario: Scenario, files: dict[str, str], where: str) -> None:
    """Checks the arms: left and right, each its own iiwa and gripper of the right kind, positive settings."""
    if sorted(scenario.arms) != sorted(ARM_NAMES):
        raise ScenarioError(f"{where}: arms: {', '.join(scenario.arms) or 'none'}; expected exactly "
                            f"{' and '.join(ARM_NAMES)} (the station has two arms)")
    owner: dict[str, str] = {}
    for arm_name, arm in scenario.arms.items():
        for key, kind in (("iiwa", "iiwa"), ("wsg", "wsg")):
            instance, here = getattr(arm, key), f"{where}: arms.{arm_name}.{key}"
            if instance not in files:
                raise ScenarioError(f"{here}: '{instance}' is not a model instance of the directives; "
                                    f"expected one of {', '.join(sorted(files))}")
            if instance in owner:
                raise ScenarioError(f"{here}: '{instance}' is already {owner[instance]}; each arm needs "
                                    "model instances of its own")
            owner[instance] = f"arms.{arm_name}.{key}"
            if kind not in Path(files[instance]).name.lower():
                raise ScenarioError(f"{here}: '{instance}' is the model '{files[instance]}'; expected "
                                    f"{'an iiwa arm' if kind == 'iiwa' else 'a WSG gripper'} (a file named *{kind}*)")
        if arm.driver.control_mode != "position_only":
            raise ScenarioError(
                f"{where}: arms.{arm_name}.driver.control_mode: '{arm.driver.control_mode}'; "
                "expected 'position_only' (the station exports position inputs only)"
            )
        key = f"{where}: arms.{arm_name}"
        _positive(arm.wsg_force_limit, f"{key}.wsg_force_limit")
        _positive(arm.driver.ext_joint_filter_tau, f"{key}.driver.ext_joint_filter_tau")
        _positive(arm.driver.lcm_status_period, f"{key}.driver.lcm_status_period")
        gains = np.asarray(arm.wsg_driver.pid_gains, dtype=float)
        if gains.shape != (3,) or np.any(gains < 0):
            raise ScenarioError(f"{key}.wsg_driver.pid_gains: {gains.tolist()}; expected three numbers >= 0 [kp, ki, kd]")
        if arm.driver.desired_kp_gains is not None and np.any(np.asarray(arm.driver.desired_kp_gains) < 0):
            raise ScenarioError(f"{key}.driver.desired_kp_gains: expected numbers >= 0")
        camera_names = [c.name for c in scenario.cameras]
        for camera in arm.cameras:
            if camera not in camera_names:
                raise ScenarioError(
                    f"{key}.cameras: '{camera}' is not a camera; expected one of {', '.join(camera_names)}")


def _check_cameras(scenario: Scenario, files: dict[str, str], where: str) -> None:
    """Checks the cameras: unique names, frames that exist, positive rates, and Drake's own camera checks."""
    camera_names = [c.name for c in scenario.cameras]
    for camera in scenario.cameras:
        key = f"{where}: cameras[{camera.name}]"
        if camera_names.count(camera.name) > 1:
            raise ScenarioError(f"{where}: cameras: the name '{camera.name}' is used twice")
        _check_frame(camera.X_PB.base_frame or "world", files, f"{key}.X_PB.base_frame")
        _positive(camera.fps, f"{key}.fps")
        _positive(camera.capture_offset, f"{key}.capture_offset", allow_zero=True)
        _positive(camera.output_delay, f"{key}.output_delay", allow_zero=True)
        try:
            camera.MakeCameras()  # Drake's own checks: sizes, focal lengths, clipping ranges
        except (Exception, SystemExit) as e:
            raise ScenarioError(f"{key}: Drake refuses it: {' '.join(str(e).split())}") from None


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

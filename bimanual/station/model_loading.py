"""Model files parsed from their text: the same plant, without sdformat's set-up per file.

Drake's SDFormat parser sets up sdformat's description of the format again for every model
*file* it parses (about 60 ms of CPU, whatever the model), but not for a model given as a
string: the same text parses in 0.5-4 ms (after the first). A station adds 17-23 model files,
and every trial builds a station, so ``add_model`` reads an SDFormat file and parses its text,
and ``process_directives`` does that for the directives' ``add_model`` entries (the rest
go to ``ProcessModelDirectives`` as they are). A string has no folder to resolve relative paths
against, so a file that names other files (``<uri>``, ``<include>``) or a deformable body is
parsed from its file, as is every other format. A parse error names the file (Drake's warnings
about a model parsed from text name ``<literal-string>``, with the file's line numbers).
"""

from __future__ import annotations

from pathlib import Path

from pydrake.math import RigidTransform
from pydrake.multibody.parsing import (
    AddModel,
    GetScopedFrameByName,
    ModelDirective,
    ModelDirectives,
    Parser,
    ProcessModelDirectives,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, QuaternionFloatingJoint

FILE_ONLY_MARKERS = ("<uri", "<include", "<drake:deformable")
"""Text that makes an SDFormat file load from its file: it names other files, or has a deformable body."""

WHOLE_LIST_DIRECTIVES = ("add_collision_filter_group", "add_directives")
"""Directives ``ProcessModelDirectives`` must see with the whole list (groups are resolved at its end)."""


def add_model(parser: Parser, url: str, name: str | None = None) -> ModelInstanceIndex:
    """Adds the one model of a model file, as ``parser.AddModels(url=url)`` does.

    Args:
        parser: The parser (its package map resolves ``url``).
        url: A ``package://`` or ``file://`` URL of a file with exactly one model.
        name: The model instance's name (default: the file's model name, made unique when the
            parser auto-renames).

    Returns:
        The new model instance.

    Raises:
        ValueError: the file has more or fewer than one model, or ``name`` is taken.
        RuntimeError: Drake's parser failed (the message names the file).
    """
    path = parser.package_map().ResolveUrl(url)
    text = model_text(path)
    if text is None:
        instances = parser.AddModels(url=url) if name is None else _add_file_named(parser, url, name)
    else:
        try:
            instances = _add_text(parser, text, name)
        except RuntimeError as e:  # Drake names the text "<literal-string>"; its line numbers are the file's
            raise RuntimeError(f"model file {path}: {e}") from None
    if len(instances) != 1:
        raise ValueError(f"model file '{url}': expected one model, found {len(instances)}")
    return instances[0]


def model_text(path: str | Path) -> str | None:
    """Returns an SDFormat file's text if it can be parsed from a string, else None (read at every call:
    reading takes microseconds, and an edited file is never stale)."""
    path = Path(path)
    if path.suffix != ".sdf":
        return None
    text = path.read_text()
    return None if any(marker in text for marker in FILE_ONLY_MARKERS) else text


def _add_text(parser: Parser, text: str, name: str | None) -> list[ModelInstanceIndex]:
    """Parses a model's text; with ``name``, the instance is renamed to it (before Finalize)."""
    plant = parser.plant()
    if name is not None and plant.HasModelInstanceNamed(name):
        raise ValueError(f"model instance '{name}' already exists")
    renaming = parser.GetAutoRenaming()
    parser.SetAutoRenaming(renaming or name is not None)  # the file's own name may be taken; it is replaced
    try:
        instances = parser.AddModelsFromString(text, "sdf")
    finally:
        parser.SetAutoRenaming(renaming)
    if name is not None and len(instances) == 1:
        plant.RenameModelInstance(instances[0], name)
    return instances


def _add_file_named(parser: Parser, url: str, name: str) -> list[ModelInstanceIndex]:
    """Adds a model file under a given instance name (an ``add_model`` directive, parsed from the file)."""
    before = parser.plant().num_model_instances()
    directive = ModelDirective(add_model=AddModel(file=url, name=name))
    ProcessModelDirectives(ModelDirectives(directives=[directive]), parser.plant(), parser)
    return [ModelInstanceIndex(i) for i in range(before, parser.plant().num_model_instances())]


def process_directives(directives: list[ModelDirective], plant: MultibodyPlant, parser: Parser) -> None:
    """Applies model directives to a plant, as ``ProcessModelDirectives`` does.

    Each ``add_model`` whose file ``model_text`` can parse from text is added with ``add_model``
    and its defaults set here, each ``add_weld`` welds here (``ProcessModelDirectives`` welds only
    models it added itself), and runs of the other directives go to ``ProcessModelDirectives`` in
    order. A list with a collision filter group or nested directives goes to it whole.

    Args:
        directives: The directives, in order.
        plant: The plant (not finalized); ``parser`` adds to it.
        parser: The parser, whose package map resolves the files.
    """
    if any(getattr(d, kind) for d in directives for kind in WHOLE_LIST_DIRECTIVES):
        ProcessModelDirectives(ModelDirectives(directives=list(directives)), plant, parser)
        return
    pending: list[ModelDirective] = []
    for directive in directives:
        model = directive.add_model
        fast = directive.add_weld or (model and _parsable(parser, model.file))
        if not fast:
            pending.append(directive)
            continue
        if pending:
            ProcessModelDirectives(ModelDirectives(directives=pending), plant, parser)
            pending = []
        if directive.add_weld:
            _weld(plant, directive.add_weld)
        else:
            _apply_defaults(plant, add_model(parser, model.file, model.name), model)
    if pending:
        ProcessModelDirectives(ModelDirectives(directives=pending), plant, parser)


def _weld(plant: MultibodyPlant, weld) -> None:
    """Welds an ``add_weld``'s child frame to its parent frame at X_PC (identity if not given)."""
    X_PC = weld.X_PC.GetDeterministicValue() if weld.X_PC is not None else RigidTransform()
    plant.WeldFrames(_scoped_frame(plant, weld.parent), _scoped_frame(plant, weld.child), X_PC)


def _scoped_frame(plant: MultibodyPlant, name: str):
    """Returns the frame of a scoped name (``model::frame``, or ``world``)."""
    return plant.world_frame() if name == "world" else GetScopedFrameByName(plant, name)


def _parsable(parser: Parser, url: str) -> bool:
    """Tells whether a directive's model file is parsed from text (a URL the package map cannot resolve is
    left to ``ProcessModelDirectives``, which names it in its error)."""
    try:
        path = parser.package_map().ResolveUrl(url)
    except RuntimeError:
        return False
    return model_text(path) is not None


def _apply_defaults(plant: MultibodyPlant, instance: ModelInstanceIndex, model) -> None:
    """Sets an ``add_model``'s default joint positions and free body poses, as ``ProcessModelDirectives`` does."""
    for joint_name, positions in model.default_joint_positions.items():
        plant.GetMutableJointByName(joint_name, instance).set_default_positions(positions)
    for child_name, pose in model.default_free_body_pose.items():
        parent = _scoped_frame(plant, pose.base_frame or "world")
        _set_default_free_body_pose(plant, instance, parent, child_name, pose.GetDeterministicValue())


def _set_default_free_body_pose(plant: MultibodyPlant, instance: ModelInstanceIndex, parent, child_name: str,
                                X_PC: RigidTransform) -> None:
    """A rigid body's default pose: set directly when it is the body's frame in world, else through a
    quaternion floating joint from ``parent`` (Drake's rule for ``default_free_body_pose``)."""
    if child_name:
        child = plant.GetFrameByName(child_name, instance)
    else:
        bodies = plant.GetBodyIndices(instance)
        if len(bodies) != 1:
            raise ValueError(f"model instance '{plant.GetModelInstanceName(instance)}' has {len(bodies)} bodies, "
                             "so its default_free_body_pose must name one")
        child = plant.get_body(bodies[0]).body_frame()
    if parent.index() == plant.world_frame().index() and child.GetFixedPoseInBodyFrame().IsExactlyIdentity():
        plant.SetDefaultFloatingBaseBodyPose(child.body(), X_PC)
        return
    joint_name = child.body().name()
    while plant.HasJointNamed(joint_name, instance):
        joint_name = "_" + joint_name
    joint = plant.AddJoint(QuaternionFloatingJoint(joint_name, parent, child))
    joint.SetDefaultPose(X_PC)

"""Where the project's robot, fixture and object models come from.

By default every model is the project's own SDF under ``data/models`` (package
``bimanual``), written with primitive geometry, so nothing is downloaded and
the package works offline.  *Canonical* mode swaps each bundled model that has
a twin in Drake's ``drake_models`` package for that twin (meshes, textures);
the twins keep the same body names and frames, so scenarios work in both.

Canonical mode is chosen per call or with the environment variable
``BIMANUAL_CANONICAL_MODELS``; a local copy of ``drake_models`` is named per
call or with ``BIMANUAL_DRAKE_MODELS`` (otherwise Drake's own remote
``drake_models`` package is used, which needs the network).
"""

from __future__ import annotations

import os
from pathlib import Path

from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import MultibodyPlant

DATA_DIR: Path = Path(__file__).resolve().parents[2] / "data"
"""Root of the ``bimanual`` package (the folder holding its package.xml)."""

MODELS_DIR: Path = DATA_DIR / "models"
"""Folder of the bundled model files."""

PACKAGE_NAME = "bimanual"
DRAKE_MODELS_PACKAGE = "drake_models"

CANONICAL_ENV = "BIMANUAL_CANONICAL_MODELS"
DRAKE_MODELS_ENV = "BIMANUAL_DRAKE_MODELS"

_TRUE = ("1", "true", "yes")
_FALSE = ("0", "false", "no", "")

YCB_OBJECTS: tuple[str, ...] = (
    "003_cracker_box",
    "004_sugar_box",
    "005_tomato_soup_can",
    "006_mustard_bottle",
    "009_gelatin_box",
    "010_potted_meat_can",
)
"""YCB objects with a bundled stand-in and a twin in ``drake_models/ycb``."""

OBJECTS: tuple[str, ...] = YCB_OBJECTS + ("061_foam_brick",)
"""Every bundled object, by its YCB name."""

_BUNDLED = "package://bimanual/models/"
_CANONICAL = "package://drake_models/"

BUNDLED_MODELS: dict[str, str] = {
    "iiwa7": _BUNDLED + "iiwa7/iiwa7.sdf",
    "wsg50": _BUNDLED + "wsg50/wsg50.sdf",
    "bin": _BUNDLED + "bin/bin.sdf",
    "floor": _BUNDLED + "table/floor.sdf",
    "camera_box": _BUNDLED + "camera/camera_box.sdf",
    **{name: _BUNDLED + f"objects/{name}.sdf" for name in OBJECTS},
}
"""Short model name -> URI of the bundled model."""

CANONICAL_MODELS: dict[str, str] = {
    BUNDLED_MODELS["iiwa7"]: _CANONICAL + "iiwa_description/sdf/iiwa7_with_box_collision.sdf",
    BUNDLED_MODELS["wsg50"]: _CANONICAL + "wsg_50_description/sdf/schunk_wsg_50_with_tip.sdf",
    BUNDLED_MODELS["bin"]: _CANONICAL + "manipulation_station/bin.sdf",
    BUNDLED_MODELS["061_foam_brick"]: _CANONICAL + "manipulation_station/061_foam_brick.sdf",
    **{BUNDLED_MODELS[name]: _CANONICAL + f"ycb/{name}.sdf" for name in YCB_OBJECTS},
}
"""Bundled URI -> URI of its twin in ``drake_models`` (only models that have one)."""


def use_canonical_models(canonical: bool | None = None) -> bool:
    """Tells whether to load the canonical ``drake_models`` twins.

    Args:
        canonical: The answer, if given; ``None`` reads ``BIMANUAL_CANONICAL_MODELS``
            ("1", "true", "yes" mean on; "0", "false", "no" or empty mean off;
            unset means off).

    Returns:
        True for canonical mode, False for the bundled models.

    Raises:
        ValueError: The environment variable holds anything else.
    """
    if canonical is not None:
        return bool(canonical)
    value = os.environ.get(CANONICAL_ENV, "").strip().lower()
    if value in _TRUE:
        return True
    if value in _FALSE:
        return False
    raise ValueError(
        f"{CANONICAL_ENV}={os.environ[CANONICAL_ENV]!r} is not understood; "
        f"use one of {_TRUE + _FALSE[:-1]} or leave it empty"
    )


def drake_models_path(path: str | Path | None = None) -> Path | None:
    """Finds a local copy of Drake's ``drake_models`` package.

    Args:
        path: The folder, if given; ``None`` reads ``BIMANUAL_DRAKE_MODELS``
            (unset or empty means none).

    Returns:
        The folder, or None when no local copy is named.

    Raises:
        FileNotFoundError: The named folder does not exist or has no package.xml.
    """
    if path is None:
        path = os.environ.get(DRAKE_MODELS_ENV) or None
        if path is None:
            return None
    folder = Path(path).expanduser().resolve()
    if not (folder / "package.xml").is_file():
        raise FileNotFoundError(
            f"drake_models path {str(path)!r} is not a package folder "
            f"(expected {folder / 'package.xml'})"
        )
    return folder


def shared_drake_models() -> Path | None:
    """Finds the read-only ``drake_models`` copy laid beside the repository.

    Returns:
        ``<repo>/../shared/drake_models`` if it holds a package.xml, else None.
    """
    folder = DATA_DIR.parent.parent / "shared" / DRAKE_MODELS_PACKAGE
    return folder if (folder / "package.xml").is_file() else None


def configure_package_map(
    package_map: PackageMap,
    canonical: bool | None = None,
    drake_models: str | Path | None = None,
) -> None:
    """Sets up a PackageMap for the chosen model source.

    Always maps ``bimanual`` to ``DATA_DIR``.  In bundled mode it removes
    ``drake_models``, so no model can resolve (or try to download) it.  In
    canonical mode a local ``drake_models`` copy, if named, replaces Drake's
    remote one; otherwise the remote package is left in place.

    Args:
        package_map: The map to change (e.g. ``parser.package_map()``).
        canonical: Canonical mode; None reads the environment.
        drake_models: Local ``drake_models`` folder; None reads the environment.
    """
    if package_map.Contains(PACKAGE_NAME):
        if Path(package_map.GetPath(PACKAGE_NAME)).resolve() != DATA_DIR:
            package_map.Remove(PACKAGE_NAME)
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(DATA_DIR / "package.xml"))

    if not use_canonical_models(canonical):
        if package_map.Contains(DRAKE_MODELS_PACKAGE):
            package_map.Remove(DRAKE_MODELS_PACKAGE)
        return
    local = drake_models_path(drake_models)
    if local is not None:
        if package_map.Contains(DRAKE_MODELS_PACKAGE):
            package_map.Remove(DRAKE_MODELS_PACKAGE)
        package_map.Add(DRAKE_MODELS_PACKAGE, str(local))


def make_parser(
    plant: MultibodyPlant,
    canonical: bool | None = None,
    drake_models: str | Path | None = None,
) -> Parser:
    """Makes a Parser whose package map is set up by configure_package_map.

    Args:
        plant: The plant to add models to.
        canonical: Canonical mode; None reads the environment.
        drake_models: Local ``drake_models`` folder; None reads the environment.

    Returns:
        The parser.
    """
    parser = Parser(plant)
    configure_package_map(parser.package_map(), canonical, drake_models)
    return parser


def resolve_model_uri(uri: str, canonical: bool) -> str:
    """Maps a bundled model URI to the URI to load.

    Args:
        uri: A model URI, usually a value of BUNDLED_MODELS.
        canonical: Whether canonical mode is on.

    Returns:
        The canonical twin's URI in canonical mode when there is one, else ``uri``.
    """
    if canonical:
        return CANONICAL_MODELS.get(uri, uri)
    return uri

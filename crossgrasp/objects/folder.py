"""A user's own objects: a folder of OBJ / STL / PLY meshes as an object set (``--objects DIR`` everywhere a set is
named: `crossgrasp evaluate`, `synth`, `env check`, the eval recipes' ``objects``).

Every mesh is checked when the folder is loaded, with the same rules as the shipped sets: `validate_mesh` (loadable,
finite, not degenerate, not of absurd size, non-zero volume; an open mesh is used with its convex hull for volume and
mass properties, as the shipped sets do) and the paper's volume filter (> 1.5 dm^3 removed, as for YCB). A mesh that
fails is left out with its reason, one line each (`ObjectSet.removed`, logged as a warning), and the rest stay usable;
collision parts, URDFs and surface points are then built and cached as for the shipped sets.

Units: meshes in metres, or a stated scale in ``objects.yaml`` beside them (``scale: 0.001`` for millimetres).

Example:
    >>> import tempfile, trimesh
    >>> d = tempfile.mkdtemp()
    >>> _ = trimesh.creation.box((40, 50, 60)).export(f"{d}/block.stl")
    >>> _ = open(f"{d}/objects.yaml", "w").write("scale: 0.001\\n")
    >>> s = folder_object_set(d)
    >>> s.names, s.get("block").extents.round(3).tolist()
    (['block'], [0.04, 0.05, 0.06])
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import yaml

from crossgrasp.objects import filters
from crossgrasp.objects.sources import FileSource
from crossgrasp.objects.validate import InvalidMeshError, solid_volume, validate_mesh

__all__ = ["MESH_SUFFIXES", "SETTINGS_FILE", "folder_object_set", "folder_scale", "is_object_folder"]

log = logging.getLogger(__name__)

MESH_SUFFIXES = (".obj", ".stl", ".ply")
SETTINGS_FILE = "objects.yaml"
_SETTINGS_KEYS = ("scale",)


def is_object_folder(name: str) -> bool:
    """True when `name` names an existing folder (rather than a shipped set)."""
    return Path(name).expanduser().is_dir()


def folder_scale(folder: Path) -> float:
    """The scale of `folder`'s meshes (metres per file unit) from its ``objects.yaml``; 1 without one.

    Raises:
        ValueError: a malformed file, an unknown key or a scale that is not a positive finite number.
    """
    path = folder / SETTINGS_FILE
    if not path.is_file():
        return 1.0
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as err:
        raise ValueError(f"{path}: not valid YAML: {err}") from err
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping such as 'scale: 0.001', got {type(data).__name__}")
    unknown = [k for k in data if k not in _SETTINGS_KEYS]
    if unknown:
        raise ValueError(f"{path}: unknown keys {unknown}; valid keys: {', '.join(_SETTINGS_KEYS)}")
    scale = data.get("scale", 1.0)
    if isinstance(scale, bool) or not isinstance(scale, int | float) or not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"{path}: scale must be a positive number (metres per unit, 0.001 for mm), got {scale!r}")
    return float(scale)


def folder_object_set(folder: str | Path, *, limit: int | None = None):
    """The meshes of `folder` as an `ObjectSet` named after the folder; see the module docstring.

    Raises:
        ValueError: not a folder, no mesh file in it, a bad ``objects.yaml``, or no mesh usable (every reason listed).
    """
    from crossgrasp.objects.sets import ObjectSet

    root = Path(folder).expanduser()
    if not root.is_dir():
        raise ValueError(f"object folder {folder} does not exist (or is not a folder)")
    scale = folder_scale(root)
    files = sorted(p for p in root.iterdir() if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)
    if not files:
        raise ValueError(f"object folder {folder} holds no mesh file ({', '.join(MESH_SUFFIXES)})")
    stems = [p.stem for p in files]
    sources, removed = {}, {}
    for path in files:
        name = path.stem if stems.count(path.stem) == 1 else path.name  # mug.obj and mug.stl keep their suffixes
        reason = _removal_reason(path, name, scale)
        if reason is None:
            sources[name] = FileSource(str(path.resolve()), scale)
        else:
            removed[path.name] = reason
            log.warning("object folder %s: %s left out: %s", folder, path.name, reason)
    if not sources:
        why = "; ".join(f"{k}: {v}" for k, v in removed.items())
        raise ValueError(f"object folder {folder}: none of its {len(files)} meshes can be used ({why})")
    if limit is not None:
        sources = dict(list(sources.items())[:limit])
    return ObjectSet(str(folder), sources, removed=removed)


def _removal_reason(path: Path, name: str, scale: float) -> str | None:
    """Why the mesh at `path` cannot be used (validation or the volume filter), or None."""
    try:
        mesh = validate_mesh(FileSource(str(path), scale).load(), name)
    except InvalidMeshError as err:
        return f"invalid mesh: {str(err).removeprefix(name + ': ')}"
    except Exception as err:  # a file trimesh cannot parse
        return f"not loadable: {type(err).__name__}: {err}"
    return filters.ycb_removal_reason(solid_volume(mesh))

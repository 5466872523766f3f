"""Named object sets: ``train`` (procedural: pybullet_data random_urdfs blobs + our generator), ``ycb`` (the YCB test
objects after the paper's volume filter) and ``smoke`` (4 exact primitives for CI).

Loading a set only lists names (a folder listing at most): no mesh is opened until an object is used.

Example:
    >>> s = load_object_set("smoke")
    >>> s.names
    ['sphere_r30mm', 'cube_50mm', 'cylinder_r25mm_h100mm', 'box_40x60x80mm']
    >>> s.get("cube_50mm").set_name
    'smoke'
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

from crossgrasp.objects import filters, procedural
from crossgrasp.objects.asset import MeshSource, ObjectAsset
from crossgrasp.objects.sources import (
    FileSource,
    PrimitiveSource,
    ProceduralSource,
    RandomUrdfSource,
    random_urdf_dir,
    ycb_stl_dir,
)

__all__ = ["ObjectSet", "list_object_sets", "load_object_set"]


class ObjectSet:
    """An ordered, lazily loaded collection of `ObjectAsset`s.

    Args:
        name: the set's name.
        sources: object name -> mesh source, in the set's (deterministic) order.
        removed: source objects left out of the set -> why (the filters; shown by the CLIs).

    Attributes:
        name: the set's name.
        names: the object names, in order.
        removed: as given.

    Example:
        >>> s = load_object_set("ycb", limit=3)
        >>> len(s), s.names[0]
        (3, '002_master_chef_can')
        >>> [a.name for a in s] == s.names
        True
    """

    def __init__(self, name: str, sources: dict[str, MeshSource], removed: dict[str, str] | None = None) -> None:
        self.name = name
        self.removed = dict(removed or {})
        self._sources = dict(sources)
        self.names: list[str] = list(self._sources)
        self._assets: dict[str, ObjectAsset] = {}

    def __len__(self) -> int:
        return len(self.names)

    def __contains__(self, name: object) -> bool:
        return name in self._sources

    def __iter__(self) -> Iterator[ObjectAsset]:
        return (self.get(n) for n in self.names)

    def __repr__(self) -> str:
        return f"ObjectSet({self.name!r}, {len(self)} objects)"

    def get(self, name: str) -> ObjectAsset:
        """The object called `name` (the same `ObjectAsset` on every call). Raises ValueError naming valid objects."""
        if name not in self._sources:
            close = [n for n in self.names if name.lower() in n.lower()][:10] or self.names[:10]
            more = f" (and {len(self) - len(close)} more)" if len(self) > len(close) else ""
            raise ValueError(
                f"unknown object {name!r} in set {self.name!r}; valid names include: {', '.join(close)}{more}"
            )
        if name not in self._assets:
            self._assets[name] = ObjectAsset(name, self.name, self._sources[name])
        return self._assets[name]

    def subset(self, names: list[str]) -> ObjectSet:
        """A set of some of these objects, in the order given (e.g. one YCB object for a test or a demo)."""
        for n in names:
            self.get(n)  # raises for unknown names
        return ObjectSet(self.name, {n: self._sources[n] for n in names}, removed=self.removed)


def _smoke() -> dict[str, MeshSource]:
    return {
        "sphere_r30mm": PrimitiveSource("sphere", (0.03,)),
        "cube_50mm": PrimitiveSource("box", (0.05, 0.05, 0.05)),
        "cylinder_r25mm_h100mm": PrimitiveSource("cylinder", (0.025, 0.10)),
        "box_40x60x80mm": PrimitiveSource("box", (0.04, 0.06, 0.08)),
    }


def _ycb() -> dict[str, MeshSource]:
    paths = sorted(ycb_stl_dir().glob("*.stl"))
    return {p.stem: FileSource(str(p)) for p in paths if p.stem not in filters.YCB_REMOVED}


def _train() -> dict[str, MeshSource]:
    sources: dict[str, MeshSource] = {}
    root = random_urdf_dir()
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        if folder.name not in filters.RANDOM_URDF_REMOVED:
            sources[f"blob_{folder.name}"] = RandomUrdfSource(str(folder / f"{folder.name}.urdf"))
    for name in procedural.procedural_names():
        family, index = procedural.parse_name(name)
        sources[name] = ProceduralSource(family, index)
    return sources


_SETS: dict[str, Callable[[], dict[str, MeshSource]]] = {"train": _train, "ycb": _ycb, "smoke": _smoke}


_REMOVED: dict[str, Callable[[], dict[str, str]]] = {
    "train": lambda: {f"blob_{k}": v for k, v in filters.RANDOM_URDF_REMOVED.items()},
    "ycb": lambda: dict(filters.YCB_REMOVED),
}


def list_object_sets() -> list[str]:
    """Names of the object sets: ``["train", "ycb", "smoke"]``."""
    return list(_SETS)


def load_object_set(name: str, *, limit: int | None = None) -> ObjectSet:
    """Load an object set by name (cheap: no mesh is opened), or a folder of the user's meshes.

    Args:
        name: one of `list_object_sets()`, or a folder of OBJ / STL / PLY meshes (`crossgrasp.objects.folder`:
            every mesh is checked as the folder loads, and those that cannot be used are left out with a reason).
        limit: keep only the first `limit` objects (in the set's order).

    Returns:
        The `ObjectSet`.

    Raises:
        ValueError: an unknown set name (the message lists the valid ones), a negative limit, or a folder with no
            usable mesh.

    Example:
        >>> len(load_object_set("train")) >= 300
        True
    """
    from crossgrasp.objects.folder import folder_object_set, is_object_folder

    if limit is not None and limit < 0:
        raise ValueError(f"limit must be >= 0, got {limit}")
    if name not in _SETS:
        if isinstance(name, str | Path) and is_object_folder(str(name)):
            return folder_object_set(name, limit=limit)
        raise ValueError(
            f"unknown object set {name!r}; valid sets: {', '.join(_SETS)}, or a folder of OBJ / STL / PLY meshes"
        )
    sources = _SETS[name]()
    if limit is not None:
        sources = dict(list(sources.items())[:limit])
    return ObjectSet(name, sources, removed=_REMOVED.get(name, dict)())

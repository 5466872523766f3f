"""Synthesis recipes (`recipes/synth/*.yaml`): every setting of a `crossgrasp synth` run in one file.

Sections: ``hand``, ``objects`` (``set``; ``every``: take every n-th object of the set; ``limit``: then the first n), ``synth`` (`SynthConfig` fields), ``select`` (`SynthOptions`
fields other than ``synth``/``sim``/``seed``), ``seed``, ``workers``, ``out`` (the store's root). Unknown sections or
fields are refused with the valid names.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import yaml

from crossgrasp.demos.pipeline import SynthOptions
from crossgrasp.demos.synthesis import SynthConfig

__all__ = ["RECIPES", "SynthRecipe", "load_synth_recipe", "recipe_objects"]

RECIPES = Path(__file__).resolve().parent.parent.parent / "recipes" / "synth"

_SECTIONS = {"hand", "objects", "synth", "select", "seed", "workers", "out"}


@dataclasses.dataclass(frozen=True)
class SynthRecipe:
    """A parsed synthesis recipe."""

    path: Path
    hand: str
    objects: str
    limit: int | None
    every: int
    options: SynthOptions
    workers: int
    out: Path


def _fields(cls, data: dict, where: str) -> dict:
    valid = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - valid
    if unknown:
        raise ValueError(f"{where}: unknown settings {sorted(unknown)}; valid: {sorted(valid)}")
    return data


def load_synth_recipe(path: str | Path | None = None, *, hand: str | None = None) -> SynthRecipe:
    """Read a recipe; without `path`, ``recipes/synth/<hand>.yaml`` if it exists, else ``default.yaml``."""
    if path is None:
        own = RECIPES / f"{hand}.yaml" if hand else None
        path = own if own is not None and own.exists() else RECIPES / "default.yaml"
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"recipe {path} not found; the shipped ones are in {RECIPES}")
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a recipe is a mapping of sections, got {type(data).__name__}")
    unknown = set(data) - _SECTIONS
    if unknown:
        raise ValueError(f"{path}: unknown sections {sorted(unknown)}; valid: {sorted(_SECTIONS)}")
    objects = data.get("objects") or {}
    bad = set(objects) - {"set", "every", "limit"}
    if bad:
        raise ValueError(f"{path}: unknown settings {sorted(bad)} in 'objects'; valid: every, limit, set")
    select = dict(data.get("select") or {})
    for banned in ("synth", "sim", "seed"):
        if banned in select:
            raise ValueError(f"{path}: 'select.{banned}' belongs in its own section")
    synth = SynthConfig(**_fields(SynthConfig, dict(data.get("synth") or {}), f"{path}: synth"))
    for k in ("init_distance", "init_closure"):
        if isinstance(getattr(synth, k), list):
            synth = dataclasses.replace(synth, **{k: tuple(getattr(synth, k))})
    options = SynthOptions(
        synth=synth, seed=int(data.get("seed", 0)), **_fields(SynthOptions, select, f"{path}: select")
    )
    return SynthRecipe(
        path=path,
        hand=str(data.get("hand", hand or "shadow")),
        objects=str(objects.get("set", "train")),
        limit=objects.get("limit"),
        every=int(objects.get("every", 1)),
        options=options,
        workers=int(data.get("workers", 1)),
        out=Path(data.get("out", "data/grasps")),
    )


def recipe_objects(recipe: SynthRecipe, *, set_name: str | None = None, limit: int | None = None):
    """The recipe's objects: every `every`-th object of the set, then the first `limit` of those."""
    from crossgrasp.objects import load_object_set

    full = load_object_set(set_name or recipe.objects)
    names = full.names[:: max(recipe.every, 1)]
    limit = recipe.limit if limit is None else limit
    return full.subset(names[:limit] if limit is not None else names)

"""Synthesis recipes (`recipes/synth/*.yaml`): every setting of a `crossgrasp synth` run in one file.

Sections: ``hand``, ``objects`` (``set``; ``every``: take every n-th object of the set; ``limit``: then the first n),
``synth`` (`SynthConfig`), ``select`` (the `SynthOptions` of the run: how many grasps per object, rounds, the Q1
threshold), ``sim`` (`SimConfig`: the physics and the lift test that validates each grasp), ``seed``, ``workers``,
``out`` (the store's root), and ``map`` (`MapConfig`, absent by default). Read by `crossgrasp.config.load_config`:
unknown keys, wrong types and values out of range are refused before any work starts. `synth_job` turns a recipe
into a run ready to go (its hand, objects and store).

A recipe with a ``map`` section is a mapping recipe (``recipes/synth/map_*.yaml``): instead of synthesising, its run
maps the grasps of ``map.source`` (Shadow's store under ``map.source_root``, default ``out``) to the recipe's hand by
key point IK (`crossgrasp.demos.map_pipeline`); ``select``, ``sim`` and ``synth``'s filter thresholds, surface sample
and signed distance grid apply as they do to synthesis, so mapped and synthesised grasps pass the same checks.
`load_map_recipe` and `map_store` are its entry points.

Example:
    >>> load_synth_recipe(hand="shadow", overrides=["objects.limit=2"]).limit
    2
    >>> load_map_recipe(hand="allegro").map.source
    'shadow'
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

from crossgrasp.config import ConfigError, load_config, recipe_path, setting
from crossgrasp.demos.map_config import MapConfig, finger_pairs
from crossgrasp.demos.pipeline import SynthOptions, synthesize_objects
from crossgrasp.demos.store import GraspStore
from crossgrasp.demos.synthesis import SynthConfig
from crossgrasp.hands.spec import HandSpec
from crossgrasp.sim.world import SimConfig

if TYPE_CHECKING:
    from crossgrasp.objects.sets import ObjectSet

__all__ = [
    "SynthJob",
    "SynthRecipe",
    "SynthRecipeConfig",
    "load_map_recipe",
    "load_synth_recipe",
    "map_store",
    "recipe_objects",
    "synth_job",
]


@dataclasses.dataclass(frozen=True)
class ObjectSelection:
    """Which objects a run synthesises for: every `every`-th object of `set`, then the first `limit` of those."""

    set: str = "train"
    every: int = setting(1, ge=1)
    limit: int | None = setting(None, ge=0)


@dataclasses.dataclass(frozen=True)
class SelectSettings:
    """`SynthOptions` fields of a run (the optimiser, the physics and the seed are sections of their own)."""

    grasps_per_object: int = setting(10, ge=1)
    max_rounds: int = setting(3, ge=1)
    max_validate: int = setting(12, ge=1)
    max_energy: float | None = None
    give_up_after: int | None = setting(12, ge=1)
    geometric_filter: bool = True
    min_q1: float = setting(0.04, ge=0)
    repeats: int | None = setting(None, ge=1)


@dataclasses.dataclass(frozen=True)
class SynthRecipeConfig:
    """A synthesis recipe as written (see the module docstring)."""

    hand: str = "shadow"
    objects: ObjectSelection = dataclasses.field(default_factory=ObjectSelection)
    synth: SynthConfig = dataclasses.field(default_factory=SynthConfig)
    select: SelectSettings = dataclasses.field(default_factory=SelectSettings)
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)
    seed: int = 0
    workers: int = setting(1, ge=1)
    out: str = "data/grasps"
    map: MapConfig | None = None


@dataclasses.dataclass(frozen=True)
class SynthRecipe:
    """A parsed synthesis recipe, as the pipeline takes it (`map`: set for a mapping recipe)."""

    path: Path
    hand: str
    objects: str
    limit: int | None
    every: int
    options: SynthOptions
    workers: int
    out: Path
    map: MapConfig | None = None

    @property
    def source_root(self) -> Path | None:
        """A mapping recipe's source store root (``map.source_root``, default `out`); None for synthesis."""
        if self.map is None:
            return None
        return Path(self.map.source_root) if self.map.source_root is not None else self.out


def load_synth_recipe(
    path: str | Path | None = None, *, hand: str | None = None, overrides: list[str] | tuple[str, ...] = ()
) -> SynthRecipe:
    """Read a recipe; without `path`, ``synth/<hand>`` if it is shipped, else ``synth/default`` (`hand` then sets
    the recipe's hand unless an override does).

    Raises:
        crossgrasp.config.ConfigError: the recipe or an override does not fit `SynthRecipeConfig`.
    """
    if path is None:
        from crossgrasp.config import list_recipes

        path = f"synth/{hand}" if hand in list_recipes("synth") else "synth/default"
    file = recipe_path(path, "synth")
    pre = [f"hand={hand}"] if hand is not None else []
    cfg = load_config(SynthRecipeConfig, file, [*pre, *overrides])
    options = SynthOptions(synth=cfg.synth, seed=cfg.seed, sim=cfg.sim, **dataclasses.asdict(cfg.select))
    if cfg.map is not None:
        _check_map(cfg, file, overrides)
    return SynthRecipe(
        path=file, hand=cfg.hand, objects=cfg.objects.set, limit=cfg.objects.limit, every=cfg.objects.every,
        options=options, workers=cfg.workers, out=Path(cfg.out), map=cfg.map,
    )  # fmt: skip


def _check_map(cfg: SynthRecipeConfig, file: Path, overrides) -> None:
    """The map section against the two hands (the finger correspondence), before any work starts."""
    from crossgrasp.hands import load_hand

    where = f"{file}: " + (f"with the overrides {' '.join(overrides)}: " if overrides else "")
    try:
        source, target = load_hand(cfg.map.source), load_hand(cfg.hand)
    except ValueError as exc:
        raise ConfigError(f"{where}map.source / hand: {exc}") from None
    try:
        finger_pairs(source, target, cfg.map.fingers)
    except ValueError as exc:
        raise ConfigError(f"{where}{exc}") from None


def load_map_recipe(
    path: str | Path | None = None,
    *,
    hand: str | None = None,
    source: str | None = None,
    overrides: list[str] | tuple[str, ...] = (),
) -> SynthRecipe:
    """Read a mapping recipe; without `path`, ``synth/map_<hand>`` if it is shipped, else ``synth/map_default``
    (`hand` sets the recipe's hand and `source` its ``map.source`` unless an override does).

    Raises:
        crossgrasp.config.ConfigError: the recipe does not fit `SynthRecipeConfig`, has no ``map`` section, or its
            finger correspondence does not fit the two hands.
    """
    if path is None:
        from crossgrasp.config import list_recipes

        path = f"synth/map_{hand}" if f"map_{hand}" in list_recipes("synth") else "synth/map_default"
    pre = [f"map.source={source}"] if source is not None else []
    recipe = load_synth_recipe(path, hand=hand, overrides=[*pre, *overrides])
    if recipe.map is None:
        raise ConfigError(
            f"{recipe.path}: not a mapping recipe (it has no map section); the shipped ones are synth/map_*"
        )
    return recipe


def recipe_objects(recipe: SynthRecipe, *, set_name: str | None = None, limit: int | None = None):
    """The recipe's objects: every `every`-th object of the set, then the first `limit` of those."""
    from crossgrasp.objects import load_object_set

    full = load_object_set(set_name or recipe.objects)
    names = full.names[:: max(recipe.every, 1)]
    limit = recipe.limit if limit is None else limit
    return full.subset(names[:limit] if limit is not None else names)


@dataclasses.dataclass(frozen=True)
class SynthJob:
    """A synthesis run ready to go (`synth_job`): the recipe, its hand, its objects and the store they go into."""

    recipe: SynthRecipe
    spec: HandSpec
    objects: ObjectSet
    store: GraspStore

    def run(self, *, progress: bool = False) -> dict:
        """`synthesize_objects` (or, for a mapping recipe, `map_objects`) of the objects the store does not hold yet,
        with the recipe's options and workers.

        Returns:
            This run's statistics (objects_done, grasps, proposed, validated, skipped, left_out, seconds,
            grasps_per_minute, kept_per_validated; mapping: no_source) and under ``store`` the store's summary after
            it (`GraspStore.summary`).
        """
        r = self.recipe
        if r.map is None:
            stats = synthesize_objects(
                self.spec, self.objects, self.store, r.options, workers=r.workers, progress=progress
            )
        else:
            from crossgrasp.demos.map_pipeline import MapOptions, map_objects

            opts = MapOptions(r.options, r.map, str(r.source_root))
            stats = map_objects(self.spec, self.objects, self.store, opts, workers=r.workers, progress=progress)
        return {**stats, "store": self.store.summary()}


def synth_job(recipe: SynthRecipe) -> SynthJob:
    """The recipe's hand, its objects (`recipe_objects`) and its store (``recipe.out/<hand>``).

    Raises:
        ValueError: an unknown hand or object set (the message lists the valid ones); HandSpecError: a hand YAML
            that does not load.
    """
    from crossgrasp.hands import load_hand

    spec = load_hand(recipe.hand)
    return SynthJob(recipe=recipe, spec=spec, objects=recipe_objects(recipe), store=GraspStore(recipe.out, spec.name))


def map_store(
    recipe: str | Path | None = None,
    *,
    hand: str | None = None,
    source: str | None = None,
    overrides: list[str] | tuple[str, ...] = (),
    progress: bool = False,
) -> dict:
    """Map `source`'s stored grasps (default: the recipe's ``map.source``, Shadow) to `hand` into its grasp store.

    The library side of ``crossgrasp synth --hand HAND --map-from shadow``: `load_map_recipe`, then `synth_job` and
    its run; resumable (objects already in the store are skipped).

    Returns:
        `SynthJob.run`'s statistics and the store's summary.

    Raises:
        crossgrasp.config.ConfigError: a bad recipe or override (before any work starts).
    """
    job = synth_job(load_map_recipe(recipe, hand=hand, source=source, overrides=overrides))
    return job.run(progress=progress)

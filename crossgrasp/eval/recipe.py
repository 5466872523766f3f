"""Evaluation recipes (`recipes/eval/*.yaml`): the settings of a Table 1 run, through the one config loader.

Keys: ``policy`` (a policy file; the shipped one when null), ``hands``, ``object_set`` (``ycb``, the test split, or a
folder of the user's meshes: `crossgrasp.objects.folder`), ``objects`` (its first N objects; YCB: 1..73),
``poses`` (indices into the 24 fixed test poses), ``max_steps``, ``workers``, ``episode_seed`` (each episode seeded on
its own; null: one random stream per job), ``chunk`` (objects per job; 0: a hand per job), ``out`` (the result file),
``lift_procedure`` (the lift test of the env's stop: `SimConfig.lift_procedure`).
Unknown keys, wrong types and values out of range are refused before any episode runs.

Example:
    >>> load_table1_recipe("eval/table1").objects
    73
    >>> load_table1_recipe(overrides=["objects=2", "hands=[allegro]"]).hands
    ('allegro',)
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from crossgrasp.config import load_config, recipe_path, setting
from crossgrasp.eval.episodes import NUM_TEST_POSES
from crossgrasp.eval.runner import DEFAULT_POSES, HANDS, LIFT_PROCEDURES

__all__ = ["Table1Recipe", "load_table1_recipe"]


@dataclasses.dataclass(frozen=True)
class Table1Recipe:
    """One Table 1 run (see the module docstring)."""

    policy: str | None = None
    hands: tuple[str, ...] = HANDS
    object_set: str = "ycb"  # the YCB test split, or a folder of the user's meshes (crossgrasp.objects.folder)
    objects: int = setting(8, ge=1)  # the first this many objects of object_set (the YCB test split: 1..73)
    poses: tuple[int, ...] = setting(tuple(DEFAULT_POSES), ge=0, lt=NUM_TEST_POSES)
    max_steps: int = setting(200, ge=1)
    workers: int = setting(2, ge=1)
    episode_seed: int | None = None
    chunk: int = setting(0, ge=0)
    out: str | None = None
    lift_procedure: str = setting("grip", choices=LIFT_PROCEDURES)  # `SimConfig.lift_procedure` of the env's stop

    def settings(self) -> dict:
        """The keyword arguments of `crossgrasp.eval.runner.run_table1` (without resume / progress)."""
        return dataclasses.asdict(self) | {"hands": list(self.hands), "poses": list(self.poses)}


def load_table1_recipe(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> Table1Recipe:
    """A Table 1 recipe (a file, or a shipped one such as ``eval/table1``; None: the defaults) with overrides.

    Raises:
        crossgrasp.config.ConfigError: the recipe or an override does not fit `Table1Recipe`.
    """
    return load_config(Table1Recipe, None if path is None else recipe_path(path, "eval"), overrides)

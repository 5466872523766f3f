"""Transfer recipes (`recipes/transfer/*.yaml`): a new hand's adapter, the policy frozen.

Sections: ``hand`` (a shipped name or a YAML path; ``--hand`` sets it), ``adapter`` (`AdapterNetwork`: the
`LearnedAdapter`'s keyword arguments), ``train`` (`TrainSettings`: the self-supervised training), ``eval`` (held-out
requests), ``out`` (the output folder; ``runs/transfer/<hand>`` when null). Read by `crossgrasp.config.load_config`:
unknown keys, wrong types and values out of range are refused before any work starts.

Example:
    >>> load_transfer_recipe(hand="schunk_svh", overrides=["train.updates=2000"]).train.updates
    2000
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from crossgrasp.adaptation.learned import LearnedAdapter
from crossgrasp.adaptation.train import TrainSettings
from crossgrasp.config import list_recipes, load_config, recipe_path, setting

__all__ = ["AdapterNetwork", "TransferEval", "TransferRecipe", "load_transfer_recipe", "transfer_recipe_file"]


@dataclasses.dataclass(frozen=True)
class AdapterNetwork:
    """`LearnedAdapter` keyword arguments (its defaults; `crossgrasp.adaptation.learned`)."""

    hidden: tuple[int, ...] = setting((96, 96), ge=1)
    structure: str = setting("finger", choices=LearnedAdapter.STRUCTURES)
    context: str = setting("all", choices=LearnedAdapter.CONTEXTS)
    activation: str = setting("relu", choices=tuple(LearnedAdapter.ACTIVATIONS))
    head: str = setting("bilinear", choices=LearnedAdapter.HEADS)
    bound: str = setting("clamp", choices=LearnedAdapter.BOUNDS)
    normalize: bool = True


@dataclasses.dataclass(frozen=True)
class TransferEval:
    """The held-out evaluation: `samples` reachable requests (start and exact target free of self-collision)."""

    samples: int = setting(2048, ge=1)
    seed: int = 12345


@dataclasses.dataclass(frozen=True)
class TransferRecipe:
    """A transfer recipe (see the module docstring)."""

    hand: str | None = None
    adapter: AdapterNetwork = dataclasses.field(default_factory=AdapterNetwork)
    train: TrainSettings = dataclasses.field(default_factory=TrainSettings)
    eval: TransferEval = dataclasses.field(default_factory=TransferEval)
    out: str | None = None

    def out_dir(self, hand_name: str) -> Path:
        return Path(self.out) if self.out else Path("runs/transfer") / hand_name


def load_transfer_recipe(
    path: str | Path | None = None, *, hand: str | None = None, overrides: list[str] | tuple[str, ...] = ()
) -> TransferRecipe:
    """Read a transfer recipe; without `path`, ``transfer/<hand name>`` if it is shipped, else ``transfer/default``
    (`hand` is set as the recipe's hand unless an override sets it).

    Raises:
        crossgrasp.config.ConfigError: the recipe or an override does not fit `TransferRecipe`.
    """
    pre = [f"hand={hand}"] if hand is not None else []
    return load_config(TransferRecipe, transfer_recipe_file(path, hand=hand), [*pre, *overrides])


def transfer_recipe_file(path: str | Path | None = None, *, hand: str | None = None) -> Path:
    """The file `load_transfer_recipe` reads: `path` (a file, or a shipped name such as ``transfer/allegro``), or
    without it ``transfer/<hand name>`` if it is shipped, else ``transfer/default``.

    Raises:
        crossgrasp.config.ConfigError: no such recipe (the message lists the shipped ones).
    """
    if path is None:
        name = Path(hand).stem if hand else "default"
        path = f"transfer/{name}" if name in list_recipes("transfer") else "transfer/default"
    return recipe_path(path, "transfer")

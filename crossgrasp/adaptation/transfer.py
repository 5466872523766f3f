"""A new hand's adapter, the policy frozen (`crossgrasp transfer`): train it from a transfer recipe, save it with
its provenance, and measure it on held-out requests.

`run_transfer` writes three files into its output folder: ``train.pt`` (the resumable training checkpoint: a second
run with more updates continues from it), ``adapter.pt`` (the adapter, its meta recording the recipe, every training
setting, the thread count and the code version; refused when loaded for another hand) and ``report.json`` (the
held-out key point residual and self-collision rate of `crossgrasp.eval.adapter.evaluate_adapter`, with the
recipe, updates, code, hand, training seconds and the contact search's counts).

Example:
    >>> import tempfile
    >>> from crossgrasp.adaptation.recipe import load_transfer_recipe
    >>> from crossgrasp.hands import load_hand
    >>> recipe = load_transfer_recipe(hand="allegro", overrides=["train.updates=20", "train.contact_bank=4",
    ...                                                         "eval.samples=64"])
    >>> report = run_transfer(recipe, load_hand("allegro"), tempfile.mkdtemp(), progress=False)
    >>> report["updates"], report["hand"]
    (20, 'allegro')
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import torch

from crossgrasp.adaptation.checkpoint import save_adapter
from crossgrasp.adaptation.recipe import TransferRecipe
from crossgrasp.adaptation.train import adapter_meta, train_adapter
from crossgrasp.eval.adapter import evaluate_adapter
from crossgrasp.hands.kinematics import HandKinematics
from crossgrasp.hands.spec import HandSpec
from crossgrasp.io import atomic_write_json
from crossgrasp.provenance import code_version

__all__ = ["REPORT_META", "run_transfer"]

REPORT_META = ("recipe", "updates", "code", "hand", "train_seconds", "contact_bank")  # copied from the adapter's meta


def run_transfer(
    recipe: TransferRecipe,
    spec: HandSpec,
    out: str | Path | None = None,
    threads: int = 1,
    progress: bool = True,
    *,
    source: str | Path | None = None,
) -> dict[str, Any]:
    """Train `spec`'s adapter as `recipe` says, save it and evaluate it.

    Args:
        recipe: the transfer recipe (`crossgrasp.adaptation.recipe.load_transfer_recipe`).
        spec: the hand (normally ``load_hand(recipe.hand)``).
        out: the output folder; `recipe.out_dir(spec.name)` when None. An existing ``train.pt`` there is continued.
        threads: torch intra-op threads for the run (the shipped recipes were timed with 1).
        progress: a progress bar.
        source: the recipe's file, recorded in the adapter's meta and the report (``transfer/<hand>`` when None).

    Returns:
        The report written to ``out/report.json``: ``median_residual`` (fraction of the request),
        ``self_collision_rate``, the other fields of `evaluate_adapter`, and `REPORT_META` from the adapter's meta.

    Raises:
        ValueError: `threads` < 1. crossgrasp.adaptation.checkpoint.CheckpointError: a ``train.pt`` in `out` that is
            of another hand or architecture.
    """
    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    out = Path(out) if out is not None else recipe.out_dir(spec.name)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(threads)
    train_kw = dataclasses.asdict(recipe.train)
    adapter_kw = dataclasses.asdict(recipe.adapter)
    kin = HandKinematics(spec, num_surface_points=500, dtype=torch.float32)
    adapter, _ = train_adapter(
        kin, checkpoint=out / "train.pt", progress=progress, adapter_kwargs=adapter_kw, **train_kw
    )
    meta = adapter_meta(
        out / "train.pt", recipe=str(source or f"transfer/{spec.name}"), adapter_kwargs=adapter_kw, threads=threads,
        code=code_version(),
    )  # fmt: skip
    save_adapter(out / "adapter.pt", adapter, meta)
    report = evaluate_adapter(kin, adapter, samples=recipe.eval.samples, seed=recipe.eval.seed)
    report.update({k: meta[k] for k in REPORT_META})
    atomic_write_json(out / "report.json", report, indent=2)
    return report

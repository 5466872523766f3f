"""`crossgrasp train`: SAC training of the policy from a recipe (recipes/train/), resumable."""

from __future__ import annotations

import argparse

from crossgrasp.cli.args import add_verb, overrides_argument

__all__ = ["add_parser", "run"]


def add_parser(verbs) -> None:
    """`train RECIPE [key=value ...]`."""
    tn = add_verb(verbs, "train", help="SAC training of the policy from a recipe (recipes/train/)")
    tn.add_argument(
        "recipe", help="a training recipe: a file (recipes/train/smoke.yaml) or a shipped name (train/smoke)"
    )
    overrides_argument(tn, "collector.total_frames=200 sac.lr_actor=1e-3")
    tn.add_argument("--resume", action="store_true", help="continue from the run folder's checkpoint")
    tn.add_argument("--no-progress", action="store_true", help="no progress bar")
    tn.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from crossgrasp.training import build_run, load_train_config, train

    cfg = load_train_config(args.recipe, args.overrides)
    result = train(build_run(cfg, progress=not args.no_progress), resume=args.resume, progress=not args.no_progress)
    print(
        f"{cfg.checkpoint.out}: {result['frames']} frames, {result['updates']} updates, {result['episodes']} episodes "
        f"({result['successes']} lifted), demo transitions {result['demo_transitions']}; "
        + ", ".join(f"{k} {result[k]:.3g}" for k in ("loss_actor", "loss_qvalue", "alpha") if k in result)
    )
    return 0

"""`crossgrasp train`: SAC training of the policy from a recipe (recipes/train/), resumable.

Exit status 0 when the run reached its frames, 3 (`STOPPED`) when SIGTERM, SIGINT or a STOP file ended it early
(it checkpointed; the message says how to resume), 2 for a bad recipe or a run folder that already holds a run.
"""

from __future__ import annotations

import argparse
import sys

from crossgrasp.cli.args import add_verb, overrides_argument

__all__ = ["STOPPED", "add_parser", "run"]

STOPPED = 3  # the exit status of a run stopped early (SIGTERM, SIGINT, a STOP file): checkpointed, resumable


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
    from crossgrasp.training.distill import is_distill_recipe

    if is_distill_recipe(args.recipe):
        return _distill(args)
    cfg = load_train_config(args.recipe, args.overrides)
    result = train(build_run(cfg, progress=not args.no_progress), resume=args.resume, progress=not args.no_progress)
    if result["stopped"]:
        print(
            f"{cfg.checkpoint.out}: stopped at {result['frames']} of {cfg.collector.total_frames} frames (checkpointed); "
            f"resume with: crossgrasp train {args.recipe} {' '.join(args.overrides)} --resume".rstrip(),
            file=sys.stderr,
        )
        return STOPPED
    print(
        f"{cfg.checkpoint.out}: {result['frames']} frames, {result['updates']} updates, {result['episodes']} episodes "
        f"({result['successes']} lifted), demo transitions {result['demo_transitions']}; "
        + ", ".join(f"{k} {result[k]:.3g}" for k in ("loss_actor", "loss_qvalue", "alpha") if k in result)
    )
    return 0


def _distill(args: argparse.Namespace) -> int:
    """A ``kind: distill`` recipe: DAgger rounds (`crossgrasp.training.distill`)."""
    from crossgrasp.training.distill import distill, load_distill_config

    cfg = load_distill_config(args.recipe, args.overrides)
    result = distill(cfg, resume=args.resume, progress=not args.no_progress)
    last = result["last"] or {}
    val = {h: v["success_rate"] for h, v in last.get("validation", {}).items() if "success_rate" in v}
    print(
        f"{cfg.out}: {result['rounds']} rounds, {result['episodes']} episodes, {result['updates']} cloning updates; "
        f"last round's validation success: " + (", ".join(f"{h} {r:.3f}" for h, r in val.items()) or "none")
    )
    return 0

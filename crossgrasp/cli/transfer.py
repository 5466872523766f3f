"""`crossgrasp transfer`: train a new hand's adapter from a transfer recipe, the policy frozen."""

from __future__ import annotations

import argparse

from crossgrasp.cli.args import add_verb, at_least, overrides_argument

__all__ = ["add_parser", "run"]


def add_parser(verbs) -> None:
    """`transfer`: its options become overrides of the recipe (``train.updates``, ``out``)."""
    tr = add_verb(verbs, "transfer", help="train a new hand's adapter, the policy frozen (recipes/transfer/)")
    tr.add_argument("--hand", required=True, help="a shipped hand name or a path to your hand's YAML")
    tr.add_argument(
        "--recipe", default=None, help="a recipe file or a shipped name (default: transfer/<hand> or transfer/default)"
    )
    tr.add_argument("--updates", type=at_least(1), default=None, help="the recipe's train.updates")
    tr.add_argument("--out", default=None, help="the recipe's out (the output folder)")
    tr.add_argument(
        "--threads", type=at_least(1), default=1, help="torch intra-op threads (the recipes were timed with 1)"
    )
    tr.add_argument("--no-progress", action="store_true", help="no progress bar")
    overrides_argument(tr, "train.batch=64 adapter.hidden=[128,128]")
    tr.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from crossgrasp.adaptation.recipe import load_transfer_recipe, transfer_recipe_file
    from crossgrasp.adaptation.transfer import run_transfer
    from crossgrasp.hands import load_hand

    options = [f"train.updates={args.updates}"] if args.updates is not None else []
    options += [f"out={args.out}"] if args.out is not None else []
    source = transfer_recipe_file(args.recipe, hand=args.hand)
    recipe = load_transfer_recipe(source, hand=args.hand, overrides=[*options, *args.overrides])
    spec = load_hand(recipe.hand)
    out = recipe.out_dir(spec.name)
    print(f"transfer to {spec.name} ({spec.num_fingers} fingers, {spec.dof} DOF): recipe {source}, output {out}")
    report = run_transfer(recipe, spec, out, args.threads, not args.no_progress, source=source)
    print(
        f"adapter: {out / 'adapter.pt'}\n"
        f"held-out reachable requests: median residual {100 * report['median_residual']:.1f}% of the request "
        f"(zero action: 100%), self-collision after the step in {100 * report['self_collision_rate']:.2f}% of samples "
        f"(starts and exact targets collision-free); report: {out / 'report.json'}"
    )
    return 0

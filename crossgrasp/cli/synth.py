"""`crossgrasp synth`: synthesise and validate static grasps of a hand into a grasp store (resumable)."""

from __future__ import annotations

import argparse
import json

from crossgrasp.cli.args import add_verb, at_least, overrides_argument

__all__ = ["add_parser", "run"]


def add_parser(verbs) -> None:
    """`synth`: its options become overrides of the recipe (``objects.set``, ``objects.limit``, ``workers``, ``out``)."""
    sy = add_verb(verbs, "synth", help="synthesise and validate static grasps of a hand into a grasp store")
    sy.add_argument("--hand", default=None, help="a hand name or YAML path (default: the recipe's)")
    sy.add_argument(
        "--objects",
        default=None,
        help="the recipe's objects.set: an object set name or a folder of OBJ / STL / PLY meshes",
    )
    sy.add_argument(
        "--recipe", default=None, help="a recipe file or a shipped name (default: synth/<hand> or synth/default)"
    )
    sy.add_argument("--limit", type=at_least(0), default=None, help="the recipe's objects.limit: the first N objects")
    sy.add_argument("--workers", type=at_least(1), default=None, help="the recipe's workers: worker processes")
    sy.add_argument("--out", default=None, help="the recipe's out: the store's root folder")
    sy.add_argument(
        "--revalidate",
        action="store_true",
        help="re-run the recipe's lift test on the grasps the store holds, keeping those that pass (resumable)",
    )
    sy.add_argument(
        "--robustness",
        type=at_least(1),
        default=None,
        metavar="TRIALS",
        help="score the stored grasps by TRIALS lift tests each, the hand moved 5 mm and 0.05 rad in random "
        "directions (crossgrasp.demos.robustness; in place, resumable)",
    )
    sy.add_argument("--no-progress", action="store_true", help="no progress bar")
    overrides_argument(sy, "select.grasps_per_object=5 synth.steps=200")
    sy.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from crossgrasp.demos.recipe import load_synth_recipe, synth_job

    options = {"objects.set": args.objects, "objects.limit": args.limit, "workers": args.workers, "out": args.out}
    overrides = [f"{k}={v}" for k, v in options.items() if v is not None] + list(args.overrides)
    recipe = load_synth_recipe(args.recipe, hand=args.hand, overrides=overrides)
    job = synth_job(recipe)
    if args.revalidate:
        return _revalidate(job, recipe, progress=not args.no_progress)
    if args.robustness:
        return _robustness(job, recipe, args.robustness, progress=not args.no_progress)
    print(
        f"synth {job.spec.name} on {recipe.objects} ({len(job.objects)} objects, {len(job.store.done())} already in "
        f"{job.store.folder}); recipe {recipe.path}, {recipe.workers} worker(s)"
    )
    stats = job.run(progress=not args.no_progress)
    print(
        f"this run: {stats['objects_done']} objects, {stats['grasps']} grasps kept of {stats['validated']} validated "
        f"({stats['proposed']} proposed) in {stats['seconds']:.0f} s = {stats['grasps_per_minute']:.0f} grasps/min"
    )
    print(json.dumps(stats["store"], indent=2))
    return 0


def _revalidate(job, recipe, *, progress: bool) -> int:
    from crossgrasp.demos.revalidate import revalidate_store

    opts = recipe.options
    print(f"revalidate {job.spec.name} in {job.store.folder} with lift_procedure={opts.sim.lift_procedure}")
    stats = revalidate_store(job.spec, job.store, job.objects, sim=opts.sim, min_q1=opts.min_q1, progress=progress)
    return _print_rewrite(stats)


def _robustness(job, recipe, trials: int, *, progress: bool) -> int:
    from crossgrasp.demos.robustness import score_store

    opts = recipe.options
    print(f"robustness of {job.spec.name} in {job.store.folder}: {trials} perturbed lift tests per grasp")
    stats = score_store(
        job.spec, job.store, job.objects, trials=trials, sim=opts.sim, min_q1=opts.min_q1, progress=progress
    )
    return _print_rewrite(stats)


def _print_rewrite(stats: dict) -> int:
    """The figures of an in-place pass over the store (`--revalidate`, `--robustness`), and what it left alone."""
    missing = stats.pop("missing")
    print(json.dumps(stats, indent=2))
    if missing:
        print(f"{len(missing)} stored objects are not in the recipe's objects and were left as they are")
    return 0

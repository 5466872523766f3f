"""`crossgrasp evaluate`: a policy file on the fixed test poses of held-out objects: success rate and mean Q1."""

from __future__ import annotations

import argparse
from pathlib import Path

from crossgrasp.cli.args import add_verb, at_least, between

__all__ = ["add_parser", "run"]


def add_parser(verbs) -> None:
    """`evaluate --policy PT --hand NAME [...]`."""
    ev = add_verb(verbs, "evaluate", help="a policy on the fixed test poses of held-out objects: success rate, Q1")
    ev.add_argument("--policy", type=Path, required=True, help="a policy file (a training run's policy.pt)")
    ev.add_argument("--hand", required=True, help="the hand to drive (a name or a YAML)")
    ev.add_argument("--adapter", type=Path, default=None, help="its learned adapter checkpoint (default: Jacobian)")
    ev.add_argument(
        "--threads", type=at_least(1), default=1,
        help="torch intra-op threads (1: a one-observation step gains nothing from more, and beside other work "
        "2 threads ran 20x slower, OpenMP spinning)",
    )  # fmt: skip
    ev.add_argument(
        "--objects",
        default="ycb",
        help="an object set or a folder of OBJ / STL / PLY meshes (default: the YCB test objects)",
    )
    ev.add_argument("--object-limit", type=at_least(1), default=None, help="its first N objects")
    ev.add_argument(
        "--poses", type=between(0, 23), nargs="*", default=None, help="test pose indices 0..23 (default: all)"
    )
    ev.add_argument("--max-steps", type=at_least(1), default=200)
    ev.add_argument("--seed", type=int, default=12345)
    ev.add_argument("--out", type=Path, default=None, help="write the result (with per-episode records) as JSON")
    ev.add_argument("--gif", type=Path, default=None, help="a GIF of the first successful episode (else the first)")
    ev.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:

    import torch

    from crossgrasp.eval.episodes import evaluate_policy_file
    from crossgrasp.io import atomic_write_json

    torch.set_num_threads(args.threads)
    result = evaluate_policy_file(
        str(args.policy), args.hand, adapter=str(args.adapter) if args.adapter else None, objects=args.objects,
        object_limit=args.object_limit, poses=args.poses, max_steps=args.max_steps, seed=args.seed, progress=True,
        gif=str(args.gif) if args.gif else None,
    )  # fmt: skip
    if args.out is not None:
        atomic_write_json(args.out, result)
    print(
        f"{result['hand']} on {result['objects']} ({result['episodes']} episodes): success "
        f"{100 * result['success_rate']:.1f} %, mean Q1 of the successes "
        + (f"{result['mean_q1']:.3f}" if result["success_rate"] > 0 else "n/a (none)")
    )
    return 0

"""`crossgrasp plot-run`: the learning curve of a training run, or several runs compared, as a PNG."""

from __future__ import annotations

import argparse
from pathlib import Path

from crossgrasp.cli.args import add_verb

__all__ = ["add_parser", "run"]


def add_parser(verbs) -> None:
    """`plot-run RUN... [--out PNG] [--labels ...]`."""
    pr = add_verb(verbs, "plot-run", help="the learning curve of a training run (or several, compared) as a PNG")
    pr.add_argument("run", type=Path, nargs="+", help="a training run's folder (checkpoint.out); several: compared")
    pr.add_argument("--out", type=Path, default=None, help="default: RUN/learning_curve.png (one run)")
    pr.add_argument("--labels", nargs="*", default=None, help="one legend label per run (comparing; default: names)")
    pr.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from crossgrasp.viz.curves import plot_runs

    print(plot_runs(args.run, args.out, labels=args.labels))
    return 0

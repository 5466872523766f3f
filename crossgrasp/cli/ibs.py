"""`crossgrasp ibs show`: a picture of a hand, an object and their IBS coloured by hand component."""

from __future__ import annotations

import argparse
from pathlib import Path

from crossgrasp.cli.args import add_verb, positive_float

__all__ = ["add_parser", "run"]


def add_parser(verbs) -> None:
    """`ibs` and its action `show`."""
    ibs = add_verb(verbs, "ibs", help="the interaction bisector surface")
    actions = ibs.add_subparsers(dest="action", required=True, metavar="ACTION")
    show = add_verb(actions, "show", help="picture of a hand, an object and their IBS coloured by component (PNG)")
    show.add_argument("--hand", default="shadow", help="a hand name or YAML path")
    show.add_argument("--objects", default="ycb", help="an object set name or a folder of OBJ / STL / PLY meshes")
    show.add_argument("--object", default="005_tomato_soup_can", help="an object of that set")
    show.add_argument("--distance", type=positive_float, default=0.08, help="palm centre to object centre (m)")
    show.add_argument("--elevation", type=float, default=40.0, help="degrees")
    show.add_argument("--azimuth", type=float, default=20.0, help="degrees")
    show.add_argument("--out", type=Path, default=Path("runs/ibs/ibs.png"))
    ibs.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from crossgrasp.viz.ibs import ibs_picture

    path = ibs_picture(
        args.hand, args.object, args.out, objects=args.objects, distance=args.distance, elevation=args.elevation,
        azimuth=args.azimuth,
    )  # fmt: skip
    print(path)
    return 0

"""`crossgrasp demos record|gif`: interpolated demonstrations from a grasp store."""

from __future__ import annotations

import argparse
from pathlib import Path

from crossgrasp.cli.args import add_verb, at_least

__all__ = ["add_parser", "run"]


def add_parser(verbs) -> None:
    """`demos` and its actions `record` and `gif` (which share the store, observation and start options)."""
    dm = add_verb(verbs, "demos", help="interpolated demonstrations from a grasp store")
    actions = dm.add_subparsers(dest="action", required=True, metavar="ACTION")
    for name, helptext in (("record", "record demos into a replay buffer; print the expert's success rate"),
                           ("gif", "a GIF of one demonstration episode")):  # fmt: skip
        p = add_verb(actions, name, help=helptext)
        p.add_argument("--hand", default="shadow", help="a hand name or YAML path")
        p.add_argument("--store", type=Path, default=Path("data/grasps"), help="the grasp store's root")
        p.add_argument("--objects", default="train", help="the object set the grasps are of")
        p.add_argument(
            "--ibs-v", type=at_least(1), default=10, help="IBSConfig.v (grid half-cells) of the recorded observations"
        )
        p.add_argument(
            "--ibs-num-points", type=at_least(1), default=512, help="IBSConfig.num_points of the recorded observations"
        )
        p.add_argument(
            "--start", choices=("initial", "pregrasp"), default="initial",
            help="initial: from the env's start distribution via the pre-grasp (the paper); pregrasp: at the pre-grasp",
        )  # fmt: skip
        p.add_argument("--seed", type=int, default=0, help="seeds the env and the demonstrations' starts")
        p.add_argument("--no-progress", action="store_true", help="no progress bar")
    rec = actions.choices["record"]
    rec.add_argument("--episodes", type=at_least(1), default=None, help="at most this many episodes")
    rec.add_argument("--per-object", type=at_least(1), default=20, help="at most this many grasps per object")
    rec.add_argument("--out", type=Path, default=None, help="default: runs/demos/<hand>")
    gif = actions.choices["gif"]
    gif.add_argument("--object", default=None, help="an object with grasps (default: the first in the store)")
    gif.add_argument("--grasp", type=at_least(0), default=0, help="which of its grasps (with --object)")
    gif.add_argument(
        "--tries", type=at_least(1), default=10, help="without --object: the first demo that lifts, of this many"
    )
    gif.add_argument("--out", type=Path, default=None, help="default: runs/demos/<hand>.gif")
    dm.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from crossgrasp.demos.episodes import DemoConfig
    from crossgrasp.demos.export import save_demo_buffer, save_demo_gif
    from crossgrasp.demos.record import RecordConfig
    from crossgrasp.demos.store import GraspStore
    from crossgrasp.geometry.ibs import IBSConfig
    from crossgrasp.hands import load_hand

    spec = load_hand(args.hand)
    store = GraspStore(args.store, spec.name)
    ibs = IBSConfig(v=args.ibs_v, num_points=args.ibs_num_points)
    demo = DemoConfig(start=args.start)
    if args.action == "gif":
        g = save_demo_gif(
            spec, store, args.out or Path("runs/demos") / f"{spec.name}.gif", objects=args.objects,
            object_name=args.object, grasp=args.grasp, tries=args.tries, ibs=ibs, demo=demo, seed=args.seed,
        )  # fmt: skip
        verdict = "lifted it" if g["success"] else "did not lift it"
        print(
            f"{g['path']}: {spec.name} on {g['object']}, grasp {g['grasp']}: {g['steps']:.0f} steps, {verdict} "
            f"(demo {g['tried']} of the {g['tries']} tried)"
        )
        return 0
    out = args.out or Path("runs/demos") / spec.name
    cfg = RecordConfig(grasps_per_object=args.per_object, ibs=ibs, demo=demo, seed=args.seed)
    stats = save_demo_buffer(
        spec, store, out, objects=args.objects, config=cfg, max_episodes=args.episodes, progress=not args.no_progress
    )
    print(
        f"{stats['episodes']} demonstrations of {spec.name} on {stats['objects']} objects: expert success "
        f"{100 * stats['success_rate']:.1f}% ({stats['successes']}), {stats['steps']} transitions "
        f"({stats['transition_bytes'] / 1024:.1f} KiB each) in {out / 'buffer'}; stats {out / 'expert.json'}"
    )
    return 0

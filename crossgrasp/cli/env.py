"""`crossgrasp env check`: a few random episodes of the grasping environment, its speed and the flags seen."""

from __future__ import annotations

import argparse
import sys

from crossgrasp.cli.args import add_verb, at_least

__all__ = ["add_parser", "run"]


def add_parser(verbs) -> None:
    """`env` and its action `check`."""
    env = add_verb(verbs, "env", help="the grasping environment")
    actions = env.add_subparsers(dest="action", required=True, metavar="ACTION")
    check = add_verb(actions, "check", help="run a few random episodes; print steps/s and the flags seen")
    check.add_argument("--hand", default="shadow", help="a hand name or YAML path")
    check.add_argument("--objects", default="smoke", help="an object set name or a folder of OBJ / STL / PLY meshes")
    check.add_argument("--split", default="train", choices=["train", "test"])
    check.add_argument("--episodes", type=at_least(1), default=3)
    check.add_argument("--max-steps", type=at_least(1), default=50, help="steps per episode (truncation)")
    check.add_argument("--seed", type=int, default=0)
    check.add_argument(
        "--closing-objects", type=at_least(0), default=4,
        help="close the hand on this many of the set's objects and check their peak speed (0: skip)",
    )  # fmt: skip
    env.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from crossgrasp.envs.check import check_env

    r = check_env(
        args.hand, objects=args.objects, split=args.split, episodes=args.episodes, max_steps=args.max_steps,
        seed=args.seed, closing_objects=args.closing_objects,
    )  # fmt: skip
    closing = ", ".join(
        f"{k} {v:.2f} m/s{' (lifted)' if r.closing_lift[k] else ''}" for k, v in r.closing_speed.items()
    )
    if r.non_finite:
        where = ", ".join(f"{k} at {n} steps" for k, n in sorted(r.non_finite.items()))
        print(f"FAIL: non-finite values in the observations ({where}) over {r.steps} steps", file=sys.stderr)
    if r.flung:
        print(
            f"FAIL: closing the hand on the objects flung them (peak speed over {r.speed_limit:g} m/s; {closing}): "
            "links that interpenetrate the object or each other, or wild PD gains, push it out; see "
            "`crossgrasp hands check` and the YAML's pd block",
            file=sys.stderr,
        )
    if not r.ok:
        return 1
    print(
        f"OK: {r.steps} steps in {r.episodes} episodes, {r.steps_per_s:.0f} steps/s (episode resets and lift tests included)"
    )
    print("flags: " + ", ".join(f"{k}={v}" for k, v in r.flags.items()))
    if closing:
        print(f"closing on the objects (scripted side grasp), peak object speed (limit {r.speed_limit:g}): {closing}")
    return 0

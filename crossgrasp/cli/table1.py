"""`crossgrasp table1`: the paper's Table 1 for a policy (success rate and mean Q1 on YCB test poses, per hand).

    crossgrasp table1 eval/table1 --resume                  # the whole split (recipes/eval/table1.yaml), resumable
    crossgrasp table1 eval/table1 --report --plot t1.png    # its table (and heat map) from the finished chunks
    crossgrasp table1 --objects 8 --hands shadow allegro    # a quick look (the defaults of Table1Recipe)

Settings come from a recipe (`crossgrasp.eval.recipe`) with ``key=value`` overrides; the options below are overrides
too. The run is `crossgrasp.eval.runner.run_table1` (hands, or `chunk` objects of a hand, as jobs in `workers`
processes; `--resume` keeps the finished chunks of `out`), the table `crossgrasp.eval.report`. Records are
bit-identical only between runs on the same torch CPU kernels (each chunk records them; `ATEN_CPU_CAPABILITY=avx2`
before the run picks AVX2, as `make table1` does).
"""

from __future__ import annotations

import argparse

from crossgrasp.cli.args import add_verb, overrides_argument

__all__ = ["add_parser", "run"]

_OPTIONS = ("policy", "hands", "object_set", "objects", "poses", "max_steps", "workers", "episode_seed", "chunk", "out")


def add_parser(verbs) -> None:
    """`table1 [RECIPE] [key=value ...] [--resume | --report] [--plot PNG]`."""
    p = add_verb(verbs, "table1", help="the paper's Table 1 for a policy on the YCB test split (recipes/eval/)")
    p.add_argument(
        "recipe", nargs="?", default=None, help="an evaluation recipe: a file or a shipped name (eval/table1)"
    )
    overrides_argument(p, "objects=4 policy=runs/train/cpu/policy.pt")
    p.add_argument("--policy", default=None, help="the policy file (default: the shipped policy)")
    p.add_argument("--hands", nargs="+", default=None, help="hand names (default: the five shipped hands)")
    p.add_argument(
        "--object-set", dest="object_set", default=None,
        help="the objects: ycb (the test split, default) or a folder of OBJ / STL / PLY meshes",
    )  # fmt: skip
    p.add_argument(
        "--objects", type=int, default=None, help="the first N objects of object_set (default: the YCB test objects)"
    )
    p.add_argument("--poses", type=int, nargs="+", default=None, help="indices into the 24 fixed test poses")
    p.add_argument("--max-steps", type=int, default=None, help="the episode length cap")
    p.add_argument("--workers", type=int, default=None, help="processes running the jobs")
    p.add_argument("--episode-seed", type=int, default=None, help="seed each episode on its own")
    p.add_argument("--chunk", type=int, default=None, help="objects per job (needs an episode seed)")
    p.add_argument("--out", default=None, help="the result file (JSON), rewritten after every chunk")
    p.add_argument("--resume", action="store_true", help="keep the finished chunks of the result file, run the rest")
    p.add_argument("--report", action="store_true", help="run nothing: print the table of the finished chunks")
    p.add_argument("--plot", default=None, help="also write a per-object success heat map (PNG)")
    p.set_defaults(handler=run)


def _as_override(key: str, value) -> str:
    if isinstance(value, list):
        return f"{key}=[{','.join(str(v) for v in value)}]"
    return f"{key}={value}"


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from crossgrasp.eval.recipe import load_table1_recipe
    from crossgrasp.eval.report import load_table1, plot_table1, table1_report
    from crossgrasp.eval.runner import run_table1

    name, overrides = args.recipe, list(args.overrides)
    if name is not None and "=" in name and not Path(name).exists():  # no recipe named: the first word is an override
        name, overrides = None, [name, *overrides]
    options = [_as_override(k, getattr(args, k)) for k in _OPTIONS if getattr(args, k) is not None]
    recipe = load_table1_recipe(name, [*overrides, *options])
    s = recipe.settings()
    shown = {k: s[k] for k in ("policy", "object_set", "objects", "poses", "chunk")}
    if args.report:
        if recipe.out is None:
            raise ValueError("--report needs a result file: out=FILE (or --out FILE)")
        chunks = load_table1(
            recipe.out, max_steps=recipe.max_steps, episode_seed=recipe.episode_seed,
            lift_procedure=recipe.lift_procedure, **shown,
        )  # fmt: skip
    else:
        chunks = run_table1(**s, resume=args.resume, progress=lambda line: print(line, flush=True))["chunks"]
    print("\n".join(table1_report(chunks, hands=s["hands"], **shown)))
    if args.plot is not None:
        print(f"wrote {plot_table1(chunks, args.plot, hands=s['hands'], **shown)}")
    return 0

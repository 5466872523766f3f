"""`table1`: the paper's Table 1 for a trained policy, success rate and mean Q1 on YCB test poses, per hand.

    python -m crossgrasp.eval.verb_table1 --policy checkpoints/policy/shadow_cpu/policy.pt --objects 8 \\
        --poses 0 3 9 14 18 23 --workers 2 --out benchmarks/results/policy_eval.json

Runs `crossgrasp.eval.runner.run_table1` (hands, or `--chunk` objects of a hand, as jobs in `--workers` processes;
`--resume` keeps the finished chunks of `--out`), then prints a markdown table beside the paper's "Ours" row of
Table 1 (`crossgrasp.eval.report`). `--report` prints it for the finished chunks of `--out` without running anything
(same settings); `--plot PNG` adds a per-object heat map. Paths are taken relative to the git checkout holding the
current directory (the default policy and the transfer adapters are that checkout's).

Records are bit-identical only between runs on the same torch CPU kernels (each chunk records them); set
`ATEN_CPU_CAPABILITY` (e.g. `avx2`) before the run to pick them.

Errors in the settings raise `ValueError` (the option, the value, what is valid); run as a module, they are printed
as one line on stderr with exit status 2.

Example:
    >>> build_parser().parse_args(["--hands", "shadow", "--objects", "1"]).poses
    [0, 3, 9, 14, 18, 23]
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from crossgrasp.eval.report import load_table1, plot_table1, table1_report
from crossgrasp.eval.runner import DEFAULT_POSES, HANDS, run_table1

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The options of `table1`."""
    ap = argparse.ArgumentParser(
        prog="crossgrasp table1",
        description="The paper's Table 1 for a trained policy: success rate and mean Q1 on YCB test poses, per hand.",
    )
    ap.add_argument(
        "--policy", type=Path, default=None,
        help="the policy file (default: the checkout's checkpoints/policy/shadow_cpu/policy.pt)",
    )  # fmt: skip
    ap.add_argument("--hands", nargs="*", default=list(HANDS), help=f"hand names (default: {' '.join(HANDS)})")
    ap.add_argument("--objects", type=int, default=8, help="the first N YCB test objects (default: 8)")
    ap.add_argument(
        "--poses", type=int, nargs="*", default=list(DEFAULT_POSES), help="indices into the 24 fixed test poses"
    )
    ap.add_argument("--max-steps", type=int, default=200, help="the episode length cap (default: 200)")
    ap.add_argument("--workers", type=int, default=2, help="processes running the jobs (default: 2)")
    ap.add_argument(
        "--episode-seed", type=int, default=None,
        help="seed each episode on its own (any subset then gives the records it has in the whole); "
        "default: one random stream through a job's episodes",
    )  # fmt: skip
    ap.add_argument(
        "--chunk", type=int, default=0,
        help="objects per job (0: a hand's objects in one job); chunks are written as they finish and need "
        "--episode-seed, so that they add up to the whole",
    )  # fmt: skip
    ap.add_argument("--resume", action="store_true", help="keep the finished chunks of --out, run the rest")
    ap.add_argument("--out", type=Path, default=None, help="the result file (JSON), rewritten after every chunk")
    ap.add_argument("--report", action="store_true", help="run nothing: print the table of --out's finished chunks")
    ap.add_argument("--plot", type=Path, default=None, help="also write a per-object success heat map (PNG)")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run (or with `--report` only table) Table 1 and print the report to stdout.

    Returns:
        0.

    Raises:
        ValueError: bad settings, or an `--out` that `--resume`/`--report` cannot use.
    """
    args = build_parser().parse_args(argv)
    settings = {"policy": args.policy, "objects": args.objects, "poses": args.poses, "chunk": args.chunk}
    if args.report:
        if args.out is None:
            raise ValueError("--report needs --out (the file whose finished chunks are tabled)")
        chunks = load_table1(args.out, max_steps=args.max_steps, episode_seed=args.episode_seed, **settings)
    else:
        chunks = run_table1(
            hands=args.hands, max_steps=args.max_steps, workers=args.workers, episode_seed=args.episode_seed,
            out=args.out, resume=args.resume, progress=lambda line: print(line, flush=True), **settings,
        )["chunks"]  # fmt: skip
    print("\n".join(table1_report(chunks, hands=args.hands, **settings)))
    if args.plot is not None:
        print(f"wrote {plot_table1(chunks, args.plot, hands=args.hands, **settings)}")
    return 0


def run_main(argv: list[str] | None = None) -> int:
    """`main` with a settings error as one line on stderr and exit status 2, as the `crossgrasp` command does."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        return main(argv)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(run_main())

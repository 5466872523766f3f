"""The `crossgrasp` command: one entry point with verbs, one module each, each a thin call into the library.

crossgrasp hands list                      one hand name a line
crossgrasp hands show NAME [--out PNG]     DOF, fingers, key points, and a picture of the rest pose
crossgrasp hands check PATH.yaml           validate a user's hand (exit 0 valid, 2 with the errors)
crossgrasp hands generate PRESET --out DIR a procedural hand (URDF, meshes, YAML) to start your own from
crossgrasp hands gallery [--out PNG]       all shipped hands in one picture
crossgrasp env check [--hand H] [--objects SET] [--episodes N]   random episodes: steps/s and the flags seen
crossgrasp ibs show [--hand H] [--object NAME] [--out PNG]   a hand, an object and their IBS coloured by component
crossgrasp transfer --hand NAME|YAML [--recipe R] [--updates N] [key=value ...]   a new hand's adapter (policy frozen)
crossgrasp synth [--hand H] [--objects SET] [--recipe R] [--limit N] [--workers N] [key=value ...]   grasps into a store
crossgrasp demos record --hand NAME [--store DIR] [--episodes N] [--out DIR]   demo buffer + the expert's success rate
crossgrasp demos gif --hand NAME [--store DIR] [--object NAME] [--out GIF]     a GIF of one demonstration
crossgrasp train RECIPE [--resume] [key=value ...]   SAC training (recipes/train/)
crossgrasp plot-run RUN_DIR... [--out PNG]  the learning curve of a training run (eval.json, log/), or runs compared
crossgrasp evaluate --policy PT --hand NAME [--adapter PT] [--objects SET] [--object-limit N] [--poses ...]
                                           success rate and mean Q1 on the fixed test poses
crossgrasp table1 [RECIPE] [--resume | --report] [key=value ...]   Table 1 on the YCB test split (recipes/eval/)
crossgrasp demo [--out DIR]                the main job available today: the hands, a demonstration, the policy

Each verb module (`crossgrasp.cli.hands`, ...) has ``add_parser(verbs)`` and ``run(args) -> int``; the library does
the work and returns data, the verb prints it. `main` is the one place errors are handled: an expected error (a bad
command line, an unknown hand, object set or recipe, a broken recipe, a bad value, a missing file, an unreadable
checkpoint) is one line ``error: ...`` on stderr and exit status 2; ``--debug`` shows its traceback instead; Ctrl-C
is exit status 130.
"""

from __future__ import annotations

import argparse
import logging
import sys
import traceback

from crossgrasp.cli import demo, demos, env, evaluate, hands, ibs, plot_run, synth, table1, train, transfer
from crossgrasp.cli.args import Parser, UsageError

__all__ = ["EXPECTED_ERRORS", "VERBS", "build_parser", "error_line", "main"]

VERBS = (
    hands,
    env,
    ibs,
    transfer,
    synth,
    demos,
    train,
    plot_run,
    evaluate,
    table1,
    demo,
)  # in the order --help lists them

# Expected failures: the library's own errors (ConfigError, HandSpecError, UrdfError, CheckpointError,
# GraspStoreError, InvalidMeshError) are all ValueErrors; KeyError is a registry's unknown name.
EXPECTED_ERRORS: tuple[type[BaseException], ...] = (
    UsageError,
    ValueError,
    KeyError,
    FileNotFoundError,
    NotADirectoryError,
    IsADirectoryError,
    FileExistsError,
    PermissionError,
)


def build_parser() -> argparse.ArgumentParser:
    """The parser of every verb; a parsed command's ``handler`` is its verb's ``run``."""
    parser = Parser(prog="crossgrasp", description="One grasping policy, many dexterous hands.")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error (not one line)")
    verbs = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    for verb in VERBS:
        verb.add_parser(verbs)
    return parser


def error_line(exc: BaseException) -> str:
    """An exception as one line (a KeyError without its quotes, a file error with its path, lines joined)."""
    if isinstance(exc, KeyError) and exc.args:
        text = str(exc.args[0])
    elif isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        text = f"{exc.filename}: {exc.strerror}"
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(line.strip() for line in text.splitlines() if line.strip())


def main(argv: list[str] | None = None) -> int:
    """Run one command line (``sys.argv[1:]`` when None); returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in argv  # before parsing: a bad command line with --debug shows its traceback too
    try:
        args = build_parser().parse_args(argv)
        debug = args.debug
        logging.basicConfig(
            level=logging.DEBUG if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
        )
        return args.handler(args)
    except SystemExit as exc:  # --help, and argparse's own exits
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except EXPECTED_ERRORS as exc:
        if debug:
            traceback.print_exc()
        else:
            print(f"error: {error_line(exc)}", file=sys.stderr)
        return 2

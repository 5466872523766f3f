"""What the verbs share: the parser class, the options every parser takes, and range-checked option types.

A bad command line is one line on stderr (`UsageError`, turned into ``error: ...`` and exit 2 by `crossgrasp.cli.main`)
that names the option and what is valid, e.g. ``error: crossgrasp synth: argument --limit: -3 is out of range: valid
values are >= 0``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

__all__ = ["COMMON", "Parser", "UsageError", "add_verb", "at_least", "between", "overrides_argument", "positive_float"]


class UsageError(Exception):
    """A command line argparse refuses (the message names the verb and the option)."""


class Parser(argparse.ArgumentParser):
    """An `ArgumentParser` whose errors are raised (as `UsageError`) rather than printed with the usage."""

    def error(self, message: str):  # type: ignore[override]
        raise UsageError(f"{self.prog}: {message} (see {self.prog} --help)")


def _common() -> argparse.ArgumentParser:
    # every parser accepts the top-level flags too, so `crossgrasp train ... --debug` works as well as
    # `crossgrasp --debug train ...`; SUPPRESS keeps a verb from resetting what the top level set
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS, help="debug logging")
    common.add_argument(
        "--debug", action="store_true", default=argparse.SUPPRESS, help="show the traceback of an error"
    )
    return common


COMMON = _common()


def add_verb(actions: Any, name: str, *, help: str, **kwargs: Any) -> argparse.ArgumentParser:
    """A sub-parser of `actions` (an ``add_subparsers`` result) that takes the common flags."""
    return actions.add_parser(name, help=help, description=help, parents=[COMMON], **kwargs)


def at_least(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= `minimum`."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer (valid: >= {minimum})") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{value} is out of range: valid values are >= {minimum}")
        return value

    parse.__name__ = f"integer >= {minimum}"
    return parse


def between(low: int, high: int) -> Callable[[str], int]:
    """An argparse type: an integer in [`low`, `high`]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer (valid: {low}..{high})") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{value} is out of range: valid values are {low}..{high}")
        return value

    parse.__name__ = f"integer in {low}..{high}"
    return parse


def positive_float(text: str) -> float:
    """An argparse type: a number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number (valid: > 0)") from None
    if not value > 0:  # NaN too
        raise argparse.ArgumentTypeError(f"{text} is out of range: valid values are > 0")
    return value


def overrides_argument(parser: argparse.ArgumentParser, example: str) -> None:
    """The positional ``key=value`` overrides of a recipe's settings (checked by the recipe's loader)."""
    parser.add_argument(
        "overrides", nargs="*", metavar="key=value", help=f"override a recipe setting (dotted keys), e.g. {example}"
    )

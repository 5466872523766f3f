"""Every `crossgrasp` command in README.md's code blocks parses, and its recipe and overrides load.

The commands are taken from the fenced code blocks (backslash continuations joined, comments dropped); each is parsed
by the real parser (`crossgrasp.cli.build_parser`), and for the verbs that run a recipe (train, synth, transfer,
table1) the recipe is loaded with the command's overrides, which checks every key and value, without running
anything. A file the command names under checkpoints/, recipes/ or data/ must exist in the checkout. So the README
cannot drift from the CLI again.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from crossgrasp.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ("checkpoints/", "recipes/", "data/")


def _commands() -> list[str]:
    """The `crossgrasp ...` lines of the README's shell code blocks (fences without a language or bash / sh)."""
    blocks, current, lang = [], None, ""
    for line in (ROOT / "README.md").read_text().splitlines():
        if line.startswith("```"):
            if current is None:
                current, lang = [], line[3:].strip()
            else:
                if lang in ("", "bash", "sh", "console"):
                    blocks.append("\n".join(current))
                current = None
        elif current is not None:
            current.append(line)
    commands = []
    for block in blocks:
        joined = re.sub(r"\\\n\s*", " ", block)
        for line in joined.splitlines():
            line = line.split(" #")[0].strip()
            if line.startswith("crossgrasp "):
                commands.append(line)
    return commands


COMMANDS = _commands()


def test_the_readme_has_commands():
    assert len(COMMANDS) >= 15


@pytest.mark.parametrize("command", COMMANDS)
def test_a_readme_command_parses_and_its_recipe_loads(command, monkeypatch):
    monkeypatch.chdir(ROOT)
    argv = shlex.split(command)[1:]
    args = build_parser().parse_args(argv)
    for word in argv:
        value = word.split("=", 1)[-1]
        if value.startswith(SHIPPED) and not any(c in value for c in "<>*"):
            assert (ROOT / value).exists(), f"{command}: {value} is not in the checkout"
    overrides = list(getattr(args, "overrides", []) or [])
    if args.verb == "train":
        from crossgrasp.training.distill import load_training_recipe

        load_training_recipe(args.recipe, overrides)
    elif args.verb == "synth":
        from crossgrasp.demos.recipe import load_synth_recipe

        if args.hand is None or Path(args.hand).suffix != ".yaml" or Path(args.hand).exists():
            load_synth_recipe(args.recipe, hand=args.hand, overrides=overrides)
    elif args.verb == "transfer":
        from crossgrasp.adaptation.recipe import load_transfer_recipe

        load_transfer_recipe(args.recipe, hand=args.hand, overrides=overrides)
    elif args.verb == "table1":
        from crossgrasp.eval.recipe import load_table1_recipe

        name = args.recipe if args.recipe is None or "=" not in args.recipe else None
        load_table1_recipe(name, overrides)


# The README's commands that finish in seconds are run, not just parsed: in README order (a hand generated before it
# is checked), from a fresh folder that sees the checkout's shipped files (checkpoints/, recipes/, data/) where a
# clone has them, each bounded by the test's timeout. The others (training, synthesis, transfer, Table 1: minutes to
# hours) are parsed and their recipes loaded above.
LIGHT = ("hands", "env", "ibs", "plot-run")


def _light() -> list[str]:
    light = [  # not those on a folder the README's reader makes first (their objects, a training run)
        c for c in COMMANDS if shlex.split(c)[1] in LIGHT and "my_objects/" not in c and " runs/" not in c
    ]
    return sorted(light, key=lambda c: " generate " not in c)  # a stable sort: generate first, the rest in order


@pytest.mark.timeout(600)
def test_the_light_readme_commands_run(tmp_path, monkeypatch, capsys):
    import shutil

    from crossgrasp.cli import main

    shutil.copytree(ROOT / "checkpoints", tmp_path / "checkpoints")  # a copy: plot-run writes beside the run
    for name in ("recipes", "data"):  # read only
        (tmp_path / name).symlink_to(ROOT / name)
    monkeypatch.chdir(tmp_path)
    ran = []
    for command in _light():
        code = main(shlex.split(command)[1:])
        assert code == 0, f"{command} exited {code}: {capsys.readouterr().err[-500:]}"
        ran.append(command)
    assert len(ran) >= 8 and any("hands check my_hand/my_hand.yaml" in c for c in ran)
    assert (tmp_path / "g.png").exists() and (tmp_path / "ibs.png").exists()
    assert (tmp_path / "checkpoints" / "policy" / "shadow_cpu" / "learning_curve.png").exists()

"""The one configuration system (crossgrasp.config) through each recipe kind's loader: overrides converted to their
field's type, values out of range, unknown keys, wrong types, bad choices and broken files refused with a
`ConfigError` naming the key and what is valid, all while loading (before any work starts); shipped recipes resolve
by name and every one of them loads.

A recipe kind is one entry of `KINDS`; its cases are rows of `ACCEPTED` and `REFUSED` (the other kinds, synth, transfer
and eval, join as further rows)."""

from __future__ import annotations

from pathlib import Path

import pytest

from crossgrasp.adaptation.recipe import load_transfer_recipe
from crossgrasp.config import ConfigError, list_recipes, recipe_path
from crossgrasp.demos.recipe import load_synth_recipe
from crossgrasp.eval.recipe import load_table1_recipe
from crossgrasp.training.distill import load_training_recipe

ROOT = Path(__file__).resolve().parent.parent


# kind -> (its loader: (recipe, overrides) -> the config, a shipped recipe of the kind)
KINDS = {
    "train": (load_training_recipe, "train/smoke"),  # SAC, or DAgger with kind: distill
    "synth": (lambda recipe, overrides: load_synth_recipe(recipe, overrides=overrides), "synth/shadow"),
    "transfer": (lambda recipe, overrides: load_transfer_recipe(recipe, overrides=overrides), "transfer/allegro"),
    "eval": (load_table1_recipe, "eval/table1"),
}


def _load(kind: str, *overrides: str, recipe=None):
    loader, shipped = KINDS[kind]
    return loader(shipped if recipe is None else recipe, list(overrides))


def _get(config, dotted: str):
    for part in dotted.split("."):
        config = getattr(config, part)
    return config


# (kind, override, the key it sets, the value it must have)
ACCEPTED = [
    ("train", "sac.lr_actor=1e-3", "sac.lr_actor", 0.001),  # YAML's 1e-3 is a float, not the string "1e-3"
    ("train", "sac.lr_critic=3e-4", "sac.lr_critic", 0.0003),
    ("train", "sac.batch_size=8", "sac.batch_size", 8),
    ("train", "collector.total_frames=1000", "collector.total_frames", 1000),
    ("train", "eval.poses=[0, 7]", "eval.poses", (0, 7)),  # a tuple field: the list becomes a tuple
    ("train", "observation.ibs.num_points=32", "observation.ibs.num_points", 32),  # a nested section
    ("train", "sac.init_policy=null", "sac.init_policy", None),
    ("synth", "select.min_q1=5e-2", "options.min_q1", 0.05),
    ("synth", "objects.limit=3", "limit", 3),
    ("synth", "sim.object_mass=0.2", "options.sim.object_mass", 0.2),
    ("synth", "sim.lift_procedure=legacy", "options.sim.lift_procedure", "legacy"),
    ("train", "sim.grip_torque=1", "sim.grip_torque", 1.0),
    ("eval", "lift_procedure=legacy", "lift_procedure", "legacy"),
    ("transfer", "train.lr=1e-3", "train.lr", 0.001),
    ("transfer", "train.updates=2000", "train.updates", 2000),
    ("transfer", "adapter.hidden=[64, 64]", "adapter.hidden", (64, 64)),
    ("eval", "objects=4", "objects", 4),
    ("eval", "poses=[0, 9]", "poses", (0, 9)),
    ("eval", "episode_seed=null", "episode_seed", None),
]

# (kind, override, what the ConfigError says: a regex)
REFUSED = [
    ("train", "sac.batch_size=abc", r"sac\.batch_size: 'abc' is not an integer"),
    ("train", "sac.lr_actor=abc", r"sac\.lr_actor: 'abc' is not a number"),
    ("train", "sac.batch_size=-8", r"sac\.batch_size: -8 is out of range: valid values are >= 1"),
    ("train", "collector.total_frames=-48", r"collector\.total_frames: -48 is out of range: valid values are >= "),
    ("train", "sac.terminal_share=1.0", r"sac\.terminal_share: 1 is out of range: valid values are >= 0 and < 1"),
    ("train", "eval.poses=[0, 30]", r"eval\.poses: 30 is out of range: valid values are >= 0 and <= 23"),
    (
        "train",
        "sac.bogus=1",
        r"unknown key 'sac\.bogus'; valid keys here: gamma, tau, lr_actor, .*batch_size, .*bootstrap_reach",
    ),
    ("train", "bogus=1", r"unknown key 'bogus'; valid keys here: hand, .*sac, .*collector"),
    ("train", "observation.ibs_points=32", r"unknown key 'observation\.ibs_points'; valid keys here: ibs"),
    (
        "train",
        "collector.total_frames=1e3",
        r"collector\.total_frames: .* is not an integer \(counts are whole numbers: write 1000, not 1e3\)",
    ),
    ("train", "collector.backend=spark", r"collector\.backend: 'spark' is not one of: 'local', 'ray'"),
    ("train", "demos.start=middle", r"demos\.start: 'middle' is not one of: 'initial', 'pregrasp'"),
    ("train", "collector.workers=3", r"collector\.frames_per_batch \(16\) must be a multiple of collector\.workers"),
    ("train", "nonsense", r"override 'nonsense' is not of the form key=value"),
    ("synth", "select.grasps_per_object=abc", r"select\.grasps_per_object: 'abc' is not an integer"),
    ("synth", "sim.grip_torque=0", r"sim\.grip_torque: 0 is out of range: valid values are > 0 and <= 100"),
    ("train", "sim.lift_procedure=squeeze", r"sim\.lift_procedure: 'squeeze' is not one of: 'grip', 'legacy'"),
    ("eval", "lift_procedure=old", r"lift_procedure: 'old' is not one of: 'grip', 'legacy'"),
    ("synth", "objects.limit=-1", r"objects\.limit: -1 is out of range: valid values are >= 0"),
    ("synth", "workers=0", r"workers: 0 is out of range: valid values are >= 1"),
    ("synth", "select.bogus=1", r"unknown key 'select\.bogus'; valid keys here: grasps_per_object"),
    ("synth", "synth.batch=1e3", r"synth\.batch: .* is not an integer"),
    ("transfer", "train.updates=-5", r"train\.updates: -5 is out of range: valid values are >= 1"),
    ("transfer", "train.lr=fast", r"train\.lr: 'fast' is not a number"),
    ("transfer", "adapter.structure=tree", r"adapter\.structure: 'tree' is not one of: 'finger'"),
    ("transfer", "trian.updates=5", r"unknown key 'trian'; valid keys here: hand, adapter, train, eval, out"),
    ("eval", "objects=0", r"objects: 0 is out of range: valid values are >= 1"),
    ("eval", "poses=[3, 24]", r"poses: 24 is out of range"),
    ("eval", "workers=-2", r"workers: -2 is out of range: valid values are >= 1"),
    ("eval", "chunk=two", r"chunk: 'two' is not an integer"),
    ("eval", "polcy=x.pt", r"unknown key 'polcy'; valid keys here: policy"),
]


@pytest.mark.parametrize(("kind", "override", "key", "value"), ACCEPTED, ids=[f"{c[0]}:{c[1]}" for c in ACCEPTED])
def test_an_override_is_converted_to_its_fields_type(kind, override, key, value):
    got = _get(_load(kind, override), key)
    assert got == value and type(got) is type(value), (got, value)


@pytest.mark.parametrize(("kind", "override", "message"), REFUSED, ids=[f"{c[0]}:{c[1]}" for c in REFUSED])
def test_a_bad_override_is_refused_naming_the_key_and_what_is_valid(kind, override, message):
    with pytest.raises(ConfigError, match=message) as info:
        _load(kind, override)
    assert isinstance(info.value, ValueError) and "\n" not in str(info.value)  # one line


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("sac: {batch_size: 8\nx: [\n", r"broken\.yaml: not valid YAML: "),
        ("- a\n- b\n", r"a recipe is a mapping of settings, got list"),
        ("{bogus_section: {a: 1}}\n", r"unknown key 'bogus_section'"),
    ],
    ids=["broken-yaml", "not-a-mapping", "unknown-section"],
)
def test_a_broken_recipe_file_is_a_config_error(tmp_path, kind, text, message):
    path = tmp_path / "broken.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        _load(kind, recipe=path)
    with pytest.raises(ConfigError, match="not found"):
        _load(kind, recipe=tmp_path / "missing.yaml")


@pytest.mark.parametrize("kind", list(KINDS))
def test_shipped_recipes_resolve_by_name_and_all_load(kind):
    _, shipped = KINDS[kind]
    path = recipe_path(shipped)
    assert path.is_file() and path.samefile(ROOT / "recipes" / f"{shipped}.yaml")
    assert recipe_path(shipped.split("/")[1], kind) == path  # the bare name, with its kind
    assert recipe_path(f"recipes/{shipped}.yaml").samefile(path)  # the repository's path
    names = list_recipes(kind)
    assert shipped.split("/")[1] in names
    for name in names:
        _load(kind, recipe=f"{kind}/{name}")
    with pytest.raises(ConfigError, match=f"the shipped {kind} recipes are: {', '.join(names)}"):
        _load(kind, recipe=f"{kind}/no_such_recipe")


def test_a_bad_training_override_stops_the_command_before_any_work(tmp_path, monkeypatch, capsys):
    """`crossgrasp train` with an override out of range: exit 2 naming the key, no run built, no run folder made."""
    import crossgrasp.training
    from crossgrasp.cli import main as cli

    def refuse(*args, **kwargs):
        raise AssertionError("build_run was called")

    monkeypatch.setattr(crossgrasp.training, "build_run", refuse)
    out = tmp_path / "run"
    assert cli(["train", "train/smoke", f"checkpoint.out={out}", "sac.batch_size=-8", "--no-progress"]) == 2
    said = capsys.readouterr()
    assert "sac.batch_size: -8 is out of range" in said.out + said.err
    assert not out.exists()

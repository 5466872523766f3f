"""The `crossgrasp` command, called through `main([...])` as the console script would: every verb's behaviour, its
options, and the one error handler (an expected error is one line on stderr and exit 2; --debug shows the traceback).

The library calls behind the verbs are tested directly in tests/test_jobs.py; here the slow ones are monkeypatched
where only the command line is under test."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import SHIPPED, TOY_YAML
from PIL import Image

from crossgrasp.cli import main


def test_hands_list(capsys):
    assert main(["hands", "list"]) == 0
    assert capsys.readouterr().out.split() == SHIPPED


def test_hands_show_writes_a_picture(tmp_path, capsys):
    out = tmp_path / "toy.png"
    assert main(["hands", "show", str(TOY_YAML), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "2 fingers, 4 actuated joints, s_key has 18 numbers" in text
    assert "thumb" in text and "index_dip = 0.8 x index_flex" in text
    assert "picture (rest and flexed)" in text
    with Image.open(out) as img:  # the rest pose and the flexed pose side by side
        assert img.size[0] > 1.5 * img.size[1] > 300


def test_hands_show_unknown_hand_fails_cleanly(capsys):
    assert main(["hands", "show", "no_such_hand"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: unknown hand 'no_such_hand'") and "valid hands" in err


@pytest.mark.timeout(900)  # the whole `make demo` (gallery, teacher GIFs, a demonstration, the student's episodes)
def test_demo_prints_every_hand_and_writes_the_gallery(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    for name in SHIPPED:
        assert name in text
    assert (tmp_path / "hand_gallery.png").stat().st_size > 10_000
    if (
        Path(__file__).resolve().parent.parent / "data" / "grasps" / "shadow"
    ).exists():  # the committed grasps: a demonstration GIF too
        assert (tmp_path / "demo_shadow.gif").stat().st_size > 10_000
        # the teacher reaching and lifting with every hand that has committed grasps, a GIF each
        for name in SHIPPED:
            assert (tmp_path / f"teacher_{name}.gif").stat().st_size > 10_000
        assert "the closed-loop teacher" in text
        lifted = [n for n in SHIPPED if any(f"  {n} " in ln and "lifted it" in ln for ln in text.splitlines())]
        assert len(lifted) >= 4, f"the teacher lifted with {lifted} only"  # every hand, in its first 6 episodes
    from crossgrasp.paths import SHIPPED_POLICY, find_shipped
    from crossgrasp.showcase import STUDENT_HANDS

    if find_shipped(SHIPPED_POLICY) is not None:  # the shipped student drives three hands, a GIF each
        for hand in STUDENT_HANDS:
            assert (tmp_path / f"student_{hand}.gif").stat().st_size > 10_000
        lifted = [h for h in STUDENT_HANDS if any(f"  {h} " in ln and "lifted it" in ln for ln in text.splitlines())]
        assert len(lifted) >= 2, f"the shipped student lifted with {lifted} only"  # the "a lift on two hands"


def test_hands_generate_writes_a_hand_that_checks(tmp_path, capsys):
    assert main(["hands", "generate", "rutgers_like", "--out", str(tmp_path), "--name", "my_hand"]) == 0
    assert (tmp_path / "my_hand.urdf").is_file() and (tmp_path / "my_hand.yaml").is_file()
    out = capsys.readouterr().out
    assert "OK: my_hand: 5 fingers, 16 actuated joints" in out


def test_ibs_show_writes_a_picture(tmp_path, capsys):
    out = tmp_path / "ibs.png"
    assert (
        main(
            ["ibs", "show", "--hand", "allegro", "--objects", "smoke", "--object", "box_40x60x80mm", "--out", str(out)]
        )
        == 0
    )
    assert str(out) in capsys.readouterr().out
    with Image.open(out) as im:
        assert im.size[0] > 600 and im.size[1] > 300
        # the IBS is drawn in the component colours: some pixels are the thumb's red (#e41a1c)
        px = np.asarray(im.convert("RGB")).reshape(-1, 3).astype(int)
        assert ((px[:, 0] > 180) & (px[:, 1] < 80) & (px[:, 2] < 80)).sum() > 20


def test_ibs_show_unknown_object_names_valid_ones(tmp_path, capsys):
    assert main(["ibs", "show", "--objects", "smoke", "--object", "nope", "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "unknown object 'nope'" in err and "box_40x60x80mm" in err and err.count("\n") == 1


def test_transfer_trains_an_adapter_resumes_and_refuses_the_wrong_hand(tmp_path, capsys):
    import json

    import pytest

    from crossgrasp.adaptation import load_adapter
    from crossgrasp.hands import load_hand

    out = tmp_path / "allegro"
    args = ["transfer", "--hand", "allegro", "--updates", "40", "--out", str(out), "--no-progress"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "median residual" in text and "self-collision" in text
    report = json.loads((out / "report.json").read_text())
    assert report["hand"] == "allegro" and report["updates"] == 40 and 0 < report["median_residual"] < 1.0
    # more updates on the same output folder continue from step 40
    assert main(["transfer", "--hand", "allegro", "--updates", "60", "--out", str(out), "--no-progress"]) == 0
    assert json.loads((out / "report.json").read_text())["updates"] == 60
    adapter = load_adapter(out / "adapter.pt", load_hand("allegro"))
    assert adapter.dof == 16 and adapter.hidden == (96, 96)
    # the adapter's meta records the recipe and every training setting (as checkpoints/adapters/*.pt do)
    meta = adapter.meta
    assert meta["recipe"].endswith("allegro.yaml") and meta["updates"] == 60 and meta["hand"] == "allegro"
    assert meta["settings"]["batch"] == 96 and meta["settings"]["updates"] == 60 and meta["threads"] == 1
    assert meta["contact_bank"]["found"] == 256 and meta["train_seconds"] > 0
    with pytest.raises(ValueError, match="allegro"):
        load_adapter(out / "adapter.pt", load_hand("shadow"))


def test_transfer_unknown_recipe_fails_cleanly(tmp_path, capsys):
    assert main(["transfer", "--hand", "allegro", "--recipe", str(tmp_path / "nope.yaml")]) == 2
    assert "not found" in capsys.readouterr().err


def test_evaluate_refuses_a_bad_thread_count_and_a_missing_policy(tmp_path, capsys):
    assert main(["evaluate", "--policy", str(tmp_path / "p.pt"), "--hand", "shadow", "--threads", "0"]) == 2
    assert "argument --threads: 0 is out of range: valid values are >= 1" in capsys.readouterr().err
    assert main(["evaluate", "--policy", str(tmp_path / "p.pt"), "--hand", "shadow"]) == 2
    assert "no file at" in capsys.readouterr().err


# -- every verb's --help ---------------------------------------------------------------------------------------------
HELP = [
    [], ["hands"], ["hands", "list"], ["hands", "show"], ["hands", "check"], ["hands", "generate"], ["hands", "gallery"],
    ["env"], ["env", "check"], ["ibs"], ["ibs", "show"], ["transfer"], ["synth"], ["demos"], ["demos", "record"],
    ["demos", "gif"], ["train"], ["plot-run"], ["evaluate"], ["demo"],
]  # fmt: skip


@pytest.mark.parametrize("words", HELP, ids=lambda w: " ".join(w) or "crossgrasp")
def test_every_verb_has_help(words, capsys):
    assert main([*words, "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: crossgrasp" + "".join(f" {w}" for w in words))


def test_every_verb_module_is_in_the_parser():
    from crossgrasp.cli import VERBS, build_parser

    verbs = next(a for a in build_parser()._actions if a.dest == "verb").choices
    assert sorted(verbs) == sorted(
        ["hands", "env", "ibs", "transfer", "synth", "demos", "train", "plot-run", "evaluate", "table1", "demo"]
    )
    for module in VERBS:
        assert callable(module.add_parser) and callable(module.run)


def test_the_presets_of_hands_generate_are_the_library_s():
    from crossgrasp.cli.hands import PRESETS
    from crossgrasp.hands.procedural import PRESETS as LIBRARY

    assert sorted(PRESETS) == sorted(LIBRARY)


# -- one top-level handler: expected errors are one line on stderr and exit 2 -----------------------------------------
def _one_error_line(capsys, *fragments: str) -> str:
    cap = capsys.readouterr()
    assert cap.err.startswith("error: ") and cap.err.count("\n") == 1, cap.err
    assert "Traceback" not in cap.err
    for frag in fragments:
        assert frag in cap.err, cap.err
    return cap.err


@pytest.mark.parametrize(
    "argv, fragments",
    [
        (["hands", "show", "no_such_hand"], ["unknown hand 'no_such_hand'", "valid hands: allegro"]),
        (["train", "train/no_such_recipe"], ["recipe train/no_such_recipe not found", "smoke"]),
        (["transfer", "--hand", "no_such_hand"], ["unknown hand 'no_such_hand'"]),
        (["synth", "--recipe", "synth/nope", "--no-progress"], ["recipe synth/nope not found"]),
        (["train", "train/smoke", "sac.batch_size=-8"], ["sac.batch_size: -8 is out of range: valid values are >= 1"]),
        (["train", "train/smoke", "sac.batch_size=many"], ["sac.batch_size", "is not an integer"]),
        (["train", "train/smoke", "sac.no_such_key=1"], ["unknown key"]),
        (["transfer", "--hand", "allegro", "train.updates=0"], ["train.updates: 0 is out of range"]),
        (["synth", "--hand", "allegro", "workers=0", "--no-progress"], ["workers: 0 is out of range"]),
        (["synth", "--hand", "allegro", "--objects", "no_such_set", "--no-progress"], ["unknown object set"]),
        (["synth", "--limit", "-3"], ["argument --limit: -3 is out of range: valid values are >= 0"]),
        (["synth", "--workers", "0"], ["argument --workers: 0 is out of range: valid values are >= 1"]),
        (["transfer", "--hand", "allegro", "--updates", "-1"], ["argument --updates: -1 is out of range"]),
        (["env", "check", "--episodes", "-3"], ["argument --episodes: -3 is out of range: valid values are >= 1"]),
        (["ibs", "show", "--distance", "-1"], ["argument --distance: -1 is out of range: valid values are > 0"]),
        (["ibs", "show", "--distance", "far"], ["argument --distance: 'far' is not a number"]),
        (["evaluate", "--policy", "p.pt", "--hand", "shadow", "--poses", "24"], ["--poses: 24 is out of range"]),
        (["demos", "gif", "--tries", "0"], ["argument --tries: 0 is out of range"]),
        (["no_such_verb"], ["invalid choice: 'no_such_verb'"]),
        (["hands"], ["crossgrasp hands", "required"]),
        (["train"], ["crossgrasp train", "required: recipe"]),
    ],
)
def test_expected_errors_are_one_line_on_stderr_and_exit_2(argv, fragments, capsys):
    assert main(argv) == 2
    _one_error_line(capsys, *fragments)


def test_broken_yaml_in_a_recipe_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("sac: {batch_size: [8\n")
    assert main(["train", str(bad)]) == 2
    _one_error_line(capsys, str(bad), "not valid YAML")
    bad.write_text("- a\n- list\n")
    assert main(["transfer", "--hand", "allegro", "--recipe", str(bad)]) == 2
    _one_error_line(capsys, "a recipe is a mapping of settings")


def test_missing_files_are_one_line(tmp_path, capsys):
    assert main(["plot-run", str(tmp_path / "missing")]) == 2
    _one_error_line(capsys, "missing: not a training run's folder")
    assert main(["evaluate", "--policy", str(tmp_path / "p.pt"), "--hand", "shadow"]) == 2
    _one_error_line(capsys, "no file at", "p.pt")
    assert main(["hands", "show", str(tmp_path / "absent.yaml")]) == 2
    _one_error_line(capsys, "absent.yaml", "file not found")
    assert main(["demos", "record", "--hand", "allegro", "--store", str(tmp_path)]) == 2
    _one_error_line(capsys, "no grasps of allegro", "crossgrasp synth --hand allegro")


def test_a_multi_line_error_becomes_one_line(write_yaml, toy_yaml_data, capsys):
    toy_yaml_data["fingers"][0]["tip"]["link"] = "thumb_nail"
    toy_yaml_data["palm"]["link"] = "no_palm"
    assert main(["hands", "show", str(write_yaml(toy_yaml_data))]) == 2
    _one_error_line(capsys, "invalid hand description", "thumb_nail", "no_palm")


def test_debug_shows_the_traceback(capsys):
    for argv in (["--debug", "train", "train/no_such_recipe"], ["train", "train/no_such_recipe", "--debug"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "Traceback (most recent call last)" in err and "crossgrasp.config.ConfigError: recipe" in err
    assert main(["--debug", "synth", "--limit", "-3"]) == 2  # a bad command line too
    assert "UsageError" in capsys.readouterr().err


def test_key_errors_interrupts_and_bugs(monkeypatch, tmp_path, capsys):
    import crossgrasp.viz.curves as curves

    def raises(exc):
        def plot_runs(*args, **kwargs):
            raise exc

        return plot_runs

    (tmp_path / "run").mkdir()
    argv = ["plot-run", str(tmp_path / "run")]
    monkeypatch.setattr(curves, "plot_runs", raises(KeyError("no link 'x' in the URDF")))
    assert main(argv) == 2
    assert _one_error_line(capsys) == "error: no link 'x' in the URDF\n"  # without KeyError's quotes
    monkeypatch.setattr(curves, "plot_runs", raises(KeyboardInterrupt()))
    assert main(argv) == 130
    assert capsys.readouterr().err == "interrupted\n"
    monkeypatch.setattr(curves, "plot_runs", raises(RuntimeError("a bug")))
    with pytest.raises(RuntimeError, match="a bug"):  # not an expected error: the traceback, as Python shows it
        main(argv)


def test_python_dash_m_runs_the_command():
    import subprocess
    import sys

    root = Path(__file__).resolve().parent.parent
    out = subprocess.run(
        [sys.executable, "-m", "crossgrasp.cli", "synth", "--limit", "-1"], cwd=root, capture_output=True, text=True
    )
    assert out.returncode == 2 and out.stderr.strip().endswith("(see crossgrasp synth --help)")


# -- the one-line error text --------------------------------------------------------------------------------------
def test_error_line():
    from crossgrasp.cli import error_line
    from crossgrasp.hands import HandSpecError

    assert error_line(KeyError("no link 'x'")) == "no link 'x'"
    assert error_line(FileNotFoundError(2, "No such file or directory", "/x/y")) == "/x/y: No such file or directory"
    assert (
        error_line(HandSpecError("h.yaml", ["a: bad", "b: worse"]))
        == "invalid hand description h.yaml: - a: bad - b: worse"
    )
    assert error_line(ValueError()) == "ValueError"


# -- options and overrides reach the library (the library call monkeypatched) -----------------------------------------
def test_train_passes_the_overrides_to_the_loader(monkeypatch, capsys):
    import crossgrasp.training as training

    seen = {}
    monkeypatch.setattr(training, "build_run", lambda cfg, progress: seen.setdefault("cfg", cfg))
    result = {"frames": 1, "updates": 2, "episodes": 3, "successes": 0, "demo_transitions": 4, "alpha": 0.5}
    result["stopped"] = False
    monkeypatch.setattr(training, "train", lambda run, resume, progress: seen.update(resume=resume) or result)
    assert main(["train", "train/smoke", "sac.lr_actor=1e-3", "seed=7", "--resume", "--no-progress"]) == 0
    assert seen["cfg"].sac.lr_actor == 1e-3 and seen["cfg"].seed == 7 and seen["resume"] is True
    assert "1 frames, 2 updates, 3 episodes (0 lifted), demo transitions 4; alpha 0.5" in capsys.readouterr().out
    # stopped early (SIGTERM, SIGINT, a STOP file): exit 3 and how to resume, on stderr
    result["stopped"] = True
    assert main(["train", "train/smoke", "seed=7", "--no-progress"]) == 3
    err = capsys.readouterr().err
    assert "stopped at 1 of 48 frames (checkpointed); resume with: crossgrasp train train/smoke seed=7 --resume" in err


def test_synth_options_and_overrides_reach_the_recipe(monkeypatch, tmp_path, capsys):
    from crossgrasp.demos import recipe as synth_recipe

    seen = {}

    def run(self, *, progress=False):
        seen.update(job=self, progress=progress)
        stats = {"objects_done": 0, "grasps": 0, "validated": 0, "proposed": 0, "seconds": 1.0, "grasps_per_minute": 0}
        return {**stats, "store": self.store.summary()}

    monkeypatch.setattr(synth_recipe.SynthJob, "run", run)
    argv = ["synth", "--hand", "allegro", "--objects", "smoke", "--limit", "2", "--workers", "1"]
    argv += ["--out", str(tmp_path), "select.grasps_per_object=3", "objects.every=1", "--no-progress"]
    assert main(argv) == 0
    job = seen["job"]
    assert job.spec.name == "allegro" and job.objects.names == ["sphere_r30mm", "cube_50mm"]
    assert job.recipe.options.grasps_per_object == 3 and job.recipe.workers == 1 and seen["progress"] is False
    assert job.store.folder == tmp_path / "allegro"
    out = capsys.readouterr().out
    assert "synth allegro on smoke (2 objects, 0 already in" in out and '"objects": 0' in out


def test_transfer_options_and_overrides_reach_the_recipe(monkeypatch, tmp_path, capsys):
    import crossgrasp.adaptation.transfer as transfer

    seen = {}

    def run_transfer(recipe, spec, out, threads, progress, *, source):
        seen.update(recipe=recipe, spec=spec, out=out, threads=threads, progress=progress, source=source)
        return {"median_residual": 0.05, "self_collision_rate": 0.001}

    monkeypatch.setattr(transfer, "run_transfer", run_transfer)
    argv = [
        "transfer",
        "--hand",
        "allegro",
        "--updates",
        "7",
        "--out",
        str(tmp_path),
        "train.batch=8",
        "--threads",
        "2",
    ]
    assert main(argv) == 0
    r = seen["recipe"]
    assert r.train.updates == 7 and r.train.batch == 8 and r.hand == "allegro" and seen["out"] == tmp_path
    assert seen["spec"].name == "allegro" and seen["threads"] == 2 and seen["progress"] is True
    assert str(seen["source"]).endswith("transfer/allegro.yaml")
    assert "median residual 5.0% of the request" in capsys.readouterr().out


def test_evaluate_writes_the_result(monkeypatch, tmp_path, capsys):
    import json

    import crossgrasp.eval.episodes as evaluate

    seen = {}

    def fake(policy, hand, **kw):
        seen.update(policy=policy, hand=hand, **kw)
        return {"hand": hand, "objects": kw["objects"], "episodes": 2, "success_rate": 0.5, "mean_q1": 0.1}

    monkeypatch.setattr(evaluate, "evaluate_policy_file", fake)
    out = tmp_path / "r.json"
    argv = ["evaluate", "--policy", "p.pt", "--hand", "allegro", "--objects", "smoke", "--poses", "0", "23"]
    assert main([*argv, "--object-limit", "1", "--out", str(out)]) == 0
    assert seen["poses"] == [0, 23] and seen["object_limit"] == 1 and seen["adapter"] is None
    assert json.loads(out.read_text())["success_rate"] == 0.5
    assert "allegro on smoke (2 episodes): success 50.0 %, mean Q1 of the successes 0.100" in capsys.readouterr().out


def test_hands_list_is_light():
    """`crossgrasp hands list` reads the YAML registry only: torch and trimesh (seconds to import) stay unloaded."""
    import subprocess
    import sys

    code = (
        "import sys; from crossgrasp.cli import main; main(['hands', 'list']); "
        "print('torch' in sys.modules, 'trimesh' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["allegro", "mano", "rutgers", "schunk_svh", "shadow", "False", "False"]


def test_episode_gifs_carry_captions(tmp_path):
    """Every frame names what runs and the step; the held last frames say how it ended."""
    import numpy as np

    from crossgrasp.viz.episode import caption, episode_gif

    frames = [np.full((60, 200, 3), 200, dtype=np.uint8) for _ in range(6)]
    out = episode_gif(frames, tmp_path / "e.gif", title="teacher, shadow | cube", ending="stop: lifted", hold=3)
    with Image.open(out) as img:
        assert img.n_frames == 3 + 1  # every 2nd step, then the last frame (the GIF merges its 3 held copies)
        first = img.info["duration"]
        top = np.asarray(img.convert("RGB"))[:14]
        img.seek(3)
        assert img.info["duration"] >= 2.5 * first  # held ~3 frames long (GIF durations are in 10 ms)
    assert (top < 60).mean() > 0.5 and (top > 200).any()  # a dark band with white text on it
    plain, one = caption(frames[0], "a"), caption(frames[0], "a", "b")
    assert (plain[20:] == 200).all() and (one[:28] != 200).any() and plain.shape == frames[0].shape
    with pytest.raises(ValueError, match="no frames"):
        episode_gif([], tmp_path / "x.gif", title="t", ending="e")

"""The `crossgrasp` command, called through `main([...])` as the console script would."""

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
    with Image.open(out) as img:
        assert img.size[0] > 200 and img.size[1] > 200


def test_hands_show_unknown_hand_fails_cleanly(capsys):
    try:
        main(["hands", "show", "no_such_hand"])
    except ValueError as exc:
        assert "valid hands" in str(exc)
    else:  # pragma: no cover
        raise AssertionError("expected a ValueError")


@pytest.mark.timeout(900)  # the whole `make demo` (gallery, a demonstration, four policy episodes); ~3 min when alone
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
    from crossgrasp.cli import SHIPPED_POLICY

    if SHIPPED_POLICY.exists():  # the shipped policy drives Shadow and a transferred hand, with a GIF each
        for hand in ("shadow", "schunk_svh"):
            assert (tmp_path / f"policy_{hand}.gif").stat().st_size > 10_000
            assert f"  {hand}" in text and "success" in text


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
    err = capsys.readouterr().out
    assert "no object 'nope'" in err and "box_40x60x80mm" in err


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
    assert "not found" in capsys.readouterr().out


def test_evaluate_refuses_a_bad_thread_count_and_a_missing_policy(tmp_path, capsys):
    assert main(["evaluate", "--policy", str(tmp_path / "p.pt"), "--hand", "shadow", "--threads", "0"]) == 2
    assert "--threads must be >= 1, got 0" in capsys.readouterr().out
    assert main(["evaluate", "--policy", str(tmp_path / "p.pt"), "--hand", "shadow"]) == 2
    assert "no file at" in capsys.readouterr().out

"""The library functions behind the CLI verbs, called directly: the hand and env checks, the shipped-file paths, the
demo exports, the transfer recipe's file, the run plots and the IBS picture's checks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import TOY_YAML

from crossgrasp.adaptation.recipe import load_transfer_recipe, transfer_recipe_file
from crossgrasp.demos.export import OneGrasp, stored_objects
from crossgrasp.demos.store import GraspStore, GraspStoreError, ObjectGrasps
from crossgrasp.hands.check import check_hand_model, summarize_hand
from crossgrasp.paths import find_shipped, shipped_path, source_checkout

ROOT = Path(__file__).resolve().parent.parent


# -- hands --------------------------------------------------------------------------------------------------------
def test_check_hand_model_reports_a_valid_hand_and_collects_errors(write_yaml, toy_yaml_data):
    r = check_hand_model(TOY_YAML)
    assert r.ok and r.name == "toy" and r.num_fingers == 2 and r.dof == 4 and r.num_links > 0
    assert r.rest_self_collision is not None and r.rest_self_collision < 1e-3 and r.kin is not None
    assert r.fk_error is None  # no simulator in layer 1
    toy_yaml_data["fingers"][0]["tip"]["link"] = "thumb_nail"
    bad = check_hand_model(write_yaml(toy_yaml_data))
    assert not bad.ok and "thumb_nail" in bad.errors[0] and bad.kin is None
    assert "unknown hand" in check_hand_model("no_such_hand").errors[0]
    assert "file not found" in check_hand_model("/nonexistent/x.yaml").errors[0]


def test_check_hand_adds_the_pybullet_cross_check():
    from crossgrasp.sim.check import check_hand

    r = check_hand(TOY_YAML)
    assert r.ok and r.fk_error is not None and r.fk_error < 1e-5
    r = check_hand(TOY_YAML, tolerance=-1.0)  # any disagreement is too much: reported, not raised
    assert not r.ok and "disagree on link positions" in r.errors[0]


def test_summarize_hand():
    s = summarize_hand(TOY_YAML)
    assert s.spec.name == "toy" and [f.name for f in s.fingers] == ["thumb", "index"]
    assert s.couplings == ("index_dip = 0.8 x index_flex",) and len(s.p0) == 3 and len(s.fingers[0].tip) == 3
    assert s.fingers[1].joints[0] == "index_flex"


def test_write_preset_refuses_an_unknown_preset(tmp_path):
    from crossgrasp.hands.procedural import write_preset

    with pytest.raises(ValueError, match="valid presets: mano_like, rutgers_like"):
        write_preset("robot_like", tmp_path)


# -- env, ibs, plots ----------------------------------------------------------------------------------------------
def test_check_env_refuses_empty_runs():
    from crossgrasp.envs.check import check_env

    with pytest.raises(ValueError, match="episodes and max_steps must be >= 1"):
        check_env("allegro", episodes=0)


def test_check_env_fails_on_non_finite_observations(monkeypatch):
    """A hand or object that makes NaN positions fails the env check (it said OK before), naming the key."""
    import numpy as np

    from crossgrasp.envs.check import check_env
    from crossgrasp.sim.world import GraspWorld

    real = GraspWorld.object_pose

    def nan_pose(self):
        pos, quat = real(self)
        return np.full_like(pos, np.nan), quat

    r = check_env("allegro", episodes=1, max_steps=3, progress=False, closing_objects=0)
    assert r.ok and r.non_finite == {}
    monkeypatch.setattr(GraspWorld, "object_pose", nan_pose)
    r = check_env("allegro", episodes=1, max_steps=3, progress=False, closing_objects=0)
    assert not r.ok and any("object" in k for k in r.non_finite), r.non_finite


def test_check_env_measures_how_fast_closing_moves_the_objects(capsys):
    """The hand closes on each smoke primitive; a peak object speed over the limit fails the check, naming it."""
    from crossgrasp.cli import main
    from crossgrasp.envs.check import SPEED_LIMIT, check_env

    r = check_env(TOY_YAML, episodes=1, max_steps=2, progress=False)
    assert r.ok and set(r.closing_speed) == {"sphere_r30mm", "cube_50mm", "cylinder_r25mm_h100mm", "box_40x60x80mm"}
    assert all(0.01 < v < SPEED_LIMIT for v in r.closing_speed.values()), r.closing_speed  # it moved them, gently
    assert r.closing_lift["cylinder_r25mm_h100mm"]
    strict = check_env(TOY_YAML, episodes=1, max_steps=2, progress=False, closing_objects=2, speed_limit=0.01)
    assert not strict.ok and set(strict.flung) == {"sphere_r30mm", "cube_50mm"}
    assert main(["env", "check", "--hand", str(TOY_YAML), "--episodes", "1", "--max-steps", "2"]) == 0
    assert "peak object speed (limit 3)" in capsys.readouterr().out


def test_ibs_picture_refuses_a_bad_distance_and_an_unknown_object(tmp_path):
    from crossgrasp.viz.ibs import ibs_picture

    with pytest.raises(ValueError, match="distance must be > 0"):
        ibs_picture("allegro", "cube_50mm", tmp_path / "x.png", objects="smoke", distance=0.0)
    with pytest.raises(ValueError, match="unknown object 'nope' in set 'smoke'"):
        ibs_picture("allegro", "nope", tmp_path / "x.png", objects="smoke")


def test_plot_runs(tmp_path):
    from crossgrasp.viz.curves import plot_runs

    run = tmp_path / "run"
    run.mkdir()
    (run / "eval.json").write_text(json.dumps({"history": [{"frames": 10, "success_rate": 0.2, "mean_q1": 0.1}]}))
    assert plot_runs([run]) == run / "learning_curve.png" and (run / "learning_curve.png").stat().st_size > 0
    with pytest.raises(FileNotFoundError, match="not a training run's folder"):
        plot_runs([run, tmp_path / "missing"], tmp_path / "c.png")
    with pytest.raises(ValueError, match="needs an output path"):
        plot_runs([run, run])
    with pytest.raises(ValueError, match="1 labels for 2 runs"):
        plot_runs([run, run], tmp_path / "c.png", labels=["one"])


def test_a_distillation_runs_learning_curve(tmp_path):
    """A folder with a distillation state.json (or, shipped, a history.json) gets the per-round, per-hand picture;
    a run with no finished round is refused with what is missing."""
    from crossgrasp.viz.curves import plot_distill_curve, plot_runs

    run = tmp_path / "distill"
    run.mkdir()
    val = {"shadow": {"episodes": 144, "success_rate": 0.25}, "allegro": {"episodes": 144, "success_rate": 0.1,
                                                                          "held_out": True}}  # fmt: skip
    history = [
        {"round": 0, "teacher_share": 1.0, "collect": {"lifted": 0.9}, "loss": {"shadow": 0.2}},
        {"round": 1, "teacher_share": 0.5, "collect": {"lifted": 0.6}, "loss": {"shadow": 0.1}, "validation": val},
    ]
    (run / "state.json").write_text(json.dumps({"round": 2, "history": history}))
    out = plot_runs([run])
    assert out == run / "learning_curve.png" and out.read_bytes()[:4] == b"\x89PNG"
    (run / "state.json").write_text(json.dumps({"round": 0, "history": []}))
    with pytest.raises(ValueError, match="no finished distillation round"):
        plot_distill_curve(run, tmp_path / "x.png")
    shipped = tmp_path / "student"  # a shipped student's folder: its history.json, no state.json
    shipped.mkdir()
    (shipped / "history.json").write_text(json.dumps(history))
    assert plot_runs([shipped]) == shipped / "learning_curve.png"


# -- shipped files ------------------------------------------------------------------------------------------------
def test_shipped_paths_from_the_current_directory_then_the_checkout(tmp_path, monkeypatch):
    assert source_checkout() is not None and (source_checkout() / "pyproject.toml").is_file()
    monkeypatch.chdir(tmp_path)  # outside the checkout: found in the checkout the package came from
    assert shipped_path("checkpoints/adapters/shadow.pt") == source_checkout() / "checkpoints/adapters/shadow.pt"
    (tmp_path / "checkpoints" / "adapters").mkdir(parents=True)
    (tmp_path / "checkpoints" / "adapters" / "shadow.pt").write_bytes(b"x")  # the current directory comes first
    assert find_shipped("checkpoints/adapters/shadow.pt") == tmp_path / "checkpoints/adapters/shadow.pt"
    assert find_shipped("checkpoints/none.pt") is None
    with pytest.raises(FileNotFoundError, match=r"shipped file checkpoints/none.pt not found \(looked in .*"):
        shipped_path("checkpoints/none.pt")
    assert find_shipped(tmp_path / "checkpoints") == tmp_path / "checkpoints"  # an absolute path as it is


# -- demos --------------------------------------------------------------------------------------------------------
def _store(tmp_path, hand: str = "allegro", objects=("cube_50mm",), n: int = 2) -> GraspStore:
    store = GraspStore(tmp_path / "store", hand)
    for name in objects:
        poses = np.tile(np.eye(4), (n, 1, 1))
        q = np.arange(n * 16, dtype=float).reshape(n, 16)
        store.save(name, ObjectGrasps(poses, q, q + 1, np.full(n, 0.1), np.full(n, 0.3), {"object": name}))
    return store


def test_one_grasp_is_a_store_of_one_grasp(tmp_path):
    store = _store(tmp_path)
    one = OneGrasp(store, "cube_50mm", 1)
    g = one.load("cube_50mm")
    assert one.done() == ["cube_50mm"] and len(g) == 1 and g.q[0, 0] == 16.0 and g.q_closed[0, 0] == 17.0
    with pytest.raises(GraspStoreError, match=r"cube_50mm has 2 grasps; the grasp index must be in \[0, 1\]"):
        OneGrasp(store, "cube_50mm", 2)


def test_stored_objects(tmp_path):
    assert stored_objects(_store(tmp_path), "smoke").names == ["cube_50mm"]
    with pytest.raises(GraspStoreError, match="objects of the store are not in set 'smoke'"):
        stored_objects(_store(tmp_path, objects=("cube_50mm", "not_a_smoke_object")), "smoke")
    with pytest.raises(GraspStoreError, match=r"no grasps of shadow in .*crossgrasp synth --hand shadow"):
        stored_objects(GraspStore(tmp_path / "empty", "shadow"), "smoke")


def test_save_demo_gif_refuses_bad_requests_before_any_work(tmp_path):
    from crossgrasp.demos.export import save_demo_gif
    from crossgrasp.hands import load_hand

    spec, store = load_hand("allegro"), _store(tmp_path)
    with pytest.raises(GraspStoreError, match="no grasps of allegro on 'sphere_r30mm'"):
        save_demo_gif(spec, store, tmp_path / "x.gif", objects="smoke", object_name="sphere_r30mm")
    with pytest.raises(GraspStoreError, match="grasp index must be in"):
        save_demo_gif(spec, store, tmp_path / "x.gif", objects="smoke", object_name="cube_50mm", grasp=5)
    with pytest.raises(ValueError, match="tries must be >= 1"):
        save_demo_gif(spec, store, tmp_path / "x.gif", objects="smoke", tries=0)


# -- transfer -----------------------------------------------------------------------------------------------------
def test_transfer_recipe_file_and_overrides(tmp_path):
    assert transfer_recipe_file(hand="allegro").name == "allegro.yaml"
    assert transfer_recipe_file(hand=str(TOY_YAML)).name == "default.yaml"  # a user's hand
    assert transfer_recipe_file(hand="allegro") == transfer_recipe_file("transfer/allegro")
    r = load_transfer_recipe(hand="allegro", overrides=["train.updates=5", f"out={tmp_path}"])
    assert r.train.updates == 5 and r.out_dir("allegro") == tmp_path


def test_run_transfer_refuses_a_bad_thread_count(tmp_path):
    from crossgrasp.adaptation.transfer import run_transfer
    from crossgrasp.hands import load_hand

    with pytest.raises(ValueError, match="threads must be >= 1, got 0"):
        run_transfer(load_transfer_recipe(hand="allegro"), load_hand("allegro"), tmp_path, threads=0)


def test_non_finite_link_positions_fail_the_hand_check(monkeypatch):
    """A URDF PyBullet poses with NaN (e.g. links listed before their parents) fails the check: NaN is never an
    agreement (``max(0.0, nan)`` is 0.0)."""
    import numpy as np

    from crossgrasp.sim import check
    from crossgrasp.sim.hand import FloatingHand

    real = FloatingHand.link_poses

    def with_nan(self, names):
        poses = real(self, names).copy()
        poses[1, 0, 3] = np.nan
        return poses

    monkeypatch.setattr(FloatingHand, "link_poses", with_nan)
    r = check.check_hand(TOY_YAML)
    assert not r.ok and "non-finite (NaN) link positions" in r.errors[0]

"""SAC training from recipes (crossgrasp.training): the smoke recipe, resume, reproducibility, bad checkpoints."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from crossgrasp.adaptation.checkpoint import CheckpointError
from crossgrasp.training import Trainer, load_train_config

ROOT = Path(__file__).resolve().parent.parent
SMOKE = ROOT / "recipes" / "train" / "smoke.yaml"
STORE = ROOT / "data" / "grasps"
QUICK = ["demos.episodes=0", "collector.total_frames=32", "sac.init_random_frames=8", "objects_from_store=false",
         "objects=smoke", "hand=allegro"]  # fmt: skip


def _cfg(tmp_path, *overrides):
    return load_train_config(SMOKE, [f"checkpoint.out={tmp_path}", f"demos.store={STORE}", *overrides])


@pytest.mark.skipif(not (STORE / "shadow").exists(), reason="needs the committed Shadow grasps")
def test_smoke_recipe_trains_with_finite_losses_and_fills_both_buffers(tmp_path):
    trainer = Trainer(_cfg(tmp_path))
    result = trainer.run()
    assert result["frames"] == 48 and result["updates"] == 24
    for k in ("loss_actor", "loss_qvalue", "loss_alpha"):
        assert torch.isfinite(torch.tensor(result[k])), k
    assert len(trainer.replay.env) == 48 and len(trainer.replay.demo) > 0
    assert (tmp_path / "checkpoint.pt").exists() and (tmp_path / "replay" / "sizes.txt").exists()
    batch = trainer.replay.sample(16)
    assert batch["ibs"].shape == (16, 64, 13) and batch["action"].shape == (16, 37)


def test_a_run_killed_and_resumed_keeps_its_counters_and_transitions(tmp_path):
    first = Trainer(_cfg(tmp_path, *QUICK))
    first.run()
    stored = first.replay.env.storage[:32].clone()
    # a later process resumes from the checkpoint and trains on to 48 frames
    again = Trainer(_cfg(tmp_path, *QUICK, "collector.total_frames=48"))
    again.run(resume=True)
    assert again.counters["frames"] == 48 and again.counters["updates"] == 24
    assert len(again.replay.env) == 48
    assert torch.equal(again.replay.env.storage[:32]["action"], stored["action"])  # no transition lost
    # resuming a finished run does nothing
    done = Trainer(_cfg(tmp_path, *QUICK, "collector.total_frames=48"))
    assert done.run(resume=True)["frames"] == 48


def test_a_seeded_run_is_reproducible(tmp_path):
    a = Trainer(_cfg(tmp_path / "a", *QUICK)).run()
    b = Trainer(_cfg(tmp_path / "b", *QUICK)).run()
    assert a["loss_qvalue"] == pytest.approx(b["loss_qvalue"], rel=1e-5)
    assert a["loss_actor"] == pytest.approx(b["loss_actor"], rel=1e-5)


def test_bad_checkpoints_and_recipes_are_refused(tmp_path):
    Trainer(_cfg(tmp_path, *QUICK)).run()
    other_hand = Trainer(_cfg(tmp_path, *QUICK[:-1], "hand=rutgers"))
    with pytest.raises(CheckpointError, match="hand 'allegro'"):
        other_hand.run(resume=True)
    (tmp_path / "checkpoint.pt").write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="unreadable"):
        Trainer(_cfg(tmp_path, *QUICK)).run(resume=True)
    with pytest.raises(ValueError, match="unknown settings"):
        _cfg(tmp_path, "sac.batchsize=3")
    with pytest.raises(ValueError, match=r"section\.field=value"):
        _cfg(tmp_path, "nonsense")


def test_two_env_processes_collect_for_one_learner(tmp_path):
    cfg = _cfg(tmp_path, *QUICK, "collector.workers=2", "collector.total_frames=32")
    trainer = Trainer(cfg)
    result = trainer.run()
    assert result["frames"] == 32 and len(trainer.replay.env) == 32 and result["updates"] == 16
    assert torch.isfinite(torch.tensor(result["loss_qvalue"]))
    with pytest.raises(ValueError, match=r"multiple of collector\.workers"):
        _cfg(tmp_path, "collector.workers=3")


@pytest.mark.slow
@pytest.mark.xfail(
    reason="on the development machine (2 cores, sandboxed network) RayCollector's weight-sync rendezvous "
    "(torch.distributed TCPStore) times out after 60 s: torch.distributed.DistStoreError; ray 2.61.0, torchrl 0.15.0",
    strict=False,
)
def test_ray_collection_on_a_local_ray_instance(tmp_path):
    pytest.importorskip("ray")
    cfg = _cfg(tmp_path, *QUICK, "collector.workers=2", "collector.backend=ray", "collector.total_frames=32")
    trainer = Trainer(cfg)
    result = trainer.run()
    assert result["frames"] == 32 and len(trainer.replay.env) == 32
    assert torch.isfinite(torch.tensor(result["loss_qvalue"]))

"""DAgger distillation (crossgrasp.training.distill): the smoke recipe end to end, its resume, the mixed-K loss."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from crossgrasp import keys
from crossgrasp.training.distill import (
    DistillRun,
    LabelBuffer,
    collect_episode,
    distill,
    label_agreement,
    load_distill_config,
    mixed_loss,
)


def _config(tmp_path, *overrides):
    return load_distill_config("train/distill_smoke", [f"out={tmp_path / 'run'}", *overrides])


def _held_out(run: DistillRun, hand: str, seed: int):
    """Teacher-labelled states of one episode the run never saw (the teacher acting throughout)."""
    h = run.hands[hand]
    rows, _ = collect_episode(
        h.env, h.teacher, run.student, h.store, seed=seed, teacher_share=1.0, rng=np.random.default_rng(0)
    )
    return rows


def _agreement_error(run: DistillRun, hand: str, rows) -> float:
    with torch.no_grad():
        return float(run.losses[hand](rows.clone())["loss_bc"])


def test_a_short_dagger_run_brings_the_student_closer_to_the_teacher_on_held_out_states(tmp_path):
    cfg = _config(tmp_path, "rounds.updates=60", "rounds.episodes=3", "validation.objects=[]")
    run = DistillRun(cfg)
    held = {h: _held_out(run, h, seed=987_654) for h in cfg.hands}
    before = {h: _agreement_error(run, h, held[h]) for h in cfg.hands}
    result = distill(cfg)
    after_run = DistillRun(cfg)
    after_run.load()
    after = {h: _agreement_error(after_run, h, held[h]) for h in cfg.hands}
    assert result["rounds"] == 2 and result["updates"] == 120
    for h in cfg.hands:
        assert after[h] < 0.7 * before[h], (h, before[h], after[h])
    history = json.loads((tmp_path / "run" / "history.json").read_text())
    for entry in history:  # each round's new states, before the student clones them
        fresh = entry["collect"]["agreement"]
        assert set(fresh) <= set(cfg.hands) and sum(f["states"] for f in fresh.values()) > 0
        assert all(np.isfinite(f["loss"]) and -1 <= f["cos_dp"] <= 1 for f in fresh.values())


def test_label_agreement_is_perfect_on_the_students_own_actions_and_falls_with_their_opposite(tmp_path):
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    run = DistillRun(_config(tmp_path, "validation.objects=[]"))
    hand = run.config.hands[0]
    rows = _held_out(run, hand, seed=11)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        own = run.student[hand](rows.exclude("action").clone()).select(*rows.keys())
    same = label_agreement(run.losses[hand], own)
    assert same["states"] == len(rows) and same["loss"] < 1e-6
    assert min(same["cos_kp"], same["cos_dp"], same["cos_dr"]) > 0.999
    flipped = own.clone()
    flipped.set("action", -own.get("action"))
    other = label_agreement(run.losses[hand], flipped)
    assert max(other["cos_kp"], other["cos_dp"], other["cos_dr"]) < -0.999 and other["loss"] > 1e3 * same["loss"]


def test_the_aggregated_buffer_round_trips_through_a_resume_and_a_phase_is_not_run_twice(tmp_path, monkeypatch):
    cfg = _config(tmp_path)
    calls = {"collect": 0}
    collect, clone = DistillRun.collect, DistillRun.clone

    def counting_collect(self):
        calls["collect"] += 1
        return collect(self)

    def failing_clone(self):
        raise KeyboardInterrupt  # killed after the first round's collection was checkpointed

    monkeypatch.setattr(DistillRun, "collect", counting_collect)
    monkeypatch.setattr(DistillRun, "clone", failing_clone)
    with pytest.raises(KeyboardInterrupt):
        distill(cfg)
    saved = DistillRun(cfg)
    saved.load()
    assert saved.state["round"] == 0 and saved.state["phase"] == "clone" and calls["collect"] == 1
    stored = {h: b.storage[: len(b)].clone() for h, b in saved.buffer.buffers.items()}
    assert sum(len(v) for v in stored.values()) > 0

    monkeypatch.setattr(DistillRun, "clone", clone)
    with pytest.raises(FileExistsError, match="--resume"):
        distill(cfg)
    result = distill(cfg, resume=True)
    assert result["rounds"] == 2 and calls["collect"] == 2  # round 0's collection was not run again
    final = DistillRun(cfg)
    final.load()
    for h, rows in stored.items():  # what round 0 collected is still there, bit for bit, before round 1's states
        n = len(rows)
        again = final.buffer.buffers[h].storage[:n]
        for k in (keys.S_KEY, keys.IBS, "action"):
            assert torch.equal(again[k], rows[k])
    assert final.buffer.sizes() != {h: len(r) for h, r in stored.items()}  # round 1 added states


def test_a_resume_with_other_settings_is_refused(tmp_path):
    from crossgrasp.io import CheckpointError

    cfg = _config(tmp_path, "rounds.rounds=1")
    distill(cfg)
    other = _config(tmp_path, "rounds.rounds=2", "buffer_capacity=3000")
    with pytest.raises(CheckpointError, match="buffer_capacity"):
        distill(other, resume=True)


def test_mixed_hand_batches_give_the_loss_of_the_hands_batches_taken_separately(tmp_path):
    """Shadow (K = 5) and Allegro (K = 4) in one batch: the loss is the size-weighted mean of each hand's loss on its
    own part, so is its gradient, and the two actors share one network (an update on Allegro's states moves
    Shadow's actions)."""
    cfg = _config(tmp_path, "validation.objects=[]")
    run = DistillRun(cfg)
    parts = {h: _held_out(run, h, seed=11)[:12] for h in cfg.hands}
    assert parts["shadow"][keys.S_KEY].shape[-1] != parts["allegro"][keys.S_KEY].shape[-1]  # K differs
    net = list(run.student.parameters())

    def grads(loss):
        return torch.autograd.grad(loss, net, allow_unused=True)

    mixed, per_hand = mixed_loss(run.losses, parts)
    separate = {h: run.losses[h](td)["loss_bc"] for h, td in parts.items()}
    n = {h: td.shape[0] for h, td in parts.items()}
    weighted = sum(n[h] * separate[h] for h in parts) / sum(n.values())
    assert torch.allclose(mixed, weighted) and per_hand == pytest.approx(
        {h: float(v.detach()) for h, v in separate.items()}
    )
    g_mixed, g_sep = grads(mixed), grads(weighted)
    for a, b in zip(g_mixed, g_sep, strict=True):
        assert (a is None and b is None) or torch.allclose(a, b, atol=1e-7)

    probe = parts["shadow"][:4]
    before = run.student.act("shadow", probe)
    opt = torch.optim.SGD(run.student.parameters(), lr=0.5)
    opt.zero_grad()
    run.losses["allegro"](parts["allegro"])["loss_bc"].backward()
    opt.step()
    assert not np.allclose(before, run.student.act("shadow", probe))


def test_the_label_buffer_keeps_the_ibs_in_half_precision_and_samples_every_hand(tmp_path):
    from tensordict import TensorDict

    buf = LabelBuffer(["a", "b"], 100, [keys.S_KEY, keys.IBS], folder=tmp_path / "mm")
    for h, k in (("a", 5), ("b", 4)):
        td = TensorDict(
            {
                keys.S_KEY: torch.randn(30, 6 * (k + 1)),
                keys.IBS: torch.randn(30, 8, 3),
                "action": torch.randn(30, 6 * k + 7),
            },
            [30],
        )
        buf.extend(h, td)
    assert buf.buffers["a"].storage[:1][keys.IBS].dtype == torch.float16
    batch = buf.sample(40)
    assert set(batch) == {"a", "b"} and sum(td.shape[0] for td in batch.values()) == 40
    assert batch["a"][keys.IBS].dtype == torch.float32
    per_state = buf.bytes_per_state()
    assert per_state == 36 * 4 + 8 * 3 * 2 + 37 * 4  # s_key and the label in float32, the IBS in float16


def test_the_recipe_refuses_a_validation_object_that_has_grasps(tmp_path):
    from crossgrasp.demos.store import GraspStore

    shadow = sorted(n for n, g in GraspStore("data/grasps", "shadow").scan().items() if len(g))
    cfg = _config(tmp_path, f"validation.objects=[{shadow[0]}]")
    with pytest.raises(ValueError, match="validation split must hold objects no teacher"):
        DistillRun(cfg)
    assert dataclasses.replace(cfg, validation=dataclasses.replace(cfg.validation, objects=())).validation.objects == ()


def test_a_straight_teacher_collects_on_objects_without_stored_grasps_and_never_on_the_validation_split(tmp_path):
    """`grasps: straight` makes its grasps at each start, so the run's objects are the whole set but the validation
    split's, not only those a store holds grasps of; an episode on one of them is labelled."""
    from crossgrasp.demos.store import GraspStore
    from crossgrasp.objects import load_object_set

    cfg = _config(tmp_path, "hands=[shadow]", "object_limit=null", "validation.objects=[blob_001, blob_003]",
                  "teacher=[close_keypoints=0.005, servo=keypoints, grasps=straight]")  # fmt: skip
    run = DistillRun(cfg)
    h = run.hands["shadow"]
    names = list(h.env.base_env.objects.names)
    have = {n for n, g in GraspStore("data/grasps", "shadow").scan().items() if len(g)}
    full = load_object_set("train").names
    assert names == [n for n in full if n not in ("blob_001", "blob_003")]
    assert any(n not in have for n in names)  # objects no store holds grasps of
    seed = next(s for s in range(200) if _object_of(h.env, s) not in have)
    rows, info = collect_episode(h.env, h.teacher, run.student, h.store, seed=seed, teacher_share=1.0,
                                 rng=np.random.default_rng(0), teacher_in="adapter")  # fmt: skip
    assert info["object"] not in have and len(rows) > 0 and torch.isfinite(rows["action"]).all()
    h.env.close()


def _object_of(env, seed: int) -> str:
    env.set_seed(seed)
    env.reset()
    return env.base_env.object_name


def test_a_held_out_hand_is_validated_zero_shot_and_never_trained_on(tmp_path):
    cfg = _config(tmp_path, "hands=[shadow]", "held_out=[allegro]", "rounds.rounds=1")
    result = distill(cfg)
    val = result["last"]["validation"]
    assert val["allegro"]["held_out"] and not val["shadow"]["held_out"] and val["allegro"]["episodes"] == 1
    run = DistillRun(cfg)
    run.load()
    assert set(run.buffer.sizes()) == {"shadow"}  # no state of the held-out hand was collected
    with pytest.raises(Exception, match="held_out"):
        _config(tmp_path, "hands=[shadow, allegro]", "held_out=[allegro]")


@pytest.mark.parametrize("name", ["distill", "distill_loo_allegro", "distill_loo_schunk_svh", "distill_smoke"])
def test_the_shipped_distillation_recipes_load(name):
    cfg = load_distill_config(f"train/{name}")
    assert cfg.kind == "distill" and cfg.hands and not set(cfg.hands) & set(cfg.held_out)


def test_validation_in_worker_processes_gives_the_figures_of_the_run_process_and_resumes_by_hand(tmp_path):
    """`validation.processes: 2` validates the hands in two spawned processes, with the same figures as in the run's
    own process; hands already validated (a run stopped inside a validation) are kept and not run again."""
    cfg = _config(tmp_path, "validation.poses=[0, 5]", "validation.max_steps=25")
    run = DistillRun(cfg)
    here = run.validate()
    seen = []
    par = DistillRun(dataclasses.replace(cfg, validation=dataclasses.replace(cfg.validation, processes=2)))
    par.student.load_state_dict(run.student.state_dict())
    there = par.validate(on_hand=lambda figures: seen.append(sorted(figures)))
    same = json.dumps(there, sort_keys=True) == json.dumps(here, sort_keys=True)  # (NaN Q1 where nothing lifted)
    assert same and set(here) == {"shadow", "allegro"} and here["shadow"]["episodes"] == 2, (here, there)
    assert seen[0] in (["allegro"], ["shadow"]) and seen[-1] == ["allegro", "shadow"]
    partial = {"shadow": {**here["shadow"], "mean_steps": -1.0}}  # a marker: a hand run again would overwrite it
    again = run.validate(partial)
    assert again["shadow"]["mean_steps"] == -1.0
    assert json.dumps(again["allegro"], sort_keys=True) == json.dumps(here["allegro"], sort_keys=True)


def test_collection_in_worker_processes_fills_the_buffers_in_draw_order(tmp_path):
    """`rounds.processes: 2`: the round's episodes run in two spawned workers with the run's student; every episode's
    states land in its hand's buffer, in the order the episodes were drawn."""
    cfg = _config(tmp_path, "rounds.episodes=3", "rounds.processes=2", "validation.objects=[]")
    run = DistillRun(cfg)
    try:
        records = run.collect()
        again = run.collect()  # the same workers again
    finally:
        run.close()
    assert len(records) == len(again) == 3 and run._pool is None
    sizes = run.buffer.sizes()
    for hand in cfg.hands:
        assert sizes.get(hand, 0) == sum(r["steps"] for r in records + again if r["hand"] == hand)
    assert all(r["teacher_steps"] == 1.0 for r in records)  # round 0: the teacher's share is 1


def test_a_first_round_of_its_own_size(tmp_path):
    cfg = _config(tmp_path, "rounds.first_episodes=2", "rounds.episodes=1", "validation.objects=[]")
    assert [cfg.rounds.episodes_in(r) for r in range(3)] == [2, 1, 1]
    run = DistillRun(cfg)
    assert len(run.collect()) == 2
    run.state["round"] = 1
    assert len(run.collect()) == 1
    with pytest.raises(Exception, match="first_episodes"):
        _config(tmp_path, "rounds.first_episodes=0")


def test_balanced_cloning_weighs_the_key_points_dp_and_dr_a_third_each():
    """`balance_parts`: an error only in dp costs a third of the motion term (one coordinate of three: 1/9), against
    1/(6K+6) of it in the plain mean; a malformed bound vector is refused."""
    from tensordict import TensorDict
    from torch import nn

    from crossgrasp.training.bc import BCLoss

    K = 4
    A = 6 * K + 7

    class Fixed(nn.Module):  # an "actor" that always answers zeros
        in_keys = ("obs",)

        def forward(self, td):
            td.set("action", torch.zeros(td.batch_size[0], A))
            return td

    target = torch.zeros(2, A)
    target[:, 6 * K] = 1.0  # dp_x off by one bound
    target[:, -1] = -1.0  # going on, predicted 0: the stop term is the same in both
    batch = TensorDict({"obs": torch.zeros(2, 1), "action": target}, [2])
    plain = BCLoss(Fixed(), torch.ones(A))(batch.clone())["loss_bc"]
    balanced = BCLoss(Fixed(), torch.ones(A), balance_parts=True)(batch.clone())["loss_bc"]
    torch.testing.assert_close(plain - 1.0, torch.tensor(1.0 / (6 * K + 6)))
    torch.testing.assert_close(balanced - 1.0, torch.tensor(1.0 / 9))
    with pytest.raises(ValueError, match="balance_parts needs a 6K \\+ 7"):
        BCLoss(Fixed(), torch.ones(10), balance_parts=True)


def test_the_cloning_updates_run_on_clone_threads_and_give_the_threads_back(tmp_path, monkeypatch):
    run = DistillRun(_config(tmp_path, "rounds.clone_threads=2", "validation.objects=[]"))
    seen = []
    monkeypatch.setattr(DistillRun, "_clone_updates", lambda self, cfg, sums: seen.append(torch.get_num_threads()))
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        run.clone()
        assert seen == [2] and torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)

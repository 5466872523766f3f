"""SAC training from recipes (crossgrasp.training): the smoke recipe, resume, reproducibility, bad checkpoints, the
adapter trained beside SAC, periodic evaluation, the policy file, wandb offline logging."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from crossgrasp.adaptation.checkpoint import load_adapter
from crossgrasp.io import CheckpointError
from crossgrasp.training import Trainer, load_train_config
from crossgrasp.training.policy import load_policy, read_policy

ROOT = Path(__file__).resolve().parent.parent
SMOKE = ROOT / "recipes" / "train" / "smoke.yaml"
STORE = ROOT / "data" / "grasps"
ADAPTERS = ROOT / "checkpoints" / "adapters"
QUICK = ["demos.episodes=0", "collector.total_frames=32", "sac.init_random_frames=8", "objects_from_store=false",
         "objects=smoke", "eval.every_frames=0", f"adapter.init={ADAPTERS / 'allegro.pt'}", "hand=allegro"]  # fmt: skip


def _cfg(tmp_path, *overrides):
    return load_train_config(SMOKE, [f"checkpoint.out={tmp_path}", f"demos.store={STORE}", *overrides])


@pytest.mark.skipif(not (STORE / "shadow").exists(), reason="needs the committed Shadow grasps")
def test_smoke_recipe_trains_with_finite_losses_and_fills_both_buffers(tmp_path):
    trainer = Trainer(_cfg(tmp_path))
    result = trainer.run()
    assert result["frames"] == 48 and result["updates"] == 24
    for k in ("loss_actor", "loss_qvalue", "loss_alpha", "loss_reach"):  # the reaching head's loss (not bootstrapped)
        assert torch.isfinite(torch.tensor(result[k])), k
    assert len(trainer.replay.env) == 48 and len(trainer.replay.demo) > 0
    assert (tmp_path / "checkpoint.pt").exists() and [p.name for p in tmp_path.glob("replay-*/sizes.txt")] == [
        "sizes.txt"
    ]  # one replay folder: the checkpoint's
    batch = trainer.replay.sample(16)
    assert batch["ibs"].shape == (16, 64, 13) and batch["action"].shape == (16, 37)
    # behaviour cloning ran on the demos before SAC, and moved the actor toward them
    import json

    bc = json.loads((tmp_path / "bc.json").read_text())
    assert result["bc_updates"] == bc["updates"] == 30 and bc["bc_loss_last"] < bc["bc_loss_first"]
    # a second run seeds its demo buffer from the first run's saved replay instead of recording again
    (saved,) = tmp_path.glob("replay-*")
    reuse = [f"demos.from_replay={saved}", "collector.total_frames=16", "sac.bc_updates=0", "eval.every_frames=0"]
    second = Trainer(_cfg(tmp_path / "second", *reuse, "sac.bc_weight=2.0"))
    assert "loss_bc" in second.run()
    # cloning beside SAC (sac.bc_weight) keeps pulling the actor toward the demos while SAC updates it
    torch.manual_seed(1)
    probe = second._bc_batch()
    with torch.no_grad():
        before = float(second._bc_loss(probe))
    for _ in range(40):
        figures = second.update()
    with torch.no_grad():
        after = float(second._bc_loss(probe))
    assert torch.isfinite(torch.tensor(figures["loss_bc"])) and after < 0.8 * before, (before, after)
    # the cloning optimiser is in the checkpoint: a resumed cloning continues its Adam
    state = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    assert state["bc_optim"] is not None and second.bc_optim is None
    resumed = Trainer(_cfg(tmp_path, "sac.bc_updates=40"))
    resumed.load()
    assert resumed.bc_optim is not None and resumed.counters["bc_updates"] == 30
    n = len(trainer.replay.demo)
    assert len(second.replay.demo) == n
    assert torch.equal(second.replay.demo.storage[:n]["action"], trainer.replay.demo.storage[:n]["action"])
    stats = json.loads((tmp_path / "second" / "demos.json").read_text())
    assert stats["transitions"] == n and stats["from_replay"] == str(saved)
    with pytest.raises(ValueError, match=r"shape \(64, 13\).*makes \(32, 13\)"):  # other IBS settings: refused
        Trainer(_cfg(tmp_path / "third", *reuse, "observation.ibs_points=32")).run()
    with pytest.raises(ValueError, match="more than this buffer"):
        Trainer(_cfg(tmp_path / "fourth", *reuse, "replay.demo_capacity=4")).run()
    # sac.bc_scale_weight: the cloning also fits the policy's spread to its error (the untrained one is ~1)
    spread = Trainer(_cfg(tmp_path / "spread", *reuse, "sac.bc_updates=60", "sac.bc_scale_weight=1.0"))
    spread.seed_demos()
    probe = spread._bc_batch().exclude("action")
    with torch.no_grad():
        before = float(spread.actor(probe.clone())["scale"].mean())
    spread.pretrain_bc()
    with torch.no_grad():
        after = float(spread.actor(probe.clone())["scale"].mean())
    assert after < 0.7 * before, (before, after)
    # sac.critic_warmup: critic-only updates on the demos before the first frame; the actor waits
    warm = Trainer(
        _cfg(tmp_path / "warm", *reuse, "sac.critic_warmup=20", "collector.total_frames=0", "sac.terminal_share=0.25")
    )
    actor0, critic0 = _params(warm.actor).clone(), _params(warm.loss.qvalue_network_params).clone()
    warm.run()
    assert warm.counters["critic_warmup"] == 20 and warm.counters["updates"] == 0
    assert torch.equal(_params(warm.actor), actor0) and not torch.equal(
        _params(warm.loss.qvalue_network_params), critic0
    )
    assert json.loads((tmp_path / "warm" / "critic_warmup.json").read_text())["updates"] == 20
    # sac.terminal_share: a quarter of each SAC batch (warm-up's too) are the demos' terminal transitions
    assert len(warm.replay.terminal_indices("demo")) > 0
    batch = warm._sac_batch()
    assert len(batch) == warm.cfg.sac.batch_size
    assert int(batch["next", "terminated"].sum()) >= round(warm.cfg.sac.batch_size * 0.25)
    # sac.init_policy starts the actor from a policy file (a clone made before); another model's file is refused
    policy = tmp_path / "policy.pt"
    started = Trainer(_cfg(tmp_path / "fifth", *reuse, f"sac.init_policy={policy}"))
    saved_actor = torch.load(policy, weights_only=False)["actor"]
    for name, value in started.actor.state_dict().items():
        assert torch.equal(value, saved_actor[name]), name
    assert not torch.equal(Trainer(_cfg(tmp_path / "sixth", *reuse)).actor.state_dict()[name], saved_actor[name])
    with pytest.raises(CheckpointError, match="was trained with model"):
        Trainer(_cfg(tmp_path / "seventh", *reuse, f"sac.init_policy={policy}", "model.d_model=16"))


def test_a_run_killed_and_resumed_keeps_its_counters_and_transitions(tmp_path):
    first = Trainer(_cfg(tmp_path, *QUICK))
    first.run()
    stored = first.replay.env.storage[:32].clone()
    # a later process resumes from the checkpoint and trains on to 48 frames
    again = Trainer(_cfg(tmp_path, *QUICK, "collector.total_frames=48"))
    again.run(resume=True)
    assert again.counters["frames"] == 48 and again.counters["updates"] == 24
    assert len(again.replay.env) == 48
    assert again.counters["adapter_updates"] == again.cotrain.step == 12  # the adapter's training resumed too
    assert sorted(p.name for p in tmp_path.glob("replay-*")) == ["replay-0000000048"]  # the older one is gone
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
    other_hand = Trainer(_cfg(tmp_path, *QUICK[:-2], f"adapter.init={ADAPTERS / 'rutgers.pt'}", "hand=rutgers"))
    with pytest.raises(CheckpointError, match="hand 'allegro'"):
        other_hand.run(resume=True)
    with pytest.raises(CheckpointError, match=r"sac\.bootstrap_reach=False .*resume with sac\.bootstrap_reach=false"):
        Trainer(_cfg(tmp_path, *QUICK, "sac.bootstrap_reach=true")).run(resume=True)
    (tmp_path / "checkpoint.pt").write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="unreadable"):
        Trainer(_cfg(tmp_path, *QUICK)).run(resume=True)
    with pytest.raises(ValueError, match="unknown settings"):
        _cfg(tmp_path, "sac.batchsize=3")
    with pytest.raises(ValueError, match=r"section\.field=value"):
        _cfg(tmp_path, "nonsense")
    with pytest.raises(ValueError, match=r"bc_stop_share must be in \[0, 1\), got 1.5"):
        _cfg(tmp_path, "sac.bc_stop_share=1.5")
    with pytest.raises(ValueError, match=r"terminal_share must be in \[0, 1\), got 1.0"):
        _cfg(tmp_path, "sac.terminal_share=1.0")
    with pytest.raises(ValueError, match="must be >= 0, got -1, "):
        _cfg(tmp_path, "sac.bc_weight=-1")


def test_two_env_processes_collect_for_one_learner(tmp_path):
    cfg = _cfg(tmp_path, *QUICK, "collector.workers=2", "collector.total_frames=32")
    trainer = Trainer(cfg)
    result = trainer.run()
    assert result["frames"] == 32 and len(trainer.replay.env) == 32 and result["updates"] == 16
    assert torch.isfinite(torch.tensor(result["loss_qvalue"]))
    asynchronous = Trainer(_cfg(tmp_path / "async", *QUICK, "collector.sync=false"))  # one env process, async
    result = asynchronous.run()
    assert result["frames"] == 32 and len(asynchronous.replay.env) == 32 and result["adapter_updates"] == 8
    with pytest.raises(ValueError, match=r"multiple of collector\.workers"):
        _cfg(tmp_path, "collector.workers=3")


def _signal_self(learner_pid, through_factory, queue):
    import os
    import signal

    from crossgrasp.training import env as env_module

    if through_factory:
        queue.put(env_module.make_worker_env(learner_pid, None, None, 0))
    os.kill(os.getpid(), signal.SIGTERM)
    queue.put("alive")


def test_env_processes_leave_sigterm_to_the_learner(monkeypatch):
    """An env process built by make_worker_env survives a SIGTERM (the learner stops it after its checkpoint);
    the same process without it dies of the signal; in the learner's own process the factory changes nothing."""
    import multiprocessing
    import os
    import signal

    from crossgrasp.training import env as env_module

    monkeypatch.setattr(env_module, "make_train_env", lambda *args, **kwargs: "env")  # forked children see it too
    before = signal.getsignal(signal.SIGTERM)
    assert env_module.make_worker_env(os.getpid(), None, None, 0) == "env"
    assert signal.getsignal(signal.SIGTERM) is before
    ctx = multiprocessing.get_context("fork")
    for through_factory, exitcode, said in ((True, 0, ["env", "alive"]), (False, -signal.SIGTERM, [])):
        queue = ctx.Queue()
        proc = ctx.Process(target=_signal_self, args=(os.getpid(), through_factory, queue))
        proc.start()
        proc.join(30)
        assert proc.exitcode == exitcode
        got = []
        while len(got) < len(said):
            got.append(queue.get(timeout=5))
        assert got == said and queue.empty()


def test_sigterm_to_the_whole_process_group_checkpoints_instead_of_hanging(tmp_path):
    """`kill -- -PGID` (a scheduler's stop) reaches the async env worker too; the learner still finishes the batch
    in hand, checkpoints and exits 0: the stop flag is read before the next batch is asked for."""
    import os
    import signal
    import subprocess
    import sys
    import time

    overrides = [o for o in QUICK if not o.startswith("collector.total_frames")]
    cmd = [str(Path(sys.executable).parent / "crossgrasp"), "train", str(SMOKE), f"checkpoint.out={tmp_path}",
           f"demos.store={STORE}", *overrides, "collector.total_frames=100000", "collector.sync=false",
           "log.wandb=false"]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 240
        while not (tmp_path / "log" / "scalars" / "frames.csv").exists():  # collecting: a batch has been logged
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            assert time.monotonic() < deadline, "the run logged no batch in 240 s"
            time.sleep(0.5)
        os.killpg(proc.pid, signal.SIGTERM)
        rc = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert rc == 0, proc.stderr.read().decode()[-2000:]
    state = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    assert 0 < state["counters"]["frames"] < 100000


@pytest.mark.slow
@pytest.mark.xfail(
    reason="on the development machine (2 cores, sandboxed network) RayCollector's weight-sync rendezvous "
    "(torch.distributed TCPStore) times out after 60 s: torch.distributed.DistStoreError; ray 2.61.0, torchrl 0.15.0",
    strict=False,
)
def test_ray_collection_on_a_local_ray_instance(tmp_path):
    pytest.importorskip("ray")
    cfg = _cfg(
        tmp_path,
        *QUICK,
        "collector.workers=2",
        "collector.backend=ray",
        "collector.total_frames=32",
        "adapter.train=false",
    )
    trainer = Trainer(cfg)
    result = trainer.run()
    assert result["frames"] == 32 and len(trainer.replay.env) == 32
    assert torch.isfinite(torch.tensor(result["loss_qvalue"]))


def _params(module):
    return torch.cat([p.detach().flatten() for p in module.parameters()])


def test_the_adapter_trains_beside_sac_with_its_own_optimiser(tmp_path):
    trainer = Trainer(_cfg(tmp_path, *QUICK))
    before = _params(trainer.cotrain.adapter).clone()
    result = trainer.run()
    assert result["adapter_updates"] == 8  # 32 frames x 0.25
    assert torch.isfinite(torch.tensor(result["adapter_loss_point"]))
    after = _params(trainer.cotrain.adapter)
    assert not torch.equal(before, after)
    # no gradient exchange: no SAC optimiser holds an adapter parameter
    adapter_ids = {id(p) for p in trainer.cotrain.adapter.parameters()}
    for opt in trainer.optim.values():
        assert not adapter_ids & {id(p) for g in opt.param_groups for p in g["params"]}
    # the env acts through the trained adapter, and adapter.pt holds its weights
    assert trainer.env.transform[-2].adapter.adapter is trainer.cotrain.adapter
    assert torch.equal(_params(load_adapter(tmp_path / "adapter.pt", trainer.spec)), after)


def test_a_frozen_or_jacobian_adapter_is_not_trained_and_ray_refuses_training_it(tmp_path):
    frozen = Trainer(_cfg(tmp_path / "f", *QUICK, "adapter.train=false"))
    before = _params(frozen.cotrain.adapter).clone()
    assert frozen.run()["adapter_updates"] == 0 and torch.equal(_params(frozen.cotrain.adapter), before)
    jac = Trainer(_cfg(tmp_path / "j", *QUICK, "adapter.kind=jacobian"))
    assert jac.cotrain is None and jac.run()["frames"] == 32
    with pytest.raises(CheckpointError, match=r"adapter\.kind"):  # the learned run's checkpoint does not fit
        Trainer(_cfg(tmp_path / "f", *QUICK, "adapter.kind=jacobian")).run(resume=True)
    with pytest.raises(ValueError, match="ray cannot train the adapter"):
        _cfg(tmp_path, "collector.backend=ray")


def test_periodic_evaluation_and_the_policy_file(tmp_path):
    import json

    from PIL import Image

    overrides = [*QUICK, "eval.every_frames=16", "eval.objects=smoke", "eval.poses=[0, 7]", "eval.max_steps=6"]
    trainer = Trainer(_cfg(tmp_path, *overrides))
    trainer.run()
    history = json.loads((tmp_path / "eval.json").read_text())["history"]
    assert [h["frames"] for h in history] == [16, 32]
    # each evaluation keeps the policy it measured
    assert [h["policy"] for h in history] == [f"policies/{n:010d}/policy.pt" for n in (16, 32)]
    assert read_policy(tmp_path / history[0]["policy"])["meta"]["last_eval"]["frames"] == 16
    assert load_adapter(tmp_path / "policies" / f"{16:010d}" / "adapter.pt", trainer.spec) is not None
    from crossgrasp.viz.curves import plot_learning_curve, read_scalar

    assert Image.open(plot_learning_curve(tmp_path, tmp_path / "curve.png")).format == "PNG"
    from crossgrasp.cli import main as cli

    (tmp_path / "empty").mkdir()  # a run without evaluations is named, not plotted
    assert cli(["plot-run", str(tmp_path), str(tmp_path / "empty"), "--out", str(tmp_path / "runs.png")]) == 0
    assert Image.open(tmp_path / "runs.png").format == "PNG"
    assert cli(["plot-run", str(tmp_path), str(tmp_path / "empty")]) == 2  # comparing needs --out
    assert cli(["plot-run", str(tmp_path), str(tmp_path / "empty"), "--out", "x.png", "--labels", "one"]) == 2
    assert cli(["plot-run", str(tmp_path / "missing")]) == 2
    assert read_scalar(tmp_path, "frames")[1].tolist() == [16.0, 32.0]
    assert all(h["episodes"] == 2 and h["mean_steps"] == 6 for h in history)  # 1 object x 2 poses, capped at 6
    # the policy file rebuilds the same deterministic actor, here and for another hand
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    obs = trainer.eval_env.reset()  # (the collector closed the training env)
    actor = load_policy(tmp_path / "policy.pt", "allegro", example=obs)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        assert torch.allclose(actor(obs.clone())["action"], trainer.actor(obs.clone())["action"])
    (tmp_path / "broken.pt").write_bytes(b"nope")
    with pytest.raises(CheckpointError, match="unreadable, not a policy file"):
        load_policy(tmp_path / "broken.pt", "allegro")
    # the file on its own drives a hand through its adapter on fixed test poses, with a GIF of one episode
    from crossgrasp.training.evaluate import evaluate_policy_file

    res = evaluate_policy_file(
        str(tmp_path / "policy.pt"), "allegro", adapter=str(ADAPTERS / "allegro.pt"), objects="smoke",
        object_limit=2, poses=[3], max_steps=5, gif=str(tmp_path / "ep.gif"), episodes_of=[1],
    )  # fmt: skip
    assert res["episodes"] == 1 and res["records"][0]["pose"] == 3 and res["records"][0]["steps"] == 5
    assert res["records"][0]["object"] == "cube_50mm" and res["trained_on"] == "allegro"
    assert Image.open(tmp_path / "ep.gif").n_frames >= 3  # 5 steps, every second one, then the last held


def _child_output(module, queue, inputs, done):
    with torch.no_grad():
        queue.put(module(*inputs).tolist())  # builds this process's cache of the folded inference weights
        done.wait()  # the parent changes the weights in place meanwhile
        queue.put(module(*inputs).tolist())  # plain lists: a tensor's storage would die with this process


def test_env_processes_see_the_adapter_updates_through_shared_memory(tmp_path):
    import torch.multiprocessing as mp

    from crossgrasp.hands import load_hand
    from crossgrasp.training.adapter import CoTrainedAdapter
    from crossgrasp.training.config import AdapterSettings

    spec = load_hand("allegro")
    cot = CoTrainedAdapter(spec, AdapterSettings(init=str(ADAPTERS / "allegro.pt"), train=False), seed=0)
    module = cot.module(shared=True)
    q = torch.tensor(spec.rest_pose, dtype=torch.float32)[None]
    inputs = (q, cot.kin.key_points(q), torch.full((1, spec.num_fingers, 2, 3), 0.002))
    with torch.no_grad():
        old = module(*inputs).clone()
    ctx = mp.get_context("spawn")
    queue, done = ctx.Queue(), ctx.Event()
    child = ctx.Process(target=_child_output, args=(module, queue, inputs, done))
    child.start()
    try:
        assert torch.allclose(torch.tensor(queue.get(timeout=120)), old, atol=1e-6)
        with torch.no_grad():  # what an adapter update does: in place, then the generation
            for p in cot.adapter.parameters():
                p.mul_(0.5)
            cot.generation += 1
            mine = module(*inputs)
        done.set()
        theirs = torch.tensor(queue.get(timeout=60))
    finally:
        child.join(timeout=60)
        if child.is_alive():
            child.kill()
    assert not torch.allclose(mine, old)
    assert torch.allclose(theirs, mine, atol=1e-6)


def test_the_cpu_and_paper_recipes_state_their_scales():
    paper = load_train_config(ROOT / "recipes" / "train" / "paper.yaml")
    assert (paper.observation.ibs_v, paper.observation.ibs_points) == (20, 4096)
    assert paper.collector.total_frames * paper.sac.updates_per_frame == 800_000
    assert (paper.replay.env_capacity, paper.replay.demo_capacity, paper.replay.memmap) == (100_000, 50_000, True)
    # the predecessor's SAC: no cloning, no warm-up, its temperature and entropy target, reaching not bootstrapped
    s = paper.sac
    assert (s.bc_updates, s.bc_weight, s.bc_scale_weight, s.critic_warmup, s.init_policy) == (0, 0.0, 0.0, 0, None)
    assert (s.alpha_init, s.target_entropy_per_dim, s.bootstrap_reach, s.terminal_share) == (1.0, -1.0, False, 0.0)
    cpu = load_train_config(ROOT / "recipes" / "train" / "cpu.yaml")
    assert cpu.adapter.trained and cpu.eval.every_frames > 0 and cpu.demos.episodes > 0
    # its stated budget: ~53 KiB per transition at 512 IBS points, both buffers in RAM well under this machine's 24 GiB
    assert cpu.observation.ibs_points == 512
    assert (cpu.replay.env_capacity + cpu.replay.demo_capacity) * 53 * 1024 < 6 * 2**30


def test_a_stop_file_ends_the_run_after_a_checkpoint_and_resume_goes_on(tmp_path):
    tmp_path.mkdir(exist_ok=True)
    (tmp_path / "STOP").touch()
    first = Trainer(_cfg(tmp_path, *QUICK))
    assert first.run()["frames"] == 16  # one batch of 16, then the checkpoint
    # a kill after the next replay folder is written but before its checkpoint: the checkpoint's own folder remains
    (tmp_path / "replay-0000000999").mkdir()
    assert not (tmp_path / "STOP").exists()
    again = Trainer(_cfg(tmp_path, *QUICK))
    assert again.run(resume=True)["frames"] == 32 and len(again.replay.env) == 32


def test_seeded_episodes_give_the_same_records_alone_as_after_others():
    """With `episode_seed` an episode does not depend on the episodes run before it in the same env (the GraspEnv's,
    torch's and the IBS resampling's streams restart per episode): the hand's targets step by step are the same
    alone and after another episode; without it they are not."""
    import numpy as np

    from crossgrasp.adaptation.checkpoint import load_adapter as load
    from crossgrasp.hands import load_hand
    from crossgrasp.objects import load_object_set
    from crossgrasp.training.config import ObservationSettings
    from crossgrasp.training.env import make_grasp_env
    from crossgrasp.training.evaluate import evaluate_policy

    policy = ROOT / "checkpoints" / "policy" / "shadow_cpu" / "policy.pt"
    spec = load_hand("allegro")
    obs = ObservationSettings(**read_policy(policy)["observation"])

    def targets(episodes, episode_seed):
        env = make_grasp_env(spec, obs, load_object_set("smoke"), 3, adapter=load(ADAPTERS / "allegro.pt", spec),
                             split="test", max_steps=4)  # fmt: skip
        try:
            actor = load_policy(policy, spec, example=env.reset())
            res = evaluate_policy(actor, env, episodes, episode_seed=episode_seed,
                                  frames=lambda w: np.concatenate([w.base_target[0], w.q_target]))  # fmt: skip
        finally:
            env.close()
        return np.stack(res["records"][-1]["frames"])

    assert np.array_equal(targets([3, 31], 5), targets([31], 5))
    assert not np.allclose(targets([3, 31], None), targets([31], None))


def test_eval_policy_in_resumed_chunks_gives_the_whole(tmp_path):
    """benchmarks/eval_policy.py: seeded, one object per chunk, stopped after a chunk and resumed, gives the
    records of the whole run; a chunked run without a seed, or a resume with other settings, is refused."""
    import json
    import subprocess
    import sys

    script = [sys.executable, str(ROOT / "benchmarks" / "eval_policy.py"), "--hands", "allegro", "--poses", "0",
              "--max-steps", "3", "--workers", "1", "--episode-seed", "4"]  # fmt: skip

    def run(*extra):
        return subprocess.run([*script, *extra], cwd=ROOT, capture_output=True, text=True, timeout=300)

    whole, part = tmp_path / "whole.json", tmp_path / "part.json"
    assert run("--objects", "2", "--out", str(whole)).returncode == 0
    assert run("--objects", "2", "--chunk", "1", "--out", str(part)).returncode == 0
    data = json.loads(part.read_text())
    assert sorted(data["chunks"]["allegro"]) == ["0-1", "1-2"]
    assert data["args"]["policy"] == "checkpoints/policy/shadow_cpu/policy.pt"  # resumable from another clone
    del data["chunks"]["allegro"]["1-2"]  # as if stopped after the first chunk
    data["results"] = []
    part.write_text(json.dumps(data))
    resumed = run("--objects", "2", "--chunk", "1", "--resume", "--out", str(part))
    assert resumed.returncode == 0 and "objects 0-1" not in resumed.stdout and "objects 1-2" in resumed.stdout
    a, b = (json.loads(p.read_text())["results"][0] for p in (whole, part))
    assert a["episodes"] == b["episodes"] == 2 and a["records"] == b["records"]
    # --report runs nothing: it tables the finished chunks of --out (a hand with a chunk missing shows what it has)
    part.write_text(json.dumps(data))  # the first chunk only, as before the resume
    png = tmp_path / "grid.png"
    shown = run("--objects", "2", "--chunk", "1", "--report", "--out", str(part), "--plot", str(png))
    assert shown.returncode == 0 and "objects 1-2" not in shown.stdout, shown.stderr
    assert "| allegro | checkpoints/adapters/allegro.pt | 1 of 2 |" in shown.stdout and png.exists()
    assert "allegro by start elevation: 30 deg " in shown.stdout and "% of 1" in shown.stdout  # pose 0: 30 deg
    assert "allegro by start azimuth: 0 deg " in shown.stdout  # and azimuth 0
    missing = run("--objects", "2", "--report", "--out", str(tmp_path / "none.json"))
    assert missing.returncode == 2 and "does not exist" in missing.stderr
    refused = run("--objects", "3", "--chunk", "1", "--resume", "--out", str(part))
    assert refused.returncode != 0 and "was made with" in refused.stderr
    assert data["chunks"]["allegro"]["0-1"]["eval_code"] and "evaluated at: " in shown.stdout
    assert data["chunks"]["allegro"]["0-1"]["eval_seconds"] > 0 and "s per episode in one worker" in shown.stdout
    data["chunks"]["allegro"]["0-1"]["adapter_sha256"] = "0" * 64  # as if the adapter were retrained since
    part.write_text(json.dumps(data))
    other = run("--objects", "2", "--chunk", "1", "--resume", "--out", str(part))
    assert other.returncode != 0 and "measured another policy or adapter" in other.stderr
    unseeded = subprocess.run([*script[:-2], "--objects", "2", "--chunk", "1"], capture_output=True, text=True)
    assert unseeded.returncode == 2 and "--chunk needs --episode-seed" in unseeded.stderr


def test_success_grid_counts_each_hands_episodes_per_object(tmp_path):
    """The per-object heat map's numbers: successes and episodes per (object, hand), objects in first-seen order, an
    object a hand has not run counted as 0 episodes (drawn grey); no records at all is refused."""
    from PIL import Image

    from crossgrasp.viz.curves import plot_success_by_object, success_grid

    def rec(obj, ok):
        return {"object": obj, "success": ok}

    records = {"shadow": [rec("mug", True), rec("mug", False), rec("can", True)], "mano": [rec("can", False)]}
    objects, hands, wins, runs = success_grid(records)
    assert objects == ["mug", "can"] and hands == ["shadow", "mano"]
    assert wins.tolist() == [[1, 0], [1, 0]] and runs.tolist() == [[2, 0], [1, 1]]
    assert Image.open(plot_success_by_object(records, tmp_path / "grid.png")).format == "PNG"
    with pytest.raises(ValueError, match="no evaluation records"):
        plot_success_by_object({"shadow": []}, tmp_path / "empty.png")


def test_success_interval_is_wilsons():
    """Wilson's 95 % interval: the textbook values for 0 / 10 and 5 / 10, narrower with more episodes, clipped to
    [0, 1], bad counts refused."""
    from crossgrasp.training.evaluate import success_interval

    assert success_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert success_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    lo, hi = success_interval(50, 100)
    assert 0.2366 < lo < 0.5 < hi < 0.7634
    assert success_interval(10, 10)[1] == 1.0
    with pytest.raises(ValueError, match="successes <= episodes"):
        success_interval(3, 2)

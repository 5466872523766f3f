"""SAC training from recipes (crossgrasp.training): the smoke recipe, resume, reproducibility, bad checkpoints, the
adapter trained beside SAC, periodic evaluation, the policy file, wandb offline logging."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest
import torch

from crossgrasp.adaptation.checkpoint import load_adapter
from crossgrasp.io import CheckpointError
from crossgrasp.training import build_run, load_train_config, train
from crossgrasp.training.loop import sac_update
from crossgrasp.training.policy import load_policy, read_policy
from crossgrasp.training.pretrain import clone_actor, seed_demos

ROOT = Path(__file__).resolve().parent.parent
SMOKE = ROOT / "recipes" / "train" / "smoke.yaml"
STORE = ROOT / "data" / "grasps"
ADAPTERS = ROOT / "checkpoints" / "adapters"
SMOKE_951087F = Path(__file__).parent / "fixtures" / "smoke_run_951087f_avx2.json"  # the old Trainer's smoke run (AVX2)
QUICK = ["demos.episodes=0", "collector.total_frames=32", "sac.init_random_frames=8", "objects_from_store=false",
         "objects=smoke", "eval.every_frames=0", f"adapter.init={ADAPTERS / 'allegro.pt'}", "hand=allegro"]  # fmt: skip


def _cfg(tmp_path, *overrides):
    return load_train_config(SMOKE, [f"checkpoint.out={tmp_path}", f"demos.store={STORE}", *overrides])


def _bc_loss(run, batch) -> float:
    with torch.no_grad():
        return float(run.bc_loss(batch)["loss_bc"])


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    """One run of the smoke recipe with the committed grasps (~30 s), shared by the tests that read it: the
    `TrainingRun`, what `train` returned, and its folder. It runs the legacy lift test (``sim.lift_procedure``), as
    the run of tests/fixtures/smoke_run_951087f_avx2.json did."""
    if not (STORE / "shadow").exists():
        pytest.skip("needs the committed Shadow grasps")
    out = tmp_path_factory.mktemp("smoke")
    run = build_run(_cfg(out, "sim.lift_procedure=legacy"))
    return run, train(run), out


@pytest.mark.skipif(not (STORE / "shadow").exists(), reason="needs the committed Shadow grasps")
def test_smoke_recipe_trains_with_finite_losses_and_fills_both_buffers(smoke_run):
    first, result, tmp_path = smoke_run
    assert result["frames"] == 48 and result["updates"] == 24 and result["stopped"] is False
    for k in ("loss_actor", "loss_qvalue", "loss_alpha", "loss_reach"):  # the reaching head's loss (not bootstrapped)
        assert torch.isfinite(torch.tensor(result[k])), k
    assert len(first.replay.env) == 48 and len(first.replay.demo) > 0
    assert (tmp_path / "checkpoint.pt").exists() and [p.name for p in tmp_path.glob("replay-*/sizes.txt")] == [
        "sizes.txt"
    ]  # one replay folder: the checkpoint's
    batch = first.replay.sample(16)
    assert batch["ibs"].shape == (16, 64, 13) and batch["action"].shape == (16, 37)
    # behaviour cloning ran on the demos before SAC, and moved the actor toward them
    bc = json.loads((tmp_path / "bc.json").read_text())
    assert result["bc_updates"] == bc["updates"] == 30 and bc["bc_loss_last"] < bc["bc_loss_first"]
    # a second run seeds its demo buffer from the first run's saved replay instead of recording again
    (saved,) = tmp_path.glob("replay-*")
    reuse = [f"demos.from_replay={saved}", "collector.total_frames=16", "sac.bc_updates=0", "eval.every_frames=0"]
    second = build_run(_cfg(tmp_path / "second", *reuse, "sac.bc_weight=2.0"))
    assert "loss_bc" in train(second)
    # cloning beside SAC (sac.bc_weight) keeps pulling the actor toward the demos while SAC updates it
    torch.manual_seed(1)
    probe = second.replay.sample_demos(second.config.sac.bc_batch_size)
    before = _bc_loss(second, probe)
    for _ in range(40):
        figures = sac_update(second)
    after = _bc_loss(second, probe)
    assert torch.isfinite(torch.tensor(figures["loss_bc"])) and after < 0.8 * before, (before, after)
    # the cloning optimiser is in the checkpoint: a resumed cloning continues its Adam (cloning beside SAC does not
    # step it: SAC's actor optimiser takes the cloning term's gradient)
    state = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    assert state["optim"]["bc"]["state"] and not second.optim["bc"].state
    resumed = build_run(_cfg(tmp_path, "sac.bc_updates=40"))
    resumed.state.load(resumed)
    adam = resumed.optim["bc"].state
    assert adam and all(int(s["step"]) == 30 for s in adam.values()) and resumed.state.counters["bc_updates"] == 30
    n = len(first.replay.demo)
    assert len(second.replay.demo) == n
    assert torch.equal(second.replay.demo.storage[:n]["action"], first.replay.demo.storage[:n]["action"])
    stats = json.loads((tmp_path / "second" / "demos.json").read_text())
    assert stats["transitions"] == n and stats["from_replay"] == str(saved)
    with pytest.raises(ValueError, match=r"shape \(64, 13\).*makes \(32, 13\)"):  # other IBS settings: refused
        train(build_run(_cfg(tmp_path / "third", *reuse, "observation.ibs.num_points=32")))
    with pytest.raises(ValueError, match="more than this buffer"):
        train(build_run(_cfg(tmp_path / "fourth", *reuse, "replay.demo_capacity=4")))
    # sac.bc_scale_weight: the cloning also fits the policy's spread to its error (the untrained one is ~1)
    spread = build_run(_cfg(tmp_path / "spread", *reuse, "sac.bc_updates=60", "sac.bc_scale_weight=1.0"))
    seed_demos(spread)
    probe = spread.replay.sample_demos(spread.config.sac.bc_batch_size).exclude("action")
    with torch.no_grad():
        before = float(spread.actor(probe.clone())["scale"].mean())
    clone_actor(spread)
    with torch.no_grad():
        after = float(spread.actor(probe.clone())["scale"].mean())
    assert after < 0.7 * before, (before, after)
    # sac.critic_warmup: critic-only updates on the demos before the first frame; the actor waits. (A warm-up-only
    # run, collector.total_frames=0, is out of the setting's range (>= 1) now: replaced past the check.)
    warm_cfg = _cfg(tmp_path / "warm", *reuse, "sac.critic_warmup=20", "sac.terminal_share=0.25")
    warm_cfg = dataclasses.replace(warm_cfg, collector=dataclasses.replace(warm_cfg.collector, total_frames=0))
    warm = build_run(warm_cfg)
    actor0, critic0 = _params(warm.actor).clone(), _params(warm.loss.qvalue_network_params).clone()
    assert train(warm)["stopped"] is False
    assert warm.state.counters["critic_warmup"] == 20 and warm.state.counters["updates"] == 0
    assert torch.equal(_params(warm.actor), actor0) and not torch.equal(
        _params(warm.loss.qvalue_network_params), critic0
    )
    assert json.loads((tmp_path / "warm" / "critic_warmup.json").read_text())["updates"] == 20
    # sac.terminal_share: a quarter of each SAC batch (warm-up's too) are the demos' terminal transitions
    assert len(warm.replay.demo.sampler.members(warm.replay.demo.storage)) > 0
    batch = warm.replay.sample(warm.config.sac.batch_size)
    assert len(batch) == warm.config.sac.batch_size
    assert int(batch["next", "terminated"].sum()) >= round(warm.config.sac.batch_size * 0.25)
    # sac.init_policy starts the actor from a policy file (a clone made before); another model's file is refused
    policy = tmp_path / "policy.pt"
    started = build_run(_cfg(tmp_path / "fifth", *reuse, f"sac.init_policy={policy}"))
    saved_actor = torch.load(policy, weights_only=False)["actor"]
    for name, value in started.actor.state_dict().items():
        assert torch.equal(value, saved_actor[name]), name
    assert not torch.equal(build_run(_cfg(tmp_path / "sixth", *reuse)).actor.state_dict()[name], saved_actor[name])
    with pytest.raises(CheckpointError, match="was trained with model"):
        build_run(_cfg(tmp_path / "seventh", *reuse, f"sac.init_policy={policy}", "model.d_model=16"))


def _scalars(path: Path) -> list[tuple[int, float]]:
    """A CSVLogger scalar file: (step, value) rows."""
    rows = [line.split(",") for line in path.read_text().splitlines() if line.strip()]
    return [(int(step), float(value)) for step, value in rows]


@pytest.mark.skipif(not (STORE / "shadow").exists(), reason="needs the committed Shadow grasps")
def test_the_smoke_recipes_seeded_run_gives_the_same_losses_as_before_the_redesign(smoke_run):
    """Every scalar the smoke run logs (but its wall-clock seconds), its cloning figures and its evaluations equal
    those of the old `Trainer` at commit 951087f (tests/fixtures/smoke_run_951087f_avx2.json, AVX2 kernels as conftest pins): the builders draw from the
    seeded RNGs in the old order, the samplers draw the old batches."""
    _, _, out = smoke_run
    fixture = json.loads(SMOKE_951087F.read_text())
    logged = {p.stem: _scalars(p) for p in (out / "log" / "scalars").glob("*.csv") if p.stem != "train_seconds"}
    new = {"demo_episodes", "demos_done"}  # counters of the blockwise recording, logged since the redesign
    assert sorted(set(logged) - new) == sorted(fixture["scalars"])
    for name, rows in logged.items():
        if name in new:
            continue
        want = [(int(step), value) for step, value in fixture["scalars"][name]]
        assert [s for s, _ in rows] == [s for s, _ in want], name
        got = [v for _, v in rows]
        assert got == pytest.approx([v for _, v in want], rel=1e-6, abs=1e-12, nan_ok=True), (name, got)
    bc = json.loads((out / "bc.json").read_text())
    assert bc == pytest.approx(fixture["bc"], rel=1e-6)
    history = json.loads((out / "eval.json").read_text())["history"]
    assert [{k: h[k] for k in fixture["eval"][0]} for h in history] == fixture["eval"]
    assert math.isnan(logged["eval_mean_q1"][0][1])  # no success: NaN, as before


def test_a_run_killed_and_resumed_keeps_its_counters_and_transitions(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"holds no run to resume .*start it without --resume"):
        train(build_run(_cfg(tmp_path, *QUICK)), resume=True)  # nothing there yet: refused, not a silent fresh start
    first = build_run(_cfg(tmp_path, *QUICK))
    train(first)
    stored = first.replay.env.storage[:32].clone()
    # a later process resumes from the checkpoint and trains on to 48 frames
    again = build_run(_cfg(tmp_path, *QUICK, "collector.total_frames=48"))
    train(again, resume=True)
    assert again.state.counters["frames"] == 48 and again.state.counters["updates"] == 24
    assert len(again.replay.env) == 48
    assert again.state.counters["adapter_updates"] == again.cotrain.step == 12  # the adapter's training resumed too
    assert sorted(p.name for p in tmp_path.glob("replay-*")) == ["replay-0000000048"]  # the older one is gone
    assert torch.equal(again.replay.env.storage[:32]["action"], stored["action"])  # no transition lost
    # resuming a finished run does nothing
    done = build_run(_cfg(tmp_path, *QUICK, "collector.total_frames=48"))
    assert train(done, resume=True)["frames"] == 48


def test_a_run_folder_holding_a_run_is_refused_without_resume(tmp_path):
    """Starting into a run folder that holds a checkpoint, without --resume, would overwrite it: refused, naming
    --resume and a fresh folder, before anything is written."""
    train(build_run(_cfg(tmp_path, *QUICK, "collector.total_frames=16")))
    before = (tmp_path / "checkpoint.pt").read_bytes()
    with pytest.raises(FileExistsError, match=r"already holds a run .*--resume.*checkpoint\.out="):
        train(build_run(_cfg(tmp_path, *QUICK, "collector.total_frames=16")))
    assert (tmp_path / "checkpoint.pt").read_bytes() == before


def test_a_seeded_run_is_reproducible(tmp_path):
    a = train(build_run(_cfg(tmp_path / "a", *QUICK)))
    b = train(build_run(_cfg(tmp_path / "b", *QUICK)))
    assert a["loss_qvalue"] == pytest.approx(b["loss_qvalue"], rel=1e-5)
    assert a["loss_actor"] == pytest.approx(b["loss_actor"], rel=1e-5)


def test_bad_checkpoints_and_recipes_are_refused(tmp_path):
    train(build_run(_cfg(tmp_path, *QUICK)))
    other_hand = build_run(_cfg(tmp_path, *QUICK[:-2], f"adapter.init={ADAPTERS / 'rutgers.pt'}", "hand=rutgers"))
    with pytest.raises(CheckpointError, match="hand 'allegro'"):
        train(other_hand, resume=True)
    with pytest.raises(
        CheckpointError,
        match=r"sac\.bootstrap_reach=False, this recipe has True .*resume with the same sac\.bootstrap_reach",
    ):
        train(build_run(_cfg(tmp_path, *QUICK, "sac.bootstrap_reach=true")), resume=True)
    # a replay folder whose files were damaged after the checkpoint named it: refused, naming the checksum
    (saved,) = tmp_path.glob("replay-*")
    (memmap,) = (saved / "env" / "storage").glob("action.memmap")
    data = bytearray(memmap.read_bytes())
    data[5] ^= 0xFF  # in the first stored row (the file is the buffer's capacity long; only stored rows count)
    memmap.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match=r"env buffer's content differs from what was saved \(checksum\)"):
        train(build_run(_cfg(tmp_path, *QUICK)), resume=True)
    (tmp_path / "checkpoint.pt").write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="unreadable"):
        train(build_run(_cfg(tmp_path, *QUICK)), resume=True)
    with pytest.raises(ValueError, match=r"unknown key 'sac\.batchsize'"):
        _cfg(tmp_path, "sac.batchsize=3")
    with pytest.raises(ValueError, match=r"not of the form key=value"):
        _cfg(tmp_path, "nonsense")
    with pytest.raises(ValueError, match=r"bc_stop_share: 1.5 is out of range: valid values are >= 0 and < 1"):
        _cfg(tmp_path, "sac.bc_stop_share=1.5")
    with pytest.raises(ValueError, match=r"terminal_share: 1 is out of range: valid values are >= 0 and < 1"):
        _cfg(tmp_path, "sac.terminal_share=1.0")
    with pytest.raises(ValueError, match="bc_weight: -1 is out of range: valid values are >= 0"):
        _cfg(tmp_path, "sac.bc_weight=-1")


def test_two_env_processes_collect_for_one_learner(tmp_path):
    cfg = _cfg(tmp_path, *QUICK, "collector.workers=2", "collector.total_frames=32")
    run = build_run(cfg)
    result = train(run)
    assert result["frames"] == 32 and len(run.replay.env) == 32 and result["updates"] == 16
    assert torch.isfinite(torch.tensor(result["loss_qvalue"]))
    asynchronous = build_run(_cfg(tmp_path / "async", *QUICK, "collector.sync=false"))  # one env process, async
    result = train(asynchronous)
    assert result["frames"] == 32 and len(asynchronous.replay.env) == 32 and result["adapter_updates"] == 8
    with pytest.raises(ValueError, match=r"multiple of collector\.workers"):
        _cfg(tmp_path, "collector.workers=3")


def _signal_self(learner_pid, through_factory, queue):
    import os
    import signal

    from crossgrasp.training import env as env_module

    # a fresh env process starts with the default SIGTERM action (a forked test worker may have inherited another
    # library's handler, e.g. ray's, imported by tests collected in the same worker)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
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
    in hand, checkpoints and exits 3 (stopped early), saying how to resume: the stop flag is read before the next
    batch is asked for."""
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
    err = proc.stderr.read().decode()
    assert rc == 3, err[-2000:]  # stopped early: checkpointed, resumable
    assert "stopped at" in err and "--resume" in err
    state = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    assert 0 < state["counters"]["frames"] < 100000


def _params(module):
    return torch.cat([p.detach().flatten() for p in module.parameters()])


def test_the_adapter_trains_beside_sac_with_its_own_optimiser(tmp_path):
    run = build_run(_cfg(tmp_path, *QUICK))
    before = _params(run.cotrain.adapter).clone()
    result = train(run)
    assert result["adapter_updates"] == 8  # 32 frames x 0.25
    assert torch.isfinite(torch.tensor(result["adapter_loss_point"]))
    after = _params(run.cotrain.adapter)
    assert not torch.equal(before, after)
    # no gradient exchange: no SAC optimiser holds an adapter parameter
    adapter_ids = {id(p) for p in run.cotrain.adapter.parameters()}
    for opt in run.optim.values():
        assert not adapter_ids & {id(p) for g in opt.param_groups for p in g["params"]}
    # the env acts through the trained adapter, and adapter.pt holds its weights
    assert run.env.transform[-2].adapter.adapter is run.cotrain.adapter
    assert torch.equal(_params(load_adapter(tmp_path / "adapter.pt", run.spec)), after)


def test_a_frozen_or_jacobian_adapter_is_not_trained_and_ray_refuses_training_it(tmp_path):
    frozen = build_run(_cfg(tmp_path / "f", *QUICK, "adapter.train=false"))
    before = _params(frozen.cotrain.adapter).clone()
    assert train(frozen)["adapter_updates"] == 0 and torch.equal(_params(frozen.cotrain.adapter), before)
    jac = build_run(_cfg(tmp_path / "j", *QUICK, "adapter.kind=jacobian"))
    assert jac.cotrain is None and train(jac)["frames"] == 32
    with pytest.raises(CheckpointError, match=r"adapter\.kind"):  # the learned run's checkpoint does not fit
        train(build_run(_cfg(tmp_path / "f", *QUICK, "adapter.kind=jacobian")), resume=True)
    with pytest.raises(ValueError, match="ray cannot train the adapter"):
        _cfg(tmp_path, "collector.backend=ray")


def test_demonstrations_recorded_at_the_measured_joints_are_refused_beside_a_target_observation(tmp_path):
    with pytest.raises(ValueError, match="demos: the interpolated demonstrations observe and label at the measured"):
        _cfg(tmp_path, "observation.key_points_at=target", "demos.episodes=4")
    assert (
        _cfg(tmp_path, "observation.adapter_joints=target", "demos.episodes=0").observation.adapter_joints == "target"
    )


def test_periodic_evaluation_and_the_policy_file(tmp_path):
    from PIL import Image

    overrides = [*QUICK, "eval.every_frames=16", "eval.objects=smoke", "eval.poses=[0, 7]", "eval.max_steps=6"]
    run = build_run(_cfg(tmp_path, *overrides))
    train(run)
    history = json.loads((tmp_path / "eval.json").read_text())["history"]
    assert [h["frames"] for h in history] == [16, 32]
    # each evaluation keeps the policy it measured
    assert [h["policy"] for h in history] == [f"policies/{n:010d}/policy.pt" for n in (16, 32)]
    assert read_policy(tmp_path / history[0]["policy"])["meta"]["last_eval"]["frames"] == 16
    assert load_adapter(tmp_path / "policies" / f"{16:010d}" / "adapter.pt", run.spec) is not None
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

    obs = run.eval_env.reset()  # (the collector closed the training env)
    actor = load_policy(tmp_path / "policy.pt", "allegro", example=obs)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        assert torch.allclose(actor(obs.clone())["action"], run.actor(obs.clone())["action"])
    (tmp_path / "broken.pt").write_bytes(b"nope")
    with pytest.raises(CheckpointError, match="unreadable, not a policy file"):
        load_policy(tmp_path / "broken.pt", "allegro")
    # the file on its own drives a hand through its adapter on fixed test poses, with a GIF of one episode
    from crossgrasp.eval.episodes import evaluate_policy_file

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
    assert (paper.observation.ibs.v, paper.observation.ibs.num_points) == (20, 4096)
    assert paper.collector.total_frames * paper.sac.updates_per_frame == 800_000
    assert (paper.replay.env_capacity, paper.replay.demo_capacity, paper.replay.memmap) == (100_000, 50_000, True)
    # the predecessor's SAC: no cloning, no warm-up, its temperature and entropy target, reaching not bootstrapped
    s = paper.sac
    assert (s.bc_updates, s.bc_weight, s.bc_scale_weight, s.critic_warmup, s.init_policy) == (0, 0.0, 0.0, 0, None)
    assert (s.alpha_init, s.target_entropy_per_dim, s.bootstrap_reach, s.terminal_share) == (1.0, -1.0, False, 0.0)
    cpu = load_train_config(ROOT / "recipes" / "train" / "cpu.yaml")
    assert cpu.adapter.trained and cpu.eval.every_frames > 0 and cpu.demos.episodes > 0
    # its stated budget: ~53 KiB per transition at 512 IBS points, both buffers in RAM well under this machine's 24 GiB
    assert cpu.observation.ibs.num_points == 512
    assert (cpu.replay.env_capacity + cpu.replay.demo_capacity) * 53 * 1024 < 6 * 2**30


def test_a_stop_file_ends_the_run_after_a_checkpoint_and_resume_goes_on(tmp_path):
    tmp_path.mkdir(exist_ok=True)
    (tmp_path / "STOP").touch()
    first = train(build_run(_cfg(tmp_path, *QUICK)))
    assert first["frames"] == 16 and first["stopped"] is True  # one batch of 16, then the checkpoint
    # a kill after the next replay folder is written but before its checkpoint: the checkpoint's own folder remains
    (tmp_path / "replay-0000000999").mkdir()
    assert not (tmp_path / "STOP").exists()
    again = build_run(_cfg(tmp_path, *QUICK))
    result = train(again, resume=True)
    assert result["frames"] == 32 and result["stopped"] is False and len(again.replay.env) == 32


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


@pytest.mark.skipif(not (STORE / "shadow").exists(), reason="needs the committed Shadow grasps")
def test_a_recording_killed_between_blocks_resumes_with_the_same_demonstrations(tmp_path, monkeypatch):
    """The demonstrations are recorded in blocks (`demos.block`) with a checkpoint after each: a run killed while
    recording resumes at the next block, and its demo buffer equals an uninterrupted run's."""
    import crossgrasp.demos.record as record

    few = ["demos.episodes=3", "demos.block=2", "collector.total_frames=0", "sac.bc_updates=0", "eval.every_frames=0"]
    whole = build_run(_cfg(tmp_path / "whole", *few))
    train(whole)
    real, calls = record.record_demos, []

    def killed_in_the_second_block(*args, **kwargs):
        calls.append(kwargs["start"])
        if len(calls) == 2:
            raise KeyboardInterrupt  # the process dies while recording the second block
        return real(*args, **kwargs)

    monkeypatch.setattr(record, "record_demos", killed_in_the_second_block)
    with pytest.raises(KeyboardInterrupt):
        train(build_run(_cfg(tmp_path / "cut", *few)))
    state = torch.load(tmp_path / "cut" / "checkpoint.pt", weights_only=False)
    assert state["counters"]["demo_episodes"] == 2 and not state["counters"]["demos_done"]
    monkeypatch.setattr(record, "record_demos", real)
    resumed = build_run(_cfg(tmp_path / "cut", *few))
    train(resumed, resume=True)
    assert calls == [0, 2] and resumed.state.counters["demo_episodes"] == 3
    n = len(whole.replay.demo)
    assert len(resumed.replay.demo) == n > 0
    assert torch.equal(resumed.replay.demo.storage[:n]["action"], whole.replay.demo.storage[:n]["action"])


def test_the_cpu_and_paper_recipes_log_to_wandb_offline(tmp_path):
    """wandb is on in the long recipes, offline (no account, no network), beside the CSV logger: a run writes both."""
    for name in ("cpu", "paper"):
        log = load_train_config(ROOT / "recipes" / "train" / f"{name}.yaml").log
        assert log.wandb and log.wandb_mode == "offline", name
    run = build_run(_cfg(tmp_path, *QUICK, "collector.total_frames=16", "log.wandb=true"))
    train(run)
    assert list((tmp_path / "wandb").glob("offline-run-*")), sorted(p.name for p in tmp_path.rglob("*"))[:20]
    assert (tmp_path / "log" / "scalars").is_dir()


def test_teacher_rollouts_seed_the_demo_buffer_beside_a_target_observation(tmp_path):
    """`demos.expert: teacher`: closed-loop teacher episodes (its key point requests through the run's Jacobian adapter,
    labelled as the policy's actions) fill the demo buffer, one transition per step, the policy-side action kept."""
    cfg = _cfg(
        tmp_path, "demos.expert=teacher", "demos.episodes=2", "demos.block=1", "observation.adapter_joints=target",
        "observation.key_points_at=target", "adapter.kind=jacobian", "object_limit=2",
    )  # fmt: skip
    run = build_run(cfg)
    stats = seed_demos(run)
    assert stats["episodes"] == 2 and stats["expert"] == "teacher" and stats["steps"] == len(run.replay.demo) > 0
    batch = run.replay.demo.storage[: len(run.replay.demo)]
    K = run.spec.num_fingers
    assert batch["action"].shape[-1] == 6 * K + 7 and "env_action" not in batch
    assert float(batch["action"][:, : 6 * K].abs().max()) <= 0.005 + 1e-6  # key point requests, in their bound


@pytest.mark.parametrize("kind", ["shared", "trunk"])
def test_the_shared_layouts_train_resume_and_write_a_policy_file_of_the_acting_actor(tmp_path, kind):
    """`sac.ibs_encoder: shared / trunk` through the training loop: finite losses, a resume goes on (one of the other
    layout is refused), and the acting actor's weights are the paper's layout (a student's policy file fits it)."""
    first = build_run(_cfg(tmp_path, *QUICK, f"sac.ibs_encoder={kind}"))
    result = train(first)
    assert all(torch.isfinite(torch.tensor(result[k])) for k in ("loss_actor", "loss_qvalue", "loss_alpha"))
    own = build_run(_cfg(tmp_path / "own", *QUICK))
    assert set(first.actor.state_dict()) == set(own.actor.state_dict())
    again = build_run(_cfg(tmp_path, *QUICK, f"sac.ibs_encoder={kind}", "collector.total_frames=48"))
    train(again, resume=True)
    assert again.state.counters["frames"] == 48
    with pytest.raises(Exception, match="ibs_encoder"):  # a checkpoint of another layout is refused
        train(build_run(_cfg(tmp_path, *QUICK, "collector.total_frames=64")), resume=True)
    own.actor.load_state_dict(again.actor.state_dict())  # strict: the trained weights fit the paper's actor
    td = own.env.reset()
    with torch.no_grad():
        torch.testing.assert_close(own.actor(td.clone())["loc"], again.actor(td.clone())["loc"])

"""The training loop: collect a batch, store it, update, evaluate now and then, checkpoint; stop cleanly when asked.

`train(run)` reads top to bottom: demonstrations, cloning and critic warm-up before the first frame
(`crossgrasp.training.pretrain`), then one loop over the collector's batches with `sac.updates_per_frame` SAC updates
per collected frame (`sac_update`), the periodic evaluation (`evaluate`) and a checkpoint every
`checkpoint.every_seconds`. SIGTERM, SIGINT or a file ``STOP`` in the run folder end the loop after the batch in hand:
the run checkpoints and `train` returns with ``stopped`` True (`crossgrasp train --resume` goes on from there).

Example:
    >>> # result = train(build_run(load_train_config("train/smoke")))
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
import time

import torch

from crossgrasp import keys
from crossgrasp.training.builders import TrainingRun, build_run, stored_keys
from crossgrasp.training.config import TrainConfig
from crossgrasp.training.pretrain import clone_actor, seed_demos, warm_up_critic

__all__ = ["evaluate", "sac_update", "train"]

log = logging.getLogger(__name__)


def sac_update(run: TrainingRun) -> dict[str, float]:
    """One SAC update (and the co-trained adapter's share of updates); returns the losses.

    With `sac.bc_weight` > 0 the actor's objective is SAC's actor loss divided by its own magnitude (~ |Q|, detached)
    plus `bc_weight` x the cloning loss on a cloning batch (TD3+BC's normalisation, Fujimoto & Gu 2021; not in the
    paper): the clone is kept while the critic learns."""
    cfg, counters = run.config, run.state.counters
    batch = run.replay.sample(cfg.sac.batch_size)
    out = run.loss(batch)
    actor_loss, bc = out["loss_actor"], None
    if cfg.sac.bc_weight > 0 and len(run.replay.demo):
        bc = run.bc_loss(run.replay.sample_demos(cfg.sac.bc_batch_size))["loss_bc"]
        actor_loss = actor_loss / actor_loss.detach().abs().clamp_min(1.0) + cfg.sac.bc_weight * bc
    total = actor_loss + out["loss_qvalue"] + out["loss_alpha"]
    if not torch.isfinite(total):
        raise FloatingPointError(
            f"non-finite SAC loss at update {counters['updates']}: "
            + ", ".join(f"{k}={float(out[k]):.3g}" for k in ("loss_actor", "loss_qvalue", "loss_alpha"))
            + ("" if bc is None else f", loss_bc={float(bc):.3g}")
        )
    sac_optims = [run.optim[k] for k in ("actor", "critic", "alpha")]
    for opt in sac_optims:
        opt.zero_grad(set_to_none=True)
    total.backward()
    for opt in sac_optims:
        opt.step()
    run.updater.step()
    counters["updates"] += 1
    figures = {k: float(out[k].detach()) for k in ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy")}
    if not cfg.sac.bootstrap_reach:
        figures["loss_reach"] = float(run.loss.last_reach_loss)
    if bc is not None:
        figures["loss_bc"] = float(bc.detach())
    if run.cotrain is not None and cfg.adapter.trained:
        credit = counters["frames"] * cfg.adapter.updates_per_frame - counters["adapter_updates"]
        for _ in range(int(credit)):
            figures.update(run.cotrain.update(batch))
            counters["adapter_updates"] += 1
    return figures


def evaluate(run: TrainingRun, *, progress: bool = False) -> dict:
    """The deterministic policy on the held-out episodes of `eval`; kept in the state, ``eval.json``, and beside the
    policy and adapter it measured (``policies/<frames>/``)."""
    from crossgrasp.eval.episodes import evaluate_policy, test_episodes
    from crossgrasp.objects import load_object_set
    from crossgrasp.training.env import make_train_env

    e, state = run.config.eval, run.state
    if run.eval_env is None:
        objects = load_object_set(e.objects)
        if e.object_limit is not None:
            objects = objects.subset(objects.names[: e.object_limit])
        run.eval_env = make_train_env(
            run.config, objects, e.seed, run.adapter_module, split="test", max_steps=e.max_steps
        )
    episodes = test_episodes(len(run.eval_env.base_env.objects), e.poses)
    run.actor.eval()
    t0 = time.perf_counter()
    result = evaluate_policy(run.actor, run.eval_env, episodes, progress=progress, desc="eval")
    run.actor.train()
    c = state.counters
    entry = {
        "frames": c["frames"], "updates": c["updates"], "train_seconds": c["train_seconds"],
        "eval_seconds": time.perf_counter() - t0, **{k: v for k, v in result.items() if k != "records"},
    }  # fmt: skip
    snapshot = state.out / "policies" / f"{c['frames']:010d}"  # what this entry measured, to ship or evaluate further
    snapshot.mkdir(parents=True, exist_ok=True)
    state.save_policy(run, snapshot, last_eval=entry)
    entry["policy"] = str((snapshot / "policy.pt").relative_to(state.out))
    state.evals.append(entry)
    state.write_json("eval.json", {"objects": e.objects, "poses": e.poses, "history": state.evals})
    return entry


@contextlib.contextmanager
def _stop_requests(stop: dict):
    """SIGTERM and SIGINT set `stop["signal"]` (in the main thread) instead of killing the run."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {
        s: signal.signal(s, lambda signum, _frame: stop.update(signal=signum)) for s in (signal.SIGTERM, signal.SIGINT)
    }
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _loggers(run: TrainingRun) -> list:
    from torchrl.record.loggers import CSVLogger

    loggers = [CSVLogger(exp_name="log", log_dir=str(run.out))]
    lg = run.config.log
    if lg.wandb:
        from torchrl.record.loggers import WandbLogger

        loggers.append(
            WandbLogger(
                exp_name=run.out.name,
                save_dir=str(run.out),
                project=lg.wandb_project,
                mode=lg.wandb_mode,
                config=run.config.as_dict(),
            )
        )
    return loggers


def _collector(run: TrainingRun, remaining: int):
    """The recipe's collector for the `remaining` frames; each worker its own seed, shifted by the frames done so
    that a resumed run does not replay the same episodes."""
    import functools
    import os

    from crossgrasp.training.collector import make_collector
    from crossgrasp.training.env import make_train_env, make_worker_env

    cfg, c, frames = run.config, run.config.collector, run.state.counters["frames"]
    init_random = max(0, cfg.sac.init_random_frames - frames)
    if c.workers == 1 and c.backend == "local" and c.sync:
        factories = [lambda: run.env]  # the run's own env, in this process
    else:
        base = cfg.seed + 1000 * (1 + frames // max(c.frames_per_batch, 1))
        # local env processes leave a SIGTERM to the process group to the learner (make_worker_env)
        make = make_train_env if c.backend == "ray" else functools.partial(make_worker_env, os.getpid())
        factories = [functools.partial(make, cfg, run.objects, base + i, run.adapter_module) for i in range(c.workers)]
    return make_collector(c, run.actor, factories, total_frames=remaining, init_random_frames=init_random)


def _count_episodes(counters: dict, data) -> None:
    done = data.get(("next", "done")).reshape(-1)
    success = data.get(("next", keys.SUCCESS)).reshape(-1)
    counters["episodes"] += int(done.sum())
    counters["successes"] += int((done & success).sum())


def train(run: TrainingRun | TrainConfig, *, resume: bool = False, progress: bool = False) -> dict:
    """Train until `collector.total_frames` (or a stop request); returns the counters, the last losses and
    ``stopped`` (True when a signal or a STOP file ended the run before its frames were done)."""
    run = build_run(run, progress=progress) if isinstance(run, TrainConfig) else run
    cfg, state = run.config, run.state
    counters = state.counters
    state.out.mkdir(parents=True, exist_ok=True)
    if resume and state.checkpoint.exists():
        state.load(run)
        log.info("resumed at %s", counters)
    elif resume:
        raise FileNotFoundError(
            f"--resume: {state.out} holds no run to resume (no {state.checkpoint.name}); start it without --resume "
            "(train(run)), or name the folder of the run to continue: checkpoint.out=<its folder>"
        )
    elif state.checkpoint.exists():
        raise FileExistsError(
            f"{state.out} already holds a run ({state.checkpoint.name}); resume it with --resume (train(run, "
            "resume=True)), or write a new run elsewhere: checkpoint.out=<a fresh folder>"
        )
    if not counters["demos_done"]:  # a fresh run, or one killed while recording its demonstrations
        stats = seed_demos(run, progress=progress)
        state.write_json("demos.json", {k: v for k, v in stats.items() if k != "per_object"})
    if counters["bc_updates"] < cfg.sac.bc_updates and (bc := clone_actor(run, progress=progress)):
        log.info("behaviour cloning: %s", bc)
        state.write_json("bc.json", {**bc, "updates": counters["bc_updates"]})
        if cfg.eval.every_frames and not state.evals:  # the clone alone, before any SAC update
            log.info("evaluation of the cloned policy: %s", evaluate(run, progress=progress))
        state.save(run)
    if counters["critic_warmup"] < cfg.sac.critic_warmup and (warm := warm_up_critic(run, progress=progress)):
        log.info("critic warm-up: %s", warm)
        state.write_json("critic_warmup.json", {**warm, "updates": counters["critic_warmup"]})
        state.save(run)
    remaining = cfg.collector.total_frames - counters["frames"]
    if remaining <= 0:
        return {**counters, "stopped": False}
    loggers, last, stop = _loggers(run), {}, {"signal": None}
    collector = _collector(run, remaining)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.collector.total_frames, initial=counters["frames"], desc="train", unit="frame")
    t_ckpt = t_last = time.monotonic()
    every, stop_file = cfg.eval.every_frames, state.out / "STOP"
    try:
        with _stop_requests(stop):
            for batch in collector:
                data = batch.reshape(-1)
                _count_episodes(counters, data)
                run.replay.extend(data.select(*stored_keys()))
                counters["frames"] += len(data)
                credit = counters["frames"] * cfg.sac.updates_per_frame - counters["updates"]
                for _ in range(int(credit)):
                    last.update(sac_update(run))
                collector.update_policy_weights_()
                now = time.monotonic()
                counters["train_seconds"] += now - t_last
                t_last, step = now, counters["frames"]
                scalars = {**last, **counters}
                if every and step // every > (step - len(data)) // every:
                    ev = evaluate(run, progress=progress)
                    scalars.update({f"eval_{k}": ev[k] for k in ("success_rate", "mean_q1", "stop_rate", "mean_steps")})
                    t_last = time.monotonic()  # evaluation time is not training time
                for lg in loggers:
                    for k, v in scalars.items():
                        lg.log_scalar(k, float(v), step=step)
                if bar is not None:
                    ev = state.evals[-1] if state.evals else {}
                    bar.update(len(data))
                    bar.set_postfix(
                        upd=counters["updates"], eps=counters["episodes"], succ=counters["successes"],
                        q=f"{last.get('loss_qvalue', float('nan')):.3g}", eval=f"{ev.get('success_rate', float('nan')):.2f}",
                    )  # fmt: skip
                if time.monotonic() - t_ckpt >= cfg.checkpoint.every_seconds:
                    state.save(run)
                    t_ckpt = time.monotonic()
                if stop["signal"] is not None or stop_file.exists():
                    why = signal.Signals(stop["signal"]).name if stop["signal"] is not None else f"{stop_file} exists"
                    log.warning("stopping at %d frames (%s): checkpointing; --resume continues", step, why)
                    stop_file.unlink(missing_ok=True)
                    break
    finally:
        collector.shutdown()
        if bar is not None:
            bar.close()
        for lg in loggers[1:]:
            lg.experiment.finish()
    state.save(run)
    stopped = counters["frames"] < cfg.collector.total_frames
    return {**counters, **last, "stopped": stopped}

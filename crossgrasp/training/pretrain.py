"""Before the first frame: demonstrations into the demo buffer, cloning of the actor, warm-up of the critics.

- `seed_demos(run)`: `demos.episodes` interpolated demonstrations recorded from the grasp store, or rollouts of the
  closed-loop teacher (`demos.expert: teacher`), or, with `demos.from_replay`, the demo buffer of a saved replay,
  checked against this run's keys and shapes.
- `clone_actor(run)`: `sac.bc_updates` steps of `BCLoss` on cloning batches (not in the paper; off unless the recipe
  asks). It starts SAC from a policy that already reaches and closes like the demonstrations, which a short CPU
  budget cannot afford to discover; the critic still learns from scratch.
- `warm_up_critic(run)`: `sac.critic_warmup` critic-only SAC updates on the demo buffer (the actor waits), so that the
  actor does not follow the gradient of a critic that has seen a few hundred batches.

Each is resumable: its counter is checkpointed every `checkpoint.every_seconds`, and a resumed run goes on from it.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch

from crossgrasp import keys
from crossgrasp.training.builders import stored_keys

__all__ = ["clone_actor", "seed_demos", "teacher_rollouts", "warm_up_critic"]


def seed_demos(run, *, progress: bool = False) -> dict:
    """Fill the demo buffer as the recipe's `demos` section says; returns the expert's statistics.

    Recorded demonstrations go into the buffer in blocks of `demos.block` episodes, and the run checkpoints after
    every block once `checkpoint.every_seconds` have passed: a recording killed after some blocks resumes at the next
    one (`counters["demo_episodes"]`). Block b is seeded with seed + b, so the demonstrations are the same whether
    the recording was interrupted or not."""
    from crossgrasp.demos.episodes import DemoConfig
    from crossgrasp.demos.record import RecordConfig, record_demos
    from crossgrasp.demos.store import GraspStore

    cfg, d, counters = run.config, run.config.demos, run.state.counters
    if d.from_replay:
        stats = _demos_from_replay(run, Path(d.from_replay))
        counters["demos_done"] = 1
        return stats
    if d.episodes <= 0 or not d.store:
        counters["demos_done"] = 1
        return {"episodes": 0}
    store = GraspStore(d.store, run.spec.name)
    objects = run.objects.subset([n for n in run.objects.names if n in set(store.done())])
    blocks = run.state.demo_blocks
    t_ckpt = time.monotonic()
    while counters["demo_episodes"] < d.episodes:
        block = counters["demo_episodes"] // d.block
        rec = RecordConfig(
            grasps_per_object=d.per_object, ibs=cfg.observation.ibs,
            num_surface_points=cfg.observation.num_surface_points, seed=cfg.seed + block, demo=DemoConfig(start=d.start),
            sim=cfg.sim, key_points_at=cfg.observation.key_points_at,
        )  # fmt: skip
        want = min(d.block, d.episodes - counters["demo_episodes"])
        if d.expert == "teacher":
            trajectories, stats = teacher_rollouts(run, store, objects, rec, want, counters["demo_episodes"], progress)
        else:
            trajectories, stats = record_demos(
                run.spec, store, objects, rec, max_episodes=want, start=counters["demo_episodes"], progress=progress
            )
        if trajectories:
            run.replay.extend_demos(torch.cat([t.reshape(-1) for t in trajectories]).select(*stored_keys()))
        blocks.append({k: v for k, v in stats.items() if k != "per_object"})
        counters["demo_transitions"] = len(run.replay.demo)
        counters["demo_episodes"] += want
        if len(trajectories) < want:  # the store has no more grasps to demonstrate
            break
        if counters["demo_episodes"] < d.episodes and time.monotonic() - t_ckpt >= cfg.checkpoint.every_seconds:
            run.state.save(run)
            t_ckpt = time.monotonic()
    counters["demos_done"] = 1
    return _merge_blocks(blocks)


def teacher_rollouts(run, store, objects, rec, episodes: int, start: int, progress: bool = False):
    """`episodes` rollouts of the closed-loop teacher (`demos.teacher` overrides) from the env's starts, as demo
    transitions: episode i is seeded with `start` + i, the teacher steps through the run's adapter (the Jacobian
    adapter when the run has no learned one) and its policy-side action is the transition's ``"action"``.

    Returns:
        (trajectories, statistics in `record_demos`'s layout).
    """
    from tqdm.auto import tqdm

    from crossgrasp.demos.record import make_demo_env
    from crossgrasp.demos.rollout import TeacherExpert, expert_episode
    from crossgrasp.demos.teacher import GraspTeacher
    from crossgrasp.demos.teacher_config import teacher_config
    from crossgrasp.hands import HandKinematics
    from crossgrasp.hands.jacobian import JacobianAdapter

    if run.adapter_module is not None:
        adapter = run.adapter_module
    else:
        adapter = JacobianAdapter(HandKinematics(run.spec, num_surface_points=100, dtype=torch.float32))
    teacher = GraspTeacher(run.spec, teacher_config(run.spec.name, list(run.config.demos.teacher)), adapter=adapter)
    env = make_demo_env(run.spec, objects, rec)
    t0, trajectories, log, per_object = time.perf_counter(), [], [], {}
    try:
        for i in tqdm(range(episodes), desc="teacher demos", disable=not progress):
            traj, info = expert_episode(env, TeacherExpert(teacher), store, seed=start + i)
            trajectories.append(traj.exclude("env_action"))
            log.append({k: info[k] for k in ("object", "success", "steps", "ended")})
            n, k = per_object.get(info["object"], (0, 0))
            per_object[info["object"]] = (n + 1, k + int(info["success"]))
    finally:
        env.close()
    wins, steps = sum(e["success"] for e in log), sum(e["steps"] for e in log)
    n = len(log)
    return trajectories, {
        "hand": run.spec.name, "expert": "teacher", "episodes": n, "successes": wins,
        "success_rate": wins / n if n else 0.0, "steps": steps, "mean_steps": steps / n if n else 0.0,
        "objects": len(per_object), "seconds": time.perf_counter() - t0,
        "per_object": {o: {"episodes": a, "successes": b} for o, (a, b) in per_object.items()}, "per_episode": log,
    }  # fmt: skip


def _merge_blocks(blocks: list[dict]) -> dict:
    """The statistics of a recording made in blocks, as one recording's."""
    if len(blocks) == 1:
        return blocks[0]
    if not blocks:
        return {"episodes": 0}
    merged = dict(blocks[0])
    for key in ("episodes", "successes", "steps", "seconds"):
        merged[key] = sum(b.get(key, 0) for b in blocks)
    merged["per_episode"] = [e for b in blocks for e in b.get("per_episode", [])]
    merged["objects"] = len({e["object"] for e in merged["per_episode"]})
    n = merged["episodes"]
    merged["success_rate"] = merged["successes"] / n if n else 0.0
    merged["mean_steps"] = merged["steps"] / n if n else 0.0
    merged["blocks"] = len(blocks)
    return merged


def _demos_from_replay(run, path: Path) -> dict:
    """The demo buffer of a saved replay, checked against this run's keys, observation and action shapes."""
    from crossgrasp.training.replay import DemoSeededReplay

    src = DemoSeededReplay(env_capacity=1, demo_capacity=run.config.replay.demo_capacity)
    try:
        src.load(path, parts=("demo",))
    except ValueError as exc:
        raise ValueError(f"demos.from_replay: {exc} (raise replay.demo_capacity or record fewer demos)") from exc
    if not len(src.demo):
        raise ValueError(f"demos.from_replay: {path} holds no demonstrations")
    sample = src.demo.sample(1)
    missing = [k for k in stored_keys() if k not in sample.keys(include_nested=True)]
    if missing:
        raise ValueError(f"demos.from_replay: {path} lacks {missing}; it was not recorded for a training run")
    probe = run.env.fake_tensordict()
    for k in (keys.IBS, keys.S_KEY, "action"):
        want, got = tuple(probe.get(k).shape), tuple(sample.get(k).shape[1:])
        if want != got:
            raise ValueError(
                f"demos.from_replay: {path} has {k} of shape {got}, this run's observation/hand makes {want} "
                "(recorded with another hand or other IBS settings)"
            )
    data = src.demo.storage[: len(src.demo)].select(*stored_keys())
    run.replay.extend_demos(data)
    run.state.counters["demo_transitions"] = len(run.replay.demo)
    stats = {"from_replay": str(path), "transitions": len(data)}
    recorded = path / "demos.json"  # the recording's statistics, when they were kept beside it
    if recorded.exists():
        stats["recorded"] = {k: v for k, v in json.loads(recorded.read_text()).items() if k != "per_episode"}
    return stats


def _steps(run, counter: str, total: int, desc: str, step, *, progress: bool) -> list[float]:
    """`step()` (one optimiser step; returns its loss) until `counters[counter]` reaches `total`, with a progress
    bar and a checkpoint every `checkpoint.every_seconds`; returns the losses."""
    counters, every = run.state.counters, run.config.checkpoint.every_seconds
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, initial=counters[counter], desc=desc)
    t_ckpt, losses = time.monotonic(), []
    while counters[counter] < total:
        losses.append(step())
        counters[counter] += 1
        if bar is not None:
            bar.update(1)
            bar.set_postfix(loss=f"{losses[-1]:.4g}")
        if every > 0 and time.monotonic() - t_ckpt >= every and counters[counter] < total:
            run.state.save(run)
            t_ckpt = time.monotonic()
    if bar is not None:
        bar.close()
    return losses


def clone_actor(run, *, progress: bool = False) -> dict[str, float]:
    """`sac.bc_updates` cloning steps of the actor on the demo buffer; returns the first and last losses."""
    sac = run.config.sac
    if sac.bc_updates <= run.state.counters["bc_updates"] or not len(run.replay.demo):
        return {}
    opt = run.optim["bc"]

    def step() -> float:
        loss = run.bc_loss(run.replay.sample_demos(sac.bc_batch_size))["loss_bc"]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        return float(loss.detach())

    losses = _steps(run, "bc_updates", sac.bc_updates, "behaviour cloning", step, progress=progress)
    return {"bc_loss_first": losses[0], "bc_loss_last": float(np.mean(losses[-20:]))}


def warm_up_critic(run, *, progress: bool = False) -> dict[str, float]:
    """`sac.critic_warmup` critic-only updates (and their targets) on SAC batches; returns the first and last losses."""
    sac = run.config.sac
    if sac.critic_warmup <= run.state.counters["critic_warmup"] or not len(run.replay.demo):
        return {}
    opt = run.optim["critic"]

    def step() -> float:
        loss, _ = run.loss.qvalue_v2_loss(run.replay.sample(sac.batch_size))
        if not torch.isfinite(loss):
            raise FloatingPointError(f"non-finite critic loss in warm-up step {run.state.counters['critic_warmup']}")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        run.updater.step()
        return float(loss.detach())

    losses = _steps(run, "critic_warmup", sac.critic_warmup, "critic warm-up", step, progress=progress)
    return {"critic_loss_first": losses[0], "critic_loss_last": float(np.mean(losses[-20:]))}

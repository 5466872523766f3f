"""SAC training of the cross-hand policy from a recipe: collector, demo-seeded replay, checkpoints and resume.

`Trainer(config).run()` builds GraspEnv behind the full transform chain (policy-side action through the adapter), the
transformer actor and twin critics (`crossgrasp.models`), TorchRL's `SACLoss` with `SoftUpdate` and automatic entropy
(by default its subclass `ImmediateReachSACLoss`, which keeps the reaching reward out of the TD target as the
predecessor's code does; `sac.bootstrap_reach: true` for the plain loss on the summed reward), and a `DemoSeededReplay` whose demo buffer is filled from the grasp store before the first frame. It then alternates a
collector batch with `updates_per_frame` updates per collected frame, logs through TorchRL's `CSVLogger`, and writes a
checkpoint atomically every `every_seconds`, at the end, and when asked to stop (SIGTERM, or a file `STOP` in the run
folder: the batch in hand is finished first): the loss module's state (actor, critics, target critics,
log alpha), the optimisers, the counters, the RNG states and the replay buffers. `run(resume=True)` continues from it:
the counters and every stored transition come back; the episode that was running when the checkpoint was written is
started anew.

With `sac.bc_updates` > 0 the actor is first cloned on the demo buffer (`Trainer.pretrain_bc`; not in the paper);
`sac.init_policy` starts it from a policy file instead (e.g. a clone already made).
Beside SAC, the learned adapter is trained with its own optimiser (`crossgrasp.training.adapter`), `adapter.
updates_per_frame` updates per frame; every `eval.every_frames` frames the deterministic policy is evaluated on
held-out objects (`crossgrasp.training.evaluate`: success rate, mean Q1 of the successes), logged, and kept in
`eval.json`, beside the policy and adapter it measured (`policies/<frames>/`). Scalars go to TorchRL's `CSVLogger` and, when `log.wandb`, its `WandbLogger` (offline by default). Each
checkpoint also writes `policy.pt` (the actor alone, `crossgrasp.training.policy`) and `adapter.pt` (a standard adapter
checkpoint) for evaluation, transfer and the demo.

Collection in the training process, in `collector.workers` env processes (`MultiSyncCollector`), or on Ray actors
(`RayCollector`).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import logging
import os
import shutil
import signal
import threading
import time
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDictBase

from crossgrasp import keys
from crossgrasp.adaptation.checkpoint import save_adapter
from crossgrasp.demos.replay import DemoSeededReplay, transition_bytes
from crossgrasp.hands import load_hand
from crossgrasp.io import CheckpointError, atomic_torch_save, atomic_write_json, load_payload
from crossgrasp.models import make_actor, make_critic, target_entropy
from crossgrasp.models.factory import action_bounds
from crossgrasp.provenance import code_version
from crossgrasp.training.config import TrainConfig
from crossgrasp.training.env import make_grasp_env, make_train_env, make_worker_env
from crossgrasp.training.evaluate import evaluate_policy, test_episodes
from crossgrasp.training.policy import load_weights, model_config, read_policy, save_policy

__all__ = [
    "Trainer",
    "make_grasp_env",
    "make_train_env",
    "stored_keys",
    "training_objects",
]  # the env factories: training.env

log = logging.getLogger(__name__)

_NEXT = ("reward", "done", "terminated", "truncated")


def stored_keys(config: TrainConfig) -> list:
    """What a transition keeps in the replay buffers: the models' inputs, the action, and the next step's."""
    obs = [keys.QPOS, keys.S_KEY, keys.IBS]  # qpos: the single variant's input, and the adapter's requests
    return [*obs, "action", *[("next", k) for k in (*obs, *_NEXT)]]


def training_objects(config: TrainConfig, spec):
    """The objects a recipe trains on: `config.objects`, only those with grasps of `spec` in the store when
    `objects_from_store`, the first `object_limit` of them."""
    from crossgrasp.demos.store import GraspStore
    from crossgrasp.objects import load_object_set

    full = load_object_set(config.objects)
    if config.objects_from_store:
        if not config.demos.store:
            raise ValueError("objects_from_store needs demos.store (a grasp store's root)")
        store = GraspStore(config.demos.store, spec.name)
        names = [n for n in store.done() if n in full and len(store.load(n))]
        if not names:
            raise ValueError(f"no grasps of {spec.name} on set {config.objects!r} in {store.folder}")
        full = full.subset(names)
    if config.object_limit is not None:
        full = full.subset(full.names[: config.object_limit])
    return full


class Trainer:
    """One SAC run (see the module docstring).

    Args:
        config: the recipe.
        progress: a progress bar with the live figures.
    """

    def __init__(self, config: TrainConfig, *, progress: bool = False) -> None:
        from torchrl.objectives import SACLoss, SoftUpdate

        from crossgrasp.envs.grasp_env import EnvConfig
        from crossgrasp.training.loss import ImmediateReachSACLoss

        self.cfg, self.progress = config, progress
        self.code = code_version()  # the code this process runs (HEAD may move on while it trains)
        torch.manual_seed(config.seed)
        np.random.seed(config.seed)
        self.spec = load_hand(config.hand)
        self.objects = self._objects()
        self.cotrain = None
        if config.adapter.kind == "learned":
            from crossgrasp.training.adapter import CoTrainedAdapter

            self.cotrain = CoTrainedAdapter(self.spec, config.adapter, config.seed, progress=progress)
        if config.threads is not None:
            torch.set_num_threads(config.threads)
        c = config.collector
        multi = c.workers > 1 or c.backend == "ray" or not c.sync
        self.adapter_module = None if self.cotrain is None else self.cotrain.module(shared=multi)
        self.env = self._make_env()
        self.eval_env = None
        self.actor = make_actor(self.spec, config.model)
        self.critic = make_critic(self.spec, config.model, reach_head=not config.sac.bootstrap_reach)
        with torch.no_grad():  # materialise lazy shapes on one observation
            self.actor(self.env.reset())
        if config.sac.init_policy:
            self._init_actor(config.sac.init_policy)
        sac_kw = {
            "num_qvalue_nets": 2,
            "target_entropy": target_entropy(self.spec, config.model, config.sac.target_entropy_per_dim),
            "deactivate_vmap": True,
            "alpha_init": config.sac.alpha_init,
        }
        if config.sac.bootstrap_reach:
            self.loss = SACLoss(self.actor, self.critic, **sac_kw)
            self.loss.make_value_estimator(gamma=config.sac.gamma)
        else:
            self.loss = ImmediateReachSACLoss(
                self.actor, self.critic, gamma=config.sac.gamma, step_penalty=EnvConfig().step_penalty, **sac_kw
            )
        self.updater = SoftUpdate(self.loss, tau=config.sac.tau)
        sac = config.sac
        self.optim = {
            "actor": torch.optim.Adam(list(self.loss.actor_network_params.values(True, True)), lr=sac.lr_actor),
            "critic": torch.optim.Adam(list(self.loss.qvalue_network_params.values(True, True)), lr=sac.lr_critic),
            "alpha": torch.optim.SGD([self.loss.log_alpha], lr=sac.lr_alpha),
        }
        self.out = Path(config.checkpoint.out)
        rp = config.replay
        self.replay = DemoSeededReplay(
            rp.env_capacity, rp.demo_capacity, seed=config.seed, memmap_dir=self.out / "memmap" if rp.memmap else None
        )
        self.counters = {
            "frames": 0, "updates": 0, "adapter_updates": 0, "bc_updates": 0, "critic_warmup": 0, "episodes": 0,
            "successes": 0, "demo_transitions": 0, "train_seconds": 0.0,
        }  # fmt: skip
        self.evals: list[dict] = []
        self.keys = stored_keys(config)
        self.bc_optim: torch.optim.Optimizer | None = None  # behaviour cloning's own Adam (pretrain_bc)
        self._demo_stops = None  # (demo buffer size, indices of its transitions that stop)
        self._action_scale = action_bounds(self.spec, config.model)  # cloning's errors in [-1, 1] units

    # -- construction ----------------------------------------------------------------------------------------------
    def _init_actor(self, path: str) -> None:
        """The actor's weights from a policy file (`sac.init_policy`), checked against this run's model."""
        payload = read_policy(path)
        if model_config(payload) != self.cfg.model:
            raise CheckpointError(
                f"sac.init_policy: {path} was trained with model {payload['model']}, this recipe has "
                f"{dataclasses.asdict(self.cfg.model)}"
            )
        load_weights(self.actor, payload, f"sac.init_policy: {path} does not fit this run's actor")

    def _objects(self):
        return training_objects(self.cfg, self.spec)

    def _make_env(self, seed: int | None = None):
        return make_train_env(self.cfg, self.objects, self.cfg.seed if seed is None else seed, self.adapter_module)

    def make_collector(self, remaining: int):
        """The recipe's collector for `remaining` frames (in process, multi-process sync or async, or Ray)."""
        from torchrl.collectors import Collector, MultiAsyncCollector, MultiSyncCollector

        c = self.cfg.collector
        kwargs = {
            "frames_per_batch": c.frames_per_batch,
            "total_frames": remaining,
            "init_random_frames": max(0, self.cfg.sac.init_random_frames - self.counters["frames"]),
        }
        if c.workers == 1 and c.backend == "local" and c.sync:
            # the actor keeps no recurrent state: no InitTracker needed
            return Collector(self.env, self.actor, auto_register_policy_transforms=False, **kwargs)
        # each worker its own seed, shifted by the frames done so that a resumed run does not replay the same episodes
        base = self.cfg.seed + 1000 * (1 + self.counters["frames"] // max(c.frames_per_batch, 1))
        # local env processes leave a SIGTERM to the process group to the learner (make_worker_env)
        make = make_train_env if c.backend == "ray" else functools.partial(make_worker_env, os.getpid())
        factories = [
            functools.partial(make, self.cfg, self.objects, base + i, self.adapter_module) for i in range(c.workers)
        ]
        if c.backend == "ray":
            try:
                from torchrl.collectors.distributed import RayCollector
            except ImportError as exc:  # pragma: no cover - depends on the install
                raise ImportError("collector.backend: ray needs the ray extra: pip install 'crossgrasp[ray]'") from exc
            init = {"address": c.ray_address} if c.ray_address else {"num_cpus": c.workers, "include_dashboard": False}
            return RayCollector(
                factories, self.actor, sync=True, ray_init_config=init, remote_configs={"num_cpus": 1},
                collector_kwargs={"auto_register_policy_transforms": False}, **kwargs,
            )  # fmt: skip
        if not c.sync:
            return MultiAsyncCollector(factories, self.actor, **kwargs)
        return MultiSyncCollector(factories, self.actor, **kwargs)

    # -- demonstrations --------------------------------------------------------------------------------------------
    def seed_demos(self) -> dict:
        """Record `demos.episodes` demonstrations from the store into the demo buffer; returns the expert's stats."""
        from crossgrasp.demos.episodes import DemoConfig
        from crossgrasp.demos.record import RecordConfig, record_demos
        from crossgrasp.demos.store import GraspStore

        d = self.cfg.demos
        if d.from_replay:
            return self._demos_from_replay(Path(d.from_replay))
        if d.episodes <= 0 or not d.store:
            return {"episodes": 0}
        store = GraspStore(d.store, self.spec.name)
        rec = RecordConfig(
            grasps_per_object=d.per_object, ibs=self.cfg.observation.ibs(), num_surface_points=self.cfg.observation.num_surface_points,
            seed=self.cfg.seed, demo=DemoConfig(start=d.start),
        )  # fmt: skip
        objects = self.objects.subset([n for n in self.objects.names if n in set(store.done())])
        trajectories, stats = record_demos(
            self.spec, store, objects, rec, max_episodes=d.episodes, progress=self.progress
        )
        if trajectories:
            data = torch.cat([t.reshape(-1) for t in trajectories]).select(*self.keys)
            self.replay.extend_demos(data)
            self.counters["demo_transitions"] = len(self.replay.demo)
        return stats

    def _demos_from_replay(self, path: Path) -> dict:
        """The demo buffer of a saved replay, checked against this run's keys, observation and action shapes."""
        src = DemoSeededReplay(env_capacity=1, demo_capacity=self.cfg.replay.demo_capacity, seed=self.cfg.seed)
        try:
            src.load(path, parts=("demo",))
        except ValueError as exc:
            raise ValueError(f"demos.from_replay: {exc} (raise replay.demo_capacity or record fewer demos)") from exc
        if not len(src.demo):
            raise ValueError(f"demos.from_replay: {path} holds no demonstrations")
        sample = src.demo.sample(1)
        missing = [k for k in self.keys if k not in sample.keys(include_nested=True)]
        if missing:
            raise ValueError(f"demos.from_replay: {path} lacks {missing}; it was not recorded for a training run")
        probe = self.env.fake_tensordict()
        for k in (keys.IBS, keys.S_KEY, "action"):
            want, got = tuple(probe.get(k).shape), tuple(sample.get(k).shape[1:])
            if want != got:
                raise ValueError(
                    f"demos.from_replay: {path} has {k} of shape {got}, this run's observation/hand makes {want} "
                    "(recorded with another hand or other IBS settings)"
                )
        data = src.demo.storage[: len(src.demo)].select(*self.keys)
        self.replay.extend_demos(data)
        self.counters["demo_transitions"] = len(self.replay.demo)
        stats = {"from_replay": str(path), "transitions": len(data)}
        recorded = path / "demos.json"  # the recording's statistics, when they were kept beside it
        if recorded.exists():
            stats["recorded"] = {k: v for k, v in json.loads(recorded.read_text()).items() if k != "per_episode"}
        return stats

    # -- one update ------------------------------------------------------------------------------------------------
    def warm_up_critic(self) -> dict[str, float]:
        """`sac.critic_warmup` updates of the critics (and their targets) alone, on the demo buffer, before the first
        frame (not in the paper; resumable: counted in `counters["critic_warmup"]`). The actor, cloned, waits: SAC's
        actor otherwise follows the gradient of a critic that has seen a few hundred batches (run v6: the clone's
        deterministic stops on training objects went from 4 / 4 to 0 / 4 within 2,600 updates)."""
        if self.cfg.sac.critic_warmup <= self.counters["critic_warmup"] or not len(self.replay.demo):
            return {}
        opt = self.optim["critic"]

        def step() -> float:
            loss, _ = self.loss.qvalue_v2_loss(self._sac_batch())
            if not torch.isfinite(loss):
                raise FloatingPointError(f"non-finite critic loss in warm-up step {self.counters['critic_warmup']}")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            self.updater.step()
            return float(loss.detach())

        losses = self._pretrain_loop("critic_warmup", self.cfg.sac.critic_warmup, "critic warm-up", step)
        return {"critic_loss_first": losses[0], "critic_loss_last": float(np.mean(losses[-20:]))}

    def _pretrain_loop(self, counter: str, total: int, desc: str, step) -> list[float]:
        """`step()` (one optimiser step; returns its loss) until `counters[counter]` reaches `total`, with a progress
        bar and a checkpoint every `checkpoint.every_seconds` (the counter makes it resumable); returns the losses."""
        bar = None
        if self.progress:
            from tqdm import tqdm

            bar = tqdm(total=total, initial=self.counters[counter], desc=desc)
        every, t_ckpt, losses = self.cfg.checkpoint.every_seconds, time.monotonic(), []
        while self.counters[counter] < total:
            losses.append(step())
            self.counters[counter] += 1
            if bar is not None:
                bar.update(1)
                bar.set_postfix(loss=f"{losses[-1]:.4g}")
            if every > 0 and time.monotonic() - t_ckpt >= every and self.counters[counter] < total:
                self.save()
                t_ckpt = time.monotonic()
        if bar is not None:
            bar.close()
        return losses

    def _sac_batch(self) -> TensorDictBase:
        """`sac.batch_size` transitions of both buffers, `sac.terminal_share` of each buffer's part terminal ones."""
        return self.replay.sample(self.cfg.sac.batch_size, terminal_share=self.cfg.sac.terminal_share)

    def update(self) -> dict[str, float]:
        """One SAC update (and the adapter's share of updates). With `sac.bc_weight` > 0 the actor's objective is
        SAC's actor loss divided by its own magnitude (~ |Q|, detached) plus `bc_weight` x the cloning loss on a demo
        batch (TD3+BC's normalisation, Fujimoto & Gu 2021; not in the paper): the clone is kept while the critic
        learns, instead of being traded away for a critic that is still wrong."""
        sac = self.cfg.sac
        batch = self._sac_batch()
        out = self.loss(batch)
        actor_loss = out["loss_actor"]
        bc = None
        if sac.bc_weight > 0 and len(self.replay.demo):
            bc = self._bc_loss(self._bc_batch())
            actor_loss = actor_loss / actor_loss.detach().abs().clamp_min(1.0) + sac.bc_weight * bc
        total = actor_loss + out["loss_qvalue"] + out["loss_alpha"]
        if not torch.isfinite(total):
            raise FloatingPointError(
                f"non-finite SAC loss at update {self.counters['updates']}: "
                + ", ".join(f"{k}={float(out[k]):.3g}" for k in ("loss_actor", "loss_qvalue", "loss_alpha"))
                + ("" if bc is None else f", loss_bc={float(bc):.3g}")
            )
        for opt in self.optim.values():
            opt.zero_grad(set_to_none=True)
        total.backward()
        for opt in self.optim.values():
            opt.step()
        self.updater.step()
        self.counters["updates"] += 1
        figures = {k: float(out[k].detach()) for k in ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy")}
        if not self.cfg.sac.bootstrap_reach:
            figures["loss_reach"] = float(self.loss.last_reach_loss)
        if bc is not None:
            figures["loss_bc"] = float(bc.detach())
        if self.cotrain is not None and self.cfg.adapter.trained:
            credit = self.counters["frames"] * self.cfg.adapter.updates_per_frame - self.counters["adapter_updates"]
            for _ in range(int(credit)):
                figures.update(self.cotrain.update(batch))
                self.counters["adapter_updates"] += 1
        return figures

    # -- behaviour cloning ----------------------------------------------------------------------------------------
    def _bc_batch(self) -> TensorDictBase:
        """`sac.bc_batch_size` demo transitions, `bc_stop_share` of them drawn from those that stop (the torch RNG,
        which checkpoints keep: a resumed run draws what an uninterrupted one would)."""
        sac = self.cfg.sac
        if self._demo_stops is None or self._demo_stops[0] != len(self.replay.demo):
            actions = self.replay.demo.storage[: len(self.replay.demo)].get("action")
            self._demo_stops = (len(self.replay.demo), torch.nonzero(actions[:, -1] > 0).flatten())
        stops = self._demo_stops[1]
        n_stop = round(sac.bc_batch_size * sac.bc_stop_share) if len(stops) else 0
        batch = self.replay.demo.sample(sac.bc_batch_size - n_stop)
        if not n_stop:
            return batch
        extra = self.replay.demo.storage[stops[torch.randint(len(stops), (n_stop,))]]
        return torch.cat([batch.select(*extra.keys(True, True)), extra])

    def _bc_loss(self, batch: TensorDictBase) -> torch.Tensor:
        """The actor's deterministic action against the batch's actions: squared error in units of the action bounds,
        the mean over the motion coordinates plus `bc_stop_weight` x the stop's, in which the transitions that stop
        and those that go on weigh half each.

        With `sac.bc_scale_weight` > 0 it adds `bc_scale_weight` x the negative log-likelihood of the demo
        actions under the policy's TanhNormal with its location held fixed: the spread (`scale`) is fitted to the
        clone's own error, per state and coordinate. Without it the clone keeps the untrained spread (pre-tanh scale
        ~1, nearly uniform over the action box), and SAC's exploratory episodes hardly reach the object (measured on
        the run-v3 clone: 0 of 4 training episodes stopped with sampled actions, 3 of 4 with the deterministic
        ones). Both cloning before SAC and cloning beside it (`sac.bc_weight`) fit it: beside SAC without it, the
        spread that cloning fitted was back to ~uniform within 600 updates (run v5: entropy -277 -> -180; Adam takes
        full steps on a gradient that only SAC's term gives)."""
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        target = batch.get("action")
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            out = self.actor(batch.exclude("action", "loc", "scale", "sample_log_prob"))
        action = out.get("action")
        err = ((action - target) / self._action_scale) ** 2
        positive, stop_err = target[..., -1] > 0, err[..., -1]
        if bool(positive.any()) and not bool(positive.all()):  # the stop: each class (stop / go on) weighs half
            stop_term = 0.5 * (stop_err[positive].mean() + stop_err[~positive].mean())
        else:
            stop_term = stop_err.mean()
        loss = err[..., :-1].mean() + self.cfg.sac.bc_stop_weight * stop_term
        if self.cfg.sac.bc_scale_weight > 0:
            # the demo action's pre-tanh value (bounds symmetric: a = high tanh(x)), off the saturated ends
            x = torch.atanh((target / self._action_scale).clamp(-0.999, 0.999))
            scale = out.get("scale")
            nll = scale.log() + (x - out.get("loc").detach()) ** 2 / (2 * scale**2)
            loss = loss + self.cfg.sac.bc_scale_weight * nll.mean()
        return loss

    def _ensure_bc_optim(self) -> torch.optim.Optimizer:
        if self.bc_optim is None:
            self.bc_optim = torch.optim.Adam(self.actor.parameters(), lr=self.cfg.sac.lr_actor)
        return self.bc_optim

    def pretrain_bc(self) -> dict[str, float]:
        """`sac.bc_updates` steps of the actor toward the demo buffer's actions (`_bc_loss` on `_bc_batch`es), with
        its own Adam (kept in checkpoints, which are written every `checkpoint.every_seconds` here too: a long
        cloning resumes); not in the paper, off unless the recipe asks. The stop has a term of its own and
        `bc_stop_share` of every batch stops: a demonstration stops at its first stop step (the env stops with
        probability = the stop value once the hand touches), so ~1 transition in 150 has stop +1, and a clone of a
        plain mean never stops (measured: stop values <= -0.89 along a whole episode, no stop in 24 held-out
        episodes).

        It starts SAC from a policy that already reaches and closes like the demonstrations, which a short CPU budget
        cannot afford to discover; the critic still learns from scratch (on mostly demo transitions at first)."""
        sac = self.cfg.sac
        if sac.bc_updates <= self.counters["bc_updates"] or not len(self.replay.demo):
            return {}
        opt = self._ensure_bc_optim()

        def step() -> float:
            loss = self._bc_loss(self._bc_batch())
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            return float(loss.detach())

        losses = self._pretrain_loop("bc_updates", sac.bc_updates, "behaviour cloning", step)
        return {"bc_loss_first": losses[0], "bc_loss_last": float(np.mean(losses[-20:]))}

    # -- evaluation ------------------------------------------------------------------------------------------------
    def evaluate(self) -> dict:
        """The deterministic policy on the held-out episodes of `eval` (kept in `self.evals` and eval.json)."""
        from crossgrasp.objects import load_object_set

        e = self.cfg.eval
        if self.eval_env is None:
            objects = load_object_set(e.objects)
            if e.object_limit is not None:
                objects = objects.subset(objects.names[: e.object_limit])
            self.eval_env = make_train_env(
                self.cfg, objects, e.seed, self.adapter_module, split="test", max_steps=e.max_steps
            )
        episodes = test_episodes(len(self.eval_env.base_env.objects), e.poses)
        self.actor.eval()
        t0 = time.perf_counter()
        result = evaluate_policy(self.actor, self.eval_env, episodes, progress=self.progress, desc="eval")
        self.actor.train()
        entry = {
            "frames": self.counters["frames"], "updates": self.counters["updates"],
            "train_seconds": self.counters["train_seconds"], "eval_seconds": time.perf_counter() - t0,
            **{k: v for k, v in result.items() if k != "records"},
        }  # fmt: skip
        snapshot = self.out / "policies" / f"{self.counters['frames']:010d}"  # what this entry measured, to ship
        snapshot.mkdir(parents=True, exist_ok=True)  # or evaluate further (benchmarks/eval_policy.py --policy)
        self._save_policy(snapshot, last_eval=entry)
        entry["policy"] = str((snapshot / "policy.pt").relative_to(self.out))
        self.evals.append(entry)
        atomic_write_json(self.out / "eval.json", {"objects": e.objects, "poses": e.poses, "history": self.evals})
        return entry

    # -- the loop --------------------------------------------------------------------------------------------------
    def run(self, *, resume: bool = False) -> dict:
        """Train until `collector.total_frames`; returns the final counters and the last losses."""
        from torchrl.record.loggers import CSVLogger

        cfg = self.cfg
        self.out.mkdir(parents=True, exist_ok=True)
        if resume and (self.out / "checkpoint.pt").exists():
            self.load()
            log.info("resumed at %s", self.counters)
        elif not len(self.replay.demo):
            stats = self.seed_demos()
            atomic_write_json(self.out / "demos.json", {k: stats[k] for k in stats if k != "per_object"}, indent=None)
        if self.counters["bc_updates"] < cfg.sac.bc_updates:
            bc = self.pretrain_bc()
            if bc:
                log.info("behaviour cloning: %s", bc)
                atomic_write_json(self.out / "bc.json", {**bc, "updates": self.counters["bc_updates"]})
                if cfg.eval.every_frames and not self.evals:  # the clone alone, before any SAC update
                    log.info("evaluation of the cloned policy: %s", self.evaluate())
                self.save()
        if self.counters["critic_warmup"] < cfg.sac.critic_warmup:
            warm = self.warm_up_critic()
            if warm:
                log.info("critic warm-up: %s", warm)
                atomic_write_json(self.out / "critic_warmup.json", {**warm, "updates": self.counters["critic_warmup"]})
                self.save()
        remaining = cfg.collector.total_frames - self.counters["frames"]
        loggers = [CSVLogger(exp_name="log", log_dir=str(self.out))]
        if cfg.log.wandb:
            loggers.append(self._wandb())
        last: dict[str, float] = {}
        if remaining <= 0:
            return {**self.counters, **last}
        collector = self.make_collector(remaining)
        bar = None
        if self.progress:
            from tqdm import tqdm

            bar = tqdm(total=cfg.collector.total_frames, initial=self.counters["frames"], desc="train", unit="frame")
        t_ckpt = t_last = time.monotonic()
        every = cfg.eval.every_frames
        stop_file = self.out / "STOP"
        stop = {"signal": None}
        previous = None
        if threading.current_thread() is threading.main_thread():  # SIGTERM: finish the batch, checkpoint, return
            previous = signal.signal(signal.SIGTERM, lambda signum, _frame: stop.update(signal=signum))
        try:
            for batch in collector:
                data = batch.reshape(-1)
                self._count_episodes(data)
                self.replay.extend(data.select(*self.keys))
                self.counters["frames"] += len(data)
                credit = self.counters["frames"] * cfg.sac.updates_per_frame - self.counters["updates"]
                for _ in range(int(credit)):
                    last.update(self.update())
                collector.update_policy_weights_()
                now = time.monotonic()
                self.counters["train_seconds"] += now - t_last
                t_last = now
                step = self.counters["frames"]
                scalars = {**last, **self.counters}
                if every and step // every > (step - len(data)) // every:
                    ev = self.evaluate()
                    scalars.update({f"eval_{k}": ev[k] for k in ("success_rate", "mean_q1", "stop_rate", "mean_steps")})
                    t_last = time.monotonic()  # evaluation time is not training time
                for lg in loggers:
                    for k, v in scalars.items():
                        lg.log_scalar(k, float(v), step=step)
                if bar is not None:
                    bar.update(len(data))
                    ev = self.evals[-1] if self.evals else {}
                    bar.set_postfix(
                        upd=self.counters["updates"], eps=self.counters["episodes"], succ=self.counters["successes"],
                        q=f"{last.get('loss_qvalue', float('nan')):.3g}",
                        eval=f"{ev.get('success_rate', float('nan')):.2f}",
                    )  # fmt: skip
                if time.monotonic() - t_ckpt >= cfg.checkpoint.every_seconds:
                    self.save()
                    t_ckpt = time.monotonic()
                if stop["signal"] is not None or stop_file.exists():
                    why = "SIGTERM" if stop["signal"] is not None else f"{stop_file} exists"
                    log.warning("stopping at %d frames (%s): checkpointing; --resume continues", step, why)
                    stop_file.unlink(missing_ok=True)
                    break
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
            collector.shutdown()
            if bar is not None:
                bar.close()
            for lg in loggers[1:]:
                lg.experiment.finish()
        self.save()
        return {**self.counters, **last}

    def _wandb(self):
        from torchrl.record.loggers import WandbLogger

        lg = self.cfg.log
        return WandbLogger(
            exp_name=self.out.name, save_dir=str(self.out), project=lg.wandb_project, mode=lg.wandb_mode,
            config=self.cfg.as_dict(),
        )  # fmt: skip

    def _count_episodes(self, data: TensorDictBase) -> None:
        done = data.get(("next", "done")).reshape(-1)
        success = data.get(("next", keys.SUCCESS)).reshape(-1)
        self.counters["episodes"] += int(done.sum())
        self.counters["successes"] += int((done & success).sum())

    # -- checkpoints -----------------------------------------------------------------------------------------------
    def state(self) -> dict:
        return {
            "format": "crossgrasp-sac-1",
            "hand": self.spec.name,
            "config": self.cfg.as_dict(),
            "code": self.code,
            "loss": self.loss.state_dict(),
            "optim": {k: o.state_dict() for k, o in self.optim.items()},
            "bc_optim": None if self.bc_optim is None else self.bc_optim.state_dict(),
            "counters": dict(self.counters),
            "adapter": None if self.cotrain is None else self.cotrain.state_dict(),
            "evals": list(self.evals),
            "rng": {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "env": self.env.base_env.rng},
            "replay_sizes": {"env": len(self.replay.env), "demo": len(self.replay.demo)},
            "transition_bytes": transition_bytes(self.replay.env.storage[:1]) if len(self.replay.env) else 0,
        }

    def save(self) -> None:
        """Replay buffers first (into a folder of their own, `replay-<frames>`), then the checkpoint that names that
        folder and their sizes (both written atomically), then the older replay folders go; then the policy and the
        adapter as files of their own."""
        tag = f"replay-{self.counters['frames']:010d}"  # a new folder: the checkpoint on disk keeps its own until
        self.replay.save(self.out / tag)  # the new checkpoint names the new one (a kill in between loses nothing)
        state = self.state()
        state["replay_dir"] = tag
        atomic_torch_save(state, self.out / "checkpoint.pt")
        for old in [*self.out.glob("replay-*"), self.out / "replay"]:
            if old.name != tag and old.is_dir():
                shutil.rmtree(old, ignore_errors=True)
        self._save_policy(self.out, last_eval=self.evals[-1] if self.evals else None)

    def _save_policy(self, folder: Path, last_eval: dict | None) -> None:
        """`folder/policy.pt` (the actor, `crossgrasp.training.policy`) and, with a learned adapter, `folder/adapter.pt`,
        both with the run's counters, recipe and code."""
        meta = {
            "hand": self.spec.name,
            "counters": dict(self.counters),
            "recipe": self.cfg.as_dict(),
            "code": self.code,
        }
        if last_eval is not None:
            meta["last_eval"] = last_eval
        obs = dataclasses.asdict(self.cfg.observation)
        save_policy(folder / "policy.pt", self.actor, self.cfg.model, observation=obs, meta=meta)
        if self.cotrain is not None:
            save_adapter(folder / "adapter.pt", self.cotrain.adapter, meta)

    def load(self) -> None:
        """Restore from `out/checkpoint.pt` (refused with a message when it is not this run's or is broken)."""
        path = self.out / "checkpoint.pt"
        state = load_payload(path, "crossgrasp-sac-1", "a crossgrasp SAC checkpoint", weights_only=False)
        if state["hand"] != self.spec.name:
            raise CheckpointError(f"{path}: a checkpoint of hand {state['hand']!r}, this run trains {self.spec.name!r}")
        mine, theirs = self.cfg.as_dict(), state["config"]
        if mine["model"] != theirs["model"]:
            raise CheckpointError(f"{path}: written with model {theirs['model']}, this recipe has {mine['model']}")
        reach = theirs["sac"].get("bootstrap_reach", True)  # checkpoints before the setting bootstrapped it
        if reach != mine["sac"]["bootstrap_reach"]:
            raise CheckpointError(
                f"{path}: written with sac.bootstrap_reach={reach} (its critic has "
                f"{'one output' if reach else 'a reaching head'}), this recipe has "
                f"{mine['sac']['bootstrap_reach']}: resume with sac.bootstrap_reach={str(reach).lower()}"
            )
        try:
            self.loss.load_state_dict(state["loss"])
            for k, o in self.optim.items():
                o.load_state_dict(state["optim"][k])
            if state.get("bc_optim") is not None:
                self._ensure_bc_optim().load_state_dict(state["bc_optim"])
        except (RuntimeError, KeyError, ValueError) as exc:
            raise CheckpointError(f"{path}: does not fit this run's networks: {exc}") from exc
        self.replay.load(self.out / state.get("replay_dir", "replay"))
        sizes = {"env": len(self.replay.env), "demo": len(self.replay.demo)}
        if sizes != state["replay_sizes"]:
            raise CheckpointError(
                f"{path}: the replay on disk holds {sizes}, the checkpoint says {state['replay_sizes']}"
            )
        if (state.get("adapter") is None) != (self.cotrain is None):
            raise CheckpointError(
                f"{path}: written with adapter.kind {'jacobian' if state.get('adapter') is None else 'learned'}, "
                f"this recipe has {self.cfg.adapter.kind!r}"
            )
        if self.cotrain is not None:
            self.cotrain.load_state_dict(state["adapter"])
        self.counters = {**self.counters, **state["counters"]}
        self.evals = list(state.get("evals", []))
        torch.set_rng_state(state["rng"]["torch"])
        np.random.set_state(state["rng"]["numpy"])
        self.env.base_env.rng = state["rng"]["env"]

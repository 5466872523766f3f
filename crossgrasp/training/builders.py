"""The pieces of a training run, each built by one free function from the recipe (TorchRL sota-implementations style).

`make_objects`, `make_adapter`, `make_env` (`crossgrasp.training.env`), `make_agent`, `make_sac_loss`, `make_bc_loss`,
`make_optimizers`, `make_replay` and `make_collector` (`crossgrasp.training.collector`) each build one object;
`build_run` calls them in a fixed order (the order fixes what the seeded RNG draws for each, so that a seeded run is
reproducible) and returns them together as a `TrainingRun`, which `crossgrasp.training.loop.train` runs.

Example:
    >>> # run = build_run(load_train_config("train/smoke"))
    >>> # batch = run.replay.sample(8); run.loss(batch)["loss_qvalue"]
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crossgrasp import keys
from crossgrasp.hands import HandSpec, load_hand
from crossgrasp.training.config import TrainConfig

__all__ = [
    "TrainingRun",
    "build_run",
    "make_adapter",
    "make_agent",
    "make_bc_loss",
    "make_objects",
    "make_optimizers",
    "make_replay",
    "make_sac_loss",
    "stored_keys",
]

_NEXT = ("reward", "done", "terminated", "truncated")


def stored_keys() -> list:
    """What a transition keeps in the replay buffers: the models' inputs, the action, and the next step's."""
    obs = [keys.QPOS, keys.S_KEY, keys.IBS]  # qpos: the single variant's input, and the adapter's requests
    return [*obs, "action", *[("next", k) for k in (*obs, *_NEXT)]]


def make_objects(config: TrainConfig, spec: HandSpec):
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


def make_adapter(config: TrainConfig, spec: HandSpec, *, progress: bool = False):
    """The adapter trained beside the policy (`CoTrainedAdapter`), or None for the Jacobian adapter."""
    if config.adapter.kind != "learned":
        return None
    from crossgrasp.training.adapter import CoTrainedAdapter

    return CoTrainedAdapter(spec, config.adapter, config.seed, progress=progress)


def make_agent(config: TrainConfig, spec: HandSpec, example):
    """The actor and the critic of `config.model`, their lazy shapes materialised on `example` (an observation);
    the actor starts from `sac.init_policy` when given (checked against the model)."""
    from crossgrasp.io import CheckpointError
    from crossgrasp.models import make_actor, make_critic
    from crossgrasp.training.policy import load_weights, model_config, read_policy

    actor = make_actor(spec, config.model)
    critic = make_critic(
        spec, config.model, reach_head=not config.sac.bootstrap_reach, ibs_encoder=config.sac.ibs_encoder
    )
    with torch.no_grad():
        actor(example)
    path = config.sac.init_policy
    if path:
        payload = read_policy(path)
        if model_config(payload) != config.model:
            raise CheckpointError(
                f"sac.init_policy: {path} was trained with model {payload['model']}, this recipe has "
                f"{dataclasses.asdict(config.model)}"
            )
        load_weights(actor, payload, f"sac.init_policy: {path} does not fit this run's actor")
    return actor, critic


def make_sac_loss(config: TrainConfig, spec: HandSpec, actor, critic, *, reuse_critic_embeddings: bool = True):
    """TorchRL's `SACLoss` (twin critics, automatic entropy) and its `SoftUpdate`; by default the subclass that keeps
    the reaching reward out of the TD target (`crossgrasp.training.loss`), `sac.bootstrap_reach` for the plain one,
    and with `sac.ibs_encoder: shared` (or `trunk`) its subclass whose critics read the actor's IBS encoder (or its
    trunk) (`actor` stays the
    acting actor; the loss scores the actor over its embeddings, `crossgrasp.models.actor_stages`).
    `reuse_critic_embeddings` False gives `ImmediateReachSACLoss`'s reference path (the update before issue 22: the
    same losses and gradients, more work; `benchmarks/bench_models.py --sac-paths` times both)."""
    from torchrl.objectives import SACLoss, SoftUpdate

    from crossgrasp.models import actor_stages, target_entropy
    from crossgrasp.training.loss import ImmediateReachSACLoss, SharedEncoderSACLoss

    sac = config.sac
    kwargs = {
        "num_qvalue_nets": 2,
        "target_entropy": target_entropy(spec, config.model, sac.target_entropy_per_dim),
        "deactivate_vmap": True,
        "alpha_init": sac.alpha_init,
    }
    if sac.bootstrap_reach:
        loss = SACLoss(actor, critic, **kwargs)
        loss.make_value_estimator(gamma=sac.gamma)
    elif sac.ibs_encoder in ("shared", "trunk"):
        encoder, head = actor_stages(actor, sac.ibs_encoder)
        loss = SharedEncoderSACLoss(
            head, critic, encoder_network=encoder, gamma=sac.gamma, step_penalty=config.env.step_penalty,
            target_encoder=sac.ibs_encoder == "shared", **kwargs,
        )  # fmt: skip
    else:
        loss = ImmediateReachSACLoss(
            actor, critic, gamma=sac.gamma, step_penalty=config.env.step_penalty,
            reuse_critic_embeddings=reuse_critic_embeddings, **kwargs,
        )  # fmt: skip
    return loss, SoftUpdate(loss, tau=sac.tau)


def make_bc_loss(config: TrainConfig, spec: HandSpec, actor):
    """The cloning loss (`BCLoss`) with the recipe's stop and spread weights, in units of the action bounds."""
    from crossgrasp.models.factory import action_bounds
    from crossgrasp.training.bc import BCLoss

    sac = config.sac
    return BCLoss(
        actor, action_bounds(spec, config.model), stop_weight=sac.bc_stop_weight, scale_weight=sac.bc_scale_weight
    )


def make_optimizers(config: TrainConfig, loss, bc_loss) -> dict[str, torch.optim.Optimizer]:
    """Adam for the actor and the critics, SGD for the temperature (SAC), and the cloning's own Adam. A shared IBS
    encoder (`sac.ibs_encoder: shared`) or trunk (`trunk`) is the critics' to train: it moves from the actor's Adam
    to theirs."""
    sac = config.sac
    actor = list(loss.actor_network_params.values(True, True))
    critic = list(loss.qvalue_network_params.values(True, True))
    if sac.ibs_encoder in ("shared", "trunk"):
        shared = [p for p in loss.encoder_network_params.values(True, True) if p.requires_grad]  # not its buffer
        ids = {id(p) for p in shared}
        actor, critic = [p for p in actor if id(p) not in ids], critic + shared
    return {
        "actor": torch.optim.Adam(actor, lr=sac.lr_actor),
        "critic": torch.optim.Adam(critic, lr=sac.lr_critic),
        "alpha": torch.optim.SGD([loss.log_alpha], lr=sac.lr_alpha),
        "bc": torch.optim.Adam(bc_loss.actor.parameters(), lr=sac.lr_actor),
    }


def make_replay(config: TrainConfig, out: Path):
    """The demo-seeded replay: SAC batches stratified by `sac.terminal_share`, cloning batches by `bc_stop_share`."""
    from crossgrasp.training.replay import DemoSeededReplay

    rp = config.replay
    return DemoSeededReplay(
        rp.env_capacity, rp.demo_capacity, terminal_share=config.sac.terminal_share,
        stop_share=config.sac.bc_stop_share, memmap_dir=out / "memmap" if rp.memmap else None,
    )  # fmt: skip


@dataclasses.dataclass
class TrainingRun:
    """Everything a training run holds; `build_run` makes it, `crossgrasp.training.loop.train` runs it."""

    config: TrainConfig
    spec: HandSpec
    objects: Any
    cotrain: Any  # CoTrainedAdapter or None
    adapter_module: Any  # what the env's AdapterTransform calls (None: the Jacobian adapter)
    env: Any
    actor: Any
    critic: Any
    loss: Any
    updater: Any
    bc_loss: Any
    optim: dict
    replay: Any
    state: Any  # crossgrasp.training.state.TrainState
    eval_env: Any = None

    @property
    def out(self) -> Path:
        return self.state.out


def build_run(config: TrainConfig, *, progress: bool = False) -> TrainingRun:
    """Every piece of a run from its recipe (seeded: the same recipe builds the same networks)."""
    from crossgrasp.training.env import make_train_env
    from crossgrasp.training.state import TrainState

    torch.manual_seed(config.seed)
    np.random.seed(config.seed)
    spec = load_hand(config.hand)
    objects = make_objects(config, spec)
    cotrain = make_adapter(config, spec, progress=progress)
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    c = config.collector
    multi = c.workers > 1 or c.backend == "ray" or not c.sync
    adapter_module = None if cotrain is None else cotrain.module(shared=multi)
    env = make_train_env(config, objects, config.seed, adapter_module)
    actor, critic = make_agent(config, spec, env.reset())
    loss, updater = make_sac_loss(config, spec, actor, critic)
    bc_loss = make_bc_loss(config, spec, actor)
    out = Path(config.checkpoint.out)
    return TrainingRun(
        config=config, spec=spec, objects=objects, cotrain=cotrain, adapter_module=adapter_module, env=env,
        actor=actor, critic=critic, loss=loss, updater=updater, bc_loss=bc_loss,
        optim=make_optimizers(config, loss, bc_loss), replay=make_replay(config, out), state=TrainState(out),
    )  # fmt: skip

"""The training env: GraspEnv behind the full transform chain, as training, evaluation and the notebook build it.

`make_grasp_env` takes the observation settings of a recipe; `make_train_env` takes a whole recipe and is the
module-level factory that the worker processes of a multi-process collector build their env with.

Example:
    >>> # env = make_grasp_env("schunk_svh", ObservationSettings(), "smoke", seed=0, split="test", max_steps=20)
"""

from __future__ import annotations

from crossgrasp.envs.grasp_env import EnvConfig
from crossgrasp.hands import load_hand
from crossgrasp.sim.world import SimConfig
from crossgrasp.training.config import ObservationSettings, TrainConfig

__all__ = ["make_grasp_env", "make_train_env"]


def make_grasp_env(
    hand, observation: ObservationSettings, objects, seed: int, *, adapter=None, split: str = "train",
    max_steps: int | None = None, env: EnvConfig | None = None, sim: SimConfig | None = None,
):  # fmt: skip
    """GraspEnv over `objects` behind the full transform chain with `observation`'s settings (IBS, hand cloud) and
    `adapter` as the AdapterTransform's module (the Jacobian adapter when None); `env` and `sim` are the episode /
    reward and physics settings (their defaults when None), `max_steps` replaces `env.max_steps` when given."""
    import dataclasses

    from torchrl.envs import TransformedEnv

    from crossgrasp.envs import GraspEnv
    from crossgrasp.transforms import grasp_transforms

    spec = load_hand(hand) if isinstance(hand, str) else hand
    chain = grasp_transforms(
        spec, ibs=observation.ibs, num_surface_points=observation.num_surface_points, drop_intermediates=True,
        seed=seed, adapter=adapter, adapter_joints=observation.adapter_joints,
        key_points_at=observation.key_points_at,
    )  # fmt: skip
    env = env or EnvConfig()
    if max_steps is not None:
        env = dataclasses.replace(env, max_steps=int(max_steps))
    base = GraspEnv(hand=spec, objects=objects, split=split, seed=seed, config=env, sim=sim)
    return TransformedEnv(base, chain)


def make_train_env(config: TrainConfig, objects, seed: int, adapter=None, split: str = "train", max_steps=None):
    """`make_grasp_env` for a recipe (a module-level factory: worker processes of a multi-process collector build
    their env with it)."""
    return make_grasp_env(
        config.hand, config.observation, objects, seed, adapter=adapter, split=split, max_steps=max_steps,
        env=config.env, sim=config.sim,
    )  # fmt: skip


def make_worker_env(learner_pid: int, config: TrainConfig, objects, seed: int, adapter=None):
    """`make_train_env` in a collector's env process, which leaves SIGTERM to the learner.

    A scheduler stops a run with `kill -- -PGID`, which reaches the env processes too. Killed mid-batch, an env
    process leaves the learner waiting on its queue; ignoring SIGTERM there lets the learner finish the batch in
    hand, checkpoint and shut its collector down (a close message, then terminate / kill). Called in the learner's
    own process (`learner_pid`), it changes nothing."""
    import os
    import signal

    if os.getpid() != learner_pid:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    return make_train_env(config, objects, seed, adapter)

"""A quick health check of `GraspEnv` on a hand and an object set (`crossgrasp env check`).

TorchRL's `check_env_specs`, then a few episodes of uniformly random actions: how many steps per second the env runs
(episode resets and lift tests included) and how often each flag of the task was seen.

Example:
    >>> result = check_env("allegro", objects="smoke", episodes=1, max_steps=5, progress=False)
    >>> result.episodes, result.steps <= 5
    (1, True)
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter

import torch

from crossgrasp import keys
from crossgrasp.envs.grasp_env import EnvConfig, GraspEnv

__all__ = ["EnvCheck", "check_env"]


@dataclasses.dataclass(frozen=True)
class EnvCheck:
    """What `check_env` saw.

    Attributes:
        hand, objects: what ran.
        episodes, steps: how much ran.
        steps_per_s: env steps per second, episode resets and lift tests included.
        flags: counts: ``episodes``, ``near_contact_steps`` (a finger with more than 3 IBS points near contact),
            ``collision_steps``, and at the episodes' ends ``stopped``, ``success``, ``object_lost``, ``truncated``.
        non_finite: per observation key, the steps at which it held a NaN or an infinity (a broken hand or object:
            the check fails).
    """

    hand: str
    objects: str
    episodes: int
    steps: int
    steps_per_s: float
    flags: dict[str, int]
    non_finite: dict[str, int] = dataclasses.field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.non_finite


def check_env(
    hand: str = "shadow",
    *,
    objects: str = "smoke",
    split: str = "train",
    episodes: int = 3,
    max_steps: int = 50,
    seed: int = 0,
    progress: bool = True,
) -> EnvCheck:
    """Check the env's specs, then run `episodes` episodes (at most `max_steps` steps each) of random actions.

    Raises:
        ValueError: an unknown hand, object set or split, or a count below its range.
        AssertionError: from `check_env_specs`, when the env's specs and its outputs disagree.
    """
    from torchrl.envs.utils import check_env_specs
    from tqdm import tqdm

    if episodes < 1 or max_steps < 1:
        raise ValueError(f"episodes and max_steps must be >= 1, got {episodes} and {max_steps}")
    env = GraspEnv(
        hand=hand, objects=objects, split=split, seed=seed, config=dataclasses.replace(EnvConfig(), max_steps=max_steps)
    )
    try:
        check_env_specs(env, seed=seed)
        flags: Counter = Counter()
        bad: Counter = Counter()
        g = torch.Generator().manual_seed(seed)
        high = env.action_spec.space.high
        steps, t0 = 0, time.perf_counter()
        bar = tqdm(range(episodes), desc=f"{env.spec.name} on {env.objects.name}", unit="episode", disable=not progress)
        for _ in bar:
            td = env.reset()
            flags["episodes"] += 1
            while True:
                td["action"] = (torch.rand(high.shape, generator=g) * 2 - 1) * high
                td = env.step(td)["next"]
                steps += 1
                for key, value in td.items(include_nested=True, leaves_only=True):
                    if value.is_floating_point() and not bool(torch.isfinite(value).all()):
                        bad[key if isinstance(key, str) else ".".join(key)] += 1
                flags["near_contact_steps"] += int((td[keys.NEAR_CONTACT] > 3).any())
                flags["collision_steps"] += int(td[keys.COLLISION].any())
                if td["done"].item():
                    for key in (keys.STOPPED, keys.SUCCESS, keys.OBJECT_LOST, "truncated"):
                        flags[key] += int(td[key].item())
                    break
        rate = steps / (time.perf_counter() - t0)
        name, objects_name = env.spec.name, env.objects.name
    finally:
        env.close()
    return EnvCheck(
        hand=name,
        objects=objects_name,
        episodes=flags["episodes"],
        steps=steps,
        steps_per_s=rate,
        flags=dict(flags),
        non_finite=dict(bad),
    )

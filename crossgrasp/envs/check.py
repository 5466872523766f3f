"""A quick health check of `GraspEnv` on a hand and an object set (`crossgrasp env check`).

TorchRL's `check_env_specs`, then a few episodes of uniformly random actions: how many steps per second the env runs
(episode resets and lift tests included) and how often each flag of the task was seen. Then the hand closes on (up to
four of) the set's objects in the scripted side grasp (`crossgrasp.sim.scripted`) and the object's peak speed is
measured: the shipped hands move the smoke primitives at <= 1.9 m/s; a hand whose links interpenetrate or whose gains
are wild flings them (a soup can at ~14 m/s was seen), which fails the check.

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

__all__ = ["SPEED_LIMIT", "EnvCheck", "check_env"]

SPEED_LIMIT = 3.0  # m/s: the shipped hands close on the smoke primitives at <= 1.9 m/s peak object speed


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
        closing_speed: per object, its peak linear speed (m/s) while the hand closed on it (scripted side grasp).
        closing_lift: per object, whether that scripted grasp then passed the lift test (information only).
        speed_limit: a closing speed above it fails the check (m/s).
    """

    hand: str
    objects: str
    episodes: int
    steps: int
    steps_per_s: float
    flags: dict[str, int]
    non_finite: dict[str, int] = dataclasses.field(default_factory=dict)
    closing_speed: dict[str, float] = dataclasses.field(default_factory=dict)
    closing_lift: dict[str, bool] = dataclasses.field(default_factory=dict)
    speed_limit: float = float("inf")

    @property
    def flung(self) -> dict[str, float]:
        """The objects the closing hand moved faster than `speed_limit`, with their peak speeds."""
        return {k: v for k, v in self.closing_speed.items() if not v <= self.speed_limit}

    @property
    def ok(self) -> bool:
        return not self.non_finite and not self.flung


def check_env(
    hand: str = "shadow",
    *,
    objects: str = "smoke",
    split: str = "train",
    episodes: int = 3,
    max_steps: int = 50,
    seed: int = 0,
    progress: bool = True,
    closing_objects: int = 4,
    speed_limit: float = SPEED_LIMIT,
) -> EnvCheck:
    """Check the env's specs, then run `episodes` episodes (at most `max_steps` steps each) of random actions, then
    close the hand on the first `closing_objects` objects of the set and measure their peak speed (0: skip).

    Raises:
        ValueError: an unknown hand, object set or split, or a count below its range.
        AssertionError: from `check_env_specs`, when the env's specs and its outputs disagree.
    """
    from torchrl.envs.utils import check_env_specs
    from tqdm import tqdm

    if episodes < 1 or max_steps < 1 or closing_objects < 0 or not speed_limit > 0:
        raise ValueError(
            f"episodes and max_steps must be >= 1, closing_objects >= 0 and speed_limit > 0, got {episodes}, "
            f"{max_steps}, {closing_objects} and {speed_limit}"
        )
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
        speed, lift = _closing_speeds(env, env.objects.names[:closing_objects])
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
        closing_speed=speed,
        closing_lift=lift,
        speed_limit=speed_limit,
    )


def _closing_speeds(env: GraspEnv, names) -> tuple[dict[str, float], dict[str, bool]]:
    """Per object: the peak speed (m/s) while the scripted side grasp closes on it, and whether it then lifts."""
    from crossgrasp.sim.scripted import scripted_side_grasp

    speed, lift = {}, {}
    for name in names:
        env.world.set_object(env.objects.get(name).urdf_path())
        seen: list[float] = []
        closing = scripted_side_grasp(env.world, env.kin, speeds=seen)
        lift[name] = bool(env.world.lift_test(closing).success)
        speed[name] = max(seen)
    return speed, lift

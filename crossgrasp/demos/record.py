"""Record demonstrations from a grasp store: the demo buffer, the expert's success rate, and GIFs of episodes.

`record_demos` runs one interpolated demonstration (`crossgrasp.demos.episodes`) per stored grasp in GraspEnv behind
the chain's observation transforms, and returns the trajectories (ready for `DemoSeededReplay.extend_demos`) with the expert's
statistics: an episode succeeds when the env's stop (close, Q1, lift) at its end passes the lift test.

Example:
    >>> # trajectories, stats = record_demos(load_hand("shadow"), GraspStore("data/grasps", "shadow"), objects)
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable

import numpy as np
from tensordict import TensorDictBase

from crossgrasp import keys
from crossgrasp.demos.episodes import DemoConfig, DemoPlanner, demo_rollout
from crossgrasp.demos.store import GraspStore
from crossgrasp.geometry.ibs import IBSConfig
from crossgrasp.hands import HandKinematics, HandSpec
from crossgrasp.sim.world import SimConfig

__all__ = ["RecordConfig", "make_demo_env", "record_demos"]

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class RecordConfig:
    """What `record_demos` records.

    Attributes:
        grasps_per_object: at most this many grasps per object (the predecessor: at most 20 per training object).
        ibs: the IBS configuration of the recorded observations (the training recipe's).
        num_surface_points: the posed hand cloud for the key point and IBS transforms.
        drop_intermediates: drop the large clouds from the recorded data (what a replay buffer should hold).
        demo: the demonstrations' settings.
        seed: seeds the env.
        sim: the env's physics and lift test (the training recipe's `sim`: the demos' stops run its lift test).
        key_points_at: the joints the observed key points are taken at ("measured" or "target"; the training
            recipe's `observation.key_points_at`).
    """

    grasps_per_object: int = 20
    ibs: IBSConfig = dataclasses.field(default_factory=lambda: IBSConfig(v=10, num_points=512))
    num_surface_points: int = 4000
    drop_intermediates: bool = True
    demo: DemoConfig = dataclasses.field(default_factory=DemoConfig)
    seed: int = 0
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)
    key_points_at: str = "measured"


def make_demo_env(spec: HandSpec, objects, config: RecordConfig):
    """GraspEnv over `objects` behind the chain's observation transforms (the demos act in joint space)."""
    from torchrl.envs import Compose, TransformedEnv

    from crossgrasp.envs import GraspEnv
    from crossgrasp.transforms import AdapterTransform, grasp_transforms

    chain = grasp_transforms(
        spec, ibs=config.ibs, num_surface_points=config.num_surface_points,
        drop_intermediates=config.drop_intermediates, seed=config.seed, key_points_at=config.key_points_at,
    )  # fmt: skip
    observation = [t for t in chain if not isinstance(t, AdapterTransform)]
    return TransformedEnv(GraspEnv(hand=spec, objects=objects, seed=config.seed, sim=config.sim), Compose(*observation))


def record_demos(
    spec: HandSpec,
    store: GraspStore,
    objects,
    config: RecordConfig | None = None,
    *,
    progress: bool = False,
    on_step: Callable | None = None,
    max_episodes: int | None = None,
    start: int = 0,
) -> tuple[list[TensorDictBase], dict]:
    """One demonstration per stored grasp of `objects` (at most `grasps_per_object` each).

    Args:
        spec: the hand (the store's).
        store: the grasps.
        objects: an `ObjectSet`; objects without grasps in the store are skipped.
        config: what to record.
        progress: a progress bar.
        on_step: called with the env after every step (e.g. to render a GIF frame).
        max_episodes: stop after this many episodes.
        start: skip the first `start` episodes of the list (a recording that goes on in blocks).

    Returns:
        (trajectories, stats): stats has episodes, successes, success_rate, steps, seconds, per-object counts and
        one record per episode (object, grasp index, steps, stopped, success, Q1).
    """
    config = config or RecordConfig()
    env = make_demo_env(spec, objects, config)
    planner = DemoPlanner(HandKinematics(spec, num_surface_points=256), config.demo)
    rng = np.random.default_rng(config.seed)  # draws the demonstrations' starts
    done = set(store.done())
    jobs = []
    for name in objects.names:
        if name in done:
            g = store.load(name)
            jobs += [(name, i, g.hand_pose[i], g.q[i]) for i in range(min(len(g), config.grasps_per_object))]
    jobs = jobs[start:]
    if max_episodes is not None:
        jobs = jobs[:max_episodes]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc=f"demos {spec.name}", unit="ep")
    trajectories, per_object, episodes_log = [], {}, []
    successes = steps = 0
    start = time.perf_counter()
    try:
        for name, index, pose, q in jobs:
            traj, plan = demo_rollout(env, planner, name, pose, q, rng=rng, on_step=on_step)
            last = traj[-1]
            ok = bool(last.get(("next", "success")))
            episodes_log.append(
                {"object": name, "grasp": index, "steps": len(traj), "success": ok, "legs": plan.legs,
                 "stopped": bool(last.get(("next", keys.STOPPED))), "q1": float(last.get(("next", keys.Q1)))}
            )  # fmt: skip
            successes += ok
            steps += len(traj)
            n, s = per_object.get(name, (0, 0))
            per_object[name] = (n + 1, s + int(ok))
            trajectories.append(traj)
            if bar is not None:
                bar.set_postfix(success=f"{successes}/{len(trajectories)}")
                bar.update(1)
    finally:
        env.close()
        if bar is not None:
            bar.close()
    episodes = len(trajectories)
    stats = {
        "hand": spec.name,
        "start": config.demo.start,
        "episodes": episodes,
        "successes": successes,
        "success_rate": successes / episodes if episodes else 0.0,
        "steps": steps,
        "mean_steps": steps / episodes if episodes else 0.0,
        "objects": len(per_object),
        "seconds": time.perf_counter() - start,
        "per_object": {k: {"episodes": v[0], "successes": v[1]} for k, v in per_object.items()},
        "per_episode": episodes_log,
    }
    return trajectories, stats

"""A policy on fixed test episodes: the deterministic actor on objects x the 24 fixed test poses, and its summary.

`evaluate_policy(actor, env, episodes)` runs one episode per index of a `split="test"` env (object `index // 24`,
pose `index % 24`, see `crossgrasp.envs.poses.test_poses`) with the policy's deterministic action, and reports the
paper's figures: the success rate over all episodes and the mean Q1 over the successful ones, with one record per
episode. `evaluate_policy_file` does the same from a policy file and a hand name, and stamps the result with what
was evaluated (the files' sha256, the evaluating commit, torch's CPU kernels) so that a result file says what it
measured.

Example:
    >>> test_episodes(2, poses=(0, 5))
    [0, 5, 24, 29]
    >>> summarize_episodes([{"success": True, "q1": 0.2, "stopped": True, "lost": False, "steps": 40}])["success_rate"]
    1.0
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch

from crossgrasp import keys
from crossgrasp.io import json_safe
from crossgrasp.paths import checkout_root, in_checkout

__all__ = [
    "NUM_TEST_POSES",
    "evaluate_policy",
    "evaluate_policy_file",
    "json_safe",
    "reseed_episode",
    "success_interval",
    "summarize_episodes",
    "test_episodes",
]  # fmt: skip

NUM_TEST_POSES = 24  # fixed start poses per test object: 3 elevations x 8 azimuths (crossgrasp.envs.poses)


def test_episodes(num_objects: int, poses: Sequence[int] | None = None) -> list[int]:
    """Test-split episode indices: every object x `poses`, object by object.

    Args:
        num_objects: objects of the test set (the first ones).
        poses: indices into the 24 fixed test poses; None for all of them.

    Returns:
        The episode indices `object * 24 + pose`.

    Raises:
        ValueError: a pose index outside 0..23.
    """
    poses = list(range(NUM_TEST_POSES)) if poses is None else [int(p) for p in poses]
    bad = [p for p in poses if not 0 <= p < NUM_TEST_POSES]
    if bad:
        raise ValueError(f"test pose indices must be in 0..{NUM_TEST_POSES - 1}, got {bad}")
    return [o * NUM_TEST_POSES + p for o in range(int(num_objects)) for p in poses]


test_episodes.__test__ = False  # a library function whose name pytest would otherwise collect where it is imported


def summarize_episodes(records: list[dict]) -> dict:
    """The figures of a set of episode records (those `evaluate_policy` writes).

    Args:
        records: episode records with "success", "q1", "stopped", "lost" and "steps".

    Returns:
        episodes; success_rate (over all episodes); mean_q1 and median_q1 (over the successes; NaN without one);
        stop_rate; mean_steps; lost (episodes whose object left the table).
    """
    n = len(records)
    succ = [r for r in records if r["success"]]
    q1 = [r["q1"] for r in succ]
    return {
        "episodes": n,
        "success_rate": len(succ) / n if n else float("nan"),
        "mean_q1": float(np.mean(q1)) if q1 else float("nan"),
        "median_q1": float(np.median(q1)) if q1 else float("nan"),
        "stop_rate": sum(r["stopped"] for r in records) / n if n else float("nan"),
        "mean_steps": float(np.mean([r["steps"] for r in records])) if n else float("nan"),
        "lost": sum(r["lost"] for r in records),
    }


def success_interval(successes: int, episodes: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a success rate: what `successes` of `episodes` lift tests say about the rate.

    Args:
        successes: successful episodes.
        episodes: all episodes (> 0).
        z: the normal quantile (1.96: 95 %).

    Returns:
        (low, high), clipped to [0, 1]: e.g. (0.0, 0.278) for 0 of 10 and (0.145, 0.201) for 120 of 700.

    Raises:
        ValueError: unless 0 <= successes <= episodes and episodes > 0.
    """
    if episodes <= 0 or not 0 <= successes <= episodes:
        raise ValueError(f"need 0 <= successes <= episodes and episodes > 0, got {successes} of {episodes}")
    p, n = successes / episodes, episodes
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, float(centre - half)), min(1.0, float(centre + half))


def reseed_episode(env, seed: int, index: int) -> None:
    """Seed every random stream a test episode draws from, from (`seed`, episode `index`).

    The streams are the GraspEnv's (start pose, surface points, the stop draw), torch's, and that of each transform
    with a `reseed` (IBS resampling, depth and contact-map point picking). The episode's outcome then no longer
    depends on the episodes run before it, so a split evaluated in pieces gives the records of the split run whole.

    Args:
        env: a TransformedEnv over a GraspEnv.
        seed: the evaluation's episode seed.
        index: the episode's index in the test split.
    """
    state = int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])
    env.base_env.rng = np.random.default_rng(state)
    torch.manual_seed(state)
    pending = [getattr(env, "transform", None)]
    while pending:
        t = pending.pop()
        if t is None:
            continue
        pending.extend(getattr(t, "transforms", []))
        if callable(getattr(t, "reseed", None)):
            t.reseed(state)


def evaluate_policy(
    actor,
    env,
    episodes: Sequence[int],
    *,
    progress: bool = False,
    desc: str = "eval",
    frames: Callable | None = None,
    episode_seed: int | None = None,
) -> dict:
    """Run `actor` deterministically on the test episodes `episodes` of `env`.

    Args:
        actor: the policy module (a TensorDictModule writing "action").
        env: a TransformedEnv over a `GraspEnv(split="test")`.
        episodes: test episode indices (`test_episodes`).
        progress: show a progress bar.
        desc: the progress bar's label.
        frames: a function of the `GraspWorld` returning an image (e.g. `crossgrasp.viz.episode.follow_object`);
            each record then holds the episode's frames under "frames" (one per step, after the step).
        episode_seed: `reseed_episode` before each episode, so that a split evaluated in chunks gives the same
            records as the split evaluated whole. None: one random stream runs through the episodes, and an
            episode's figures depend on those before it.

    Returns:
        `summarize_episodes` of the records, and the records under "records": object, pose, success, q1, stopped,
        lost, steps, return (and frames).

    Raises:
        ValueError: `env` is not over a test-split GraspEnv.
    """
    from torchrl.envs.utils import ExplorationType, set_exploration_type
    from tqdm.auto import tqdm

    base = env.base_env
    if getattr(base, "split", None) != "test":
        raise ValueError("evaluate_policy needs an env over GraspEnv(split='test')")
    records = []
    bar = tqdm(list(episodes), desc=desc, unit="episode", disable=not progress)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for index in bar:
            if episode_seed is not None:
                reseed_episode(env, episode_seed, index)
            base.set_test_episode(index)
            shots: list = []
            callback = None if frames is None else (lambda e, _td, shots=shots: shots.append(frames(e.base_env.world)))
            td = env.rollout(base.cfg.max_steps + 1, actor, break_when_any_done=True, callback=callback)
            last = td["next"][-1]
            records.append(
                {
                    "object": base.object_name,
                    "pose": int(index) % NUM_TEST_POSES,
                    "success": bool(last[keys.SUCCESS]),
                    "q1": float(last[keys.Q1]),
                    "stopped": bool(last[keys.STOPPED]),
                    "lost": bool(last[keys.OBJECT_LOST]),
                    "steps": int(td.shape[0]),
                    "return": float(td["next", "reward"].sum()),
                    **({"frames": shots} if frames is not None else {}),
                }
            )
            done = sum(r["success"] for r in records)
            bar.set_postfix(success=f"{done}/{len(records)}")
    return {**summarize_episodes(records), "records": records}


def evaluate_policy_file(
    policy: str | Path,
    hand: str,
    *,
    adapter: str | Path | None = None,
    objects: str = "ycb",
    object_limit: int | None = None,
    poses: Sequence[int] | None = None,
    max_steps: int = 200,
    seed: int = 12345,
    progress: bool = False,
    gif: str | Path | None = None,
    episodes_of: Sequence[int] | None = None,
    episode_seed: int | None = None,
    root: str | Path | None = None,
    lift_procedure: str = "grip",
) -> dict:
    """A policy file (`crossgrasp.training.policy`) on the fixed test episodes of `objects` with `hand`.

    The env uses the observation settings the policy was trained with; the policy drives the hand through `adapter`.

    Args:
        policy: the policy file.
        hand: a hand name or YAML path.
        adapter: a learned adapter checkpoint; None for the Jacobian adapter.
        objects: the object set.
        object_limit: only the first this many objects of the set.
        poses: indices into the 24 fixed test poses; None for all.
        max_steps: the episode length cap.
        seed: the env's seed.
        progress: show a progress bar.
        gif: write the first successful episode (else the first) there as an animated GIF, from a camera following
            the object.
        episodes_of: only these object indices of the (limited) set.
        episode_seed: seed each episode on its own (`reseed_episode`), so that any subset of the episodes gives the
            records it has in the whole.
        root: the checkout that the paths in the result are relative to (default: `checkout_root()`).
        lift_procedure: the lift test of the env's stop (`SimConfig.lift_procedure`; "legacy" for records made
            before it was a setting).

    Returns:
        `evaluate_policy`'s result with what was evaluated: the settings above, the policy's training meta
        (trained_on, policy_counters, policy_code), policy_sha256 and adapter_sha256, eval_code (the checkout's commit
        as the episodes start), torch_cpu_capability (the CPU kernels torch ran: records computed with other
        kernels differ in the last bits, and so do the trajectories that follow), eval_seconds. Paths (policy,
        adapter, gif) are relative to `root` when inside it.
    """
    from crossgrasp.adaptation.checkpoint import load_adapter
    from crossgrasp.hands import load_hand
    from crossgrasp.objects import load_object_set
    from crossgrasp.provenance import code_version, file_sha256
    from crossgrasp.sim.world import SimConfig
    from crossgrasp.training.config import ObservationSettings
    from crossgrasp.training.env import make_grasp_env
    from crossgrasp.training.policy import load_policy, read_policy

    root = checkout_root() if root is None else Path(root)
    code = code_version()  # the checkout as the episodes start
    payload = read_policy(policy)
    obs = ObservationSettings.from_dict(payload["observation"])
    spec = load_hand(hand)
    module = load_adapter(adapter, spec) if adapter else None
    objs = load_object_set(objects)
    if object_limit is not None:
        objs = objs.subset(objs.names[:object_limit])
    sim = SimConfig(lift_procedure=lift_procedure)
    env = make_grasp_env(spec, obs, objs, seed, adapter=module, split="test", max_steps=max_steps, sim=sim)
    try:
        actor = load_policy(policy, spec, example=env.reset())
        episodes = test_episodes(len(objs), poses)
        if episodes_of is not None:
            episodes = [e for e in episodes if e // NUM_TEST_POSES in set(episodes_of)]
        from crossgrasp.viz.episode import ending, episode_gif, follow_object

        start = time.perf_counter()
        result = evaluate_policy(
            actor, env, episodes, progress=progress, desc=f"eval {spec.name}", frames=follow_object if gif else None,
            episode_seed=episode_seed,
        )  # fmt: skip
        result["eval_seconds"] = time.perf_counter() - start
    finally:
        env.close()
    if gif:
        records = result["records"]
        best = next((r for r in records if r["success"]), records[0])
        episode_gif(
            best["frames"], gif, title=f"policy on {spec.name} | {best['object']} pose {best['pose']}",
            ending=ending(best), hold=8,
        )  # fmt: skip
        result["gif"] = {
            "path": in_checkout(gif, root), "object": best["object"], "pose": best["pose"], "success": best["success"],
        }  # fmt: skip
        for r in records:
            r.pop("frames")
    meta = payload["meta"]
    return {
        "policy": in_checkout(policy, root), "hand": spec.name,
        "adapter": in_checkout(adapter, root) if adapter else "jacobian", "objects": objects,
        "object_limit": object_limit, "poses": None if poses is None else list(poses), "max_steps": max_steps,
        "seed": seed, "episode_seed": episode_seed, "lift_procedure": lift_procedure, "trained_on": meta.get("hand"), "policy_counters": meta.get("counters"),
        "policy_code": meta.get("code"), "eval_code": code, "policy_sha256": file_sha256(policy),
        "adapter_sha256": file_sha256(adapter) if adapter else None,
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(), **result,
    }  # fmt: skip

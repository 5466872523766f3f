"""Evaluation of a policy: the deterministic actor on fixed test episodes (objects x the 24 fixed test poses).

`evaluate_policy(actor, env, episodes)` runs one episode per index of a `split="test"` env (object `index // 24`,
pose `index % 24`, see `crossgrasp.envs.poses.test_poses`) with the policy's deterministic action, and reports the
paper's figures: the success rate over all episodes and the mean Q1 over the successful ones
(../shared/PAPER_FACTS.md section 6), with one record per episode.

Example:
    >>> test_episodes(2, poses=(0, 5))
    [0, 5, 24, 29]
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
import torch

from crossgrasp import keys

__all__ = [
    "evaluate_policy",
    "evaluate_policy_file",
    "json_safe",
    "success_interval",
    "summarize_episodes",
    "test_episodes",
]  # fmt: skip


def test_episodes(num_objects: int, poses: Sequence[int] | None = None) -> list[int]:
    """Test-split episode indices: every object x `poses` (indices into the 24 fixed poses; None: all)."""
    poses = list(range(24)) if poses is None else [int(p) for p in poses]
    bad = [p for p in poses if not 0 <= p < 24]
    if bad:
        raise ValueError(f"test pose indices must be in 0..23, got {bad}")
    return [o * 24 + p for o in range(int(num_objects)) for p in poses]


def json_safe(x):
    """`x` with every non-finite float replaced by None (strict JSON has no NaN)."""
    if isinstance(x, float) and not np.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    return x


def summarize_episodes(records: list[dict]) -> dict:
    """Success rate (all episodes), mean / median Q1 (successes), stop rate and mean episode length."""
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
    """Wilson score interval of a success rate (95 % for the default z): what `successes` of `episodes` lift tests
    say about the rate, e.g. (0.0, 0.278) for 0 of 10 and (0.145, 0.201) for 120 of 700."""
    if episodes <= 0 or not 0 <= successes <= episodes:
        raise ValueError(f"need 0 <= successes <= episodes and episodes > 0, got {successes} of {episodes}")
    p, n = successes / episodes, episodes
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, float(centre - half)), min(1.0, float(centre + half))


def reseed_episode(env, seed: int, index: int) -> None:
    """Seed every random stream a test episode draws from, from (`seed`, episode `index`): the GraspEnv's (start
    pose, surface points, the stop draw), torch's, and each transform's that has a `reseed` (IBS resampling, depth
    and contact-map point picking). The episode's outcome then no longer depends on the episodes run before it."""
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
    frames=None,
    episode_seed: int | None = None,
) -> dict:
    """Run `actor` deterministically on the test episodes `episodes` of `env` (a TransformedEnv over a
    `GraspEnv(split="test")`); returns `summarize_episodes` plus the per-episode records under "records".

    `frames`: a function of the `GraspWorld` returning an image (e.g. `crossgrasp.viz.episode.follow_object`); each
    record then holds the episode's frames under "frames" (one per step, after the step).

    `episode_seed`: `reseed_episode` before each episode, so that a split evaluated in chunks gives the same records
    as the split evaluated whole. None (the default, and every evaluation in RESULTS.md so far): one stream runs
    through the episodes, and an episode's figures depend on those before it."""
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
                    "pose": int(index) % 24,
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
    policy: str,
    hand: str,
    *,
    adapter: str | None = None,
    objects: str = "ycb",
    object_limit: int | None = None,
    poses: Sequence[int] | None = None,
    max_steps: int = 200,
    seed: int = 12345,
    progress: bool = False,
    gif: str | None = None,
    episodes_of: Sequence[int] | None = None,
    episode_seed: int | None = None,
) -> dict:
    """A policy file (`crossgrasp.training.policy`) on the fixed test episodes of `objects` with `hand`, through
    `adapter` (a learned adapter checkpoint; None: the Jacobian adapter), with the observation settings the policy was
    trained with. Returns `evaluate_policy`'s result with what was evaluated (the policy's and adapter's sha256, the
    evaluating commit). `gif`: write the first successful
    episode (else the first) there as an animated GIF (frames from a camera following the object). `episodes_of`:
    only these object indices of the (limited) set. `episode_seed`: each episode seeded on its own
    (`reseed_episode`), so that any subset of episodes gives the records it has in the whole."""
    from crossgrasp.adaptation.checkpoint import load_adapter
    from crossgrasp.hands import load_hand
    from crossgrasp.objects import load_object_set
    from crossgrasp.provenance import code_version, file_sha256
    from crossgrasp.training.config import ObservationSettings
    from crossgrasp.training.env import make_grasp_env
    from crossgrasp.training.policy import load_policy, read_policy

    code = code_version()  # the checkout as the episodes start
    payload = read_policy(policy)
    obs = ObservationSettings.from_dict(payload["observation"])
    spec = load_hand(hand)
    module = load_adapter(adapter, spec) if adapter else None
    objs = load_object_set(objects)
    if object_limit is not None:
        objs = objs.subset(objs.names[:object_limit])
    env = make_grasp_env(spec, obs, objs, seed, adapter=module, split="test", max_steps=max_steps)
    try:
        actor = load_policy(policy, spec, example=env.reset())
        episodes = test_episodes(len(objs), poses)
        if episodes_of is not None:
            episodes = [e for e in episodes if e // 24 in set(episodes_of)]
        from crossgrasp.viz.episode import follow_object, save_gif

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
        shots = best["frames"]
        save_gif(shots[::2] + [shots[-1]] * 8, gif, fps=15)
        result["gif"] = {"path": str(gif), "object": best["object"], "pose": best["pose"], "success": best["success"]}
        for r in records:
            r.pop("frames")
    meta = payload["meta"]
    return {
        "policy": str(policy), "hand": spec.name, "adapter": adapter or "jacobian", "objects": objects,
        "object_limit": object_limit, "poses": None if poses is None else list(poses), "max_steps": max_steps,
        "seed": seed, "episode_seed": episode_seed, "trained_on": meta.get("hand"), "policy_counters": meta.get("counters"),
        "policy_code": meta.get("code"), "eval_code": code, "policy_sha256": file_sha256(policy),
        "adapter_sha256": file_sha256(adapter) if adapter else None, **result,
    }  # fmt: skip

"""Does a policy reach and stop on the training objects when its actions are sampled, as SAC's episodes are?

    python benchmarks/policy_exploration.py --policy runs/train/cpu-v5/policies/0000000000/policy.pt \\
        --episodes 4 --out benchmarks/results/policy_exploration.json

Runs the Shadow hand on the `cpu` recipe's training env (the grasp store's objects, the env's own start distribution,
env seed `--seed`) for `--episodes` episodes with the policy's deterministic action and again, from the same env seed
and torch seed, with sampled actions (TorchRL's RANDOM exploration, what the training collector uses). Per episode:
steps, steps on which some component touched (reward above the step penalty), whether it stopped and lifted. Also the
policy's spread on 256 demo states (mean pre-tanh `scale` per action group) and its log-probability there.
"""

from __future__ import annotations

import argparse
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", type=Path, required=True)
    ap.add_argument(
        "--adapter", type=Path, default=None, help="default: adapter.pt beside the policy, else the shipped"
    )
    ap.add_argument("--recipe", type=Path, default=ROOT / "recipes" / "train" / "cpu.yaml")
    ap.add_argument("--demos", type=Path, default=ROOT / "runs" / "demos" / "shadow_cpu_buffer")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--seed", type=int, default=777)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()

    import torch
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from crossgrasp import keys
    from crossgrasp.adaptation.checkpoint import load_adapter
    from crossgrasp.hands import load_hand
    from crossgrasp.layout import ActionLayout
    from crossgrasp.training import load_train_config
    from crossgrasp.training.builders import make_objects
    from crossgrasp.training.env import make_train_env
    from crossgrasp.training.policy import load_policy
    from crossgrasp.training.replay import DemoSeededReplay

    torch.set_num_threads(1)
    cfg = load_train_config(args.recipe)
    spec = load_hand(cfg.hand)
    objects = make_objects(cfg, spec)
    adapter = args.adapter or args.policy.parent / "adapter.pt"
    if not adapter.exists():
        adapter = ROOT / "checkpoints" / "policy" / "shadow_cpu" / "adapter.pt"
    module = load_adapter(adapter, spec)
    result = {"policy": str(args.policy), "adapter": str(adapter), "episodes": args.episodes, "seed": args.seed}
    for mode, name in ((ExplorationType.DETERMINISTIC, "deterministic"), (ExplorationType.RANDOM, "sampled")):
        env = make_train_env(cfg, objects, seed=args.seed, adapter=module)
        actor = load_policy(args.policy, spec, example=env.reset())
        torch.manual_seed(0)
        rows = []
        for _ in range(args.episodes):
            with torch.no_grad(), set_exploration_type(mode):
                tr = env.rollout(cfg.env.max_steps, actor, break_when_any_done=True)
            nxt = tr["next"]
            rows.append(
                {
                    "steps": len(tr),
                    "touching_steps": int((nxt["reward"].squeeze(-1) > cfg.env.step_penalty).sum()),
                    "stopped": bool(nxt[keys.STOPPED][-1]),
                    "success": bool(nxt[keys.SUCCESS][-1]),
                }
            )
        env.close()
        result[name] = {
            "stopped": sum(r["stopped"] for r in rows),
            "lifted": sum(r["success"] for r in rows),
            "per_episode": rows,
        }
        print(
            name, result[name]["stopped"], "of", args.episodes, "stopped;", result[name]["lifted"], "lifted", flush=True
        )
    if args.demos.exists():
        src = DemoSeededReplay(env_capacity=1, demo_capacity=cfg.replay.demo_capacity)
        src.load(args.demos, parts=("demo",))
        batch = src.demo.sample(256)
        actor = load_policy(args.policy, spec, example=batch[:1].clone())
        with torch.no_grad():
            out = actor(batch.exclude("action").clone())
        s, sc = ActionLayout.policy_slices(spec.num_fingers), out["scale"]
        result["spread"] = {
            "key_points": float(sc[:, s.keypoints].mean()), "translation": float(sc[:, s.dp].mean()),
            "rotation": float(sc[:, s.dr].mean()), "stop": float(sc[:, s.stop].mean()),
            "log_prob": float(out["action_log_prob"].mean()),
        }  # fmt: skip
        print("spread", result["spread"])
    if args.out:
        from crossgrasp.io import atomic_write_json

        atomic_write_json(args.out, result)


if __name__ == "__main__":
    main()

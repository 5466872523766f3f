"""What does a run's critic say about stopping, at the states where episodes did stop?

    python benchmarks/critic_probe.py --run runs/train/cpu-v4 --out benchmarks/results/critic_probe_v4.json
    python benchmarks/critic_probe.py --run runs/train/cpu-v4 --fit 1500 --terminal-share 0.125 \\
        --out benchmarks/results/critic_probe_v4_fit.json

Loads the run's checkpoint (`--recipe` with `checkpoint.out=RUN` and the demo buffer it was seeded from) and, for each
replay buffer (the policy's own "env" transitions and the "demo" ones): how many episodes ended with a stop, the mean
reward of those stops (the lift test's 1000 Q1 + 150 success - 4) and the share of them above 100, and at up
to 64 of those stop states and 64 states that went on: the critic's Q (the minimum over its two nets, what SAC's actor
climbs) of the buffer's own action, and of the actor's deterministic action with the stop coordinate set to +1 (stop
whenever allowed) and to -1 (never stop). A critic that is right where episodes stop has Q(data action) near the stop
reward and Q(stop = +1) > Q(stop = -1) where stopping paid.

`--fit N` first trains the critic alone for N updates on the run's replay (batches of `sac.batch_size`, the share
`--terminal-share` of each buffer's part drawn from its terminal transitions: the replay is built with
`sac.terminal_share`, `DemoSeededReplay.sample`), then probes again: does the critic's error at the stops come from how
rarely it sees them?
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def probe(run, name: str, n: int = 64) -> dict:
    """The figures of the module docstring for buffer `name` ("env" or "demo") of `run` (a `TrainingRun`)."""
    import torch
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    buf = getattr(run.replay, name)
    size = len(buf)
    stored = buf.storage[:size].select("action", ("next", "reward"), ("next", "terminated"))
    action, reward = stored["action"], stored["next", "reward"].reshape(size)
    ended = stored["next", "terminated"].reshape(size)
    stopped = ended & (action[:, -1] > 0)  # stops, not objects lost (the stop value decides with rand < a_s)
    going = torch.nonzero(~ended).flatten()
    g = torch.Generator().manual_seed(0)
    sets = {
        "stop_states": torch.nonzero(stopped).flatten()[:n],
        "go_on_states": going[torch.randperm(len(going), generator=g)[:n]],
    }
    out = {
        "transitions": size,
        "terminal": int(ended.sum()),
        "stops": int(stopped.sum()),
        "stop_reward_mean": float(reward[stopped].mean()) if stopped.any() else None,
        "stops_reward_over_100": float((reward[stopped] > 100).float().mean()) if stopped.any() else None,
    }
    loss = run.loss
    for label, idx in sets.items():
        if not len(idx):
            continue
        batch = buf.storage[idx]
        obs = batch.exclude("action", "loc", "scale", "sample_log_prob", "next")
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            act = run.actor(obs.clone()).get("action")
            qs = {}
            for key, a in (("q_data_action", batch["action"]), ("q_stop_plus", act), ("q_stop_minus", act)):
                a = a.clone()
                if key != "q_data_action":
                    a[:, -1] = 1.0 if key == "q_stop_plus" else -1.0
                q = []
                for params in loss.qvalue_network_params.unbind(0):
                    with params.to_module(loss.qvalue_network):
                        q.append(loss.qvalue_network(obs.clone().set("action", a)).get("state_action_value"))
                qs[key] = torch.stack(q).min(0).values.reshape(-1)
        out[label] = {
            "n": len(idx),
            "policy_stop_value": float(act[:, -1].mean()),
            "reward": float(reward[idx].mean()),
            **{k: float(v.mean()) for k, v in qs.items()},
            "share_stop_preferred": float((qs["q_stop_plus"] > qs["q_stop_minus"]).float().mean()),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, required=True, help="a training run's folder (its checkpoint.pt)")
    ap.add_argument("--recipe", type=Path, default=ROOT / "recipes" / "train" / "cpu.yaml")
    ap.add_argument("--demos", type=Path, default=ROOT / "runs" / "demos" / "shadow_cpu_buffer")
    ap.add_argument("--fit", type=int, default=0, help="critic-only updates before probing again")
    ap.add_argument("--terminal-share", type=float, default=0.0)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()

    import torch
    from tqdm import tqdm

    from crossgrasp.training import build_run, load_train_config

    torch.set_num_threads(1)
    overrides = [
        f"checkpoint.out={args.run}", f"demos.from_replay={args.demos}", "sac.bc_updates=0", "log.wandb=false",
        f"sac.terminal_share={args.terminal_share}",
    ]  # fmt: skip
    run = build_run(load_train_config(args.recipe, overrides))
    run.state.load(run)
    counters = run.state.counters
    result = {"run": str(args.run), "frames": counters["frames"], "updates": counters["updates"]}
    result["before"] = {name: probe(run, name) for name in ("env", "demo")}
    if args.fit:
        opt, t0, losses = run.optim["critic"], time.perf_counter(), []
        for _ in tqdm(range(args.fit), desc="critic fit"):
            batch = run.replay.sample(run.config.sac.batch_size)  # stratified by sac.terminal_share
            loss, _ = run.loss.qvalue_v2_loss(batch)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            run.updater.step()
            losses.append(float(loss.detach()))
        result["fit"] = {
            "updates": args.fit,
            "terminal_share": args.terminal_share,
            "seconds": time.perf_counter() - t0,
            "loss_first_50": sum(losses[:50]) / min(50, len(losses)),
            "loss_last_50": sum(losses[-50:]) / min(50, len(losses)),
        }
        result["after"] = {name: probe(run, name) for name in ("env", "demo")}
    text = json.dumps(result, indent=1)
    print(text)
    if args.out:
        from crossgrasp.io import atomic_write_text

        atomic_write_text(args.out, text + "\n")


if __name__ == "__main__":
    main()

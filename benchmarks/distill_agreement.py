"""A distillation run's student against the teacher's labels on the states of the round after its own, per hand.

    python benchmarks/distill_agreement.py runs/distill/cpu_v3 --out benchmarks/results/distill/cpu_v3_agreement.json

Round k's snapshot (``policies/round-k/policy.pt``) never trained on round k + 1's states, which the student of round k
collected (with the teacher acting a share of the steps): `crossgrasp.training.distill.label_agreement` of the
snapshot on them is its agreement with the teacher where it goes itself. A run made since that figure is in its
history (``collect.agreement``); this reads it back from the buffers of a run made before (the states of each round
are the slices between the buffer sizes the history records, which holds while no buffer has wrapped).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from common import machine_info

from crossgrasp.io import atomic_write_json


def main() -> int:
    import torch
    from tensordict import TensorDict

    from crossgrasp.config import load_config
    from crossgrasp.hands import load_hand
    from crossgrasp.models.factory import action_bounds
    from crossgrasp.objects import load_object_set
    from crossgrasp.training.bc import BCLoss
    from crossgrasp.training.distill import DistillConfig, label_agreement
    from crossgrasp.training.env import make_grasp_env
    from crossgrasp.training.policy import load_policy, read_policy

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="a distillation run folder (history.json, buffer/, policies/)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    history = json.loads((args.run / "history.json").read_text())
    first = read_policy(args.run / "policies" / "round-000" / "policy.pt")
    config = load_config(DistillConfig, data=first["meta"]["recipe"])
    capacity = config.buffer_capacity
    rows: dict[int, dict] = {}
    for name in config.hands:
        spec = load_hand(name)
        env = make_grasp_env(spec, config.observation, load_object_set(config.objects).subset(["blob_000"]), 0)
        example = env.reset()
        env.close()
        storage = TensorDict.load_memmap(args.run / "buffer" / spec.name / "storage")
        for k in range(len(history) - 1):
            a, b = history[k]["collect"]["states"][name], history[k + 1]["collect"]["states"][name]
            if b >= capacity:
                break  # the buffer wrapped: the slices no longer hold the rounds
            actor = load_policy(args.run / "policies" / f"round-{k:03d}" / "policy.pt", spec, example=example)
            loss = BCLoss(
                actor,
                action_bounds(spec, config.model),
                stop_weight=config.rounds.stop_weight,
                balance_parts=config.rounds.balance_parts,
            )
            with torch.no_grad():
                got = label_agreement(loss, storage[a:b].exclude("index"))
            rows.setdefault(k + 1, {})[name] = got
            print(f"round {k + 1} {name:<11} " + " ".join(f"{key} {v:.3f}" for key, v in got.items()), flush=True)
    result = {
        "machine": machine_info(), "run": str(args.run), "recipe": config.out,
        "note": "round r: the snapshot of round r - 1 on the states collected in round r (never trained on)",
        "rounds": rows,
    }  # fmt: skip
    if args.out:
        atomic_write_json(args.out, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

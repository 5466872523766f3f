"""Training throughput of a recipe: env frames/s with 1 and 2 env workers, SAC and adapter updates/s, bytes per
stored transition and the replay budget it implies.

    python benchmarks/bench_training.py                               # recipes/train/cpu.yaml
    python benchmarks/bench_training.py --frames 400 --updates 100 --json > benchmarks/results/training.json

Measured (each in the same process, one after another):
- `frames_per_s`: a TorchRL collector over GraspEnv + the recipe's transform chain, the recipe's actor acting (no
  updates in between), `--frames` frames after a warm-up batch; with `workers` = 1 in this process, with 2 in two env
  processes (`MultiSyncCollector`).
- `sac_updates_per_s`: `Trainer.update` (SACLoss + SoftUpdate + 3 optimisers) at the recipe's batch size on the
  replay filled by the collection above (adapter updates excluded); `adapter_updates_per_s`: the co-trained adapter's
  update alone.
- `transition_kib`: one stored transition (the replay's keys), and `replay_gib` = that x (env + demo capacity).
- `train frames/s, one process (estimated)`: collection and the recipe's updates (SAC and adapter) alternating in
  one process, from the rates above; then measured, as `Trainer.run` for `--train-frames` frames (its
  `train_seconds`, which leaves out construction and the final checkpoint): in process (`collector.sync: true`,
  one worker) and with one asynchronous env process beside the learner (`collector.sync: false`).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import torch
from common import machine_info, report

ROOT = Path(__file__).resolve().parent.parent


def collect_rate(trainer, frames: int) -> tuple[float, object]:
    """Frames per second of `trainer`'s collector (first batch untimed), and the data collected."""
    collector = trainer.make_collector(frames + trainer.cfg.collector.frames_per_batch)
    it = iter(collector)
    batches = [next(it)]  # warm-up: env construction in workers, first IBS compile
    t0 = time.perf_counter()
    n = 0
    while n < frames:
        b = next(it)
        batches.append(b)
        n += b.numel()
    dt = time.perf_counter() - t0
    collector.shutdown()
    return n / dt, torch.cat([b.reshape(-1) for b in batches])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recipe", default=str(ROOT / "recipes" / "train" / "cpu.yaml"))
    ap.add_argument("--frames", type=int, default=400, help="timed frames per collector")
    ap.add_argument("--updates", type=int, default=60, help="timed SAC updates")
    ap.add_argument("--threads", type=int, default=1, help="torch threads of the learner")
    ap.add_argument("--train-frames", type=int, default=400, help="frames of each measured training run (0: skip)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("overrides", nargs="*", help="section.field=value recipe overrides")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from crossgrasp.training import Trainer, load_train_config
    from crossgrasp.training.replay import transition_bytes

    out = Path(os.environ.get("TMPDIR", "/tmp")) / "bench_training"
    base = [f"checkpoint.out={out}", "demos.episodes=0", "eval.every_frames=0", "log.wandb=false",
            "collector.frames_per_batch=100", "sac.init_random_frames=0", *args.overrides]  # fmt: skip
    cfg = load_train_config(args.recipe, base)
    rows = []
    trainer = Trainer(cfg)
    rate1, data = collect_rate(trainer, args.frames)
    rows.append({"what": "env frames/s, 1 worker (in process)", "value": rate1})
    trainer2 = Trainer(load_train_config(args.recipe, [*base, "collector.workers=2"]))
    rate2, _ = collect_rate(trainer2, args.frames)
    rows.append({"what": "env frames/s, 2 env processes", "value": rate2})
    del trainer2

    trainer.replay.extend(data.select(*trainer.keys))
    trainer.counters["frames"] = len(data)
    trainer.counters["adapter_updates"] = 10**9  # SAC alone
    for _ in range(3):
        trainer.update()
    t0 = time.perf_counter()
    for _ in range(args.updates):
        trainer.update()
    sac = args.updates / (time.perf_counter() - t0)
    rows.append({"what": f"SAC updates/s (batch {cfg.sac.batch_size})", "value": sac})
    ada = float("nan")
    if trainer.cotrain is not None:
        batch = trainer.replay.sample(cfg.sac.batch_size)
        for _ in range(3):
            trainer.cotrain.update(batch)
        t0 = time.perf_counter()
        for _ in range(args.updates * 2):
            trainer.cotrain.update(batch)
        ada = 2 * args.updates / (time.perf_counter() - t0)
        rows.append({"what": f"adapter updates/s (batch {trainer.cotrain.cfg.batch})", "value": ada})
    kib = transition_bytes(trainer.replay.env.storage[: len(data)]) / 1024
    rows.append({"what": "KiB per stored transition", "value": kib})
    gib = kib * (cfg.replay.env_capacity + cfg.replay.demo_capacity) / 2**20
    rows.append(
        {"what": f"replay at capacity ({cfg.replay.env_capacity} + {cfg.replay.demo_capacity}), GiB", "value": gib}
    )
    per_frame = 1 / rate1 + cfg.sac.updates_per_frame / sac
    if trainer.cotrain is not None and cfg.adapter.trained:
        per_frame += cfg.adapter.updates_per_frame / ada
    rows.append({"what": "train frames/s, one process (estimated)", "value": 1 / per_frame})
    if args.train_frames:
        for label, extra in (
            ("in process", ["collector.sync=true"]),
            ("1 async env process", ["collector.sync=false"]),
        ):
            run_cfg = load_train_config(
                args.recipe, [*base, *extra, f"collector.total_frames={args.train_frames}", f"checkpoint.out={out}_run"]
            )
            t = Trainer(run_cfg)
            res = t.run()
            rows.append({"what": f"train frames/s, {label} (measured)", "value": res["frames"] / res["train_seconds"]})
            rows.append(
                {"what": f"  SAC updates/s during it ({label})", "value": res["updates"] / res["train_seconds"]}
            )
    meta = machine_info(
        recipe=str(Path(args.recipe).relative_to(ROOT)) if Path(args.recipe).is_relative_to(ROOT) else args.recipe,
        overrides=args.overrides, frames=args.frames, updates=args.updates, learner_threads=args.threads,
        train_frames=args.train_frames,
        ibs=f"v={cfg.observation.ibs_v}, n={cfg.observation.ibs_points}",
    )  # fmt: skip
    report(meta, "training", rows, [("what", "measure", "{}"), ("value", "value", "{:.3g}")], args.json)


if __name__ == "__main__":
    main()

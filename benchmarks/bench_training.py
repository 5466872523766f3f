"""Training throughput of a recipe: env frames/s with 1 and 2 env workers, SAC and adapter updates/s, bytes per
stored transition and the replay budget it implies.

    python benchmarks/bench_training.py                               # recipes/train/cpu.yaml
    python benchmarks/bench_training.py --frames 400 --updates 100 --json > benchmarks/results/training.json

Measured (each in the same process, one after another):
- `frames_per_s`: a TorchRL collector over GraspEnv + the recipe's transform chain, the recipe's actor acting (no
  updates in between), `--frames` frames after a warm-up batch; with `workers` = 1 in this process, with 2 in two env
  processes (`MultiSyncCollector`).
- `sac_updates_per_s`: `crossgrasp.training.loop.sac_update` (SACLoss + SoftUpdate + 3 optimisers) at the recipe's
  batch size on the replay filled by the collection above (adapter updates excluded); `adapter_updates_per_s`: the
  co-trained adapter's update alone.
- `transition_kib`: one stored transition (the replay's keys), and `replay_gib` = that x (env + demo capacity).
- `train frames/s, one process (estimated)`: collection and the recipe's updates (SAC and adapter) alternating in
  one process, from the rates above; then measured, as `crossgrasp.training.train` for `--train-frames` frames (its
  `train_seconds`, which leaves out construction and the final checkpoint): in process (`collector.sync: true`,
  one worker) and with one asynchronous env process beside the learner (`collector.sync: false`).
"""

from __future__ import annotations

import argparse
import functools
import os
import time
from pathlib import Path

import torch
from common import machine_info, report

ROOT = Path(__file__).resolve().parent.parent


def make_collector(run, total_frames: int):
    """The recipe's collector for `run` (as `crossgrasp.training.train` builds it): in process over the run's own env
    with one worker, else in `collector.workers` env processes, each its own seed."""
    from crossgrasp.training.collector import make_collector as make
    from crossgrasp.training.env import make_worker_env

    cfg, c = run.config, run.config.collector
    if c.workers == 1 and c.backend == "local" and c.sync:
        factories = [lambda: run.env]
    else:
        factories = [
            functools.partial(make_worker_env, os.getpid(), cfg, run.objects, cfg.seed + 1000 + i, run.adapter_module)
            for i in range(c.workers)
        ]
    return make(c, run.actor, factories, total_frames=total_frames, init_random_frames=cfg.sac.init_random_frames)


def collect_rate(run, frames: int) -> tuple[float, object]:
    """Frames per second of `run`'s collector (first batch untimed), and the data collected."""
    collector = make_collector(run, frames + run.config.collector.frames_per_batch)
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
    from crossgrasp.training import build_run, load_train_config, stored_keys, train
    from crossgrasp.training.loop import sac_update
    from crossgrasp.training.replay import transition_bytes

    out = Path(os.environ.get("TMPDIR", "/tmp")) / "bench_training"
    base = [f"checkpoint.out={out}", "demos.episodes=0", "eval.every_frames=0", "log.wandb=false",
            "collector.frames_per_batch=100", "sac.init_random_frames=0", *args.overrides]  # fmt: skip
    cfg = load_train_config(args.recipe, base)
    rows = []
    run = build_run(cfg)
    rate1, data = collect_rate(run, args.frames)
    rows.append({"what": "env frames/s, 1 worker (in process)", "value": rate1})
    run2 = build_run(load_train_config(args.recipe, [*base, "collector.workers=2"]))
    rate2, _ = collect_rate(run2, args.frames)
    rows.append({"what": "env frames/s, 2 env processes", "value": rate2})
    del run2

    run.replay.extend(data.select(*stored_keys()))
    counters = run.state.counters
    counters["frames"] = len(data)
    counters["adapter_updates"] = 10**9  # SAC alone
    for _ in range(3):
        sac_update(run)
    t0 = time.perf_counter()
    for _ in range(args.updates):
        sac_update(run)
    sac = args.updates / (time.perf_counter() - t0)
    rows.append({"what": f"SAC updates/s (batch {cfg.sac.batch_size})", "value": sac})
    ada = float("nan")
    if run.cotrain is not None:
        batch = run.replay.sample(cfg.sac.batch_size)
        for _ in range(3):
            run.cotrain.update(batch)
        t0 = time.perf_counter()
        for _ in range(args.updates * 2):
            run.cotrain.update(batch)
        ada = 2 * args.updates / (time.perf_counter() - t0)
        rows.append({"what": f"adapter updates/s (batch {run.cotrain.cfg.batch})", "value": ada})
    kib = transition_bytes(run.replay.env.storage[: len(data)]) / 1024
    rows.append({"what": "KiB per stored transition", "value": kib})
    gib = kib * (cfg.replay.env_capacity + cfg.replay.demo_capacity) / 2**20
    rows.append(
        {"what": f"replay at capacity ({cfg.replay.env_capacity} + {cfg.replay.demo_capacity}), GiB", "value": gib}
    )
    per_frame = 1 / rate1 + cfg.sac.updates_per_frame / sac
    if run.cotrain is not None and cfg.adapter.trained:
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
            res = train(build_run(run_cfg))
            rows.append({"what": f"train frames/s, {label} (measured)", "value": res["frames"] / res["train_seconds"]})
            rows.append(
                {"what": f"  SAC updates/s during it ({label})", "value": res["updates"] / res["train_seconds"]}
            )
    meta = machine_info(
        recipe=str(Path(args.recipe).relative_to(ROOT)) if Path(args.recipe).is_relative_to(ROOT) else args.recipe,
        overrides=args.overrides, frames=args.frames, updates=args.updates, learner_threads=args.threads,
        train_frames=args.train_frames,
        ibs=f"v={cfg.observation.ibs.v}, n={cfg.observation.ibs.num_points}",
    )  # fmt: skip
    report(meta, "training", rows, [("what", "measure", "{}"), ("value", "value", "{:.3g}")], args.json)


if __name__ == "__main__":
    main()

"""DAgger distillation's costs: collection frames/s (1 and 2 env processes), cloning updates/s, memory per state.

    python benchmarks/bench_distill.py                      # -> results/distill_speed.json
    python benchmarks/bench_distill.py --episodes 4 --updates 200 --processes 1 2

Collection: `DistillRun.collect` with the cpu recipe's observation and model (recipes/train/distill.yaml), the teacher
acting (share 1; it steps in joint space past the adapter, the student's observation computed every step through the
full transform chain, the teacher's label and look-aheads included), on Shadow and Allegro episodes; with 2 processes,
two collections run at once and the frames of both count over the longer one's time. Cloning: `DistillRun.clone` on
the states collected (of the hands the draws gave; the file records how many of each), batch 64. Memory: `LabelBuffer.bytes_per_state`
(s_key and the label in float32, the IBS in float16).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import machine_info

from crossgrasp.io import atomic_write_json

OUT = Path(__file__).resolve().parent / "results" / "distill_speed.json"


def _config(out: Path, episodes: int, updates: int, hands: list[str], seed: int):
    from crossgrasp.training.distill import load_distill_config

    return load_distill_config(
        "train/distill",
        [f"out={out}", f"hands=[{','.join(hands)}]", f"rounds.episodes={episodes}", f"rounds.updates={updates}",
         "validation.objects=[]", f"seed={seed}"],
    )  # fmt: skip


def collect_once(out: Path, episodes: int, hands: list[str], seed: int) -> dict:
    from crossgrasp.training.distill import DistillRun

    run = DistillRun(_config(out, episodes, 0, hands, seed))
    t0 = time.perf_counter()
    records = run.collect()
    seconds = time.perf_counter() - t0
    frames = sum(r["steps"] for r in records)
    return {"frames": frames, "seconds": seconds, "episodes": len(records), "lifts": sum(r["success"] for r in records)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4, help="episodes per collection (per process)")
    ap.add_argument("--updates", type=int, default=200)
    ap.add_argument("--processes", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--hands", nargs="+", default=["shadow", "allegro"])
    ap.add_argument("--worker", type=int, default=None, help=argparse.SUPPRESS)  # one collection, JSON to stdout
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    if args.worker is not None:
        with tempfile.TemporaryDirectory() as tmp:
            print(json.dumps(collect_once(Path(tmp) / "run", args.episodes, args.hands, seed=args.worker)))
        return 0

    from crossgrasp.training.distill import DistillRun

    result: dict = {"machine": machine_info(), "hands": args.hands, "episodes_per_process": args.episodes}
    for n in args.processes:
        cmd = [sys.executable, __file__, "--episodes", str(args.episodes), "--hands", *args.hands]
        t0 = time.perf_counter()
        procs = [subprocess.Popen([*cmd, "--worker", str(i)], stdout=subprocess.PIPE, text=True) for i in range(n)]
        parts = [json.loads(p.communicate()[0].strip().splitlines()[-1]) for p in procs]
        wall = time.perf_counter() - t0
        frames = sum(p["frames"] for p in parts)
        slowest = max(p["seconds"] for p in parts)
        result[f"collect_{n}"] = {"parts": parts, "frames": frames, "frames_per_s": frames / slowest, "wall_s": wall}
        print(f"collection, {n} process(es): {frames} frames, {frames / slowest:.1f} frames/s")
    with tempfile.TemporaryDirectory() as tmp:
        run = DistillRun(_config(Path(tmp) / "run", args.episodes, args.updates, args.hands, seed=7))
        run.collect()
        t0 = time.perf_counter()
        run.clone()
        seconds = time.perf_counter() - t0
        result["clone"] = {"updates": args.updates, "batch_size": run.config.rounds.batch_size,
                           "updates_per_s": args.updates / seconds}  # fmt: skip
        result["bytes_per_state"] = run.buffer.bytes_per_state()
        result["states"] = run.buffer.sizes()
    print(f"cloning: {result['clone']['updates_per_s']:.1f} updates/s (batch {result['clone']['batch_size']}); "
          f"{result['bytes_per_state']} bytes per labelled state")  # fmt: skip
    atomic_write_json(args.out, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

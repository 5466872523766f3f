"""DAgger distillation's costs: collection frames/s (1 and 2 env processes), cloning updates/s, memory per state.

    python benchmarks/bench_distill.py                      # -> results/distill_speed.json
    python benchmarks/bench_distill.py --episodes 4 --updates 200 --processes 1 2

Collection: `DistillRun.collect` with the cpu recipe's settings (recipes/train/distill.yaml), the teacher acting
(share 1, through the adapter; the student's observation computed every step through the full transform chain, the
teacher's label and look-aheads included), on Shadow and Allegro episodes; with N processes the run collects N x
`--episodes` episodes in N workers (`rounds.processes`), timed on its second collection (the first starts them). Cloning: `DistillRun.clone` on
the states collected (of the hands the draws gave; the file records how many of each), batch 64. Memory: `LabelBuffer.bytes_per_state`
(s_key and the label in float32, the IBS in float16).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from common import machine_info

from crossgrasp.io import atomic_write_json

OUT = Path(__file__).resolve().parent / "results" / "distill_speed.json"


def _config(out: Path, episodes: int, updates: int, hands: list[str], seed: int, processes: int = 1):
    from crossgrasp.training.distill import load_distill_config

    return load_distill_config(
        "train/distill",
        [f"out={out}", f"hands=[{','.join(hands)}]", f"rounds.episodes={episodes}", f"rounds.updates={updates}",
         "validation.objects=[]", f"seed={seed}", f"rounds.processes={processes}"],
    )  # fmt: skip


def collect_timed(out: Path, episodes: int, hands: list[str], processes: int) -> dict:
    """A run's collection of `episodes` x `processes` episodes, timed after a first one (which starts the workers)."""
    from crossgrasp.training.distill import DistillRun

    run = DistillRun(_config(out, episodes * processes, 0, hands, seed=11, processes=processes))
    try:
        t0 = time.perf_counter()
        run.collect()
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        records = run.collect()
        seconds = time.perf_counter() - t0
    finally:
        run.close()
    frames = sum(r["steps"] for r in records)
    return {"frames": frames, "seconds": seconds, "first_collection_s": first, "episodes": len(records),
            "lifts": sum(r["success"] for r in records), "frames_per_s": frames / seconds}  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4, help="episodes per collection and process")
    ap.add_argument("--updates", type=int, default=200)
    ap.add_argument("--processes", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--hands", nargs="+", default=["shadow", "allegro"])
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    from crossgrasp.training.distill import DistillRun

    result: dict = {"machine": machine_info(), "hands": args.hands, "episodes_per_process": args.episodes}
    for n in args.processes:
        with tempfile.TemporaryDirectory() as tmp:
            r = collect_timed(Path(tmp) / "run", args.episodes, args.hands, n)
        result[f"collect_{n}"] = r
        print(f"collection, {n} process(es) (rounds.processes): {r['frames']} frames, {r['frames_per_s']:.1f} frames/s")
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

"""Grasp synthesis throughput: validated grasps per minute, and the validation rate (kept / proposed, kept / validated).

Two modes:
- a fresh run: `crossgrasp.demos.pipeline.synthesize_objects` on the first `--objects` objects of the synthesis
  recipe's object list into a temporary store, with 1 and/or 2 worker processes, timed end to end (PyBullet settling,
  optimisation, validation);
- `--from-store DIR`: the figures of a store already made (e.g. by `crossgrasp synth --hand shadow`), from the
  per-object counts and seconds every object file records (seconds per object are per worker, so the wall-clock rate of
  an N-worker run is about N times the per-worker rate).

    python benchmarks/bench_synth.py --objects 8 --workers 1 2 [--json]
    python benchmarks/bench_synth.py --from-store data/grasps --hand shadow [--json]
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
from common import machine_info, report

from crossgrasp.demos.pipeline import synthesize_objects
from crossgrasp.demos.recipe import load_synth_recipe, recipe_objects
from crossgrasp.demos.store import GraspStore
from crossgrasp.hands import load_hand

COLS = [
    ("mode", "mode", "{}"),
    ("workers", "workers", "{}"),
    ("objects", "objects", "{}"),
    ("grasps", "kept grasps", "{}"),
    ("proposed", "proposed", "{}"),
    ("validated", "validated", "{}"),
    ("kept_per_proposed", "kept/proposed", "{:.3f}"),
    ("kept_per_validated", "kept/validated", "{:.3f}"),
    ("seconds", "wall s", "{:.0f}"),
    ("per_minute", "grasps/min", "{:.1f}"),
]


def fresh(hand: str, n_objects: int, workers: int) -> dict:
    recipe = load_synth_recipe(hand=hand)
    spec = load_hand(hand)
    objects = recipe_objects(recipe, limit=n_objects)
    with tempfile.TemporaryDirectory() as tmp:
        store = GraspStore(tmp, spec.name)
        t0 = time.perf_counter()
        stats = synthesize_objects(spec, objects, store, recipe.options, workers=workers)
        wall = time.perf_counter() - t0
    return {
        "mode": "fresh",
        "workers": workers,
        "objects": stats["objects_done"],
        "grasps": stats["grasps"],
        "proposed": stats["proposed"],
        "validated": stats["validated"],
        "kept_per_proposed": stats["grasps"] / max(stats["proposed"], 1),
        "kept_per_validated": stats["kept_per_validated"],
        "seconds": wall,
        "per_minute": 60.0 * stats["grasps"] / wall,
    }


def from_store(root: str, hand: str) -> dict:
    store = GraspStore(root, hand)
    s = store.summary()
    per_worker = 60.0 * s["grasps"] / max(s["seconds"], 1e-9)
    metas = [g.meta for g in store.scan().values()]
    return {
        "mode": "store (per worker)",
        "workers": 1,
        "objects": s["objects"],
        "grasps": s["grasps"],
        "proposed": s["proposed"],
        "validated": s["validated"],
        "kept_per_proposed": s["kept_per_proposed"],
        "kept_per_validated": s["kept_per_validated"],
        "seconds": s["seconds"],
        "per_minute": per_worker,
        "objects_with_10": s["objects_with_10"],
        "grasps_per_object_median": s["grasps_per_object"]["median"],
        "q1_median": s["q1"]["p50"],
        "seconds_per_object_median": float(np.median([m["seconds"] for m in metas])) if metas else 0.0,
        **ceilings(metas),
    }


def ceilings(metas: list[dict]) -> dict:
    """Where a worker's time goes and what that bounds: of the objects that record their optimisation time
    (`synth_seconds`), the seconds per kept grasp spent optimising and outside it (settling and the PyBullet lift
    tests), and two upper bounds on grasps per minute per worker: with the optimisation free, and with, on top of
    that, a perfect filter that sends to validation only the candidates that will be kept (so each kept grasp costs
    the mean validation time of one validated candidate)."""
    timed = [m for m in metas if "synth_seconds" in m]
    kept = sum(m["kept"] for m in timed)
    if not kept:
        return {}
    total = sum(m["seconds"] for m in timed)
    optimise = sum(m["synth_seconds"] for m in timed)
    validated = sum(m["validated"] for m in timed)
    rest = total - optimise
    return {
        "timed_objects": len(timed),
        "optimise_s_per_kept": optimise / kept,
        "validate_s_per_kept": rest / kept,
        "validate_s_per_candidate": rest / max(validated, 1),
        "ceiling_free_optimisation_per_min": 60.0 * kept / max(rest, 1e-9),
        "ceiling_perfect_filter_per_min": 60.0 * validated / max(rest, 1e-9),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hand", default="shadow")
    ap.add_argument("--objects", type=int, default=8, help="objects of the recipe's list (fresh mode)")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--from-store", default=None, help="summarise this store instead of a fresh run")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    import os

    if args.from_store:
        rows = [from_store(args.from_store, args.hand)]
    else:
        rows = [fresh(args.hand, args.objects, w) for w in args.workers]
    report(machine_info(hand=args.hand, load_average=os.getloadavg()), "synth", rows, COLS, args.json)
    c = rows[0]
    if not args.json and "ceiling_free_optimisation_per_min" in c:
        print(
            f"per kept grasp ({c['timed_objects']} timed objects): {c['optimise_s_per_kept']:.1f} s optimising, "
            f"{c['validate_s_per_kept']:.1f} s settling + lift tests ({c['validate_s_per_candidate']:.2f} s per validated "
            f"candidate); ceilings per worker: {c['ceiling_free_optimisation_per_min']:.1f} grasps/min with the "
            f"optimisation free, {c['ceiling_perfect_filter_per_min']:.1f} with a perfect filter in front of validation"
        )


if __name__ == "__main__":
    main()

"""Grasps for another hand: mapping Shadow's stored grasps (key point IK + validation) against synthesis, per worker.

For each hand, on the same fixed objects (training objects the Shadow store has grasps of), two fresh runs into
temporary stores, one worker each, timed end to end (PyBullet settling, IK or optimisation, filter, lift tests):

- mapping: `crossgrasp.demos.map_pipeline.map_objects` with the hand's mapping recipe (`load_map_recipe`,
  recipes/synth/map_default.yaml), its source the committed Shadow store data/grasps/shadow;
- synthesis: `crossgrasp.demos.pipeline.synthesize_objects` with the hand's synthesis recipe (`load_synth_recipe`,
  recipes/synth/default.yaml).

Reported per run: kept grasps, validated candidates, kept / validated, grasps per minute per worker, objects with
>= 3 kept grasps, the time split (IK or optimisation / settling + lift tests), and for mapping the IK residual of
the kept grasps (mean key point distance to Shadow's, mm).

    python benchmarks/bench_grasp_map.py --hands allegro schunk_svh --objects 12 --out benchmarks/results/grasp_map.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import machine_info, report

from crossgrasp.demos.map_pipeline import MapOptions, map_objects, source_objects
from crossgrasp.demos.pipeline import synthesize_objects
from crossgrasp.demos.recipe import load_map_recipe, load_synth_recipe, recipe_objects
from crossgrasp.demos.store import GraspStore
from crossgrasp.hands import load_hand
from crossgrasp.objects import load_object_set
from crossgrasp.provenance import code_version

COLS = [
    ("hand", "hand", "{}"),
    ("method", "method", "{}"),
    ("objects", "objects", "{}"),
    ("grasps", "kept grasps", "{}"),
    ("validated", "validated", "{}"),
    ("kept_per_validated", "kept/validated", "{:.2f}"),
    ("objects_with_3", "objects >= 3", "{}"),
    ("seconds", "wall s", "{:.0f}"),
    ("make_s", "IK / optimise s", "{:.0f}"),
    ("validate_s", "settle + lift s", "{:.0f}"),
    ("residual_mm", "IK residual mm", "{}"),
    ("per_minute", "grasps/min/worker", "{:.1f}"),
]

ROOT = Path(__file__).resolve().parent.parent
SOURCE_ROOT = ROOT / "data" / "grasps"  # the committed Shadow store

#: objects the mapping's defaults were chosen on (source_joints, weights, starts): left out of the benchmark
TUNED_ON = ("blob_012", "blob_060", "blob_072", "blob_096", "blob_108", "blob_120")


def benchmark_objects(n: int) -> list[str]:
    """`n` objects spread evenly over Shadow's recipe's objects that the Shadow store has grasps of."""
    shadow = GraspStore(SOURCE_ROOT, "shadow")
    names = [x for x in recipe_objects(load_synth_recipe(hand="shadow")).names if x not in TUNED_ON]
    have = source_objects(shadow, names)
    if not have:
        raise SystemExit(f"no Shadow grasps under {SOURCE_ROOT / 'shadow'}")
    step = max(len(have) // n, 1)
    return have[::step][:n]


def _row(hand: str, method: str, store: GraspStore, wall: float, stats: dict) -> dict:
    metas = [g.meta for g in store.scan().values()]
    kept = [m["kept"] for m in metas]
    make = sum(m.get("synth_seconds", 0.0) for m in metas)
    row = {
        "hand": hand,
        "method": method,
        "objects": len(metas),
        "grasps": int(sum(kept)),
        "proposed": int(sum(m["proposed"] for m in metas)),
        "validated": int(sum(m["validated"] for m in metas)),
        "kept_per_validated": sum(kept) / max(sum(m["validated"] for m in metas), 1),
        "objects_with_3": int(sum(k >= 3 for k in kept)),
        "seconds": wall,
        "object_seconds": float(sum(m["seconds"] for m in metas)),
        "make_s": make,
        "validate_s": float(sum(m["seconds"] for m in metas)) - make,
        "per_minute": 60.0 * sum(kept) / wall,
        "kept_per_object": dict(zip([m["object"] for m in metas], kept, strict=True)),
        "residual_mm": "-",
    }
    if method == "mapping":
        res = [r for m in metas for r in m["ik_residual_mm"]]
        row["ik_s"] = float(sum(m["ik_seconds"] for m in metas))
        row["residual_mm"] = (
            f"{np.median(res):.1f} ({np.percentile(res, 10):.1f}-{np.percentile(res, 90):.1f})" if res else "-"
        )
        row["residual_mm_all"] = res
        row["no_source"] = stats["no_source"]
    return row


def run(hand: str, names: list[str], methods: list[str]) -> list[dict]:
    spec = load_hand(hand)
    objects = load_object_set("train").subset(names)
    rows = []
    for method in methods:
        with tempfile.TemporaryDirectory() as tmp:
            store = GraspStore(tmp, spec.name)
            if method == "mapping":
                recipe = load_map_recipe(hand=hand)
                opts = MapOptions(recipe.options, recipe.map, str(SOURCE_ROOT))
                t0 = time.perf_counter()
                stats = map_objects(spec, objects, store, opts, workers=1)
            else:
                recipe = load_synth_recipe(hand=hand)
                t0 = time.perf_counter()
                stats = synthesize_objects(spec, objects, store, recipe.options, workers=1)
            wall = time.perf_counter() - t0
            rows.append(_row(hand, method, store, wall, stats))
            print(f"# {hand} {method}: {rows[-1]['grasps']} grasps in {wall:.0f} s", file=sys.stderr, flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hands", nargs="+", default=["allegro", "schunk_svh"])
    ap.add_argument("--objects", type=int, default=12)
    ap.add_argument("--methods", nargs="+", default=["mapping", "synthesis"], choices=["mapping", "synthesis"])
    ap.add_argument("--json", action="store_true", help="print the results as JSON instead of a table")
    ap.add_argument("--out", default=None, help="also write the results as JSON to this file")
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    names = benchmark_objects(args.objects)
    start_load = os.getloadavg()
    rows = [r for hand in args.hands for r in run(hand, names, args.methods)]
    meta = machine_info(
        objects=names, code=code_version(), load_average_start=start_load, load_average_end=os.getloadavg()
    )
    if args.out:
        Path(args.out).write_text(json.dumps({"meta": meta, "grasp_map": rows}, indent=2) + "\n")
    report(meta, "grasp_map", rows, COLS, args.json)


if __name__ == "__main__":
    main()

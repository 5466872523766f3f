"""What `crossgrasp synth --hand H --revalidate` found: per store, the grasps kept before and after the new lift test.

    python benchmarks/report_revalidation.py --hand shadow [--out benchmarks/results/revalidation_shadow.json]

Reads the ``revalidated`` entry every re-checked object file holds (crossgrasp/demos/revalidate.py): the counts before
and after, seconds, the lift test's settings; objects not re-checked yet are counted apart.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from crossgrasp.demos.store import GraspStore
from crossgrasp.io import atomic_write_json

STORE = Path(__file__).resolve().parent.parent / "data" / "grasps"


def summarize(hand: str, root: Path = STORE) -> dict:
    from crossgrasp.eval import success_interval

    metas = {name: g.meta for name, g in GraspStore(root, hand).scan().items()}
    done = {n: m["revalidated"] for n, m in metas.items() if "revalidated" in m}
    before = sum(r["kept_before"] for r in done.values())
    after = sum(r["kept_after"] for r in done.values())
    lo, hi = success_interval(after, before) if before else (0.0, 1.0)
    with_grasps = [r for r in done.values() if r["kept_before"]]
    return {
        "hand": hand,
        "objects": len(metas),
        "revalidated_objects": len(done),
        "not_revalidated": sorted(set(metas) - set(done)),
        "grasps_before": before,
        "grasps_after": after,
        "kept_again": after / before if before else None,
        "kept_again_wilson95": [lo, hi],
        "objects_with_grasps_before": len(with_grasps),
        "objects_with_grasps_after": sum(1 for r in with_grasps if r["kept_after"]),
        "objects_with_3_after": sum(1 for r in done.values() if r["kept_after"] >= 3),
        "objects_with_10_after": sum(1 for r in done.values() if r["kept_after"] >= 10),
        "seconds": sum(r["seconds"] for r in done.values()),
        "seconds_per_grasp": sum(r["seconds"] for r in done.values()) / max(before, 1),
        "lift_procedure": sorted({r["sim"]["lift_procedure"] for r in done.values()}),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hand", default="shadow")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    out = summarize(args.hand)
    if args.out:
        atomic_write_json(args.out, out, indent=2)
    print(json.dumps({k: v for k, v in out.items() if k != "not_revalidated"}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

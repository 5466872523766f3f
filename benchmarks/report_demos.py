"""The grasp dataset and the demonstration expert, per hand, as RESULTS.md reports them.

Reads the grasp store (`crossgrasp synth`) and the expert statistics that `crossgrasp demos record` writes
(`runs/demos/<hand>/expert.json`), and prints one markdown table (or JSON).

    python benchmarks/report_demos.py [--store data/grasps] [--demos runs/demos] [--json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from crossgrasp.demos.store import GraspStore
from crossgrasp.hands import list_hands


def rows(store_root: Path, demos_root: Path) -> list[dict]:
    out = []
    for hand in list_hands():
        store = GraspStore(store_root, hand)
        if not store.done():
            continue
        s = store.summary()
        expert_file = demos_root / hand / "expert.json"
        expert = json.loads(expert_file.read_text()) if expert_file.exists() else {}
        out.append(
            {
                "hand": hand,
                "objects": s["objects"],
                "objects_with_10": s["objects_with_10"],
                "grasps": s["grasps"],
                "median_per_object": s["grasps_per_object"]["median"],
                "q1_p5_p50_p95": (s["q1"]["p5"], s["q1"]["p50"], s["q1"]["p95"]),
                "kept_per_proposed": s["kept_per_proposed"],
                "kept_per_validated": s["kept_per_validated"],
                "expert_episodes": expert.get("episodes", 0),
                "expert_success": expert.get("success_rate", float("nan")),
                "expert_objects": expert.get("objects", 0),
            }
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--store", type=Path, default=Path("data/grasps"))
    ap.add_argument("--demos", type=Path, default=Path("runs/demos"))
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    table = rows(args.store, args.demos)
    if args.json:
        print(json.dumps(table, indent=2))
        return
    print(
        "| hand | objects | with >= 10 | grasps | median / object | Q1 p5 / p50 / p95 | kept / proposed "
        "| kept / validated | expert: episodes (objects) | expert success |"
    )
    print("|" + "---|" * 10)
    for r in table:
        q = " / ".join(f"{v:.2f}" for v in r["q1_p5_p50_p95"])
        print(
            f"| {r['hand']} | {r['objects']} | {r['objects_with_10']} | {r['grasps']} | {r['median_per_object']:.0f} "
            f"| {q} | {r['kept_per_proposed']:.3f} | {r['kept_per_validated']:.3f} "
            f"| {r['expert_episodes']} ({r['expert_objects']}) | {100 * r['expert_success']:.0f} % |"
        )


if __name__ == "__main__":
    main()

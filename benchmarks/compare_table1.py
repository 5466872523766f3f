"""Two Table 1 result files on the episodes they share: success, Q1 and stops per hand, and the paired changes.

    python benchmarks/compare_table1.py benchmarks/results/table1_full.json benchmarks/results/table1_grip_shadow12.json \
        --out benchmarks/results/table1_grip_vs_legacy.json

Episodes are matched by (object, pose) within a hand (both files run with the same episode seed and policy, as
`crossgrasp table1` records them); the figures are over the matched episodes only.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from crossgrasp.io import atomic_write_json


def _records(path: Path) -> dict[str, dict]:
    chunks = json.loads(Path(path).read_text())["chunks"]
    return {
        hand: {(r["object"], r["pose"]): r for c in by.values() for r in c["records"]} for hand, by in chunks.items()
    }


def compare(a: Path, b: Path) -> dict:
    from crossgrasp.eval import success_interval

    ra, rb = _records(a), _records(b)
    out = {"a": str(a), "b": str(b), "hands": {}}
    for hand in sorted(set(ra) & set(rb)):
        keys = sorted(set(ra[hand]) & set(rb[hand]))
        if not keys:
            continue
        row = {"episodes": len(keys), "objects": len({k[0] for k in keys})}
        for name, recs in (("a", ra[hand]), ("b", rb[hand])):
            k = sum(bool(recs[x]["success"]) for x in keys)
            lo, hi = success_interval(k, len(keys))
            ok = [recs[x]["q1"] for x in keys if recs[x]["success"]]
            row[name] = {
                "successes": k, "success_rate": k / len(keys), "wilson95": [lo, hi],
                "stopped": sum(bool(recs[x]["stopped"]) for x in keys) / len(keys),
                "mean_q1_successes": sum(ok) / len(ok) if ok else None,
            }  # fmt: skip
        row["only_a"] = sum(bool(ra[hand][x]["success"]) and not rb[hand][x]["success"] for x in keys)
        row["only_b"] = sum(bool(rb[hand][x]["success"]) and not ra[hand][x]["success"] for x in keys)
        out["hands"][hand] = row
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    out = compare(args.a, args.b)
    if args.out:
        atomic_write_json(args.out, out, indent=2)
    for hand, r in out["hands"].items():
        a, b = r["a"], r["b"]
        print(
            f"{hand}: {r['episodes']} episodes ({r['objects']} objects): a {a['successes']} = {a['success_rate']:.3f} "
            f"[{a['wilson95'][0]:.3f}, {a['wilson95'][1]:.3f}], b {b['successes']} = {b['success_rate']:.3f} "
            f"[{b['wilson95'][0]:.3f}, {b['wilson95'][1]:.3f}]; only a {r['only_a']}, only b {r['only_b']}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

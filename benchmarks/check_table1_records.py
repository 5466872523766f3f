"""Does the code of this checkout give the committed Table 1 records? A seeded chunk of the whole-split run, again.

    ATEN_CPU_CAPABILITY=avx2 python benchmarks/check_table1_records.py --hands shadow allegro --objects 4

Runs `crossgrasp table1` (the shipped policy, `--episode-seed 1`, every one of the 24 poses of the first `--objects`
YCB test objects, in jobs of `--chunk` objects: the committed run's chunks by default) into a temporary result file and compares every episode's record (success,
Q1, stopped, lost, steps, return) with the one benchmarks/results/table1_full.json holds for the same hand, object and
pose. Prints the count of identical records and each difference; writes the summary to `--out`. The committed
records ran torch's AVX2 CPU kernels: set ATEN_CPU_CAPABILITY=avx2 (the script refuses other kernels).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
COMMITTED = ROOT / "benchmarks" / "results" / "table1_full.json"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hands", nargs="+", default=["shadow"])
    ap.add_argument("--objects", type=int, default=4, help="the first N YCB test objects, all 24 poses each")
    ap.add_argument("--chunk", type=int, default=4, help="objects per job (4: the committed run's chunks)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "records_check.json")
    args = ap.parse_args()
    if os.environ.get("ATEN_CPU_CAPABILITY") != "avx2":
        print("set ATEN_CPU_CAPABILITY=avx2: the committed records ran torch's AVX2 kernels", file=sys.stderr)
        return 2
    from crossgrasp.cli import main as cli
    from crossgrasp.provenance import code_version

    committed = json.loads(COMMITTED.read_text())["chunks"]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "chunk.json"
        t0 = time.perf_counter()
        argv = ["table1", "eval/table1", f"hands=[{','.join(args.hands)}]", f"objects={args.objects}", f"chunk={args.chunk}",
                f"workers={args.workers}", f"out={out}"]  # fmt: skip
        if cli(argv) != 0:
            return 1
        seconds = time.perf_counter() - t0
        ran = json.loads(out.read_text())["chunks"]
    summary = {
        "code": code_version(),
        "hands": {},
        "seconds": seconds,
        "objects": args.objects,
        "poses": 24,
        "chunk": args.chunk,
    }
    for hand in args.hands:
        want = {(r["object"], r["pose"]): r for c in committed[hand].values() for r in c["records"]}
        got = [r for c in ran[hand].values() for r in c["records"]]
        diff = [
            {"got": r, "committed": want.get((r["object"], r["pose"]))}
            for r in got
            if r != want.get((r["object"], r["pose"]))
        ]
        summary["hands"][hand] = {"episodes": len(got), "identical": len(got) - len(diff), "differences": diff}
        print(f"{hand}: {len(got) - len(diff)} of {len(got)} records identical to the committed ones")
        for d in diff:
            print(f"  differs: {d}")
    args.out.write_text(json.dumps(summary, indent=1))
    print(f"{seconds:.0f} s; wrote {args.out}")
    return 0 if all(not h["differences"] for h in summary["hands"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())

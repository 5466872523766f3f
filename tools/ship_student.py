"""Copy a distillation run's snapshot to checkpoints/policy/student_cpu/ with what it measured beside it.

    python tools/ship_student.py runs/distill/cpu --round 2

Writes ``policy.pt`` (the snapshot's file, byte for byte), ``history.json`` (the run's rounds up to that one:
`crossgrasp plot-run` draws the learning curve from it) and ``validation.json``: the run's history entry of that
round (its collection, cloning loss and validation figures, with Wilson 95 % intervals added), the counters, the
policy's sha256, and the commit of the code that trained it. The README beside them is written by hand from these.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> int:
    from crossgrasp.eval.episodes import success_interval
    from crossgrasp.io import atomic_write_json
    from crossgrasp.provenance import file_sha256
    from crossgrasp.training.policy import read_policy

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="the distillation run folder")
    ap.add_argument("--round", type=int, required=True, help="the round whose snapshot ships (a validated one)")
    ap.add_argument("--out", type=Path, default=ROOT / "checkpoints" / "policy" / "student_cpu")
    args = ap.parse_args()
    history = json.loads((args.run / "history.json").read_text())
    entry = next((e for e in history if e["round"] == args.round), None)
    if entry is None:
        raise SystemExit(f"{args.run}/history.json has no round {args.round} (rounds: {[e['round'] for e in history]})")
    if "validation" not in entry:
        raise SystemExit(f"round {args.round} of {args.run} was not validated: ship a validated round")
    source = args.run / "policies" / f"round-{args.round:03d}" / "policy.pt"
    meta = read_policy(source)["meta"]
    for fig in entry["validation"].values():
        k = round(fig["success_rate"] * fig["episodes"])
        fig["lifted"], fig["wilson95"] = k, list(success_interval(k, fig["episodes"]))
    args.out.mkdir(parents=True, exist_ok=True)
    tmp = args.out / "policy.pt.tmp"
    shutil.copyfile(source, tmp)
    tmp.replace(args.out / "policy.pt")
    atomic_write_json(args.out / "history.json", [e for e in history if e["round"] <= args.round])
    atomic_write_json(
        args.out / "validation.json",
        {
            "run": str(args.run), "round": args.round, "policy_sha256": file_sha256(args.out / "policy.pt"),
            "trained_by": meta.get("code"), "counters": {k: meta.get(k) for k in ("round", "updates", "episodes")},
            "trained_on": meta.get("trained_on"), "entry": entry,
        },
    )  # fmt: skip
    for hand, fig in entry["validation"].items():
        lo, hi = fig["wilson95"]
        print(f"{hand:<11} {fig['lifted']:>3} / {fig['episodes']} = {100 * fig['success_rate']:5.1f} % "
              f"({100 * lo:.1f}-{100 * hi:.1f})")  # fmt: skip
    print(f"wrote {args.out / 'policy.pt'} and validation.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

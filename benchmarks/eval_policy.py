"""Table 1 of the paper for a trained policy: success rate and mean Q1 on YCB test poses, per hand.

    python benchmarks/eval_policy.py --policy checkpoints/policy/shadow_cpu/policy.pt --objects 8 \\
        --poses 0 3 9 14 18 23 --workers 2 --out benchmarks/results/policy_eval.json

Shadow drives through the adapter co-trained with the policy (`adapter.pt` beside the policy file); every other hand
through its transfer adapter (`checkpoints/adapters/<hand>.pt`, trained with the policy frozen: `crossgrasp
transfer`). Each hand runs the deterministic policy once on every (object, pose) of the first `--objects` YCB test
objects x `--poses` of the 24 fixed test poses; hands (or `--chunk` objects of a hand: needs `--episode-seed`; `--resume`
keeps the finished chunks of `--out`) run in `--workers` processes. Prints a markdown table beside the
paper's "Ours" row of Table 1 (../shared/PAPER_FACTS.md section 9); `--report` prints it for the finished chunks of
`--out` without running anything (same settings), `--plot PNG` adds a per-object heat map.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HANDS = ("shadow", "schunk_svh", "mano", "rutgers", "allegro")
PAPER = {  # Table 1, "Ours": success rate (%), mean Q1
    "shadow": (71.3, 0.169), "schunk_svh": (65.3, 0.167), "mano": (65.2, 0.167), "rutgers": (54.8, 0.147),
    "allegro": (55.0, 0.133),
}  # fmt: skip


def _one(job: dict) -> dict:
    import torch

    torch.set_num_threads(1)
    from crossgrasp.training.evaluate import evaluate_policy_file

    return evaluate_policy_file(**job)


def in_checkout(path: str | Path) -> str:
    """A path as written into results: relative to the repository when inside it (so that a run resumes from another
    clone), else absolute."""
    path = Path(path).resolve()
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def refuse_other_files(kept: dict, policy: Path, adapter: Path | None) -> None:
    """Exit when a kept chunk was run with a policy or adapter file other than the one there now (chunks from before
    the hashes were recorded are not checked)."""
    from crossgrasp.provenance import file_sha256

    now = {"policy_sha256": file_sha256(policy), "adapter_sha256": file_sha256(adapter) if adapter else None}
    for span, chunk in kept.items():
        for key, value in now.items():
            if key in chunk and chunk[key] != value:
                raise SystemExit(
                    f"--resume: chunk {chunk['hand']} {span} was run with {key} {chunk[key]}, the file now has {value}: "
                    "the finished chunks measured another policy or adapter; use another --out"
                )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", type=Path, default=ROOT / "checkpoints" / "policy" / "shadow_cpu" / "policy.pt")
    ap.add_argument("--hands", nargs="*", default=list(HANDS))
    ap.add_argument("--objects", type=int, default=8, help="the first N YCB objects")
    ap.add_argument("--poses", type=int, nargs="*", default=[0, 3, 9, 14, 18, 23])
    ap.add_argument("--max-steps", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--episode-seed", type=int, default=None,
        help="seed each episode on its own (any subset then gives the records it has in the whole); "
        "default: one random stream through a hand's episodes, as every result in RESULTS.md so far",
    )  # fmt: skip
    ap.add_argument(
        "--chunk", type=int, default=0,
        help="objects per job (0: a hand's objects in one job); chunks are written as they finish and need "
        "--episode-seed, so that they add up to the whole",
    )  # fmt: skip
    ap.add_argument("--resume", action="store_true", help="keep the finished chunks of --out, run the rest")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--report", action="store_true", help="run nothing: print the table of --out's finished chunks")
    ap.add_argument("--plot", type=Path, default=None, help="also write a per-object success heat map (PNG)")
    args = ap.parse_args()
    if args.chunk < 0:
        ap.error(f"--chunk must be >= 0, got {args.chunk}")
    if args.chunk and args.episode_seed is None:
        ap.error("--chunk needs --episode-seed: unseeded episodes depend on the ones run before them")
    if (args.resume or args.report) and args.out is None:
        ap.error("--resume and --report need --out (the file whose finished chunks are kept)")
    if args.report and not args.out.exists():
        ap.error(f"--report: {args.out} does not exist")
    adapters = ROOT / "checkpoints" / "adapters"
    step = args.chunk or args.objects
    spans = {
        f"{a}-{min(a + step, args.objects)}": range(a, min(a + step, args.objects))
        for a in range(0, args.objects, step)
    }
    same = ("policy", "objects", "poses", "max_steps", "episode_seed", "chunk")
    settings = {k: in_checkout(args.policy) if k == "policy" else getattr(args, k) for k in same}
    chunks: dict[str, dict] = {}
    if (args.resume or args.report) and args.out.exists():
        flag = "--report" if args.report else "--resume"
        try:
            old = json.loads(args.out.read_text())
            kept = {k: old["args"][k] for k in same}
            if Path(kept["policy"]).is_absolute():  # written before paths were kept relative to the checkout
                kept["policy"] = in_checkout(kept["policy"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise SystemExit(f"{flag}: {args.out} is not an eval_policy.py result with chunks ({exc})") from exc
        if kept != settings:
            raise SystemExit(f"{flag}: {args.out} was made with {kept}, not {settings}: use another --out")
        chunks = old.get("chunks", {})
    if args.report:
        report(args, chunks, spans)
        return
    jobs = []
    for hand in args.hands:
        adapter = args.policy.parent / "adapter.pt" if hand == "shadow" else adapters / f"{hand}.pt"
        refuse_other_files(chunks.get(hand, {}), args.policy, adapter if adapter.exists() else None)
        for span, objs in spans.items():
            if span in chunks.get(hand, {}):
                continue
            jobs.append((span, {
                "policy": str(args.policy), "hand": hand, "adapter": str(adapter) if adapter.exists() else None,
                "objects": "ycb", "object_limit": args.objects, "poses": args.poses, "max_steps": args.max_steps,
                "episode_seed": args.episode_seed, "episodes_of": list(objs),
            }))  # fmt: skip
    from crossgrasp.io import atomic_write_json
    from crossgrasp.training.evaluate import summarize_episodes

    done: dict = {}

    def merge(hand: str) -> None:  # a hand's result once all its chunks are in: records in object order
        parts = chunks.get(hand, {})
        if all(span in parts for span in spans):
            ordered = [parts[span] for span in spans]
            records = [r for part in ordered for r in part["records"]]
            done[hand] = ordered[0] | summarize_episodes(records) | {"records": records, "episodes_of": None}

    def write() -> None:  # after every chunk, atomically: a run stopped halfway keeps what it finished
        if args.out is None:
            return
        data = {
            "args": vars(args) | {"policy": in_checkout(args.policy), "out": str(args.out)},
            "results": [done[h] for h in args.hands if h in done],
            "chunks": chunks,
        }
        atomic_write_json(args.out, data)

    for hand in args.hands:
        merge(hand)
    with ProcessPoolExecutor(max_workers=args.workers, mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(_one, job): span for span, job in jobs}
        for future in as_completed(futures):
            r, span = future.result(), futures[future]
            chunks.setdefault(r["hand"], {})[span] = r
            merge(r["hand"])
            print(f"{r['hand']} objects {span}: success {100 * r['success_rate']:.1f} % of {r['episodes']}", flush=True)
            write()
    report(args, chunks, spans)


def report(args, chunks: dict, spans: dict) -> None:
    """The markdown table of every hand with finished chunks (a hand not finished is marked with the objects it
    has), and the per-object heat map when `--plot` is given."""
    from crossgrasp.training.evaluate import success_interval, summarize_episodes

    records = {
        h: [r for span in spans if span in chunks.get(h, {}) for r in chunks[h][span]["records"]]
        for h in args.hands
        if chunks.get(h)
    }
    if not records:
        raise SystemExit(f"no finished chunks for hands {args.hands}")
    some = next(iter(chunks[next(iter(records))].values()))
    print(f"policy {args.policy}: {some['policy_counters']}")
    codes = sorted({c.get("eval_code") or "unrecorded" for h in records for c in chunks[h].values()})
    print(f"evaluated at: {', '.join(codes)}")
    timed = [c for h in records for c in chunks[h].values() if "eval_seconds" in c]
    if timed:
        per = sum(c["eval_seconds"] for c in timed) / sum(c["episodes"] for c in timed)
        print(f"{per:.2f} s per episode in one worker process ({len(timed)} timed chunks)")
    print(
        f"YCB: first {args.objects} objects x poses {args.poses} = {args.objects * len(args.poses)} episodes per hand"
    )
    print(
        "| hand | adapter | objects | success (episodes; Wilson interval) | mean Q1 (successes) | stopped | mean steps | paper SR | paper Q1 |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for hand, recs in records.items():
        r = summarize_episodes(recs)
        sr, q1 = PAPER.get(hand, (float("nan"), float("nan")))
        adapter = next(iter(chunks[hand].values()))["adapter"]
        adapter = in_checkout(adapter) if adapter else "none"
        n_obj = len({x["object"] for x in recs})
        wins = sum(x["success"] for x in recs)
        lo, hi = success_interval(wins, r["episodes"])
        q = "-" if r["mean_q1"] != r["mean_q1"] else f"{r['mean_q1']:.3f}"
        print(
            f"| {hand} | {adapter} | {n_obj} of {args.objects} | {100 * r['success_rate']:.1f} % "
            f"({wins} / {r['episodes']}; 95 % CI {100 * lo:.1f}-{100 * hi:.1f}) | {q} | {100 * r['stop_rate']:.0f} % | "
            f"{r['mean_steps']:.0f} | {sr} % | {q1} |"
        )
    from crossgrasp.envs.poses import TEST_AZIMUTHS, TEST_ELEVATIONS_DEG

    def rates(recs: list[dict], part, values) -> str:  # success per value of one coordinate of the start pose
        out = []
        for i, value in enumerate(values):
            hits = [x["success"] for x in recs if part(x["pose"]) == i]
            out += [f"{value:.0f} deg {100 * sum(hits) / len(hits):.1f} % of {len(hits)}"] if hits else []
        return ", ".join(out)

    azimuths = [360 * a / TEST_AZIMUTHS for a in range(TEST_AZIMUTHS)]
    for hand, recs in records.items():  # the 24 poses are 3 elevations x 8 azimuths, in that order
        print(f"{hand} by start elevation: {rates(recs, lambda p: p // TEST_AZIMUTHS, TEST_ELEVATIONS_DEG)}")
        print(f"{hand} by start azimuth: {rates(recs, lambda p: p % TEST_AZIMUTHS, azimuths)}")
    if args.plot is not None:
        from crossgrasp.viz.curves import plot_success_by_object

        title = f"{Path(args.policy).name}: YCB test objects x {len(args.poses)} poses (successes per cell)"
        print(f"wrote {plot_success_by_object(records, args.plot, title=title)}")


if __name__ == "__main__":
    main()

"""The Table 1 report of a result file's finished chunks: a markdown table beside the paper's row, and a heat map.

`table1_report` tables every hand with finished chunks (a hand not finished shows the objects it has): success rate
with its Wilson interval, mean Q1 of the successes, stop rate, mean steps, and the paper's Table 1 "Ours" row
(`PAPER`); then each hand's success by start elevation and by start azimuth (the 24 test poses are 3 elevations x 8
azimuths, in that order). `plot_table1` draws the per-object success heat map.

Example:
    >>> PAPER["shadow"]
    (71.3, 0.169)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from crossgrasp.eval.episodes import success_interval, summarize_episodes
from crossgrasp.eval.runner import DEFAULT_POLICY, object_spans, read_chunks
from crossgrasp.paths import checkout_root, in_checkout

__all__ = ["PAPER", "hand_records", "load_table1", "plot_table1", "table1_report"]

PAPER = {  # the paper's Table 1, "Ours": success rate (%), mean Q1
    "shadow": (71.3, 0.169), "schunk_svh": (65.3, 0.167), "mano": (65.2, 0.167), "rutgers": (54.8, 0.147),
    "allegro": (55.0, 0.133),
}  # fmt: skip


def load_table1(
    out: str | Path,
    *,
    policy: str | Path | None = None,
    objects: int,
    poses: Sequence[int],
    max_steps: int = 200,
    episode_seed: int | None = None,
    chunk: int = 0,
    lift_procedure: str = "grip",
    object_set: str = "ycb",
) -> dict[str, dict]:
    """The finished chunks of the result file `out`, which must have been made with these settings.

    Args:
        out: a result file of `crossgrasp.eval.runner.run_table1`.
        policy: the policy file (default: the shipped one in the checkout).
        objects, poses, max_steps, episode_seed, chunk, lift_procedure, object_set: the run's settings
            (`run_table1`).

    Returns:
        hand -> span -> chunk result.

    Raises:
        ValueError: `out` is missing, is not a result file, or was made with other settings.
    """
    policy = checkout_root() / DEFAULT_POLICY if policy is None else policy
    settings = {"policy": in_checkout(policy), "object_set": object_set, "objects": objects,
                "poses": [int(p) for p in poses],
                "max_steps": max_steps, "episode_seed": episode_seed, "chunk": chunk,
                "lift_procedure": lift_procedure}  # fmt: skip
    return read_chunks(out, settings, flag="--report")


def hand_records(chunks: dict[str, dict], hands: Sequence[str], objects: int, chunk: int = 0) -> dict[str, list[dict]]:
    """hand -> the episode records of its finished chunks, in object order (hands without a chunk left out)."""
    spans = object_spans(objects, chunk)
    return {
        h: [r for span in spans if span in chunks.get(h, {}) for r in chunks[h][span]["records"]]
        for h in hands
        if chunks.get(h)
    }


def _rates(recs: list[dict], part: Callable[[int], int], values: Sequence[float]) -> str:
    """Success per value of one coordinate of the start pose, e.g. '30 deg 12.5 % of 8, ...'."""
    out = []
    for i, value in enumerate(values):
        hits = [x["success"] for x in recs if part(x["pose"]) == i]
        out += [f"{value:.0f} deg {100 * sum(hits) / len(hits):.1f} % of {len(hits)}"] if hits else []
    return ", ".join(out)


def table1_report(
    chunks: dict[str, dict],
    *,
    policy: str | Path | None = None,
    hands: Sequence[str],
    objects: int,
    poses: Sequence[int],
    chunk: int = 0,
    object_set: str = "ycb",
) -> list[str]:
    """The report's lines: what was evaluated (policy, commits, CPU kernels, seconds per episode), the markdown table
    and the success by start elevation and azimuth.

    Args:
        chunks: hand -> span -> chunk result (`load_table1`, or `run_table1(...)["chunks"]`).
        policy: the policy file, as named in the report (default: the shipped one).
        hands: the hands to table, in order.
        objects: the run's first N YCB objects.
        poses: the run's test poses.
        chunk: the run's objects per chunk.
        object_set: the run's objects (the YCB test split, or a folder of meshes).

    Raises:
        ValueError: none of `hands` has a finished chunk.
    """
    from crossgrasp.envs.poses import TEST_AZIMUTHS, TEST_ELEVATIONS_DEG

    records = hand_records(chunks, hands, objects, chunk)
    if not records:
        raise ValueError(f"no finished chunks for hands {list(hands)}")
    policy = checkout_root() / DEFAULT_POLICY if policy is None else policy
    finished = [c for h in records for c in chunks[h].values()]
    lines = [f"policy {in_checkout(policy)}: {finished[0]['policy_counters']}"]
    codes = sorted({c.get("eval_code") or "unrecorded" for c in finished})
    lines.append(f"evaluated at: {', '.join(codes)}")
    kernels = sorted({c.get("torch_cpu_capability") or "unrecorded" for c in finished})
    lines.append(f"torch CPU kernels: {', '.join(kernels)}")
    timed = [c for c in finished if "eval_seconds" in c]
    if timed:
        per = sum(c["eval_seconds"] for c in timed) / sum(c["episodes"] for c in timed)
        lines.append(f"{per:.2f} s per episode in one worker process ({len(timed)} timed chunks)")
    where = "YCB" if object_set == "ycb" else object_set
    lines.append(f"{where}: first {objects} objects x poses {list(poses)} = {objects * len(poses)} episodes per hand")
    lines.append(
        "| hand | adapter | objects | success (episodes; Wilson interval) | mean Q1 (successes) | stopped | mean steps "
        "| paper SR | paper Q1 |"
    )
    lines.append("|---|---|---|---|---|---|---|---|---|")
    for hand, recs in records.items():
        r = summarize_episodes(recs)
        sr, q1 = PAPER.get(hand, (float("nan"), float("nan")))
        adapter = next(iter(chunks[hand].values()))["adapter"]
        adapter = "jacobian" if adapter in (None, "jacobian") else in_checkout(adapter)
        n_obj = len({x["object"] for x in recs})
        wins = sum(x["success"] for x in recs)
        lo, hi = success_interval(wins, r["episodes"])
        q = "-" if r["mean_q1"] != r["mean_q1"] else f"{r['mean_q1']:.3f}"
        lines.append(
            f"| {hand} | {adapter} | {n_obj} of {objects} | {100 * r['success_rate']:.1f} % "
            f"({wins} / {r['episodes']}; 95 % CI {100 * lo:.1f}-{100 * hi:.1f}) | {q} | {100 * r['stop_rate']:.0f} % | "
            f"{r['mean_steps']:.0f} | {sr} % | {q1} |"
        )
    azimuths = [360 * a / TEST_AZIMUTHS for a in range(TEST_AZIMUTHS)]
    for hand, recs in records.items():
        lines.append(f"{hand} by start elevation: {_rates(recs, lambda p: p // TEST_AZIMUTHS, TEST_ELEVATIONS_DEG)}")
        lines.append(f"{hand} by start azimuth: {_rates(recs, lambda p: p % TEST_AZIMUTHS, azimuths)}")
    return lines


def plot_table1(
    chunks: dict[str, dict],
    path: str | Path,
    *,
    policy: str | Path | None = None,
    hands: Sequence[str],
    objects: int,
    poses: Sequence[int],
    chunk: int = 0,
    object_set: str = "ycb",
) -> Path:
    """Write the per-object success heat map (objects x hands, successes per cell) of the finished chunks as a PNG.

    Args:
        chunks: hand -> span -> chunk result.
        path: the PNG to write.
        policy, hands, objects, poses, chunk, object_set: as for `table1_report`.

    Returns:
        The path written.
    """
    from crossgrasp.viz.curves import plot_success_by_object

    name = Path(DEFAULT_POLICY if policy is None else policy).name
    where = "YCB test objects" if object_set == "ycb" else f"objects of {object_set}"
    title = f"{name}: {where} x {len(poses)} poses (successes per cell)"
    return plot_success_by_object(hand_records(chunks, hands, objects, chunk), path, title=title)

"""Table 1 of the paper for a trained policy, run per hand in chunks of objects: resumable and provenance-stamped.

Each hand runs the deterministic policy once on every (object, pose) of the first `objects` YCB test objects x
`poses` of the 24 fixed test poses. Shadow drives through the adapter co-trained with the policy (`adapter.pt` beside
the policy file); every other hand through its transfer adapter (`checkpoints/adapters/<hand>.pt` of the checkout,
trained with the policy frozen; the Jacobian adapter when there is none). Hands, or `chunk` objects of a hand, are
jobs that run in `workers` spawned processes. Every chunk is written to `out` as it finishes, so a stopped run goes
on with `resume=True`: chunks then need per-episode seeds (`episode_seed`), so that they add up to the whole run.

A result file holds:

- "args": the settings (paths relative to the checkout);
- "chunks": hand -> "a-b" (objects a..b-1) -> `evaluate_policy_file`'s result, with its provenance (the policy's and
  adapter's sha256, the evaluating commit, torch's CPU kernels) and the episode records;
- "results": per finished hand, its chunks' records in object order with their summary.

Resuming refuses a file made with other settings, and chunks measured with another policy or adapter file or with
other CPU kernels than torch would use now (the records would not be those of one run). Settings errors raise
`ValueError` naming the setting (`crossgrasp.eval.recipe`, `crossgrasp table1`), the value and what is valid.

Example:
    >>> object_spans(10, 4)
    {'0-4': range(0, 4), '4-8': range(4, 8), '8-10': range(8, 10)}
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

from crossgrasp.eval.episodes import NUM_TEST_POSES, summarize_episodes
from crossgrasp.paths import SHIPPED_ADAPTERS, checkout_root, in_checkout

__all__ = [
    "DEFAULT_POLICY",
    "DEFAULT_POSES",
    "HANDS",
    "SETTINGS",
    "adapter_for",
    "check_settings",
    "object_spans",
    "read_chunks",
    "refuse_other_files",
    "run_table1",
]  # fmt: skip

log = logging.getLogger(__name__)

HANDS = ("shadow", "schunk_svh", "mano", "rutgers", "allegro")  # the hands of the paper's Table 1, in its order
DEFAULT_POLICY = Path("checkpoints") / "policy" / "shadow_cpu" / "policy.pt"  # the shipped policy, in the checkout
DEFAULT_POSES = (0, 3, 9, 14, 18, 23)  # a subset of the 24 test poses spread over elevations and azimuths
# what a resumed file must share
SETTINGS = ("policy", "object_set", "objects", "poses", "max_steps", "episode_seed", "chunk", "lift_procedure")
LIFT_PROCEDURES = ("grip", "legacy")  # `SimConfig.lift_procedure`: the lift test of the env's stop
RECORDED_BEFORE = {
    "lift_procedure": "legacy",
    "object_set": "ycb",
}  # what files written before a setting was recorded ran


def object_spans(objects: int, chunk: int) -> dict[str, range]:
    """The chunks of the first `objects` objects, `chunk` objects each (0: all in one), keyed "a-b" (a..b-1)."""
    step = chunk or objects
    return {f"{a}-{min(a + step, objects)}": range(a, min(a + step, objects)) for a in range(0, objects, step)}


def adapter_for(hand: str, policy: str | Path, root: str | Path | None = None) -> Path | None:
    """The adapter file a hand drives through. A distilled student (its meta says ``method: distill``): the adapters
    its recipe trained it through (``adapters``: the folder's ``<hand>.pt``; empty: the Jacobian adapter, None).
    Else the co-trained one beside the policy for Shadow, and the checkout's transfer adapter
    `checkpoints/adapters/<hand>.pt` for the others. None (the Jacobian adapter) when that file is missing."""
    from crossgrasp.training.policy import read_policy

    root = checkout_root() if root is None else Path(root)
    meta = read_policy(policy)["meta"]
    if meta.get("method") == "distill":
        folder = meta.get("recipe", {}).get("adapters", "")
        if not folder:
            return None
        path = Path(folder) if Path(folder).is_absolute() else root / folder
        path = path / f"{hand}.pt"
    elif hand == "shadow":
        path = Path(policy).parent / "adapter.pt"
    else:
        path = root / SHIPPED_ADAPTERS / f"{hand}.pt"
    return path if path.exists() else None


def check_settings(
    *,
    hands: Sequence[str],
    objects: int,
    poses: Sequence[int],
    max_steps: int = 200,
    workers: int = 1,
    episode_seed: int | None = None,
    chunk: int = 0,
    lift_procedure: str = "grip",
    object_set: str = "ycb",
) -> None:
    """Refuse settings that cannot make a Table 1 run.

    Raises:
        ValueError: naming the option, the value given and what is valid.
    """
    from crossgrasp.hands import list_hands
    from crossgrasp.objects import load_object_set

    valid = list_hands()
    if not hands or any(h not in valid for h in hands):
        bad = [h for h in hands if h not in valid] or "none"
        raise ValueError(f"--hands: {bad} is not a list of shipped hands; valid hands: {', '.join(valid)}")
    available = len(load_object_set(object_set))
    if not 1 <= objects <= available:
        what = "the YCB test objects" if object_set == "ycb" else f"the objects of {object_set}"
        raise ValueError(f"--objects must be in 1..{available} ({what}), got {objects}")
    bad_poses = [p for p in poses if not 0 <= p < NUM_TEST_POSES]
    if not poses or bad_poses:
        raise ValueError(
            f"--poses must be indices in 0..{NUM_TEST_POSES - 1} (the fixed test poses), got {list(poses) or 'none'}"
        )
    if max_steps < 1:
        raise ValueError(f"--max-steps must be >= 1, got {max_steps}")
    if workers < 1:
        raise ValueError(f"--workers must be >= 1 (processes running the jobs), got {workers}")
    if chunk < 0:
        raise ValueError(f"--chunk must be >= 0 (objects per job; 0: a hand's objects in one job), got {chunk}")
    if chunk and episode_seed is None:
        raise ValueError(
            f"--chunk {chunk} needs --episode-seed (an integer): unseeded episodes depend on the ones run before them"
        )
    if lift_procedure not in LIFT_PROCEDURES:
        raise ValueError(f"lift_procedure must be one of {', '.join(LIFT_PROCEDURES)}, got {lift_procedure!r}")


def read_chunks(out: str | Path, settings: dict, *, flag: str = "--resume") -> dict[str, dict]:
    """The finished chunks of the result file `out`, checked to have been made with `settings` (`SETTINGS`).

    Args:
        out: a result file of `run_table1`.
        settings: the settings of the run that keeps them (the policy relative to the checkout).
        flag: the option that reads them, for the messages.

    Returns:
        hand -> span -> chunk result.

    Raises:
        ValueError: `out` is missing, is not such a file, or was made with other settings.
    """
    out = Path(out)
    if not out.exists():
        raise ValueError(f"{flag}: {out} does not exist (--out must be a result file of an earlier run)")
    try:
        old = json.loads(out.read_text())
        kept = {k: old["args"][k] for k in SETTINGS if k in old["args"] or k not in RECORDED_BEFORE}
        kept |= {k: v for k, v in RECORDED_BEFORE.items() if k not in old["args"]}
        if Path(kept["policy"]).is_absolute():  # a file written before paths were kept relative to the checkout
            kept["policy"] = in_checkout(kept["policy"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{flag}: {out} is not a Table 1 result with chunks ({exc})") from exc
    if kept != settings:
        raise ValueError(f"{flag}: {out} was made with {kept}, not {settings}: use another --out")
    return old.get("chunks", {})


def refuse_other_files(
    kept: dict, policy: str | Path, adapter: str | Path | None, capability: str | None = None
) -> None:
    """Refuse to add to a hand's kept chunks when they measured something else than a run would now.

    Chunks from before a field was recorded are not checked for it.

    Args:
        kept: the hand's chunks (span -> chunk result).
        policy: the policy file now.
        adapter: the hand's adapter file now (None: the Jacobian adapter).
        capability: torch's CPU kernels now (`torch.backends.cpu.get_cpu_capability()`); None: not checked.

    Raises:
        ValueError: a kept chunk was run with another policy or adapter file, or with other CPU kernels.
    """
    from crossgrasp.provenance import file_sha256

    now = {"policy_sha256": file_sha256(policy), "adapter_sha256": file_sha256(adapter) if adapter else None}
    for span, chunk in kept.items():
        for key, value in now.items():
            if key in chunk and chunk[key] != value:
                raise ValueError(
                    f"--resume: chunk {chunk['hand']} {span} was run with {key} {chunk[key]}, the file now has {value}: "
                    "the finished chunks measured another policy or adapter; use another --out"
                )
        if capability is not None and chunk.get("torch_cpu_capability", capability) != capability:
            raise ValueError(
                f"--resume: chunk {chunk['hand']} {span} ran torch's {chunk['torch_cpu_capability']} CPU kernels, "
                f"this process runs {capability}: its records would not be those of one run; set "
                f"ATEN_CPU_CAPABILITY={chunk['torch_cpu_capability'].lower()} or use another --out"
            )


def _run_job(job: dict) -> dict:
    """One chunk in a worker process: one intra-op thread per process, as every committed Table 1 ran."""
    import torch

    torch.set_num_threads(1)
    from crossgrasp.eval.episodes import evaluate_policy_file

    return evaluate_policy_file(**job)


def run_table1(
    policy: str | Path | None = None,
    hands: Sequence[str] = HANDS,
    objects: int = 8,
    poses: Sequence[int] = DEFAULT_POSES,
    max_steps: int = 200,
    workers: int = 2,
    episode_seed: int | None = None,
    chunk: int = 0,
    out: str | Path | None = None,
    resume: bool = False,
    progress: Callable[[str], None] | None = None,
    lift_procedure: str = "grip",
    object_set: str = "ycb",
) -> dict:
    """Run the policy on the first `objects` YCB test objects x `poses` with every hand of `hands`.

    Args:
        policy: the policy file (default: the shipped one, `DEFAULT_POLICY` in the checkout).
        hands: hand names.
        objects: the first this many YCB test objects.
        poses: indices into the 24 fixed test poses.
        max_steps: the episode length cap.
        workers: processes running the jobs (spawned; each runs torch with one thread).
        episode_seed: seed each episode by (episode_seed, its index), so that any chunk gives the records it has in
            the whole run; None: one random stream through each job's episodes.
        chunk: objects per job (0: a hand's objects in one job); needs `episode_seed`.
        out: the result file, rewritten atomically after every chunk; None: nothing is written.
        resume: keep the finished chunks of `out` (made with the same settings) and run the rest.
        progress: called with one line per finished chunk (the lines are logged too).
        lift_procedure: the lift test of the env's stop (`SimConfig.lift_procedure`); files written before it was
            recorded ran "legacy".
        object_set: the objects (default the YCB test split); a user's folder of meshes (`crossgrasp.objects.folder`)
            runs the same protocol on them.

    Returns:
        The result file's content: "args", "results" (finished hands), "chunks".

    Raises:
        ValueError: bad settings (`check_settings`), a missing policy file, `resume` without `out`, or kept chunks
            that another run made (`read_chunks`, `refuse_other_files`).
    """
    import torch

    from crossgrasp.io import atomic_write_json

    root = checkout_root()
    policy = Path(root / DEFAULT_POLICY if policy is None else policy)
    hands, poses = list(hands), [int(p) for p in poses]
    check_settings(
        hands=hands, objects=objects, poses=poses, max_steps=max_steps, workers=workers, episode_seed=episode_seed,
        chunk=chunk, lift_procedure=lift_procedure, object_set=object_set,
    )  # fmt: skip
    if not policy.is_file():
        raise ValueError(f"--policy: no policy file at {policy}")
    if resume and out is None:
        raise ValueError("--resume needs --out (the file whose finished chunks are kept)")
    spans = object_spans(objects, chunk)
    settings = {"policy": in_checkout(policy, root), "object_set": object_set, "objects": objects, "poses": poses,
                "max_steps": max_steps, "episode_seed": episode_seed, "chunk": chunk,
                "lift_procedure": lift_procedure}  # fmt: skip
    chunks: dict[str, dict] = {}
    if resume and Path(out).exists():
        chunks = read_chunks(out, settings, flag="--resume")
    capability = torch.backends.cpu.get_cpu_capability()  # what the spawned workers will run too
    jobs = []
    for hand in hands:
        adapter = adapter_for(hand, policy, root)
        if adapter is None:  # no silent fallback: say what the hand drives through instead
            note = f"{hand}: no adapter file found; it drives through the Jacobian adapter (JacobianAdapter)"
            log.warning(note)
            if progress is not None:
                progress(note)
        refuse_other_files(chunks.get(hand, {}), policy, adapter, capability)
        for span, objs in spans.items():
            if span not in chunks.get(hand, {}):
                jobs.append((span, {
                    "policy": str(policy), "hand": hand, "adapter": None if adapter is None else str(adapter),
                    "objects": object_set, "object_limit": objects, "poses": poses, "max_steps": max_steps,
                    "episode_seed": episode_seed, "episodes_of": list(objs), "root": str(root),
                    "lift_procedure": lift_procedure,
                }))  # fmt: skip
    done: dict[str, dict] = {}

    def merge(hand: str) -> None:  # a hand's result once all its chunks are in: records in object order
        parts = chunks.get(hand, {})
        if all(span in parts for span in spans):
            ordered = [parts[span] for span in spans]
            records = [r for part in ordered for r in part["records"]]
            done[hand] = ordered[0] | summarize_episodes(records) | {"records": records, "episodes_of": None}

    def content() -> dict:
        args = {"policy": settings["policy"], "hands": hands, "objects": objects, "poses": poses, "max_steps": max_steps,
                "workers": workers, "episode_seed": episode_seed, "chunk": chunk, "resume": resume,
                "out": None if out is None else in_checkout(out, root), "lift_procedure": lift_procedure,
                "object_set": object_set}  # fmt: skip
        return {"args": args, "results": [done[h] for h in hands if h in done], "chunks": chunks}

    for hand in hands:
        merge(hand)
    if jobs:
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(_run_job, job): span for span, job in jobs}
            for future in as_completed(futures):
                r, span = future.result(), futures[future]
                chunks.setdefault(r["hand"], {})[span] = r
                merge(r["hand"])
                line = f"{r['hand']} objects {span}: success {100 * r['success_rate']:.1f} % of {r['episodes']}"
                log.info(line)
                if progress is not None:
                    progress(line)
                if out is not None:  # after every chunk, atomically: a run stopped halfway keeps what it finished
                    atomic_write_json(out, content())
    return content()

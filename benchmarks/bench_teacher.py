"""The closed-loop teacher against the open-loop interpolated expert, from the env's own starts, per hand.

    python benchmarks/bench_teacher.py run --hand shadow --episodes 200            # all three modes, resumable
    python benchmarks/bench_teacher.py run --hand allegro --episodes 200 --modes teacher
    python benchmarks/bench_teacher.py report                                      # -> results/teacher.json

Modes, each on the same episodes: seeds 1000 .. 1000 + N - 1 of GraspEnv over the hand's training objects that have
grasps in its store (data/grasps/<hand>); the env draws the object and the start from the seed, as in training. The
teacher's defaults were chosen on seeds 0-99 (Shadow) and 0-59 (Schunk SVH), so the reported seeds are others.
- teacher: `GraspTeacher` (crossgrasp.demos.teacher) from the reset to the end;
- open_loop: the paper's interpolated demonstration (`DemoPlanner`), planned once at the reset toward the grasp the
  teacher chooses there;
- perturbed: 30 uniformly random env actions (within the bounds, never stopping) from the reset, then the teacher.

An episode succeeds when the env's stop (close, Q1, lift test) passes. Every episode's record (object, grasp, success,
stop, steps, phase counts) is kept in results/teacher/<hand>_<mode>.json, written atomically every 10 episodes; a
run resumes at the first seed it does not hold. The env is GraspEnv without the observation transforms (the experts
read the privileged state), with the default SimConfig (the grip lift test).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
from common import machine_info, rate

from crossgrasp.io import atomic_write_json

RESULTS = Path(__file__).resolve().parent / "results"
PARTS = RESULTS / "teacher"
SUMMARY = RESULTS / "teacher.json"
STORE = Path(__file__).resolve().parent.parent / "data" / "grasps"
MODES = ("teacher", "open_loop", "perturbed")
PREFIX_STEPS = 30
FIRST_SEED = 1000  # the teacher's settings were chosen on seeds 0-99; the reported episodes are seeds 1000 on


def _objects(hand: str):
    from crossgrasp.demos.store import GraspStore
    from crossgrasp.objects import load_object_set

    store = GraspStore(STORE, hand)
    have = {name for name, g in store.scan().items() if len(g)}
    objects = load_object_set("train")
    return store, objects.subset([n for n in objects.names if n in have])


def run(
    hand: str,
    episodes: int,
    modes: list[str],
    progress: bool = True,
    parts: Path = PARTS,
    overrides: tuple = (),
    first_seed: int = FIRST_SEED,
) -> None:
    from crossgrasp.demos.rollout import OpenLoopExpert, TeacherExpert, expert_episode, random_prefix
    from crossgrasp.demos.teacher import GraspTeacher
    from crossgrasp.demos.teacher_config import teacher_config
    from crossgrasp.envs import GraspEnv
    from crossgrasp.hands import load_hand

    spec = load_hand(hand)
    store, objects = _objects(hand)
    if not len(objects.names):
        raise SystemExit(f"no training object has grasps of {hand} in {store.folder}")
    env = GraspEnv(hand=spec, objects=objects, seed=0)
    teacher = GraspTeacher(spec, teacher_config(spec.name, overrides))  # the hand's settings, then the overrides
    parts.mkdir(parents=True, exist_ok=True)
    try:
        for mode in modes:
            path = parts / f"{hand}_{mode}.json"
            part = json.loads(path.read_text()) if path.exists() else {"meta": {}, "episodes": []}
            part["meta"] = {
                "hand": hand, "mode": mode, "objects": len(objects.names), "teacher": dataclasses.asdict(teacher.cfg),
                **machine_info(),
            }  # fmt: skip
            have = {e["seed"] for e in part["episodes"]}
            todo = [s for s in range(first_seed, first_seed + episodes) if s not in have]
            expert = OpenLoopExpert(teacher) if mode == "open_loop" else TeacherExpert(teacher)
            bar = None
            if progress:
                from tqdm import tqdm

                bar = tqdm(total=len(todo), desc=f"{hand} {mode}", unit="ep")
            for i, seed in enumerate(todo):
                t0 = time.perf_counter()
                prefix = random_prefix(np.random.default_rng(10_000 + seed)) if mode == "perturbed" else None
                _, info = expert_episode(
                    env, expert, store, seed=seed, prefix=prefix, prefix_steps=PREFIX_STEPS if prefix else 0
                )
                info["seconds"] = time.perf_counter() - t0
                part["episodes"].append(info)
                if (i + 1) % 10 == 0 or i + 1 == len(todo):
                    part["episodes"].sort(key=lambda e: e["seed"])
                    atomic_write_json(path, part)
                if bar is not None:
                    ok = sum(e["success"] for e in part["episodes"])
                    bar.set_postfix(success=f"{ok}/{len(part['episodes'])}")
                    bar.update(1)
            if bar is not None:
                bar.close()
    finally:
        env.close()


def report(parts: Path = PARTS, summary: Path = SUMMARY) -> dict:
    out: dict = {}
    for path in sorted(parts.glob("*.json")):
        part = json.loads(path.read_text())
        eps = part["episodes"]
        hand, mode = part["meta"]["hand"], part["meta"]["mode"]
        stopped = [e for e in eps if e["stopped"]]
        ends: dict = {}
        for e in eps:
            ends[e["ended"]] = ends.get(e["ended"], 0) + 1
        out.setdefault(hand, {})[mode] = {
            "success": rate(sum(e["success"] for e in eps), len(eps)),
            "stopped": rate(len(stopped), len(eps)),
            "success_when_stopped": rate(sum(e["success"] for e in stopped), len(stopped)),
            "ended": ends,
            "mean_steps": float(np.mean([e["steps"] for e in eps])) if eps else None,
            "objects": len({e["object"] for e in eps}),
            "seconds_per_episode": float(np.mean([e.get("seconds", 0.0) for e in eps])) if eps else None,
            "meta": part["meta"],
        }
    atomic_write_json(summary, out)
    for hand, modes in out.items():
        for mode, r in modes.items():
            s = r["success"]
            print(
                f"{hand:11s} {mode:10s} {s['k']:4d}/{s['n']:<4d} {s['rate']:.3f} "
                f"[{s['wilson95'][0]:.3f}, {s['wilson95'][1]:.3f}]  stopped {r['stopped']['rate']:.3f}  "
                f"success|stopped {r['success_when_stopped']['rate'] or 0:.3f}  steps {r['mean_steps']:.0f}  {r['ended']}"
            )
    return out


def merge(hand: str, modes: list[str], sources: list[Path], parts: Path = PARTS) -> None:
    """Join the records of one hand and mode run in pieces (e.g. two processes, `--first-seed` 1000 and 1100, each
    into its own `--parts` folder) into `parts`; the pieces must share the teacher's settings."""
    from crossgrasp.io import atomic_write_json

    for mode in modes:
        pieces = [json.loads((src / f"{hand}_{mode}.json").read_text()) for src in sources]
        settings = {json.dumps(p["meta"]["teacher"], sort_keys=True) for p in pieces}
        if len(settings) != 1:
            raise SystemExit(f"merge: the pieces of {hand} {mode} ran with different teacher settings")
        episodes = sorted((e for p in pieces for e in p["episodes"]), key=lambda e: e["seed"])
        seeds = [e["seed"] for e in episodes]
        if len(set(seeds)) != len(seeds):
            raise SystemExit(f"merge: the pieces of {hand} {mode} overlap")
        atomic_write_json(parts / f"{hand}_{mode}.json", {"meta": pieces[0]["meta"], "episodes": episodes})
        print(f"{hand} {mode}: {len(episodes)} episodes, seeds {seeds[0]}-{seeds[-1]}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("stage", choices=["run", "report", "merge"])
    ap.add_argument("--hand", default="shadow")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    ap.add_argument(
        "--first-seed", type=int, default=FIRST_SEED, help="episodes are seeds first-seed, first-seed + 1, ..."
    )
    ap.add_argument("--parts", type=Path, default=PARTS, help="the folder of the per-episode records")
    ap.add_argument("--from", dest="sources", type=Path, nargs="+", default=[], help="merge: the pieces' folders")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("overrides", nargs="*", help="TeacherConfig settings, e.g. close_fraction=0.5")
    args = ap.parse_intermixed_args(argv)
    if args.stage == "run":
        run(args.hand, args.episodes, args.modes, progress=not args.no_progress, parts=args.parts,
            overrides=tuple(args.overrides), first_seed=args.first_seed)  # fmt: skip
    elif args.stage == "merge":
        merge(args.hand, args.modes, args.sources, args.parts)
    else:
        report(args.parts, args.parts / "summary.json" if args.parts != PARTS else SUMMARY)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""How far the teacher's chosen grasp is turned from the hand at the env's start: why a student cannot follow it.

    python benchmarks/teacher_grasp_turn.py                   # -> results/distill/teacher_grasp_turn.json
    python benchmarks/teacher_grasp_turn.py --episodes 60 --hands shadow allegro

At each seeded start (training objects with stored grasps, the env's own starts from seed `--first-seed` on) the
teacher of the distillation recipe is reset once per grasp source (`TeacherConfig.grasps`): "stored" (runs v3-v5: the
object's synthesised grasps) and "straight" (the straight-in grasps made at the start). Per source and hand: how many
grasps it could reach (a grasp whose hand would reach below the table is not; the teacher heads for its choice anyway
when none is left), and the angle between the start's orientation and the chosen grasp's (rad; mean, median),
beside the least such angle over the reachable ones. A stored grasp ~1.5 rad away whose choice the student cannot
see from its observation (it depends on which few grasps the store holds for this object) is what runs v3-v5's
students averaged over (RESULTS.md "Issue 22, fourth session"); a straight grasp is not turned at all.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from common import machine_info

from crossgrasp.io import atomic_write_json

OUT = Path(__file__).resolve().parent / "results" / "distill" / "teacher_grasp_turn.json"
HANDS = ["shadow", "schunk_svh", "allegro", "mano", "rutgers"]


def measure(hand: str, episodes: int, first_seed: int) -> dict:
    from crossgrasp.demos.store import GraspStore
    from crossgrasp.demos.teacher import GraspTeacher, TeacherState, _angle
    from crossgrasp.demos.teacher_config import teacher_config
    from crossgrasp.hands import load_hand
    from crossgrasp.objects import load_object_set
    from crossgrasp.training.distill import load_distill_config
    from crossgrasp.training.env import make_grasp_env

    config = load_distill_config("train/distill")
    spec, store = load_hand(hand), GraspStore(config.store, hand)
    have = {n for n, g in store.scan().items() if len(g)}
    full = load_object_set(config.objects)
    env = make_grasp_env(spec, config.observation, full.subset([n for n in full.names if n in have]), config.seed)
    base = env.base_env
    teachers = {
        source: GraspTeacher(spec, teacher_config(hand, [*config.teacher, f"grasps={source}"]))
        for source in ("stored", "straight")
    }
    rows = {source: {"chosen": [], "least": [], "grasps": []} for source in teachers}
    try:
        for i in range(episodes):
            env.set_seed(first_seed + i)
            env.reset()
            state = TeacherState.from_env(env)
            for source, t in teachers.items():
                chosen = t.reset(store.load(base.object_name), state, base.object_query)
                H = t.hand_pose(state)
                ok = t._reachable(state)
                turn = np.array([_angle(H[:3, :3].T @ t.grasp_pose(state, j)[:3, :3]) for j in range(len(ok))])
                rows[source]["chosen"].append(turn[chosen])
                rows[source]["least"].append(turn[ok].min() if ok.any() else turn.min())
                rows[source]["grasps"].append(int(ok.sum()))
    finally:
        env.close()
    out = {}
    for source, r in rows.items():
        out[source] = {
            "episodes": episodes,
            "reachable_grasps_mean": float(np.mean(r["grasps"])),
            "chosen_turn_mean": float(np.mean(r["chosen"])),
            "chosen_turn_median": float(np.median(r["chosen"])),
            "least_turn_mean": float(np.mean(r["least"])),
            "least_turn_median": float(np.median(r["least"])),
        }
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hands", nargs="+", default=HANDS)
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    results = {}
    for hand in args.hands:
        results[hand] = measure(hand, args.episodes, args.first_seed)
        for source, r in results[hand].items():
            print(f"{hand:11s} {source:8s} grasps {r['reachable_grasps_mean']:4.1f}  chosen turn mean "
                  f"{r['chosen_turn_mean']:.2f} median {r['chosen_turn_median']:.2f}  least mean "
                  f"{r['least_turn_mean']:.2f} median {r['least_turn_median']:.2f} rad", flush=True)  # fmt: skip
        atomic_write_json(args.out, {"machine": machine_info(), "first_seed": args.first_seed, "results": results})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

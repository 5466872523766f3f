"""The teacher alone through each adapter path: what a student that copies its labels can reach at best.

    python benchmarks/bench_teacher_paths.py                               # -> results/distill/teacher_paths.json
    python benchmarks/bench_teacher_paths.py --hands shadow allegro --episodes 24 --paths jacobian_target

A DAgger student acts through its hand's adapter; its labels are the teacher's policy-side actions. The teacher that
acts on those labels through the same adapter (teacher share 1, `collect_episode(teacher_in="adapter")`) is the
ceiling of a perfect copy. Paths (the distillation recipe's settings, recipes/train/distill.yaml, with these changed):

- ``joints``: the teacher in joint space past the adapter (its own rate; no student can follow it exactly);
- ``learned_measured``: the labels' displacements at the measured joints, the learned adapter at the measured joints
  (the first distillation run's setting);
- ``learned_target``: the teacher steps in key point space (`servo: keypoints`) through the learned adapter, which
  stands at the joint targets, and labels its own requests;
- ``jacobian_target``: the same through the damped-least-squares Jacobian adapter (the recipe's);
- ``jacobian_target_funnel`` / ``funnel1``: the same with the approach funnel (`TeacherConfig.funnel` 0.5 / 1.0);
- ``jacobian_target_direct``: funnel 1.0 and no swing out on the reach (`swing_clearance` 0);
- ``jacobian_target_direct_argmin``: and the grasp re-chosen as the cheapest at every reach step (`switch_ratio` 1).
- ``straight``: the recipe's teacher (`grasps: straight`, grasps made at each start: straight in along the palm
  normal, no turn). It needs no stored grasps, so its episodes are drawn from every training object, not only those
  a store holds grasps of: the same seeds are other episodes than the other paths'.
- ``straight_shift02`` / ``straight_shift06``: the same with the palm 2 / 6 cm (instead of 4) back along the
  fingers' way from the line through the object's centre (`straight_shift`).

With `--student RUN`, the student of a distillation run's checkpoint (RUN/checkpoint.pt) plays the same episodes
alone (path ``student``, the run's own settings): the teacher against the student on the same episodes.

Every path plays the same seeded episodes (training objects with grasps, the env's own starts, seeds from
`--first-seed`); rates carry Wilson 95 % intervals.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from common import machine_info, rate

from crossgrasp.io import atomic_write_json

OUT = Path(__file__).resolve().parent / "results" / "distill" / "teacher_paths.json"
HANDS = ["shadow", "schunk_svh", "allegro", "mano", "rutgers"]
_STRAIGHT = "close_keypoints=0.005, servo=keypoints, funnel=1.0, swing_clearance=0.0, switch_ratio=1.0, grasps=straight"
PATHS = {
    "joints": ["adapters=checkpoints/adapters", "observation.adapter_joints=measured",
               "observation.key_points_at=measured", "teacher=[close_keypoints=0.005]"],
    "learned_measured": ["adapters=checkpoints/adapters", "observation.adapter_joints=measured",
                         "observation.key_points_at=measured", "teacher=[close_keypoints=0.005]"],
    "learned_target": ["adapters=checkpoints/adapters"],
    "jacobian_target": [],
    "jacobian_target_funnel": ["teacher=[close_keypoints=0.005, servo=keypoints, funnel=0.5]"],
    "jacobian_target_funnel1": ["teacher=[close_keypoints=0.005, servo=keypoints, funnel=1.0]"],
    "jacobian_target_direct": ["teacher=[close_keypoints=0.005, servo=keypoints, funnel=1.0, swing_clearance=0.0]"],
    "jacobian_target_direct_argmin": ["teacher=[close_keypoints=0.005, servo=keypoints, funnel=1.0, swing_clearance=0.0, "
                                      "switch_ratio=1.0]"],
    "straight": [],
    **{f"straight_shift{abs(round(100 * x)):02d}": [f"teacher=[{_STRAIGHT}, straight_shift={x}]"] for x in (-0.02, -0.06)},
}  # fmt: skip
TEACHER_IN = {"joints": "joints"}  # every other path: the teacher's policy-side action through the adapter


def run_path(path: str, hand: str, episodes: int, first_seed: int, out: Path, student: Path | None = None) -> dict:
    import numpy as np
    from tqdm import tqdm

    from crossgrasp.config import load_config
    from crossgrasp.io import load_payload
    from crossgrasp.training.distill import DistillConfig, DistillRun, collect_episode, load_distill_config

    here = [f"hands=[{hand}]", "held_out=[]", "validation.objects=[]", f"out={out / path / hand}"]
    if student is not None:  # the run's own settings and its student's weights
        payload = load_payload(student / "checkpoint.pt", "crossgrasp-distill-1", "a distillation checkpoint",
                               weights_only=False)  # fmt: skip
        run = DistillRun(load_config(DistillConfig, data=payload["recipe"], overrides=here))
        run.student.load_state_dict(payload["student"])
    else:
        run = DistillRun(load_distill_config("train/distill", [*PATHS[path], *here]))
    h = run.hands[hand]
    rng = np.random.default_rng(0)
    rows, t0 = [], time.perf_counter()
    for i in tqdm(range(episodes), desc=f"{path} {hand}", leave=False):
        _, info = collect_episode(
            h.env, h.teacher, run.student, h.store, seed=first_seed + i, teacher_share=0.0 if student else 1.0, rng=rng,
            teacher_in=TEACHER_IN.get(path, "adapter"),
        )  # fmt: skip
        rows.append({k: info[k] for k in ("object", "seed", "success", "ended", "steps")})
    h.env.close()
    k = sum(r["success"] for r in rows)
    return {**rate(k, len(rows)), "seconds": time.perf_counter() - t0, "episodes": rows}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hands", nargs="+", default=HANDS)
    ap.add_argument("--paths", nargs="+", default=list(PATHS), choices=list(PATHS))  # --student: path "student"
    ap.add_argument("--episodes", type=int, default=24)
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--student", type=Path, default=None, help="a distillation run folder: its student plays instead")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    if args.student is not None:
        args.paths = ["student"]
    import tempfile

    results = json.loads(args.out.read_text())["results"] if args.out.exists() else {}
    with tempfile.TemporaryDirectory() as tmp:
        for path in args.paths:
            for hand in args.hands:
                r = run_path(path, hand, args.episodes, args.first_seed, Path(tmp), args.student)
                if args.student is not None:
                    state = json.loads((args.student / "state.json").read_text())
                    r["run"] = {"folder": str(args.student), "round": state["round"], "updates": state["updates"]}
                results.setdefault(path, {})[hand] = r
                lo, hi = r["wilson95"]
                print(f"{path:17s} {hand:11s} {r['k']:3d} / {r['n']:3d} = {100 * r['rate']:5.1f} % "
                      f"({100 * lo:.1f}-{100 * hi:.1f}) {r['seconds']:.0f} s", flush=True)  # fmt: skip
                atomic_write_json(
                    args.out,
                    {"machine": machine_info(), "first_seed": args.first_seed, "episodes": args.episodes,
                     "results": results},
                )  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

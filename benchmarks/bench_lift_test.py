"""The lift test on a fixed set of Shadow candidates: kept / validated, failure modes, s / trial, repeatability.

Stages (each resumable object by object; run them in this order, one process at a time on a shared machine):

    python benchmarks/bench_lift_test.py candidates              # synthesise the fixed candidate set (cached)
    python benchmarks/bench_lift_test.py validate --setting new  # the validator's keep rule, pipeline order, s/trial
    python benchmarks/bench_lift_test.py repeat --setting new    # 3 rounds over each object's candidates, one world
    python benchmarks/bench_lift_test.py alone --setting new     # 3 trials each in a fresh world (ranks 0-3)
    python benchmarks/bench_lift_test.py sweep                   # one trial per candidate for each sweep setting
    python benchmarks/bench_lift_test.py store                   # re-check a sample of the grasp store
    python benchmarks/bench_lift_test.py report                  # -> benchmarks/results/lift_test.json

(the same with ``--setting old``: `SimConfig(lift_procedure="legacy")`, the procedure before this benchmark).

The candidate set is made as the synthesis pipeline makes it (`crossgrasp.demos.pipeline.synthesize_object`): the
Shadow synthesis recipe (recipes/synth/shadow.yaml), every 20th object of its object list (30 training objects, 25
blobs and 5 procedural shapes), the object settled in the validator's world, round 0's seed, and the 8 lowest-energy
candidates of the batch that pass the geometric filter. It is written to `benchmarks/results/lift_test_candidates.npz`
(hand poses in the object frame and in the synthesis world, joints, energies), so every setting is measured on the
same candidates.

What each stage measures, per setting (the synthesis recipe's `sim` section, with the setting's changes):
- validate: `GraspValidator.check` (the validator's own keep rule: every one of its `repeats` = 2 trials succeeds with
  Q1 >= 0.04, stopping at the first failure) on each candidate in energy order, one validator per object, as
  `synthesize_object` does: kept / validated, and wall seconds per trial (no instrumentation).
- repeat: the same world runs 3 rounds over the object's candidates (c0 c1 ... c7, c0 c1 ... ): each trial after other
  trials; a grasp is repeatable when its 3 verdicts agree. Each trial is also classified, from the object's and the
  hand's heights recorded at every physics step: kept; lost (blew up, sank, left the table); low Q1 (lifted, Q1 <
  0.04); pushed (the object moved > 2 cm sideways before the hand rose); never rose (peak rise < 2 cm: the fingers
  let it go); slipped (rose >= 2 cm, then fell below the success rise). Joints past their URDF limits at the end of
  the squeeze are counted too, in the closing direction (a motor drove them) and any (contacts pushed them).
- alone: ranks 0-3 of every object (120 grasps), each trial in a fresh validator (a new PyBullet world, the object
  settled again), 3 times; compared with the same grasps' 3 verdicts in `repeat`.
- sweep: one trial per candidate for the settings that chose the grip torque and tell the parts apart.
- store: a fixed sample (seeded) of the kept grasps of data/grasps/shadow, each through `check` with the new and the
  old procedure: how many are kept again.

Ranks 0-3 (the 4 lowest-energy candidates of each object) are where the grip torque was chosen; ranks 4-7 are held out
and reported apart.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from common import rate

from crossgrasp.io import atomic_write_bytes, atomic_write_json

RESULTS = Path(__file__).resolve().parent / "results"
CANDIDATES = RESULTS / "lift_test_candidates.npz"
PARTS = RESULTS / "lift_test_parts"
SUMMARY = RESULTS / "lift_test.json"
HAND = "shadow"
EVERY = 20  # every 20th object of the recipe's list: 30 objects
PER_OBJECT = 8
TUNED_RANKS = 4  # ranks 0-3: where the grip torque was chosen; 4-7 held out
ROUNDS = 3
STORE_ROOT = Path(__file__).resolve().parent.parent / "data" / "grasps"
STORE_SAMPLE = 120
SETTINGS = {  # name -> SimConfig changes to the synthesis recipe's `sim` section
    "new": {},
    "old": {"lift_procedure": "legacy"},
}
SWEEP = {
    "new": {},
    "old": {"lift_procedure": "legacy"},
    "grip_0.25": {"grip_torque": 0.25},
    "grip_1.0": {"grip_torque": 1.0},
    "grip_2.0": {"grip_torque": 2.0},
    "no_pair_order": {"deterministic_pairs": False},
    "no_flush": {"flush_contacts": False},
    "no_independence": {"deterministic_pairs": False, "flush_contacts": False},
}


# -- the candidate set ----------------------------------------------------------------------------------------------
def load_candidates(path: Path = CANDIDATES) -> dict:
    """The cached candidate set: arrays keyed by field, one row per candidate (empty when not made yet)."""
    if not path.exists():
        return {}
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _save_candidates(cands: dict, path: Path = CANDIDATES) -> None:
    buf = io.BytesIO()
    np.savez(buf, **cands)
    atomic_write_bytes(path, buf.getvalue())


def make_candidates(path: Path = CANDIDATES) -> dict:
    """Synthesise (or finish) the fixed candidate set; objects already in the file are skipped."""
    from crossgrasp.demos.pipeline import _object_seed
    from crossgrasp.demos.recipe import load_synth_recipe, recipe_objects
    from crossgrasp.demos.synthesis import GraspSynthesizer
    from crossgrasp.demos.validate import GraspValidator
    from crossgrasp.geometry.rotations import quat_to_matrix
    from crossgrasp.hands import load_hand

    recipe = load_synth_recipe(hand=HAND)
    objects = recipe_objects(recipe)
    names = objects.names[::EVERY]
    spec = load_hand(HAND)
    synth = GraspSynthesizer(spec, recipe.options.synth)
    validator = GraspValidator(spec, recipe.options.sim)  # only its world's settling of the object
    cands = load_candidates(path)
    done = set(cands.get("object", np.zeros(0, dtype=str)).tolist())
    rows = {k: list(v) for k, v in cands.items()}
    try:
        for name in names:
            if name in done:
                continue
            t0 = time.perf_counter()
            asset = objects.get(name)
            pos, quat = validator.set_object(asset)
            T_obj = np.eye(4)
            T_obj[:3, :3], T_obj[:3, 3] = quat_to_matrix(quat), pos
            seed = _object_seed(recipe.options.seed, name, 0)
            out = synth.run(asset, (pos, quat), seed=seed)
            order = [i for i in np.argsort(out.energy) if out.passed[i]][:PER_OBJECT]
            for rank, i in enumerate(order):
                new = {
                    "object": name,
                    "rank": rank,
                    "seed": seed,
                    "hand_pose_world": out.hand_pose[i],
                    "hand_pose_object": np.linalg.inv(T_obj) @ out.hand_pose[i],
                    "q": out.q[i],
                    "energy": out.energy[i],
                    "object_position": np.asarray(pos),
                    "object_quaternion": np.asarray(quat),
                }
                for k, v in new.items():
                    rows.setdefault(k, []).append(v)
            _save_candidates({k: np.asarray(v) for k, v in rows.items()}, path)
            print(f"{name}: {len(order)} candidates ({out.passed.sum()} passed), {time.perf_counter() - t0:.0f} s")
    finally:
        validator.close()
    return load_candidates(path)


# -- the trials ------------------------------------------------------------------------------------------------------
def _recipe():
    from crossgrasp.demos.recipe import load_synth_recipe

    return load_synth_recipe(hand=HAND)


def _sim(changes: dict):
    return dataclasses.replace(_recipe().options.sim, **changes)


def _validator(changes: dict):
    from crossgrasp.demos.validate import GraspValidator
    from crossgrasp.hands import load_hand

    return GraspValidator(load_hand(HAND), _sim(changes), min_q1=_recipe().options.min_q1)


def _object_frame(pos, quat) -> np.ndarray:
    from crossgrasp.geometry.rotations import quat_to_matrix

    T = np.eye(4)
    T[:3, :3], T[:3, 3] = quat_to_matrix(quat), pos
    return T


class Recorder:
    """Records the hand root's and the object's heights at every physics step of a validator's world."""

    def __init__(self, validator) -> None:
        self.world = validator.world
        self.rows: list[tuple[float, float, float, float]] = []
        step = self.world.client.stepSimulation

        def recorded(*args, _step=step):
            out = _step(*args)
            self.rows.append((float(self.world.hand.root_pose()[0][2]), *map(float, self.world.object_pose()[0])))
            return out

        self.world.client.stepSimulation = recorded


def _classify(check, rows: np.ndarray, spec, closing: np.ndarray) -> dict:
    """A trial's record: the verdict, its failure mode and the joints past their limits after the squeeze."""
    hand_z = rows[:, 0]
    rising = np.nonzero(hand_z > hand_z[0] + 0.002)[0]
    start = int(rising[0]) if len(rising) else len(rows) - 1
    push = float(np.linalg.norm(rows[start, 1:3] - rows[0, 1:3]))
    peak = float(rows[start:, 3].max() - rows[0, 3])
    if check.kept:
        mode = "kept"
    elif check.lost:
        mode = "lost"
    elif check.success:
        mode = "low_q1"
    elif push > 0.02:
        mode = "pushed"
    elif peak < 0.02:
        mode = "never_rose"
    else:
        mode = "slipped"
    q = check.q_closed
    past = np.maximum(q - spec.upper, spec.lower - q)
    closing_limit = np.where(closing > 0, spec.upper, spec.lower)
    past_closing = np.where(closing != 0, (q - closing_limit) * np.sign(closing), -np.inf)
    return {
        "kept": bool(check.kept),
        "success": bool(check.success),
        "q1": float(check.q1),
        "rise": float(check.rise),
        "mode": mode,
        "push": push,
        "peak": peak,
        "past_limit": float(past.max()),
        "past_limit_closing": float(past_closing.max()),
    }


def _part(stage: str, setting: str) -> Path:
    return PARTS / f"{stage}_{setting}.json"


def _load_part(path: Path) -> dict:
    return json.loads(path.read_text()) if path.exists() else {}


def _by_object(cands: dict, max_rank: int | None = None) -> dict[str, np.ndarray]:
    out = {}
    for obj in dict.fromkeys(cands["object"].tolist()):
        sel = cands["object"] == obj
        if max_rank is not None:
            sel &= cands["rank"] < max_rank
        out[obj] = np.nonzero(sel)[0]
    return out


def _run_objects(stage: str, setting: str, changes: dict, work, max_rank: int | None = None) -> dict:
    """Run `work(obj, rows, asset)` per object not in the stage's part file yet; the file is rewritten after each."""
    from crossgrasp.objects import load_object_set

    cands = load_candidates()
    if not cands:
        raise SystemExit("no candidate set: run the `candidates` stage first")
    path = _part(stage, setting)
    part = _load_part(path)
    part.setdefault("meta", {"setting": setting, "changes": changes, "machine": _machine()})
    objects = load_object_set("train")
    for obj, rows in _by_object(cands, max_rank).items():
        if obj in part.get("objects", {}):
            continue
        t0 = time.perf_counter()
        part.setdefault("objects", {})[obj] = work(obj, rows, cands, objects.get(obj), changes)
        atomic_write_json(path, part)
        print(f"{stage} {setting} {obj}: {time.perf_counter() - t0:.0f} s", flush=True)
    return part


def _machine() -> dict:
    from crossgrasp.provenance import code_version

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from common import machine_info

    return machine_info(commit=code_version(), load_average=os.getloadavg())


def _validate_object(obj, rows, cands, asset, changes) -> dict:
    v = _validator(changes)
    try:
        T = _object_frame(*v.set_object(asset))
        trials = 0
        trial = v.trial

        def counted(*a, _trial=trial):
            nonlocal trials
            trials += 1
            return _trial(*a)

        v.trial = counted
        out = []
        t0 = time.perf_counter()
        for i in rows:  # ranks are in energy order, as the pipeline validates them
            check = v.check(T @ cands["hand_pose_object"][i], cands["q"][i])
            out.append({"index": int(i), "kept": bool(check.kept), "rise": float(check.rise), "q1": float(check.q1)})
        return {"checks": out, "trials": trials, "seconds": time.perf_counter() - t0}
    finally:
        v.close()


def _repeat_object(obj, rows, cands, asset, changes) -> dict:
    v = _validator(changes)
    try:
        T = _object_frame(*v.set_object(asset))
        rec = Recorder(v)
        out = {str(int(i)): [] for i in rows}
        for _ in range(ROUNDS):
            for i in rows:
                rec.rows.clear()
                check = v.trial(T @ cands["hand_pose_object"][i], cands["q"][i])
                out[str(int(i))].append(_classify(check, np.array(rec.rows), v.spec, v.closing))
        return out
    finally:
        v.close()


def _alone_object(obj, rows, cands, asset, changes) -> dict:
    out = {}
    for i in rows:
        verdicts = []
        for _ in range(ROUNDS):
            v = _validator(changes)
            try:
                T = _object_frame(*v.set_object(asset))
                check = v.trial(T @ cands["hand_pose_object"][i], cands["q"][i])
                verdicts.append({"kept": bool(check.kept), "rise": float(check.rise)})
            finally:
                v.close()
        out[str(int(i))] = verdicts
    return out


def _sweep_object(obj, rows, cands, asset, changes) -> dict:
    out = {}
    for name, ch in SWEEP.items():
        v = _validator(ch)
        try:
            T = _object_frame(*v.set_object(asset))
            rec = Recorder(v)
            res = []
            for i in rows:
                rec.rows.clear()
                check = v.trial(T @ cands["hand_pose_object"][i], cands["q"][i])
                res.append(_classify(check, np.array(rec.rows), v.spec, v.closing))
            out[name] = res
        finally:
            v.close()
    return out


def store_sample(n: int = STORE_SAMPLE, seed: int = 0) -> list[tuple[str, int]]:
    """A fixed sample of (object, grasp index) from the kept grasps of data/grasps/shadow."""
    from crossgrasp.demos.store import GraspStore

    store = GraspStore(STORE_ROOT, HAND)
    pairs = [(obj, k) for obj, g in sorted(store.scan().items()) for k in range(len(g))]
    pick = np.random.default_rng(seed).choice(len(pairs), size=min(n, len(pairs)), replace=False)
    return sorted(pairs[j] for j in pick)


def run_store() -> dict:
    """Check the store sample with the new and the old procedure (`GraspValidator.check`, one validator per object)."""
    from crossgrasp.demos.store import GraspStore
    from crossgrasp.objects import load_object_set

    store = GraspStore(STORE_ROOT, HAND)
    objects = load_object_set("train")
    sample = store_sample()
    path = _part("store", "all")
    part = _load_part(path)
    part.setdefault("meta", {"sample": len(sample), "seed": 0, "machine": _machine()})
    todo = sorted({obj for obj, _ in sample})
    for obj in todo:
        if obj in part.get("objects", {}):
            continue
        t0 = time.perf_counter()
        g = store.load(obj)
        res = {}
        for setting, changes in SETTINGS.items():
            v = _validator(changes)
            try:
                T = _object_frame(*v.set_object(objects.get(obj)))
                res[setting] = []
                for o, k in sample:
                    if o != obj:
                        continue
                    check = v.check(T @ g.hand_pose[k], g.q[k])
                    res[setting].append({"grasp": k, "kept": bool(check.kept), "rise": float(check.rise)})
            finally:
                v.close()
        part.setdefault("objects", {})[obj] = res
        atomic_write_json(path, part)
        print(f"store {obj}: {time.perf_counter() - t0:.0f} s", flush=True)
    return part


# -- the report ------------------------------------------------------------------------------------------------------
def report() -> dict:
    """Summarise every part file into benchmarks/results/lift_test.json."""
    cands = load_candidates()
    rank = cands["rank"]
    out: dict = {
        "candidates": {
            "file": str(CANDIDATES.relative_to(RESULTS.parent.parent)),
            "count": len(rank),
            "objects": sorted(set(cands["object"].tolist())),
            "made_as": "recipes/synth/shadow.yaml; every 20th object of its list; round-0 seed; the 8 lowest-energy "
            "candidates passing the geometric filter",
        },
        "settings": SETTINGS,
    }
    for setting in SETTINGS:
        res: dict = {}
        val = _load_part(_part("validate", setting))
        if val.get("objects"):
            checks = [c for o in val["objects"].values() for c in o["checks"]]
            kept = np.array([c["kept"] for c in checks])
            held = np.array([rank[c["index"]] >= TUNED_RANKS for c in checks])
            trials = sum(o["trials"] for o in val["objects"].values())
            seconds = sum(o["seconds"] for o in val["objects"].values())
            res["validate"] = {
                "kept_per_validated": rate(kept.sum(), len(kept)),
                "ranks_0_3": rate(kept[~held].sum(), (~held).sum()),
                "ranks_4_7_held_out": rate(kept[held].sum(), held.sum()),
                "trials": trials,
                "seconds_per_trial": seconds / max(trials, 1),
                "meta": val["meta"],
            }
        rep = _load_part(_part("repeat", setting))
        if rep.get("objects"):
            per = {int(i): t for o in rep["objects"].values() for i, t in o.items()}
            verdicts = np.array([[t["kept"] for t in per[i]] for i in sorted(per)])
            trials = [t for i in sorted(per) for t in per[i]]
            first = [per[i][0] for i in sorted(per)]
            modes: dict = {}
            for t in first:
                modes[t["mode"]] = modes.get(t["mode"], 0) + 1
            agree = verdicts.all(1) | ~verdicts.any(1)
            res["repeat"] = {
                "grasps": len(per),
                "pass_per_trial": rate(verdicts.sum(), verdicts.size),
                "same_verdict_3_of_3_after_other_trials": rate(agree.sum(), len(agree)),
                "failure_modes_round_1": dict(sorted(modes.items(), key=lambda kv: -kv[1])),
                "past_limit_over_0.01_rad_any": rate(sum(t["past_limit"] > 0.01 for t in trials), len(trials)),
                "past_limit_over_0.01_rad_closing": rate(
                    sum(t["past_limit_closing"] > 0.01 for t in trials), len(trials)
                ),
                "past_limit_median_rad": float(np.median([t["past_limit"] for t in trials])),
                "past_limit_closing_median_rad": float(np.median([t["past_limit_closing"] for t in trials])),
                "meta": rep["meta"],
            }
            alone = _load_part(_part("alone", setting))
            if alone.get("objects"):
                al = {int(i): t for o in alone["objects"].values() for i, t in o.items()}
                ids = sorted(al)
                a = np.array([[t["kept"] for t in al[i]] for i in ids])
                s = np.array([[t["kept"] for t in per[i]] for i in ids])
                a_same = a.all(1) | ~a.any(1)
                both = np.concatenate([a, s], axis=1)
                all_same = both.all(1) | ~both.any(1)
                bit = np.array([[t["rise"] for t in al[i]] == [t["rise"] for t in per[i]] for i in ids])
                res["alone"] = {
                    "grasps": len(ids),
                    "same_verdict_3_of_3_alone": rate(a_same.sum(), len(ids)),
                    "same_verdict_3_of_3_after_other_trials": rate((s.all(1) | ~s.any(1)).sum(), len(ids)),
                    "same_verdict_alone_and_after_6_of_6": rate(all_same.sum(), len(ids)),
                    "same_rise_alone_and_after_bitwise": rate(bit.sum(), len(ids)),
                    "pass_per_trial_alone": rate(a.sum(), a.size),
                    "meta": alone["meta"],
                }
        out[setting] = res
    sw = _load_part(_part("sweep", "all"))
    if sw.get("objects"):
        table = {}
        for name in SWEEP:
            trials = [t for o in sw["objects"].values() for t in o[name]]
            kept = np.array([t["kept"] for t in trials])
            held = np.array([r >= TUNED_RANKS for o in sw["objects"] for r in range(len(sw["objects"][o][name]))])
            modes: dict = {}
            for t in trials:
                modes[t["mode"]] = modes.get(t["mode"], 0) + 1
            table[name] = {
                "changes": SWEEP[name],
                "kept_per_trial": rate(kept.sum(), len(kept)),
                "ranks_0_3": rate(kept[~held].sum(), (~held).sum()),
                "ranks_4_7_held_out": rate(kept[held].sum(), held.sum()),
                "modes": dict(sorted(modes.items(), key=lambda kv: -kv[1])),
            }
        out["sweep"] = {"one_trial_per_candidate": table, "meta": sw["meta"]}
    st = _load_part(_part("store", "all"))
    if st.get("objects"):
        out["store"] = {"meta": st["meta"]}
        for setting in SETTINGS:
            kept = [c["kept"] for o in st["objects"].values() for c in o[setting]]
            out["store"][setting] = {"kept_again": rate(sum(kept), len(kept))}
    atomic_write_json(SUMMARY, out)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("stage", choices=["candidates", "validate", "repeat", "alone", "sweep", "store", "report"])
    ap.add_argument("--setting", choices=sorted(SETTINGS), default="new")
    args = ap.parse_args(argv)
    changes = SETTINGS[args.setting]
    if args.stage == "candidates":
        c = make_candidates()
        print(json.dumps({"candidates": len(c.get("q", [])), "objects": len(set(c.get("object", []).tolist()))}))
    elif args.stage == "validate":
        _run_objects("validate", args.setting, changes, _validate_object)
    elif args.stage == "repeat":
        _run_objects("repeat", args.setting, changes, _repeat_object)
    elif args.stage == "alone":
        _run_objects("alone", args.setting, changes, _alone_object, max_rank=TUNED_RANKS)
    elif args.stage == "sweep":
        _run_objects("sweep", "all", {}, _sweep_object)
    elif args.stage == "store":
        run_store()
    else:
        print(json.dumps(report(), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Re-run the lift test on the grasps a store already holds (after the lift test changed), in place and resumable.

Each object's file is re-checked grasp by grasp with `GraspValidator.check` (the object settled again, every grasp
replayed from its hand pose in the object's frame) and rewritten atomically with the grasps that are kept again, their
new closed joints, Q1 and rise. The file's meta gains a ``revalidated`` entry (the lift test's settings, the counts
before and after, seconds, code version); an object whose entry already names the same settings is skipped, so an
interrupted run goes on where it stopped and a finished one does nothing.

Example:
    >>> # revalidate_store(load_hand("shadow"), GraspStore("data/grasps", "shadow"), load_object_set("train"))
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable

import numpy as np

from crossgrasp.demos.store import GraspStore, ObjectGrasps
from crossgrasp.demos.validate import GraspValidator
from crossgrasp.geometry.rotations import quat_to_matrix
from crossgrasp.hands import HandSpec
from crossgrasp.provenance import code_version
from crossgrasp.sim.world import SimConfig

__all__ = ["revalidate_object", "revalidate_store", "rewrite_store"]


def _settings(sim: SimConfig, min_q1: float) -> dict:
    """The settings as the store's JSON meta holds them (tuples become lists), so that they compare equal."""
    return json.loads(json.dumps({"sim": dataclasses.asdict(sim), "min_q1": float(min_q1)}))


def revalidate_object(validator: GraspValidator, asset, grasps: ObjectGrasps, settings: dict) -> ObjectGrasps:
    """The grasps of one object that the validator keeps again, with their new verdicts (meta: ``revalidated``)."""
    start = time.perf_counter()
    pos, quat = validator.set_object(asset)
    T_obj = np.eye(4)
    T_obj[:3, :3], T_obj[:3, 3] = quat_to_matrix(quat), pos
    keep, q_closed, q1, rise = [], [], [], []
    for i in range(len(grasps)):
        check = validator.check(T_obj @ grasps.hand_pose[i], grasps.q[i])
        if check.kept:
            keep.append(i)
            q_closed.append(check.q_closed)
            q1.append(check.q1)
            rise.append(check.rise)
    C = grasps.q.shape[1]
    meta = dict(grasps.meta)
    meta["revalidated"] = {
        **settings,
        "kept_before": len(grasps),
        "kept_after": len(keep),
        "seconds": time.perf_counter() - start,
        "code": code_version(),
    }
    meta["kept"] = len(keep)
    idx = np.asarray(keep, dtype=np.int64)
    return ObjectGrasps(
        grasps.hand_pose[idx].reshape(-1, 4, 4),
        grasps.q[idx].reshape(-1, C),
        np.asarray(q_closed, dtype=np.float64).reshape(-1, C),
        np.asarray(q1, dtype=np.float64),
        np.asarray(rise, dtype=np.float64),
        meta,
    )


def rewrite_store(
    spec: HandSpec,
    store: GraspStore,
    objects,
    *,
    sim: SimConfig,
    min_q1: float,
    is_done: Callable[[dict], bool],
    rewrite: Callable,
    tally: Callable[[dict, ObjectGrasps, ObjectGrasps], str],
    limit: int | None = None,
    progress: bool = False,
    desc: str = "rewrite",
) -> dict:
    """Rewrite, in place and resumably, every stored object of `objects` whose meta `is_done` does not accept:
    ``rewrite(validator, asset, grasps) -> grasps`` is saved atomically, ``tally(stats, before, after)`` adds to the
    run's figures and returns the progress bar's note. Returns {objects, skipped, seconds, missing (stored objects not
    in `objects`, left as they are)} with what `tally` added."""
    if spec.name != store.hand:
        raise ValueError(f"the store is for hand {store.hand!r}, not {spec.name!r}")
    names = set(objects.names)
    stored = store.done()
    missing = [n for n in stored if n not in names]
    todo = [n for n in stored if n in names and not is_done(store.load(n).meta)]
    stats = {"objects": 0, "skipped": len(stored) - len(missing) - len(todo), "missing": missing}
    todo = todo[:limit] if limit is not None else todo
    validator = GraspValidator(spec, sim, min_q1=min_q1)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc=f"{desc} {spec.name}", unit="obj")
    start = time.perf_counter()
    try:
        for name in todo:
            before = store.load(name)
            after = rewrite(validator, objects.get(name), before)
            store.save(name, after)
            stats["objects"] += 1
            note = tally(stats, before, after)
            if bar is not None:
                bar.set_postfix_str(note)
                bar.update(1)
    finally:
        validator.close()
        if bar is not None:
            bar.close()
    stats["seconds"] = time.perf_counter() - start
    return stats


def revalidate_store(
    spec: HandSpec,
    store: GraspStore,
    objects,
    *,
    sim: SimConfig | None = None,
    min_q1: float = 0.04,
    limit: int | None = None,
    progress: bool = False,
) -> dict:
    """Re-check every stored grasp of `objects` (an `ObjectSet`) with the lift test of `sim`; see the module docstring.

    Returns:
        {objects, skipped, kept_before, kept_after, kept_again (rate), seconds} of this run, and ``missing``: stored
        objects that are not in `objects` (left as they are).
    """
    sim = sim or SimConfig()
    settings = _settings(sim, min_q1)

    def tally(stats, before, after):
        stats["kept_before"] = stats.get("kept_before", 0) + len(before)
        stats["kept_after"] = stats.get("kept_after", 0) + len(after)
        return f"kept={stats['kept_after']}/{stats['kept_before']}"

    stats = rewrite_store(
        spec, store, objects, sim=sim, min_q1=min_q1, limit=limit, progress=progress, desc="revalidate",
        is_done=lambda meta: meta.get("revalidated", {}).get("sim") == settings["sim"],  # this lift test did it
        rewrite=lambda validator, asset, grasps: revalidate_object(validator, asset, grasps, settings), tally=tally,
    )  # fmt: skip
    stats.setdefault("kept_before", 0)
    stats.setdefault("kept_after", 0)
    stats["kept_again"] = stats["kept_after"] / stats["kept_before"] if stats["kept_before"] else 0.0
    return stats

"""How well each stored grasp holds when it is not executed exactly: the lift test under small perturbations.

A stored grasp has passed one lift test, teleported exactly into its pose. A teacher reaching it in an episode arrives
a few millimetres and degrees off, on an object its approach may have nudged, and whether the grasp holds then is a
property of the grasp that one trial does not show (RESULTS.md, "Issue 20": the same episodes lift or drop with
experts that differ only in such details). `score_object` re-runs the validator's trial `trials` times per grasp, the
hand frame moved by a seeded random translation of `translation` (m, a random direction) and a rotation of `rotation`
(rad, about a random axis), and records the share of trials kept in the file's meta under ``robustness``:
``{"pass": [per grasp], "trials", "translation", "rotation", "seed", "sim", "min_q1", "seconds", "code"}``. The grasps
themselves are unchanged (`ObjectGrasps.robustness` reads the shares). `GraspTeacher` can prefer robust grasps (`TeacherConfig.robust_weight`).

`score_store` does a whole store in place, resumable: an object whose meta already holds a ``robustness`` entry with
the same settings is skipped.

Example:
    >>> import numpy as np
    >>> d = perturbations(3, 2, 0.005, 0.05, np.random.default_rng(0))
    >>> d.shape, bool(np.allclose(np.linalg.norm(d[..., :3, 3], axis=-1), 0.005))
    ((3, 2, 4, 4), True)
"""

from __future__ import annotations

import time

import numpy as np

from crossgrasp.demos.revalidate import _settings, rewrite_store
from crossgrasp.demos.store import GraspStore, ObjectGrasps
from crossgrasp.demos.validate import GraspValidator
from crossgrasp.geometry.rotations import quat_to_matrix, rotvec_to_matrix
from crossgrasp.hands import HandSpec
from crossgrasp.provenance import code_version
from crossgrasp.sim.world import SimConfig

__all__ = ["perturbations", "score_object", "score_store"]


def perturbations(n: int, trials: int, translation: float, rotation: float, rng: np.random.Generator) -> np.ndarray:
    """(n, trials, 4, 4) hand frame perturbations: a translation of length `translation` and a rotation by `rotation`
    about an axis, both in uniformly random directions."""
    out = np.tile(np.eye(4), (n, trials, 1, 1))
    for i in range(n):
        for k in range(trials):
            t, a = rng.normal(size=3), rng.normal(size=3)
            out[i, k, :3, 3] = translation * t / np.linalg.norm(t)
            out[i, k, :3, :3] = rotvec_to_matrix(rotation * a / np.linalg.norm(a))
    return out


def _object_seed(seed: int, name: str) -> int:
    return (int(seed) * 1_000_003 + sum((i + 1) * ord(c) for i, c in enumerate(name))) % (2**32)


def score_object(validator: GraspValidator, asset, grasps: ObjectGrasps, settings: dict) -> ObjectGrasps:
    """The same grasps with meta ``robustness`` (see the module docstring); `settings` from `_robust_settings`."""
    start = time.perf_counter()
    pos, quat = validator.set_object(asset)
    T_obj = np.eye(4)
    T_obj[:3, :3], T_obj[:3, 3] = quat_to_matrix(quat), pos
    rng = np.random.default_rng(_object_seed(settings["seed"], asset.name))
    deltas = perturbations(len(grasps), settings["trials"], settings["translation"], settings["rotation"], rng)
    passed = []
    for i in range(len(grasps)):
        G = T_obj @ grasps.hand_pose[i]
        kept = [validator.trial(G @ deltas[i, k], grasps.q[i]).kept for k in range(settings["trials"])]
        passed.append(float(np.mean(kept)) if kept else 0.0)
    meta = dict(grasps.meta)
    meta["robustness"] = {**settings, "pass": passed, "seconds": time.perf_counter() - start, "code": code_version()}
    return ObjectGrasps(grasps.hand_pose, grasps.q, grasps.q_closed, grasps.q1, grasps.rise, meta)


def _robust_settings(sim: SimConfig, min_q1: float, trials: int, translation: float, rotation: float, seed: int):
    return {**_settings(sim, min_q1), "trials": int(trials), "translation": float(translation),
            "rotation": float(rotation), "seed": int(seed)}  # fmt: skip


def score_store(
    spec: HandSpec,
    store: GraspStore,
    objects,
    *,
    trials: int = 2,
    translation: float = 0.005,
    rotation: float = 0.05,
    seed: int = 0,
    sim: SimConfig | None = None,
    min_q1: float = 0.04,
    limit: int | None = None,
    progress: bool = False,
) -> dict:
    """Score every stored grasp of `objects` (an `ObjectSet`) in place; see the module docstring.

    Returns:
        {objects, skipped, grasps, mean_pass, seconds} of this run, and ``missing``: stored objects not in `objects`.
    """
    if trials < 1 or translation < 0 or rotation < 0:
        raise ValueError(
            f"robustness: trials must be >= 1 and the perturbations >= 0, got trials={trials}, "
            f"translation={translation}, rotation={rotation}"
        )
    sim = sim or SimConfig()
    settings = _robust_settings(sim, min_q1, trials, translation, rotation, seed)

    def tally(stats, before, after):
        stats["grasps"] = stats.get("grasps", 0) + len(after)
        stats["passed"] = stats.get("passed", 0.0) + (float(np.sum(after.robustness)) if len(after) else 0.0)
        return f"mean_pass={stats['passed'] / max(stats['grasps'], 1):.2f}"

    stats = rewrite_store(
        spec, store, objects, sim=sim, min_q1=min_q1, limit=limit, progress=progress, desc="robustness",
        is_done=lambda meta: {k: meta.get("robustness", {}).get(k) for k in settings} == settings,
        rewrite=lambda validator, asset, grasps: score_object(validator, asset, grasps, settings), tally=tally,
    )  # fmt: skip
    stats.setdefault("grasps", 0)
    stats["mean_pass"] = stats.pop("passed", 0.0) / stats["grasps"] if stats["grasps"] else 0.0
    return stats

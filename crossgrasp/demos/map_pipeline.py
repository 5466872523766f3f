"""Map a source hand's stored grasps to another hand, validate them and write them into its `GraspStore`.

Per object (the synthesis pipeline's loop, `crossgrasp.demos.pipeline.run_objects`, with another per-object step):
read the source hand's grasps of the object (Shadow's store), settle the object in PyBullet
(`GraspValidator.set_object`), map every source grasp by key point IK from a few starts (`GraspMapper`), and send the
candidates that pass the synthesis filter to the same lift test + Q1, best first (`validation_order`), until
`grasps_per_object` are kept, `max_validate` are spent or the object is given up (`give_up_after`). The object's file
is written like a synthesised one (the same arrays; its meta has the same fields plus ``source: "mapped from
<hand>"``, the source file's provenance, the source row and the IK residual of each kept grasp), also with zero
grasps; a restarted run skips every object that has a file. Objects the source store has no grasps of are left out
(no file: a later synthesis run, or a later mapping once the source has grasps, can still do them).

Example:
    >>> import tempfile
    >>> from crossgrasp.demos.synthesis import SynthConfig
    >>> from crossgrasp.hands import load_hand
    >>> from crossgrasp.objects import load_object_set
    >>> objects = load_object_set("train").subset(["blob_060"])
    >>> opts = MapOptions(SynthOptions(grasps_per_object=1, max_validate=2), MapConfig(starts=1), "data/grasps")
    >>> stats = map_objects(load_hand("allegro"), objects, GraspStore(tempfile.mkdtemp(), "allegro"), opts)
    >>> stats["objects_done"]
    1
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from crossgrasp.demos.mapping import GraspMapper, MapConfig, MappedCandidates
from crossgrasp.demos.pipeline import SynthOptions, _object_seed, run_objects
from crossgrasp.demos.store import GraspStore, GraspStoreError, ObjectGrasps
from crossgrasp.geometry.rotations import quat_to_matrix
from crossgrasp.hands import HandSpec
from crossgrasp.provenance import code_version

if TYPE_CHECKING:
    from crossgrasp.objects import ObjectAsset, ObjectSet
    from crossgrasp.sim.world import SimConfig

__all__ = ["MapOptions", "map_object", "map_objects", "source_objects", "validation_order"]

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class MapOptions:
    """What a mapping run does per object.

    Attributes:
        select: the selection, filter, lift-test and seed settings, the same as a synthesis run's (`SynthOptions`:
            its `synth` gives the target's surface sample, the signed distance grid and the filter thresholds; its
            optimiser settings are not used).
        map: the key point IK (`MapConfig`; `map.source` names the source hand).
        source_root: the store root holding the source hand's grasps (``<source_root>/<map.source>/``).
    """

    select: SynthOptions = dataclasses.field(default_factory=SynthOptions)
    map: MapConfig = dataclasses.field(default_factory=MapConfig)
    source_root: str = "data/grasps"

    @property
    def sim(self) -> SimConfig:
        """The lift test's physics (the worker's validator)."""
        return self.select.sim

    @property
    def min_q1(self) -> float:
        """The Q1 threshold for keeping a grasp."""
        return self.select.min_q1

    @property
    def repeats(self) -> int | None:
        """Lift test trials per candidate (None: the validator's default)."""
        return self.select.repeats

    def source_store(self) -> GraspStore:
        """The store of the source hand's grasps."""
        return GraspStore(self.source_root, self.map.source)

    def as_dict(self) -> dict:
        """Plain settings, for the provenance recorded with every object: the synthesis fields, ``map`` and
        ``source_root``."""
        return {**self.select.as_dict(), "map": dataclasses.asdict(self.map), "source_root": str(self.source_root)}

    def object_runner(self, spec: HandSpec, validator, root: str) -> Callable[[ObjectAsset], ObjectGrasps | None]:
        """What a worker runs per object: the object's source grasps, then `map_object`."""
        mapper = GraspMapper(spec, self.map, self.select.synth)
        source = self.source_store()

        def run(asset: ObjectAsset) -> ObjectGrasps | None:
            grasps = _load_source(source, asset.name)
            return None if grasps is None else map_object(mapper, validator, asset, grasps, self)

        return run


def _load_source(store: GraspStore, name: str) -> ObjectGrasps | None:
    """The source grasps of one object, or None (no file, or an unreadable one: logged)."""
    if not store.path(name).exists():
        return None
    try:
        return store.load(name)
    except GraspStoreError as exc:
        log.warning("%s; the object is left out", exc)
        return None


def source_objects(store: GraspStore, names: list[str], min_grasps: int = 1) -> list[str]:
    """The objects of `names` (in their order) of which `store` holds at least `min_grasps` grasps."""
    out = []
    for name in names:
        grasps = _load_source(store, name)
        if grasps is not None and len(grasps) >= min_grasps:
            out.append(name)
    return out


def validation_order(
    cand: MappedCandidates, ok: np.ndarray, dedupe: float, *, seen: list[tuple[int, np.ndarray]] | None = None
) -> list[int]:
    """Candidates to validate, best first: each source grasp's best passing candidate (sources ordered by that
    candidate's energy), then each one's second best, and so on.

    A candidate whose key points all lie within `dedupe` (m) of an earlier one of the same source grasp is left out
    (its start converged to the same solution), as is one within `dedupe` of a (source row, (P, 3) key points) pair
    in `seen` (candidates validated before, e.g. in an earlier round).
    """
    per: dict[int, list[int]] = {}
    for i in np.argsort(cand.energy, kind="stable"):
        if ok[i]:
            per.setdefault(int(cand.source_index[i]), []).append(int(i))
    if dedupe > 0:
        before: dict[int, list[np.ndarray]] = {}
        for s, kp in seen or []:
            before.setdefault(int(s), []).append(np.asarray(kp))
        for s, idx in per.items():
            kept: list[np.ndarray] = list(before.get(s, []))
            chosen = []
            for i in idx:
                kp = cand.key_points[i]
                if all(np.linalg.norm(kp - other, axis=-1).max() > dedupe for other in kept):
                    kept.append(kp)
                    chosen.append(i)
            per[s] = chosen
    order: list[int] = []
    depth = max((len(v) for v in per.values()), default=0)
    for r in range(depth):
        order.extend(sorted((v[r] for v in per.values() if len(v) > r), key=lambda i: cand.energy[i]))
    return order


def map_object(
    mapper: GraspMapper, validator, asset: ObjectAsset, source: ObjectGrasps, opts: MapOptions
) -> ObjectGrasps | None:
    """Grasps of one object mapped from `source` (its file's content, hand poses in the object frame); None when
    there is nothing to map (no source grasps, or source grasps made on another version of the object)."""
    sel, cfg = opts.select, opts.map
    if len(source) == 0:
        return None
    if source.meta.get("object_hash", asset.content_hash) != asset.content_hash:
        log.warning(
            "%s: the %s grasps were made on another version of the object (content hash %s, now %s); left out",
            asset.name, mapper.source.name, source.meta.get("object_hash"), asset.content_hash,
        )  # fmt: skip
        return None
    start = time.perf_counter()
    pos, quat = validator.set_object(asset)
    T_obj = np.eye(4)
    T_obj[:3, :3], T_obj[:3, 3] = quat_to_matrix(quat), pos
    T_obj_inv = np.linalg.inv(T_obj)
    src_q = source.q if cfg.source_joints == "q" else source.q_closed
    kept: list[tuple] = []
    seen: list[tuple[int, np.ndarray]] = []
    proposed = validated = 0
    ik_s = map_s = 0.0

    def finished() -> bool:
        hopeless = sel.give_up_after is not None and not kept and validated >= sel.give_up_after
        return len(kept) >= sel.grasps_per_object or hopeless

    for r in range(sel.max_rounds):
        seed = _object_seed(sel.seed, asset.name, r)
        cand = mapper.run(asset, source.hand_pose, src_q, (pos, quat), seed=seed, jitter_only=r > 0)
        ik_s += cand.ik_seconds
        map_s += cand.seconds
        proposed += len(cand.q)
        ok = cand.passed if sel.geometric_filter else np.ones(len(cand.q), dtype=bool)
        if sel.max_energy is not None:
            ok = ok & (cand.energy <= sel.max_energy)
        for i in validation_order(cand, ok, cfg.dedupe, seen=seen)[: sel.max_validate]:
            validated += 1
            seen.append((int(cand.source_index[i]), cand.key_points[i]))
            check = validator.check(cand.hand_pose[i], cand.q[i])
            if check.kept:
                kept.append(
                    (
                        T_obj_inv @ cand.hand_pose[i], cand.q[i], check.q_closed, check.q1, check.rise,
                        int(cand.source_index[i]), float(cand.residual[i]),
                    )
                )  # fmt: skip
            if finished():
                break
        if finished():
            break
    C = mapper.target.dof
    empty = [np.zeros((0, 4, 4)), np.zeros((0, C)), np.zeros((0, C)), [], [], [], []]
    cols = list(zip(*kept, strict=True)) if kept else empty
    meta = {
        "hand": mapper.target.name,
        "object": asset.name,
        "object_hash": asset.content_hash,
        "object_rest_pose": {"position": np.asarray(pos).tolist(), "quaternion_xyzw": np.asarray(quat).tolist()},
        "proposed": proposed,
        "validated": validated,
        "kept": len(kept),
        "rounds": r + 1,
        "seconds": time.perf_counter() - start,
        "synth_seconds": map_s,  # the candidates' making: IK, signed distance grid and filter (synthesis: optimiser)
        "ik_seconds": ik_s,
        "options": opts.as_dict(),
        "code": code_version(),
        "source": f"mapped from {mapper.source.name}",
        "mapped_from": {
            "hand": mapper.source.name,
            "store": str(Path(opts.source_root) / mapper.source.name),
            "fingers": list(mapper.source_fingers),
            "grasps": len(source),
            "object_hash": source.meta.get("object_hash"),
            "code": source.meta.get("code"),
        },
        "source_index": [int(i) for i in cols[5]],
        "ik_residual_mm": [round(1000.0 * float(x), 3) for x in cols[6]],
    }
    return ObjectGrasps(
        np.array(cols[0]), np.array(cols[1]), np.array(cols[2]), np.array(cols[3]), np.array(cols[4]), meta
    )


def map_objects(
    spec: HandSpec,
    objects: ObjectSet,
    store: GraspStore,
    opts: MapOptions | None = None,
    *,
    workers: int = 1,
    progress: bool = False,
    threads_per_worker: int = 1,
) -> dict:
    """Map the source hand's grasps of every object of `objects` that the store does not hold yet.

    Objects the source store holds no grasps of are left out before any work (``no_source`` in the summary).

    Args:
        spec: the target hand (its name must be the store's).
        objects: the objects.
        store: where finished objects go; those already in it are skipped.
        opts: per-object settings.
        workers: processes (1: this one). Each worker holds its own mapper and PyBullet world.
        progress: a progress bar with kept grasps and the rate.
        threads_per_worker: torch threads per worker.

    Returns:
        The summary of `run_objects` plus ``no_source``.
    """
    opts = opts or MapOptions()
    if spec.name == opts.map.source and Path(opts.source_root).resolve() == Path(store.root).resolve():
        raise ValueError(f"mapping {spec.name} onto itself in one store would read and write the same files")
    done = set(store.done())
    pending = [n for n in objects.names if n not in done]
    with_source = set(source_objects(opts.source_store(), pending))
    names = [n for n in objects.names if n in done or n in with_source]
    stats = run_objects(
        spec, objects, store, opts, names=names, workers=workers, progress=progress,
        threads_per_worker=threads_per_worker, desc=f"map {opts.map.source} ->",
    )  # fmt: skip
    stats["no_source"] = len(pending) - len(with_source)
    return stats

"""Synthesise and validate grasps object by object into a `GraspStore`; resumable, one or more worker processes.

Per object: settle it in PyBullet (`GraspValidator.set_object`), optimise a batch of candidates from random starts
(`GraspSynthesizer`), send the lowest-energy candidates that pass the geometric filter to the lift test + Q1, and
repeat with new starts until `grasps_per_object` are kept or `max_rounds` batches are spent. The object's file is
written (atomically) when it is finished, also with zero grasps; a restarted run skips every object that has a file.

Example:
    >>> import tempfile
    >>> from crossgrasp.hands import load_hand
    >>> from crossgrasp.objects import load_object_set
    >>> store = GraspStore(tempfile.mkdtemp(), "allegro")
    >>> opts = SynthOptions(synth=SynthConfig(batch=4, steps=10), grasps_per_object=1, max_rounds=1)
    >>> summary = synthesize_objects(load_hand("allegro"), load_object_set("smoke", limit=1), store, opts)
    >>> summary["objects_done"]
    1
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import functools
import logging
import multiprocessing as mp
import os
import time
import zlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol

import numpy as np

from crossgrasp.demos.store import GraspStore, ObjectGrasps
from crossgrasp.demos.synthesis import GraspSynthesizer, SynthConfig
from crossgrasp.geometry.rotations import quat_to_matrix
from crossgrasp.hands import HandSpec, load_hand
from crossgrasp.objects import ObjectSet
from crossgrasp.provenance import code_version
from crossgrasp.sim.world import SimConfig

if TYPE_CHECKING:
    from crossgrasp.objects import ObjectAsset

__all__ = ["ObjectOptions", "SynthOptions", "run_objects", "synthesize_object", "synthesize_objects"]

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class SynthOptions:
    """What a synthesis run does per object.

    Attributes:
        synth: the optimiser's settings.
        grasps_per_object: stop an object once this many grasps are kept (the predecessor used at most 20).
        max_rounds: at most this many batches per object.
        max_validate: per batch, at most this many candidates (lowest energy first) go to the lift test.
        max_energy: candidates above this final energy are not validated (None: no limit).
        give_up_after: abandon an object once this many validations kept nothing (None: never). Objects are bimodal:
            of 8 Shadow training objects, 32 candidates each, 5 kept 8-29 and 3 kept 0-2; abandoning the hopeless ones
            early spends the time on objects that yield.
        geometric_filter: validate only candidates that pass the synthesiser's geometric filter.
        min_q1: Q1 threshold for keeping a grasp (paper: 0.04).
        repeats: lift test trials per candidate (None: the validator's default, 1 with the grip procedure, whose
            trials are bit-identical, 2 with "legacy").
        seed: the run's seed; each object's batches are seeded from it and the object's name.
        sim: physics and lift-test settings.
    """

    synth: SynthConfig = dataclasses.field(default_factory=SynthConfig)
    grasps_per_object: int = 10
    max_rounds: int = 3
    max_validate: int = 12
    max_energy: float | None = None
    give_up_after: int | None = 12
    geometric_filter: bool = True
    min_q1: float = 0.04
    repeats: int | None = None
    seed: int = 0
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)

    def __post_init__(self) -> None:
        for name in ("grasps_per_object", "max_rounds", "max_validate"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"SynthOptions.{name} must be >= 1, got {getattr(self, name)}")

    def as_dict(self) -> dict:
        """Plain settings, for the provenance recorded with every object."""
        return dataclasses.asdict(self)

    def object_runner(self, spec: HandSpec, validator, root: str) -> Callable[[ObjectAsset], ObjectGrasps | None]:
        """What a worker runs per object: `synthesize_object` with a synthesiser of `spec` and `validator`."""
        return functools.partial(synthesize_object, GraspSynthesizer(spec, self.synth), validator, opts=self)


def _object_seed(seed: int, name: str, round_: int) -> int:
    return (zlib.crc32(name.encode()) ^ (seed * 1_000_003) ^ (round_ * 7919)) & 0x7FFFFFFF


def synthesize_object(synth: GraspSynthesizer, validator, asset, opts: SynthOptions) -> ObjectGrasps:
    """Grasps of one object (its file's content, hand poses in the object frame)."""
    start = time.perf_counter()
    pos, quat = validator.set_object(asset)
    T_obj = np.eye(4)
    T_obj[:3, :3], T_obj[:3, 3] = quat_to_matrix(quat), pos
    T_obj_inv = np.linalg.inv(T_obj)
    kept: list[tuple] = []
    proposed = validated = 0

    def hopeless(n_validated: int, n_kept: int) -> bool:
        return opts.give_up_after is not None and n_kept == 0 and n_validated >= opts.give_up_after

    synth_s = 0.0
    for r in range(opts.max_rounds):
        cand = synth.run(asset, (pos, quat), seed=_object_seed(opts.seed, asset.name, r))
        synth_s += cand.seconds
        proposed += len(cand.q)
        ok = cand.passed if opts.geometric_filter else np.ones(len(cand.q), dtype=bool)
        if opts.max_energy is not None:
            ok = ok & (cand.energy <= opts.max_energy)
        order = [i for i in np.argsort(cand.energy) if ok[i]][: opts.max_validate]
        for i in order:
            validated += 1
            check = validator.check(cand.hand_pose[i], cand.q[i])
            if check.kept:
                kept.append((T_obj_inv @ cand.hand_pose[i], cand.q[i], check.q_closed, check.q1, check.rise))
            if len(kept) >= opts.grasps_per_object or hopeless(validated, len(kept)):
                break
        if len(kept) >= opts.grasps_per_object or hopeless(validated, len(kept)):
            break
    C = synth.spec.dof
    cols = list(zip(*kept, strict=True)) if kept else [np.zeros((0, 4, 4)), np.zeros((0, C)), np.zeros((0, C)), [], []]
    meta = {
        "hand": synth.spec.name,
        "object": asset.name,
        "object_hash": asset.content_hash,
        "object_rest_pose": {"position": np.asarray(pos).tolist(), "quaternion_xyzw": np.asarray(quat).tolist()},
        "proposed": proposed,
        "validated": validated,
        "kept": len(kept),
        "rounds": r + 1,
        "seconds": time.perf_counter() - start,
        "synth_seconds": synth_s,
        "options": opts.as_dict(),
        "code": code_version(),
    }
    return ObjectGrasps(
        np.array(cols[0]), np.array(cols[1]), np.array(cols[2]), np.array(cols[3]), np.array(cols[4]), meta
    )


# -- worker processes ------------------------------------------------------------------------------------------------
_WORKER: dict = {}


def _exit_with_parent(parent: int) -> None:
    """End this worker process when the parent process is gone (killed): a pool worker otherwise runs on."""
    import threading

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(0)

    threading.Thread(target=watch, daemon=True).start()


class ObjectOptions(Protocol):
    """What `run_objects` needs of a run's options (`SynthOptions`, `crossgrasp.demos.map_pipeline.MapOptions`)."""

    sim: SimConfig
    min_q1: float
    repeats: int | None

    def object_runner(self, spec: HandSpec, validator, root: str) -> Callable[[ObjectAsset], ObjectGrasps | None]:
        """Build, in a worker, the per-object function (None from it: the object is left out, no file written)."""
        ...


def _worker_init(
    hand: str | HandSpec, opts: ObjectOptions, objects: ObjectSet, root: str, threads: int, parent: int | None = None
) -> None:
    import torch

    from crossgrasp.demos.validate import GraspValidator

    if parent is not None:
        _exit_with_parent(parent)
    torch.set_num_threads(threads)
    spec = hand if isinstance(hand, HandSpec) else load_hand(hand)
    validator = GraspValidator(spec, opts.sim, min_q1=opts.min_q1, repeats=opts.repeats)
    _WORKER.update(
        run=opts.object_runner(spec, validator, root),
        validator=validator,
        objects=objects,
        store=GraspStore(root, spec.name),
    )


def _worker_run(name: str) -> tuple[str, int | None, dict]:
    w = _WORKER
    grasps = w["run"](w["objects"].get(name))
    if grasps is None:
        return name, None, {}
    w["store"].save(name, grasps)
    return name, len(grasps), grasps.meta


def synthesize_objects(
    spec: HandSpec,
    objects: ObjectSet,
    store: GraspStore,
    opts: SynthOptions | None = None,
    *,
    workers: int = 1,
    progress: bool = False,
    threads_per_worker: int = 1,
) -> dict:
    """Synthesise every object of `objects` that the store does not hold yet; returns a summary of this run.

    Args:
        spec: the hand (its name must be the store's).
        objects: the objects.
        store: where finished objects go; those already in it are skipped.
        opts: per-object settings.
        workers: processes (1: this one). Each worker holds its own synthesiser and PyBullet world.
        progress: a progress bar with kept grasps and the rate.
        threads_per_worker: torch threads per worker.
    """
    return run_objects(
        spec, objects, store, opts or SynthOptions(), workers=workers, progress=progress,
        threads_per_worker=threads_per_worker, desc="synth",
    )  # fmt: skip


def run_objects(
    spec: HandSpec,
    objects: ObjectSet,
    store: GraspStore,
    opts: ObjectOptions,
    *,
    names: list[str] | None = None,
    workers: int = 1,
    progress: bool = False,
    threads_per_worker: int = 1,
    desc: str = "synth",
) -> dict:
    """Run `opts.object_runner` on every object of `names` (default: all of `objects`) the store does not hold yet.

    The loop of `synthesize_objects` and of `crossgrasp.demos.map_pipeline.map_objects`: one or more worker
    processes, each finished object written atomically to the store. Returns this run's summary: objects_done,
    grasps, proposed, validated, skipped (already in the store), left_out (the runner wrote no file), seconds,
    grasps_per_minute, kept_per_validated.
    """
    if spec.name != store.hand:
        raise ValueError(f"the store is for hand {store.hand!r}, not {spec.name!r}")
    store.scan(repair=True)
    done = set(store.done())
    names = list(objects.names) if names is None else list(names)
    todo = [n for n in names if n not in done]
    start = time.perf_counter()
    stats = {
        "objects_done": 0, "grasps": 0, "proposed": 0, "validated": 0, "skipped": len(names) - len(todo),
        "left_out": 0,
    }  # fmt: skip
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc=f"{desc} {spec.name}", unit="obj")

    def record(name: str, n: int | None, meta: dict) -> None:
        if n is None:
            stats["left_out"] += 1
        else:
            stats["objects_done"] += 1
            stats["grasps"] += n
            stats["proposed"] += meta["proposed"]
            stats["validated"] += meta["validated"]
        if bar is not None:
            rate = 60.0 * stats["grasps"] / max(time.perf_counter() - start, 1e-9)
            bar.set_postfix(grasps=stats["grasps"], per_min=f"{rate:.0f}", last=f"{name}:{n}")
            bar.update(1)

    try:
        if workers <= 1:
            _worker_init(spec, opts, objects, str(store.root), threads_per_worker)
            try:
                for name in todo:
                    record(*_worker_run(name))
            finally:
                _WORKER["validator"].close()
                _WORKER.clear()
        else:
            ctx = mp.get_context("spawn")
            with cf.ProcessPoolExecutor(
                workers, mp_context=ctx, initializer=_worker_init,
                initargs=(spec, opts, objects, str(store.root), threads_per_worker, os.getpid()),
            ) as pool:  # fmt: skip
                for fut in cf.as_completed([pool.submit(_worker_run, n) for n in todo]):
                    record(*fut.result())
    finally:
        if bar is not None:
            bar.close()
    stats["seconds"] = time.perf_counter() - start
    stats["grasps_per_minute"] = 60.0 * stats["grasps"] / max(stats["seconds"], 1e-9)
    stats["kept_per_validated"] = stats["grasps"] / max(stats["validated"], 1)
    return stats

"""Demonstrations written out (`crossgrasp demos record` and `crossgrasp demos gif`).

- `save_demo_buffer`: one interpolated demonstration per stored grasp (`record_demos`), saved as a demo replay buffer
  (`DemoSeededReplay`) with the expert's statistics (``expert.json``).
- `save_demo_gif`: a GIF of one demonstration, the camera following the object: of a chosen grasp, or the first of
  the stored grasps that lifts its object.
- `stored_objects`: the objects of a set that a store has grasps of (the store's and the set's agreement checked).
- `OneGrasp`: a read-only view of one grasp of a store, a store as `record_demos` takes it.

Example:
    >>> # from crossgrasp.demos.store import GraspStore
    >>> # stats = save_demo_buffer(load_hand("shadow"), GraspStore("data/grasps", "shadow"), "runs/demos/shadow")
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from crossgrasp.demos.episodes import DemoConfig
from crossgrasp.demos.record import RecordConfig, record_demos
from crossgrasp.demos.store import GraspStore, GraspStoreError, ObjectGrasps
from crossgrasp.geometry.ibs import IBSConfig
from crossgrasp.hands.spec import HandSpec

__all__ = ["OneGrasp", "save_demo_buffer", "save_demo_gif", "stored_objects"]


class OneGrasp:
    """A read-only view of grasp `index` of object `name` in `store`, with the store interface `record_demos` uses.

    Raises:
        GraspStoreError: the object has no such grasp (the message gives the valid range).
    """

    def __init__(self, store: GraspStore, name: str, index: int) -> None:
        self._g, self._name = store.load(name), name
        if not 0 <= index < len(self._g):
            raise GraspStoreError(
                f"{name} has {len(self._g)} grasps; the grasp index must be in [0, {len(self._g) - 1}]"
            )
        self._i = index

    def done(self) -> list[str]:
        return [self._name]

    def load(self, name: str) -> ObjectGrasps:
        g, i = self._g, self._i
        return dataclasses.replace(
            g, hand_pose=g.hand_pose[i : i + 1], q=g.q[i : i + 1], q_closed=g.q_closed[i : i + 1],
            q1=g.q1[i : i + 1], rise=g.rise[i : i + 1],
        )  # fmt: skip


def stored_objects(store: GraspStore, objects: str):
    """The `ObjectSet` of the objects of set `objects` that `store` has at least one grasp of, in the store's order.

    Raises:
        GraspStoreError: the store has no grasps, or some of its objects are not in the set.
    """
    from crossgrasp.objects import load_object_set

    have = [n for n in store.done() if len(store.load(n))]
    if not have:
        raise GraspStoreError(
            f"no grasps of {store.hand} in {store.folder}; make some with: crossgrasp synth --hand {store.hand}"
        )
    full = load_object_set(objects)
    missing = [n for n in have if n not in full]
    if missing:
        raise GraspStoreError(f"{len(missing)} objects of the store are not in set {objects!r} (e.g. {missing[0]})")
    return full.subset(have)


def save_demo_buffer(
    spec: HandSpec,
    store: GraspStore,
    out: str | Path,
    *,
    objects: str = "train",
    config: RecordConfig | None = None,
    max_episodes: int | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Record one demonstration per stored grasp (at most `config.grasps_per_object` per object, `max_episodes` in
    all) and save them as a demo replay buffer in ``out/buffer``, the statistics in ``out/expert.json``.

    Returns:
        `record_demos`'s statistics with ``transition_bytes`` (bytes per stored transition) added.
    """
    import torch

    from crossgrasp.io import atomic_write_json
    from crossgrasp.training.replay import DemoSeededReplay, transition_bytes

    out = Path(out)
    trajectories, stats = record_demos(
        spec, store, stored_objects(store, objects), config, progress=progress, max_episodes=max_episodes
    )
    data = torch.cat([t.reshape(-1) for t in trajectories])
    rb = DemoSeededReplay(env_capacity=1, demo_capacity=max(len(data), 1))
    rb.extend_demos(data)
    rb.save(out / "buffer")
    stats["transition_bytes"] = transition_bytes(data)
    atomic_write_json(out / "expert.json", stats, indent=2)
    return stats


def save_demo_gif(
    spec: HandSpec,
    store: GraspStore,
    out: str | Path,
    *,
    objects: str = "train",
    object_name: str | None = None,
    grasp: int = 0,
    tries: int = 10,
    ibs: IBSConfig | None = None,
    demo: DemoConfig | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """A GIF of one demonstration: of grasp `grasp` of `object_name`, or without `object_name` the first of the
    store's grasps (at most `tries` of them, in the store's order) whose demonstration lifts its object (else the
    last tried). The last frame (after the lift) is held for a moment.

    Returns:
        ``path`` (the GIF), ``object``, ``grasp``, ``steps``, ``success`` (the demo lifted the object), ``tried``
        (demos run) and ``tries`` (demos that could have been run).

    Raises:
        GraspStoreError: no grasps of `object_name` (the message names some objects that have grasps), a `grasp`
            index out of range, or a store without grasps.
        ValueError: `tries` < 1.
    """
    from crossgrasp.viz.episode import episode_gif, follow_object

    if tries < 1:
        raise ValueError(f"tries must be >= 1, got {tries}")
    objs = stored_objects(store, objects)
    if object_name is not None and object_name not in objs.names:
        raise GraspStoreError(
            f"no grasps of {spec.name} on {object_name!r} in {store.folder}; objects with grasps: {objs.names[:5]}"
        )
    if object_name is not None:
        OneGrasp(store, object_name, grasp)  # refuses an index out of range before any work
        todo = [(object_name, grasp)]
    else:
        todo = [(n, i) for n in objs.names for i in range(len(store.load(n)))][:tries]
    ibs = ibs or IBSConfig(v=10, num_points=512)
    demo = demo or DemoConfig()
    for k, (name, i) in enumerate(todo):
        frames: list = []
        one = RecordConfig(grasps_per_object=1, ibs=ibs, demo=demo, seed=seed + k)
        _, stats = record_demos(
            spec, OneGrasp(store, name, i), objs.subset([name]), one,
            on_step=lambda env, frames=frames: frames.append(follow_object(env.base_env.world)),
        )  # fmt: skip
        if stats["successes"] or k == len(todo) - 1:
            break
    verdict = "stop: lifted" if stats["successes"] else "stop: not lifted"
    path = episode_gif(  # the last frame (after the lift) held a moment
        frames, out, title=f"demonstration, {spec.name} | {name} grasp {i}", ending=f"{verdict}", hold=10
    )
    return {
        "path": path, "object": name, "grasp": i, "steps": stats["mean_steps"], "success": bool(stats["successes"]),
        "tried": k + 1, "tries": len(todo),
    }  # fmt: skip

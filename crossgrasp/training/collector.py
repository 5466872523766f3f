"""The recipe's TorchRL collector: in process, in local env processes (sync or async), or on Ray actors.

`make_collector` builds one collector from a recipe's `CollectorSettings`, the policy and one env factory per worker,
as `make_collector` does in TorchRL's sota-implementations:

- `workers` = 1, `sync`, `backend: local`: TorchRL's `Collector` in this process, on the env of the first factory;
- `backend: local` otherwise: `MultiSyncCollector` (`sync`) or `MultiAsyncCollector` over `workers` env processes;
- `backend: ray`: `RayCollector`, one Ray actor per factory (1 CPU each), synchronous, on the cluster named by
  `ray_address` or on a local Ray instance of `workers` CPUs started for the run (and shut down with the collector).

The caller pushes the policy's weights to the workers with `collector.update_policy_weights_()` after each update.
On Ray the weights travel through Ray's object store (TorchRL's `RayWeightUpdater`: `ray.put` of the policy's
parameters, then each actor's `update_policy_weights_`, ordered before its next batch). RayCollector's default,
`RayWeightSyncScheme`, instead opens a torch.distributed (Gloo) group of its own: a TCPStore on the driver at the
address its host name resolves to and a random port, which every actor must join within a fixed 60 s
(`torchrl.weight_update._ray._DIST_TIMEOUT`, not configurable). An actor that cannot reach that address (a host name
that resolves to 127.0.0.1, a firewall between nodes, a Ray Client driver outside the cluster) or starts late (an
overloaded machine: the rendezvous waits on a fresh Ray worker process) ends the run with
`torch.distributed.DistStoreError`; the object store needs nothing beyond the connections Ray already has.

Example:
    >>> # collector = make_collector(cfg.collector, actor, factories, total_frames=1000, init_random_frames=0)
    >>> # for batch in collector:
    >>> #     ...  # SAC updates of the actor
    >>> #     collector.update_policy_weights_()
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from crossgrasp.training.config import CollectorSettings

if TYPE_CHECKING:
    from torchrl.collectors import BaseCollector
    from torchrl.envs import EnvBase

__all__ = ["make_collector"]


def make_collector(
    collector: CollectorSettings,
    policy,
    env_factories: list[Callable[[], EnvBase]],
    *,
    total_frames: int,
    init_random_frames: int,
) -> BaseCollector:
    """A TorchRL collector for `total_frames` frames of `policy` (see the module docstring for which one).

    Args:
        collector: the recipe's collection settings (`frames_per_batch`, `workers`, `sync`, `backend`,
            `ray_address`).
        policy: the acting module (a TensorDict module whose lazy shapes are already materialised).
        env_factories: one env factory per worker (`collector.workers` of them). The in-process `Collector` calls
            the first one here; env processes and Ray actors call theirs, so they must pickle (module-level
            functions or `functools.partial` of them).
        total_frames: the frames to collect.
        init_random_frames: the first frames, taken with random actions instead of the policy's.

    Returns:
        A `Collector`, `MultiSyncCollector`, `MultiAsyncCollector` or `RayCollector`.

    Raises:
        ValueError: when the number of factories is not `collector.workers`.
        ImportError: for `backend: ray` without the `ray` extra.
    """
    from torchrl.collectors import Collector, MultiAsyncCollector, MultiSyncCollector

    c = collector
    if len(env_factories) != c.workers:
        raise ValueError(f"make_collector: {len(env_factories)} env factories for collector.workers={c.workers}")
    kwargs = {
        "frames_per_batch": c.frames_per_batch,
        "total_frames": total_frames,
        "init_random_frames": init_random_frames,
    }
    if c.workers == 1 and c.backend == "local" and c.sync:
        # the actor keeps no recurrent state: no InitTracker needed
        return Collector(env_factories[0](), policy, auto_register_policy_transforms=False, **kwargs)
    if c.backend == "ray":
        return _ray_collector(c, policy, env_factories, kwargs)
    if not c.sync:
        return MultiAsyncCollector(env_factories, policy, **kwargs)
    return MultiSyncCollector(env_factories, policy, **kwargs)


def _ray_collector(c: CollectorSettings, policy, env_factories: list, kwargs: dict) -> BaseCollector:
    """`RayCollector` whose weight updates go through Ray's object store (see the module docstring)."""
    from tensordict import TensorDict
    from torchrl.collectors import RayWeightUpdater

    try:
        import ray  # noqa: F401  (RayCollector's own error on a missing ray comes later and says less)
        from torchrl.collectors.distributed import RayCollector
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("collector.backend: ray needs the ray extra: pip install 'crossgrasp[ray]'") from exc
    init = {"address": c.ray_address} if c.ray_address else {"num_cpus": c.workers, "include_dashboard": False}
    out = RayCollector(
        env_factories, policy, sync=True, ray_init_config=init, remote_configs={"num_cpus": 1},
        collector_kwargs={"auto_register_policy_transforms": False},
        # any `weight_updater` keeps RayCollector off its torch.distributed scheme; the actors it updates exist
        # only once the collector is built, so the real one replaces this empty one below
        weight_updater=RayWeightUpdater(TensorDict(), remote_collectors=[]), **kwargs,
    )  # fmt: skip
    # the policy's parameters as a view: each update puts their values of the moment in the object store
    out.weight_updater = RayWeightUpdater(TensorDict.from_module(policy).data, remote_collectors=out.remote_collectors)
    return out

"""The recipe's TorchRL collector: in process, in local env processes (sync or async), or on Ray actors.

Example:
    >>> # collector = make_collector(cfg.collector, actor, factories, total_frames=1000, init_random_frames=0)
"""

from __future__ import annotations

from collections.abc import Callable

from crossgrasp.training.config import CollectorSettings

__all__ = ["make_collector"]


def make_collector(
    collector: CollectorSettings, policy, env_factories: list[Callable], *, total_frames: int, init_random_frames: int
):
    """A TorchRL collector for `total_frames` frames: `Collector` for one in-process worker (the first factory is then
    called here), `MultiSyncCollector` / `MultiAsyncCollector` over local env processes, `RayCollector` on Ray."""
    from torchrl.collectors import Collector, MultiAsyncCollector, MultiSyncCollector

    c = collector
    kwargs = {
        "frames_per_batch": c.frames_per_batch,
        "total_frames": total_frames,
        "init_random_frames": init_random_frames,
    }
    if c.workers == 1 and c.backend == "local" and c.sync:
        # the actor keeps no recurrent state: no InitTracker needed
        return Collector(env_factories[0](), policy, auto_register_policy_transforms=False, **kwargs)
    if c.backend == "ray":
        try:
            from torchrl.collectors.distributed import RayCollector
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise ImportError("collector.backend: ray needs the ray extra: pip install 'crossgrasp[ray]'") from exc
        init = {"address": c.ray_address} if c.ray_address else {"num_cpus": c.workers, "include_dashboard": False}
        return RayCollector(
            env_factories, policy, sync=True, ray_init_config=init, remote_configs={"num_cpus": 1},
            collector_kwargs={"auto_register_policy_transforms": False}, **kwargs,
        )  # fmt: skip
    if not c.sync:
        return MultiAsyncCollector(env_factories, policy, **kwargs)
    return MultiSyncCollector(env_factories, policy, **kwargs)

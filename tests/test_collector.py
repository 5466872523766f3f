"""The recipe's collector (crossgrasp.training.collector.make_collector): which TorchRL collector each setting builds,
and collection on a local Ray instance whose workers receive the learner's weight updates."""

from __future__ import annotations

import copy
import functools

import pytest
import torch
import torchrl.collectors
import torchrl.collectors.distributed
from test_training import QUICK, _cfg

from crossgrasp.hands import load_hand
from crossgrasp.models import make_actor
from crossgrasp.objects import load_object_set
from crossgrasp.training.collector import make_collector
from crossgrasp.training.config import CollectorSettings
from crossgrasp.training.env import make_train_env


class _Fake:
    """Stands for a TorchRL collector class: keeps what it was built with."""

    def __init__(self, create_env_fn, policy, **kwargs):
        self.env, self.policy, self.kwargs = create_env_fn, policy, kwargs
        self.remote_collectors = ["actor 0", "actor 1"]  # RayCollector's actor handles
        self.weight_updater = kwargs.get("weight_updater")


@pytest.fixture
def fakes(monkeypatch):
    classes = {}
    for module, name in [
        (torchrl.collectors, "Collector"), (torchrl.collectors, "MultiSyncCollector"),
        (torchrl.collectors, "MultiAsyncCollector"), (torchrl.collectors.distributed, "RayCollector"),
    ]:  # fmt: skip
        classes[name] = type(name, (_Fake,), {})
        monkeypatch.setattr(module, name, classes[name])
    return classes


_FRAMES = {"total_frames": 64, "init_random_frames": 16}
_KWARGS = {"frames_per_batch": 16, **_FRAMES}  # what every collector is built with
_POLICY, _ENV = torch.nn.Linear(2, 2), object()


def _build(**settings):
    c = CollectorSettings(frames_per_batch=16, **settings)
    return make_collector(c, _POLICY, [lambda: _ENV] * c.workers, **_FRAMES)


def test_make_collector_builds_the_local_collector_of_each_setting(fakes):
    one = _build()
    assert type(one) is fakes["Collector"] and one.env is _ENV and one.policy is _POLICY  # the factory called here
    assert one.kwargs == {**_KWARGS, "auto_register_policy_transforms": False}
    for settings, name in [
        ({"workers": 2}, "MultiSyncCollector"), ({"workers": 2, "sync": False}, "MultiAsyncCollector"),
        ({"sync": False}, "MultiAsyncCollector"),  # one env process beside the learner
    ]:  # fmt: skip
        out = _build(**settings)
        assert type(out) is fakes[name] and len(out.env) == settings.get("workers", 1) and out.kwargs == _KWARGS
    with pytest.raises(ValueError, match=r"1 env factories for collector\.workers=2"):
        make_collector(CollectorSettings(frames_per_batch=16, workers=2), _POLICY, [lambda: _ENV], **_FRAMES)


def test_make_collector_on_ray_sends_the_weights_through_the_object_store(fakes):
    pytest.importorskip("ray")
    ray = _build(workers=2, backend="ray")
    assert type(ray) is fakes["RayCollector"] and len(ray.env) == 2
    assert {k: v for k, v in ray.kwargs.items() if k != "weight_updater"} == {
        **_KWARGS, "sync": True, "ray_init_config": {"num_cpus": 2, "include_dashboard": False},
        "remote_configs": {"num_cpus": 1}, "collector_kwargs": {"auto_register_policy_transforms": False},
    }  # fmt: skip
    # the weights go through Ray's object store to the collector's own actors, not through torch.distributed
    updater = ray.weight_updater
    assert type(updater) is torchrl.collectors.RayWeightUpdater and updater.remote_collectors is ray.remote_collectors
    weight = _POLICY.weight
    assert torch.equal(updater.policy_weights["weight"], weight)
    with torch.no_grad():
        weight.add_(1.0)  # a view of the live parameters: an update sends their values of the moment
    assert torch.equal(updater.policy_weights["weight"], weight)
    cluster = _build(workers=2, backend="ray", ray_address="ray://head:10001")
    assert cluster.kwargs["ray_init_config"] == {"address": "ray://head:10001"}


def _loc(actor, batch):
    """The actor's `loc` on the observations of `batch` (what a worker acting with its weights wrote there)."""
    with torch.no_grad():
        return actor(batch.reshape(-1).select(*actor.in_keys).clone())["loc"]


@pytest.mark.timeout(240)
def test_ray_collection_on_a_local_ray_instance_follows_the_weight_updates(tmp_path):
    pytest.importorskip("ray")
    cfg = _cfg(tmp_path, *QUICK, "collector.workers=2", "collector.backend=ray", "adapter.kind=jacobian")
    objects = load_object_set(cfg.objects)
    actor = make_actor(load_hand(cfg.hand), cfg.model)
    env = make_train_env(cfg, objects, seed=0)
    with torch.no_grad():  # materialise lazy shapes on one observation
        actor(env.reset())
    env.close()
    factories = [functools.partial(make_train_env, cfg, objects, 100 + i) for i in range(cfg.collector.workers)]
    collector = make_collector(cfg.collector, actor, factories, total_frames=48, init_random_frames=0)
    try:
        assert type(collector).__name__ == "RayCollector"
        batches = iter(collector)
        first = next(batches)
        assert first.shape == (2, 8)  # 16 frames per batch from 2 actors
        # the actors act with the learner's weights
        torch.testing.assert_close(first.reshape(-1)["loc"], _loc(actor, first))
        before = copy.deepcopy(actor)
        g = torch.Generator().manual_seed(0)
        with torch.no_grad():
            for p in actor.parameters():
                p.add_(0.2 * torch.randn(p.shape, generator=g))
        collector.update_policy_weights_()
        second = next(batches)
        # ... and, after the update, with the new ones
        torch.testing.assert_close(second.reshape(-1)["loc"], _loc(actor, second))
        assert not torch.allclose(second.reshape(-1)["loc"], _loc(before, second), atol=1e-3)
        third = next(batches)  # the last of the 48 frames
        assert third.shape == (2, 8) and torch.isfinite(third["next", "reward"]).all()
    finally:
        collector.shutdown()

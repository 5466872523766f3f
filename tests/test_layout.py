"""ActionLayout: its slices partition both actions, its bounds are the ones the env, the transforms and the actor
declare, and split / join are inverses."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from torchrl.envs import TransformedEnv

from crossgrasp.adaptation import LearnedAdapter, OptimisationIK
from crossgrasp.demos.episodes import DemoConfig
from crossgrasp.envs import EnvConfig, GraspEnv
from crossgrasp.envs.toy import ToyGraspEnv
from crossgrasp.hands import HandKinematics, load_hand
from crossgrasp.layout import ACTION_LAYOUT, ActionLayout
from crossgrasp.models import ModelConfig, joint_bounds, make_actor, policy_bounds
from crossgrasp.models.critic import normalise_action
from crossgrasp.transforms import AdapterTransform

SMALL = {"d_model": 16, "num_heads": 2, "point_widths": (8, 16), "ff_dim": 32, "key_hidden": 16, "head_hidden": 16}
F32 = torch.float32


def _covers(slices, size: int) -> bool:
    """The slices are contiguous, in order, non-empty and cover [0, size)."""
    start = 0
    for s in slices:
        if s.start != start or s.stop <= s.start or s.step is not None:
            return False
        start = s.stop
    return start == size


@pytest.mark.parametrize("n", [1, 4, 5, 16, 22])
def test_slices_partition_both_actions(n):
    p, e = ActionLayout.policy_slices(n), ActionLayout.env_slices(n)
    assert _covers(p, ActionLayout.policy_dim(n)) and _covers(e, ActionLayout.env_dim(n))
    assert (p.keypoints.stop - p.keypoints.start, p.stop.stop - p.stop.start) == (6 * n, 1)
    assert (e.joints.stop - e.joints.start, e.stop.stop - e.stop.start) == (n, 1)
    for parts, dim in ((p, ActionLayout.policy_dim(n)), (e, ActionLayout.env_dim(n))):
        seen = np.concatenate([np.arange(dim)[s] for s in parts])
        assert np.array_equal(seen, np.arange(dim))  # every entry exactly once
    assert len(ACTION_LAYOUT.policy_high_values(n)) == 6 * n + 7 and len(ACTION_LAYOUT.env_high_values(n)) == n + 7


def test_bounds_are_the_numbers_of_the_task():
    K, C = 5, 18
    old_policy = torch.tensor([0.005] * 6 * K + [0.0025] * 3 + [0.025] * 3 + [1.0])
    old_env = torch.tensor([0.0025] * 3 + [0.025] * 3 + [0.025] * C + [1.0], dtype=F32)
    assert torch.equal(ACTION_LAYOUT.policy_high(K), old_policy)  # bit for bit, the literals they replace
    assert torch.equal(ACTION_LAYOUT.env_high(C, dtype=F32), old_env)
    assert ACTION_LAYOUT.env_high(C, dtype=torch.float64).dtype == torch.float64
    np.testing.assert_array_equal(ACTION_LAYOUT.env_high_np(C), np.array(ACTION_LAYOUT.env_high_values(C)))
    hi = ACTION_LAYOUT.policy_high_np(K)
    s = ActionLayout.policy_slices(K)
    assert set(hi[s.keypoints]) == {0.005} and set(hi[s.dp]) == {0.0025} and set(hi[s.dr]) == {0.025}
    assert hi[s.stop].tolist() == [1.0]


def test_every_configuration_defaults_to_the_layout():
    names = ("max_keypoint", "max_translation", "max_rotation", "max_joint")
    for cfg in (EnvConfig(), ModelConfig(), DemoConfig()):
        assert ActionLayout.from_config(cfg) == ACTION_LAYOUT, type(cfg).__name__
    spec = load_hand("allegro")
    t = AdapterTransform(spec)
    assert t.layout == ACTION_LAYOUT and t.max_joint == ACTION_LAYOUT.max_joint
    learned = LearnedAdapter(spec)
    assert (learned.max_joint, learned.max_keypoint) == (ACTION_LAYOUT.max_joint, ACTION_LAYOUT.max_keypoint)
    assert OptimisationIK(HandKinematics(spec, num_surface_points=64)).max_joint == ACTION_LAYOUT.max_joint
    custom = dataclasses.replace(EnvConfig(), max_joint=0.05)
    assert ActionLayout.from_config(custom) == ActionLayout(max_joint=0.05)
    assert ModelConfig(max_keypoint=0.01).layout == ActionLayout(max_keypoint=0.01)
    assert {f.name for f in dataclasses.fields(ActionLayout)} == {*names, "max_stop"}


def test_bounds_match_the_specs_the_env_the_transform_and_the_actor_declare():
    spec = load_hand("allegro")
    K, C = spec.num_fingers, spec.dof
    env = GraspEnv(hand=spec, objects="smoke", seed=0)
    try:
        assert env.action_spec.shape == (ActionLayout.env_dim(C),)
        assert torch.equal(env.action_spec.space.high, ACTION_LAYOUT.env_high(C, dtype=F32))
        assert torch.equal(env.action_spec.space.low, -ACTION_LAYOUT.env_high(C, dtype=F32))
    finally:
        env.close()
    toy = ToyGraspEnv(hand=spec)
    assert torch.equal(toy.action_spec.space.high, ACTION_LAYOUT.env_high(C, dtype=F32))
    wrapped = TransformedEnv(toy, AdapterTransform(spec))  # the transform declares the policy-side action spec
    assert wrapped.action_spec.shape == (ActionLayout.policy_dim(K),)
    assert torch.equal(wrapped.action_spec.space.high, ACTION_LAYOUT.policy_high(K))
    assert torch.equal(AdapterTransform(spec).high, ACTION_LAYOUT.policy_high(K))
    cfg = ModelConfig(**SMALL)
    actor = make_actor(spec, cfg)
    assert torch.equal(actor.spec["action"].space.high, ACTION_LAYOUT.policy_high(K))
    assert torch.equal(policy_bounds(spec, cfg), ACTION_LAYOUT.policy_high(K))
    single = make_actor(spec, ModelConfig(variant="single", point_widths=(8, 16), single_hidden=(16,)))
    assert torch.equal(single.spec["action"].space.high, ACTION_LAYOUT.env_high(C))
    assert torch.equal(joint_bounds(spec, cfg), ACTION_LAYOUT.env_high(C))
    wide = ActionLayout(max_translation=0.01, max_joint=0.1)  # a config's own bounds reach every spec
    env = GraspEnv(hand=spec, objects="smoke", seed=0, config=EnvConfig(max_translation=0.01, max_joint=0.1))
    try:
        assert torch.equal(env.action_spec.space.high, wide.env_high(C, dtype=F32))
    finally:
        env.close()
    assert torch.equal(AdapterTransform(spec, max_translation=0.01).high, wide.policy_high(K))


def test_split_and_join_are_inverses_on_tensors_and_arrays():
    K, C = 4, 16
    a = torch.randn(3, 2, ActionLayout.policy_dim(K), generator=torch.Generator().manual_seed(0))
    kp, dp, dr, stop = ActionLayout.split_policy(a, K)
    assert kp.shape == (3, 2, K, 2, 3) and dp.shape == dr.shape == (3, 2, 3) and stop.shape == (3, 2, 1)
    assert torch.equal(kp[..., 1, 1, :], a[..., 9:12])  # finger 2's tip: the 4th xyz triple
    assert torch.equal(ActionLayout.join_policy(kp, dp, dr, stop), a)
    e = np.random.default_rng(0).normal(size=(5, ActionLayout.env_dim(C)))
    dp, dr, dq, stop = ActionLayout.split_env(e, C)
    assert dq.shape == (5, C) and np.array_equal(stop[:, 0], e[:, -1]) and np.array_equal(dr, e[:, 3:6])
    joined = ActionLayout.join_env(dp, dr, dq, stop)
    assert isinstance(joined, np.ndarray) and np.array_equal(joined, e)
    single = ActionLayout.join_env(np.zeros(3), np.ones(3), np.full(C, 2.0), [1.0])  # lists are accepted
    assert single.shape == (C + 7,) and single[-1] == 1.0 and single.dtype == np.float64
    assert torch.equal(ActionLayout.join_env(*ActionLayout.split_env(torch.arange(23.0), C)), torch.arange(23.0))
    with pytest.raises(ValueError, match=r"\(\.\.\., 31\) \(6K \+ 7 for K = 4\), got shape \(30,\)"):
        ActionLayout.split_policy(torch.zeros(30), K)
    with pytest.raises(ValueError, match=r"C \+ 7 for C = 16"):
        ActionLayout.split_env(np.zeros(22), C)


def test_the_critic_normalises_with_the_layout_bounds():
    K = 5
    a = ACTION_LAYOUT.policy_high(K).expand(2, -1) * torch.tensor([[1.0], [-0.5]])
    out = normalise_action(a, K, ModelConfig())
    torch.testing.assert_close(out, torch.tensor([[1.0], [-0.5]]).expand(2, 6 * K + 7), rtol=1e-6, atol=0)


def test_bad_bounds_are_refused():
    for name in ("max_keypoint", "max_translation", "max_rotation", "max_joint", "max_stop"):
        with pytest.raises(ValueError, match=rf"ActionLayout\.{name} must be > 0, got 0"):
            ActionLayout(**{name: 0})

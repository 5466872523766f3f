"""GraspEnv: specs on every hand, determinism, bad actions, poses, rewards, the stop rule, ParallelEnv."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from conftest import SHIPPED
from helpers import scripted_side_grasp
from torchrl.envs.utils import check_env_specs

from crossgrasp import keys
from crossgrasp.cli import main
from crossgrasp.envs import EnvConfig, GraspEnv
from crossgrasp.envs.poses import initial_pose


@pytest.fixture
def env():
    e = GraspEnv(hand="allegro", objects="smoke", seed=0)
    yield e
    e.close()


@pytest.mark.parametrize("hand", SHIPPED)
def test_check_env_specs(hand):
    env = GraspEnv(hand=hand, objects="smoke", seed=1)
    try:
        check_env_specs(env, seed=1)
        td = env.reset()
        assert td[keys.QPOS].shape == (env.spec.dof,)
        assert td[keys.NEAR_CONTACT].shape == (env.spec.num_components,)
        assert env.action_spec.shape == (env.spec.dof + 7,)
    finally:
        env.close()


def _rollout(seed: int, steps: int) -> list:
    env = GraspEnv(hand="allegro", objects="smoke", seed=seed)
    try:
        g = torch.Generator().manual_seed(123)
        high = env.action_spec.space.high
        td = env.reset()
        out = [td.clone()]
        for _ in range(steps):
            td["action"] = (torch.rand(high.shape, generator=g) * 2 - 1) * high
            td["action"][-1] = -1.0
            td = env.step(td)["next"]
            out.append(td.clone())
        return out
    finally:
        env.close()


def test_same_seed_same_observations_over_50_steps():
    a, b = _rollout(7, 50), _rollout(7, 50)
    for x, y in zip(a, b, strict=True):
        for key in (keys.QPOS, keys.BASE_POS, keys.BASE_QUAT, keys.OBJECT_POS, keys.SCENE_POINTS, keys.NEAR_CONTACT):
            torch.testing.assert_close(x[key], y[key], rtol=0, atol=0)
    moved = (a[-1][keys.BASE_POS] - a[0][keys.BASE_POS]).norm()
    assert moved > 1e-3, "the hand must actually move during the rollout"


def test_different_seeds_start_differently():
    a, b = _rollout(1, 0), _rollout(2, 0)
    assert not torch.equal(a[0][keys.BASE_POS], b[0][keys.BASE_POS])


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_action_raises(env, bad):
    td = env.reset()
    action = torch.zeros(env.action_spec.shape)
    action[4] = bad
    td["action"] = action
    with pytest.raises(ValueError, match="non-finite entries at indices \\[4\\]"):
        env.step(td)


def test_a_wrong_shape_action_or_a_step_before_reset_is_one_clear_error():
    env = GraspEnv(hand="allegro", objects="smoke")
    td = env.fake_tensordict()
    td["action"] = torch.zeros(env.action_spec.shape)
    with pytest.raises(RuntimeError, match=r"GraspEnv\.step before reset: call env\.reset\(\) first"):
        env.step(td)
    td = env.reset()
    td["action"] = torch.zeros(5)
    with pytest.raises(ValueError, match=r"the action has shape \(5,\), allegro takes \(23,\): \[base dp \(3\)"):
        env.step(td)
    env.close()


def test_close_twice():
    env = GraspEnv(hand="rutgers", objects="smoke")
    env.close()
    env.close()


def test_unknown_names_list_the_valid_ones():
    with pytest.raises(ValueError, match="valid hands"):
        GraspEnv(hand="robotiq", objects="smoke")
    with pytest.raises(ValueError, match="smoke"):
        GraspEnv(hand="allegro", objects="kit")


def test_initial_pose_faces_the_object_with_the_thumb_up(env):
    td = env.reset()
    T = env.kin.hand_to_world(td[keys.BASE_POS].double()[None], td[keys.BASE_QUAT].double()[None])[0].numpy()
    centre = td[keys.OBJECT_POS].double().numpy()
    palm = T[:3, :3] @ env.kin.palm_centre.numpy() + T[:3, 3]
    r = np.linalg.norm(palm - centre)
    assert 0.20 * 0.95 - 1e-3 < r < 0.20 * 1.05 + 1e-3
    to_object = (centre - palm) / r
    assert T[:3, :3][:, 2] @ to_object > 0.99  # the palm normal points at the object
    thumb = -T[:3, :3][:, 1]
    assert thumb[2] > 0  # the thumb side points up
    assert palm[2] > centre[2]  # upper hemisphere


def test_initial_pose_geometry_exactly():
    pc = np.array([0.03, 0.0, 0.01])
    T = initial_pose(np.zeros(3), 0.2, np.deg2rad(45), 0.3, pc)
    palm = T[:3, :3] @ pc + T[:3, 3]
    assert np.linalg.norm(palm) == pytest.approx(0.2)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)


def test_test_split_cycles_24_fixed_poses_per_object():
    env = GraspEnv(hand="allegro", objects="smoke", split="test", seed=0)
    try:
        poses, names = [], []
        for _ in range(25):
            td = env.reset()
            poses.append(td[keys.BASE_POS].clone())
            names.append(env.object_name)
        assert len(set(names[:24])) == 1 and names[24] != names[0]
        assert len({tuple(p.tolist()) for p in poses[:24]}) == 24
        env2 = GraspEnv(hand="allegro", objects="smoke", split="test", seed=99)  # the seed does not change test poses
        try:
            torch.testing.assert_close(env2.reset()[keys.BASE_POS], poses[0])
        finally:
            env2.close()
    finally:
        env.close()


def test_reward_is_the_sum_of_its_terms_and_free_space_costs_the_step_penalty(env):
    td = env.reset()
    td["action"] = torch.zeros(env.action_spec.shape)
    td["action"][-1] = 1.0  # wants to stop, but the stop rule forbids it without contact
    nxt = env.step(td)["next"]
    terms = nxt[keys.REWARD_TERMS]
    assert nxt["reward"].item() == pytest.approx(terms.sum().item())
    assert terms[0].item() == pytest.approx(env.cfg.step_penalty)
    assert torch.all(terms[1:] == 0)
    assert not nxt[keys.STOPPED].item() and not nxt["done"].item()


def test_truncation_at_max_steps():
    env = GraspEnv(hand="allegro", objects="smoke", config=dataclasses.replace(EnvConfig(), max_steps=5))
    try:
        td = env.reset()
        for i in range(5):
            td["action"] = torch.zeros(env.action_spec.shape)
            td = env.step(td)["next"]
            assert td["truncated"].item() == (i == 4)
        assert td["done"].item() and not td["terminated"].item()
    finally:
        env.close()


def _grasped_env(stop: float):
    env = GraspEnv(hand="allegro", objects="ycb", seed=0)
    env.objects = env.objects.subset(["005_tomato_soup_can"])
    td = env.reset()
    scripted_side_grasp(env.world, env.kin)
    td["action"] = torch.zeros(env.action_spec.shape)
    td["action"][-1] = stop
    return env, env.step(td)["next"]


def test_stop_rule_runs_the_lift_test_when_in_contact_and_asked():
    env, nxt = _grasped_env(stop=1.0)
    try:
        assert int((nxt[keys.NEAR_CONTACT] > 3).sum()) >= 2 or nxt[keys.STOPPED].item()
        assert nxt[keys.STOPPED].item() and nxt["terminated"].item()
        assert nxt[keys.SUCCESS].item()
        assert nxt[keys.Q1].item() >= 0.0
        expected = (
            env.cfg.step_penalty
            + env.cfg.q1_weight * nxt[keys.Q1].item()
            + env.cfg.success_bonus
            + env.cfg.stop_penalty
        )
        assert nxt[keys.REWARD_TERMS][0].item() == pytest.approx(expected, rel=1e-5)
    finally:
        env.close()


def test_stop_value_minus_one_never_stops():
    env, nxt = _grasped_env(stop=-1.0)
    try:
        assert int((nxt[keys.NEAR_CONTACT] > 3).sum()) >= 2  # the stop rule would allow it...
        assert not nxt[keys.STOPPED].item()  # ...but the policy said no
        assert (nxt[keys.REWARD_TERMS][1:] > 0).any()  # inner contacts earn reaching reward
    finally:
        env.close()


def test_lost_object_ends_the_episode_with_a_flag(env):
    td = env.reset()
    env.world.client.resetBasePositionAndOrientation(env.world.object, [0, 0, -0.5], [0, 0, 0, 1])
    td["action"] = torch.zeros(env.action_spec.shape)
    nxt = env.step(td)["next"]
    assert nxt[keys.OBJECT_LOST].item() and nxt["terminated"].item() and not nxt[keys.SUCCESS].item()


def test_runs_inside_parallel_env():
    import functools

    from torchrl.envs import ParallelEnv

    penv = ParallelEnv(2, functools.partial(GraspEnv, hand="allegro", objects="smoke", seed=3))
    try:
        td = penv.reset()
        assert td[keys.QPOS].shape == (2, penv.action_spec.shape[-1] - 7)
        td["action"] = torch.zeros(penv.action_spec.shape)
        out = penv.step(td)
        assert out["next", "reward"].shape == (2, 1)
    finally:
        penv.close()


def test_env_check_cli(capsys):
    assert (
        main(["env", "check", "--hand", "allegro", "--objects", "smoke", "--episodes", "2", "--max-steps", "10"]) == 0
    )
    out = capsys.readouterr().out
    assert "steps/s" in out and "episodes=2" in out


def test_the_joint_targets_are_observed_and_lead_the_joints_by_the_steps_changes(env):
    """`joint_target`: where the controller drives the joints; a step adds its joint change to it (clipped to the
    limits), whatever the measured joints do."""
    td = env.reset()
    q_t = td[keys.JOINT_TARGET].clone()
    assert torch.allclose(q_t, torch.as_tensor(env.world.q_target, dtype=torch.float32))
    C = env.spec.dof
    action = torch.zeros(env.action_spec.shape)
    action[6 : 6 + C] = 0.02
    action[-1] = -1.0
    td["action"] = action
    nxt = env.step(td)["next"]
    lo, hi = (torch.as_tensor(v, dtype=torch.float32) for v in (env.spec.lower, env.spec.upper))
    want = torch.minimum(torch.maximum(q_t + 0.02, lo), hi)
    torch.testing.assert_close(nxt[keys.JOINT_TARGET], want, rtol=0, atol=1e-6)
    assert not torch.allclose(nxt[keys.QPOS], nxt[keys.JOINT_TARGET], atol=1e-4)  # the joints lag their targets

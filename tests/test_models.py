"""The policy and critic networks: one set of weights for 4- and 5-finger hands, permutation invariance, the action
bounds, every variant, and SAC updates on batches that an env with the full transform chain produced.

Most tests use a narrow `ModelConfig` (the sizes do not change what is checked) and random IBS-like inputs; the SAC
tests collect from `ToyGraspEnv` (no physics) and once from `GraspEnv`.
"""

from __future__ import annotations

import dataclasses

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import SACLoss, SoftUpdate

from crossgrasp import keys
from crossgrasp.envs import GraspEnv
from crossgrasp.envs.toy import ToyGraspEnv
from crossgrasp.geometry.ibs import IBSConfig
from crossgrasp.hands import load_hand
from crossgrasp.models import (
    VARIANTS,
    CrossHandCritic,
    CrossHandPolicy,
    ModelConfig,
    PointMLP,
    joint_bounds,
    make_actor,
    make_critic,
    policy_bounds,
    split_ibs,
    target_entropy,
)
from crossgrasp.models.pointnet import group_max
from crossgrasp.transforms import AdapterTransform, grasp_transforms
from crossgrasp.transforms.chain import INTERMEDIATES

SMALL = ModelConfig(
    d_model=32, ff_dim=64, point_widths=(16, 32), key_hidden=32, head_hidden=32, concat_hidden=(64,),
    single_hidden=(64,),
)  # fmt: skip
HANDS = {4: "allegro", 5: "shadow"}


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Small tensors: one thread. With two OpenMP threads on a loaded 2-core machine, a forward can take 100x longer
    (the threads spin-wait for a busy core; OMP_WAIT_POLICY=PASSIVE also avoids it)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def random_ibs(batch: int, n: int, K: int, seed: int = 0, unit_vectors: bool = False) -> torch.Tensor:
    """(batch, n, K + 8 [+ 6]) IBS-like features with a valid one-hot component column block."""
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(batch, n, K + 8 + (6 if unit_vectors else 0), generator=g) * 0.05
    comp = torch.randint(0, K + 1, (batch, n), generator=g)
    x[..., 6 : 7 + K] = torch.nn.functional.one_hot(comp, K + 1).float()
    return x


def random_obs(batch: int, K: int, n: int = 64, seed: int = 0, dof: int | None = None) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    data = {keys.S_KEY: torch.randn(batch, 6 * (K + 1), generator=g) * 0.05, keys.IBS: random_ibs(batch, n, K, seed)}
    data[keys.S_KEY][:, 3:6] = 0  # p_0
    if dof is not None:
        data[keys.QPOS] = torch.randn(batch, dof, generator=g) * 0.3
    return TensorDict(data, [batch])


# ---------------------------------------------------------------- one set of weights, any K


def test_one_policy_runs_four_and_five_fingers():
    torch.manual_seed(0)
    net, critic = CrossHandPolicy(SMALL), CrossHandCritic(SMALL)
    for K in (4, 5):
        obs = random_obs(3, K)
        loc, scale = net(obs[keys.S_KEY], obs[keys.IBS])
        assert loc.shape == scale.shape == (3, 6 * K + 7)
        assert (scale > 0).all() and torch.isfinite(loc).all()
        assert critic(obs[keys.S_KEY], obs[keys.IBS], torch.zeros(3, 6 * K + 7)).shape == (3, 1)
    # unbatched and extra leading dims
    obs = random_obs(6, 4)
    assert net(obs[keys.S_KEY][0], obs[keys.IBS][0])[0].shape == (31,)
    assert net(obs[keys.S_KEY].reshape(2, 3, -1), obs[keys.IBS].reshape(2, 3, 64, 12))[0].shape == (2, 3, 31)


@pytest.mark.parametrize("variant", ["transformer", "concat"])
def test_state_dict_loads_across_hands(variant):
    cfg = dataclasses.replace(SMALL, variant=variant)
    shadow, allegro = make_actor("shadow", cfg), make_actor("allegro", cfg)
    assert {k: v.shape for k, v in shadow.state_dict().items()} == {k: v.shape for k, v in allegro.state_dict().items()}
    allegro.load_state_dict(shadow.state_dict())
    allegro_q = make_critic("allegro", cfg)
    allegro_q.load_state_dict(make_critic("shadow", cfg).state_dict())
    obs = random_obs(2, 4)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        b = allegro(obs.clone())
    # the Shadow actor's network runs the Allegro hand too; only the distribution's bounds are per hand
    torch.testing.assert_close(shadow.module[0](obs.clone())["loc"], b["loc"])
    assert b["action"].shape == (2, 31)


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("K", [4, 5])
def test_permuting_the_ibs_points_changes_nothing(variant, K):
    torch.manual_seed(1)
    hand = HANDS[K]
    cfg = dataclasses.replace(SMALL, variant=variant)
    actor, critic = make_actor(hand, cfg), make_critic(hand, cfg)
    obs = random_obs(4, K, n=96, dof=load_hand(hand).dof)
    obs["action"] = torch.rand(4, actor.spec["action"].shape[-1]) * 0.002 - 0.001
    perm = obs.clone()
    perm[keys.IBS] = obs[keys.IBS][:, torch.randperm(96)]
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for module, key in ((actor, "loc"), (actor, "scale"), (critic, "state_action_value")):
            torch.testing.assert_close(module(obs.clone())[key], module(perm.clone())[key], atol=1e-5, rtol=1e-5)


def test_every_parameter_gets_a_gradient():
    net = CrossHandPolicy(SMALL)
    obs = random_obs(2, 5)
    loc, scale = net(obs[keys.S_KEY], obs[keys.IBS])
    (loc.sum() + scale.sum()).backward()
    missing = [name for name, p in net.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert not missing


# ---------------------------------------------------------------- bounds and sampling


@pytest.mark.parametrize("hand", ["allegro", "shadow"])
def test_bounds_match_the_adapter_and_the_env(hand):
    torch.testing.assert_close(policy_bounds(hand), AdapterTransform(hand).high)
    env = ToyGraspEnv(hand=hand)
    torch.testing.assert_close(joint_bounds(hand), env.action_spec.space.high)
    high = policy_bounds(hand)
    assert target_entropy(hand) == pytest.approx(float(-len(high) + high.log().sum()))


@pytest.mark.parametrize("variant", VARIANTS)
def test_sampled_actions_lie_inside_the_bounds(variant):
    torch.manual_seed(2)
    cfg = dataclasses.replace(SMALL, variant=variant)
    actor = make_actor("allegro", cfg)
    high = joint_bounds("allegro") if variant == "single" else policy_bounds("allegro")
    obs = random_obs(64, 4, dof=load_hand("allegro").dof)
    for exploration in (ExplorationType.RANDOM, ExplorationType.DETERMINISTIC):
        with set_exploration_type(exploration):
            out = actor(obs.clone())
        assert out["action"].shape == (64, len(high))
        assert (out["action"].abs() <= high).all()
        assert torch.isfinite(out["action_log_prob"]).all()
    # saturated pre-tanh means stay inside too
    net = actor.module[0].module
    for p in net.parameters():
        p.data.mul_(50.0)
    with set_exploration_type(ExplorationType.RANDOM):
        out = actor(obs.clone())
    assert (out["action"].abs() <= high).all()


# ---------------------------------------------------------------- the PointNet pieces


def test_group_max_gradient_and_empty_groups():
    torch.manual_seed(3)
    x = torch.randn(3, 40, 5, dtype=torch.double, requires_grad=True)
    group = torch.arange(40).remainder(4).expand(3, 40)[:, torch.randperm(40)]  # every group has points
    assert torch.autograd.gradcheck(lambda t: group_max(t, group, 4), (x,))
    group = group.clone()
    group[1] = 0  # batch item 1 has only group 0: groups 1-3 are empty
    out = group_max(x, group, 4)
    idx = (group + torch.arange(3).unsqueeze(1) * 4).reshape(-1, 1).expand(-1, 5)
    ref = x.new_full((12, 5), float("-inf")).scatter_reduce(0, idx, x.reshape(-1, 5), "amax").reshape(3, 4, 5)
    torch.testing.assert_close(out, ref)
    assert torch.isinf(out[1, 1:]).all()
    mlp = PointMLP((8, 16)).double()
    ibs = random_ibs(3, 40, 5).double()
    ibs[1, :, 6:12] = 0
    ibs[1, :, 6] = 1  # every point of item 1 nearest the palm
    pooled = mlp.pool(ibs, 5, ibs[..., 6:12].argmax(-1), 6)
    assert (pooled[1, 1:] == 0).all()  # empty groups pool to zeros
    torch.testing.assert_close(pooled, mlp(ibs, 5).unsqueeze(2).mul(ibs[..., 6:12].unsqueeze(-1)).amax(1))


def test_point_mlp_is_a_linear_layer_on_the_k_independent_columns_plus_a_component_embedding():
    mlp = PointMLP((8,), length_scale=0.1)
    for K in (4, 5):
        ibs = random_ibs(2, 30, K)
        feats, comp = split_ibs(ibs, K, unit_vectors=False, length_scale=0.1)
        W = mlp.weight
        base = torch.cat([W[:, :6], W[:, 7 + mlp.max_fingers :]], dim=1)  # xyz, d_s, d_g, b_s, a_g
        emb = W[:, 6 : 7 + mlp.max_fingers].t()  # (max_fingers + 1, 8)
        expected = torch.relu(feats @ base.t() + emb[comp])
        torch.testing.assert_close(mlp(ibs, K), expected)


def test_unit_vector_columns():
    cfg = dataclasses.replace(SMALL, unit_vectors=True)
    net = CrossHandPolicy(cfg)
    s_key = torch.zeros(2, 30)
    assert net(s_key, random_ibs(2, 32, 4, unit_vectors=True))[0].shape == (2, 31)
    with pytest.raises(ValueError, match=r"F = K \+ 14 = 18"):
        net(s_key, random_ibs(2, 32, 4))


def test_errors_name_what_was_expected():
    net, critic = CrossHandPolicy(SMALL), CrossHandCritic(SMALL)
    with pytest.raises(ValueError, match=r"F = K \+ 8 = 13 for a hand with K = 5.*ModelConfig\(unit_vectors=True\)"):
        net(torch.zeros(2, 36), random_ibs(2, 32, 5, unit_vectors=True))
    with pytest.raises(ValueError, match=r"F = K \+ 8 = 12 for a hand with K = 4"):
        net(torch.zeros(2, 30), random_ibs(2, 32, 5))
    with pytest.raises(ValueError, match=r"6\(K\+1\)"):
        net(torch.zeros(2, 35), random_ibs(2, 32, 5))
    with pytest.raises(ValueError, match="at most 5"):
        net(torch.zeros(2, 42), random_ibs(2, 32, 6))
    with pytest.raises(ValueError, match="share their leading dims"):
        net(torch.zeros(3, 36), random_ibs(2, 32, 5))
    with pytest.raises(ValueError, match=r"6K \+ 7 for K = 5"):
        critic(torch.zeros(2, 36), random_ibs(2, 32, 5), torch.zeros(2, 31))
    with pytest.raises(ValueError, match="variant must be one of"):
        ModelConfig(variant="lstm")
    with pytest.raises(ValueError, match="must divide d_model"):
        ModelConfig(d_model=30, num_heads=4)
    with pytest.raises(ValueError, match="max_fingers is 4"):
        make_actor("shadow", dataclasses.replace(SMALL, max_fingers=4))
    with pytest.raises(ValueError, match="qpos must be"):
        make_actor("allegro", dataclasses.replace(SMALL, variant="single"))(random_obs(2, 4, dof=7))


def test_config_lists_become_tuples():
    cfg = ModelConfig(point_widths=[16, 32], global_widths=[8, 16], concat_hidden=[32])
    assert cfg.point_widths == (16, 32) and cfg.global_widths == (8, 16) and cfg.concat_hidden == (32,)
    net = CrossHandPolicy(dataclasses.replace(SMALL, global_widths=(8, 16)))
    assert net(torch.zeros(1, 36), random_ibs(1, 16, 5))[0].shape == (1, 37)


# ---------------------------------------------------------------- envs with the transform chain, SAC


def _toy_env(hand: str, representation: str = "ibs", n: int = 256) -> TransformedEnv:
    chain = grasp_transforms(hand, ibs=IBSConfig(num_points=n), num_surface_points=2000, representation=representation)
    return TransformedEnv(ToyGraspEnv(hand=hand, max_steps=4), chain)


def _stored(data: TensorDict) -> TensorDict:
    """What a replay buffer keeps: the data without the point clouds the models never read."""
    return data.exclude(*INTERMEDIATES, *[("next", k) for k in INTERMEDIATES])


@pytest.mark.parametrize("representation", ["object_contact", "gripper_contact"])
def test_contact_maps_feed_the_same_network(representation):
    """UNI+OCM / UNI+GCM: the transforms write contact maps under `ibs` with the IBS columns; no new network."""
    env = _toy_env("allegro", representation, n=128)
    actor = make_actor("allegro", SMALL)
    with torch.no_grad():  # env.rollout does not disable gradients (a Collector does)
        td = env.rollout(2, actor)
    assert td[keys.IBS].shape == (2, 128, 12)
    assert td["action"].shape == (2, 31) and (td["action"].abs() <= policy_bounds("allegro")).all()
    env.close()


def _sac(hand: str, cfg: ModelConfig, deactivate_vmap: bool, actor=None, critic=None):
    actor, critic = actor or make_actor(hand, cfg), critic or make_critic(hand, cfg)
    loss = SACLoss(
        actor, critic, num_qvalue_nets=2, target_entropy=target_entropy(hand, cfg), deactivate_vmap=deactivate_vmap
    )
    loss.make_value_estimator(gamma=0.99)
    return actor, loss, SoftUpdate(loss, tau=0.005)


def _one_update(loss: SACLoss, updater: SoftUpdate, batch: TensorDict) -> dict[str, torch.Tensor]:
    actor_params = [p for p in loss.actor_network_params.values(True, True)]
    optim_actor = torch.optim.Adam(actor_params, lr=3e-4)
    optim_q = torch.optim.Adam(list(loss.qvalue_network_params.values(True, True)), lr=3e-4)
    optim_alpha = torch.optim.SGD([loss.log_alpha], lr=3e-5)
    before = {
        "actor": [p.detach().clone() for p in actor_params],
        "q": [p.detach().clone() for p in loss.qvalue_network_params.values(True, True)],
        "target": [p.detach().clone() for p in loss.target_qvalue_network_params.values(True, True)],
        "alpha": loss.log_alpha.detach().clone(),
    }
    out = loss(batch.clone())
    for name in ("loss_actor", "loss_qvalue", "loss_alpha"):
        assert torch.isfinite(out[name]), name
    for opt in (optim_actor, optim_q, optim_alpha):
        opt.zero_grad()
    (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
    for opt in (optim_actor, optim_q, optim_alpha):
        opt.step()
    updater.step()

    def changed(old, new) -> bool:
        return any(not torch.equal(a, b.detach()) for a, b in zip(old, new, strict=True))

    assert changed(before["actor"], actor_params)
    assert changed(before["q"], list(loss.qvalue_network_params.values(True, True)))
    assert changed(before["target"], list(loss.target_qvalue_network_params.values(True, True)))
    assert not torch.equal(before["alpha"], loss.log_alpha.detach())
    return out


@pytest.fixture(scope="module")
def toy_batch() -> tuple[TensorDict, ReplayBuffer]:
    """8 frames collected from ToyGraspEnv(allegro) + the full chain by an actor, in a replay buffer."""
    torch.manual_seed(4)
    env = _toy_env("allegro")
    actor = make_actor("allegro", SMALL)
    # the policy needs no InitTracker/primer: torchrl 0.15 warns for any module policy unless told so
    collector = Collector(env, actor, frames_per_batch=8, total_frames=8, auto_register_policy_transforms=False)
    rb = ReplayBuffer(storage=LazyTensorStorage(100), batch_size=8)
    for data in collector:
        rb.extend(_stored(data.reshape(-1)))
    collector.shutdown()
    return data, rb


def test_collector_batch_has_what_the_models_read(toy_batch):
    data, rb = toy_batch
    assert data[keys.IBS].shape[-2:] == (256, 12) and data["next", keys.IBS].shape[-2:] == (256, 12)
    assert data[keys.S_KEY].shape[-1] == 30 and data["action"].shape[-1] == 31
    assert len(rb) == 8 and keys.HAND_POINTS not in rb[:]


@pytest.mark.parametrize("deactivate_vmap", [False, True])
def test_sac_update_on_a_toy_env_batch(toy_batch, deactivate_vmap):
    _, rb = toy_batch
    torch.manual_seed(5)
    _, loss, updater = _sac("allegro", SMALL, deactivate_vmap)
    _one_update(loss, updater, rb.sample())


def test_sac_update_runs_the_same_weights_on_another_hand(toy_batch):
    """A policy trained on Shadow keeps training (or is evaluated) on Allegro: the SACLoss of Allegro takes the
    state dicts of the Shadow actor and critic."""
    _, rb = toy_batch
    actor, critic = make_actor("allegro", SMALL), make_critic("allegro", SMALL)
    actor.load_state_dict(make_actor("shadow", SMALL).state_dict())
    critic.load_state_dict(make_critic("shadow", SMALL).state_dict())
    _, loss, updater = _sac("allegro", SMALL, True, actor, critic)
    _one_update(loss, updater, rb.sample())


@pytest.mark.parametrize("variant", ["concat", "single"])
def test_sac_update_of_each_variant(toy_batch, variant):
    _, rb = toy_batch
    cfg = dataclasses.replace(SMALL, variant=variant)
    batch = rb.sample()
    if variant == "single":  # a joint-space policy acts in GraspEnv's action space: relabel the stored actions
        dof = load_hand("allegro").dof
        batch["action"] = torch.rand(len(batch), dof + 7) * 0.002 - 0.001
    _, loss, updater = _sac("allegro", cfg, deactivate_vmap=False)
    _one_update(loss, updater, batch)


def test_sac_update_on_a_grasp_env_batch():
    """The same on the physics env: GraspEnv(allegro, smoke objects) + the full chain, rolled out by the actor."""
    torch.manual_seed(6)
    chain = grasp_transforms("allegro", ibs=IBSConfig(num_points=256), num_surface_points=2000)
    env = TransformedEnv(GraspEnv(hand="allegro", objects="smoke", seed=0), chain)
    actor, loss, updater = _sac("allegro", SMALL, deactivate_vmap=False)
    with torch.no_grad():
        td = env.rollout(4, actor, break_when_any_done=False)
    env.close()
    rb = ReplayBuffer(storage=LazyTensorStorage(16), batch_size=4)
    rb.extend(_stored(td))
    batch = rb.sample()
    assert batch[keys.IBS].shape == (4, 256, 12)
    _one_update(loss, updater, batch)


# -- ImmediateReachSACLoss: the reaching reward stays out of the TD target ------------------------------------------
def _reach_loss(hand: str = "allegro"):
    from crossgrasp.training.loss import ImmediateReachSACLoss

    actor, critic = make_actor(hand, SMALL), make_critic(hand, SMALL, reach_head=True)
    return ImmediateReachSACLoss(
        actor, critic, gamma=0.99, step_penalty=-3.0, num_qvalue_nets=2, target_entropy=target_entropy(hand, SMALL),
        deactivate_vmap=True,
    )  # fmt: skip


def _target(loss, batch: TensorDict) -> torch.Tensor:
    torch.manual_seed(11)  # the same next actions a' for every call
    return loss._compute_target_v2(batch.clone())


def test_the_split_critic_writes_q_as_grasp_plus_reach(toy_batch):
    _, rb = toy_batch
    critic = make_critic("allegro", SMALL, reach_head=True)
    batch = rb.sample()
    out = critic(batch.clone())
    raw = critic.module.net(batch[keys.S_KEY], batch[keys.IBS], batch["action"])
    assert out[keys.REACH_VALUE].shape == out["state_action_value"].shape == (8, 1)
    torch.testing.assert_close(out["state_action_value"], raw.sum(-1, keepdim=True))
    torch.testing.assert_close(out[keys.REACH_VALUE], raw[:, 1:2])


def test_the_target_ignores_the_next_steps_reaching_value_but_not_its_grasp_value(toy_batch):
    """Moving the target critics' reaching output leaves the TD target as it is; moving their grasp output does
    not (a bootstrapped reaching reward would move it either way)."""
    _, rb = toy_batch
    torch.manual_seed(3)
    loss = _reach_loss()
    batch = rb.sample()
    batch["next", "terminated"] = torch.zeros_like(batch["next", "terminated"])
    base = _target(loss, batch)
    bias = loss.target_qvalue_network_params["module", "net", "head", "2", "bias"]
    with torch.no_grad():
        bias[:, 1] += 100.0  # Q_reach(s', a') + 100 for both target critics
    torch.testing.assert_close(_target(loss, batch), base)
    with torch.no_grad():
        bias[:, 0] += 100.0  # Q_grasp(s', a') + 100: the target moves by gamma x 100
    torch.testing.assert_close(_target(loss, batch), base + 99.0)
    batch["next", "terminated"] = torch.ones_like(batch["next", "terminated"])
    torch.testing.assert_close(_target(loss, batch), batch["next", "reward"].squeeze(-1))


def test_the_reaching_head_learns_the_step_reward_less_the_penalty_on_steps_that_go_on(toy_batch):
    _, rb = toy_batch
    torch.manual_seed(3)
    loss = _reach_loss()
    batch = rb.sample()
    done = torch.zeros_like(batch["next", "terminated"])
    done[:4] = True
    batch["next", "terminated"] = done
    batch["next", "reward"] = torch.full_like(batch["next", "reward"], -3.0)
    loss(batch.clone())
    first = float(loss.last_reach_loss)
    batch["next", "reward"][:4] = 1e4  # a stop's 1000 Q1 + 150 success: not a reaching reward, not learnt
    loss(batch.clone())
    assert float(loss.last_reach_loss) == pytest.approx(first)
    batch["next", "reward"][4:] = 50.0  # going on, touching: the reaching head's target is 53
    out = loss(batch.clone())
    assert float(loss.last_reach_loss) > first + 10
    assert torch.isfinite(out["loss_qvalue"]) and float(out["loss_qvalue"].detach()) >= float(loss.last_reach_loss)


def test_immediate_reach_loss_refuses_a_critic_without_a_reaching_head():
    from crossgrasp.training.loss import ImmediateReachSACLoss

    with pytest.raises(ValueError, match="reach_head=True"):
        ImmediateReachSACLoss(make_actor("allegro", SMALL), make_critic("allegro", SMALL), gamma=0.99, step_penalty=-3)


def test_an_update_with_the_immediate_reach_loss_moves_every_network(toy_batch):
    _, rb = toy_batch
    torch.manual_seed(5)
    loss = _reach_loss()
    _one_update(loss, SoftUpdate(loss, tau=0.005), rb.sample())


def test_target_entropy_per_dimension_shifts_the_target_by_dim_nats():
    dim = len(policy_bounds(load_hand("shadow"), SMALL))
    default = target_entropy("shadow", SMALL)
    assert target_entropy("shadow", SMALL, per_dim=-2.4) == pytest.approx(default - 1.4 * dim)

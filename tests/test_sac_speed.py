"""The cheaper SAC update (issue 22): the critic's IBS embeddings of s encoded once and reused by the actor loss (the
same losses and gradients as SACLoss's own path), and the shared-encoder option (`sac.ibs_encoder: shared`)."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.objectives import SoftUpdate

from crossgrasp import keys
from crossgrasp.config import ConfigError
from crossgrasp.models import ModelConfig, actor_stages, critic_stages, make_actor, make_critic, target_entropy
from crossgrasp.training import load_train_config
from crossgrasp.training.builders import make_optimizers
from crossgrasp.training.config import SACSettings, TrainConfig
from crossgrasp.training.loss import ImmediateReachSACLoss, SharedEncoderSACLoss

HAND, K, B, N = "shadow", 5, 8, 48
CFG = ModelConfig(d_model=32, point_widths=(16, 32), ff_dim=64, num_layers=1, key_hidden=32, head_hidden=32)


def _observation(g: torch.Generator) -> dict[str, torch.Tensor]:
    ibs = torch.randn(B, N, K + 8, generator=g) * 0.05
    comp = torch.randint(0, K + 1, (B, N), generator=g)
    ibs[..., 6 : 7 + K] = torch.nn.functional.one_hot(comp, K + 1).float()
    return {keys.S_KEY: torch.randn(B, 6 * (K + 1), generator=g) * 0.05, keys.IBS: ibs}


def _batch(seed: int = 0) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    obs, nxt = _observation(g), _observation(g)
    terminated = torch.zeros(B, 1, dtype=torch.bool)
    terminated[:2] = True  # the reach target and the bootstrap both see terminal steps
    nxt.update(reward=torch.randn(B, 1, generator=g), done=terminated.clone(), terminated=terminated)
    action = (torch.rand(B, 6 * K + 7, generator=g) * 2 - 1) * 0.005
    return TensorDict({**obs, "action": action, "next": nxt}, [B])


def _kwargs() -> dict:
    return {"gamma": 0.99, "step_penalty": -3.0, "num_qvalue_nets": 2, "deactivate_vmap": True,
            "target_entropy": target_entropy(HAND, CFG)}  # fmt: skip


def _losses_and_grads(loss, batch: TensorDict, seed: int) -> tuple[dict, dict]:
    loss.zero_grad(set_to_none=True)
    torch.manual_seed(seed)  # the same draws of a ~ pi(s') and a ~ pi(s) on both paths
    out = loss(batch.clone())
    (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
    figures = {k: out[k].detach() for k in ("loss_actor", "loss_qvalue", "loss_alpha", "entropy")}
    figures["loss_reach"] = loss.last_reach_loss
    grads = {k: p.grad.clone() for k, p in loss.named_parameters() if p.grad is not None}
    return figures, grads


@pytest.mark.parametrize("swap", [False, True], ids=["critics", "critics-swapped"])
def test_the_critics_embeddings_reused_by_the_actor_loss_give_the_same_losses_and_gradients(swap):
    torch.manual_seed(0)
    actor, critic = make_actor(HAND, CFG), make_critic(HAND, CFG, reach_head=True)
    assert critic_stages(critic) is not None
    fast = ImmediateReachSACLoss(actor, critic, **_kwargs())
    reference = ImmediateReachSACLoss(actor, critic, reuse_critic_embeddings=False, **_kwargs())
    if swap:  # at initialisation one critic is the lower everywhere: swapped, the other one sets the actor loss
        with torch.no_grad():
            for p in fast.qvalue_network_params.values(True, True):
                p.copy_(p.flip(0))
    reference.load_state_dict(fast.state_dict())  # the twin critics' copies are drawn per loss: make them equal
    batch = _batch()
    got, got_grads = _losses_and_grads(fast, batch, seed=1)
    want, want_grads = _losses_and_grads(reference, batch, seed=1)
    torch.testing.assert_close(got, want)
    assert set(got_grads) == set(want_grads)
    assert any(k.startswith("actor_network_params") for k in got_grads)
    assert any(k.startswith("qvalue_network_params") for k in got_grads)
    torch.testing.assert_close(got_grads, want_grads)
    # the kept embeddings stay in the loss's copy of the batch; the priority reaches the caller's, as in SACLoss
    caller = batch.clone()
    fast(caller)
    assert keys.CRITIC_IBS_EMBEDDINGS not in caller and "td_error" in caller


def test_a_stale_critic_would_change_the_actor_loss():
    """The reuse must read the critics of this update: the same batch scored after a critic step differs."""
    torch.manual_seed(0)
    loss = ImmediateReachSACLoss(make_actor(HAND, CFG), make_critic(HAND, CFG, reach_head=True), **_kwargs())
    batch = _batch()
    first, _ = _losses_and_grads(loss, batch, seed=1)
    with torch.no_grad():
        for p in loss.qvalue_network_params.values(True, True):
            p.add_(0.05)
    second, _ = _losses_and_grads(loss, batch, seed=1)
    assert not torch.allclose(first["loss_actor"], second["loss_actor"])


def _shared_loss(lr: float = 3e-3, alpha_init: float = 1.0, kind: str = "shared"):
    torch.manual_seed(0)
    actor = make_actor(HAND, CFG)
    critic = make_critic(HAND, CFG, reach_head=True, ibs_encoder=kind)
    encoder, head = actor_stages(actor, kind)
    loss = SharedEncoderSACLoss(
        head, critic, encoder_network=encoder, alpha_init=alpha_init, target_encoder=kind == "shared", **_kwargs()
    )
    config = TrainConfig(model=CFG, sac=SACSettings(ibs_encoder=kind, lr_actor=lr, lr_critic=lr))
    optim = make_optimizers(config, loss, type("BC", (), {"actor": actor})())
    return actor, loss, optim


@pytest.mark.parametrize("kind", ["shared", "trunk"])
def test_the_shared_encoder_is_trained_by_the_critic_loss_and_not_by_the_actor_loss(kind):
    actor, loss, optim = _shared_loss(kind=kind)
    encoder = [p for p in loss.encoder_network_params.values(True, True) if p.requires_grad]
    assert encoder and all(any(p is q for q in actor.parameters()) for p in encoder)  # the actor's own weights
    in_actor_optim = {id(p) for g in optim["actor"].param_groups for p in g["params"]}
    in_critic_optim = {id(p) for g in optim["critic"].param_groups for p in g["params"]}
    assert all(id(p) not in in_actor_optim and id(p) in in_critic_optim for p in encoder)
    batch = _batch()
    out = loss(batch.clone())
    out["loss_actor"].backward(retain_graph=True)
    assert all(p.grad is None or not p.grad.any() for p in encoder), "SAC's actor loss reached the shared encoder"
    head = [p for p in loss.actor_network_params.values(True, True) if all(p is not q for q in encoder)]
    assert any(p.grad is not None and p.grad.any() for p in head)
    out["loss_qvalue"].backward()
    assert all(p.grad is not None for p in encoder) and any(p.grad.any() for p in encoder)
    # the loss's actor over the embeddings is the acting actor
    td = batch.select(keys.S_KEY, keys.IBS)
    with torch.no_grad():
        torch.testing.assert_close(
            actor(td.clone())["loc"], loss.actor_network(loss.encoder_network(td.clone()))["loc"]
        )


@pytest.mark.parametrize("kind", ["shared", "trunk"])
def test_a_few_shared_encoder_updates_on_a_fixed_batch_lower_the_critic_loss(kind):
    _, loss, optim = _shared_loss(alpha_init=1e-3, kind=kind)  # a small temperature: TD targets of the rewards' size
    updater = SoftUpdate(loss, tau=0.05)
    target = loss.target_encoder_network_params.clone() if kind == "shared" else None
    batch, first = _batch(), None
    for step in range(25):
        torch.manual_seed(step)
        out = loss(batch.clone())
        for opt in optim.values():
            opt.zero_grad(set_to_none=True)
        (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
        for k in ("actor", "critic", "alpha"):
            optim[k].step()
        updater.step()
        first = float(out["loss_qvalue"].detach()) if first is None else first
    assert float(out["loss_qvalue"].detach()) < 0.5 * first
    _, fresh, _ = _shared_loss(kind=kind)
    fresh.load_state_dict(loss.state_dict())  # a checkpoint's loss state goes back into a fresh loss
    torch.testing.assert_close(fresh.encoder_network_params.to_dict(), loss.encoder_network_params.to_dict())
    if kind == "shared":
        now = loss.target_encoder_network_params
        trained = [k for k, p in loss.encoder_network_params.items(True, True) if p.requires_grad]  # not the buffer
        assert trained and all(not torch.equal(target.get(k), now.get(k)) for k in trained), (
            "the target encoder stood still"
        )
        torch.testing.assert_close(fresh.target_encoder_network_params.to_dict(), now.to_dict())
    else:  # no target trunk: the target critics read the trunk's own tokens of s', encoded once
        assert not any("target_encoder" in k for k in loss.state_dict())
        calls = []
        loss.encoder_network.register_forward_hook(lambda *a: calls.append(1))
        loss(batch.clone())
        assert len(calls) == 2  # s (with gradients) and s' (without)
    # the critic warm-up calls the critic loss alone: it encodes the batch itself
    value, _ = loss.qvalue_v2_loss(batch.clone())
    assert torch.isfinite(value)


def test_bad_ibs_encoder_settings_are_refused_naming_the_valid_values():
    with pytest.raises(ConfigError, match=r"sac.ibs_encoder.*own.*shared"):
        load_train_config("train/smoke", ["sac.ibs_encoder=both"])
    with pytest.raises((ConfigError, ValueError), match=r"bootstrap_reach"):
        load_train_config("train/smoke", ["sac.ibs_encoder=shared", "sac.bootstrap_reach=true"])
    with pytest.raises((ConfigError, ValueError), match=r"transformer"):
        load_train_config("train/smoke", ["sac.ibs_encoder=shared", "model.variant=concat"])
    with pytest.raises((ConfigError, ValueError), match=r"trunk needs model.variant: transformer"):
        load_train_config("train/smoke", ["sac.ibs_encoder=trunk", "model.variant=single"])
    with pytest.raises(ValueError, match=r"\('own', 'shared', 'trunk'\)"):
        make_critic(HAND, CFG, ibs_encoder="both")
    with pytest.raises(ValueError, match="stage must be 'shared' or 'trunk'"):
        actor_stages(make_actor(HAND, CFG), "own")
    assert load_train_config("train/cpu").sac.ibs_encoder == "own"  # existing recipes keep the paper's layout

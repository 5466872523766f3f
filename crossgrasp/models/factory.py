"""The TorchRL factories: `make_actor` (a `ProbabilisticActor` with a `TanhNormal`) and `make_critic` (a
`ValueOperator`), for every policy variant of a `crossgrasp.models.config.ModelConfig`, and the action bounds they use
(`crossgrasp.layout.ActionLayout` with the config's bounds).

The networks of the "transformer" and "concat" variants have no parameter whose shape depends on the number of
fingers K: the same weights drive a 4-finger Allegro and a 5-finger Shadow hand; only the action bounds of the
`TanhNormal` (6K + 7 of them, not part of the state dict) follow the hand. The "single" variant is a joint-space policy
for one hand.

Entropy: `SACLoss(target_entropy="auto")` takes -dim(action) whatever the bounds. These actions are millimetres and
hundredths of a radian: no distribution on [-high, high] has an entropy above sum(log 2 high) (about -4.6 per key point
coordinate), so the "auto" target is out of reach and the temperature alpha would grow without end. Pass
`target_entropy(hand, config)`: the predecessor's target on its [-1, 1] actions, moved into these units,
-dim + sum(log high).

SACLoss on a CPU: its default vmap over the twin critics is slower than a loop with these networks (see
`benchmarks/bench_models.py`): pass `deactivate_vmap=True`.

Example:
    >>> from tensordict import TensorDict
    >>> cfg = ModelConfig(d_model=32, point_widths=(16, 32), ff_dim=64)
    >>> actor, critic = make_actor("allegro", cfg), make_critic("allegro", cfg)
    >>> td = TensorDict({"s_key": torch.zeros(2, 30), "ibs": torch.zeros(2, 64, 12)}, [2])
    >>> actor(td)["action"].shape
    torch.Size([2, 31])
    >>> critic(td)["state_action_value"].shape
    torch.Size([2, 1])
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator

from crossgrasp import keys
from crossgrasp.hands import HandSpec, load_hand
from crossgrasp.models.config import ModelConfig

__all__ = [
    "IBS_ENCODERS",
    "ReachSplitCritic",
    "action_bounds",
    "actor_stages",
    "critic_stages",
    "joint_bounds",
    "make_actor",
    "make_critic",
    "make_critic_network",
    "make_policy_network",
    "policy_bounds",
    "target_entropy",
]


#: where a critic's IBS embeddings come from: its "own" IBS encoder, or the actor's ("shared")
IBS_ENCODERS = ("own", "shared", "trunk")


def _spec(hand: str | HandSpec) -> HandSpec:
    return hand if isinstance(hand, HandSpec) else load_hand(hand)


def policy_bounds(hand: str | HandSpec, config: ModelConfig | None = None) -> torch.Tensor:
    """(6K + 7,) the gripper-agnostic action's upper bounds (as `AdapterTransform(hand).high`; the lower = -high)."""
    cfg = config or ModelConfig()
    return cfg.layout.policy_high(_spec(hand).num_fingers)


def joint_bounds(hand: str | HandSpec, config: ModelConfig | None = None) -> torch.Tensor:
    """(C + 7,) the joint-space action's upper bounds [dp, dr, dq, stop] (as GraspEnv's action spec)."""
    cfg = config or ModelConfig()
    return cfg.layout.env_high(_spec(hand).dof)


def action_bounds(spec: HandSpec, cfg: ModelConfig) -> torch.Tensor:
    """The upper bounds of the action `cfg.variant` acts in: joint space for "single", else the policy side."""
    return joint_bounds(spec, cfg) if cfg.variant == "single" else policy_bounds(spec, cfg)


def target_entropy(hand: str | HandSpec, config: ModelConfig | None = None, per_dim: float = -1.0) -> float:
    """SAC's target entropy in the units of the bounded action: per_dim x dim + sum(log high), i.e. `per_dim` nats
    per coordinate of the action scaled to [-1, 1] (-1: the predecessor's -dim; see the module docstring)."""
    cfg = config or ModelConfig()
    high = action_bounds(_spec(hand), cfg)
    return float(per_dim * len(high) + torch.log(high).sum())


def _network(role: str, hand: str | HandSpec, config: ModelConfig | None, outputs: int = 1) -> nn.Module:
    """The bare network of `role` ("policy" or "critic") for `config.variant`: one table for both factories."""
    from crossgrasp.models.critic import CrossHandCritic
    from crossgrasp.models.policy import CrossHandPolicy
    from crossgrasp.models.variants import ConcatCritic, ConcatPolicy, SingleCritic, SinglePolicy

    cfg, spec = config or ModelConfig(), _spec(hand)
    _check_fingers(spec, cfg)
    classes = {
        "transformer": (CrossHandPolicy, CrossHandCritic),
        "concat": (ConcatPolicy, ConcatCritic),
        "single": (SinglePolicy, SingleCritic),
    }
    cls = classes[cfg.variant][0 if role == "policy" else 1]
    extra = {} if role == "policy" else {"outputs": outputs}
    return cls(spec.dof, cfg, **extra) if cfg.variant == "single" else cls(cfg, **extra)


def make_policy_network(hand: str | HandSpec, config: ModelConfig | None = None) -> nn.Module:
    """The bare policy network of `config.variant`: (s_key, ibs) (or (qpos, s_key, ibs)) -> (loc, scale)."""
    return _network("policy", hand, config)


def make_critic_network(hand: str | HandSpec, config: ModelConfig | None = None, outputs: int = 1) -> nn.Module:
    """The bare critic network of `config.variant`: (..., action) -> (B, outputs)."""
    return _network("critic", hand, config, outputs)


class ReachSplitCritic(nn.Module):
    """A critic network with two outputs read as Q = Q_grasp + Q_reach: returns (Q, Q_reach), each (B, 1).

    Q_reach is the reaching reward of this one step (trained without bootstrapping: the predecessor's code keeps its
    reaching heads out of the TD target, `crossgrasp.training.loss.ImmediateReachSACLoss`), Q_grasp the discounted
    return of everything else.
    """

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self._split(self.net(*inputs))

    def from_embeddings(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The wrapped network's `from_embeddings`, split as `forward`."""
        return self._split(self.net.from_embeddings(*inputs))

    @staticmethod
    def _split(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return q.sum(-1, keepdim=True), q[..., 1:2]


class _IBSStage(nn.Module):
    """An `IBSEncoder` as a stage of its own: (s_key, ibs) -> (local, global) embeddings (`ibs_embeddings`)."""

    def __init__(self, encoder: nn.Module, max_fingers: int) -> None:
        super().__init__()
        self.encoder, self.max_fingers = encoder, max_fingers

    def forward(self, s_key: torch.Tensor, ibs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        from crossgrasp.models.policy import ibs_embeddings

        return ibs_embeddings(self.encoder, s_key, ibs, self.max_fingers)


class _Call(nn.Module):
    """One of a network's methods as a module's forward (a stage after its IBS encoder or its trunk:
    ``from_embeddings``, ``from_tokens``)."""

    def __init__(self, net: nn.Module, method: str) -> None:
        super().__init__()
        self.net, self.method = net, method

    def forward(self, *inputs: torch.Tensor):
        return getattr(self.net, self.method)(*inputs)


def critic_stages(critic: ValueOperator) -> tuple[TensorDictModule, TensorDictModule] | None:
    """A transformer critic from `make_critic` as two TensorDictModules over its own network: the IBS encoder
    (s_key, ibs -> `keys.IBS_LOCAL`, `keys.IBS_GLOBAL`) and the rest (s_key, the embeddings, action -> the critic's
    out keys); None for a critic without an IBS encoder of its own (other variants, the shared-encoder critic).

    The stages hold the critic's modules, not copies: parameters swapped into `critic` (``params.to_module(critic)``,
    as `SACLoss` runs its twin critics) are the stages' too.
    """
    from crossgrasp.models.critic import CrossHandCritic

    net = critic.module
    inner = net.net if isinstance(net, ReachSplitCritic) else net
    if type(inner) is not CrossHandCritic or inner.embed.ibs is None:
        return None
    emb = [keys.IBS_LOCAL, keys.IBS_GLOBAL]
    encoder = TensorDictModule(_IBSStage(inner.embed.ibs, inner.config.max_fingers), [keys.S_KEY, keys.IBS], emb)
    rest = TensorDictModule(_Call(net, "from_embeddings"), [keys.S_KEY, *emb, "action"], list(critic.out_keys))
    return encoder, rest


class _Trunk(nn.Module):
    """A `CrossHandPolicy`'s trunk as a stage of its own: (s_key, ibs) -> its tokens after the transformer. It holds
    the policy's IBS encoder, token embedder and transformer (not its heads), so that its parameters are the trunk's
    alone."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.embed, self.encoder, self.max_fingers = net.embed, net.encoder, net.config.max_fingers

    def forward(self, s_key: torch.Tensor, ibs: torch.Tensor) -> torch.Tensor:
        from crossgrasp.models.policy import ibs_embeddings, trunk_tokens

        return trunk_tokens(
            self.embed, self.encoder, s_key, *ibs_embeddings(self.embed.ibs, s_key, ibs, self.max_fingers)
        )


def actor_stages(actor: ProbabilisticActor, stage: str = "shared") -> tuple[TensorDictModule, ProbabilisticActor]:
    """A transformer actor from `make_actor` as a shared stage and an actor over the rest of its network that reads
    what that stage writes: the shared layouts (`crossgrasp.training.loss.SharedEncoderSACLoss`). `stage` (an
    `IBS_ENCODERS` value but "own"): "shared", its IBS encoder (s_key, ibs -> `keys.IBS_LOCAL`, `keys.IBS_GLOBAL`);
    "trunk", everything before its heads (s_key, ibs -> `keys.TRUNK_TOKENS`, the tokens after the transformer).
    Both hold `actor`'s modules, not copies.
    """
    from crossgrasp.models.policy import CrossHandPolicy

    td_module, dist = actor.module[0], actor.module[1]
    net = td_module.module
    if not isinstance(net, CrossHandPolicy):
        raise ValueError(
            f"a shared {stage} needs the transformer actor (ModelConfig.variant 'transformer'), got {type(net).__name__}"
        )
    if stage == "shared":
        emb = [keys.IBS_LOCAL, keys.IBS_GLOBAL]
        encoder = TensorDictModule(_IBSStage(net.embed.ibs, net.config.max_fingers), [keys.S_KEY, keys.IBS], emb)
        rest = TensorDictModule(_Call(net, "from_embeddings"), [keys.S_KEY, *emb], ["loc", "scale"])
    elif stage == "trunk":
        encoder = TensorDictModule(_Trunk(net), [keys.S_KEY, keys.IBS], [keys.TRUNK_TOKENS])
        rest = TensorDictModule(_Call(net, "from_tokens"), [keys.S_KEY, keys.TRUNK_TOKENS], ["loc", "scale"])
    else:
        raise ValueError(f"actor_stages: stage must be 'shared' or 'trunk', got {stage!r}")
    high = dist.distribution_kwargs["high"]
    head = ProbabilisticActor(
        rest,
        in_keys=["loc", "scale"],
        spec=actor.spec["action"],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -high, "high": high},
        return_log_prob=True,
    )
    return encoder, head


def _check_fingers(spec: HandSpec, cfg: ModelConfig) -> None:
    if spec.num_fingers > cfg.max_fingers:
        raise ValueError(
            f"hand {spec.name!r} has K = {spec.num_fingers} fingers; ModelConfig.max_fingers is {cfg.max_fingers}"
        )


def _obs_keys(cfg: ModelConfig) -> list[str]:
    return [keys.QPOS, keys.S_KEY, keys.IBS] if cfg.variant == "single" else [keys.S_KEY, keys.IBS]


def make_actor(
    hand: str | HandSpec, config: ModelConfig | None = None, *, device: torch.device | str | None = None
) -> ProbabilisticActor:
    """The SAC actor of one hand: a `ProbabilisticActor` over a `TanhNormal` inside the hand's action bounds.

    Args:
        hand: the hand (name or spec): sets the action bounds (and C for the "single" variant).
        config: the network sizes and variant.
        device: where the network and the distribution's bounds live (the bounds sit in the distribution's keyword
            arguments, which `.to(device)` does not move: build the actor on its device).

    Returns:
        A `ProbabilisticActor` reading `s_key`, `ibs` (plus `qpos` for "single"), writing `loc`, `scale`, `action`
        and its log-probability `action_log_prob`; `actor.spec["action"]` is the bounded action spec. Its state dict
        has no hand-dependent shapes (but for "single"): to run a policy on another hand, load its state dict into
        that hand's actor.

    Example:
        >>> actor = make_actor("shadow", ModelConfig(d_model=32, point_widths=(16, 32), ff_dim=64))
        >>> actor.spec["action"].shape  # the spec is wrapped in a Composite
        torch.Size([37])
    """
    cfg, spec = config or ModelConfig(), _spec(hand)
    high = action_bounds(spec, cfg).to(device)
    net = make_policy_network(spec, cfg).to(device)
    module = TensorDictModule(net, in_keys=_obs_keys(cfg), out_keys=["loc", "scale"])
    return ProbabilisticActor(
        module,
        in_keys=["loc", "scale"],
        spec=Bounded(low=-high, high=high, shape=high.shape, dtype=torch.float32, device=device),
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -high, "high": high},
        return_log_prob=True,
    )


def make_critic(
    hand: str | HandSpec, config: ModelConfig | None = None, *, device: torch.device | str | None = None,
    reach_head: bool = False, ibs_encoder: str = "own",
) -> ValueOperator:  # fmt: skip
    """Q(s, a) of one hand as a `ValueOperator` writing `state_action_value` (B, 1); pass it to `SACLoss` with
    `num_qvalue_nets=2` for the twin critics. `reach_head`: the network has two outputs and the operator also writes
    `reach_value` (B, 1), the one-step reaching part of Q (`ReachSplitCritic`; trained by `ImmediateReachSACLoss`).
    `ibs_encoder` (`IBS_ENCODERS`): "own" (the critic encodes the IBS itself), "shared" (the transformer variant
    only: an `EmbeddingCritic` reading `keys.IBS_LOCAL` and `keys.IBS_GLOBAL`, the actor's IBS embeddings, instead of
    `ibs`; `crossgrasp.training.loss.SharedEncoderSACLoss` writes them) or "trunk" (likewise a `TokenCritic` reading
    `keys.TRUNK_TOKENS`, the actor's tokens after its transformer).

    Example:
        >>> critic = make_critic("allegro", ModelConfig(d_model=32, point_widths=(16, 32), ff_dim=64))
        >>> critic.in_keys
        ['s_key', 'ibs', 'action']
    """
    cfg, spec = config or ModelConfig(), _spec(hand)
    if ibs_encoder not in IBS_ENCODERS:
        raise ValueError(f"ibs_encoder must be one of {IBS_ENCODERS}, got {ibs_encoder!r}")
    if ibs_encoder in ("shared", "trunk"):
        from crossgrasp.models.critic import EmbeddingCritic, TokenCritic

        if cfg.variant != "transformer":
            raise ValueError(
                f"ibs_encoder {ibs_encoder!r} needs ModelConfig.variant 'transformer' (its actor has the stage to "
                f"share), got {cfg.variant!r}"
            )
        _check_fingers(spec, cfg)
        outputs = 2 if reach_head else 1
        if ibs_encoder == "shared":
            in_keys = [keys.S_KEY, keys.IBS_LOCAL, keys.IBS_GLOBAL, "action"]
            net = EmbeddingCritic(cfg, outputs=outputs)
        else:
            in_keys = [keys.S_KEY, keys.TRUNK_TOKENS, "action"]
            net = TokenCritic(cfg, outputs=outputs)
    else:
        in_keys = [*_obs_keys(cfg), "action"]
        net = make_critic_network(spec, cfg, outputs=2 if reach_head else 1)
    if not reach_head:
        return ValueOperator(net.to(device), in_keys=in_keys)
    return ValueOperator(
        ReachSplitCritic(net).to(device), in_keys=in_keys, out_keys=["state_action_value", keys.REACH_VALUE]
    )

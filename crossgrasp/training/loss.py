"""TorchRL's `SACLoss` with the reaching reward kept out of the TD target, as the predecessor's code does.

The predecessor's critic has a head per reward term and does not bootstrap the reaching heads (docs/PAPER_FACTS.md
section 5): the reaching reward shapes each step but is never summed over the future. Bootstrapped, it dominates the
return: a hand that keeps touching the object pays up to +0.25 x 40 per component per step, so hovering in contact
without stopping is worth up to 60 / (1 - gamma) = 6,000, against the one-off 1000 Q1 + 150 (~400) of a stop and a lift,
and SAC learns not to stop (RESULTS.md, "Training and Table 1", measures it).

The critic (`make_critic(..., reach_head=True)`) writes Q(s, a) = Q_grasp + Q_reach and Q_reach; the targets are

    Q(s, a)       <- r + gamma (1 - terminated) min_i [Q_i(s', a') - Q_reach_i(s', a') - alpha log pi(a' | s')]
    Q_reach(s, a) <- r - step_penalty                                   (steps that do not end the episode)

with a' ~ pi(s') and the target critics. A step that does not end the episode is paid the step penalty plus the
reaching terms, so `r - step_penalty` is its reaching reward exactly; on the terminal steps (a stop and its lift
test, a lost object) the reward also holds 1000 Q1 + 150 success, which the replay does not keep apart, and Q_reach
is not trained there (nothing is bootstrapped from them either). The actor and the temperature are SACLoss's own.

Cost (issue 22; BENCHMARKS.md, "Models"). The critic's IBS encoder does not see the action, so each critic encodes s
once per update: the critic loss runs the encoder (`crossgrasp.models.critic_stages`) and keeps its embeddings, and
the actor loss scores Q(s, a ~ pi) from them, detached, instead of encoding s again (the same losses and gradients
as SACLoss's own `actor_loss`; `reuse_critic_embeddings=False` is that path, kept as the reference).
`SharedEncoderSACLoss` (`sac.ibs_encoder: shared`) goes further and changes the architecture: one IBS encoder, the
actor's, serves the actor and both critics, trained by the critic loss only.

Example:
    >>> # loss = ImmediateReachSACLoss(actor, make_critic(hand, cfg, reach_head=True), gamma=0.99, step_penalty=-3.0,
    >>> #                              num_qvalue_nets=2, target_entropy=target_entropy(hand, cfg))
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictParams
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import SACLoss
from torchrl.objectives.sac import compute_rsample_log_prob
from torchrl.objectives.utils import distance_loss

from crossgrasp import keys

__all__ = ["ImmediateReachSACLoss", "SharedEncoderSACLoss"]

_EMBEDDINGS = (keys.IBS_LOCAL, keys.IBS_GLOBAL)


class ImmediateReachSACLoss(SACLoss):
    """`SACLoss` (v2, no value network) whose critic target leaves the reaching reward out of the bootstrap.

    Args:
        actor_network, qvalue_network: as for `SACLoss`; the critic must write `keys.REACH_VALUE` beside
            `state_action_value` (`make_critic(reach_head=True)`).
        gamma: the discount.
        step_penalty: the env's per-step grasp reward (`EnvConfig.step_penalty`): `r - step_penalty` is a
            non-terminal step's reaching reward.
        reuse_critic_embeddings: when the critic is a transformer critic with its own IBS encoder
            (`crossgrasp.models.critic_stages`), `forward` encodes s once per critic: the critic loss keeps the
            embeddings (`keys.CRITIC_IBS_EMBEDDINGS`, detached, in its copy of the batch) and the actor loss reads
            them. The same losses and gradients as False (SACLoss's own actor loss, which encodes s again with the
            detached critics); the critics then run one after the other, as with ``deactivate_vmap=True``.
        **kwargs: the rest of `SACLoss`'s arguments.

    `last_reach_loss` holds the reaching head's loss of the last call (it is part of `loss_qvalue`).
    """

    def __init__(
        self, actor_network, qvalue_network, *, gamma: float, step_penalty: float, reuse_critic_embeddings: bool = True,
        **kwargs,
    ) -> None:  # fmt: skip
        from crossgrasp.models import critic_stages

        if keys.REACH_VALUE not in qvalue_network.out_keys:
            raise ValueError(
                f"ImmediateReachSACLoss needs a critic that writes {keys.REACH_VALUE!r} (make_critic(..., "
                f"reach_head=True)); this one writes {qvalue_network.out_keys}"
            )
        super().__init__(actor_network, qvalue_network, **kwargs)
        self.gamma, self.step_penalty = float(gamma), float(step_penalty)
        self.last_reach_loss = torch.zeros(())
        # outside the module tree (like SACLoss's own networks): the stages hold the critic's modules, no copies
        self.__dict__["_critic_stages"] = critic_stages(qvalue_network) if reuse_critic_embeddings else None
        self.__dict__["_in_forward"] = False

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """SACLoss's forward on a shallow copy of the batch (what the losses keep for each other stays in the copy);
        the priority (`td_error`) is written back to `tensordict` as SACLoss does."""
        td = tensordict.copy()
        self._prepare(td)
        self.__dict__["_in_forward"] = True
        try:
            out = super().forward(td)
        finally:
            self.__dict__["_in_forward"] = False
        tensordict.set(self.tensor_keys.priority, td.get(self.tensor_keys.priority))
        return out

    def _prepare(self, tensordict: TensorDictBase) -> None:
        """What `forward` adds to its copy of the batch before the losses (nothing here)."""

    def _prepare_next(self, nxt: TensorDictBase, *, for_critics: bool) -> None:
        """What the TD target adds to the next observations, before the actor (`for_critics` False) and before the
        target critics (True) read them (nothing here)."""

    def _compute_target_v2(self, tensordict: TensorDictBase) -> torch.Tensor:
        with torch.no_grad():
            nxt = tensordict.get("next").copy()
            self._prepare_next(nxt, for_critics=False)
            with (
                set_exploration_type(ExplorationType.RANDOM),
                self.actor_network_params.to_module(self.actor_network, preserve_module_state=False),
            ):
                action, log_prob = compute_rsample_log_prob(self.actor_network.get_dist(nxt))  # as SACLoss scores
            nxt.set(self.tensor_keys.action, action)
            self._prepare_next(nxt, for_critics=True)
            q = self._vmap_qnetworkN0(
                nxt.select(*self.qvalue_network.in_keys, strict=False), self.target_qvalue_network_params
            )
            grasp = (q.get(self.tensor_keys.state_action_value) - q.get(keys.REACH_VALUE)).squeeze(-1)
            value = (grasp - self._alpha * log_prob).min(0)[0]
            reward = tensordict.get(("next", self.tensor_keys.reward)).squeeze(-1)
            terminated = tensordict.get(("next", self.tensor_keys.terminated)).squeeze(-1)
            return reward + self.gamma * (~terminated).to(reward.dtype) * value

    def _critics(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The twin critics on the batch, stacked (num_qvalue_nets, B); inside `forward` with the critic stages, the
        critics' IBS embeddings of s are kept (detached) in `tensordict` for the actor loss."""
        if self._critic_stages is None:
            return self._vmap_qnetworkN0(
                tensordict.select(*self.qvalue_network.in_keys, strict=False), self.qvalue_network_params
            )
        encoder, rest = self._critic_stages
        outs = []
        for params in self.qvalue_network_params.unbind(0):
            td = tensordict.select(*self.qvalue_network.in_keys, strict=False)
            with params.to_module(self.qvalue_network, preserve_module_state=False):
                rest(encoder(td))
            outs.append(td.select(*rest.out_keys, *_EMBEDDINGS))
        out = torch.stack(outs)
        if self._in_forward:
            kept = (
                out.select(*_EMBEDDINGS).detach().apply(lambda x: x.transpose(0, 1), batch_size=tensordict.batch_size)
            )
            tensordict.set(keys.CRITIC_IBS_EMBEDDINGS, kept)  # (B, num_qvalue_nets, ...)
        return out

    def qvalue_v2_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        weights = self._maybe_get_priority_weight(tensordict)
        target = self._compute_target_v2(tensordict)
        out = self._critics(tensordict)
        pred = out.get(self.tensor_keys.state_action_value).squeeze(-1)
        loss = distance_loss(pred, target.expand_as(pred), loss_function=self.loss_function).sum(0)
        reward = tensordict.get(("next", self.tensor_keys.reward)).squeeze(-1)
        going_on = ~tensordict.get(("next", self.tensor_keys.terminated)).squeeze(-1)
        reach = out.get(keys.REACH_VALUE).squeeze(-1)
        reach_target = (reward - self.step_penalty).expand_as(reach)
        reach_err = distance_loss(reach, reach_target, loss_function=self.loss_function).sum(0)
        reach_loss = reach_err * going_on.to(reach_err.dtype)
        self.last_reach_loss = self._reduce_loss(reach_loss.detach(), tensordict=tensordict, weights=weights)
        loss = self._reduce_loss(loss + reach_loss, tensordict=tensordict, weights=weights)
        return loss, {"td_error": (pred - target).abs().detach().max(0)[0]}

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """SACLoss's actor loss; inside `forward`, Q(s, a ~ pi) starts from the critics' kept IBS embeddings."""
        kept = tensordict.get(keys.CRITIC_IBS_EMBEDDINGS, None) if self._in_forward else None
        if kept is None:
            return super().actor_loss(tensordict)
        weights = self._maybe_get_priority_weight(tensordict)
        with (
            set_exploration_type(ExplorationType.RANDOM),
            self.actor_network_params.to_module(self.actor_network, preserve_module_state=False),
        ):
            a_reparm, log_prob = compute_rsample_log_prob(self.actor_network.get_dist(tensordict))
        _, rest = self._critic_stages
        values = []
        for i, params in enumerate(self._cached_detached_qvalue_params.unbind(0)):
            td = TensorDict(
                {keys.S_KEY: tensordict.get(keys.S_KEY), self.tensor_keys.action: a_reparm,
                 **{k: kept.get(k)[:, i] for k in _EMBEDDINGS}},
                batch_size=tensordict.batch_size,
            )  # fmt: skip
            with params.to_module(self.qvalue_network, preserve_module_state=False):
                values.append(rest(td).get(self.tensor_keys.state_action_value))
        min_q_logprob = torch.stack(values).min(0)[0].squeeze(-1)
        loss_actor = self._reduce_loss(self._alpha * log_prob - min_q_logprob, tensordict=tensordict, weights=weights)
        return loss_actor, {"log_prob": log_prob.detach()}


class SharedEncoderSACLoss(ImmediateReachSACLoss):
    """`ImmediateReachSACLoss` with ONE IBS encoder for the actor and both critics (`sac.ibs_encoder: shared`).

    Not the paper's layout (each of its networks has its own PointNets); the SAC-AE / DrQ one (Yarats et al. 2019,
    2021): `encoder_network` (`crossgrasp.models.actor_stages`: the actor's own IBS encoder, writing
    `keys.IBS_LOCAL`, `keys.IBS_GLOBAL`) encodes s once per update with gradients, for the critic loss of both
    critics (`make_critic(ibs_encoder="shared")` reads the embeddings), and the actor loss reads the same embeddings
    detached: SAC's actor gradient never reaches the encoder, which the critic loss trains (and, through the whole
    actor, a cloning loss when one is on). The next observations are encoded twice without gradients: by the encoder
    for the actor's next action, and by its target copy (`target_encoder_network_params`, moved by the same
    `SoftUpdate` as the target critics) for the target critics. Three passes of the point encoder per update, one of
    them with a backward, against eight (three with a backward) for separate encoders.

    With `sac.ibs_encoder: trunk` the shared stage is the actor's whole trunk (`actor_stages(actor, "trunk")`: the IBS
    encoder, the token MLPs and the transformer, writing `keys.TRUNK_TOKENS`) and the critics are `TokenCritic` heads
    over its tokens with the action, with no target trunk (`target_encoder` False): two trunk passes per update (one
    with a backward) instead of eight transformer and point-encoder passes; the actor loss trains only the actor's
    heads.

    Args:
        actor_network: the actor over the embeddings (`actor_stages`' second value; its network is the acting
            actor's, so the policy file is unchanged).
        qvalue_network: `make_critic(..., reach_head=True, ibs_encoder="shared")`.
        encoder_network: the actor's shared stage as a TensorDictModule (`actor_stages`' first value): its IBS
            encoder, or its trunk.
        target_encoder: keep a target copy of the shared stage for the target critics (moved by the `SoftUpdate`);
            False: the target critics read the stage's own embeddings of s', computed once, without gradients, for
            the actor's next action too (DrQ-v2's layout, Yarats et al. 2021; one pass fewer per update).
        gamma, step_penalty, **kwargs: as for `ImmediateReachSACLoss`.

    Example:
        >>> # encoder, head = actor_stages(actor)
        >>> # loss = SharedEncoderSACLoss(head, make_critic(hand, cfg, reach_head=True, ibs_encoder="shared"),
        >>> #                             encoder_network=encoder, gamma=0.99, step_penalty=-3.0, num_qvalue_nets=2)
    """

    encoder_network: TensorDictModule
    encoder_network_params: TensorDictParams
    target_encoder_network_params: TensorDictParams

    def __init__(
        self, actor_network, qvalue_network, *, encoder_network, gamma: float, step_penalty: float,
        target_encoder: bool = True, **kwargs,
    ) -> None:  # fmt: skip
        shared = list(encoder_network.out_keys)
        if shared not in ([*_EMBEDDINGS], [keys.TRUNK_TOKENS]):
            raise ValueError(
                f"the encoder must write {list(_EMBEDDINGS)} (actor_stages(actor, 'shared')) or "
                f"{[keys.TRUNK_TOKENS]} (actor_stages(actor, 'trunk')), this one writes {shared}"
            )
        for what, module in (("critic", qvalue_network), ("actor", actor_network)):
            if not set(shared) <= set(module.in_keys):
                raise ValueError(
                    f"SharedEncoderSACLoss needs an {what} that reads {shared}, what its encoder writes (make_critic(..., "
                    f"ibs_encoder='shared' or 'trunk'), actor_stages(actor, the same)); this one reads {module.in_keys}"
                )
        super().__init__(
            actor_network, qvalue_network, gamma=gamma, step_penalty=step_penalty, reuse_critic_embeddings=False,
            **kwargs,
        )  # fmt: skip
        self.__dict__["_shared_keys"] = tuple(shared)
        self.__dict__["_target_encoder"] = bool(target_encoder)
        self.convert_to_functional(encoder_network, "encoder_network", create_target_params=target_encoder)

    def _encode(self, tensordict: TensorDictBase, params: TensorDictBase) -> None:
        with params.to_module(self.encoder_network, preserve_module_state=False):
            self.encoder_network(tensordict)

    def _prepare(self, tensordict: TensorDictBase) -> None:
        """The embeddings of s, with gradients: the critic loss trains the encoder through them."""
        self._encode(tensordict, self.encoder_network_params)

    def _prepare_next(self, nxt: TensorDictBase, *, for_critics: bool) -> None:
        """The embeddings of s': the encoder's for the actor, its target copy's for the target critics (without a
        target encoder, the actor's are kept for them)."""
        if not for_critics:
            self._encode(nxt, self.encoder_network_params)
        elif self._target_encoder:
            self._encode(nxt, self.target_encoder_network_params)

    def qvalue_v2_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        if self._shared_keys[0] not in tensordict:  # called alone (the critic warm-up): encode a copy's s
            tensordict = tensordict.copy()
            self._prepare(tensordict)
        return super().qvalue_v2_loss(tensordict)

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """SACLoss's actor loss on the embeddings of s, detached: the actor and the critics that score it read them,
        and SAC's actor gradient stops before the encoder."""
        td = tensordict.copy()
        if self._shared_keys[0] not in td:
            with torch.no_grad():
                self._prepare(td)
        for k in self._shared_keys:
            td.set(k, td.get(k).detach())
        return super().actor_loss(td)

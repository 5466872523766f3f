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

Example:
    >>> # loss = ImmediateReachSACLoss(actor, make_critic(hand, cfg, reach_head=True), gamma=0.99, step_penalty=-3.0,
    >>> #                              num_qvalue_nets=2, target_entropy=target_entropy(hand, cfg))
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import SACLoss
from torchrl.objectives.sac import compute_rsample_log_prob
from torchrl.objectives.utils import distance_loss

from crossgrasp import keys

__all__ = ["ImmediateReachSACLoss"]


class ImmediateReachSACLoss(SACLoss):
    """`SACLoss` (v2, no value network) whose critic target leaves the reaching reward out of the bootstrap.

    Args:
        actor_network, qvalue_network: as for `SACLoss`; the critic must write `keys.REACH_VALUE` beside
            `state_action_value` (`make_critic(reach_head=True)`).
        gamma: the discount.
        step_penalty: the env's per-step grasp reward (`EnvConfig.step_penalty`): `r - step_penalty` is a
            non-terminal step's reaching reward.
        **kwargs: the rest of `SACLoss`'s arguments.

    `last_reach_loss` holds the reaching head's loss of the last call (it is part of `loss_qvalue`).
    """

    def __init__(self, actor_network, qvalue_network, *, gamma: float, step_penalty: float, **kwargs) -> None:
        if keys.REACH_VALUE not in qvalue_network.out_keys:
            raise ValueError(
                f"ImmediateReachSACLoss needs a critic that writes {keys.REACH_VALUE!r} (make_critic(..., "
                f"reach_head=True)); this one writes {qvalue_network.out_keys}"
            )
        super().__init__(actor_network, qvalue_network, **kwargs)
        self.gamma, self.step_penalty = float(gamma), float(step_penalty)
        self.last_reach_loss = torch.zeros(())

    def _compute_target_v2(self, tensordict: TensorDictBase) -> torch.Tensor:
        with torch.no_grad():
            nxt = tensordict.get("next").copy()
            with (
                set_exploration_type(ExplorationType.RANDOM),
                self.actor_network_params.to_module(self.actor_network, preserve_module_state=False),
            ):
                action, log_prob = compute_rsample_log_prob(self.actor_network.get_dist(nxt))  # as SACLoss scores
            nxt.set(self.tensor_keys.action, action)
            q = self._vmap_qnetworkN0(
                nxt.select(*self.qvalue_network.in_keys, strict=False), self.target_qvalue_network_params
            )
            grasp = (q.get(self.tensor_keys.state_action_value) - q.get(keys.REACH_VALUE)).squeeze(-1)
            value = (grasp - self._alpha * log_prob).min(0)[0]
            reward = tensordict.get(("next", self.tensor_keys.reward)).squeeze(-1)
            terminated = tensordict.get(("next", self.tensor_keys.terminated)).squeeze(-1)
            return reward + self.gamma * (~terminated).to(reward.dtype) * value

    def qvalue_v2_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        weights = self._maybe_get_priority_weight(tensordict)
        target = self._compute_target_v2(tensordict)
        out = self._vmap_qnetworkN0(
            tensordict.select(*self.qvalue_network.in_keys, strict=False), self.qvalue_network_params
        )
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

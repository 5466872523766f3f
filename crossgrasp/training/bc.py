"""Behaviour cloning as a TorchRL `LossModule`: the actor's deterministic action against a batch's actions.

`BCLoss(actor, action_scale)(batch)` returns ``loss_bc``: the squared error in units of the action bounds, the mean over
the motion coordinates plus `stop_weight` x the stop's, in which the transitions that stop and those that go on weigh
half each. A demonstration stops once, at its last step (~1 transition in 150), so a plain mean never learns to stop;
the cloning batches also draw a share of stop steps (`DemoSeededReplay.sample_demos`).

With `scale_weight` > 0 it adds `scale_weight` x the negative log-likelihood of the batch's actions under the policy's
TanhNormal with its location held fixed, which fits the policy's spread (`scale`) to the clone's own error per state
and coordinate. Without it the clone keeps the untrained spread (pre-tanh scale ~1, nearly uniform over the action
box), and exploratory episodes hardly reach the object.

Example:
    >>> # loss = BCLoss(actor, action_bounds(spec, model_config), stop_weight=1.0)
    >>> # loss(replay.sample_demos(64))["loss_bc"].backward()
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import LossModule

__all__ = ["BCLoss"]


class BCLoss(LossModule):
    """Cloning loss of a `ProbabilisticActor` that writes ``action`` (and ``loc`` / ``scale``).

    Args:
        actor: the policy; its parameters are the ones trained (not a functional copy).
        action_scale: (A,) the action bounds (errors are measured in units of them).
        stop_weight: the stop's term beside the mean over the motion coordinates.
        scale_weight: > 0 also fits the spread (maximum likelihood with the location fixed).
        balance_parts: the motion term is the mean of three means, over the key point displacements, dp and dr,
            instead of one mean over all 6K + 6 motion coordinates, in which dp and dr (6 of them) weigh 6 / (6K + 6)
            although reaching depends on them alone.
    """

    def __init__(
        self, actor, action_scale: torch.Tensor, *, stop_weight: float = 1.0, scale_weight: float = 0.0,
        balance_parts: bool = False,
    ) -> None:  # fmt: skip
        super().__init__()
        self.actor = actor
        self.register_buffer("action_scale", torch.as_tensor(action_scale))
        self.stop_weight, self.scale_weight = float(stop_weight), float(scale_weight)
        self.balance_parts = bool(balance_parts)
        n_kp = len(self.action_scale) - 7
        if self.balance_parts and (n_kp <= 0 or n_kp % 6):
            raise ValueError(f"balance_parts needs a 6K + 7 policy action, got {len(self.action_scale)} bounds")
        self.in_keys = [*actor.in_keys, "action"]
        self.out_keys = ["loss_bc"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        target = tensordict.get("action")
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            out = self.actor(tensordict.exclude("action", "loc", "scale", "sample_log_prob"))
        err = ((out.get("action") - target) / self.action_scale) ** 2
        positive, stop_err = target[..., -1] > 0, err[..., -1]
        if bool(positive.any()) and not bool(positive.all()):  # the stop: each class (stop / go on) weighs half
            stop_term = 0.5 * (stop_err[positive].mean() + stop_err[~positive].mean())
        else:
            stop_term = stop_err.mean()
        if self.balance_parts:
            n_kp = err.shape[-1] - 7
            motion = (err[..., :n_kp].mean() + err[..., n_kp : n_kp + 3].mean() + err[..., n_kp + 3 : -1].mean()) / 3
        else:
            motion = err[..., :-1].mean()
        loss = motion + self.stop_weight * stop_term
        if self.scale_weight > 0:
            # the target's pre-tanh value (bounds symmetric: a = high tanh(x)), off the saturated ends
            x = torch.atanh((target / self.action_scale).clamp(-0.999, 0.999))
            scale = out.get("scale")
            nll = scale.log() + (x - out.get("loc").detach()) ** 2 / (2 * scale**2)
            loss = loss + self.scale_weight * nll.mean()
        return TensorDict({"loss_bc": loss}, [])

"""Policy and critic networks (paper section 3) and their TorchRL factories.

- `pointnet`: the IBS PointNets (local per hand component + global), K-independent.
- `policy`: `CrossHandPolicy`, the transformer policy over key point and IBS tokens.
- `critic`: `CrossHandCritic`, Q(s, a) on the same kind of encoder.
- `variants`: the ablations "concat" (UNI+IBS) and "single" (joint-space, one hand).
- `config`: `ModelConfig`, every size of the networks and the bounds of their action.
- `factory`: `make_actor` (`ProbabilisticActor` + `TanhNormal`), `make_critic` (`ValueOperator`).

Example:
    >>> from crossgrasp.models import ModelConfig, make_actor
    >>> shadow = make_actor("shadow", ModelConfig(d_model=32, point_widths=(16, 32), ff_dim=64))
    >>> allegro = make_actor("allegro", ModelConfig(d_model=32, point_widths=(16, 32), ff_dim=64))
    >>> allegro.load_state_dict(shadow.state_dict())  # one set of weights for both hands
    <All keys matched successfully>
"""

from __future__ import annotations

from crossgrasp.models.config import VARIANTS, ModelConfig
from crossgrasp.models.critic import CrossHandCritic, EmbeddingCritic, TokenCritic
from crossgrasp.models.factory import (
    IBS_ENCODERS,
    ReachSplitCritic,
    actor_stages,
    critic_stages,
    joint_bounds,
    make_actor,
    make_critic,
    make_critic_network,
    make_policy_network,
    policy_bounds,
    target_entropy,
)
from crossgrasp.models.pointnet import IBSEncoder, PointMLP, split_ibs
from crossgrasp.models.policy import CrossHandPolicy, TokenEmbedder, TransformerEncoder
from crossgrasp.models.variants import ConcatCritic, ConcatPolicy, SingleCritic, SinglePolicy

__all__ = [
    "IBS_ENCODERS",
    "VARIANTS",
    "ConcatCritic",
    "ConcatPolicy",
    "CrossHandCritic",
    "CrossHandPolicy",
    "EmbeddingCritic",
    "IBSEncoder",
    "ModelConfig",
    "PointMLP",
    "ReachSplitCritic",
    "SingleCritic",
    "SinglePolicy",
    "TokenCritic",
    "TokenEmbedder",
    "TransformerEncoder",
    "actor_stages",
    "critic_stages",
    "joint_bounds",
    "make_actor",
    "make_critic",
    "make_critic_network",
    "make_policy_network",
    "policy_bounds",
    "split_ibs",
    "target_entropy",
]

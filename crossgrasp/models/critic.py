"""The cross-hand critic Q(s, a): the policy's token encoder (its own weights) with the action folded in.

Each finger's 6 action numbers join that finger's key point input (9 + 6 -> its token); dp, dr and stop (7) become an
extra action token. Actions are divided by their bounds (`ModelConfig.max_keypoint`, `max_translation`,
`max_rotation`; the stop value is already in [-1, 1]) so the network sees O(1) inputs. After the transformer, a
per-token MLP, a max- and a mean-pool over the tokens and an MLP give the scalar Q. No parameter shape depends on K.
SACLoss makes the twin critics (`num_qvalue_nets=2`) from one such module.

Example:
    >>> import torch
    >>> from crossgrasp.models.config import ModelConfig
    >>> q = CrossHandCritic(ModelConfig(d_model=32, point_widths=(16, 32), ff_dim=64))
    >>> q(torch.zeros(4, 36), torch.zeros(4, 64, 13), torch.zeros(4, 37)).shape
    torch.Size([4, 1])
"""

from __future__ import annotations

import torch
from torch import nn

from crossgrasp.layout import ActionLayout
from crossgrasp.models.config import ModelConfig
from crossgrasp.models.pointnet import infer_num_fingers
from crossgrasp.models.policy import TokenEmbedder, TransformerEncoder, _default_config, ibs_embeddings, mlp

__all__ = ["CrossHandCritic", "EmbeddingCritic", "TokenCritic", "check_action", "normalise_action"]


def check_action(action: torch.Tensor, expected: int, what: str) -> None:
    """Raise a ValueError unless action is (..., expected)."""
    if action.shape[-1] != expected:
        raise ValueError(f"action must be (..., {expected}) ({what}), got shape {tuple(action.shape)}")


def normalise_action(action: torch.Tensor, num_fingers: int, config: ModelConfig) -> torch.Tensor:
    """(B, 6K + 7) policy actions divided by their bounds (all entries then lie in [-1, 1])."""
    s, c = ActionLayout.policy_slices(num_fingers), config
    return torch.cat(
        [action[:, s.keypoints] / c.max_keypoint, action[:, s.dp] / c.max_translation,
         action[:, s.dr] / c.max_rotation, action[:, s.stop]],
        dim=-1,
    )  # fmt: skip


class CrossHandCritic(nn.Module):
    """Q(s_key, ibs, action) -> (..., 1) for any hand with 1 <= K <= `config.max_fingers`.

    Args:
        config: sizes (`ModelConfig`), the same fields as the policy's.

    Inputs: s_key (..., 6(K+1)), ibs (..., n, F), action (..., 6K + 7) in the policy's order and units.
    `outputs` > 1 gives that many values (..., outputs) from the last layer (the split critic of `make_critic`).
    `forward` is `from_embeddings(s_key, *encode(s_key, ibs), action)`: the IBS encoder does not see the action, so
    its embeddings of s serve Q(s, a) and Q(s, a ~ pi) alike (`crossgrasp.training.loss.ImmediateReachSACLoss`).

    Example:
        >>> from crossgrasp.models.config import ModelConfig
        >>> q = CrossHandCritic(ModelConfig(d_model=32, point_widths=(16, 32), ff_dim=64, num_layers=1))
        >>> q(torch.zeros(30), torch.zeros(64, 12), torch.zeros(31)).shape
        torch.Size([1])
    """

    def __init__(self, config: ModelConfig | None = None, outputs: int = 1, *, ibs_encoder: bool = True) -> None:
        super().__init__()
        cfg = self.config = _default_config(config)
        d, h = cfg.d_model, cfg.head_hidden
        self.outputs = outputs
        self.embed = TokenEmbedder(cfg, finger_extra=6, action_dim=7, ibs_encoder=ibs_encoder)
        self.encoder = TransformerEncoder(d, num_layers=cfg.num_layers, num_heads=cfg.num_heads, ff_dim=cfg.ff_dim)
        self.token_mlp = nn.Sequential(nn.Linear(d, h), nn.ReLU())
        self.head = mlp(2 * h, (h,), outputs)

    def forward(self, s_key: torch.Tensor, ibs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.from_embeddings(s_key, *self.encode(s_key, ibs), action)

    def encode(self, s_key: torch.Tensor, ibs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The critic's IBS encoder alone: s_key (..., 6(K+1)), ibs (..., n, F) -> local (..., K+1, d), global
        (..., d). It does not see the action: Q(s, a) and Q(s, a') share it (`ImmediateReachSACLoss`)."""
        return ibs_embeddings(self.embed.ibs, s_key, ibs, self.config.max_fingers)

    def from_embeddings(
        self, s_key: torch.Tensor, local: torch.Tensor, glob: torch.Tensor, action: torch.Tensor
    ) -> torch.Tensor:
        """Everything after the IBS encoder: s_key (..., 6(K+1)), `encode`'s embeddings, action (..., 6K + 7) ->
        (..., outputs)."""
        K = infer_num_fingers(s_key, self.config.max_fingers)
        check_action(action, 6 * K + 7, f"6K + 7 for K = {K}: finger displacements, dp, dr, stop")
        batch = s_key.shape[:-1]
        s_key, local, glob = (
            s_key.reshape(-1, s_key.shape[-1]),
            local.reshape(-1, *local.shape[-2:]),
            glob.reshape(-1, glob.shape[-1]),
        )
        a = normalise_action(action.reshape(-1, action.shape[-1]), K, self.config)
        B = s_key.shape[0]
        tokens, _ = self.embed.tokens(
            s_key, local, glob, finger_extra=a[:, : 6 * K].reshape(B, K, 6), action=a[:, 6 * K :]
        )
        h = self.token_mlp(self.encoder(tokens))
        q = self.head(torch.cat([h.amax(dim=1), h.mean(dim=1)], dim=-1))
        return q.reshape(*batch, self.outputs)


class EmbeddingCritic(CrossHandCritic):
    """`CrossHandCritic` without an IBS encoder of its own: it reads the IBS embeddings of the actor's encoder.

    The shared-encoder layout (`SACSettings.ibs_encoder: shared`, `crossgrasp.training.loss.SharedEncoderSACLoss`):
    one `IBSEncoder` (the actor's) encodes each observation once per SAC update, the critic loss trains it, and the
    actor reads its embeddings detached. Inputs: s_key (..., 6(K+1)), local (..., K+1, d), global (..., d) (the
    outputs of `CrossHandPolicy.encode`), action (..., 6K + 7).

    Example:
        >>> from crossgrasp.models.config import ModelConfig
        >>> q = EmbeddingCritic(ModelConfig(d_model=32, point_widths=(16, 32), ff_dim=64, num_layers=1))
        >>> q(torch.zeros(4, 30), torch.zeros(4, 5, 32), torch.zeros(4, 32), torch.zeros(4, 31)).shape
        torch.Size([4, 1])
    """

    def __init__(self, config: ModelConfig | None = None, outputs: int = 1) -> None:
        super().__init__(config, outputs, ibs_encoder=False)

    def forward(
        self, s_key: torch.Tensor, local: torch.Tensor, glob: torch.Tensor, action: torch.Tensor
    ) -> torch.Tensor:
        return self.from_embeddings(s_key, local, glob, action)

    def encode(self, s_key: torch.Tensor, ibs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        raise RuntimeError("an EmbeddingCritic has no IBS encoder: it reads the actor's (CrossHandPolicy.encode)")


class TokenCritic(nn.Module):
    """Q from the actor's trunk: the tokens after its transformer (`trunk_tokens`) and the action.

    The shared-trunk layout (`SACSettings.ibs_encoder: trunk`; not the paper's, whose critics are transformers of their
    own): the action enters after the trunk, so one trunk pass per observation serves the actor and both critics.
    Per token, an MLP over [the token, its finger's 6 action numbers (zeros for the IBS tokens), dp, dr, stop] (all
    divided by their bounds), then a max- and a mean-pool over the tokens and an MLP give Q. No parameter shape
    depends on K. Inputs: s_key (..., 6(K+1)) (for K), tokens (..., 2K + 2, d), action (..., 6K + 7).

    Example:
        >>> from crossgrasp.models.config import ModelConfig
        >>> q = TokenCritic(ModelConfig(d_model=32, point_widths=(16, 32), ff_dim=64))
        >>> q(torch.zeros(4, 30), torch.zeros(4, 10, 32), torch.zeros(4, 31)).shape
        torch.Size([4, 1])
    """

    def __init__(self, config: ModelConfig | None = None, outputs: int = 1) -> None:
        super().__init__()
        cfg = self.config = _default_config(config)
        d, h = cfg.d_model, cfg.head_hidden
        self.outputs = outputs
        self.token_mlp = mlp(d + 6 + 7, (h,), h)
        self.head = mlp(2 * h, (h,), outputs)

    def forward(self, s_key: torch.Tensor, tokens: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        K = infer_num_fingers(s_key, self.config.max_fingers)
        check_action(action, 6 * K + 7, f"6K + 7 for K = {K}: finger displacements, dp, dr, stop")
        batch = s_key.shape[:-1]
        tokens = tokens.reshape(-1, *tokens.shape[-2:])
        B, T, _ = tokens.shape
        if T != 2 * K + 2:
            raise ValueError(f"tokens must be (..., 2K + 2 = {2 * K + 2}, d) for K = {K}, got {tuple(tokens.shape)}")
        a = normalise_action(action.reshape(-1, action.shape[-1]), K, self.config)
        per_token = torch.zeros(B, T, 6, dtype=a.dtype, device=a.device)
        per_token[:, :K] = a[:, : 6 * K].reshape(B, K, 6)  # the finger key point tokens come first
        x = torch.cat([tokens, per_token, a[:, None, 6 * K :].expand(B, T, 7)], dim=-1)
        h = torch.relu(self.token_mlp(x))
        q = self.head(torch.cat([h.amax(dim=1), h.mean(dim=1)], dim=-1))
        return q.reshape(*batch, self.outputs)

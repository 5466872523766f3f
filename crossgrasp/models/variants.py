"""The ablation networks of the paper's Table 1 (select them with `ModelConfig(variant=...)`).

- "concat" (UNI+IBS): the transformer policy's token embeddings, padded to `max_fingers` fingers (zeros for the
  missing ones) and concatenated, then an MLP instead of the transformer. Still one set of weights for every hand:
  the MLP always sees 2 `max_fingers` + 2 tokens and writes 6 `max_fingers` + 7 outputs, of which a K-finger hand
  uses its fingers' and the last 7.
- "single": an end-to-end joint-space policy for ONE hand with C joints: qpos, the hand rotation r (from s_key: dp
  and dr are world-frame, so the policy must know the hand's orientation, as the cross-hand one does) and a global
  PointNet of the IBS -> GraspEnv's action [dp, dr, dq (C), stop] (C + 7). Not transferable.
- UNI+OCM / UNI+GCM need no network of their own: `grasp_transforms(representation="object_contact" |
  "gripper_contact")` writes the contact maps under `ibs` with the IBS's columns, and the "transformer" network reads
  them unchanged.

Example:
    >>> import torch
    >>> from crossgrasp.models.config import ModelConfig
    >>> cfg = ModelConfig(variant="concat", d_model=16, point_widths=(16, 16), concat_hidden=(64,))
    >>> ConcatPolicy(cfg)(torch.zeros(2, 30), torch.zeros(2, 64, 12))[0].shape
    torch.Size([2, 31])
"""

from __future__ import annotations

import torch
from torch import nn

from crossgrasp.models.config import ModelConfig
from crossgrasp.models.critic import check_action, normalise_action
from crossgrasp.models.pointnet import PointMLP, infer_num_fingers
from crossgrasp.models.policy import TokenEmbedder, _default_config, flatten_batch, mlp, pre_tanh_scale

__all__ = ["ConcatCritic", "ConcatPolicy", "SingleCritic", "SinglePolicy"]


def _padded(tokens: torch.Tensor, K: int, Kmax: int) -> torch.Tensor:
    """(B, 2K + 2 [+ 1], d) tokens -> (B, (2 Kmax + 2 [+ 1]) d), missing fingers and their groups zero."""
    B, _, d = tokens.shape
    pad = tokens.new_zeros(B, Kmax - K, d)
    parts = [tokens[:, :K], pad, tokens[:, K : 2 * K + 1], pad, tokens[:, 2 * K + 1 :]]
    return torch.cat(parts, dim=1).reshape(B, -1)


class ConcatPolicy(nn.Module):
    """UNI+IBS: concatenated token embeddings -> MLP -> pre-tanh (loc, scale) of the 6K + 7 actions.

    Args:
        config: sizes; `concat_hidden` sets the MLP, `max_fingers` the padding.

    Example:
        >>> from crossgrasp.models.config import ModelConfig
        >>> net = ConcatPolicy(ModelConfig(d_model=16, point_widths=(16, 16), concat_hidden=(64,)))
        >>> net(torch.zeros(36), torch.zeros(64, 13))[1].shape
        torch.Size([37])
    """

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        cfg = self.config = _default_config(config)
        Kmax = cfg.max_fingers
        self.embed = TokenEmbedder(cfg)
        self.net = mlp((2 * Kmax + 2) * cfg.d_model, cfg.concat_hidden, 2 * (6 * Kmax + 7), out_gain=0.1)

    def forward(self, s_key: torch.Tensor, ibs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        batch, s_key, ibs = flatten_batch(s_key, ibs)
        tokens, K = self.embed(s_key, ibs)
        Kmax = self.config.max_fingers
        out = self.net(_padded(tokens, K, Kmax)).reshape(-1, 2, 6 * Kmax + 7)
        out = torch.cat([out[..., : 6 * K], out[..., 6 * Kmax :]], dim=-1)
        scale = pre_tanh_scale(out[:, 1], self.config.init_scale, self.config.min_scale)
        return out[:, 0].reshape(*batch, -1), scale.reshape(*batch, -1)


class ConcatCritic(nn.Module):
    """UNI+IBS critic: the action enters the finger tokens and an action token, as in `CrossHandCritic`; the
    concatenated tokens -> MLP -> Q (..., 1).

    Example:
        >>> from crossgrasp.models.config import ModelConfig
        >>> q = ConcatCritic(ModelConfig(d_model=16, point_widths=(16, 16), concat_hidden=(64,)))
        >>> q(torch.zeros(3, 30), torch.zeros(3, 64, 12), torch.zeros(3, 31)).shape
        torch.Size([3, 1])
    """

    def __init__(self, config: ModelConfig | None = None, outputs: int = 1) -> None:
        super().__init__()
        cfg = self.config = _default_config(config)
        self.outputs = outputs
        self.embed = TokenEmbedder(cfg, finger_extra=6, action_dim=7)
        self.net = mlp((2 * cfg.max_fingers + 3) * cfg.d_model, cfg.concat_hidden, outputs)

    def forward(self, s_key: torch.Tensor, ibs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        K = infer_num_fingers(s_key, self.config.max_fingers)
        check_action(action, 6 * K + 7, f"6K + 7 for K = {K}")
        batch, s_key, ibs = flatten_batch(s_key, ibs)
        a = normalise_action(action.reshape(-1, action.shape[-1]), K, self.config)
        B = s_key.shape[0]
        tokens, _ = self.embed(s_key, ibs, finger_extra=a[:, : 6 * K].reshape(B, K, 6), action=a[:, 6 * K :])
        return self.net(_padded(tokens, K, self.config.max_fingers)).reshape(*batch, self.outputs)


class _SingleEncoder(nn.Module):
    """qpos (C), r (3) and a global PointNet (max-pool) of the IBS -> one feature vector."""

    def __init__(self, dof: int, cfg: ModelConfig) -> None:
        super().__init__()
        if dof < 1:
            raise ValueError(f"the single-hand policy needs a hand with >= 1 joint, got dof = {dof}")
        self.dof, self.cfg = dof, cfg
        self.points = PointMLP(
            cfg.point_widths, unit_vectors=cfg.unit_vectors, max_fingers=cfg.max_fingers, length_scale=cfg.length_scale
        )
        self.out_dim = self.points.out_dim + dof + 3

    def forward(self, qpos: torch.Tensor, s_key: torch.Tensor, ibs: torch.Tensor) -> torch.Tensor:
        cfg = self.cfg
        if qpos.shape[-1] != self.dof:
            raise ValueError(f"qpos must be (B, C = {self.dof}) for this single-hand model, got {tuple(qpos.shape)}")
        K = infer_num_fingers(s_key, cfg.max_fingers)
        r = s_key[:, :3] / cfg.rotation_scale
        return torch.cat([qpos, r, self.points.pool(ibs, K)], dim=-1)


class SinglePolicy(nn.Module):
    """Joint-space policy of one hand: (qpos, s_key, ibs) -> pre-tanh (loc, scale) of [dp, dr, dq (C), stop].

    Args:
        dof: C, the hand's actuated joints.
        config: sizes; `point_widths` for the PointNet, `single_hidden` for the MLP.

    Example:
        >>> from crossgrasp.models.config import ModelConfig
        >>> net = SinglePolicy(16, ModelConfig(variant="single", point_widths=(16, 32), single_hidden=(64,)))
        >>> net(torch.zeros(2, 16), torch.zeros(2, 30), torch.zeros(2, 64, 12))[0].shape
        torch.Size([2, 23])
    """

    def __init__(self, dof: int, config: ModelConfig | None = None) -> None:
        super().__init__()
        cfg = self.config = _default_config(config)
        self.encoder = _SingleEncoder(dof, cfg)
        self.net = mlp(self.encoder.out_dim, cfg.single_hidden, 2 * (dof + 7), out_gain=0.1)

    def forward(self, qpos: torch.Tensor, s_key: torch.Tensor, ibs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        batch, s_key, ibs = flatten_batch(s_key, ibs)
        out = self.net(self.encoder(qpos.reshape(-1, qpos.shape[-1]), s_key, ibs)).reshape(-1, 2, self.encoder.dof + 7)
        scale = pre_tanh_scale(out[:, 1], self.config.init_scale, self.config.min_scale)
        return out[:, 0].reshape(*batch, -1), scale.reshape(*batch, -1)


class SingleCritic(nn.Module):
    """Q(qpos, s_key, ibs, action) of one hand; the joint-space action [dp, dr, dq, stop] is divided by its bounds.

    Example:
        >>> from crossgrasp.models.config import ModelConfig
        >>> q = SingleCritic(16, ModelConfig(variant="single", point_widths=(16, 32), single_hidden=(64,)))
        >>> q(torch.zeros(2, 16), torch.zeros(2, 30), torch.zeros(2, 64, 12), torch.zeros(2, 23)).shape
        torch.Size([2, 1])
    """

    def __init__(self, dof: int, config: ModelConfig | None = None, outputs: int = 1) -> None:
        super().__init__()
        cfg = self.config = _default_config(config)
        self.outputs = outputs
        self.encoder = _SingleEncoder(dof, cfg)
        self.register_buffer("inv_high", 1.0 / cfg.layout.env_high(dof), persistent=False)
        self.net = mlp(self.encoder.out_dim + dof + 7, cfg.single_hidden, outputs)

    def forward(self, qpos: torch.Tensor, s_key: torch.Tensor, ibs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        C = self.encoder.dof
        check_action(action, C + 7, f"C + 7 = {C + 7}: dp, dr, dq, stop")
        batch, s_key, ibs = flatten_batch(s_key, ibs)
        x = self.encoder(qpos.reshape(-1, C), s_key, ibs)
        a = action.reshape(-1, C + 7) * self.inv_high
        return self.net(torch.cat([x, a], dim=-1)).reshape(*batch, self.outputs)

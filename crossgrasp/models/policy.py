"""The cross-hand policy network (paper section 3): per-component tokens, a transformer encoder, per-finger heads.

Tokens, for a hand with K fingers (2K + 2 of them; the critic adds one action token):

    [K finger key point tokens | K+1 IBS group tokens (palm, finger 1 (thumb), ..., finger K) | 1 global IBS token]

- finger k: an MLP over its key point group [p_k^0, p_k^1] (6) and the hand rotation r (3);
- IBS group k: the local PointNet of the IBS points nearest component k (`IBSEncoder`);
- global: the global PointNet over all IBS points.

Each token gets learned embeddings of its type (key point / IBS group / global / action), its component index
(0 = palm, 1 = thumb, ...) and its role (palm, thumb, other finger). N pre-norm self-attention layers mix them.
Heads: per finger, [its key point token, its IBS group token] -> that finger's 6 displacements (one head shared by all
fingers); all tokens -> two max-pooling branches -> (dp, dr) and the stop value. Every parameter shape is independent
of K, so one set of weights runs 4- and 5-finger hands.

The outputs are the pre-tanh (loc, scale) of a `TanhNormal` over [finger 1 middle xyz, finger 1 tip xyz, ...,
finger K tip xyz, dp, dr, stop] (6K + 7, `crossgrasp.layout.ActionLayout`): the bounds
(`crossgrasp.models.factory.policy_bounds`) live in the distribution, not in the network.

Example:
    >>> import torch
    >>> from crossgrasp.models.config import ModelConfig
    >>> net = CrossHandPolicy(ModelConfig(d_model=32, point_widths=(16, 32), ff_dim=64))
    >>> loc, scale = net(torch.zeros(3, 36), torch.zeros(3, 128, 13))  # Shadow: K = 5
    >>> loc.shape, scale.shape
    (torch.Size([3, 37]), torch.Size([3, 37]))
    >>> net(torch.zeros(3, 30), torch.zeros(3, 128, 12))[0].shape  # Allegro: K = 4, same weights
    torch.Size([3, 31])
"""

from __future__ import annotations

import itertools
import math

import torch
from torch import nn

from crossgrasp.models.config import ModelConfig
from crossgrasp.models.pointnet import IBSEncoder, infer_num_fingers

__all__ = [
    "CrossHandPolicy",
    "TokenEmbedder",
    "TransformerEncoder",
    "flatten_batch",
    "ibs_embeddings",
    "mlp",
    "pre_tanh_scale",
    "softplus_inverse",
    "trunk_tokens",
]

#: token types
KEY_TOKEN, GROUP_TOKEN, GLOBAL_TOKEN, ACTION_TOKEN = 0, 1, 2, 3
#: token roles
PALM, THUMB, FINGER = 0, 1, 2


def _default_config(config: ModelConfig | None) -> ModelConfig:
    return ModelConfig() if config is None else config


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int, *, out_gain: float = 1.0) -> nn.Sequential:
    """Linear-ReLU layers of `hidden` widths, then a linear output layer whose weights are scaled by `out_gain`."""
    dims, layers = (in_dim, *hidden), []
    for a, b in itertools.pairwise(dims):
        layers += [nn.Linear(a, b), nn.ReLU()]
    last = nn.Linear(dims[-1], out_dim)
    with torch.no_grad():
        last.weight.mul_(out_gain)
        last.bias.mul_(out_gain)
    return nn.Sequential(*layers, last)


def softplus_inverse(y: float) -> float:
    """b with softplus(b) = y (> 0)."""
    return y + math.log(-math.expm1(-y))


def pre_tanh_scale(raw: torch.Tensor, init_scale: float, min_scale: float) -> torch.Tensor:
    """softplus(raw + b) with softplus(b) = init_scale, clamped below at min_scale."""
    return nn.functional.softplus(raw + softplus_inverse(init_scale)).clamp_min(min_scale)


def flatten_batch(s_key: torch.Tensor, ibs: torch.Tensor) -> tuple[torch.Size, torch.Tensor, torch.Tensor]:
    """Leading batch dims of (..., 6(K+1)) and (..., n, F) -> (batch shape, (B, 6(K+1)), (B, n, F))."""
    if ibs.dim() < 2:
        raise ValueError(f"ibs must be (..., n, F), got shape {tuple(ibs.shape)}")
    batch = s_key.shape[:-1]
    if ibs.shape[:-2] != batch:
        raise ValueError(
            f"s_key (batch {tuple(batch)}) and ibs (batch {tuple(ibs.shape[:-2])}) must share their leading dims"
        )
    return batch, s_key.reshape(-1, s_key.shape[-1]), ibs.reshape(-1, *ibs.shape[-2:])


def ibs_embeddings(
    encoder: IBSEncoder, s_key: torch.Tensor, ibs: torch.Tensor, max_fingers: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """`encoder` over leading batch dims: s_key (..., 6(K+1)) (for K), ibs (..., n, F) -> local (..., K+1, d) and
    global (..., d) embeddings."""
    batch, s_key, ibs = flatten_batch(s_key, ibs)
    local, glob = encoder(ibs, infer_num_fingers(s_key, max_fingers))
    return local.reshape(*batch, *local.shape[1:]), glob.reshape(*batch, -1)


def trunk_tokens(
    embed: TokenEmbedder, encoder: TransformerEncoder, s_key: torch.Tensor, local: torch.Tensor, glob: torch.Tensor
) -> torch.Tensor:
    """A policy's tokens after its transformer over leading batch dims: s_key (..., 6(K+1)), the IBS embeddings
    (..., K+1, d), (..., d) -> (..., 2K + 2, d) (`CrossHandPolicy.from_embeddings` before its heads; the modules are
    passed, so that a stage holding only them, not the heads, can run it: `crossgrasp.models.actor_stages`)."""
    batch = s_key.shape[:-1]
    s_key, local, glob = (
        s_key.reshape(-1, s_key.shape[-1]),
        local.reshape(-1, *local.shape[-2:]),
        glob.reshape(-1, glob.shape[-1]),
    )
    tokens, _ = embed.tokens(s_key, local, glob)
    tokens = encoder(tokens)
    return tokens.reshape(*batch, *tokens.shape[-2:])


class _Block(nn.Module):
    """One pre-norm transformer encoder layer, attention written out (vmap-friendly, no fused kernels)."""

    def __init__(self, d: int, heads: int, ff: int) -> None:
        super().__init__()
        self.heads = heads
        self.norm1, self.norm2 = nn.LayerNorm(d), nn.LayerNorm(d)
        self.qkv, self.out = nn.Linear(d, 3 * d), nn.Linear(d, d)
        self.ff = nn.Sequential(nn.Linear(d, ff), nn.ReLU(), nn.Linear(ff, d))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, T, d = x.shape
        h = self.heads
        q, k, v = self.qkv(self.norm1(x)).reshape(B, T, 3, h, d // h).permute(2, 0, 3, 1, 4)  # (B, h, T, d/h) each
        att = torch.softmax(q @ k.transpose(-1, -2) * (d // h) ** -0.5, dim=-1)
        x = x + self.out((att @ v).transpose(1, 2).reshape(B, T, d))
        return x + self.ff(self.norm2(x))


class TransformerEncoder(nn.Module):
    """N pre-norm self-attention layers over (B, T, d) tokens, then a LayerNorm.

    Example:
        >>> TransformerEncoder(32, num_layers=2, num_heads=4, ff_dim=64)(torch.zeros(2, 12, 32)).shape
        torch.Size([2, 12, 32])
    """

    def __init__(self, d_model: int, *, num_layers: int = 2, num_heads: int = 4, ff_dim: int = 256) -> None:
        super().__init__()
        self.layers = nn.ModuleList(_Block(d_model, num_heads, ff_dim) for _ in range(num_layers))
        self.norm = nn.LayerNorm(d_model)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self.layers:
            x = layer(x)
        return self.norm(x)


class TokenEmbedder(nn.Module):
    """s_key and the IBS (plus optional per-finger and global extras, e.g. a critic's action) -> tokens.

    Args:
        config: the sizes (`ModelConfig`).
        finger_extra: extra inputs per finger, concatenated to its 9-D key point input (the critic: its 6 action
            numbers).
        action_dim: if > 0, a trailing action token from an MLP over this many inputs (the critic: dp, dr, stop).
        ibs_encoder: own an `IBSEncoder` (`ibs`). False: the IBS tokens come from elsewhere (a critic that reads the
            actor's encoder, `crossgrasp.models.critic.EmbeddingCritic`) and only `tokens` can be called.

    Returns (forward): tokens (B, 2K + 2 [+ 1], d_model) in the layout of the module docstring, and K. `tokens` makes
    the same from the IBS embeddings (`ibs`'s output) instead of the IBS.

    Example:
        >>> from crossgrasp.models.config import ModelConfig
        >>> emb = TokenEmbedder(ModelConfig(d_model=32, point_widths=(16, 32)))
        >>> tokens, K = emb(torch.zeros(2, 30), torch.zeros(2, 64, 12))
        >>> tokens.shape, K
        (torch.Size([2, 10, 32]), 4)
    """

    def __init__(
        self, config: ModelConfig | None = None, *, finger_extra: int = 0, action_dim: int = 0, ibs_encoder: bool = True
    ) -> None:
        super().__init__()
        cfg = self.config = _default_config(config)
        d = cfg.d_model
        self.finger_extra, self.action_dim = finger_extra, action_dim
        self.key_mlp = mlp(9 + finger_extra, (cfg.key_hidden,), d)
        self.ibs = (
            IBSEncoder(
                cfg.point_widths,
                d,
                global_widths=cfg.global_widths,
                unit_vectors=cfg.unit_vectors,
                max_fingers=cfg.max_fingers,
                length_scale=cfg.length_scale,
            )
            if ibs_encoder
            else None
        )
        self.action_mlp = mlp(action_dim, (cfg.key_hidden,), d) if action_dim else None
        # one table: rows [token type (4) | component index (max_fingers + 1) | role (3) | none (zero)]
        self._index0, self._role0 = 4, 5 + cfg.max_fingers
        self._none = self._role0 + 3
        self.embedding = nn.Embedding(self._none + 1, d, padding_idx=self._none)
        with torch.no_grad():
            self.embedding.weight[: self._none].normal_(std=0.1)
        self._ids: dict[tuple[int, torch.device], torch.Tensor] = {}

    def num_tokens(self, num_fingers: int) -> int:
        """2K + 2, plus 1 with an action token."""
        return 2 * num_fingers + 2 + (1 if self.action_mlp is not None else 0)

    def token_ids(self, num_fingers: int, device: torch.device | str = "cpu") -> torch.Tensor:
        """(T, 3) rows of the embedding table summed into each token: [type, component index, role]."""
        key = (num_fingers, torch.device(device))
        if key not in self._ids:
            i0, r0, none = self._index0, self._role0, self._none

            def role(c: int) -> int:
                return r0 + (PALM if c == 0 else THUMB if c == 1 else FINGER)

            rows = [(KEY_TOKEN, i0 + k, role(k)) for k in range(1, num_fingers + 1)]
            rows += [(GROUP_TOKEN, i0 + k, role(k)) for k in range(num_fingers + 1)]
            rows.append((GLOBAL_TOKEN, none, none))
            if self.action_mlp is not None:
                rows.append((ACTION_TOKEN, none, none))
            self._ids[key] = torch.tensor(rows, dtype=torch.long, device=key[1])
        return self._ids[key]

    def token_embeddings(self, num_fingers: int, device: torch.device | str = "cpu") -> torch.Tensor:
        """(T, d) what is added to each token: the sum of its type, component index and role embeddings."""
        return self.embedding(self.token_ids(num_fingers, device)).sum(dim=1)

    def forward(
        self,
        s_key: torch.Tensor,
        ibs: torch.Tensor,
        finger_extra: torch.Tensor | None = None,
        action: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, int]:
        """(B, 6(K+1)), (B, n, F)[, (B, K, finger_extra)][, (B, action_dim)] -> (B, T, d) tokens and K."""
        if self.ibs is None:
            raise RuntimeError(
                "this TokenEmbedder has no IBS encoder (ibs_encoder=False): call tokens() with embeddings"
            )
        local, glob = self.ibs(ibs, infer_num_fingers(s_key, self.config.max_fingers))
        return self.tokens(s_key, local, glob, finger_extra, action)

    def tokens(
        self,
        s_key: torch.Tensor,
        local: torch.Tensor,
        glob: torch.Tensor,
        finger_extra: torch.Tensor | None = None,
        action: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, int]:
        """The tokens from the IBS embeddings: s_key (B, 6(K+1)), local (B, K+1, d), glob (B, d) (`IBSEncoder`'s
        outputs)[, (B, K, finger_extra)][, (B, action_dim)] -> (B, T, d) tokens and K."""
        cfg = self.config
        K = infer_num_fingers(s_key, cfg.max_fingers)
        B = s_key.shape[0]
        r = (s_key[:, 0:3] / cfg.rotation_scale).unsqueeze(1).expand(B, K, 3)
        points = s_key[:, 6:].reshape(B, K, 6) / cfg.length_scale  # [p_k^0, p_k^1] per finger
        key_in = [points, r]
        if self.finger_extra:
            if finger_extra is None or finger_extra.shape[-2:] != (K, self.finger_extra):
                got = None if finger_extra is None else tuple(finger_extra.shape)
                raise ValueError(f"finger_extra must be (B, K={K}, {self.finger_extra}), got {got}")
            key_in.append(finger_extra)
        if local.shape[-2:] != (K + 1, cfg.d_model) or glob.shape[-1] != cfg.d_model:
            raise ValueError(
                f"IBS embeddings must be (B, K+1={K + 1}, {cfg.d_model}) and (B, {cfg.d_model}), got "
                f"{tuple(local.shape)} and {tuple(glob.shape)}"
            )
        rows = [self.key_mlp(torch.cat(key_in, dim=-1)), local, glob.unsqueeze(1)]
        if self.action_mlp is not None:
            if action is None or action.shape[-1] != self.action_dim:
                got = None if action is None else tuple(action.shape)
                raise ValueError(f"the action token needs (B, {self.action_dim}) inputs, got {got}")
            rows.append(self.action_mlp(action).unsqueeze(1))
        return torch.cat(rows, dim=1) + self.token_embeddings(K, s_key.device), K


class _MaxBranches(nn.Module):
    """Two max-pooling branches over the tokens (as one fused first layer): per-token Linear-ReLU, max over the
    tokens, a linear output per branch. Returns (B, 2, 7): [dp, dr, stop] for the loc row and the raw-scale row."""

    def __init__(self, d: int, hidden: int, init_raw: float) -> None:
        super().__init__()
        self.hidden = hidden
        self.inner = nn.Linear(d, 2 * hidden)
        self.move = mlp(hidden, (), 12, out_gain=0.1)  # dp, dr: 6 loc, 6 raw scale
        self.stop = mlp(hidden, (), 2, out_gain=0.1)  # stop: loc, raw scale
        with torch.no_grad():
            self.move[-1].bias[6:] = init_raw
            self.stop[-1].bias[1:] = init_raw

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        pooled = torch.relu(self.inner(tokens)).amax(dim=1)
        B = tokens.shape[0]
        move = self.move(pooled[:, : self.hidden]).reshape(B, 2, 6)
        stop = self.stop(pooled[:, self.hidden :]).reshape(B, 2, 1)
        return torch.cat([move, stop], dim=-1)


class CrossHandPolicy(nn.Module):
    """The paper's transformer policy: (s_key, ibs) -> pre-tanh (loc, scale) of the 6K + 7 actions.

    Args:
        config: sizes (`ModelConfig`); `config.variant` is not read here.

    Inputs: s_key (..., 6(K+1)) and ibs (..., n, F) with F = K + 8 (K + 14 with `config.unit_vectors`), 1 <= K <=
    `config.max_fingers`. Outputs: loc, scale (..., 6K + 7), in the policy's action order. `forward` is
    `from_embeddings(s_key, *encode(s_key, ibs))`: the IBS encoder's embeddings can be computed once and reused
    (`crossgrasp.training.loss.SharedEncoderSACLoss` trains that encoder with the critic loss).

    Example:
        >>> from crossgrasp.models.config import ModelConfig
        >>> net = CrossHandPolicy(ModelConfig(d_model=32, point_widths=(16, 32), ff_dim=64, num_layers=1))
        >>> net(torch.zeros(30), torch.zeros(64, 12))[0].shape  # unbatched works too
        torch.Size([31])
    """

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        cfg = self.config = _default_config(config)
        d, h = cfg.d_model, cfg.head_hidden
        init_raw = softplus_inverse(cfg.init_scale)
        self.embed = TokenEmbedder(cfg)
        self.encoder = TransformerEncoder(d, num_layers=cfg.num_layers, num_heads=cfg.num_heads, ff_dim=cfg.ff_dim)
        self.finger_head = mlp(2 * d, (h,), 12, out_gain=0.1)  # per finger: 6 loc, 6 raw scale
        with torch.no_grad():
            self.finger_head[-1].bias[6:] = init_raw
        self.branches = _MaxBranches(d, h, init_raw)

    def forward(self, s_key: torch.Tensor, ibs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.from_embeddings(s_key, *self.encode(s_key, ibs))

    def encode(self, s_key: torch.Tensor, ibs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The IBS encoder alone: s_key (..., 6(K+1)), ibs (..., n, F) -> local (..., K+1, d), global (..., d)."""
        return ibs_embeddings(self.embed.ibs, s_key, ibs, self.config.max_fingers)

    def from_embeddings(
        self, s_key: torch.Tensor, local: torch.Tensor, glob: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Everything after the IBS encoder: s_key (..., 6(K+1)) and `encode`'s embeddings -> loc, scale."""
        return self.from_tokens(s_key, trunk_tokens(self.embed, self.encoder, s_key, local, glob))

    def from_tokens(self, s_key: torch.Tensor, tokens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The heads: s_key (..., 6(K+1)) (for K) and the tokens after the transformer (..., 2K + 2, d, `trunk_tokens`)
        -> loc, scale. The shared-trunk layout (`sac.ibs_encoder: trunk`) hands those tokens to the critics too."""
        batch = s_key.shape[:-1]
        K = infer_num_fingers(s_key, self.config.max_fingers)
        tokens = tokens.reshape(-1, *tokens.shape[-2:])
        if tokens.shape[-2] != 2 * K + 2:
            raise ValueError(f"tokens must be (..., 2K + 2 = {2 * K + 2}, d) for K = {K}, got {tuple(tokens.shape)}")
        B = tokens.shape[0]
        fingers, groups = tokens[:, :K], tokens[:, K + 1 : 2 * K + 1]  # group k sits at K + k, k = 1..K
        per_finger = self.finger_head(torch.cat([fingers, groups], dim=-1))  # (B, K, 12)
        per_finger = per_finger.reshape(B, K, 2, 6).transpose(1, 2).reshape(B, 2, 6 * K)
        out = torch.cat([per_finger, self.branches(tokens)], dim=-1)  # (B, 2, 6K + 7): loc, raw scale
        scale = nn.functional.softplus(out[:, 1]).clamp_min(self.config.min_scale)
        return out[:, 0].reshape(*batch, -1), scale.reshape(*batch, -1)

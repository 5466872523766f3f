"""PointNet encoders of the IBS that run unchanged on 4- and 5-finger hands.

The IBS features (`crossgrasp.geometry.ibs.ibs_features`) carry a one-hot over the K+1 hand components, so their
width F = K + 8 (K + 14 with the unit vectors) depends on the hand. The encoders treat them as the K-independent
columns (xyz, d_s, d_g, b_s, a_g[, unit vectors], see `split_ibs`) plus the component id (the argmax of the one-hot),
which enters through a learned embedding sized for `max_fingers` + 1 components and groups the points for the local
PointNets; so no parameter shape depends on K. `PointMLP` runs that as one matmul over the raw columns.

`IBSEncoder` runs ONE shared per-point MLP over all points, then a masked max-pool per hand component (the local
PointNets, K+1 groups) and a max-pool over all points (the global PointNet, which with shared layers is the max over
the group maxima and costs no extra pass over the points). The global PointNet can instead have its own per-point MLP
(`global_widths`); see `benchmarks/bench_models.py` for what each costs.

Lengths (xyz, d_s, d_g) are divided by `length_scale` (metres) so that the inputs are O(1).

Example:
    >>> import torch
    >>> enc = IBSEncoder(widths=(32, 128), out_dim=64)
    >>> ibs = torch.zeros(2, 256, 13)  # K = 5: F = K + 8
    >>> ibs[..., 6] = 1.0  # every point nearest the palm
    >>> local, glob = enc(ibs, num_fingers=5)
    >>> local.shape, glob.shape
    (torch.Size([2, 6, 64]), torch.Size([2, 64]))
"""

from __future__ import annotations

import itertools

import torch
from torch import nn

__all__ = [
    "IBSEncoder",
    "PointMLP",
    "check_ibs",
    "component_ids",
    "group_max",
    "ibs_channels",
    "infer_num_fingers",
    "split_ibs",
]

#: the K-independent IBS columns: xyz (3), d_s, d_g, b_s (3), a_g (1)
BASE_CHANNELS = 7
#: the optional unit vectors toward the nearest hand and scene points
UNIT_CHANNELS = 6


def ibs_channels(unit_vectors: bool) -> int:
    """Number of K-independent channels per IBS point: 7, or 13 with the unit vectors."""
    return BASE_CHANNELS + (UNIT_CHANNELS if unit_vectors else 0)


def infer_num_fingers(s_key: torch.Tensor, max_fingers: int | None = None) -> int:
    """K from an s_key of shape (..., 6(K+1)); raises a ValueError naming the expected layout."""
    width = s_key.shape[-1]
    if width % 6 or width < 12:
        raise ValueError(
            f"s_key must have 6(K+1) entries per item ([r, p_0, p_1^0, p_1^1, ..., p_K^0, p_K^1], K >= 1), "
            f"got shape {tuple(s_key.shape)}"
        )
    K = width // 6 - 1
    if max_fingers is not None and max_fingers < K:
        raise ValueError(f"s_key describes a hand with K = {K} fingers; this model supports at most {max_fingers}")
    return K


def check_ibs(ibs: torch.Tensor, num_fingers: int, unit_vectors: bool, max_fingers: int | None = None) -> None:
    """Raise a ValueError unless ibs is (..., n, F) with F = K + 8 (K + 14 with the unit vectors)."""
    if max_fingers is not None and num_fingers > max_fingers:
        raise ValueError(f"a hand with K = {num_fingers} fingers; this model supports at most {max_fingers}")
    K1 = num_fingers + 1
    expected = K1 + BASE_CHANNELS + (UNIT_CHANNELS if unit_vectors else 0)
    F = ibs.shape[-1] if ibs.dim() else 0
    if ibs.dim() < 2 or expected != F:
        other = K1 + BASE_CHANNELS + (0 if unit_vectors else UNIT_CHANNELS)
        hint = (
            f"; F = {other} means {'no ' if unit_vectors else ''}unit vectors: build the model with "
            f"ModelConfig(unit_vectors={not unit_vectors})"
            if other == F
            else ""
        )
        raise ValueError(
            f"ibs must be (..., n, F) with F = K + {7 + 1 + (UNIT_CHANNELS if unit_vectors else 0)} = {expected} for a "
            f"hand with K = {num_fingers} fingers{' and unit vectors' if unit_vectors else ''}, got shape "
            f"{tuple(ibs.shape)}{hint}"
        )


def component_ids(ibs: torch.Tensor, num_fingers: int) -> torch.Tensor:
    """(..., n) int64: each point's component (the argmax of its one-hot c_g; all-zero rows count as the palm)."""
    return ibs[..., 6 : 7 + num_fingers].argmax(dim=-1)


def split_ibs(
    ibs: torch.Tensor, num_fingers: int, unit_vectors: bool, length_scale: float = 1.0
) -> tuple[torch.Tensor, torch.Tensor]:
    """Split IBS features into the K-independent columns and the component id.

    Args:
        ibs: (..., n, F) with F = K + 8, or K + 14 when `unit_vectors`.
        num_fingers: K.
        unit_vectors: whether the 6 unit-vector columns are present.
        length_scale: xyz, d_s and d_g are divided by it.

    Returns:
        feats (..., n, 7 or 13): [xyz, d_s, d_g, b_s, a_g, (unit vectors)]; comp (..., n) int64 in [0, K]: the
        component of each point's nearest hand point (0 = palm; a point with an all-zero one-hot, as in an invalid
        IBS, counts as palm).
    """
    check_ibs(ibs, num_fingers, unit_vectors)
    K1 = num_fingers + 1
    scale = 1.0 / length_scale
    parts = [ibs[..., 0:3] * scale, ibs[..., 3:5] * scale, ibs[..., 5:6], ibs[..., 6 + K1 : 7 + K1]]
    if unit_vectors:
        parts.append(ibs[..., 7 + K1 :])
    comp = ibs[..., 6 : 6 + K1].argmax(dim=-1)
    return torch.cat(parts, dim=-1), comp


class _GroupMax(torch.autograd.Function):
    """scatter_reduce("amax") from -inf with a lean backward: the gradient goes to the points equal to their max.

    Torch's own backward also splits the gradient among tied maxima (a count by scatter_add and a division): more
    passes over the (N, C) points, which are memory-bound on a CPU. Ties need equal raw pre-activations (measure zero).
    """

    generate_vmap_rule = True

    @staticmethod
    def forward(x: torch.Tensor, index: torch.Tensor, num_rows: int) -> torch.Tensor:
        out = x.new_full((num_rows, x.shape[-1]), float("-inf"))
        return out.scatter_reduce_(0, index, x, "amax", include_self=True)

    @staticmethod
    def setup_context(ctx, inputs, output) -> None:
        x, index, _ = inputs
        ctx.save_for_backward(x, index, output)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        x, index, out = ctx.saved_tensors
        return torch.where(x == out.gather(0, index), grad.gather(0, index), 0.0), None, None


def group_max(x: torch.Tensor, group: torch.Tensor, num_groups: int) -> torch.Tensor:
    """Max-pool of point features per group; empty groups give -inf.

    Args:
        x: (B, n, C) features.
        group: (B, n) int64 in [0, num_groups).
        num_groups: G.

    Returns:
        (B, G, C).
    """
    B, n, C = x.shape
    if B == 1:
        index = group.reshape(n, 1).expand(n, C)
    else:
        offset = torch.arange(0, B * num_groups, num_groups, device=x.device).unsqueeze(1)
        index = (group + offset).reshape(B * n, 1).expand(B * n, C)
    x = x.reshape(B * n, C)
    if torch.is_grad_enabled() and x.requires_grad:
        out = _GroupMax.apply(x, index, B * num_groups)
    else:  # autograd.Function.apply costs ~0.1 ms per call: skip it when there is no backward
        out = _GroupMax.forward(x, index, B * num_groups)
    return out.reshape(B, num_groups, C)


class PointMLP(nn.Module):
    """A shared per-point MLP over raw IBS features, with a learned embedding of each point's component id.

    The first layer is `Linear(K-independent channels) + Embedding(component id)`, which is the same as a linear
    layer over the raw (..., n, F) features whose one-hot columns hold the embedding table (that embedding is also the
    first layer's bias: every valid point has exactly one component). It is stored that way, as one (widths[0], F_max)
    weight in the column order of a `max_fingers`-finger hand, and runs as one matmul: a hand with fewer fingers uses
    the first K + 1 one-hot columns (`first_layer_weight`). No column split, no gather, and no K-dependent parameter
    shape. The input scaling (lengths / `length_scale`) is folded into the weight.

    Every layer ends in a ReLU. `pool` max-pools without touching the points twice: since x -> relu(x + b) is
    monotone per channel, max_p relu(h_p + b) = relu(max_p h_p + b), so the last layer's bias and ReLU run on the
    pooled (B, G, C) values instead of the (B, n, C) points (which on a CPU are memory-bound).

    Args:
        widths: the layer widths, e.g. (32, 64).
        unit_vectors: the IBS carries the 6 unit-vector columns.
        max_fingers: the largest K the one-hot columns cover.
        length_scale: xyz, d_s and d_g are divided by it (m).

    Example:
        >>> mlp = PointMLP((32, 64))
        >>> ibs = torch.zeros(2, 100, 12)  # K = 4: F = K + 8
        >>> mlp(ibs, num_fingers=4).shape, mlp.pool(ibs, num_fingers=4).shape
        (torch.Size([2, 100, 64]), torch.Size([2, 64]))
    """

    def __init__(
        self,
        widths: tuple[int, ...],
        *,
        unit_vectors: bool = False,
        max_fingers: int = 5,
        length_scale: float = 0.1,
    ) -> None:
        super().__init__()
        if not widths:
            raise ValueError("PointMLP needs at least one layer width")
        self.unit_vectors, self.max_fingers, self.length_scale = unit_vectors, max_fingers, length_scale
        base, w0 = ibs_channels(unit_vectors), widths[0]
        f_max = base + max_fingers + 1
        bound = base**-0.5  # nn.Linear's init for the K-independent columns
        weight = torch.empty(w0, f_max).uniform_(-bound, bound)
        weight[:, 6 : 7 + max_fingers].normal_(std=0.1)  # the component embedding
        self.weight = nn.Parameter(weight)
        col_scale = torch.ones(f_max)
        col_scale[0:5] = 1.0 / length_scale
        self.register_buffer("col_scale", col_scale, persistent=False)
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in itertools.pairwise(widths))
        self.out_dim = widths[-1]

    def first_layer_weight(self, num_fingers: int) -> torch.Tensor:
        """(widths[0], F) the first layer as a weight over the raw IBS columns of a K-finger hand."""
        W = self.weight * self.col_scale
        if num_fingers == self.max_fingers:
            return W
        return torch.cat([W[:, : 7 + num_fingers], W[:, 7 + self.max_fingers :]], dim=1)

    def _last_bias(self) -> torch.Tensor | None:
        return self.layers[-1].bias if len(self.layers) else None

    def _activate(self, h: torch.Tensor) -> torch.Tensor:
        b = self._last_bias()
        return torch.relu(h if b is None else h + b)

    def raw(self, ibs: torch.Tensor, num_fingers: int) -> torch.Tensor:
        """(B, n, F) -> (B n, widths[-1]): the last layer before its bias and ReLU."""
        check_ibs(ibs, num_fingers, self.unit_vectors, self.max_fingers)
        # 2-D matmuls: their outputs are not views, so the in-place ReLUs cost no copies in the backward
        h = torch.mm(ibs.reshape(-1, ibs.shape[-1]), self.first_layer_weight(num_fingers).t())
        for i, layer in enumerate(self.layers):
            h = torch.relu_(h)
            last = i == len(self.layers) - 1
            h = torch.mm(h, layer.weight.t()) if last else torch.addmm(layer.bias, h, layer.weight.t())
        return h

    def forward(self, ibs: torch.Tensor, num_fingers: int) -> torch.Tensor:
        """(B, n, F) raw IBS features of a K-finger hand -> (B, n, widths[-1]) per-point features >= 0."""
        return self._activate(self.raw(ibs, num_fingers)).reshape(*ibs.shape[:-1], self.out_dim)

    def pool(
        self, ibs: torch.Tensor, num_fingers: int, group: torch.Tensor | None = None, num_groups: int = 1
    ) -> torch.Tensor:
        """Max-pooled features: (B, n, F) -> (B, widths[-1]), or (B, G, widths[-1]) per group when `group` (B, n)
        gives each point's group in [0, G) (empty groups give zeros)."""
        B, n = ibs.shape[0], ibs.shape[-2]
        h = self.raw(ibs, num_fingers).reshape(B, n, self.out_dim)
        if group is None:
            return self._activate(group_max(h, h.new_zeros(B, n, dtype=torch.long), 1)[:, 0])
        return self._activate(group_max(h, group, num_groups))


class IBSEncoder(nn.Module):
    """Local PointNets (one per hand component) and a global PointNet over the IBS, as embeddings.

    Local: the shared per-point MLP, a masked max-pool per component, the fraction of points in the component, and a
    linear map to `out_dim` (one set of weights for every component; the tokens learn which is which from the
    embeddings added later). Global: a max-pool over all points of the shared MLP's features (or of its own per-point
    MLP when `global_widths` is given), then a linear map to `out_dim`.

    Args:
        widths: the shared per-point MLP's layer widths.
        out_dim: the embedding width.
        global_widths: a separate per-point MLP for the global PointNet; None shares the local one (cheaper).
        unit_vectors: the IBS carries the 6 unit-vector columns.
        max_fingers: the largest K supported.
        length_scale: lengths are divided by it (m).

    Example:
        >>> enc = IBSEncoder(widths=(16, 32), out_dim=8)
        >>> ibs = torch.zeros(1, 50, 12)  # K = 4
        >>> [t.shape for t in enc(ibs, num_fingers=4)]
        [torch.Size([1, 5, 8]), torch.Size([1, 8])]
    """

    def __init__(
        self,
        widths: tuple[int, ...] = (32, 64),
        out_dim: int = 64,
        *,
        global_widths: tuple[int, ...] | None = None,
        unit_vectors: bool = False,
        max_fingers: int = 5,
        length_scale: float = 0.1,
    ) -> None:
        super().__init__()
        self.unit_vectors, self.max_fingers, self.length_scale = unit_vectors, max_fingers, length_scale
        kw = {"unit_vectors": unit_vectors, "max_fingers": max_fingers, "length_scale": length_scale}
        self.points = PointMLP(tuple(widths), **kw)
        self.global_points = PointMLP(tuple(global_widths), **kw) if global_widths is not None else None
        g = (self.global_points or self.points).out_dim
        self.local_proj = nn.Linear(self.points.out_dim + 1, out_dim)
        self.global_proj = nn.Linear(g, out_dim)

    def forward(self, ibs: torch.Tensor, num_fingers: int) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, n, F) IBS features of a K-finger hand -> local (B, K+1, out_dim) and global (B, out_dim) embeddings."""
        check_ibs(ibs, num_fingers, self.unit_vectors, self.max_fingers)
        K1, n = num_fingers + 1, ibs.shape[-2]
        onehot = ibs[..., 6 : 6 + K1]
        # the component ids: onehot @ [0, 1, ..., K] is the argmax of a one-hot (and 7x faster on (32, 512, 6))
        comp = torch.matmul(onehot, torch.arange(K1, dtype=ibs.dtype, device=ibs.device)).long()
        pooled = self.points.pool(ibs, num_fingers, comp, K1)  # (B, K+1, C)
        frac = onehot.sum(dim=-2).unsqueeze(-1) / n  # (B, K+1, 1) the share of points per component
        local = self.local_proj(torch.cat([pooled, frac], dim=-1))
        # global: the max over all points; with shared layers, the max over the group maxima (no pass over the points)
        gmax = pooled.amax(dim=-2) if self.global_points is None else self.global_points.pool(ibs, num_fingers)
        return local, self.global_proj(gmax)

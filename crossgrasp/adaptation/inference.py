"""The `LearnedAdapter`'s inference on its folded weights: one compiled function (TorchScript where available).

`LearnedAdapter` folds its input normalisation and per-finger blocks into batched matrices (`_inference_plan`); this is
the forward pass over them, kept apart so that the network's module stays about the network.
"""

from __future__ import annotations

import logging
import warnings

import torch
import torch.nn.functional as F

__all__ = ["infer_folded"]

logger = logging.getLogger(__name__)


def _infer_core(
    x: torch.Tensor,
    q: torch.Tensor,
    in_index: torch.Tensor,
    layers: list[tuple[torch.Tensor, torch.Tensor]],
    bE: torch.Tensor,
    WE: torch.Tensor,
    limits: torch.Tensor,
    n_d1: int,
    m: float,
    relu: bool,
    clamp: bool,
) -> torch.Tensor:
    """The folded network (see `LearnedAdapter._inference_plan`) on the raw input x (B, D + 2) at joints q (B, C)."""
    B, C = q.shape[0], q.shape[1]
    h0 = x[:, in_index].transpose(0, 1)  # (G, B, n_in), raw
    h = h0
    for W, b in layers:
        h = torch.baddbmm(b, h, W)
        h = torch.relu(h) if relu else F.elu(h)
    y = torch.baddbmm(bE, h, WE)  # (G, B, C * n_d1)
    # bilinear: r = sum over groups and e of A[e] [d; 1][e]; mlp: the groups' (scattered) outputs summed
    r = (y.view(y.shape[0], B, C, n_d1) * h0[:, :, :n_d1].unsqueeze(2)).sum((0, 3)) if n_d1 > 1 else y.sum(0)
    lo_hi = (limits - q).clamp(-m, m)  # limits (2, 1, C)
    if clamp:
        return torch.clamp(r, lo_hi[0], lo_hi[1])
    return torch.lerp(lo_hi[0], lo_hi[1], torch.sigmoid(r))


_SCRIPTED: list = []


def infer_folded(*args):
    """`_infer_core` compiled by TorchScript on first use (the ~15 small ops run with less interpreter overhead: ~10 %
    at batch 1), or plain Python where TorchScript is unavailable (it is deprecated in torch 2.13, hence the fallback;
    both give the same numbers)."""
    if not _SCRIPTED:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                _SCRIPTED.append(torch.jit.script(_infer_core))
        except Exception:  # pragma: no cover - TorchScript unavailable
            logger.warning("TorchScript failed; LearnedAdapter inference runs in plain Python", exc_info=True)
            _SCRIPTED.append(_infer_core)
    return _SCRIPTED[0](*args)

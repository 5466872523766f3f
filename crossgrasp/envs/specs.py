"""Specs shared by the crossgrasp envs."""

from __future__ import annotations

import torch
from torchrl.data import Binary, Composite

__all__ = ["done_spec"]


def done_spec() -> Composite:
    """done / terminated / truncated, one bool each (done = terminated | truncated)."""
    return Composite(
        done=Binary(n=1, shape=(1,), dtype=torch.bool),
        terminated=Binary(n=1, shape=(1,), dtype=torch.bool),
        truncated=Binary(n=1, shape=(1,), dtype=torch.bool),
    )

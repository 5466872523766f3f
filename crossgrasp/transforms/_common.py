"""What the crossgrasp transforms share: hand resolution, batch flattening, spec helpers."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite

from crossgrasp.hands import HandKinematics, HandSpec, load_hand


def resolve_kinematics(hand: str | HandSpec | HandKinematics, num_surface_points: int, dtype: torch.dtype):
    """A `HandKinematics` from a hand name, YAML path, spec, or an existing instance (used as is)."""
    if isinstance(hand, HandKinematics):
        return hand
    spec = hand if isinstance(hand, HandSpec) else load_hand(hand)
    return HandKinematics(spec, num_surface_points=num_surface_points, dtype=dtype)


def require(td: TensorDictBase, key: str, who: str, hint: str) -> torch.Tensor:
    """td[key], or a KeyError that says which transform needed it and what produces it."""
    value = td.get(key, None)
    if value is None:
        raise KeyError(f"{who} needs the key {key!r} in the tensordict ({hint}); present keys: {sorted(td.keys())}")
    return value


def flat(x: torch.Tensor, batch: torch.Size) -> torch.Tensor:
    """(*batch, *item) -> (B, *item), B = prod(batch) (1 for an unbatched item)."""
    return x.reshape(-1, *x.shape[len(batch) :])


def unflat(x: torch.Tensor, batch: torch.Size) -> torch.Tensor:
    """(B, *item) -> (*batch, *item)."""
    return x.reshape(*batch, *x.shape[1:])


def batch_of(td: TensorDictBase, key: str, item_dims: int, who: str, hint: str) -> torch.Size:
    """The leading (batch) dims of td[key], which has `item_dims` trailing item dims."""
    shape = require(td, key, who, hint).shape
    return torch.Size(shape[: len(shape) - item_dims])


def set_specs(observation_spec: Composite, specs: dict) -> Composite:
    """Add `specs` (unbatched) to `observation_spec`, expanded to its batch shape."""
    prefix = observation_spec.shape
    for key, spec in specs.items():
        observation_spec[key] = spec.expand(*prefix, *spec.shape) if len(prefix) else spec
    return observation_spec

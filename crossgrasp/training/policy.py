"""The trained policy as a file of its own: the actor's weights and what builds it, for any hand.

`save_policy` writes (atomically) the actor's state with its `ModelConfig`, the observation settings it was trained
with, the hand it was trained on and its training counters; `load_policy(path, hand)` rebuilds the actor for any hand
(the weights do not depend on the hand: the token count follows K). A run's `policy.pt` is written beside every
training checkpoint.
"""

from __future__ import annotations

import dataclasses
import os

import torch

from crossgrasp.hands import load_hand
from crossgrasp.hands.spec import HandSpec
from crossgrasp.io import CheckpointError, atomic_torch_save, load_payload
from crossgrasp.models import ModelConfig, make_actor
from crossgrasp.provenance import code_version

__all__ = ["POLICY_FORMAT", "load_policy", "load_weights", "read_policy", "save_policy"]

POLICY_FORMAT = "crossgrasp-policy-1"


def save_policy(path: str | os.PathLike, actor, model: ModelConfig, *, observation: dict, meta: dict) -> None:
    """Write the actor's weights, its model and observation settings and `meta` (hand, counters, ...)."""
    payload = {
        "format": POLICY_FORMAT,
        "model": dataclasses.asdict(model),
        "observation": dict(observation),
        "actor": actor.state_dict(),
        "meta": {"code": code_version(), **meta},  # a trainer passes the code it started with
    }
    atomic_torch_save(payload, path)


def read_policy(path: str | os.PathLike) -> dict:
    """The payload of a policy file, checked (a clear `CheckpointError` when it is not one)."""
    payload = load_payload(path, POLICY_FORMAT, "a policy file", weights_only=False)
    for k in ("model", "observation", "actor", "meta"):
        if k not in payload:
            raise CheckpointError(f"{path}: policy file without {k!r}")
    return payload


def model_config(payload: dict) -> ModelConfig:
    fields = {f.name for f in dataclasses.fields(ModelConfig)}
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in payload["model"].items() if k in fields}
    return ModelConfig(**kw)


def load_policy(path: str | os.PathLike, hand: str | HandSpec, example=None):
    """The actor of a policy file, for `hand` (eval mode). `example`, an observation of that hand's env, materialises
    lazily shaped layers before the weights are loaded (needed when the network has any)."""
    payload = read_policy(path)
    spec = hand if isinstance(hand, HandSpec) else load_hand(hand)
    cfg = model_config(payload)
    actor = make_actor(spec, cfg)
    if example is not None:
        with torch.no_grad():
            actor(example.clone())
    load_weights(actor, payload, f"{path}: the weights do not fit a {cfg.variant} actor for {spec.name!r}")
    return actor.eval()


def load_weights(actor, payload: dict, what: str) -> None:
    """A policy payload's weights into `actor` (a `CheckpointError` starting with `what` when they do not fit)."""
    try:
        actor.load_state_dict(payload["actor"])
    except (RuntimeError, KeyError) as exc:
        raise CheckpointError(f"{what}: {exc}") from exc

"""`TrainSettings`: the learned adapter's training recipe (a transfer recipe's ``train`` section)."""

from __future__ import annotations

import dataclasses
import math

from crossgrasp.config import setting
from crossgrasp.layout import ACTION_LAYOUT

__all__ = ["TrainSettings"]


@dataclasses.dataclass
class TrainSettings:
    """Training recipe (one line each; `train_adapter`'s keyword arguments of the same names)."""

    updates: int = setting(50_000, ge=1)  # optimiser steps
    batch: int = setting(96, ge=1)  # samples per step (L_point)
    lr: float = setting(3e-3, gt=0)  # Adam learning rate at the start
    lr_final: float = setting(1e-5, ge=0)  # cosine-decayed to this at `updates`
    weight_decay: float = setting(0.0, ge=0)  # AdamW decoupled weight decay
    self_collision_weight: float = setting(1.0, ge=0)  # w in L = L_point + w L_self (the paper: 1)
    self_collision_every: int = setting(20, ge=0)  # evaluate L_self every N updates (0: never)
    self_collision_batch: int = setting(16, ge=1)  # ... on this many contact requests, added to that update's batch
    contact_bank: int = setting(256, ge=0)  # contact cases searched once at the start (`find_contact_starts`)
    # "separate": L_self steps with their own Adam state; "shared": one
    self_collision_optimizer: str = setting("separate", choices=("separate", "shared"))
    reachable_fraction: float = setting(0.75, ge=0, le=1)  # reachable requests in a batch; the rest policy-like
    policy_weight: float = setting(0.1, ge=0)  # weight of a policy-like request's L_point relative to a reachable one's
    max_joint: float = setting(
        ACTION_LAYOUT.max_joint, gt=0
    )  # per-step joint bound (rad) of dj_true and of the adapter output
    max_keypoint: float = setting(ACTION_LAYOUT.max_keypoint, gt=0)  # policy's per-step key point bound (m)
    grad_clip: float = setting(0.0, ge=0)  # gradient norm clip on the normalised-unit loss gradient (0: none)
    # each request is used this often on average (`RequestPool`); 1: a fresh batch per update
    sample_reuse: int = setting(8, ge=1)
    pool_batches: int = setting(16, ge=1)  # the request pool holds this many batches
    seed: int = 0  # model init and sampling

    def lr_at(self, step: int) -> float:
        """Cosine decay from `lr` to `lr_final` over `updates`."""
        t = min(step / max(self.updates, 1), 1.0)
        return self.lr_final + 0.5 * (self.lr - self.lr_final) * (1 + math.cos(math.pi * t))

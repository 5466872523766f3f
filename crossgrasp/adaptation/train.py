"""Self-supervised training of a `LearnedAdapter` (paper section 4): L = L_point + w L_self, w = 1.

Objective, per sample (j the joint angles, p the current finger key points, dp the requested displacements, dj the
adapter's output):

    L_point = 1/2 sum over the 2K finger key points |FK(j + dj) - p - dp|^2        (m^2; differentiable FK, float32)
    L_self  = kin.self_collision(j + dj)                                            (m; summed penetration depth)

Training distribution (`sample_requests`, drawn through a `RequestPool`):

- poses j uniform inside the joint limits (36-76 % of them already self-collide on the shipped hands);
- 75 % *reachable* requests: dp = FK(j + dj_true) - FK(j) with dj_true = s * U[-m, m]^C (m = 0.025 rad, the per-step
  joint bound; j + dj_true clipped to the limits) and a per-sample scale s ~ U[0, 1], so small and zero requests are
  covered; they come in mirrored pairs (j -> j + dj_true and back), which halves their FK cost;
- 25 % *policy-like* requests: dp = s * U[-5 mm, 5 mm] per coordinate of every key point independently (the policy's
  per-step bound), mostly unreachable; their L_point is weighted 0.1 (`policy_weight`): at weight 1 their large,
  irreducible misses dominated the gradient and left a 2.5x larger residual on reachable requests (Shadow, 3k
  updates: 0.114 against 0.047 after the other changes), while the adapter's miss on them stays within 1 % of OB-IK's.

L_self schedule and cost. `kin.self_collision` forward + backward costs 1-1.5 ms per sample on one core, and one
L_self step (16 contact requests: their FK, an extra adapter forward/backward, L_self and an optimizer step) measured
25 ms on Shadow and 20 ms on Allegro. Evaluated every 20 updates (`self_collision_every`) it adds ~1.3 ms to an
average update of 9.1 ms (Shadow, batch 96, one thread): 50k Shadow updates took 455 s plus a 19 s contact search
(7.9 min alone on the machine); the other hands 517-631 s with two trainings sharing the two cores
(`checkpoints/adapters/README.md`). The predecessor's every-10 would give ~8.9 min alone and over 10 min whenever the
machine is shared. Batches are drawn from a pool of 1536 requests of which 96 are replaced every 8 updates
(`sample_reuse`): a no-grad FK costs ~1.5 ms whatever its size.

Where L_self is evaluated. Two measured problems with evaluating it, as literally stated, on random batch samples
with one optimizer:

1. it is zero (no gradient) on almost every collision-free start and, at the many colliding starts, demands an
   escape whatever the request: L_self's gradient is ~1500x L_point's, so with one Adam it took over the optimiser
   (residual 0.19 against 0.03 without it, Shadow, 3k updates) without lowering the collision rate of held-out steps;
2. so L_self is evaluated on *contact requests* instead: reachable requests from collision-free starts whose exact
   joint change penetrates, found once by search (`find_contact_starts`, `contact_bank` = 256 cases, 18-42 s on one
   core) and drawn with jitter (`contact_requests`), and its steps use their own Adam state
   (`self_collision_optimizer="separate"`, loss L_point + w L_self on those samples) so that the barrier's large
   gradients do not rescale the tracking steps. "shared" gives the paper-literal single-optimizer sum.

What this achieves is measured in `benchmarks/bench_adaptation.py` and `checkpoints/adapters/README.md`: the adapter
learns to stop on part of the contact bank but does not generalise to held-out contact requests; avoiding
self-collision in the learned adapter needs far more contact data than this budget can search.

Resumable: with `checkpoint=path`, the model, both optimizer states, the request pool, the contact bank, the step,
the RNG state, history and settings are written atomically every `checkpoint_every_s` seconds and at the end; with
`resume=True` an existing file is continued from its step (an interrupted run therefore ends at the same step count
and, everything random being restored, with the same weights as an uninterrupted one).

Command line: ``python -m crossgrasp.adaptation.train --hand shadow`` (see `build_parser`).

Example:
    >>> from crossgrasp.hands import load_hand
    >>> adapter, history = train_adapter(load_hand("allegro"), updates=20, batch=16, contact_bank=4, progress=False)
    >>> history["step"][-1]
    20
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from typing import Any

import torch
from torch import nn
from tqdm.auto import tqdm

from crossgrasp.adaptation.checkpoint import (
    CheckpointError,
    adapter_from_payload,
    atomic_torch_save,
    checkpoint_payload,
    read_checkpoint,
)
from crossgrasp.adaptation.learned import LearnedAdapter
from crossgrasp.hands.kinematics import HandKinematics
from crossgrasp.hands.spec import HandSpec

__all__ = [
    "FingerKeyPoints",
    "Requests",
    "TrainSettings",
    "point_error",
    "sample_requests",
    "train_adapter",
]

logger = logging.getLogger(__name__)


class FingerKeyPoints(nn.Module):
    """The 2K finger key points (B, 2K, 3) in the hand frame from (B, C) actuated joints, fast and differentiable.

    The same numbers as `kin.key_points(q)[:, 1:]` (to float rounding) from one `Chain.forward_kinematics_tensor` pass,
    whose backward is pytorch_kinematics' analytical Jacobian: about 1.6x faster than `key_points` forward + backward
    at batch 256, which is most of an adapter update.

    Example:
        >>> from crossgrasp.hands import HandKinematics, load_hand
        >>> kin = HandKinematics(load_hand("allegro"), num_surface_points=500)
        >>> FingerKeyPoints(kin)(kin.rest_pose().unsqueeze(0)).shape
        torch.Size([1, 8, 3])
    """

    def __init__(self, kin: HandKinematics) -> None:
        super().__init__()
        self.kin = kin
        frames = [kin.chain.frame_to_idx[kin.link_names[i]] for i in kin.kp_link.tolist()]
        self.register_buffer("frames", torch.tensor(frames, dtype=torch.long), persistent=False)

    def forward(self, q: torch.Tensor) -> torch.Tensor:
        """(B, C) -> (B, 2K, 3)."""
        kin = self.kin
        q = q.unsqueeze(0) if q.dim() == 1 else q
        T = kin.chain.forward_kinematics_tensor(kin.full_joints(q.to(kin.coupling.dtype)))[self.frames]  # (2K, B, 4, 4)
        p = (T[..., :3, :3] * kin.kp_offset[:, None, None, :]).sum(-1) + T[..., :3, 3]
        R, t = kin.root_in_hand[:3, :3], kin.root_in_hand[:3, 3]
        return (p @ R.T + t).transpose(0, 1)


@dataclass
class Requests:
    """A batch of adapter inputs.

    Attributes:
        qpos: (B, C) joint angles.
        key_points: (B, 2K+1, 3) current key points, p_0 first.
        displacement: (B, K, 2, 3) requested displacements.
        reachable: (B,) bool, True where dp = FK(j + dj_true) - FK(j).
        dq_true: (B, C) the joint change that achieves a reachable request exactly (zeros elsewhere).
    """

    qpos: torch.Tensor
    key_points: torch.Tensor
    displacement: torch.Tensor
    reachable: torch.Tensor
    dq_true: torch.Tensor

    def __len__(self) -> int:
        return self.qpos.shape[0]

    def head(self, n: int) -> Requests:
        """The first `n` samples."""
        return Requests(*(getattr(self, f.name)[:n] for f in fields(self)))


@torch.no_grad()
def sample_requests(
    kin: HandKinematics,
    batch: int,
    generator: torch.Generator,
    *,
    reachable_fraction: float = 0.75,
    max_joint: float = 0.025,
    max_keypoint: float = 0.005,
    scale: str = "uniform",
    paired: bool = True,
    qpos: torch.Tensor | None = None,
    fk: FingerKeyPoints | None = None,
) -> Requests:
    """Draw `batch` adapter inputs from the training distribution (module docstring).

    The first round(B x `reachable_fraction`) samples are reachable requests, the rest policy-like. With `paired`,
    reachable requests come in mirrored pairs: for a pose a and b = a + dj_true (clipped to the limits), sample i asks
    at a for FK(b) - FK(a) and sample i + n/2 at b for FK(a) - FK(b) (joint change -dj_true), so each needs one FK
    instead of two: the whole batch costs one no-grad FK of B poses.

    Args:
        kin: the hand.
        batch: B.
        generator: the torch generator every draw uses.
        reachable_fraction: fraction of reachable requests (the rest are policy-like).
        max_joint: m, the bound on dj_true per joint (rad).
        max_keypoint: the bound on a policy-like displacement coordinate (m).
        scale: "uniform" (per-sample s ~ U[0, 1] on the request size) or "full" (s = 1: full-size requests).
        paired: mirrored reachable pairs (see above); False draws every reachable pose independently.
        qpos: (B, C) poses to use instead of uniform ones inside the limits (implies `paired=False`).
        fk: a `FingerKeyPoints(kin)` to reuse.
    """
    if not 0.0 <= reachable_fraction <= 1.0:
        raise ValueError(f"reachable_fraction must be in [0, 1], got {reachable_fraction}")
    if scale not in ("uniform", "full"):
        raise ValueError(f"scale must be 'uniform' or 'full', got {scale!r}")
    fk = fk or FingerKeyPoints(kin)
    C, K, dtype = kin.spec.dof, kin.spec.num_fingers, kin.lower.dtype
    lower, upper = kin.lower, kin.upper
    if qpos is not None:
        if tuple(qpos.shape) != (batch, C):
            raise ValueError(f"qpos must have shape ({batch}, {C}), got {tuple(qpos.shape)}")
        paired = False
    n_reach = round(batch * reachable_fraction)
    n_pair = n_reach // 2 if paired else 0  # mirrored pairs; an odd one out is drawn unpaired
    n_solo = n_reach - 2 * n_pair
    n_pol = batch - n_reach
    if qpos is None:
        base = kin.random_pose(n_pair + n_solo + n_pol, generator)
    s = torch.rand(batch, 1, generator=generator, dtype=dtype) if scale == "uniform" else torch.ones(batch, 1)
    step = s[: n_pair + n_solo] * (2 * torch.rand(n_pair + n_solo, C, generator=generator, dtype=dtype) - 1)
    step = step * max_joint
    if qpos is None:
        a = base[: n_pair + n_solo]
        q_pol = base[n_pair + n_solo :]
    else:
        a, q_pol = qpos[:n_reach].to(dtype), qpos[n_reach:].to(dtype)
    b = torch.minimum(torch.maximum(a + step, lower), upper)
    # rows: pair starts a, pair ends b, solo starts, policy-like poses, then solo ends (FK'd but not samples)
    q = torch.cat([a[:n_pair], b[:n_pair], a[n_pair:], q_pol])
    p = fk(torch.cat([q, b[n_pair:]]))
    p_now, p_solo_end = p[:batch], p[batch:]
    dq_true = torch.zeros(batch, C, dtype=dtype)
    dq_true[:n_pair] = b[:n_pair] - a[:n_pair]
    dq_true[n_pair : 2 * n_pair] = a[:n_pair] - b[:n_pair]
    dq_true[2 * n_pair : n_reach] = b[n_pair:] - a[n_pair:]
    disp = torch.empty(batch, 2 * K, 3, dtype=dtype)
    disp[:n_pair] = p_now[n_pair : 2 * n_pair] - p_now[:n_pair]
    disp[n_pair : 2 * n_pair] = -disp[:n_pair]
    disp[2 * n_pair : n_reach] = p_solo_end - p_now[2 * n_pair : n_reach]
    u = 2 * torch.rand(n_pol, 2 * K, 3, generator=generator, dtype=dtype) - 1
    disp[n_reach:] = s[n_reach:, :, None] * u * max_keypoint
    key_points = torch.cat([torch.zeros(batch, 1, 3, dtype=dtype), p_now], dim=1)
    reachable = torch.arange(batch) < n_reach
    return Requests(q, key_points, disp.reshape(batch, K, 2, 3), reachable, dq_true)


class RequestPool:
    """A ring buffer of training requests, partly refreshed every few draws, that batches are drawn from at random.

    Drawing a fresh batch costs a no-grad FK of B poses, about 1.5 ms on one core whatever B up to a few hundred (the
    cost is per-call overhead), an eighth of an update. Replacing `refresh` = B requests every `refresh_every` = r
    draws uses each request r times on average and divides that cost by r; every draw is still an independent
    uniform pick from the pool.

    Args:
        kin, fk: the hand and its `FingerKeyPoints`.
        size: requests held.
        refresh: requests replaced (oldest first) ...
        refresh_every: ... before every this many draws.
        generator: the torch generator (fills, refreshes and draws).
        state: a `state_dict()` to start from instead of a fresh fill (resuming: the restored generator is then not
            consumed by a fill).
        **sample_kwargs: `sample_requests` arguments (reachable_fraction, max_joint, max_keypoint).
    """

    def __init__(
        self,
        kin: HandKinematics,
        fk: FingerKeyPoints,
        size: int,
        refresh: int,
        generator: torch.Generator,
        *,
        refresh_every: int = 1,
        state: dict | None = None,
        **sample_kwargs: Any,
    ) -> None:
        if refresh_every < 1:
            raise ValueError(f"refresh_every must be >= 1, got {refresh_every}")
        if not 1 <= refresh <= size:
            raise ValueError(f"need 1 <= refresh <= size, got refresh={refresh}, size={size}")
        self.kin, self.fk, self.size, self.refresh, self.gen = kin, fk, int(size), int(refresh), generator
        self.kwargs, self.refresh_every = sample_kwargs, int(refresh_every)
        self.next = self.draws = 0
        if state is None:
            self.data = sample_requests(kin, self.size, generator, fk=fk, **sample_kwargs)
        else:
            self.load_state_dict(state)

    def draw(self, batch: int) -> Requests:
        """Every `refresh_every`-th call refresh `refresh` requests; draw `batch` uniformly (with replacement)."""
        if self.draws % self.refresh_every == 0:
            new = sample_requests(self.kin, self.refresh, self.gen, fk=self.fk, **self.kwargs)
            idx = (self.next + torch.arange(self.refresh)) % self.size
            for f in fields(Requests):
                getattr(self.data, f.name)[idx] = getattr(new, f.name)
            self.next = int((self.next + self.refresh) % self.size)
        self.draws += 1
        pick = torch.randint(self.size, (batch,), generator=self.gen)
        return Requests(*(getattr(self.data, f.name)[pick] for f in fields(Requests)))

    def state_dict(self) -> dict:
        """Plain tensors and ints (for a training checkpoint)."""
        return {
            "next": self.next,
            "draws": self.draws,
            **{f.name: getattr(self.data, f.name).clone() for f in fields(Requests)},
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore a `state_dict()`; its pool must have this pool's size and the hand's C and K."""
        C, K = self.kin.spec.dof, self.kin.spec.num_fingers
        n = self.size
        want = {"qpos": (n, C), "key_points": (n, 2 * K + 1, 3), "displacement": (n, K, 2, 3), "reachable": (n,)}
        want["dq_true"] = (n, C)
        for name, shape in want.items():
            found = tuple(state[name].shape) if torch.is_tensor(state.get(name)) else None
            if found != shape:
                raise CheckpointError(
                    f"request pool field {name!r}: saved shape {found}, expected {shape} (pool size or hand changed)"
                )
        self.data = Requests(*(state[f.name].clone() for f in fields(Requests)))
        self.next, self.draws = int(state["next"]), int(state["draws"])


COLLISION_THRESHOLD = 1e-4  # m of summed penetration depth: above it a configuration counts as self-colliding


@torch.no_grad()
def find_contact_starts(
    kin: HandKinematics,
    count: int,
    generator: torch.Generator,
    *,
    max_joint: float = 0.025,
    chunk: int = 512,
    max_candidates: int = 200_000,
    threshold: float = COLLISION_THRESHOLD,
    progress: bool = False,
) -> tuple[torch.Tensor, torch.Tensor, int]:
    """Search (j, dj_true) with a collision-free start, L_self(j) <= threshold, whose exact joint change penetrates,
    L_self(j + dj_true) > threshold (j uniform in the limits, dj_true ~ U[-m, m]^C clipped to the limits).

    These are the requests where L_self has a gradient and disagrees with L_point: 1.3-1.9 % of uniform candidates on
    the shipped hands, so a search costs about 40-90 ms per case on one core (two no-grad L_self evaluations per free
    candidate).

    Returns:
        (N, C) starts, (N, C) joint changes (N = count unless `max_candidates` ran out first), and the candidates tried.
    """
    starts, steps, tried = [], [], 0
    bar = tqdm(total=count, desc=f"contact search {kin.spec.name}", disable=not progress)
    found = 0
    while found < count and tried < max_candidates:
        q = kin.random_pose(chunk, generator)
        dq = (2 * torch.rand(q.shape, generator=generator, dtype=q.dtype) - 1) * max_joint
        tried += chunk
        free = kin.self_collision(q) <= threshold
        q, dq = q[free], dq[free]
        target = torch.minimum(torch.maximum(q + dq, kin.lower), kin.upper)
        hit = kin.self_collision(target) > threshold
        starts.append(q[hit])
        steps.append((target - q)[hit])
        found += int(hit.sum())
        bar.update(min(int(hit.sum()), count - bar.n))
    bar.close()
    return torch.cat(starts)[:count], torch.cat(steps)[:count], tried


@torch.no_grad()
def contact_requests(
    kin: HandKinematics,
    fk: FingerKeyPoints,
    starts: torch.Tensor,
    steps: torch.Tensor,
    batch: int,
    generator: torch.Generator,
    *,
    max_joint: float = 0.025,
    jitter: float = 0.25,
    stretch: tuple[float, float] = (0.75, 1.25),
    index: torch.Tensor | None = None,
) -> Requests:
    """Draw `batch` reachable requests from a contact bank (`find_contact_starts`), augmented: the start moved by up to
    `jitter` x m per joint, the joint change scaled by U[stretch] (both clipped to the box and the limits). `index`
    (batch,) picks the cases instead of a uniform draw (with `jitter=0, stretch=(1, 1)`: the bank itself, in order)."""
    i = torch.randint(len(starts), (batch,), generator=generator) if index is None else index
    C, dtype = starts.shape[1], starts.dtype
    q = starts[i] + jitter * max_joint * (2 * torch.rand(batch, C, generator=generator, dtype=dtype) - 1)
    q = torch.minimum(torch.maximum(q, kin.lower), kin.upper)
    lo, hi = stretch
    alpha = lo + (hi - lo) * torch.rand(batch, 1, generator=generator, dtype=dtype)
    target = torch.minimum(torch.maximum(q + (alpha * steps[i]).clamp(-max_joint, max_joint), kin.lower), kin.upper)
    p = fk(torch.cat([q, target]))
    K = kin.spec.num_fingers
    key_points = torch.cat([torch.zeros(batch, 1, 3, dtype=dtype), p[:batch]], dim=1)
    disp = (p[batch:] - p[:batch]).reshape(batch, K, 2, 3)
    return Requests(q, key_points, disp, torch.ones(batch, dtype=torch.bool), target - q)


def cat_requests(a: Requests, b: Requests) -> Requests:
    """Two request batches, one after the other."""
    return Requests(*(torch.cat([getattr(a, f.name), getattr(b, f.name)]) for f in fields(Requests)))


def point_error(fk: FingerKeyPoints, req: Requests, dq: torch.Tensor) -> torch.Tensor:
    """(B, 2K, 3) FK(j + dq) - p - dp, the per key point miss of a joint change `dq` (B, C)."""
    B = len(req)
    target = req.key_points[:, 1:] + req.displacement.reshape(B, -1, 3)
    return fk(req.qpos + dq) - target


@dataclass
class TrainSettings:
    """Training recipe (one line each; `train_adapter`'s keyword arguments of the same names)."""

    updates: int = 50_000  # optimiser steps
    batch: int = 96  # samples per step (L_point)
    lr: float = 3e-3  # Adam learning rate at the start
    lr_final: float = 1e-5  # cosine-decayed to this at `updates`
    weight_decay: float = 0.0  # AdamW decoupled weight decay
    self_collision_weight: float = 1.0  # w in L = L_point + w L_self (the paper: 1)
    self_collision_every: int = 20  # evaluate L_self every N updates (0: never)
    self_collision_batch: int = 16  # ... on this many contact requests, added to that update's batch
    contact_bank: int = 256  # contact cases searched once at the start (`find_contact_starts`)
    self_collision_optimizer: str = "separate"  # "separate": L_self steps with their own Adam state; "shared": one
    reachable_fraction: float = 0.75  # reachable requests in a batch; the rest policy-like
    policy_weight: float = 0.1  # weight of a policy-like request's L_point relative to a reachable one's
    max_joint: float = 0.025  # per-step joint bound (rad) of dj_true and of the adapter output
    max_keypoint: float = 0.005  # policy's per-step key point bound (m)
    grad_clip: float = 0.0  # gradient norm clip on the normalised-unit loss gradient (0: none)
    sample_reuse: int = 8  # each request is used this often on average (`RequestPool`); 1: a fresh batch per update
    pool_batches: int = 16  # the request pool holds this many batches
    seed: int = 0  # model init and sampling

    def lr_at(self, step: int) -> float:
        """Cosine decay from `lr` to `lr_final` over `updates`."""
        t = min(step / max(self.updates, 1), 1.0)
        return self.lr_final + 0.5 * (self.lr - self.lr_final) * (1 + math.cos(math.pi * t))


def _as_kinematics(kin_or_spec: HandKinematics | HandSpec) -> HandKinematics:
    if isinstance(kin_or_spec, HandKinematics):
        if kin_or_spec.lower.dtype != torch.float32:
            logger.warning("training in %s as the kinematics are; float32 is the recipe", kin_or_spec.lower.dtype)
        return kin_or_spec
    if isinstance(kin_or_spec, HandSpec):
        return HandKinematics(kin_or_spec, num_surface_points=500, dtype=torch.float32)
    raise TypeError(f"expected a HandKinematics or HandSpec, got {type(kin_or_spec).__name__}")


def _empty_history() -> dict[str, list]:
    return {k: [] for k in ("step", "loss_point", "loss_self", "residual", "lr", "elapsed_s")}


def train_adapter(
    kin_or_spec: HandKinematics | HandSpec,
    *,
    updates: int = 50_000,
    batch: int = 96,
    lr: float = 3e-3,
    self_collision_weight: float = 1.0,
    self_collision_every: int = 20,
    self_collision_batch: int = 16,
    seed: int = 0,
    checkpoint: str | os.PathLike | None = None,
    checkpoint_every_s: float = 120.0,
    resume: bool = True,
    progress: bool = True,
    log_every: int = 100,
    adapter_kwargs: dict[str, Any] | None = None,
    callback: Callable[[int, dict], None] | None = None,
    **recipe: Any,
) -> tuple[LearnedAdapter, dict[str, list]]:
    """Train a `LearnedAdapter` for one hand by self-supervision (module docstring); resumable.

    Args:
        kin_or_spec: the hand's kinematics (float32 recommended) or spec (kinematics are then built).
        updates, batch, lr, self_collision_weight, self_collision_every, self_collision_batch, seed: the recipe
            (`TrainSettings`); further `TrainSettings` fields (lr_final, reachable_fraction, ...) go in `recipe`.
        checkpoint: training checkpoint path (written atomically), or None for none.
        checkpoint_every_s: seconds between checkpoint writes (0: after every update); one is always written at the end.
        resume: continue from `checkpoint` if it exists (same hand and architecture required; a finished run is
            returned as loaded). False starts afresh and overwrites it.
        progress: show a tqdm bar.
        log_every: updates per history entry (means over the window).
        adapter_kwargs: `LearnedAdapter` arguments (hidden, activation, ...); max_joint / max_keypoint come from the
            recipe. On resume the checkpoint's architecture is used.
        callback: called as callback(step, history) after every update (e.g. to stop early by raising).

    Returns:
        The trained adapter (eval mode) and the history: lists per entry of step, loss_point (m^2, mean over the
        window), loss_self (m, mean of the window's evaluations; NaN if none), residual (median |miss| / |dp| over the
        reachable requests of the window's last batch), lr, elapsed_s (training seconds, summed over resumed runs).
    """
    unknown = set(recipe) - {f.name for f in fields(TrainSettings)}
    if unknown:
        raise TypeError(
            f"unknown training settings {sorted(unknown)}; valid: {[f.name for f in fields(TrainSettings)]}"
        )
    cfg = TrainSettings(
        updates=int(updates),
        batch=int(batch),
        lr=float(lr),
        self_collision_weight=float(self_collision_weight),
        self_collision_every=int(self_collision_every),
        self_collision_batch=int(self_collision_batch),
        seed=int(seed),
        **recipe,
    )
    if cfg.self_collision_optimizer not in ("separate", "shared"):
        raise ValueError(
            f"self_collision_optimizer must be 'separate' or 'shared', got {cfg.self_collision_optimizer!r}"
        )
    if cfg.updates < 0 or cfg.batch < 1 or cfg.self_collision_every < 0 or cfg.self_collision_batch < 0:
        raise ValueError(f"updates >= 0, batch >= 1, self_collision_every >= 0 and _batch >= 0 required; got {cfg}")
    kin = _as_kinematics(kin_or_spec)
    spec = kin.spec
    fk = FingerKeyPoints(kin)
    gen = torch.Generator().manual_seed(cfg.seed)
    step, elapsed, history, opt_state, pool_state, bank_state = 0, 0.0, _empty_history(), None, None, None
    opt_self_state = None
    adapter: LearnedAdapter | None = None

    if checkpoint is not None and resume and os.path.exists(checkpoint):
        payload = read_checkpoint(checkpoint)
        if "train" not in payload:
            raise CheckpointError(f"{checkpoint} is an adapter checkpoint without training state; cannot resume")
        adapter = adapter_from_payload(payload, spec, source=f"training checkpoint {checkpoint}")
        train = payload["train"]
        saved = train["settings"]
        changed = {k: (saved.get(k), v) for k, v in asdict(cfg).items() if saved.get(k) != v}
        if changed:
            logger.warning("resuming %s with settings changed (saved, now): %s", checkpoint, changed)
        step, elapsed, history = int(train["step"]), float(train["elapsed_s"]), train["history"]
        opt_state, pool_state, bank_state = train["optimizer"], train.get("pool"), train.get("contact_bank")
        opt_self_state = train.get("optimizer_self")
        gen.set_state(train["rng"])
        logger.info("resuming %s at step %d of %d", checkpoint, step, cfg.updates)
    if adapter is None:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg.seed)
            adapter = LearnedAdapter(
                spec, max_joint=cfg.max_joint, max_keypoint=cfg.max_keypoint, **(adapter_kwargs or {})
            )
        stats_gen = torch.Generator().manual_seed(cfg.seed + 1)
        with torch.no_grad():
            adapter.set_key_point_stats(kin.key_points(kin.random_pose(4096, stats_gen)))
    adapter = adapter.to(kin.lower.dtype).train()
    opt = torch.optim.AdamW(adapter.parameters(), lr=cfg.lr_at(step), weight_decay=cfg.weight_decay, fused=True)
    opt_self = torch.optim.AdamW(adapter.parameters(), lr=cfg.lr_at(step), weight_decay=0.0, fused=True)
    if opt_state is not None:
        opt.load_state_dict(opt_state)
    if opt_self_state is not None:
        opt_self.load_state_dict(opt_self_state)
    sample_kw = {
        "reachable_fraction": cfg.reachable_fraction,
        "max_joint": cfg.max_joint,
        "max_keypoint": cfg.max_keypoint,
    }
    pool = None
    if cfg.sample_reuse > 1:
        size = cfg.batch * cfg.pool_batches
        pool = RequestPool(kin, fk, size, cfg.batch, gen, refresh_every=cfg.sample_reuse, state=pool_state, **sample_kw)
    bank, bank_info = None, {}
    if cfg.self_collision_every > 0 and cfg.self_collision_weight > 0 and cfg.self_collision_batch > 0:
        if bank_state is not None:
            bank, bank_info = (bank_state["starts"], bank_state["steps"]), bank_state["info"]
        else:  # its own generator: the search is the same for a given seed whatever the other settings
            t0 = time.perf_counter()
            starts, steps, tried = find_contact_starts(
                kin,
                cfg.contact_bank,
                torch.Generator().manual_seed(cfg.seed + 2),
                max_joint=cfg.max_joint,
                progress=progress,
            )
            bank_info = {"found": len(starts), "candidates": tried, "seconds": time.perf_counter() - t0}
            logger.info("contact bank for %s: %s", spec.name, bank_info)
            if len(starts) == 0:
                logger.warning("no contact cases found for %s: L_self is never evaluated", spec.name)
            else:
                bank = (starts, steps)

    def save() -> None:
        train = {
            "step": step,
            "elapsed_s": elapsed,
            "history": history,
            "optimizer": opt.state_dict(),
            "optimizer_self": opt_self.state_dict(),
            "rng": gen.get_state(),
            "settings": asdict(cfg),
            "pool": pool.state_dict() if pool is not None else None,
            "contact_bank": None if bank is None else {"starts": bank[0], "steps": bank[1], "info": bank_info},
        }
        meta = {
            "hand": spec.name,
            "updates_done": step,
            "train_seconds": elapsed,
            "contact_bank": bank_info,
            "settings": asdict(cfg),
        }
        atomic_torch_save(checkpoint_payload(adapter, meta, train), checkpoint)

    window: dict[str, list[float]] = {"point": [], "self": [], "residual": []}
    bar = tqdm(total=cfg.updates, initial=step, desc=f"adapter {spec.name}", disable=not progress, smoothing=0.05)
    last_save = time.monotonic()
    t_start = time.perf_counter() - elapsed
    while step < cfg.updates:
        req = pool.draw(cfg.batch) if pool is not None else sample_requests(kin, cfg.batch, gen, fk=fk, **sample_kw)
        with_self = bank is not None and cfg.self_collision_every > 0 and step % cfg.self_collision_every == 0
        separate = cfg.self_collision_optimizer == "separate"
        if with_self and not separate:  # the contact requests go after the batch; L_self is evaluated on them only
            n = cfg.self_collision_batch
            req = cat_requests(req, contact_requests(kin, fk, bank[0], bank[1], n, gen, max_joint=cfg.max_joint))
        dq = adapter(req.qpos, req.key_points, req.displacement)
        miss = point_error(fk, req, dq)
        per_sample = 0.5 * miss.square().sum((1, 2))
        if cfg.policy_weight != 1.0:
            per_sample = per_sample * torch.where(req.reachable, 1.0, cfg.policy_weight)
        L_point = per_sample.mean()
        for group in opt.param_groups:
            group["lr"] = cfg.lr_at(step)
        opt.zero_grad(set_to_none=True)
        # the losses are in m^2 (~1e-6) and m: scale them to O(1) gradients for the clip (Adam is scale-invariant)
        unit = cfg.max_keypoint**2
        if with_self and not separate:
            L_self = kin.self_collision(req.qpos[-n:] + dq[-n:]).mean()
            window["self"].append(float(L_self.detach()))
            ((L_point + cfg.self_collision_weight * L_self) / unit).backward()
        else:
            (L_point / unit).backward()
        if cfg.grad_clip > 0:
            nn.utils.clip_grad_norm_(adapter.parameters(), cfg.grad_clip)
        opt.step()
        if with_self and separate:  # its own Adam state: the barrier's large gradients do not scale the tracking steps
            creq = contact_requests(kin, fk, bank[0], bank[1], cfg.self_collision_batch, gen, max_joint=cfg.max_joint)
            cdq = adapter(creq.qpos, creq.key_points, creq.displacement)
            cL_point = 0.5 * point_error(fk, creq, cdq).square().sum((1, 2)).mean()
            L_self = kin.self_collision(creq.qpos + cdq).mean()
            window["self"].append(float(L_self.detach()))
            for group in opt_self.param_groups:
                group["lr"] = cfg.lr_at(step)
            opt_self.zero_grad(set_to_none=True)
            ((cL_point + cfg.self_collision_weight * L_self) / unit).backward()
            if cfg.grad_clip > 0:
                nn.utils.clip_grad_norm_(adapter.parameters(), cfg.grad_clip)
            opt_self.step()
        step += 1
        elapsed = time.perf_counter() - t_start
        window["point"].append(float(L_point.detach()))
        if step % log_every == 0 or step == cfg.updates:
            with torch.no_grad():
                r = req.reachable
                if r.any():
                    size = req.displacement[r].flatten(1).norm(dim=1).clamp_min(1e-9)
                    window["residual"].append(float((miss[r].detach().flatten(1).norm(dim=1) / size).median()))
            history["step"].append(step)
            history["loss_point"].append(sum(window["point"]) / max(len(window["point"]), 1))
            history["loss_self"].append(sum(window["self"]) / len(window["self"]) if window["self"] else math.nan)
            history["residual"].append(window["residual"][-1] if window["residual"] else math.nan)
            history["lr"].append(cfg.lr_at(step))
            history["elapsed_s"].append(elapsed)
            bar.set_postfix(
                L_point=f"{history['loss_point'][-1]:.2e}",
                L_self=f"{history['loss_self'][-1]:.1e}",
                resid=f"{history['residual'][-1]:.3f}",
            )
            window = {"point": [], "self": [], "residual": []}
        bar.update(1)
        if callback is not None:
            callback(step, history)
        if checkpoint is not None and (time.monotonic() - last_save >= checkpoint_every_s):
            save()
            last_save = time.monotonic()
    bar.close()
    if checkpoint is not None:
        save()
    return adapter.eval(), history


def build_parser() -> argparse.ArgumentParser:
    """The `python -m crossgrasp.adaptation.train` command line."""
    parser = argparse.ArgumentParser(
        prog="python -m crossgrasp.adaptation.train",
        description="Train a LearnedAdapter for one hand (resumable) and save it with save_adapter.",
    )
    parser.add_argument("--hand", required=True, help="a shipped hand name or a hand YAML path")
    parser.add_argument("--updates", type=int, default=50_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", help="adapter file to write (default: checkpoints/adapters/<hand>.pt)")
    parser.add_argument("--checkpoint", help="training state (default: runs/adapters/<hand>.train.pt)")
    parser.add_argument("--checkpoint-every-s", type=float, default=120.0)
    parser.add_argument("--no-resume", action="store_true", help="start afresh even if the training state exists")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="another TrainSettings field, e.g. --set batch=256 --set self_collision_every=5",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Train and save one adapter; returns the exit status."""
    import json

    from crossgrasp.adaptation.checkpoint import save_adapter
    from crossgrasp.hands.registry import load_hand

    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    torch.set_num_threads(args.threads)
    spec = load_hand(args.hand)
    types = {f.name: f.type for f in fields(TrainSettings)}
    recipe: dict[str, Any] = {}
    for item in args.set:
        name, sep, value = item.partition("=")
        if not sep or name not in types:
            raise SystemExit(f"--set expects NAME=VALUE with NAME one of {sorted(types)}, got {item!r}")
        recipe[name] = json.loads(value) if types[name] not in ("str", str) else value
    out = args.out or os.path.join("checkpoints", "adapters", f"{spec.name}.pt")
    ckpt = args.checkpoint or os.path.join("runs", "adapters", f"{spec.name}.train.pt")
    wall = time.perf_counter()
    adapter, history = train_adapter(
        spec,
        updates=args.updates,
        seed=args.seed,
        checkpoint=ckpt,
        checkpoint_every_s=args.checkpoint_every_s,
        resume=not args.no_resume,
        progress=not args.quiet,
        **recipe,
    )
    payload = read_checkpoint(ckpt)
    train = payload["train"]
    meta = {
        "hand": spec.name,
        "updates": train["step"],
        "train_seconds": train["elapsed_s"],
        "contact_bank": (train.get("contact_bank") or {}).get("info", {}),
        "this_run_wall_seconds": time.perf_counter() - wall,
        "threads": args.threads,
        "torch": torch.__version__,
        "settings": train["settings"],
        "final": {k: v[-1] for k, v in history.items() if v},
    }
    save_adapter(out, adapter, meta)
    logger.info("wrote %s (%d updates, %.0f s of training)", out, train["step"], train["elapsed_s"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

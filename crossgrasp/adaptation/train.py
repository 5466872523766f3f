"""Self-supervised training of a `LearnedAdapter` (paper section 4): L = L_point + w L_self, w = 1.

The pieces live in their own modules: the losses in `crossgrasp.adaptation.losses`, the training requests (finger key
points by FK, `sample_requests`, the `RequestPool`) in `crossgrasp.adaptation.requests`, the contact requests L_self is
evaluated on in `crossgrasp.adaptation.contacts`. This module holds the recipe (`TrainSettings`), the loop
(`train_adapter`).

L_self schedule and cost. `kin.self_collision` forward + backward costs 1-1.5 ms per sample on one core, and one
L_self step (16 contact requests: their FK, an extra adapter forward/backward, L_self and an optimizer step) measured
25 ms on Shadow and 20 ms on Allegro. Evaluated every 20 updates (`self_collision_every`) it adds ~1.3 ms to an
average update of 9.1 ms (Shadow, batch 96, one thread): 50k Shadow updates took 455 s plus a 19 s contact search
(7.9 min alone on the machine); the other hands 517-631 s with two trainings sharing the two cores
(`checkpoints/adapters/README.md`). The predecessor's every-10 would give ~8.9 min alone and over 10 min whenever the
machine is shared. Batches are drawn from a pool of 1536 requests of which 96 are replaced every 8 updates
(`sample_reuse`): a no-grad FK costs ~1.5 ms whatever its size. Policy-like requests' L_point is weighted 0.1
(`policy_weight`): at weight 1 their large, irreducible misses dominated the gradient and left a 2.5x larger residual
on reachable requests (Shadow, 3k updates: 0.114 against 0.047 after the other changes), while the adapter's miss on
them stays within 1 % of OB-IK's.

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

What this achieves is measured in `benchmarks/bench_adaptation.py` and `checkpoints/adapters/README.md`: on requests
whose start and exact target are both collision-free (what `crossgrasp.eval.adapter` holds out) the adapter
self-collides as rarely as the Jacobian adapter (<= 0.3 %); on contact requests it learns to stop on part of the bank
but does not generalise to held-out ones, which would need far more contact data than this budget can search.

Resumable: with `checkpoint=path`, the model, both optimizer states, the request pool, the contact bank, the step,
the RNG state, history and settings are written atomically every `checkpoint_every_s` seconds and at the end; with
`resume=True` an existing file is continued from its step (an interrupted run therefore ends at the same step count
and, everything random being restored, with the same weights as an uninterrupted one).

From the command line: ``crossgrasp transfer --hand shadow`` with a recipe of `recipes/transfer/`.

Example:
    >>> from crossgrasp.hands import load_hand
    >>> adapter, history = train_adapter(load_hand("allegro"), updates=20, batch=16, contact_bank=4, progress=False)
    >>> history["step"][-1]
    20
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, fields
from typing import Any

import torch
from torch import nn
from tqdm.auto import tqdm

from crossgrasp.adaptation.checkpoint import adapter_from_payload, checkpoint_payload, read_checkpoint
from crossgrasp.adaptation.contacts import COLLISION_THRESHOLD, contact_requests, find_contact_starts
from crossgrasp.adaptation.learned import LearnedAdapter
from crossgrasp.adaptation.losses import point_error, point_loss, self_collision_loss
from crossgrasp.adaptation.requests import FingerKeyPoints, RequestPool, Requests, cat_requests, sample_requests
from crossgrasp.adaptation.settings import TrainSettings
from crossgrasp.hands.kinematics import HandKinematics
from crossgrasp.hands.spec import HandSpec
from crossgrasp.io import CheckpointError, atomic_torch_save

# the names moved to requests / contacts / losses stay importable from here
__all__ = [
    "COLLISION_THRESHOLD",
    "AdapterUpdate",
    "FingerKeyPoints",
    "RequestPool",
    "Requests",
    "TrainSettings",
    "adapter_meta",
    "cat_requests",
    "contact_requests",
    "find_contact_starts",
    "new_adapter",
    "point_error",
    "sample_requests",
    "search_contact_bank",
    "train_adapter",
]

logger = logging.getLogger(__name__)


class AdapterUpdate:
    """One optimiser step of a `LearnedAdapter` on a batch of requests: the loop body of `train_adapter`, and the
    adapter's update when it is trained beside SAC (`crossgrasp.training`).

    L_point on the batch; every `cfg.self_collision_every` steps also L_self on `cfg.self_collision_batch` contact
    requests drawn from `bank` (with `gen`): in the same step ("shared") or in a second step with its own AdamW state
    ("separate", see the module docstring). The learning rate follows `cfg.lr_at(step)`.

    Attributes:
        opt, opt_self: the two AdamW optimisers (their states go into checkpoints).
    """

    def __init__(
        self,
        adapter: LearnedAdapter,
        kin: HandKinematics,
        fk: FingerKeyPoints,
        cfg: TrainSettings,
        gen: torch.Generator,
        bank: tuple[torch.Tensor, torch.Tensor] | None,
        start_step: int = 0,
    ) -> None:
        self.adapter, self.kin, self.fk, self.cfg, self.gen, self.bank = adapter, kin, fk, cfg, gen, bank
        lr = cfg.lr_at(start_step)
        self.opt = torch.optim.AdamW(adapter.parameters(), lr=lr, weight_decay=cfg.weight_decay, fused=True)
        self.opt_self = torch.optim.AdamW(adapter.parameters(), lr=lr, weight_decay=0.0, fused=True)

    def __call__(self, req: Requests, step: int) -> tuple[Requests, torch.Tensor, float, float | None]:
        """One step at `step` (the schedule's position). Returns the batch as used (with the contact requests
        appended in "shared" mode), the per-key-point miss, L_point (m^2) and L_self (m; None when not evaluated)."""
        cfg, kin, fk, gen, bank, adapter = self.cfg, self.kin, self.fk, self.gen, self.bank, self.adapter
        with_self = bank is not None and cfg.self_collision_every > 0 and step % cfg.self_collision_every == 0
        separate = cfg.self_collision_optimizer == "separate"
        n = cfg.self_collision_batch
        if with_self and not separate:  # the contact requests go after the batch; L_self is evaluated on them only
            req = cat_requests(req, contact_requests(kin, fk, bank[0], bank[1], n, gen, max_joint=cfg.max_joint))
        dq = adapter(req.qpos, req.key_points, req.displacement)
        miss = point_error(fk, req, dq)
        L_point = point_loss(fk, req, dq, policy_weight=cfg.policy_weight, miss=miss)
        lr = cfg.lr_at(step)
        for group in self.opt.param_groups:
            group["lr"] = lr
        self.opt.zero_grad(set_to_none=True)
        # the losses are in m^2 (~1e-6) and m: scale them to O(1) gradients for the clip (Adam is scale-invariant)
        unit = cfg.max_keypoint**2
        L_self_value = None
        if with_self and not separate:
            L_self = self_collision_loss(kin, req.qpos[-n:], dq[-n:])
            L_self_value = float(L_self.detach())
            ((L_point + cfg.self_collision_weight * L_self) / unit).backward()
        else:
            (L_point / unit).backward()
        if cfg.grad_clip > 0:
            nn.utils.clip_grad_norm_(adapter.parameters(), cfg.grad_clip)
        self.opt.step()
        if with_self and separate:  # its own Adam state: the barrier's large gradients do not scale the tracking steps
            creq = contact_requests(kin, fk, bank[0], bank[1], n, gen, max_joint=cfg.max_joint)
            cdq = adapter(creq.qpos, creq.key_points, creq.displacement)
            cL_point = point_loss(fk, creq, cdq)
            L_self = self_collision_loss(kin, creq.qpos, cdq)
            L_self_value = float(L_self.detach())
            for group in self.opt_self.param_groups:
                group["lr"] = lr
            self.opt_self.zero_grad(set_to_none=True)
            ((cL_point + cfg.self_collision_weight * L_self) / unit).backward()
            if cfg.grad_clip > 0:
                nn.utils.clip_grad_norm_(adapter.parameters(), cfg.grad_clip)
            self.opt_self.step()
        return req, miss, float(L_point.detach()), L_self_value


def new_adapter(
    kin: HandKinematics, cfg: TrainSettings, adapter_kwargs: dict[str, Any] | None = None
) -> LearnedAdapter:
    """A fresh `LearnedAdapter` for a recipe: initialised from `cfg.seed`, inputs normalised on 4096 random poses
    (generator `cfg.seed + 1`); the global RNG is left as it was."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        adapter = LearnedAdapter(
            kin.spec, max_joint=cfg.max_joint, max_keypoint=cfg.max_keypoint, **(adapter_kwargs or {})
        )
    stats_gen = torch.Generator().manual_seed(cfg.seed + 1)
    with torch.no_grad():
        adapter.set_key_point_stats(kin.key_points(kin.random_pose(4096, stats_gen)))
    return adapter


def search_contact_bank(kin: HandKinematics, cfg: TrainSettings, *, progress: bool = False):
    """The recipe's contact cases for L_self (`find_contact_starts`, `cfg.contact_bank` of them) with their own
    generator (`cfg.seed + 2`): the same cases for a seed whatever the other settings."""
    gen = torch.Generator().manual_seed(cfg.seed + 2)
    return find_contact_starts(kin, cfg.contact_bank, gen, max_joint=cfg.max_joint, progress=progress)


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
        adapter = new_adapter(kin, cfg, adapter_kwargs)
    adapter = adapter.to(kin.lower.dtype).train()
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
            starts, steps, tried = search_contact_bank(kin, cfg, progress=progress)
            bank_info = {"found": len(starts), "candidates": tried, "seconds": time.perf_counter() - t0}
            logger.info("contact bank for %s: %s", spec.name, bank_info)
            if len(starts) == 0:
                logger.warning("no contact cases found for %s: L_self is never evaluated", spec.name)
            else:
                bank = (starts, steps)

    updater = AdapterUpdate(adapter, kin, fk, cfg, gen, bank, start_step=step)
    if opt_state is not None:
        updater.opt.load_state_dict(opt_state)
    if opt_self_state is not None:
        updater.opt_self.load_state_dict(opt_self_state)

    def save() -> None:
        train = {
            "step": step,
            "elapsed_s": elapsed,
            "history": history,
            "optimizer": updater.opt.state_dict(),
            "optimizer_self": updater.opt_self.state_dict(),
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
        req, miss, L_point, L_self = updater(req, step)
        if L_self is not None:
            window["self"].append(L_self)
        step += 1
        elapsed = time.perf_counter() - t_start
        window["point"].append(L_point)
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


def adapter_meta(checkpoint: str | os.PathLike, **extra: Any) -> dict[str, Any]:
    """The meta data an adapter file records, from its training checkpoint: hand, updates, train_seconds,
    contact_bank (the search's found / candidates / seconds), settings (every `TrainSettings` field), final (the last
    history entry) and the torch version, plus `extra` (e.g. threads, the recipe path)."""
    payload = read_checkpoint(checkpoint)
    if "train" not in payload:
        raise CheckpointError(f"{checkpoint} is an adapter checkpoint without training state; expected a training one")
    train = payload["train"]
    return {
        "hand": payload["config"]["hand_name"],
        "updates": int(train["step"]),
        "train_seconds": float(train["elapsed_s"]),
        "contact_bank": (train.get("contact_bank") or {}).get("info", {}),
        "torch": torch.__version__,
        "settings": train["settings"],
        "final": {k: v[-1] for k, v in train["history"].items() if v},
        **extra,
    }

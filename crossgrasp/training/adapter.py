"""The learned adapter trained beside SAC: its own requests, optimiser and schedule; no gradient from the policy.

Joint training (docs/PAPER_FACTS.md section 1) runs the adapter's self-supervised updates
(`crossgrasp.adaptation.train.AdapterUpdate`: the cycle loss through differentiable FK, plus L_self on contact
requests) interleaved with SAC's. Its batches mix the synthetic requests of `crossgrasp.adaptation.train` with the
policy's own actions replayed from the env buffer (`AdapterSettings.replay_fraction`): the key point displacements the
policy asked for at the joint angles it was in, as policy-like requests. Nothing flows between the two losses: SAC
sees the adapter only through the env's transitions, the adapter sees SAC's actions only as data.

The env's `AdapterTransform` calls the module of `CoTrainedAdapter.module()`: a `SharedAdapter` over the trained
weights. In the training process it is the same tensors. Env processes (`MultiSyncCollector`) receive it with its
tensors in shared memory, so every update is visible there at once; a shared generation counter, bumped after each
update, tells them to drop the adapter's folded inference weights (`LearnedAdapter._inference_plan`, whose own cache
check sees only in-process writes).
"""

from __future__ import annotations

import logging

import torch
from tensordict import TensorDictBase
from torch import nn

from crossgrasp import keys
from crossgrasp.adaptation.checkpoint import load_adapter
from crossgrasp.adaptation.learned import LearnedAdapter
from crossgrasp.adaptation.requests import FingerKeyPoints, RequestPool, Requests, cat_requests
from crossgrasp.adaptation.train import AdapterUpdate, TrainSettings, new_adapter, search_contact_bank
from crossgrasp.hands.kinematics import HandKinematics
from crossgrasp.hands.spec import HandSpec
from crossgrasp.io import CheckpointError
from crossgrasp.layout import ActionLayout
from crossgrasp.training.config import AdapterSettings

__all__ = ["CoTrainedAdapter", "SharedAdapter", "policy_requests"]

log = logging.getLogger(__name__)


class SharedAdapter(nn.Module):
    """An adapter whose weights another process may change in place (see the module docstring).

    Args:
        adapter: the `LearnedAdapter`.
        generation: a 0-d int64 tensor the trainer increments after each update.
    """

    needs_autograd = False

    def __init__(self, adapter: LearnedAdapter, generation: torch.Tensor) -> None:
        super().__init__()
        self.adapter = adapter
        self.generation = generation
        self._seen = -1

    def forward(self, qpos: torch.Tensor, key_points: torch.Tensor, displacement: torch.Tensor) -> torch.Tensor:
        g = int(self.generation)
        if g != self._seen:  # weights changed (maybe in another process): rebuild the folded inference weights
            self.adapter.__dict__.pop("_fast", None)
            self._seen = g
        return self.adapter(qpos, key_points, displacement)


def policy_requests(data: TensorDictBase, num_fingers: int) -> Requests:
    """The policy's replayed actions as adapter requests: joints `qpos`, key points from `s_key` (after r), the
    action's 6K key point displacements; unreachable (no exact joint change known)."""
    qpos = data.get(keys.QPOS).float()
    B, K = qpos.shape[0], num_fingers
    kp = data.get(keys.S_KEY)[:, 3:].float().reshape(B, 2 * K + 1, 3)
    disp = data.get("action")[:, ActionLayout.policy_slices(K).keypoints].float().reshape(B, K, 2, 3)
    return Requests(qpos, kp, disp, torch.zeros(B, dtype=torch.bool), torch.zeros_like(qpos))


class CoTrainedAdapter:
    """A `LearnedAdapter` with everything its training beside SAC needs, and its checkpoint state.

    Args:
        spec: the hand.
        settings: the recipe's `adapter` section.
        seed: the run's seed (model init, request sampling, the contact search).
        progress: show the contact search's progress bar.
    """

    def __init__(self, spec: HandSpec, settings: AdapterSettings, seed: int, *, progress: bool = False) -> None:
        if settings.kind != "learned":
            raise ValueError(f"CoTrainedAdapter trains a learned adapter; adapter.kind is {settings.kind!r}")
        self.settings = settings
        try:
            self.cfg = TrainSettings(**{"seed": seed, **settings.settings})
        except TypeError as exc:
            raise ValueError(f"adapter.settings: {exc}") from exc
        self.kin = HandKinematics(spec, num_surface_points=500, dtype=torch.float32)
        self.fk = FingerKeyPoints(self.kin)
        self.gen = torch.Generator().manual_seed(self.cfg.seed)
        if settings.init:
            self.adapter = load_adapter(settings.init, spec)
        else:
            self.adapter = new_adapter(self.kin, self.cfg, settings.network)
        self.adapter = self.adapter.float().train(settings.train)
        self.generation = torch.zeros((), dtype=torch.int64)
        self.step = 0
        self.bank = None  # the contact cases L_self is evaluated on: searched at the first update, or restored
        self._bank_pending = (
            settings.trained and self.cfg.self_collision_every > 0 and self.cfg.self_collision_batch > 0
        )
        self.progress = progress
        kw = {"reachable_fraction": self.cfg.reachable_fraction, "max_joint": self.cfg.max_joint}
        self.pool = RequestPool(
            self.kin, self.fk, self.cfg.batch * self.cfg.pool_batches, self.cfg.batch, self.gen,
            refresh_every=max(self.cfg.sample_reuse, 1), max_keypoint=self.cfg.max_keypoint, **kw,
        )  # fmt: skip
        self.update_fn = AdapterUpdate(self.adapter, self.kin, self.fk, self.cfg, self.gen, self.bank)
        self._module = SharedAdapter(self.adapter, self.generation)

    def module(self, *, shared: bool = False) -> SharedAdapter:
        """The module for the env's `AdapterTransform`; `shared` moves its tensors to shared memory first (for env
        processes)."""
        if shared:
            self.adapter.share_memory()
            self.generation.share_memory_()
        return self._module

    def _search_bank(self) -> None:
        """The contact search (18-42 s on one core), once, with its own generator: the same cases for a seed."""
        starts, steps, _ = search_contact_bank(self.kin, self.cfg, progress=self.progress)
        self.bank = (starts, steps) if len(starts) else None
        self.update_fn.bank = self.bank
        self._bank_pending = False

    def update(self, replay_batch: TensorDictBase | None = None) -> dict[str, float]:
        """One update on `cfg.batch` requests, `replay_fraction` of them from `replay_batch` (the policy's)."""
        if self._bank_pending:
            self._search_bank()
        B = self.cfg.batch
        n_replay = min(round(B * self.settings.replay_fraction), len(replay_batch)) if replay_batch is not None else 0
        req = self.pool.draw(B - n_replay)
        if n_replay:
            req = cat_requests(req, policy_requests(replay_batch[:n_replay], self.kin.spec.num_fingers))
        self.adapter.train()
        req, miss, L_point, L_self = self.update_fn(req, self.step)
        self.adapter.eval()
        self.step += 1
        self.generation += 1
        out = {"adapter_loss_point": L_point}
        if L_self is not None:
            out["adapter_loss_self"] = L_self
        r = req.reachable
        if r.any():
            with torch.no_grad():
                size = req.displacement[r].flatten(1).norm(dim=1).clamp_min(1e-9)
                out["adapter_residual"] = float((miss[r].detach().flatten(1).norm(dim=1) / size).median())
        return out

    # -- checkpoint state ------------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {
            "adapter": self.adapter.state_dict(),
            "config": self.adapter.config(),
            "optimizer": self.update_fn.opt.state_dict(),
            "optimizer_self": self.update_fn.opt_self.state_dict(),
            "step": self.step,
            "rng": self.gen.get_state(),
            "pool": self.pool.state_dict(),
            "bank": self.bank,
        }

    def load_state_dict(self, state: dict) -> None:
        if state.get("config") != self.adapter.config():
            raise CheckpointError(
                f"the checkpoint's adapter is {state.get('config')}, this recipe builds {self.adapter.config()}"
            )
        with torch.no_grad():  # in place: env processes hold these very tensors
            for name, t in self.adapter.state_dict().items():
                t.copy_(state["adapter"][name])
        self.update_fn.opt.load_state_dict(state["optimizer"])
        self.update_fn.opt_self.load_state_dict(state["optimizer_self"])
        self.step = int(state["step"])
        self.gen.set_state(state["rng"])
        self.pool.load_state_dict(state["pool"])
        if state["bank"] is not None or self.step > 0:  # restored (a finished search may have found nothing)
            self.bank, self._bank_pending = state["bank"], False
            self.update_fn.bank = self.bank
        self.generation += 1

"""Adapter inputs for training and evaluation: the finger key points by FK, request batches and how they are drawn.

A *request* is one adapter input (j the joint angles, p the current key points, dp the requested displacements of the
2K finger key points) with, where it is reachable, the joint change dj_true that achieves it exactly.

Training distribution (`sample_requests`, drawn through a `RequestPool` by `crossgrasp.adaptation.train`):

- poses j uniform inside the joint limits (36-76 % of them already self-collide on the shipped hands);
- 75 % *reachable* requests: dp = FK(j + dj_true) - FK(j) with dj_true = s * U[-m, m]^C (m = 0.025 rad, the per-step
  joint bound; j + dj_true clipped to the limits) and a per-sample scale s ~ U[0, 1], so small and zero requests are
  covered; they come in mirrored pairs (j -> j + dj_true and back), which halves their FK cost;
- 25 % *policy-like* requests: dp = s * U[-5 mm, 5 mm] per coordinate of every key point independently (the policy's
  per-step bound), mostly unreachable (their L_point is down-weighted in training: `TrainSettings.policy_weight`).

Example:
    >>> from crossgrasp.hands import HandKinematics, load_hand
    >>> kin = HandKinematics(load_hand("allegro"), num_surface_points=500)
    >>> req = sample_requests(kin, 8, torch.Generator().manual_seed(0))
    >>> tuple(req.displacement.shape), int(req.reachable.sum())
    ((8, 4, 2, 3), 6)
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import torch
from torch import nn

from crossgrasp.hands.kinematics import HandKinematics
from crossgrasp.io import CheckpointError
from crossgrasp.layout import ACTION_LAYOUT

__all__ = ["FingerKeyPoints", "RequestPool", "Requests", "cat_requests", "sample_requests"]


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

    def select(self, index: torch.Tensor) -> Requests:
        """The samples picked by a (B,) bool mask or an index tensor."""
        return Requests(*(getattr(self, f.name)[index] for f in fields(self)))

    @staticmethod
    def cat(parts: list[Requests]) -> Requests:
        """Request batches, one after the other."""
        if not parts:
            raise ValueError("Requests.cat needs at least one batch, got none")
        return Requests(*(torch.cat([getattr(r, f.name) for r in parts]) for f in fields(Requests)))


@torch.no_grad()
def sample_requests(
    kin: HandKinematics,
    batch: int,
    generator: torch.Generator,
    *,
    reachable_fraction: float = 0.75,
    max_joint: float = ACTION_LAYOUT.max_joint,
    max_keypoint: float = ACTION_LAYOUT.max_keypoint,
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


def cat_requests(a: Requests, b: Requests) -> Requests:
    """Two request batches, one after the other."""
    return Requests.cat([a, b])
